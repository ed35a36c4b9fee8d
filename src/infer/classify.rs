//! The classification step of CEM (eq. 8): given each candidate's gain (log-likelihood
//! ratio of "holds" over "does not hold", prior included), choose which relations hold.
//!
//! Three priors: `Cliques` is the paper's — within each clique of the relation graph at
//! most one relation holds, chosen independently per clique; `ExactPair` is the exact MAP
//! per part pair — the best set with no two contradicting relations, by branch and bound
//! over the maximum-weight independent set; `Independent` is eq. 6, no contradictions.

use crate::graph::Graph;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prior {
    Cliques,
    ExactPair,
    Independent,
}

/// Above this many positive-gain candidates in one pair, exact search gives way to greedy.
const EXACT_LIMIT: usize = 24;

pub fn classify(graph: &Graph, gains: &[f64], prior: Prior) -> Vec<bool> {
    let mut on = vec![false; graph.candidates.len()];
    for g in &graph.groups {
        match prior {
            Prior::Independent => {
                for &m in &g.members {
                    on[m] = gains[m] > 0.0;
                }
            }
            Prior::Cliques => {
                for clique in &g.cliques {
                    let best = clique
                        .iter()
                        .copied()
                        .max_by(|&i, &j| gains[g.members[i]].total_cmp(&gains[g.members[j]]));
                    if let Some(b) = best {
                        if gains[g.members[b]] > 0.0 {
                            on[g.members[b]] = true;
                        }
                    }
                }
            }
            Prior::ExactPair => {
                let mut pos: Vec<usize> = (0..g.members.len())
                    .filter(|&i| gains[g.members[i]] > 0.0)
                    .collect();
                pos.sort_by(|&i, &j| gains[g.members[j]].total_cmp(&gains[g.members[i]]));
                let w: Vec<f64> = pos.iter().map(|&i| gains[g.members[i]]).collect();
                let conflict = |x: usize, y: usize| g.contradicts(pos[x], pos[y]);
                let chosen = if pos.len() <= EXACT_LIMIT {
                    mwis_exact(&w, &conflict)
                } else {
                    mwis_greedy(&w, &conflict)
                };
                for k in chosen {
                    on[g.members[pos[k]]] = true;
                }
            }
        }
    }
    on
}

fn mwis_greedy(w: &[f64], conflict: &dyn Fn(usize, usize) -> bool) -> Vec<usize> {
    let mut chosen: Vec<usize> = Vec::new();
    for i in 0..w.len() {
        if chosen.iter().all(|&j| !conflict(i, j)) {
            chosen.push(i);
        }
    }
    chosen
}

/// Branch and bound; `w` sorted descending, all positive.
fn mwis_exact(w: &[f64], conflict: &dyn Fn(usize, usize) -> bool) -> Vec<usize> {
    let suffix: Vec<f64> = {
        let mut s = vec![0.0; w.len() + 1];
        for i in (0..w.len()).rev() {
            s[i] = s[i + 1] + w[i];
        }
        s
    };
    let mut best = mwis_greedy(w, conflict);
    let mut best_w: f64 = best.iter().map(|&i| w[i]).sum();
    let mut current = Vec::new();
    #[allow(clippy::too_many_arguments)]
    fn go(
        i: usize,
        cw: f64,
        w: &[f64],
        suffix: &[f64],
        conflict: &dyn Fn(usize, usize) -> bool,
        current: &mut Vec<usize>,
        best: &mut Vec<usize>,
        best_w: &mut f64,
    ) {
        if cw + suffix[i] <= *best_w + 1e-12 {
            return;
        }
        if i == w.len() {
            *best_w = cw;
            *best = current.clone();
            return;
        }
        if current.iter().all(|&j| !conflict(i, j)) {
            current.push(i);
            go(i + 1, cw + w[i], w, suffix, conflict, current, best, best_w);
            current.pop();
        }
        go(i + 1, cw, w, suffix, conflict, current, best, best_w);
    }
    go(
        0,
        0.0,
        w,
        &suffix,
        conflict,
        &mut current,
        &mut best,
        &mut best_w,
    );
    best
}
