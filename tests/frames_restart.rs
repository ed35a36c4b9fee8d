//! A camera process that dies and comes back is picked up again: camsim is started as a
//! separate process, killed (SIGKILL: no cleanup of its own), and started again twice; the
//! one subscriber keeps receiving, counts the restarts, and the dead nodes' stale iceoryx2
//! resources are cleaned so the publisher slots (two by default) do not run out.

use std::process::{Child, Command};
use std::time::{Duration, Instant};
use teachcell::frames::FrameSubscriber;

fn camsim(camera: &str) -> Child {
    Command::new(env!("CARGO_BIN_EXE_teachcell"))
        .args([
            "camsim",
            "--scenario",
            "tests/data/scenarios/t2_cube_tower.toml",
            "--camera",
            camera,
            "--repeat",
        ])
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("start camsim")
}

/// Drains until `n` more frames arrived; 60 s bounds a broken transport, not the speed.
fn receive(sub: &mut FrameSubscriber, n: u64) {
    let want = sub.counters().received + n;
    let t0 = Instant::now();
    while sub.counters().received < want {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no frames: {:?}",
            sub.counters()
        );
        sub.wait_and_drain(Duration::from_millis(5), |f| assert_eq!(f.width(), 640))
            .unwrap();
    }
}

#[test]
fn a_killed_camera_is_picked_up_again_and_its_stale_resources_cleaned() {
    let camera = format!("restart_{}", std::process::id());
    let mut sub = FrameSubscriber::open(&camera).unwrap();
    for round in 0..3 {
        let mut child = camsim(&camera);
        receive(&mut sub, 5);
        child.kill().unwrap();
        child.wait().unwrap();
        assert_eq!(
            sub.counters().restarts,
            round,
            "restarts after round {round}"
        );
        // Let whatever was in flight arrive before the next publisher starts.
        let _ = sub.wait_and_drain(Duration::from_millis(5), |_| {});
        teachcell::frames::cleanup_dead_nodes();
    }
    let c = sub.counters();
    assert_eq!(c.dropped, 0);
    assert!(c.received >= 15);
}

#[test]
fn a_stepped_camera_waits_for_a_slow_subscriber_and_no_frame_is_lost() {
    // camsim renders a frame in a few milliseconds; this subscriber takes 15 ms over each.
    // Stepped across processes, the camera waits until each frame is taken, so the slow
    // side gets every frame of the demonstration: none lost, however the two are scheduled.
    let camera = format!("lockstep_{}", std::process::id());
    let scenario = "tests/data/scenarios/t2_cube_tower.toml";
    let frames = teachcell::camsim::CamSim::new(
        teachcell::camsim::Scenario::load(std::path::Path::new(scenario)).unwrap(),
        false,
    )
    .frames_per_pass();
    let mut sub = FrameSubscriber::open(&camera).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_teachcell"))
        .args([
            "camsim",
            "--stepped",
            "--scenario",
            scenario,
            "--camera",
            &camera,
        ])
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("start camsim");
    let t0 = Instant::now();
    let mut seqs = Vec::new();
    while (seqs.len() as u64) < frames {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "{} of {frames} frames: {:?}",
            seqs.len(),
            sub.counters()
        );
        sub.wait_and_drain(Duration::from_millis(5), |f| {
            seqs.push(f.header.seq);
            std::thread::sleep(Duration::from_millis(15));
        })
        .unwrap();
        if child.try_wait().unwrap().is_some() {
            // Whatever it sent before it ended is already here or in the buffer.
            sub.wait_and_drain(Duration::from_millis(5), |f| seqs.push(f.header.seq))
                .unwrap();
            break;
        }
    }
    let _ = child.wait();
    assert_eq!(sub.counters().lost, 0, "{:?}", sub.counters());
    assert_eq!(seqs, (0..frames).collect::<Vec<u64>>());
}
