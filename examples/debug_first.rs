//! Development aid: the first classification round of AG on one evaluation trial, with
//! every chosen relation that is not true (usage: debug_first TASK LEVEL SEED; KIT2=1 for
//! the second kit).
mod common;
use teachcell::eval::{noise::observe, paper::truth_relations};
use teachcell::graph::CompatCache;
use teachcell::infer::classify::{classify, Prior};
use teachcell::infer::gain::{gains, observation_noise};
use teachcell::infer::{Options, Problem};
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
    let opts = Options::default();
    let noise = observation_noise(&p);
    let graph = teachcell::graph::build(
        &cat,
        &s,
        &p.obs,
        &noise,
        opts.gate_k,
        &mut CompatCache::new(),
    );
    let on = vec![false; graph.candidates.len()];
    let g: Vec<f64> = gains(&p, &graph, &p.obs, &on, &on, &opts)
        .iter()
        .map(|g| g.decision)
        .collect();
    let next = classify(&graph, &g, Prior::ExactPair);
    let name = |c: &teachcell::graph::Candidate| common::candidate_name(&p, &s, c);
    for (k, c) in graph.candidates.iter().enumerate() {
        let t = truth.contains(c);
        if next[k] != t {
            println!(
                "{} gain {:.2} {}",
                if t { "MISSED" } else { "FALSE " },
                g[k],
                name(c)
            );
        }
    }
}
