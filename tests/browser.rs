//! The live view in a real browser: Debian's Chromium, headless, driven over the Chrome
//! DevTools protocol. The page must load, show the parts of a running demonstration, and
//! update by itself when a part is added. Every wait is for a condition, bounded; nothing
//! guesses at timing. A screenshot is kept in target/browser/live.png.
//!
//! Needs `chromium` on PATH (.ci/run installs it when missing). Set
//! TEACHCELL_NO_BROWSER=1 to skip on a machine without it.
//!
//! This file is the test binary's root: finding Chromium and the bounded wait every step
//! uses; `cdp` the DevTools client and the browser it drives, `report_live` the live view's
//! server run in this process, `daemon_live` the daemon's own live view end to end.

#[path = "browser/cdp.rs"]
mod cdp;
mod common;
#[path = "browser/daemon_live.rs"]
mod daemon_live;
#[path = "browser/report_live.rs"]
mod report_live;

use std::path::PathBuf;
use std::time::{Duration, Instant};

const WAIT: Duration = Duration::from_secs(90);

fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join("chromium"))
        .find(|p| p.is_file())
}

/// Polls `f` until it is true, at most `WAIT`; whether it came true (for a caller that
/// says more than `wait_for` can when it did not).
fn within_wait(mut f: impl FnMut() -> bool) -> bool {
    let start = Instant::now();
    while !f() {
        if start.elapsed() >= WAIT {
            return false;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    true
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
