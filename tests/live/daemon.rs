//! The daemon's own live view, followed across a module's retries, a restart and a reset.

use std::path::Path;
use std::time::Duration;

use teachcell::eval::{noise::observe, tasks::paper_tasks};

use super::common::{daemon_command, free_port};
use super::{catalog, WAIT};

/// The daemon with its live view on, no camera, its controller at `controller_port`.
fn daemon_config(dir: &Path, live_port: u16, controller_port: u16) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cell = teachcell::cell::cell_without_daemon(
        &std::fs::read_to_string(root.join("config/cell.toml")).unwrap(),
        root,
    );
    format!(
        "{cell}\n[daemon]\ncatalog = {:?}\nstate_dir = {:?}\ndemo_name = \"v\"\nlive_port = {live_port}\n\
         [[daemon.fixed]]\nid = \"plate\"\ntype = \"baseplate\"\npose = {{ t = [0, 0, 0], q = [1, 0, 0, 0] }}\n\
         [controller]\naddress = \"127.0.0.1:{controller_port}\"\nconnect_timeout_s = 1\nretry_initial_s = 600\nretry_max_s = 600\n",
        root.join("config/parts.toml").display().to_string(),
        dir.join("state").display().to_string(),
    )
}

/// `teachcell run`, killed when dropped.
struct Daemon(std::process::Child);

impl Daemon {
    fn start(dir: &Path) -> Daemon {
        let child = daemon_command(dir)
            .stderr(std::fs::File::create(dir.join("daemon.log")).unwrap())
            .spawn()
            .unwrap();
        Daemon(child)
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Polls `/view.json` on `port` until `cond` holds (bounded), and returns that view.
fn view_until(
    port: u16,
    what: &str,
    cond: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    use std::io::{Read, Write};
    let start = std::time::Instant::now();
    loop {
        let view = std::net::TcpStream::connect(("127.0.0.1", port))
            .ok()
            .and_then(|mut s| {
                s.write_all(b"GET /view.json HTTP/1.1\r\n\r\n").ok()?;
                let mut reply = String::new();
                s.read_to_string(&mut reply).ok()?;
                serde_json::from_str::<serde_json::Value>(reply.split_once("\r\n\r\n")?.1).ok()
            });
        if let Some(v) = view.filter(|v| cond(v)) {
            return v;
        }
        assert!(start.elapsed() < WAIT, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn ctl(dir: &Path, req: serde_json::Value) -> serde_json::Value {
    use std::io::{BufRead, Write};
    let sock = dir.join("state/ctl.sock");
    let start = std::time::Instant::now();
    let mut s = loop {
        match std::os::unix::net::UnixStream::connect(&sock) {
            Ok(s) => break s,
            Err(_) if start.elapsed() < WAIT => std::thread::sleep(Duration::from_millis(10)),
            Err(e) => panic!("{}: {e}", sock.display()),
        }
    };
    let mut line = serde_json::to_vec(&req).unwrap();
    line.push(b'\n');
    s.write_all(&line).unwrap();
    let mut resp = String::new();
    std::io::BufReader::new(s).read_line(&mut resp).unwrap();
    serde_json::from_str(&resp).unwrap()
}

fn lines(v: &serde_json::Value, key: &str) -> Vec<String> {
    v[key]
        .as_array()
        .map(|a| a.iter().map(|l| l.as_str().unwrap().to_string()).collect())
        .unwrap_or_default()
}

/// The daemon's view of a module that cannot be delivered, across a restart and a reset.
#[test]
fn the_daemons_view_follows_a_module_across_retries_a_restart_and_a_reset() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(format!("target/live-test/daemon-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // Nothing listens on the controller's port: every send fails before anything runs, and
    // the next try is minutes away, so the module is known not to have run when the daemon
    // is killed (not being sent at that moment).
    let (port, controller) = (free_port(), free_port());
    std::fs::write(dir.join("cell.toml"), daemon_config(&dir, port, controller)).unwrap();
    let daemon = Daemon::start(&dir);
    let cat = catalog();
    // The task and noise tests/daemon.rs plans and runs.
    let sc = observe(&paper_tasks(&cat).unwrap()[3].scene, 1.0, 1.0, 5);
    let n = sc.parts.iter().filter(|p| !p.fixed).count();
    for p in sc.parts.iter().filter(|p| !p.fixed) {
        let r = ctl(
            &dir,
            serde_json::json!({"cmd": "add", "part": {
                "id": p.id, "type": p.type_name,
                "observed": teachcell::plan::PoseRecord::from_pose(&p.world_from_part),
                "sigma_t": 1.0, "sigma_r": 1.0,
            }}),
        );
        assert_eq!(r["ok"], true, "{r}");
    }
    let r = ctl(&dir, serde_json::json!({"cmd": "finish"}));
    assert_eq!(r["ok"], true, "{r}");
    let view = view_until(port, "the failed send", |v| {
        lines(v, "progress")
            .iter()
            .any(|l| l.starts_with("not delivered, nothing ran"))
            && v["status"]
                .as_str()
                .is_some_and(|s| s.contains("not delivered; sent again after a pause"))
    });
    let plan = lines(&view, "plan");
    assert_eq!(plan.len(), n, "{plan:?}");
    assert!(!plan[0].contains("read back"), "{plan:?}");
    let progress = lines(&view, "progress");
    assert!(
        progress
            .iter()
            .any(|l| l.starts_with("not delivered, nothing ran")),
        "{progress:?}"
    );
    assert!(view["verdicts"].as_array().unwrap().is_empty());
    drop(daemon);

    // After a restart the pending module goes out again at once, and its plan is read back.
    let daemon = Daemon::start(&dir);
    let view = view_until(port, "the resend at the start", |v| {
        lines(v, "progress")
            .iter()
            .any(|l| l.starts_with("sending "))
            && v["plan"].is_array()
    });
    let plan = lines(&view, "plan");
    assert_eq!(plan.len(), n, "{plan:?}");
    assert!(
        plan.iter()
            .all(|l| l.contains("insert along [") && l.ends_with("(read back from the module)")),
        "{plan:?}"
    );
    assert!(
        view["status"].as_str().unwrap().contains("module Teach_v_"),
        "{}",
        view["status"]
    );

    // A new demonstration starts with an empty plan and progress.
    assert_eq!(ctl(&dir, serde_json::json!({"cmd": "reset"}))["ok"], true);
    let view = view_until(port, "the view of the new demonstration", |v| {
        v["parts"].as_array().is_some_and(|p| p.is_empty())
    });
    assert!(
        view["plan"].is_null() && lines(&view, "progress").is_empty(),
        "{} {}",
        view["plan"],
        view["progress"]
    );
    drop(daemon);
    let _ = std::fs::remove_dir_all(&dir);
}
