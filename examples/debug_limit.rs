//! Development aid: compare AG's refined poses with the limit's (eq. 10 with the true
//! relations) on one evaluation trial (usage: debug_limit TASK LEVEL SEED).
use teachcell::catalog::parse_catalog;
use teachcell::eval::{noise::observe, paper::truth_relations, tasks::paper_tasks};
use teachcell::graph::CompatCache;
use teachcell::infer::{refine, run, spanning, Method, Options, Prior, Problem};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let (ti, lvl, seed): (usize, f64, u64) = (
        a[1].parse().unwrap(),
        a[2].parse().unwrap(),
        a[3].parse().unwrap(),
    );
    let cat = parse_catalog(
        &std::fs::read_to_string("config/parts.toml").unwrap(),
        "parts",
    )
    .unwrap();
    let s = observe(&paper_tasks(&cat).unwrap()[ti].scene, lvl, lvl, seed);
    let p = Problem::new(&cat, &s);
    let truth = truth_relations(&p, &s);
    let o = run(
        &p,
        Method::Ag(Prior::ExactPair),
        &Options::default(),
        &mut CompatCache::new(),
    );
    let l = refine(&p, &p.obs, &spanning(&p, &truth), 30);
    println!(
        "obs cost: AG {:.4} limit {:.4} (limit converged {} iters {})",
        p.obs_cost(&o.poses),
        p.obs_cost(&l.poses),
        l.converged,
        l.iterations
    );
    let (ea, ra) = teachcell::eval::metrics::pose_errors(&s, &o.poses);
    let (el, rl) = teachcell::eval::metrics::pose_errors(&s, &l.poses);
    println!("err_trans AG {ea:.3} limit {el:.3}; err_rot AG {ra:.4} limit {rl:.4}");
    for (i, part) in s.parts.iter().enumerate() {
        let t = part.truth.unwrap();
        let ea = (o.poses[i].translation.vector - t.translation.vector).norm();
        let el = (l.poses[i].translation.vector - t.translation.vector).norm();
        println!("{:>10}: AG {:.3} mm limit {:.3} mm", part.id, ea, el);
    }
}
