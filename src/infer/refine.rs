//! The final refinement of eq. 10: maximise p(Z|X) subject to f(X) = 0 for every chosen
//! relation, by SQP. Each step is a QP with equality constraints solved by clarabel.
//!
//! Robustness to redundant constraints: a relation's sample equations (both directions)
//! outnumber the degrees of freedom it constrains (3 for coplanar, 4 for colinear), and
//! relations on a cycle of parts repeat each other. Each relation's rows are first
//! compressed by SVD to its rank; redundancy across relations remains, and its linearised
//! right-hand sides disagree at second order away from the solution, which would make the
//! QP infeasible. So each step first takes the least-squares restoration step δc (a
//! Levenberg–Marquardt step on the constraints alone) and asks the QP for J δ = J δc —
//! consistent by construction, and equal to J δ = −f wherever that is solvable.

use super::problem::Problem;
use super::sparse::{csc_from_triplets, BlockSym};
use crate::geometry::{Pose, RelationKind, Row};
use crate::graph::Candidate;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector, RowVector6};

/// A relation's residual below this (mm) counts as exact.
pub const EXACT_MM: f64 = 1e-6;
/// What the SQP aims for, well inside `EXACT_MM`.
const TARGET_MM: f64 = 1e-9;

#[derive(Debug, Clone)]
pub struct Refined {
    pub poses: Vec<Pose>,
    pub converged: bool,
    /// Largest two-way residual over the constraints at `poses`, mm.
    pub max_residual: f64,
    pub iterations: usize,
}

/// One compressed constraint row by pose block: (block a, its 6 entries, block b, its 6).
type BlockRow = (
    Option<usize>,
    RowVector6<f64>,
    Option<usize>,
    RowVector6<f64>,
);

struct Linearised {
    /// Triplets (row, col, value) of the compressed constraint Jacobian.
    rows: Vec<(usize, usize, f64)>,
    /// The same rows by pose block: (block a, its 6 entries, block b, its 6 entries).
    blocks: Vec<BlockRow>,
    f: Vec<f64>,
}

fn compress(p: &Problem, x: &[Pose], cons: &[Candidate]) -> Linearised {
    let mut out = Linearised {
        rows: Vec::new(),
        blocks: Vec::new(),
        f: Vec::new(),
    };
    let mut rows: Vec<Row> = Vec::new();
    for c in cons {
        rows.clear();
        p.relation_rows(c, x, &mut rows);
        let blocks: Vec<(usize, bool)> = [(p.var[c.a], true), (p.var[c.b], false)]
            .iter()
            .filter_map(|(v, is_a)| v.map(|v| (v, *is_a)))
            .collect();
        if blocks.is_empty() {
            continue;
        }
        let k = 6 * blocks.len();
        let m = rows.len();
        let mut jl = DMatrix::zeros(m, k);
        let mut fl = DVector::zeros(m);
        for (i, r) in rows.iter().enumerate() {
            fl[i] = r.r;
            for (bi, (_, is_a)) in blocks.iter().enumerate() {
                let src = if *is_a { &r.ja } else { &r.jb };
                for col in 0..6 {
                    jl[(i, 6 * bi + col)] = src[col];
                }
            }
        }
        let rank_max = match c.kind() {
            RelationKind::Coplanar => 3,
            RelationKind::Colinear => 4,
        };
        let svd = jl.svd(true, true);
        let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
        let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
        order.sort_by(|&i, &j| svd.singular_values[j].total_cmp(&svd.singular_values[i]));
        let smax = svd.singular_values.max();
        for &s_idx in order.iter().take(rank_max) {
            let s = svd.singular_values[s_idx];
            if s <= 1e-10 * smax.max(1e-300) {
                break;
            }
            let row = out.f.len();
            out.f.push(u.column(s_idx).dot(&fl));
            let mut by_block = [(None, RowVector6::zeros()), (None, RowVector6::zeros())];
            for (bi, (v, _)) in blocks.iter().enumerate() {
                for col in 0..6 {
                    let val = s * vt[(s_idx, 6 * bi + col)];
                    by_block[bi].1[col] = val;
                    if val != 0.0 {
                        out.rows.push((row, 6 * v + col, val));
                    }
                }
                by_block[bi].0 = Some(*v);
            }
            out.blocks
                .push((by_block[0].0, by_block[0].1, by_block[1].0, by_block[1].1));
        }
    }
    out
}

fn residuals(p: &Problem, x: &[Pose], cons: &[Candidate]) -> Vec<f64> {
    cons.iter().map(|c| p.relation_residual(c, x)).collect()
}

/// Restoration step: argmin ‖J δ + f‖² + μ‖δ‖², μ tiny (sparse normal equations).
fn restoration(nvars: usize, lin: &Linearised) -> DVector<f64> {
    let mut jtj = BlockSym::new(nvars);
    let mut jtf = DVector::zeros(6 * nvars);
    for ((a, ja, b, jb), f) in lin.blocks.iter().zip(&lin.f) {
        jtj.add_row(*a, ja, *b, jb, 1.0);
        for (blk, j) in [(a, ja), (b, jb)] {
            if let Some(v) = blk {
                let mut seg = jtf.fixed_view_mut::<6, 1>(6 * v, 0);
                seg += *f * j.transpose();
            }
        }
    }
    let mu = 1e-12 * jtj.max_diagonal().max(1.0);
    jtj.solve_damped(&jtf, 0.0, mu)
        .map(|d| -d)
        .unwrap_or_else(|| DVector::zeros(6 * nvars))
}

/// Solve eq. 10 from `x0` with `cons` as equality constraints.
pub fn refine(p: &Problem, x0: &[Pose], cons: &[Candidate], max_iter: usize) -> Refined {
    let n = 6 * p.nvars;
    let mut x = x0.to_vec();
    let mut iterations = 0;
    if n == 0 || cons.is_empty() {
        // Nothing constrains the free parts: the observations are the optimum.
        for (i, xi) in x.iter_mut().enumerate() {
            if p.var[i].is_some() {
                *xi = p.obs[i];
            }
        }
        let res = residuals(p, &x, cons);
        let max = res.iter().cloned().fold(0.0, f64::max);
        return Refined {
            poses: x,
            converged: max <= EXACT_MM,
            max_residual: max,
            iterations,
        };
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(100)
        .build()
        .expect("valid clarabel settings");
    for _ in 0..max_iter {
        iterations += 1;
        let lin = compress(p, &x, cons);
        let m = lin.f.len();
        let dc = restoration(p.nvars, &lin);
        let mut h = BlockSym::new(p.nvars);
        let mut g = DVector::zeros(n);
        p.obs_normal_equations(&x, &mut h, &mut g);
        let pm = h.to_csc_upper(&[]);
        let am = csc_from_triplets(m, n, &lin.rows);
        let mut b = vec![0.0; m];
        for &(r, c, v) in &lin.rows {
            b[r] += v * dc[c];
        }
        let cones = [SupportedConeT::ZeroConeT(m)];
        let delta = match DefaultSolver::new(&pm, g.as_slice(), &am, &b, &cones, settings.clone()) {
            Ok(mut solver) => {
                solver.solve();
                match solver.solution.status {
                    SolverStatus::Solved | SolverStatus::AlmostSolved => {
                        DVector::from_vec(solver.solution.x.clone())
                    }
                    _ => dc.clone(),
                }
            }
            Err(_) => dc.clone(),
        };
        x = p.retract_all(&x, &delta);
        let last_step = delta.amax();
        let worst = residuals(p, &x, cons).iter().cloned().fold(0.0, f64::max);
        if worst <= TARGET_MM && last_step < 1e-8 {
            break;
        }
    }

    // Polish with pure restoration steps: they make the constraints exact to rounding.
    for _ in 0..3 {
        let lin = compress(p, &x, cons);
        let dc = restoration(p.nvars, &lin);
        let trial = p.retract_all(&x, &dc);
        let (before, after) = (
            residuals(p, &x, cons).iter().cloned().fold(0.0, f64::max),
            residuals(p, &trial, cons)
                .iter()
                .cloned()
                .fold(0.0, f64::max),
        );
        if after < before {
            x = trial;
        } else {
            break;
        }
    }
    let mut res = residuals(p, &x, cons);
    let mut max = res.iter().cloned().fold(0.0, f64::max);
    let converged = max <= EXACT_MM;
    if !converged {
        // Constraints that cannot hold together send the iterates anywhere (a part turned
        // over satisfies a contradictory pair of plane relations as badly as upright, and
        // the observations no longer hold it); the best estimate is where refinement began.
        x = x0.to_vec();
        res = residuals(p, &x, cons);
        max = res.iter().cloned().fold(0.0, f64::max);
    }
    Refined {
        poses: x,
        converged,
        max_residual: max,
        iterations,
    }
}
