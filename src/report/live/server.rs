//! The live view's HTTP server: a few GET routes over hand-written HTTP/1.1 (one request
//! per connection), loopback only. A state arriving on the watch channel is rendered once
//! into a `Snapshot`; the page learns of it through server-sent events (`/events`) and
//! fetches `/view.json`, so it updates at once without polling.
//!
//! Routes: `/` the page (rendered with the current state, so it is complete without
//! script), `/view.json`, `/picture.svg`, `/sheet.svg` (the state directory's sheet, the
//! frame inlined by reference), `/frame.png`, `/events`.

use super::{LiveState, Snapshot};
use crate::catalog::Catalog;
use crate::report::svg::esc;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;

const PAGE: &str = include_str!("page.html");
/// Longest request head accepted; the page's requests are far shorter.
const MAX_HEAD: usize = 8192;
/// A client that has not sent its request line and headers by then is dropped.
const HEAD_TIMEOUT: Duration = Duration::from_secs(10);

#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error("live view: refusing to listen on {0}: only loopback addresses (127.0.0.0/8, ::1) are allowed")]
    NotLoopback(SocketAddr),
    #[error("live view: cannot listen on {addr}: {source}")]
    Bind {
        addr: SocketAddr,
        source: std::io::Error,
    },
}

/// Binds the live view's port; anything but a loopback address is refused.
pub async fn bind(addr: SocketAddr) -> Result<TcpListener, LiveError> {
    if !addr.ip().is_loopback() {
        return Err(LiveError::NotLoopback(addr));
    }
    TcpListener::bind(addr)
        .await
        .map_err(|source| LiveError::Bind { addr, source })
}

/// Called with each snapshot as soon as it is rendered, before it is served, and whether
/// its frame is new (the daemon writes the state directory's sheet from it).
pub type OnSnapshot = Box<dyn FnMut(&Snapshot, bool) + Send>;

/// Renders each state arriving on `states` into a snapshot, one at a time and off the async
/// threads (`spawn_blocking`): a state that arrives while one renders waits, and of several
/// that arrive meanwhile only the newest is rendered, so an older one never overtakes a
/// newer. A frame already rendered is not encoded again. When the sender is dropped the
/// last snapshot stays.
pub fn spawn_renderer(
    catalog: Arc<Catalog>,
    mut states: watch::Receiver<LiveState>,
    mut on_snapshot: Option<OnSnapshot>,
) -> watch::Receiver<Arc<Snapshot>> {
    let first = Arc::new(Snapshot::of(
        &catalog,
        &states.borrow_and_update().clone(),
        1,
    ));
    if let Some(f) = on_snapshot.as_mut() {
        f(&first, first.frame.is_some());
    }
    let (snap_tx, snap_rx) = watch::channel(first);
    tokio::spawn(async move {
        let mut version = 1;
        while states.changed().await.is_ok() {
            // Clone out of the channel first: rendering must not hold up the sender.
            let state = states.borrow_and_update().clone();
            version += 1;
            let prev = snap_tx.borrow().clone();
            let catalog = catalog.clone();
            let mut hook = on_snapshot.take();
            let job = tokio::task::spawn_blocking(move || {
                let snap = Snapshot::next(&catalog, &state, version, Some(&prev));
                if let Some(f) = hook.as_mut() {
                    f(&snap, snap.frame_version == version && snap.frame.is_some());
                }
                (snap, hook)
            });
            let Ok((snap, hook)) = job.await else {
                // A render that panicked loses that update, not the view.
                continue;
            };
            on_snapshot = hook;
            if snap_tx.send(Arc::new(snap)).is_err() {
                break;
            }
        }
    });
    snap_rx
}

/// Serves the live view until the listener fails for good (transient accept errors are
/// waited out). States come from `states`; when its sender is dropped the last state stays
/// on view.
pub async fn serve(
    listener: TcpListener,
    catalog: Arc<Catalog>,
    states: watch::Receiver<LiveState>,
) -> std::io::Result<()> {
    serve_snapshots(listener, spawn_renderer(catalog, states, None)).await
}

/// Serves rendered snapshots (from `spawn_renderer`).
pub async fn serve_snapshots(
    listener: TcpListener,
    snap_rx: watch::Receiver<Arc<Snapshot>>,
) -> std::io::Result<()> {
    loop {
        let stream = match listener.accept().await {
            Ok((stream, _)) => stream,
            // One failed accept (a client gone before it was accepted, descriptors
            // exhausted for a moment) must not end the view; pause briefly and go on.
            Err(e) if transient(&e) => {
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
            Err(e) => return Err(e),
        };
        let snaps = snap_rx.clone();
        tokio::spawn(async move {
            // A failed connection concerns only its client.
            let _ = handle(stream, snaps).await;
        });
    }
}

fn transient(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::*;
    // EMFILE and ENFILE: too many open files, in the process or the system.
    matches!(
        e.kind(),
        ConnectionAborted | ConnectionReset | Interrupted | WouldBlock
    ) || matches!(e.raw_os_error(), Some(23) | Some(24))
}

async fn handle(
    mut stream: TcpStream,
    mut snaps: watch::Receiver<Arc<Snapshot>>,
) -> std::io::Result<()> {
    let head = match tokio::time::timeout(HEAD_TIMEOUT, read_head(&mut stream)).await {
        Ok(Ok(Some(head))) => head,
        Ok(Ok(None)) => {
            return respond(
                &mut stream,
                "400 Bad Request",
                "text/plain",
                b"bad request\n",
            )
            .await
        }
        Ok(Err(e)) => return Err(e),
        Err(_) => return Ok(()),
    };
    let mut words = head.lines().next().unwrap_or("").split_whitespace();
    let (method, target) = (words.next().unwrap_or(""), words.next().unwrap_or(""));
    if method != "GET" {
        return respond(
            &mut stream,
            "405 Method Not Allowed",
            "text/plain",
            b"only GET\n",
        )
        .await;
    }
    let path = target.split('?').next().unwrap_or("");
    let snap = snaps.borrow_and_update().clone();
    match path {
        "/" | "/index.html" => {
            let page = page(&snap);
            respond(
                &mut stream,
                "200 OK",
                "text/html; charset=utf-8",
                page.as_bytes(),
            )
            .await
        }
        "/view.json" => {
            respond(
                &mut stream,
                "200 OK",
                "application/json",
                snap.view_json().as_bytes(),
            )
            .await
        }
        "/picture.svg" => match &snap.picture {
            Ok(svg) => respond(&mut stream, "200 OK", "image/svg+xml", svg.as_bytes()).await,
            Err(e) => {
                respond(
                    &mut stream,
                    "500 Internal Server Error",
                    "text/plain",
                    e.as_bytes(),
                )
                .await
            }
        },
        "/sheet.svg" => match super::sheet(&snap) {
            // The sheet names its frame as a file beside it; served here, that is /frame.png.
            Ok(svg) => {
                let svg = svg.replace(
                    &format!("href=\"{}\"", super::FRAME_FILE),
                    "href=\"/frame.png\"",
                );
                respond(&mut stream, "200 OK", "image/svg+xml", svg.as_bytes()).await
            }
            Err(e) => {
                respond(
                    &mut stream,
                    "500 Internal Server Error",
                    "text/plain",
                    e.as_bytes(),
                )
                .await
            }
        },
        "/frame.png" => match &snap.frame_png {
            Some(png) => respond(&mut stream, "200 OK", "image/png", png.as_slice()).await,
            None => {
                respond(
                    &mut stream,
                    "404 Not Found",
                    "text/plain",
                    b"no frame yet\n",
                )
                .await
            }
        },
        "/events" => events(stream, snaps, snap.version).await,
        _ => respond(&mut stream, "404 Not Found", "text/plain", b"not found\n").await,
    }
}

/// The request line and headers, or None when they are too long or not text.
async fn read_head(stream: &mut TcpStream) -> std::io::Result<Option<String>> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    loop {
        if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            buf.truncate(end);
            return Ok(String::from_utf8(buf).ok());
        }
        if buf.len() > MAX_HEAD {
            return Ok(None);
        }
        let n = stream.read(&mut chunk).await?;
        if n == 0 {
            return Ok(None);
        }
        buf.extend_from_slice(&chunk[..n]);
    }
}

async fn respond(
    stream: &mut TcpStream,
    status: &str,
    content_type: &str,
    body: &[u8],
) -> std::io::Result<()> {
    let head = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes()).await?;
    stream.write_all(body).await?;
    stream.shutdown().await
}

/// Server-sent events: the current version at once, then every new one.
async fn events(
    mut stream: TcpStream,
    mut snaps: watch::Receiver<Arc<Snapshot>>,
    version: u64,
) -> std::io::Result<()> {
    stream
        .write_all(b"HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n")
        .await?;
    stream
        .write_all(format!("data: {version}\n\n").as_bytes())
        .await?;
    while snaps.changed().await.is_ok() {
        let v = snaps.borrow_and_update().version;
        stream
            .write_all(format!("data: {v}\n\n").as_bytes())
            .await?;
    }
    Ok(())
}

/// The page with the snapshot filled in (one pass, so no inserted text is substituted again).
fn page(snap: &Snapshot) -> String {
    let lines = |items: Option<&[String]>, tag: &str, none: &str| match items {
        Some(items) if !items.is_empty() => {
            let mut s = format!("<{tag}>");
            for l in items {
                s.push_str(&format!("<li>{}</li>", esc(l)));
            }
            s.push_str(&format!("</{tag}>"));
            s
        }
        _ => format!("<div class=\"none\">{none}</div>"),
    };
    let mut out = String::with_capacity(PAGE.len() + 64 * 1024);
    let mut rest = PAGE;
    while let Some(start) = rest.find("{{") {
        out.push_str(&rest[..start]);
        let after = &rest[start + 2..];
        let Some(end) = after.find("}}") else {
            out.push_str(&rest[start..]);
            rest = "";
            break;
        };
        match &after[..end] {
            "VERSION" => out.push_str(&snap.version.to_string()),
            "PICTURE" => match &snap.picture {
                Ok(svg) => out.push_str(svg),
                Err(e) => out.push_str(&format!("<div class=\"error\">{}</div>", esc(e))),
            },
            "FRAME" => match &snap.frame_svg {
                Some(svg) => out.push_str(svg),
                None => out.push_str("<div class=\"none\">no camera frame yet</div>"),
            },
            "STATUS" => out.push_str(&esc(&snap.status)),
            "PLAN_NOTE" if snap.plan_preview => out.push_str("(preview of the parts so far)"),
            "PLAN_NOTE" => {}
            "FRAME_NOTE" => out.push_str(&esc(snap.frame_note().unwrap_or_default())),
            "PLAN" => match (&snap.plan, &snap.plan_error) {
                (None, Some(e)) => {
                    out.push_str(&format!("<div class=\"error\">no plan: {}</div>", esc(e)))
                }
                _ => out.push_str(&lines(snap.plan.as_deref(), "ol", "no plan yet")),
            },
            "PROGRESS" => out.push_str(&lines(Some(&snap.progress), "ul", "nothing sent yet")),
            "VERDICTS" => {
                if snap.verdicts.is_empty() {
                    out.push_str("<div class=\"none\">no verdict yet</div>");
                } else {
                    out.push_str("<ul>");
                    for v in &snap.verdicts {
                        out.push_str(&format!(
                            "<li class=\"{}\" data-part=\"{}\">{}: {}</li>",
                            if v.ok { "ok" } else { "off" },
                            esc(&v.part),
                            esc(&v.part),
                            esc(&v.detail)
                        ));
                    }
                    out.push_str("</ul>");
                }
            }
            other => {
                out.push_str("{{");
                out.push_str(other);
                out.push_str("}}");
            }
        }
        rest = &after[end + 2..];
    }
    out.push_str(rest);
    out
}
