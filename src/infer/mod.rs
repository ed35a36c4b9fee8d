//! Inference: from a scene (observed poses) to a result (refined poses and the relations
//! that hold). AG runs CEM (`cem`) and then the constrained refinement (`refine`),
//! dropping relations that cannot hold together until the rest is exact; RDV (`rdv`) and
//! the independent-prior ablation share every piece they can.

#[doc(hidden)]
pub mod cem;
mod classes;
#[doc(hidden)]
pub mod classify;
pub mod gain;
mod incremental;
mod mstep;
mod problem;
mod rdv;
mod refine;
mod rejudge;
mod repair;
mod revise;
mod solids;
mod sparse;
mod spd;

pub use incremental::Incremental;

pub use classes::{exact_relations, spanning};
pub use classify::Prior;
pub use problem::Problem;
pub use refine::{refine, Refined, EXACT_MM};
pub use solids::{sinking, unsupported, Sink};

use crate::catalog::Catalog;
use crate::graph::{Candidate, CompatCache};
use crate::scene::{FeatureRef, InferenceResult, RelationKind, RelationRecord, ResultPart, Scene};
use std::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Assembly graph with the relation graph's contradictions (clique or exact pair prior).
    Ag(Prior),
    /// Relations as deterministic variables.
    Rdv,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Ag(Prior::Independent) => "independent",
            Method::Ag(Prior::Cliques) => "ag-cliques",
            Method::Ag(Prior::ExactPair) => "ag",
            Method::Rdv => "rdv",
        }
    }
}

/// Tuning of the inference; `Default` is what the CLI and the evaluation use.
#[derive(Debug, Clone)]
pub struct Options {
    /// Candidate gate, in predicted standard deviations of angle and offset.
    pub gate_k: f64,
    /// Classification thresholds: χ² quantiles for 3 (coplanar) and 4 (colinear) dof.
    pub tau_coplanar: f64,
    pub tau_colinear: f64,
    /// log p(s=1)/p(s=0) of a candidate.
    pub prior_log_odds: f64,
    /// Weigh a candidate that passes the paper's τ test by a likelihood ratio for its
    /// offset against offsets spread over the scene, its angle by the χ² quantile
    /// `tau_angle` (2 dof), instead of by how far within τ it is (`gain::gain_of`); not in
    /// the paper, so the paper's AG is this set to false.
    pub offset_spread: bool,
    pub tau_angle: f64,
    /// Standard deviation of a chosen relation's sample residual in the M-step, mm.
    pub sigma_rel: f64,
    pub max_cem_iterations: usize,
    pub max_sqp_iterations: usize,
    /// After the M-step, a chosen relation with a residual above this (mm) is not being
    /// satisfied: the chosen set contradicts itself somewhere.
    pub inconsistent_mm: f64,
    /// Leave off candidates that would make solids interpenetrate (`graph::contact`); not
    /// in the paper, so the paper's AG is this set to false.
    pub contact_prior: bool,
    /// Let a new part's relation that its partner's relations rule out reopen the
    /// partner's relations (`revise`). Off: measured and left out (docs/results.md).
    pub revise: bool,
    /// Check AG's refined answer for solids sinking into each other and search for one
    /// where they do not (`solids`); not in the paper.
    pub solids: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            gate_k: 5.0,
            // χ² quantiles at 1 − 1e-3.
            tau_coplanar: 16.27,
            tau_colinear: 18.47,
            prior_log_odds: 0.0,
            offset_spread: true,
            // χ² quantile at 1 − 1e-3 for 2 dof.
            tau_angle: 13.82,
            sigma_rel: 0.01,
            max_cem_iterations: 30,
            max_sqp_iterations: 30,
            inconsistent_mm: 0.02,
            contact_prior: true,
            revise: false,
            solids: true,
        }
    }
}

/// Everything a method concluded, in the crate's own terms (the result file is made from it).
#[derive(Debug, Clone)]
pub struct Outcome {
    pub poses: Vec<crate::geometry::Pose>,
    pub relations: Vec<Candidate>,
    pub max_relation_residual: f64,
    pub converged: bool,
    pub warnings: Vec<String>,
    pub iterations: usize,
    /// Candidates after the gate (0 for RDV, which gates nothing).
    pub candidates: usize,
}

/// Union of two relation lists without duplicates, sorted.
fn merge(mut a: Vec<Candidate>, b: Vec<Candidate>) -> Vec<Candidate> {
    a.extend(b);
    a.sort();
    a.dedup();
    a
}

pub fn run(p: &Problem, method: Method, opts: &Options, cache: &mut CompatCache) -> Outcome {
    match method {
        Method::Ag(prior) => run_ag(p, prior, opts, cache),
        Method::Rdv => run_rdv(p, opts),
    }
}

fn run_ag(p: &Problem, prior: Prior, opts: &Options, cache: &mut CompatCache) -> Outcome {
    let mut cem = cem::run(p, opts, prior, cache);
    rejudge::rejudge(p, &mut cem, prior, opts, None);
    solids::finish_separated(p, &cem, prior, opts)
}

/// AG's refinement of a CEM state: eq. 10 with the chosen relations, dropping the one left
/// worst while the set cannot hold together, then every relation that holds exactly.
fn finish_ag(p: &Problem, cem: &cem::CemOutcome, opts: &Options) -> Outcome {
    let mut warnings = Vec::new();
    if !cem.settled {
        warnings.push(format!(
            "classification still changing after {} CEM rounds",
            cem.iterations
        ));
    }
    let mut chosen: Vec<Candidate> = cem
        .graph
        .candidates
        .iter()
        .zip(&cem.on)
        .filter(|(_, &o)| o)
        .map(|(c, _)| *c)
        .collect();
    // Drop relations until the rest can hold together exactly.
    let mut cons = spanning(p, &chosen);
    loop {
        let r = refine(p, &cem.poses, &cons, opts.max_sqp_iterations);
        if r.converged || chosen.is_empty() {
            let exact = exact_relations(p, &r.poses);
            let max = exact
                .iter()
                .map(|c| p.relation_residual(c, &r.poses))
                .fold(0.0, f64::max);
            if !r.converged {
                // Not max_relation_residual: the relations reported are those that hold
                // exactly, the residual quoted is of the constraints that would not.
                warnings.push(format!(
                    "refinement did not converge (its constraints' residual {:.3e} mm; the \
                     relations listed are those that hold exactly at its poses)",
                    r.max_residual
                ));
            }
            return Outcome {
                poses: r.poses,
                relations: exact,
                max_relation_residual: max,
                converged: r.converged && cem.settled,
                warnings,
                iterations: cem.iterations,
                candidates: cem.graph.candidates.len(),
            };
        }
        // A relation the rest of its class implies leaves the constraints as they were:
        // keep dropping until they change, or the same refinement would only run again.
        let before = cons.clone();
        while cons == before && !chosen.is_empty() {
            let worst = chosen
                .iter()
                .enumerate()
                .map(|(i, c)| (i, p.relation_residual(c, &r.poses)))
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(i, _)| i)
                .expect("chosen is not empty");
            let dropped = chosen.remove(worst);
            warnings.push(format!(
                "dropped {} {}:{} – {}:{}: it cannot hold together with the other relations",
                dropped.kind().as_str(),
                p.scene.parts[dropped.a].id,
                feature_name(p, dropped.a, dropped.kind(), dropped.pair.fa),
                p.scene.parts[dropped.b].id,
                feature_name(p, dropped.b, dropped.kind(), dropped.pair.fb),
            ));
            cons = spanning(p, &chosen);
        }
    }
}

fn run_rdv(p: &Problem, opts: &Options) -> Outcome {
    let (x, chosen) = rdv::decide(p, opts);
    let cons = spanning(p, &chosen);
    let r = refine(p, &x, &cons, opts.max_sqp_iterations);
    let exact = exact_relations(p, &r.poses);
    let relations = merge(chosen, exact);
    let max = relations
        .iter()
        .map(|c| p.relation_residual(c, &r.poses))
        .fold(0.0, f64::max);
    let mut warnings = Vec::new();
    if !r.converged {
        // The figure the result reports (max_relation_residual), not the refinement's own
        // over its spanning subset, so that the two never disagree.
        warnings.push(format!(
            "RDV's relations cannot all hold together: refinement diverged (largest relation \
             residual {max:.3e} mm)"
        ));
    }
    Outcome {
        poses: r.poses,
        relations,
        max_relation_residual: max,
        converged: r.converged,
        warnings,
        iterations: 1,
        candidates: 0,
    }
}

fn feature_name(p: &Problem, part: usize, kind: RelationKind, f: usize) -> String {
    let t = p.type_of(part);
    match kind {
        RelationKind::Coplanar => t.planes[f].name.clone(),
        RelationKind::Colinear => t.axes[f].name.clone(),
    }
}

/// A candidate in the result's terms: part ids and feature names.
pub fn record(p: &Problem, c: &Candidate) -> RelationRecord {
    RelationRecord {
        kind: c.kind(),
        a: FeatureRef {
            part: p.scene.parts[c.a].id.clone(),
            feature: feature_name(p, c.a, c.kind(), c.pair.fa),
        },
        b: FeatureRef {
            part: p.scene.parts[c.b].id.clone(),
            feature: feature_name(p, c.b, c.kind(), c.pair.fb),
        },
    }
}

/// Infer a scene with one method and express the outcome as a result (formats.md §3).
pub fn infer(
    catalog: &Catalog,
    scene: &Scene,
    method: Method,
    opts: &Options,
    cache: &mut CompatCache,
) -> InferenceResult {
    let start = Instant::now();
    let p = Problem::new(catalog, scene);
    let out = run(&p, method, opts, cache);
    let time_ms = start.elapsed().as_secs_f64() * 1e3;
    to_result(&p, method, &out, time_ms)
}

pub fn to_result(p: &Problem, method: Method, out: &Outcome, time_ms: f64) -> InferenceResult {
    let parts = p
        .scene
        .parts
        .iter()
        .zip(&out.poses)
        .map(|(sp, x)| ResultPart {
            id: sp.id.clone(),
            type_name: sp.type_name.clone(),
            fixed: sp.fixed,
            world_from_part: *x,
        })
        .collect();
    let relations = out.relations.iter().map(|c| record(p, c)).collect();
    InferenceResult {
        method: method.name().into(),
        parts,
        relations,
        max_relation_residual: out.max_relation_residual,
        converged: out.converged,
        warnings: out.warnings.clone(),
        iterations: out.iterations,
        time_ms,
    }
}
