//! End to end, one evaluation task a test: the synthetic camera (iceoryx2), the daemon and
//! the virtual controller (TCP) as separate processes (`teachcell demo --scenario`): every
//! part recognised from the frames, the demonstration finished, planned, emitted, sent, run
//! by the sim, and every part placed within 0.1 mm and 0.1° of its refined pose. The camera
//! runs on a stepped clock, the sim in simulated time: nothing depends on machine speed.

use std::path::Path;
use std::process::Command;

fn run(task: &str) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(env!("CARGO_BIN_EXE_teachcell"))
        .arg("demo")
        .arg("--scenario")
        .arg(
            root.join("tests/data/scenarios")
                .join(format!("{task}.toml")),
        )
        .env_remove("NOTIFY_SOCKET")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && stdout.contains("every part placed within tolerance"),
        "{task}:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn t2_cube_tower() {
    run("t2_cube_tower");
}
#[test]
fn t3_bolted_stick() {
    run("t3_bolted_stick");
}
#[test]
fn t4_bridge() {
    run("t4_bridge");
}
#[test]
fn t5_washer_trap() {
    run("t5_washer_trap");
}
#[test]
fn t6_side_bolt() {
    run("t6_side_bolt");
}
#[test]
fn t7_real_task() {
    run("t7_real_task");
}
#[test]
fn t8_double_deck() {
    run("t8_double_deck");
}
#[test]
fn t9_workshop() {
    run("t9_workshop");
}

/// `demo --keep` leaves the RAPID module it printed the path of where it said.
#[test]
fn demo_keep_leaves_the_rapid_module() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(env!("CARGO_BIN_EXE_teachcell"))
        .args(["demo", "--keep", "--scenario"])
        .arg(root.join("tests/data/scenarios/t2_cube_tower.toml"))
        .env_remove("NOTIFY_SOCKET")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    let field = |prefix: &str| {
        stdout
            .lines()
            .find_map(|l| l.trim().strip_prefix(prefix).map(str::to_string))
            .unwrap_or_else(|| panic!("no {prefix:?} in:\n{stdout}"))
    };
    let module = std::path::PathBuf::from(field("RAPID module: "));
    let dir = std::path::PathBuf::from(field("the demo's directory is kept: "));
    assert!(module.starts_with(&dir), "{stdout}");
    let text = std::fs::read_to_string(&module).unwrap();
    assert!(text.contains("MODULE"), "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}
