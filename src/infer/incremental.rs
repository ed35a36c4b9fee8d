//! The assembly graph kept up to date as a demonstration goes on: each new part enters a
//! solved graph, warm-started — its candidates join, its relations are decided against the
//! parts already there, and CEM rounds (free to revise earlier relations) settle the whole —
//! so the current relations are known after every part. The refinement runs on demand.

use super::cem::{admit, settle, CemOutcome};
use super::gain::observation_noise;
use super::{Options, Outcome, Prior, Problem};
use crate::catalog::Catalog;
use crate::graph::{BuildContext, Candidate, CompatCache};
use crate::scene::{Scene, ScenePart};
use std::ops::Deref;

/// Generic over how the catalogue is held: a borrow for a one-off run, an `Arc` for the
/// daemon, whose graph outlives any one borrow.
pub struct Incremental<C: Deref<Target = Catalog>> {
    catalog: C,
    scene: Scene,
    prior: Prior,
    opts: Options,
    cache: CompatCache,
    state: CemOutcome,
}

impl<C: Deref<Target = Catalog>> Incremental<C> {
    /// Solve `scene` (its fixed parts and any parts already placed) from scratch.
    pub fn new(catalog: C, scene: Scene, prior: Prior, opts: Options) -> Self {
        let mut cache = CompatCache::new();
        let state = {
            let p = Problem::new(&catalog, &scene);
            super::cem::run(&p, &opts, prior, &mut cache)
        };
        Incremental {
            catalog,
            scene,
            prior,
            opts,
            cache,
            state,
        }
    }

    /// Add one part, as observed, and update the graph.
    pub fn add(&mut self, part: ScenePart) {
        self.scene.parts.push(part);
        let k = self.scene.parts.len() - 1;
        let p = Problem::new(&self.catalog, &self.scene);
        self.state.poses.push(p.obs[k]);
        let noise = observation_noise(&p);
        let ctx = BuildContext {
            catalog: &self.catalog,
            scene: &self.scene,
            poses: &self.state.poses,
            noise: &noise,
            gate_k: self.opts.gate_k,
        };
        self.state.graph.extend(&ctx, k, &mut self.cache);
        let n = self.state.graph.candidates.len();
        self.state.on.resize(n, false);
        self.state.banned.resize(n, false);
        self.state.pinned.resize(n, false);
        let active = vec![true; p.n()];
        admit(&p, &mut self.state, &active, k, self.prior, &self.opts);
        settle(&p, &mut self.state, self.prior, &self.opts);
        super::rejudge::rejudge(&p, &mut self.state, self.prior, &self.opts, Some(k));
    }

    /// The relations CEM currently holds to be true.
    pub fn relations(&self) -> Vec<Candidate> {
        self.state
            .graph
            .candidates
            .iter()
            .zip(&self.state.on)
            .filter(|(_, &o)| o)
            .map(|(c, _)| *c)
            .collect()
    }

    /// The current relations in the result's terms (part ids, feature names).
    pub fn relation_records(&self) -> Vec<crate::scene::RelationRecord> {
        let p = Problem::new(&self.catalog, &self.scene);
        self.relations()
            .iter()
            .map(|c| super::record(&p, c))
            .collect()
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Refine the current state into a result (eq. 10 and the exact relations).
    pub fn outcome(&self) -> Outcome {
        let p = Problem::new(&self.catalog, &self.scene);
        super::solids::finish_separated(&p, &self.state, self.prior, &self.opts)
    }

    /// The refined state as a result file's content (formats.md §3), method `ag`.
    pub fn result(&self) -> crate::scene::InferenceResult {
        let start = std::time::Instant::now();
        let p = Problem::new(&self.catalog, &self.scene);
        let out = super::solids::finish_separated(&p, &self.state, self.prior, &self.opts);
        let time_ms = start.elapsed().as_secs_f64() * 1e3;
        super::to_result(&p, super::Method::Ag(self.prior), &out, time_ms)
    }
}
