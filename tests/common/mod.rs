//! What several integration tests share: a scratch directory per test, a free port, the
//! daemon's command line.
//! Each test binary compiles its own copy and uses some of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// A test's scratch directory: made empty, removed when the test passes, kept for a look
/// when it fails.
pub struct Scratch(PathBuf);

impl Scratch {
    /// `teachcell-<label>-<pid>` under the system's temporary directory; `label` names the
    /// test, so tests running at once do not share one.
    pub fn new(label: &str) -> Scratch {
        let d = std::env::temp_dir().join(format!("teachcell-{label}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Scratch(d)
    }
}

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A loopback port nothing listens on when asked (the system's choice), for a server the
/// test starts.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `teachcell run --config <dir>/cell.toml` as the tests start it: outside systemd (the
/// variables systemd sets, which the test's own environment may carry, removed), with no
/// stdin or stdout. The caller adds where stderr goes and anything of its own.
pub fn daemon_command(dir: &Path) -> std::process::Command {
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_teachcell"));
    cmd.args(["run", "--config"])
        .arg(dir.join("cell.toml"))
        .env_remove("STATE_DIRECTORY")
        .env_remove("RUNTIME_DIRECTORY")
        .env_remove("NOTIFY_SOCKET")
        .env_remove("WATCHDOG_USEC")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null());
    cmd
}
