//! Development aid: is a wrong answer of AG a fault of the search or of the model? For
//! every trial of `eval paper` (`KIT2=1`: `eval kit2`) that AG gets wrong, the objective
//! CEM climbs — the chosen relations' decisions (their observation cost as linearised put
//! back) less half the observations' χ², each at its own refined poses — for AG's answer
//! and for the true relations at the limit's poses. Where the truth scores higher, a better
//! search could find it; where AG's answer does, the model itself prefers it.
//! Usage: score_check [LEVEL] (0..3; all when omitted).
mod common;
use teachcell::eval::metrics::score;
use teachcell::eval::paper::truth_relations;
use teachcell::geometry::Pose;
use teachcell::graph::{Candidate, CompatCache, Graph};
use teachcell::infer::gain::{gains, observation_noise};
use teachcell::infer::{refine, run, spanning, Method, Options, Prior, Problem};

fn objective(
    p: &Problem,
    graph: &Graph,
    x: &[Pose],
    rels: &[Candidate],
    opts: &Options,
) -> (f64, usize) {
    let on: Vec<bool> = graph.candidates.iter().map(|c| rels.contains(c)).collect();
    let none = vec![false; on.len()];
    let g = gains(p, graph, x, &on, &none, opts);
    let sum: f64 = (0..on.len())
        .filter(|&k| on[k])
        .map(|k| g[k].decision + g[k].linear_cost.unwrap_or(0.0))
        .sum();
    (
        sum - 0.5 * p.obs_cost(x),
        rels.iter()
            .filter(|c| !graph.candidates.contains(c))
            .count(),
    )
}

fn main() {
    let lv: Option<usize> = std::env::args().nth(1).map(|s| s.parse().unwrap());
    // KIT2=1: the second kit's catalogue and tasks (`eval kit2`) instead.
    let (cat, tasks) = common::kit();
    let opts = Options::default();
    let mut cache = CompatCache::new();
    let (mut search, mut model) = (0, 0);
    for common::Trial {
        task,
        li,
        seed,
        scene: s,
    } in common::trials(&tasks, lv)
    {
        let p = Problem::new(&cat, &s);
        let truth = truth_relations(&p, &s);
        let o = run(&p, Method::Ag(Prior::ExactPair), &opts, &mut cache);
        let sc = score(&s, &o.poses, &o.relations, &truth);
        if sc.f >= 0.999 {
            continue;
        }
        let noise = observation_noise(&p);
        let graph = teachcell::graph::build(&cat, &s, &p.obs, &noise, opts.gate_k, &mut cache);
        let limit = refine(&p, &p.obs, &spanning(&p, &truth), 50);
        let (ja, ma) = objective(&p, &graph, &o.poses, &o.relations, &opts);
        let (jt, mt) = objective(&p, &graph, &limit.poses, &truth, &opts);
        let verdict = if jt > ja {
            search += 1;
            "SEARCH"
        } else {
            model += 1;
            "model"
        };
        println!(
                    "{} N{} seed {seed}: F {:.3} et {:.2}  J ag {ja:.2} truth {jt:.2}  {verdict}  (not candidates: ag {ma}, truth {mt})",
                    task.name, li + 1, sc.f, sc.err_trans
                );
    }
    println!("wrong trials the truth scores higher on (search): {search}; AG's answer higher (model): {model}");
}
