//! The frames.md contract: header layout, bad frames dropped and counted, seq gaps and
//! restarts, and real iceoryx2 transport between threads with the subscriber started before
//! or after the publisher.

use proptest::prelude::*;
use std::mem::{align_of, offset_of, size_of};
use std::time::{Duration, Instant};
use teachcell::frames::{
    validate, FrameFault, FrameGate, FrameHeader, FramePublisher, FrameSubscriber,
};

#[test]
fn header_layout_is_the_contract() {
    assert_eq!(size_of::<FrameHeader>(), 48);
    assert_eq!(align_of::<FrameHeader>(), 8);
    let offsets = [
        offset_of!(FrameHeader, version),
        offset_of!(FrameHeader, format),
        offset_of!(FrameHeader, width),
        offset_of!(FrameHeader, height),
        offset_of!(FrameHeader, rgb_stride),
        offset_of!(FrameHeader, depth_stride),
        offset_of!(FrameHeader, seq),
        offset_of!(FrameHeader, stamp_ns),
        offset_of!(FrameHeader, camera_id),
        offset_of!(FrameHeader, reserved),
    ];
    assert_eq!(offsets, [0, 4, 8, 12, 16, 20, 24, 32, 40, 44]);
    use iceoryx2::prelude::ZeroCopySend;
    assert_eq!(
        unsafe { <FrameHeader as ZeroCopySend>::type_name() },
        "FrameHeader"
    );
}

fn good(seq: u64, depth: bool) -> (FrameHeader, Vec<u8>) {
    let h = FrameHeader::packed(4, 3, depth, seq, 1_000 + seq, 7);
    let len = h.payload_len().unwrap();
    (h, vec![0; len])
}

#[test]
fn padded_strides_and_unaligned_depth_are_read_right() {
    let mut h = FrameHeader::packed(2, 2, true, 0, 0, 1);
    h.rgb_stride = 7; // one byte of padding a row: the depth plane starts at an odd offset
    h.depth_stride = 5;
    let mut p = vec![0u8; 7 * 2 + 5 * 2];
    p[7 + 3] = 9; // R of pixel (1, 1)
    p[14 + 5 + 2..14 + 5 + 4].copy_from_slice(&700u16.to_le_bytes()); // depth of (1, 1)
    let v = validate(&h, &p).unwrap();
    assert_eq!(v.rgb_at(1, 1)[0], 9);
    assert_eq!(v.depth_at(1, 1), Some(700));
}

#[test]
fn bad_frames_are_dropped_counted_by_fault_and_the_next_good_one_passes() {
    let mut gate = FrameGate::new();
    let (h, p) = good(0, true);
    assert!(gate.admit(&h, &p, 0).is_some());
    let mut bad = Vec::new();
    let mut b = h;
    b.version = 2;
    bad.push((b, p.clone(), FrameFault::Version(2).index()));
    let mut b = h;
    b.format = 3;
    bad.push((b, p.clone(), FrameFault::Format(3).index()));
    let mut b = h;
    b.width = 0;
    bad.push((b, Vec::new(), 2));
    let mut b = h;
    b.rgb_stride = 11;
    bad.push((b, p.clone(), 3));
    let mut b = h;
    b.depth_stride = 7;
    bad.push((b, p.clone(), 4));
    let (mut b, _) = good(0, false);
    b.depth_stride = 8;
    bad.push((b, vec![0; 36 + 24], 5));
    bad.push((h, p[..p.len() - 1].to_vec(), 6));
    for (i, (b, p, fault)) in bad.iter().enumerate() {
        assert!(
            gate.admit(b, p, i as u64).is_none(),
            "bad frame {i} admitted"
        );
        assert_eq!(
            gate.counters.dropped_by_fault[*fault], 1,
            "fault of bad frame {i}"
        );
    }
    assert_eq!(gate.counters.dropped, bad.len() as u64);
    let (h1, p1) = good(1, true);
    assert!(gate.admit(&h1, &p1, 99).is_some());
    assert_eq!(gate.counters.received, 2);
    assert_eq!(gate.counters.lost, 0);
}

#[test]
fn seq_gaps_count_as_lost_and_a_seq_going_back_is_a_restart() {
    let mut gate = FrameGate::new();
    for seq in [0, 1, 2, 5, 6] {
        let (h, p) = good(seq, false);
        assert!(gate.admit(&h, &p, 0).is_some());
    }
    assert_eq!(gate.counters.lost, 2);
    assert_eq!(gate.counters.restarts, 0);
    for seq in [0, 1] {
        let (h, p) = good(seq, false);
        assert!(gate.admit(&h, &p, 0).is_some());
    }
    assert_eq!(gate.counters.restarts, 1);
    assert_eq!(gate.counters.lost, 2);
    assert_eq!(gate.counters.received, 7);
}

/// The warnings logged in this test binary (a frame gate logs through the `log` facade).
struct Captured(std::sync::Mutex<Vec<String>>);

impl log::Log for Captured {
    fn enabled(&self, m: &log::Metadata) -> bool {
        m.level() <= log::Level::Warn
    }
    fn log(&self, r: &log::Record) {
        if self.enabled(r.metadata()) {
            self.0.lock().unwrap().push(r.args().to_string());
        }
    }
    fn flush(&self) {}
}

static CAPTURED: Captured = Captured(std::sync::Mutex::new(Vec::new()));

#[test]
fn lost_frames_are_logged_not_only_counted() {
    if log::set_logger(&CAPTURED).is_ok() {
        log::set_max_level(log::LevelFilter::Warn);
    }
    let mut gate = FrameGate::new();
    // seq 7_000_001.. so that no other test's lines could be taken for these.
    for seq in [7_000_001, 7_000_002, 7_000_005] {
        let (h, p) = good(seq, false);
        assert!(gate.admit(&h, &p, 0).is_some());
    }
    let lines = CAPTURED.0.lock().unwrap().clone();
    let ours: Vec<_> = lines.iter().filter(|l| l.contains("7000003")).collect();
    assert_eq!(ours.len(), 1, "{lines:?}");
    assert!(
        ours[0].contains("frames seq 7000003..=7000004 lost (2 so far)"),
        "{}",
        ours[0]
    );
}

proptest! {
    #[test]
    fn no_header_or_payload_garbage_panics_the_validator(
        fields in proptest::array::uniform10(any::<u32>()),
        seq in any::<u64>(),
        len in 0usize..4096,
        small in any::<bool>(),
    ) {
        let mut h = FrameHeader {
            version: fields[0], format: fields[1], width: fields[2], height: fields[3],
            rgb_stride: fields[4], depth_stride: fields[5], seq, stamp_ns: fields[6] as u64,
            camera_id: fields[7], reserved: fields[8],
        };
        if small {
            // Near-valid headers reach the deeper checks.
            h.version = 1;
            h.format = 1 + fields[1] % 2;
            h.width %= 16;
            h.height %= 16;
            h.rgb_stride %= 64;
            h.depth_stride %= 48;
        }
        let payload = vec![0u8; len];
        let mut gate = FrameGate::new();
        if let Some(v) = gate.admit(&h, &payload, 0) {
            prop_assert_eq!(v.rgb.len(), h.rgb_stride as usize * h.height as usize);
            let last = (v.width() - 1, v.height() - 1);
            let _ = v.rgb_at(last.0, last.1);
            let _ = v.depth_at(last.0, last.1);
        } else {
            prop_assert_eq!(gate.counters.dropped, 1);
        }
    }
}

fn camera_name(tag: &str) -> String {
    format!("test_{}_{tag}", std::process::id())
}

fn publish_n(p: &FramePublisher, from: u64, n: u64) {
    for seq in from..from + n {
        let h = FrameHeader::packed(8, 4, true, seq, seq * 33_000_000, 3);
        let len = h.payload_len().unwrap();
        p.publish(len, |buf| {
            buf[0] = seq as u8;
            h
        })
        .unwrap();
    }
}

/// Drains until `want` good frames arrived or 20 s passed (a bound on a broken transport,
/// not a speed requirement).
fn drain_until(sub: &mut FrameSubscriber, want: u64, seen: &mut Vec<u64>) {
    let t0 = Instant::now();
    while sub.counters().received < want && t0.elapsed() < Duration::from_secs(20) {
        sub.wait_and_drain(Duration::from_millis(5), |f| {
            assert_eq!(f.rgb[0], f.header.seq as u8, "payload read from the sample");
            seen.push(f.header.seq);
        })
        .unwrap();
    }
}

#[test]
fn subscriber_started_before_the_publisher_gets_every_frame_and_a_restart() {
    let cam = camera_name("before");
    let mut sub = FrameSubscriber::open(&cam).unwrap();
    let cam2 = cam.clone();
    // Publishes one frame at a time, waiting for the subscriber's go between them so that
    // the subscriber's two-sample buffer never overflows, whatever the machine's speed.
    let (go_tx, go_rx) = std::sync::mpsc::channel::<()>();
    let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
    let publisher = std::thread::spawn(move || {
        let p = FramePublisher::open(&cam2, 8 * 4 * 5).unwrap();
        for seq in 0..10 {
            go_rx.recv().unwrap();
            publish_n(&p, seq, 1);
        }
        drop(p);
        // A new publisher node: seq starts from 0 again.
        let p = FramePublisher::open(&cam2, 8 * 4 * 5).unwrap();
        for seq in 0..3 {
            go_rx.recv().unwrap();
            publish_n(&p, seq, 1);
        }
        done_rx.recv().unwrap();
    });
    let mut seen = Vec::new();
    for k in 0..13 {
        go_tx.send(()).unwrap();
        drain_until(&mut sub, k + 1, &mut seen);
    }
    done_tx.send(()).unwrap();
    publisher.join().unwrap();
    assert_eq!(seen, vec![0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 0, 1, 2]);
    let c = sub.counters();
    assert_eq!((c.received, c.lost, c.restarts, c.dropped), (13, 0, 1, 0));
}

#[test]
fn subscriber_started_after_the_publisher_works_and_bad_frames_are_dropped() {
    let cam = camera_name("after");
    let p = FramePublisher::open(&cam, 8 * 4 * 5).unwrap();
    let mut sub = FrameSubscriber::open(&cam).unwrap();
    let mut seen = Vec::new();
    publish_n(&p, 0, 1);
    drain_until(&mut sub, 1, &mut seen);
    // A frame whose payload is shorter than its header promises.
    let bad = FrameHeader::packed(8, 4, true, 1, 0, 3);
    p.publish(10, |_| bad).unwrap();
    publish_n(&p, 2, 1);
    drain_until(&mut sub, 2, &mut seen);
    let c = sub.counters();
    assert_eq!(seen, vec![0, 2]);
    assert_eq!(c.dropped, 1);
    assert_eq!(
        c.dropped_by_fault[FrameFault::PayloadLen {
            expected: 0,
            actual: 0
        }
        .index()],
        1
    );
    // The dropped frame is counted once, as dropped, not again as lost.
    assert_eq!(c.lost, 0);
}
