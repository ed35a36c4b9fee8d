//! Development aid: one AG solve of a random assembly, for profiling
//! (usage: profile_random N SEED [REPS]); the compatibility cache is warmed by a first solve,
//! as the bench does, and the next REPS (default 1) are timed.
use teachcell::catalog::parse_catalog;
use teachcell::eval::{noise::observe, tasks::random_assembly};
use teachcell::graph::CompatCache;
use teachcell::infer::{run, Method, Options, Prior, Problem};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let (n, seed): (usize, u64) = (a[1].parse().unwrap(), a[2].parse().unwrap());
    let cat = parse_catalog(
        &std::fs::read_to_string("config/parts.toml").unwrap(),
        "parts",
    )
    .unwrap();
    let s = observe(&random_assembly(&cat, n, n as u64).unwrap(), 2.0, 2.0, seed);
    let p = Problem::new(&cat, &s);
    let mut cache = CompatCache::new();
    let _ = run(
        &p,
        Method::Ag(Prior::ExactPair),
        &Options::default(),
        &mut cache,
    );
    let reps: usize = a.get(3).map_or(1, |r| r.parse().unwrap());
    for _ in 0..reps {
        let t = std::time::Instant::now();
        let o = run(
            &p,
            Method::Ag(Prior::ExactPair),
            &Options::default(),
            &mut cache,
        );
        println!(
            "{} ms, {} relations, {} candidates, converged {}",
            t.elapsed().as_millis(),
            o.relations.len(),
            o.candidates,
            o.converged
        );
    }
}
