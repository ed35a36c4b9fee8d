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
