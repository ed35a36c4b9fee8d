//! The tokio client: connect, send a module, follow it to its end.
//!
//! Safety rule: a module is resent only while the server cannot have run it, i.e. before
//! COMMIT went out. Connection loss, timeouts and BUSY before that are retried with
//! exponential backoff; anything after it is reported (`LostAfterCommit`, `Timeout` in the
//! load or run phase) and never retried, so nothing runs twice.

use super::io::{read_frame, write_all, ReadError};
use super::protocol::{
    self, decode_commit, decode_progress, decode_status, encode, encode_commit, Adler, Begin,
    ErrorKind, ErrorMsg, Frame, MsgType, ServerState, MAX_MODULE, MAX_NAME,
};
use std::time::Duration;
use tokio::net::TcpStream;

#[derive(Debug, Clone)]
pub struct ClientConfig {
    pub connect_timeout: Duration,
    /// For a reply to PING, STATUS, BEGIN, COMMIT (loading included).
    pub reply_timeout: Duration,
    /// Longest silence while a module runs (the server reports progress as it goes).
    pub progress_timeout: Duration,
    /// Attempts in all, first one included.
    pub attempts: u32,
    pub backoff_initial: Duration,
    pub backoff_max: Duration,
}

impl Default for ClientConfig {
    fn default() -> Self {
        ClientConfig {
            connect_timeout: Duration::from_secs(5),
            reply_timeout: Duration::from_secs(30),
            progress_timeout: Duration::from_secs(120),
            attempts: 4,
            backoff_initial: Duration::from_millis(200),
            backoff_max: Duration::from_secs(5),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Connect,
    Query,
    Begin,
    Transfer,
    /// COMMIT sent, waiting for LOADED.
    Load,
    /// LOADED received, waiting for DONE.
    Run,
}

#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    #[error("cannot reach {addr}: {last}{}", attempts_note(*.attempts))]
    Unreachable {
        addr: String,
        attempts: u32,
        last: String,
    },
    #[error("connection lost during {phase:?}, before the module was committed: nothing ran")]
    Disconnected { phase: Phase },
    #[error("connection lost after COMMIT: the module may have run; it is not resent")]
    LostAfterCommit,
    #[error("no reply within {timeout:?} during {phase:?}")]
    Timeout { phase: Phase, timeout: Duration },
    #[error("malformed frame from the server during {phase:?}: {msg}")]
    BadReply { phase: Phase, msg: String },
    #[error("unexpected {got:?} from the server during {phase:?}")]
    UnexpectedReply { phase: Phase, got: MsgType },
    #[error("the server refused a frame: {0}")]
    ServerProtocol(String),
    #[error("module of {size} bytes is over the limit of {max}")]
    TooLarge { size: usize, max: u32 },
    #[error("the server received another length than announced: {0}")]
    LengthMismatch(String),
    #[error("the server computed another checksum: {0}")]
    ChecksumMismatch(String),
    #[error("the server timed out waiting for us: {0}")]
    ServerTimeout(String),
    #[error("the server is busy: {0}")]
    Busy(String),
    #[error("the module did not load (errno {errno}): {msg}")]
    LoadFailed { errno: i32, msg: String },
    #[error("the module stopped with an error (errno {errno}): {msg}")]
    RunFailed {
        errno: i32,
        msg: String,
        /// The sim's execution report up to the error, when it sent one.
        report: Option<String>,
    },
    #[error("the server failed internally: {0}")]
    ServerInternal(String),
    #[error("module name {0:?} or entry is not a RAPID identifier of at most 32 characters")]
    BadName(String),
    #[error("i/o error during {phase:?}: {source}")]
    Io {
        phase: Phase,
        source: std::io::Error,
    },
}

/// A caller that retries on its own (the daemon, one attempt a call) counts its attempts
/// itself; only the client's own retries are worth naming.
fn attempts_note(attempts: u32) -> String {
    if attempts > 1 {
        format!(" ({attempts} attempts)")
    } else {
        String::new()
    }
}

impl ClientError {
    /// True when the server cannot have run the module (the failure came before COMMIT):
    /// sending it again is safe.
    pub fn nothing_ran(&self) -> bool {
        self.retryable()
    }

    fn retryable(&self) -> bool {
        matches!(
            self,
            ClientError::Disconnected { .. }
                | ClientError::Busy(_)
                | ClientError::Unreachable { .. }
                | ClientError::Io {
                    phase: Phase::Connect | Phase::Begin | Phase::Transfer | Phase::Query,
                    ..
                }
                | ClientError::Timeout {
                    phase: Phase::Connect | Phase::Begin | Phase::Transfer | Phase::Query,
                    ..
                }
        )
    }
}

/// A module to send: its text, module name and entry procedure.
#[derive(Debug, Clone)]
pub struct ModuleText {
    pub module: String,
    pub entry: String,
    pub text: String,
}

/// What `run_module_events` reports while a module goes out and runs, in this order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RunEvent<'a> {
    /// An attempt starts (1 for the first): connecting, then BEGIN.
    Attempt(u32),
    /// The server has every byte, with the checksum sent (its RECEIVED).
    Received { bytes: u32, adler: u32 },
    /// COMMIT went out: from here on the module may run, and is never resent.
    Committed,
    /// The module loaded (LOADED); its entry procedure runs.
    Loaded,
    /// A PROGRESS line.
    Progress(&'a str),
}

#[derive(Debug, Clone, PartialEq)]
pub struct RunOutcome {
    pub done: String,
    /// The sim's execution report (JSON); a real controller sends none.
    pub report: Option<String>,
    /// Attempts it took (1 when the first went through).
    pub attempts: u32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Status {
    pub state: ServerState,
    pub runs: u32,
    pub text: String,
}

pub struct Client {
    addr: String,
    cfg: ClientConfig,
}

fn from_error(e: ErrorMsg, report: Option<String>) -> ClientError {
    let t = e.text;
    match e.kind {
        ErrorKind::BadFrame | ErrorKind::Unexpected => ClientError::ServerProtocol(t),
        ErrorKind::TooLarge => ClientError::ServerProtocol(format!("too large: {t}")),
        ErrorKind::LengthMismatch => ClientError::LengthMismatch(t),
        ErrorKind::ChecksumMismatch => ClientError::ChecksumMismatch(t),
        ErrorKind::Timeout => ClientError::ServerTimeout(t),
        ErrorKind::Busy => ClientError::Busy(t),
        ErrorKind::LoadFailed => ClientError::LoadFailed {
            errno: e.errno,
            msg: t,
        },
        ErrorKind::RunFailed => ClientError::RunFailed {
            errno: e.errno,
            msg: t,
            report,
        },
        ErrorKind::Internal => ClientError::ServerInternal(t),
    }
}

impl Client {
    pub fn new(addr: impl Into<String>, cfg: ClientConfig) -> Client {
        Client {
            addr: addr.into(),
            cfg,
        }
    }

    fn backoff(&self, attempt: u32) -> Duration {
        let f = 2u32.saturating_pow(attempt.saturating_sub(1).min(16));
        (self.cfg.backoff_initial * f).min(self.cfg.backoff_max)
    }

    async fn connect(&self) -> Result<TcpStream, ClientError> {
        match tokio::time::timeout(self.cfg.connect_timeout, TcpStream::connect(&self.addr)).await {
            Ok(Ok(s)) => {
                s.set_nodelay(true).ok();
                Ok(s)
            }
            Ok(Err(e)) => Err(ClientError::Unreachable {
                addr: self.addr.clone(),
                attempts: 1,
                last: e.to_string(),
            }),
            Err(_) => Err(ClientError::Unreachable {
                addr: self.addr.clone(),
                attempts: 1,
                last: format!("no connection within {:?}", self.cfg.connect_timeout),
            }),
        }
    }

    async fn with_retries<T, F, Fut>(&self, mut f: F) -> Result<(T, u32), ClientError>
    where
        F: FnMut() -> Fut,
        Fut: std::future::Future<Output = Result<T, ClientError>>,
    {
        let attempts = self.cfg.attempts.max(1);
        let mut last = None;
        for attempt in 0..attempts {
            if attempt > 0 {
                tokio::time::sleep(self.backoff(attempt)).await;
            }
            match f().await {
                Ok(v) => return Ok((v, attempt + 1)),
                Err(e) if e.retryable() => last = Some(e),
                Err(e) => return Err(e),
            }
        }
        Err(gave_up(last, attempts))
    }

    async fn read(
        &self,
        s: &mut TcpStream,
        phase: Phase,
        timeout: Duration,
    ) -> Result<Frame, ClientError> {
        read_frame(s, timeout).await.map_err(|e| match e {
            ReadError::Closed | ReadError::Truncated => match phase {
                Phase::Load | Phase::Run => ClientError::LostAfterCommit,
                _ => ClientError::Disconnected { phase },
            },
            ReadError::Timeout(t) => ClientError::Timeout { phase, timeout: t },
            ReadError::Frame(f) => ClientError::BadReply {
                phase,
                msg: f.to_string(),
            },
            ReadError::Io(source) => match phase {
                Phase::Load | Phase::Run => ClientError::LostAfterCommit,
                _ => ClientError::Io { phase, source },
            },
        })
    }

    async fn write(
        &self,
        s: &mut TcpStream,
        bytes: &[u8],
        phase: Phase,
    ) -> Result<(), ClientError> {
        write_all(s, bytes, self.cfg.reply_timeout)
            .await
            .map_err(|source| match source.kind() {
                std::io::ErrorKind::TimedOut => ClientError::Timeout {
                    phase,
                    timeout: self.cfg.reply_timeout,
                },
                std::io::ErrorKind::BrokenPipe
                | std::io::ErrorKind::ConnectionReset
                | std::io::ErrorKind::ConnectionAborted => ClientError::Disconnected { phase },
                _ => ClientError::Io { phase, source },
            })
    }

    fn error_of(frame: &Frame, phase: Phase, report: Option<String>) -> ClientError {
        if frame.ty != MsgType::Error {
            return ClientError::UnexpectedReply {
                phase,
                got: frame.ty,
            };
        }
        match ErrorMsg::decode(&frame.payload) {
            Ok(e) => from_error(e, report),
            Err(f) => ClientError::BadReply {
                phase,
                msg: f.to_string(),
            },
        }
    }

    /// PING: the server's self-description.
    pub async fn ping(&self) -> Result<String, ClientError> {
        self.with_retries(|| async {
            let mut s = self.connect().await?;
            self.write(&mut s, &encode(MsgType::Ping, &[]), Phase::Query)
                .await?;
            let f = self
                .read(&mut s, Phase::Query, self.cfg.reply_timeout)
                .await?;
            if f.ty != MsgType::Pong {
                return Err(Self::error_of(&f, Phase::Query, None));
            }
            Ok(String::from_utf8_lossy(&f.payload).into_owned())
        })
        .await
        .map(|(v, _)| v)
    }

    pub async fn status(&self) -> Result<Status, ClientError> {
        self.with_retries(|| async {
            let mut s = self.connect().await?;
            self.write(&mut s, &encode(MsgType::Status, &[]), Phase::Query)
                .await?;
            let f = self
                .read(&mut s, Phase::Query, self.cfg.reply_timeout)
                .await?;
            if f.ty != MsgType::StatusReply {
                return Err(Self::error_of(&f, Phase::Query, None));
            }
            let (state, runs, text) =
                decode_status(&f.payload).map_err(|e| ClientError::BadReply {
                    phase: Phase::Query,
                    msg: e.to_string(),
                })?;
            Ok(Status { state, runs, text })
        })
        .await
        .map(|(v, _)| v)
    }

    /// Sends `m`, has it loaded and run, and follows it to DONE. `progress` sees each
    /// PROGRESS line as it arrives.
    pub async fn run_module(
        &self,
        m: &ModuleText,
        mut progress: impl FnMut(&str) + Send,
    ) -> Result<RunOutcome, ClientError> {
        self.run_module_events(m, |e| {
            if let RunEvent::Progress(line) = e {
                progress(line)
            }
        })
        .await
    }

    /// `run_module`, telling `events` each step of the protocol as well as each PROGRESS line.
    pub async fn run_module_events(
        &self,
        m: &ModuleText,
        mut events: impl FnMut(RunEvent<'_>) + Send,
    ) -> Result<RunOutcome, ClientError> {
        let ok_name = |s: &str| {
            !s.is_empty()
                && s.len() <= MAX_NAME
                && s.as_bytes()[0].is_ascii_alphabetic()
                && s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_')
        };
        if !ok_name(&m.module) || !ok_name(&m.entry) {
            return Err(ClientError::BadName(format!("{} / {}", m.module, m.entry)));
        }
        if m.text.len() > MAX_MODULE as usize {
            return Err(ClientError::TooLarge {
                size: m.text.len(),
                max: MAX_MODULE,
            });
        }
        let bytes = m.text.as_bytes();
        let mut adler = Adler::default();
        adler.update(bytes);
        let begin = Begin {
            length: bytes.len() as u32,
            checksum: adler.value(),
            module: m.module.clone(),
            entry: m.entry.clone(),
        };
        let attempts = self.cfg.attempts.max(1);
        let mut last = None;
        for attempt in 0..attempts {
            if attempt > 0 {
                tokio::time::sleep(self.backoff(attempt)).await;
            }
            events(RunEvent::Attempt(attempt + 1));
            let once = async {
                let mut s = self.connect().await?;
                self.transfer(&mut s, &begin, bytes, &mut events).await?;
                self.follow(&mut s, &mut events).await
            };
            match once.await {
                Ok((done, report)) => {
                    return Ok(RunOutcome {
                        done,
                        report,
                        attempts: attempt + 1,
                    })
                }
                Err(e) if e.retryable() => last = Some(e),
                Err(e) => return Err(e),
            }
        }
        Err(gave_up(last, attempts))
    }

    /// BEGIN, CHUNKs, COMMIT, LOADED.
    async fn transfer(
        &self,
        s: &mut TcpStream,
        begin: &Begin,
        bytes: &[u8],
        events: &mut (dyn FnMut(RunEvent<'_>) + Send),
    ) -> Result<(), ClientError> {
        self.write(s, &begin.encode(), Phase::Begin).await?;
        let f = self.read(s, Phase::Begin, self.cfg.reply_timeout).await?;
        if f.ty != MsgType::Ready {
            return Err(Self::error_of(&f, Phase::Begin, None));
        }
        for frame in protocol::chunks(MsgType::Chunk, bytes) {
            if let Err(e) = self.write(s, &frame, Phase::Transfer).await {
                // The server may have said why it stopped listening.
                if let Ok(f) = read_frame(s, Duration::from_millis(200)).await {
                    if f.ty == MsgType::Error {
                        return Err(Self::error_of(&f, Phase::Transfer, None));
                    }
                }
                return Err(e);
            }
        }
        // Nothing is committed before the server confirms every byte and its checksum.
        let f = self
            .read(s, Phase::Transfer, self.cfg.reply_timeout)
            .await?;
        if f.ty != MsgType::Received {
            return Err(Self::error_of(&f, Phase::Transfer, None));
        }
        let (len, sum) = decode_commit(&f.payload).map_err(|e| ClientError::BadReply {
            phase: Phase::Transfer,
            msg: e.to_string(),
        })?;
        if len != begin.length || sum != begin.checksum {
            let _ = self
                .write(s, &encode(MsgType::Abort, &[]), Phase::Transfer)
                .await;
            let what = format!(
                "sent {} bytes with Adler-32 0x{:08x}, the server has {len} bytes with 0x{sum:08x}",
                begin.length, begin.checksum
            );
            return Err(if len != begin.length {
                ClientError::LengthMismatch(what)
            } else {
                ClientError::ChecksumMismatch(what)
            });
        }
        events(RunEvent::Received {
            bytes: len,
            adler: sum,
        });
        if let Err(e) = self
            .write(
                s,
                &encode_commit(begin.length, begin.checksum),
                Phase::Transfer,
            )
            .await
        {
            if let Ok(f) = read_frame(s, Duration::from_millis(200)).await {
                if f.ty == MsgType::Error {
                    return Err(Self::error_of(&f, Phase::Transfer, None));
                }
            }
            // Whether the COMMIT left is unknown: treat it as sent.
            return Err(match e {
                ClientError::Disconnected { .. } => ClientError::LostAfterCommit,
                e => e,
            });
        }
        events(RunEvent::Committed);
        let f = self.read(s, Phase::Load, self.cfg.reply_timeout).await?;
        if f.ty != MsgType::Loaded {
            return Err(Self::error_of(&f, Phase::Load, None));
        }
        events(RunEvent::Loaded);
        Ok(())
    }

    /// PROGRESS / REPORT until DONE or ERROR.
    async fn follow(
        &self,
        s: &mut TcpStream,
        events: &mut (dyn FnMut(RunEvent<'_>) + Send),
    ) -> Result<(String, Option<String>), ClientError> {
        let mut report: Option<Vec<u8>> = None;
        loop {
            let f = self.read(s, Phase::Run, self.cfg.progress_timeout).await?;
            match f.ty {
                MsgType::Progress => {
                    let (_, text) =
                        decode_progress(&f.payload).map_err(|e| ClientError::BadReply {
                            phase: Phase::Run,
                            msg: e.to_string(),
                        })?;
                    events(RunEvent::Progress(&text));
                }
                MsgType::Report => report.get_or_insert_with(Vec::new).extend(&f.payload),
                MsgType::Done => {
                    let report = report.map(|r| String::from_utf8_lossy(&r).into_owned());
                    return Ok((String::from_utf8_lossy(&f.payload).into_owned(), report));
                }
                _ => {
                    let report = report.map(|r| String::from_utf8_lossy(&r).into_owned());
                    return Err(Self::error_of(&f, Phase::Run, report));
                }
            }
        }
    }
}

/// The error of the last of `attempts` retryable failures; an unreachable controller's
/// says how many attempts were made.
fn gave_up(last: Option<ClientError>, attempts: u32) -> ClientError {
    match last.expect("at least one attempt") {
        ClientError::Unreachable { addr, last, .. } => ClientError::Unreachable {
            addr,
            attempts,
            last,
        },
        e => e,
    }
}
