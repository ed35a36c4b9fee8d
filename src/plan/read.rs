//! Plan JSON (`teachcell.plan/1`): the writer, and a reader for the daemon and the sim that
//! checks what serde cannot: the format, unit quaternions (formats.md §0), unique target
//! names and that every move names a target of the plan.

use super::types::{Action, Plan, PoseRecord, PLAN_FORMAT};
use std::collections::HashSet;

use crate::geometry::UNIT_TOL;

/// Displayed as `{file}[:{line}:{column}]: {path}: {message}`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{file}{}: {}{message}", .at.map(|(l, c)| format!(":{l}:{c}")).unwrap_or_default(),
        if .path.is_empty() { String::new() } else { format!("{}: ", .path) })]
pub struct PlanReadError {
    pub file: String,
    /// Line and column for JSON syntax and shape errors.
    pub at: Option<(usize, usize)>,
    pub path: String,
    pub message: String,
}

/// Pretty JSON, numbers in shortest round-trip form, ending in a newline.
pub fn write_plan(plan: &Plan) -> String {
    let mut s = serde_json::to_string_pretty(plan).expect("a plan always serialises");
    s.push('\n');
    s
}

pub fn parse_plan(text: &str, file: &str) -> Result<Plan, PlanReadError> {
    let err = |path: String, message: String| PlanReadError {
        file: file.to_string(),
        at: None,
        path,
        message,
    };
    let plan: Plan = serde_json::from_str(text).map_err(|e| PlanReadError {
        file: file.to_string(),
        at: Some((e.line(), e.column())),
        path: String::new(),
        message: e.to_string(),
    })?;
    if plan.format != PLAN_FORMAT {
        return Err(err(
            "format".into(),
            format!("expected \"{PLAN_FORMAT}\", found \"{}\"", plan.format),
        ));
    }
    let unit = |p: &PoseRecord, path: String| {
        let n = p.q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (n - 1.0).abs() > UNIT_TOL || !p.t.iter().all(|v| v.is_finite()) {
            Err(err(
                path,
                format!("quaternion must be unit (norm within {UNIT_TOL:e} of 1), found norm {n}"),
            ))
        } else {
            Ok(())
        }
    };
    unit(&plan.tool.tool0_from_tcp, "tool.tool0_from_tcp.q".into())?;
    unit(&plan.base_from_wobj, "base_from_wobj.q".into())?;
    let mut names = HashSet::new();
    for (i, t) in plan.targets.iter().enumerate() {
        unit(&t.wobj_from_tcp, format!("targets[{i}].wobj_from_tcp.q"))?;
        if t.name.is_empty() || !names.insert(t.name.as_str()) {
            return Err(err(
                format!("targets[{i}].name"),
                format!("target name \"{}\" is empty or repeats", t.name),
            ));
        }
        if !t.joints_deg.iter().all(|v| v.is_finite()) {
            return Err(err(
                format!("targets[{i}].joints_deg"),
                "must be finite".into(),
            ));
        }
    }
    for (i, s) in plan.steps.iter().enumerate() {
        for (j, a) in s.actions.iter().enumerate() {
            if let Action::Move { target, .. } = a {
                if !names.contains(target.as_str()) {
                    return Err(err(
                        format!("steps[{i}].actions[{j}].target"),
                        format!("no target named \"{target}\" in the plan"),
                    ));
                }
            }
        }
    }
    Ok(plan)
}
