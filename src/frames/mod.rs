//! The camera frame contract of `frames.md` (version 1): the 48-byte `FrameHeader`, the
//! validation of a header against its payload, and the per-publisher sequence bookkeeping
//! (lost frames, restarts). Pure; the iceoryx2 edge is `transport`, the camera model the
//! cell configuration embeds is `camera`.

pub mod camera;
mod transport;

pub use camera::CameraModel;
pub use transport::{
    cleanup_dead_nodes, service_name, FramePublisher, FrameSubscriber, TransportError,
};

use iceoryx2::prelude::ZeroCopySend;

/// `version` of every frame of this contract.
pub const FRAME_VERSION: u32 = 1;
/// `format`: RGB8 only.
pub const FORMAT_RGB8: u32 = 1;
/// `format`: RGB8 plane followed by a u16 depth plane (mm, little-endian).
pub const FORMAT_RGB8_DEPTH16: u32 = 2;

/// The user header of every frame sample (frames.md, C layout, 48 bytes, alignment 8).
/// The iceoryx2 type name is `FrameHeader` so that publishers written elsewhere match.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("FrameHeader")]
#[repr(C)]
pub struct FrameHeader {
    pub version: u32,
    pub format: u32,
    pub width: u32,
    pub height: u32,
    pub rgb_stride: u32,
    pub depth_stride: u32,
    pub seq: u64,
    pub stamp_ns: u64,
    pub camera_id: u32,
    pub reserved: u32,
}

const _: () = assert!(std::mem::size_of::<FrameHeader>() == 48);
const _: () = assert!(std::mem::align_of::<FrameHeader>() == 8);

impl FrameHeader {
    /// A header for a tightly packed frame (strides = 3·width, 2·width).
    pub fn packed(
        width: u32,
        height: u32,
        depth: bool,
        seq: u64,
        stamp_ns: u64,
        camera_id: u32,
    ) -> Self {
        FrameHeader {
            version: FRAME_VERSION,
            format: if depth {
                FORMAT_RGB8_DEPTH16
            } else {
                FORMAT_RGB8
            },
            width,
            height,
            rgb_stride: 3 * width,
            depth_stride: if depth { 2 * width } else { 0 },
            seq,
            stamp_ns,
            camera_id,
            reserved: 0,
        }
    }

    /// The payload length this header promises, or None when it overflows.
    pub fn payload_len(&self) -> Option<usize> {
        let rgb = (self.rgb_stride as u64).checked_mul(self.height as u64)?;
        let depth = (self.depth_stride as u64).checked_mul(self.height as u64)?;
        usize::try_from(rgb.checked_add(depth)?).ok()
    }
}

/// Why a frame breaks the contract; each is counted and logged by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameFault {
    #[error("unknown version {0} (expected 1)")]
    Version(u32),
    #[error("unknown format {0} (expected 1 or 2)")]
    Format(u32),
    #[error("zero width or height ({width} x {height})")]
    ZeroSize { width: u32, height: u32 },
    #[error("rgb_stride {stride} < 3 * width {width}")]
    RgbStride { stride: u32, width: u32 },
    #[error("depth_stride {stride} < 2 * width {width} for format 2")]
    DepthStride { stride: u32, width: u32 },
    #[error("depth_stride {0} not 0 for format 1")]
    DepthStrideNotZero(u32),
    #[error("payload of {actual} bytes, header promises {expected}")]
    PayloadLen { expected: u64, actual: usize },
}

impl FrameFault {
    /// Index into the per-fault counters.
    pub fn index(&self) -> usize {
        match self {
            FrameFault::Version(_) => 0,
            FrameFault::Format(_) => 1,
            FrameFault::ZeroSize { .. } => 2,
            FrameFault::RgbStride { .. } => 3,
            FrameFault::DepthStride { .. } => 4,
            FrameFault::DepthStrideNotZero(_) => 5,
            FrameFault::PayloadLen { .. } => 6,
        }
    }
    pub const COUNT: usize = 7;
}

/// A frame that keeps the contract, borrowing its planes from the payload (no copy).
#[derive(Debug, Clone, Copy)]
pub struct FrameView<'a> {
    pub header: FrameHeader,
    /// `rgb_stride * height` bytes.
    pub rgb: &'a [u8],
    /// `depth_stride * height` bytes when format = 2.
    pub depth: Option<&'a [u8]>,
}

impl FrameView<'_> {
    pub fn width(&self) -> usize {
        self.header.width as usize
    }
    pub fn height(&self) -> usize {
        self.header.height as usize
    }
    /// RGB of pixel (u, v).
    #[inline]
    pub fn rgb_at(&self, u: usize, v: usize) -> [u8; 3] {
        let i = v * self.header.rgb_stride as usize + 3 * u;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
    /// Depth of pixel (u, v) in mm, 0 = no reading; read byte-wise since the plane may be
    /// unaligned.
    #[inline]
    pub fn depth_at(&self, u: usize, v: usize) -> Option<u16> {
        let d = self.depth?;
        let i = v * self.header.depth_stride as usize + 2 * u;
        Some(u16::from_le_bytes([d[i], d[i + 1]]))
    }
}

/// Checks a header against its payload (frames.md "What a subscriber does with a bad frame").
pub fn validate<'a>(header: &FrameHeader, payload: &'a [u8]) -> Result<FrameView<'a>, FrameFault> {
    if header.version != FRAME_VERSION {
        return Err(FrameFault::Version(header.version));
    }
    if header.format != FORMAT_RGB8 && header.format != FORMAT_RGB8_DEPTH16 {
        return Err(FrameFault::Format(header.format));
    }
    if header.width == 0 || header.height == 0 {
        return Err(FrameFault::ZeroSize {
            width: header.width,
            height: header.height,
        });
    }
    if (header.rgb_stride as u64) < 3 * header.width as u64 {
        return Err(FrameFault::RgbStride {
            stride: header.rgb_stride,
            width: header.width,
        });
    }
    if header.format == FORMAT_RGB8_DEPTH16
        && (header.depth_stride as u64) < 2 * header.width as u64
    {
        return Err(FrameFault::DepthStride {
            stride: header.depth_stride,
            width: header.width,
        });
    }
    if header.format == FORMAT_RGB8 && header.depth_stride != 0 {
        return Err(FrameFault::DepthStrideNotZero(header.depth_stride));
    }
    let expected = header.rgb_stride as u64 * header.height as u64
        + header.depth_stride as u64 * header.height as u64;
    if expected != payload.len() as u64 {
        return Err(FrameFault::PayloadLen {
            expected,
            actual: payload.len(),
        });
    }
    let rgb_len = header.rgb_stride as usize * header.height as usize;
    let (rgb, rest) = payload.split_at(rgb_len);
    Ok(FrameView {
        header: *header,
        rgb,
        depth: (header.format == FORMAT_RGB8_DEPTH16).then_some(rest),
    })
}

/// What the subscriber has seen so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameCounters {
    /// Frames that kept the contract and were handed on.
    pub received: u64,
    /// Frames dropped for breaking the contract.
    pub dropped: u64,
    /// Per fault kind (`FrameFault::index`).
    pub dropped_by_fault: [u64; FrameFault::COUNT],
    /// Frames missing from gaps in `seq`.
    pub lost: u64,
    /// Times `seq` went back (the publisher restarted).
    pub restarts: u64,
}

/// Sequence bookkeeping and fault counting, independent of the transport so tests can feed
/// it headers directly.
#[derive(Debug, Default)]
pub struct FrameGate {
    pub counters: FrameCounters,
    last_seq: Option<u64>,
    log: RateLimitedLog,
    /// Gaps apart from faults, so that a run of one does not hold back lines of the other.
    gap_log: RateLimitedLog,
}

impl FrameGate {
    pub fn new() -> Self {
        Self::default()
    }

    /// Validates one frame and updates the counters; `Some` when it is to be processed.
    /// `now_ns` only paces the log.
    pub fn admit<'a>(
        &mut self,
        header: &FrameHeader,
        payload: &'a [u8],
        now_ns: u64,
    ) -> Option<FrameView<'a>> {
        match validate(header, payload) {
            Err(fault) => {
                self.counters.dropped += 1;
                self.counters.dropped_by_fault[fault.index()] += 1;
                // A dropped frame that follows on is counted once, as dropped, not again as
                // lost by the gap it would leave.
                if self
                    .last_seq
                    .is_some_and(|last| header.seq == last.wrapping_add(1))
                {
                    self.last_seq = Some(header.seq);
                }
                self.log.warn(now_ns, || {
                    format!("frame seq {} dropped: {fault}", header.seq)
                });
                None
            }
            Ok(view) => {
                match self.last_seq {
                    Some(last) if header.seq > last => {
                        let gap = header.seq - last - 1;
                        if gap > 0 {
                            // Said, not only counted: a subscriber that falls behind its
                            // camera sees a thinned demonstration, and the operator should
                            // know.
                            self.counters.lost = self.counters.lost.saturating_add(gap);
                            let lost = self.counters.lost;
                            self.gap_log.warn(now_ns, || {
                                format!(
                                    "frames seq {}..={} lost ({lost} so far): the camera \
                                     skipped them or this subscriber fell behind it",
                                    last + 1,
                                    header.seq - 1
                                )
                            });
                        }
                    }
                    Some(last) => {
                        // Equal or lower: the publisher started again from 0.
                        self.counters.restarts += 1;
                        self.counters.lost = self.counters.lost.saturating_add(header.seq);
                        self.log.warn(now_ns, || {
                            format!(
                                "frame seq went back from {last} to {}: publisher restarted",
                                header.seq
                            )
                        });
                    }
                    None => {}
                }
                self.last_seq = Some(header.seq);
                self.counters.received += 1;
                Some(view)
            }
        }
    }
}

/// At most one log line a second; the lines held back are counted into the next one.
#[derive(Debug, Default)]
struct RateLimitedLog {
    last_ns: Option<u64>,
    suppressed: u64,
}

impl RateLimitedLog {
    const INTERVAL_NS: u64 = 1_000_000_000;

    fn warn(&mut self, now_ns: u64, msg: impl FnOnce() -> String) {
        let due = match self.last_ns {
            None => true,
            Some(t) => now_ns.saturating_sub(t) >= Self::INTERVAL_NS || now_ns < t,
        };
        if due {
            if self.suppressed > 0 {
                log::warn!("{} ({} similar lines suppressed)", msg(), self.suppressed);
            } else {
                log::warn!("{}", msg());
            }
            self.last_ns = Some(now_ns);
            self.suppressed = 0;
        } else {
            self.suppressed += 1;
        }
    }
}
