//! The two programs that use real CAN interfaces: `shaketable run` (the controller on the
//! buses the deployment names, SocketCAN only, never a fallback to simulation) and
//! `shaketable-drive-sim` (the six drives and the sensor/I/O node, emulated over the same
//! simulated plant as `shaketable simulate`, served in real time on those interfaces).
//!
//! Set-up and tear-down here are not real-time safe; the loop inside `run` is the runtime's
//! real-time cycle ([`shaketable_runtime::driver::run_loop_with`]).

use std::path::{Path, PathBuf};
use std::time::Instant;

use shaketable_canbus::clock::{Clock, MonotonicClock};
use shaketable_canbus::codec::MASTER_NODE_ID;
use shaketable_canbus::config::NetworkPlan;
use shaketable_canbus::master::{BusMaster, Network};
use shaketable_canbus::transport::socketcan::SocketCanTransport;
use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::Dynamics;
use shaketable_kinematics::config::TableConfig;
use shaketable_kinematics::{Pose, Vector6};
use shaketable_runtime::link::{Decode, OwnProfile};
use shaketable_runtime::queue;

use shaketable_motion::control::build_controller;
use shaketable_runtime::deployment::Deployment;
use shaketable_runtime::driver::{self, LoopOptions, Status};
use shaketable_runtime::engine::{Event, Runtime, RuntimeConfig};
use shaketable_runtime::rt::RtClock;
use shaketable_runtime::timing::Histogram;
use shaketable_sim::nodes::{FaultAt, SimNodes};
use shaketable_sim::{PlantModel, SensorModel};

use crate::error::Error;

/// Socket receive buffer asked for on every bus (a reader that falls behind loses nothing).
const RX_BUFFER: usize = 1 << 20;

fn load_table(p: Option<&Path>) -> Result<TableConfig, Error> {
    match p {
        Some(p) => Ok(TableConfig::from_path(p)?),
        None => Ok(TableConfig::reference()),
    }
}

fn sha(p: Option<&Path>, embedded: &str) -> String {
    match p {
        Some(p) => std::fs::read(p)
            .map(|b| shaketable_runtime::telemetry::sha256_hex(&b))
            .unwrap_or_else(|e| format!("unreadable: {e}")),
        None => shaketable_runtime::telemetry::sha256_hex(embedded.as_bytes()),
    }
}

/// Opens one SocketCAN socket per bus of `plan`, each accepting `accept(bus)`. A bus that
/// cannot be opened is an error naming the bus and its interface.
fn open_buses(
    plan: &NetworkPlan,
    clock: MonotonicClock,
    accept: impl Fn(&shaketable_canbus::config::BusPlan) -> Vec<u16>,
) -> Result<Vec<SocketCanTransport>, Error> {
    let mut v = Vec::new();
    for b in &plan.buses {
        let t =
            SocketCanTransport::open(&b.config.interface, b.is_fd(), &accept(b), b.index, clock)
                .map_err(|source| Error::OpenBus {
                    bus: b.config.name.clone(),
                    interface: b.config.interface.clone(),
                    fd: b.is_fd(),
                    source,
                })?;
        if let Err(e) = t.set_rx_buffer(RX_BUFFER) {
            tracing::warn!(bus = %b.config.name, "receive buffer not enlarged: {e}");
        }
        v.push(t);
    }
    Ok(v)
}

/// What `shaketable run` runs.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Deployment TOML (required: it names the buses).
    pub deployment: PathBuf,
    /// Profile TOML (or `test`).
    pub profile: Option<PathBuf>,
    /// A vibration test to run live instead of a profile.
    pub test: Option<shaketable_runtime::source::TestOptions>,
    /// Table TOML (default: the embedded reference table).
    pub table: Option<PathBuf>,
    /// Telemetry directory (default: the deployment's `[telemetry] directory`).
    pub telemetry: Option<PathBuf>,
    /// Show a progress bar.
    pub progress: bool,
}

/// `shaketable run`: the controller on real CAN interfaces. Returns the final report and
/// whether the run ended finalized without a fault; set-up failures are `Err`. Not real-time safe as
/// a whole; the loop thread (the caller's) gets the deployment's real-time settings.
pub fn run(o: &RunOptions) -> Result<(String, bool), Error> {
    let table_cfg = load_table(o.table.as_deref())?;
    let table = table_cfg.table;
    let dep = Deployment::from_path(&o.deployment)?;
    dep.check_against_table(&table)?;
    let plan = dep.network().map_err(|error| Error::Can {
        file: Some(o.deployment.clone()),
        error,
    })?;
    let ccfg = dep.controller_config()?;
    let hyd = Hydraulics::from_config(&table_cfg).map_err(Error::Hydraulics)?;
    let ctrl = build_controller(&ccfg, &table, &hyd, dep.can.command_mode)?;
    let home = table.home().to_vector();
    let channels = crate::simulate::specimen_channels(&plan);
    let (traj, prepared) = match (&o.profile, &o.test) {
        (Some(p), None) => {
            let traj = shaketable_motion::profile::load(p, home)?;
            // The profile is checked against the table and the payload before anything
            // moves.
            let dynamics = Dynamics::with_payload(&table, ccfg.payload.payload())?;
            let pname = p.display().to_string();
            shaketable_motion::precheck::precheck(&traj, &dynamics, &hyd, &pname, 1e-3)?;
            (Some(traj), None)
        }
        // A test's drive is only known as it runs: the limiter and the watchdogs hold it.
        (None, Some(t)) => (
            None,
            Some(shaketable_runtime::source::PreparedTest::load(
                t,
                dep.loop_.rate_hz,
                channels,
            )?),
        ),
        _ => return Err(Error::ProfileOrTest),
    };

    // Signals first: they must be blocked before any other thread exists.
    let status = Status::shared();
    driver::install_signals(status.clone())?;

    let clock = RtClock::new();
    let transports = open_buses(&plan, clock.transport_clock(), |b| {
        BusMaster::new(&plan, b).accepted_cob_ids()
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
    let cfg = RuntimeConfig::new(&dep, &table);
    let h = [home[0], home[1], home[2], home[3], home[4], home[5]];
    let decode = Decode::new(cfg.calibration(), cfg.sensor_frame(), &h);
    let mut hw = OwnProfile::new(Network::new(&plan, transports), decode, cfg.mode);

    // The test controller's thread starts before the loop thread takes its real-time
    // settings, so it keeps normal scheduling and runs beside the loop, not on its core.
    let (name, source, test) = match (traj, prepared) {
        (Some(traj), _) => (
            format!("profile \"{}\"", traj.name()),
            shaketable_runtime::source::Source::Profile(traj),
            None,
        ),
        (None, Some(t)) => {
            let name = format!("test {}", t.spec.name);
            let (src, run) = t.start(dep.loop_.rate_hz, channels, home)?;
            (
                name,
                shaketable_runtime::source::Source::Test(Box::new(src)),
                Some(run),
            )
        }
        (None, None) => return Err(Error::ProfileOrTest),
    };

    let rtr = shaketable_runtime::rt::setup(
        dep.loop_.fifo_priority,
        &dep.loop_.cpu_affinity,
        dep.loop_.mlockall,
    );
    for l in &rtr.lines {
        println!("{l}");
    }
    if rtr.degraded && dep.loop_.require_realtime {
        return Err(Error::Realtime);
    }

    let mut operator = if dep.operator.socket.is_empty() {
        None
    } else {
        let (s, rx) =
            shaketable_runtime::operator::start(Path::new(&dep.operator.socket), status.clone())?;
        println!("operator socket: {} (mode 0660)", dep.operator.socket);
        Some((s, rx))
    };

    let n = hw.commission(
        dep.can.heartbeat_period_ms,
        dep.can.heartbeat_timeout_ms,
        5_000_000_000,
    )?;
    println!("commissioned {n} nodes");

    let (ev_tx, mut ev_rx) = queue::bounded::<Event>(1024);
    // The events thread polls the lock-free queue (the cycle never wakes a sleeper), and
    // ends once the runtime has dropped its end and everything queued is logged.
    let events = std::thread::Builder::new()
        .name("events".into())
        .spawn(move || {
            let mut v = Vec::new();
            loop {
                match ev_rx.try_recv() {
                    Some(e) => v.push(shaketable_runtime::report::log_event(&e)),
                    None if ev_rx.is_abandoned() => break,
                    None => std::thread::sleep(std::time::Duration::from_millis(5)),
                }
            }
            v
        })
        .map_err(|source| Error::Thread {
            name: "events",
            source,
        })?;
    let mut rt = Runtime::new(cfg, table, ctrl, source).with_events(ev_tx);
    let meta = serde_json::json!({
        "software": format!("shaketable {}", env!("CARGO_PKG_VERSION")),
        "mode": "run",
        "rate_hz": dep.loop_.rate_hz,
        "buses": plan.buses.iter().map(|b| b.config.interface.clone()).collect::<Vec<_>>(),
        "table_sha256": sha(o.table.as_deref(), shaketable_kinematics::config::REFERENCE_TABLE_TOML),
        "deployment_sha256": sha(Some(&o.deployment), ""),
        "profile_sha256": sha(o.profile.as_deref().or(o.test.as_ref().map(|t| t.spec.as_path())), ""),
        "profile": name,
        "states": shaketable_runtime::lifecycle::STATES.iter().map(|s| s.name()).collect::<Vec<_>>(),
        "causes": shaketable_motion::safety::Cause::NAMES.iter().map(|(c, n)| serde_json::json!({"code": c, "name": n})).collect::<Vec<_>>(),
    });
    let tdir = o
        .telemetry
        .clone()
        .unwrap_or_else(|| PathBuf::from(&dep.telemetry.directory));
    let writer = if tdir.as_os_str().is_empty() {
        None
    } else {
        let (tx, w) =
            shaketable_runtime::telemetry::open(&tdir, "run", dep.telemetry.queue_capacity, meta)
                .map_err(|source| Error::Telemetry {
                dir: tdir.clone(),
                source,
            })?;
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
    let outcome = driver::run_loop_with(
        &mut rt,
        &mut hw,
        &clock,
        &status,
        operator.as_mut().map(|(_, rx)| rx),
        opts,
        &mut |_| {},
    );
    bar.finish();
    let wall_s = wall.elapsed().as_secs_f64();
    drop(operator);
    let mut text = format!(
        "shaketable run: {} ({:.1} s), {} control, {} mode, {} Hz, buses {}\n",
        name,
        duration,
        ccfg.law.name(),
        dep.can.command_mode.name(),
        dep.loop_.rate_hz,
        plan.buses
            .iter()
            .map(|b| b.config.interface.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    text.push_str(&shaketable_runtime::report::final_report(
        &rt, outcome, 0.0, wall_s,
    ));
    if let Some(t) = test {
        text.push_str(&t.finish().text());
    }
    for (m, t) in hw.network().buses() {
        use shaketable_canbus::transport::Transport;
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
    drop(rt);
    if let Ok(ev) = events.join() {
        text.push_str(&format!("events: {}\n", ev.len()));
    }
    if let Some(w) = writer {
        let s = w
            .finish(serde_json::json!({
                "final_state": outcome.state.name(),
                "cause": outcome.cause.map(|c| c.name()),
                "cause_text": outcome.cause.map(|c| c.to_string()),
            }))
            .map_err(|source| Error::Telemetry {
                dir: tdir.clone(),
                source,
            })?;
        text.push_str(&format!(
            "telemetry: {} records, {} dropped ({})\n",
            s.written,
            s.dropped,
            tdir.display()
        ));
    }
    let ok = outcome.state == shaketable_runtime::lifecycle::State::Finalized
        && outcome.cause.is_none_or(|c| c.is_normal());
    Ok((text, ok))
}

/// What `shaketable-drive-sim` serves.
#[derive(Debug, Clone, Default)]
pub struct DriveSimOptions {
    /// Deployment TOML (default: the embedded default deployment, buses can0/can1).
    pub deployment: Option<PathBuf>,
    /// Table TOML (default: the embedded reference table).
    pub table: Option<PathBuf>,
    /// Faults, timed from the simulator's start.
    pub faults: Vec<FaultAt>,
    /// Exit after this many seconds without a received frame once traffic has started
    /// (0 = never).
    pub idle_exit_s: f64,
    /// Exit after this many seconds whatever happens (0 = never).
    pub max_s: f64,
    /// The simulated table (default: the full plant; `reduced` where the full one cannot
    /// keep real time, see `sim::reduced`).
    pub plant: PlantModel,
}

/// `shaketable-drive-sim`: every node of the deployment on its bus, over the simulated
/// plant, until idle or `max_s`. Returns a summary.
pub fn drive_sim(o: &DriveSimOptions) -> Result<String, Error> {
    let table_cfg = load_table(o.table.as_deref())?;
    let table = table_cfg.table;
    let dep = match &o.deployment {
        Some(p) => Deployment::from_path(p)?,
        None => Deployment::default_deployment()?,
    };
    dep.check_against_table(&table)?;
    let plan = dep.network().map_err(|error| Error::Can {
        file: o.deployment.clone(),
        error,
    })?;
    let ccfg = dep.controller_config()?;
    let hyd = Hydraulics::from_config(&table_cfg).map_err(Error::Hydraulics)?;
    let truth = Dynamics::with_payload(&table, ccfg.payload.payload())?;
    let home = table.home().to_vector();
    // At rest 20 mm below home, as `shaketable simulate` starts; homing lifts it.
    let rest = Pose::from_vector(&(home + Vector6::new(0.0, 0.0, -0.02, 0.0, 0.0, 0.0)));
    let plant = o.plant.build(truth, hyd, &rest, SensorModel::default())?;
    let clock = MonotonicClock::new();
    // Only what a node listens to: NMT, SYNC, the master heartbeat, its RPDOs and SDO.
    let transports = open_buses(&plan, clock, |b| {
        let mut a = vec![0x000, plan.sync_cob_id, 0x700 + u16::from(MASTER_NODE_ID)];
        for n in &b.nodes {
            a.extend([n.cobs.rpdo[0], n.cobs.rpdo[1], n.cobs.sdo_rx]);
        }
        a
    })?;
    let cfg = RuntimeConfig::new(&dep, &table);
    let h = [home[0], home[1], home[2], home[3], home[4], home[5]];
    let mut sim = SimNodes::new(
        &plan,
        transports,
        plant,
        cfg.calibration(),
        cfg.sensor_frame(),
        h,
    )
    .with_faults(&o.faults);
    for b in &plan.buses {
        let names: Vec<String> = b.nodes.iter().map(|n| n.role.to_string()).collect();
        println!(
            "drive-sim: serving {} on {} ({})",
            names.join(" "),
            b.config.interface,
            if b.is_fd() { "CAN FD" } else { "classic" }
        );
    }
    println!("drive-sim: {} plant", o.plant.name());
    for f in &o.faults {
        println!("drive-sim: fault {:?} at {:.3} s", f.kind, f.at);
    }
    sim.boot()?;
    let ms = 1_000_000u64;
    let t0 = clock.now();
    let mut last_rx = None::<u64>;
    let mut errors = 0u64;
    let mut sync_service = Histogram::new();
    loop {
        let now = clock.now();
        match sim.wait(now + ms) {
            Ok(true) => last_rx = Some(clock.now()),
            Ok(false) => {}
            Err(e) => {
                errors += 1;
                if errors < 10 {
                    eprintln!("drive-sim: {e}");
                }
            }
        }
        let steps = sim.steps;
        let t_pump = Instant::now();
        if let Err(e) = sim.pump() {
            errors += 1;
            if errors < 10 {
                eprintln!("drive-sim: {e}");
            }
        }
        if sim.steps != steps {
            // A SYNC was served: plant step, TPDOs encoded and sent.
            sync_service.record(t_pump.elapsed().as_nanos() as u64);
        }
        let now = clock.now();
        if o.max_s > 0.0 && now - t0 > (o.max_s * 1e9) as u64 {
            break;
        }
        if let Some(l) = last_rx {
            if o.idle_exit_s > 0.0 && now - l > (o.idle_exit_s * 1e9) as u64 {
                break;
            }
        }
    }
    let q = sync_service.summary_us();
    let mut text = format!(
        "drive-sim: {:.1} s, {} plant steps ({} plant), {} transport errors\n\
         drive-sim: SYNC service time (plant step + TPDOs) p50/p99/p99.9/max {:.1}/{:.1}/{:.1}/{:.1} µs\n",
        (clock.now() - t0) as f64 * 1e-9,
        sim.steps,
        o.plant.name(),
        errors,
        q[0],
        q[1],
        q[2],
        q[3]
    );
    if let Some(f) = sim.plant().fault() {
        text.push_str(&format!("drive-sim: plant fault: {f}\n"));
    }
    Ok(text)
}
