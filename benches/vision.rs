//! Per-frame cost of the vision front end at 640×480 on one core, and camsim's render cost:
//! medians over many frames of the t9 scenario (RGB and RGB + depth).
//! Times are the thread's CPU time, the cost on one core: on a shared machine wall time
//! counts the other processes' turns too.
//! Run: `cargo bench --bench vision`.

use std::path::Path;
use teachcell::camsim::{CamSim, Scenario};
use teachcell::frames::validate;
use teachcell::vision::classify::Classifier;
use teachcell::vision::report::{fixed_heights, fixed_parts, median};
use teachcell::vision::{FrontEnd, VisionConfig};

/// CPU time of this thread, ms.
fn thread_cpu_ms() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 * 1e3 + ts.tv_nsec as f64 * 1e-6
}

fn main() {
    let text = std::fs::read_to_string("config/classifier.json").expect("config/classifier.json");
    let classifier = Classifier::from_json(&text, "config/classifier.json").expect("classifier");
    for depth in [false, true] {
        let mut sc =
            Scenario::load(Path::new("tests/data/scenarios/t9_workshop.toml")).expect("scenario");
        sc.depth = depth;
        let config = VisionConfig {
            use_depth: depth,
            ..Default::default()
        };
        let mut fe = FrontEnd::new(
            sc.camera.clone(),
            sc.catalog.clone(),
            classifier.clone(),
            fixed_heights(&sc.camera, &sc),
            fixed_parts(&sc),
            config,
        );
        let mut sim = CamSim::new(sc, false);
        let mut buf = vec![0u8; sim.payload_len()];
        let (mut render, mut unchanged, mut any, mut change) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        while sim.has_next() {
            let t0 = thread_cpu_ms();
            let h = sim.render_next(&mut buf);
            render.push(thread_cpu_ms() - t0);
            let view = validate(&h, &buf).expect("camsim keeps the contract");
            let was = fe.is_settled();
            // The frame that settles on a change is timed again on copies of the state, so
            // its median rests on more than one run.
            let before = fe.clone();
            let t0 = thread_cpu_ms();
            let obs = fe.feed(&view);
            let ms = thread_cpu_ms() - t0;
            if obs.is_some() {
                for _ in 0..9 {
                    let mut again = before.clone();
                    let t0 = thread_cpu_ms();
                    again.feed(&view);
                    change.push(thread_cpu_ms() - t0);
                }
                change.push(ms);
            } else {
                any.push(ms);
                if was && fe.is_settled() {
                    unchanged.push(ms);
                }
            }
        }
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        println!(
            "{}: camsim render median {:.2} ms (max {:.2}, {} frames); vision feed: settled unchanged median {:.3} ms ({} frames), \
             any frame without a change median {:.3} ms (max {:.2}), settled change median {:.2} ms (max {:.2}, {} timings)",
            if depth { "rgb+depth" } else { "rgb" },
            median(&render),
            max(&render),
            render.len(),
            median(&unchanged),
            unchanged.len(),
            median(&any),
            max(&any),
            median(&change),
            max(&change),
            change.len()
        );
    }
}
