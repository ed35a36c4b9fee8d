//! The camera thread: waits on the frame services (iceoryx2 WaitSet, no busy polling),
//! hands every frame, borrowed from shared memory, to the vision front end, and passes each
//! part the front end sees added to the main loop. The main loop restarts the front end
//! when the table changes by other means (a new demonstration, an undo, a resume), giving
//! it the parts already there so that heights under a new part are right. When the live
//! view is on, each part (known or not) comes with the settled frame that showed it and its
//! area of change outlined, copied out of the front end once per observation.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc as std_mpsc;
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::mpsc;

use super::journal::ObservedPart;
use crate::catalog::Catalog;
use crate::frames::{CameraModel, FrameCounters, FrameSubscriber};
use crate::geometry::Pose;
use crate::plan::PoseRecord;
use crate::report::live::Frame;
use crate::scene::ScenePart;
use crate::vision::classify::Classifier;
use crate::vision::report::surface_heights;
use crate::vision::{FrontEnd, Observation, VisionConfig};

pub enum CameraEvent {
    /// A recognised part, and the view of it for the live view (when that is on).
    Part(ObservedPart, Option<Arc<Frame>>),
    /// Something was added that the classifier does not know; it does not enter the scene.
    Unknown {
        area_px: usize,
        view: Option<Arc<Frame>>,
    },
    Counters(FrameCounters),
    Failed(String),
}

/// Start the front end afresh with these parts on the table (besides the fixed ones).
pub struct Restart {
    pub placed: Vec<(usize, Pose)>,
}

pub struct CameraSetup {
    pub camera: String,
    pub model: CameraModel,
    pub catalog: Catalog,
    pub classifier: Classifier,
    pub fixed: Vec<ScenePart>,
    pub table_z: f64,
    /// Copy out the settled frame of each observation for the live view.
    pub views: bool,
}

impl CameraSetup {
    fn front_end(&self, placed: &[(usize, Pose)]) -> FrontEnd {
        let mut parts: Vec<(usize, Pose)> = self
            .fixed
            .iter()
            .map(|p| (p.type_index, p.world_from_part))
            .collect();
        parts.extend_from_slice(placed);
        let heights = surface_heights(&self.model, &self.catalog, self.table_z, [0, 0, 0], &parts);
        FrontEnd::new(
            self.model.clone(),
            self.catalog.clone(),
            self.classifier.clone(),
            heights,
            self.fixed.clone(),
            VisionConfig::default(),
        )
    }
}

pub fn spawn(
    setup: CameraSetup,
    placed: Vec<(usize, Pose)>,
    tx: mpsc::Sender<CameraEvent>,
    restarts: std_mpsc::Receiver<Restart>,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<()> {
    std::thread::Builder::new()
        .name("camera".into())
        .spawn(move || {
            let mut sub = match FrameSubscriber::open(&setup.camera) {
                Ok(s) => s,
                Err(e) => {
                    let _ = tx.blocking_send(CameraEvent::Failed(e.to_string()));
                    return;
                }
            };
            let mut fe = setup.front_end(&placed);
            let mut last_report = FrameCounters::default();
            while !stop.load(Ordering::Relaxed) {
                while let Ok(r) = restarts.try_recv() {
                    fe = setup.front_end(&r.placed);
                }
                let mut found = Vec::new();
                let drained = sub.wait_and_drain(Duration::from_millis(5), |view| {
                    if let Some(obs) = fe.feed(view) {
                        // Taken at once: a later settle in the same drain replaces them.
                        let seen = setup.views.then(|| view_of(&fe, &obs, &setup.catalog));
                        found.push((obs, seen.flatten()));
                    }
                });
                if let Err(e) = drained {
                    // A transport fault is not fatal: report it, breathe, go on.
                    let _ = tx.blocking_send(CameraEvent::Failed(e.to_string()));
                    std::thread::sleep(Duration::from_millis(100));
                }
                for (obs, view) in found {
                    let ev = match (obs.type_index, obs.world_from_part) {
                        (Some(t), Some(pose)) => CameraEvent::Part(
                            ObservedPart {
                                id: String::new(),
                                type_name: setup.catalog.types[t].name.clone(),
                                observed: PoseRecord::from_pose(&pose),
                                sigma_t: obs.sigma_t,
                                sigma_r: obs.sigma_r_deg,
                            },
                            view,
                        ),
                        _ => CameraEvent::Unknown {
                            area_px: obs.area_px,
                            view,
                        },
                    };
                    if tx.blocking_send(ev).is_err() {
                        return;
                    }
                }
                let c = sub.counters();
                if c.received != last_report.received && c.received % 30 == 0
                    || c.dropped != last_report.dropped
                {
                    last_report = c;
                    let _ = tx.try_send(CameraEvent::Counters(c));
                }
            }
        })
        .expect("the camera thread starts")
}

/// The settled frame that showed `obs`, its area of change outlined, and a line on what the
/// front end made of it.
fn view_of(fe: &FrontEnd, obs: &Observation, catalog: &Catalog) -> Option<Arc<Frame>> {
    let (width, height) = fe.image_size();
    let rgb = fe.settled_rgb8()?;
    let outline = fe.last_aoc_outline();
    let what = match (obs.type_index, obs.world_from_part) {
        (Some(t), Some(_)) => format!(
            "{} (p {:.2})",
            catalog.types[t].name, obs.recognition.probability
        ),
        (Some(t), None) => format!("{} without a pose: not added", catalog.types[t].name),
        _ => "a part the classifier does not know: not added".to_string(),
    };
    Some(Arc::new(Frame {
        width,
        height,
        rgb,
        aoc: (outline.len() >= 3).then_some(outline),
        note: format!(
            "{what}; area of change {} px, top at {:.1} mm{}",
            obs.area_px,
            obs.h_top,
            if obs.used_depth { " (depth)" } else { "" }
        ),
    }))
}
