//! The short version of the soak (`teachcell soak`, docs/operations.md): a few
//! demonstrations back to back against one daemon — camera, daemon and virtual controller
//! as processes — each placed by the simulated execution, and no descriptor leaked between
//! them. The 1000-demonstration run is the documented command outside CI.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_teachcell");

#[test]
fn back_to_back_demonstrations_are_all_placed_and_leak_no_descriptor() {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = Command::new(BIN)
        .args(["soak", "--demos", "4", "--every", "1", "--scenario"])
        .arg(format!("{root}/tests/data/scenarios/t2_cube_tower.toml"))
        .current_dir(root)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "soak failed:\n{stdout}\n{stderr}");
    let lines: Vec<&str> = stdout
        .lines()
        .filter(|l| l.trim_start().starts_with("demonstration "))
        .collect();
    assert_eq!(lines.len(), 4, "one line per demonstration:\n{stdout}");
    assert!(
        stdout.contains("no growth in memory or open descriptors"),
        "{stdout}"
    );
    // Every demonstration's two parts were added and its program run: counted by the daemon.
    assert!(
        stdout.contains("\"parts_added\":8") && stdout.contains("\"programs_sent\":4"),
        "{stdout}"
    );
}
