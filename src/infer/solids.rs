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
//! them that is not chosen, the nearest to holding first, is a hypothesis: one of the two
//! parts enters again with it taken (`reenter`: its other relations dropped and decided
//! anew around it, as when the part first came, the rest of the scene held), CEM settles,
//! and the refined answer that sinks least replaces the old one — ties broken by the
//! observations' likelihood. Either part may be the one that moved wrongly (the slat
//! beside the screw, or the screw beside the slat's hole), so both are tried. A chain of
//! up to three hypotheses is followed where one only moves the sink elsewhere. Answers without a
//! sink are left exactly as they were.
//!
//! Gravity too (formats.md: world z is up against it): a part the demonstrator let go of
//! rests on something. A washer whose top was taken flush with a neighbouring screw head,
//! 2 mm above the slat it lies on, floats; so does anything held only by faces beside it.
//! A part is supported when one of its faces points down against the face of a part placed
//! before it (a coplanar relation, normals opposed; formats.md §2 lists the parts in the
//! order they were added, and a part is let go of on what is already there) and the two
//! solids meet there (faces level with each other at two ends of a slat hold nothing up),
//! or when it is held on a horizontal axis (a shaft across a hole) and touches a part placed
//! before it (the shaft may have come later; till then it was held against what was
//! there). An unsupported part
//! counts as `UNSUPPORTED_MM` of sinking, and its hypotheses are the candidates that would
//! set a downward face of it on another part whose solid it can reach.

use super::cem::{chosen, CemOutcome};
use super::{finish_ag, Options, Outcome, Prior, Problem};
use crate::geometry::solid::{part_solids, penetration, touching, Solid, CONTACT_MM};
use crate::geometry::{Pose, RelationKind};
use crate::graph::contact::{shaft_end_over_hole, shafts};
use crate::graph::Candidate;
use search::separate;
use std::collections::HashMap;

mod search;

/// Deeper than this, two solids sink into each other (formats.md §1 counts 0.5 mm as
/// contact; the rest allows for relative poses not fixed by any relation).
pub const SINK_MM: f64 = 1.0;

/// What a part left floating counts for against sinking, mm.
const UNSUPPORTED_MM: f64 = 4.0;
/// A face points down when its normal is within 60° of straight down; an axis is
/// horizontal within 45°.
const DOWN_COS: f64 = 0.5;
const HORIZONTAL_SIN: f64 = 0.7;

/// The search mends a few local faults; an answer with more (a large scene gone wrong in
/// many places) is returned as it is: weighing hypotheses for each would cost seconds.
const MAX_FAULTS: usize = 6;
/// An answer must sink less than the one it replaces by this much in all, mm.
const BETTER_MM: f64 = 0.5;

/// A pair of parts whose solids sink into each other, and the depth, mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sink {
    pub a: usize,
    pub b: usize,
    pub depth: f64,
}

/// Part i's solids at its pose in `x`.
fn placed_solids(p: &Problem, x: &[Pose], i: usize) -> Vec<Solid> {
    part_solids(p.type_of(i))
        .into_iter()
        .map(|s| Solid {
            kind: s.kind,
            pose: x[i] * s.pose,
        })
        .collect()
}

/// Every pair of parts whose solids, at poses `x` with relations `rels` holding, overlap
/// deeper than `SINK_MM`; a shaft is not checked against a part whose hole it holds
/// colinear.
pub fn sinking(p: &Problem, x: &[Pose], rels: &[Candidate]) -> Vec<Sink> {
    let solids: Vec<Vec<Solid>> = (0..p.n()).map(|i| placed_solids(p, x, i)).collect();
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
    // Each part pair's axis relations, in the order of `rels`: found by pair, not by a
    // scan of every relation for every pair of solids near each other.
    let mut colinear: HashMap<(usize, usize), Vec<&Candidate>> = HashMap::new();
    for c in rels.iter().filter(|c| c.kind() == RelationKind::Colinear) {
        colinear
            .entry((c.a.min(c.b), c.a.max(c.b)))
            .or_default()
            .push(c);
    }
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
            for c in colinear.get(&(a, b)).into_iter().flatten() {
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

/// An answer: the CEM state it comes from, the poses it is judged at (with the refined or
/// the chosen relations), and what is wrong with it physically. A hypothesis is judged at its CEM poses (the chosen
/// relations hold there to `Options::inconsistent_mm`), which is enough to see solids
/// sink by a millimetre; only the answer kept is refined.
#[derive(Clone)]
pub(super) struct Answer {
    /// The state, where the answer may be searched from.
    pub state: Option<CemOutcome>,
    pub poses: Vec<Pose>,
    /// The refinement, for a refined answer.
    pub out: Option<Outcome>,
    pub sinks: Vec<Sink>,
    pub floating: Vec<usize>,
    /// Sinking in all, mm, an unsupported part counted as `UNSUPPORTED_MM`.
    pub depth: f64,
    /// χ² of the observations at the poses.
    pub cost: f64,
}

impl Answer {
    /// Refines the state (`finish_ag`) and checks the result; the state is not kept.
    pub fn refined(p: &Problem, state: &CemOutcome, opts: &Options) -> Answer {
        let out = finish_ag(p, state, opts);
        let (poses, relations) = (out.poses.clone(), out.relations.clone());
        Answer::judged(p, None, poses, &relations, Some(out), opts)
    }

    /// Checks the state at its CEM poses with its chosen relations.
    fn unrefined(p: &Problem, state: CemOutcome, opts: &Options) -> Answer {
        let (poses, relations) = (state.poses.clone(), chosen(&state.graph, &state.on));
        Answer::judged(p, Some(state), poses, &relations, None, opts)
    }

    fn judged(
        p: &Problem,
        state: Option<CemOutcome>,
        poses: Vec<Pose>,
        relations: &[Candidate],
        out: Option<Outcome>,
        opts: &Options,
    ) -> Answer {
        let (sinks, floating) = if opts.solids {
            (
                sinking(p, &poses, relations),
                unsupported(p, &poses, relations),
            )
        } else {
            (Vec::new(), Vec::new())
        };
        Answer {
            depth: sinks.iter().map(|s| s.depth).sum::<f64>()
                + UNSUPPORTED_MM * floating.len() as f64,
            cost: p.obs_cost(&poses),
            state,
            poses,
            out,
            sinks,
            floating,
        }
    }

    /// Whether the search should weigh hypotheses for it: faults, but not too many.
    fn mendable(&self) -> bool {
        let faults = self.sinks.len() + self.floating.len();
        faults > 0 && faults <= MAX_FAULTS
    }

    pub fn sound(&self) -> bool {
        self.sinks.is_empty() && self.floating.is_empty()
    }

    /// Less sinking first, then closer to the observations.
    fn better_than(&self, other: &Answer) -> bool {
        self.depth < other.depth - BETTER_MM
            || (self.depth <= other.depth + BETTER_MM && self.cost < other.cost)
    }
}

/// Whether plane `fa` of part `a` points down onto plane `fb` of part `b` (normals opposed).
fn rests_on(p: &Problem, x: &[Pose], a: usize, fa: usize, b: usize, fb: usize) -> bool {
    let na = x[a].rotation * p.type_of(a).planes[fa].normal.into_inner();
    let nb = x[b].rotation * p.type_of(b).planes[fb].normal.into_inner();
    na.z < -DOWN_COS && na.dot(&nb) < -0.9
}

/// The non-fixed parts that nothing holds up at poses `x` with relations `rels` (module
/// doc).
pub fn unsupported(p: &Problem, x: &[Pose], rels: &[Candidate]) -> Vec<usize> {
    let mut held = vec![false; p.n()];
    let mut on_axis = vec![false; p.n()];
    let mut solids: Vec<Option<Vec<Solid>>> = vec![None; p.n()];
    let mut touch = |a: usize, b: usize| -> bool {
        for i in [a, b] {
            solids[i].get_or_insert_with(|| placed_solids(p, x, i));
        }
        let (sa, sb) = (
            solids[a].as_ref().expect("set"),
            solids[b].as_ref().expect("set"),
        );
        sa.iter()
            .any(|s| sb.iter().any(|t| touching(s, t, CONTACT_MM)))
    };
    // Part j was there when part i was let go of: a later part under it holds nothing up.
    let before = |i: usize, j: usize| p.var[j].is_none() || j < i;
    // Plane `fp` of part a is a shaft's end, coaxial with a hole of b it fits. The axes
    // each part pair shares, gathered once: large scenes have thousands of relations.
    let mut shared_axes: HashMap<(usize, usize), Vec<(usize, usize)>> = HashMap::new();
    for r in rels.iter().filter(|r| r.kind() == RelationKind::Colinear) {
        shared_axes
            .entry((r.a, r.b))
            .or_default()
            .push((r.pair.fa, r.pair.fb));
        shared_axes
            .entry((r.b, r.a))
            .or_default()
            .push((r.pair.fb, r.pair.fa));
    }
    let over_hole = |a: usize, fp: usize, b: usize| {
        shared_axes.get(&(a, b)).is_some_and(|axes| {
            axes.iter()
                .any(|&(fa, fb)| shaft_end_over_hole(p.type_of(a), fa, fp, p.type_of(b), fb))
        })
    };
    for c in rels {
        match c.kind() {
            RelationKind::Coplanar => {
                // Faces in one plane hold a part up only where the solids meet: a cube's
                // bottom level with a washer's top at the other end of the slat rests on
                // nothing.
                // And only a part that was there first (`before`).
                // And not a shaft's end over the hole it fits (`shaft_end_over_hole`).
                if rests_on(p, x, c.a, c.pair.fa, c.b, c.pair.fb)
                    && !held[c.a]
                    && before(c.a, c.b)
                    && !over_hole(c.a, c.pair.fa, c.b)
                    && touch(c.a, c.b)
                {
                    held[c.a] = true;
                }
                if rests_on(p, x, c.b, c.pair.fb, c.a, c.pair.fa)
                    && !held[c.b]
                    && before(c.b, c.a)
                    && !over_hole(c.b, c.pair.fb, c.a)
                    && touch(c.a, c.b)
                {
                    held[c.b] = true;
                }
            }
            RelationKind::Colinear => {
                let d = x[c.a].rotation * p.type_of(c.a).axes[c.pair.fa].direction.into_inner();
                if d.z.abs() < HORIZONTAL_SIN {
                    on_axis[c.a] = true;
                    on_axis[c.b] = true;
                }
            }
        }
    }
    // A shaft across a hole holds a part up, but only once the shaft is there: a part
    // let go of before it was held against a part already there. t6's washer, put on the
    // slat before the screw, was taken outside the screw's head (its face on the head's
    // top, 6 mm out) and touched nothing that was there when it was let go of. The first
    // part of a scene without a fixed part had nothing to be held against.
    let first = (0..p.n()).find(|&i| p.var[i].is_some());
    let alone = |i: usize| first == Some(i) && (0..p.n()).all(|j| p.var[j].is_some());
    for i in 0..p.n() {
        if held[i] || !on_axis[i] {
            continue;
        }
        held[i] = alone(i)
            || rels.iter().any(|c| {
                let j = if c.a == i { c.b } else { c.a };
                (c.a == i || c.b == i) && before(i, j) && touch(i, j)
            });
    }
    (0..p.n())
        .filter(|&i| p.var[i].is_some() && !held[i])
        .collect()
}

/// AG's refinement of a CEM state, with `separate` where the answer has faults it can
/// mend. The CEM answer is judged first, at its own poses: where it has faults the search
/// runs from it, and the root is refined once, at the end: as the answer when no
/// hypothesis beats it, or to be compared with the one that does (a refinement costs as
/// much as several hypotheses). A CEM answer without faults is refined and judged again,
/// and searched from if the refinement shows one.
///
/// The answer kept, where it still has faults and was not itself the root of a search,
/// is searched from once more, with a fresh budget of hypotheses. At CEM's poses the
/// search can spend its budget on faults the refinement removes: t9 at N4 (seed 7304)
/// had two screws sunk into their cubes there, gone once refined, and the fault
/// left, its long slat lying on its side taken level with the screw tips 13 mm above the
/// plate, was never tried against an answer without the others.
pub(super) fn finish_separated(
    p: &Problem,
    cem: &CemOutcome,
    prior: Prior,
    opts: &Options,
) -> Outcome {
    if !opts.solids {
        return finish_ag(p, cem, opts);
    }
    let relations = chosen(&cem.graph, &cem.on);
    let mut early = Answer::judged(p, None, cem.poses.clone(), &relations, None, opts);
    let mut found = None;
    if early.mendable() {
        early.state = Some(cem.clone());
        found = separate(p, &early, prior, opts);
        if found.is_none() {
            return finish_ag(p, cem, opts);
        }
    }
    let mut root = Answer::refined(p, cem, opts);
    let mut searched = false;
    if found.is_none() && root.mendable() {
        root.state = Some(cem.clone());
        found = separate(p, &root, prior, opts);
        searched = true;
    }
    // The faults found at CEM's poses may have been theirs alone, gone once refined: the
    // answer found replaces the refined root only where it sinks less.
    let mut kept = match found {
        Some(kept) if kept.depth < root.depth - BETTER_MM => {
            searched = false;
            kept
        }
        _ => root,
    };
    if !searched && kept.mendable() {
        if kept.state.is_none() {
            kept.state = Some(cem.clone());
        }
        if let Some(again) = separate(p, &kept, prior, opts) {
            kept = again;
        }
    }
    kept.out.expect("refined")
}
