//! The live view's server run in this process on a demonstration stepped by the test
//! (`report::live::Demo`): no daemon, no camera, so a failure here is the page's or the
//! server's, and the page is seen to follow each state pushed to it without a reload.

use std::path::Path;
use std::sync::Arc;
use teachcell::catalog::parse_catalog;
use teachcell::eval::{noise::observe, tasks::paper_tasks};
use teachcell::report::live::{self, Demo, Frame};

use super::cdp::{base64_decode, Browser};
use super::{chromium, wait_for, WAIT};

/// A test card standing in for the camera: a gradient with the AOC as a box inside.
fn test_frame() -> Frame {
    let (w, h) = (160u32, 120u32);
    let mut rgb = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            rgb.extend_from_slice(&[(x * 255 / w) as u8, (y * 255 / h) as u8, 90]);
        }
    }
    Frame {
        width: w,
        height: h,
        rgb,
        aoc: Some(vec![
            [20.0, 15.0],
            [140.0, 15.0],
            [140.0, 105.0],
            [20.0, 105.0],
        ]),
        note: "test card".into(),
    }
}

#[test]
fn live_view_in_chromium_shows_parts_and_follows_the_demonstration() {
    if std::env::var_os("TEACHCELL_NO_BROWSER").is_some() {
        eprintln!("TEACHCELL_NO_BROWSER set: browser test skipped");
        return;
    }
    let exe = chromium().expect(
        "chromium not found on PATH: `apt-get install -y chromium` (or set TEACHCELL_NO_BROWSER=1)",
    );

    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/parts.toml")).unwrap();
    let cat = Arc::new(parse_catalog(&text, "config/parts.toml").unwrap());
    let task = paper_tasks(&cat)
        .unwrap()
        .into_iter()
        .find(|t| t.name == "t3_bolted_stick")
        .unwrap();
    let scene = observe(&task.scene, 2.0, 2.0, 7);
    let mut demo = Demo::new(&cat, &scene);
    let with_frame = |mut s: live::LiveState| {
        s.frame = Some(Arc::new(test_frame()));
        s.plan = Some(vec![
            "pick each part from the feeder".into(),
            "insert in demonstration order".into(),
        ]);
        s
    };
    // Two parts in before the browser opens.
    demo.step().unwrap();
    let first = with_frame(demo.step().unwrap());
    let (tx, rx) = tokio::sync::watch::channel(first.clone());

    let (addr_tx, addr_rx) = std::sync::mpsc::channel();
    let server_cat = cat.clone();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async move {
            let listener = live::bind("127.0.0.1:0".parse().unwrap()).await.unwrap();
            addr_tx.send(listener.local_addr().unwrap()).unwrap();
            live::serve(listener, server_cat, rx).await.unwrap();
        });
    });
    let addr = addr_rx.recv_timeout(WAIT).expect("server address");
    let url = format!("http://{addr}/");

    let browser = Browser::launch(&exe, &url);
    let mut page = browser.page(&url);
    let labels = "Array.from(new Set(Array.from(document.querySelectorAll('#picture .label')).map(e => e.dataset.part))).join(',')";
    let ids = |s: &live::LiveState| {
        s.result
            .as_ref()
            .unwrap()
            .parts
            .iter()
            .map(|p| p.id.clone())
            .collect::<Vec<_>>()
            .join(",")
    };

    // The page shows the parts so far and the frame with its AOC.
    let want = ids(&first);
    wait_for("the first parts on the page", || {
        (page.eval(labels).as_str() == Some(want.as_str())).then_some(())
    });
    // Wait for the event stream to be open, so the next state is pushed, not reloaded.
    wait_for("the event stream", || {
        (page.eval("events.readyState").as_u64() == Some(1)).then_some(())
    });
    assert_eq!(
        page.eval("document.querySelectorAll('#frame polygon.aoc').length")
            .as_u64(),
        Some(1)
    );
    assert_eq!(
        page.eval("document.querySelector('#frame image') !== null && document.querySelector('#frame image').getAttribute('href').startsWith('/frame.png')"),
        serde_json::Value::Bool(true)
    );
    assert_eq!(
        page.eval("document.querySelectorAll('#plan li').length")
            .as_u64(),
        Some(2)
    );
    let version_before = page
        .eval("Number(document.body.dataset.version)")
        .as_u64()
        .unwrap();
    // Survives an update in place, not a reload.
    page.eval("window.teachcellMarker = 'same page'");

    // A part is added: the same page (no reload) shows it, and its relations.
    let next = with_frame(demo.step().expect("a third part"));
    let want = ids(&next);
    let relations = next.result.as_ref().unwrap().relations.len() as u64;
    let progress = next.progress.last().unwrap().clone();
    tx.send(next).unwrap();
    wait_for("the added part on the page", || {
        (page.eval(labels).as_str() == Some(want.as_str())).then_some(())
    });
    assert!(
        page.eval("Number(document.body.dataset.version)")
            .as_u64()
            .unwrap()
            > version_before
    );
    assert_eq!(
        page.eval("document.querySelectorAll('#picture g.relation').length")
            .as_u64(),
        Some(relations)
    );
    let shown_progress = page.eval(
        "Array.from(document.querySelectorAll('#progress li')).map(e => e.textContent).join('\\n')",
    );
    assert!(
        shown_progress.as_str().unwrap().contains(&progress),
        "{shown_progress}"
    );
    assert_eq!(
        page.eval("window.teachcellMarker").as_str(),
        Some("same page"),
        "the page was reloaded instead of updated"
    );

    let shot = page.call(
        "Page.captureScreenshot",
        serde_json::json!({"format": "png"}),
    );
    let png = base64_decode(shot["data"].as_str().unwrap());
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/browser");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("live.png"), &png).unwrap();
    drop(page);
    drop(browser);
}
