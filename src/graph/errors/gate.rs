//! The candidate gate: which feature pairs of two parts become candidates at all. The
//! angle is judged first, by its cosine and then against k deviations predicted from both
//! parts' pose uncertainty (`angle_gate`); the offset after it (`within_offset_gate`). Most
//! feature pairs of a scene are not even parallel, so this runs for every pair of parts
//! and must be cheap; what the gate lets through is judged in full by `PairErrors`.

use super::{across, exact, quad, PairErrors, PartNoise, WorldFeatures};
use super::{SLACK_ANGLE_RAD, SLACK_OFFSET_MM};
use crate::geometry::{Pose, RelationKind};
use nalgebra::{Matrix6, RowVector6, Vector3};

/// The cosine under which a pair's angle is surely above `bound` (rad): most feature
/// pairs of a scene are not even parallel, and the cosine of their directions tells so
/// without its arccosine. The margin is well over the rounding of both sides, so this is
/// a prefilter only: near the bound `pair_angle` decides. −∞ (nothing surely over) for
/// bounds near a right angle.
pub fn cos_surely_over(bound: f64) -> f64 {
    let limit = bound + 1e-7 + 1e-6 * bound;
    if limit >= std::f64::consts::FRAC_PI_2 {
        f64::NEG_INFINITY
    } else {
        limit.cos()
    }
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

/// Variance of the angle to a feature line across directions `e1` and `e2` (orthonormal,
/// `across` its direction) contributed by one part's pose uncertainty.
fn angle_variance(pose: &Pose, noise: &PartNoise, e1: &Vector3<f64>, e2: &Vector3<f64>) -> f64 {
    if exact(noise) {
        return 0.0;
    }
    let cov = &noise.cov;
    let rot = |d: &Vector3<f64>| quad_rot(&pose.rotation.inverse_transform_vector(d), cov);
    0.5 * (rot(e1) + rot(e2))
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
            let (e1, e2) = e.across;
            0.5 * (disp(&e1) + disp(&e2))
        }
    }
}

impl PairErrors {
    /// The offset half of the gate (`angle_gate` is the other): within k of its
    /// predicted deviation. Each part as its features and its noise.
    pub fn within_offset_gate(
        &self,
        (wa, na): (&WorldFeatures, &PartNoise),
        (wb, nb): (&WorldFeatures, &PartNoise),
        kind: RelationKind,
        k: f64,
    ) -> bool {
        let vo = offset_variance(&wa.pose, na, self, kind)
            + offset_variance(&wb.pose, nb, self, kind)
            + SLACK_OFFSET_MM.powi(2);
        self.offset <= k * vo.sqrt()
    }
}

/// What the angle gate needs of one feature of part b, worked out once per part rather than
/// once for each part a it is judged against: the directions across its line, and part
/// b's own share of the angle's variance.
#[derive(Debug, Clone, Copy)]
pub struct GateFeature {
    e1: Vector3<f64>,
    e2: Vector3<f64>,
    own: f64,
}

impl GateFeature {
    pub fn new(w: &WorldFeatures, n: &PartNoise, kind: RelationKind, f: usize) -> Self {
        let (e1, e2) = across(&w.get(kind, f).dir);
        GateFeature {
            e1,
            e2,
            own: angle_variance(&w.pose, n, &e1, &e2),
        }
    }

    /// The features of one part, planes then axes.
    pub fn of_part(w: &WorldFeatures, n: &PartNoise) -> [Vec<GateFeature>; 2] {
        [RelationKind::Coplanar, RelationKind::Colinear].map(|kind| {
            (0..w.count(kind))
                .map(|f| Self::new(w, n, kind, f))
                .collect()
        })
    }
}

/// The largest angle (rad) the gate lets through between any feature of part a and
/// feature `fb` of part b (`GateFeature`): k of its predicted deviation. The angle is
/// judged first and apart, before the pair's other errors are worked out: most feature
/// pairs of a scene are not even parallel. Against the mean of the directions' variances:
/// at the observations, where the gate is applied, a part's uncertainty is alike in every
/// direction.
pub fn angle_gate(wa: &WorldFeatures, na: &PartNoise, fb: &GateFeature, k: f64) -> f64 {
    let va = angle_variance(&wa.pose, na, &fb.e1, &fb.e2) + fb.own + SLACK_ANGLE_RAD.powi(2);
    k * va.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cosine prefilter skips only pairs whose angle `pair_angle` would put over the
    /// bound, and it does skip pairs clearly over: at the gate's bounds and the exact test's
    /// 1e-5 rad alike, for cosines packed around each bound.
    #[test]
    fn the_cosine_prefilter_skips_only_angles_over_the_bound() {
        for bound in [0.0, 1e-8, 1e-5, 3e-3, 0.05, 0.7, 1.5, 1.6, 3.0] {
            let limit = cos_surely_over(bound);
            for i in 0..2000 {
                // Angles from a tenth of the bound to ten times it, and some near a right
                // angle; their cosines, and the next doubles either side.
                let t = 0.1 * bound.max(1e-9) * 100f64.powf(i as f64 / 2000.0);
                let c = t.cos();
                for x in [c, c.next_down(), c.next_up(), (1.5 + i as f64 * 1e-4).cos()] {
                    let x = x.clamp(0.0, 1.0);
                    if x < limit {
                        assert!(x.min(1.0).acos() > bound, "bound {bound}, cos {x}");
                    }
                }
            }
            if bound < 1.0 {
                assert!(
                    (2.0 * bound + 1e-3).cos() < limit,
                    "bound {bound} skips nothing"
                );
            }
        }
    }
}
