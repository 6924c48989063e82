//! `shaketable simulate`: the whole runtime (commissioning, lifecycle, watchdogs, limits,
//! telemetry) with the motion-control issue's controller and simulated plant behind the
//! canbus device emulation on the in-memory bus. Deterministic (simulated clock, seeded
//! sensor noise) and faster than real time; `realtime` paces it on CLOCK_MONOTONIC instead,
//! for loop-timing figures.

use std::path::{Path, PathBuf};
use std::time::Instant;

use shaketable_canbus::clock::{Clock, ManualClock};
use shaketable_canbus::transport::mem::{MemBus, MemPort};
use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::Dynamics;
use shaketable_kinematics::{Pose, Table, Vector6};

use shaketable_motion::control::build_controller;
use shaketable_runtime::deployment::Deployment;
use shaketable_runtime::driver::{self, LoopOptions, Status};
use shaketable_runtime::engine::{Event, Runtime, RuntimeConfig};
use shaketable_runtime::link::Decode;
use shaketable_runtime::queue;
use shaketable_runtime::rt::RtClock;
use shaketable_runtime::source::{PreparedTest, Source, TestOptions};
use shaketable_sim::hardware::SimHardware;
use shaketable_sim::nodes::{FaultAt, SimNodes};
use shaketable_sim::{PlantModel, SensorModel};

use crate::error::{Error, FaultProblem};

/// What to simulate.
#[derive(Debug, Clone, Default)]
pub struct SimOptions {
    /// Table TOML (default: the embedded reference table).
    pub table: Option<PathBuf>,
    /// Deployment TOML (default: the embedded default deployment).
    pub deployment: Option<PathBuf>,
    /// Profile TOML (default: the embedded 6-DOF sine).
    pub profile: Option<PathBuf>,
    /// Telemetry directory (default: none written).
    pub telemetry: Option<PathBuf>,
    /// Faults to inject.
    pub faults: Vec<FaultAt>,
    /// Pace the loop on the real clock (loop-timing figures) instead of simulated time.
    pub realtime: bool,
    /// Show a progress bar.
    pub progress: bool,
    /// The simulated table (default: the full plant).
    pub plant: PlantModel,
    /// A vibration test file to run live instead of a profile (its simulated specimens
    /// behind the sensor node's channels).
    pub test: Option<TestOptions>,
}

/// Specimen channels the sensor/I/O node of `plan` carries.
pub fn specimen_channels(plan: &shaketable_canbus::config::NetworkPlan) -> u8 {
    plan.buses
        .iter()
        .flat_map(|b| b.nodes.iter())
        .find(|n| n.role == shaketable_canbus::NodeRole::SensorIo)
        .map_or(0, |n| n.specimen_channels)
}

/// The final report of a run.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// Text, as printed.
    pub text: String,
    /// Final state name.
    pub final_state: String,
    /// Cause name.
    pub cause: Option<String>,
    /// Per-DOF RMS platform tracking error (m, rad).
    pub rms_pose: [f64; 6],
    /// Commands the limiter clipped.
    pub clipped: u64,
    /// A live vibration test's outcome.
    pub test: Option<shaketable_runtime::source::TestOutcome>,
}

fn file_hash(p: Option<&Path>, embedded: &str) -> String {
    match p {
        Some(p) => std::fs::read(p)
            .map(|b| shaketable_runtime::telemetry::sha256_hex(&b))
            .unwrap_or_else(|e| format!("unreadable: {e}")),
        None => shaketable_runtime::telemetry::sha256_hex(embedded.as_bytes()),
    }
}

/// Runs the simulation and returns its report. Not real-time safe as a whole (the cycle
/// inside is).
pub fn simulate(o: &SimOptions) -> Result<RunReport, Error> {
    let table_cfg = match &o.table {
        Some(p) => shaketable_kinematics::config::TableConfig::from_path(p)?,
        None => shaketable_kinematics::config::TableConfig::reference(),
    };
    let table: Table = table_cfg.table;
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
    let ctrl = build_controller(&ccfg, &table, &hyd, dep.can.command_mode)?;
    let home = table.home().to_vector();
    if o.test.is_some() && o.profile.is_some() {
        return Err(Error::ProfileAndTest);
    }
    let channels = specimen_channels(&plan);
    let prepared = match &o.test {
        Some(t) => Some(PreparedTest::load(t, dep.loop_.rate_hz, channels)?),
        None => None,
    };
    let traj = match &o.profile {
        Some(p) => shaketable_motion::profile::load(p, home)?,
        None => shaketable_motion::profile::default_profile(home)?,
    };
    let truth = Dynamics::with_payload(&table, ccfg.payload.payload())?;
    // At rest 20 mm below home, where the run starts; homing lifts it.
    let rest = Pose::from_vector(&(home + Vector6::new(0.0, 0.0, -0.02, 0.0, 0.0, 0.0)));
    let mut plant = o.plant.build(truth, hyd, &rest, SensorModel::default())?;
    if let Some(t) = &prepared {
        plant.set_specimens(&t.spec.specimens)?;
    }

    let clock = ManualClock::new();
    let buses: Vec<MemBus> = plan
        .buses
        .iter()
        .map(|b| MemBus::new(clock.clone(), b.index))
        .collect();
    let master_ports: Vec<MemPort> = buses.iter().map(|b| b.port(b_fd(&plan, b))).collect();
    let sim_ports: Vec<MemPort> = buses.iter().map(|b| b.port(b_fd(&plan, b))).collect();
    let cfg = RuntimeConfig::new(&dep, &table);
    let h = [home[0], home[1], home[2], home[3], home[4], home[5]];
    let nodes = SimNodes::new(
        &plan,
        sim_ports,
        plant,
        cfg.calibration(),
        cfg.sensor_frame(),
        h,
    )
    .with_faults(&o.faults);
    let decode = Decode::new(cfg.calibration(), cfg.sensor_frame(), &h);
    let mut hw = SimHardware::new(&plan, master_ports, nodes, decode, cfg.mode, None)?;
    hw.commission(
        dep.can.heartbeat_period_ms,
        dep.can.heartbeat_timeout_ms,
        2_000_000_000,
    )?;
    let (ev_tx, mut ev_rx) = queue::bounded::<Event>(1024);
    let (name, source, test) = match prepared {
        Some(t) => {
            let name = format!("test {}", t.spec.name);
            // On the simulated clock the loop waits for the test controller (deterministic);
            // paced on the real clock it runs as on hardware.
            let (src, run) = t.start(dep.loop_.rate_hz, channels, home)?;
            (name, Source::Test(Box::new(src)), Some(run))
        }
        None => (
            format!("profile \"{}\"", traj.name()),
            Source::Profile(traj.clone()),
            None,
        ),
    };
    let mut rt = Runtime::new(cfg, table, ctrl, source).with_events(ev_tx);
    // The runtime's own cycle timing runs on the in-memory bus's clock, which only moves
    // between cycles (by hand, or paced on the real clock with `--realtime`): time the
    // cycles' own work on CLOCK_MONOTONIC in both modes.
    rt = rt.with_wall_compute();
    let meta = serde_json::json!({
        "software": format!("shaketable {}", env!("CARGO_PKG_VERSION")),
        "mode": "simulate",
        "rate_hz": dep.loop_.rate_hz,
        "table_sha256": file_hash(o.table.as_deref(), shaketable_kinematics::config::REFERENCE_TABLE_TOML),
        "deployment_sha256": file_hash(o.deployment.as_deref(), shaketable_runtime::deployment::DEFAULT_DEPLOYMENT),
        "profile_sha256": file_hash(o.profile.as_deref(), shaketable_motion::profile::SINE6),
        "profile": name,
        "states": shaketable_runtime::lifecycle::STATES.iter().map(|s| s.name()).collect::<Vec<_>>(),
        "causes": shaketable_motion::safety::Cause::NAMES.iter().map(|(c, n)| serde_json::json!({"code": c, "name": n})).collect::<Vec<_>>(),
    });
    let writer = match &o.telemetry {
        Some(dir) => {
            let (tx, w) = shaketable_runtime::telemetry::open(
                dir,
                "simulate",
                dep.telemetry.queue_capacity,
                meta.clone(),
            )
            .map_err(|source| Error::Telemetry {
                dir: dir.clone(),
                source,
            })?;
            rt = rt.with_telemetry(tx);
            Some(w)
        }
        None => None,
    };
    let status = Status::shared();
    let wall = Instant::now();
    let duration = rt.profile_duration();
    let bar =
        shaketable_runtime::progress::Progress::start(o.progress && duration > 3.0, status.clone());
    let mut events: Vec<String> = Vec::new();
    let mut on_cycle = |_: &Runtime<_, _>| {};
    let opts = LoopOptions {
        max_cycles: ((duration + 120.0) * dep.loop_.rate_hz) as u64,
        fault_hold_cycles: (dep.lifecycle.depressurise_s * dep.loop_.rate_hz) as u64,
    };
    let outcome = if o.realtime {
        let rc = RtClock::new();
        let base = rc.now();
        // Real-time pacing: the in-memory bus's clock follows the real one every cycle.
        let c2 = clock.clone();
        let off = clock.now();
        let pace = Paced {
            rc,
            base,
            bus: c2,
            off,
        };
        driver::run_loop(&mut rt, &mut hw, &pace, &status, opts, &mut on_cycle)
    } else {
        // On the simulated clock: lock-step, deterministic, nothing dropped.
        driver::run_lockstep(&mut rt, &mut hw, &clock, &status, opts, &mut on_cycle)
    };
    bar.finish();
    while let Some(e) = ev_rx.try_recv() {
        let line = shaketable_runtime::report::log_event(&e);
        events.push(line);
    }
    let wall_s = wall.elapsed().as_secs_f64();
    let sim_s = rt.timing.cycles as f64 / dep.loop_.rate_hz;
    let mut text = String::new();
    text.push_str(&format!(
        "shaketable simulate: {} ({:.1} s), {} control, {} mode, {} Hz, {} plant\n",
        name,
        duration,
        ccfg.law.name(),
        dep.can.command_mode.name(),
        dep.loop_.rate_hz,
        o.plant.name()
    ));
    text.push_str(&shaketable_runtime::report::final_report(
        &rt, outcome, sim_s, wall_s,
    ));
    let test = test.map(|t| t.finish());
    if let Some(t) = &test {
        text.push_str(&t.text());
    }
    if let Some(w) = writer {
        let s = w
            .finish(serde_json::json!({
                "final_state": outcome.state.name(),
                "cause": outcome.cause.map(|c| c.name()),
                "cause_text": outcome.cause.map(|c| c.to_string()),
            }))
            .map_err(|source| Error::Telemetry {
                dir: o.telemetry.clone().unwrap_or_default(),
                source,
            })?;
        text.push_str(&format!(
            "telemetry: {} records, {} dropped\n",
            s.written, s.dropped
        ));
    }
    if let Some(e) = hw.nodes().error() {
        text.push_str(&format!("simulated nodes: transport error {e}\n"));
    }
    let mut rms_pose = [0.0; 6];
    let n = rt.tracking.n.max(1) as f64;
    for (r, s) in rms_pose.iter_mut().zip(rt.tracking.sum_sq_pose.iter()) {
        *r = (s / n).sqrt();
    }
    let _ = events;
    Ok(RunReport {
        text,
        final_state: outcome.state.name().into(),
        cause: outcome.cause.map(|c| c.name().to_string()),
        rms_pose,
        clipped: rt.clipped(),
        test,
    })
}

fn b_fd(plan: &shaketable_canbus::config::NetworkPlan, _b: &MemBus) -> bool {
    plan.buses.iter().any(|b| b.is_fd())
}

/// The real clock driving the in-memory bus's clock (for real-time paced simulation).
struct Paced {
    rc: RtClock,
    base: u64,
    bus: ManualClock,
    off: u64,
}

impl Clock for Paced {
    fn now(&self) -> u64 {
        let t = self.off + (self.rc.now() - self.base);
        self.bus.advance_to(t);
        self.bus.now()
    }
    fn sleep_until(&self, t: u64) {
        self.rc.sleep_until(self.base + t.saturating_sub(self.off));
        self.bus.advance_to(t);
    }
}

/// Parses `--fault T@FAULT` switches.
pub fn parse_faults(v: &[String]) -> Result<Vec<FaultAt>, Error> {
    v.iter()
        .map(|s| {
            let fail = |problem| Error::Fault {
                switch: s.clone(),
                problem,
            };
            let (t, f) = s.split_once('@').ok_or_else(|| fail(FaultProblem::NoAt))?;
            Ok(FaultAt {
                at: t.parse().map_err(|e| fail(FaultProblem::Time(e)))?,
                kind: shaketable_sim::nodes::FaultKind::parse(f)
                    .map_err(|e| fail(FaultProblem::Kind(e)))?,
            })
        })
        .collect()
}
