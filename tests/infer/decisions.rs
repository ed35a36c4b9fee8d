//! Relations taken or left on recorded trials: each seed one where a candidate that passes
//! the gate was decided wrongly, and the test of the gain (offsets weighed by likelihood,
//! the dimensions still free, the copies of an axis, the refitted cost) that now decides
//! it right. Kept together because they pin the gain's behaviour, trial by trial.

use super::{ag_run, ag_trial, coaxial, kit, kit2};
use teachcell::eval::metrics::f_measure;
use teachcell::eval::tasks::{kit2_tasks, paper_tasks};
use teachcell::infer::Options;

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
