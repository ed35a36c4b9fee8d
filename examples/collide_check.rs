//! Development aid: do AG's wrong answers show as solids sinking into each other at its
//! final poses? For every trial of `eval paper`, F and the pairs of parts (not joined by a
//! reported colinear relation) whose catalogue solids overlap by more than 0.5 mm.
//! Usage: collide_check [LEVEL] (0..3; all when omitted); KIT2=1 for the second kit.
mod common;
use teachcell::eval::metrics::score;
use teachcell::eval::paper::truth_relations;
use teachcell::geometry::Pose;
use teachcell::graph::{Candidate, CompatCache};
use teachcell::infer::{refine, run, spanning, Method, Options, Prior, Problem};

fn sinking(p: &Problem, x: &[Pose], rels: &[Candidate]) -> Vec<(usize, usize, f64)> {
    teachcell::infer::sinking(p, x, rels)
        .into_iter()
        .map(|s| (s.a, s.b, s.depth))
        .collect()
}

fn main() {
    let lv: Option<usize> = std::env::args().nth(1).map(|s| s.parse().unwrap());
    // KIT2=1: the second kit's catalogue and tasks (`eval kit2`) instead.
    let (cat, tasks) = common::kit();
    let ntrials = 5.0 * tasks.len() as f64;
    let mut cache = CompatCache::new();
    let (mut bad_hit, mut bad, mut good_hit, mut good) = (0, 0, 0, 0);
    let mut fsum = [0.0f64; 4];
    let mut etsum = [0.0f64; 4];
    for common::Trial {
        task,
        li,
        seed,
        scene: s,
    } in common::trials(&tasks, lv)
    {
        let p = Problem::new(&cat, &s);
        let truth = truth_relations(&p, &s);
        let tx: Vec<Pose> = s
            .parts
            .iter()
            .map(|q| q.truth.unwrap_or(q.world_from_part))
            .collect();
        let mut t_sink = sinking(&p, &tx, &truth);
        for i in teachcell::infer::unsupported(&p, &tx, &truth) {
            t_sink.push((i, i, 0.0));
        }
        let opts = Options {
            solids: std::env::var("NOSOLIDS").is_err(),
            ..Options::default()
        };
        let o = run(&p, Method::Ag(Prior::ExactPair), &opts, &mut cache);
        let sc = score(&s, &o.poses, &o.relations, &truth);
        let mut sink = sinking(&p, &o.poses, &o.relations);
        for i in teachcell::infer::unsupported(&p, &o.poses, &o.relations) {
            sink.push((i, i, 0.0));
        }
        let names: Vec<String> = sink
            .iter()
            .map(|(a, b, d)| format!("{}-{} {:.1}", s.parts[*a].id, s.parts[*b].id, d))
            .collect();
        fsum[li] += sc.f / ntrials;
        etsum[li] += sc.err_trans / ntrials;
        if sc.f < 0.999 {
            bad += 1;
            bad_hit += usize::from(!sink.is_empty());
        } else {
            good += 1;
            good_hit += usize::from(!sink.is_empty());
        }
        // The observations' χ² at AG's answer and at eq. 10 with the true
        // relations: where AG's is lower, the observations alone prefer it.
        let limit = refine(&p, &p.obs, &spanning(&p, &truth), 50);
        let lsc = score(&s, &limit.poses, &truth, &truth);
        // The part whose squared translation error exceeds its error at the limit by
        // the most, and by how much (mm²): what keeps err_trans above the limit's.
        let (worst, worst_d2) = (0..s.parts.len())
            .map(|i| {
                let t = s.parts[i].truth.unwrap_or(s.parts[i].world_from_part);
                let d = |x: &Pose| (x.translation.vector - t.translation.vector).norm_squared();
                (i, d(&o.poses[i]) - d(&limit.poses[i]))
            })
            .fold((0, f64::MIN), |a, b| if b.1 > a.1 { b } else { a });
        println!(
                    "{} N{} seed {seed}: F {:.3} et {:.2} (limit {:.2}; most {} {:+.1}) er {:.3} (limit {:.3}) chi2 ag {:.1} truth {:.1} truth-sinks {} sinks [{}]",
                    task.name,
                    li + 1,
                    sc.f,
                    sc.err_trans,
                    lsc.err_trans,
                    s.parts[worst].id,
                    worst_d2,
                    sc.err_rot,
                    lsc.err_rot,
                    p.obs_cost(&o.poses),
                    p.obs_cost(&limit.poses),
                    t_sink.len(),
                    names.join(", ")
                );
    }
    println!("mean F {:.4?} mean err_trans {:.3?}", fsum, etsum);
    println!("wrong trials with a sink: {bad_hit} of {bad}; right trials with a sink: {good_hit} of {good}");
}
