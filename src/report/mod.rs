//! Pictures for the operator: an inferred assembly drawn from its catalogue shapes in an
//! isometric and a top view, beside its assembly graph as in the paper's Fig. 8 (a node per
//! part, an edge per related pair, each edge's relations listed), optionally compared with a
//! second result whose disagreeing relations are greyed. `render_svg` is pure: it takes the
//! catalogue and results already read and returns SVG text; `raster` turns that into PNG;
//! `live` serves the same picture to a browser while a demonstration goes on.

mod graph;
pub mod live;
mod picture;
mod project;
pub mod raster;
mod svg;

pub use graph::{edges, Edge, Row, Status};
pub use project::View;

use crate::catalog::Catalog;
use crate::scene::InferenceResult;
use std::collections::HashMap;

/// A result together with the file it came from, for error messages.
#[derive(Debug, Clone, Copy)]
pub struct Named<'a> {
    pub file: &'a str,
    pub result: &'a InferenceResult,
}

/// A result that cannot be drawn against the catalogue. Displayed as `{file}: {path}:
/// {message}`, the path counted from 0 as in formats.md §0.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{file}: {path}: {message}")]
pub struct ReportError {
    pub file: String,
    pub path: String,
    pub message: String,
}

fn fail<T>(file: &str, path: String, message: String) -> Result<T, ReportError> {
    Err(ReportError {
        file: file.to_string(),
        path,
        message,
    })
}

/// Every part type of the result is in the catalogue and every relation names a feature of
/// the right kind on its part's type (`scene::check_result`).
pub fn check(catalog: &Catalog, named: Named) -> Result<(), ReportError> {
    crate::scene::check_result(catalog, named.result, named.file).map_err(|e| ReportError {
        file: e.file,
        path: e.path,
        message: e.message,
    })
}

/// The compared result is of the same scene: each of its parts is in `result`, same type.
fn check_same_scene(result: Named, compare: Named) -> Result<(), ReportError> {
    let types: HashMap<&str, &str> = result
        .result
        .parts
        .iter()
        .map(|p| (p.id.as_str(), p.type_name.as_str()))
        .collect();
    for (i, p) in compare.result.parts.iter().enumerate() {
        match types.get(p.id.as_str()) {
            None => {
                return fail(
                    compare.file,
                    format!("parts[{i}].id"),
                    format!(
                        "part \"{}\" is not in {} (both results must be of the same scene)",
                        p.id, result.file
                    ),
                )
            }
            Some(t) if *t != p.type_name => {
                return fail(
                    compare.file,
                    format!("parts[{i}].type"),
                    format!(
                        "part \"{}\" has type \"{}\" here but \"{t}\" in {}",
                        p.id, p.type_name, result.file
                    ),
                )
            }
            Some(_) => {}
        }
    }
    Ok(())
}

/// The picture as SVG text, deterministic to the byte for the same inputs.
pub fn render_svg(
    catalog: &Catalog,
    result: Named,
    compare: Option<Named>,
) -> Result<String, ReportError> {
    check(catalog, result)?;
    if let Some(c) = compare {
        check(catalog, c)?;
        check_same_scene(result, c)?;
    }
    Ok(picture::draw(
        catalog,
        result.result,
        compare.map(|c| c.result),
    ))
}
