//! Development aid: the bench's solves of one evaluation task, repeated, for profiling
//! (usage: profile_task TASKIDX [REPS [SEED]]); TASKIDX 0 is t2, 7 is t9. The bench's five
//! observations (N2, seeds 50 + 10·TASKIDX + k) are each solved REPS times (default 20)
//! after one warming solve (only seed SEED's when given), and the median per solve is printed.
use teachcell::catalog::parse_catalog;
use teachcell::eval::{noise::observe, tasks::paper_tasks};
use teachcell::graph::CompatCache;
use teachcell::infer::{run, Method, Options, Prior, Problem};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let i: usize = a[1].parse().unwrap();
    let reps: usize = a.get(2).map_or(20, |r| r.parse().unwrap());
    let only: Option<u64> = a.get(3).map(|k| k.parse().unwrap());
    let cat = parse_catalog(
        &std::fs::read_to_string("config/parts.toml").unwrap(),
        "parts",
    )
    .unwrap();
    let task = &paper_tasks(&cat).unwrap()[i];
    let mut cache = CompatCache::new();
    for k in (0..5u64).filter(|k| only.is_none_or(|o| o == *k)) {
        let s = observe(&task.scene, 2.0, 2.0, 50 + 10 * i as u64 + k);
        let p = Problem::new(&cat, &s);
        let m = Method::Ag(Prior::ExactPair);
        let _ = run(&p, m, &Options::default(), &mut cache);
        let mut ms: Vec<f64> = (0..reps)
            .map(|_| {
                let t = std::time::Instant::now();
                let _ = run(&p, m, &Options::default(), &mut cache);
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        ms.sort_by(f64::total_cmp);
        println!("{} seed {k}: median {:.2} ms", task.name, ms[ms.len() / 2]);
    }
}
