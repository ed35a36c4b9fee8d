//! The control socket: a Unix stream socket (mode 0660, in the runtime directory) taking one
//! JSON request a line and answering one JSON line each, so that `teachcell ctl`, scripts
//! and tests drive the daemon exactly as the signals do. docs/operations.md gives the
//! protocol.

use std::path::Path;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::{UnixListener, UnixStream};
use tokio::sync::{mpsc, oneshot};

use super::journal::ObservedPart;

/// Longest request line accepted; a longer one is answered with an error and dropped.
pub const MAX_REQUEST: usize = 64 * 1024;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "snake_case")]
pub enum Request {
    Status,
    Finish,
    Reset,
    Undo,
    Reload,
    /// An observed part from an external vision process (the built-in one uses the same
    /// path inside the daemon).
    Add {
        part: ObservedPart,
    },
    /// Test hook, honoured only when `TEACHCELL_TEST_HOOKS=1`: block the main loop.
    Stall {
        seconds: f64,
    },
    /// Test hook, honoured only when `TEACHCELL_TEST_HOOKS=1`: the daemon aborts when the
    /// camera next reports a part, before journalling it — a crash at the worst moment.
    CrashOnPart,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Response {
    pub ok: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub status: Option<serde_json::Value>,
}

impl Response {
    pub fn ok(message: impl Into<String>) -> Response {
        Response {
            ok: true,
            error: None,
            message: Some(message.into()),
            status: None,
        }
    }
    pub fn err(error: impl Into<String>) -> Response {
        Response {
            ok: false,
            error: Some(error.into()),
            message: None,
            status: None,
        }
    }
}

/// A request on its way to the main loop, with the way back.
pub type Command = (Request, oneshot::Sender<Response>);

/// Binds the socket (replacing a stale one from a previous run) with mode 0660.
pub fn bind(path: &Path) -> std::io::Result<UnixListener> {
    use std::os::unix::fs::PermissionsExt;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    match std::fs::remove_file(path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e),
    }
    let l = UnixListener::bind(path)?;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o660))?;
    Ok(l)
}

/// Accepts clients until the channel closes; each client may send many requests.
pub async fn serve(listener: UnixListener, tx: mpsc::Sender<Command>) {
    loop {
        let Ok((stream, _)) = listener.accept().await else {
            continue;
        };
        let tx = tx.clone();
        tokio::spawn(async move {
            if let Err(e) = client(stream, tx).await {
                tracing::debug!("control client: {e}");
            }
        });
    }
}

async fn client(stream: UnixStream, tx: mpsc::Sender<Command>) -> std::io::Result<()> {
    let (r, mut w) = stream.into_split();
    let mut r = BufReader::new(r);
    let mut line = Vec::new();
    loop {
        line.clear();
        let n = read_line_limited(&mut r, &mut line).await?;
        if n == 0 {
            return Ok(());
        }
        let resp = if line.len() > MAX_REQUEST {
            Response::err(format!("request longer than {MAX_REQUEST} bytes"))
        } else {
            match serde_json::from_slice::<Request>(&line) {
                Err(e) => Response::err(bad_request(&e)),
                Ok(req) => {
                    let (otx, orx) = oneshot::channel();
                    if tx.send((req, otx)).await.is_err() {
                        Response::err("the daemon is shutting down")
                    } else {
                        orx.await
                            .unwrap_or_else(|_| Response::err("the daemon is shutting down"))
                    }
                }
            }
        };
        let mut out = serde_json::to_vec(&resp).expect("responses serialise");
        out.push(b'\n');
        w.write_all(&out).await?;
        if line.len() > MAX_REQUEST {
            return Ok(());
        }
    }
}

/// Reads one line (without its newline) but keeps at most MAX_REQUEST + 1 bytes of it.
async fn read_line_limited<R: AsyncBufReadExt + Unpin>(
    r: &mut R,
    out: &mut Vec<u8>,
) -> std::io::Result<usize> {
    let mut total = 0;
    loop {
        let buf = r.fill_buf().await?;
        if buf.is_empty() {
            return Ok(total);
        }
        let (chunk, done) = match buf.iter().position(|&b| b == b'\n') {
            Some(i) => (&buf[..i], Some(i + 1)),
            None => (buf, None),
        };
        if out.len() <= MAX_REQUEST {
            let room = MAX_REQUEST + 1 - out.len();
            out.extend_from_slice(&chunk[..chunk.len().min(room)]);
        }
        let used = done.unwrap_or(buf.len());
        total += used;
        r.consume(used);
        if done.is_some() {
            return Ok(total);
        }
    }
}

/// What a request that does not parse is told. serde lists every command it knows, the
/// test hooks among them; the operator is shown only theirs.
fn bad_request(e: &serde_json::Error) -> String {
    let msg = e.to_string();
    match msg.split_once(", expected one of") {
        Some((head, _)) if head.starts_with("unknown variant") => format!(
            "bad request: {head}: the commands are status, finish, reset, undo, reload and add"
        ),
        _ => format!("bad request: {msg}"),
    }
}

#[derive(Debug, thiserror::Error)]
pub enum CtlError {
    #[error("{path}: cannot connect ({cause}); is the daemon running?")]
    Connect { path: String, cause: std::io::Error },
    #[error("{path}: {cause}")]
    Io { path: String, cause: std::io::Error },
    #[error("{path}: the daemon closed the connection without answering")]
    Closed { path: String },
    #[error("{path}: unreadable answer: {message}")]
    BadAnswer { path: String, message: String },
    #[error("{path}: no answer within {timeout:?}")]
    Timeout { path: String, timeout: Duration },
}

/// The client side: one request, one response, within `timeout`.
pub async fn request(path: &Path, req: &Request, timeout: Duration) -> Result<Response, CtlError> {
    let name = path.display().to_string();
    let io = |cause| CtlError::Io {
        path: name.clone(),
        cause,
    };
    let fut = async {
        let stream = UnixStream::connect(path)
            .await
            .map_err(|cause| CtlError::Connect {
                path: name.clone(),
                cause,
            })?;
        let (r, mut w) = stream.into_split();
        let mut line = serde_json::to_vec(req).expect("requests serialise");
        line.push(b'\n');
        w.write_all(&line).await.map_err(io)?;
        let mut r = BufReader::new(r);
        let mut resp = String::new();
        r.read_line(&mut resp).await.map_err(io)?;
        if resp.is_empty() {
            return Err(CtlError::Closed { path: name.clone() });
        }
        serde_json::from_str::<Response>(&resp).map_err(|e| CtlError::BadAnswer {
            path: name.clone(),
            message: e.to_string(),
        })
    };
    tokio::time::timeout(timeout, fut)
        .await
        .map_err(|_| CtlError::Timeout {
            path: name.clone(),
            timeout,
        })?
}
