//! Catalogue TOML reader (formats.md §1).
//!
//! The text is parsed into toml's spanned document tree (`DeTable`) rather than through serde
//! derive, so that every validation error can name both the field path (`part[3].plane[1]
//! .samples[2]`) and the line it sits on. Validation stops at the first problem: a catalogue
//! is either loaded whole or not at all.
//!
//! This file holds the entry point, the error type and the cursor (`Cx`, `Node`) that knows
//! where a value sits; `access` reads values of each TOML type, `part` the catalogue, its
//! parts, shapes and grasps, `feature` the planes and axes with their samples.

mod access;
mod feature;
mod part;

use std::fmt;
use std::ops::Range;

use nalgebra::Point3;
use toml::de::{DeTable, DeValue};

use super::Catalog;

/// The only `format` value this reader accepts.
pub const CATALOG_FORMAT: &str = "teachcell.catalog/1";

/// Tolerance on unit quaternions, normals and directions (formats.md §0, §1).
const UNIT_TOL: f64 = 1e-6;
/// Tolerance, in mm, on samples lying on their feature, and on samples being distinct or
/// non-collinear: below it two samples cannot pin down a line or a plane for the 1e-6 mm
/// relation test of §4.
const SAMPLE_TOL_MM: f64 = 1e-6;

/// One problem with a catalogue. Displayed as `{file}:{line}: {path}: {message}`; the line is
/// left out when unknown and the path when the problem is not tied to a field (syntax errors).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{file}{}: {}{message}", fmt_line(.line), fmt_path(.path))]
pub struct CatalogError {
    pub file: String,
    /// Field path counted from 0, e.g. `part[3].plane[1].samples[2]`; empty for syntax errors.
    pub path: String,
    /// 1-based line of the field in the TOML text.
    pub line: Option<usize>,
    pub message: String,
}

fn fmt_line(line: &Option<usize>) -> String {
    line.map(|l| format!(":{l}")).unwrap_or_default()
}

fn fmt_path(path: &str) -> String {
    if path.is_empty() {
        String::new()
    } else {
        format!("{path}: ")
    }
}

/// Reads and validates a catalogue; `file` is only used to name the source in errors.
pub fn parse_catalog(text: &str, file: &str) -> Result<Catalog, CatalogError> {
    let cx = Cx { text, file };
    let doc = DeTable::parse(text).map_err(|e| CatalogError {
        file: file.to_string(),
        path: String::new(),
        line: e.span().map(|s| cx.line_of(s.start)),
        message: format!("TOML syntax error: {}", e.message()),
    })?;
    let root_value = DeValue::Table(doc.into_inner());
    // The root has no header line, so errors about missing top-level keys carry no line.
    let root = Node {
        value: &root_value,
        path: String::new(),
        line: None,
        start: 0,
    };
    cx.catalog(&root)
}

/// A value in the document together with where it is: its path and its line.
struct Node<'a, 'i> {
    value: &'a DeValue<'i>,
    path: String,
    line: Option<usize>,
    /// Byte offset, used to put plane and axis names in file order.
    start: usize,
}

struct Cx<'t> {
    text: &'t str,
    file: &'t str,
}

type Res<T> = Result<T, CatalogError>;

/// Sample points, each with its node so an error can name the sample.
type Samples<'a, 'i> = Vec<(Node<'a, 'i>, Point3<f64>)>;

impl<'t> Cx<'t> {
    fn line_of(&self, offset: usize) -> usize {
        let end = offset.min(self.text.len());
        self.text.as_bytes()[..end]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1
    }

    fn err<T>(&self, path: &str, line: Option<usize>, message: impl fmt::Display) -> Res<T> {
        Err(CatalogError {
            file: self.file.to_string(),
            path: path.to_string(),
            line,
            message: message.to_string(),
        })
    }

    fn fail<T>(&self, node: &Node, message: impl fmt::Display) -> Res<T> {
        self.err(&node.path, node.line, message)
    }

    fn node<'a, 'i>(
        &self,
        value: &'a DeValue<'i>,
        path: String,
        span: Range<usize>,
    ) -> Node<'a, 'i> {
        Node {
            value,
            path,
            line: Some(self.line_of(span.start)),
            start: span.start,
        }
    }
}
