//! Intrinsic errors of a candidate relation — the angle between the two features' lines and
//! the offset between them — and their variances predicted from the parts' pose
//! uncertainty. These drive both the candidate gate and the classification step, where the
//! sample residuals of eq. 11/12 would mix the two (rank-deficient, unit-mixed) quantities.

use crate::catalog::PartType;
use crate::geometry::{FeaturePair, Pose, RelationKind};
use nalgebra::{Matrix6, Point3, RowVector6, Vector3};

/// Model slack added to every predicted variance: what "exact" means for a relation.
pub const SLACK_ANGLE_RAD: f64 = 1e-4;
pub const SLACK_OFFSET_MM: f64 = 0.02;

/// A part's pose uncertainty in the tangent [δt world (mm); δθ part (rad)]; zero for a
/// fixed part.
#[derive(Debug, Clone, Copy)]
pub struct PartNoise {
    pub cov: Matrix6<f64>,
}

impl PartNoise {
    pub fn fixed() -> Self {
        PartNoise {
            cov: Matrix6::zeros(),
        }
    }

    pub fn observed(sigma_t_mm: f64, sigma_r_deg: f64) -> Self {
        let (t2, r2) = (sigma_t_mm.powi(2), sigma_r_deg.to_radians().powi(2));
        PartNoise {
            cov: Matrix6::from_diagonal(&nalgebra::Vector6::new(t2, t2, t2, r2, r2, r2)),
        }
    }
}

/// One feature in world coordinates.
#[derive(Debug, Clone, Copy)]
pub struct WorldFeature {
    pub dir: Vector3<f64>,
    pub point: Point3<f64>,
    pub centroid: Point3<f64>,
}

/// All features of one part at one pose, in world coordinates.
#[derive(Debug, Clone)]
pub struct WorldFeatures {
    pub pose: Pose,
    pub planes: Vec<WorldFeature>,
    pub axes: Vec<WorldFeature>,
}

fn centroid(samples: &[Point3<f64>]) -> Point3<f64> {
    let sum: Vector3<f64> = samples.iter().map(|s| s.coords).sum();
    Point3::from(sum / samples.len().max(1) as f64)
}

impl WorldFeatures {
    pub fn new(t: &PartType, pose: &Pose) -> Self {
        let world =
            |dir: &Vector3<f64>, point: &Point3<f64>, samples: &[Point3<f64>]| WorldFeature {
                dir: pose.rotation * dir,
                point: pose * point,
                centroid: pose * centroid(samples),
            };
        let planes = t
            .planes
            .iter()
            .map(|p| world(&p.normal, &p.point, &p.samples))
            .collect();
        let axes = t
            .axes
            .iter()
            .map(|a| world(&a.direction, &a.point, &a.samples))
            .collect();
        WorldFeatures {
            pose: *pose,
            planes,
            axes,
        }
    }

    pub fn count(&self, kind: RelationKind) -> usize {
        match kind {
            RelationKind::Coplanar => self.planes.len(),
            RelationKind::Colinear => self.axes.len(),
        }
    }

    pub fn get(&self, kind: RelationKind, i: usize) -> &WorldFeature {
        match kind {
            RelationKind::Coplanar => &self.planes[i],
            RelationKind::Colinear => &self.axes[i],
        }
    }
}

/// Errors of one candidate at the current poses.
#[derive(Debug, Clone, Copy)]
pub struct PairErrors {
    /// Angle between the features' lines (normals or directions, sign ignored), rad.
    pub angle: f64,
    /// Mean distance of each feature's sample centroid from the other feature, mm.
    pub offset: f64,
    mid: Point3<f64>,
    dir: Vector3<f64>,
}

fn perp_distance(p: &Point3<f64>, f: &WorldFeature) -> f64 {
    let w = p - f.point;
    (w - f.dir * f.dir.dot(&w)).norm()
}

pub fn pair_errors(wa: &WorldFeatures, wb: &WorldFeatures, pair: FeaturePair) -> PairErrors {
    let (fa, fb) = (wa.get(pair.kind, pair.fa), wb.get(pair.kind, pair.fb));
    let cos = fa.dir.dot(&fb.dir).abs().min(1.0);
    let angle = cos.acos();
    let offset = match pair.kind {
        RelationKind::Coplanar => {
            0.5 * (fb.dir.dot(&(fa.centroid - fb.point)).abs()
                + fa.dir.dot(&(fb.centroid - fa.point)).abs())
        }
        RelationKind::Colinear => {
            0.5 * (perp_distance(&fa.centroid, fb) + perp_distance(&fb.centroid, fa))
        }
    };
    PairErrors {
        angle,
        offset,
        mid: Point3::from((fa.centroid.coords + fb.centroid.coords) * 0.5),
        dir: fb.dir,
    }
}

fn quad(g: &RowVector6<f64>, cov: &Matrix6<f64>) -> f64 {
    (g * cov * g.transpose())[0]
}

/// Variances of (angle, offset) contributed by one part's pose uncertainty.
fn part_variances(
    pose: &Pose,
    noise: &PartNoise,
    e: &PairErrors,
    kind: RelationKind,
) -> (f64, f64) {
    let cov = &noise.cov;
    let e1 = crate::graph::any_perpendicular(&e.dir);
    let e2 = e.dir.cross(&e1);
    let rot_row = |d: &Vector3<f64>| {
        let l = pose.rotation.inverse_transform_vector(d);
        RowVector6::new(0.0, 0.0, 0.0, l.x, l.y, l.z)
    };
    let var_angle = 0.5 * (quad(&rot_row(&e1), cov) + quad(&rot_row(&e2), cov));
    let s = pose
        .rotation
        .inverse_transform_vector(&(e.mid - pose.translation.vector).coords);
    let disp_row = |d: &Vector3<f64>| {
        let m = s.cross(&pose.rotation.inverse_transform_vector(d));
        RowVector6::new(d.x, d.y, d.z, m.x, m.y, m.z)
    };
    let var_offset = match kind {
        RelationKind::Coplanar => quad(&disp_row(&e.dir), cov),
        RelationKind::Colinear => 0.5 * (quad(&disp_row(&e1), cov) + quad(&disp_row(&e2), cov)),
    };
    (var_angle, var_offset)
}

impl PairErrors {
    /// Predicted variances of (angle, offset) from both parts' uncertainty plus the slack.
    pub fn variances(
        &self,
        wa: &WorldFeatures,
        na: &PartNoise,
        wb: &WorldFeatures,
        nb: &PartNoise,
        kind: RelationKind,
    ) -> (f64, f64) {
        let (aa, oa) = part_variances(&wa.pose, na, self, kind);
        let (ab, ob) = part_variances(&wb.pose, nb, self, kind);
        (
            aa + ab + SLACK_ANGLE_RAD.powi(2),
            oa + ob + SLACK_OFFSET_MM.powi(2),
        )
    }

    /// Squared normalised error: angle and offset against their predicted deviations.
    pub fn mahalanobis2(
        &self,
        wa: &WorldFeatures,
        na: &PartNoise,
        wb: &WorldFeatures,
        nb: &PartNoise,
        kind: RelationKind,
    ) -> f64 {
        let (va, vo) = self.variances(wa, na, wb, nb, kind);
        self.angle.powi(2) / va + self.offset.powi(2) / vo
    }

    pub fn within_gate(
        &self,
        wa: &WorldFeatures,
        na: &PartNoise,
        wb: &WorldFeatures,
        nb: &PartNoise,
        pair: FeaturePair,
        k: f64,
    ) -> bool {
        let (va, vo) = self.variances(wa, na, wb, nb, pair.kind);
        self.angle <= k * va.sqrt() && self.offset <= k * vo.sqrt()
    }
}
