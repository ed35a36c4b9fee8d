//! What the view says of a plan and a run: the plan in words, and each part's verdict
//! against its refined pose from the sim's report.

use std::path::Path;

use teachcell::report::live::{self, Demo};

use super::{catalog, scene};

#[test]
fn the_plan_in_words_says_part_grasp_axis_and_why() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/rapid/two_parts.plan.json");
    let plan =
        teachcell::plan::parse_plan(&std::fs::read_to_string(&path).unwrap(), "plan").unwrap();
    let steps = live::plan_steps(&plan);
    assert_eq!(steps.len(), plan.steps.len());
    // p_cube1_ins is at [30.25, -0.0001, 40.0004]: a y that rounds to zero prints as 0.0.
    assert_eq!(
        steps[0],
        "cube1 (cube), grasp pinch_top: open the gripper, approach, grip, lift, over its place, \
         insert along [0, 0, -1] to TCP (30.2, 0.0, 40.0) mm, release, retract — \
         coplanar plate.top ~ cube1.bottom; colinear plate.hole_r5_c6 ~ cube1.hole_z"
    );
}

/// A sim report (`teachcell.sim-report/1`) placing `parts` (type, pose, held).
fn sim_report(parts: &[(&str, nalgebra::Isometry3<f64>, bool)]) -> String {
    let parts: Vec<_> = parts
        .iter()
        .enumerate()
        .map(|(i, (ty, pose, held))| {
            serde_json::json!({
                "id": format!("{ty}_{}", i + 1), "type": ty,
                "pose": teachcell::plan::PoseRecord::from_pose(pose), "held": held,
            })
        })
        .collect();
    serde_json::json!({"format": "teachcell.sim-report/1", "time_s": 3.0, "parts": parts,
        "trajectory": [], "messages": []})
    .to_string()
}

#[test]
fn verdicts_judge_each_part_against_its_refined_pose() {
    let cat = catalog();
    let mut demo = Demo::new(&cat, &scene(&cat, "t2_cube_tower"));
    while demo.step().is_some() {}
    let result = demo.state().result.unwrap();
    let free: Vec<_> = result.parts.iter().filter(|p| !p.fixed).collect();
    assert!(free.len() >= 2);
    let at = |k: usize| free[k].world_from_part;
    let ty = |k: usize| free[k].type_name.as_str();

    // Every part where the result has it, in another order than the result's.
    let mut all: Vec<_> = (0..free.len()).map(|k| (ty(k), at(k), false)).collect();
    all.reverse();
    let v = live::verdicts(&result, &sim_report(&all)).unwrap();
    assert_eq!(v.len(), free.len());
    for (v, p) in v.iter().zip(&free) {
        assert_eq!(v.part, p.id);
        assert!(v.ok, "{v:?}");
    }

    // One 1 mm off, one still held, the rest never placed.
    let off = nalgebra::Translation3::new(1.0, 0.0, 0.0) * at(0);
    let v = live::verdicts(
        &result,
        &sim_report(&[(ty(0), off, false), (ty(1), at(1), true)]),
    )
    .unwrap();
    assert!(!v[0].ok && v[0].detail.starts_with("OFF: 1.00 mm"), "{v:?}");
    assert!(!v[1].ok && v[1].detail.contains("gripper"), "{v:?}");
    for v in &v[2..] {
        assert!(!v.ok && v.detail.starts_with("not placed"), "{v:?}");
    }
    // A part of a type the demonstration has none of is named as such.
    let v = live::verdicts(&result, &sim_report(&[("screw", at(0), false)])).unwrap();
    assert!(v.last().unwrap().detail.contains("no place for"), "{v:?}");
    // A real controller's "done" is no report: no verdicts, not an error.
    assert!(live::verdicts(&result, "done").is_none());
    assert!(live::verdicts(&result, r#"{"format":"other"}"#).is_none());
}
