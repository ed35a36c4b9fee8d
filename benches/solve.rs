//! Solve-time benchmark (`cargo bench --bench solve`): one full AG solve on each of the 8
//! evaluation tasks and on random assemblies of 20, 50 and 100 parts, and the incremental
//! case. Medians over repeated runs on one core, and the slowest run; the figures go to
//! docs/results.md.
//!
//! `cargo bench --bench solve -- quick` runs fewer repetitions.

use std::time::Instant;
use teachcell::catalog::parse_catalog;
use teachcell::eval::metrics::{f_measure, median};
use teachcell::eval::noise::observe;
use teachcell::eval::paper::truth_relations;
use teachcell::eval::tasks::{paper_tasks, random_assembly};
use teachcell::graph::CompatCache;
use teachcell::infer::{run, Incremental, Method, Options, Prior, Problem};
use teachcell::scene::Scene;

/// Median and slowest solve, mean F, and how many solves did not converge.
fn time_solve(
    cat: &teachcell::catalog::Catalog,
    scenes: &[Scene],
    reps: usize,
) -> (f64, f64, f64, usize) {
    let mut times = Vec::new();
    let mut fs = Vec::new();
    let mut cache = CompatCache::new();
    let mut nc = 0;
    for s in scenes {
        let p = Problem::new(cat, s);
        // Warm the compatibility cache once: it is kept for the life of the daemon.
        let _ = run(
            &p,
            Method::Ag(Prior::ExactPair),
            &Options::default(),
            &mut cache,
        );
        for _ in 0..reps {
            let t = Instant::now();
            let o = run(
                &p,
                Method::Ag(Prior::ExactPair),
                &Options::default(),
                &mut cache,
            );
            times.push(t.elapsed().as_secs_f64() * 1e3);
            fs.push(f_measure(&o.relations, &truth_relations(&p, s)).0);
            nc += usize::from(!o.converged);
        }
    }
    let slowest = times.iter().copied().fold(0.0, f64::max);
    (
        median(&mut times),
        slowest,
        fs.iter().sum::<f64>() / fs.len() as f64,
        nc,
    )
}

/// One part added to a solved 50-part scene: the warm-started CEM update (the refinement,
/// run on demand, is timed apart).
fn incremental(cat: &teachcell::catalog::Catalog, quick: bool) {
    let (mut update, mut finish) = (Vec::new(), Vec::new());
    for seed in 0..if quick { 2 } else { 5 } {
        let truth = random_assembly(cat, 51, 100 + seed).unwrap();
        let s = observe(&truth, 2.0, 2.0, 200 + seed);
        let (first, last) = s.parts.split_at(s.parts.len() - 1);
        let mut inc = Incremental::new(
            cat,
            Scene {
                parts: first.to_vec(),
            },
            Prior::ExactPair,
            Options::default(),
        );
        let t = Instant::now();
        inc.add(last[0].clone());
        update.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let _ = inc.outcome();
        finish.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let slowest = update.iter().copied().fold(0.0, f64::max);
    println!(
        "{:<18} {:>6} {:>12.2} {:>10.2}   (refinement on demand: {:.2} ms)",
        "add_to_50",
        1,
        median(&mut update),
        slowest,
        median(&mut finish)
    );
}

fn main() {
    let quick = std::env::args().any(|a| a == "quick");
    let reps = if quick { 1 } else { 5 };
    let cat = parse_catalog(include_str!("../config/parts.toml"), "config/parts.toml").unwrap();
    println!(
        "{:<18} {:>6} {:>12} {:>10} {:>8} {:>14}",
        "scene", "parts", "median ms", "max ms", "F", "not converged"
    );
    for (i, t) in paper_tasks(&cat).unwrap().iter().enumerate() {
        let scenes: Vec<Scene> = (0..5)
            .map(|k| observe(&t.scene, 2.0, 2.0, 50 + 10 * i as u64 + k))
            .collect();
        let n = t.scene.parts.iter().filter(|p| !p.fixed).count();
        let (ms, max, f, nc) = time_solve(&cat, &scenes, reps);
        println!(
            "{:<18} {:>6} {:>12.2} {:>10.2} {:>8.3} {:>14}",
            t.name, n, ms, max, f, nc
        );
    }
    incremental(&cat, quick);
    for n in [20usize, 50, 100] {
        let truth = random_assembly(&cat, n, n as u64).unwrap();
        let scenes: Vec<Scene> = (0..if quick { 1 } else { 3 })
            .map(|k| observe(&truth, 2.0, 2.0, 7 + k))
            .collect();
        let (ms, max, f, nc) = time_solve(&cat, &scenes, if quick { 1 } else { 3 });
        println!(
            "{:<18} {:>6} {:>12.2} {:>10.2} {:>8.3} {:>14}",
            format!("random_{n}"),
            n,
            ms,
            max,
            f,
            nc
        );
    }
}
