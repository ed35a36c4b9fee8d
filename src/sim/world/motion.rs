//! The arm's motion in the simulated cell: each sample checked against the joint limits
//! and the collider and recorded in the trajectory, joint interpolation timed by the axes'
//! top speeds, and the IK solution with the programmed confdata nearest the present axes.

use super::{
    err, pose_of, Sample, World, EV_COLLISION, EV_CONFIG, EV_JOINT_LIMIT, EV_OUT_OF_REACH,
    JOINT_STEP_DEG,
};
use crate::geometry::Pose;
use crate::rapid::interp::{unit, CartesianMove};
use crate::rapid::MachineError;
use nalgebra::Translation3;

/// Slack at quadrant borders: an axis at 0° (or 90°, ...) computed as -1e-12 is in both
/// quadrants it touches, as a controller rounding its own solution would treat it.
const QUADRANT_SLACK_DEG: f64 = 1e-6;

/// True when `joints` (with confdata `have`) satisfy the programmed confdata `want`.
pub(super) fn conf_matches(joints: &[f64; 6], have: [i32; 4], want: [i32; 4]) -> bool {
    if have == want {
        return true;
    }
    if have[3] != want[3] {
        return false;
    }
    [(0usize, 0usize), (3, 1), (5, 2)].iter().all(|&(axis, k)| {
        let lo = 90.0 * want[k] as f64 - QUADRANT_SLACK_DEG;
        let hi = 90.0 * (want[k] + 1) as f64 + QUADRANT_SLACK_DEG;
        (lo..=hi).contains(&joints[axis])
    })
}

impl World {
    /// Checks one sample for collision and records it.
    pub(super) fn visit(&mut self, joints: [f64; 6], t: f64) -> Result<(), MachineError> {
        if let Some(axis) = self.robot().first_joint_outside(&joints) {
            return Err(err(
                EV_JOINT_LIMIT,
                format!("joint {} out of range at {:.3}°", axis + 1, joints[axis]),
            ));
        }
        let held = self.held.as_ref().map(|h| &h.solids);
        if let Some(c) = self.cell.collider.check(&joints, self.opening(), held) {
            self.joints = joints;
            self.trajectory.push(Sample {
                t,
                joints_deg: joints,
            });
            let exempt: Vec<String> = self
                .exempt
                .iter()
                .map(|(a, b)| format!("{a}~{b}"))
                .collect();
            return Err(err(
                EV_COLLISION,
                format!("{c} (colinear, not checked: {})", exempt.join(", ")),
            ));
        }
        self.joints = joints;
        self.trajectory.push(Sample {
            t,
            joints_deg: joints,
        });
        Ok(())
    }

    /// Joint interpolation from here to `to`, taking at least the axes' top speeds allow.
    pub(super) fn joint_motion(
        &mut self,
        to: [f64; 6],
        min_time_s: f64,
    ) -> Result<(), MachineError> {
        let from = self.joints;
        let max_speed = self.robot().max_speed_deg_s();
        let mut dur = min_time_s;
        let mut largest: f64 = 0.0;
        for i in 0..6 {
            let d = (to[i] - from[i]).abs();
            largest = largest.max(d);
            if max_speed[i] > 0.0 {
                dur = dur.max(d / max_speed[i]);
            }
        }
        let n = ((largest / JOINT_STEP_DEG).ceil() as usize).max(1);
        let t0 = self.time_s;
        for k in 1..=n {
            let s = k as f64 / n as f64;
            let q: [f64; 6] = std::array::from_fn(|i| from[i] + s * (to[i] - from[i]));
            self.visit(q, t0 + s * dur)?;
        }
        self.joints = to;
        self.advance(dur);
        Ok(())
    }

    /// The axis angles reaching `base_from_tcp`, with the programmed configuration when
    /// `conf` is given, nearest to the present ones.
    pub(super) fn solve(
        &self,
        base_from_tcp: &Pose,
        tool0_from_tcp: &Pose,
        conf: Option<[i32; 4]>,
    ) -> Result<[f64; 6], MachineError> {
        let base_from_tool0 = base_from_tcp * tool0_from_tcp.inverse();
        let sols = self.robot().ik(&base_from_tool0);
        if sols.is_empty() {
            let p = base_from_tcp.translation.vector;
            return Err(err(
                EV_OUT_OF_REACH,
                format!(
                    "position outside reach: TCP at [{:.3}, {:.3}, {:.3}] in the base frame",
                    p.x, p.y, p.z
                ),
            ));
        }
        let dist = |q: &[f64; 6]| -> f64 {
            q.iter()
                .zip(&self.joints)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        };
        sols.iter()
            .filter(|s| conf.is_none_or(|c| conf_matches(&s.joints_deg, s.confdata, c)))
            .min_by(|a, b| dist(&a.joints_deg).total_cmp(&dist(&b.joints_deg)))
            .map(|s| s.joints_deg)
            .ok_or_else(|| {
                let have: Vec<_> = sols.iter().map(|s| s.confdata).collect();
                err(
                    EV_CONFIG,
                    format!(
                        "position not reachable with confdata {:?} (reachable with {have:?})",
                        conf.unwrap_or_default()
                    ),
                )
            })
    }

    pub(super) fn base_from_tcp(m: &CartesianMove) -> Pose {
        let base_from_obj = pose_of(&m.wobj.uframe) * pose_of(&m.wobj.oframe);
        let t = &m.to;
        base_from_obj
            * Pose::from_parts(
                Translation3::new(t.trans[0], t.trans[1], t.trans[2]),
                unit(&t.rot),
            )
    }

    pub(super) fn check_tool(m_tool_robhold: bool) -> Result<(), MachineError> {
        if m_tool_robhold {
            Ok(())
        } else {
            Err(err(
                40204,
                "stationary tools (robhold FALSE) are not simulated",
            ))
        }
    }
}
