//! A result read against a catalogue: the reader of formats.md §3 knows no catalogue, so
//! every consumer that has one (the planner's command, the pictures) checks here that each
//! part's type is in it and each relation names a feature of the right kind on its part.
//! Without it a relation naming no feature would be planned as no relation at all.

use std::collections::HashMap;

use super::{InferenceResult, RelationKind, SceneError};
use crate::catalog::Catalog;

/// Every part type of `result` (read from `file`) is in `catalog`, and every relation names
/// a plane (coplanar) or an axis (colinear) of its part's type.
pub fn check_result(
    catalog: &Catalog,
    result: &InferenceResult,
    file: &str,
) -> Result<(), SceneError> {
    let fail = |path: String, message: String| SceneError {
        file: file.to_string(),
        path,
        message,
        line: None,
        column: None,
    };
    let mut type_of = HashMap::new();
    for (i, p) in result.parts.iter().enumerate() {
        let Some(t) = catalog.type_index(&p.type_name) else {
            return Err(fail(
                format!("parts[{i}].type"),
                format!(
                    "part \"{}\" has type \"{}\", which is not in the catalogue",
                    p.id, p.type_name
                ),
            ));
        };
        type_of.insert(p.id.as_str(), t);
    }
    for (i, r) in result.relations.iter().enumerate() {
        for (end, f) in [("a", &r.a), ("b", &r.b)] {
            let path = format!("relations[{i}].{end}");
            let Some(&t) = type_of.get(f.part.as_str()) else {
                return Err(fail(
                    format!("{path}.part"),
                    format!("no part \"{}\" in this result", f.part),
                ));
            };
            let ty = &catalog.types[t];
            let (found, what) = match r.kind {
                RelationKind::Coplanar => (ty.planes.iter().any(|p| p.name == f.feature), "plane"),
                RelationKind::Colinear => (ty.axes.iter().any(|a| a.name == f.feature), "axis"),
            };
            if !found {
                return Err(fail(
                    format!("{path}.feature"),
                    format!(
                        "part \"{}\" (type \"{}\") has no {what} \"{}\"",
                        f.part, ty.name, f.feature
                    ),
                ));
            }
        }
    }
    Ok(())
}
