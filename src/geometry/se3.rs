//! SE(3) helpers: the retraction used by every optimiser, SO(3) exp/log and the right
//! Jacobian the observation residual needs to stay exact away from small angles.

use nalgebra::{Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3, Vector6};

/// Tolerance on unit quaternions, normals and directions at every interface (formats.md
/// §0): readers reject what is further off and never renormalise.
pub const UNIT_TOL: f64 = 1e-6;

/// `q` (w first) as a unit quaternion kept exactly as written, or, when its norm is off 1
/// by more than `UNIT_TOL`, the message every reader gives.
pub fn unit_quaternion(q: Quaternion<f64>) -> Result<UnitQuaternion<f64>, String> {
    let norm = q.norm();
    if (norm - 1.0).abs() > UNIT_TOL {
        return Err(format!(
            "quaternion must be unit (norm within {UNIT_TOL:e} of 1), found norm {norm}"
        ));
    }
    Ok(UnitQuaternion::new_unchecked(q))
}

/// A rigid transform; named by what it maps, e.g. `world_from_part`.
pub type Pose = Isometry3<f64>;

pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

pub fn so3_exp(w: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*w)
}

/// Rotation vector of `q`, angle in [0, π].
pub fn so3_log(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    q.scaled_axis()
}

/// `(t + δt, R·Exp(δθ))` with δ = [δt; δθ].
pub fn retract(pose: &Pose, delta: &Vector6<f64>) -> Pose {
    let dt = Vector3::new(delta[0], delta[1], delta[2]);
    let dw = Vector3::new(delta[3], delta[4], delta[5]);
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + dt),
        pose.rotation * so3_exp(&dw),
    )
}

/// Inverse of the right Jacobian of SO(3): d Log(R0·Exp(δ)) = Jr⁻¹(Log R0) δ.
pub fn right_jacobian_inv(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta = phi.norm();
    let k = skew(phi);
    if theta < 1e-5 {
        return Matrix3::identity() + 0.5 * k + (1.0 / 12.0) * k * k;
    }
    let c = 1.0 / (theta * theta) - (1.0 + theta.cos()) / (2.0 * theta * theta.sin());
    Matrix3::identity() + 0.5 * k + c * k * k
}

/// Rotation distance ‖Rᵀ·R_g − I‖_F of eq. 16.
pub fn rotation_frobenius_error(r: &UnitQuaternion<f64>, r_g: &UnitQuaternion<f64>) -> f64 {
    let m = r.to_rotation_matrix().matrix().transpose() * r_g.to_rotation_matrix().matrix();
    (m - Matrix3::identity()).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn right_jacobian_inverse_matches_finite_differences() {
        let phi = Vector3::new(0.4, -0.9, 0.3);
        let r0 = so3_exp(&phi);
        let j = right_jacobian_inv(&phi);
        let h = 1e-6;
        for c in 0..3 {
            let mut d = Vector3::zeros();
            d[c] = h;
            let plus = so3_log(&(r0 * so3_exp(&d)));
            let minus = so3_log(&(r0 * so3_exp(&-d)));
            let col = (plus - minus) / (2.0 * h);
            assert!((col - j.column(c)).norm() < 1e-6, "column {c}");
        }
    }

    #[test]
    fn retract_moves_translation_in_world_and_rotation_in_part_axes() {
        let p = Isometry3::from_parts(
            Translation3::new(1.0, 2.0, 3.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        let q = retract(&p, &Vector6::new(1.0, 0.0, 0.0, 0.1, 0.0, 0.0));
        assert!((q.translation.vector - Vector3::new(2.0, 2.0, 3.0)).norm() < 1e-12);
        let expected = p.rotation * UnitQuaternion::from_scaled_axis(Vector3::new(0.1, 0.0, 0.0));
        assert!(q.rotation.angle_to(&expected) < 1e-12);
    }
}
