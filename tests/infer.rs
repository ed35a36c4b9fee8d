//! Inference end to end: the refinement's guarantees, AG against RDV where the greedy choice
//! is wrong, the `teachcell infer` command on real files, and its bad-input exit status.

mod common;
use common::Scratch;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use std::process::Command;
use teachcell::catalog::{parse_catalog, Catalog};
use teachcell::eval::metrics::f_measure;
use teachcell::eval::noise::observe;
use teachcell::eval::paper::truth_relations;
use teachcell::eval::tasks::{kit2_tasks, paper_tasks, Task};
use teachcell::geometry::RelationKind;
use teachcell::graph::{Candidate, CompatCache};
use teachcell::infer::{
    refine, run, sinking, spanning, unsupported, Method, Options, Outcome, Prior, Problem, EXACT_MM,
};
use teachcell::scene::{parse_result, write_scene, Scene, ScenePart};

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

/// No true assembly of either kit has solids sinking into each other or a part left
/// floating: the check `infer::solids` makes of AG's answers never condemns a right one.
#[test]
fn true_assemblies_neither_sink_nor_float() {
    for (cat, tasks) in [
        (kit(), paper_tasks(&kit()).unwrap()),
        (kit2(), kit2_tasks(&kit2()).unwrap()),
    ] {
        for t in &tasks {
            let s = observe(&t.scene, 2.0, 2.0, 1);
            let p = Problem::new(&cat, &s);
            let truth: Vec<_> = s.parts.iter().map(|q| q.truth.unwrap()).collect();
            let rels = truth_relations(&p, &s);
            assert_eq!(sinking(&p, &truth, &rels), vec![], "{}", t.name);
            assert_eq!(
                unsupported(&p, &truth, &rels),
                Vec::<usize>::new(),
                "{}",
                t.name
            );
        }
    }
}

/// Trials of `eval paper` at N2 (seeds as it draws them) where CEM settles on a wrong
/// answer that every relation of holds: the bridge's slat flush with its cubes' sides, so
/// the screw through it passes through its solid beside the hole; the washer stack with
/// the screw head inside the upper washer and the lower one floating. The check sees each,
/// and the search mends it: every true relation found, nothing sinks or floats.
#[test]
fn answers_with_solids_sinking_or_floating_are_mended() {
    let cat = kit();
    let tasks = paper_tasks(&cat).unwrap();
    let mut cache = CompatCache::new();
    for (name, seed) in [("t4_bridge", 2100), ("t5_washer_trap", 3104)] {
        let task = tasks.iter().find(|t| t.name == name).unwrap();
        let s = observe(&task.scene, 2.0, 2.0, seed);
        let p = Problem::new(&cat, &s);
        let truth = truth_relations(&p, &s);
        let ag = Method::Ag(Prior::ExactPair);
        let unchecked = Options {
            solids: false,
            ..Options::default()
        };
        let before = run(&p, ag, &unchecked, &mut cache);
        assert!(
            !sinking(&p, &before.poses, &before.relations).is_empty(),
            "{name}: the unchecked answer was meant to sink"
        );
        assert!(f_measure(&before.relations, &truth).0 < 1.0);
        let after = run(&p, ag, &Options::default(), &mut cache);
        assert!(after.converged);
        assert_eq!(
            sinking(&p, &after.poses, &after.relations),
            vec![],
            "{name}"
        );
        assert_eq!(
            unsupported(&p, &after.poses, &after.relations),
            Vec::<usize>::new()
        );
        assert_eq!(f_measure(&after.relations, &truth).0, 1.0, "{name}");
    }
}

/// t9 at N4, seed 7304: at CEM's poses two screws sink into their cubes, which the
/// refinement mends, and the long slat lying on its side was taken level with the screw
/// tips 13 mm above the plate, floating. The search from CEM's poses spent its hypotheses
/// on the screws; the answer it kept is now searched from again, and the slat is found on
/// the plate, nothing sinking or floating. The trial keeps its one wrong relation (the
/// cube offset 5 mm on the one below, taken coaxial, which the observations there cannot
/// tell).
#[test]
fn an_answer_still_faulty_after_the_search_is_searched_from_again() {
    let cat = kit();
    let tasks = paper_tasks(&cat).unwrap();
    let (s, truth, o) = ag_run(&cat, &tasks, "t9_workshop", 4.0, 7304, &Options::default());
    let p = Problem::new(&cat, &s);
    assert!(o.converged);
    assert_eq!(sinking(&p, &o.poses, &o.relations), vec![]);
    assert_eq!(unsupported(&p, &o.poses, &o.relations), Vec::<usize>::new());
    // One false relation, the offset cube's, and every true one found.
    assert!(f_measure(&o.relations, &truth).0 >= 0.989);
}

/// A floating part is set down only on a part it can reach. t9 at N3, seed 7200: the
/// cube on the free cube was taken 8 mm high, its bottom level with the slat's top across
/// the plate, and the hypotheses, nearest plane first, were the tops of two cubes in the
/// same plane far from it; the second kit's k2_mixed at N3, seed 3203, likewise. Now the
/// one under it is tried, and both are found resting (t9 keeps its offset cube's one
/// false relation).
#[test]
fn a_floating_part_is_tried_on_the_parts_it_can_reach() {
    let (cat1, cat2) = (kit(), kit2());
    let (tasks1, tasks2) = (paper_tasks(&cat1).unwrap(), kit2_tasks(&cat2).unwrap());
    for (cat, tasks, name, seed, f) in [
        (&cat1, &tasks1, "t9_workshop", 7200, 0.989),
        (&cat2, &tasks2, "k2_mixed", 3203, 1.0),
    ] {
        let (s, truth, o) = ag_run(cat, tasks, name, 3.0, seed, &Options::default());
        let p = Problem::new(cat, &s);
        assert!(o.converged, "{name}");
        assert_eq!(
            unsupported(&p, &o.poses, &o.relations),
            Vec::<usize>::new(),
            "{name}"
        );
        assert!(f_measure(&o.relations, &truth).0 >= f, "{name}");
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

/// t8's slat lies across two rows of cubes with its holes over theirs; 5 mm aside, its
/// side is flush with all of theirs, and from the slat's observation at 2 mm the two are
/// hard to tell. Under the paper's τ test both pass and CEM took the flush one in these
/// trials; with the relations that pass weighed by the likelihood of their offsets
/// against offsets spread over the scene (`Options::offset_spread`), the holes that line
/// up to a fraction of their deviation win, and every true relation is found.
#[test]
fn holes_lined_up_beat_sides_flush_when_offsets_are_weighed_by_likelihood() {
    let cat = kit();
    let tasks = paper_tasks(&cat).unwrap();
    let paper = Options {
        offset_spread: false,
        ..Options::default()
    };
    for seed in [6100, 6102] {
        let (_, before) = ag_trial(&cat, &tasks, "t8_double_deck", 2.0, seed, &paper);
        assert!(before < 0.95, "seed {seed}");
        let after = ag_trial(
            &cat,
            &tasks,
            "t8_double_deck",
            2.0,
            seed,
            &Options::default(),
        );
        assert_eq!(after, (true, 1.0), "seed {seed}");
    }
}

/// t6's third cube stands on the plate midway between two of its holes, 15 mm from
/// each. At N3 (3 mm) its observation is some 12 mm from the nearer one: the likelihood of
/// offsets alone would take the hole and move the cube there, but the observations reject
/// it at 1 − 10⁻³ and the paper's test, kept as the gate, leaves the cube where it was
/// seen.
#[test]
fn a_cube_between_two_holes_is_not_snapped_onto_one() {
    let cat = kit();
    let tasks = paper_tasks(&cat).unwrap();
    for seed in [4202, 4203, 4204] {
        let trial = ag_trial(&cat, &tasks, "t6_side_bolt", 3.0, seed, &Options::default());
        assert_eq!(trial, (true, 1.0), "seed {seed}");
    }
}

/// t8 at N2, seed 6101: the second slat's middle hole is taken first, and the slat is then
/// free only to turn about it. Its end holes' offsets are made by that turn alone, and
/// were judged against half the turn's variance — the mean over two directions across the
/// axis, one of them held — so they failed the gate at twice their χ². Judged by the
/// covariance across the axis, every relation of the deck is found.
#[test]
fn a_slat_held_at_its_middle_hole_is_judged_by_its_turn_alone() {
    let cat = kit();
    let tasks = paper_tasks(&cat).unwrap();
    let trial = ag_trial(
        &cat,
        &tasks,
        "t8_double_deck",
        2.0,
        6101,
        &Options::default(),
    );
    assert_eq!(trial, (true, 1.0));
}

/// The second kit's k2_mixed at N2, seed 3100: a ring lies on a slab 12 mm from one of its
/// slots. Flat on the slab, the ring's axis is parallel to the slot's whatever the
/// observations say, so only the offset's 2 dimensions are tested — at 2 dof's quantile,
/// 13.8, which its 17.9 fails, where the 4 dof of a free pair would allow 18.5.
#[test]
fn a_ring_beside_a_slot_is_not_put_on_it() {
    let cat = kit2();
    let tasks = kit2_tasks(&cat).unwrap();
    let trial = ag_trial(&cat, &tasks, "k2_mixed", 2.0, 3100, &Options::default());
    assert_eq!(trial, (true, 1.0));
}

/// A part is let go of on what is already there, so a part added later cannot be what
/// holds an earlier one up. t5 at N3, seed 3204: the upper washer was taken resting on the
/// head of the screw put through it afterwards, the head under the washer. The second
/// kit's k2_ringed_bridge at N3, seed 2204: the slab was taken lying on the ring laid on
/// it afterwards. Support now counts only from parts placed before, and both are found
/// as they were built.
#[test]
fn a_part_placed_later_holds_nothing_up() {
    for (cat, tasks, name, seed) in [
        (kit(), paper_tasks(&kit()).unwrap(), "t5_washer_trap", 3204),
        (
            kit2(),
            kit2_tasks(&kit2()).unwrap(),
            "k2_ringed_bridge",
            2204,
        ),
    ] {
        let trial = ag_trial(&cat, &tasks, name, 3.0, seed, &Options::default());
        assert_eq!(trial, (true, 1.0), "{name} {seed}");
    }
}

/// A shaft across a hole holds a part only once it is there. t6 at N4, seed 4301: the
/// washer, put on the standing slat before the screw, was taken outside the screw's head
/// (its face on the head's top) with the head on the slat: held on the horizontal screw,
/// touching nothing that was there when it was let go of. It now counts as floating, the
/// search sets it against the slat, and the screw's head on it.
#[test]
fn a_part_on_a_later_shaft_touches_something_already_there() {
    let cat = kit();
    let tasks = paper_tasks(&cat).unwrap();
    let trial = ag_trial(&cat, &tasks, "t6_side_bolt", 4.0, 4301, &Options::default());
    assert_eq!(trial, (true, 1.0));
}

/// The second kit's k2_mixed at N3, seed 3203: a slab lies on the table 120 mm from two
/// stacked blocks, observed tilted by 7°. Measured midway between the parts, its top
/// looked about as near to flush with the blocks' joint, 14 mm higher, as its underside
/// to the table: the tilt, carried over the lever, hid the height. Taking the flush face
/// lifted the slab 14 mm off the table, against its observation. The refit that takes a
/// relation now shows what it costs the part's observation, and the slab stays on the
/// table.
#[test]
fn a_tilted_slab_far_from_a_stack_is_not_lifted_level_with_it() {
    let cat = kit2();
    let tasks = kit2_tasks(&cat).unwrap();
    let (s, _, o) = ag_run(&cat, &tasks, "k2_mixed", 3.0, 3203, &Options::default());
    let slab = s.parts.iter().position(|q| q.id == "slab_1").unwrap();
    let truth = s.parts[slab].truth.unwrap();
    let dz = o.poses[slab].translation.vector.z - truth.translation.vector.z;
    assert!(o.converged);
    assert!(dz.abs() < 1e-6, "slab {dz:.2} mm off its height");
}

/// t6 at N4: the third cube stands free on the plate, 15 mm from the nearest holes of its
/// 30 mm grid. At 4 mm of noise every place on the plate is within the gate of some hole,
/// and the cube was taken onto one in four trials of five. A plate's hole is one of 81
/// places the cube could have been put (or none), and the angle of axes that are all
/// parallel tells none of them apart (`infer::gain::gain_of`), so the cube now stays where
/// it was seen and every relation of these trials is right.
#[test]
fn a_cube_left_free_on_the_plate_is_not_taken_onto_a_hole_nearby() {
    let cat = kit();
    let tasks = paper_tasks(&cat).unwrap();
    for seed in [4300, 4302, 4304] {
        let (s, truth, o) = ag_run(&cat, &tasks, "t6_side_bolt", 4.0, seed, &Options::default());
        assert!(
            !coaxial(&s, &o, "cube_3", "plate"),
            "seed {seed}: cube_3 taken onto a plate hole"
        );
        assert!(o.converged, "seed {seed}");
        assert_eq!(f_measure(&o.relations, &truth).0, 1.0, "seed {seed}");
    }
}

/// The second kit's k2_mixed: a ring put down on a 60 × 40 mm slab, 11 mm from two of its
/// three slots. Weighed against offsets spread over the 600 mm table, a slot the ring was
/// seen 2 σ from won, and the ring was taken into it in these trials at N2–N3; the
/// decision now spreads an unrelated offset over the larger part of the pair, the slab
/// (`infer::gain::gain_of`), and the ring stays where it was put.
#[test]
fn a_ring_put_down_between_a_slabs_slots_is_not_taken_into_one() {
    let cat = kit2();
    let tasks = kit2_tasks(&cat).unwrap();
    for (sigma, seed) in [(2.0, 3104), (3.0, 3200), (3.0, 3201), (3.0, 3204)] {
        let (s, truth, o) = ag_run(&cat, &tasks, "k2_mixed", sigma, seed, &Options::default());
        assert!(
            !coaxial(&s, &o, "ring_1", "slab_1"),
            "seed {seed}: ring_1 taken into a slab slot"
        );
        assert!(o.converged, "seed {seed}");
        assert_eq!(f_measure(&o.relations, &truth).0, 1.0, "seed {seed}");
    }
}

/// The second kit's k2_mixed at N2 (seed 3103): the pin, its collar on the upper block and
/// its shaft in the block's bore, was taken 4 mm high, its end standing on the lower
/// block's top over that block's bore. A shaft's end over a hole it fits holds nothing up
/// (`graph::contact::shaft_end_over_hole`): the pin is then unsupported, and the search
/// finds its collar on the block.
#[test]
fn a_shaft_end_over_a_bore_holds_nothing_up() {
    let cat = kit2();
    let tasks = kit2_tasks(&cat).unwrap();
    let (_, truth, o) = ag_run(&cat, &tasks, "k2_mixed", 2.0, 3103, &Options::default());
    assert!(o.converged);
    assert_eq!(f_measure(&o.relations, &truth).0, 1.0);
}

/// The second kit's k2_mixed at N2 (seed 3102) and N4 (3303, 3304): the ring on the slab
/// was still taken into a slot, or flush with the slab's wrong face, at a decision the
/// errors linearised at admission put above nothing. Held there, it drags the slab along,
/// and the observations pay more than predicted: in 3102 the answer costs Δχ² 5.6 more
/// than the truth. Once CEM has settled, each chosen relation is weighed again with its
/// cost refitted (`infer::rejudge`), and the ring is found where it was put.
#[test]
fn a_relation_that_drags_its_partner_is_weighed_by_its_refitted_cost() {
    let cat = kit2();
    let tasks = kit2_tasks(&cat).unwrap();
    for (sigma, seed) in [(2.0, 3102), (4.0, 3303), (4.0, 3304)] {
        let (_, truth, o) = ag_run(&cat, &tasks, "k2_mixed", sigma, seed, &Options::default());
        assert!(o.converged, "seed {seed}");
        assert_eq!(f_measure(&o.relations, &truth).0, 1.0, "seed {seed}");
    }
}

/// The second kit's k2_ringed_bridge at N3, seed 2200: the pin through the ring is taken
/// with its collar on the slab, 3 mm low, sunk into the ring. The search's hypothesis pins
/// the collar on the ring's top face; the classification then judged the pin's other
/// candidates on the ring without that relation (as it leaves out every chosen relation
/// of the pair), took the crown on the ring's underside, and the repair dropped the ring
/// off the slab. A pinned relation holds whatever the classification says, so it now
/// counts when its pair is judged, and the pin is found seated on the ring.
#[test]
fn a_pinned_relation_counts_when_its_pair_is_judged() {
    let cat = kit2();
    let tasks = kit2_tasks(&cat).unwrap();
    let trial = ag_trial(
        &cat,
        &tasks,
        "k2_ringed_bridge",
        3.0,
        2200,
        &Options::default(),
    );
    assert_eq!(trial, (true, 1.0));
}

/// t7 at N2, seed 5100: the cube stacked on the slat's end hole is seen 3.6 mm high and
/// was taken level with the top of the washer (4 mm thick) three holes along, its bottom on
/// the washer's top face: held up, by the relations alone, by a washer 90 mm away. Faces
/// in one plane hold a part up only where the solids meet, so the cube floats, and the
/// search sets it down on the slat. Seed 5102 has the cube and the second screw both
/// wrong, and needs a chain of three hypotheses.
#[test]
fn a_face_level_with_another_part_far_away_holds_nothing_up() {
    let cat = kit();
    let tasks = paper_tasks(&cat).unwrap();
    for seed in [5100, 5102] {
        let trial = ag_trial(&cat, &tasks, "t7_real_task", 2.0, seed, &Options::default());
        assert_eq!(trial, (true, 1.0), "seed {seed}");
    }
}

#[test]
fn infer_command_writes_an_exact_result() {
    let cat = kit();
    let tasks = paper_tasks(&cat).unwrap();
    let s = observe(&tasks[1].scene, 1.0, 1.0, 3);
    let dir = Scratch::new("infer-command");
    let scene_path = dir.join("scene.json");
    let out_path = dir.join("result.json");
    std::fs::write(&scene_path, write_scene(&s)).unwrap();
    let status = Command::new(env!("CARGO_BIN_EXE_teachcell"))
        .args(["infer", "--catalog", "config/parts.toml", "--scene"])
        .arg(&scene_path)
        .arg("--out")
        .arg(&out_path)
        .status()
        .unwrap();
    assert!(status.success());
    let r = parse_result(&std::fs::read_to_string(&out_path).unwrap(), "result.json").unwrap();
    assert_eq!(r.method, "ag");
    assert_eq!(r.parts.len(), s.parts.len());
    assert!(r.converged, "{:?}", r.warnings);
    assert!(r.max_relation_residual <= EXACT_MM);
    // The screw is on the stick's middle hole: that colinear relation must be reported.
    assert!(r.relations.iter().any(|rel| {
        rel.kind == teachcell::geometry::RelationKind::Colinear
            && [&rel.a.part, &rel.b.part]
                .iter()
                .any(|p| p.starts_with("screw"))
            && [&rel.a.part, &rel.b.part]
                .iter()
                .any(|p| p.starts_with("stick"))
    }));
}

#[test]
fn infer_command_rejects_bad_input_with_status_2_naming_file_and_field() {
    let dir = Scratch::new("infer-bad-input");
    let scene_path = dir.join("bad.json");
    std::fs::write(
        &scene_path,
        r#"{"format":"teachcell.scene/1","parts":[{"id":"c","type":"cube","observed":{"t":[0,0,0],"q":[1,0,0,0.5]}}]}"#,
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_teachcell"))
        .args(["infer", "--catalog", "config/parts.toml", "--scene"])
        .arg(&scene_path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.json") && err.contains("parts[0].observed.q"),
        "{err}"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_teachcell"))
        .args(["infer", "--catalog", "no/such/catalog.toml", "--scene"])
        .arg(&scene_path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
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

/// Every malformed catalogue and scene of the reader tests, fed to the command: exit
/// status 2, one message naming the file, no panic.
#[test]
fn infer_command_gives_status_2_for_every_malformed_input() {
    let good_catalog = "tests/data/formats/catalog.toml";
    let good_scene = "tests/data/formats/scene.json";
    let mut seen = 0;
    for entry in std::fs::read_dir("tests/data/formats/bad").unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let (catalog, scene) = match path.extension().and_then(|e| e.to_str()) {
            Some("toml") => (path.to_string_lossy().to_string(), good_scene.to_string()),
            Some("json") if !name.starts_with("result") => {
                (good_catalog.to_string(), path.to_string_lossy().to_string())
            }
            _ => continue,
        };
        let out = Command::new(env!("CARGO_BIN_EXE_teachcell"))
            .args(["infer", "--catalog", &catalog, "--scene", &scene])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains(&name),
            "{name}: message does not name the file: {err}"
        );
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert_eq!(err.lines().count(), 1, "{name}: not one message: {err}");
        seen += 1;
    }
    assert!(seen >= 20, "only {seen} malformed inputs found");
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

/// A quaternion accepted as unit to 1e-6 (formats.md §0) is still made unit before use: a
/// cube turned 90° about x, observed with |q| = 1 + 8.8e-7, rests exactly on the plate.
#[test]
fn quaternions_at_the_edge_of_the_unit_tolerance_give_exact_results() {
    let dir = Scratch::new("infer-edge-q");
    let scene_path = dir.join("edge_q.json");
    std::fs::write(
        &scene_path,
        r#"{"format":"teachcell.scene/1","parts":[
            {"id":"plate","type":"baseplate","fixed":true,"pose":{"t":[0,0,0],"q":[1,0,0,0]}},
            {"id":"cube1","type":"cube","observed":{"t":[14.2,3.1,15.6],"q":[0.7071074,0.7071074,0,0]},
             "sigma_t":2,"sigma_r":2}]}"#,
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_teachcell"))
        .args(["infer", "--catalog", "config/parts.toml", "--scene"])
        .arg(&scene_path)
        .output()
        .unwrap();
    assert!(out.status.success());
    let r = parse_result(&String::from_utf8_lossy(&out.stdout), "stdout").unwrap();
    assert!(r.converged && r.warnings.is_empty(), "{:?}", r.warnings);
    let z = r.parts[1].world_from_part.translation.vector.z;
    assert!((z - 15.0).abs() < 1e-6, "z = {z}");
    assert!(r
        .relations
        .iter()
        .any(|rel| rel.a.feature == "top" && rel.a.part == "plate"));
    let q = r.parts[1].world_from_part.rotation.into_inner();
    assert!((q.norm() - 1.0).abs() < 1e-12);
}
