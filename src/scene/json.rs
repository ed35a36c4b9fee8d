//! Scene and result JSON (placeholder until the reader lands).
use super::{InferenceResult, Scene};
use crate::catalog::Catalog;

#[derive(Debug, thiserror::Error)]
#[error("{file}: {path}: {message}")]
pub struct SceneError {
    pub file: String,
    pub path: String,
    pub message: String,
}

pub fn parse_scene(_text: &str, file: &str, _catalog: &Catalog) -> Result<Scene, SceneError> {
    Err(SceneError { file: file.into(), path: String::new(), message: "not implemented".into() })
}
pub fn parse_result(_text: &str, file: &str) -> Result<InferenceResult, SceneError> {
    Err(SceneError { file: file.into(), path: String::new(), message: "not implemented".into() })
}
pub fn write_scene(_scene: &Scene) -> String {
    String::new()
}
pub fn write_result(_r: &InferenceResult) -> String {
    String::new()
}
