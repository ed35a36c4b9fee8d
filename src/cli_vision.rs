//! The camsim, vision and frames commands of the CLI (edge code: files, clock, printing).

use super::{load_scenario, read, BadInput};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use teachcell::camsim::{publish, CamSim};
use teachcell::frames::FrameSubscriber;
use teachcell::vision::classify::Classifier;
use teachcell::vision::report::{format_report, format_summary, run_thinned};
use teachcell::vision::VisionConfig;

pub fn camsim(
    path: &Path,
    fps: Option<f64>,
    camera: &str,
    stepped: bool,
    (repeat, hold): (bool, bool),
    frames: Option<u64>,
) -> anyhow::Result<()> {
    let mut sc = load_scenario(path)?;
    if let Some(f) = fps {
        if !(f.is_finite() && f > 0.0 && f <= 1000.0) {
            return Err(BadInput(format!("--fps: must be in (0, 1000], got {f}")).into());
        }
        sc.fps = f;
    }
    let mut sim = CamSim::new(sc, repeat);
    sim.set_hold(hold);
    let report = publish(sim, camera, stepped, frames, &|| false)?;
    eprintln!(
        "teachcell camsim: {} frames published, {} late, median render+send {:.2} ms",
        report.frames, report.late, report.median_render_ms
    );
    Ok(())
}

pub fn vision(
    paths: &[PathBuf],
    depth: bool,
    classifier: &Path,
    quiet: bool,
    keep_every: u64,
) -> anyhow::Result<()> {
    if paths.is_empty() {
        return Err(BadInput("--scenario: give at least one scenario file".into()).into());
    }
    if keep_every == 0 {
        return Err(
            BadInput("--keep-every: must be 1 or more (1 shows every frame)".into()).into(),
        );
    }
    let text = read(classifier)?;
    let c = Classifier::from_json(&text, &classifier.display().to_string())
        .map_err(|e| BadInput(e.to_string()))?;
    let config = VisionConfig {
        use_depth: depth,
        ..Default::default()
    };
    let mut reports = Vec::new();
    for p in paths {
        let sc = load_scenario(p)?;
        if depth && !sc.depth {
            return Err(BadInput(format!(
                "{}: depth: --depth needs a scenario with depth = true",
                p.display()
            ))
            .into());
        }
        let r = run_thinned(sc, c.clone(), config, keep_every);
        if !quiet {
            print!("{}", format_report(&p.display().to_string(), &r));
        }
        reports.push(r);
    }
    print!("{}", format_summary(&reports));
    Ok(())
}

pub fn listen(camera: &str, seconds: f64) -> anyhow::Result<()> {
    let mut sub = FrameSubscriber::open(camera)?;
    let start = Instant::now();
    let mut last_print = Instant::now();
    let mut first_seq = None;
    let mut last_seq = 0;
    while start.elapsed().as_secs_f64() < seconds {
        sub.wait_and_drain(Duration::from_millis(5), |f| {
            first_seq.get_or_insert(f.header.seq);
            last_seq = f.header.seq;
        })?;
        if last_print.elapsed() >= Duration::from_secs(10) {
            eprintln!(
                "{:?} after {:.0} s",
                sub.counters(),
                start.elapsed().as_secs_f64()
            );
            last_print = Instant::now();
        }
    }
    let c = sub.counters();
    println!(
        "frames listen {camera}: {:.0} s, received {}, dropped {}, lost {}, restarts {}, seq {:?}..{}",
        seconds, c.received, c.dropped, c.lost, c.restarts, first_seq, last_seq
    );
    Ok(())
}
