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
    for r in rows {
        h.add_row(va, &r.ja, vb, &r.jb, w);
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
    for _ in 0..max_iter {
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
