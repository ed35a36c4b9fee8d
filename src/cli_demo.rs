//! `teachcell demo` and `teachcell soak`: the whole teach station on built-in defaults, as
//! separate processes talking over their real channels — the synthetic camera over iceoryx2,
//! the daemon, and the virtual controller over TCP. `demo` replays the 7-part task of the
//! paper's real-world experiment (scenario t7_real_task) once, finishes it, and judges where
//! every part ended up; `soak` does the same demonstration after demonstration against one
//! daemon and watches its memory and open descriptors.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context};
use serde_json::{json, Value};
use teachcell::plan::PoseRecord;

/// Where the repository's files are: beside the binary's sources when run with cargo,
/// else the working directory.
fn root() -> PathBuf {
    let built = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    if built.join("config/cell.toml").exists() {
        built
    } else {
        PathBuf::from(".")
    }
}

pub(crate) struct Children(Vec<(&'static str, Child)>);

impl Drop for Children {
    fn drop(&mut self) {
        for (_, c) in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn ctl(sock: &Path, req: Value) -> anyhow::Result<Value> {
    let mut s = UnixStream::connect(sock).with_context(|| format!("{}", sock.display()))?;
    s.set_read_timeout(Some(Duration::from_secs(120)))?;
    let mut line = serde_json::to_vec(&req)?;
    line.push(b'\n');
    s.write_all(&line)?;
    let mut resp = String::new();
    BufReader::new(s).read_line(&mut resp)?;
    Ok(serde_json::from_str(&resp)?)
}

fn status(sock: &Path) -> anyhow::Result<Value> {
    Ok(ctl(sock, json!({"cmd": "status"}))?["status"].clone())
}

fn wait_for(
    what: &str,
    limit: Duration,
    mut cond: impl FnMut() -> anyhow::Result<bool>,
) -> anyhow::Result<()> {
    let t = Instant::now();
    loop {
        if cond().unwrap_or(false) {
            return Ok(());
        }
        if t.elapsed() > limit {
            bail!("timed out after {limit:?} waiting for {what}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The station's three processes for one run of `demo` or `soak`, in a scratch directory.
pub(crate) struct Station {
    pub dir: PathBuf,
    pub sock: PathBuf,
    pub camera: String,
    pub scenario_path: PathBuf,
    pub parts: usize,
    pub daemon_pid: u32,
    bin: PathBuf,
    children: Children,
}

/// How one demonstration ended: the recognised relations, the module, and per part where
/// the simulated execution put it.
pub(crate) struct Verdict {
    pub demo: String,
    pub relations: Vec<String>,
    pub module: Option<PathBuf>,
    pub rss_kb: Option<u64>,
    /// One line per part of the result: id, type, distance, angle, placed or not.
    pub lines: Vec<String>,
    pub all_ok: bool,
}

impl Station {
    /// Writes the daemon's configuration for this scenario's camera and starts the virtual
    /// controller and the daemon; returns once the control socket answers.
    pub fn start(scenario: Option<&Path>, tag: &str) -> anyhow::Result<Station> {
        let root = root();
        let bin = std::env::current_exe()?;
        let dir = std::env::temp_dir().join(format!("teachcell-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let port = std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port();
        let camera = format!("{tag}{}", std::process::id());
        let scenario_path = scenario
            .map(Path::to_path_buf)
            .unwrap_or_else(|| root.join("tests/data/scenarios/t7_real_task.toml"));
        let scenario =
            teachcell::camsim::Scenario::load(&scenario_path).map_err(|e| anyhow!("{e}"))?;
        for w in &scenario.unread {
            eprintln!("warning: {w}");
        }
        let cam = &scenario.camera;
        let q = PoseRecord::from_pose(&cam.world_from_camera);

        // The repository's cell with the daemon's sections for this run.
        let cell = teachcell::cell::cell_without_daemon(
            &std::fs::read_to_string(root.join("config/cell.toml"))?,
            &root,
        );
        let config = format!(
            "{cell}\n[daemon]\ncatalog = {:?}\nclassifier = {:?}\nstate_dir = {:?}\ncamera = {camera:?}\ndemo_name = {tag:?}\n\
             [[daemon.fixed]]\nid = \"plate\"\ntype = \"baseplate\"\npose = {{ t = [0, 0, 0], q = [1, 0, 0, 0] }}\n\
             [daemon.camera_model]\ncamera_id = {}\nwidth = {}\nheight = {}\nfx = {}\nfy = {}\ncx = {}\ncy = {}\n\
             world_from_camera = {{ t = {:?}, q = {:?} }}\n\
             [controller]\naddress = \"127.0.0.1:{port}\"\nretry_initial_s = 0.2\nretry_max_s = 2\n",
            root.join("config/parts.toml").display().to_string(),
            root.join("config/classifier.json").display().to_string(),
            dir.join("state").display().to_string(),
            cam.camera_id,
            cam.width,
            cam.height,
            cam.fx,
            cam.fy,
            cam.cx,
            cam.cy,
            q.t,
            q.q,
        );
        let config_path = dir.join("cell.toml");
        std::fs::write(&config_path, config)?;

        let mut children = Children(Vec::new());
        let sim = Command::new(&bin)
            .args(["sim", "--listen", &format!("127.0.0.1:{port}")])
            .arg("--config")
            .arg(root.join("config/cell.toml"))
            .arg("--catalog")
            .arg(root.join("config/parts.toml"))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log(&dir, "sim")?)
            .spawn()?;
        children.0.push(("sim", sim));
        let daemon = Command::new(&bin)
            .args(["run", "--config"])
            .arg(&config_path)
            .env_remove("NOTIFY_SOCKET")
            .env_remove("STATE_DIRECTORY")
            .env_remove("RUNTIME_DIRECTORY")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log(&dir, "daemon")?)
            .spawn()?;
        let daemon_pid = daemon.id();
        children.0.push(("daemon", daemon));
        let sock = dir.join("state/ctl.sock");
        wait_for(
            "the daemon's control socket",
            Duration::from_secs(60),
            || Ok(UnixStream::connect(&sock).is_ok()),
        )?;
        Ok(Station {
            dir,
            sock,
            camera,
            scenario_path,
            parts: scenario.parts.len(),
            daemon_pid,
            bin,
            children,
        })
    }

    /// Plays the scenario once on the stepped camera and waits until the daemon has all
    /// its parts and the camera has ended (so no frame of this run reaches the next).
    pub fn replay(&self) -> anyhow::Result<()> {
        let mut camsim = Command::new(&self.bin)
            .args([
                "camsim",
                "--stepped",
                "--camera",
                &self.camera,
                "--scenario",
            ])
            .arg(&self.scenario_path)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log(&self.dir, "camsim")?)
            .spawn()?;
        let n = self.parts;
        let seen = wait_for(
            &format!("the camera's {n} parts"),
            Duration::from_secs(300),
            || {
                Ok(status(&self.sock)?["parts"]
                    .as_array()
                    .map_or(0, |p| p.len())
                    >= n)
            },
        );
        if seen.is_err() {
            let _ = camsim.kill();
        }
        let ended = camsim.wait()?;
        seen?;
        if !ended.success() {
            bail!("the camera ended with {ended}");
        }
        Ok(())
    }

    pub fn status(&self) -> anyhow::Result<Value> {
        status(&self.sock)
    }

    pub fn ctl(&self, req: Value) -> anyhow::Result<Value> {
        let r = ctl(&self.sock, req.clone())?;
        if r["ok"] != true {
            bail!("{}: {}", req["cmd"], r["error"]);
        }
        Ok(r)
    }

    /// The operator's finish; waits for the controller's verdict and judges every part the
    /// simulated execution placed against the refined result.
    pub fn finish(&self) -> anyhow::Result<Verdict> {
        self.ctl(json!({"cmd": "finish"}))?;
        wait_for("the controller's verdict", Duration::from_secs(300), || {
            Ok(!status(&self.sock)?["last_execution"].is_null())
        })?;
        let st = status(&self.sock)?;
        let demo = st["demo"].as_str().unwrap_or_default().to_string();
        let programs = self.dir.join("state/programs");
        let result_path = programs.join(format!("{demo}.result.json"));
        let result = teachcell::scene::parse_result(
            &std::fs::read_to_string(&result_path)?,
            &result_path.display().to_string(),
        )?;
        let relations = result.relations.iter().map(ToString::to_string).collect();
        // The newest module is this demonstration's (each has its own name).
        let module = std::fs::read_dir(&programs)?
            .flatten()
            .filter(|e| e.path().extension().is_some_and(|x| x == "mod"))
            .max_by_key(|e| e.metadata().and_then(|m| m.modified()).ok())
            .map(|e| e.path());
        let exec = &st["last_execution"];
        if exec["ok"] != true {
            bail!(
                "the controller did not run the module through: {}",
                exec["detail"]
            );
        }
        let report = &exec["report"];
        if !report.is_object() {
            bail!("the controller's report is not the sim's: {exec}");
        }
        let catalog_path = root().join("config/parts.toml");
        let catalog = teachcell::catalog::parse_catalog(
            &std::fs::read_to_string(&catalog_path)?,
            &catalog_path.display().to_string(),
        )?;
        // Each placed part against the refined pose of the part of its type nearest to it.
        let mut free: Vec<_> = result.parts.iter().filter(|p| !p.fixed).collect();
        let mut all_ok = true;
        let mut lines = Vec::new();
        for got in report["parts"].as_array().into_iter().flatten() {
            let pose: PoseRecord = serde_json::from_value(got["pose"].clone())?;
            let pose = pose.to_pose();
            let ty = got["type"].as_str().unwrap_or("");
            let best = free
                .iter()
                .enumerate()
                .filter(|(_, p)| p.type_name == ty)
                .map(|(i, p)| {
                    // A part placed turned by one of its symmetries is placed.
                    let (dt, dr) = catalog
                        .type_index(ty)
                        .map(|t| catalog.types[t].symmetric_error(&p.world_from_part, &pose))
                        .unwrap_or((f64::INFINITY, f64::INFINITY));
                    (i, dt, dr)
                })
                .min_by(|a, b| a.1.total_cmp(&b.1));
            match best {
                Some((i, dt, dr)) => {
                    let ok = dt <= 0.1 && dr <= 0.1 && got["held"] == false;
                    all_ok &= ok;
                    lines.push(format!(
                        "{:<10} {:<8} {:.4} mm {:.4} deg  {}",
                        free[i].id,
                        ty,
                        dt,
                        dr,
                        if ok { "placed" } else { "OFF" }
                    ));
                    free.remove(i);
                }
                None => {
                    all_ok = false;
                    lines.push(format!("{ty}: placed but matches no part of the result"));
                }
            }
        }
        for p in &free {
            all_ok = false;
            lines.push(format!("{:<10} {:<8} never placed", p.id, p.type_name));
        }
        Ok(Verdict {
            demo,
            relations,
            module,
            rss_kb: st["rss_kb"].as_u64(),
            lines,
            all_ok,
        })
    }

    /// Stops the processes; keeps the directory (logs) unless `remove`.
    pub fn stop(self, remove: bool) {
        let dir = self.dir.clone();
        drop(self.children);
        if remove {
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
}

fn log(dir: &Path, name: &str) -> anyhow::Result<Stdio> {
    Ok(std::fs::File::create(dir.join(format!("{name}.log")))?.into())
}

pub fn demo(scenario: Option<&Path>, keep: bool) -> anyhow::Result<()> {
    let station = Station::start(scenario, "demo")?;
    println!(
        "teachcell demo: state and logs in {}",
        station.dir.display()
    );
    println!(
        "  virtual controller and daemon ready, camera {:?} starting",
        station.camera
    );
    station.replay()?;
    let st = station.status()?;
    println!("  {} parts recognised:", station.parts);
    for p in st["parts"].as_array().into_iter().flatten() {
        println!(
            "    {:<10} {}",
            p["id"].as_str().unwrap_or(""),
            p["type"].as_str().unwrap_or("")
        );
    }
    let v = station.finish()?;
    println!("  relations recognised ({}):", v.relations.len());
    for r in &v.relations {
        println!("    {r}");
    }
    println!(
        "  RAPID module: {}",
        v.module
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or("(none)".into())
    );
    if let Some(kb) = v.rss_kb {
        println!("  daemon resident memory: {:.1} MB", kb as f64 / 1024.0);
    }
    println!("  simulated execution, per part (tolerance 0.1 mm, 0.1 deg):");
    for l in &v.lines {
        println!("    {l}");
    }
    let dir = station.dir.clone();
    station.stop(v.all_ok && !keep);
    if v.all_ok {
        if keep {
            println!("  the demo's directory is kept: {}", dir.display());
        } else {
            println!("  (the demo's directory, module included, is removed; --keep keeps it)");
        }
        println!("teachcell demo: every part placed within tolerance");
        Ok(())
    } else {
        bail!(
            "some parts were not placed within tolerance (logs in {})",
            dir.display()
        )
    }
}
