//! Chromium driven over the DevTools protocol, with nothing but the standard library: a
//! minimal WebSocket client, a CDP session on one page, the browser launched with a profile
//! of its own and closed when dropped. No crate for it is worth a dependency of the
//! library's tests.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use super::{wait_for, WAIT};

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
pub(super) struct Cdp {
    ws: Ws,
    next_id: u64,
}

impl Cdp {
    pub(super) fn call(&mut self, method: &str, params: serde_json::Value) -> serde_json::Value {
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
    pub(super) fn eval(&mut self, expr: &str) -> serde_json::Value {
        let r = self.call(
            "Runtime.evaluate",
            serde_json::json!({"expression": expr, "returnByValue": true}),
        );
        r["result"]["value"].clone()
    }

    /// Evaluates an expression that gives a promise and returns what it resolves to.
    pub(super) fn eval_await(&mut self, expr: &str) -> serde_json::Value {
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

pub(super) fn base64_decode(s: &str) -> Vec<u8> {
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
pub(super) struct Browser {
    child: Child,
    profile: PathBuf,
    port: u16,
    /// The browser target's websocket path, from DevToolsActivePort.
    browser_ws: String,
}

impl Browser {
    pub(super) fn launch(exe: &Path, url: &str) -> Browser {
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

    pub(super) fn page(&self, url: &str) -> Cdp {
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
