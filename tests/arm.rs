//! The arm's kinematics against its own URDF: IK round trips on random reachable poses
//! (every solution back to the pose, within limits, none missed), confdata, and URDFs that
//! cannot serve as the arm.

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use teachcell::arm::{confdata, ArmError, Robot};
use teachcell::geometry::Pose;

fn random_joints(robot: &Robot, rng: &mut ChaCha8Rng) -> [f64; 6] {
    let limits = robot.limits_deg();
    std::array::from_fn(|i| rng.random_range(limits[i].0..limits[i].1))
}

/// The turns of `q` within limits: the brute-force set of solutions that must be found
/// among the IK's for the pose FK(q).
fn turns_within_limits(robot: &Robot, q: &[f64; 6]) -> Vec<[f64; 6]> {
    let limits = robot.limits_deg();
    let mut out = vec![*q];
    for i in 0..6 {
        let mut next = Vec::new();
        for base in &out {
            for k in -2..=2 {
                let mut v = *base;
                v[i] = q[i] + 360.0 * k as f64;
                if v[i] >= limits[i].0 && v[i] <= limits[i].1 {
                    next.push(v);
                }
            }
        }
        out = next;
    }
    out
}

#[test]
fn ik_round_trip_on_random_reachable_poses() {
    let robot = Robot::default_irb120();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut checked = 0;
    while checked < 3000 {
        let q = random_joints(&robot, &mut rng);
        // Keep clear of the wrist singularity, where solutions form a continuum.
        if q[4].abs() < 1.0 {
            continue;
        }
        checked += 1;
        let pose = robot.fk(&q);
        let sols = robot.ik(&pose);
        for s in &sols {
            assert!(robot.within_limits(&s.joints_deg), "{:?}", s.joints_deg);
            let back = robot.fk(&s.joints_deg);
            let dt = (back.translation.vector - pose.translation.vector).norm();
            let dr = back.rotation.angle_to(&pose.rotation);
            assert!(
                dt < 1e-6 && dr < 1e-9,
                "q {q:?} sol {:?}: {dt} mm {dr} rad",
                s.joints_deg
            );
            assert_eq!(s.confdata, confdata(&s.joints_deg));
        }
        for expected in turns_within_limits(&robot, &q) {
            let found = sols.iter().any(|s| {
                s.joints_deg
                    .iter()
                    .zip(&expected)
                    .all(|(a, b)| (a - b).abs() < 1e-6)
            });
            assert!(found, "missed {expected:?} for pose of {q:?}; got {sols:?}");
        }
    }
}

#[test]
fn axis6_turns_and_wrist_flip_are_all_returned() {
    let robot = Robot::default_irb120();
    let pose = robot.fk(&[10.0, 20.0, -10.0, 30.0, 40.0, 10.0]);
    let sols = robot.ik(&pose);
    // Axis 6 spans ±400°: 10° also reads as −350° and 370°.
    let j6: Vec<f64> = sols
        .iter()
        .filter(|s| (s.joints_deg[0] - 10.0).abs() < 1e-6 && (s.joints_deg[3] - 30.0).abs() < 1e-6)
        .map(|s| s.joints_deg[5])
        .collect();
    for want in [10.0, -350.0, 370.0] {
        assert!(j6.iter().any(|v| (v - want).abs() < 1e-6), "{j6:?}");
    }
    // The wrist flip (axis 4 ± 180°, axis 5 negated) is a second family, its axis 6 turned too.
    assert!(sols.iter().any(|s| s.joints_deg[4] < 0.0), "{sols:?}");
    // Distinct arm configurations of one pose carry distinct cfx where axis 6 agrees.
    let cfx: std::collections::HashSet<(i32, i32, i32, i32)> = sols
        .iter()
        .map(|s| (s.confdata[0], s.confdata[1], s.confdata[2], s.confdata[3]))
        .collect();
    assert_eq!(cfx.len(), sols.len(), "confdata tells every solution apart");
}

#[test]
fn unreachable_pose_has_no_solution() {
    let robot = Robot::default_irb120();
    let far = Pose::from_parts(
        Translation3::new(900.0, 0.0, 300.0),
        UnitQuaternion::identity(),
    );
    assert!(robot.ik(&far).is_empty());
}

#[test]
fn link_poses_follow_the_chain() {
    let robot = Robot::default_irb120();
    let q = [30.0, 10.0, -20.0, 40.0, 50.0, 60.0];
    let links = robot.link_poses(&q);
    let names: Vec<&str> = links.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "base_link",
            "link_1",
            "link_2",
            "link_3",
            "link_4",
            "link_5",
            "link_6",
            "tool0"
        ]
    );
    let tool0 = links.last().unwrap().1;
    assert!((tool0.translation.vector - robot.fk(&q).translation.vector).norm() < 1e-12);
    // Joint 2 sits 290 mm above the base whatever axis 1 does.
    assert!((links[2].1.translation.vector - Vector3::new(0.0, 0.0, 290.0)).norm() < 1e-9);
    assert_eq!(robot.limits_deg()[2], (-110.0, 70.0000000000000));
    assert!((robot.max_speed_deg_s()[5] - 420.0).abs() < 1e-9);
}

fn load(text: &str) -> Result<Robot, ArmError> {
    Robot::from_urdf_str(text, "test.urdf")
}

const IRB: &str = include_str!("../robots/irb120_3_58.urdf");

#[test]
fn bad_urdfs_are_clear_errors() {
    let e = load("<robot name=\"x\"><link name=").unwrap_err();
    assert!(matches!(e, ArmError::Load { .. }), "{e}");
    assert!(
        e.to_string().starts_with("test.urdf: URDF does not load"),
        "{e}"
    );

    let prismatic = IRB.replacen("type=\"revolute\"", "type=\"prismatic\"", 1);
    let e = load(&prismatic).unwrap_err().to_string();
    assert!(
        e.contains("not a 6-revolute serial chain") && e.contains("joint_1"),
        "{e}"
    );

    let five = IRB.replace(
        "<joint name=\"joint_6\" type=\"revolute\">",
        "<joint name=\"joint_6\" type=\"fixed\">",
    );
    let e = load(&five).unwrap_err().to_string();
    assert!(e.contains("5 revolute joints, expected 6"), "{e}");

    let branch = IRB.replace(
        "</robot>",
        "<link name=\"extra\"/><joint name=\"j_extra\" type=\"fixed\"><parent link=\"link_2\"/>\
         <child link=\"extra\"/></joint></robot>",
    );
    let e = load(&branch).unwrap_err().to_string();
    assert!(e.contains("link `link_2` has 2 child joints"), "{e}");

    let longer = IRB.replace("xyz=\"0.302 0 0\"", "xyz=\"0.312 0 0\"");
    let e = load(&longer).unwrap_err().to_string();
    assert!(e.contains("not the IRB 120"), "{e}");
}

mod collision {
    use super::*;
    use teachcell::arm::collision::{CellCollider, GripperGeometry, HeldPart, PlacedPart};
    use teachcell::catalog::parse_catalog;
    use teachcell::geometry::solid::{Solid, SolidKind};

    fn gripper() -> GripperGeometry {
        GripperGeometry {
            tool0_from_tcp: Pose::translation(0.0, 0.0, 100.0),
            body: vec![Solid {
                kind: SolidKind::Box {
                    half: Vector3::new(20.0, 30.0, 27.5),
                },
                pose: Pose::translation(0.0, 0.0, 27.5),
            }],
            finger_width: 16.0,
            finger_thickness: 8.0,
            finger_length: 47.0,
            finger_tip_past_tcp: 2.0,
            max_opening: 40.0,
        }
    }

    fn cell(placed: Vec<PlacedPart>, colinear: &[(String, String)]) -> CellCollider {
        let table = Solid {
            kind: SolidKind::Box {
                half: Vector3::new(1000.0, 1000.0, 10.0),
            },
            pose: Pose::translation(0.0, 0.0, -10.0),
        };
        CellCollider::new(
            Robot::default_irb120(),
            Pose::identity(),
            table,
            gripper(),
            placed,
            colinear,
        )
    }

    #[test]
    fn free_upright_and_into_the_table() {
        let c = cell(vec![], &[]);
        assert_eq!(c.check(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 40.0, None), None);
        assert_eq!(c.check(&[0.0, 0.0, 0.0, 0.0, 90.0, 0.0], 40.0, None), None);
        // Lower arm tilted 100° forward: the forearm and wrist go through the table top.
        let hit = c
            .check(&[0.0, 100.0, 0.0, 0.0, 0.0, 0.0], 40.0, None)
            .expect("collides");
        assert!(hit.b == "table" || hit.a == "table", "{hit}");
    }

    #[test]
    fn held_part_rules() {
        let cat = parse_catalog(include_str!("../config/parts.toml"), "parts.toml").unwrap();
        let ty = |n: &str| &cat.types[cat.type_index(n).unwrap()];
        let robot = Robot::default_irb120();
        // TCP straight down at (374, 0, 100): tool0 z = −world z.
        let down = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI);
        let world_from_tcp = Pose::from_parts(Translation3::new(374.0, 0.0, 100.0), down);
        let world_from_tool0 = world_from_tcp * gripper().tool0_from_tcp.inverse();
        let q = robot
            .ik(&world_from_tool0)
            .into_iter()
            .find(|s| s.confdata[3] == 0)
            .expect("reachable")
            .joints_deg;
        // A cube held at its centre, the pinch grasp: part z up, TCP z down.
        let grasp = cat.types[cat.type_index("cube").unwrap()].grasps[0].part_from_tcp;
        let held = HeldPart::new("cube1", ty("cube"), &grasp);
        let world_from_cube = world_from_tcp * grasp.inverse();
        // A second cube right under it, faces touching: contact, not collision.
        let below = PlacedPart::new(
            "cube0",
            ty("cube"),
            &(Pose::translation(0.0, 0.0, -30.0) * world_from_cube),
        );
        let c = cell(vec![below.clone()], &[]);
        assert_eq!(
            c.check(&q, 30.0, Some(&held)),
            None,
            "fingers hold the part, faces touch"
        );
        // Sunk 5 mm into it: a collision between the held part and the placed one...
        let sunk = PlacedPart::new(
            "cube0",
            ty("cube"),
            &(Pose::translation(0.0, 0.0, -25.0) * world_from_cube),
        );
        let hit = cell(vec![sunk.clone()], &[])
            .check(&q, 30.0, Some(&held))
            .expect("collides");
        assert!(
            hit.to_string().contains("held part cube1") && hit.to_string().contains("part cube0"),
            "{hit}"
        );
        assert!((hit.depth_mm - 5.0).abs() < 1e-6, "{hit}");
        // ... unless a colinear relation joins them (a shaft in a hole).
        let pair = [("cube0".to_string(), "cube1".to_string())];
        assert_eq!(cell(vec![sunk], &pair).check(&q, 30.0, Some(&held)), None);
    }
}
