//! Answers checked against the parts' solids: true assemblies pass the check, and answers
//! whose solids sink into each other or leave a part floating are searched from until they
//! do not. Each trial is one that went wrong before the search learnt what it shows: what
//! holds a part up, and from where the search may set it down.

use super::{ag_run, ag_trial, kit, kit2};
use teachcell::eval::metrics::f_measure;
use teachcell::eval::noise::observe;
use teachcell::eval::paper::truth_relations;
use teachcell::eval::tasks::{kit2_tasks, paper_tasks};
use teachcell::graph::CompatCache;
use teachcell::infer::{run, sinking, unsupported, Method, Options, Prior, Problem};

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
