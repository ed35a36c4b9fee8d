//! The `teachcell infer` command on real files: the result it writes, the exit status 2
//! and one message naming the file for every bad input, and a quaternion at the edge of
//! the unit tolerance. The binary is run as an operator would, so its file handling and
//! exit codes are tested, not only the library beneath.

use super::kit;
use crate::common::Scratch;
use std::process::Command;
use teachcell::eval::noise::observe;
use teachcell::eval::tasks::paper_tasks;
use teachcell::infer::EXACT_MM;
use teachcell::scene::{parse_result, write_scene};

#[test]
fn infer_command_writes_an_exact_result() {
    let cat = kit();
    let tasks = paper_tasks(&cat).unwrap();
    let s = observe(&tasks[1].scene, 1.0, 1.0, 3);
    let dir = Scratch::new("infer-command");
    let scene_path = dir.join("scene.json");
    let out_path = dir.join("result.json");
    std::fs::write(&scene_path, write_scene(&s)).unwrap();
    let status = Command::new(env!("CARGO_BIN_EXE_teachcell"))
        .args(["infer", "--catalog", "config/parts.toml", "--scene"])
        .arg(&scene_path)
        .arg("--out")
        .arg(&out_path)
        .status()
        .unwrap();
    assert!(status.success());
    let r = parse_result(&std::fs::read_to_string(&out_path).unwrap(), "result.json").unwrap();
    assert_eq!(r.method, "ag");
    assert_eq!(r.parts.len(), s.parts.len());
    assert!(r.converged, "{:?}", r.warnings);
    assert!(r.max_relation_residual <= EXACT_MM);
    // The screw is on the stick's middle hole: that colinear relation must be reported.
    assert!(r.relations.iter().any(|rel| {
        rel.kind == teachcell::geometry::RelationKind::Colinear
            && [&rel.a.part, &rel.b.part]
                .iter()
                .any(|p| p.starts_with("screw"))
            && [&rel.a.part, &rel.b.part]
                .iter()
                .any(|p| p.starts_with("stick"))
    }));
}

#[test]
fn infer_command_rejects_bad_input_with_status_2_naming_file_and_field() {
    let dir = Scratch::new("infer-bad-input");
    let scene_path = dir.join("bad.json");
    std::fs::write(
        &scene_path,
        r#"{"format":"teachcell.scene/1","parts":[{"id":"c","type":"cube","observed":{"t":[0,0,0],"q":[1,0,0,0.5]}}]}"#,
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_teachcell"))
        .args(["infer", "--catalog", "config/parts.toml", "--scene"])
        .arg(&scene_path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.json") && err.contains("parts[0].observed.q"),
        "{err}"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_teachcell"))
        .args(["infer", "--catalog", "no/such/catalog.toml", "--scene"])
        .arg(&scene_path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

/// Every malformed catalogue and scene of the reader tests, fed to the command: exit
/// status 2, one message naming the file, no panic.
#[test]
fn infer_command_gives_status_2_for_every_malformed_input() {
    let good_catalog = "tests/data/formats/catalog.toml";
    let good_scene = "tests/data/formats/scene.json";
    let mut seen = 0;
    for entry in std::fs::read_dir("tests/data/formats/bad").unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let (catalog, scene) = match path.extension().and_then(|e| e.to_str()) {
            Some("toml") => (path.to_string_lossy().to_string(), good_scene.to_string()),
            Some("json") if !name.starts_with("result") => {
                (good_catalog.to_string(), path.to_string_lossy().to_string())
            }
            _ => continue,
        };
        let out = Command::new(env!("CARGO_BIN_EXE_teachcell"))
            .args(["infer", "--catalog", &catalog, "--scene", &scene])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains(&name),
            "{name}: message does not name the file: {err}"
        );
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert_eq!(err.lines().count(), 1, "{name}: not one message: {err}");
        seen += 1;
    }
    assert!(seen >= 20, "only {seen} malformed inputs found");
}

/// A quaternion accepted as unit to 1e-6 (formats.md §0) is still made unit before use: a
/// cube turned 90° about x, observed with |q| = 1 + 8.8e-7, rests exactly on the plate.
#[test]
fn quaternions_at_the_edge_of_the_unit_tolerance_give_exact_results() {
    let dir = Scratch::new("infer-edge-q");
    let scene_path = dir.join("edge_q.json");
    std::fs::write(
        &scene_path,
        r#"{"format":"teachcell.scene/1","parts":[
            {"id":"plate","type":"baseplate","fixed":true,"pose":{"t":[0,0,0],"q":[1,0,0,0]}},
            {"id":"cube1","type":"cube","observed":{"t":[14.2,3.1,15.6],"q":[0.7071074,0.7071074,0,0]},
             "sigma_t":2,"sigma_r":2}]}"#,
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_teachcell"))
        .args(["infer", "--catalog", "config/parts.toml", "--scene"])
        .arg(&scene_path)
        .output()
        .unwrap();
    assert!(out.status.success());
    let r = parse_result(&String::from_utf8_lossy(&out.stdout), "stdout").unwrap();
    assert!(r.converged && r.warnings.is_empty(), "{:?}", r.warnings);
    let z = r.parts[1].world_from_part.translation.vector.z;
    assert!((z - 15.0).abs() < 1e-6, "z = {z}");
    assert!(r
        .relations
        .iter()
        .any(|rel| rel.a.feature == "top" && rel.a.part == "plate"));
    let q = r.parts[1].world_from_part.rotation.into_inner();
    assert!((q.norm() - 1.0).abs() < 1e-12);
}
