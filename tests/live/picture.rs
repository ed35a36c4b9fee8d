//! The picture and the sheet: written atomically into the state directory, a malformed
//! camera frame reported where the frame would be, and the sheet showing what the page shows.

use std::path::Path;
use std::sync::Arc;

use teachcell::report::live::{self, Demo, Frame, LiveState};

use super::{catalog, scene};

#[test]
fn picture_is_written_atomically_into_the_directory() {
    let cat = catalog();
    let sc = scene(&cat, "t2_cube_tower");
    let mut demo = Demo::new(&cat, &sc);
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/live-test/state");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut last = LiveState::default();
    while let Some(s) = demo.step() {
        let path = live::write_picture(&dir, &cat, &s).unwrap();
        assert_eq!(path, dir.join(live::PICTURE_FILE));
        last = s;
    }
    let svg = std::fs::read_to_string(dir.join(live::PICTURE_FILE)).unwrap();
    for p in &last.result.as_ref().unwrap().parts {
        assert!(svg.contains(&format!("class=\"label\" data-part=\"{}\"", p.id)));
    }
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(
        names,
        vec![live::PICTURE_FILE.to_string()],
        "no temporary file left"
    );

    // A state that cannot be drawn leaves the last good picture in place.
    let mut bad = last.clone();
    bad.result.as_mut().unwrap().parts[0].type_name = "gearwheel".into();
    assert!(live::write_picture(&dir, &cat, &bad).is_err());
    assert_eq!(
        std::fs::read_to_string(dir.join(live::PICTURE_FILE)).unwrap(),
        svg
    );
}

#[test]
fn a_malformed_frame_is_reported_where_the_frame_would_be() {
    let cat = catalog();
    let state = LiveState {
        frame: Some(Arc::new(Frame {
            width: 10,
            height: 10,
            rgb: vec![0; 7],
            aoc: None,
            note: String::new(),
        })),
        ..LiveState::default()
    };
    let snap = live::Snapshot::of(&cat, &state, 1);
    assert!(snap.frame_png.is_none());
    assert!(snap
        .frame_svg
        .unwrap()
        .contains("camera frame: 7 bytes for a 10 x 10"));
    assert!(snap.picture.is_ok(), "the rest of the view is still drawn");
}

#[test]
fn the_sheet_shows_what_the_page_shows() {
    let cat = catalog();
    let mut demo = Demo::new(&cat, &scene(&cat, "t3_bolted_stick"));
    let mut state = demo.step().unwrap();
    state.status = "t_1 finished: 1 parts".into();
    state.frame = Some(Arc::new(Frame {
        width: 8,
        height: 6,
        rgb: vec![90; 8 * 6 * 3],
        aoc: Some(vec![[1.0, 1.0], [6.0, 1.0], [6.0, 5.0]]),
        note: "cube (p 0.99); area of change 20 px".into(),
    }));
    state.plan = Some(vec!["cube1 (cube), grasp pinch_top: approach".into()]);
    state.progress = vec!["committed: the controller loads it".into()];
    state.verdicts = vec![live::Verdict {
        part: "cube1".into(),
        ok: true,
        detail: "placed".into(),
    }];
    let last = state
        .result
        .as_ref()
        .unwrap()
        .parts
        .last()
        .unwrap()
        .id
        .clone();
    let snap = live::Snapshot::of(&cat, &state, 3);
    let sheet = live::sheet(&snap).unwrap();
    for want in [
        "t_1 finished: 1 parts",
        "cube (p 0.99); area of change 20 px",
        "1. cube1 (cube), grasp pinch_top: approach",
        "committed: the controller loads it",
        "class=\"verdict ok\"",
        "href=\"live-frame.png\"",
        "class=\"aoc\"",
    ] {
        assert!(sheet.contains(want), "{want:?} not on the sheet");
    }
    assert!(
        sheet.contains(&format!("data-part=\"{last}\"")),
        "the parts' picture"
    );
    // It is one well-formed SVG (resvg parses it, nested picture included).
    resvg::usvg::Tree::from_str(&sheet, &resvg::usvg::Options::default()).unwrap();

    // The frame is written beside the sheet only when asked (the daemon: when it is new).
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/live-test/sheet");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    live::write_snapshot(&dir, &snap, false).unwrap();
    assert!(!dir.join(live::FRAME_FILE).exists());
    live::write_snapshot(&dir, &snap, true).unwrap();
    let png = std::fs::read(dir.join(live::FRAME_FILE)).unwrap();
    let px = resvg::tiny_skia::Pixmap::decode_png(&png).unwrap();
    assert_eq!((px.width(), px.height()), (8, 6));

    // The next snapshot with the same frame shares its PNG rather than encoding it again.
    let again = live::Snapshot::next(&cat, &state, 4, Some(&snap));
    assert!(Arc::ptr_eq(
        again.frame_png.as_ref().unwrap(),
        snap.frame_png.as_ref().unwrap()
    ));
    assert_eq!(again.frame_version, 3);
}
