//! The robot model read from a URDF: the serial chain of six revolute joints (fixed joints
//! folded into their neighbours), limits, speeds and per-link collision solids.

use super::ArmError;
use crate::convert;
use crate::geometry::solid::SolidKind;
use crate::geometry::Pose;
use nalgebra::{Unit, UnitQuaternion, Vector3};
use rs_opw_kinematics::kinematics_impl::OPWKinematics;
use rs_opw_kinematics::parameters::opw_kinematics::Parameters;

/// The URDF this crate ships: the IRB 120-3/0.58.
pub const IRB120_URDF: &str = include_str!("../../robots/irb120_3_58.urdf");
const IRB120_FILE: &str = "robots/irb120_3_58.urdf";

/// One collision solid of a link, in the link's frame.
#[derive(Debug, Clone)]
pub struct LinkSolid {
    /// Index into `Robot::link_names`.
    pub link: usize,
    pub link_from_solid: Pose,
    pub kind: SolidKind,
}

/// A serial 6R arm.
#[derive(Debug, Clone)]
pub struct Robot {
    pub name: String,
    /// Every link of the chain from the root, fixed ones included, in chain order.
    pub link_names: Vec<String>,
    /// Per link: how many revolute joints lie between the root and it (0..=6), and its
    /// pose in the frame right after that joint.
    link_attach: Vec<(usize, Pose)>,
    /// `parent_from_joint` at zero angle, for joint i in the frame after joint i−1.
    joint_origins: [Pose; 6],
    axes: [Unit<Vector3<f64>>; 6],
    /// Index of the tool0 link (named `tool0`, else the last link).
    tool0_link: usize,
    limits_deg: [(f64, f64); 6],
    max_speed_deg_s: [f64; 6],
    pub solids: Vec<LinkSolid>,
    pub(super) opw: OPWKinematics,
    /// Unit "forward" directions for confdata's cfx, in the frames after joints 1 and 2.
    pub(super) front_axis1: Vector3<f64>,
    pub(super) front_lower_arm: Vector3<f64>,
    /// Index of the link whose origin is the wrist centre (after joint 5).
    wrist_link_joint: usize,
}

impl Robot {
    /// The IRB 120 of `robots/irb120_3_58.urdf`, compiled in.
    pub fn default_irb120() -> Robot {
        Robot::from_urdf_str(IRB120_URDF, IRB120_FILE).expect("the shipped URDF loads")
    }

    /// Reads a URDF: it must be one serial chain from its root with exactly six revolute
    /// joints (fixed joints allowed anywhere), and its kinematics must be the IRB 120-3/0.58
    /// the closed-form IK is built for (checked against the chain at sample angles).
    pub fn from_urdf_str(text: &str, file: &str) -> Result<Robot, ArmError> {
        let urdf = urdf_rs::read_from_string(text).map_err(|e| ArmError::Load {
            file: file.to_string(),
            message: e.to_string(),
        })?;
        let bad = |message: String| ArmError::NotSerial6R {
            file: file.to_string(),
            message,
        };
        let children: Vec<&str> = urdf.joints.iter().map(|j| j.child.link.as_str()).collect();
        let roots: Vec<&urdf_rs::Link> = urdf
            .links
            .iter()
            .filter(|l| !children.contains(&l.name.as_str()))
            .collect();
        let root = match roots.as_slice() {
            [r] => *r,
            [] => return Err(bad("no root link (the joints form a loop)".into())),
            many => {
                return Err(bad(format!(
                    "{} root links ({}), expected one",
                    many.len(),
                    many.iter()
                        .map(|l| l.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                )))
            }
        };

        let mut link_names = vec![root.name.clone()];
        let mut link_attach = vec![(0usize, Pose::identity())];
        let mut joint_origins = [Pose::identity(); 6];
        let mut axes = [Vector3::z_axis(); 6];
        let mut limits_deg = [(0.0, 0.0); 6];
        let mut max_speed_deg_s = [0.0; 6];
        let mut revolute = 0usize;
        // Pose of the current link in the frame after the last revolute joint.
        let mut after_joint_from_link = Pose::identity();
        let mut current = root.name.clone();
        loop {
            let next: Vec<&urdf_rs::Joint> = urdf
                .joints
                .iter()
                .filter(|j| j.parent.link == current)
                .collect();
            let joint = match next.as_slice() {
                [] => break,
                [j] => *j,
                _ => {
                    return Err(bad(format!(
                        "link `{current}` has {} child joints; a serial chain has one",
                        next.len()
                    )))
                }
            };
            let origin = convert::urdf_origin(&joint.origin.xyz, &joint.origin.rpy);
            match joint.joint_type {
                urdf_rs::JointType::Fixed => {
                    after_joint_from_link *= origin;
                }
                urdf_rs::JointType::Revolute => {
                    if revolute == 6 {
                        return Err(bad(format!(
                            "joint `{}` is a seventh revolute joint",
                            joint.name
                        )));
                    }
                    let axis = Vector3::from(*joint.axis.xyz);
                    if axis.norm() < 1e-9 {
                        return Err(bad(format!("joint `{}` has a zero axis", joint.name)));
                    }
                    let (lo, hi) = (joint.limit.lower, joint.limit.upper);
                    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                        return Err(bad(format!(
                            "joint `{}` needs finite limits lower < upper",
                            joint.name
                        )));
                    }
                    joint_origins[revolute] = after_joint_from_link * origin;
                    axes[revolute] = Unit::new_normalize(axis);
                    limits_deg[revolute] = (lo.to_degrees(), hi.to_degrees());
                    max_speed_deg_s[revolute] = joint.limit.velocity.to_degrees();
                    revolute += 1;
                    after_joint_from_link = Pose::identity();
                }
                ref other => {
                    return Err(bad(format!(
                        "joint `{}` is {:?}; only revolute and fixed joints are allowed",
                        joint.name, other
                    )))
                }
            }
            current = joint.child.link.clone();
            link_names.push(current.clone());
            link_attach.push((revolute, after_joint_from_link));
        }
        if revolute != 6 {
            return Err(bad(format!(
                "the chain from `{}` has {revolute} revolute joints, expected 6",
                root.name
            )));
        }
        if link_names.len() != urdf.links.len() {
            return Err(bad(format!(
                "{} links are not on the chain from `{}`",
                urdf.links.len() - link_names.len(),
                root.name
            )));
        }

        let mut solids = Vec::new();
        for (index, name) in link_names.iter().enumerate() {
            let link = urdf
                .links
                .iter()
                .find(|l| &l.name == name)
                .expect("on chain");
            for c in &link.collision {
                let link_from_solid = convert::urdf_origin(&c.origin.xyz, &c.origin.rpy);
                let kind = match &c.geometry {
                    urdf_rs::Geometry::Box { size } => SolidKind::Box {
                        half: Vector3::new(
                            convert::urdf_length(size[0]) / 2.0,
                            convert::urdf_length(size[1]) / 2.0,
                            convert::urdf_length(size[2]) / 2.0,
                        ),
                    },
                    urdf_rs::Geometry::Cylinder { radius, length } => SolidKind::Cylinder {
                        radius: convert::urdf_length(*radius),
                        half_length: convert::urdf_length(*length) / 2.0,
                    },
                    urdf_rs::Geometry::Capsule { radius, length } => SolidKind::Capsule {
                        radius: convert::urdf_length(*radius),
                        half_length: convert::urdf_length(*length) / 2.0,
                    },
                    urdf_rs::Geometry::Sphere { radius } => SolidKind::Sphere {
                        radius: convert::urdf_length(*radius),
                    },
                    urdf_rs::Geometry::Mesh { filename, .. } => {
                        return Err(ArmError::Model {
                            file: file.to_string(),
                            message: format!(
                                "link `{name}`: mesh collision geometry ({filename}) is not \
                                 supported; use boxes, cylinders, capsules or spheres"
                            ),
                        })
                    }
                };
                solids.push(LinkSolid {
                    link: index,
                    link_from_solid,
                    kind,
                });
            }
        }

        let tool0_link = link_names
            .iter()
            .position(|n| n == "tool0")
            .unwrap_or(link_names.len() - 1);
        let wrist_link_joint = 5;
        let mut robot = Robot {
            name: urdf.name.clone(),
            link_names,
            link_attach,
            joint_origins,
            axes: axes.map(|a| a),
            tool0_link,
            limits_deg,
            max_speed_deg_s,
            solids,
            opw: OPWKinematics::new(Parameters::irb120_3_58()),
            front_axis1: Vector3::x(),
            front_lower_arm: Vector3::x(),
            wrist_link_joint,
        };
        robot.front_axis1 = robot.front_direction(1, file)?;
        robot.front_lower_arm = robot.front_direction(2, file)?;
        robot.check_matches_opw(file)?;
        Ok(robot)
    }

    /// Joint limits, degrees, (lower, upper) per axis.
    pub fn limits_deg(&self) -> [(f64, f64); 6] {
        self.limits_deg
    }

    /// Maximum axis speeds, degrees per second.
    pub fn max_speed_deg_s(&self) -> [f64; 6] {
        self.max_speed_deg_s
    }

    /// The frames after each revolute joint at `joints_deg`: element i is
    /// `base_from_frame_after_joint_i` (element 0 the root frame).
    pub(super) fn joint_frames(&self, joints_deg: &[f64; 6]) -> [Pose; 7] {
        let mut frames = [Pose::identity(); 7];
        for i in 0..6 {
            let rot = UnitQuaternion::from_axis_angle(&self.axes[i], joints_deg[i].to_radians());
            frames[i + 1] = frames[i] * self.joint_origins[i] * rot;
        }
        frames
    }

    /// `base_from_tool0` at the given axis angles (degrees), mm.
    pub fn fk(&self, joints_deg: &[f64; 6]) -> Pose {
        let frames = self.joint_frames(joints_deg);
        let (after, offset) = self.link_attach[self.tool0_link];
        frames[after] * offset
    }

    /// `base_from_link` of every link of the chain, by name, in chain order.
    pub fn link_poses(&self, joints_deg: &[f64; 6]) -> Vec<(String, Pose)> {
        let frames = self.joint_frames(joints_deg);
        self.link_names
            .iter()
            .zip(&self.link_attach)
            .map(|(name, (after, offset))| (name.clone(), frames[*after] * offset))
            .collect()
    }

    /// `base_from_link` of every link, in chain order (no names).
    pub fn link_poses_fast(&self, joints_deg: &[f64; 6]) -> Vec<Pose> {
        let frames = self.joint_frames(joints_deg);
        self.link_attach
            .iter()
            .map(|(after, offset)| frames[*after] * offset)
            .collect()
    }

    /// Index of the tool0 link in `link_names`.
    pub fn tool0_index(&self) -> usize {
        self.tool0_link
    }

    /// How many revolute joints lie between the root and link `index`.
    pub fn link_joint_count(&self, index: usize) -> usize {
        self.link_attach[index].0
    }

    /// The wrist centre (origin of the frame after joint 5) in the base frame.
    pub(super) fn wrist_centre(&self, frames: &[Pose; 7]) -> Vector3<f64> {
        frames[self.wrist_link_joint].translation.vector
    }

    /// In the frame after joint `j` (1 = axis 1, 2 = the lower arm), the unit direction
    /// perpendicular to the joint's axis (and, for the lower arm, to the line from joint 2 to
    /// joint 3) that points at the wrist centre in the calibration position: "in front of".
    fn front_direction(&self, j: usize, file: &str) -> Result<Vector3<f64>, ArmError> {
        let frames = self.joint_frames(&[0.0; 6]);
        let wrist = frames[j].inverse() * nalgebra::Point3::from(self.wrist_centre(&frames));
        let mut v = wrist.coords;
        let axis = self.axes[j - 1].into_inner();
        v -= axis * axis.dot(&v);
        if j == 2 {
            let lower_arm = self.joint_origins[2].translation.vector;
            if lower_arm.norm() > 1e-9 {
                let u = lower_arm.normalize();
                v -= u * u.dot(&v);
            }
        }
        if v.norm() < 1e-6 {
            return Err(ArmError::Model {
                file: file.to_string(),
                message: format!(
                    "the wrist centre lies on axis {j} at the calibration position; \
                     confdata's front/back is undefined"
                ),
            });
        }
        Ok(v.normalize())
    }

    /// The closed-form IK is the IRB 120's OPW model: refuse a URDF whose chain differs.
    fn check_matches_opw(&self, file: &str) -> Result<(), ArmError> {
        use rs_opw_kinematics::kinematic_traits::Kinematics;
        let samples: [[f64; 6]; 4] = [
            [0.0; 6],
            [30.0, -40.0, 20.0, 50.0, 60.0, -70.0],
            [-120.0, 80.0, -90.0, -150.0, -100.0, 300.0],
            [10.0, 10.0, 60.0, 100.0, 5.0, 10.0],
        ];
        for q in samples {
            let ours = self.fk(&q);
            let theirs = convert::from_opw(&self.opw.forward(&convert::deg_to_rad6(&q)));
            let dt = (ours.translation.vector - theirs.translation.vector).norm();
            let dr = ours.rotation.angle_to(&theirs.rotation);
            if dt > 1e-6 || dr > 1e-9 {
                return Err(ArmError::Model {
                    file: file.to_string(),
                    message: format!(
                        "the chain is not the IRB 120-3/0.58 the inverse kinematics solves \
                         (at joints {q:?} the tool0 pose differs by {dt:.3} mm, {:.3} deg)",
                        dr.to_degrees()
                    ),
                });
            }
        }
        Ok(())
    }
}
