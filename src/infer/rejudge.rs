//! Chosen relations weighed again by what they cost once CEM has settled. Our addition
//! to the paper.
//!
//! The classification judges a candidate by its errors linearised at the current poses
//! (`gain`): what holding it costs the observations is predicted from the parts' pose
//! covariance, not measured. Where the relation pulls a part that others hold, the
//! prediction falls short. Kit2's ring put down on a slab 11 mm from two slots, drawn
//! into one, drags the slab along with it; the refit of the ring alone at admission
//! (`cem::enter_part`) does not show that. So once CEM has settled, each chosen relation
//! is weighed with its cost refitted: its two parts fitted without it, the rest of the
//! scene held, and half the observations' χ² that gives back put in the place of the
//! predicted cost in its decision. The relation that then pays its way least, if any
//! does not, is banned, and CEM settles again without it.

use super::cem::{chosen, settle, CemOutcome};
use super::classes::connected;
use super::classify::Prior;
use super::gain::chi2_999;
use super::mstep::m_step;
use super::problem::Problem;
use super::Options;
use crate::geometry::Pose;
use crate::graph::Candidate;

/// Relations banned at most, one per settling: a settled answer has few such faults,
/// and each costs a settling of the whole scene.
const ROUNDS: usize = 4;

/// Only relations whose decision, before the observations' cost, is under half the
/// gate's largest χ² quantile (18.47 at 4 dof) are refitted: one above
/// could only be undone by giving back more than the gate lets any relation cost, and is
/// left to the gate. On random_100 this leaves 20 refits of 126.
const WEIGHED_BELOW: f64 = 0.5 * chi2_999(4);

/// Steps of each refit: two parts against the scene held, nearly linear.
const REFIT_STEPS: usize = 10;

/// Weigh the chosen relations of a settled state again and ban those that do not pay
/// their way, settling after each; only those of part `only` when given (a part just
/// added to a solved scene: the others were weighed when it was solved).
pub(super) fn rejudge(
    p: &Problem,
    s: &mut CemOutcome,
    prior: Prior,
    opts: &Options,
    only: Option<usize>,
) {
    for _ in 0..ROUNDS {
        if !s.settled {
            return;
        }
        let Some(k) = worst(p, s, opts, only) else {
            return;
        };
        s.banned[k] = true;
        s.on[k] = false;
        // The classification starts from poses without the relation: at the old ones it
        // would find nothing changed and fit nothing.
        let rels = chosen(&s.graph, &s.on);
        m_step(p, &mut s.poses, &rels, opts.sigma_rel, 30);
        settle(p, s, prior, opts);
    }
}

/// The chosen relation whose refitted decision is lowest, if it is below nothing.
fn worst(p: &Problem, s: &mut CemOutcome, opts: &Options, only: Option<usize>) -> Option<usize> {
    let gains = std::mem::take(&mut s.last_gains);
    if gains.len() != s.on.len() {
        return None;
    }
    let chosen: Vec<usize> = (0..s.on.len()).filter(|&k| s.on[k]).collect();
    let mut worst: Option<(usize, f64)> = None;
    for &k in &chosen {
        let c = s.graph.candidates[k];
        let g = &gains[k];
        let Some(linear_cost) = g.linear_cost else {
            continue;
        };
        let before_cost = g.decision + linear_cost;
        if s.pinned[k] || before_cost >= WEIGHED_BELOW || only.is_some_and(|o| c.a != o && c.b != o)
        {
            continue;
        }
        let mut others: Vec<usize> = s
            .graph
            .of_part(c.a)
            .iter()
            .chain(s.graph.of_part(c.b))
            .copied()
            .filter(|&j| j != k && s.on[j])
            .collect();
        others.sort_unstable();
        others.dedup();
        let others: Vec<Candidate> = others.iter().map(|&j| s.graph.candidates[j]).collect();
        let (fa, fb) = ((c.a, c.kind(), c.pair.fa), (c.b, c.kind(), c.pair.fb));
        if connected(&others, fa, fb) {
            // Implied by the others: without it the constraints are the same.
            continue;
        }
        let refitted = decision_refitted(p, s, &c, &others, opts) + before_cost;
        if refitted < 0.0 && worst.is_none_or(|w| refitted < w.1) {
            worst = Some((k, refitted));
        }
    }
    worst.map(|w| w.0)
}

/// Minus half the observations' χ² that fitting relation `c`'s two parts without it (with
/// their `others`, the rest held) gives back.
fn decision_refitted(
    p: &Problem,
    s: &CemOutcome,
    c: &Candidate,
    others: &[Candidate],
    opts: &Options,
) -> f64 {
    let mut mask = vec![false; p.n()];
    mask[c.a] = true;
    mask[c.b] = true;
    let local = p.restricted(&mask);
    let mut without = s.poses.clone();
    m_step(&local, &mut without, others, opts.sigma_rel, REFIT_STEPS);
    let chi2 = |x: &[Pose]| -> f64 {
        [c.a, c.b]
            .iter()
            .filter(|&&i| p.var[i].is_some())
            .map(|&i| p.obs_residual(i, &x[i]).0.norm_squared())
            .sum()
    };
    -0.5 * (chi2(&s.poses) - chi2(&without))
}
