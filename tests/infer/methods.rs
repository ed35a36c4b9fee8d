//! AG against the greedy baseline and against itself: where RDV's per-part choice goes
//! wrong and AG does not, AG's answers on the second kit, and parts added one at a time
//! ending where a solve of the whole scene does. The methods are compared here, on whole
//! tasks, rather than any one step of them.

use super::{kit, kit2};
use teachcell::catalog::Catalog;
use teachcell::eval::metrics::f_measure;
use teachcell::eval::noise::observe;
use teachcell::eval::paper::truth_relations;
use teachcell::eval::tasks::{kit2_tasks, paper_tasks};
use teachcell::graph::CompatCache;
use teachcell::infer::{run, Method, Options, Prior, Problem, EXACT_MM};
use teachcell::scene::Scene;

fn mean_f(
    cat: &Catalog,
    scene: &Scene,
    method: Method,
    level: f64,
    seeds: std::ops::Range<u64>,
) -> f64 {
    let mut cache = CompatCache::new();
    let n = seeds.end - seeds.start;
    seeds
        .map(|k| {
            let s = observe(scene, level, level, k);
            let p = Problem::new(cat, &s);
            let o = run(&p, method, &Options::default(), &mut cache);
            if o.converged {
                let worst = o
                    .relations
                    .iter()
                    .map(|c| p.relation_residual(c, &o.poses))
                    .fold(0.0, f64::max);
                assert!(
                    worst <= EXACT_MM,
                    "{method:?} reported a relation at {worst} mm"
                );
            }
            f_measure(&o.relations, &truth_relations(&p, &s)).0
        })
        .sum::<f64>()
        / n as f64
}

/// The washer trap: two 4 mm washers stacked on a stick under a screw head. At 2 mm noise
/// a per-part threshold takes a washer's face as lying on both faces of the one below —
/// contradictory relations that RDV keeps and cannot satisfy; AG sees the contradiction
/// (the two faces are parallel, 4 mm apart) and keeps the one that fits.
#[test]
fn ag_beats_rdv_where_the_greedy_choice_is_wrong() {
    let cat = kit();
    let tasks = paper_tasks(&cat).unwrap();
    let task = tasks.iter().find(|t| t.name == "t5_washer_trap").unwrap();
    let ag = mean_f(&cat, &task.scene, Method::Ag(Prior::ExactPair), 2.0, 0..5);
    let rdv = mean_f(&cat, &task.scene, Method::Rdv, 2.0, 0..5);
    assert!(ag > rdv + 0.05, "AG {ag} vs RDV {rdv}");
    assert!(ag >= 0.9, "AG {ag}");
}

#[test]
fn results_of_ag_hold_exactly_on_the_second_kit() {
    let cat = kit2();
    for t in kit2_tasks(&cat).unwrap() {
        let f = mean_f(&cat, &t.scene, Method::Ag(Prior::ExactPair), 1.0, 0..3);
        eprintln!("{}: F = {f:.3}", t.name);
        assert!(f >= 0.9, "{}: F = {f}", t.name);
    }
}

/// Parts added one at a time to a warm graph end where a solve of the whole scene does:
/// the same relations, all exact after refinement.
#[test]
fn incremental_updates_find_the_relations_of_a_full_solve() {
    let cat = kit();
    let tasks = paper_tasks(&cat).unwrap();
    for t in tasks
        .iter()
        .filter(|t| ["t4_bridge", "t7_real_task", "t9_workshop"].contains(&t.name.as_str()))
    {
        let s = observe(&t.scene, 1.0, 1.0, 11);
        let fixed = Scene {
            parts: s.parts.iter().filter(|p| p.fixed).cloned().collect(),
        };
        let mut inc =
            teachcell::infer::Incremental::new(&cat, fixed, Prior::ExactPair, Options::default());
        for part in s.parts.iter().filter(|p| !p.fixed) {
            inc.add(part.clone());
        }
        let o = inc.outcome();
        let p = Problem::new(&cat, &s);
        let truth = truth_relations(&p, &s);
        let batch = run(
            &p,
            Method::Ag(Prior::ExactPair),
            &Options::default(),
            &mut CompatCache::new(),
        );
        assert!(o.converged, "{}: {:?}", t.name, o.warnings);
        let (fi, fb) = (
            f_measure(&o.relations, &truth).0,
            f_measure(&batch.relations, &truth).0,
        );
        assert!(
            fi >= fb - 0.05,
            "{}: incremental F {fi} vs full {fb}",
            t.name
        );
        for c in &o.relations {
            assert!(p.relation_residual(c, &o.poses) <= EXACT_MM);
        }
    }
}
