//! `shaketable run`: the controller on the table's hardware, over the SocketCAN interfaces
//! the deployment names and nothing else (never a fallback to simulation), with the
//! deployment's real-time settings, the operator socket, signals and telemetry.
//!
//! Set-up and tear-down here are not real-time safe; the loop inside is the runtime's
//! real-time cycle ([`shaketable_runtime::driver::run_loop_with`]).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use shaketable_canbus::master::{BusMaster, Network};
use shaketable_canbus::transport::Transport;
use shaketable_runtime::driver::{self, LoopOptions, Status};
use shaketable_runtime::engine::{Event, Runtime};
use shaketable_runtime::hardware::{Commissioning, Hardware};
use shaketable_runtime::link::OwnProfile;
use shaketable_runtime::queue;
use shaketable_runtime::report::Ending;
use shaketable_runtime::rt::RtClock;
use shaketable_runtime::source::TestOptions;
use shaketable_runtime::standard::StandardProfile;

use crate::error::Error;
use crate::setup::{open_buses, Headline, Inputs, Play, Setup, Telemetry};

/// Longest wait for every node's boot-up while commissioning, ns.
const BOOT_TIMEOUT_NS: u64 = 5_000_000_000;

/// What `shaketable run` runs.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Deployment TOML (required: it names the buses).
    pub deployment: PathBuf,
    /// Profile TOML (or `test`).
    pub profile: Option<PathBuf>,
    /// A vibration test to run live instead of a profile.
    pub test: Option<TestOptions>,
    /// Table TOML (default: the embedded reference table).
    pub table: Option<PathBuf>,
    /// Telemetry directory (default: the deployment's `[telemetry] directory`).
    pub telemetry: Option<PathBuf>,
    /// Show a progress bar.
    pub progress: bool,
    /// The status block the signal thread raises SIGINT/SIGTERM on (`main` installs it
    /// before any other thread exists); `None`: installed here, before the buses open.
    pub status: Option<Arc<Status>>,
    /// Start the live console on this address (`--console`), whatever the deployment's
    /// `[console] listen` says; `None`: the deployment's (off when absent).
    pub console: Option<std::net::SocketAddr>,
}

/// `shaketable run`: the controller on real CAN interfaces. Returns the final report and
/// how the run ended (its exit status, the rule `simulate` shares); set-up failures are
/// `Err`. Not
/// real-time safe as a whole; the loop thread (the caller's) gets the deployment's
/// real-time settings.
pub fn run(o: &RunOptions) -> Result<(String, Ending), Error> {
    let play = match (&o.profile, &o.test) {
        (Some(p), None) => Play::Profile(Some(p.clone())),
        (None, Some(t)) => Play::Test(t.clone()),
        _ => return Err(Error::ProfileOrTest),
    };
    // The profile is checked against the table and the payload before anything moves.
    let setup = Setup::load(&Inputs {
        table: o.table.clone(),
        deployment: Some(o.deployment.clone()),
        play,
    })?;

    // Signals: blocked before any other thread exists (`main` does it first thing).
    let status = match &o.status {
        Some(s) => s.clone(),
        None => {
            let s = Status::shared();
            driver::install_signals(s.clone())?;
            s
        }
    };

    let clock = RtClock::new();
    if let Some(sp) = setup.base.standard.clone() {
        // Standard devices: SocketCAN only, never a simulation.
        let transports = crate::setup::open_std_buses(&sp, clock.transport_clock())?;
        print_std_buses(&sp);
        let interfaces: Vec<String> = sp.buses.iter().map(|b| b.interface.clone()).collect();
        let hw = StandardProfile::new(*sp, transports);
        return drive(o, setup, status, clock, hw, interfaces, &|hw| {
            let mut text = String::new();
            for (i, n) in hw.plan().nodes.iter().enumerate() {
                if let Some(Some(id)) = hw.identities().get(i) {
                    text.push_str(&format!(
                        "node {}: vendor 0x{:08X} product 0x{:08X} revision {} serial {}, \
                         commissioned in {} ms\n",
                        n.name,
                        id.vendor_id,
                        id.product_code,
                        id.revision.map_or("?".into(), |r| format!("0x{r:08X}")),
                        id.serial.map_or("?".into(), |s| format!("0x{s:08X}")),
                        id.commission_ns / 1_000_000
                    ));
                }
            }
            text
        });
    }
    let plan = &setup.base.plan;
    let transports = open_buses(plan, clock.transport_clock(), |b| {
        BusMaster::new(plan, b).accepted_cob_ids()
    })?;
    for b in &plan.buses {
        println!(
            "bus {} on {} ({}, {} kbit/s{})",
            b.config.name,
            b.config.interface,
            if b.is_fd() { "CAN FD" } else { "classic" },
            b.config.bitrate / 1000,
            if b.is_fd() {
                format!(", data {} kbit/s", b.data_bitrate() / 1000)
            } else {
                String::new()
            }
        );
    }
    let interfaces: Vec<String> = plan
        .buses
        .iter()
        .map(|b| b.config.interface.clone())
        .collect();
    let cfg = setup.base.runtime_config();
    let decode = setup.base.decode(&cfg);
    let hw = OwnProfile::new(Network::new(&setup.base.plan, transports), decode, cfg.mode);
    drive(o, setup, status, clock, hw, interfaces, &|hw| {
        let mut text = String::new();
        for (m, t) in hw.network().buses() {
            let c = t.counters();
            text.push_str(&format!(
                "bus {}: tx {} rx {} tx-queue-full {} error frames {}\n",
                m.bus_index(),
                c.tx,
                c.rx,
                c.tx_queue_full,
                c.error_frames
            ));
        }
        text
    })
}

/// One line per bus of a standard deployment, as `run` and `commission` open them.
fn print_std_buses(sp: &shaketable_canbus::standard::plan::StdPlan) {
    for b in &sp.buses {
        println!(
            "bus {} on {} (classic, {} kbit/s, standard profile)",
            b.name,
            b.interface,
            b.bitrate / 1000
        );
    }
}

/// `shaketable commission`: commissioning only, on the deployment's SocketCAN interfaces
/// (never a simulation), as `run` does it before its loop: every node's boot-up, identity
/// compared, modes and PDO maps written and read back, heartbeats; then every node back to
/// NMT pre-operational. Nothing is driven: no SYNC, no PDO, the power unit untouched. What a
/// commissioning engineer runs after wiring a new valve or sensor. Returns the per-node
/// lines (identity, time); a refusal is `Err` with the node, object and value. Not real-time
/// safe.
pub fn commission(deployment: &Path, table: Option<&Path>) -> Result<String, Error> {
    let base = crate::setup::Base::load(table, Some(deployment))?;
    let dep = &base.deployment;
    let c = Commissioning {
        heartbeat_period_ms: dep.can.heartbeat_period_ms,
        heartbeat_timeout_ms: dep.can.heartbeat_timeout_ms,
        timeout_ns: BOOT_TIMEOUT_NS,
    };
    let clock = RtClock::new();
    let t0 = Instant::now();
    let mut text = String::new();
    if let Some(sp) = base.standard.clone() {
        let transports = crate::setup::open_std_buses(&sp, clock.transport_clock())?;
        print_std_buses(&sp);
        let mut hw = StandardProfile::new(*sp, transports);
        let n = hw.commission(&c)?;
        for (i, node) in hw.plan().nodes.iter().enumerate() {
            if let Some(Some(id)) = hw.identities().get(i) {
                text.push_str(&format!(
                    "node {} ({} id {} on {}): vendor 0x{:08X} product 0x{:08X} revision {} \
                     serial {}, commissioned in {} ms\n",
                    node.name,
                    node.profile.name(),
                    node.node_id,
                    hw.plan().buses[node.bus].name,
                    id.vendor_id,
                    id.product_code,
                    id.revision.map_or("?".into(), |r| format!("0x{r:08X}")),
                    id.serial.map_or("?".into(), |s| format!("0x{s:08X}")),
                    id.commission_ns / 1_000_000
                ));
            }
        }
        hw.shutdown();
        text.push_str(&format!(
            "commissioned {n} standard nodes in {:.1} s; all back in NMT pre-operational\n",
            t0.elapsed().as_secs_f64()
        ));
        return Ok(text);
    }
    let plan = &base.plan;
    let transports = open_buses(plan, clock.transport_clock(), |b| {
        BusMaster::new(plan, b).accepted_cob_ids()
    })?;
    let cfg = base.runtime_config();
    let decode = base.decode(&cfg);
    let mut hw = OwnProfile::new(Network::new(plan, transports), decode, cfg.mode);
    let n = hw.commission(&c)?;
    hw.shutdown();
    text.push_str(&format!(
        "commissioned {n} nodes (own drive profile) in {:.1} s; all back in NMT pre-operational\n",
        t0.elapsed().as_secs_f64()
    ));
    Ok(text)
}

/// The run on hardware `hw`: commissioning, the loop, shutdown and the report; `bus_lines`
/// adds the hardware's own lines to the report.
fn drive<H: Hardware>(
    o: &RunOptions,
    setup: Setup,
    status: Arc<Status>,
    clock: RtClock,
    mut hw: H,
    interfaces: Vec<String>,
    bus_lines: &dyn Fn(&H) -> String,
) -> Result<(String, Ending), Error>
where
    Error: From<H::CommissionError>,
{
    let meta = setup.metadata("run", Some(interfaces.clone()));
    let record_head = setup.record_head("run");
    let Setup {
        base,
        controller,
        what,
        name,
        ..
    } = setup;
    let dep = &base.deployment;
    let cfg = base.runtime_config();

    let tdir = o
        .telemetry
        .clone()
        .unwrap_or_else(|| PathBuf::from(&dep.telemetry.directory));
    // The live console's threads, like the test controller's, start before the loop thread
    // takes its real-time settings: they keep normal scheduling.
    let mut live = crate::console::start(
        dep,
        o.console,
        Some(tdir.as_path()),
        &meta,
        &what,
        "run",
        status.clone(),
    )?;
    // The test controller's thread starts before the loop thread takes its real-time
    // settings, so it keeps normal scheduling and runs beside the loop, not on its core.
    let test_dir = crate::simulate::test_dir(&what, o.test.as_ref());
    let (source, test) = what.start(&base, live.as_ref().map(|l| l.vib.clone()))?;

    crate::setup::apply_realtime(&dep.loop_)?;

    let mut operator = if dep.operator.socket.is_empty() {
        None
    } else {
        let (s, rx) =
            shaketable_runtime::operator::start(Path::new(&dep.operator.socket), status.clone())?;
        println!("operator socket: {} (mode 0660)", dep.operator.socket);
        Some((s, rx))
    };

    let n = hw.commission(&Commissioning {
        heartbeat_period_ms: dep.can.heartbeat_period_ms,
        heartbeat_timeout_ms: dep.can.heartbeat_timeout_ms,
        timeout_ns: BOOT_TIMEOUT_NS,
    })?;
    println!("commissioned {n} nodes");

    let (ev_tx, ev_rx) = queue::bounded::<Event>(1024);
    // The events thread polls the lock-free queue (the cycle never wakes a sleeper), and
    // ends once the runtime has dropped its end and everything queued is logged; with a
    // console it also feeds the console's event log.
    let events = crate::console::events_thread(ev_rx, live.as_ref().map(|l| l.console.log()))?;
    let mut rt = Runtime::new(cfg, base.table, controller, source).with_events(ev_tx);
    if let Some(t) = live.as_mut().and_then(|l| l.tap.take()) {
        rt = rt.with_console(t);
    }
    // An empty `[telemetry] directory` writes none.
    let telemetry_dir = (!tdir.as_os_str().is_empty()).then(|| tdir.clone());
    let telemetry = if tdir.as_os_str().is_empty() {
        None
    } else {
        let (tx, w) = Telemetry::open(&tdir, "run", dep.telemetry.queue_capacity, meta)?;
        rt = rt.with_telemetry(tx);
        Some(w)
    };

    let duration = rt.profile_duration();
    let bar =
        shaketable_runtime::progress::Progress::start(o.progress && duration > 3.0, status.clone());
    let opts = LoopOptions {
        max_cycles: 0,
        fault_hold_cycles: (dep.lifecycle.depressurise_s * dep.loop_.rate_hz) as u64,
    };
    let wall = Instant::now();
    let mut requests: Vec<&mut queue::Rx<shaketable_motion::cycle::Request>> = operator
        .as_mut()
        .map(|(_, rx)| rx)
        .into_iter()
        .chain(live.as_mut().map(|l| &mut l.requests))
        .collect();
    let outcome = driver::run_loop_queues(
        &mut rt,
        &mut hw,
        &clock,
        &status,
        &mut requests,
        opts,
        &mut |_| {},
    );
    drop(requests);
    // The loop has left the drives holding with the power unit off: stop the cyclic
    // traffic before the process goes.
    hw.shutdown();
    // The reports and their figures are no real-time work: off the loop's priority.
    shaketable_runtime::rt::leave_realtime();
    bar.finish();
    let wall_s = wall.elapsed().as_secs_f64();
    drop(operator);
    let test = test.map(|t| t.finish());
    let head = Headline {
        mode: "run",
        name: &name,
        place: format!("buses {}", interfaces.join(", ")),
    };
    let mut text = base.report(&head, &rt, outcome, (0.0, wall_s), test.as_ref());
    text.push_str(&bus_lines(&hw));
    let facts = crate::report::run::Facts::of(&rt, dep.loop_.rate_hz);
    // The events thread ends once the runtime's end of the queue is gone.
    drop(rt);
    let events = match events.join() {
        Ok(ev) => {
            text.push_str(&format!("events: {}\n", ev.len()));
            ev
        }
        Err(_) => Vec::new(),
    };
    drop(live);
    let recorded = Telemetry::finish_into(telemetry, &outcome, &mut text);
    let ending = Ending::of(&outcome, recorded);
    // report.html, after the loop, on this thread (on normal scheduling by now).
    crate::report::run::finish(
        record_head,
        facts,
        &outcome,
        &events,
        ending,
        &mut text,
        telemetry_dir.as_deref(),
        test.as_ref().zip(test_dir),
    );
    Ok((text, ending))
}
