//! Solids do not sink into each other: a check of AG's final answer, and a search that
//! mends the answers that fail it. Our addition to the paper.
//!
//! The candidate-level contact prior (`graph::contact`) judges one relation at the poses
//! the graph was built at. What it cannot see is a configuration that is wrong only as a
//! whole: a slat that took the flush alternative on its cubes (its side in the plane of
//! theirs) instead of its holes over theirs, 5 mm away — both fit the slat's observation —
//! leaves the screw later put through the slat and the cube passing through the slat's
//! solid beside its hole. Every relation holds, CEM is settled, and the refined poses show
//! it plainly. So the refined poses are checked with the catalogue's solids (exact
//! cylinders and boxes, parry3d), a shaft in a hole it holds colinear exempt
//! (`contact::shafts`), and where two parts sink into each other, each candidate between
//! them that is not chosen is a hypothesis: CEM settles again with it held on (what
//! contradicts it goes off and the rest is decided anew around it), and the refined
//! answer with fewer sinking pairs replaces the old one — ties broken by the observations'
//! likelihood. Answers without a sink are left exactly as they were.

use super::cem::{settle, CemOutcome};
use super::{finish_ag, Options, Outcome, Prior, Problem};
use crate::arm::collision::{part_solids, penetration, Solid};
use crate::geometry::{Pose, RelationKind};
use crate::graph::contact::shafts;
use crate::graph::Candidate;

/// Deeper than this, two solids sink into each other (formats.md §1 counts 0.5 mm as
/// contact; the rest allows for relative poses not fixed by any relation).
pub const SINK_MM: f64 = 1.0;

/// Pins a chain of hypotheses may hold (a washer stack 4 mm low needs the screw on the
/// top washer and then the bottom washer on the slat, one after the other).
const MAX_PINS: usize = 2;
/// Hypotheses weighed per sinking pair, the colinear ones first.
const PER_PAIR: usize = 4;
/// Sinking pairs whose hypotheses are weighed, the deepest first.
const PAIRS: usize = 3;
/// Answers carried from one pin to the next.
const BEAM: usize = 3;
/// An answer must sink less than the one it replaces by this much in all, mm.
const BETTER_MM: f64 = 0.5;
/// χ² of 6 degrees of freedom at 1 − 1e-4: an answer that takes any part further than
/// this from its observation explains the solids away at the observations' expense.
const OBS_GATE: f64 = 27.86;

/// A pair of parts whose solids sink into each other, and the depth, mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sink {
    pub a: usize,
    pub b: usize,
    pub depth: f64,
}

/// Every pair of parts whose solids, at poses `x` with relations `rels` holding, overlap
/// deeper than `SINK_MM`; a shaft is not checked against a part whose hole it holds
/// colinear.
pub fn sinking(p: &Problem, x: &[Pose], rels: &[Candidate]) -> Vec<Sink> {
    let solids: Vec<Vec<Solid>> = (0..p.n())
        .map(|i| {
            part_solids(p.type_of(i))
                .into_iter()
                .map(|s| Solid {
                    kind: s.kind,
                    pose: x[i] * s.pose,
                })
                .collect()
        })
        .collect();
    let reach: Vec<f64> = (0..p.n())
        .map(|i| {
            solids[i]
                .iter()
                .map(|s| {
                    (s.pose.translation.vector - x[i].translation.vector).norm()
                        + s.bounding_radius()
                })
                .fold(0.0, f64::max)
        })
        .collect();
    let mut out = Vec::new();
    for a in 0..p.n() {
        for b in a + 1..p.n() {
            if p.var[a].is_none() && p.var[b].is_none() {
                continue;
            }
            let gap = (x[a].translation.vector - x[b].translation.vector).norm();
            if gap > reach[a] + reach[b] {
                continue;
            }
            let (mut exempt_a, mut exempt_b) = (Vec::new(), Vec::new());
            for c in rels {
                if c.kind() != RelationKind::Colinear
                    || !((c.a, c.b) == (a, b) || (c.a, c.b) == (b, a))
                {
                    continue;
                }
                let (sa, sb) = shafts(p.type_of(c.a), c.pair.fa, p.type_of(c.b), c.pair.fb);
                if c.a == a {
                    exempt_a.extend(sa);
                    exempt_b.extend(sb);
                } else {
                    exempt_a.extend(sb);
                    exempt_b.extend(sa);
                }
            }
            let mut depth: f64 = 0.0;
            for (i, sa) in solids[a].iter().enumerate() {
                if exempt_a.contains(&i) {
                    continue;
                }
                for (j, sb) in solids[b].iter().enumerate() {
                    if !exempt_b.contains(&j) {
                        depth = depth.max(penetration(sa, sb).unwrap_or(0.0));
                    }
                }
            }
            if depth > SINK_MM {
                out.push(Sink { a, b, depth });
            }
        }
    }
    out
}

/// One answer of the search: the CEM state it comes from, its refinement, its sinks.
#[derive(Clone)]
struct Answer {
    state: CemOutcome,
    out: Outcome,
    sinks: Vec<Sink>,
    depth: f64,
    cost: f64,
}

impl Answer {
    fn new(p: &Problem, state: CemOutcome, out: Outcome) -> Answer {
        let sinks = sinking(p, &out.poses, &out.relations);
        Answer {
            depth: sinks.iter().map(|s| s.depth).sum(),
            cost: p.obs_cost(&out.poses),
            state,
            out,
            sinks,
        }
    }

    /// Less sinking first, then closer to the observations.
    fn better_than(&self, other: &Answer) -> bool {
        self.depth < other.depth - BETTER_MM
            || (self.depth <= other.depth + BETTER_MM && self.cost < other.cost)
    }
}

/// AG's refinement of a CEM state, then the search for an answer whose solids do not sink
/// into each other (module doc): a beam over chains of up to `MAX_PINS` hypotheses.
pub(super) fn finish_separated(
    p: &Problem,
    cem: &CemOutcome,
    prior: Prior,
    opts: &Options,
) -> Outcome {
    let out = finish_ag(p, cem, opts);
    if !opts.solids {
        return out;
    }
    let root = Answer::new(p, cem.clone(), out);
    if root.sinks.is_empty() {
        return root.out;
    }
    let mut best: Option<Answer> = None;
    let mut tried: Vec<Vec<usize>> = Vec::new();
    let mut frontier = vec![root.clone()];
    for _ in 0..MAX_PINS {
        let mut next: Vec<Answer> = Vec::new();
        for node in &frontier {
            for c in hypotheses(&node.state, &node.sinks) {
                let mut s = node.state.clone();
                s.pinned[c] = true;
                s.banned[c] = false;
                let pins: Vec<usize> = (0..s.pinned.len()).filter(|&k| s.pinned[k]).collect();
                if tried.contains(&pins) {
                    continue;
                }
                tried.push(pins);
                settle(p, &mut s, prior, opts);
                let o = finish_ag(p, &s, opts);
                let far = (0..p.n()).any(|i| {
                    p.var[i].is_some() && p.obs_residual(i, &o.poses[i]).0.norm_squared() > OBS_GATE
                });
                if !o.converged || far {
                    continue;
                }
                let a = Answer::new(p, s, o);
                if a.depth < root.depth - BETTER_MM
                    && best.as_ref().is_none_or(|b| a.better_than(b))
                {
                    best = Some(a.clone());
                }
                if !a.sinks.is_empty() && a.depth <= node.depth + BETTER_MM {
                    next.push(a);
                }
            }
        }
        if best.as_ref().is_some_and(|b| b.sinks.is_empty()) {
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
    best.unwrap_or(root).out
}

/// The candidates between each of the deepest sinking pairs that are not chosen, colinear
/// first (a shaft put through the hole it passes beside), each kind by candidate order.
fn hypotheses(s: &CemOutcome, sinks: &[Sink]) -> Vec<usize> {
    let mut deepest: Vec<&Sink> = sinks.iter().collect();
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
                (cand.a == sink.b || cand.b == sink.b)
                    && !s.on[c]
                    && !s.pinned[c]
                    && s.graph.plausible[c]
            })
            .collect();
        hs.sort_by_key(|&c| (s.graph.candidates[c].kind() != RelationKind::Colinear, c));
        hs.truncate(PER_PAIR);
        out.extend(hs);
    }
    out
}
