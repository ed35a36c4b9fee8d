mod common;
use teachcell::eval::{noise::observe, paper::truth_relations};
use teachcell::graph::CompatCache;
use teachcell::infer::{run, Method, Options, Prior, Problem};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let ti: usize = args[1].parse().unwrap();
    let lvl: f64 = args[2].parse().unwrap();
    let seed: u64 = args[3].parse().unwrap();
    // KIT2=1: the second kit's catalogue and tasks (`eval kit2`) instead.
    let (cat, tasks) = common::kit();
    let s = observe(&tasks[ti].scene, lvl, lvl, seed);
    let p = Problem::new(&cat, &s);
    let truth = truth_relations(&p, &s);
    let name = |c: &teachcell::graph::Candidate| common::candidate_name(&p, &s, c);
    let mut cache = CompatCache::new();
    for m in [Method::Ag(Prior::ExactPair), Method::Rdv] {
        let o = run(&p, m, &Options::default(), &mut cache);
        println!(
            "== {:?} converged {} iters {} warnings {:?}",
            m, o.converged, o.iterations, o.warnings
        );
        for c in &truth {
            if !o.relations.contains(c) {
                println!("  MISSED {}", name(c));
            } else if std::env::var("ALL").is_ok() {
                println!("  found  {}", name(c));
            }
        }
        for c in &o.relations {
            if !truth.contains(c) {
                println!("  FALSE  {}", name(c));
            }
        }
        for (i, sp) in s.parts.iter().enumerate() {
            let t = sp.truth.unwrap_or(sp.world_from_part).translation.vector;
            let d = o.poses[i].translation.vector - t;
            let z = p.obs[i].translation.vector - t;
            println!(
                "  {:10} error [{:6.2} {:6.2} {:6.2}]  observed [{:6.2} {:6.2} {:6.2}]",
                sp.id, d.x, d.y, d.z, z.x, z.y, z.z
            );
        }
    }
}
