//! The live console's set-up for `run` and `simulate` (docs/console.md): the address from
//! `--console` or the deployment's `[console] listen`, the token file, the cycle's tap at
//! the decimation that gives `[console] update_hz`, the console's own request queue into
//! the loop, and the events thread that feeds both the log and the console's event log.
//! Nothing here starts when the console is off, and the loop is then exactly the one
//! without it. Not real-time safe (set-up and tear-down only).

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use shaketable_console::{Console, ConsoleOptions, LogBook};
use shaketable_motion::cycle::Request;
use shaketable_runtime::deployment::Deployment;
use shaketable_runtime::driver::Status;
use shaketable_runtime::engine::Event;
use shaketable_runtime::queue;
use shaketable_runtime::tap::{self, TapTx, VibBoard};

use crate::error::Error;
use crate::setup::What;

/// Capacity of the console → loop queue for `pause` and `resume` (as the operator socket's).
const REQUEST_QUEUE: usize = 8;

/// A started console and the loop's ends of its paths.
pub struct Live {
    /// The server (dropping it stops it).
    pub console: Console,
    /// The cycle's end of the tap (`Runtime::with_console`).
    pub tap: Option<TapTx>,
    /// The loop's end of the console's request queue.
    pub requests: queue::Rx<Request>,
    /// The live test's figures.
    pub vib: Arc<VibBoard>,
    /// `<token file>.lock`: a second instance on the same token file is refused before it
    /// replaces this one's token.
    _lock: shaketable_runtime::lock::InstanceLock,
}

/// The token file: `[console] token_file`, else `console.token` in the telemetry
/// directory, else `shaketable-console-<pid>.token` in the temporary directory.
fn token_path(dep: &Deployment, telemetry: Option<&Path>) -> PathBuf {
    if !dep.console.token_file.is_empty() {
        return PathBuf::from(&dep.console.token_file);
    }
    match telemetry {
        Some(d) if !d.as_os_str().is_empty() => d.join("console.token"),
        _ => std::env::temp_dir().join(format!("shaketable-console-{}.token", std::process::id())),
    }
}

/// `/api/info` (crates/console/SCHEMA.md).
fn info(
    meta: &serde_json::Value,
    what: &What,
    dep: &Deployment,
    mode: &str,
    update_hz: f64,
) -> serde_json::Value {
    let test = match what {
        What::Profile(_) => serde_json::Value::Null,
        What::Test(t) => {
            let kind = match t.spec.kind {
                shaketable_vibration::spec::TestKind::Random(_) => "random",
                shaketable_vibration::spec::TestKind::Sine(_) => "sine",
                shaketable_vibration::spec::TestKind::Replication { .. } => "replication",
            };
            serde_json::json!({"kind": kind, "name": t.spec.name})
        }
    };
    // Each node's bus (names joined when a standard node's devices sit on two).
    let buses = dep.plan().ok().map(|p| p.node_buses());
    let nodes: Vec<serde_json::Value> = shaketable_console::json::NODE_NAMES
        .iter()
        .enumerate()
        .map(|(i, n)| {
            let on = buses
                .as_ref()
                .and_then(|b| b.get(i))
                .filter(|b| !b.is_empty());
            let join = |f: fn(&(String, String)) -> &str| {
                on.map(|b| b.iter().map(f).collect::<Vec<_>>().join(", "))
            };
            serde_json::json!({
                "name": n,
                "bus": join(|b| b.0.as_str()),
                "interface": join(|b| b.1.as_str()),
            })
        })
        .collect();
    serde_json::json!({
        "version": env!("CARGO_PKG_VERSION"),
        "mode": mode,
        "profile": meta.get("profile").cloned().unwrap_or_default(),
        "table_sha256": meta.get("table_sha256").cloned().unwrap_or_default(),
        "deployment_sha256": meta.get("deployment_sha256").cloned().unwrap_or_default(),
        "rate_hz": dep.loop_.rate_hz,
        "update_hz": update_hz,
        "dof": ["x", "y", "z", "roll", "pitch", "yaw"],
        "actuators": ["S1", "S2", "S3", "T1", "T2", "T3"],
        "nodes": nodes,
        "test": test,
        "commands": ["pause", "resume", "stop", "abort", "emergency"],
    })
}

/// Starts the console when `--console ADDR` (`listen`) or `[console] listen` names an
/// address; `None` when neither does. Prints the one stable line
/// `console: http://ADDR/ token file PATH` on stderr.
pub(crate) fn start(
    dep: &Deployment,
    listen: Option<SocketAddr>,
    telemetry: Option<&Path>,
    meta: &serde_json::Value,
    what: &What,
    mode: &str,
    status: Arc<Status>,
) -> Result<Option<Live>, Error> {
    let addr = match listen {
        Some(a) => a,
        None => match dep.console.address()? {
            Some(a) => a,
            None => return Ok(None),
        },
    };
    let token_file = token_path(dep, telemetry);
    if let Some(p) = token_file.parent() {
        if !p.as_os_str().is_empty() {
            std::fs::create_dir_all(p).map_err(|source| Error::Io {
                path: p.to_path_buf(),
                source,
            })?;
        }
    }
    let mut lock_path = token_file.as_os_str().to_owned();
    lock_path.push(".lock");
    let lock = shaketable_runtime::lock::InstanceLock::acquire(Path::new(&lock_path), &token_file)?;
    let every = tap::decimation(dep.loop_.rate_hz, dep.console.update_hz);
    let (tap_tx, tap_rx) = tap::tap(every);
    let (req_tx, req_rx) = queue::bounded::<Request>(REQUEST_QUEUE);
    let vib = VibBoard::shared();
    let update_hz = dep.loop_.rate_hz / f64::from(every);
    let console = Console::start(
        ConsoleOptions {
            listen: addr,
            update_hz,
            rate_hz: dep.loop_.rate_hz,
            max_viewers: dep.console.max_viewers,
            token_file,
            info: info(meta, what, dep, mode, update_hz),
        },
        tap_rx,
        status,
        req_tx,
        vib.clone(),
    )
    .map_err(Error::Console)?;
    if !console.addr().ip().is_loopback() {
        eprintln!(
            "warning: the console listens on {}, not a loopback address: anyone who reaches \
             it can watch the table; commands still need the token",
            console.addr()
        );
    }
    eprintln!("{}", console.banner());
    Ok(Some(Live {
        console,
        tap: Some(tap_tx),
        requests: req_rx,
        vib,
        _lock: lock,
    }))
}

/// The events thread: drains the runtime's event queue (the cycle never waits on it), logs
/// each event and, with a console, adds it to the console's event log; ends once the
/// runtime's end is gone and everything queued is logged. Returns the events (for the run
/// report).
pub(crate) fn events_thread(
    mut rx: queue::Rx<Event>,
    log: Option<Arc<LogBook>>,
) -> Result<std::thread::JoinHandle<Vec<Event>>, Error> {
    std::thread::Builder::new()
        .name("events".into())
        .spawn(move || {
            let mut v = Vec::new();
            loop {
                match rx.try_recv() {
                    Some(e) => {
                        let line = shaketable_runtime::report::log_event(&e);
                        if let Some(l) = &log {
                            l.push_event(&e, &line);
                        }
                        v.push(e);
                    }
                    None if rx.is_abandoned() => break,
                    None => std::thread::sleep(std::time::Duration::from_millis(5)),
                }
            }
            v
        })
        .map_err(|source| Error::Thread {
            name: "events",
            source,
        })
}
