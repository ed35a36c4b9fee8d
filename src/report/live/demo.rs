//! A demonstration replayed for the live view: an evaluation task's scene, observed with
//! noise, whose parts enter an incremental AG inference one at a time. Each `step` adds one
//! part and returns the state the daemon would publish; the caller decides the pace (a
//! timer in `teachcell report serve`, the test's own steps in the browser test).

use super::LiveState;
use crate::catalog::Catalog;
use crate::infer::{to_result, Incremental, Method, Options, Prior, Problem};
use crate::scene::{Scene, ScenePart};
use std::time::Instant;

pub struct Demo<'c> {
    catalog: &'c Catalog,
    inc: Incremental<&'c Catalog>,
    /// Non-fixed parts still to come, in demonstration order (reversed, next at the end).
    to_come: Vec<ScenePart>,
    progress: Vec<String>,
    total: usize,
}

impl<'c> Demo<'c> {
    /// Starts from `scene`'s fixed parts; its other parts come one per `step`.
    pub fn new(catalog: &'c Catalog, scene: &Scene) -> Demo<'c> {
        let (fixed, mut to_come): (Vec<ScenePart>, Vec<ScenePart>) =
            scene.parts.iter().cloned().partition(|p| p.fixed);
        to_come.reverse();
        let total = to_come.len();
        let inc = Incremental::new(
            catalog,
            Scene { parts: fixed },
            Prior::ExactPair,
            Options::default(),
        );
        Demo {
            catalog,
            inc,
            to_come,
            progress: vec!["demonstration started".into()],
            total,
        }
    }

    /// Parts still to be added.
    pub fn remaining(&self) -> usize {
        self.to_come.len()
    }

    /// The state now: the refined result of the parts so far.
    pub fn state(&self) -> LiveState {
        let start = Instant::now();
        let p = Problem::new(self.catalog, self.inc.scene());
        let outcome = self.inc.outcome();
        let method = Method::Ag(Prior::ExactPair);
        let result = to_result(&p, method, &outcome, start.elapsed().as_secs_f64() * 1e3);
        LiveState {
            status: format!(
                "replayed demonstration: {} parts, {} relations",
                result.parts.iter().filter(|p| !p.fixed).count(),
                result.relations.len()
            ),
            result: Some(result),
            progress: self.progress.clone(),
            ..LiveState::default()
        }
    }

    /// Adds the next part and returns the new state; None when every part is in.
    pub fn step(&mut self) -> Option<LiveState> {
        let part = self.to_come.pop()?;
        let line = format!(
            "part {}/{}: {} ({}) observed",
            self.total - self.to_come.len(),
            self.total,
            part.id,
            part.type_name
        );
        self.inc.add(part);
        let state = self.state();
        let n = state.result.as_ref().map_or(0, |r| r.relations.len());
        self.progress.push(format!("{line}; {n} relations"));
        Some(LiveState {
            progress: self.progress.clone(),
            ..state
        })
    }
}
