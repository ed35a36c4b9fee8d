//! The daemon's own live view, end to end: the sim and `teachcell run` as processes, the
//! camera published from this process on a stepped clock, and the page checked as parts
//! arrive, the plan is sent and verdicts come back. What the operator sees is tested with
//! every process it depends on running.

use std::io::Write;
use std::path::Path;
use std::process::{Child, Command, Stdio};

use super::cdp::{base64_decode, Browser, Cdp};
use super::common::{daemon_command, free_port};
use super::{chromium, wait_for, within_wait, WAIT};

const BIN: &str = env!("CARGO_BIN_EXE_teachcell");

/// A child process of this test, killed when dropped (by its own id, nothing else).
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// One control-socket request to the daemon.
fn ctl(sock: &Path, req: serde_json::Value) -> serde_json::Value {
    use std::io::BufRead;
    let mut s = std::os::unix::net::UnixStream::connect(sock).unwrap();
    s.set_read_timeout(Some(WAIT)).unwrap();
    let mut line = serde_json::to_vec(&req).unwrap();
    line.push(b'\n');
    s.write_all(&line).unwrap();
    let mut resp = String::new();
    std::io::BufReader::new(s).read_line(&mut resp).unwrap();
    serde_json::from_str(&resp).unwrap_or_else(|e| panic!("{e}: {resp:?}"))
}

fn part_ids(sock: &Path) -> Vec<String> {
    let st = ctl(sock, serde_json::json!({"cmd": "status"}));
    st["status"]["parts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["id"].as_str().unwrap().to_string())
        .collect()
}

/// The repository's cell with the daemon's sections for this test: the scenario's camera
/// on `camera`, the controller at `sim_port`, the live view on `live_port`.
fn daemon_config(
    scenario: &teachcell::camsim::Scenario,
    camera: &str,
    sim_port: u16,
    live_port: u16,
) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cell = teachcell::cell::cell_without_daemon(
        &std::fs::read_to_string(root.join("config/cell.toml")).unwrap(),
        root,
    );
    let c = &scenario.camera;
    let q = teachcell::plan::PoseRecord::from_pose(&c.world_from_camera);
    format!(
        "{cell}\n[daemon]\ncatalog = {:?}\nclassifier = {:?}\ncamera = {camera:?}\ndemo_name = \"b\"\nlive_port = {live_port}\n\
         [[daemon.fixed]]\nid = \"plate\"\ntype = \"baseplate\"\npose = {{ t = [0, 0, 0], q = [1, 0, 0, 0] }}\n\
         [daemon.camera_model]\ncamera_id = {}\nwidth = {}\nheight = {}\nfx = {}\nfy = {}\ncx = {}\ncy = {}\n\
         world_from_camera = {{ t = {:?}, q = {:?} }}\n\
         [controller]\naddress = \"127.0.0.1:{sim_port}\"\nconnect_timeout_s = 5\nretry_initial_s = 0.2\nretry_max_s = 1\n",
        root.join("config/parts.toml").display().to_string(),
        root.join("config/classifier.json").display().to_string(),
        c.camera_id, c.width, c.height, c.fx, c.fy, c.cx, c.cy, q.t, q.q,
    )
}

/// Waits until the daemon's camera thread subscribes to `camera`'s frames, so that none of
/// the demonstration's first (still) frames is published before anyone listens.
fn wait_for_subscriber(camera: &str) {
    use iceoryx2::prelude::*;
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap();
    let name = ServiceName::new(&teachcell::frames::service_name(camera)).unwrap();
    let service = node
        .service_builder(&name)
        .publish_subscribe::<[u8]>()
        .user_header::<teachcell::frames::FrameHeader>()
        .open_or_create()
        .unwrap();
    wait_for("the daemon's frame subscriber", || {
        (service.dynamic_config().number_of_subscribers() > 0).then_some(())
    });
}

/// The AOC polygon on the page, as points.
fn aoc_points(page: &mut Cdp) -> Vec<[f64; 2]> {
    let pts = page.eval("(document.querySelector('#frame polygon.aoc') || {getAttribute: () => ''}).getAttribute('points')");
    pts.as_str()
        .unwrap_or("")
        .split_whitespace()
        .filter_map(|p| {
            let (x, y) = p.split_once(',')?;
            Some([x.parse().ok()?, y.parse().ok()?])
        })
        .collect()
}

/// Area and centroid of a simple polygon (shoelace).
fn area_centroid(p: &[[f64; 2]]) -> (f64, [f64; 2]) {
    let (mut a, mut cx, mut cy) = (0.0, 0.0, 0.0);
    for i in 0..p.len() {
        let (q, r) = (p[i], p[(i + 1) % p.len()]);
        let c = q[0] * r[1] - r[0] * q[1];
        a += c;
        cx += (q[0] + r[0]) * c;
        cy += (q[1] + r[1]) * c;
    }
    let a = a / 2.0;
    (a.abs(), [cx / (6.0 * a), cy / (6.0 * a)])
}

#[test]
fn the_daemons_live_view_in_chromium_follows_camera_plan_and_controller() {
    use teachcell::camsim::{CamSim, Scenario};
    use teachcell::frames::FramePublisher;
    if std::env::var_os("TEACHCELL_NO_BROWSER").is_some() {
        eprintln!("TEACHCELL_NO_BROWSER set: browser test skipped");
        return;
    }
    let exe = chromium().expect(
        "chromium not found on PATH: `apt-get install -y chromium` (or set TEACHCELL_NO_BROWSER=1)",
    );
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = root.join(format!("target/browser/daemon-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = Scenario::load(&root.join("tests/data/scenarios/t3_bolted_stick.toml")).unwrap();
    let camera = format!("browser{}", std::process::id());
    let (sim_port, live_port) = (free_port(), free_port());
    std::fs::write(
        dir.join("cell.toml"),
        daemon_config(&scenario, &camera, sim_port, live_port),
    )
    .unwrap();
    let log = |name: &str| std::fs::File::create(dir.join(format!("{name}.log"))).unwrap();
    let sim_proc = Proc(
        Command::new(BIN)
            .args(["sim", "--listen", &format!("127.0.0.1:{sim_port}")])
            .arg("--config")
            .arg(root.join("config/cell.toml"))
            .arg("--catalog")
            .arg(root.join("config/parts.toml"))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log("sim"))
            .spawn()
            .unwrap(),
    );
    let daemon = Proc(daemon_command(&dir).stderr(log("daemon")).spawn().unwrap());
    let sock = dir.join("state/ctl.sock");
    wait_for("the daemon's control socket", || {
        std::os::unix::net::UnixStream::connect(&sock).ok()
    });
    let daemon_log = || std::fs::read_to_string(dir.join("daemon.log")).unwrap_or_default();

    // The camera, in this process: frames on the stepped clock, as many as the test says.
    wait_for_subscriber(&camera);
    let t = scenario.timing;
    let per_part = t.approach_ms + t.dwell_ms + t.retreat_ms + t.still_ms;
    let lead_in = t.lead_in_ms;
    let truth: Vec<_> = scenario.parts.iter().map(|p| p.world_from_part).collect();
    let model = scenario.camera.clone();
    let n_parts = scenario.parts.len();
    let mut sim = CamSim::new(scenario, false);
    let publisher = FramePublisher::open(&camera, sim.payload_len()).unwrap();
    let mut publish_until = |t_ms: f64| {
        while sim.has_next() && sim.time_ms(sim.frame_index()) < t_ms {
            let len = sim.payload_len();
            publisher.publish(len, |buf| sim.render_next(buf)).unwrap();
            // In lock-step, as a stepped camera runs: the daemon takes each frame before the
            // next is sent. Sent faster than a slow machine's daemon takes them, frames were
            // overwritten in its queue and a part could go unseen.
            assert!(
                publisher.wait_consumed(WAIT),
                "the daemon did not take frame {} within {WAIT:?}",
                sim.frame_index() - 1
            );
        }
    };
    // Every part but the last, each to the end of its still time.
    publish_until(lead_in + (n_parts - 1) as f64 * per_part);
    // Said in full if it fails: which parts the daemon has, what its camera counted, its log.
    let daemon_state = || {
        let st = &ctl(&sock, serde_json::json!({"cmd": "status"}))["status"];
        format!(
            "parts {}, frames {}\n{}",
            st["parts"],
            st["frames"],
            daemon_log()
        )
    };
    assert!(
        within_wait(|| part_ids(&sock).len() == n_parts - 1),
        "timed out waiting for the camera's first {} parts in the daemon: {}",
        n_parts - 1,
        daemon_state()
    );
    let url = format!("http://127.0.0.1:{live_port}/");
    let browser = Browser::launch(&exe, &url);
    let mut page = browser.page(&url);
    let labels = "Array.from(new Set(Array.from(document.querySelectorAll('#picture .label')).map(e => e.dataset.part))).join(',')";
    let shows_all = |page: &mut Cdp, ids: &[String]| {
        let shown = page.eval(labels);
        let shown: Vec<&str> = shown.as_str().unwrap_or("").split(',').collect();
        ids.iter()
            .all(|id| shown.contains(&id.as_str()))
            .then_some(())
    };

    // The parts so far, and the frame that showed the last of them with its AOC on it.
    let ids = part_ids(&sock);
    wait_for("the daemon's parts on the page", || {
        shows_all(&mut page, &ids)
    });
    wait_for("the event stream", || {
        (page.eval("events.readyState").as_u64() == Some(1)).then_some(())
    });
    let size = page.eval_await(
        "new Promise(r => { const i = new Image(); i.onload = () => r(i.naturalWidth + 'x' + i.naturalHeight); i.onerror = () => r('no image'); i.src = document.querySelector('#frame image').getAttribute('href'); })",
    );
    assert_eq!(size.as_str(), Some("640x480"), "the camera frame loads");
    let on_part = |pts: &[[f64; 2]], k: usize| {
        let (area, c) = area_centroid(pts);
        let (u, v) = model
            .project(&nalgebra::Point3::from(truth[k].translation.vector))
            .unwrap();
        let d = ((c[0] - (u + 0.5)).powi(2) + (c[1] - (v + 0.5)).powi(2)).sqrt();
        assert!(
            pts.len() >= 3 && area > 100.0 && d < 30.0,
            "the AOC of part {k} ({} points, {area:.0} px², centroid {c:?}) is not on it (at {u:.0}, {v:.0})",
            pts.len()
        );
    };
    let aoc_before = aoc_points(&mut page);
    on_part(&aoc_before, n_parts - 2);
    let note = page.eval("document.getElementById('frame-note').textContent");
    assert!(note.as_str().unwrap().contains("area of change"), "{note}");
    // While the demonstration goes on, the parts so far are planned as a preview.
    let preview = |page: &mut Cdp, n: usize| {
        let steps = page
            .eval("document.querySelectorAll('#plan li').length")
            .as_u64();
        let note = page.eval("document.getElementById('plan-note').textContent");
        (steps == Some(n as u64) && note.as_str().is_some_and(|t| t.contains("preview")))
            .then_some(())
    };
    wait_for("a preview plan of the first parts", || {
        preview(&mut page, n_parts - 1)
    });
    page.eval("window.teachcellMarker = 'same page'");

    // The last part: the same page shows it, and the frame and AOC it was seen in.
    publish_until(f64::INFINITY);
    assert!(
        within_wait(|| part_ids(&sock).len() == n_parts),
        "timed out waiting for the last part in the daemon: {}",
        daemon_state()
    );
    let frames = &ctl(&sock, serde_json::json!({"cmd": "status"}))["status"]["frames"];
    assert_eq!(
        (frames["lost"].as_u64(), frames["dropped"].as_u64()),
        (Some(0), Some(0)),
        "in lock-step the daemon takes every frame: {frames}"
    );
    let ids = part_ids(&sock);
    wait_for("the added part on the page", || shows_all(&mut page, &ids));
    wait_for("the new frame's AOC", || {
        let pts = aoc_points(&mut page);
        (pts != aoc_before).then_some(pts)
    });
    on_part(&aoc_points(&mut page), n_parts - 1);
    wait_for("the preview of every part", || preview(&mut page, n_parts));
    assert_eq!(
        page.eval("window.teachcellMarker").as_str(),
        Some("same page"),
        "the page was reloaded instead of updated"
    );

    // Finish: the plan, then the module's way to the sim, then a verdict per part.
    let r = ctl(&sock, serde_json::json!({"cmd": "finish"}));
    assert_eq!(r["ok"], true, "{r}\n{}", daemon_log());
    wait_for("a verdict for every part", || {
        let n = page
            .eval("document.querySelectorAll('#verdicts li.ok').length")
            .as_u64();
        (n == Some(ids.len() as u64)).then_some(())
    });
    let text = |page: &mut Cdp, sel: &str| {
        page.eval(&format!(
            "Array.from(document.querySelectorAll('{sel}')).map(e => e.textContent)"
        ))
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect::<Vec<_>>()
    };
    let plan = text(&mut page, "#plan li");
    assert_eq!(plan.len(), ids.len(), "{plan:?}");
    assert_eq!(
        page.eval("document.getElementById('plan-note').textContent")
            .as_str(),
        Some(""),
        "the plan sent is no preview"
    );
    for id in &ids {
        let of_part: Vec<_> = plan
            .iter()
            .filter(|s| s.starts_with(&format!("{id} (")))
            .collect();
        assert_eq!(of_part.len(), 1, "one step for {id}: {plan:?}");
        assert!(
            of_part[0].contains("grasp") && of_part[0].contains("insert along ["),
            "{}",
            of_part[0]
        );
    }
    let progress = text(&mut page, "#progress li").join("\n");
    for want in [
        "sending Teach_",
        "received by the controller",
        "committed",
        "loaded: Run_",
        "executing line ",
        "ran through",
    ] {
        assert!(progress.contains(want), "{want:?} not in\n{progress}");
    }
    assert_eq!(
        page.eval("document.querySelectorAll('#verdicts li.off').length")
            .as_u64(),
        Some(0)
    );
    let verdicts = text(&mut page, "#verdicts li");
    assert!(
        verdicts
            .iter()
            .zip(&ids)
            .all(|(v, id)| v.starts_with(&format!("{id}: placed"))),
        "{verdicts:?}"
    );

    let shot = page.call(
        "Page.captureScreenshot",
        serde_json::json!({"format": "png", "captureBeyondViewport": true}),
    );
    let png = base64_decode(shot["data"].as_str().unwrap());
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
    std::fs::write(root.join("target/browser/daemon-live.png"), &png).unwrap();

    // The state directory's sheet says the same, its frame beside it.
    let sheet = std::fs::read_to_string(dir.join("state/live.svg")).unwrap();
    assert!(sheet.contains("href=\"live-frame.png\"") && sheet.contains("class=\"aoc\""));
    assert_eq!(sheet.matches("class=\"verdict ok\"").count(), ids.len());
    let frame = std::fs::read(dir.join("state/live-frame.png")).unwrap();
    assert!(frame.starts_with(b"\x89PNG\r\n\x1a\n"));
    drop(page);
    drop(browser);
    drop(daemon);
    drop(sim_proc);
    let _ = std::fs::remove_dir_all(&dir);
}
