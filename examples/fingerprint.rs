//! Development aid: a fingerprint of AG's results on the bench's scenes (the 8 tasks at
//! N2 and N4, random assemblies of 20, 50 and 100 parts), to check that a change meant to
//! be a pure speed-up leaves every result as it was (usage: fingerprint [quick]).
use teachcell::catalog::parse_catalog;
use teachcell::eval::metrics::f_measure;
use teachcell::eval::noise::observe;
use teachcell::eval::paper::truth_relations;
use teachcell::eval::tasks::{paper_tasks, random_assembly};
use teachcell::graph::CompatCache;
use teachcell::infer::{run, Method, Options, Prior, Problem};
use teachcell::scene::Scene;

fn show(cat: &teachcell::catalog::Catalog, name: &str, s: &Scene, cache: &mut CompatCache) {
    let p = Problem::new(cat, s);
    let t = std::time::Instant::now();
    let o = run(&p, Method::Ag(Prior::ExactPair), &Options::default(), cache);
    let ms = t.elapsed().as_secs_f64() * 1e3;
    let f = f_measure(&o.relations, &truth_relations(&p, s)).0;
    let sum: f64 = o
        .poses
        .iter()
        .map(|x| x.translation.vector.sum() + x.rotation.coords.sum())
        .sum();
    println!(
        "{name:<22} rel {:>5} F {f:.6} conv {} iters {:>2} poses {sum:.9} ({ms:.1} ms)",
        o.relations.len(),
        o.converged,
        o.iterations
    );
}

fn main() {
    let quick = std::env::args().any(|a| a == "quick");
    let cat = parse_catalog(include_str!("../config/parts.toml"), "config/parts.toml").unwrap();
    let mut cache = CompatCache::new();
    for (i, t) in paper_tasks(&cat).unwrap().iter().enumerate() {
        for level in [2.0, 4.0] {
            for k in 0..5 {
                let s = observe(&t.scene, level, level, 50 + 10 * i as u64 + k);
                show(&cat, &format!("{} N{level} {k}", t.name), &s, &mut cache);
            }
        }
    }
    let sizes: &[usize] = if quick { &[20, 50] } else { &[20, 50, 100] };
    for &n in sizes {
        let truth = random_assembly(&cat, n, n as u64).unwrap();
        for k in 0..3 {
            let s = observe(&truth, 2.0, 2.0, 7 + k);
            show(&cat, &format!("random_{n} {k}"), &s, &mut cache);
        }
    }
}
