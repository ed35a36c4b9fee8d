//! The contact prior, our addition to the paper's model: solid parts do not sink into each
//! other. A candidate relation is implausible when making it hold — turning and shifting one
//! part the least that lines its feature up with the other's — would push the two parts'
//! solids more than `MAX_PENETRATION_MM` into each other. A stick lying on two cubes cannot
//! have its top face flush with theirs; a screw's head cannot sit 6 mm inside the stick it
//! holds. Holes are not modelled in the solids, so a shaft is not checked against the other
//! part when the pair has a colinear candidate on its axis: it may be in the other part's
//! hole. A shaft is the narrowest cylinder of its part about that axis, and only if the
//! other part has material around a hole of its width (`shafts`): a washer is a cylinder
//! about its bore too, but it cannot go into a slat's hole, so it must not sink into the
//! slat any more than a cube may.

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
    (0..t.axes.len()).map(|f| coaxial_to(t, f)).collect()
}

/// Shapes of a part type that are cylinders coaxial with its axis `f`.
fn coaxial_to(t: &PartType, f: usize) -> Vec<usize> {
    let ax = &t.axes[f];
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
}

fn cylinder_radius(t: &PartType, shape: usize) -> f64 {
    match t.shapes[shape].kind {
        ShapeKind::Cylinder { radius, .. } => radius,
        ShapeKind::Box { .. } => f64::INFINITY,
    }
}

/// How wide a hole along axis `f` of type `t` can be with material still around it: the
/// narrowest of the part's cylinders about the axis (a bore inside a washer is narrower
/// than the washer), else the most room any box that the axis passes through leaves
/// around it, measured across the axis.
fn room_around(t: &PartType, coax: &[usize], f: usize) -> f64 {
    if !coax.is_empty() {
        return coax
            .iter()
            .map(|&s| cylinder_radius(t, s))
            .fold(f64::INFINITY, f64::min);
    }
    let ax = &t.axes[f];
    let d = ax.direction.into_inner();
    let mut best: f64 = 0.0;
    for s in &t.shapes {
        let ShapeKind::Box { size } = &s.kind else {
            continue;
        };
        let c = s.part_from_shape.translation.vector;
        let w = c - ax.point.coords;
        let nearest = ax.point.coords + d * d.dot(&w);
        let mut room = f64::INFINITY;
        for i in 0..3 {
            let e = s.part_from_shape.rotation * Vector3::ith(i, 1.0);
            if e.dot(&d).abs() < 1e-6 {
                room = room.min(size[i] / 2.0 - e.dot(&(nearest - c)).abs());
            }
        }
        if room.is_finite() {
            best = best.max(room);
        }
    }
    best
}

/// For a colinear pair (axis `fa` of type a, axis `fb` of type b), the shapes of each side
/// that may be a shaft in the other's hole, so not checked against it: the side's
/// narrowest cylinder about its axis, when it is narrower than the room the other side
/// has about its axis (`room_around`). At most one shape per side.
pub fn shafts(ta: &PartType, fa: usize, tb: &PartType, fb: usize) -> (Vec<usize>, Vec<usize>) {
    // Only the two axes' shapes: the base plate alone has 81 axes, and this runs for every
    // colinear candidate.
    let (ca, cb) = (&coaxial_to(ta, fa), &coaxial_to(tb, fb));
    let side = |t: &PartType, coax: &[usize], room: f64| -> Vec<usize> {
        coax.iter()
            .copied()
            .min_by(|&x, &y| cylinder_radius(t, x).total_cmp(&cylinder_radius(t, y)))
            .filter(|&s| cylinder_radius(t, s) < room)
            .into_iter()
            .collect()
    };
    (
        side(ta, ca, room_around(tb, cb, fb)),
        side(tb, cb, room_around(ta, ca, fa)),
    )
}

/// Whether plane `fp` of type a is the end face of a shaft along a's axis `fa` that fits the
/// hole along axis `fb` of type b (`shafts`): a face across the axis lying within the
/// shaft's cylinder. Such a face, set on the face the hole opens in, stands over the hole:
/// the shaft would slide in, so it holds nothing up. A collar or a head, wider than the
/// shaft, rests on the hole's rim. The catalogue gives no hole's width: a shaft is taken
/// to fit a hole it is coaxial with where `shafts` says it may.
pub fn shaft_end_over_hole(ta: &PartType, fa: usize, fp: usize, tb: &PartType, fb: usize) -> bool {
    let (sa, _) = shafts(ta, fa, tb, fb);
    let Some(&shaft) = sa.first() else {
        return false;
    };
    let (axis, plane) = (&ta.axes[fa], &ta.planes[fp]);
    if plane.normal.dot(&axis.direction).abs() < 0.99 {
        return false;
    }
    let r = cylinder_radius(ta, shaft);
    // Only a shaft with something wider on it (a pin's collar, a screw's head): a part
    // that is one cylinder (a ring, a washer) is not known to be narrower than the hole,
    // only than the material around it.
    let shouldered = coaxial_to(ta, fa)
        .iter()
        .any(|&c| cylinder_radius(ta, c) > r + 1e-6);
    shouldered
        && plane.samples.iter().all(|q| {
            let w = q - axis.point;
            (w - axis.direction.into_inner() * axis.direction.dot(&w)).norm() <= r + 1e-6
        })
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalog::parse_catalog;

    fn kit() -> crate::catalog::Catalog {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/parts.toml");
        parse_catalog(&std::fs::read_to_string(path).unwrap(), path).unwrap()
    }

    fn axis(t: &PartType, name: &str) -> usize {
        t.axes.iter().position(|a| a.name == name).unwrap()
    }

    #[test]
    fn a_shaft_fits_holes_and_a_washer_does_not() {
        let cat = kit();
        let ty = |n: &str| cat.types.iter().find(|t| t.name == n).unwrap();
        let (screw, cube, stick, disk) = (ty("screw"), ty("cube"), ty("stick3"), ty("disk"));
        let shaft = axis(screw, "shaft");
        let shaft_shape = |t: &PartType| -> Vec<usize> {
            t.shapes
                .iter()
                .enumerate()
                .filter(
                    |(_, s)| matches!(s.kind, ShapeKind::Cylinder { radius, .. } if radius == 4.0),
                )
                .map(|(i, _)| i)
                .collect()
        };
        // The screw's shaft (not its head) goes into a cube's, a slat's and a washer's hole.
        for (host, hole) in [(cube, "hole_z"), (stick, "hole_2"), (disk, "bore")] {
            let (s, h) = shafts(screw, shaft, host, axis(host, hole));
            assert_eq!(s, shaft_shape(screw), "{}", host.name);
            assert!(h.is_empty(), "{}", host.name);
        }
        // A washer (radius 15) does not fit a 20 mm slat's hole, nor another washer's bore.
        assert_eq!(
            shafts(disk, axis(disk, "bore"), stick, axis(stick, "hole_2")),
            (vec![], vec![])
        );
        assert_eq!(
            shafts(disk, axis(disk, "bore"), disk, axis(disk, "bore")),
            (vec![], vec![])
        );
    }
}
