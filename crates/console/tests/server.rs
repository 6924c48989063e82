//! The console over real TCP (std `TcpStream`, no browser): the page and its assets, info,
//! snapshot and the event stream parse; commands are refused without the token, with a
//! wrong one and from a foreign `Origin`, and reach the loop's queue / status atomic with
//! it; a viewer that never reads blocks neither another viewer nor the publisher; the viewer
//! bound; the token file's mode; request size limits; a shutdown that does not hang.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::os::unix::fs::PermissionsExt;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde_json::Value;
use shaketable_console::{Console, ConsoleOptions, ASSETS};
use shaketable_motion::cycle::Request;
use shaketable_runtime::driver::Status;
use shaketable_runtime::lifecycle::State;
use shaketable_runtime::queue;
use shaketable_runtime::tap::{self, Frame, TapTx, VibBoard};

fn dir(name: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let d = std::env::temp_dir().join(format!(
        "st-console-{name}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

struct Rig {
    console: Console,
    tap: TapTx,
    status: Arc<Status>,
    requests: queue::Rx<Request>,
    vib: Arc<VibBoard>,
    token: String,
    dir: PathBuf,
}

fn rig(name: &str, max_viewers: usize) -> Rig {
    let d = dir(name);
    let (tap_tx, tap_rx) = tap::tap(1);
    let status = Status::shared();
    let (req_tx, req_rx) = queue::bounded::<Request>(8);
    let vib = VibBoard::shared();
    let token_file = d.join("console.token");
    let console = Console::start(
        ConsoleOptions {
            listen: "127.0.0.1:0".parse().unwrap(),
            update_hz: 50.0,
            rate_hz: 1000.0,
            max_viewers,
            token_file: token_file.clone(),
            info: serde_json::json!({"version": "test", "rate_hz": 1000.0, "update_hz": 50.0}),
        },
        tap_rx,
        status.clone(),
        req_tx,
        vib.clone(),
    )
    .unwrap();
    let token = std::fs::read_to_string(&token_file)
        .unwrap()
        .trim()
        .to_string();
    Rig {
        console,
        tap: tap_tx,
        status,
        requests: req_rx,
        vib,
        token,
        dir: d,
    }
}

/// One request, the whole answer: (status, head, body).
fn http(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
) -> (u16, String, String) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let mut req = format!("{method} {path} HTTP/1.1\r\nHost: {addr}\r\n");
    for (k, v) in headers {
        req.push_str(&format!("{k}: {v}\r\n"));
    }
    req.push_str("\r\n");
    s.write_all(req.as_bytes()).unwrap();
    let mut out = Vec::new();
    // A refused request may end in a reset after its answer: what came is what counts.
    let _ = s.read_to_end(&mut out);
    let text = String::from_utf8_lossy(&out).into_owned();
    let (head, body) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    let code = head
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    (code, head.to_string(), body.to_string())
}

/// Reads SSE events from `r` until `n` of kind `kind` came or `deadline`; returns their data.
fn events(r: &mut BufReader<TcpStream>, kind: &str, n: usize, deadline: Duration) -> Vec<Value> {
    let t0 = Instant::now();
    let mut out = Vec::new();
    let mut current = String::new();
    let mut line = String::new();
    while out.len() < n && t0.elapsed() < deadline {
        line.clear();
        match r.read_line(&mut line) {
            Ok(0) => break,
            Ok(_) => {}
            Err(_) => break,
        }
        let l = line.trim_end();
        if let Some(e) = l.strip_prefix("event: ") {
            current = e.to_string();
        } else if let Some(d) = l.strip_prefix("data: ") {
            if current == kind {
                out.push(serde_json::from_str(d).unwrap());
            }
        }
    }
    out
}

/// Opens `/api/stream` and reads its head.
fn open_stream(addr: SocketAddr) -> (u16, BufReader<TcpStream>) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    s.write_all(format!("GET /api/stream HTTP/1.1\r\nHost: {addr}\r\n\r\n").as_bytes())
        .unwrap();
    let mut r = BufReader::new(s);
    let mut first = String::new();
    r.read_line(&mut first).unwrap();
    let code = first
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    // The rest of the head.
    let mut l = String::new();
    loop {
        l.clear();
        if r.read_line(&mut l).unwrap_or(0) == 0 || l == "\r\n" {
            break;
        }
    }
    (code, r)
}

fn frame(i: u64) -> Frame {
    Frame {
        cycle: i,
        t: i as f64 * 1e-3,
        state: State::Running as u8,
        reference: [0.001 * i as f64, 0.0, 1.0, 0.0, 0.0, 0.0],
        measured: [0.001 * i as f64 - 1e-4, 0.0, 1.0, 0.0, 0.0, 0.0],
        ..Frame::default()
    }
}

#[test]
fn the_page_its_assets_info_snapshot_and_stream_parse() {
    let mut r = rig("get", 4);
    let a = r.console.addr();
    let (c, head, body) = http(a, "GET", "/", &[]);
    assert_eq!(c, 200);
    assert!(head.contains("Content-Type: text/html"), "{head}");
    assert!(
        head.contains("Content-Security-Policy: default-src 'self'"),
        "{head}"
    );
    assert_eq!(body.as_bytes(), ASSETS[0].2);
    for (name, ct, bytes) in ASSETS {
        let (c, head, body) = http(a, "GET", &format!("/assets/{name}"), &[]);
        assert_eq!(c, 200, "{name}");
        assert!(head.contains(&format!("Content-Type: {ct}")), "{head}");
        assert_eq!(body.as_bytes(), bytes, "{name}");
    }
    assert_eq!(http(a, "GET", "/assets/../Cargo.toml", &[]).0, 404);
    assert_eq!(http(a, "GET", "/nothing", &[]).0, 404);
    assert_eq!(http(a, "DELETE", "/api/info", &[]).0, 405);
    let (c, _, body) = http(a, "GET", "/api/info", &[]);
    assert_eq!(c, 200);
    let info: Value = serde_json::from_str(&body).unwrap();
    assert_eq!(info["version"], "test");
    // Before any frame: the snapshot's frame is null; the log has the console's start line.
    let snap: Value = serde_json::from_str(&http(a, "GET", "/api/snapshot", &[]).2).unwrap();
    assert_eq!(snap["frame"], Value::Null);
    assert!(snap["log"][0]["text"]
        .as_str()
        .unwrap()
        .contains("listening"));

    let (c, mut s) = open_stream(a);
    assert_eq!(c, 200);
    assert_eq!(
        events(&mut s, "info", 1, Duration::from_secs(5))[0]["version"],
        "test"
    );
    // Frames at 50/s for 1 s: the stream carries them in order, each parsing to the schema.
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let mut tap = std::mem::replace(&mut r.tap, tap::tap(1).0);
    let publisher = std::thread::spawn(move || {
        let mut i = 0;
        while !stop2.load(Ordering::Relaxed) {
            tap.push(&frame(i));
            i += 1;
            std::thread::sleep(Duration::from_millis(20));
        }
    });
    let got = events(&mut s, "frame", 30, Duration::from_secs(10));
    assert_eq!(got.len(), 30);
    for w in got.windows(2) {
        assert!(w[1]["seq"].as_u64() > w[0]["seq"].as_u64());
        assert!(w[1]["cycle"].as_u64() > w[0]["cycle"].as_u64());
    }
    let f = &got[29];
    assert_eq!(f["state"], "running");
    let i = f["cycle"].as_f64().unwrap();
    assert!((f["ref"][0].as_f64().unwrap() - 0.001 * i).abs() < 1e-12);
    assert!((f["err"][0].as_f64().unwrap() - 1e-4).abs() < 1e-12);
    assert_eq!(f["ref"].as_array().unwrap().len(), 6);
    assert_eq!(f["nodes"].as_array().unwrap().len(), 7);
    // A vibration snapshot reaches the stream and the snapshot.
    assert!(r
        .vib
        .try_publish(serde_json::json!({"kind": "random", "frf": null})));
    assert_eq!(
        events(&mut s, "vib", 1, Duration::from_secs(5))[0]["kind"],
        "random"
    );
    let snap: Value = serde_json::from_str(&http(a, "GET", "/api/snapshot", &[]).2).unwrap();
    assert_eq!(snap["frame"]["state"], "running");
    assert_eq!(snap["vib"]["kind"], "random");
    stop.store(true, Ordering::Relaxed);
    publisher.join().unwrap();
    let _ = std::fs::remove_dir_all(&r.dir);
}

#[test]
fn commands_need_the_token_and_the_console_s_own_origin() {
    let mut r = rig("cmd", 4);
    let a = r.console.addr();
    let own = format!("http://{a}");
    let tok = r.token.clone();
    r.status.set_state(State::Running);
    let post = |name: &str, h: &[(&str, &str)]| http(a, "POST", &format!("/api/command/{name}"), h);

    assert_eq!(post("pause", &[]).0, 401, "no token");
    assert_eq!(post("pause", &[("X-Shaketable-Token", "00")]).0, 401);
    let wrong = "0".repeat(64);
    assert_eq!(post("pause", &[("X-Shaketable-Token", &wrong)]).0, 401);
    assert_eq!(
        post(
            "pause",
            &[
                ("X-Shaketable-Token", &tok),
                ("Origin", "http://evil.example:8080")
            ]
        )
        .0,
        403,
        "foreign origin, even with the token"
    );
    assert_eq!(
        post(
            "pause",
            &[
                ("X-Shaketable-Token", &tok),
                ("Origin", "http://localhost:1")
            ]
        )
        .0,
        403,
        "another port is another origin"
    );
    // The token in the URL or a cookie is no token.
    assert_eq!(
        http(a, "POST", &format!("/api/command/pause?token={tok}"), &[]).0,
        401
    );
    assert_eq!(
        post("pause", &[("Cookie", &format!("X-Shaketable-Token={tok}"))]).0,
        401
    );
    // Nothing refused reached the loop.
    assert_eq!(r.requests.try_recv(), None);
    assert_eq!(r.status.request.load(Ordering::Relaxed), 0);

    let (c, _, body) = post("pause", &[("X-Shaketable-Token", &tok), ("Origin", &own)]);
    assert_eq!(c, 200, "{body}");
    let v: Value = serde_json::from_str(&body).unwrap();
    assert_eq!(v["ok"], true);
    assert_eq!(v["command"], "pause");
    assert_eq!(r.requests.try_recv(), Some(Request::Pause));
    assert_eq!(
        post("resume", &[("X-Shaketable-Token", &tok)]).0,
        200,
        "no Origin (a command-line client) is fine"
    );
    assert_eq!(r.requests.try_recv(), Some(Request::Resume));
    assert_eq!(
        post("start", &[("X-Shaketable-Token", &tok)]).0,
        404,
        "there is no start"
    );
    // Stops go on the status atomic: controlled stop, then an emergency that wins.
    assert_eq!(post("stop", &[("X-Shaketable-Token", &tok)]).0, 200);
    assert_eq!(
        r.status.request.load(Ordering::Relaxed),
        Request::Abort as u8
    );
    assert_eq!(post("emergency", &[("X-Shaketable-Token", &tok)]).0, 200);
    assert_eq!(
        r.status.request.load(Ordering::Relaxed),
        Request::Emergency as u8
    );
    assert_eq!(post("abort", &[("X-Shaketable-Token", &tok)]).0, 200);
    assert_eq!(
        r.status.request.load(Ordering::Relaxed),
        Request::Emergency as u8,
        "an abort never replaces a pending emergency"
    );
    // Pause applies only while running.
    r.status.set_state(State::Homing);
    assert_eq!(post("pause", &[("X-Shaketable-Token", &tok)]).0, 409);
    // A full queue answers 429.
    r.status.set_state(State::Running);
    let mut codes = Vec::new();
    for _ in 0..10 {
        codes.push(post("pause", &[("X-Shaketable-Token", &tok)]).0);
    }
    assert_eq!(codes.iter().filter(|c| **c == 200).count(), 8, "{codes:?}");
    assert_eq!(codes.iter().filter(|c| **c == 429).count(), 2, "{codes:?}");
    // Every command is in the event log with its source.
    let snap: Value = serde_json::from_str(&http(a, "GET", "/api/snapshot", &[]).2).unwrap();
    let log: Vec<String> = snap["log"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["text"].as_str().unwrap().to_string())
        .collect();
    assert!(
        log.iter()
            .any(|l| l.starts_with("command pause from 127.0.0.1:") && l.contains(": 401 ")),
        "{log:?}"
    );
    assert!(
        log.iter().any(|l| l.contains(": 403 foreign origin")),
        "{log:?}"
    );
    assert!(log
        .iter()
        .any(|l| l.contains("command emergency") && l.contains(": 200 ")));
    assert!(
        !log.iter().any(|l| l.contains(&tok)),
        "the token is never logged"
    );
    // Once the loop is gone a command is refused.
    drop(r.requests);
    assert_eq!(post("pause", &[("X-Shaketable-Token", &tok)]).0, 409);
    let _ = std::fs::remove_dir_all(&r.dir);
}

#[test]
fn the_token_file_is_mode_0600_and_holds_the_token() {
    let r = rig("mode", 1);
    let m = std::fs::metadata(r.console.token_file()).unwrap();
    assert_eq!(m.permissions().mode() & 0o777, 0o600);
    assert_eq!(r.token.len(), 64);
    assert!(r.token.bytes().all(|c| c.is_ascii_hexdigit()));
    assert!(r.console.banner().starts_with("console: http://127.0.0.1:"));
    assert!(r
        .console
        .banner()
        .ends_with(&format!(" token file {}", r.console.token_file().display())));
    // A second console over the same file replaces it, still 0600, with a new token.
    std::fs::set_permissions(
        r.console.token_file(),
        std::fs::Permissions::from_mode(0o644),
    )
    .unwrap();
    let (_tx, rx) = tap::tap(1);
    let (qtx, _qrx) = queue::bounded(1);
    let c2 = Console::start(
        ConsoleOptions {
            listen: "127.0.0.1:0".parse().unwrap(),
            update_hz: 50.0,
            rate_hz: 1000.0,
            max_viewers: 1,
            token_file: r.console.token_file().to_path_buf(),
            info: Value::Null,
        },
        rx,
        Status::shared(),
        qtx,
        VibBoard::shared(),
    )
    .unwrap();
    let m = std::fs::metadata(c2.token_file()).unwrap();
    assert_eq!(m.permissions().mode() & 0o777, 0o600);
    let t2 = std::fs::read_to_string(c2.token_file()).unwrap();
    assert_ne!(t2.trim(), r.token);
    let _ = std::fs::remove_dir_all(&r.dir);
}

#[test]
fn requests_beyond_the_size_limits_are_refused() {
    let r = rig("size", 1);
    let a = r.console.addr();
    let big = "x".repeat(9000);
    assert_eq!(http(a, "GET", "/", &[("X-Pad", &big)]).0, 431);
    let (c, _, _) = http(
        a,
        "POST",
        "/api/command/pause",
        &[("Content-Length", "5000")],
    );
    assert_eq!(c, 413);
    // A client that sends nothing is closed after the read time-out, not kept for ever.
    let mut s = TcpStream::connect(a).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(15))).unwrap();
    let t0 = Instant::now();
    let mut buf = [0u8; 16];
    let n = s.read(&mut buf).unwrap_or(0);
    assert_eq!(n, 0);
    assert!(t0.elapsed() < Duration::from_secs(8), "{:?}", t0.elapsed());
    let _ = std::fs::remove_dir_all(&r.dir);
}

#[test]
fn the_viewer_bound_refuses_one_more_with_503() {
    let r = rig("max", 2);
    let a = r.console.addr();
    let (c1, _s1) = open_stream(a);
    let (c2, _s2) = open_stream(a);
    assert_eq!((c1, c2), (200, 200));
    let (c3, _) = open_stream(a);
    assert_eq!(c3, 503);
    assert_eq!(r.console.viewers(), 2);
    // The page is still served while the streams are full.
    assert_eq!(http(a, "GET", "/api/info", &[]).0, 200);
    let _ = std::fs::remove_dir_all(&r.dir);
}

#[test]
fn a_viewer_that_never_reads_blocks_neither_another_viewer_nor_the_publisher() {
    let mut r = rig("stall", 4);
    let a = r.console.addr();
    // The stalled viewer: asks for the stream and never reads a byte.
    let mut stalled = TcpStream::connect(a).unwrap();
    stalled
        .write_all(format!("GET /api/stream HTTP/1.1\r\nHost: {a}\r\n\r\n").as_bytes())
        .unwrap();
    let (c, mut good) = open_stream(a);
    assert_eq!(c, 200);
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(r.console.viewers(), 2);

    // Publisher: a frame every 20 ms (50/s) and a large vibration snapshot (256 KiB) with
    // each, so the stalled viewer's socket buffers fill within seconds. It records the
    // longest time one publication took: try_send never waits.
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let vib = r.vib.clone();
    let mut tap = std::mem::replace(&mut r.tap, tap::tap(1).0);
    let publisher = std::thread::spawn(move || {
        let pad = "p".repeat(256 * 1024);
        let mut worst = Duration::ZERO;
        let mut i = 0u64;
        while !stop2.load(Ordering::Relaxed) {
            let snap = serde_json::json!({"kind": "random", "pad": pad, "i": i});
            let t0 = Instant::now();
            tap.push(&frame(i));
            let _ = vib.try_publish(snap);
            worst = worst.max(t0.elapsed());
            i += 1;
            std::thread::sleep(Duration::from_millis(20));
        }
        worst
    });
    // The reading viewer gets its frames at the publishing rate the whole time (≥ 40/s
    // over 8 s, against 50/s published), while the stalled one is dropped.
    let t0 = Instant::now();
    let got = events(&mut good, "frame", 320, Duration::from_secs(12));
    let took = t0.elapsed().as_secs_f64();
    assert_eq!(got.len(), 320, "the reading viewer starved");
    assert!(320.0 / took >= 30.0, "{} frames/s", 320.0 / took);
    let t1 = Instant::now();
    while r.console.viewers() > 1 && t1.elapsed() < Duration::from_secs(20) {
        let _ = events(&mut good, "frame", 10, Duration::from_secs(1));
    }
    assert_eq!(
        r.console.viewers(),
        1,
        "the stalled viewer is dropped (skipped {}, dropped {})",
        r.console.stats().skipped.load(Ordering::Relaxed),
        r.console.stats().dropped_viewers.load(Ordering::Relaxed)
    );
    stop.store(true, Ordering::Relaxed);
    let worst = publisher.join().unwrap();
    // A publisher that waited for the stalled viewer would take the write time-out (2 s);
    // 100 ms leaves room for the scheduling of a loaded 2-core machine.
    assert!(
        worst < Duration::from_millis(100),
        "one publication took {worst:?}"
    );
    drop(stalled);
    let _ = std::fs::remove_dir_all(&r.dir);
}

#[test]
fn a_shutdown_with_a_stalled_viewer_and_an_idle_client_does_not_hang() {
    let r = rig("shutdown", 4);
    let a = r.console.addr();
    let mut stalled = TcpStream::connect(a).unwrap();
    stalled
        .write_all(format!("GET /api/stream HTTP/1.1\r\nHost: {a}\r\n\r\n").as_bytes())
        .unwrap();
    let _idle = TcpStream::connect(a).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let t0 = Instant::now();
    drop(r.console);
    assert!(
        t0.elapsed() < shaketable_console::SHUTDOWN_WAIT + Duration::from_secs(1),
        "{:?}",
        t0.elapsed()
    );
    // The listener is gone.
    assert!(TcpStream::connect(a).is_err());
    let _ = std::fs::remove_dir_all(&r.dir);
}
