//! Classification EM over the assembly graph (§III): alternate the classification step
//! (which relations hold, given the poses) and the M-step (the poses, given the relations)
//! until the classification stops changing.
//!
//! A candidate's gain is ½(τ − d²) + log-odds of its prior, where d² is its squared
//! normalised error (angle and offset against the deviation predicted from the two parts'
//! current pose uncertainty) and τ the χ² quantile of its degrees of freedom: this is
//! log N(e; 0, σ_k) − log θ_k with θ_k placed at that quantile. The pose uncertainty is the
//! observation's, shrunk by the relations currently chosen — except those of the same part
//! pair, so a relation is never judged by the certainty it lent itself.

use super::classify::{classify, Prior};
use super::mstep::m_step;
use super::problem::Problem;
use super::Options;
use crate::geometry::{Pose, RelationKind, Row};
use crate::graph::errors::{pair_errors, PartNoise, WorldFeatures};
use crate::graph::{Candidate, CompatCache, Graph};
use nalgebra::Matrix6;
use std::collections::HashMap;

pub struct CemOutcome {
    pub poses: Vec<Pose>,
    pub graph: Graph,
    pub on: Vec<bool>,
    pub iterations: usize,
    pub settled: bool,
}

pub fn observation_noise(p: &Problem) -> Vec<PartNoise> {
    (0..p.n())
        .map(|i| if p.var[i].is_some() { PartNoise::observed(p.sigma_t[i], p.sigma_r[i].to_degrees()) } else { PartNoise::fixed() })
        .collect()
}

pub fn tau(opts: &Options, kind: RelationKind) -> f64 {
    match kind {
        RelationKind::Coplanar => opts.tau_coplanar,
        RelationKind::Colinear => opts.tau_colinear,
    }
}

fn information(p: &Problem, i: usize) -> Matrix6<f64> {
    let (t, r) = (p.sigma_t[i].powi(-2), p.sigma_r[i].powi(-2));
    Matrix6::from_diagonal(&nalgebra::Vector6::new(t, t, t, r, r, r))
}

/// Gains of every candidate at poses x given the chosen set `on`.
pub fn gains(p: &Problem, graph: &Graph, x: &[Pose], on: &[bool], opts: &Options) -> Vec<f64> {
    let w = 1.0 / opts.sigma_rel.powi(2);
    let mut total: Vec<Matrix6<f64>> = (0..p.n()).map(|i| information(p, i)).collect();
    let mut by_group: HashMap<(usize, usize), Matrix6<f64>> = HashMap::new();
    let mut rows: Vec<Row> = Vec::new();
    for (k, c) in graph.candidates.iter().enumerate() {
        if !on[k] {
            continue;
        }
        rows.clear();
        p.relation_rows(c, x, &mut rows);
        let (mut ia, mut ib) = (Matrix6::zeros(), Matrix6::zeros());
        for r in &rows {
            ia += w * r.ja.transpose() * r.ja;
            ib += w * r.jb.transpose() * r.jb;
        }
        let g = graph.group_of[k];
        total[c.a] += ia;
        total[c.b] += ib;
        *by_group.entry((c.a, g)).or_insert_with(Matrix6::zeros) += ia;
        *by_group.entry((c.b, g)).or_insert_with(Matrix6::zeros) += ib;
    }
    let cov_of = |info: &Matrix6<f64>| info.try_inverse().unwrap_or_else(Matrix6::zeros);
    let base: Vec<PartNoise> =
        (0..p.n()).map(|i| if p.var[i].is_some() { PartNoise { cov: cov_of(&total[i]) } } else { PartNoise::fixed() }).collect();
    let noise_without = |i: usize, g: usize| -> PartNoise {
        if p.var[i].is_none() {
            return PartNoise::fixed();
        }
        match by_group.get(&(i, g)) {
            Some(own) => PartNoise { cov: cov_of(&(total[i] - own)) },
            None => base[i],
        }
    };
    let world: Vec<WorldFeatures> = (0..p.n()).map(|i| WorldFeatures::new(p.type_of(i), &x[i])).collect();
    let mut out = vec![0.0; graph.candidates.len()];
    for (gi, g) in graph.groups.iter().enumerate() {
        let (na, nb) = (noise_without(g.a, gi), noise_without(g.b, gi));
        for &k in &g.members {
            let c: &Candidate = &graph.candidates[k];
            let e = pair_errors(&world[c.a], &world[c.b], c.pair);
            let d2 = e.mahalanobis2(&world[c.a], &na, &world[c.b], &nb, c.kind());
            out[k] = 0.5 * (tau(opts, c.kind()) - d2) + opts.prior_log_odds;
        }
    }
    out
}

pub fn run(p: &Problem, opts: &Options, prior: Prior, cache: &mut CompatCache) -> CemOutcome {
    let noise = observation_noise(p);
    let mut x: Vec<Pose> = p.obs.clone();
    let graph = crate::graph::build(p.catalog, p.scene, &x, &noise, opts.gate_k, cache);
    let mut on = vec![false; graph.candidates.len()];
    let mut iterations = 0;
    let mut settled = false;
    for it in 0..opts.max_cem_iterations {
        iterations += 1;
        let g = gains(p, &graph, &x, &on, opts);
        let next = classify(&graph, &g, prior);
        if it > 0 && next == on {
            settled = true;
            break;
        }
        on = next;
        let chosen: Vec<Candidate> = graph.candidates.iter().zip(&on).filter(|(_, &o)| o).map(|(c, _)| *c).collect();
        m_step(p, &mut x, &chosen, opts.sigma_rel, 30);
    }
    CemOutcome { poses: x, graph, on, iterations, settled }
}
