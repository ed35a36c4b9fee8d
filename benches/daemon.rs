//! Daemon latency (`cargo bench --bench daemon [-- quick]`), p50 and p99 over every addition:
//! - from a settled frame to an updated graph, as in the daemon's camera thread and main
//!   loop: the vision front end's work on the frame at which the scene settles on a change
//!   (AOC, classification, pose), then the station's journal fsync and warm-started
//!   incremental update — over the 8 evaluation scenarios rendered by camsim, several noise
//!   seeds, with depth and from RGB alone;
//! - from an observed part to an updated graph inside the station alone, for demonstrations
//!   of 9 and of 50 parts (50-part assemblies are not rendered: the settled-frame figure for
//!   them is the vision's p99 plus this one's, a bound).

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use teachcell::camsim::{CamSim, Scenario};
use teachcell::catalog::parse_catalog;
use teachcell::daemon::journal::ObservedPart;
use teachcell::daemon::station::Station;
use teachcell::eval::noise::observe;
use teachcell::eval::tasks::{paper_tasks, random_assembly};
use teachcell::frames::validate;
use teachcell::plan::PoseRecord;
use teachcell::scene::Scene;
use teachcell::vision::classify::Classifier;
use teachcell::vision::report::{fixed_heights, fixed_parts};
use teachcell::vision::{FrontEnd, VisionConfig};

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let i = ((v.len() as f64 - 1.0) * p).round() as usize;
    v[i]
}

fn run_demo(
    cat: &Arc<teachcell::catalog::Catalog>,
    truth: &Scene,
    seed: u64,
    dir: &std::path::Path,
) -> Vec<f64> {
    let s = observe(truth, 2.0, 2.0, seed);
    let fixed: Vec<_> = s.parts.iter().filter(|p| p.fixed).cloned().collect();
    let _ = std::fs::remove_dir_all(dir);
    let mut st = Station::open(cat.clone(), fixed, dir, "bench").unwrap();
    let mut times = Vec::new();
    for p in s.parts.iter().filter(|p| !p.fixed) {
        let part = ObservedPart {
            id: p.id.clone(),
            type_name: p.type_name.clone(),
            observed: PoseRecord::from_pose(&p.world_from_part),
            sigma_t: 2.0,
            sigma_r: 2.0,
            reference: None,
        };
        let t = Instant::now();
        st.add(part).unwrap();
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times
}

/// One scenario through the front end into a station: per part the front end's time on
/// the frame that settled on it plus the station's add, and the vision's share alone.
fn run_scenario(
    path: &Path,
    seed: u64,
    depth: bool,
    classifier: &Classifier,
    dir: &Path,
) -> (Vec<f64>, Vec<f64>) {
    let mut sc = Scenario::load(path).expect("scenario");
    sc.noise.seed = seed;
    sc.depth = depth;
    let cat = Arc::new(sc.catalog.clone());
    let mut fe = FrontEnd::new(
        sc.camera.clone(),
        sc.catalog.clone(),
        classifier.clone(),
        fixed_heights(&sc.camera, &sc),
        fixed_parts(&sc),
        VisionConfig {
            use_depth: depth,
            ..Default::default()
        },
    );
    let _ = std::fs::remove_dir_all(dir);
    let mut st = Station::open(cat.clone(), fixed_parts(&sc), dir, "bench").unwrap();
    let mut sim = CamSim::new(sc, false);
    let mut buf = vec![0u8; sim.payload_len()];
    let (mut total, mut vision) = (Vec::new(), Vec::new());
    while sim.has_next() {
        let h = sim.render_next(&mut buf);
        let view = validate(&h, &buf).expect("camsim keeps the contract");
        let t = Instant::now();
        let Some(obs) = fe.feed(&view) else {
            continue;
        };
        let seen = t.elapsed().as_secs_f64() * 1e3;
        let (Some(ti), Some(pose)) = (obs.type_index, obs.world_from_part) else {
            continue;
        };
        let part = ObservedPart {
            id: String::new(),
            type_name: cat.types[ti].name.clone(),
            observed: PoseRecord::from_pose(&pose),
            sigma_t: obs.sigma_t,
            sigma_r: obs.sigma_r_deg,
            reference: None,
        };
        if st.add(part).is_ok() {
            total.push(t.elapsed().as_secs_f64() * 1e3);
            vision.push(seen);
        }
    }
    (total, vision)
}

fn main() {
    let quick = std::env::args().any(|a| a == "quick");
    let text = std::fs::read_to_string("config/classifier.json").expect("config/classifier.json");
    let classifier = Classifier::from_json(&text, "config/classifier.json").expect("classifier");
    let cat = Arc::new(parse_catalog(include_str!("../config/parts.toml"), "parts.toml").unwrap());
    let dir = std::env::temp_dir().join(format!("teachcell-bench-daemon-{}", std::process::id()));
    let dir_frames = dir.with_extension("frames");
    let mut scenarios: Vec<_> = std::fs::read_dir("tests/data/scenarios")
        .expect("tests/data/scenarios")
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('t'))
        })
        .collect();
    scenarios.sort();
    let mut vision_all = Vec::new();
    for depth in [true, false] {
        let (mut total, mut vision) = (Vec::new(), Vec::new());
        for seed in 1..=if quick { 1 } else { 3 } {
            for path in &scenarios {
                let (t, v) = run_scenario(path, seed, depth, &classifier, &dir_frames);
                total.extend(t);
                vision.extend(v);
            }
        }
        println!(
            "settled frame -> updated graph (vision + journal fsync + incremental update), {}, {} scenarios, ms",
            if depth { "rgb+depth" } else { "rgb" },
            scenarios.len()
        );
        println!(
            "  n = {:4}  p50 {:7.2}  p99 {:7.2}   (vision alone: p50 {:6.2}  p99 {:6.2})",
            total.len(),
            percentile(&mut total, 0.5),
            percentile(&mut total, 0.99),
            percentile(&mut vision.clone(), 0.5),
            percentile(&mut vision.clone(), 0.99)
        );
        vision_all.extend(vision);
    }
    let _ = std::fs::remove_dir_all(&dir_frames);

    let mut nine = Vec::new();
    let tasks = paper_tasks(&cat).unwrap();
    for seed in 0..if quick { 3 } else { 20 } {
        for t in &tasks {
            nine.extend(run_demo(&cat, &t.scene, seed, &dir));
        }
    }
    let mut fifty = Vec::new();
    for seed in 0..if quick { 1 } else { 5 } {
        let truth = random_assembly(&cat, 50, 300 + seed).unwrap();
        fifty.extend(run_demo(&cat, &truth, seed, &dir));
    }
    let _ = std::fs::remove_dir_all(&dir);
    println!("observed part -> updated graph (journal fsync + incremental update), ms");
    println!(
        "  8 tasks (2-9 parts): n = {:4}  p50 {:7.2}  p99 {:7.2}",
        nine.len(),
        percentile(&mut nine, 0.5),
        percentile(&mut nine, 0.99)
    );
    let fifty_p99 = percentile(&mut fifty, 0.99);
    println!(
        "  50-part assemblies:  n = {:4}  p50 {:7.2}  p99 {:7.2}",
        fifty.len(),
        percentile(&mut fifty, 0.5),
        fifty_p99
    );
    println!(
        "settled frame -> updated graph with 50 parts, bound: vision p99 {:.2} + station p99 {:.2} = {:.2} ms",
        percentile(&mut vision_all, 0.99),
        fifty_p99,
        percentile(&mut vision_all, 0.99) + fifty_p99
    );
}
