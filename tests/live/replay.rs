//! The replayed demonstration: a task's parts added in order, and `teachcell report serve`
//! end to end.

use std::path::Path;
use std::time::Duration;

use teachcell::eval::tasks::paper_tasks;
use teachcell::report::live::{self, Demo};

use super::{catalog, scene, WAIT};

#[test]
fn demo_adds_the_task_parts_in_order() {
    let cat = catalog();
    let sc = scene(&cat, "t7_real_task");
    let mut demo = Demo::new(&cat, &sc);
    let start = demo.state();
    let fixed = sc.parts.iter().filter(|p| p.fixed).count();
    assert_eq!(start.result.as_ref().unwrap().parts.len(), fixed);
    let mut n = fixed;
    while let Some(s) = demo.step() {
        n += 1;
        let r = s.result.unwrap();
        assert_eq!(r.parts.len(), n);
        assert_eq!(r.parts.last().unwrap().id, sc.parts[n - 1].id);
        assert!(s.progress.last().unwrap().contains(&sc.parts[n - 1].id));
    }
    assert_eq!(n, sc.parts.len());
    assert_eq!(demo.remaining(), 0);
}

/// `teachcell report serve` end to end: the binary replays t2, serves it, and keeps the
/// picture in the state directory. Waits are for conditions (bounded), not for time.
#[test]
fn serve_command_replays_a_task() {
    use std::io::{BufRead, Read, Write};
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/live-test/serve");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_teachcell"))
        .args(["report", "serve", "--task", "t2", "--listen", "127.0.0.1:0"])
        .args(["--interval-ms", "1", "--state-dir"])
        .arg(&dir)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut stderr = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    stderr.read_line(&mut line).unwrap();
    let addr = line
        .split("http://")
        .nth(1)
        .and_then(|s| s.split('/').next())
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .to_string();
    let cat = catalog();
    let want = paper_tasks(&cat).unwrap()[0].scene.parts.len();
    let start = std::time::Instant::now();
    let parts = loop {
        let mut s = std::net::TcpStream::connect(&addr).unwrap();
        s.write_all(b"GET /view.json HTTP/1.1\r\n\r\n").unwrap();
        let mut reply = String::new();
        s.read_to_string(&mut reply).unwrap();
        let view: serde_json::Value =
            serde_json::from_str(reply.split_once("\r\n\r\n").unwrap().1).unwrap();
        let parts = view["parts"].as_array().unwrap().len();
        if parts == want || start.elapsed() > WAIT {
            break parts;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let _ = child.kill();
    let _ = child.wait();
    assert_eq!(parts, want, "all of t2's parts served");
    let svg = std::fs::read_to_string(dir.join(live::PICTURE_FILE)).unwrap();
    assert!(svg.contains("class=\"label\""));
}
