//! Inference end to end: the refinement's guarantees, AG against RDV where the greedy choice
//! is wrong, the `teachcell infer` command on real files, and its bad-input exit status.
//!
//! This file is the test binary's root: the kits and trial runners its groups share, and
//! the refinement's guarantees (the property test stays here, where
//! infer.proptest-regressions is named after it); `methods` AG against RDV and the
//! incremental solve, `solids` answers whose solids sink or float and their search,
//! `decisions` relations taken or left on recorded trials, `command` `teachcell infer`.

mod common;

#[path = "infer/command.rs"]
mod command;
#[path = "infer/decisions.rs"]
mod decisions;
#[path = "infer/methods.rs"]
mod methods;
#[path = "infer/solids.rs"]
mod solids;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use teachcell::catalog::{parse_catalog, Catalog};
use teachcell::eval::metrics::f_measure;
use teachcell::eval::noise::observe;
use teachcell::eval::paper::truth_relations;
use teachcell::eval::tasks::{kit2_tasks, paper_tasks, Task};
use teachcell::geometry::RelationKind;
use teachcell::graph::{Candidate, CompatCache};
use teachcell::infer::{refine, run, spanning, Method, Options, Outcome, Prior, Problem, EXACT_MM};
use teachcell::scene::{Scene, ScenePart};

fn kit() -> Catalog {
    parse_catalog(
        &std::fs::read_to_string("config/parts.toml").unwrap(),
        "config/parts.toml",
    )
    .unwrap()
}

fn kit2() -> Catalog {
    parse_catalog(
        &std::fs::read_to_string("tests/data/kit2.toml").unwrap(),
        "tests/data/kit2.toml",
    )
    .unwrap()
}

/// A cube resting on the plate away from any hole: z, roll and pitch are fixed by the
/// contact; x, y and yaw by nothing but the observation.
fn free_cube_scene(cat: &Catalog, observed: Isometry3<f64>) -> Scene {
    let plate = ScenePart {
        id: "plate".into(),
        type_name: "baseplate".into(),
        type_index: cat.type_index("baseplate").unwrap(),
        fixed: true,
        world_from_part: Isometry3::identity(),
        sigma_t: 2.0,
        sigma_r_deg: 2.0,
        truth: None,
    };
    let cube = ScenePart {
        id: "cube".into(),
        type_name: "cube".into(),
        type_index: cat.type_index("cube").unwrap(),
        fixed: false,
        world_from_part: observed,
        sigma_t: 2.0,
        sigma_r_deg: 2.0,
        truth: None,
    };
    Scene {
        parts: vec![plate, cube],
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn refinement_makes_relations_exact_and_leaves_free_dofs_at_the_observation(
        x in 10.0f64..20.0, y in -50.0f64..50.0, yaw in -3.0f64..3.0,
        dz in -3.0f64..3.0, roll in -0.05f64..0.05, pitch in -0.05f64..0.05,
    ) {
        let cat = kit();
        let observed = Isometry3::from_parts(
            Translation3::new(x, y, 15.0 + dz),
            UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        );
        let scene = free_cube_scene(&cat, observed);
        let p = Problem::new(&cat, &scene);
        let plate = &cat.types[0];
        let cube = &cat.types[cat.type_index("cube").unwrap()];
        let pair = teachcell::geometry::FeaturePair {
            kind: teachcell::geometry::RelationKind::Coplanar,
            fa: plate.planes.iter().position(|f| f.name == "top").unwrap(),
            fb: cube.planes.iter().position(|f| f.name == "bottom").unwrap(),
        };
        let cons = vec![teachcell::graph::Candidate { a: 0, b: 1, pair }];
        let r = refine(&p, &p.obs, &cons, 30);
        prop_assert!(r.converged);
        prop_assert!(r.max_residual <= EXACT_MM, "residual {}", r.max_residual);
        let t = r.poses[1].translation.vector;
        prop_assert!((t.z - 15.0).abs() < 1e-6);
        // The free degrees of freedom stay where the observation put them.
        prop_assert!((t.x - x).abs() < 1e-9 && (t.y - y).abs() < 1e-9, "moved to {t:?}");
        let up = r.poses[1].rotation * Vector3::z();
        prop_assert!((up - Vector3::z()).norm() < 1e-9);
        // The yaw is the one closest to the observed rotation (geodesically), found here
        // by a one-dimensional search independent of the solver.
        let dist = |psi: f64| {
            let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), psi);
            (observed.rotation.inverse() * r).angle()
        };
        let obs_x = observed.rotation * Vector3::x();
        let guess = obs_x.y.atan2(obs_x.x);
        let (mut lo, mut hi) = (guess - 0.2, guess + 0.2);
        for _ in 0..200 {
            let (m1, m2) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
            if dist(m1) < dist(m2) { hi = m2 } else { lo = m1 }
        }
        let best = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5 * (lo + hi));
        let d = best.angle_to(&r.poses[1].rotation);
        prop_assert!(d < 1e-6, "yaw off the observation's best by {d}");
    }
}

#[test]
fn true_relations_refine_to_exact_on_every_task_and_both_kits() {
    for (cat, tasks) in [
        (kit(), paper_tasks(&kit()).unwrap()),
        (kit2(), kit2_tasks(&kit2()).unwrap()),
    ] {
        for (i, t) in tasks.iter().enumerate() {
            let s = observe(&t.scene, 3.0, 3.0, 17 + i as u64);
            let p = Problem::new(&cat, &s);
            let truth = truth_relations(&p, &s);
            let r = refine(&p, &p.obs, &spanning(&p, &truth), 30);
            assert!(r.converged, "{}: not converged", t.name);
            for c in &truth {
                let res = p.relation_residual(c, &r.poses);
                assert!(
                    res <= EXACT_MM,
                    "{}: true relation {c:?} left at {res} mm",
                    t.name
                );
            }
        }
    }
}

/// One run of AG on the task `name` of `tasks`, observed at `sigma` (mm and degrees) with
/// `seed`: the observed scene, its true relations and AG's outcome.
fn ag_run(
    cat: &Catalog,
    tasks: &[Task],
    name: &str,
    sigma: f64,
    seed: u64,
    opts: &Options,
) -> (Scene, Vec<Candidate>, Outcome) {
    let task = tasks.iter().find(|t| t.name == name).unwrap();
    let s = observe(&task.scene, sigma, sigma, seed);
    let p = Problem::new(cat, &s);
    let truth = truth_relations(&p, &s);
    let o = run(
        &p,
        Method::Ag(Prior::ExactPair),
        opts,
        &mut CompatCache::new(),
    );
    (s, truth, o)
}

/// Whether the outcome has any axis of part `a` colinear with one of part `b`.
fn coaxial(s: &Scene, o: &Outcome, a: &str, b: &str) -> bool {
    let id = |name: &str| s.parts.iter().position(|q| q.id == name).unwrap();
    let (a, b) = (id(a), id(b));
    o.relations.iter().any(|c| {
        c.kind() == RelationKind::Colinear && [c.a, c.b].contains(&a) && [c.a, c.b].contains(&b)
    })
}

/// `ag_run`'s trial: whether it converged, and its F against the true relations.
fn ag_trial(
    cat: &Catalog,
    tasks: &[Task],
    name: &str,
    sigma: f64,
    seed: u64,
    opts: &Options,
) -> (bool, f64) {
    let (_, truth, o) = ag_run(cat, tasks, name, sigma, seed, opts);
    (o.converged, f_measure(&o.relations, &truth).0)
}

/// A scene with no fixed part, and one whose only non-fixed part touches nothing: both
/// solve, the lone part stays at its observation.
#[test]
fn scenes_without_fixed_parts_or_relations_solve() {
    let cat = kit();
    let cube = |id: &str, x: f64| ScenePart {
        id: id.into(),
        type_name: "cube".into(),
        type_index: cat.type_index("cube").unwrap(),
        fixed: false,
        world_from_part: Isometry3::from_parts(
            Translation3::new(x, 3.0, 15.4),
            UnitQuaternion::from_euler_angles(0.01, -0.02, 0.3),
        ),
        sigma_t: 2.0,
        sigma_r_deg: 2.0,
        truth: None,
    };
    let mut cache = CompatCache::new();
    let lone = Scene {
        parts: vec![cube("a", 0.0)],
    };
    let p = Problem::new(&cat, &lone);
    let o = run(
        &p,
        Method::Ag(Prior::ExactPair),
        &Options::default(),
        &mut cache,
    );
    assert!(o.converged && o.relations.is_empty());
    assert!(
        (o.poses[0].translation.vector - lone.parts[0].world_from_part.translation.vector).norm()
            < 1e-12
    );
    // Two cubes side by side, 30.4 mm apart, no plate: their faces meet.
    let pair = Scene {
        parts: vec![cube("a", 0.0), cube("b", 30.4)],
    };
    let p = Problem::new(&cat, &pair);
    for m in [
        Method::Ag(Prior::ExactPair),
        Method::Ag(Prior::Cliques),
        Method::Ag(Prior::Independent),
        Method::Rdv,
    ] {
        let o = run(&p, m, &Options::default(), &mut cache);
        assert!(o.converged, "{m:?}: {:?}", o.warnings);
        assert!(!o.relations.is_empty(), "{m:?}");
        for c in &o.relations {
            assert!(p.relation_residual(c, &o.poses) <= EXACT_MM);
        }
    }
}

/// A part that touches nothing, among more parts than the dense solver takes: the others'
/// relations all survive the refinement (its restoration system has a block no constraint
/// touches).
#[test]
fn a_part_touching_nothing_leaves_the_others_relations_alone() {
    let cat = kit();
    let mut parts = vec![ScenePart {
        id: "plate".into(),
        type_name: "baseplate".into(),
        type_index: cat.type_index("baseplate").unwrap(),
        fixed: true,
        world_from_part: Isometry3::identity(),
        sigma_t: 2.0,
        sigma_r_deg: 2.0,
        truth: None,
    }];
    let cube = cat.type_index("cube").unwrap();
    for k in 0..17 {
        let (x, y) = (
            -120.0 + 60.0 * (k % 5) as f64,
            -120.0 + 60.0 * (k / 5) as f64,
        );
        let truth = Isometry3::translation(x, y, 15.0);
        parts.push(ScenePart {
            id: format!("cube{k}"),
            type_name: "cube".into(),
            type_index: cube,
            fixed: false,
            world_from_part: truth,
            sigma_t: 1.0,
            sigma_r_deg: 1.0,
            truth: Some(truth),
        });
    }
    let floater = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 300.0),
        UnitQuaternion::from_euler_angles(0.65, 0.2, 0.1),
    );
    parts.push(ScenePart {
        id: "floater".into(),
        world_from_part: floater,
        truth: Some(floater),
        ..parts[1].clone()
    });
    let s = observe(&Scene { parts }, 1.0, 1.0, 5);
    let p = Problem::new(&cat, &s);
    let o = run(
        &p,
        Method::Ag(Prior::ExactPair),
        &Options::default(),
        &mut CompatCache::new(),
    );
    assert!(o.converged && o.warnings.is_empty(), "{:?}", o.warnings);
    let truth = truth_relations(&p, &s);
    assert!(
        f_measure(&o.relations, &truth).0 > 0.95,
        "{} of {} relations",
        o.relations.len(),
        truth.len()
    );
}
