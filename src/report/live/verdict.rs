//! The controller's verdict per part, from what the virtual controller reports: each part
//! the sim released (its final pose in its report, `teachcell.sim-report/1`) against the
//! refined pose of the demonstrated part of its type nearest to it. A real controller sends
//! no report; then there is no verdict per part, only whether the module ran through.

use super::Verdict;
use crate::plan::PoseRecord;
use crate::scene::InferenceResult;

/// A part counts as placed within this distance of its refined pose, mm...
pub const PLACE_TOLERANCE_MM: f64 = 0.1;
/// ...and this rotation, degrees (as `teachcell demo` judges it).
pub const PLACE_TOLERANCE_DEG: f64 = 0.1;

/// One verdict per demonstrated (non-fixed) part of `result`, in its order, then one per
/// reported part that matched none; None when `report` is not a sim report.
pub fn verdicts(result: &InferenceResult, report: &str) -> Option<Vec<Verdict>> {
    let report: serde_json::Value = serde_json::from_str(report).ok()?;
    if report["format"] != "teachcell.sim-report/1" {
        return None;
    }
    let wanted: Vec<_> = result.parts.iter().filter(|p| !p.fixed).collect();
    let mut found: Vec<Option<Verdict>> = vec![None; wanted.len()];
    let mut extra = Vec::new();
    for got in report["parts"].as_array().into_iter().flatten() {
        let id = got["id"].as_str().unwrap_or("?");
        let ty = got["type"].as_str().unwrap_or("");
        let held = got["held"] != false;
        let Ok(pose) = serde_json::from_value::<PoseRecord>(got["pose"].clone()) else {
            extra.push(Verdict {
                part: id.to_string(),
                ok: false,
                detail: "the report gives no readable pose".into(),
            });
            continue;
        };
        let pose = pose.to_pose();
        // Greedy in the order the sim placed them: each takes the nearest part still free.
        let best = wanted
            .iter()
            .enumerate()
            .filter(|(i, p)| p.type_name == ty && found[*i].is_none())
            .map(|(i, p)| {
                let d = p.world_from_part.inverse() * pose;
                (
                    i,
                    d.translation.vector.norm(),
                    d.rotation.angle().to_degrees(),
                )
            })
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((i, dt, dr)) => {
                let ok = !held && dt <= PLACE_TOLERANCE_MM && dr <= PLACE_TOLERANCE_DEG;
                let detail = if held {
                    format!("still in the gripper ({dt:.1} mm from its place)")
                } else if ok {
                    format!("placed, {dt:.3} mm / {dr:.3}° from its refined pose")
                } else {
                    format!("OFF: {dt:.2} mm / {dr:.2}° from its refined pose")
                };
                found[i] = Some(Verdict {
                    part: wanted[i].id.clone(),
                    ok,
                    detail,
                });
            }
            None => extra.push(Verdict {
                part: id.to_string(),
                ok: false,
                detail: format!("a {ty} the demonstration has no place for"),
            }),
        }
    }
    let mut out: Vec<Verdict> = found
        .into_iter()
        .zip(&wanted)
        .map(|(v, p)| {
            v.unwrap_or_else(|| Verdict {
                part: p.id.clone(),
                ok: false,
                detail: "not placed: the controller reports no such part".into(),
            })
        })
        .collect();
    out.extend(extra);
    Some(out)
}
