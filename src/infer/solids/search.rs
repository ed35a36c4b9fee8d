//! The search of `solids` (module doc there): hypotheses, each a candidate taken with the
//! part that enters again around it, followed in a beam over chains of pins, the refined
//! answer that sinks least kept.

use super::super::cem::{relieve, settle, CemOutcome};
use super::{placed_solids, rests_on, Answer, Options, Prior, Problem, Sink, BETTER_MM, SINK_MM};
use crate::geometry::solid::touching;
use crate::geometry::{Pose, RelationKind};

/// Pins a chain of hypotheses may hold (a washer stack 4 mm low needs the screw on the
/// top washer and then the bottom washer on the slat, one after the other; kit2's slab
/// seen on a ring with the ring and a standing block left floating needs three).
const MAX_PINS: usize = 3;
/// Hypotheses weighed per sinking pair, the colinear ones first.
const PER_PAIR: usize = 2;
/// Sinking pairs whose hypotheses are weighed, the deepest first.
const PAIRS: usize = 3;
/// Hypotheses weighed per answer at most (16 cut the third pin's chains short at N4).
const MAX_TRIALS: usize = 32;
/// Answers carried from one pin to the next.
const BEAM: usize = 3;
/// χ² of 6 degrees of freedom at 1 − 1e-4: an answer that takes any part further than
/// this from its observation (and further than the first answer had it) explains the
/// solids away at the observations' expense.
const OBS_GATE: f64 = 27.86;

/// The search for an answer whose solids neither sink into each other nor float (module
/// doc): a beam over chains of up to `MAX_PINS` hypotheses, at most `MAX_TRIALS` of them.
/// The refined answer that beats `root`, if one does, with its CEM state.
pub(super) fn separate(p: &Problem, root: &Answer, prior: Prior, opts: &Options) -> Option<Answer> {
    if !opts.solids || !root.mendable() {
        return None;
    }
    let mut best: Option<Answer> = None;
    // A hypothesis is its pinned candidates and the part that entered again.
    let mut tried: Vec<(Vec<usize>, usize)> = Vec::new();
    let mut frontier = vec![root.clone()];
    'pins: for _ in 0..MAX_PINS {
        let mut next: Vec<Answer> = Vec::new();
        for node in &frontier {
            for (c, k) in moves(p, node) {
                let mut s = node
                    .state
                    .clone()
                    .expect("searched answers keep their state");
                s.pinned[c] = true;
                s.banned[c] = false;
                let pins: Vec<usize> = (0..s.pinned.len()).filter(|&d| s.pinned[d]).collect();
                if tried.contains(&(pins.clone(), k)) {
                    continue;
                }
                if tried.len() == MAX_TRIALS {
                    break 'pins;
                }
                tried.push((pins, k));
                reenter(p, &mut s, k, c, prior, opts);
                settle(p, &mut s, prior, opts);
                let a = Answer::unrefined(p, s, opts);
                let far = (0..p.n()).any(|i| {
                    let chi2 = |x: &[Pose]| p.obs_residual(i, &x[i]).0.norm_squared();
                    p.var[i].is_some()
                        && chi2(&a.poses) > OBS_GATE
                        && chi2(&a.poses) > chi2(&root.poses)
                });
                if !a.state.as_ref().is_some_and(|s| s.settled) || far {
                    continue;
                }
                if a.depth < root.depth - BETTER_MM
                    && best.as_ref().is_none_or(|b| a.better_than(b))
                {
                    best = Some(a.clone());
                }
                if !a.sound() && a.depth <= node.depth + BETTER_MM {
                    next.push(a);
                }
            }
        }
        if best.as_ref().is_some_and(|b| b.sound()) {
            break;
        }
        next.sort_by(|x, y| {
            (x.depth, x.cost)
                .partial_cmp(&(y.depth, y.cost))
                .expect("finite")
        });
        next.truncate(BEAM);
        frontier = next;
    }
    let b = best?;
    let r = Answer::refined(
        p,
        b.state.as_ref().expect("a hypothesis keeps its state"),
        opts,
    );
    let converged = r.out.as_ref().is_some_and(|o| o.converged);
    // Kept, so that the search can start again from it.
    let r = Answer {
        state: b.state,
        ..r
    };
    (converged && r.depth < root.depth - BETTER_MM).then_some(r)
}

/// Part `k` enters again with candidate `c` taken first: its other relations are dropped
/// and decided anew around `c`, the rest of the scene held, as it was when it entered.
fn reenter(p: &Problem, s: &mut CemOutcome, k: usize, c: usize, prior: Prior, opts: &Options) {
    for &d in s.graph.of_part(k) {
        if !s.pinned[d] {
            s.on[d] = false;
        }
    }
    s.on[c] = false;
    s.poses[k] = p.obs[k];
    s.noise.fill(None);
    let active = vec![true; p.n()];
    s.enter(p, &active, k, Some(c), prior, opts);
    s.noise.fill(None);
    relieve(p, s, &active, k, opts);
}

/// Each hypothesis with the part that enters again: for a sink, either part (the later
/// one first); for a floating part, that part.
fn moves(p: &Problem, node: &Answer) -> Vec<(usize, usize)> {
    let Some(state) = node.state.as_ref() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for c in hypotheses(p, node, state) {
        let cand = state.graph.candidates[c];
        let (a, b) = (cand.a.min(cand.b), cand.a.max(cand.b));
        for k in [b, a] {
            let floats = node.floating.contains(&a) || node.floating.contains(&b);
            if p.var[k].is_some() && (!floats || node.floating.contains(&k)) {
                out.push((c, k));
            }
        }
    }
    out
}

/// The candidates between each of the deepest sinking pairs that are not chosen, colinear
/// first (a shaft put through the hole it passes beside), the nearest to holding first;
/// then for each floating part the candidates that would set a downward face of it on
/// another part, the nearest to holding first.
fn hypotheses(p: &Problem, node: &Answer, s: &CemOutcome) -> Vec<usize> {
    // A candidate that contradicts a pin cannot hold with it: pinned together, the two
    // strain the whole scene, and the repair peels relation after relation off it.
    let pins: Vec<usize> = (0..s.pinned.len()).filter(|&d| s.pinned[d]).collect();
    let open = |c: usize| {
        !s.on[c]
            && !s.pinned[c]
            && s.graph.plausible[c]
            && !pins.iter().any(|&d| s.graph.contradicts(c, d))
    };
    let mut deepest: Vec<&Sink> = node.sinks.iter().collect();
    deepest.sort_by(|x, y| y.depth.total_cmp(&x.depth));
    let mut out = Vec::new();
    for sink in deepest.into_iter().take(PAIRS) {
        let mut hs: Vec<usize> = s
            .graph
            .of_part(sink.a)
            .iter()
            .copied()
            .filter(|&c| {
                let cand = &s.graph.candidates[c];
                (cand.a == sink.b || cand.b == sink.b) && open(c)
            })
            .collect();
        hs.sort_by(|&c, &d| {
            let key = |c: usize| {
                let cand = &s.graph.candidates[c];
                (
                    cand.kind() != RelationKind::Colinear,
                    p.relation_residual(cand, &node.poses),
                )
            };
            key(c).partial_cmp(&key(d)).expect("finite")
        });
        hs.truncate(PER_PAIR);
        out.extend(hs);
    }
    let x = &node.poses;
    for &i in node.floating.iter().take(PAIRS) {
        let mut hs: Vec<(usize, f64)> = s
            .graph
            .of_part(i)
            .iter()
            .copied()
            .filter(|&c| {
                let cand = &s.graph.candidates[c];
                open(c)
                    && cand.kind() == RelationKind::Coplanar
                    && if cand.a == i {
                        rests_on(p, x, cand.a, cand.pair.fa, cand.b, cand.pair.fb)
                    } else {
                        rests_on(p, x, cand.b, cand.pair.fb, cand.a, cand.pair.fa)
                    }
            })
            .map(|c| (c, p.relation_residual(&s.graph.candidates[c], x)))
            .collect();
        // Set on the other's face, the part moves about the residual along its normal:
        // a partner its solids do not come within that of (a cube's top level with the
        // floating cube's bottom across the plate) cannot hold it up, however near the
        // planes are. t9 at N3 (seed 7200) had its cube 8 mm above the one it sits on,
        // and the hypotheses, nearest plane first, were two other cubes' tops in the same
        // plane on the far side of the plate.
        let own = placed_solids(p, x, i);
        hs.retain(|&(c, r)| {
            let cand = &s.graph.candidates[c];
            let j = if cand.a == i { cand.b } else { cand.a };
            let theirs = placed_solids(p, x, j);
            own.iter()
                .any(|a| theirs.iter().any(|b| touching(a, b, r + SINK_MM)))
        });
        hs.sort_by(|a, b| a.1.total_cmp(&b.1));
        out.extend(hs.into_iter().take(PER_PAIR).map(|(c, _)| c));
    }
    let mut seen = Vec::new();
    out.retain(|c| {
        let new = !seen.contains(c);
        seen.push(*c);
        new
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::CompatCache;

    /// Two alternatives of one pair pinned together cannot both hold: a hypothesis that
    /// contradicts a pin is never weighed. On a 20-part random scene one such chain
    /// (a slat's bottom on a cube's bottom, then its top on the cube's top) cost 3 400
    /// factorisations of the repair, nearly all of the solve's second.
    #[test]
    fn no_hypothesis_contradicts_a_pin() {
        let cat =
            crate::catalog::parse_catalog(include_str!("../../../config/parts.toml"), "parts")
                .unwrap();
        let tasks = crate::eval::tasks::paper_tasks(&cat).unwrap();
        let scene = crate::eval::noise::observe(&tasks[1].scene, 2.0, 2.0, 1);
        let p = Problem::new(&cat, &scene);
        let opts = Options::default();
        let state =
            super::super::super::cem::run(&p, &opts, Prior::ExactPair, &mut CompatCache::new());
        let g = &state.graph;
        let mut checked = 0;
        for a in 0..p.n() {
            for b in a + 1..p.n() {
                if p.var[a].is_none() && p.var[b].is_none() {
                    continue;
                }
                let node = Answer {
                    state: None,
                    poses: state.poses.clone(),
                    out: None,
                    sinks: vec![Sink { a, b, depth: 2.0 }],
                    floating: Vec::new(),
                    depth: 2.0,
                    cost: 0.0,
                };
                let free = hypotheses(&p, &node, &state);
                // A hypothesis weighed with nothing pinned, and an open rival of it.
                let Some((c, d)) = free.iter().find_map(|&c| {
                    g.of_part(a)
                        .iter()
                        .copied()
                        .find(|&d| d != c && !state.on[d] && g.plausible[d] && g.contradicts(c, d))
                        .map(|d| (c, d))
                }) else {
                    continue;
                };
                let mut pinned = state.clone();
                pinned.pinned[d] = true;
                let weighed = hypotheses(&p, &node, &pinned);
                assert!(!weighed.contains(&c), "{c} weighed beside pin {d}");
                assert!(weighed.iter().all(|&h| !g.contradicts(h, d)));
                checked += 1;
            }
        }
        assert!(checked > 0, "no pair with rival hypotheses");
    }
}
