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

/// g Σ gᵀ for a row g and a symmetric Σ, by hand: this runs for every candidate judged.
fn quad(g: &RowVector6<f64>, cov: &Matrix6<f64>) -> f64 {
    let c = cov.as_slice();
    let mut s = 0.0;
    for i in 0..6 {
        let mut t = 0.0;
        for j in 0..6 {
            t += c[6 * j + i] * g[j];
        }
        s += g[i] * t;
    }
    s
}

/// `quad` for a row whose translation part is zero: only the rotation block counts.
fn quad_rot(l: &Vector3<f64>, cov: &Matrix6<f64>) -> f64 {
    let c = cov.as_slice();
    let mut s = 0.0;
    for i in 0..3 {
        let mut t = 0.0;
        for j in 0..3 {
            t += c[6 * (j + 3) + i + 3] * l[j];
        }
        s += l[i] * t;
    }
    s
}

/// Whether a pose uncertainty is nil (a fixed part, or one fixed by its relations).
fn exact(noise: &PartNoise) -> bool {
    (0..6).all(|i| noise.cov[(i, i)] == 0.0)
}

/// Variance of the angle contributed by one part's pose uncertainty.
fn angle_variance(pose: &Pose, noise: &PartNoise, e: &PairErrors) -> f64 {
    if exact(noise) {
        return 0.0;
    }
    let cov = &noise.cov;
    let e1 = crate::graph::any_perpendicular(&e.dir);
    let e2 = e.dir.cross(&e1);
    let rot = |d: &Vector3<f64>| quad_rot(&pose.rotation.inverse_transform_vector(d), cov);
    0.5 * (rot(&e1) + rot(&e2))
}

/// Variance of the offset contributed by one part's pose uncertainty.
fn offset_variance(pose: &Pose, noise: &PartNoise, e: &PairErrors, kind: RelationKind) -> f64 {
    if exact(noise) {
        return 0.0;
    }
    let cov = &noise.cov;
    let s = pose
        .rotation
        .inverse_transform_vector(&(e.mid - pose.translation.vector).coords);
    let disp = |d: &Vector3<f64>| {
        let m = s.cross(&pose.rotation.inverse_transform_vector(d));
        quad(&RowVector6::new(d.x, d.y, d.z, m.x, m.y, m.z), cov)
    };
    match kind {
        RelationKind::Coplanar => disp(&e.dir),
        RelationKind::Colinear => {
            let e1 = crate::graph::any_perpendicular(&e.dir);
            let e2 = e.dir.cross(&e1);
            0.5 * (disp(&e1) + disp(&e2))
        }
    }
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
        (
            self.angle_variance(wa, na, wb, nb),
            self.offset_variance(wa, na, wb, nb, kind),
        )
    }

    fn angle_variance(
        &self,
        wa: &WorldFeatures,
        na: &PartNoise,
        wb: &WorldFeatures,
        nb: &PartNoise,
    ) -> f64 {
        angle_variance(&wa.pose, na, self)
            + angle_variance(&wb.pose, nb, self)
            + SLACK_ANGLE_RAD.powi(2)
    }

    fn offset_variance(
        &self,
        wa: &WorldFeatures,
        na: &PartNoise,
        wb: &WorldFeatures,
        nb: &PartNoise,
        kind: RelationKind,
    ) -> f64 {
        offset_variance(&wa.pose, na, self, kind)
            + offset_variance(&wb.pose, nb, self, kind)
            + SLACK_OFFSET_MM.powi(2)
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
        // The angle first: most feature pairs of a scene are not even parallel.
        self.angle <= k * self.angle_variance(wa, na, wb, nb).sqrt()
            && self.offset <= k * self.offset_variance(wa, na, wb, nb, pair.kind).sqrt()
    }
}
