//! The live view of a running teach station: what the daemon knows now (`LiveState`: the
//! latest settled camera frame with the area of change outlined, the current result, the
//! plan, the controller's progress and its verdict per part) served to a browser on a
//! loopback-only HTTP port (`server`), and written as an operator's sheet into a directory
//! after each update (`sheet`). `Demo` feeds it from an incremental inference of an
//! evaluation task, so the view can be watched without a daemon.
//!
//! Rendering a state (`Snapshot::next`), the plan's steps in words (`steps`) and the
//! verdicts from a sim report (`verdict`) are pure; the server and the writer are the edges.

mod demo;
mod server;
mod sheet;
mod steps;
mod verdict;

pub use demo::Demo;
pub use server::{bind, serve, serve_snapshots, spawn_renderer, LiveError, OnSnapshot};
pub use sheet::{sheet, write_picture, write_snapshot, FRAME_FILE, PICTURE_FILE};
pub use steps::plan_steps;
pub use verdict::{verdicts, PLACE_TOLERANCE_DEG, PLACE_TOLERANCE_MM};

use super::{render_svg, svg, Named};
use crate::catalog::Catalog;
use crate::scene::InferenceResult;
use std::sync::Arc;

/// A camera frame, RGB8, rows top to bottom.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
    /// The area of change (AOC): where the vision front end found this settled frame
    /// different from the settled frame before it, i.e. the part just added. A polygon in
    /// pixels, x right and y down from the image's top-left corner; a box is its four
    /// corners.
    pub aoc: Option<Vec<[f64; 2]>>,
    /// What the front end made of the change, one line (type and confidence, size).
    pub note: String,
}

/// One part's outcome on the controller, as far as the daemon can tell.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    pub part: String,
    /// Placed where the refined result has it, within the tolerance.
    pub ok: bool,
    pub detail: String,
}

/// Everything the live view shows. The daemon keeps one in a `tokio::sync::watch` channel
/// and changes it in place after each event; the view renders the newest.
#[derive(Debug, Clone, Default)]
pub struct LiveState {
    /// One line on the station: demonstration, phase, parts, relations.
    pub status: String,
    /// The latest settled frame, if the camera has produced one. Shared, never copied:
    /// states are cloned per update, frames once per settled change.
    pub frame: Option<Arc<Frame>>,
    /// The current inference result (parts and relations), once there is one.
    pub result: Option<InferenceResult>,
    /// The plan, as human-readable steps, once there is one.
    pub plan: Option<Vec<String>>,
    /// Why there is no plan, when planning failed.
    pub plan_error: Option<String>,
    /// The plan (or its error) is a preview of the parts so far, made while the
    /// demonstration goes on; not what was sent.
    pub plan_preview: bool,
    /// The controller's progress, oldest first.
    pub progress: Vec<String>,
    /// Per part, after a run the controller reported on.
    pub verdicts: Vec<Verdict>,
    /// The catalogue the result's types are in, where it is not the renderer's own (the
    /// daemon's new demonstration after a reload).
    pub catalog: Option<Arc<Catalog>>,
}

/// A state rendered for serving: built once per update, read by every request.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// Counts updates from 1, so a page can tell whether it is behind.
    pub version: u64,
    pub status: String,
    /// The report picture (SVG), or why it could not be drawn.
    pub picture: Result<String, String>,
    /// The frame this snapshot shows (to tell a new frame from the same one).
    pub frame: Option<Arc<Frame>>,
    /// The frame as PNG, shared with the snapshots before as long as the frame is the same.
    pub frame_png: Option<Arc<Vec<u8>>>,
    /// The version at which the frame last changed (`/frame.png?v=` names it, so a page
    /// fetches the PNG again only when it is new).
    pub frame_version: u64,
    /// The frame with its AOC outlined, as SVG referring to `/frame.png` (or, for a frame
    /// that cannot be encoded, an HTML note saying why).
    pub frame_svg: Option<String>,
    pub plan: Option<Vec<String>>,
    pub plan_error: Option<String>,
    pub plan_preview: bool,
    pub progress: Vec<String>,
    pub verdicts: Vec<Verdict>,
    /// Part ids of the current result, in order.
    pub parts: Vec<String>,
}

/// The report picture of a state: its result, or an empty assembly before there is one.
pub fn picture(catalog: &Catalog, state: &LiveState) -> Result<String, String> {
    let empty = empty_result();
    let result = state.result.as_ref().unwrap_or(&empty);
    render_svg(
        catalog,
        Named {
            file: "live state",
            result,
        },
        None,
    )
    .map_err(|e| e.to_string())
}

fn empty_result() -> InferenceResult {
    InferenceResult {
        method: "none".into(),
        parts: vec![],
        relations: vec![],
        max_relation_residual: 0.0,
        converged: true,
        warnings: vec![],
        iterations: 0,
        time_ms: 0.0,
    }
}

impl Snapshot {
    /// Renders `state` on its own.
    pub fn of(catalog: &Catalog, state: &LiveState, version: u64) -> Snapshot {
        Snapshot::next(catalog, state, version, None)
    }

    /// Renders `state` after `prev`: a frame `prev` showed already is not encoded again.
    pub fn next(
        catalog: &Catalog,
        state: &LiveState,
        version: u64,
        prev: Option<&Snapshot>,
    ) -> Snapshot {
        let same = |p: &&Snapshot| match (&p.frame, &state.frame) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            _ => false,
        };
        let (frame_png, frame_version, frame_svg) = match (&state.frame, prev.filter(same)) {
            (None, _) => (None, version, None),
            (Some(_), Some(p)) => (p.frame_png.clone(), p.frame_version, p.frame_svg.clone()),
            (Some(f), None) => match super::raster::rgb8_to_png(f.width, f.height, &f.rgb) {
                Ok(png) => (
                    Some(Arc::new(png)),
                    version,
                    Some(frame_svg(f, &format!("/frame.png?v={version}"))),
                ),
                // A malformed frame is the producer's bug; say so where the frame would be.
                Err(e) => (
                    None,
                    version,
                    Some(format!(
                        "<div class=\"error\">camera frame: {}</div>",
                        svg::esc(&e.to_string())
                    )),
                ),
            },
        };
        Snapshot {
            version,
            status: state.status.clone(),
            picture: picture(state.catalog.as_deref().unwrap_or(catalog), state),
            frame: state.frame.clone(),
            frame_png,
            frame_version,
            frame_svg,
            plan: state.plan.clone(),
            plan_error: state.plan_error.clone(),
            plan_preview: state.plan_preview,
            progress: state.progress.clone(),
            verdicts: state.verdicts.clone(),
            parts: state
                .result
                .iter()
                .flat_map(|r| r.parts.iter().map(|p| p.id.clone()))
                .collect(),
        }
    }

    /// One line under the frame: what the camera saw.
    pub fn frame_note(&self) -> Option<&str> {
        self.frame.as_deref().map(|f| f.note.as_str())
    }

    /// What `/view.json` returns and the page draws.
    pub fn view_json(&self) -> String {
        serde_json::json!({
            "version": self.version,
            "status": self.status,
            "picture": match &self.picture { Ok(s) => s.clone(), Err(_) => String::new() },
            "error": self.picture.as_ref().err(),
            "frame": self.frame_svg,
            "frame_note": self.frame_note(),
            "plan": self.plan,
            "plan_error": self.plan_error,
            "plan_preview": self.plan_preview,
            "progress": self.progress,
            "verdicts": self.verdicts.iter().map(|v| serde_json::json!({
                "part": v.part, "ok": v.ok, "detail": v.detail,
            })).collect::<Vec<_>>(),
            "parts": self.parts,
        })
        .to_string()
    }
}

/// The frame as SVG: the image at `href`, the AOC outlined over it.
pub(crate) fn frame_svg(f: &Frame, href: &str) -> String {
    let (w, h) = (f.width as f64, f.height as f64);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" viewBox=\"0 0 {w} {h}\" width=\"100%\"><image href=\"{}\" x=\"0\" y=\"0\" width=\"{w}\" height=\"{h}\"/>",
        svg::esc(href),
        w = svg::num(w),
        h = svg::num(h)
    );
    if let Some(aoc) = &f.aoc {
        s.push_str(&aoc_polygon(aoc, w.max(h)));
    }
    s.push_str("</svg>");
    s
}

fn aoc_polygon(aoc: &[[f64; 2]], size: f64) -> String {
    format!(
        "<polygon class=\"aoc\" points=\"{}\" fill=\"none\" stroke=\"#00d000\" stroke-width=\"{}\"/>",
        svg::points(aoc),
        svg::num((size / 200.0).max(1.0))
    )
}
