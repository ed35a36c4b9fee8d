//! The server on a real socket: loopback only, each route, updates announced on the event
//! stream, malformed requests answered while it keeps serving, and the renderer that never
//! draws an older state after a newer one.

use std::sync::Arc;

use teachcell::report::live::{self, Demo, Frame, LiveError, LiveState};
use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::net::TcpStream;

use super::{catalog, get, scene, WAIT};

#[tokio::test]
async fn only_loopback_addresses_are_served() {
    for addr in ["0.0.0.0:0", "192.168.10.5:8077", "[::]:0"] {
        let e = live::bind(addr.parse().unwrap()).await.unwrap_err();
        assert!(matches!(e, LiveError::NotLoopback(_)), "{addr}: {e}");
        assert!(e.to_string().contains("loopback"), "{e}");
    }
    let l = live::bind("127.0.0.1:0".parse().unwrap()).await.unwrap();
    assert!(l.local_addr().unwrap().ip().is_loopback());
}

#[tokio::test]
async fn routes_serve_the_state_and_events_announce_each_update() {
    let cat = Arc::new(catalog());
    let sc = scene(&cat, "t3_bolted_stick");
    let mut demo = Demo::new(&cat, &sc);
    let mut state = demo.step().unwrap();
    state.frame = Some(Arc::new(Frame {
        width: 4,
        height: 2,
        rgb: vec![200; 24],
        aoc: Some(vec![[0.0, 0.0], [3.0, 0.0], [3.0, 1.0]]),
        note: "test card".into(),
    }));
    let (tx, rx) = tokio::sync::watch::channel(state.clone());
    let listener = live::bind("127.0.0.1:0".parse().unwrap()).await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(live::serve(listener, cat.clone(), rx));

    let (head, body) = get(addr, "/").await;
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    let page = String::from_utf8(body).unwrap();
    for p in &state.result.as_ref().unwrap().parts {
        assert!(
            page.contains(&format!("data-part=\"{}\"", p.id)),
            "{}",
            p.id
        );
    }
    assert!(page.contains("class=\"aoc\""));

    let (head, body) = get(addr, "/frame.png").await;
    assert!(head.contains("image/png"), "{head}");
    let px = resvg::tiny_skia::Pixmap::decode_png(&body).unwrap();
    assert_eq!((px.width(), px.height()), (4, 2));

    let (head, _) = get(addr, "/nowhere").await;
    assert!(head.starts_with("HTTP/1.1 404"), "{head}");
    let mut s = TcpStream::connect(addr).await.unwrap();
    s.write_all(b"POST / HTTP/1.1\r\n\r\n").await.unwrap();
    let mut reply = String::new();
    s.read_to_string(&mut reply).await.unwrap();
    assert!(reply.starts_with("HTTP/1.1 405"), "{reply}");

    // The event stream says the current version, then each new one.
    let mut s = TcpStream::connect(addr).await.unwrap();
    s.write_all(b"GET /events HTTP/1.1\r\n\r\n").await.unwrap();
    let mut lines = BufReader::new(s).lines();
    let mut next_data = async || loop {
        let line = tokio::time::timeout(WAIT, lines.next_line())
            .await
            .unwrap()
            .unwrap()
            .unwrap();
        if let Some(d) = line.strip_prefix("data: ") {
            return d.to_string();
        }
    };
    assert_eq!(next_data().await, "1");
    let added = demo.step().unwrap();
    let new_id = added
        .result
        .as_ref()
        .unwrap()
        .parts
        .last()
        .unwrap()
        .id
        .clone();
    tx.send(added).unwrap();
    assert_eq!(next_data().await, "2");

    let (_, body) = get(addr, "/view.json").await;
    let view: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(view["version"], 2);
    assert!(view["parts"]
        .as_array()
        .unwrap()
        .iter()
        .any(|p| p == &serde_json::json!(new_id)));
    assert!(view["picture"]
        .as_str()
        .unwrap()
        .contains(&format!("data-part=\"{new_id}\"")));
}

#[tokio::test]
async fn malformed_requests_are_answered_and_the_server_keeps_serving() {
    use rand::{RngExt, SeedableRng};
    let cat = Arc::new(catalog());
    let (_tx, rx) = tokio::sync::watch::channel(LiveState::default());
    let listener = live::bind("127.0.0.1:0".parse().unwrap()).await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(live::serve(listener, cat, rx));

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut cases: Vec<Vec<u8>> = vec![
        vec![b'G'; 20_000],                         // a head that never ends
        b"GET /\xff\xfe HTTP/1.1\r\n\r\n".to_vec(), // not UTF-8
        b"\r\n\r\n".to_vec(),
        b"GET\r\n\r\n".to_vec(),
        Vec::new(),
    ];
    for _ in 0..40 {
        let len = rng.random_range(0..300);
        let mut bytes: Vec<u8> = (0..len).map(|_| rng.random()).collect();
        if rng.random_bool(0.5) {
            bytes.extend_from_slice(b"\r\n\r\n");
        }
        cases.push(bytes);
    }
    for bytes in cases {
        let mut s = TcpStream::connect(addr).await.unwrap();
        // The server may answer and close before it has read everything.
        let _ = s.write_all(&bytes).await;
        let _ = s.shutdown().await;
        let mut reply = Vec::new();
        let _ = tokio::time::timeout(WAIT, s.read_to_end(&mut reply))
            .await
            .unwrap();
        let reply = String::from_utf8_lossy(&reply);
        assert!(
            reply.is_empty()
                || reply.starts_with("HTTP/1.1 4")
                || reply.starts_with("HTTP/1.1 200"),
            "{reply}"
        );
    }
    let (head, body) = get(addr, "/").await;
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    assert!(String::from_utf8(body)
        .unwrap()
        .contains("no camera frame yet"));
}

#[tokio::test]
async fn the_renderer_renders_the_newest_state_and_never_an_older_one_after_it() {
    let cat = Arc::new(catalog());
    let mut demo = Demo::new(&cat, &scene(&cat, "t7_real_task"));
    let (tx, rx) = tokio::sync::watch::channel(LiveState::default());
    let seen = Arc::new(std::sync::Mutex::new(Vec::new()));
    let log = seen.clone();
    let mut snaps = live::spawn_renderer(
        cat.clone(),
        rx,
        Some(Box::new(move |snap, _| {
            log.lock().unwrap().push((snap.version, snap.parts.len()))
        })),
    );
    let mut last = 0;
    while let Some(s) = demo.step() {
        last = s.result.as_ref().unwrap().parts.len();
        tx.send(s).unwrap();
        // Some states go while one renders, some wait: both orders happen.
        tokio::task::yield_now().await;
    }
    tokio::time::timeout(WAIT, async {
        while snaps.borrow_and_update().parts.len() != last {
            snaps.changed().await.unwrap();
        }
    })
    .await
    .expect("the last state is rendered");
    let seen = seen.lock().unwrap().clone();
    assert!(
        seen.windows(2).all(|w| w[0].0 < w[1].0 && w[0].1 <= w[1].1),
        "rendered out of order: {seen:?}"
    );
    assert_eq!(seen.last().unwrap().1, last);
}
