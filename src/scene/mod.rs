//! Scenes (formats.md §2: one demonstration as observed) and results (§3: what inference
//! concluded), with their JSON readers and writers.

mod check;
mod json;

pub use check::check_result;
pub use json::{
    parse_result, parse_scene, parse_scene_noting, write_result, write_scene, SceneError,
};

pub use crate::geometry::RelationKind;
use nalgebra::Isometry3;

/// Default observation standard deviations when a scene leaves them out.
pub const DEFAULT_SIGMA_T_MM: f64 = 2.0;
pub const DEFAULT_SIGMA_R_DEG: f64 = 2.0;

#[derive(Debug, Clone)]
pub struct Scene {
    /// Fixed parts first by convention, then the others in demonstration order.
    pub parts: Vec<ScenePart>,
}

#[derive(Debug, Clone)]
pub struct ScenePart {
    pub id: String,
    /// Name of the part type, as in the catalogue.
    pub type_name: String,
    /// Index of the type in the catalogue the scene was read against.
    pub type_index: usize,
    pub fixed: bool,
    /// `world_from_part`: the exact pose of a fixed part, the observed pose otherwise.
    pub world_from_part: Isometry3<f64>,
    /// Per-axis standard deviation of the observed translation, mm.
    pub sigma_t: f64,
    /// Per-axis standard deviation of the observed rotation, degrees.
    pub sigma_r_deg: f64,
    /// Ground truth carried by evaluation files; inference never reads it.
    pub truth: Option<Isometry3<f64>>,
}

/// One end of a relation in a result: a named feature on a part, by id.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FeatureRef {
    pub part: String,
    pub feature: String,
}

#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RelationRecord {
    pub kind: RelationKind,
    pub a: FeatureRef,
    pub b: FeatureRef,
}

/// `coplanar plate.top ~ cube1.bottom`: how the daemon's status, the planner's reasons and
/// the demo's summary name a relation.
impl std::fmt::Display for RelationRecord {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} {}.{} ~ {}.{}",
            self.kind.as_str(),
            self.a.part,
            self.a.feature,
            self.b.part,
            self.b.feature
        )
    }
}

#[derive(Debug, Clone)]
pub struct ResultPart {
    pub id: String,
    pub type_name: String,
    pub fixed: bool,
    pub world_from_part: Isometry3<f64>,
}

/// What inference concluded about one scene.
#[derive(Debug, Clone)]
pub struct InferenceResult {
    pub method: String,
    pub parts: Vec<ResultPart>,
    pub relations: Vec<RelationRecord>,
    pub max_relation_residual: f64,
    pub converged: bool,
    pub warnings: Vec<String>,
    pub iterations: usize,
    pub time_ms: f64,
}
