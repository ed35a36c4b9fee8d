//! systemd's side of the daemon: READY, STATUS and watchdog pings over a notify socket of
//! the test's own (and their absence when the main loop is stuck), the shipped unit file
//! checked by systemd-analyze, and the shipped configuration installed as
//! docs/operations.md says. The service manager is stood in for, not needed.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::{UnixDatagram, UnixStream};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use super::{config_text, observed_parts, tmp, Daemon, BIN};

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

#[test]
fn the_shipped_configuration_installed_as_operations_md_says_starts_with_its_camera() {
    // docs/operations.md copies the configuration to /etc/teachcell with the URDF beside it
    // and rewrites the URDF's path: done here in a directory of the test's own, with the
    // doc's own sed expression, the daemon must start on it and open its camera.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let doc = std::fs::read_to_string(root.join("docs/operations.md")).unwrap();
    let copy = doc
        .lines()
        .find(|l| l.starts_with("sudo install") && l.contains("config/cell.toml"))
        .expect("the install step of the configuration");
    let sed = doc
        .lines()
        .find(|l| l.starts_with("sudo sed -i 's#"))
        .expect("the install step of the URDF's path");
    let expr: Vec<&str> = sed.split('\'').nth(1).unwrap().split('#').collect();
    let (from, to) = (expr[1].trim_start_matches('^'), expr[2]);

    let dir = tmp("installed");
    let cell = std::fs::read_to_string(root.join("config/cell.toml")).unwrap();
    // The files the shipped configuration names are among those installed.
    for f in ["parts.toml", "classifier.json"] {
        assert!(cell.contains(&format!("\"{f}\"")), "cell.toml names {f}");
        assert!(copy.contains(&format!("config/{f}")), "{copy}");
        std::fs::copy(root.join("config").join(f), dir.join(f)).unwrap();
    }
    assert!(cell.contains(from), "cell.toml has {from}");
    let installed = cell.replacen(from, to, 1).replace(
        "camera = \"top\"",
        &format!("camera = \"i{}\"", std::process::id()),
    );
    std::fs::write(dir.join("cell.toml"), &installed).unwrap();
    let urdf = teachcell::cell::parse_cell(&installed, "cell.toml")
        .unwrap()
        .robot
        .urdf
        .unwrap();
    std::fs::create_dir_all(dir.join(&urdf).parent().unwrap()).unwrap();
    std::fs::copy(root.join("robots/irb120_3_58.urdf"), dir.join(&urdf)).unwrap();

    let mut d = Daemon::start(&dir, &[]);
    let st = d.status();
    assert_eq!(st["frames"]["camera"], true, "{st}");
    d.signal("TERM");
    assert!(d.wait_exit().success());
}
