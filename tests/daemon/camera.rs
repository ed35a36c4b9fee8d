//! Parts from a camera: camsim publishes a scenario's frames over iceoryx2 on its stepped
//! clock and the daemon's vision turns them into parts, with signals still arriving while
//! its ports are open, and a crash between seeing a part and journalling it losing
//! nothing. The frame path runs as in the cell, with a camera name of the test's own.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use serde_json::json;

use super::{config_text, ids, tmp, Daemon, BIN};

/// The daemon's camera section: the model of scenario `t3`'s camera, on a camera name of
/// this test's own (iceoryx2 services are machine-wide; tests run in parallel).
/// camsim on its stepped clock replaying `tests/data/scenarios/<scenario>.toml` on `camera`.
fn camsim(dir: &Path, camera: &str, scenario: &str, extra: &[&str]) -> Child {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    Command::new(BIN)
        .args(["camsim", "--stepped", "--camera", camera])
        .args(extra)
        .arg("--scenario")
        .arg(root.join(format!("tests/data/scenarios/{scenario}.toml")))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(dir.join("camsim.log")).unwrap())
        .spawn()
        .unwrap()
}

fn camera_config(camera: &str) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    format!(
        "camera = {camera:?}\nclassifier = {:?}\n[daemon.camera_model]\ncamera_id = 1\nwidth = 640\nheight = 480\nfx = 900.0\nfy = 900.0\ncx = 319.5\ncy = 239.5\nworld_from_camera = {{ t = [0.0, 0.0, 650.0], q = [0.0, 1.0, 0.0, 0.0] }}\n",
        root.join("config/classifier.json").display().to_string()
    )
}

#[test]
fn camera_frames_become_parts_and_every_signal_arrives_while_iceoryx2_ports_are_open() {
    let dir = tmp("camera");
    let camera = format!("t{}", std::process::id());
    let cfg = config_text(&camera_config(&camera));
    std::fs::write(dir.join("cell.toml"), &cfg).unwrap();
    let mut d = Daemon::start(&dir, &[]);
    let mut cam = camsim(&dir, &camera, "t3_bolted_stick", &[]);
    d.wait_for(|| ids(&d.status()).len() == 3, "the camera's three parts");
    let st = d.status();
    let types: Vec<&str> = st["parts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["type"].as_str().unwrap())
        .collect();
    assert_eq!(types, ["cube", "stick3", "screw"], "{st}");
    assert!(st["frames"]["camera"] == true);
    assert!(!st["relations"].as_array().unwrap().is_empty());
    let _ = cam.wait();
    // The status counts every frame of the demonstration once the camera has stopped.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scenario =
        teachcell::camsim::Scenario::load(&root.join("tests/data/scenarios/t3_bolted_stick.toml"))
            .unwrap();
    let sent = teachcell::camsim::CamSim::new(scenario, false).frames_per_pass();
    d.wait_for(
        || d.status()["frames"]["received"] == sent,
        "the status's count of the frames sent",
    );
    let frames = &d.status()["frames"];
    assert_eq!(
        (frames["lost"].as_u64(), frames["dropped"].as_u64()),
        (Some(0), Some(0)),
        "{frames}"
    );

    // The subscriber and its WaitSet are open: every signal still reaches the daemon.
    let demo = st["demo"].clone();
    d.signal("USR1");
    d.wait_for(|| d.status()["phase"] == "finished", "SIGUSR1");
    d.signal("USR2");
    d.wait_for(|| d.status()["demo"] != demo, "SIGUSR2");
    d.signal("HUP");
    d.wait_for(
        || {
            std::fs::read_to_string(dir.join("daemon.log"))
                .unwrap()
                .contains("configuration reloaded")
        },
        "SIGHUP",
    );
    d.signal("INT");
    assert!(d.wait_exit().success(), "SIGINT ends the daemon cleanly");
    let mut d = Daemon::start(&dir, &[]);
    d.signal("TERM");
    assert!(d.wait_exit().success(), "SIGTERM ends the daemon cleanly");
}

#[test]
fn a_crash_between_seeing_a_part_and_journalling_it_loses_nothing() {
    // The daemon dies at the worst moment: the vision has settled on the second cube (and
    // moved its reference past it) but the part is not yet journalled. Restarted, it must
    // measure the table against the reference kept with the first cube and see the second
    // again — a fresh reference would swallow it. The camera stays on throughout.
    let dir = tmp("crashref");
    let camera = format!("c{}", std::process::id());
    std::fs::write(dir.join("cell.toml"), config_text(&camera_config(&camera))).unwrap();
    let mut d = Daemon::start(&dir, &[]);
    let mut cam = camsim(&dir, &camera, "t2_cube_tower", &["--hold"]);
    d.wait_for(|| ids(&d.status()).len() == 1, "the first cube");
    assert_eq!(d.ctl(json!({"cmd": "crash_on_part"}))["ok"], true);
    let died = d.wait_exit();
    assert!(!died.success(), "the hook aborts the daemon: {died}");
    let refs = || {
        std::fs::read_dir(dir.join("state/vision"))
            .map(|r| r.count())
            .unwrap_or(0)
    };
    assert!(refs() >= 1, "a reference image is kept beside the journal");

    let d = Daemon::start(&dir, &[]);
    assert_eq!(ids(&d.status()).len(), 1, "the journal had one part");
    d.wait_for(
        || ids(&d.status()).len() == 2,
        "the second cube, seen again after the restart",
    );
    let st = d.status();
    let types: Vec<&str> = st["parts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["type"].as_str().unwrap())
        .collect();
    assert_eq!(types, ["cube", "cube"], "{st}");
    let z: Vec<f64> = st["parts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["observed"]["t"][2].as_f64().unwrap())
        .collect();
    assert!(
        z[1] > z[0] + 20.0,
        "the second cube stands on the first: {z:?}"
    );
    // Nothing more turns up: the table holds still and no part is doubled.
    std::thread::sleep(Duration::from_millis(1500));
    assert_eq!(ids(&d.status()).len(), 2);
    assert_eq!(
        refs(),
        1,
        "older reference images are deleted once superseded"
    );
    let _ = cam.kill();
    let _ = cam.wait();
}

#[test]
fn a_reloaded_catalogue_and_classifier_apply_from_the_next_demonstration() {
    // The operator renames a type in the catalogue and the classifier and reloads. The
    // demonstration in progress keeps the names its journal holds; the next one, started
    // without a restart, is seen by the camera in the new names.
    let dir = tmp("recatalogue");
    let camera = format!("r{}", std::process::id());
    let cfg = config_text(&camera_config(&camera));
    std::fs::write(dir.join("cell.toml"), &cfg).unwrap();
    let mut d = Daemon::start(&dir, &[]);
    let types = |d: &Daemon| -> Vec<String> {
        d.status()["parts"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["type"].as_str().unwrap().to_string())
            .collect()
    };
    let mut cam = camsim(&dir, &camera, "t3_bolted_stick", &[]);
    d.wait_for(|| ids(&d.status()).len() == 3, "the camera's three parts");
    let _ = cam.wait();
    assert_eq!(types(&d), ["cube", "stick3", "screw"]);

    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let rename = |file: &str, from: &str, to: &str| {
        let text = std::fs::read_to_string(root.join(file)).unwrap();
        assert_eq!(text.matches(from).count(), 1, "{file} names {from} once");
        let path = dir.join(Path::new(file).file_name().unwrap());
        std::fs::write(&path, text.replace(from, to)).unwrap();
        (
            root.join(file).display().to_string(),
            path.display().to_string(),
        )
    };
    let (old_cat, new_cat) = rename("config/parts.toml", "type = \"stick3\"", "type = \"slat3\"");
    let (old_cls, new_cls) = rename("config/classifier.json", "\"stick3\"", "\"slat3\"");
    let cfg = cfg
        .replace(&format!("{old_cat:?}"), &format!("{new_cat:?}"))
        .replace(&format!("{old_cls:?}"), &format!("{new_cls:?}"));
    assert!(cfg.contains(&new_cat) && cfg.contains(&new_cls));
    std::fs::write(dir.join("cell.toml"), &cfg).unwrap();
    let r = d.ctl(json!({"cmd": "reload"}));
    assert!(
        r["message"]
            .as_str()
            .unwrap()
            .contains("from the next demonstration"),
        "{r}"
    );
    let slat = json!({"cmd": "add", "part": {
        "id": "s9", "type": "slat3",
        "observed": {"t": [100.0, 100.0, 4.0], "q": [1.0, 0.0, 0.0, 0.0]},
        "sigma_t": 1.0, "sigma_r": 1.0,
    }});
    let r = d.ctl(slat.clone());
    assert!(
        r["error"].as_str().unwrap().contains("slat3"),
        "the demonstration in progress keeps its catalogue: {r}"
    );
    assert_eq!(d.ctl(json!({"cmd": "reset"}))["ok"], true);

    let mut cam = camsim(&dir, &camera, "t3_bolted_stick", &[]);
    d.wait_for(|| ids(&d.status()).len() == 3, "the three parts again");
    let _ = cam.wait();
    assert_eq!(types(&d), ["cube", "slat3", "screw"]);
    let st = d.status();
    assert!(
        st["relations"]
            .as_array()
            .unwrap()
            .iter()
            .any(|r| r.as_str().unwrap().contains("slat3")),
        "the new type's features enter the graph: {st}"
    );
    d.signal("TERM");
    assert!(d.wait_exit().success());
}
