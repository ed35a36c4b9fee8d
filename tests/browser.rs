//! The live view in a real browser: Debian's Chromium, headless, driven over the Chrome
//! DevTools protocol. The page must load, show the parts of a running demonstration, and
//! update by itself when a part is added. Every wait is for a condition, bounded; nothing
//! guesses at timing. A screenshot is kept in target/browser/live.png.
//!
//! Needs `chromium` on PATH (.ci/run installs it when missing). Set
//! TEACHCELL_NO_BROWSER=1 to skip on a machine without it.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};
use teachcell::catalog::parse_catalog;
use teachcell::eval::{noise::observe, tasks::paper_tasks};
use teachcell::report::live::{self, Demo, Frame};

const WAIT: Duration = Duration::from_secs(90);

fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join("chromium"))
        .find(|p| p.is_file())
}

/// Polls `f` until it gives Some, at most `WAIT`.
fn wait_for<T>(what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let start = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(start.elapsed() < WAIT, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A minimal WebSocket client (RFC 6455): text frames, client-masked, enough for CDP.
struct Ws {
    stream: TcpStream,
}

impl Ws {
    fn connect(port: u16, path: &str) -> Ws {
        let mut stream = TcpStream::connect(("127.0.0.1", port)).expect("connect to devtools");
        stream.set_read_timeout(Some(WAIT)).unwrap();
        write!(
            stream,
            "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"
        )
        .unwrap();
        let mut head = Vec::new();
        let mut b = [0u8; 1];
        while !head.ends_with(b"\r\n\r\n") {
            stream.read_exact(&mut b).expect("handshake");
            head.push(b[0]);
        }
        let head = String::from_utf8_lossy(&head);
        assert!(
            head.starts_with("HTTP/1.1 101"),
            "websocket refused: {head}"
        );
        Ws { stream }
    }

    fn send(&mut self, text: &str) {
        let payload = text.as_bytes();
        let mut frame = vec![0x81u8];
        match payload.len() {
            n if n < 126 => frame.push(0x80 | n as u8),
            n if n < 65536 => {
                frame.push(0x80 | 126);
                frame.extend_from_slice(&(n as u16).to_be_bytes());
            }
            n => {
                frame.push(0x80 | 127);
                frame.extend_from_slice(&(n as u64).to_be_bytes());
            }
        }
        let mask = [0x12u8, 0x34, 0x56, 0x78];
        frame.extend_from_slice(&mask);
        frame.extend(payload.iter().enumerate().map(|(i, b)| b ^ mask[i % 4]));
        self.stream.write_all(&frame).unwrap();
    }

    fn recv(&mut self) -> String {
        let mut message = Vec::new();
        loop {
            let mut h = [0u8; 2];
            self.stream.read_exact(&mut h).expect("websocket frame");
            let fin = h[0] & 0x80 != 0;
            let opcode = h[0] & 0x0f;
            let mut len = (h[1] & 0x7f) as u64;
            if len == 126 {
                let mut b = [0u8; 2];
                self.stream.read_exact(&mut b).unwrap();
                len = u16::from_be_bytes(b) as u64;
            } else if len == 127 {
                let mut b = [0u8; 8];
                self.stream.read_exact(&mut b).unwrap();
                len = u64::from_be_bytes(b);
            }
            let mut data = vec![0u8; len as usize];
            self.stream.read_exact(&mut data).unwrap();
            match opcode {
                0x8 => panic!("devtools closed the websocket"),
                0x9 | 0xa => continue,
                _ => message.extend_from_slice(&data),
            }
            if fin {
                return String::from_utf8(message).expect("utf-8 message");
            }
        }
    }
}

/// A CDP session on one target.
struct Cdp {
    ws: Ws,
    next_id: u64,
}

impl Cdp {
    fn call(&mut self, method: &str, params: serde_json::Value) -> serde_json::Value {
        self.next_id += 1;
        let id = self.next_id;
        self.ws
            .send(&serde_json::json!({"id": id, "method": method, "params": params}).to_string());
        loop {
            let msg: serde_json::Value = serde_json::from_str(&self.ws.recv()).unwrap();
            if msg["id"].as_u64() == Some(id) {
                assert!(msg.get("error").is_none(), "{method} failed: {msg}");
                return msg["result"].clone();
            }
        }
    }

    /// Evaluates a JavaScript expression in the page and returns its value.
    fn eval(&mut self, expr: &str) -> serde_json::Value {
        let r = self.call(
            "Runtime.evaluate",
            serde_json::json!({"expression": expr, "returnByValue": true}),
        );
        r["result"]["value"].clone()
    }

    /// Evaluates an expression that gives a promise and returns what it resolves to.
    fn eval_await(&mut self, expr: &str) -> serde_json::Value {
        let r = self.call(
            "Runtime.evaluate",
            serde_json::json!({"expression": expr, "returnByValue": true, "awaitPromise": true}),
        );
        r["result"]["value"].clone()
    }
}

/// One GET to Chromium's DevTools HTTP endpoint, which keeps the connection open: the body
/// is read by its Content-Length.
fn http_get(port: u16, path: &str) -> Option<String> {
    let mut s = TcpStream::connect(("127.0.0.1", port)).ok()?;
    s.set_read_timeout(Some(WAIT)).ok()?;
    write!(s, "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n").ok()?;
    let mut head = Vec::new();
    let mut b = [0u8; 1];
    while !head.ends_with(b"\r\n\r\n") {
        s.read_exact(&mut b).ok()?;
        head.push(b[0]);
    }
    let head = String::from_utf8(head).ok()?;
    let len: usize = head.lines().find_map(|l| {
        let (k, v) = l.split_once(':')?;
        k.eq_ignore_ascii_case("content-length")
            .then(|| v.trim().parse().ok())?
    })?;
    let mut body = vec![0u8; len];
    s.read_exact(&mut body).ok()?;
    String::from_utf8(body).ok()
}

fn base64_decode(s: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("not base64: {c}"),
    };
    let clean: Vec<u8> = s
        .bytes()
        .filter(|&c| c != b'=' && !c.is_ascii_whitespace())
        .collect();
    let mut out = Vec::with_capacity(clean.len() * 3 / 4);
    for chunk in clean.chunks(4) {
        let mut acc = 0u32;
        for (i, &c) in chunk.iter().enumerate() {
            acc |= (val(c) as u32) << (18 - 6 * i);
        }
        let bytes = acc.to_be_bytes();
        out.extend_from_slice(&bytes[1..chunk.len()]);
    }
    out
}

/// The browser, ended with Browser.close (or killed) when dropped.
struct Browser {
    child: Child,
    profile: PathBuf,
    port: u16,
    /// The browser target's websocket path, from DevToolsActivePort.
    browser_ws: String,
}

impl Browser {
    fn launch(exe: &Path, url: &str) -> Browser {
        // One profile per browser: the two tests run at once in this process, and a shared
        // profile let one read the other's DevToolsActivePort, then lose that browser when
        // the other test closed it (the devtools-target timeout seen now and then).
        static LAUNCHED: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = LAUNCHED.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let profile =
            std::env::temp_dir().join(format!("teachcell-chromium-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&profile);
        std::fs::create_dir_all(&profile).unwrap();
        let child = Command::new(exe)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--remote-debugging-port=0",
                "--window-size=1300,1400",
            ])
            .arg(format!("--user-data-dir={}", profile.display()))
            .arg(url)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start chromium");
        // Chromium writes the port it chose into the profile once it listens.
        let port_file = profile.join("DevToolsActivePort");
        let (port, browser_ws) = wait_for("chromium's DevToolsActivePort", || {
            let text = std::fs::read_to_string(&port_file).ok()?;
            let mut lines = text.lines();
            let port = lines.next()?.trim().parse::<u16>().ok()?;
            Some((port, lines.next()?.trim().to_string()))
        });
        Browser {
            child,
            profile,
            port,
            browser_ws,
        }
    }

    fn page(&self, url: &str) -> Cdp {
        let ws_path = wait_for("the page's devtools target", || {
            let list: serde_json::Value =
                serde_json::from_str(&http_get(self.port, "/json/list")?).ok()?;
            list.as_array()?.iter().find_map(|t| {
                let is_page = t["type"] == "page" && t["url"].as_str()?.starts_with(url);
                let ws = t["webSocketDebuggerUrl"].as_str()?;
                is_page.then(|| ws.splitn(4, '/').nth(3).map(|p| format!("/{p}")))?
            })
        });
        Cdp {
            ws: Ws::connect(self.port, &ws_path),
            next_id: 0,
        }
    }
}

impl Drop for Browser {
    /// Browser.close lets Chromium end its helper processes itself; a kill of the process
    /// this test started is the fallback.
    fn drop(&mut self) {
        if let Ok(mut ws) = std::panic::catch_unwind(|| Ws::connect(self.port, &self.browser_ws)) {
            ws.send(r#"{"id":1,"method":"Browser.close"}"#);
        }
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(20) {
            if let Ok(Some(_)) = self.child.try_wait() {
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.profile);
    }
}

/// A test card standing in for the camera: a gradient with the AOC as a box inside.
fn test_frame() -> Frame {
    let (w, h) = (160u32, 120u32);
    let mut rgb = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            rgb.extend_from_slice(&[(x * 255 / w) as u8, (y * 255 / h) as u8, 90]);
        }
    }
    Frame {
        width: w,
        height: h,
        rgb,
        aoc: Some(vec![
            [20.0, 15.0],
            [140.0, 15.0],
            [140.0, 105.0],
            [20.0, 105.0],
        ]),
        note: "test card".into(),
    }
}

#[test]
fn live_view_in_chromium_shows_parts_and_follows_the_demonstration() {
    if std::env::var_os("TEACHCELL_NO_BROWSER").is_some() {
        eprintln!("TEACHCELL_NO_BROWSER set: browser test skipped");
        return;
    }
    let exe = chromium().expect(
        "chromium not found on PATH: `apt-get install -y chromium` (or set TEACHCELL_NO_BROWSER=1)",
    );

    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/parts.toml")).unwrap();
    let cat = Arc::new(parse_catalog(&text, "config/parts.toml").unwrap());
    let task = paper_tasks(&cat)
        .unwrap()
        .into_iter()
        .find(|t| t.name == "t3_bolted_stick")
        .unwrap();
    let scene = observe(&task.scene, 2.0, 2.0, 7);
    let mut demo = Demo::new(&cat, &scene);
    let with_frame = |mut s: live::LiveState| {
        s.frame = Some(Arc::new(test_frame()));
        s.plan = Some(vec![
            "pick each part from the feeder".into(),
            "insert in demonstration order".into(),
        ]);
        s
    };
    // Two parts in before the browser opens.
    demo.step().unwrap();
    let first = with_frame(demo.step().unwrap());
    let (tx, rx) = tokio::sync::watch::channel(first.clone());

    let (addr_tx, addr_rx) = std::sync::mpsc::channel();
    let server_cat = cat.clone();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async move {
            let listener = live::bind("127.0.0.1:0".parse().unwrap()).await.unwrap();
            addr_tx.send(listener.local_addr().unwrap()).unwrap();
            live::serve(listener, server_cat, rx).await.unwrap();
        });
    });
    let addr = addr_rx.recv_timeout(WAIT).expect("server address");
    let url = format!("http://{addr}/");

    let browser = Browser::launch(&exe, &url);
    let mut page = browser.page(&url);
    let labels = "Array.from(new Set(Array.from(document.querySelectorAll('#picture .label')).map(e => e.dataset.part))).join(',')";
    let ids = |s: &live::LiveState| {
        s.result
            .as_ref()
            .unwrap()
            .parts
            .iter()
            .map(|p| p.id.clone())
            .collect::<Vec<_>>()
            .join(",")
    };

    // The page shows the parts so far and the frame with its AOC.
    let want = ids(&first);
    wait_for("the first parts on the page", || {
        (page.eval(labels).as_str() == Some(want.as_str())).then_some(())
    });
    // Wait for the event stream to be open, so the next state is pushed, not reloaded.
    wait_for("the event stream", || {
        (page.eval("events.readyState").as_u64() == Some(1)).then_some(())
    });
    assert_eq!(
        page.eval("document.querySelectorAll('#frame polygon.aoc').length")
            .as_u64(),
        Some(1)
    );
    assert_eq!(
        page.eval("document.querySelector('#frame image') !== null && document.querySelector('#frame image').getAttribute('href').startsWith('/frame.png')"),
        serde_json::Value::Bool(true)
    );
    assert_eq!(
        page.eval("document.querySelectorAll('#plan li').length")
            .as_u64(),
        Some(2)
    );
    let version_before = page
        .eval("Number(document.body.dataset.version)")
        .as_u64()
        .unwrap();
    // Survives an update in place, not a reload.
    page.eval("window.teachcellMarker = 'same page'");

    // A part is added: the same page (no reload) shows it, and its relations.
    let next = with_frame(demo.step().expect("a third part"));
    let want = ids(&next);
    let relations = next.result.as_ref().unwrap().relations.len() as u64;
    let progress = next.progress.last().unwrap().clone();
    tx.send(next).unwrap();
    wait_for("the added part on the page", || {
        (page.eval(labels).as_str() == Some(want.as_str())).then_some(())
    });
    assert!(
        page.eval("Number(document.body.dataset.version)")
            .as_u64()
            .unwrap()
            > version_before
    );
    assert_eq!(
        page.eval("document.querySelectorAll('#picture g.relation').length")
            .as_u64(),
        Some(relations)
    );
    let shown_progress = page.eval(
        "Array.from(document.querySelectorAll('#progress li')).map(e => e.textContent).join('\\n')",
    );
    assert!(
        shown_progress.as_str().unwrap().contains(&progress),
        "{shown_progress}"
    );
    assert_eq!(
        page.eval("window.teachcellMarker").as_str(),
        Some("same page"),
        "the page was reloaded instead of updated"
    );

    let shot = page.call(
        "Page.captureScreenshot",
        serde_json::json!({"format": "png"}),
    );
    let png = base64_decode(shot["data"].as_str().unwrap());
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/browser");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("live.png"), &png).unwrap();
    drop(page);
    drop(browser);
}

// ---- The daemon's own live view ------------------------------------------------------

const BIN: &str = env!("CARGO_BIN_EXE_teachcell");

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A child process of this test, killed when dropped (by its own id, nothing else).
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// One control-socket request to the daemon.
fn ctl(sock: &Path, req: serde_json::Value) -> serde_json::Value {
    use std::io::BufRead;
    let mut s = std::os::unix::net::UnixStream::connect(sock).unwrap();
    s.set_read_timeout(Some(WAIT)).unwrap();
    let mut line = serde_json::to_vec(&req).unwrap();
    line.push(b'\n');
    s.write_all(&line).unwrap();
    let mut resp = String::new();
    std::io::BufReader::new(s).read_line(&mut resp).unwrap();
    serde_json::from_str(&resp).unwrap_or_else(|e| panic!("{e}: {resp:?}"))
}

fn part_ids(sock: &Path) -> Vec<String> {
    let st = ctl(sock, serde_json::json!({"cmd": "status"}));
    st["status"]["parts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["id"].as_str().unwrap().to_string())
        .collect()
}

/// The repository's cell with the daemon's sections for this test: the scenario's camera
/// on `camera`, the controller at `sim_port`, the live view on `live_port`.
fn daemon_config(
    scenario: &teachcell::camsim::Scenario,
    camera: &str,
    sim_port: u16,
    live_port: u16,
) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cell = teachcell::cell::cell_without_daemon(
        &std::fs::read_to_string(root.join("config/cell.toml")).unwrap(),
        root,
    );
    let c = &scenario.camera;
    let q = teachcell::plan::PoseRecord::from_pose(&c.world_from_camera);
    format!(
        "{cell}\n[daemon]\ncatalog = {:?}\nclassifier = {:?}\ncamera = {camera:?}\ndemo_name = \"b\"\nlive_port = {live_port}\n\
         [[daemon.fixed]]\nid = \"plate\"\ntype = \"baseplate\"\npose = {{ t = [0, 0, 0], q = [1, 0, 0, 0] }}\n\
         [daemon.camera_model]\ncamera_id = {}\nwidth = {}\nheight = {}\nfx = {}\nfy = {}\ncx = {}\ncy = {}\n\
         world_from_camera = {{ t = {:?}, q = {:?} }}\n\
         [controller]\naddress = \"127.0.0.1:{sim_port}\"\nconnect_timeout_s = 5\nretry_initial_s = 0.2\nretry_max_s = 1\n",
        root.join("config/parts.toml").display().to_string(),
        root.join("config/classifier.json").display().to_string(),
        c.camera_id, c.width, c.height, c.fx, c.fy, c.cx, c.cy, q.t, q.q,
    )
}

/// Waits until the daemon's camera thread subscribes to `camera`'s frames, so that none of
/// the demonstration's first (still) frames is published before anyone listens.
fn wait_for_subscriber(camera: &str) {
    use iceoryx2::prelude::*;
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap();
    let name = ServiceName::new(&teachcell::frames::service_name(camera)).unwrap();
    let service = node
        .service_builder(&name)
        .publish_subscribe::<[u8]>()
        .user_header::<teachcell::frames::FrameHeader>()
        .open_or_create()
        .unwrap();
    wait_for("the daemon's frame subscriber", || {
        (service.dynamic_config().number_of_subscribers() > 0).then_some(())
    });
}

/// The AOC polygon on the page, as points.
fn aoc_points(page: &mut Cdp) -> Vec<[f64; 2]> {
    let pts = page.eval("(document.querySelector('#frame polygon.aoc') || {getAttribute: () => ''}).getAttribute('points')");
    pts.as_str()
        .unwrap_or("")
        .split_whitespace()
        .filter_map(|p| {
            let (x, y) = p.split_once(',')?;
            Some([x.parse().ok()?, y.parse().ok()?])
        })
        .collect()
}

/// Area and centroid of a simple polygon (shoelace).
fn area_centroid(p: &[[f64; 2]]) -> (f64, [f64; 2]) {
    let (mut a, mut cx, mut cy) = (0.0, 0.0, 0.0);
    for i in 0..p.len() {
        let (q, r) = (p[i], p[(i + 1) % p.len()]);
        let c = q[0] * r[1] - r[0] * q[1];
        a += c;
        cx += (q[0] + r[0]) * c;
        cy += (q[1] + r[1]) * c;
    }
    let a = a / 2.0;
    (a.abs(), [cx / (6.0 * a), cy / (6.0 * a)])
}

#[test]
fn the_daemons_live_view_in_chromium_follows_camera_plan_and_controller() {
    use teachcell::camsim::{CamSim, Scenario};
    use teachcell::frames::FramePublisher;
    if std::env::var_os("TEACHCELL_NO_BROWSER").is_some() {
        eprintln!("TEACHCELL_NO_BROWSER set: browser test skipped");
        return;
    }
    let exe = chromium().expect(
        "chromium not found on PATH: `apt-get install -y chromium` (or set TEACHCELL_NO_BROWSER=1)",
    );
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = root.join(format!("target/browser/daemon-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = Scenario::load(&root.join("tests/data/scenarios/t3_bolted_stick.toml")).unwrap();
    let camera = format!("browser{}", std::process::id());
    let (sim_port, live_port) = (free_port(), free_port());
    std::fs::write(
        dir.join("cell.toml"),
        daemon_config(&scenario, &camera, sim_port, live_port),
    )
    .unwrap();
    let log = |name: &str| std::fs::File::create(dir.join(format!("{name}.log"))).unwrap();
    let sim_proc = Proc(
        Command::new(BIN)
            .args(["sim", "--listen", &format!("127.0.0.1:{sim_port}")])
            .arg("--config")
            .arg(root.join("config/cell.toml"))
            .arg("--catalog")
            .arg(root.join("config/parts.toml"))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log("sim"))
            .spawn()
            .unwrap(),
    );
    let daemon = Proc(
        Command::new(BIN)
            .args(["run", "--config"])
            .arg(dir.join("cell.toml"))
            .env_remove("STATE_DIRECTORY")
            .env_remove("RUNTIME_DIRECTORY")
            .env_remove("NOTIFY_SOCKET")
            .env_remove("WATCHDOG_USEC")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log("daemon"))
            .spawn()
            .unwrap(),
    );
    let sock = dir.join("state/ctl.sock");
    wait_for("the daemon's control socket", || {
        std::os::unix::net::UnixStream::connect(&sock).ok()
    });
    let daemon_log = || std::fs::read_to_string(dir.join("daemon.log")).unwrap_or_default();

    // The camera, in this process: frames on the stepped clock, as many as the test says.
    wait_for_subscriber(&camera);
    let t = scenario.timing;
    let per_part = t.approach_ms + t.dwell_ms + t.retreat_ms + t.still_ms;
    let lead_in = t.lead_in_ms;
    let truth: Vec<_> = scenario.parts.iter().map(|p| p.world_from_part).collect();
    let model = scenario.camera.clone();
    let n_parts = scenario.parts.len();
    let mut sim = CamSim::new(scenario, false);
    let publisher = FramePublisher::open(&camera, sim.payload_len()).unwrap();
    let mut publish_until = |t_ms: f64| {
        while sim.has_next() && sim.time_ms(sim.frame_index()) < t_ms {
            let len = sim.payload_len();
            publisher.publish(len, |buf| sim.render_next(buf)).unwrap();
        }
    };
    // Every part but the last, each to the end of its still time.
    publish_until(lead_in + (n_parts - 1) as f64 * per_part);
    wait_for("the camera's first parts in the daemon", || {
        (part_ids(&sock).len() == n_parts - 1).then_some(())
    });
    let url = format!("http://127.0.0.1:{live_port}/");
    let browser = Browser::launch(&exe, &url);
    let mut page = browser.page(&url);
    let labels = "Array.from(new Set(Array.from(document.querySelectorAll('#picture .label')).map(e => e.dataset.part))).join(',')";
    let shows_all = |page: &mut Cdp, ids: &[String]| {
        let shown = page.eval(labels);
        let shown: Vec<&str> = shown.as_str().unwrap_or("").split(',').collect();
        ids.iter()
            .all(|id| shown.contains(&id.as_str()))
            .then_some(())
    };

    // The parts so far, and the frame that showed the last of them with its AOC on it.
    let ids = part_ids(&sock);
    wait_for("the daemon's parts on the page", || {
        shows_all(&mut page, &ids)
    });
    wait_for("the event stream", || {
        (page.eval("events.readyState").as_u64() == Some(1)).then_some(())
    });
    let size = page.eval_await(
        "new Promise(r => { const i = new Image(); i.onload = () => r(i.naturalWidth + 'x' + i.naturalHeight); i.onerror = () => r('no image'); i.src = document.querySelector('#frame image').getAttribute('href'); })",
    );
    assert_eq!(size.as_str(), Some("640x480"), "the camera frame loads");
    let on_part = |pts: &[[f64; 2]], k: usize| {
        let (area, c) = area_centroid(pts);
        let (u, v) = model
            .project(&nalgebra::Point3::from(truth[k].translation.vector))
            .unwrap();
        let d = ((c[0] - (u + 0.5)).powi(2) + (c[1] - (v + 0.5)).powi(2)).sqrt();
        assert!(
            pts.len() >= 3 && area > 100.0 && d < 30.0,
            "the AOC of part {k} ({} points, {area:.0} px², centroid {c:?}) is not on it (at {u:.0}, {v:.0})",
            pts.len()
        );
    };
    let aoc_before = aoc_points(&mut page);
    on_part(&aoc_before, n_parts - 2);
    let note = page.eval("document.getElementById('frame-note').textContent");
    assert!(note.as_str().unwrap().contains("area of change"), "{note}");
    // While the demonstration goes on, the parts so far are planned as a preview.
    let preview = |page: &mut Cdp, n: usize| {
        let steps = page
            .eval("document.querySelectorAll('#plan li').length")
            .as_u64();
        let note = page.eval("document.getElementById('plan-note').textContent");
        (steps == Some(n as u64) && note.as_str().is_some_and(|t| t.contains("preview")))
            .then_some(())
    };
    wait_for("a preview plan of the first parts", || {
        preview(&mut page, n_parts - 1)
    });
    page.eval("window.teachcellMarker = 'same page'");

    // The last part: the same page shows it, and the frame and AOC it was seen in.
    publish_until(f64::INFINITY);
    wait_for("the last part in the daemon", || {
        (part_ids(&sock).len() == n_parts).then_some(())
    });
    let ids = part_ids(&sock);
    wait_for("the added part on the page", || shows_all(&mut page, &ids));
    wait_for("the new frame's AOC", || {
        let pts = aoc_points(&mut page);
        (pts != aoc_before).then_some(pts)
    });
    on_part(&aoc_points(&mut page), n_parts - 1);
    wait_for("the preview of every part", || preview(&mut page, n_parts));
    assert_eq!(
        page.eval("window.teachcellMarker").as_str(),
        Some("same page"),
        "the page was reloaded instead of updated"
    );

    // Finish: the plan, then the module's way to the sim, then a verdict per part.
    let r = ctl(&sock, serde_json::json!({"cmd": "finish"}));
    assert_eq!(r["ok"], true, "{r}\n{}", daemon_log());
    wait_for("a verdict for every part", || {
        let n = page
            .eval("document.querySelectorAll('#verdicts li.ok').length")
            .as_u64();
        (n == Some(ids.len() as u64)).then_some(())
    });
    let text = |page: &mut Cdp, sel: &str| {
        page.eval(&format!(
            "Array.from(document.querySelectorAll('{sel}')).map(e => e.textContent)"
        ))
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect::<Vec<_>>()
    };
    let plan = text(&mut page, "#plan li");
    assert_eq!(plan.len(), ids.len(), "{plan:?}");
    assert_eq!(
        page.eval("document.getElementById('plan-note').textContent")
            .as_str(),
        Some(""),
        "the plan sent is no preview"
    );
    for id in &ids {
        let of_part: Vec<_> = plan
            .iter()
            .filter(|s| s.starts_with(&format!("{id} (")))
            .collect();
        assert_eq!(of_part.len(), 1, "one step for {id}: {plan:?}");
        assert!(
            of_part[0].contains("grasp") && of_part[0].contains("insert along ["),
            "{}",
            of_part[0]
        );
    }
    let progress = text(&mut page, "#progress li").join("\n");
    for want in [
        "sending Teach_",
        "received by the controller",
        "committed",
        "loaded: Run_",
        "executing line ",
        "ran through",
    ] {
        assert!(progress.contains(want), "{want:?} not in\n{progress}");
    }
    assert_eq!(
        page.eval("document.querySelectorAll('#verdicts li.off').length")
            .as_u64(),
        Some(0)
    );
    let verdicts = text(&mut page, "#verdicts li");
    assert!(
        verdicts
            .iter()
            .zip(&ids)
            .all(|(v, id)| v.starts_with(&format!("{id}: placed"))),
        "{verdicts:?}"
    );

    let shot = page.call(
        "Page.captureScreenshot",
        serde_json::json!({"format": "png", "captureBeyondViewport": true}),
    );
    let png = base64_decode(shot["data"].as_str().unwrap());
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
    std::fs::write(root.join("target/browser/daemon-live.png"), &png).unwrap();

    // The state directory's sheet says the same, its frame beside it.
    let sheet = std::fs::read_to_string(dir.join("state/live.svg")).unwrap();
    assert!(sheet.contains("href=\"live-frame.png\"") && sheet.contains("class=\"aoc\""));
    assert_eq!(sheet.matches("class=\"verdict ok\"").count(), ids.len());
    let frame = std::fs::read(dir.join("state/live-frame.png")).unwrap();
    assert!(frame.starts_with(b"\x89PNG\r\n\x1a\n"));
    drop(page);
    drop(browser);
    drop(daemon);
    drop(sim_proc);
    let _ = std::fs::remove_dir_all(&dir);
}
