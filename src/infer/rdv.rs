//! The RDV baseline ("relations as deterministic variables", §V): as each part is added in
//! demonstration order, its relations to the parts already there are decided from its
//! observation alone — each candidate on its own threshold, earlier poses taken as exact —
//! its pose is fitted to them, and nothing decided is ever revised. The same refinement as
//! AG's closes it; where RDV's relations cannot hold together it does not converge.

use super::gain::tau;
use super::mstep::m_step;
use super::problem::Problem;
use super::Options;
use crate::geometry::{FeaturePair, Pose, RelationKind};
use crate::graph::errors::{pair_errors, PartNoise, WorldFeatures};
use crate::graph::Candidate;

pub fn decide(p: &Problem, opts: &Options) -> (Vec<Pose>, Vec<Candidate>) {
    let mut x: Vec<Pose> = p.obs.clone();
    let mut chosen: Vec<Candidate> = Vec::new();
    let order: Vec<usize> = (0..p.n()).filter(|&i| p.var[i].is_some()).collect();
    let mut placed: Vec<usize> = (0..p.n()).filter(|&i| p.var[i].is_none()).collect();
    for &k in &order {
        let wk = WorldFeatures::new(p.type_of(k), &x[k]);
        let nk = PartNoise::observed(p.sigma_t[k], p.sigma_r[k].to_degrees());
        let mut mine = Vec::new();
        for &j in &placed {
            let wj = WorldFeatures::new(p.type_of(j), &x[j]);
            let nj = PartNoise::fixed();
            for kind in [RelationKind::Coplanar, RelationKind::Colinear] {
                for fk in 0..wk.count(kind) {
                    for fj in 0..wj.count(kind) {
                        let (a, b, pair) = if j < k {
                            (
                                j,
                                k,
                                FeaturePair {
                                    kind,
                                    fa: fj,
                                    fb: fk,
                                },
                            )
                        } else {
                            (
                                k,
                                j,
                                FeaturePair {
                                    kind,
                                    fa: fk,
                                    fb: fj,
                                },
                            )
                        };
                        let (wa, na, wb, nb) = if j < k {
                            (&wj, &nj, &wk, &nk)
                        } else {
                            (&wk, &nk, &wj, &nj)
                        };
                        let e = pair_errors(wa, wb, pair);
                        if e.mahalanobis2(wa, na, wb, nb, kind)
                            < tau(opts, kind) + 2.0 * opts.prior_log_odds
                        {
                            mine.push(Candidate { a, b, pair });
                        }
                    }
                }
            }
        }
        // Fit the new part alone; earlier parts are determined.
        let mut local = p.only_free(k);
        local.obs[k] = x[k];
        let mut xs = x.clone();
        m_step(&local, &mut xs, &mine, opts.sigma_rel, 50);
        x[k] = xs[k];
        chosen.extend(mine);
        placed.push(k);
    }
    (x, chosen)
}
