//! Intrinsic errors of a candidate relation — the angle between the two features' lines and
//! the offset between them — and their covariance predicted from the parts' pose
//! uncertainty. These drive both the candidate gate (`gate`) and the classification step,
//! where the sample residuals of eq. 11/12 would mix the two (rank-deficient, unit-mixed)
//! quantities.

use crate::catalog::PartType;
use crate::geometry::{FeaturePair, Pose, RelationKind};
use nalgebra::{Matrix6, Point3, RowVector6, Vector3};

mod gate;
pub use gate::{angle_gate, cos_surely_over, within_offset_gate, GateNoise};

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
    /// `across(dir)`, kept: a candidate's errors are judged again after each relation its
    /// part takes, and the basis costs a square root each time.
    across: (Vector3<f64>, Vector3<f64>),
    /// The angle and (of two axes) the offset as 2-vectors across `dir`, in the basis
    /// `across`: the parts' uncertainty is seldom alike in both directions.
    angle_vec: [f64; 2],
    offset_vec: [f64; 2],
}

/// Two unit vectors across d, making a right-handed frame with it.
fn across(d: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let e1 = crate::graph::any_perpendicular(d);
    let e2 = d.cross(&e1);
    (e1, e2)
}

/// Squared Mahalanobis length of v against the symmetric 2 × 2 covariance c, and det c.
fn mahalanobis_2d(v: &[f64; 2], c: &[[f64; 2]; 2]) -> (f64, f64) {
    let det = c[0][0] * c[1][1] - c[0][1] * c[1][0];
    let q = (c[1][1] * v[0] * v[0] - 2.0 * c[0][1] * v[0] * v[1] + c[0][0] * v[1] * v[1]) / det;
    (q, det)
}

/// A candidate's errors normalised by their predicted covariance (`PairErrors::normalised`).
#[derive(Debug, Clone, Copy)]
pub struct Normalised {
    /// Squared Mahalanobis length of the angle (2 dof).
    pub angle2: f64,
    /// Squared Mahalanobis length of the offset (1 dof for planes, 2 for axes).
    pub offset2: f64,
    /// The offset's variance per dimension (for axes the geometric mean of the two
    /// principal variances), mm²: what normalises its density.
    pub offset_var: f64,
    /// How many of the relation's dimensions (angle and offset) the parts' uncertainty
    /// can move at all: the others are held by relations already chosen, and their errors
    /// are what that holding leaves (within the slack when it agrees).
    pub free_dims: usize,
}

/// A part's pose uncertainty with its rotation turned to world axes, [δt world (mm);
/// δθ world (rad)], at the part's position: what `PairErrors::spread_in` judges by
/// without turning each feature's lever into the part's frame. None for an exact part.
#[derive(Debug, Clone, Copy)]
pub struct WorldNoise {
    cov: Matrix6<f64>,
    origin: Point3<f64>,
}

impl WorldNoise {
    pub fn new(pose: &Pose, n: &PartNoise) -> Option<Self> {
        if exact(n) {
            return None;
        }
        // T Σ Tᵀ with T = diag(I, R): δθ_world = R δθ_part.
        let r = pose.rotation.to_rotation_matrix().into_inner();
        let mut cov = n.cov;
        let tr = n.cov.fixed_view::<3, 3>(0, 3) * r.transpose();
        let rr = r * n.cov.fixed_view::<3, 3>(3, 3) * r.transpose();
        cov.fixed_view_mut::<3, 3>(0, 3).copy_from(&tr);
        cov.fixed_view_mut::<3, 3>(3, 0).copy_from(&tr.transpose());
        cov.fixed_view_mut::<3, 3>(3, 3).copy_from(&rr);
        Some(WorldNoise {
            cov,
            origin: Point3::from(pose.translation.vector),
        })
    }
}

/// One part's share of a pair's predicted covariance across the feature line
/// (`PairErrors::spread`): the upper triangles of the angle's and, for axes, the offset's
/// 2 × 2 covariance; for planes the offset's variance along the normal alone, in `offset[0]`.
#[derive(Debug, Clone, Copy)]
pub struct Spread {
    angle: [f64; 3],
    offset: [f64; 3],
}

/// Dimensions of a 2 × 2 covariance (slack `s` included) whose variance is above `free`.
fn free_2d(c: &[[f64; 2]; 2], s: f64, free: f64) -> usize {
    let (t, det) = (c[0][0] + c[1][1], c[0][0] * c[1][1] - c[0][1] * c[1][0]);
    let disc = (0.25 * t * t - det).max(0.0).sqrt();
    [0.5 * t - disc, 0.5 * t + disc]
        .iter()
        .filter(|&&l| l - s > free)
        .count()
}

/// A dimension is free when the parts' uncertainty moves it by more than these (σ 0.2°
/// and 0.1 mm): a part held by a relation to 0.01 mm (`Options::sigma_rel`) is well under
/// both, one known only from a camera well over.
const FREE_ANGLE_RAD: f64 = 0.2 * std::f64::consts::PI / 180.0;
const FREE_ANGLE_VAR: f64 = FREE_ANGLE_RAD * FREE_ANGLE_RAD;
const FREE_OFFSET_VAR: f64 = 0.1 * 0.1;

fn perp_distance(p: &Point3<f64>, f: &WorldFeature) -> f64 {
    let w = p - f.point;
    (w - f.dir * f.dir.dot(&w)).norm()
}

/// Angle between the two features' lines (normals or directions, sign ignored), rad.
pub fn pair_angle(wa: &WorldFeatures, wb: &WorldFeatures, pair: FeaturePair) -> f64 {
    pair_abs_cos(wa, wb, pair).min(1.0).acos()
}

/// |cos| of the pair's two directions: what `cos_surely_over` is compared with.
pub fn pair_abs_cos(wa: &WorldFeatures, wb: &WorldFeatures, pair: FeaturePair) -> f64 {
    let (fa, fb) = (wa.get(pair.kind, pair.fa), wb.get(pair.kind, pair.fb));
    fa.dir.dot(&fb.dir).abs()
}

/// The pair's offset: the mean distance of each feature's centroid from the other's
/// plane (planes) or line (axes), mm.
pub fn pair_offset(wa: &WorldFeatures, wb: &WorldFeatures, pair: FeaturePair) -> f64 {
    let (fa, fb) = (wa.get(pair.kind, pair.fa), wb.get(pair.kind, pair.fb));
    match pair.kind {
        RelationKind::Coplanar => {
            0.5 * (fb.dir.dot(&(fa.centroid - fb.point)).abs()
                + fa.dir.dot(&(fb.centroid - fa.point)).abs())
        }
        RelationKind::Colinear => {
            0.5 * (perp_distance(&fa.centroid, fb) + perp_distance(&fb.centroid, fa))
        }
    }
}

/// The pair's errors in full: its angle and offset, and their vectors across the line.
pub fn pair_errors(wa: &WorldFeatures, wb: &WorldFeatures, pair: FeaturePair) -> PairErrors {
    let angle = pair_angle(wa, wb, pair);
    let (fa, fb) = (wa.get(pair.kind, pair.fa), wb.get(pair.kind, pair.fb));
    let offset = pair_offset(wa, wb, pair);
    let (e1, e2) = across(&fb.dir);
    let nb = if fa.dir.dot(&fb.dir) < 0.0 {
        -fb.dir
    } else {
        fb.dir
    };
    let v = fa.dir.cross(&nb);
    let scale = if v.norm() > 1e-15 {
        angle / v.norm()
    } else {
        1.0
    };
    let angle_vec = [v.dot(&e1) * scale, v.dot(&e2) * scale];
    let offset_vec = match pair.kind {
        RelationKind::Coplanar => [offset, 0.0],
        RelationKind::Colinear => {
            let perp = |w: Vector3<f64>, d: &Vector3<f64>| w - d * d.dot(&w);
            let w = 0.5
                * (perp(fa.centroid - fb.point, &fb.dir) - perp(fb.centroid - fa.point, &fa.dir));
            [w.dot(&e1), w.dot(&e2)]
        }
    };
    PairErrors {
        angle,
        offset,
        mid: Point3::from((fa.centroid.coords + fb.centroid.coords) * 0.5),
        dir: fb.dir,
        across: (e1, e2),
        angle_vec,
        offset_vec,
    }
}

/// g Σ gᵀ for a row g and a symmetric Σ, by hand: this runs for every candidate judged.
fn quad(g: &RowVector6<f64>, cov: &Matrix6<f64>) -> f64 {
    // A fixed-size array, so that every index is seen in bounds and the loops unroll.
    let c: &[f64; 36] = cov.as_slice().try_into().expect("6 × 6");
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

/// g Σ for a row g, summed as nalgebra's `g * Σ` sums it (each column over the rows in
/// order, from the first product), without its temporaries.
fn row_times(g: &RowVector6<f64>, cov: &Matrix6<f64>) -> [f64; 6] {
    let c: &[f64; 36] = cov.as_slice().try_into().expect("6 × 6");
    let mut out = [0.0; 6];
    for (j, o) in out.iter_mut().enumerate() {
        let mut t = g[0] * c[6 * j];
        for r in 1..6 {
            t += g[r] * c[6 * j + r];
        }
        *o = t;
    }
    out
}

/// (g Σ) hᵀ from g Σ (`row_times`), summed as nalgebra's product of a row and a column.
fn times_row(gc: &[f64; 6], h: &RowVector6<f64>) -> f64 {
    let mut s = gc[0] * h[0];
    for j in 1..6 {
        s += gc[j] * h[j];
    }
    s
}

/// Whether a pose uncertainty is nil (a fixed part, or one fixed by its relations).
fn exact(noise: &PartNoise) -> bool {
    (0..6).all(|i| noise.cov[(i, i)] == 0.0)
}

impl PairErrors {
    /// The angle and offset against their predicted covariance across the feature line:
    /// after a part's relations pin some of its freedoms, what is left may move a feature
    /// one way only, and an error along that way is judged by that way's variance.
    pub fn normalised(
        &self,
        wa: &WorldFeatures,
        na: &PartNoise,
        wb: &WorldFeatures,
        nb: &PartNoise,
        kind: RelationKind,
    ) -> Normalised {
        let sa = self.spread(wa, na, kind);
        let sb = self.spread(wb, nb, kind);
        self.normalised_with(sa.as_ref(), sb.as_ref(), kind)
    }

    /// One part's share of the covariance `normalised` judges by; `None` for an exact
    /// part. A caller that judges one pair again and again while only one part's noise
    /// changes keeps the other's share.
    pub fn spread(&self, w: &WorldFeatures, n: &PartNoise, kind: RelationKind) -> Option<Spread> {
        WorldNoise::new(&w.pose, n).map(|wn| self.spread_in(&wn, kind))
    }

    /// `spread` from the part's noise already turned to world axes: a caller that judges
    /// many candidates of one part at one noise turns it once.
    pub fn spread_in(&self, wn: &WorldNoise, kind: RelationKind) -> Spread {
        let (e1, e2) = self.across;
        let c = &wn.cov;
        let rot = c.fixed_view::<3, 3>(3, 3);
        let re = [rot * e1, rot * e2];
        let angle = [e1.dot(&re[0]), e1.dot(&re[1]), e2.dot(&re[1])];
        // How a feature at `mid` moves along d: d·δt + ((mid − t) × d)·δθ, δθ in world axes.
        let lever = self.mid - wn.origin;
        let row = |d: &Vector3<f64>| {
            let m = lever.cross(d);
            RowVector6::new(d.x, d.y, d.z, m.x, m.y, m.z)
        };
        let offset = match kind {
            RelationKind::Coplanar => [quad(&row(&self.dir), c), 0.0, 0.0],
            RelationKind::Colinear => {
                let g = [row(&e1), row(&e2)];
                let gc = [row_times(&g[0], c), row_times(&g[1], c)];
                [(0, 0), (0, 1), (1, 1)].map(|(i, j)| times_row(&gc[i], &g[j]))
            }
        };
        Spread { angle, offset }
    }

    /// `normalised` from the two parts' shares (`spread`), a's first.
    pub fn normalised_with(
        &self,
        sa: Option<&Spread>,
        sb: Option<&Spread>,
        kind: RelationKind,
    ) -> Normalised {
        let angle_slack = SLACK_ANGLE_RAD.powi(2);
        let offset_slack = SLACK_OFFSET_MM.powi(2);
        let mut ca = [[angle_slack, 0.0], [0.0, angle_slack]];
        let mut co = [[offset_slack, 0.0], [0.0, offset_slack]];
        let mut co_plane = offset_slack;
        let add = |c: &mut [[f64; 2]; 2], v: &[f64; 3]| {
            c[0][0] += v[0];
            c[0][1] += v[1];
            c[1][0] += v[1];
            c[1][1] += v[2];
        };
        for s in [sa, sb].into_iter().flatten() {
            add(&mut ca, &s.angle);
            match kind {
                RelationKind::Coplanar => co_plane += s.offset[0],
                RelationKind::Colinear => add(&mut co, &s.offset),
            }
        }
        let (angle2, _) = mahalanobis_2d(&self.angle_vec, &ca);
        let (offset2, offset_var, free_offset) = match kind {
            RelationKind::Coplanar => (
                self.offset.powi(2) / co_plane,
                co_plane,
                usize::from(co_plane - offset_slack > FREE_OFFSET_VAR),
            ),
            RelationKind::Colinear => {
                let (q, det) = mahalanobis_2d(&self.offset_vec, &co);
                (q, det.sqrt(), free_2d(&co, offset_slack, FREE_OFFSET_VAR))
            }
        };
        Normalised {
            angle2,
            offset2,
            offset_var,
            free_dims: free_2d(&ca, angle_slack, FREE_ANGLE_VAR) + free_offset,
        }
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
        let n = self.normalised(wa, na, wb, nb, kind);
        n.angle2 + n.offset2
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector6};

    fn one_axis(pose: Pose, point: Point3<f64>, dir: Vector3<f64>) -> WorldFeatures {
        let f = WorldFeature {
            dir,
            point,
            centroid: point,
        };
        WorldFeatures {
            pose,
            planes: Vec::new(),
            axes: vec![f],
        }
    }

    fn pair() -> FeaturePair {
        FeaturePair {
            kind: RelationKind::Colinear,
            fa: 0,
            fb: 0,
        }
    }

    fn noise(diag: [f64; 6]) -> PartNoise {
        PartNoise {
            cov: Matrix6::from_diagonal(&Vector6::from_row_slice(&diag)),
        }
    }

    /// Axis b stands 3 mm from the fixed axis a along `off`, its part free only along x
    /// (variance 4 mm²).
    fn offset2_along(off: Vector3<f64>) -> f64 {
        let wa = one_axis(Pose::identity(), Point3::origin(), Vector3::z());
        let pose = Isometry3::from_parts(Translation3::from(off), UnitQuaternion::identity());
        let wb = one_axis(pose, Point3::from(off), Vector3::z());
        let e = pair_errors(&wa, &wb, pair());
        let nb = noise([4.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let n = e.normalised(&wa, &PartNoise::fixed(), &wb, &nb, RelationKind::Colinear);
        // The part cannot turn, so neither angle dimension is free; of the offset's, x is.
        assert_eq!(n.free_dims, 1);
        n.offset2
    }

    #[test]
    fn an_offset_is_judged_by_the_variance_of_its_own_direction() {
        let slack = SLACK_OFFSET_MM.powi(2);
        // Along the free direction: 9 / 4, where averaging the two directions' variances
        // gave twice that and rejected true relations of half-pinned parts.
        let free = offset2_along(Vector3::new(3.0, 0.0, 0.0));
        assert!((free - 9.0 / (4.0 + slack)).abs() < 1e-9, "{free}");
        // Along the pinned direction, 3 mm is far outside what the part can be off by.
        let pinned = offset2_along(Vector3::new(0.0, 3.0, 0.0));
        assert!((pinned - 9.0 / slack).abs() < 1e-6 * pinned, "{pinned}");
    }

    #[test]
    fn an_angle_is_judged_by_the_variance_of_its_own_turn() {
        let wa = one_axis(Pose::identity(), Point3::origin(), Vector3::z());
        let tilt = 0.01_f64;
        for (about, var, want) in [
            // b's part may turn about x only (σ 0.01 rad): a tilt about x is 1 σ.
            (Vector3::x_axis(), [0.0, 0.0, 0.0, 1e-4, 0.0, 0.0], 1.0),
            // The same tilt about y, which the part cannot turn about, is far outside.
            (Vector3::y_axis(), [0.0, 0.0, 0.0, 1e-4, 0.0, 0.0], 1e4),
        ] {
            let r = UnitQuaternion::from_axis_angle(&about, tilt);
            let pose = Isometry3::from_parts(Translation3::identity(), r);
            let wb = one_axis(pose, Point3::origin(), r * Vector3::z());
            let e = pair_errors(&wa, &wb, pair());
            let n = e.normalised(&wa, &PartNoise::fixed(), &wb, &noise(var), pair().kind);
            let slack = SLACK_ANGLE_RAD.powi(2);
            let expect = if want == 1.0 {
                tilt * tilt / (1e-4 + slack)
            } else {
                tilt * tilt / slack
            };
            assert!(
                (n.angle2 - expect).abs() < 1e-3 * expect,
                "about {about:?}: {} against {expect}",
                n.angle2
            );
        }
    }

    #[test]
    fn alike_in_every_direction_the_normalised_offset_is_the_plain_ratio() {
        let wa = one_axis(Pose::identity(), Point3::origin(), Vector3::z());
        let off = Vector3::new(1.0, 2.0, 0.0);
        let pose = Isometry3::from_parts(Translation3::from(off), UnitQuaternion::identity());
        let wb = one_axis(pose, Point3::from(off), Vector3::z());
        let e = pair_errors(&wa, &wb, pair());
        let nb = noise([4.0, 4.0, 4.0, 0.0, 0.0, 0.0]);
        let n = e.normalised(&wa, &PartNoise::fixed(), &wb, &nb, RelationKind::Colinear);
        let v = 4.0 + SLACK_OFFSET_MM.powi(2);
        assert!((n.offset2 - 5.0 / v).abs() < 1e-9, "{}", n.offset2);
        assert!((n.offset_var - v).abs() < 1e-9, "{}", n.offset_var);
    }
}
