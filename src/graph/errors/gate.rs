//! The candidate gate: which feature pairs of two parts become candidates at all. The
//! angle is judged first, by its cosine and then against k deviations predicted from both
//! parts' pose uncertainty at their observations (`angle_gate`); the offset after it
//! (`within_offset_gate`). Most feature pairs of a scene are not even parallel, so this
//! runs for every pair of parts and must be cheap; what the gate lets through is judged in
//! full by `PairErrors`.

use super::{across, pair_offset, PartNoise, WorldFeatures};
use super::{SLACK_ANGLE_RAD, SLACK_OFFSET_MM};
use crate::geometry::{FeaturePair, Pose, RelationKind};
use nalgebra::{Point3, Vector3};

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

/// A part's pose uncertainty as the gate sees it: the largest variance of its
/// translation's axes (mm²) and of its rotation's (rad²). The gate is applied at the
/// observations, where the three of each are alike (`PartNoise::observed`), so that a
/// feature's angle and offset spread alike in every direction and need no 6 × 6 algebra;
/// elsewhere the largest only lets more through.
#[derive(Debug, Clone, Copy)]
pub struct GateNoise {
    t2: f64,
    r2: f64,
}

impl GateNoise {
    pub fn of(n: &PartNoise) -> Self {
        let c = &n.cov;
        GateNoise {
            t2: c[(0, 0)].max(c[(1, 1)]).max(c[(2, 2)]),
            r2: c[(3, 3)].max(c[(4, 4)]).max(c[(5, 5)]),
        }
    }

    /// Variance of the offset contributed by the part's pose uncertainty, for a feature at
    /// `lever` from the part's origin moving along unit `d`: d·δt + (lever × d)·δθ.
    fn along(&self, lever: &Vector3<f64>, d: &Vector3<f64>) -> f64 {
        self.t2 + self.r2 * lever.cross(d).norm_squared()
    }

    /// For a feature pair at `mid` whose line runs along `dir`: along it for planes (their
    /// normal), across it both ways for axes, as `PairErrors` measures the offset.
    fn offset_variance(
        &self,
        pose: &Pose,
        mid: &Point3<f64>,
        dir: &Vector3<f64>,
        kind: RelationKind,
    ) -> f64 {
        let lever = mid - pose.translation.vector;
        match kind {
            RelationKind::Coplanar => self.along(&lever.coords, dir),
            RelationKind::Colinear => {
                let (e1, e2) = across(dir);
                0.5 * (self.along(&lever.coords, &e1) + self.along(&lever.coords, &e2))
            }
        }
    }
}

/// The offset half of the gate (`angle_gate` is the other): the pair's offset
/// (`pair_offset`) within k of its predicted deviation. Each part as its features and its
/// noise. Only the offset is formed, not the rest of the pair's errors: most pairs that
/// pass the angle fail here.
pub fn within_offset_gate(
    (wa, na): (&WorldFeatures, &GateNoise),
    (wb, nb): (&WorldFeatures, &GateNoise),
    pair: FeaturePair,
    k: f64,
) -> bool {
    let (fa, fb) = (wa.get(pair.kind, pair.fa), wb.get(pair.kind, pair.fb));
    let mid = Point3::from((fa.centroid.coords + fb.centroid.coords) * 0.5);
    let vo = na.offset_variance(&wa.pose, &mid, &fb.dir, pair.kind)
        + nb.offset_variance(&wb.pose, &mid, &fb.dir, pair.kind)
        + SLACK_OFFSET_MM.powi(2);
    pair_offset(wa, wb, pair) <= k * vo.sqrt()
}

/// The largest angle (rad) the gate lets through between a feature of part a and one of
/// part b: k of its predicted deviation. The angle is judged first and apart, before the
/// pair's other errors are worked out: most feature pairs of a scene are not even
/// parallel. A unit direction turned by a rotation uncertain by r² per axis moves by r²
/// in each direction across it, whichever the feature.
pub fn angle_gate(na: &GateNoise, nb: &GateNoise, k: f64) -> f64 {
    k * (na.r2 + nb.r2 + SLACK_ANGLE_RAD.powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::errors::{across, quad};
    use nalgebra::{Isometry3, RowVector6, Translation3, UnitQuaternion};

    /// At a part's observation the gate's shortcut gives the variances of the full 6 × 6
    /// forms: a feature's offset along d at lever s (part axes) moves by d·δt + (s × d)·δθ,
    /// δθ in part axes, and a direction across a feature turns by its rotation's share.
    #[test]
    fn gate_variances_are_those_of_the_observed_covariance() {
        let noise = PartNoise::observed(1.7, 2.3);
        let g = GateNoise::of(&noise);
        let pose: Pose = Isometry3::from_parts(
            Translation3::new(40.0, -25.0, 12.0),
            UnitQuaternion::from_euler_angles(0.4, -1.1, 2.0),
        );
        for i in 0..20 {
            let t = i as f64;
            let mid = nalgebra::Point3::new(3.0 * t.sin() + 50.0, 7.0 * t.cos(), 0.5 * t);
            let d = Vector3::new((1.3 * t).cos(), (0.7 * t).sin(), 0.4).normalize();
            let s = pose
                .rotation
                .inverse_transform_vector(&(mid - pose.translation.vector).coords);
            let full = |d: &Vector3<f64>| {
                let m = s.cross(&pose.rotation.inverse_transform_vector(d));
                quad(&RowVector6::new(d.x, d.y, d.z, m.x, m.y, m.z), &noise.cov)
            };
            let lever = mid - pose.translation.vector;
            let short = g.along(&lever.coords, &d);
            assert!(
                (short - full(&d)).abs() <= 1e-12 * full(&d),
                "{short} vs {}",
                full(&d)
            );
            // A direction across the feature: the rotation block alone.
            let (e1, _) = across(&d);
            let l = pose.rotation.inverse_transform_vector(&e1);
            let turned = quad(&RowVector6::new(0.0, 0.0, 0.0, l.x, l.y, l.z), &noise.cov);
            assert!(
                (turned - g.r2).abs() <= 1e-12 * g.r2,
                "{turned} vs {}",
                g.r2
            );
        }
    }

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
