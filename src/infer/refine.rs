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
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DVector, RowVector6, SMatrix, SVector};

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

/// Each relation's rows compressed to its rank by a pivoted Cholesky factorisation of their
/// 12 × 12 (6 × 6 against a fixed part) Gram matrix JᵀJ = L Lᵀ: the compressed rows are
/// Lᵀ, and their residuals c solve L c = Jᵀ f. The least-squares problem and the QP's
/// feasible set are those of the m sample rows. Exact enough: a relation's constraining
/// directions are within a few orders of each other (lever arms of millimetres to
/// centimetres), and the rest are zero. An eigendecomposition did the same at four times
/// the cost (most of the refinement's time outside the QP).
fn compress(p: &Problem, x: &[Pose], cons: &[Candidate]) -> Linearised {
    // At most four rows of two blocks of six per relation: reserved once, not grown.
    let mut out = Linearised {
        rows: Vec::with_capacity(4 * 12 * cons.len()),
        blocks: Vec::with_capacity(4 * cons.len()),
        f: Vec::with_capacity(4 * cons.len()),
    };
    let mut rows: Vec<Row> = Vec::new();
    for c in cons {
        rows.clear();
        p.relation_rows(c, x, &mut rows);
        let mut vars = [None, None];
        let mut k = 0;
        for (v, is_a) in [(p.var[c.a], true), (p.var[c.b], false)] {
            if let Some(v) = v {
                vars[k / 6] = Some((v, is_a));
                k += 6;
            }
        }
        if k == 0 {
            continue;
        }
        // Jᵀ J and Jᵀ f accumulated row by row in fixed-size storage: this runs for every
        // relation on every SQP step, and heap matrices were most of its time.
        let mut gram = SMatrix::<f64, 12, 12>::zeros();
        let mut jtf = SVector::<f64, 12>::zeros();
        for r in &rows {
            let mut j = SVector::<f64, 12>::zeros();
            for (bi, (_, is_a)) in vars.iter().flatten().enumerate() {
                let src = if *is_a { &r.ja } else { &r.jb };
                for col in 0..6 {
                    j[6 * bi + col] = src[col];
                }
            }
            gram.ger(1.0, &j, &j, 1.0);
            jtf.axpy(r.r, &j, 1.0);
        }
        let rank_max = match c.kind() {
            RelationKind::Coplanar => 3,
            RelationKind::Colinear => 4,
        };
        let (factor, residual) = pivoted_cholesky(&mut gram, &jtf, k, rank_max);
        for (l, r) in factor.iter().zip(&residual) {
            let row = out.f.len();
            out.f.push(*r);
            let mut by_block = [(None, RowVector6::zeros()), (None, RowVector6::zeros())];
            for (bi, (var, _)) in vars.iter().flatten().enumerate() {
                for col in 0..6 {
                    let val = l[6 * bi + col];
                    by_block[bi].1[col] = val;
                    // Zeros too: the QP's sparsity pattern then stays that of the
                    // relations, and its solver can be kept from one step to the next.
                    out.rows.push((row, 6 * var + col, val));
                }
                by_block[bi].0 = Some(*var);
            }
            out.blocks
                .push((by_block[0].0, by_block[0].1, by_block[1].0, by_block[1].1));
        }
    }
    out
}

/// The pivoted Cholesky factor G = L Lᵀ of a relation's k × k Gram matrix (k = 6 or 12),
/// at most `rank_max` columns, stopping at pivots below 1e-12 of the first (rounding of
/// the Gram matrix), and c with L c = Jᵀ f. Then ‖J δ + f‖² = ‖Lᵀ δ + c‖² + const: the
/// columns of L are the compressed rows and c their residuals. `gram` is overwritten.
fn pivoted_cholesky(
    gram: &mut SMatrix<f64, 12, 12>,
    jtf: &SVector<f64, 12>,
    k: usize,
    rank_max: usize,
) -> (Vec<[f64; 12]>, Vec<f64>) {
    let mut factor: Vec<[f64; 12]> = Vec::with_capacity(rank_max);
    let mut pivots: Vec<usize> = Vec::with_capacity(rank_max);
    let first = (0..k).map(|i| gram[(i, i)]).fold(0.0, f64::max);
    while factor.len() < rank_max {
        let Some((piv, d)) = (0..k)
            .filter(|i| !pivots.contains(i))
            .map(|i| (i, gram[(i, i)]))
            .max_by(|a, b| a.1.total_cmp(&b.1))
        else {
            break;
        };
        if d <= 1e-12 * first || d <= 0.0 {
            break;
        }
        let sd = d.sqrt();
        let mut l = [0.0; 12];
        for (i, li) in l.iter_mut().enumerate().take(k) {
            *li = gram[(i, piv)] / sd;
        }
        // The Schur complement: what the next columns must still explain.
        for i in 0..k {
            for j in 0..k {
                gram[(i, j)] -= l[i] * l[j];
            }
        }
        pivots.push(piv);
        factor.push(l);
    }
    // L is lower triangular on its pivot rows, in pivot order: forward substitution.
    let mut residual = Vec::with_capacity(factor.len());
    for (j, &pj) in pivots.iter().enumerate() {
        let known: f64 = (0..j).map(|i| factor[i][pj] * residual[i]).sum();
        residual.push((jtf[pj] - known) / factor[j][pj]);
    }
    (factor, residual)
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
    // A relation's compressed rows come one after another, all on the same blocks.
    for rel in lin.blocks.chunk_by(|x, y| (x.0, x.2) == (y.0, y.2)) {
        let (a, b) = (rel[0].0, rel[0].2);
        jtj.add_rows(a, b, rel.iter().map(|(_, ja, _, jb)| (ja, jb)), 1.0);
    }
    for ((a, ja, b, jb), f) in lin.blocks.iter().zip(&lin.f) {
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

/// Clarabel's solver for the SQP's steps, kept while the QPs keep their sparsity pattern:
/// the steps of one refinement usually do, and setting up the solver (equilibration,
/// ordering, symbolic factorisation) cost more than solving a step.
#[derive(Default)]
struct Qp {
    solver: Option<DefaultSolver<f64>>,
    /// The pattern of P and A the solver was set up with.
    pattern: (Vec<usize>, Vec<usize>, Vec<usize>, Vec<usize>),
}

impl Qp {
    fn solve(
        &mut self,
        pm: &CscMatrix<f64>,
        q: &[f64],
        am: &CscMatrix<f64>,
        b: &[f64],
        settings: &DefaultSettings<f64>,
    ) -> Option<DVector<f64>> {
        let same = self.solver.is_some()
            && self.pattern.0 == pm.colptr
            && self.pattern.1 == pm.rowval
            && self.pattern.2 == am.colptr
            && self.pattern.3 == am.rowval;
        let updated = same
            && self.solver.as_mut().is_some_and(|s| {
                s.update_P(&pm.nzval).is_ok()
                    && s.update_q(&q.to_vec()).is_ok()
                    && s.update_A(&am.nzval).is_ok()
                    && s.update_b(&b.to_vec()).is_ok()
            });
        if !updated {
            let cones = [SupportedConeT::ZeroConeT(am.m)];
            self.solver = DefaultSolver::new(pm, q, am, b, &cones, settings.clone()).ok();
            self.pattern = (
                pm.colptr.clone(),
                pm.rowval.clone(),
                am.colptr.clone(),
                am.rowval.clone(),
            );
        }
        let solver = self.solver.as_mut()?;
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                Some(DVector::from_column_slice(&solver.solution.x))
            }
            _ => None,
        }
    }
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
        .presolve_enable(false)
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
    let mut qp = Qp::default();
    let mut sqp_converged = false;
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
        let solved = qp.solve(&pm, q.as_slice(), &am, &b, &settings);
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
            sqp_converged = true;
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
    // Where the SQP stopped short of its target, polish with pure restoration steps: they
    // make the constraints exact to rounding. Where it met it, they would move the poses
    // by less than `TARGET_MM`, and cost a tenth of a large refinement.
    for _ in 0..if sqp_converged { 0 } else { 3 } {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Compressed rows must keep the least-squares problem of the sample rows: for a rank-3
    /// set of 8 rows on 12 unknowns, ‖J δ + f‖² − ‖Lᵀ δ + c‖² is one constant for every δ.
    #[test]
    fn compressed_rows_keep_the_least_squares_problem() {
        // Entries from a fixed pseudo-random sequence (sines of one progression are rank 2).
        let hash = |k: usize| ((k * 7919 + 104_729) % 1009) as f64 / 1009.0 - 0.5;
        let a = nalgebra::SMatrix::<f64, 8, 3>::from_fn(|i, j| hash(i * 3 + j));
        let b = nalgebra::SMatrix::<f64, 3, 12>::from_fn(|i, j| hash(100 + i * 12 + j));
        let j = a * b;
        // f in J's column space, as sample residuals of a relation are to first order.
        let f = j * SVector::<f64, 12>::from_fn(|i, _| 0.1 * i as f64 - 0.4);
        let mut gram = j.transpose() * j;
        let jtf = j.transpose() * f;
        let (factor, c) = pivoted_cholesky(&mut gram, &jtf, 12, 4);
        assert_eq!(factor.len(), 3, "the rank is found, not the cap");
        let compressed = |d: &SVector<f64, 12>| {
            factor
                .iter()
                .zip(&c)
                .map(|(l, ci)| {
                    (l.iter().zip(d.iter()).map(|(x, y)| x * y).sum::<f64>() + ci).powi(2)
                })
                .sum::<f64>()
        };
        let full = |d: &SVector<f64, 12>| (j * d + f).norm_squared();
        let base = full(&SVector::zeros()) - compressed(&SVector::zeros());
        for k in 0..5 {
            let d = SVector::<f64, 12>::from_fn(|i, _| ((k * 12 + i) as f64 * 1.3).sin());
            let gap = full(&d) - compressed(&d);
            assert!(
                (gap - base).abs() < 1e-9 * full(&d).max(1.0),
                "{gap} vs {base}"
            );
        }
    }
}
