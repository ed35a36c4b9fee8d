//! Catalogue TOML reader (placeholder until the reader lands).
use super::Catalog;

#[derive(Debug, thiserror::Error)]
#[error("{file}: {path}: {message}")]
pub struct CatalogError {
    pub file: String,
    pub path: String,
    pub line: Option<usize>,
    pub message: String,
}

pub fn parse_catalog(_text: &str, file: &str) -> Result<Catalog, CatalogError> {
    Err(CatalogError { file: file.into(), path: String::new(), line: None, message: "not implemented".into() })
}
