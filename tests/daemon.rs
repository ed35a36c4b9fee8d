//! The daemon as a process: control-socket commands, signals, the journal across kill -9,
//! configuration reload, and systemd's notify protocol (READY, STATUS, watchdog pings and
//! their absence when the main loop is stuck). Waits are for conditions, bounded, never
//! guesses at how long something takes.
//!
//! This file is the test binary's root: the daemon started as a process with a
//! configuration of the test's own, its control socket, and the parts the tests add;
//! `control` commands, signals, reload and the idle finish, `journal` kill -9 at random
//! moments, `systemd` the notify protocol and the unit, `camera` parts from camsim's frames
//! (and a crash between seeing one and journalling it), `outputs` the module sent to the
//! controller and the live view.

#[path = "daemon/camera.rs"]
mod camera;
#[path = "daemon/control.rs"]
mod control;
#[path = "daemon/journal.rs"]
mod journal;
#[path = "daemon/outputs.rs"]
mod outputs;
#[path = "daemon/systemd.rs"]
mod systemd;

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use teachcell::catalog::parse_catalog;
use teachcell::eval::noise::observe;
use teachcell::eval::tasks::paper_tasks;
use teachcell::plan::PoseRecord;

mod common;
use common::{daemon_command, free_port, Scratch};

const BIN: &str = env!("CARGO_BIN_EXE_teachcell");

fn tmp(name: &str) -> Scratch {
    Scratch::new(&format!("daemon-{name}"))
}

/// The repository's cell configuration with the daemon's sections replaced: paths made
/// absolute, `extra` added to `[daemon]`, the controller at `port`.
fn config_text_port(extra: &str, port: u16) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cell = teachcell::cell::cell_without_daemon(
        &std::fs::read_to_string(root.join("config/cell.toml")).unwrap(),
        root,
    );
    format!(
        "{cell}\n[daemon]\ncatalog = {:?}\ndemo_name = \"t\"\n{extra}\n[[daemon.fixed]]\nid = \"plate\"\ntype = \"baseplate\"\npose = {{ t = [0, 0, 0], q = [1, 0, 0, 0] }}\n\n[controller]\naddress = \"127.0.0.1:{port}\"\nconnect_timeout_s = 1\nretry_initial_s = 0.2\nretry_max_s = 0.4\n",
        root.join("config/parts.toml").display().to_string()
    )
}

fn config_text(extra: &str) -> String {
    // Nothing listens on port 9 (discard) on loopback here; these tests never send.
    config_text_port(extra, 9)
}

struct Daemon {
    child: Child,
    dir: PathBuf,
}

impl Daemon {
    fn start(dir: &Path, env: &[(&str, String)]) -> Daemon {
        let mut cmd = daemon_command(dir);
        cmd.env("TEACHCELL_TEST_HOOKS", "1")
            .stderr(std::fs::File::create(dir.join("daemon.log")).unwrap());
        for (k, v) in env {
            cmd.env(k, v);
        }
        let child = cmd.spawn().unwrap();
        let d = Daemon {
            child,
            dir: dir.to_path_buf(),
        };
        d.wait_for(
            || UnixStream::connect(d.sock()).is_ok(),
            "the control socket",
        );
        d
    }

    fn sock(&self) -> PathBuf {
        self.dir.join("state/ctl.sock")
    }

    fn wait_for(&self, mut cond: impl FnMut() -> bool, what: &str) {
        let t = Instant::now();
        while !cond() {
            assert!(
                t.elapsed() < Duration::from_secs(60),
                "timed out waiting for {what}; log:\n{}",
                std::fs::read_to_string(self.dir.join("daemon.log")).unwrap_or_default()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn ctl(&self, req: Value) -> Value {
        let mut s = UnixStream::connect(self.sock()).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
        let mut line = serde_json::to_vec(&req).unwrap();
        line.push(b'\n');
        s.write_all(&line).unwrap();
        let mut resp = String::new();
        BufReader::new(s).read_line(&mut resp).unwrap();
        serde_json::from_str(&resp).unwrap_or_else(|e| panic!("{e}: {resp:?}"))
    }

    fn status(&self) -> Value {
        let r = self.ctl(json!({"cmd": "status"}));
        assert_eq!(r["ok"], true, "{r}");
        r["status"].clone()
    }

    fn signal(&self, sig: &str) {
        let ok = Command::new("kill")
            .args(["-s", sig, &self.child.id().to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok);
    }

    fn wait_exit(&mut self) -> std::process::ExitStatus {
        let t = Instant::now();
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                return s;
            }
            assert!(t.elapsed() < Duration::from_secs(60), "daemon did not exit");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Observed parts of evaluation task `k` (plate excluded), as `add` requests.
fn observed_parts(k: usize, seed: u64) -> Vec<Value> {
    let cat = parse_catalog(include_str!("../config/parts.toml"), "parts.toml").unwrap();
    let tasks = paper_tasks(&cat).unwrap();
    let s = observe(&tasks[k].scene, 1.0, 1.0, seed);
    s.parts
        .iter()
        .filter(|p| !p.fixed)
        .map(|p| {
            json!({"cmd": "add", "part": {
                "id": p.id, "type": p.type_name,
                "observed": PoseRecord::from_pose(&p.world_from_part),
                "sigma_t": 1.0, "sigma_r": 1.0,
            }})
        })
        .collect()
}

fn ids(status: &Value) -> Vec<String> {
    status["parts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["id"].as_str().unwrap().to_string())
        .collect()
}
