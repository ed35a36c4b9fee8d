//! The repair of CEM's classification: relations chosen pair by pair that cannot hold
//! together across several pairs (a cycle of parts) are found by leave-one-out fits and
//! the ones that break the set dropped and banned, until the chosen set holds.

use super::cem::chosen;
use super::mstep::{m_step, m_step_capped};
use super::problem::Problem;
use super::Options;
use crate::geometry::{Pose, RelationKind};
use crate::graph::{Candidate, Graph};

/// Relations chosen pair by pair can still contradict across several pairs (a cycle of
/// parts); the M-step then cannot satisfy them and spreads the disagreement, usually onto
/// the right relations when two wrong ones outvote them, so residuals do not tell which
/// is wrong. Leave-one-out does. Since coplanarity is transitive, a wrong contact usually
/// comes with its implied copies (a screw tip on a plate top and on the cube bottom flush
/// with it), so the unit removed is a feature's membership: every chosen relation at one
/// feature end of one part. Among the units around the parts of unsatisfied relations,
/// remove the one whose removal best explains the observations (lowest M-step cost), ban
/// its relations from later rounds so CEM cannot flip back, and repeat until the chosen
/// set holds together.
pub(super) fn repair(
    p: &Problem,
    graph: &Graph,
    x: &mut Vec<Pose>,
    on: &mut [bool],
    banned: &mut [bool],
    pinned: &[bool],
    opts: &Options,
) {
    const MAX_UNITS: usize = 48;
    let mut pins_hold: Option<bool> = None;
    loop {
        let unsatisfied: Vec<usize> = (0..on.len())
            .filter(|&k| {
                on[k] && p.relation_residual(&graph.candidates[k], x) > opts.inconsistent_mm
            })
            .collect();
        if unsatisfied.is_empty() {
            return;
        }
        // Pinned relations are never dropped: when they cannot hold together even on
        // their own, no relation the repair could drop would let them, and it would only
        // drop one unit after another (on t7, 24 rounds of dozens of fits each).
        if unsatisfied.iter().any(|&k| pinned[k]) {
            let pins = *pins_hold.get_or_insert_with(|| {
                let pins: Vec<Candidate> = (0..on.len())
                    .filter(|&k| on[k] && pinned[k])
                    .map(|k| graph.candidates[k])
                    .collect();
                let mut xs = x.clone();
                m_step(p, &mut xs, &pins, opts.sigma_rel, 30);
                pins.iter()
                    .all(|c| p.relation_residual(c, &xs) <= opts.inconsistent_mm)
            });
            if !pins {
                return;
            }
        }
        let mut parts: Vec<usize> = unsatisfied
            .iter()
            .flat_map(|&k| [graph.candidates[k].a, graph.candidates[k].b])
            .collect();
        parts.sort_unstable();
        parts.dedup();
        // Units: (part, kind, feature) ends of chosen relations touching those parts, the
        // ones carrying the largest residuals first.
        let mut units: Vec<((usize, RelationKind, usize), f64)> = Vec::new();
        for (k, c) in graph.candidates.iter().enumerate() {
            if !on[k] || !(parts.contains(&c.a) || parts.contains(&c.b)) {
                continue;
            }
            let r = p.relation_residual(c, x);
            for u in [(c.a, c.kind(), c.pair.fa), (c.b, c.kind(), c.pair.fb)] {
                if p.var[u.0].is_none() {
                    continue;
                }
                match units.iter_mut().find(|(v, _)| *v == u) {
                    Some((_, worst)) => *worst = worst.max(r),
                    None => units.push((u, r)),
                }
            }
        }
        units.sort_by(|a, b| b.1.total_cmp(&a.1));
        units.truncate(MAX_UNITS);
        let units: Vec<(usize, RelationKind, usize)> = units.into_iter().map(|(u, _)| u).collect();
        let members = |u: &(usize, RelationKind, usize), on: &[bool]| -> Vec<usize> {
            graph
                .candidates
                .iter()
                .enumerate()
                .filter(|(k, c)| {
                    on[*k]
                        && !pinned[*k]
                        && c.kind() == u.1
                        && ((c.a == u.0 && c.pair.fa == u.2) || (c.b == u.0 && c.pair.fb == u.2))
                })
                .map(|(k, _)| k)
                .collect()
        };
        let mut best: Option<(Vec<usize>, f64, Vec<Pose>)> = None;
        for u in &units {
            let drop = members(u, on);
            if drop.is_empty() {
                continue;
            }
            for &k in &drop {
                on[k] = false;
            }
            let mut xs = x.clone();
            // A fit that will not come below twice the best so far is given up early.
            let cap = best.as_ref().map_or(f64::INFINITY, |b| 2.0 * b.1);
            let rep = m_step_capped(p, &mut xs, &chosen(graph, on), opts.sigma_rel, 30, cap);
            for &k in &drop {
                on[k] = true;
            }
            if best.as_ref().is_none_or(|b| rep.cost < b.1) {
                best = Some((drop, rep.cost, xs));
            }
        }
        let Some((drop, _, xs)) = best else { return };
        for &k in &drop {
            on[k] = false;
            banned[k] = true;
        }
        *x = xs;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::CompatCache;
    use crate::infer::gain::observation_noise;

    /// Two pinned relations that contradict each other cannot be mended by dropping any
    /// other: the repair leaves the rest alone instead of banning one unit after another.
    #[test]
    fn the_repair_bans_nothing_around_pinned_relations_that_cannot_hold() {
        let cat = crate::catalog::parse_catalog(
            include_str!("../../config/parts.toml"),
            "config/parts.toml",
        )
        .unwrap();
        let tasks = crate::eval::tasks::paper_tasks(&cat).unwrap();
        let p = Problem::new(&cat, &tasks[0].scene);
        let noise = observation_noise(&p);
        let opts = Options::default();
        let mut cache = CompatCache::new();
        let graph = crate::graph::build(&cat, p.scene, &p.obs, &noise, opts.gate_k, &mut cache);
        let n = graph.candidates.len();
        // A contradicting pair of one part pair, and a relation of the same pair that
        // contradicts neither.
        let (c1, c2) = (0..n)
            .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
            .find(|&(i, j)| graph.contradicts(i, j))
            .expect("a contradicting pair");
        let other = (0..n)
            .find(|&k| {
                k != c1
                    && k != c2
                    && graph.group_of[k] == graph.group_of[c1]
                    && !graph.contradicts(k, c1)
                    && !graph.contradicts(k, c2)
            })
            .expect("a third relation");
        let (mut on, mut pinned, mut banned) = (vec![false; n], vec![false; n], vec![false; n]);
        for k in [c1, c2, other] {
            on[k] = true;
        }
        pinned[c1] = true;
        pinned[c2] = true;
        let mut x = p.obs.clone();
        repair(&p, &graph, &mut x, &mut on, &mut banned, &pinned, &opts);
        assert!(banned.iter().all(|b| !b), "banned {:?}", banned);
        assert!(on[other]);
    }
}
