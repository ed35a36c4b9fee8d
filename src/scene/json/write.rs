//! The scene and result writers: an ordered JSON tree of our own, because
//! `serde_json::Value` sorts object keys and §3 fixes their order, laid out so that short
//! arrays and poses stay on one line.

use std::fmt::Write as _;

use nalgebra::Isometry3;

use super::{RESULT_FORMAT, SCENE_FORMAT, UNIT_TOL};
use crate::scene::{FeatureRef, InferenceResult, Scene};

/// Writes a scene (§2): fixed parts with `pose` only, others with `observed` and both sigmas,
/// `truth` wherever it is known. Pretty JSON, two-space indent, trailing newline.
pub fn write_scene(scene: &Scene) -> String {
    let parts = scene
        .parts
        .iter()
        .map(|p| {
            let mut o = vec![
                ("id", Out::Str(p.id.clone())),
                ("type", Out::Str(p.type_name.clone())),
            ];
            if p.fixed {
                o.push(("fixed", Out::Bool(true)));
                o.push(("pose", pose_out(&p.world_from_part)));
            } else {
                o.push(("observed", pose_out(&p.world_from_part)));
                o.push(("sigma_t", Out::Num(p.sigma_t)));
                o.push(("sigma_r", Out::Num(p.sigma_r_deg)));
            }
            if let Some(t) = &p.truth {
                o.push(("truth", pose_out(t)));
            }
            Out::Obj(o)
        })
        .collect();
    render(&Out::Obj(vec![
        ("format", Out::Str(SCENE_FORMAT.into())),
        ("parts", Out::Arr(parts)),
    ]))
}

/// Writes a result in exactly the layout of §3; `fixed` appears only on fixed parts.
/// Non-finite numbers cannot be written in JSON and come out as `null`, which readers reject.
pub fn write_result(r: &InferenceResult) -> String {
    let parts = r
        .parts
        .iter()
        .map(|p| {
            let mut o = vec![
                ("id", Out::Str(p.id.clone())),
                ("type", Out::Str(p.type_name.clone())),
            ];
            if p.fixed {
                o.push(("fixed", Out::Bool(true)));
            }
            o.push(("pose", pose_out(&p.world_from_part)));
            Out::Obj(o)
        })
        .collect();
    let feature = |f: &FeatureRef| {
        Out::Obj(vec![
            ("part", Out::Str(f.part.clone())),
            ("feature", Out::Str(f.feature.clone())),
        ])
    };
    let relations = r
        .relations
        .iter()
        .map(|rel| {
            Out::Obj(vec![
                ("kind", Out::Str(rel.kind.as_str().into())),
                ("a", feature(&rel.a)),
                ("b", feature(&rel.b)),
            ])
        })
        .collect();
    render(&Out::Obj(vec![
        ("format", Out::Str(RESULT_FORMAT.into())),
        ("method", Out::Str(r.method.clone())),
        ("parts", Out::Arr(parts)),
        ("relations", Out::Arr(relations)),
        ("max_relation_residual", Out::Num(r.max_relation_residual)),
        ("converged", Out::Bool(r.converged)),
        (
            "warnings",
            Out::Arr(r.warnings.iter().map(|w| Out::Str(w.clone())).collect()),
        ),
        ("iterations", Out::Int(r.iterations as u64)),
        ("time_ms", Out::Num(r.time_ms)),
    ]))
}

/// An ordered JSON tree: `serde_json::Value` would sort object keys.
enum Out {
    Num(f64),
    Int(u64),
    Bool(bool),
    Str(String),
    Arr(Vec<Out>),
    Obj(Vec<(&'static str, Out)>),
}

impl Out {
    fn is_scalar(&self) -> bool {
        !matches!(self, Out::Arr(_) | Out::Obj(_))
    }

    /// Scalars, arrays of scalars and objects of those go on one line (a pose, a feature
    /// reference); anything deeper is laid out one entry per line.
    fn is_flat(&self) -> bool {
        let shallow = |v: &Out| match v {
            Out::Arr(items) => items.iter().all(Out::is_scalar),
            Out::Obj(_) => false,
            _ => true,
        };
        match self {
            Out::Obj(entries) => entries.iter().all(|(_, v)| shallow(v)),
            v => shallow(v),
        }
    }
}

fn pose_out(pose: &Isometry3<f64>) -> Out {
    let t = pose.translation.vector;
    let mut q = *pose.rotation.quaternion();
    // Readers reject a quaternion off unit by more than the tolerance: never write one.
    if (q.norm() - 1.0).abs() > UNIT_TOL {
        q = q.normalize();
    }
    // q and -q are one rotation; §0 asks writers for w >= 0.
    if q.w < 0.0 {
        q = -q;
    }
    let nums = |v: &[f64]| Out::Arr(v.iter().map(|&x| Out::Num(x)).collect());
    Out::Obj(vec![
        ("t", nums(&[t.x, t.y, t.z])),
        ("q", nums(&[q.w, q.i, q.j, q.k])),
    ])
}

fn render(v: &Out) -> String {
    let mut s = String::new();
    write_out(&mut s, v, 0);
    s.push('\n');
    s
}

fn write_out(s: &mut String, v: &Out, indent: usize) {
    match v {
        // Shortest round-trip form (ryu), always with a fraction or exponent, e.g. `1.0`.
        Out::Num(x) => s.push_str(&serde_json::to_string(x).unwrap_or_else(|_| "null".into())),
        Out::Int(n) => {
            let _ = write!(s, "{n}");
        }
        Out::Bool(b) => s.push_str(if *b { "true" } else { "false" }),
        Out::Str(t) => s.push_str(&serde_json::to_string(t).unwrap_or_else(|_| "\"\"".into())),
        Out::Arr(items) if items.is_empty() => s.push_str("[]"),
        Out::Obj(entries) if entries.is_empty() => s.push_str("{}"),
        Out::Arr(items) if v.is_flat() => {
            s.push('[');
            for (i, item) in items.iter().enumerate() {
                if i > 0 {
                    s.push_str(", ");
                }
                write_out(s, item, indent);
            }
            s.push(']');
        }
        Out::Obj(entries) if v.is_flat() => {
            s.push('{');
            for (i, (k, item)) in entries.iter().enumerate() {
                if i > 0 {
                    s.push_str(", ");
                }
                write_key(s, k);
                write_out(s, item, indent);
            }
            s.push('}');
        }
        Out::Arr(items) => {
            s.push_str("[\n");
            for (i, item) in items.iter().enumerate() {
                pad(s, indent + 1);
                write_out(s, item, indent + 1);
                s.push_str(if i + 1 < items.len() { ",\n" } else { "\n" });
            }
            pad(s, indent);
            s.push(']');
        }
        Out::Obj(entries) => {
            s.push_str("{\n");
            for (i, (k, item)) in entries.iter().enumerate() {
                pad(s, indent + 1);
                write_key(s, k);
                write_out(s, item, indent + 1);
                s.push_str(if i + 1 < entries.len() { ",\n" } else { "\n" });
            }
            pad(s, indent);
            s.push('}');
        }
    }
}

fn write_key(s: &mut String, k: &str) {
    s.push_str(&serde_json::to_string(k).unwrap_or_else(|_| "\"\"".into()));
    s.push_str(": ");
}

fn pad(s: &mut String, indent: usize) {
    for _ in 0..indent {
        s.push_str("  ");
    }
}
