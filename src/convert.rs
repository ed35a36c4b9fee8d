//! Every conversion between this crate's math (nalgebra, millimetres, degrees at the API)
//! and the other libraries' (urdf-rs: metres and roll-pitch-yaw radians; rs-opw-kinematics:
//! glam 0.32, metres, radians; parry3d-f64: glam 0.33 through glamx, millimetres here) lives
//! in this one module, so a unit or convention slip has one place to hide.

use crate::geometry::Pose;
use nalgebra::{Quaternion, Translation3, UnitQuaternion, Vector3};

pub const MM_PER_M: f64 = 1000.0;

/// A URDF `<origin xyz rpy>` (metres; fixed-axis roll about x, then pitch about y, then yaw
/// about z, i.e. R = Rz(yaw)·Ry(pitch)·Rx(roll)) as a pose in millimetres.
pub fn urdf_origin(xyz: &[f64; 3], rpy: &[f64; 3]) -> Pose {
    Pose::from_parts(
        Translation3::new(xyz[0] * MM_PER_M, xyz[1] * MM_PER_M, xyz[2] * MM_PER_M),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// A length in URDF metres as millimetres.
pub fn urdf_length(m: f64) -> f64 {
    m * MM_PER_M
}

pub fn deg_to_rad6(deg: &[f64; 6]) -> [f64; 6] {
    deg.map(f64::to_radians)
}

pub fn rad_to_deg6(rad: &[f64; 6]) -> [f64; 6] {
    rad.map(f64::to_degrees)
}

/// nalgebra pose (mm) → rs-opw-kinematics pose (glam, metres).
pub fn to_opw(pose: &Pose) -> rs_opw_kinematics::kinematic_traits::Pose {
    use rs_opw_kinematics::glam::{DQuat, DVec3};
    let t = pose.translation.vector / MM_PER_M;
    let q = pose.rotation.quaternion();
    rs_opw_kinematics::kinematic_traits::Pose {
        translation: DVec3::new(t.x, t.y, t.z),
        rotation: DQuat::from_xyzw(q.i, q.j, q.k, q.w),
    }
}

/// rs-opw-kinematics pose (glam, metres) → nalgebra pose (mm).
pub fn from_opw(pose: &rs_opw_kinematics::kinematic_traits::Pose) -> Pose {
    let t = pose.translation * MM_PER_M;
    let q = pose.rotation;
    Pose::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.x, q.y, q.z)),
    )
}

/// nalgebra pose → parry3d-f64 pose; both in millimetres.
pub fn to_parry(pose: &Pose) -> parry3d_f64::math::Pose {
    use parry3d_f64::math::{Rot3, Vector};
    let t = pose.translation.vector;
    let q = pose.rotation.quaternion();
    parry3d_f64::math::Pose::from_parts(
        Vector::new(t.x, t.y, t.z),
        Rot3::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// Half extents for parry's cuboid.
pub fn to_parry_vector(v: &Vector3<f64>) -> parry3d_f64::math::Vector {
    parry3d_f64::math::Vector::new(v.x, v.y, v.z)
}

/// parry's cylinders stand on their y axis, the catalogue's and URDF's on z: the pose that
/// turns parry's into ours (a quarter turn about x takes y to z).
pub fn parry_cylinder_fix() -> Pose {
    Pose::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opw_round_trip_keeps_pose() {
        let p = Pose::from_parts(
            Translation3::new(300.0, -20.0, 450.0),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
        );
        let back = from_opw(&to_opw(&p));
        assert!((back.translation.vector - p.translation.vector).norm() < 1e-9);
        assert!(back.rotation.angle_to(&p.rotation) < 1e-12);
    }

    #[test]
    fn rpy_is_fixed_axis_xyz() {
        // rpy (0, π/2, 0) takes x to −z: ABB's tool0 at the calibration position.
        let p = urdf_origin(&[0.0; 3], &[0.0, std::f64::consts::FRAC_PI_2, 0.0]);
        let x = p.rotation * Vector3::x();
        assert!((x - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        let p = urdf_origin(&[0.0; 3], &[0.1, 0.2, 0.3]);
        let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.2)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.1);
        assert!(p.rotation.angle_to(&r) < 1e-12);
    }
}
