//! The plan in words, one line per part, for the live view: which part, with which grasp,
//! how it is picked, along which axis it goes in and onto what, released and left — read
//! from the plan's own actions, so the line says what the module will do.

use crate::plan::{Action, MotionRole, Plan};

/// A direction as `[x, y, z]` with three decimals, trailing zeros dropped.
fn dir(d: [f64; 3]) -> String {
    let n = |x: f64| {
        let s = format!("{x:.3}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".to_string()
        } else {
            s.to_string()
        }
    };
    format!("[{}, {}, {}]", n(d[0]), n(d[1]), n(d[2]))
}

/// One line per step of `plan`, in execution order.
pub fn plan_steps(plan: &Plan) -> Vec<String> {
    plan.steps
        .iter()
        .map(|s| {
            let mut held = false;
            let mut words: Vec<String> = Vec::new();
            for a in &s.actions {
                let w = match a {
                    Action::Grip { close: true } => {
                        held = true;
                        "grip".to_string()
                    }
                    Action::Grip { close: false } if held => {
                        held = false;
                        "release".to_string()
                    }
                    Action::Grip { close: false } => "open the gripper".to_string(),
                    Action::Move { role, target, .. } => match role {
                        MotionRole::Transit => continue,
                        MotionRole::PickApproach => "approach".to_string(),
                        MotionRole::PickRetract => "lift".to_string(),
                        MotionRole::PreInsert => "over its place".to_string(),
                        MotionRole::Insert => {
                            let at = plan
                                .target(target)
                                .map(|t| {
                                    let p = t.wobj_from_tcp.t;
                                    // What rounds to zero prints as 0.0, not -0.0.
                                    let mm = |x: f64| {
                                        format!("{:.1}", if x.abs() < 0.05 { 0.0 } else { x })
                                    };
                                    format!(" to TCP ({}, {}, {}) mm", mm(p[0]), mm(p[1]), mm(p[2]))
                                })
                                .unwrap_or_default();
                            format!("insert along {}{at}", dir(s.insert_direction))
                        }
                        MotionRole::PlaceRetract => "retract".to_string(),
                        MotionRole::Home => "home".to_string(),
                    },
                };
                words.push(w);
            }
            let why = if s.relations.is_empty() {
                String::new()
            } else {
                format!(" — {}", s.relations.join("; "))
            };
            format!(
                "{} ({}), grasp {}: {}{why}",
                s.part,
                s.part_type,
                s.grasp,
                words.join(", ")
            )
        })
        .collect()
}
