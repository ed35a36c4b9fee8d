//! The contact prior, our addition to the paper's model: solid parts do not sink into each
//! other. A candidate relation is implausible when making it hold — turning and shifting one
//! part the least that lines its feature up with the other's — would push the two parts'
//! solids more than `MAX_PENETRATION_MM` into each other. A stick lying on two cubes cannot
//! have its top face flush with theirs; a screw's head cannot sit 6 mm inside the stick it
//! holds. Holes are not modelled in the solids, so a cylinder coaxial with an axis of its
//! part (a shaft) is not checked against the other part when the pair has a colinear
//! candidate on that axis: the shaft may be in the other part's hole.

use super::errors::WorldFeatures;
use crate::catalog::{PartType, ShapeKind};
use crate::geometry::collision::shape_obb;
use crate::geometry::{FeaturePair, Pose, RelationKind};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Deeper than this, the relation would make solids interpenetrate (contact is < 0.5 mm;
/// the rest absorbs the box approximation of round shapes).
pub const MAX_PENETRATION_MM: f64 = 1.5;

/// Shapes of a part type that are cylinders coaxial with each of its axes.
pub fn coaxial_shapes(t: &PartType) -> Vec<Vec<usize>> {
    t.axes
        .iter()
        .map(|ax| {
            t.shapes
                .iter()
                .enumerate()
                .filter(|(_, s)| {
                    if !matches!(s.kind, ShapeKind::Cylinder { .. }) {
                        return false;
                    }
                    let z = s.part_from_shape.rotation * Vector3::z();
                    let c = s.part_from_shape.translation.vector - ax.point.coords;
                    let perp = c - ax.direction.into_inner() * ax.direction.dot(&c);
                    z.cross(&ax.direction).norm() < 1e-6 && perp.norm() < 1e-6
                })
                .map(|(i, _)| i)
                .collect()
        })
        .collect()
}

/// `world_from_b` moved the least that makes feature `pair.fb` of b line up with `pair.fa`
/// of a (directions aligned about b's feature centroid, then the offset removed).
fn aligned_pose(wa: &WorldFeatures, wb: &WorldFeatures, pair: FeaturePair) -> Pose {
    let (fa, fb) = (wa.get(pair.kind, pair.fa), wb.get(pair.kind, pair.fb));
    let target = if fa.dir.dot(&fb.dir) >= 0.0 {
        fa.dir
    } else {
        -fa.dir
    };
    let turn =
        UnitQuaternion::rotation_between(&fb.dir, &target).unwrap_or_else(UnitQuaternion::identity);
    let c = fb.centroid.coords;
    let about = Translation3::from(c)
        * Isometry3::from_parts(Translation3::identity(), turn)
        * Translation3::from(-c);
    let w = fb.centroid - fa.point;
    let shift = match pair.kind {
        RelationKind::Coplanar => -fa.dir * fa.dir.dot(&w),
        RelationKind::Colinear => -(w - fa.dir * fa.dir.dot(&w)),
    };
    Translation3::from(shift) * about * wb.pose
}

fn interval(o: &crate::geometry::collision::Obb, l: &Vector3<f64>) -> (f64, f64) {
    let c = o.center.coords.dot(l);
    let r: f64 = (0..3)
        .map(|i| o.half[i] * o.axes.column(i).dot(l).abs())
        .sum();
    (c - r, c + r)
}

fn overlap(a: (f64, f64), b: (f64, f64)) -> f64 {
    a.1.min(b.1) - a.0.max(b.0)
}

/// Whether a coplanar candidate can hold without the parts interpenetrating (colinear ones
/// always can, as far as this prior knows). With the relation made to hold, two solids
/// interpenetrate when they overlap by more than `MAX_PENETRATION_MM` across the plane
/// and by more than `margin` (mm, for the observation noise left in the plane) along both
/// in-plane directions: the in-plane positions are still as observed, so neighbours side by
/// side must not count. `exempt_a`/`exempt_b` are shapes not to check (shafts in holes).
#[allow(clippy::too_many_arguments)]
pub fn plausible(
    ta: &PartType,
    wa: &WorldFeatures,
    tb: &PartType,
    wb: &WorldFeatures,
    pair: FeaturePair,
    exempt_a: &[usize],
    exempt_b: &[usize],
    margin: f64,
) -> bool {
    if pair.kind != RelationKind::Coplanar {
        return true;
    }
    let moved = aligned_pose(wa, wb, pair);
    let n = wa.get(pair.kind, pair.fa).dir;
    let e1 = super::any_perpendicular(&n);
    let e2 = n.cross(&e1);
    for (i, sa) in ta.shapes.iter().enumerate() {
        if exempt_a.contains(&i) {
            continue;
        }
        let oa = shape_obb(&wa.pose, sa);
        for (j, sb) in tb.shapes.iter().enumerate() {
            if exempt_b.contains(&j) {
                continue;
            }
            let ob = shape_obb(&moved, sb);
            if overlap(interval(&oa, &n), interval(&ob, &n)) > MAX_PENETRATION_MM
                && overlap(interval(&oa, &e1), interval(&ob, &e1)) > margin
                && overlap(interval(&oa, &e2), interval(&ob, &e2)) > margin
            {
                return false;
            }
        }
    }
    true
}
