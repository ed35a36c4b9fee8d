//! Catalogue TOML reader (formats.md §1), on `tomldoc`'s walk of the spanned document, so
//! that every validation error names both the field path (`part[3].plane[1].samples[2]`)
//! and the line it sits on. Validation stops at the first problem: a catalogue is either
//! loaded whole or not at all.
//!
//! This file holds the entry point and the tolerances; `part` reads the catalogue, its
//! parts, shapes and grasps, `feature` the planes and axes with their samples.

mod feature;
mod part;

use nalgebra::Point3;

use super::Catalog;
use crate::tomldoc::{Doc, Node, ReadError};

/// The only `format` value this reader accepts.
pub const CATALOG_FORMAT: &str = "teachcell.catalog/1";

/// Tolerance, in mm, on samples lying on their feature, and on samples being distinct or
/// non-collinear: below it two samples cannot pin down a line or a plane for the 1e-6 mm
/// relation test of §4.
const SAMPLE_TOL_MM: f64 = 1e-6;

/// One problem with a catalogue: the file, the field's path counted from 0 (e.g.
/// `part[3].plane[1].samples[2]`, empty for syntax errors), its 1-based line and the
/// message (`tomldoc::ReadError`).
pub type CatalogError = ReadError;

/// Reads and validates a catalogue; `file` is only used to name the source in errors.
pub fn parse_catalog(text: &str, file: &str) -> Result<Catalog, CatalogError> {
    parse_catalog_noting(text, file).map(|(catalog, _)| catalog)
}

/// As `parse_catalog`, with the keys that no reader takes (`grasps` for `grasp`,
/// `parts` for `part`), for the caller to warn of: they are ignored, as formats.md §0
/// says, but a misspelt optional table would otherwise vanish without a word.
pub fn parse_catalog_noting(
    text: &str,
    file: &str,
) -> Result<(Catalog, Vec<CatalogError>), CatalogError> {
    let cx = Doc::new(text, file);
    let root_value = cx.parse()?;
    let catalog = cx.catalog(&Doc::root(&root_value))?;
    // The catalogue is the reader's whole file: a misspelt `[[parts]]` would otherwise
    // read as a catalogue of no part.
    Ok((catalog, cx.unread(&root_value, &[])))
}

type Res<T> = Result<T, CatalogError>;

/// Sample points, each with its node so an error can name the sample.
type Samples<'a, 'i> = Vec<(Node<'a, 'i>, Point3<f64>)>;
