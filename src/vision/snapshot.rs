//! Read-only views of the front end for people watching it (the daemon's live view): the
//! last settled image as RGB8 and the outline of the last area of change. Nothing here
//! changes what the front end detects; the getters copy out of its state on request, so a
//! caller that asks once per observation copies once per settled change.

use super::FrontEnd;

impl FrontEnd {
    /// Width and height of the images the front end takes, pixels.
    pub fn image_size(&self) -> (u32, u32) {
        (self.camera.width, self.camera.height)
    }

    /// The last settled image (the mean of the still frames the last settle averaged), RGB8,
    /// rows top to bottom; None before the scene first settled.
    pub fn settled_rgb8(&self) -> Option<Vec<u8>> {
        let s = self.reference.as_ref()?;
        Some(
            s.rgb
                .iter()
                .map(|&v| v.round().clamp(0.0, 255.0) as u8)
                .collect(),
        )
    }

    /// The convex hull of the last observation's area of change (the changed components the
    /// part was found in), counter-clockwise, in pixels with x right and y down from the
    /// image's top-left corner (so pixel (u, v) covers [u, u+1] × [v, v+1]). Empty before
    /// the first observation.
    pub fn last_aoc_outline(&self) -> Vec<[f64; 2]> {
        // The front end keeps pixel centres at integers; the view's frame has its corner there.
        self.last_aoc
            .iter()
            .map(|p| [p[0] + 0.5, p[1] + 0.5])
            .collect()
    }
}
