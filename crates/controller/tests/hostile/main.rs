//! The hostile-input test: several hundred malformed deployments, tables, profiles, test
//! files, design studies and command-line switches, generated from per-field value lists, each given to the
//! real `shaketable` binary (`SHAKETABLE_BIN` overrides it, for the figures of an older
//! build) in a fresh temporary directory with a wall-clock time-out. Every case is
//! classified (accepted, refused with or without a clear error, panic, abort, hang); the
//! test fails on any panic, abort or hang, on a refused case accepted, on a refusal that
//! does not name the file (or switch), the field and the value, and on a valid value
//! refused. It prints `hostile: N tried, C clear errors, A accepted, P panics, B aborts,
//! H hangs` and the failing cases by name. `HOSTILE_FILTER=text` runs the cases whose name
//! contains it.

mod case;
mod cli;
mod deployment;
mod gen;
mod profile;
mod sizes;
mod study;
mod table;
mod test_file;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use case::{Case, Expect};

/// Longest a case may run before it is killed and counted as a hang.
const TIMEOUT: Duration = Duration::from_secs(20);
/// Worker threads (the machine may be a loaded 2-core one).
const THREADS: usize = 3;

/// How one case ended.
#[derive(Debug, Clone, PartialEq)]
enum Outcome {
    Accepted,
    /// Refused; `true` when the error is clear (every expected text in stderr).
    Refused(bool),
    Panic,
    Abort(i32),
    Hang,
    /// The binary could not be started or the files written.
    Harness(String),
}

fn binary() -> PathBuf {
    std::env::var_os("SHAKETABLE_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_shaketable")))
}

/// Writes a case file; text starting with U+FFFF `LATIN1` is written one byte per char
/// (to make files that are not UTF-8).
fn write_file(path: &Path, text: &str) -> std::io::Result<()> {
    match text.strip_prefix("\u{FFFF}LATIN1") {
        Some(rest) => {
            let bytes: Vec<u8> = rest.chars().map(|c| c as u32 as u8).collect();
            std::fs::write(path, bytes)
        }
        None => std::fs::write(path, text),
    }
}

fn run(case: &Case, dir: &Path) -> (Outcome, String) {
    if let Err(e) = std::fs::create_dir_all(dir) {
        return (Outcome::Harness(format!("mkdir: {e}")), String::new());
    }
    for (name, text) in &case.files {
        if let Err(e) = write_file(&dir.join(name), text) {
            return (
                Outcome::Harness(format!("write {name}: {e}")),
                String::new(),
            );
        }
    }
    let d = dir.display().to_string();
    let args: Vec<String> = case.args.iter().map(|a| a.replace("{dir}", &d)).collect();
    let out_path = dir.join("_stdout");
    let err_path = dir.join("_stderr");
    let (Ok(so), Ok(se)) = (
        std::fs::File::create(&out_path),
        std::fs::File::create(&err_path),
    ) else {
        return (Outcome::Harness("output files".into()), String::new());
    };
    let child = Command::new(binary())
        .args(&args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(so)
        .stderr(se)
        .spawn();
    let mut child = match child {
        Ok(c) => c,
        Err(e) => return (Outcome::Harness(format!("spawn: {e}")), String::new()),
    };
    let start = Instant::now();
    let status = loop {
        match child.try_wait() {
            Ok(Some(s)) => break Some(s),
            Ok(None) if start.elapsed() > TIMEOUT => {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(5)),
            Err(e) => return (Outcome::Harness(format!("wait: {e}")), String::new()),
        }
    };
    let stderr =
        String::from_utf8_lossy(&std::fs::read(&err_path).unwrap_or_default()).into_owned();
    let Some(status) = status else {
        return (Outcome::Hang, stderr);
    };
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        if let Some(sig) = status.signal() {
            return (Outcome::Abort(sig), stderr);
        }
    }
    if status.code() == Some(101) || stderr.contains("panicked") {
        return (Outcome::Panic, stderr);
    }
    if status.success() {
        return (Outcome::Accepted, stderr);
    }
    let clear = match &case.expect {
        Expect::Refused(texts) | Expect::AcceptedOrBeyondHardware(texts) => {
            texts.iter().all(|t| stderr.contains(t.as_str()))
        }
        Expect::Accepted => false,
    };
    (Outcome::Refused(clear), stderr)
}

/// Why a case fails the test, if it does.
fn failure(case: &Case, o: &Outcome) -> Option<String> {
    match (o, &case.expect) {
        (Outcome::Panic, _) => Some("panicked".into()),
        (Outcome::Abort(s), _) => Some(format!("killed by signal {s}")),
        (Outcome::Hang, _) => Some(format!("still running after {} s", TIMEOUT.as_secs())),
        (Outcome::Harness(m), _) => Some(format!("harness: {m}")),
        (Outcome::Accepted, Expect::Refused(_)) => Some("accepted, expected refused".into()),
        (Outcome::Refused(false), Expect::Refused(t)) => {
            Some(format!("refused without a clear error (wanted {t:?})"))
        }
        (Outcome::Refused(_), Expect::Accepted) => Some("refused, expected accepted".into()),
        (Outcome::Refused(false), Expect::AcceptedOrBeyondHardware(t)) => Some(format!(
            "refused, expected accepted or the drive pre-check's refusal (wanted {t:?})"
        )),
        _ => None,
    }
}

#[test]
fn hostile_inputs_are_refused_clearly_and_never_crash_or_hang() {
    let mut cases: Vec<Case> = Vec::new();
    cases.extend(deployment::cases());
    cases.extend(table::cases());
    cases.extend(test_file::cases());
    cases.extend(profile::cases());
    cases.extend(cli::cases());
    cases.extend(sizes::cases());
    cases.extend(study::cases());
    if let Ok(f) = std::env::var("HOSTILE_FILTER") {
        cases.retain(|c| c.name.contains(&f));
    }
    let mut names = std::collections::HashSet::new();
    for c in &cases {
        assert!(
            names.insert(c.name.clone()),
            "duplicate case name {}",
            c.name
        );
    }
    let root = std::env::temp_dir().join(format!("shaketable-hostile-{}", std::process::id()));
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, Outcome, String)>> = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..THREADS {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(c) = cases.get(i) else { break };
                let dir = root.join(format!("{i}"));
                let (o, err) = run(c, &dir);
                let _ = std::fs::remove_dir_all(&dir);
                if let Ok(mut r) = results.lock() {
                    r.push((i, o, err));
                }
            });
        }
    });
    let _ = std::fs::remove_dir_all(&root);
    let mut results = results.into_inner().unwrap_or_default();
    results.sort_by_key(|r| r.0);
    let count = |f: &dyn Fn(&Outcome) -> bool| results.iter().filter(|r| f(&r.1)).count();
    let tally = format!(
        "hostile: {} tried, {} clear errors, {} accepted, {} panics, {} aborts, {} hangs \
         ({} refused without a clear error)",
        results.len(),
        count(&|o| *o == Outcome::Refused(true)),
        count(&|o| *o == Outcome::Accepted),
        count(&|o| *o == Outcome::Panic),
        count(&|o| matches!(o, Outcome::Abort(_))),
        count(&|o| *o == Outcome::Hang),
        count(&|o| *o == Outcome::Refused(false)),
    );
    let mut failed = Vec::new();
    for (i, o, err) in &results {
        let c = &cases[*i];
        if let Some(why) = failure(c, o) {
            let last = err
                .lines()
                .last()
                .unwrap_or("")
                .chars()
                .take(300)
                .collect::<String>();
            failed.push(format!("  {}: {why}\n      stderr: {last}", c.name));
        }
    }
    let mut e = std::io::stderr().lock();
    let _ = writeln!(e, "{tally}");
    for f in &failed {
        let _ = writeln!(e, "{f}");
    }
    println!("{tally}");
    assert!(
        failed.is_empty(),
        "{} of {} hostile cases failed (above)",
        failed.len(),
        results.len()
    );
}
