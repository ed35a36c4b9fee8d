//! Forward kinematics comes from the URDF chain (`Robot::fk`); inverse kinematics from the
//! IRB 120's closed-form OPW solution (rs-opw-kinematics), widened to every ±360° turn of
//! each axis the limits allow, each solution labelled with ABB confdata.
//!
//! confdata (RAPID reference manual, data type `confdata`, serial 6-axis robots):
//! cf1, cf4, cf6 are the quadrants of axes 1, 4 and 6, numbered floor(angle / 90°) (0 for
//! 0..90°, −1 for −90..0°, ...); cfx packs three choices, 0..7, as
//! 4·(wrist centre behind axis 1) + 2·(wrist centre behind the lower arm) + (axis 5 < 0).

use super::Robot;
use crate::convert;
use crate::geometry::Pose;
use nalgebra::Point3;
use rs_opw_kinematics::kinematic_traits::Kinematics;
use std::sync::OnceLock;

/// Slack on the joint limits for angles computed in floating point, degrees.
const LIMIT_SLACK_DEG: f64 = 1e-9;

/// One inverse-kinematics solution: ABB axis angles and their confdata.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    pub joints_deg: [f64; 6],
    /// [cf1, cf4, cf6, cfx].
    pub confdata: [i32; 4],
}

/// confdata of the shipped IRB 120 at these axis angles (degrees).
pub fn confdata(joints_deg: &[f64; 6]) -> [i32; 4] {
    static ROBOT: OnceLock<Robot> = OnceLock::new();
    ROBOT
        .get_or_init(Robot::default_irb120)
        .confdata(joints_deg)
}

fn quadrant(angle_deg: f64) -> i32 {
    (angle_deg / 90.0).floor() as i32
}

fn with_cfx(joints_deg: &[f64; 6], cfx: i32) -> [i32; 4] {
    [
        quadrant(joints_deg[0]),
        quadrant(joints_deg[3]),
        quadrant(joints_deg[5]),
        cfx,
    ]
}

impl Robot {
    /// confdata [cf1, cf4, cf6, cfx] at these axis angles (degrees).
    pub fn confdata(&self, joints_deg: &[f64; 6]) -> [i32; 4] {
        with_cfx(joints_deg, self.cfx(joints_deg))
    }

    /// cfx alone: it depends on axes 1 to 5 and not on whole turns of any axis.
    fn cfx(&self, joints_deg: &[f64; 6]) -> i32 {
        let frames = self.joint_frames(joints_deg);
        let wrist = Point3::from(self.wrist_centre(&frames));
        let in_axis1 = frames[1].inverse_transform_point(&wrist);
        let in_lower_arm = frames[2].inverse_transform_point(&wrist);
        let behind_axis1 = in_axis1.coords.dot(&self.front_axis1) < 0.0;
        let behind_lower_arm = in_lower_arm.coords.dot(&self.front_lower_arm) < 0.0;
        let axis5_negative = joints_deg[4] < 0.0;
        4 * behind_axis1 as i32 + 2 * behind_lower_arm as i32 + axis5_negative as i32
    }

    /// True when every axis is within its limits (to floating-point slack).
    pub fn within_limits(&self, joints_deg: &[f64; 6]) -> bool {
        joints_deg
            .iter()
            .zip(self.limits_deg())
            .all(|(q, (lo, hi))| *q >= lo - LIMIT_SLACK_DEG && *q <= hi + LIMIT_SLACK_DEG)
    }

    /// The first axis (0-based) outside its limits, if any.
    pub fn first_joint_outside(&self, joints_deg: &[f64; 6]) -> Option<usize> {
        joints_deg
            .iter()
            .zip(self.limits_deg())
            .position(|(q, (lo, hi))| *q < lo - LIMIT_SLACK_DEG || *q > hi + LIMIT_SLACK_DEG)
    }

    /// Every solution for `base_from_tool0` (mm) within the joint limits, the ±360° turns of
    /// any axis included where the limits allow them. Empty when the pose is out of reach
    /// or only reachable outside the limits. At a wrist singularity (axis 5 at 0) the
    /// solver returns one representative split between axes 4 and 6.
    pub fn ik(&self, base_from_tool0: &Pose) -> Vec<IkSolution> {
        let mut out: Vec<IkSolution> = Vec::with_capacity(16);
        for rad in self.opw.inverse(&convert::to_opw(base_from_tool0)) {
            if !rad.iter().all(|a| a.is_finite()) {
                continue;
            }
            let deg = convert::rad_to_deg6(&rad);
            self.push_turns(&deg, &mut out);
        }
        out
    }

    /// The closed-form solutions with no joint limits applied (angles in (−180°, 180°]):
    /// what a pose would need, to say which axis stops it.
    pub fn ik_unlimited(&self, base_from_tool0: &Pose) -> Vec<[f64; 6]> {
        self.opw
            .inverse(&convert::to_opw(base_from_tool0))
            .into_iter()
            .filter(|r| r.iter().all(|a| a.is_finite()))
            .map(|r| convert::rad_to_deg6(&r))
            .collect()
    }

    /// Every combination of ±360° turns of `deg` within the limits, unless already present.
    fn push_turns(&self, deg: &[f64; 6], out: &mut Vec<IkSolution>) {
        let limits = self.limits_deg();
        let mut options: [[f64; 5]; 6] = [[f64::NAN; 5]; 6];
        let mut counts = [0usize; 6];
        for i in 0..6 {
            let (lo, hi) = limits[i];
            for k in -2..=2 {
                let v = deg[i] + 360.0 * k as f64;
                if v >= lo - LIMIT_SLACK_DEG && v <= hi + LIMIT_SLACK_DEG {
                    options[i][counts[i]] = v;
                    counts[i] += 1;
                }
            }
            if counts[i] == 0 {
                return;
            }
        }
        // Whole turns leave cfx as it is: one evaluation per closed-form solution.
        let cfx = self.cfx(deg);
        let mut idx = [0usize; 6];
        loop {
            let joints: [f64; 6] = std::array::from_fn(|i| options[i][idx[i]]);
            let duplicate = out.iter().any(|s| {
                s.joints_deg
                    .iter()
                    .zip(&joints)
                    .all(|(a, b)| (a - b).abs() < 1e-9)
            });
            if !duplicate {
                out.push(IkSolution {
                    joints_deg: joints,
                    confdata: with_cfx(&joints, cfx),
                });
            }
            // Next combination (odometer over the per-axis options).
            let mut i = 0;
            loop {
                if i == 6 {
                    return;
                }
                idx[i] += 1;
                if idx[i] < counts[i] {
                    break;
                }
                idx[i] = 0;
                i += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn calibration_position() {
        let robot = Robot::default_irb120();
        let p = robot.fk(&[0.0; 6]);
        // Wrist centre 302 mm forward and 630 mm up; the flange 72 mm further forward.
        assert!((p.translation.vector - Vector3::new(374.0, 0.0, 630.0)).norm() < 1e-9);
        // ABB tool0 at calibration: z forward, x down.
        assert!((p.rotation * Vector3::z() - Vector3::x()).norm() < 1e-12);
        assert!((p.rotation * Vector3::x() + Vector3::z()).norm() < 1e-12);
        assert_eq!(confdata(&[0.0; 6]), [0, 0, 0, 0]);
    }

    #[test]
    fn quadrants_follow_the_manual() {
        assert_eq!(quadrant(0.0), 0);
        assert_eq!(quadrant(89.9), 0);
        assert_eq!(quadrant(90.0), 1);
        assert_eq!(quadrant(-0.1), -1);
        assert_eq!(quadrant(-90.1), -2);
        assert_eq!(quadrant(399.0), 4);
        let c = confdata(&[-100.0, 0.0, 0.0, 170.0, -10.0, -300.0]);
        assert_eq!(&c[..3], &[-2, 1, -4]);
        assert_eq!(c[3], 1, "axis 5 negative, wrist in front");
    }

    #[test]
    fn cfx_wrist_behind_axis1_and_lower_arm() {
        // Lower arm tilted far back (j2 = −100°) with the forearm level puts the wrist
        // behind axis 1 but still in front of the lower arm.
        assert_eq!(confdata(&[0.0, -100.0, 0.0, 0.0, 30.0, 0.0])[3], 4);
        // Forearm folded up beyond the lower arm line (j3 = −110°: 302 cos − 70 sin > 0?
        // 302·cos(−110°) + 70·sin(−110°) = −103 − 66 < 0) puts the wrist behind the lower arm.
        assert_eq!(confdata(&[0.0, 0.0, -110.0, 0.0, 30.0, 0.0])[3], 6);
        assert_eq!(confdata(&[0.0, 60.0, -110.0, 0.0, -30.0, 0.0])[3], 3);
    }
}
