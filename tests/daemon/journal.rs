//! The journal across kill -9: the daemon killed at random moments while parts are added,
//! restarted each time, and nothing lost or doubled. Crash safety is only shown by
//! crashing, so this test does little else.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::process::Command;
use std::time::Duration;

use serde_json::Value;

use super::{config_text, ids, observed_parts, tmp, Daemon};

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
