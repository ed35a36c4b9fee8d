//! What a candidate relation is worth to the classification of CEM (`cem`): the parts'
//! pose uncertainty given the relations chosen, and each candidate's gain from it.
//!
//! A candidate's gain is the log-odds of its holding against not, plus its prior's. The
//! paper's is ½(τ − d²), d² the squared normalised error (angle and offset against the
//! deviation predicted from the two parts' current pose uncertainty) and τ the χ² quantile
//! of its degrees of freedom; ours keeps that test as the gate and weighs a relation that
//! passes it by a likelihood ratio for its offset (`gain_of`), and an axis of which a part
//! has many parallel copies (a plate's grid of holes) by a prior of one in that many,
//! deciding it against offsets spread over the larger part of the pair. The
//! pose uncertainty is the observation's, shrunk by the relations currently chosen —
//! except those of the same part pair, so a relation is never judged by the certainty it
//! lent itself.

use super::problem::Problem;
use super::Options;
use crate::geometry::{Pose, RelationKind, Row};
use crate::graph::errors::{
    pair_errors, Normalised, PairErrors, PartNoise, WorldFeatures, WorldNoise,
};
use crate::graph::{Candidate, Graph};
use nalgebra::Matrix6;

/// A part's posterior information (observation and chosen relations, summed in candidate
/// order up to candidate `last`) and the covariance it gives.
#[derive(Debug, Clone, Copy)]
pub struct Posterior {
    pub(super) info: Matrix6<f64>,
    pub(super) last: Option<usize>,
    pub noise: PartNoise,
}

pub fn observation_noise(p: &Problem) -> Vec<PartNoise> {
    (0..p.n())
        .map(|i| {
            if p.var[i].is_some() {
                PartNoise::observed(p.sigma_t[i], p.sigma_r[i].to_degrees())
            } else {
                PartNoise::fixed()
            }
        })
        .collect()
}

pub fn tau(opts: &Options, kind: RelationKind) -> f64 {
    match kind {
        RelationKind::Coplanar => opts.tau_coplanar,
        RelationKind::Colinear => opts.tau_colinear,
    }
}

/// A candidate's gain two ways (`gain_of`): the observations' log-odds against offsets
/// spread over the scene, and against the places the larger part of the pair leaves the
/// other, with the prior of a part that has many places for it.
#[derive(Debug, Clone, Copy)]
pub struct Gain {
    /// The observations' log-odds: what orders a part's relations at admission.
    pub evidence: f64,
    /// What decides whether the relation holds: in the rounds alone, at admission with
    /// the evidence (the most evident candidate is taken when its decision is positive).
    /// A relation implied for the entering part by those it took, with the other parts
    /// where they stand now, is held to it too: a cube taken coaxial with a free cube
    /// below is not also on the plate hole nearest that cube, which would carry both
    /// onto it.
    pub decision: f64,
    /// What the decision takes off for the observations, as the errors linearised at the
    /// current poses predict it (half the squared normalised errors it counts): `rejudge`
    /// puts the refitted cost in its place. None where the gate decides, and for the
    /// paper's test.
    pub linear_cost: Option<f64>,
}

/// A candidate's gain: the log-odds of its holding against not, from its angle and
/// offset errors `e` against their predicted variances.
///
/// The paper's test (`Options::offset_spread` off) takes a relation whose normalised
/// error is within a χ² quantile τ, and its gain is how far within. Normalised, a 5 mm
/// offset at 4 mm noise weighs as much as 1 mm at 1 mm; and at a part its relations already
/// hold to 0.1 mm, the test takes nothing from how sharp a coincidence is. Ours keeps the
/// paper's test as the gate — a relation the observations reject at 1 − 10⁻³ is not taken
/// — and weighs a relation that passes it by a likelihood ratio for its offset: on,
/// Gaussian at its predicted variance; off, spread evenly over the scene
/// (`Catalog::spread_mm` per dimension of the offset). The angle keeps the paper's form,
/// ½(τ_a − a²/v_a): assembled parts stand square to each other, so a parallel pair of
/// features says little either way and no density for unrelated angles would be more than
/// a guess.
///
/// The gate's quantile is for the dimensions the parts can still move (`held` gives the
/// noise to count them with, when it is not the noise judged with: the classification
/// judges a candidate without its pair's chosen relations, but what those relations hold
/// is not free).
///
/// With `offset_spread` (the paper's test has no such prior): where one of the two parts
/// has n axes parallel to its axis in the pair (a base plate's grid of holes: n = 81 on
/// our kit), the other part could have been put on any of the n,
/// or on none of them and flat between them. The decision then takes prior log-odds −ln n
/// for this one, and no angle share: the axes of all n are parallel, and so is a part's
/// axis lying anywhere flat on the plate, so the angle tells none of them from another or
/// from none. Without it, a cube left free on the plate at N3–N4 was taken onto a hole
/// 10–15 mm from where it was seen in most trials: every place on a 30 mm grid is within
/// the gate of some hole, and the angle share alone outweighed the offset's evidence.
///
/// The decision also weighs the offset of an unrelated pair as spread over the larger of
/// the two parts (`Catalog::size_mm`), not over the scene: a ring put down on a 60 mm slab
/// 11 mm from two of its slots could be anywhere on the slab, not anywhere on the table,
/// and against the table's 600 mm it was put into a slot it was 2 σ from in most of the
/// trials at N2–N3. The evidence keeps the scene's spread, so that two parts' candidates
/// are ordered on one scale: ordered by each pair's own spread, a pin's collar on its
/// block (60 mm) lost to the pin's end on the table (600 mm), 4 mm lower.
///
/// The order in which a part takes its relations stays with the evidence: ordered by the
/// decision, a cube among neighbours took its flush faces before its plate hole and then
/// judged the hole at a variance those faces had sharpened, and lost it.
#[allow(clippy::too_many_arguments)]
pub(super) fn gain_of(
    p: &Problem,
    e: &PairErrors,
    wa: &WorldFeatures,
    na: &PartNoise,
    wb: &WorldFeatures,
    nb: &PartNoise,
    c: &Candidate,
    held: Option<&dyn Fn() -> (PartNoise, PartNoise)>,
    opts: &Options,
) -> Gain {
    let kind = c.kind();
    let n = e.normalised(wa, na, wb, nb, kind);
    let held_dims = held.map(|held| {
        move || {
            let (ha, hb) = held();
            e.normalised(wa, &ha, wb, &hb, kind).free_dims
        }
    });
    gain_from(
        p,
        &n,
        held_dims.as_ref().map(|f| f as &dyn Fn() -> usize),
        c,
        opts,
    )
}

/// `gain_of` from the candidate's errors already normalised (`PairErrors::normalised`);
/// `held_dims`, where given, counts the free dimensions with the noise of `gain_of`'s
/// `held`.
pub(super) fn gain_from(
    p: &Problem,
    n: &Normalised,
    held_dims: Option<&dyn Fn() -> usize>,
    c: &Candidate,
    opts: &Options,
) -> Gain {
    let kind = c.kind();
    let (a2, o2, vo) = (n.angle2, n.offset2, n.offset_var);
    // The free dimensions only choose the gate's quantile. Within the smallest quantile the
    // gate passes, beyond the largest it fails, whichever it is; a failing candidate's
    // gain is negative either way, and only positive gains are chosen. So the noise that
    // counts them (two 6 × 6 inverses) is asked for only in between.
    let undecided = a2 + o2 >= chi2_999(1) && a2 + o2 <= chi2_999(4);
    let free_dims = match held_dims {
        Some(held_dims) if undecided => held_dims(),
        _ => n.free_dims,
    };
    let (evidence, decision, linear_cost) = if opts.offset_spread {
        // A plane's offset is a distance along its normal, an axis's a point in the plane
        // across it.
        let dof = match kind {
            RelationKind::Coplanar => 1.0,
            RelationKind::Colinear => 2.0,
        };
        // The paper's quantile for the dimensions the parts can still move: a pair whose
        // faces are flush already has its axes parallel, and a test at 4 dof would let
        // the offset alone stray to 18.5 where 2 dof allow 13.8.
        let paper = 0.5 * (chi2_999(free_dims) - a2 - o2);
        let angle = 0.5 * (opts.tau_angle - a2);
        // −log of the offset's density were the relation on.
        let on_cost = dof * (0.5 * (std::f64::consts::TAU * vo).ln()) + 0.5 * o2;
        let offset = dof * p.catalog.ln_spread_mm - on_cost;
        // Whether it holds is judged against where the part could otherwise be on the
        // other: spread over the larger of the two, not over the scene.
        let ln_size = |i: usize| p.catalog.ln_size_mm[p.scene.parts[i].type_index];
        let near = dof * ln_size(c.a).max(ln_size(c.b)) - on_cost;
        let places = copies(p, c);
        let decision = if places > 1 {
            near - (places as f64).ln()
        } else {
            angle + near
        };
        let gated = |l: f64| if paper > 0.0 { l } else { paper.min(l) };
        let cost = match places {
            _ if paper <= 0.0 => None,
            1 => Some(0.5 * (a2 + o2)),
            _ => Some(0.5 * o2),
        };
        (gated(angle + offset), gated(decision), cost)
    } else {
        let paper = 0.5 * (tau(opts, kind) - a2 - o2);
        (paper, paper, None)
    };
    Gain {
        evidence: evidence + opts.prior_log_odds,
        decision: decision + opts.prior_log_odds,
        linear_cost,
    }
}

/// For an axis pair, the larger of the two parts' counts of axes parallel to theirs in
/// the pair (`Catalog::axis_copies`); 1 for planes.
fn copies(p: &Problem, c: &Candidate) -> usize {
    if c.kind() != RelationKind::Colinear {
        return 1;
    }
    let of = |i: usize, f: usize| p.catalog.axis_copies[p.scene.parts[i].type_index][f];
    of(c.a, c.pair.fa).max(of(c.b, c.pair.fb))
}

/// The χ² quantile at 1 − 10⁻³ for `dof` degrees of freedom (1 to 4; none free is judged
/// as one).
pub(super) const fn chi2_999(dof: usize) -> f64 {
    match dof {
        0 | 1 => 10.83,
        2 => 13.82,
        3 => 16.27,
        _ => 18.47,
    }
}

pub(super) fn information(p: &Problem, i: usize) -> Matrix6<f64> {
    let (t, r) = (p.sigma_t[i].powi(-2), p.sigma_r[i].powi(-2));
    Matrix6::from_diagonal(&nalgebra::Vector6::new(t, t, t, r, r, r))
}

/// What a relation's partner lends its information: the partner's pose information, or
/// none for a part taken as exact (fixed).
#[derive(Debug, Clone, Copy)]
pub struct PartnerInfo(pub(super) Option<Matrix6<f64>>);

impl PartnerInfo {
    pub(super) fn of(p: &Problem, i: usize, info: &Matrix6<f64>) -> Self {
        PartnerInfo(p.var[i].map(|_| *info))
    }
}

/// The Gram blocks of a relation's rows (JᵀJ split by part: a with a, a with b, b with
/// b), formed once for both parts' information.
pub(super) struct RowGram {
    aa: Matrix6<f64>,
    ab: Matrix6<f64>,
    bb: Matrix6<f64>,
}

impl RowGram {
    pub(super) fn of(rows: &[Row]) -> Self {
        let (mut aa, mut ab, mut bb) = (Matrix6::zeros(), Matrix6::zeros(), Matrix6::zeros());
        for r in rows {
            ab += r.ja.transpose() * r.jb;
            // aa and bb are symmetric: their upper triangles, mirrored below, are the same
            // products in fewer multiplications.
            for i in 0..6 {
                for j in i..6 {
                    aa[(i, j)] += r.ja[i] * r.ja[j];
                    bb[(i, j)] += r.jb[i] * r.jb[j];
                }
            }
        }
        for i in 0..6 {
            for j in 0..i {
                aa[(i, j)] = aa[(j, i)];
                bb[(i, j)] = bb[(j, i)];
            }
        }
        RowGram { aa, ab, bb }
    }

    /// Information the rows give one of the parts (side a when `for_a`), the other part's
    /// pose uncertainty passed through as noise on the rows: a part fixed to an uncertain
    /// neighbour is no more certain than the neighbour.
    pub(super) fn information(
        &self,
        for_a: bool,
        other: &PartnerInfo,
        sigma_rel: f64,
    ) -> Matrix6<f64> {
        // Jᵀ(σ²I + J_o Σ J_oᵀ)⁻¹J by Woodbury with Σ⁻¹ the partner's information:
        // (JᵀJ − JᵀJ_o (σ²Σ⁻¹ + J_oᵀJ_o)⁻¹ J_oᵀJ) / σ². Only 6 × 6 matrices however many
        // rows the relation has, and no factor of Σ: the partner's information is at hand.
        let s2 = sigma_rel * sigma_rel;
        let (own, cross, other_gram) = if for_a {
            (&self.aa, self.ab, &self.bb)
        } else {
            (&self.bb, self.ab.transpose(), &self.aa)
        };
        let Some(info_other) = other.0 else {
            return own / s2;
        };
        let mid = info_other * s2 + other_gram;
        // The partner's information is positive definite (its observation's is), so its
        // Cholesky factor serves; LU only for what is not.
        let through = super::spd::sandwich_inverse(&cross, &mid)
            .or_else(|| mid.try_inverse().map(|m| cross * m * cross.transpose()));
        match through {
            Some(t) => (own - t) / s2,
            None => Matrix6::zeros(),
        }
    }
}

/// Information a relation's rows give one of its parts (`RowGram::information`).
pub(super) fn relation_information(
    rows: &[Row],
    for_a: bool,
    other: &PartnerInfo,
    sigma_rel: f64,
) -> Matrix6<f64> {
    RowGram::of(rows).information(for_a, other, sigma_rel)
}

/// The covariance of a pose information matrix (zeros if singular), in one place. By a
/// Cholesky factor (`spd`), LU where the matrix is not positive definite: nalgebra's own
/// Cholesky inverse took more time than LU (its triangular solves divide at every entry).
pub(super) fn covariance(info: &Matrix6<f64>) -> Matrix6<f64> {
    super::spd::inverse(info)
        .or_else(|| info.try_inverse())
        .unwrap_or_else(Matrix6::zeros)
}

/// Gains of every candidate at poses x given the chosen set `on`. A pinned relation
/// (`CemOutcome::pinned`) holds whatever the classification says, so unlike the pair's
/// other chosen relations it is not left out when its pair's candidates are judged.
pub fn gains(
    p: &Problem,
    graph: &Graph,
    x: &[Pose],
    on: &[bool],
    pinned: &[bool],
    opts: &Options,
) -> Vec<Gain> {
    // Each chosen relation's rows, formed once: their Gram blocks give both the partners'
    // information (the other part taken as exact) and, through it, what the relation
    // lends each of its parts.
    let mut rows: Vec<Row> = Vec::new();
    let n_on = on.iter().filter(|&&o| o).count();
    let mut grams: Vec<(usize, RowGram)> = Vec::with_capacity(n_on);
    for k in (0..graph.candidates.len()).filter(|&k| on[k]) {
        rows.clear();
        p.relation_rows(&graph.candidates[k], x, &mut rows);
        grams.push((k, RowGram::of(&rows)));
    }
    let partners = posterior_information(p, graph, &grams, opts);
    let mut total: Vec<Matrix6<f64>> = (0..p.n()).map(|i| information(p, i)).collect();
    // What a group's unpinned chosen relations lend its parts a and b, by group; and what
    // each one lends them alone, by candidate. Indices into `lent`.
    let mut by_group: Vec<Option<usize>> = vec![None; graph.groups.len()];
    let mut own: Vec<Option<usize>> = vec![None; graph.candidates.len()];
    let mut lent: Vec<(Matrix6<f64>, Matrix6<f64>)> = Vec::with_capacity(2 * n_on);
    for (k, gram) in &grams {
        let (k, c) = (*k, &graph.candidates[*k]);
        let ia = gram.information(true, &partners[c.b], opts.sigma_rel);
        let ib = gram.information(false, &partners[c.a], opts.sigma_rel);
        total[c.a] += ia;
        total[c.b] += ib;
        if pinned[k] {
            continue;
        }
        let g = graph.group_of[k];
        match by_group[g] {
            Some(s) => {
                lent[s].0 += ia;
                lent[s].1 += ib;
            }
            None => {
                by_group[g] = Some(lent.len());
                lent.push((ia, ib));
            }
        }
        own[k] = Some(lent.len());
        lent.push((ia, ib));
    }
    let base: Vec<PartNoise> = (0..p.n())
        .map(|i| {
            if p.var[i].is_some() {
                PartNoise {
                    cov: covariance(&total[i]),
                }
            } else {
                PartNoise::fixed()
            }
        })
        .collect();
    // Part i's pose covariance without the information `info` of some of its relations.
    let without = |i: usize, info: &Matrix6<f64>| -> PartNoise {
        if p.var[i].is_none() {
            return PartNoise::fixed();
        }
        PartNoise {
            cov: covariance(&(total[i] - info)),
        }
    };
    let world: Vec<WorldFeatures> = (0..p.n())
        .map(|i| WorldFeatures::new(p.type_of(i), &x[i]))
        .collect();
    let unjudged = Gain {
        evidence: 0.0,
        decision: 0.0,
        linear_cost: None,
    };
    let mut out = vec![unjudged; graph.candidates.len()];
    for (gi, g) in graph.groups.iter().enumerate() {
        let (na, nb) = match by_group[gi] {
            Some(s) => (without(g.a, &lent[s].0), without(g.b, &lent[s].1)),
            None => (base[g.a], base[g.b]),
        };
        let any_on = by_group[gi].is_some();
        // The group's noise turned to world axes once for all its members.
        let (wna, wnb) = (WorldNoise::new(&x[g.a], &na), WorldNoise::new(&x[g.b], &nb));
        for &k in &g.members {
            let c: &Candidate = &graph.candidates[k];
            let e = pair_errors(&world[c.a], &world[c.b], c.pair);
            let kind = c.kind();
            let share = |w: &Option<WorldNoise>| w.as_ref().map(|w| e.spread_in(w, kind));
            let n = e.normalised_with(share(&wna).as_ref(), share(&wnb).as_ref(), kind);
            // Which of its dimensions the pair's other chosen relations already hold: the
            // posterior without this relation alone.
            let held = || match own[k] {
                Some(s) => (without(c.a, &lent[s].0), without(c.b, &lent[s].1)),
                None => (base[c.a], base[c.b]),
            };
            let held_dims = || {
                let (ha, hb) = held();
                e.normalised(&world[c.a], &ha, &world[c.b], &hb, kind)
                    .free_dims
            };
            let held_ref: Option<&dyn Fn() -> usize> =
                (own[k].is_some() || any_on).then_some(&held_dims);
            out[k] = gain_from(p, &n, held_ref, c, opts);
        }
    }
    out
}

/// Part `j`'s pose information and covariance given the chosen relations: `posterior`
/// for one part, from the relations touching it, summed in the same order.
pub(super) fn posterior_sum(
    p: &Problem,
    graph: &Graph,
    x: &[Pose],
    on: &[bool],
    opts: &Options,
    j: usize,
    rows: &mut Vec<Row>,
) -> Posterior {
    if p.var[j].is_none() {
        return Posterior {
            info: Matrix6::zeros(),
            last: None,
            noise: PartNoise::fixed(),
        };
    }
    let w = 1.0 / opts.sigma_rel.powi(2);
    let mut total = information(p, j);
    let mut last = None;
    for &k in graph.of_part(j) {
        if !on[k] {
            continue;
        }
        let c = &graph.candidates[k];
        rows.clear();
        p.relation_rows(c, x, rows);
        for r in rows.iter() {
            if c.a == j {
                total += w * r.ja.transpose() * r.ja;
            } else {
                total += w * r.jb.transpose() * r.jb;
            }
        }
        last = Some(k);
    }
    Posterior {
        info: total,
        last,
        noise: PartNoise {
            cov: covariance(&total),
        },
    }
}

/// Every part's pose information given the chosen relations (observation information
/// plus each chosen relation's, the other part taken as exact), as the partner it is to
/// its relations; `grams` holds each chosen relation's Gram blocks.
fn posterior_information(
    p: &Problem,
    graph: &Graph,
    grams: &[(usize, RowGram)],
    opts: &Options,
) -> Vec<PartnerInfo> {
    let w = 1.0 / opts.sigma_rel.powi(2);
    let mut total: Vec<Matrix6<f64>> = (0..p.n()).map(|i| information(p, i)).collect();
    for (k, gram) in grams {
        let c = &graph.candidates[*k];
        total[c.a] += w * gram.aa;
        total[c.b] += w * gram.bb;
    }
    (0..p.n())
        .map(|i| PartnerInfo::of(p, i, &total[i]))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::RowVector6;

    #[test]
    fn relation_information_matches_the_direct_formula() {
        let rows: Vec<Row> = (0..8)
            .map(|i| {
                let f = i as f64;
                Row {
                    r: 0.0,
                    ja: RowVector6::new(1.0, 0.2 * f, -0.1, 0.3, f.sin(), 0.5),
                    jb: RowVector6::new(-1.0, 0.1, 0.2 * f, f.cos(), -0.3, 0.05 * f),
                }
            })
            .collect();
        let b = Matrix6::from_fn(|i, j| ((i * 7 + j * 3) % 5) as f64 * 0.1);
        let cov = b * b.transpose() + Matrix6::identity() * 0.01;
        let sigma = 0.05;
        let info = cov.try_inverse().unwrap();
        let fast = relation_information(&rows, true, &PartnerInfo(Some(info)), sigma);
        let m = rows.len();
        let ja = nalgebra::DMatrix::from_fn(m, 6, |i, j| rows[i].ja[j]);
        let jb = nalgebra::DMatrix::from_fn(m, 6, |i, j| rows[i].jb[j]);
        let cov_d = nalgebra::DMatrix::from_fn(6, 6, |i, j| cov[(i, j)]);
        let noise =
            &jb * cov_d * jb.transpose() + nalgebra::DMatrix::identity(m, m) * sigma * sigma;
        let direct = ja.transpose() * noise.try_inverse().unwrap() * &ja;
        for i in 0..6 {
            for j in 0..6 {
                assert!(
                    (fast[(i, j)] - direct[(i, j)]).abs() < 1e-6 * (1.0 + direct[(i, j)].abs())
                );
            }
        }
    }
}
