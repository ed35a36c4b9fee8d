//! Checked motions: a straight TCP line tracked through the IK sample by sample (reach,
//! limits, one configuration kept, no collision), and a joint move sampled in joint space
//! (no collision). Failures come back as the reason in words.

use crate::arm::collision::{CellCollider, HeldPart};
use crate::arm::{IkSolution, Robot};
use crate::geometry::Pose;

/// How a transit goes: through `vias` by joint moves, the last leg into the end a joint move
/// or, with `linear_end`, a straight line down from the last via.
#[derive(Debug, Clone)]
pub(crate) struct Route {
    pub vias: Vec<(Pose, [f64; 6])>,
    pub linear_end: bool,
}

/// Why a motion cannot be made; `blocker` names the placed part in the way, if one is.
#[derive(Debug, Clone)]
pub(crate) struct Why {
    pub reason: String,
    pub blocker: Option<String>,
}

impl From<String> for Why {
    fn from(reason: String) -> Why {
        Why {
            reason,
            blocker: None,
        }
    }
}

impl From<crate::arm::collision::Collision> for Why {
    fn from(c: crate::arm::collision::Collision) -> Why {
        Why {
            reason: c.to_string(),
            blocker: c.placed_part.clone(),
        }
    }
}

/// Largest axis change allowed between two samples of a linear move, degrees per mm of
/// TCP travel (with a floor): more is the wrist or the elbow turning over.
const JUMP_DEG_PER_MM: f64 = 3.0;
const JUMP_FLOOR_DEG: f64 = 5.0;

pub(crate) struct Mover<'a> {
    pub robot: &'a Robot,
    pub base_from_world: Pose,
    pub tcp_from_tool0: Pose,
    pub linear_step_mm: f64,
    pub joint_step_deg: f64,
}

fn max_diff(a: &[f64; 6], b: &[f64; 6]) -> (usize, f64) {
    (0..6)
        .map(|i| (i, (a[i] - b[i]).abs()))
        .fold((0, 0.0), |m, x| if x.1 > m.1 { x } else { m })
}

impl Mover<'_> {
    pub fn base_from_tool0(&self, world_from_tcp: &Pose) -> Pose {
        self.base_from_world * world_from_tcp * self.tcp_from_tool0
    }

    /// The IK solutions at a TCP target, or why there are none.
    pub fn solutions(&self, world_from_tcp: &Pose) -> Result<Vec<IkSolution>, String> {
        let sols = self.robot.ik(&self.base_from_tool0(world_from_tcp));
        if sols.is_empty() {
            Err(self.unreachable_reason(world_from_tcp, None))
        } else {
            Ok(sols)
        }
    }

    /// "outside reach", or the axis whose limit stops the solution nearest `near`.
    pub fn unreachable_reason(&self, world_from_tcp: &Pose, near: Option<&[f64; 6]>) -> String {
        let raw = self
            .robot
            .ik_unlimited(&self.base_from_tool0(world_from_tcp));
        let limits = self.robot.limits_deg();
        let outside = |q: &[f64; 6]| {
            (0..6)
                .filter(|&i| q[i] < limits[i].0 || q[i] > limits[i].1)
                .collect::<Vec<_>>()
        };
        let best = raw.iter().min_by(|a, b| {
            let key = |q: &[f64; 6]| {
                (
                    outside(q).len(),
                    near.map(|n| max_diff(q, n).1).unwrap_or(0.0),
                )
            };
            key(a).partial_cmp(&key(b)).unwrap()
        });
        match best {
            None => "outside reach".to_string(),
            Some(q) => {
                let i = outside(q).first().copied().unwrap_or(0);
                let (lo, hi) = limits[i];
                format!(
                    "joint {} at its limit (needs {:.1}°, limits {:.0}°..{:.0}°)",
                    i + 1,
                    q[i],
                    lo,
                    hi
                )
            }
        }
    }

    /// Tracks a straight TCP line from `from` (reached at `start`) to `to`, checking every
    /// sample; returns the axis angles at `to`.
    pub fn linear(
        &self,
        collider: &CellCollider,
        start: &[f64; 6],
        from: &Pose,
        to: &Pose,
        opening: f64,
        held: Option<&HeldPart>,
    ) -> Result<[f64; 6], Why> {
        let dist = (to.translation.vector - from.translation.vector).norm();
        let angle = from.rotation.angle_to(&to.rotation).to_degrees();
        let n = ((dist / self.linear_step_mm)
            .max(angle / self.joint_step_deg)
            .ceil() as usize)
            .max(1);
        let jump = JUMP_FLOOR_DEG.max(JUMP_DEG_PER_MM * dist / n as f64);
        let start_cfx = self.robot.confdata(start)[3];
        let mut q = *start;
        for i in 1..=n {
            let s = i as f64 / n as f64;
            let p = Pose::from_parts(
                (from.translation.vector.lerp(&to.translation.vector, s)).into(),
                from.rotation.slerp(&to.rotation, s),
            );
            let sols = self.robot.ik(&self.base_from_tool0(&p));
            let Some(next) = sols.iter().min_by(|a, b| {
                max_diff(&a.joints_deg, &q)
                    .1
                    .partial_cmp(&max_diff(&b.joints_deg, &q).1)
                    .unwrap()
            }) else {
                return Err(self.unreachable_reason(&p, Some(&q)).into());
            };
            let (axis, d) = max_diff(&next.joints_deg, &q);
            if d > jump {
                return Err(format!(
                    "configuration change along a linear move (axis {} would turn {:.0}° at \
                     {:.1} of {:.1} mm)",
                    axis + 1,
                    d,
                    s * dist,
                    dist
                )
                .into());
            }
            if next.confdata[3] != start_cfx {
                return Err(format!(
                    "configuration change along a linear move (cfx {} to {} at {:.1} of \
                     {:.1} mm)",
                    start_cfx,
                    next.confdata[3],
                    s * dist,
                    dist
                )
                .into());
            }
            q = next.joints_deg;
            if let Some(c) = collider.check(&q, opening, held) {
                return Err(c.into());
            }
        }
        Ok(q)
    }

    /// A joint move from `from` to `to`, collision-checked every `joint_step_deg`.
    pub fn joint(
        &self,
        collider: &CellCollider,
        from: &[f64; 6],
        to: &[f64; 6],
        opening: f64,
        held: Option<&HeldPart>,
    ) -> Result<(), Why> {
        let (_, d) = max_diff(from, to);
        let n = ((d / self.joint_step_deg).ceil() as usize).max(1);
        for i in 1..=n {
            let s = i as f64 / n as f64;
            let q: [f64; 6] = std::array::from_fn(|k| from[k] + (to[k] - from[k]) * s);
            if let Some(c) = collider.check(&q, opening, held) {
                return Err(c.into());
            }
        }
        Ok(())
    }

    /// A move from `from` to `to`: a straight joint move if that is free, else joint moves
    /// through one or two via points lifted `clearance` mm straight up from either end; and
    /// when `linear_end` allows it, joint moves to the point above `to` and a straight line
    /// down into `to` (for an end that touches what it rests on, where the last degrees of
    /// a joint move would dip into it).
    #[allow(clippy::too_many_arguments)]
    pub fn transit(
        &self,
        collider: &CellCollider,
        from: (&Pose, &[f64; 6]),
        to: (&Pose, &[f64; 6]),
        opening: f64,
        held: Option<&HeldPart>,
        clearance: f64,
        linear_end: bool,
    ) -> Result<Route, Why> {
        let direct = match self.joint(collider, from.1, to.1, opening, held) {
            Ok(()) => {
                return Ok(Route {
                    vias: Vec::new(),
                    linear_end: false,
                })
            }
            Err(w) => w,
        };
        let lift = |p: &Pose, near: &[f64; 6]| -> Option<(Pose, [f64; 6])> {
            let lifted = Pose::translation(0.0, 0.0, clearance) * p;
            let sols = self.robot.ik(&self.base_from_tool0(&lifted));
            sols.iter()
                .min_by(|a, b| {
                    max_diff(&a.joints_deg, near)
                        .1
                        .partial_cmp(&max_diff(&b.joints_deg, near).1)
                        .unwrap()
                })
                .map(|s| (lifted, s.joints_deg))
        };
        let a = lift(from.0, from.1);
        let b = lift(to.0, to.1);
        let options: Vec<Vec<(Pose, [f64; 6])>> = [
            a.iter().cloned().collect(),
            b.iter().cloned().collect(),
            a.iter().chain(b.iter()).cloned().collect(),
        ]
        .into_iter()
        .filter(|v: &Vec<_>| !v.is_empty())
        .collect();
        'option: for vias in &options {
            let mut q = *from.1;
            for (_, v) in vias {
                if self.joint(collider, &q, v, opening, held).is_err() {
                    continue 'option;
                }
                q = *v;
            }
            if self.joint(collider, &q, to.1, opening, held).is_ok() {
                return Ok(Route {
                    vias: vias.clone(),
                    linear_end: false,
                });
            }
        }
        if let (true, Some(above)) = (linear_end, b) {
            let starts: [Vec<(Pose, [f64; 6])>; 2] = [Vec::new(), a.into_iter().collect()];
            'start: for mut vias in starts {
                vias.push(above);
                let mut q = *from.1;
                for (_, v) in &vias {
                    if self.joint(collider, &q, v, opening, held).is_err() {
                        continue 'start;
                    }
                    q = *v;
                }
                // The line must arrive in the very configuration chosen for `to`.
                match self.linear(collider, &above.1, &above.0, to.0, opening, held) {
                    Ok(end) if max_diff(&end, to.1).1 < 1e-6 => {
                        return Ok(Route {
                            vias,
                            linear_end: true,
                        })
                    }
                    _ => continue,
                }
            }
        }
        Err(direct)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::collision::GripperGeometry;
    use crate::geometry::solid::{Solid, SolidKind};
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn setup() -> (Robot, CellCollider) {
        let robot = Robot::default_irb120();
        let gripper = GripperGeometry {
            tool0_from_tcp: Pose::translation(0.0, 0.0, 100.0),
            body: vec![],
            finger_width: 16.0,
            finger_thickness: 8.0,
            finger_length: 40.0,
            finger_tip_past_tcp: 2.0,
            max_opening: 40.0,
        };
        let table = Solid {
            kind: SolidKind::Box {
                half: Vector3::new(100.0, 100.0, 10.0),
            },
            pose: Pose::translation(0.0, 0.0, -2000.0),
        };
        let c = CellCollider::new(robot.clone(), Pose::identity(), table, gripper, vec![], &[]);
        (robot, c)
    }

    fn mover(robot: &Robot) -> Mover<'_> {
        Mover {
            robot,
            base_from_world: Pose::identity(),
            tcp_from_tool0: Pose::translation(0.0, 0.0, -100.0),
            linear_step_mm: 1.0,
            joint_step_deg: 1.0,
        }
    }

    fn down_at(x: f64, y: f64, z: f64) -> Pose {
        Pose::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        )
    }

    #[test]
    fn unreachable_poses_say_why() {
        let (robot, _) = setup();
        let m = mover(&robot);
        assert_eq!(
            m.solutions(&down_at(900.0, 0.0, 100.0)).unwrap_err(),
            "outside reach"
        );
        // Straight behind the base: axis 1 would need 180°, the arm bent over backwards
        // would need axis 2 or 3 past their limits.
        let e = m.solutions(&down_at(-400.0, 0.0, 100.0)).unwrap_err();
        assert!(e.starts_with("joint ") && e.contains("at its limit"), "{e}");
    }

    #[test]
    fn a_line_through_the_wrist_singularity_is_a_configuration_change() {
        let (robot, c) = setup();
        let m = mover(&robot);
        // TCP pointing straight forward as at the calibration position, where axis 5 is 0
        // (tool axis along the forearm): a vertical line through that height makes axis 5
        // change sign, the wrist turning over.
        let at = |z: f64| {
            Pose::from_parts(
                Translation3::new(474.0, 0.0, z),
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2),
            )
        };
        let from = at(580.0);
        let start = m.solutions(&from).unwrap();
        let q0 = start
            .iter()
            .find(|s| s.confdata[3] < 2)
            .expect("front, elbow up");
        let e = m
            .linear(&c, &q0.joints_deg, &from, &at(680.0), 40.0, None)
            .unwrap_err();
        assert!(
            e.reason
                .starts_with("configuration change along a linear move"),
            "{}",
            e.reason
        );
        // A line that stays on one side of it is clean.
        m.linear(&c, &q0.joints_deg, &from, &at(540.0), 40.0, None)
            .unwrap_or_else(|e| panic!("{}", e.reason));
    }
}
