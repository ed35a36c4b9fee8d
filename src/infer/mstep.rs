//! The M-step of CEM (eq. 9): maximise log p(Z|X) + log p(E, S = Ŝ | X) over all non-fixed
//! poses by on-manifold Levenberg–Marquardt, each chosen relation a Gaussian virtual
//! observation of its sample residuals with standard deviation `sigma_rel`.

use super::problem::Problem;
use super::sparse::{BlockSym, FactorCache};
use crate::geometry::{Pose, RelationKind, Row};
use crate::graph::Candidate;
use nalgebra::DVector;

pub struct MStepReport {
    pub cost: f64,
}

fn add_rows(
    p: &Problem,
    c: &Candidate,
    rows: &[Row],
    w: f64,
    h: &mut BlockSym,
    g: &mut DVector<f64>,
) {
    let (va, vb) = (p.var[c.a], p.var[c.b]);
    h.add_rows(va, vb, rows.iter().map(|r| (&r.ja, &r.jb)), w);
    for r in rows {
        if let Some(a) = va {
            let mut gb = g.fixed_view_mut::<6, 1>(6 * a, 0);
            gb += (w * r.r) * r.ja.transpose();
        }
        if let Some(b) = vb {
            let mut gb = g.fixed_view_mut::<6, 1>(6 * b, 0);
            gb += (w * r.r) * r.jb.transpose();
        }
    }
}

/// The cost at `x` (the observations' and the relations') and every relation's rows there,
/// one after another, so that an accepted step's rows serve the next normal equations.
fn cost(p: &Problem, x: &[Pose], on: &[Candidate], w: f64, rows: &mut Vec<Row>) -> f64 {
    let mut c = p.obs_cost(x);
    rows.clear();
    for cand in on {
        let start = rows.len();
        p.relation_rows(cand, x, rows);
        c += rows[start..].iter().map(|r| w * r.r * r.r).sum::<f64>();
    }
    c
}

/// Run LM from `x` with relations `on`; returns the improved poses.
pub fn m_step(
    p: &Problem,
    x: &mut Vec<Pose>,
    on: &[Candidate],
    sigma_rel: f64,
    max_iter: usize,
) -> MStepReport {
    m_step_capped(p, x, on, sigma_rel, max_iter, f64::INFINITY)
}

/// Steps after which `m_step_capped` may give up.
const CAP_AFTER: usize = 1;
const GIVE_UP_GAINS: f64 = 10.0;

/// `m_step`, given up (its cost returned as it stands, above `cap`, and `x` where the
/// steps so far took it) when after `CAP_AFTER` steps the cost would stay above `cap`
/// even if it fell `GIVE_UP_GAINS` times as far again as it did in the last step. The
/// consistency repair weighs dozens of leave-one-out fits to keep only the cheapest; from
/// a strained start most of them end orders of magnitude above the best, and their cost
/// has fallen to within a fraction of a percent of its end in the first step (the
/// relations' sample residuals are nearly linear in the poses), so one step tells: a
/// second only doubled the factorisations of the fits given up, and changed no answer
/// of `eval paper`, `eval kit2` or `collide_check`. A fit that is still falling fast is
/// not given up: one 105 after two steps from 10⁵, against a best of 34, ended at 25.
pub fn m_step_capped(
    p: &Problem,
    x: &mut Vec<Pose>,
    on: &[Candidate],
    sigma_rel: f64,
    max_iter: usize,
    cap: f64,
) -> MStepReport {
    // Only a spanning set of each class of relations: the same constraints, but a class of
    // k flush faces couples k parts in a star instead of all k² pairs, which keeps the
    // normal equations sparse.
    let spanning = super::classes::spanning(p, on);
    let on = spanning.as_slice();
    let n = 6 * p.nvars;
    let w = 1.0 / (sigma_rel * sigma_rel);
    // Rows of every relation at `x`, in the order of `on`, with where each one's start.
    let mut rows = Vec::new();
    let mut trial = Vec::new();
    let mut lambda = 1e-6;
    let mut current = cost(p, x, on, w, &mut rows);
    if n == 0 {
        return MStepReport { cost: current };
    }
    let mut g = DVector::zeros(n);
    let mut factor = FactorCache::default();
    let mut last_gain = f64::INFINITY;
    for step in 0..max_iter {
        if step >= CAP_AFTER && current - GIVE_UP_GAINS * last_gain > cap {
            break;
        }
        let mut h = BlockSym::new(p.nvars);
        g.fill(0.0);
        p.obs_normal_equations(x, &mut h, &mut g);
        let mut start = 0;
        for cand in on {
            let len = row_count(p, cand);
            add_rows(p, cand, &rows[start..start + len], w, &mut h, &mut g);
            start += len;
        }
        let mut improved = false;
        for _ in 0..10 {
            let Some(step) = h.solve_damped_cached(&g, lambda, 0.0, &mut factor) else {
                lambda *= 10.0;
                continue;
            };
            let delta = -step;
            let candidate = p.retract_all(x, &delta);
            let c = cost(p, &candidate, on, w, &mut trial);
            if c <= current {
                let gain = current - c;
                last_gain = gain;
                *x = candidate;
                current = c;
                std::mem::swap(&mut rows, &mut trial);
                lambda = (lambda * 0.3).max(1e-12);
                improved = true;
                if gain <= 1e-10 * (1.0 + current) || delta.amax() < 1e-10 {
                    return MStepReport { cost: current };
                }
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    MStepReport { cost: current }
}

/// How many rows `relation_rows` gives a candidate (both directions).
fn row_count(p: &Problem, c: &Candidate) -> usize {
    let (ta, tb) = (p.type_of(c.a), p.type_of(c.b));
    match c.kind() {
        RelationKind::Coplanar => {
            ta.planes[c.pair.fa].samples.len() + tb.planes[c.pair.fb].samples.len()
        }
        RelationKind::Colinear => {
            3 * (ta.axes[c.pair.fa].samples.len() + tb.axes[c.pair.fb].samples.len())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalog::parse_catalog;
    use crate::geometry::FeaturePair;
    use crate::scene::{Scene, ScenePart};
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    /// A capped fit is the full fit wherever the full fit ends below the cap, and gives
    /// up above it where the relations cannot hold together.
    #[test]
    fn a_capped_fit_is_the_full_fit_unless_it_cannot_reach_the_cap() {
        let cat =
            parse_catalog(include_str!("../../config/parts.toml"), "config/parts.toml").unwrap();
        let part = |id: &str, t: &str, fixed: bool, z: f64| ScenePart {
            id: id.into(),
            type_name: t.into(),
            type_index: cat.type_index(t).unwrap(),
            fixed,
            world_from_part: Isometry3::from_parts(
                Translation3::new(1.0, -2.0, z),
                UnitQuaternion::from_euler_angles(0.02, -0.01, 0.3),
            ),
            sigma_t: 2.0,
            sigma_r_deg: 2.0,
            truth: None,
        };
        let mut plate = part("plate", "baseplate", true, 0.0);
        plate.world_from_part = Isometry3::identity();
        let scene = Scene {
            parts: vec![plate, part("cube", "cube", false, 18.0)],
        };
        let p = Problem::new(&cat, &scene);
        let plane = |t: usize, n: &str| {
            cat.types[scene.parts[t].type_index]
                .planes
                .iter()
                .position(|f| f.name == n)
                .unwrap()
        };
        let flush = |cube_face: &str| Candidate {
            a: 0,
            b: 1,
            pair: FeaturePair {
                kind: RelationKind::Coplanar,
                fa: plane(0, "top"),
                fb: plane(1, cube_face),
            },
        };
        let fit = |on: &[Candidate], cap: f64| {
            let mut x: Vec<Pose> = scene.parts.iter().map(|q| q.world_from_part).collect();
            let rep = m_step_capped(&p, &mut x, on, 0.01, 30, cap);
            (rep.cost, x[1])
        };
        // The cube on the plate: the full fit ends near the observation's cost.
        let seated = [flush("bottom")];
        let (full, pose) = fit(&seated, f64::INFINITY);
        let (capped, capped_pose) = fit(&seated, 2.0 * full);
        assert_eq!(capped, full);
        assert_eq!(capped_pose, pose);
        // Its bottom and its top both on the plate's top: 30 mm of strain that no pose
        // relieves. Against a cap far below that, the fit gives up before its end, by
        // then within a millionth of it.
        let torn = [flush("bottom"), flush("top")];
        let (full, _) = fit(&torn, f64::INFINITY);
        let (capped, _) = fit(&torn, full / 100.0);
        assert!(
            capped > full && capped < full * (1.0 + 1e-6),
            "{capped} {full}"
        );
    }
}
