//! The daemon as a process: control-socket commands, signals, the journal across kill -9,
//! configuration reload, and systemd's notify protocol (READY, STATUS, watchdog pings and
//! their absence when the main loop is stuck). Waits are for conditions, bounded, never
//! guesses at how long something takes.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::{UnixDatagram, UnixStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use teachcell::catalog::parse_catalog;
use teachcell::eval::noise::observe;
use teachcell::eval::tasks::paper_tasks;
use teachcell::plan::PoseRecord;

mod common;
use common::Scratch;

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
        let mut cmd = Command::new(BIN);
        cmd.arg("run")
            .arg("--config")
            .arg(dir.join("cell.toml"))
            .env("TEACHCELL_TEST_HOOKS", "1")
            .env_remove("STATE_DIRECTORY")
            .env_remove("RUNTIME_DIRECTORY")
            .env_remove("NOTIFY_SOCKET")
            .env_remove("WATCHDOG_USEC")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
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

#[test]
fn control_socket_commands_drive_a_demonstration() {
    let dir = tmp("ctl");
    std::fs::write(dir.join("cell.toml"), config_text("")).unwrap();
    let d = Daemon::start(&dir, &[]);
    let parts = observed_parts(3, 5);
    for p in &parts {
        let r = d.ctl(p.clone());
        assert_eq!(r["ok"], true, "{r}");
    }
    let st = d.status();
    assert_eq!(ids(&st).len(), parts.len());
    assert!(!st["relations"].as_array().unwrap().is_empty(), "{st}");
    assert_eq!(st["phase"], "recording");
    // A doubled part and an unknown type are refused without harm.
    let r = d.ctl(parts[0].clone());
    assert_eq!(r["ok"], false);
    let mut bad = parts[0].clone();
    bad["part"]["id"] = json!("x1");
    bad["part"]["type"] = json!("gear");
    let r = d.ctl(bad);
    assert!(r["error"].as_str().unwrap().contains("gear"), "{r}");
    let r = d.ctl(json!({"cmd": "nonsense"}));
    assert_eq!(r["ok"], false);

    let r = d.ctl(json!({"cmd": "undo"}));
    assert_eq!(r["ok"], true, "{r}");
    assert_eq!(ids(&d.status()).len(), parts.len() - 1);

    let r = d.ctl(json!({"cmd": "finish"}));
    assert_eq!(r["ok"], true, "{r}");
    let st = d.status();
    assert_eq!(st["phase"], "finished");
    let demo = st["demo"].as_str().unwrap().to_string();
    let result =
        std::fs::read_to_string(dir.join(format!("state/programs/{demo}.result.json"))).unwrap();
    assert!(result.contains("teachcell.result/1"));
    // Adding after the finish is refused until a new demonstration starts.
    assert_eq!(d.ctl(parts[0].clone())["ok"], false);
    let r = d.ctl(json!({"cmd": "reset"}));
    assert_eq!(r["ok"], true, "{r}");
    let st = d.status();
    assert_ne!(st["demo"], json!(demo));
    assert!(ids(&st).is_empty());
    assert!(dir.join(format!("state/demos/{demo}.jsonl")).exists());
}

#[test]
fn every_signal_reaches_the_daemon() {
    let dir = tmp("signals");
    std::fs::write(dir.join("cell.toml"), config_text("")).unwrap();
    let mut d = Daemon::start(&dir, &[]);
    for p in observed_parts(1, 2) {
        assert_eq!(d.ctl(p)["ok"], true);
    }
    let demo = d.status()["demo"].clone();
    d.signal("USR1");
    d.wait_for(|| d.status()["phase"] == "finished", "SIGUSR1 to finish");
    d.signal("USR2");
    d.wait_for(
        || d.status()["demo"] != demo,
        "SIGUSR2 to start a new demonstration",
    );
    assert!(ids(&d.status()).is_empty());

    // SIGHUP with a broken file keeps the old configuration; a good one is taken.
    std::fs::write(dir.join("cell.toml"), "[daemon\n").unwrap();
    d.signal("HUP");
    d.wait_for(
        || {
            std::fs::read_to_string(dir.join("daemon.log"))
                .unwrap()
                .contains("configuration rejected")
        },
        "the rejection of a bad configuration",
    );
    assert_eq!(d.status()["phase"], "recording");
    std::fs::write(dir.join("cell.toml"), config_text("keep_demos = 5")).unwrap();
    d.signal("HUP");
    d.wait_for(
        || {
            std::fs::read_to_string(dir.join("daemon.log"))
                .unwrap()
                .contains("configuration reloaded")
        },
        "a good configuration to be taken",
    );
    d.signal("TERM");
    assert!(d.wait_exit().success());
    assert!(
        !d.sock().exists(),
        "the socket is removed on a clean shutdown"
    );

    let mut d = Daemon::start(&dir, &[]);
    d.signal("INT");
    assert!(d.wait_exit().success());
}

#[test]
fn reload_over_the_socket_rejects_a_bad_file_and_keeps_the_old() {
    let dir = tmp("reload");
    std::fs::write(dir.join("cell.toml"), config_text("")).unwrap();
    let d = Daemon::start(&dir, &[]);
    std::fs::write(dir.join("cell.toml"), config_text("idle_finish_s = -1")).unwrap();
    let r = d.ctl(json!({"cmd": "reload"}));
    assert_eq!(r["ok"], false);
    assert!(
        r["error"]
            .as_str()
            .unwrap()
            .contains("daemon.idle_finish_s"),
        "{r}"
    );
    std::fs::write(dir.join("cell.toml"), config_text("idle_finish_s = 5")).unwrap();
    assert_eq!(d.ctl(json!({"cmd": "reload"}))["ok"], true);
}

#[test]
fn kill_9_at_random_moments_loses_and_doubles_nothing() {
    let dir = tmp("kill9");
    std::fs::write(dir.join("cell.toml"), config_text("")).unwrap();
    let parts = observed_parts(7, 9);
    let all: Vec<String> = parts
        .iter()
        .map(|p| p["part"]["id"].as_str().unwrap().to_string())
        .collect();
    // Kill points are fixed pseudo-random delays (a seeded sequence), so the test is
    // repeatable in what it tries; which request a kill lands in varies, which is the point.
    let mut seed = 0x9e3779b97f4a7c15u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let mut acked: Vec<String> = Vec::new();
    for round in 0..6 {
        let mut d = Daemon::start(&dir, &[]);
        let have = ids(&d.status());
        // Nothing acknowledged is lost, nothing appears twice.
        for a in &acked {
            assert!(have.contains(a), "round {round}: {a} lost; have {have:?}");
        }
        let mut sorted = have.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(
            sorted.len(),
            have.len(),
            "round {round}: doubled parts {have:?}"
        );
        acked = have.clone();
        let todo: Vec<&Value> = parts
            .iter()
            .filter(|p| !have.iter().any(|h| h == p["part"]["id"].as_str().unwrap()))
            .collect();
        if todo.is_empty() {
            break;
        }
        let killer = {
            let pid = d.child.id();
            let delay = Duration::from_micros(next() % 40_000);
            std::thread::spawn(move || {
                std::thread::sleep(delay);
                let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
            })
        };
        for p in todo {
            let mut s = match UnixStream::connect(d.sock()) {
                Ok(s) => s,
                Err(_) => break,
            };
            let mut line = serde_json::to_vec(p).unwrap();
            line.push(b'\n');
            if s.write_all(&line).is_err() {
                break;
            }
            let mut resp = String::new();
            if BufReader::new(s).read_line(&mut resp).unwrap_or(0) == 0 {
                break;
            }
            let r: Value = serde_json::from_str(&resp).unwrap();
            assert_eq!(r["ok"], true, "{r}");
            acked.push(p["part"]["id"].as_str().unwrap().to_string());
        }
        killer.join().unwrap();
        d.wait_exit();
    }
    let d = Daemon::start(&dir, &[]);
    let mut have = ids(&d.status());
    for p in &parts {
        let id = p["part"]["id"].as_str().unwrap().to_string();
        if !have.contains(&id) {
            assert_eq!(d.ctl(p.clone())["ok"], true);
            have.push(id);
        }
    }
    assert_eq!(
        ids(&d.status()),
        all,
        "every part once, in demonstration order"
    );
}

/// A datagram socket standing in for systemd's; returns what the daemon sent, with times.
fn notify_socket(dir: &Path) -> (UnixDatagram, PathBuf) {
    let path = dir.join("notify.sock");
    let s = UnixDatagram::bind(&path).unwrap();
    s.set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    (s, path)
}

fn recv_until(s: &UnixDatagram, until: Instant) -> Vec<(Instant, String)> {
    let mut out = Vec::new();
    let mut buf = [0u8; 4096];
    while Instant::now() < until {
        if let Ok(n) = s.recv(&mut buf) {
            out.push((
                Instant::now(),
                String::from_utf8_lossy(&buf[..n]).to_string(),
            ));
        }
    }
    out
}

#[test]
fn systemd_notify_ready_status_and_watchdog() {
    let dir = tmp("notify");
    std::fs::write(dir.join("cell.toml"), config_text("")).unwrap();
    let (s, path) = notify_socket(&dir);
    // 400 ms watchdog: pings every 200 ms.
    let d = Daemon::start(
        &dir,
        &[
            ("NOTIFY_SOCKET", path.display().to_string()),
            ("WATCHDOG_USEC", "400000".into()),
        ],
    );
    let msgs = recv_until(&s, Instant::now() + Duration::from_millis(1500));
    let ready = msgs.iter().position(|(_, m)| m.contains("READY=1"));
    assert!(ready.is_some(), "{msgs:?}");
    assert!(msgs[ready.unwrap()].1.contains("STATUS="), "{msgs:?}");
    let pings: Vec<Instant> = msgs
        .iter()
        .filter(|(_, m)| m == "WATCHDOG=1")
        .map(|(t, _)| *t)
        .collect();
    // 1.5 s at one ping a 200 ms: 7 or 8; a loaded machine may delay some, never add any.
    assert!(
        (4..=9).contains(&pings.len()),
        "{} pings: {msgs:?}",
        pings.len()
    );

    // A stuck main loop stops the pings (so systemd would restart it).
    let stall = {
        let sock = d.sock();
        std::thread::spawn(move || {
            let mut c = UnixStream::connect(sock).unwrap();
            c.write_all(b"{\"cmd\":\"stall\",\"seconds\":1.5}\n")
                .unwrap();
            let mut r = String::new();
            BufReader::new(c).read_line(&mut r).unwrap();
            r
        })
    };
    // Drain what was sent before the stall began; then, while the loop is stuck, nothing.
    let _ = recv_until(&s, Instant::now() + Duration::from_millis(300));
    let during = recv_until(&s, Instant::now() + Duration::from_millis(900));
    assert!(
        during.iter().all(|(_, m)| m != "WATCHDOG=1"),
        "pings while the loop was stuck: {during:?}"
    );
    assert!(stall.join().unwrap().contains("stalled"));
    let after = recv_until(&s, Instant::now() + Duration::from_millis(800));
    assert!(
        after.iter().any(|(_, m)| m == "WATCHDOG=1"),
        "pings resume: {after:?}"
    );
    // A status change is reported.
    for p in observed_parts(0, 1) {
        assert_eq!(d.ctl(p)["ok"], true);
    }
    let msgs = recv_until(&s, Instant::now() + Duration::from_millis(300));
    assert!(
        msgs.iter()
            .any(|(_, m)| m.contains("STATUS=") && m.contains("parts")),
        "{msgs:?}"
    );
}

#[test]
fn the_systemd_unit_verifies() {
    let unit = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("systemd/teachcell.service"),
    )
    .unwrap();
    for line in [
        "Type=notify",
        "WatchdogSec=",
        "Restart=on-failure",
        "User=teachcell",
        "StateDirectory=teachcell",
        "RuntimeDirectory=teachcell",
        "RemoveIPC=no",
    ] {
        assert!(unit.contains(line), "the unit lacks {line}");
    }
    // verify needs ExecStart to exist: point it at the binary under test.
    let dir = tmp("unit");
    let path = dir.join("teachcell.service");
    std::fs::write(&path, unit.replace("/usr/local/bin/teachcell", BIN)).unwrap();
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .arg(&path)
        .output()
        .expect("systemd-analyze (Debian package systemd) is needed for this test");
    assert!(
        out.status.success() && out.stderr.is_empty(),
        "systemd-analyze verify: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `teachcell sim` on `port`, with the cell and catalogue of the repository.
fn start_sim(dir: &Path, port: u16) -> Child {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let child = Command::new(BIN)
        .args(["sim", "--listen", &format!("127.0.0.1:{port}")])
        .arg("--config")
        .arg(root.join("config/cell.toml"))
        .arg("--catalog")
        .arg(root.join("config/parts.toml"))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(dir.join("sim.log")).unwrap())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the sim did not listen"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    child
}

#[test]
fn finish_plans_emits_and_runs_the_module_and_an_unreachable_controller_is_retried() {
    let dir = tmp("finish");
    let port = free_port();
    std::fs::write(dir.join("cell.toml"), config_text_port("", port)).unwrap();
    let d = Daemon::start(&dir, &[]);
    for p in observed_parts(3, 5) {
        assert_eq!(d.ctl(p)["ok"], true);
    }
    // Nothing listens yet: the module is written, kept, and retried.
    let r = d.ctl(json!({"cmd": "finish"}));
    assert_eq!(r["ok"], true, "{r}");
    let st = d.status();
    let module = st["pending_program"]["module"]
        .as_str()
        .unwrap()
        .to_string();
    let path = st["pending_program"]["path"].as_str().unwrap().to_string();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(&format!("MODULE {module}")), "{text}");
    d.wait_for(
        || d.status()["last_execution"]["ok"] == false,
        "a failed first attempt",
    );
    assert!(
        d.status()["pending_program"].is_object(),
        "the module is kept"
    );
    let mut sim = start_sim(&dir, port);
    d.wait_for(
        || d.status()["last_execution"]["ok"] == true,
        "the retry to run the module",
    );
    let st = d.status();
    assert!(st["pending_program"].is_null(), "{st}");
    assert_eq!(st["counters"]["programs_sent"], 1);
    let _ = sim.kill();
    let _ = sim.wait();
}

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
fn the_idle_trigger_finishes_a_demonstration_without_a_command() {
    let dir = tmp("idle");
    std::fs::write(
        dir.join("cell.toml"),
        config_text("finish = \"idle\"\nidle_finish_s = 0.3"),
    )
    .unwrap();
    let d = Daemon::start(&dir, &[]);
    // No part yet: nothing to finish, however long it stays idle.
    assert_eq!(d.status()["phase"], "recording");
    for p in observed_parts(1, 4) {
        assert_eq!(d.ctl(p)["ok"], true);
    }
    d.wait_for(|| d.status()["phase"] == "finished", "the idle finish");
    assert!(
        std::fs::read_to_string(dir.join("daemon.log"))
            .unwrap()
            .contains("finishing"),
        "the log says why it finished"
    );
}

#[test]
fn the_live_view_follows_the_demonstration_and_keeps_its_picture() {
    let dir = tmp("live");
    let port = free_port();
    std::fs::write(
        dir.join("cell.toml"),
        config_text(&format!("live_port = {port}")),
    )
    .unwrap();
    let d = Daemon::start(&dir, &[]);
    let get = |path: &str| -> String {
        use std::io::Read;
        let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
        write!(
            s,
            "GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"
        )
        .unwrap();
        let mut out = String::new();
        let _ = s.read_to_string(&mut out);
        out
    };
    let parts = observed_parts(3, 5);
    for p in &parts {
        assert_eq!(d.ctl(p.clone())["ok"], true);
    }
    let last = parts.last().unwrap()["part"]["id"]
        .as_str()
        .unwrap()
        .to_string();
    d.wait_for(
        || get("/view.json").contains(&last),
        "the view to show the last part",
    );
    let svg = std::fs::read_to_string(dir.join("state/live.svg")).unwrap();
    for p in &parts {
        assert!(
            svg.contains(p["part"]["id"].as_str().unwrap()),
            "live.svg names every part"
        );
    }
    assert!(get("/").contains("200 OK"));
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
