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
        let profile =
            std::env::temp_dir().join(format!("teachcell-chromium-{}", std::process::id()));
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
