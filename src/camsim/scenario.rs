//! The camsim scenario file (docs/camsim.md): camera model, catalogue, fixed parts, the
//! parts to add with their true poses in order, timing, sensor noise and lighting.

use crate::catalog::Catalog;
use crate::frames::camera::PoseDef;
use crate::frames::CameraModel;
use crate::geometry::Pose;
use serde::Deserialize;
use std::path::{Path, PathBuf};

pub const SCENARIO_FORMAT: &str = "teachcell.camsim/1";

/// One problem with a scenario: `{file}:{line}: {path}: {message}`, as the configuration's.
pub type ScenarioError = crate::tomldoc::ReadError;

/// Durations of one placement, milliseconds of scenario time.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
pub struct Timing {
    /// Still scene before the first hand comes in.
    #[serde(default = "d_lead_in")]
    pub lead_in_ms: f64,
    /// The hand carries the part in from outside the view.
    #[serde(default = "d_approach")]
    pub approach_ms: f64,
    /// The part has been put down; the hand lingers (with a slight tremor).
    #[serde(default = "d_dwell")]
    pub dwell_ms: f64,
    /// The hand leaves the view.
    #[serde(default = "d_retreat")]
    pub retreat_ms: f64,
    /// Nothing moves before the next placement.
    #[serde(default = "d_still")]
    pub still_ms: f64,
}
fn d_lead_in() -> f64 {
    800.0
}
fn d_approach() -> f64 {
    900.0
}
fn d_dwell() -> f64 {
    300.0
}
fn d_retreat() -> f64 {
    700.0
}
fn d_still() -> f64 {
    1200.0
}
impl Default for Timing {
    fn default() -> Self {
        Timing {
            lead_in_ms: d_lead_in(),
            approach_ms: d_approach(),
            dwell_ms: d_dwell(),
            retreat_ms: d_retreat(),
            still_ms: d_still(),
        }
    }
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
pub struct Noise {
    /// Standard deviation of the additive colour noise, in 0..255 levels.
    #[serde(default = "d_rgb_sigma")]
    pub rgb_sigma: f64,
    /// Standard deviation of the depth noise, mm (before rounding to whole mm).
    #[serde(default = "d_depth_sigma")]
    pub depth_sigma_mm: f64,
    /// Share of the pixels at a depth edge (a neighbour over `EDGE_MM` nearer or farther)
    /// that read a depth between the two surfaces, as a time-of-flight camera's mixed
    /// returns do ("flying pixels").
    #[serde(default)]
    pub depth_flying: f64,
    /// Share of the pixels at a depth edge that read no depth at all, as a stereo camera's
    /// do where one eye is occluded.
    #[serde(default)]
    pub depth_dropout: f64,
    #[serde(default)]
    pub seed: u64,
}

/// A pixel is at a depth edge when a neighbour's surface is this much nearer or farther, mm.
pub const EDGE_MM: f64 = 5.0;
fn d_rgb_sigma() -> f64 {
    2.0
}
fn d_depth_sigma() -> f64 {
    1.0
}
impl Default for Noise {
    fn default() -> Self {
        Noise {
            rgb_sigma: d_rgb_sigma(),
            depth_sigma_mm: d_depth_sigma(),
            depth_flying: 0.0,
            depth_dropout: 0.0,
            seed: 0,
        }
    }
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
pub struct Lighting {
    /// Direction towards the light, world axes (normalised on use).
    #[serde(default = "d_light_dir")]
    pub light_dir: [f64; 3],
    /// Share of ambient light, 0..1.
    #[serde(default = "d_ambient")]
    pub ambient: f64,
    /// Slow global gain drift: 1 + amplitude · sin(2π t / period).
    #[serde(default = "d_gain_amp")]
    pub gain_amplitude: f64,
    #[serde(default = "d_gain_period")]
    pub gain_period_s: f64,
    /// Frame-to-frame gain flicker (standard deviation, relative).
    #[serde(default = "d_flicker")]
    pub flicker: f64,
}
fn d_light_dir() -> [f64; 3] {
    [0.3, -0.25, 1.0]
}
fn d_ambient() -> f64 {
    0.35
}
fn d_gain_amp() -> f64 {
    0.06
}
fn d_gain_period() -> f64 {
    9.0
}
fn d_flicker() -> f64 {
    0.004
}
impl Default for Lighting {
    fn default() -> Self {
        Lighting {
            light_dir: d_light_dir(),
            ambient: d_ambient(),
            gain_amplitude: d_gain_amp(),
            gain_period_s: d_gain_period(),
            flicker: d_flicker(),
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
struct PartRaw {
    id: String,
    #[serde(rename = "type")]
    type_name: String,
    pose: PoseDef,
}

#[derive(Debug, Clone, Deserialize)]
struct ScenarioRaw {
    format: String,
    catalog: String,
    #[serde(default = "d_fps")]
    fps: f64,
    #[serde(default)]
    depth: bool,
    #[serde(default = "d_table_z")]
    table_z: f64,
    #[serde(default = "d_table_color")]
    table_color: [u8; 3],
    camera: CameraModel,
    #[serde(default)]
    timing: Timing,
    #[serde(default)]
    noise: Noise,
    #[serde(default)]
    lighting: Lighting,
    #[serde(default)]
    fixed: Vec<PartRaw>,
    #[serde(default)]
    part: Vec<PartRaw>,
}
fn d_fps() -> f64 {
    30.0
}
fn d_table_z() -> f64 {
    -10.0
}
fn d_table_color() -> [u8; 3] {
    [70, 72, 78]
}

/// A part of the scenario: its type (index into the catalogue) and true pose.
#[derive(Debug, Clone)]
pub struct ScenarioPart {
    pub id: String,
    pub type_index: usize,
    pub world_from_part: Pose,
}

#[derive(Debug, Clone)]
pub struct Scenario {
    /// Where the catalogue was read from (resolved against the scenario's folder).
    pub catalog_path: PathBuf,
    pub catalog: Catalog,
    pub fps: f64,
    pub depth: bool,
    /// Height of the table plane under everything, mm.
    pub table_z: f64,
    pub table_color: [u8; 3],
    pub camera: CameraModel,
    pub timing: Timing,
    pub noise: Noise,
    pub lighting: Lighting,
    /// In the view from the start (base plate, fixtures).
    pub fixed: Vec<ScenarioPart>,
    /// Added one by one, in this order.
    pub parts: Vec<ScenarioPart>,
    /// Keys of the file no field takes (ignored, as this page's readers do), for the
    /// caller to warn of.
    pub unread: Vec<ScenarioError>,
}

impl Scenario {
    /// Reads a scenario file and the catalogue it names.
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError {
            file: file.clone(),
            path: String::new(),
            line: None,
            message: format!("cannot read: {e}"),
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        Self::parse(&text, &file, base, None)
    }

    /// Parses scenario text; the catalogue path is resolved against `base`, unless a
    /// catalogue is given (then the file's `catalog` is only recorded).
    pub fn parse(
        text: &str,
        file: &str,
        base: &Path,
        catalog: Option<Catalog>,
    ) -> Result<Scenario, ScenarioError> {
        let fail = |path: &str, message: String| ScenarioError {
            file: file.to_string(),
            path: path.to_string(),
            line: crate::tomldoc::line_of_path(text, path),
            message,
        };
        let (raw, unread): (ScenarioRaw, _) = crate::tomldoc::from_str_noting(text, file)?;
        if raw.format != SCENARIO_FORMAT {
            return Err(fail(
                "format",
                format!("expected \"{SCENARIO_FORMAT}\", got \"{}\"", raw.format),
            ));
        }
        if !(raw.fps.is_finite() && raw.fps > 0.0 && raw.fps <= 1000.0) {
            return Err(fail(
                "fps",
                format!("must be in (0, 1000], got {}", raw.fps),
            ));
        }
        let t = &raw.timing;
        for (name, v) in [
            ("timing.lead_in_ms", t.lead_in_ms),
            ("timing.approach_ms", t.approach_ms),
            ("timing.dwell_ms", t.dwell_ms),
            ("timing.retreat_ms", t.retreat_ms),
            ("timing.still_ms", t.still_ms),
            ("noise.rgb_sigma", raw.noise.rgb_sigma),
            ("noise.depth_sigma_mm", raw.noise.depth_sigma_mm),
            ("lighting.ambient", raw.lighting.ambient),
            ("lighting.gain_period_s", raw.lighting.gain_period_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(fail(name, format!("must be a number >= 0, got {v}")));
            }
        }
        let (fly, drop) = (raw.noise.depth_flying, raw.noise.depth_dropout);
        for (name, v) in [("noise.depth_flying", fly), ("noise.depth_dropout", drop)] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(fail(name, format!("must be in [0, 1], got {v}")));
            }
        }
        if fly + drop > 1.0 {
            return Err(fail(
                "noise.depth_dropout",
                format!("with noise.depth_flying must be at most 1, got {fly} + {drop}"),
            ));
        }
        if raw.lighting.light_dir.iter().all(|v| *v == 0.0) {
            return Err(fail("lighting.light_dir", "must not be zero".into()));
        }
        let catalog_path = base.join(&raw.catalog);
        let catalog = match catalog {
            Some(c) => c,
            None => {
                let ctext = std::fs::read_to_string(&catalog_path).map_err(|e| {
                    fail(
                        "catalog",
                        format!("cannot read {}: {e}", catalog_path.display()),
                    )
                })?;
                crate::catalog::parse_catalog(&ctext, &catalog_path.display().to_string())
                    .map_err(|e| fail("catalog", e.to_string()))?
            }
        };
        let convert = |list: &[PartRaw], key: &str| -> Result<Vec<ScenarioPart>, ScenarioError> {
            list.iter()
                .enumerate()
                .map(|(i, p)| {
                    let type_index = catalog.type_index(&p.type_name).ok_or_else(|| {
                        fail(
                            &format!("{key}[{i}].type"),
                            format!("no part type `{}` in the catalogue", p.type_name),
                        )
                    })?;
                    // to_pose's message opens with the field it is about ("q has norm ...").
                    let world_from_part = p.pose.to_pose().map_err(|e| {
                        let (field, message) = e.split_once(' ').unwrap_or(("", &e));
                        fail(&format!("{key}[{i}].pose.{field}"), message.to_string())
                    })?;
                    Ok(ScenarioPart {
                        id: p.id.clone(),
                        type_index,
                        world_from_part,
                    })
                })
                .collect()
        };
        let fixed = convert(&raw.fixed, "fixed")?;
        let parts = convert(&raw.part, "part")?;
        Ok(Scenario {
            catalog_path,
            catalog,
            fps: raw.fps,
            depth: raw.depth,
            table_z: raw.table_z,
            table_color: raw.table_color,
            camera: raw.camera,
            timing: raw.timing,
            noise: raw.noise,
            lighting: raw.lighting,
            fixed,
            parts,
            unread,
        })
    }
}
