//! The compatibility hypothesis test of §III.B: can two candidate relations between the same
//! two parts hold at once, i.e. does a relative pose exist that satisfies both? It depends
//! only on the two part types and the features involved, so answers are cached per
//! part-type pair. An incompatible pair is an edge of the relation graph.
//!
//! Each relation asks the relative rotation to map one direction onto ± another (plane
//! normals, axis directions) and the translation to satisfy 1 (coplanar) or 2 (colinear)
//! linear equations once the rotation is known. Two direction constraints either fix the
//! rotation (per sign choice) or, when parallel, leave one angle φ free; the translation
//! equations are then affine in (cos φ, sin φ), so feasibility is a one-dimensional search.

use crate::catalog::PartType;
use crate::geometry::{FeaturePair, RelationKind};
use nalgebra::{DMatrix, DVector, Matrix3, Point3, Rotation3, Unit, Vector3};
use std::collections::HashMap;

const DIR_TOL: f64 = 1e-6;
const DIST_TOL: f64 = 1e-5;

/// Answers of the compatibility test, cached per (type a, type b, relation, relation).
#[derive(Debug, Default)]
pub struct CompatCache {
    answers: HashMap<(usize, usize, FeaturePair, FeaturePair), bool>,
}

impl CompatCache {
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether relations `p1` and `p2`, both between a part of type `ta` (side a) and one
    /// of type `tb` (side b), can hold together.
    pub fn compatible(
        &mut self,
        types: &[PartType],
        ta: usize,
        tb: usize,
        p1: FeaturePair,
        p2: FeaturePair,
    ) -> bool {
        let key = if p1 <= p2 {
            (ta, tb, p1, p2)
        } else {
            (ta, tb, p2, p1)
        };
        *self
            .answers
            .entry(key)
            .or_insert_with(|| compatible(&types[ta], &types[tb], p1, p2))
    }

    pub fn len(&self) -> usize {
        self.answers.len()
    }

    pub fn is_empty(&self) -> bool {
        self.answers.is_empty()
    }
}

/// What one relation demands of the relative pose b_from_a = (R, t).
struct Demand {
    dir_a: Vector3<f64>,
    dir_b: Vector3<f64>,
    point_a: Point3<f64>,
    /// Rows n with n·(R p_a + t) = n·q_b.
    rows: Vec<Vector3<f64>>,
    point_b: Point3<f64>,
}

fn demand(ta: &PartType, tb: &PartType, p: FeaturePair) -> Demand {
    match p.kind {
        RelationKind::Coplanar => {
            let (a, b) = (&ta.planes[p.fa], &tb.planes[p.fb]);
            Demand {
                dir_a: a.normal.into_inner(),
                dir_b: b.normal.into_inner(),
                point_a: a.point,
                rows: vec![b.normal.into_inner()],
                point_b: b.point,
            }
        }
        RelationKind::Colinear => {
            let (a, b) = (&ta.axes[p.fa], &tb.axes[p.fb]);
            let u = b.direction.into_inner();
            let e1 = any_perpendicular(&u);
            let e2 = u.cross(&e1);
            Demand {
                dir_a: a.direction.into_inner(),
                dir_b: u,
                point_a: a.point,
                rows: vec![e1, e2],
                point_b: b.point,
            }
        }
    }
}

pub(crate) fn any_perpendicular(u: &Vector3<f64>) -> Vector3<f64> {
    let helper = if u.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    u.cross(&helper).normalize()
}

/// Rotation taking orthonormal frame (x, y) of a onto (x', y') of b.
fn rotation_between_frames(
    x: &Vector3<f64>,
    y: &Vector3<f64>,
    xb: &Vector3<f64>,
    yb: &Vector3<f64>,
) -> Matrix3<f64> {
    let fa = Matrix3::from_columns(&[*x, *y, x.cross(y)]);
    let fb = Matrix3::from_columns(&[*xb, *yb, xb.cross(yb)]);
    fb * fa.transpose()
}

/// Least-squares residual norm of A t = b.
fn inconsistency(a: &DMatrix<f64>, b: &DVector<f64>) -> f64 {
    let svd = a.clone().svd(true, true);
    match svd.solve(b, 1e-9) {
        Ok(t) => (a * t - b).norm(),
        Err(_) => f64::INFINITY,
    }
}

fn translation_system(ds: &[&Demand; 2], r: &Matrix3<f64>) -> (DMatrix<f64>, DVector<f64>) {
    let n = ds.iter().map(|d| d.rows.len()).sum();
    let mut a = DMatrix::zeros(n, 3);
    let mut b = DVector::zeros(n);
    let mut i = 0;
    for d in ds {
        let rp = r * d.point_a.coords;
        for row in &d.rows {
            a.row_mut(i).copy_from(&row.transpose());
            b[i] = row.dot(&(d.point_b.coords - rp));
            i += 1;
        }
    }
    (a, b)
}

fn compatible(ta: &PartType, tb: &PartType, p1: FeaturePair, p2: FeaturePair) -> bool {
    if p1 == p2 {
        return true;
    }
    let d1 = demand(ta, tb, p1);
    let d2 = demand(ta, tb, p2);
    let ds = [&d1, &d2];
    let cos_a = d1.dir_a.dot(&d2.dir_a);
    for s1 in [1.0, -1.0] {
        for s2 in [1.0, -1.0] {
            let y1 = d1.dir_b * s1;
            let y2 = d2.dir_b * s2;
            if (1.0 - cos_a.abs()) > DIR_TOL {
                // Rotation fixed by the two directions, if their angle is preserved.
                if (cos_a - y1.dot(&y2)).abs() > DIR_TOL {
                    continue;
                }
                let xa = d1.dir_a;
                let ya = (d2.dir_a - xa * cos_a).normalize();
                let yb = (y2 - y1 * y1.dot(&y2)).normalize();
                let r = rotation_between_frames(&xa, &ya, &y1, &yb);
                let (a, b) = translation_system(&ds, &r);
                if inconsistency(&a, &b) < DIST_TOL {
                    return true;
                }
            } else {
                // Parallel directions in a: need the images parallel with matching sense.
                let c = cos_a.signum();
                if (y1 * c - y2).norm() > DIR_TOL {
                    continue;
                }
                let x = d1.dir_a;
                let px = any_perpendicular(&x);
                let py = any_perpendicular(&y1);
                let r0 = rotation_between_frames(&x, &px, &y1, &py);
                if feasible_over_angle(&ds, &r0, &x) {
                    return true;
                }
            }
        }
    }
    false
}

/// Search φ for R = R0·Rot(x, φ) making the translation equations consistent.
fn feasible_over_angle(ds: &[&Demand; 2], r0: &Matrix3<f64>, x: &Vector3<f64>) -> bool {
    let axis = Unit::new_normalize(*x);
    let eval = |phi: f64| {
        let r = r0 * Rotation3::from_axis_angle(&axis, phi).into_inner();
        let (a, b) = translation_system(ds, &r);
        inconsistency(&a, &b)
    };
    // The residual is a smooth function of (cos φ, sin φ): a coarse grid finds the basins,
    // golden-section search the minimum within the best two.
    let steps = 72;
    let h = std::f64::consts::TAU / steps as f64;
    let mut grid: Vec<(f64, f64)> = (0..steps)
        .map(|k| (k as f64 * h, eval(k as f64 * h)))
        .collect();
    grid.sort_by(|a, b| a.1.total_cmp(&b.1));
    let mut best = grid[0].1;
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for &(phi0, _) in grid.iter().take(2) {
        let (mut lo, mut hi) = (phi0 - h, phi0 + h);
        for _ in 0..60 {
            let m1 = hi - g * (hi - lo);
            let m2 = lo + g * (hi - lo);
            if eval(m1) < eval(m2) {
                hi = m2;
            } else {
                lo = m1;
            }
        }
        best = best.min(eval(0.5 * (lo + hi)));
    }
    best < DIST_TOL
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalog::parse_catalog;

    fn kit() -> crate::catalog::Catalog {
        parse_catalog(include_str!("../../config/parts.toml"), "config/parts.toml").unwrap()
    }

    fn plane(t: &PartType, name: &str) -> usize {
        t.planes.iter().position(|p| p.name == name).unwrap()
    }

    fn axis(t: &PartType, name: &str) -> usize {
        t.axes.iter().position(|p| p.name == name).unwrap()
    }

    #[test]
    fn parallel_faces_of_one_part_cannot_both_lie_on_one_plane() {
        let cat = kit();
        let (plate, cube) = (
            cat.type_index("baseplate").unwrap(),
            cat.type_index("cube").unwrap(),
        );
        let (tp, tc) = (&cat.types[plate], &cat.types[cube]);
        let on_bottom = FeaturePair {
            kind: RelationKind::Coplanar,
            fa: plane(tp, "top"),
            fb: plane(tc, "bottom"),
        };
        let on_top = FeaturePair {
            kind: RelationKind::Coplanar,
            fa: plane(tp, "top"),
            fb: plane(tc, "top"),
        };
        let side = FeaturePair {
            kind: RelationKind::Coplanar,
            fa: plane(tp, "px"),
            fb: plane(tc, "px"),
        };
        let mut cache = CompatCache::new();
        assert!(!cache.compatible(&cat.types, plate, cube, on_bottom, on_top));
        // Resting on the plate and flush with its edge: fine.
        assert!(cache.compatible(&cat.types, plate, cube, on_bottom, side));
        // Resting on the plate with its vertical hole over a plate hole: fine; with its
        // horizontal hole on a (vertical) plate hole: impossible.
        let hole = |name: &str| FeaturePair {
            kind: RelationKind::Colinear,
            fa: axis(tp, "hole_r5_c5"),
            fb: axis(tc, name),
        };
        assert!(cache.compatible(&cat.types, plate, cube, on_bottom, hole("hole_z")));
        assert!(!cache.compatible(&cat.types, plate, cube, on_bottom, hole("hole_x")));
    }

    #[test]
    fn two_holes_fit_two_holes_only_at_the_same_pitch() {
        let cat = kit();
        let (plate, stick) = (
            cat.type_index("baseplate").unwrap(),
            cat.type_index("stick5").unwrap(),
        );
        let (tp, ts) = (&cat.types[plate], &cat.types[stick]);
        let pair = |p: &str, s: &str| FeaturePair {
            kind: RelationKind::Colinear,
            fa: axis(tp, p),
            fb: axis(ts, s),
        };
        let mut cache = CompatCache::new();
        // Stick holes 1 and 2 are 30 mm apart, as are plate holes c5 and c6 (and r5/r6:
        // the free rotation about the axis turns the stick to either).
        assert!(cache.compatible(
            &cat.types,
            plate,
            stick,
            pair("hole_r5_c5", "hole_1"),
            pair("hole_r5_c6", "hole_2")
        ));
        assert!(cache.compatible(
            &cat.types,
            plate,
            stick,
            pair("hole_r5_c5", "hole_1"),
            pair("hole_r6_c5", "hole_2")
        ));
        // 30 mm in the stick, 60 mm on the plate, or √2·30 diagonally: no.
        assert!(!cache.compatible(
            &cat.types,
            plate,
            stick,
            pair("hole_r5_c5", "hole_1"),
            pair("hole_r5_c7", "hole_2")
        ));
        assert!(!cache.compatible(
            &cat.types,
            plate,
            stick,
            pair("hole_r5_c5", "hole_1"),
            pair("hole_r6_c6", "hole_2")
        ));
        // 60 mm in the stick (holes 1 and 3) on plate holes 60 apart: yes.
        assert!(cache.compatible(
            &cat.types,
            plate,
            stick,
            pair("hole_r5_c5", "hole_1"),
            pair("hole_r5_c7", "hole_3")
        ));
        assert!(cache.len() == 5);
    }
}
