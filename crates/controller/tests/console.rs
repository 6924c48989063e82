//! `shaketable simulate --console 127.0.0.1:0` end to end, over real TCP (no browser): the
//! stable start line on stderr, the token file (mode 0600), `/api/info`, the stream's rate
//! (≥ 20 frames/s), the lifecycle advancing on it, pause and resume with the token (the
//! profile clock stops and moves again, read back from the frames),
//! refused commands with no effect, and a run that ends as without a console; each node's
//! bus, NMT state and heartbeat age, and a lost heartbeat growing on the stream until the
//! master's consumer stops the run.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::os::unix::fs::PermissionsExt;
use std::process::{Child, Command, Stdio};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde_json::Value;

/// A `shaketable` child with its console up: the process (stdout piped), the console's
/// address and token file from its start line on stderr, and the rest of stderr, drained on
/// a thread (the run must never block on it).
struct Live {
    child: Child,
    addr: SocketAddr,
    token_file: String,
    stderr: JoinHandle<String>,
}

/// Starts `cmd` and waits for its `console: http://ADDR/ token file PATH` line.
fn start_live(cmd: &mut Command) -> Live {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut banner = String::new();
    loop {
        banner.clear();
        assert!(err.read_line(&mut banner).unwrap() > 0, "no console line");
        if banner.starts_with("console: ") {
            break;
        }
    }
    let stderr = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err.read_to_string(&mut s);
        s
    });
    let rest = banner.trim().strip_prefix("console: http://").unwrap();
    let (addr, token_file) = rest.split_once("/ token file ").unwrap();
    Live {
        child,
        addr: addr.parse().unwrap(),
        token_file: token_file.to_string(),
        stderr,
    }
}

/// Waits for the child's end: its exit status, its stdout and the rest of its stderr.
fn finish(
    mut child: Child,
    stderr: JoinHandle<String>,
) -> (std::process::ExitStatus, String, String) {
    let status = child.wait().unwrap();
    let mut out = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    (status, out, stderr.join().unwrap())
}

fn post(addr: SocketAddr, name: &str, headers: &[(&str, &str)]) -> u16 {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let mut req = format!("POST /api/command/{name} HTTP/1.1\r\nHost: {addr}\r\n");
    for (k, v) in headers {
        req.push_str(&format!("{k}: {v}\r\n"));
    }
    req.push_str("Content-Length: 0\r\n\r\n");
    s.write_all(req.as_bytes()).unwrap();
    let mut out = String::new();
    let _ = s.read_to_string(&mut out);
    out.split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0)
}

fn get(addr: SocketAddr, path: &str) -> String {
    let mut s = TcpStream::connect(addr).unwrap();
    s.write_all(format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\n\r\n").as_bytes())
        .unwrap();
    let mut out = String::new();
    s.read_to_string(&mut out).unwrap();
    out.split_once("\r\n\r\n").unwrap().1.to_string()
}

/// The stream's frames, read on a thread into a channel.
fn stream(addr: SocketAddr) -> std::sync::mpsc::Receiver<(Instant, Value)> {
    let (tx, rx) = std::sync::mpsc::channel();
    let mut s = TcpStream::connect(addr).unwrap();
    s.write_all(format!("GET /api/stream HTTP/1.1\r\nHost: {addr}\r\n\r\n").as_bytes())
        .unwrap();
    std::thread::spawn(move || {
        let r = BufReader::new(s);
        let mut kind = String::new();
        for line in r.lines() {
            let Ok(line) = line else { return };
            if let Some(k) = line.strip_prefix("event: ") {
                kind = k.to_string();
            } else if let Some(d) = line.strip_prefix("data: ") {
                if kind == "frame" {
                    let v: Value = serde_json::from_str(d).unwrap();
                    if tx.send((Instant::now(), v)).is_err() {
                        return;
                    }
                }
            }
        }
    });
    rx
}

/// Frames until `pred` holds (or the deadline).
fn until(
    rx: &std::sync::mpsc::Receiver<(Instant, Value)>,
    deadline: Duration,
    pred: &dyn Fn(&Value) -> bool,
) -> Option<Value> {
    let t0 = Instant::now();
    while t0.elapsed() < deadline {
        if let Ok((_, v)) = rx.recv_timeout(Duration::from_millis(500)) {
            if pred(&v) {
                return Some(v);
            }
        }
    }
    None
}

/// The newest frame: what is queued is skipped (it is older), else the next one.
fn latest(rx: &std::sync::mpsc::Receiver<(Instant, Value)>) -> Value {
    let mut last = None;
    while let Ok((_, v)) = rx.try_recv() {
        last = Some(v);
    }
    match last {
        Some(v) => v,
        None => rx.recv_timeout(Duration::from_secs(2)).unwrap().1,
    }
}

#[test]
fn simulate_with_a_console_streams_the_run_and_obeys_pause_and_resume_with_the_token() {
    let dir = std::env::temp_dir().join(format!("st-console-sim-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let Live {
        child,
        addr,
        token_file,
        stderr: stderr_rest,
    } = start_live(
        Command::new(env!("CARGO_BIN_EXE_shaketable"))
            .args(["simulate", "--console", "127.0.0.1:0", "--telemetry"])
            .arg(&dir),
    );
    let token_file = token_file.as_str();
    assert!(addr.ip().is_loopback());
    assert_eq!(
        std::path::Path::new(token_file),
        dir.join("console.token"),
        "the default token file is in the telemetry directory"
    );
    let mode = std::fs::metadata(token_file).unwrap().permissions().mode();
    assert_eq!(mode & 0o777, 0o600);
    let token = std::fs::read_to_string(token_file)
        .unwrap()
        .trim()
        .to_string();

    let info: Value = serde_json::from_str(&get(addr, "/api/info")).unwrap();
    assert_eq!(info["rate_hz"], 1000.0);
    assert_eq!(info["update_hz"], 50.0);
    assert_eq!(info["mode"], "simulate");
    // Each node's bus, as the default deployment places them.
    let buses: Vec<&str> = info["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n["bus"].as_str().unwrap())
        .collect();
    assert_eq!(
        buses,
        ["can0", "can0", "can0", "can1", "can1", "can1", "can1"]
    );
    assert_eq!(info["nodes"][6]["interface"], "can1");

    let rx = stream(addr);
    // The rate: ≥ 20 frames/s over 2 s (50/s served; the lock-step run is paced to real
    // time).
    let t0 = Instant::now();
    let mut n = 0;
    let mut states = Vec::<String>::new();
    while t0.elapsed() < Duration::from_secs(2) {
        if let Ok((_, v)) = rx.recv_timeout(Duration::from_millis(500)) {
            n += 1;
            let s = v["state"].as_str().unwrap().to_string();
            if states.last() != Some(&s) {
                states.push(s);
            }
        }
    }
    let rate = f64::from(n) / t0.elapsed().as_secs_f64();
    println!("frames/s over 2 s: {rate:.1}; states {states:?}");
    assert!(rate >= 20.0, "{rate} frames/s");

    let running = until(&rx, Duration::from_secs(30), &|v| v["state"] == "running")
        .expect("the run reaches the running state");
    assert_eq!(running["paused"], false);
    // While running every node is operational with a heartbeat younger than the deployment's
    // producer period (100 ms) plus five loop periods, over 20 frames.
    for _ in 0..20 {
        let f = latest(&rx);
        if f["state"] != "running" {
            continue;
        }
        for n in f["nodes"].as_array().unwrap() {
            assert_eq!(n["nmt"], "operational", "{n}");
            let age = n["heartbeat_age"].as_f64().expect("a heartbeat was heard");
            assert!((0.0..HB_BOUND_S).contains(&age), "{n}");
            assert!(n["feedback_age"].as_f64().unwrap() < 0.0105, "{n}");
        }
    }
    let own = format!("http://{addr}");
    // Refused: no effect.
    assert_eq!(post(addr, "pause", &[]), 401);
    assert_eq!(
        post(addr, "pause", &[("X-Shaketable-Token", &"f".repeat(64))]),
        401
    );
    assert_eq!(
        post(
            addr,
            "pause",
            &[
                ("X-Shaketable-Token", &token),
                ("Origin", "http://evil.example")
            ]
        ),
        403
    );
    assert_eq!(post(addr, "start", &[("X-Shaketable-Token", &token)]), 404);
    std::thread::sleep(Duration::from_millis(500));
    let f = latest(&rx);
    assert_eq!(f["paused"], false, "a refused command had an effect");

    assert_eq!(
        post(
            addr,
            "pause",
            &[("X-Shaketable-Token", &token), ("Origin", &own)]
        ),
        200
    );
    until(&rx, Duration::from_secs(3), &|v| v["paused"] == true).expect("paused");
    // The pause ramps the profile clock to zero (pause_ramp_s = 1 s): then it stands.
    std::thread::sleep(Duration::from_millis(1500));
    let a = latest(&rx);
    std::thread::sleep(Duration::from_millis(1000));
    let b = latest(&rx);
    let (pa, pb) = (
        a["profile_t"].as_f64().unwrap(),
        b["profile_t"].as_f64().unwrap(),
    );
    assert!(
        (pb - pa).abs() < 1e-9,
        "profile clock moved while paused: {pa} → {pb}"
    );
    assert_eq!(b["state"], "running");

    assert_eq!(
        post(
            addr,
            "resume",
            &[("X-Shaketable-Token", &token), ("Origin", &own)]
        ),
        200
    );
    until(&rx, Duration::from_secs(3), &|v| v["paused"] == false).expect("resumed");
    std::thread::sleep(Duration::from_millis(1500));
    let c = latest(&rx);
    assert!(
        c["profile_t"].as_f64().unwrap() > pb + 0.2,
        "profile clock did not move again: {pb} → {}",
        c["profile_t"]
    );

    let (status, out, err) = finish(child, stderr_rest);
    assert!(status.success(), "{out}\n{err}");
    assert!(
        out.contains("final state: finalized; cause: profile completed"),
        "{out}"
    );
    // Both accepted commands are logged with their source.
    assert!(err.contains("command pause from 127.0.0.1:"), "{err}");
    assert!(err.contains("command resume from 127.0.0.1:"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The default deployment's heartbeat producer period (100 ms) plus five loop periods, s.
const HB_BOUND_S: f64 = 0.1 + 5e-3;
/// Its heartbeat consumer timeout, s.
const HB_TIMEOUT_S: f64 = 0.25;

/// `simulate --fault 5@heartbeat-loss:S2`: S2's heartbeat stops at 5 s (its feedback goes
/// on). On the console, while the run is still running, S2's heartbeat age grows past the
/// producer period, frame after frame, and only S2's (its feedback stays fresh); the first
/// frame that carries a cause carries `heartbeat_lost` with S2's age past the consumer
/// timeout, and the run ends with S2's heartbeat lost.
#[test]
fn a_lost_heartbeat_grows_on_the_console_until_the_consumer_stops_the_run() {
    let Live {
        child,
        addr,
        stderr: stderr_rest,
        ..
    } = start_live(Command::new(env!("CARGO_BIN_EXE_shaketable")).args([
        "simulate",
        "--console",
        "127.0.0.1:0",
        "--fault",
        "5@heartbeat-loss:S2",
    ]));
    let rx = stream(addr);
    // Every frame until the first with a cause.
    let mut frames = Vec::new();
    let t0 = Instant::now();
    let stopped = loop {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no stop within 60 s"
        );
        let Ok((_, v)) = rx.recv_timeout(Duration::from_secs(5)) else {
            continue;
        };
        if !v["cause"].is_null() {
            break v;
        }
        frames.push(v);
    };
    let age = |f: &Value, i: usize| f["nodes"][i]["heartbeat_age"].as_f64();
    // The running frames after S2's heartbeat stopped: its age beyond the producer period.
    let late: Vec<&Value> = frames
        .iter()
        .filter(|f| f["state"] == "running" && age(f, 1).is_some_and(|a| a > HB_BOUND_S))
        .collect();
    let ages: Vec<f64> = late.iter().map(|f| age(f, 1).unwrap()).collect();
    println!("S2 heartbeat age on the running frames after the loss, s: {ages:.3?}");
    // 50 frames/s over the 145 ms from 105 ms to 250 ms: about 7 (a busy host skips some).
    assert!(ages.len() >= 3, "{ages:?}");
    assert!(
        ages.windows(2).all(|w| w[1] > w[0]),
        "not growing: {ages:?}"
    );
    assert!(
        *ages.last().unwrap() <= HB_TIMEOUT_S + 0.005,
        "still running past the consumer timeout: {ages:?}"
    );
    for f in &late {
        let n = f["nodes"].as_array().unwrap();
        // S2's feedback goes on: only its heartbeat is late; the master still knows it as
        // operational (its last word).
        assert_eq!(n[1]["fresh"], true, "{}", n[1]);
        assert_eq!(n[1]["nmt"], "operational", "{}", n[1]);
        for (i, o) in n.iter().enumerate().filter(|(i, _)| *i != 1) {
            assert_eq!(o["nmt"], "operational", "{i}: {o}");
            assert!(age(f, i).unwrap() < HB_BOUND_S, "{i}: {o}");
        }
    }
    assert_eq!(stopped["cause"], "heartbeat_lost", "{stopped}");
    let at_stop = age(&stopped, 1).unwrap();
    println!("S2 heartbeat age on the first stopped frame: {at_stop:.3} s");
    assert!(
        at_stop > HB_TIMEOUT_S && at_stop < HB_TIMEOUT_S + 0.05,
        "{at_stop}"
    );
    let (_status, out, err) = finish(child, stderr_rest);
    assert!(out.contains("S2 heartbeat lost"), "{out}\n{err}");
}

/// A CI-sized flat random on all six DOFs at the default 1 kHz loop (the browser stage's
/// console-random.toml with shorter levels): 3 s at −6 dB, 8 s at 0 dB.
const RANDOM_TEST: &str = r#"
schema_version = 1
name = "console-vib"
type = "random"
[identification]
frame = 512
band = [1.5, 80.0]
translation_psd_g2 = 1.25e-4
rotation_psd = 3.1e-3
averages = 12
[levels]
steps = [[-6.0, 3.0], [0.0, 8.0]]
ramp_s = 0.5
abort_ramp_s = 1.0
[random]
frame = 512
band = [4.0, 40.0]
averaging_frames = 8
equalisation_gain = 0.5
smoothing_lines = 2
settle_frames = 4
[random.tolerance]
warning_db = 3.0
abort_db = 10.0
abort_lines_fraction = 0.1
rms_abort_db = 6.0
[[random.reference]]
dof = "x"
psd = [[4.0, 0.002], [40.0, 0.002]]
[[random.reference]]
dof = "y"
psd = [[4.0, 0.002], [40.0, 0.002]]
[[random.reference]]
dof = "z"
psd = [[4.0, 0.002], [40.0, 0.002]]
[[random.reference]]
dof = "roll"
psd = [[4.0, 0.05], [40.0, 0.05]]
[[random.reference]]
dof = "pitch"
psd = [[4.0, 0.05], [40.0, 0.05]]
[[random.reference]]
dof = "yaw"
psd = [[4.0, 0.05], [40.0, 0.05]]
"#;

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

#[test]
fn a_live_random_test_publishes_its_frf_psd_against_the_bands_and_levels_on_the_console() {
    let dir = std::env::temp_dir().join(format!("st-console-vib-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let test = dir.join("console-vib.toml");
    std::fs::write(&test, RANDOM_TEST).unwrap();
    let Live {
        child,
        addr,
        stderr: stderr_rest,
        ..
    } = start_live(
        Command::new(env!("CARGO_BIN_EXE_shaketable"))
            .args(["simulate", "--console", "127.0.0.1:0", "--telemetry"])
            .arg(dir.join("telemetry"))
            .arg("--test")
            .arg(&test)
            .arg("--out")
            .arg(dir.join("out")),
    );
    let info: Value = serde_json::from_str(&get(addr, "/api/info")).unwrap();
    assert_eq!(info["test"]["kind"], "random");

    // Snapshots every 0.25 s until the run ends (the server goes with it).
    let mut frf = Value::Null;
    let mut at_level = Value::Null;
    let mut steps_seen = Vec::<i64>::new();
    let mut published = 0;
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(180) {
        let Ok(mut s) = TcpStream::connect(addr) else {
            break;
        };
        let _ = s.set_read_timeout(Some(Duration::from_secs(5)));
        if s.write_all(format!("GET /api/snapshot HTTP/1.1\r\nHost: {addr}\r\n\r\n").as_bytes())
            .is_err()
        {
            break;
        }
        let mut out = String::new();
        let _ = s.read_to_string(&mut out);
        let Some(body) = out.split_once("\r\n\r\n").map(|b| b.1) else {
            break;
        };
        let Ok(snap) = serde_json::from_str::<Value>(body) else {
            break;
        };
        let vib = &snap["vib"];
        if !vib.is_null() {
            published += 1;
            assert_eq!(vib["kind"], "random");
            if !vib["frf"].is_null() {
                frf = vib["frf"].clone();
            }
            if let Some(c) = vib["levels"]["current"].as_i64() {
                if steps_seen.last() != Some(&c) {
                    steps_seen.push(c);
                }
            }
            let p = &vib["psd"];
            if p["level_db"] == 0.0 && p["checked"] == true {
                at_level = vib.clone();
            }
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    let (status, out, err) = finish(child, stderr_rest);
    assert!(status.success(), "{out}\n{err}");
    println!("{published} snapshots with vib; level steps seen {steps_seen:?}");

    // The identified FRF: 1.95 Hz lines over the identification band 1.5–80 Hz, each
    // diagonal magnitude finite and positive, coherence within [0, 1].
    let f = f64s(&frf["f"]);
    assert_eq!(f.len(), 40, "{frf}");
    assert!(f[0] >= 1.5 && f[39] <= 80.0);
    for d in 0..6 {
        let m = f64s(&frf["mag"][d]);
        let c = f64s(&frf["coh"][d]);
        assert_eq!((m.len(), c.len()), (40, 40));
        assert!(
            m.iter().all(|v| v.is_finite() && *v > 0.0),
            "dof {d}: {m:?}"
        );
        assert!(
            c.iter().all(|v| (0.0..=1.0 + 1e-9).contains(v)),
            "dof {d}: {c:?}"
        );
    }

    // The running PSD at full level, checked: the reference as the file gives it (g²/Hz,
    // (rad/s²)²/Hz), the control finite and inside the file's ±10 dB abort band on every
    // line of 4–40 Hz.
    assert!(
        !at_level.is_null(),
        "no checked frame at full level was published"
    );
    let p = &at_level["psd"];
    assert_eq!(p["tol_db"], serde_json::json!([-3.0, 3.0]));
    assert_eq!(p["abort_db"], serde_json::json!([-10.0, 10.0]));
    let pf = f64s(&p["f"]);
    assert_eq!(pf.len(), 18);
    assert!(pf[0] >= 4.0 && pf[17] <= 40.0);
    let mut worst = 0.0f64;
    for d in 0..6 {
        let want = if d < 3 { 0.002 } else { 0.05 };
        let r = f64s(&p["reference"][d]);
        let c = f64s(&p["control"][d]);
        assert_eq!((r.len(), c.len()), (18, 18));
        for i in 0..18 {
            assert!(
                (r[i] / want - 1.0).abs() < 1e-9,
                "dof {d} line {i}: {}",
                r[i]
            );
            assert!(c[i].is_finite() && c[i] > 0.0, "dof {d} line {i}: {}", c[i]);
            let db = 10.0 * (c[i] / r[i]).log10();
            worst = worst.max(db.abs());
            assert!(db.abs() <= 10.0, "dof {d} at {} Hz: {db:.2} dB", pf[i]);
        }
    }
    println!("worst line deviation at full level: {worst:.2} dB");
    assert!(p["pairs"].is_null(), "no pairs in this file");
    let l = &at_level["levels"];
    assert_eq!(l["steps"], serde_json::json!([[-6.0, 3.0], [0.0, 8.0]]));
    assert_eq!(l["current"], 1);
    assert!(
        steps_seen.contains(&0) && steps_seen.contains(&1),
        "{steps_seen:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
