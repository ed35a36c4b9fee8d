//! The live view without a browser: loopback only, the routes over a real socket, updates
//! pushed on the event stream, the picture written atomically, the replayed demonstration.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;
use teachcell::catalog::{parse_catalog, Catalog};
use teachcell::eval::{noise::observe, tasks::paper_tasks};
use teachcell::report::live::{self, Demo, Frame, LiveError, LiveState};
use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::net::TcpStream;

/// Bound on every wait in these tests; they finish far sooner.
const WAIT: Duration = Duration::from_secs(30);

fn catalog() -> Catalog {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/parts.toml");
    parse_catalog(&std::fs::read_to_string(path).unwrap(), "config/parts.toml").unwrap()
}

fn scene(cat: &Catalog, name: &str) -> teachcell::scene::Scene {
    let task = paper_tasks(cat)
        .unwrap()
        .into_iter()
        .find(|t| t.name == name)
        .unwrap();
    observe(&task.scene, 2.0, 2.0, 3)
}

#[tokio::test]
async fn only_loopback_addresses_are_served() {
    for addr in ["0.0.0.0:0", "192.168.10.5:8077", "[::]:0"] {
        let e = live::bind(addr.parse().unwrap()).await.unwrap_err();
        assert!(matches!(e, LiveError::NotLoopback(_)), "{addr}: {e}");
        assert!(e.to_string().contains("loopback"), "{e}");
    }
    let l = live::bind("127.0.0.1:0".parse().unwrap()).await.unwrap();
    assert!(l.local_addr().unwrap().ip().is_loopback());
}

async fn get(addr: std::net::SocketAddr, path: &str) -> (String, Vec<u8>) {
    let mut s = TcpStream::connect(addr).await.unwrap();
    s.write_all(format!("GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").as_bytes())
        .await
        .unwrap();
    let mut buf = Vec::new();
    tokio::time::timeout(WAIT, s.read_to_end(&mut buf))
        .await
        .unwrap()
        .unwrap();
    let end = buf.windows(4).position(|w| w == b"\r\n\r\n").unwrap();
    (
        String::from_utf8(buf[..end].to_vec()).unwrap(),
        buf[end + 4..].to_vec(),
    )
}

#[tokio::test]
async fn routes_serve_the_state_and_events_announce_each_update() {
    let cat = Arc::new(catalog());
    let sc = scene(&cat, "t3_bolted_stick");
    let mut demo = Demo::new(&cat, &sc);
    let mut state = demo.step().unwrap();
    state.frame = Some(Arc::new(Frame {
        width: 4,
        height: 2,
        rgb: vec![200; 24],
        aoc: Some(vec![[0.0, 0.0], [3.0, 0.0], [3.0, 1.0]]),
        note: "test card".into(),
    }));
    let (tx, rx) = tokio::sync::watch::channel(state.clone());
    let listener = live::bind("127.0.0.1:0".parse().unwrap()).await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(live::serve(listener, cat.clone(), rx));

    let (head, body) = get(addr, "/").await;
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    let page = String::from_utf8(body).unwrap();
    for p in &state.result.as_ref().unwrap().parts {
        assert!(
            page.contains(&format!("data-part=\"{}\"", p.id)),
            "{}",
            p.id
        );
    }
    assert!(page.contains("class=\"aoc\""));

    let (head, body) = get(addr, "/frame.png").await;
    assert!(head.contains("image/png"), "{head}");
    let px = resvg::tiny_skia::Pixmap::decode_png(&body).unwrap();
    assert_eq!((px.width(), px.height()), (4, 2));

    let (head, _) = get(addr, "/nowhere").await;
    assert!(head.starts_with("HTTP/1.1 404"), "{head}");
    let mut s = TcpStream::connect(addr).await.unwrap();
    s.write_all(b"POST / HTTP/1.1\r\n\r\n").await.unwrap();
    let mut reply = String::new();
    s.read_to_string(&mut reply).await.unwrap();
    assert!(reply.starts_with("HTTP/1.1 405"), "{reply}");

    // The event stream says the current version, then each new one.
    let mut s = TcpStream::connect(addr).await.unwrap();
    s.write_all(b"GET /events HTTP/1.1\r\n\r\n").await.unwrap();
    let mut lines = BufReader::new(s).lines();
    let mut next_data = async || loop {
        let line = tokio::time::timeout(WAIT, lines.next_line())
            .await
            .unwrap()
            .unwrap()
            .unwrap();
        if let Some(d) = line.strip_prefix("data: ") {
            return d.to_string();
        }
    };
    assert_eq!(next_data().await, "1");
    let added = demo.step().unwrap();
    let new_id = added
        .result
        .as_ref()
        .unwrap()
        .parts
        .last()
        .unwrap()
        .id
        .clone();
    tx.send(added).unwrap();
    assert_eq!(next_data().await, "2");

    let (_, body) = get(addr, "/view.json").await;
    let view: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(view["version"], 2);
    assert!(view["parts"]
        .as_array()
        .unwrap()
        .iter()
        .any(|p| p == &serde_json::json!(new_id)));
    assert!(view["picture"]
        .as_str()
        .unwrap()
        .contains(&format!("data-part=\"{new_id}\"")));
}

#[tokio::test]
async fn malformed_requests_are_answered_and_the_server_keeps_serving() {
    use rand::{RngExt, SeedableRng};
    let cat = Arc::new(catalog());
    let (_tx, rx) = tokio::sync::watch::channel(LiveState::default());
    let listener = live::bind("127.0.0.1:0".parse().unwrap()).await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(live::serve(listener, cat, rx));

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut cases: Vec<Vec<u8>> = vec![
        vec![b'G'; 20_000],                         // a head that never ends
        b"GET /\xff\xfe HTTP/1.1\r\n\r\n".to_vec(), // not UTF-8
        b"\r\n\r\n".to_vec(),
        b"GET\r\n\r\n".to_vec(),
        Vec::new(),
    ];
    for _ in 0..40 {
        let len = rng.random_range(0..300);
        let mut bytes: Vec<u8> = (0..len).map(|_| rng.random()).collect();
        if rng.random_bool(0.5) {
            bytes.extend_from_slice(b"\r\n\r\n");
        }
        cases.push(bytes);
    }
    for bytes in cases {
        let mut s = TcpStream::connect(addr).await.unwrap();
        // The server may answer and close before it has read everything.
        let _ = s.write_all(&bytes).await;
        let _ = s.shutdown().await;
        let mut reply = Vec::new();
        let _ = tokio::time::timeout(WAIT, s.read_to_end(&mut reply))
            .await
            .unwrap();
        let reply = String::from_utf8_lossy(&reply);
        assert!(
            reply.is_empty()
                || reply.starts_with("HTTP/1.1 4")
                || reply.starts_with("HTTP/1.1 200"),
            "{reply}"
        );
    }
    let (head, body) = get(addr, "/").await;
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    assert!(String::from_utf8(body)
        .unwrap()
        .contains("no camera frame yet"));
}

#[test]
fn picture_is_written_atomically_into_the_directory() {
    let cat = catalog();
    let sc = scene(&cat, "t2_cube_tower");
    let mut demo = Demo::new(&cat, &sc);
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/live-test/state");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut last = LiveState::default();
    while let Some(s) = demo.step() {
        let path = live::write_picture(&dir, &cat, &s).unwrap();
        assert_eq!(path, dir.join(live::PICTURE_FILE));
        last = s;
    }
    let svg = std::fs::read_to_string(dir.join(live::PICTURE_FILE)).unwrap();
    for p in &last.result.as_ref().unwrap().parts {
        assert!(svg.contains(&format!("class=\"label\" data-part=\"{}\"", p.id)));
    }
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(
        names,
        vec![live::PICTURE_FILE.to_string()],
        "no temporary file left"
    );

    // A state that cannot be drawn leaves the last good picture in place.
    let mut bad = last.clone();
    bad.result.as_mut().unwrap().parts[0].type_name = "gearwheel".into();
    assert!(live::write_picture(&dir, &cat, &bad).is_err());
    assert_eq!(
        std::fs::read_to_string(dir.join(live::PICTURE_FILE)).unwrap(),
        svg
    );
}

#[test]
fn a_malformed_frame_is_reported_where_the_frame_would_be() {
    let cat = catalog();
    let state = LiveState {
        frame: Some(Arc::new(Frame {
            width: 10,
            height: 10,
            rgb: vec![0; 7],
            aoc: None,
            note: String::new(),
        })),
        ..LiveState::default()
    };
    let snap = live::Snapshot::of(&cat, &state, 1);
    assert!(snap.frame_png.is_none());
    assert!(snap
        .frame_svg
        .unwrap()
        .contains("camera frame: 7 bytes for a 10 x 10"));
    assert!(snap.picture.is_ok(), "the rest of the view is still drawn");
}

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

#[test]
fn the_plan_in_words_says_part_grasp_axis_and_why() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/rapid/two_parts.plan.json");
    let plan =
        teachcell::plan::parse_plan(&std::fs::read_to_string(&path).unwrap(), "plan").unwrap();
    let steps = live::plan_steps(&plan);
    assert_eq!(steps.len(), plan.steps.len());
    // p_cube1_ins is at [30.25, -0.0001, 40.0004]: a y that rounds to zero prints as 0.0.
    assert_eq!(
        steps[0],
        "cube1 (cube), grasp pinch_top: open the gripper, approach, grip, lift, over its place, \
         insert along [0, 0, -1] to TCP (30.2, 0.0, 40.0) mm, release, retract — \
         coplanar plate.top ~ cube1.bottom; colinear plate.hole_r5_c6 ~ cube1.hole_z"
    );
}

/// A sim report (`teachcell.sim-report/1`) placing `parts` (type, pose, held).
fn sim_report(parts: &[(&str, nalgebra::Isometry3<f64>, bool)]) -> String {
    let parts: Vec<_> = parts
        .iter()
        .enumerate()
        .map(|(i, (ty, pose, held))| {
            serde_json::json!({
                "id": format!("{ty}_{}", i + 1), "type": ty,
                "pose": teachcell::plan::PoseRecord::from_pose(pose), "held": held,
            })
        })
        .collect();
    serde_json::json!({"format": "teachcell.sim-report/1", "time_s": 3.0, "parts": parts,
        "trajectory": [], "messages": []})
    .to_string()
}

#[test]
fn verdicts_judge_each_part_against_its_refined_pose() {
    let cat = catalog();
    let mut demo = Demo::new(&cat, &scene(&cat, "t2_cube_tower"));
    while demo.step().is_some() {}
    let result = demo.state().result.unwrap();
    let free: Vec<_> = result.parts.iter().filter(|p| !p.fixed).collect();
    assert!(free.len() >= 2);
    let at = |k: usize| free[k].world_from_part;
    let ty = |k: usize| free[k].type_name.as_str();

    // Every part where the result has it, in another order than the result's.
    let mut all: Vec<_> = (0..free.len()).map(|k| (ty(k), at(k), false)).collect();
    all.reverse();
    let v = live::verdicts(&result, &sim_report(&all)).unwrap();
    assert_eq!(v.len(), free.len());
    for (v, p) in v.iter().zip(&free) {
        assert_eq!(v.part, p.id);
        assert!(v.ok, "{v:?}");
    }

    // One 1 mm off, one still held, the rest never placed.
    let off = nalgebra::Translation3::new(1.0, 0.0, 0.0) * at(0);
    let v = live::verdicts(
        &result,
        &sim_report(&[(ty(0), off, false), (ty(1), at(1), true)]),
    )
    .unwrap();
    assert!(!v[0].ok && v[0].detail.starts_with("OFF: 1.00 mm"), "{v:?}");
    assert!(!v[1].ok && v[1].detail.contains("gripper"), "{v:?}");
    for v in &v[2..] {
        assert!(!v.ok && v.detail.starts_with("not placed"), "{v:?}");
    }
    // A part of a type the demonstration has none of is named as such.
    let v = live::verdicts(&result, &sim_report(&[("screw", at(0), false)])).unwrap();
    assert!(v.last().unwrap().detail.contains("no place for"), "{v:?}");
    // A real controller's "done" is no report: no verdicts, not an error.
    assert!(live::verdicts(&result, "done").is_none());
    assert!(live::verdicts(&result, r#"{"format":"other"}"#).is_none());
}

#[test]
fn the_sheet_shows_what_the_page_shows() {
    let cat = catalog();
    let mut demo = Demo::new(&cat, &scene(&cat, "t3_bolted_stick"));
    let mut state = demo.step().unwrap();
    state.status = "t_1 finished: 1 parts".into();
    state.frame = Some(Arc::new(Frame {
        width: 8,
        height: 6,
        rgb: vec![90; 8 * 6 * 3],
        aoc: Some(vec![[1.0, 1.0], [6.0, 1.0], [6.0, 5.0]]),
        note: "cube (p 0.99); area of change 20 px".into(),
    }));
    state.plan = Some(vec!["cube1 (cube), grasp pinch_top: approach".into()]);
    state.progress = vec!["committed: the controller loads it".into()];
    state.verdicts = vec![live::Verdict {
        part: "cube1".into(),
        ok: true,
        detail: "placed".into(),
    }];
    let last = state
        .result
        .as_ref()
        .unwrap()
        .parts
        .last()
        .unwrap()
        .id
        .clone();
    let snap = live::Snapshot::of(&cat, &state, 3);
    let sheet = live::sheet(&snap).unwrap();
    for want in [
        "t_1 finished: 1 parts",
        "cube (p 0.99); area of change 20 px",
        "1. cube1 (cube), grasp pinch_top: approach",
        "committed: the controller loads it",
        "class=\"verdict ok\"",
        "href=\"live-frame.png\"",
        "class=\"aoc\"",
    ] {
        assert!(sheet.contains(want), "{want:?} not on the sheet");
    }
    assert!(
        sheet.contains(&format!("data-part=\"{last}\"")),
        "the parts' picture"
    );
    // It is one well-formed SVG (resvg parses it, nested picture included).
    resvg::usvg::Tree::from_str(&sheet, &resvg::usvg::Options::default()).unwrap();

    // The frame is written beside the sheet only when asked (the daemon: when it is new).
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/live-test/sheet");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    live::write_snapshot(&dir, &snap, false).unwrap();
    assert!(!dir.join(live::FRAME_FILE).exists());
    live::write_snapshot(&dir, &snap, true).unwrap();
    let png = std::fs::read(dir.join(live::FRAME_FILE)).unwrap();
    let px = resvg::tiny_skia::Pixmap::decode_png(&png).unwrap();
    assert_eq!((px.width(), px.height()), (8, 6));

    // The next snapshot with the same frame shares its PNG rather than encoding it again.
    let again = live::Snapshot::next(&cat, &state, 4, Some(&snap));
    assert!(Arc::ptr_eq(
        again.frame_png.as_ref().unwrap(),
        snap.frame_png.as_ref().unwrap()
    ));
    assert_eq!(again.frame_version, 3);
}

#[tokio::test]
async fn the_renderer_renders_the_newest_state_and_never_an_older_one_after_it() {
    let cat = Arc::new(catalog());
    let mut demo = Demo::new(&cat, &scene(&cat, "t7_real_task"));
    let (tx, rx) = tokio::sync::watch::channel(LiveState::default());
    let seen = Arc::new(std::sync::Mutex::new(Vec::new()));
    let log = seen.clone();
    let mut snaps = live::spawn_renderer(
        cat.clone(),
        rx,
        Some(Box::new(move |snap, _| {
            log.lock().unwrap().push((snap.version, snap.parts.len()))
        })),
    );
    let mut last = 0;
    while let Some(s) = demo.step() {
        last = s.result.as_ref().unwrap().parts.len();
        tx.send(s).unwrap();
        // Some states go while one renders, some wait: both orders happen.
        tokio::task::yield_now().await;
    }
    tokio::time::timeout(WAIT, async {
        while snaps.borrow_and_update().parts.len() != last {
            snaps.changed().await.unwrap();
        }
    })
    .await
    .expect("the last state is rendered");
    let seen = seen.lock().unwrap().clone();
    assert!(
        seen.windows(2).all(|w| w[0].0 < w[1].0 && w[0].1 <= w[1].1),
        "rendered out of order: {seen:?}"
    );
    assert_eq!(seen.last().unwrap().1, last);
}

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

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `teachcell run`, killed when dropped.
struct Daemon(std::process::Child);

impl Daemon {
    fn start(dir: &Path) -> Daemon {
        let child = std::process::Command::new(env!("CARGO_BIN_EXE_teachcell"))
            .args(["run", "--config"])
            .arg(dir.join("cell.toml"))
            .env_remove("STATE_DIRECTORY")
            .env_remove("RUNTIME_DIRECTORY")
            .env_remove("NOTIFY_SOCKET")
            .env_remove("WATCHDOG_USEC")
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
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
