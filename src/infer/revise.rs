//! CEM free to revise an earlier part's relations when a new part needs the other
//! alternative — an experiment, off by default (`Options::revise`): on `eval paper` it
//! gains at N2 and loses at N3–N4 (docs/results.md, issue 2). Alternatives a few millimetres apart (a slat flush with a cube's side, or
//! its holes over the cube's holes) cannot be told apart from one observation; once the
//! slat has taken one, its relations make it certain, and a screw later put through both
//! holes is judged against that certainty and refused. So when a candidate of the new
//! part k would hold were its partner j only as certain as j's own observation, the
//! hypothesis that it holds is weighed against the current one: j's relations are decided
//! anew with it taken (j enters again, as in `enter_part`), and the two classifications
//! are compared by the classification likelihood (eq. 9) after refitting j and k: the
//! observation term, and the relations' evidence log N(f; 0, σ_k) − log θ_k of eq. 3
//! (½τ for a relation of d degrees of freedom at its fitted residual) counted per degree
//! of freedom the relations take from j and k (the rank of their rows), not per relation.
//! A hypothesis whose refitted parts j or k sink into another part's solid (a screw
//! passing 5 mm beside the hole of the slat it goes through) is ruled out by the contact
//! prior (`graph::contact`) before any likelihood is compared: fewer interpenetrating
//! pairs first, then the likelihood. Relations implied by others — a face joining a class of flush faces, or a screw's head
//! top flush with another's once their undersides are — are one piece of evidence with
//! them, and counting each would make every hypothesis that joins a crowded class look
//! likelier than the observations allow.

use super::cem::{chosen, enter_part, relieve, CemOutcome};
use super::classify::Prior;
use super::gain::{gain_of, posterior_sum};
use super::mstep::m_step;
use super::problem::Problem;
use super::Options;
use crate::geometry::collision::{part_obbs, penetration, Obb};
use crate::geometry::{Pose, RelationKind, Row};
use crate::graph::contact::{coaxial_shapes, MAX_PENETRATION_MM};
use crate::graph::errors::{pair_errors, PartNoise, WorldFeatures};
use crate::graph::{Candidate, Graph};

/// Hypotheses weighed per admitted part, the likeliest near misses first.
const MAX_HYPOTHESES: usize = 2;

/// Weigh the near misses of part k, just admitted, and adopt the first hypothesis that is
/// likelier than the current classification.
pub(super) fn revise(
    p: &Problem,
    s: &mut CemOutcome,
    active: &[bool],
    k: usize,
    prior: Prior,
    opts: &Options,
) {
    let mut rows: Vec<Row> = Vec::new();
    let nk = posterior_sum(p, &s.graph, &s.poses, &s.on, opts, k, &mut rows).noise;
    let wk = WorldFeatures::new(p.type_of(k), &s.poses[k]);
    let mut near: Vec<(usize, f64)> = Vec::new();
    for &c in s.graph.of_part(k) {
        let cand = &s.graph.candidates[c];
        let j = if cand.a == k { cand.b } else { cand.a };
        if s.on[c]
            || s.banned[c]
            || (opts.contact_prior && !s.graph.plausible[c])
            || !active[j]
            || p.var[j].is_none()
        {
            continue;
        }
        // j only as certain as its observation, at its current pose.
        let nj = PartNoise::observed(p.sigma_t[j], p.sigma_r[j].to_degrees());
        let wj = WorldFeatures::new(p.type_of(j), &s.poses[j]);
        let (wa, na, wb, nb) = if cand.a == k {
            (&wk, &nk, &wj, &nj)
        } else {
            (&wj, &nj, &wk, &nk)
        };
        let e = pair_errors(wa, wb, cand.pair);
        let gain = gain_of(p, &e, wa, na, wb, nb, cand, None, opts).decision;
        if gain > 0.0 {
            near.push((c, gain));
        }
    }
    near.sort_by(|a, b| b.1.total_cmp(&a.1));
    for &(c, _) in near.iter().take(MAX_HYPOTHESES) {
        let cand = s.graph.candidates[c];
        let j = if cand.a == k { cand.b } else { cand.a };
        let before = score(p, &s.graph, &s.poses, &s.on, j, k, opts);
        // j enters again with c taken; every other relation of j is decided anew.
        let mut on = s.on.clone();
        for &d in s.graph.of_part(j) {
            on[d] = false;
        }
        let mut x = s.poses.clone();
        let mut noise = vec![None; p.n()];
        enter_part(
            p,
            &s.graph,
            &mut x,
            &mut on,
            &s.banned,
            &mut noise,
            active,
            j,
            Some(c),
            prior,
            opts,
        );
        let after = score(p, &s.graph, &x, &on, j, k, opts);
        if after > before {
            s.on = on;
            s.poses = x;
            s.noise.fill(None);
            relieve(p, s, active, j, opts);
            return;
        }
    }
}

/// The classification likelihood of `on` as far as it involves parts j and k, after
/// refitting them (everything else held): −½ of the M-step's cost (observations of j and
/// k, the relations' residuals) plus ½τ and the prior's log-odds for each relation.
fn score(
    p: &Problem,
    graph: &Graph,
    x: &[Pose],
    on: &[bool],
    j: usize,
    k: usize,
    opts: &Options,
) -> (std::cmp::Reverse<usize>, f64) {
    let mut mask = vec![false; p.n()];
    mask[j] = true;
    mask[k] = true;
    let sub = p.restricted(&mask);
    let mine: Vec<bool> = (0..on.len())
        .map(|c| {
            let cand = &graph.candidates[c];
            on[c] && (mask[cand.a] || mask[cand.b])
        })
        .collect();
    let rels = chosen(graph, &mine);
    let mut xs = x.to_vec();
    let cost = m_step(&sub, &mut xs, &rels, opts.sigma_rel, 30).cost;
    // The M-step's constraints are a spanning set of the same classes: their rows at the
    // fitted poses span what all the relations constrain.
    let cons = super::classes::spanning(&sub, &rels);
    let dof = constrained_dof(&sub, &xs, &cons, j, k);
    let per_dof = (0.5 * opts.tau_coplanar / 3.0).min(0.5 * opts.tau_colinear / 4.0);
    let sinking = if opts.contact_prior {
        interpenetrating(p, graph, &xs, on, &[j, k])
    } else {
        0
    };
    (
        std::cmp::Reverse(sinking),
        dof as f64 * per_dof + opts.prior_log_odds * rels.len() as f64 - 0.5 * cost,
    )
}

/// Pairs of related parts (a chosen relation between them), one of them in `parts`, whose
/// solids sink more than
/// `MAX_PENETRATION_MM` into each other at `x`; a cylinder coaxial with an axis that a
/// chosen colinear relation of the pair holds (a shaft in a hole) is not checked.
fn interpenetrating(p: &Problem, graph: &Graph, x: &[Pose], on: &[bool], parts: &[usize]) -> usize {
    let boxes: Vec<Vec<Obb>> = (0..p.n()).map(|i| part_obbs(&x[i], p.type_of(i))).collect();
    let reach = |i: usize| -> f64 {
        boxes[i]
            .iter()
            .map(|o| (o.center - x[i].translation.vector).coords.norm() + o.half.norm())
            .fold(0.0, f64::max)
    };
    let mut count = 0;
    for (n, &a) in parts.iter().enumerate() {
        for b in 0..p.n() {
            if b == a || parts[..n].contains(&b) {
                continue;
            }
            let gap = (x[a].translation.vector - x[b].translation.vector).norm();
            if gap > reach(a) + reach(b) {
                continue;
            }
            // Only parts fitted against each other: unrelated neighbours still overlap by
            // their observation noise.
            let related = graph.of_part(a).iter().any(|&c| {
                let cand = &graph.candidates[c];
                on[c] && (cand.a == b || cand.b == b)
            });
            if !related {
                continue;
            }
            let (mut exempt_a, mut exempt_b) = (Vec::new(), Vec::new());
            for &c in graph.of_part(a) {
                let cand = &graph.candidates[c];
                if on[c] && cand.kind() == RelationKind::Colinear && (cand.a == b || cand.b == b) {
                    let (fa, fb) = (cand.pair.fa, cand.pair.fb);
                    let (ta, tb) = (p.type_of(cand.a), p.type_of(cand.b));
                    let (ea, eb) = if cand.a == a {
                        (&mut exempt_a, &mut exempt_b)
                    } else {
                        (&mut exempt_b, &mut exempt_a)
                    };
                    ea.extend(coaxial_shapes(ta)[fa].iter().copied());
                    eb.extend(coaxial_shapes(tb)[fb].iter().copied());
                }
            }
            let sinks = boxes[a].iter().enumerate().any(|(sa, oa)| {
                !exempt_a.contains(&sa)
                    && boxes[b].iter().enumerate().any(|(sb, ob)| {
                        !exempt_b.contains(&sb) && penetration(oa, ob) > MAX_PENETRATION_MM
                    })
            });
            count += usize::from(sinks);
        }
    }
    count
}

/// The degrees of freedom of parts j and k (12 at most) that constraints `cons` fix, the
/// other parts held: the numerical rank of their rows' Jacobian.
fn constrained_dof(p: &Problem, x: &[Pose], cons: &[Candidate], j: usize, k: usize) -> usize {
    let mut gram = nalgebra::SMatrix::<f64, 12, 12>::zeros();
    let mut rows: Vec<Row> = Vec::new();
    for c in cons {
        rows.clear();
        p.relation_rows(c, x, &mut rows);
        for r in &rows {
            let mut v = nalgebra::SVector::<f64, 12>::zeros();
            for (part, jac) in [(c.a, &r.ja), (c.b, &r.jb)] {
                let off = if part == j {
                    0
                } else if part == k {
                    6
                } else {
                    continue;
                };
                for i in 0..6 {
                    v[off + i] = jac[i];
                }
            }
            gram += v * v.transpose();
        }
    }
    let eig = gram.symmetric_eigenvalues();
    let top = eig.iter().cloned().fold(0.0, f64::max);
    eig.iter().filter(|&&e| e > 1e-9 * top).count()
}
