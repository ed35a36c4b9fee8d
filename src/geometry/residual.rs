//! The relation residuals f of the paper: eq. 11 (a sample of plane a, mapped into part b,
//! lies on plane b) and eq. 12 (a sample of axis a lies on axis b), evaluated per sample
//! with analytic Jacobians with respect to both parts' tangent perturbations, and the
//! two-way maximum |f| of formats.md §4 that decides whether a relation holds.

use super::{skew, Pose, RelationKind};
use crate::catalog::PartType;
use nalgebra::{Matrix3, Point3, RowVector6, Vector3};

/// One scalar residual row with its derivatives with respect to δ_a and δ_b.
#[derive(Debug, Clone, Copy)]
pub struct Row {
    pub r: f64,
    pub ja: RowVector6<f64>,
    pub jb: RowVector6<f64>,
}

/// A relation between feature `fa` of part a and feature `fb` of part b; `fa`/`fb` index
/// the type's planes for coplanar and its axes for colinear.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FeaturePair {
    pub kind: RelationKind,
    pub fa: usize,
    pub fb: usize,
}

impl FeaturePair {
    pub fn swapped(self) -> Self {
        FeaturePair {
            kind: self.kind,
            fa: self.fb,
            fb: self.fa,
        }
    }
}

/// `dp`: the derivative of r with respect to the world point p = R_a s + t_a, as a world
/// vector; `dp_in_a`: the same vector in part a's axes, which the callers take once per
/// feature because `dp` does not change from sample to sample; `dq_b`: the derivatives of r
/// with respect to δt_b and δθ_b.
fn row(
    r: f64,
    dp: &Vector3<f64>,
    dp_in_a: &Vector3<f64>,
    s: &Point3<f64>,
    dq_b: (&Vector3<f64>, &Vector3<f64>),
) -> Row {
    let ja_rot = s.coords.cross(dp_in_a);
    Row {
        r,
        ja: RowVector6::new(dp.x, dp.y, dp.z, ja_rot.x, ja_rot.y, ja_rot.z),
        jb: RowVector6::new(dq_b.0.x, dq_b.0.y, dq_b.0.z, dq_b.1.x, dq_b.1.y, dq_b.1.z),
    }
}

/// Rows of eq. 11 for every sample of plane `pa` (part a) against plane `pb` (part b).
pub fn coplanar_rows(
    pa: &crate::catalog::PlaneFeature,
    world_from_a: &Pose,
    pb: &crate::catalog::PlaneFeature,
    world_from_b: &Pose,
    out: &mut Vec<Row>,
) {
    let n_b = pb.normal.into_inner();
    let d_b = pb.offset();
    let n_w = world_from_b.rotation * n_b;
    let n_in_a = world_from_a.rotation.inverse_transform_vector(&n_w);
    for s in &pa.samples {
        let p = world_from_a * s;
        let q = world_from_b.inverse_transform_point(&p);
        let r = n_b.dot(&q.coords) + d_b;
        let jt_b = -n_w;
        let jr_b = n_b.cross(&q.coords);
        out.push(row(r, &n_w, &n_in_a, s, (&jt_b, &jr_b)));
    }
}

/// Rows of eq. 12 (three per sample) for every sample of axis `aa` against axis `ab`.
pub fn colinear_rows(
    aa: &crate::catalog::AxisFeature,
    world_from_a: &Pose,
    ab: &crate::catalog::AxisFeature,
    world_from_b: &Pose,
    out: &mut Vec<Row>,
) {
    let u = ab.direction.into_inner();
    let proj = Matrix3::identity() - u * u.transpose();
    let rb_t = world_from_b
        .rotation
        .inverse()
        .to_rotation_matrix()
        .into_inner();
    // d r / d p (world) = P R_bᵀ; d r / d δt_b = -P R_bᵀ; d r / d δθ_b = P [q]×
    let dr_dp = proj * rb_t;
    let dp_rows: [Vector3<f64>; 3] = std::array::from_fn(|c| dr_dp.row(c).transpose());
    let dp_in_a = dp_rows.map(|dp| world_from_a.rotation.inverse_transform_vector(&dp));
    for s in &aa.samples {
        let p = world_from_a * s;
        let q = world_from_b.inverse_transform_point(&p);
        let r = proj * (q - ab.point);
        let dr_dthb = proj * skew(&q.coords);
        for c in 0..3 {
            let dp = &dp_rows[c];
            let jt_b = -dp;
            let jr_b = dr_dthb.row(c).transpose();
            out.push(row(r[c], dp, &dp_in_a[c], s, (&jt_b, &jr_b)));
        }
    }
}

/// Rows of one direction (samples of a on b).
pub fn relation_rows(
    pair: FeaturePair,
    type_a: &PartType,
    world_from_a: &Pose,
    type_b: &PartType,
    world_from_b: &Pose,
    out: &mut Vec<Row>,
) {
    match pair.kind {
        RelationKind::Coplanar => coplanar_rows(
            &type_a.planes[pair.fa],
            world_from_a,
            &type_b.planes[pair.fb],
            world_from_b,
            out,
        ),
        RelationKind::Colinear => colinear_rows(
            &type_a.axes[pair.fa],
            world_from_a,
            &type_b.axes[pair.fb],
            world_from_b,
            out,
        ),
    }
}

/// Rows of both directions (a on b, then b on a), all with derivatives ordered (a, b).
pub fn relation_rows_both(
    pair: FeaturePair,
    type_a: &PartType,
    world_from_a: &Pose,
    type_b: &PartType,
    world_from_b: &Pose,
    out: &mut Vec<Row>,
) {
    relation_rows(pair, type_a, world_from_a, type_b, world_from_b, out);
    let start = out.len();
    relation_rows(
        pair.swapped(),
        type_b,
        world_from_b,
        type_a,
        world_from_a,
        out,
    );
    for r in &mut out[start..] {
        std::mem::swap(&mut r.ja, &mut r.jb);
    }
}

/// |f| of formats.md §4: the largest per-sample residual over both directions (the 3-vector
/// length for colinear).
pub fn relation_residual(
    pair: FeaturePair,
    type_a: &PartType,
    world_from_a: &Pose,
    type_b: &PartType,
    world_from_b: &Pose,
) -> f64 {
    let one_way = |pair: FeaturePair, ta: &PartType, xa: &Pose, tb: &PartType, xb: &Pose| -> f64 {
        match pair.kind {
            RelationKind::Coplanar => {
                let (pa, pb) = (&ta.planes[pair.fa], &tb.planes[pair.fb]);
                pa.samples
                    .iter()
                    .map(|s| {
                        let q = xb.inverse_transform_point(&(xa * s));
                        (pb.normal.dot(&q.coords) + pb.offset()).abs()
                    })
                    .fold(0.0, f64::max)
            }
            RelationKind::Colinear => {
                let (aa, ab) = (&ta.axes[pair.fa], &tb.axes[pair.fb]);
                let u = ab.direction.into_inner();
                aa.samples
                    .iter()
                    .map(|s| {
                        let w = xb.inverse_transform_point(&(xa * s)) - ab.point;
                        (w - u * u.dot(&w)).norm()
                    })
                    .fold(0.0, f64::max)
            }
        }
    };
    one_way(pair, type_a, world_from_a, type_b, world_from_b).max(one_way(
        pair.swapped(),
        type_b,
        world_from_b,
        type_a,
        world_from_a,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalog::{AxisFeature, PlaneFeature};
    use crate::geometry::retract;
    use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector6};

    fn tilted_plane() -> PlaneFeature {
        let n = Unit::new_normalize(Vector3::new(0.2, -0.3, 1.0));
        let point = Point3::new(1.0, 2.0, 15.0);
        let e1 = n.cross(&Vector3::x()).normalize();
        let e2 = n.cross(&e1);
        let samples = [(-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 12.0)]
            .iter()
            .map(|(a, b)| point + e1 * *a + e2 * *b)
            .collect();
        PlaneFeature {
            name: "p".into(),
            normal: n,
            point,
            samples,
        }
    }

    fn tilted_axis() -> AxisFeature {
        let d = Unit::new_normalize(Vector3::new(0.1, 1.0, -0.4));
        let point = Point3::new(3.0, -1.0, 2.0);
        AxisFeature {
            name: "a".into(),
            point,
            direction: d,
            samples: vec![point - d.into_inner() * 15.0, point + d.into_inner() * 20.0],
        }
    }

    fn poses() -> (Pose, Pose) {
        let a = Isometry3::from_parts(
            Translation3::new(10.0, -4.0, 30.0),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
        );
        let b = Isometry3::from_parts(
            Translation3::new(-7.0, 12.0, 3.0),
            UnitQuaternion::from_euler_angles(-0.5, 0.4, 2.0),
        );
        (a, b)
    }

    fn check(eval: impl Fn(&Pose, &Pose, &mut Vec<Row>)) {
        let (xa, xb) = poses();
        let mut rows = Vec::new();
        eval(&xa, &xb, &mut rows);
        let h = 1e-6;
        for c in 0..6 {
            let mut d = Vector6::zeros();
            d[c] = h;
            let (mut pa, mut ma, mut pb, mut mb) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            eval(&retract(&xa, &d), &xb, &mut pa);
            eval(&retract(&xa, &-d), &xb, &mut ma);
            eval(&xa, &retract(&xb, &d), &mut pb);
            eval(&xa, &retract(&xb, &-d), &mut mb);
            for (k, r) in rows.iter().enumerate() {
                let fa = (pa[k].r - ma[k].r) / (2.0 * h);
                let fb = (pb[k].r - mb[k].r) / (2.0 * h);
                assert!(
                    (fa - r.ja[c]).abs() < 1e-5 * (1.0 + fa.abs()),
                    "row {k} d/da[{c}]: fd {fa} vs {}",
                    r.ja[c]
                );
                assert!(
                    (fb - r.jb[c]).abs() < 1e-5 * (1.0 + fb.abs()),
                    "row {k} d/db[{c}]: fd {fb} vs {}",
                    r.jb[c]
                );
            }
        }
    }

    #[test]
    fn coplanar_jacobian_matches_finite_differences() {
        let (pa, pb) = (tilted_plane(), tilted_plane());
        check(|xa, xb, out| coplanar_rows(&pa, xa, &pb, xb, out));
    }

    #[test]
    fn colinear_jacobian_matches_finite_differences() {
        let (aa, ab) = (tilted_axis(), tilted_axis());
        check(|xa, xb, out| colinear_rows(&aa, xa, &ab, xb, out));
    }

    #[test]
    fn residual_is_zero_exactly_when_features_coincide() {
        let pa = tilted_plane();
        let (xa, _) = poses();
        // A part b whose plane is plane a flipped in place: contact, normals opposite.
        let flip = Isometry3::from_parts(
            Translation3::from(pa.point.coords),
            UnitQuaternion::from_axis_angle(
                &Unit::new_normalize(pa.normal.cross(&Vector3::x())),
                std::f64::consts::PI,
            ),
        ) * Isometry3::from_parts(
            Translation3::from(-pa.point.coords),
            UnitQuaternion::identity(),
        );
        let xb = xa * flip;
        let mut t = crate::catalog::PartType {
            name: "t".into(),
            color: [0; 3],
            mass_kg: None,
            shapes: vec![],
            planes: vec![pa],
            axes: vec![],
            grasps: vec![],
            symmetries: vec![],
        };
        let pair = FeaturePair {
            kind: RelationKind::Coplanar,
            fa: 0,
            fb: 0,
        };
        assert!(relation_residual(pair, &t, &xa, &t, &xb) < 1e-9);
        let shifted = xb * Isometry3::translation(0.0, 0.0, 0.0);
        let moved = Isometry3::from_parts(
            Translation3::from(
                shifted.translation.vector + xa.rotation * t.planes[0].normal.into_inner() * 0.5,
            ),
            shifted.rotation,
        );
        assert!((relation_residual(pair, &t, &xa, &t, &moved) - 0.5).abs() < 1e-9);
        t.planes.clear();
    }
}
