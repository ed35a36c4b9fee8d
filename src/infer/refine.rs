//! The final refinement of eq. 10: maximise p(Z|X) subject to f(X) = 0 for every chosen
//! relation, by SQP. Each step is a QP with equality constraints solved by clarabel.
//!
//! Robustness to redundant constraints: a relation's sample equations (both directions)
//! outnumber the degrees of freedom it constrains (3 for coplanar, 4 for colinear), and
//! relations on a cycle of parts repeat each other. Each relation's rows are first
//! compressed to its rank; redundancy across relations remains, and its linearised
//! right-hand sides disagree at second order away from the solution, which would make the
//! QP infeasible. So each step first takes the least-squares restoration step δc (a
//! Levenberg–Marquardt step on the constraints alone) and asks the QP for J δ = J δc —
//! consistent by construction, and equal to J δ = −f wherever that is solvable.
//!
//! Stopping: converged when the constraints hold to `TARGET_MM` and a step moves no
//! feature by more than `STEP_MM` (or the steps stop shrinking below `STEP_FLOOR_MM`). A
//! start far from the constraints is first brought near them by the soft-penalty fit of
//! eq. 9, so that the SQP does not leap into another local optimum. A set of relations
//! that cannot hold together shows as a residual that stops falling, and the SQP gives up
//! on it early.

use super::mstep::m_step;
use super::problem::Problem;
use super::sparse::{csc_from_triplets, BlockSym, FactorCache};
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
/// The SQP has converged when a step moves no feature by more than `STEP_MM` — far below
/// anything an observation can tell — or by at most `STEP_FLOOR_MM` without having
/// shrunk: the QP's rounding then moves the iterates as much as the convergence.
const STEP_MM: f64 = 1e-8;
const STEP_FLOOR_MM: f64 = 1e-6;
/// Clarabel's tolerances for each QP. The SQP is the outer loop: a step solved to 1e-6
/// relative still converges it, and the constraints are made exact by the restoration
/// steps, not by the QP. At clarabel's default 1e-8 the first QP of a refinement — the
/// largest step, its equality rows redundant across relations so that the KKT system is
/// regularised — took 12 to 100 interior-point iterations to end `AlmostSolved`, up to
/// 4 ms of a 9-part solve; at 1e-6 it is solved at the initial point, like the rest.
const QP_TOL: f64 = 1e-6;
/// A start with a constraint residual above this (mm) is first fitted with the relations
/// as soft penalties of this standard deviation (mm), as CEM's M-step does.
const PENALTY_START_MM: f64 = 0.05;
const PENALTY_SIGMA_MM: f64 = 0.01;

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

/// Each relation's rows compressed to its rank by the eigendecomposition of their 12 × 12
/// (6 × 6 against a fixed part) Gram matrix JᵀJ = V S² Vᵀ: compressed row k is s_k v_kᵀ
/// and its residual u_kᵀ f = v_kᵀ Jᵀ f / s_k. Cheaper than an SVD of the m × 12 rows, and
/// exact enough: a relation's constraining singular values are within a few orders of each
/// other (lever arms of millimetres to centimetres), and the rest are zero.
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
        if k == 0 {
            continue;
        }
        let rank_max = match c.kind() {
            RelationKind::Coplanar => 3,
            RelationKind::Colinear => 4,
        };
        let gram = jl.tr_mul(&jl);
        let jtf = jl.tr_mul(&fl);
        let eig = nalgebra::SymmetricEigen::new(gram);
        let mut order: Vec<usize> = (0..k).collect();
        order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
        let emax = eig.eigenvalues[order[0]].max(1e-300);
        for &e_idx in order.iter().take(rank_max) {
            let e = eig.eigenvalues[e_idx];
            // Singular values below 1e-6 of the largest are rounding of the Gram matrix.
            if e <= 1e-12 * emax {
                break;
            }
            let s = e.sqrt();
            let v = eig.eigenvectors.column(e_idx).into_owned();
            let row = out.f.len();
            out.f.push(v.dot(&jtf) / s);
            let mut by_block = [(None, RowVector6::zeros()), (None, RowVector6::zeros())];
            for (bi, (var, _)) in blocks.iter().enumerate() {
                for col in 0..6 {
                    let val = s * v[6 * bi + col];
                    by_block[bi].1[col] = val;
                    if val != 0.0 {
                        out.rows.push((row, 6 * var + col, val));
                    }
                }
                by_block[bi].0 = Some(*var);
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

/// The restoration step δc = argmin ‖J δ + f‖² + μ‖δ‖², μ tiny, and the objective's
/// gradient with its part in the constraints' row space taken off, g − Jᵀz with z the
/// least-squares multipliers, both from one factorisation of the sparse normal equations.
fn restoration(
    nvars: usize,
    lin: &Linearised,
    g: &DVector<f64>,
    factor: &mut FactorCache,
) -> (DVector<f64>, DVector<f64>) {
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
    let mut sol = [jtf, g.clone()];
    if jtj.solve_damped_many(&mut sol, 0.0, mu, factor).is_none() {
        return (DVector::zeros(6 * nvars), g.clone());
    }
    let [dc, y] = sol;
    // g − JᵀJ (JᵀJ + μI)⁻¹ g, JᵀJ applied row by row.
    let mut reduced = g.clone();
    for (a, ja, b, jb) in &lin.blocks {
        let mut jy = 0.0;
        for (blk, j) in [(a, ja), (b, jb)] {
            if let Some(v) = blk {
                jy += j.dot(&y.fixed_rows::<6>(6 * v).transpose());
            }
        }
        for (blk, j) in [(a, ja), (b, jb)] {
            if let Some(v) = blk {
                let mut seg = reduced.fixed_view_mut::<6, 1>(6 * v, 0);
                seg -= jy * j.transpose();
            }
        }
    }
    (-dc, reduced)
}

/// Largest distance of a feature sample from the part's origin (at least 1 mm): turns a
/// rotation step into the displacement of the part's features.
fn extent(p: &Problem, i: usize) -> f64 {
    let t = p.type_of(i);
    t.planes
        .iter()
        .flat_map(|f| &f.samples)
        .chain(t.axes.iter().flat_map(|f| &f.samples))
        .map(|s| s.coords.norm())
        .fold(1.0, f64::max)
}

/// Largest displacement of any part's features by a step, mm (to first order).
fn step_mm(p: &Problem, extents: &[f64], delta: &DVector<f64>) -> f64 {
    (0..p.n())
        .filter_map(|i| p.var[i].map(|v| (i, v)))
        .map(|(i, v)| {
            let d = delta.fixed_rows::<6>(6 * v);
            d.fixed_rows::<3>(0).norm() + extents[i] * d.fixed_rows::<3>(3).norm()
        })
        .fold(0.0, f64::max)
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
        .tol_gap_abs(QP_TOL)
        .tol_gap_rel(QP_TOL)
        .tol_feas(QP_TOL)
        .build()
        .expect("valid clarabel settings");
    let extents: Vec<f64> = (0..p.n()).map(|i| extent(p, i)).collect();
    // Far from the constraints (from the observations themselves, say), a full SQP step
    // follows linearised rotations millimetres off and can land in another, worse local
    // optimum of eq. 10. The soft-penalty fit of eq. 9 first (Levenberg–Marquardt, which
    // only accepts descent) brings the iterates next to the optimum the observations
    // point at; CEM's poses are such a fit already.
    let start_worst = residuals(p, &x, cons).iter().cloned().fold(0.0, f64::max);
    if start_worst > PENALTY_START_MM {
        m_step(p, &mut x, cons, PENALTY_SIGMA_MM, 50);
    }
    let mut history: Vec<f64> = Vec::new();
    let mut last_step = f64::INFINITY;
    let mut factor = FactorCache::default();
    for _ in 0..max_iter {
        iterations += 1;
        let lin = compress(p, &x, cons);
        let m = lin.f.len();
        let mut h = BlockSym::new(p.nvars);
        let mut g = DVector::zeros(n);
        p.obs_normal_equations(&x, &mut h, &mut g);
        // The QP is posed with the gradient's row-space part taken off (the least-squares
        // multipliers' constraint force): on the feasible set J δ is fixed, so that part
        // only shifts the objective by a constant and the solution δ is the same, but the
        // data clarabel's relative tolerances are measured against now shrink with the
        // KKT residual. Posed with g itself, redundant rows (relations repeating each
        // other around cycles of parts) take multipliers of 1e8 and the step jitters at
        // 1e-5 mm forever.
        let (dc, q) = restoration(p.nvars, &lin, &g, &mut factor);
        let pm = h.to_csc_upper(&[]);
        let am = csc_from_triplets(m, n, &lin.rows);
        let mut b = vec![0.0; m];
        for &(r, c, v) in &lin.rows {
            b[r] += v * dc[c];
        }
        let cones = [SupportedConeT::ZeroConeT(m)];
        let solved = match DefaultSolver::new(&pm, q.as_slice(), &am, &b, &cones, settings.clone())
        {
            Ok(mut solver) => {
                solver.solve();
                match solver.solution.status {
                    SolverStatus::Solved | SolverStatus::AlmostSolved => {
                        Some(DVector::from_vec(solver.solution.x.clone()))
                    }
                    _ => None,
                }
            }
            Err(_) => None,
        };
        // Without a QP solution the restoration step alone keeps the iterates feasible,
        // but says nothing of optimality: such a step never ends the SQP.
        let qp_solved = solved.is_some();
        let delta = solved.unwrap_or_else(|| dc.clone());
        x = p.retract_all(&x, &delta);
        let step = step_mm(p, &extents, &delta);
        let worst = residuals(p, &x, cons).iter().cloned().fold(0.0, f64::max);
        let settled = step <= STEP_MM || (step <= STEP_FLOOR_MM && step > 0.5 * last_step);
        last_step = step;
        if qp_solved && worst <= TARGET_MM && settled {
            break;
        }
        history.push(worst);
        // Relations that hold together converge quadratically once close; a residual
        // that has not fallen tenfold in three steps belongs to a set that cannot hold
        // (it creeps towards an infimum it never reaches), and more steps only move the
        // iterates further from the observations.
        let k = history.len();
        if k >= 6
            && history[k - 3..].iter().all(|&w| w > EXACT_MM)
            && history[k - 1] > 0.1 * history[k - 4]
        {
            break;
        }
    }
    // Polish with pure restoration steps: they make the constraints exact to rounding.
    for _ in 0..3 {
        let lin = compress(p, &x, cons);
        let (dc, _) = restoration(p.nvars, &lin, &DVector::zeros(n), &mut factor);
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
