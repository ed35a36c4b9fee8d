//! `teachcell soak`: demonstration after demonstration against one daemon — the stepped
//! camera replays a scenario, the operator finishes it, the virtual controller runs the
//! module, the operator starts the next — while the daemon's resident memory and open
//! file descriptors are sampled between demonstrations. An always-on station must not
//! grow in either, so after a warm-up any growth beyond the noise is a failure.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use serde_json::json;

use crate::cli_demo::Station;

/// Memory the daemon may gain between the start and the end of the soak (after warm-up)
/// before it counts as growth: the allocator's own drift, not a leak.
const RSS_SLACK_KB: u64 = 2048;

struct Sample {
    rss_kb: u64,
    fds: usize,
    seconds: f64,
}

fn rss_kb(pid: u32) -> anyhow::Result<u64> {
    let path = format!("/proc/{pid}/status");
    let s = std::fs::read_to_string(&path).with_context(|| path.clone())?;
    s.lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .with_context(|| format!("{path}: no VmRSS"))
}

/// Open descriptors of the daemon at rest. A connection the daemon has not closed yet
/// would count, so the smallest of a few reads is taken.
fn fds(pid: u32) -> anyhow::Result<usize> {
    let path = format!("/proc/{pid}/fd");
    let mut least = usize::MAX;
    for _ in 0..3 {
        let n = std::fs::read_dir(&path)
            .with_context(|| path.clone())?
            .count();
        least = least.min(n);
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(least)
}

fn median(mut v: Vec<u64>) -> u64 {
    v.sort_unstable();
    v[v.len() / 2]
}

pub fn soak(demos: usize, scenario: Option<&Path>, every: usize) -> anyhow::Result<()> {
    if demos == 0 {
        bail!("--demos must be at least 1");
    }
    let station = Station::start(scenario, "soak")?;
    let pid = station.daemon_pid;
    println!(
        "teachcell soak: {demos} demonstrations of {} ({} parts); state and logs in {}",
        station.scenario_path.display(),
        station.parts,
        station.dir.display()
    );
    let start = Instant::now();
    let mut samples = Vec::with_capacity(demos);
    let mut last_counters = serde_json::Value::Null;
    for i in 1..=demos {
        let t = Instant::now();
        let outcome = station.replay().and_then(|()| station.finish());
        let v = match outcome {
            Ok(v) => v,
            Err(e) => {
                let dir = station.dir.clone();
                station.stop(false);
                bail!("demonstration {i}: {e:#} (logs in {})", dir.display());
            }
        };
        if !v.all_ok {
            let dir = station.dir.clone();
            station.stop(false);
            bail!(
                "demonstration {i} ({}): not every part placed:\n  {}\n(logs in {})",
                v.demo,
                v.lines.join("\n  "),
                dir.display()
            );
        }
        last_counters = station.status()?["counters"].clone();
        station.ctl(json!({"cmd": "reset"}))?;
        let s = Sample {
            rss_kb: rss_kb(pid)?,
            fds: fds(pid)?,
            seconds: t.elapsed().as_secs_f64(),
        };
        if i == 1 || i % every.max(1) == 0 || i == demos {
            println!(
                "  demonstration {i:5}: daemon {:7.1} MB resident, {:3} open descriptors, {:.2} s",
                s.rss_kb as f64 / 1024.0,
                s.fds,
                s.seconds
            );
        }
        samples.push(s);
    }
    station.stop(true);

    // Warm-up: the first tenth (at least one demonstration) fills caches and pools.
    let warm = (demos / 10).max(1).min(demos - 1);
    let tenth = ((demos - warm) / 10).max(1);
    let early = median(
        samples[warm..warm + tenth]
            .iter()
            .map(|s| s.rss_kb)
            .collect(),
    );
    let late = median(samples[demos - tenth..].iter().map(|s| s.rss_kb).collect());
    // Descriptors open for a moment (the controller's connection closing as the next
    // demonstration starts) are not growth: compare medians, and say how often and how
    // far the count stood above the start.
    let fds_early = median(
        samples[warm..warm + tenth]
            .iter()
            .map(|s| s.fds as u64)
            .collect(),
    ) as usize;
    let fds_late = median(
        samples[demos - tenth..]
            .iter()
            .map(|s| s.fds as u64)
            .collect(),
    ) as usize;
    let fds_max = samples[warm..].iter().map(|s| s.fds).max().unwrap_or(0);
    let fds_above = samples[warm..].iter().filter(|s| s.fds > fds_early).count();
    let mut secs: Vec<u64> = samples
        .iter()
        .map(|s| (s.seconds * 1000.0) as u64)
        .collect();
    secs.sort_unstable();
    println!(
        "teachcell soak: {demos} demonstrations in {:.0} s (median {:.2} s each)",
        start.elapsed().as_secs_f64(),
        secs[secs.len() / 2] as f64 / 1000.0
    );
    println!("  daemon counters at the last demonstration: {last_counters}");
    println!(
        "  resident memory after warm-up {:.1} MB, at the end {:.1} MB (median of {tenth} each)",
        early as f64 / 1024.0,
        late as f64 / 1024.0
    );
    println!(
        "  open descriptors after warm-up {fds_early}, at the end {fds_late} (median of {tenth} each); \
         above {fds_early} in {fds_above} of {} samples, at most {fds_max}",
        demos - warm
    );
    let mut failed = Vec::new();
    if fds_late > fds_early {
        failed.push(format!(
            "open descriptors grew from {fds_early} to {fds_late}"
        ));
    }
    if late > early + RSS_SLACK_KB {
        failed.push(format!(
            "resident memory grew by {:.1} MB",
            (late - early) as f64 / 1024.0
        ));
    }
    if failed.is_empty() {
        println!("teachcell soak: no growth in memory or open descriptors");
        Ok(())
    } else {
        bail!("{}", failed.join("; "))
    }
}
