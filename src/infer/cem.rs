//! Classification EM over the assembly graph (§III): alternate the classification step
//! (which relations hold, given the poses) and the M-step (the poses, given the relations)
//! until the classification stops changing. What each candidate is worth to the
//! classification is `gain`'s.

use super::classes::PartClasses;
use super::classify::{classify, Prior};
use super::gain::{
    covariance, gain_from, gains, information, observation_noise, posterior_sum,
    relation_information, tau, Gain, PartnerInfo, Posterior,
};
use super::mstep::m_step;
use super::problem::Problem;
use super::repair::repair;
use super::Options;
use crate::geometry::{Pose, Row};
use crate::graph::errors::{pair_errors, PairErrors, PartNoise, Spread, WorldFeatures, WorldNoise};
use crate::graph::{Candidate, CompatCache, Graph};

/// The state of CEM: candidates, current poses and classification, the relations the
/// repair has banned, and those a hypothesis holds on (`solids`).
#[derive(Clone)]
pub struct CemOutcome {
    pub poses: Vec<Pose>,
    pub graph: Graph,
    pub on: Vec<bool>,
    pub banned: Vec<bool>,
    /// Held on whatever the classification says, and never dropped by the repair: the
    /// relation a hypothesis of `solids::separate` is about.
    pub pinned: Vec<bool>,
    pub iterations: usize,
    pub settled: bool,
    /// Each part's pose covariance given the chosen relations (`posterior_sum`), kept
    /// while neither its relations nor the poses they involve change.
    pub noise: Vec<Option<Posterior>>,
    /// The gains of the last classification, at the poses and relations it left when it
    /// changed nothing (`settled`): what `rejudge` starts from. Emptied when taken.
    pub(super) last_gains: Vec<Gain>,
}

impl CemOutcome {
    /// `enter_part` on this state's own poses, relations and covariances.
    pub(super) fn enter(
        &mut self,
        p: &Problem,
        active: &[bool],
        k: usize,
        forced: Option<usize>,
        prior: Prior,
        opts: &Options,
    ) {
        enter_part(
            p,
            &self.graph,
            &mut self.poses,
            &mut self.on,
            &self.banned,
            &mut self.noise,
            active,
            k,
            forced,
            prior,
            opts,
        );
    }
}

pub fn run(p: &Problem, opts: &Options, prior: Prior, cache: &mut CompatCache) -> CemOutcome {
    let noise = observation_noise(p);
    let graph = crate::graph::build(p.catalog, p.scene, &p.obs, &noise, opts.gate_k, cache);
    let mut state = CemOutcome {
        poses: p.obs.clone(),
        on: vec![false; graph.candidates.len()],
        banned: vec![false; graph.candidates.len()],
        pinned: vec![false; graph.candidates.len()],
        graph,
        iterations: 0,
        settled: false,
        noise: vec![None; p.n()],
        last_gains: Vec::new(),
    };
    // Parts enter in demonstration order, as they did on the table, each judged against
    // poses the earlier relations have already sharpened instead of all at once against
    // raw observations, where alternatives a few millimetres apart look alike.
    let mut active: Vec<bool> = (0..p.n()).map(|i| p.var[i].is_none()).collect();
    for k in 0..p.n() {
        if p.var[k].is_some() {
            active[k] = true;
            admit(p, &mut state, &active, k, prior, opts);
        }
    }
    settle(p, &mut state, prior, opts);
    state
}

/// Part `k` joins the parts in `active`: its relations are decided (`enter_part`), and
/// only when its fit, the others held, leaves one of them unsatisfied do the others move,
/// in a joint fit and repair.
pub fn admit(
    p: &Problem,
    s: &mut CemOutcome,
    active: &[bool],
    k: usize,
    prior: Prior,
    opts: &Options,
) {
    s.noise.resize(p.n(), None);
    s.enter(p, active, k, None, prior, opts);
    // Part k moved and took relations. A partner's other relations and pose are as they
    // were, so its information only gains k's relations; summed after the ones it holds
    // (they come later in candidate order), it is what a fresh sum would give.
    s.noise[k] = None;
    let w = 1.0 / opts.sigma_rel.powi(2);
    let mut rows: Vec<Row> = Vec::new();
    let mut touched: Vec<usize> = Vec::new();
    for &c in s.graph.of_part(k) {
        if !s.on[c] {
            continue;
        }
        let cand = s.graph.candidates[c];
        let j = if cand.a == k { cand.b } else { cand.a };
        if p.var[j].is_none() {
            continue;
        }
        let Some(post) = s.noise[j].as_mut() else {
            continue;
        };
        if post.last.is_some_and(|l| l >= c) {
            s.noise[j] = None;
            continue;
        }
        rows.clear();
        p.relation_rows(&cand, &s.poses, &mut rows);
        for r in &rows {
            if cand.a == j {
                post.info += w * r.ja.transpose() * r.ja;
            } else {
                post.info += w * r.jb.transpose() * r.jb;
            }
        }
        post.last = Some(c);
        touched.push(j);
    }
    for j in touched {
        if let Some(post) = s.noise[j].as_mut() {
            post.noise = PartNoise {
                cov: covariance(&post.info),
            };
        }
    }
    relieve(p, s, active, k, opts);
    if opts.revise {
        super::revise::revise(p, s, active, k, prior, opts);
    }
}

/// When part k's fit, the others held, leaves one of its relations unsatisfied, the others
/// move too, in a joint fit and repair.
pub(super) fn relieve(p: &Problem, s: &mut CemOutcome, active: &[bool], k: usize, opts: &Options) {
    let strained = s.graph.of_part(k).iter().any(|&c| {
        s.on[c] && p.relation_residual(&s.graph.candidates[c], &s.poses) > opts.inconsistent_mm
    });
    if strained {
        let sub = p.restricted(active);
        m_step(
            &sub,
            &mut s.poses,
            &chosen(&s.graph, &s.on),
            opts.sigma_rel,
            30,
        );
        repair(
            &sub,
            &s.graph,
            &mut s.poses,
            &mut s.on,
            &mut s.banned,
            &s.pinned,
            opts,
        );
        s.noise.fill(None);
    }
}

/// Global CEM rounds over every part until the classification stops changing.
pub fn settle(p: &Problem, s: &mut CemOutcome, prior: Prior, opts: &Options) {
    s.settled = false;
    s.noise.fill(None);
    for _ in 0..opts.max_cem_iterations {
        s.iterations += 1;
        if !round(
            p,
            &s.graph,
            &mut s.poses,
            &mut s.on,
            &mut s.banned,
            &s.pinned,
            None,
            prior,
            opts,
            &mut s.last_gains,
        ) {
            s.settled = true;
            break;
        }
    }
}

/// Decide the relations of part `k` as it enters, one at a time: of the candidates that
/// contradict none taken, the one with the most evidence is taken if its decision is
/// positive too (`gain::Gain`) and its refit does not cost more than that; the part is
/// refitted to its observation and the relations taken so far, and the rest are judged
/// again with the sharper pose and covariance —
/// so that of a screw whose head sits on a stick and whose tip ends 2 mm under the plate,
/// whichever contact fits best is taken and the other is then seen to be 2 mm off.
#[allow(clippy::too_many_arguments)]
pub(super) fn enter_part(
    p: &Problem,
    graph: &Graph,
    x: &mut [Pose],
    on: &mut [bool],
    banned: &[bool],
    noise: &mut [Option<Posterior>],
    active: &[bool],
    k: usize,
    forced: Option<usize>,
    prior: Prior,
    opts: &Options,
) {
    let mine: Vec<usize> = graph
        .of_part(k)
        .iter()
        .copied()
        .filter(|&c| {
            let cand = &graph.candidates[c];
            !banned[c]
                && (!opts.contact_prior || graph.plausible[c])
                && active[cand.a]
                && active[cand.b]
        })
        .collect();
    // Only the partners' poses, covariances and information are needed: each computed
    // once, from the relations touching that partner alone.
    let n = p.n();
    let mut others: Vec<PartNoise> = vec![PartNoise::fixed(); n];
    let mut world: Vec<Option<WorldFeatures>> = vec![None; n];
    let mut factors: Vec<PartnerInfo> = vec![PartnerInfo(None); n];
    let mut rows: Vec<Row> = Vec::new();
    for &c in &mine {
        let cand = &graph.candidates[c];
        let j = if cand.a == k { cand.b } else { cand.a };
        if world[j].is_none() {
            world[j] = Some(WorldFeatures::new(p.type_of(j), &x[j]));
            let post =
                noise[j].get_or_insert_with(|| posterior_sum(p, graph, x, on, opts, j, &mut rows));
            others[j] = post.noise;
            factors[j] = PartnerInfo::of(p, j, &post.info);
        }
    }
    let others_world: Vec<Option<WorldNoise>> = (0..n)
        .map(|j| match &world[j] {
            Some(wj) => WorldNoise::new(&wj.pose, &others[j]),
            None => None,
        })
        .collect();
    let local = p.only_free(k);
    let mut taken: Vec<usize> = Vec::new();
    let mut info = information(p, k);
    // The feature classes of the relations taken: a relation that leaves the constraints
    // of the last refit as they were (one implied by those taken) is added without
    // refitting.
    let mut classes = PartClasses::new(k);
    if let Some(c) = forced {
        // A relation the part is known to take (see `revise`): fitted first, the rest
        // judged against the pose it gives.
        taken.push(c);
        on[c] = true;
        let rels = [graph.candidates[c]];
        let mut xs = x.to_vec();
        m_step(&local, &mut xs, &rels, opts.sigma_rel, 30);
        classes.add(&rels[0]);
        x[k] = xs[k];
        let other = if rels[0].a == k { rels[0].b } else { rels[0].a };
        rows.clear();
        p.relation_rows(&rels[0], x, &mut rows);
        info += relation_information(&rows, rels[0].a == k, &factors[other], opts.sigma_rel);
    }
    // The open candidates, each with its errors at the current poses once worked out, kept
    // while part k stays where it is: taking an implied relation sharpens the part but does
    // not move it.
    // The partner's share of each one's spread is kept with its errors: only part k's
    // noise changes from one judgement to the next.
    let mut open: Vec<(usize, Option<Judged>)> = mine.iter().map(|&c| (c, None)).collect();
    // Every candidate still open has been checked against `taken[..checked]`: one taken
    // or contradicting a taken one leaves the list, so each pass checks only against
    // those taken since.
    let mut checked = 0;
    // Part k's features in world axes, formed again only when a refit moves it.
    let mut wk = WorldFeatures::new(p.type_of(k), &x[k]);
    loop {
        let nk = PartNoise {
            cov: covariance(&info),
        };
        let nk_world = WorldNoise::new(&x[k], &nk);
        // The candidate with the most evidence, and its decision.
        let mut best: Option<(usize, f64, f64, PairErrors)> = None;
        let new_taken = &taken[checked..];
        // Those kept are compacted in place, in order (ties go to the first): most stay
        // where they are, and their entries are not moved.
        let mut kept = 0;
        for i in 0..open.len() {
            let c = open[i].0;
            if new_taken.contains(&c)
                || (prior != Prior::Independent
                    && new_taken.iter().any(|&t| graph.contradicts(c, t)))
            {
                continue;
            }
            let cand = &graph.candidates[c];
            let j = if cand.a == k { cand.b } else { cand.a };
            let wj = world[j].as_ref().expect("active part");
            let kind = cand.kind();
            // Worked out in place and read by reference: an entry is too large to copy
            // for every judgement.
            let (e, sj) = open[i].1.get_or_insert_with(|| {
                let (wa, wb) = if cand.a == k { (&wk, wj) } else { (wj, &wk) };
                let e = pair_errors(wa, wb, cand.pair);
                let sj = others_world[j].as_ref().map(|wn| e.spread_in(wn, kind));
                (e, sj)
            });
            let sk = nk_world.as_ref().map(|wn| e.spread_in(wn, kind));
            let n = if cand.a == k {
                e.normalised_with(sk.as_ref(), sj.as_ref(), kind)
            } else {
                e.normalised_with(sj.as_ref(), sk.as_ref(), kind)
            };
            let gain = gain_from(p, &n, None, cand, opts);
            if gain.evidence > 0.0 && best.is_none_or(|b| gain.evidence > b.1) {
                best = Some((c, gain.evidence, gain.decision, *e));
            }
            // Each relation taken only sharpens the part, so a candidate far outside its
            // deviation now will not come back within it: stop judging it.
            if gain.evidence > -tau(opts, kind) {
                if kept != i {
                    open[kept] = open[i];
                }
                kept += 1;
            }
        }
        open.truncate(kept);
        checked = taken.len();
        let Some((c, _, gain, best_errors)) = best else {
            break;
        };
        if gain <= 0.0 {
            // Not worth its prior (`gain_of`); the refit could only lower it further.
            open.retain(|&(d, _)| d != c);
            continue;
        }
        taken.push(c);
        on[c] = true;
        let unchanged = classes.leaves_constraints(&graph.candidates[c]);
        // In debug builds (every test), checked against forming the constraints anew.
        #[cfg(debug_assertions)]
        {
            let rels: Vec<Candidate> = taken.iter().map(|&t| graph.candidates[t]).collect();
            let before = super::classes::spanning(&local, &rels[..rels.len() - 1]);
            let after = super::classes::spanning(&local, &rels);
            assert_eq!(
                unchanged,
                after == before,
                "part {k} taking {:?}: {rels:?} / {after:?} / {before:?}",
                graph.candidates[c]
            );
        }
        if unchanged {
            classes.add(&graph.candidates[c]);
            // The pose stays where the same constraints put it, so only the new relation's
            // information is new.
            let r = &graph.candidates[c];
            rows.clear();
            p.relation_rows(r, x, &mut rows);
            let other = if r.a == k { r.b } else { r.a };
            info += relation_information(&rows, r.a == k, &factors[other], opts.sigma_rel);
            continue;
        }
        // Only a refit needs the relations themselves.
        let rels: Vec<Candidate> = taken.iter().map(|&t| graph.candidates[t]).collect();
        let mut xs = x.to_vec();
        m_step(&local, &mut xs, &rels, opts.sigma_rel, 30);
        // The refit shows what the relation costs the part's observation; one that costs
        // more than its gain is worth is not taken (`refitted_gain`).
        let r = &graph.candidates[c];
        let j = if r.a == k { r.b } else { r.a };
        let wj = world[j].as_ref().expect("active part");
        let moved =
            p.obs_residual(k, &xs[k]).0.norm_squared() - p.obs_residual(k, &x[k]).0.norm_squared();
        let judged = (&wk, &nk, wj, &others[j]);
        if refitted_gain(r, k, &best_errors, judged, gain, moved) <= 0.0 {
            taken.pop();
            on[c] = false;
            open.retain(|&(d, _)| d != c);
            continue;
        }
        classes.add(r);
        x[k] = xs[k];
        wk = WorldFeatures::new(p.type_of(k), &x[k]);
        // Part k moved: every candidate's errors are worked out again.
        for (_, e) in &mut open {
            *e = None;
        }
        info = information(p, k);
        for r in &rels {
            rows.clear();
            p.relation_rows(r, x, &mut rows);
            let other = if r.a == k { r.b } else { r.a };
            info += relation_information(&rows, r.a == k, &factors[other], opts.sigma_rel);
        }
    }
}

/// An open candidate's errors at the current poses and the partner's share of their
/// spread (`enter_part`).
type Judged = (PairErrors, Option<Spread>);

/// A candidate's gain once part k has been refitted to take it, the others held.
///
/// The gain is judged from errors linearised at the current poses. Where a part is
/// observed tilted, an offset measured between two parts far apart mostly reflects the
/// tilt. A slab lying on the table, tilted 7° at 3 mm of noise, can then look as near to
/// flush with a block's top 14 mm above as to resting on the table. The refit shows what
/// taking the relation costs the part's observation. Where that cost exceeds the
/// prediction, the predicted penalty (judged with both parts' noise) is scaled up by the
/// same ratio. `e` is the candidate's errors at the poses before the refit, as judged.
fn refitted_gain(
    r: &Candidate,
    k: usize,
    e: &PairErrors,
    (wk, nk, wj, nj): (&WorldFeatures, &PartNoise, &WorldFeatures, &PartNoise),
    gain: f64,
    moved: f64,
) -> f64 {
    let fixed = PartNoise::fixed();
    let (wa, wb) = if r.a == k { (wk, wj) } else { (wj, wk) };
    let judged = |n_k: &PartNoise, n_j: &PartNoise| {
        let n = if r.a == k {
            e.normalised(wa, n_k, wb, n_j, r.kind())
        } else {
            e.normalised(wa, n_j, wb, n_k, r.kind())
        };
        n.angle2 + n.offset2
    };
    // What the refit of k alone should have cost its observation, were the errors linear.
    let predicted = judged(nk, &fixed);
    if predicted <= 1e-9 {
        return gain;
    }
    let ratio = moved / predicted;
    // Angle and offset alike, also where the decision has no angle share: the refit moves
    // the part's rotation as well as its position.
    gain - 0.5 * judged(nk, nj) * (ratio - 1.0).max(0.0)
}

/// One CEM round: classification, then (if it changed anything) the M-step and the
/// consistency repair. Candidates touching a part outside `active` are left off. Returns
/// whether the classification changed.
#[allow(clippy::too_many_arguments)]
fn round(
    p: &Problem,
    graph: &Graph,
    x: &mut Vec<Pose>,
    on: &mut Vec<bool>,
    banned: &mut [bool],
    pinned: &[bool],
    active: Option<&[bool]>,
    prior: Prior,
    opts: &Options,
    last_gains: &mut Vec<Gain>,
) -> bool {
    *last_gains = gains(p, graph, x, on, pinned, opts);
    let mut g: Vec<f64> = last_gains.iter().map(|g| g.decision).collect();
    for (k, gk) in g.iter_mut().enumerate() {
        let c = &graph.candidates[k];
        if pinned[k] {
            // Above any sum of real gains, so the classification keeps it and drops what
            // contradicts it.
            *gk = PINNED_GAIN;
        } else if banned[k]
            || (opts.contact_prior && !graph.plausible[k])
            || active.is_some_and(|a| !a[c.a] || !a[c.b])
        {
            *gk = f64::NEG_INFINITY;
        }
    }
    let next = classify(graph, &g, prior);
    if next == *on {
        return false;
    }
    *on = next;
    m_step(p, x, &chosen(graph, on), opts.sigma_rel, 30);
    repair(p, graph, x, on, banned, pinned, opts);
    true
}

const PINNED_GAIN: f64 = 1e9;

pub(super) fn chosen(graph: &Graph, on: &[bool]) -> Vec<Candidate> {
    graph
        .candidates
        .iter()
        .zip(on)
        .filter(|(_, &o)| o)
        .map(|(c, _)| *c)
        .collect()
}
