//! Whether the scene is still: sparse samples of each frame against those of the frame
//! after the last motion (the anchor), in colour and, when used, in depth. Each threshold
//! rises with the two frames' own noise, and a depth between the surfaces around a sample
//! (a time-of-flight camera's flying pixel on an edge) is no motion.

use super::FrontEnd;
use crate::frames::FrameView;

/// How far around a pixel (pixels each way) the surfaces it may read between are looked
/// for: a depth edge corrupts the pixels on both sides of it, so the two surfaces are sure
/// to read true only two pixels out.
pub(super) const EDGE_REACH: usize = 2;

/// Sparse samples of one frame, for motion: RGB triples, and depth in mm (0 = no reading;
/// empty when depth is not used).
#[derive(Debug, Clone, Default)]
pub(super) struct Samples {
    pub(super) rgb: Vec<u8>,
    pub(super) depth: Vec<u16>,
    /// Of the anchor only: the least and greatest depth read around each sample
    /// (`EDGE_REACH` pixels each way; (0, 0) where none is). A time-of-flight camera's
    /// pixel on a depth edge reads anywhere between the two surfaces, anew each frame;
    /// within this range it is no motion.
    pub(super) depth_range: Vec<(u16, u16)>,
}

impl FrontEnd {
    /// Whether the samples moved from the anchor's: more than `motion_samples` of them by
    /// more than the motion threshold, in colour or (when used) in depth. Each threshold
    /// rises with the noise of two single frames: nearly every sample shows none of the
    /// hand, so the median difference is noise, and a fixed threshold under the tail of a
    /// noisier camera's would see motion in every frame and never let the scene settle.
    /// Depth sees a hand whatever its colour against the table: a threshold risen with
    /// colour noise can miss the last frame of a hand leaving the view, and that one frame
    /// in the mean is a change of depth.
    pub(super) fn moving(&self, now: &Samples) -> bool {
        let c = &self.config;
        let rgb = now
            .rgb
            .chunks_exact(3)
            .zip(self.anchor.rgb.chunks_exact(3))
            .map(|(a, b)| (0..3).map(|i| a[i].abs_diff(b[i]) as u32).sum())
            .map(|d| (d, d));
        let depth = now
            .depth
            .iter()
            .zip(&self.anchor.depth)
            .zip(&self.anchor.depth_range)
            .filter(|((a, b), _)| **a != 0 && **b != 0)
            .map(|((&a, &b), &(lo, hi))| {
                let d = a.abs_diff(b) as u32;
                // Between the surfaces around it (and the base threshold beyond), a reading
                // is an edge's wandering, not a hand: it counts as none.
                let slack = c.depth_motion_mm as u16;
                let between = lo.saturating_sub(slack) <= a && a <= hi.saturating_add(slack);
                (d, if between { 0 } else { d })
            });
        beyond_noise(rgb, c.motion_threshold as f32, c.noise_factor) > c.motion_samples
            || beyond_noise(depth, c.depth_motion_mm, c.noise_factor) > c.motion_samples
    }

    /// Around every `grid_step`-th pixel (as `samples` takes them), the range of the depths
    /// read within `EDGE_REACH` pixels of it; empty when depth is not used.
    pub(super) fn depth_ranges(&self, f: &FrameView) -> Vec<(u16, u16)> {
        let (s, w, h) = (self.config.grid_step, f.width(), f.height());
        let mut out = Vec::new();
        if !(self.config.use_depth && f.depth.is_some()) {
            return out;
        }
        for v in (s / 2..h).step_by(s) {
            for u in (s / 2..w).step_by(s) {
                let (mut lo, mut hi) = (u16::MAX, 0);
                for y in v.saturating_sub(EDGE_REACH)..(v + EDGE_REACH + 1).min(h) {
                    for x in u.saturating_sub(EDGE_REACH)..(u + EDGE_REACH + 1).min(w) {
                        let z = f.depth_at(x, y).unwrap_or(0);
                        if z != 0 {
                            lo = lo.min(z);
                            hi = hi.max(z);
                        }
                    }
                }
                out.push(if hi == 0 { (0, 0) } else { (lo, hi) });
            }
        }
        out
    }

    /// Every `grid_step`-th pixel's colour, and its depth when depth is used.
    pub(super) fn samples(&self, f: &FrameView) -> Samples {
        let s = self.config.grid_step;
        let n = (f.width() / s + 1) * (f.height() / s + 1);
        let mut rgb = Vec::with_capacity(3 * n);
        let mut depth = Vec::new();
        let with_depth = self.config.use_depth && f.depth.is_some();
        for v in (s / 2..f.height()).step_by(s) {
            let row = v * f.header.rgb_stride as usize;
            for u in (s / 2..f.width()).step_by(s) {
                rgb.extend_from_slice(&f.rgb[row + 3 * u..row + 3 * u + 3]);
                if with_depth {
                    depth.push(f.depth_at(u, v).unwrap_or(0));
                }
            }
        }
        Samples {
            rgb,
            depth,
            depth_range: Vec::new(),
        }
    }
}

/// Of pairs (difference, difference counted), how many counted ones exceed `base`, or
/// `factor` times the median difference when that is higher: the noise is judged from the
/// plain differences, the motion from what is left of them once a depth edge's own
/// wandering is taken out. Counted in histograms (no sort, no allocation: it runs on every
/// frame); differences past the last bin count as that bin, which only a median over 170
/// would reach.
fn beyond_noise(diffs: impl Iterator<Item = (u32, u32)>, base: f32, factor: f32) -> usize {
    const BINS: usize = 1024;
    let (mut plain, mut counted) = ([0u32; BINS], [0u32; BINS]);
    let mut n = 0;
    for (d, c) in diffs {
        plain[(d as usize).min(BINS - 1)] += 1;
        counted[(c as usize).min(BINS - 1)] += 1;
        n += 1;
    }
    let mut below = 0;
    let Some(median) = plain.iter().position(|&c| {
        below += c;
        below > n / 2
    }) else {
        return 0;
    };
    let t = base.max(factor * median as f32);
    let first = (t.floor() as usize + 1).min(BINS);
    counted[first..].iter().map(|&c| c as usize).sum()
}

/// Whether `z` lies within `slack` of the depths `img` read around pixel `i` (`EDGE_REACH`
/// each way; no reading, 0, is left out). A time-of-flight camera's pixel on a depth edge
/// reads between the two surfaces, and the mean of a few frames of it moves from one
/// settled image to the next; between the surfaces around it, that is no change. Off an
/// edge the surfaces around a pixel are its own, and this holds only within the noise.
pub(super) fn between_around(
    img: &[f32],
    w: usize,
    h: usize,
    i: usize,
    z: f32,
    slack: f32,
) -> bool {
    let (u, v) = (i % w, i / w);
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for y in v.saturating_sub(EDGE_REACH)..(v + EDGE_REACH + 1).min(h) {
        for x in u.saturating_sub(EDGE_REACH)..(u + EDGE_REACH + 1).min(w) {
            let d = img[y * w + x];
            if d > 0.0 {
                lo = lo.min(d);
                hi = hi.max(d);
            }
        }
    }
    lo - slack <= z && z <= hi + slack
}
