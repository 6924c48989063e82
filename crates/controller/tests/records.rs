//! No record lost, end to end on the `shaketable` binary in a child process: the exit
//! status of `simulate` (the rule `run` shares, `runtime::report::Ending`), SIGTERM/SIGINT as
//! a controlled and then an emergency stop with the final report, telemetry a SIGKILL leaves
//! readable with numpy up to its last commit, a recording that stops on a write failure with
//! the report kept, and a second instance on the same telemetry path refused by name.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

mod cli;
use cli::{bin, repo, sine_profile as profile};

fn dir(name: &str) -> PathBuf {
    cli::fresh_dir("records", name)
}

/// Bytes per telemetry record (82 fields of 8 bytes; docs/runtime.md).
const RECORD_BYTES: u64 = 656;

/// The default deployment's loop rate, Hz.
const RATE_HZ: u64 = 1000;

/// The default deployment with the period watchdog at its widest (62 ms: a quarter of the
/// default heartbeat time-out): `--realtime` paces the loop on this test machine's clock,
/// which is no real-time host (with the default 3 ms bound a loaded CI machine's scheduling
/// latency is a `period_missed` emergency stop, as it must be on a rack PC).
fn realtime_deployment() -> &'static str {
    static PATH: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    PATH.get_or_init(|| {
        let text = std::fs::read_to_string(repo().join("configs/deployment.toml")).unwrap();
        let line = text
            .lines()
            .find(|l| l.trim_start().starts_with("# max_period_ms"))
            .expect("configs/deployment.toml names max_period_ms");
        let p =
            std::env::temp_dir().join(format!("st-records-{}-deployment.toml", std::process::id()));
        std::fs::write(&p, text.replace(line, "max_period_ms = 62.0")).unwrap();
        p.to_str().unwrap().to_string()
    })
}

fn spawn(args: &[&str]) -> Child {
    let mut args = args.to_vec();
    if args.contains(&"--realtime") {
        // And the reduced plant: these tests are about signals and records, and the full
        // model's CPU, with the suite's other real-time runs beside it on a 2-core machine,
        // once held the loop to 0.7x real time until a tracking stop pre-empted the signal's.
        args.extend(["--config", realtime_deployment(), "--plant", "reduced"]);
    }
    Command::new(bin())
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits for the child with a bound (a hang fails the test, it does not hang it).
fn finish(mut c: Child) -> Output {
    let t0 = Instant::now();
    loop {
        if c.try_wait().unwrap().is_some() {
            return c.wait_with_output().unwrap();
        }
        if t0.elapsed() > Duration::from_secs(300) {
            let _ = c.kill();
            let out = c.wait_with_output().unwrap();
            panic!(
                "the child did not end within 300 s\nstdout:\n{}\nstderr:\n{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The sidecar as it is on disk now.
fn sidecar(d: &Path) -> Option<serde_json::Value> {
    let t = std::fs::read_to_string(d.join("simulate.json")).ok()?;
    serde_json::from_str(&t).ok()
}

/// Waits until the sidecar (rewritten every second by the writer) counts `n` records.
fn wait_records(d: &Path, n: u64, c: &mut Child) {
    let t0 = Instant::now();
    loop {
        let got = sidecar(d).and_then(|m| m["records"].as_u64()).unwrap_or(0);
        if got >= n {
            return;
        }
        if let Some(st) = c.try_wait().unwrap() {
            let mut e = String::new();
            if let Some(s) = c.stderr.as_mut() {
                let _ = s.read_to_string(&mut e);
            }
            panic!("the child ended ({st}) before {n} records (had {got}): {e}");
        }
        assert!(
            t0.elapsed() < Duration::from_secs(240),
            "no {n} records in 240 s"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn signal(c: &Child, s: Signal) {
    kill(Pid::from_raw(c.id() as i32), s).unwrap();
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn sigterm_is_a_controlled_stop_with_the_final_report_and_exit_status_3() {
    let d = dir("sigterm");
    let p = profile(&d, 60.0);
    let mut c = spawn(&[
        "simulate",
        "--realtime",
        "--profile",
        p.to_str().unwrap(),
        "--telemetry",
        d.to_str().unwrap(),
    ]);
    wait_records(&d, 3000, &mut c);
    signal(&c, Signal::SIGTERM);
    let out = finish(c);
    let (so, se) = (text(&out.stdout), text(&out.stderr));
    assert_eq!(out.status.code(), Some(3), "stdout:\n{so}\nstderr:\n{se}");
    assert!(
        so.contains("final state: finalized; cause: operator abort [operator_abort]"),
        "{so}"
    );
    assert!(so.contains("states visited:"), "{so}");
    assert!(
        se.contains("the run was stopped before its end (operator or signal) (exit status 3)"),
        "{se}"
    );
    let m = sidecar(&d).unwrap();
    assert_eq!(m["complete"], serde_json::json!(true));
    assert_eq!(m["final_state"], serde_json::json!("finalized"));
    assert_eq!(m["cause"], serde_json::json!("operator_abort"));
    // Stopped well before the profile's 60 s.
    let records = m["records"].as_u64().unwrap();
    assert!(records < 40 * RATE_HZ, "{records}");
    assert!(m["report"]
        .as_str()
        .unwrap()
        .contains("final state: finalized"));
    let _ = std::fs::remove_dir_all(d);
}

#[test]
fn a_second_signal_is_an_emergency_stop_with_the_final_report_and_exit_status_4() {
    let d = dir("sigint2");
    let p = profile(&d, 60.0);
    let mut c = spawn(&[
        "simulate",
        "--realtime",
        "--profile",
        p.to_str().unwrap(),
        "--telemetry",
        d.to_str().unwrap(),
    ]);
    wait_records(&d, 3000, &mut c);
    signal(&c, Signal::SIGINT);
    // The controlled stop's ramp home and depressurising take longer than this.
    std::thread::sleep(Duration::from_millis(100));
    signal(&c, Signal::SIGINT);
    let out = finish(c);
    let (so, se) = (text(&out.stdout), text(&out.stderr));
    assert_eq!(out.status.code(), Some(4), "stdout:\n{so}\nstderr:\n{se}");
    assert!(
        so.contains("final state: fault; cause: emergency stop requested [emergency_request]"),
        "{so}"
    );
    assert!(se.contains("(exit status 4)"), "{se}");
    assert_eq!(
        sidecar(&d).unwrap()["final_state"],
        serde_json::json!("fault")
    );
    let _ = std::fs::remove_dir_all(d);
}

#[test]
fn a_completed_simulation_exits_0_and_one_that_faults_exits_4() {
    let d = dir("exit");
    // A profile that completes: exit 0, nothing on stderr about the ending.
    let p = profile(&d, 3.0);
    let out = finish(spawn(&["simulate", "--profile", p.to_str().unwrap()]));
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("cause: profile completed [profile_end]"));
    // A fault: the E-stop chain opens while the default 10 s sine runs.
    let out = finish(spawn(&["simulate", "--fault", "5@estop"]));
    let so = text(&out.stdout);
    assert_eq!(out.status.code(), Some(4), "{so}");
    assert!(so.contains("final state: fault"), "{so}");
    let _ = std::fs::remove_dir_all(d);
}

/// A Python with numpy: `SHAKETABLE_PYTHON`, the CI venv (`PYTHON_VENV` or `.venv-ci` at the
/// repository root, as scripts/stages/python.sh makes it), or `python3`.
fn numpy_python() -> Option<PathBuf> {
    let mut c: Vec<PathBuf> = Vec::new();
    if let Some(p) = std::env::var_os("SHAKETABLE_PYTHON") {
        c.push(p.into());
    }
    if let Some(v) = std::env::var_os("PYTHON_VENV") {
        c.push(Path::new(&v).join("bin/python"));
    }
    c.push(repo().join(".venv-ci/bin/python"));
    c.push("python3".into());
    c.into_iter().find(|p| {
        Command::new(p)
            .args(["-c", "import numpy"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    })
}

/// Header length and record count of an `.npy` file as written by the runtime (version
/// 1.0 header, shape `(n,)`): the reader of last resort when no numpy is at hand.
fn npy_header(bytes: &[u8]) -> (u64, u64) {
    assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
    let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let h = String::from_utf8_lossy(&bytes[10..10 + hlen]).into_owned();
    let at = h.find("'shape': (").unwrap() + "'shape': (".len();
    let end = h[at..].find(',').unwrap();
    ((10 + hlen) as u64, h[at..at + end].trim().parse().unwrap())
}

/// (records numpy reads, whole records on disk, cycle numbers consecutive from 0).
fn read_npy(p: &Path) -> (u64, u64, bool) {
    let size = std::fs::metadata(p).unwrap().len();
    let Some(py) = numpy_python() else {
        eprintln!("no Python with numpy found: the header is checked by the test's own reader");
        let b = std::fs::read(p).unwrap();
        let (h, n) = npy_header(&b);
        let ok = (0..n).all(|i| {
            let at = (h + i * RECORD_BYTES) as usize;
            u64::from_le_bytes(b[at..at + 8].try_into().unwrap()) == i
        });
        return (n, (size - h) / RECORD_BYTES, ok);
    };
    let script = "import sys, numpy as np\n\
        p = sys.argv[1]\n\
        a = np.load(p, allow_pickle=False)\n\
        f = open(p, 'rb'); np.lib.format.read_magic(f); np.lib.format.read_array_header_1_0(f)\n\
        off = f.tell()\n\
        import os\n\
        ok = bool((a['cycle'] == np.arange(len(a))).all())\n\
        print(len(a), (os.path.getsize(p) - off) // a.dtype.itemsize, int(ok))\n";
    let out = Command::new(&py)
        .args(["-c", script, p.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "numpy: {}", text(&out.stderr));
    let t = text(&out.stdout);
    let v: Vec<u64> = t.split_whitespace().map(|x| x.parse().unwrap()).collect();
    assert_eq!(v.len(), 3, "{t}");
    assert!(size >= v[1] * RECORD_BYTES);
    (v[0], v[1], v[2] == 1)
}

#[test]
fn after_sigkill_numpy_reads_the_telemetry_up_to_the_last_second_and_the_sidecar_says_unfinished() {
    let d = dir("sigkill");
    let p = profile(&d, 60.0);
    let mut c = spawn(&[
        "simulate",
        "--realtime",
        "--profile",
        p.to_str().unwrap(),
        "--telemetry",
        d.to_str().unwrap(),
    ]);
    wait_records(&d, 4000, &mut c);
    signal(&c, Signal::SIGKILL);
    let out = finish(c);
    assert_eq!(out.status.code(), None, "killed by the signal");
    let (n, on_disk, consecutive) = read_npy(&d.join("simulate.npy"));
    eprintln!("after SIGKILL: numpy reads {n} records, {on_disk} whole records on disk");
    assert!(n >= 4000, "{n}");
    assert!(on_disk >= n);
    // At most one second of the run (at 1 kHz) beyond what the header counts.
    assert!(on_disk - n <= RATE_HZ, "header {n}, on disk {on_disk}");
    assert!(consecutive, "the records numpy reads are cycles 0..{n}");
    let m = sidecar(&d).unwrap();
    assert_eq!(m["complete"], serde_json::json!(false), "{m}");
    assert!(m.get("final_state").is_none(), "{m}");
    let side = m["records"].as_u64().unwrap();
    assert!(
        side <= n && n - side <= 2 * RATE_HZ,
        "sidecar {side}, header {n}"
    );
    // The lock a killed instance held is gone with it: the next run on the same path starts.
    let q = profile(&d, 3.0);
    let out = finish(spawn(&[
        "simulate",
        "--profile",
        q.to_str().unwrap(),
        "--telemetry",
        d.to_str().unwrap(),
    ]));
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let _ = std::fs::remove_dir_all(d);
}

#[test]
fn a_second_instance_on_one_telemetry_path_is_refused_naming_the_path_and_the_first_pid() {
    let d = dir("twice");
    let p = profile(&d, 60.0);
    let args = [
        "simulate",
        "--realtime",
        "--profile",
        p.to_str().unwrap(),
        "--telemetry",
        d.to_str().unwrap(),
    ];
    let mut first = spawn(&args);
    wait_records(&d, 500, &mut first);
    let second = finish(spawn(&args));
    let se = text(&second.stderr);
    assert_eq!(second.status.code(), Some(1), "{se}");
    let npy = d.join("simulate.npy");
    assert!(
        se.contains(&format!(
            "{}: in use by another shaketable instance (pid {}",
            npy.display(),
            first.id()
        )),
        "{se}"
    );
    // The first one's record is untouched and goes on.
    let before = sidecar(&d).unwrap()["records"].as_u64().unwrap();
    wait_records(&d, before + 1000, &mut first);
    signal(&first, Signal::SIGTERM);
    let out = finish(first);
    assert_eq!(out.status.code(), Some(3), "{}", text(&out.stderr));
    let (n, on_disk, consecutive) = read_npy(&npy);
    assert!(consecutive && n == on_disk && n > before, "{n} {on_disk}");
    let _ = std::fs::remove_dir_all(d);
}

#[test]
fn a_write_failure_mid_run_stops_the_recording_and_the_report_is_printed_and_kept() {
    // Without root there is no small full file system to write on; a file-size limit
    // (`ulimit -f`, with SIGXFSZ ignored so the write fails with EFBIG instead of killing
    // the process) makes the telemetry file's writes fail mid-run as a full disk does.
    let d = dir("full");
    let p = profile(&d, 4.0);
    // 2048 blocks of 512 bytes (dash) or 1024 (bash): 1–2 MiB, 1600–3200 records; the run
    // makes more than 6000.
    let out = Command::new("sh")
        .args([
            "-c",
            "ulimit -f 2048 && trap '' XFSZ && exec \"$0\" \"$@\"",
            bin(),
            "simulate",
            "--profile",
            p.to_str().unwrap(),
            "--telemetry",
            d.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let (so, se) = (text(&out.stdout), text(&out.stderr));
    assert_eq!(out.status.code(), Some(6), "stdout:\n{so}\nstderr:\n{se}");
    // The whole report is printed, with the recording's failure.
    assert!(
        so.contains("final state: finalized; cause: profile completed"),
        "{so}"
    );
    assert!(so.contains("writing failed after"), "{so}");
    assert!(so.contains("File too large"), "{so}");
    // The event, as it happened, on the log.
    assert!(se.contains("recording stopped, the run went on"), "{se}");
    assert!(se.contains("(exit status 6)"), "{se}");
    // The sidecar (small: it fits) is final and says why the record is short.
    let m = sidecar(&d).unwrap();
    assert_eq!(m["complete"], serde_json::json!(true));
    assert_eq!(m["final_state"], serde_json::json!("finalized"));
    assert!(m["recording_error"]
        .as_str()
        .unwrap()
        .contains("File too large"));
    assert!(m["lost"].as_u64().unwrap() > 1000, "{m}");
    // What is in the file reads whole.
    let (n, on_disk, consecutive) = read_npy(&d.join("simulate.npy"));
    assert!(n > 1000 && on_disk == n && consecutive, "{n} {on_disk}");
    assert_eq!(m["records"].as_u64(), Some(n));
    let _ = std::fs::remove_dir_all(d);
}

#[test]
fn a_disk_full_from_the_start_refuses_the_run_before_it_moves_naming_the_file() {
    // /dev/full: every write fails with ENOSPC.
    let d = dir("devfull");
    std::os::unix::fs::symlink("/dev/full", d.join("simulate.npy")).unwrap();
    let out = finish(spawn(&["simulate", "--telemetry", d.to_str().unwrap()]));
    let se = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{se}");
    assert!(
        se.contains(&format!(
            "{}: No space left on device",
            d.join("simulate.npy").display()
        )),
        "{se}"
    );
    assert!(!text(&out.stdout).contains("states visited"), "nothing ran");
    let _ = std::fs::remove_dir_all(d);
}
