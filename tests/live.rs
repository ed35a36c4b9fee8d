//! The live view without a browser: loopback only, the routes over a real socket, updates
//! pushed on the event stream, the picture written atomically, the replayed demonstration.
//!
//! This file is the test binary's root, with the catalogue, the scenes and the HTTP GET the
//! groups share: `server` the routes and the event stream, `picture` the picture and the
//! sheet, `replay` the replayed demonstration, `verdicts` the plan in words and the sim's
//! verdicts, `daemon` the daemon's own view.

mod common;
#[path = "live/daemon.rs"]
mod daemon;
#[path = "live/picture.rs"]
mod picture;
#[path = "live/replay.rs"]
mod replay;
#[path = "live/server.rs"]
mod server;
#[path = "live/verdicts.rs"]
mod verdicts;

use std::path::Path;
use std::time::Duration;
use teachcell::catalog::{parse_catalog, Catalog};
use teachcell::eval::{noise::observe, tasks::paper_tasks};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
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
