//! The front end's reference: the settled image the next change is measured against, as a
//! value that can leave the front end and come back. The daemon keeps it on disk, so that
//! a part placed just before a crash is still seen as added after the restart (started
//! without it, the front end would take the table with that part on it as its reference
//! and never see the part). Pure: encoding to and from bytes; the files are the daemon's.

use super::{FrontEnd, Settled};
use crate::controller::protocol::adler32;

const MAGIC: &[u8; 8] = b"TCVREF01";
const HEADER: usize = 8 + 4 + 4 + 4 + 4;

/// A settled image (mean of still frames): RGB and, when the camera has it, depth in mm.
#[derive(Clone, Debug, PartialEq)]
pub struct Reference {
    pub width: u32,
    pub height: u32,
    settled: Settled,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ReferenceError {
    #[error("not a reference image (no TCVREF01 header)")]
    Magic,
    #[error("{0}")]
    Length(String),
    #[error("checksum mismatch: the file is damaged")]
    Checksum,
    #[error("reference is {0}x{1}, the camera {2}x{3}")]
    Size(u32, u32, u32, u32),
}

impl Reference {
    /// Layout: magic, width, height (u32 LE), flags (bit 0: depth plane), Adler-32 of the
    /// planes, then the RGB plane and the depth plane as f32 LE.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut planes = Vec::with_capacity(4 * (self.settled.rgb.len() + self.pixels()));
        for v in &self.settled.rgb {
            planes.extend_from_slice(&v.to_le_bytes());
        }
        if let Some(d) = &self.settled.depth {
            for v in d {
                planes.extend_from_slice(&v.to_le_bytes());
            }
        }
        let mut out = Vec::with_capacity(HEADER + planes.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&self.width.to_le_bytes());
        out.extend_from_slice(&self.height.to_le_bytes());
        out.extend_from_slice(&u32::from(self.settled.depth.is_some()).to_le_bytes());
        out.extend_from_slice(&adler32(&planes).to_le_bytes());
        out.extend_from_slice(&planes);
        out
    }

    pub fn from_bytes(b: &[u8]) -> Result<Reference, ReferenceError> {
        if b.len() < HEADER || &b[..8] != MAGIC {
            return Err(ReferenceError::Magic);
        }
        let word = |o: usize| u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
        let (width, height, flags, sum) = (word(8), word(12), word(16), word(20));
        let n = width as usize * height as usize;
        if n == 0 || flags > 1 {
            return Err(ReferenceError::Length(format!(
                "header: {width}x{height}, flags {flags}"
            )));
        }
        let planes = &b[HEADER..];
        let want = 4 * n * (3 + flags as usize);
        if planes.len() != want {
            return Err(ReferenceError::Length(format!(
                "{} bytes of image data, {want} expected for {width}x{height}",
                planes.len()
            )));
        }
        if adler32(planes) != sum {
            return Err(ReferenceError::Checksum);
        }
        let floats = |s: &[u8]| -> Vec<f32> {
            s.chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect()
        };
        let rgb = floats(&planes[..12 * n]);
        let depth = (flags == 1).then(|| floats(&planes[12 * n..]));
        Ok(Reference {
            width,
            height,
            settled: Settled { rgb, depth },
        })
    }

    fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

impl FrontEnd {
    /// Whether the front end has a reference (it takes one at the first settled image).
    pub fn reference_taken(&self) -> bool {
        self.reference.is_some()
    }

    /// The settled image the next change will be measured against; None before the
    /// scene first settled.
    pub fn reference(&self) -> Option<Reference> {
        self.reference.as_ref().map(|s| Reference {
            width: self.camera.width,
            height: self.camera.height,
            settled: s.clone(),
        })
    }

    /// Starts from a reference kept from before (instead of taking the first settled
    /// image as one), so that what changed since it is seen as added.
    pub fn set_reference(&mut self, r: Reference) -> Result<(), ReferenceError> {
        if (r.width, r.height) != (self.camera.width, self.camera.height) {
            return Err(ReferenceError::Size(
                r.width,
                r.height,
                self.camera.width,
                self.camera.height,
            ));
        }
        self.reference = Some(r.settled);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(depth: bool) -> Reference {
        let (w, h) = (4u32, 3u32);
        let n = (w * h) as usize;
        Reference {
            width: w,
            height: h,
            settled: Settled {
                rgb: (0..3 * n).map(|i| i as f32 * 1.25).collect(),
                depth: depth.then(|| (0..n).map(|i| 500.0 + i as f32 / 3.0).collect()),
            },
        }
    }

    #[test]
    fn round_trips_with_and_without_depth() {
        for d in [false, true] {
            let r = sample(d);
            assert_eq!(Reference::from_bytes(&r.to_bytes()).unwrap(), r);
        }
    }

    #[test]
    fn damaged_files_are_refused() {
        let b = sample(true).to_bytes();
        assert_eq!(Reference::from_bytes(&b[..7]), Err(ReferenceError::Magic));
        assert!(matches!(
            Reference::from_bytes(&b[..b.len() - 4]),
            Err(ReferenceError::Length(_))
        ));
        let mut flipped = b.clone();
        let last = flipped.len() - 1;
        flipped[last] ^= 0x40;
        assert_eq!(
            Reference::from_bytes(&flipped),
            Err(ReferenceError::Checksum)
        );
        let mut wrong = b;
        wrong[0] = b'X';
        assert_eq!(Reference::from_bytes(&wrong), Err(ReferenceError::Magic));
    }
}
