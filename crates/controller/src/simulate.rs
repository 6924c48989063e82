//! `shaketable simulate`: the whole runtime (commissioning, lifecycle, watchdogs, limits,
//! telemetry) with the motion-control issue's controller and simulated plant behind the
//! canbus device emulation on the in-memory bus. Deterministic (simulated clock, seeded
//! sensor noise) and faster than real time; `realtime` paces it on CLOCK_MONOTONIC instead,
//! for loop-timing figures.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use shaketable_canbus::clock::{Clock, ManualClock};
use shaketable_canbus::transport::mem::{MemBus, MemPort};

use shaketable_runtime::driver::{self, LoopOptions, Status};
use shaketable_runtime::engine::{Event, Runtime};
use shaketable_runtime::hardware::{Commissioning, Hardware};
use shaketable_runtime::queue;
use shaketable_runtime::report::Ending;
use shaketable_runtime::rt::RtClock;
use shaketable_runtime::source::TestOptions;
use shaketable_sim::hardware::SimHardware;
use shaketable_sim::nodes::FaultAt;
use shaketable_sim::PlantModel;

use crate::error::{Error, FaultProblem, StandardSetup};
use crate::setup::{Headline, Inputs, Play, Setup, Telemetry, What};

/// Longest wait for every simulated node's boot-up while commissioning, ns.
const BOOT_TIMEOUT_NS: u64 = 2_000_000_000;

/// Simulated time the loop may run past the profile's end (homing, the stop and the
/// depressurising), s: the bound on a run that never ends by itself.
const OVERRUN_S: f64 = 120.0;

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
    /// The simulated table's own table file (`--plant-table`): its masses, inertias,
    /// hydraulics (valve gains, friction, bulk modulus) and flexible modes, on the
    /// controller's joint geometry; `None`: the controller's `table`.
    pub plant_table: Option<PathBuf>,
    /// The simulated table's payload (`--plant-payload`): a TOML file whose
    /// `[controller.payload]` is the plant's; `None`: the deployment's.
    pub plant_payload: Option<PathBuf>,
    /// A vibration test file to run live instead of a profile (its simulated specimens
    /// behind the sensor node's channels).
    pub test: Option<TestOptions>,
    /// The status block the loop publishes to and takes stop requests from; `shaketable`'s
    /// `main` hands the one its signal thread raises SIGINT/SIGTERM on
    /// ([`driver::install_signals`]). `None`: a fresh one, no signals (tests, the library).
    pub status: Option<Arc<Status>>,
    /// Start the live console on this address (`--console`), whatever the deployment's
    /// `[console] listen` says; `None`: the deployment's (off when absent). A lock-step run
    /// with a console is paced to real time for the viewer.
    pub console: Option<std::net::SocketAddr>,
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
    /// Commands the limiter clipped.
    pub clipped: u64,
    /// A live vibration test's outcome.
    pub test: Option<shaketable_runtime::source::TestOutcome>,
    /// How the run ended, with its telemetry: the exit status ([`Ending::exit_code`]).
    pub ending: Ending,
}

/// Runs the simulation and returns its report. Not real-time safe as a whole (the cycle
/// inside is).
pub fn simulate(o: &SimOptions) -> Result<RunReport, Error> {
    let play = match (&o.profile, &o.test) {
        (Some(_), Some(_)) => return Err(Error::ProfileAndTest),
        (_, Some(t)) => Play::Test(t.clone()),
        (p, None) => Play::Profile(p.clone()),
    };
    let setup = Setup::load(&Inputs {
        table: o.table.clone(),
        deployment: o.deployment.clone(),
        play,
    })?;
    let mut meta = setup.metadata("simulate", None);
    let mut head = setup.record_head("simulate");
    // The plant apart from the controller's model (`--plant-table`, `--plant-payload`).
    let apart = crate::setup::PlantApart::load(
        &setup.base,
        o.plant_table.as_deref(),
        o.plant_payload.as_deref(),
    )?;
    if let Some(a) = &apart {
        a.record(&mut meta, &mut head);
    }
    let Setup {
        base,
        controller,
        what,
        name,
        ..
    } = setup;
    let plan = &base.plan;
    let mut plant = base.plant_of(o.plant, apart.as_ref())?;
    let apart_line = apart.as_ref().map(|a| a.describe(base.model_payload_kg()));
    if let What::Test(t) = &what {
        plant.set_specimens(&t.spec.specimens)?;
    }

    let clock = ManualClock::new();
    if let Some(sp) = base.standard.clone() {
        // A standard deployment: the standard profile over the simulated CiA 408 / 406 / 401
        // devices, each a CiA 301 slave on its EDS, on classic in-memory buses.
        if !o.faults.is_empty() {
            return Err(Error::Standard(StandardSetup::OwnFaultsOnStandard));
        }
        let buses: Vec<MemBus> = (0..sp.buses.len())
            .map(|i| MemBus::new(clock.clone(), i))
            .collect();
        let master_ports: Vec<MemPort> = buses.iter().map(|b| b.port(false)).collect();
        let sim_ports: Vec<MemPort> = buses.iter().map(|b| b.port(false)).collect();
        let nodes = shaketable_sim::std_nodes::StdNodes::new(&sp, sim_ports, plant)
            .map_err(|e| Error::Standard(StandardSetup::Devices(e)))?;
        let hw = shaketable_sim::hardware::SimStdHardware::new(&sp, master_ports, nodes, None)?;
        let played = Played {
            base,
            controller,
            what,
            name,
            meta,
            head,
            clock,
            apart_line,
        };
        return run_on(
            o,
            played,
            hw,
            &|h: &shaketable_sim::hardware::SimStdHardware<_>| h.nodes().error(),
        );
    }
    let buses: Vec<MemBus> = plan
        .buses
        .iter()
        .map(|b| MemBus::new(clock.clone(), b.index))
        .collect();
    // One frame format for every port: FD when any bus is (the in-memory bus carries both).
    let fd = plan.buses.iter().any(|b| b.is_fd());
    let master_ports: Vec<MemPort> = buses.iter().map(|b| b.port(fd)).collect();
    let sim_ports: Vec<MemPort> = buses.iter().map(|b| b.port(fd)).collect();
    let cfg = base.runtime_config();
    let nodes = base.sim_nodes(&cfg, sim_ports, plant, &o.faults);
    let decode = base.decode(&cfg);
    let hw = SimHardware::new(plan, master_ports, nodes, decode, cfg.mode, None)?;
    let played = Played {
        base,
        controller,
        what,
        name,
        meta,
        head,
        clock,
        apart_line,
    };
    run_on(o, played, hw, &|h: &SimHardware<_>| h.nodes().error())
}

/// What `simulate` set up before its hardware: handed to [`run_on`].
struct Played {
    base: crate::setup::Base,
    controller: shaketable_motion::control::Controller,
    what: What,
    name: String,
    meta: serde_json::Value,
    head: crate::report::run::RecordHead,
    clock: ManualClock,
    /// The report's line on a plant set apart from the controller's model.
    apart_line: Option<String>,
}

/// Commissions `hw`, runs the loop on the in-memory bus and reports: the same for the own
/// profile's simulated drives and a standard deployment's simulated devices.
fn run_on<H: Hardware>(
    o: &SimOptions,
    p: Played,
    mut hw: H,
    nodes_error: &dyn Fn(&H) -> Option<shaketable_canbus::transport::TransportError>,
) -> Result<RunReport, Error>
where
    Error: From<H::CommissionError>,
{
    let Played {
        base,
        controller,
        what,
        name,
        meta,
        head: record_head,
        clock,
        apart_line,
    } = p;
    let dep = &base.deployment;
    let cfg = base.runtime_config();
    hw.commission(&Commissioning {
        heartbeat_period_ms: dep.can.heartbeat_period_ms,
        heartbeat_timeout_ms: dep.can.heartbeat_timeout_ms,
        timeout_ns: BOOT_TIMEOUT_NS,
    })?;
    let (ev_tx, ev_rx) = queue::bounded::<Event>(1024);
    let status = o.status.clone().unwrap_or_else(Status::shared);
    // The live console (off unless `--console` or `[console] listen` names an address).
    let mut live = crate::console::start(
        dep,
        o.console,
        o.telemetry.as_deref(),
        &meta,
        &what,
        "simulate",
        status.clone(),
    )?;
    // On the simulated clock the loop waits for a test's controller (deterministic); paced
    // on the real clock it runs as on hardware.
    let test_dir = test_dir(&what, o.test.as_ref());
    let (source, test) = what.start(&base, live.as_ref().map(|l| l.vib.clone()))?;
    let mut rt = Runtime::new(cfg, base.table, controller, source).with_events(ev_tx);
    // With a console the events are drained while the loop runs (into its event log);
    // without, once the loop has ended, as before.
    let (events_thread, mut ev_rx) = match &mut live {
        Some(l) => {
            if let Some(t) = l.tap.take() {
                rt = rt.with_console(t);
            }
            (
                Some(crate::console::events_thread(ev_rx, Some(l.console.log()))?),
                None,
            )
        }
        None => (None, Some(ev_rx)),
    };
    // The runtime's own cycle timing runs on the in-memory bus's clock, which only moves
    // between cycles (by hand, or paced on the real clock with `--realtime`): time the
    // cycles' own work on CLOCK_MONOTONIC in both modes.
    rt = rt.with_wall_compute();
    let telemetry = match &o.telemetry {
        Some(dir) => {
            let (tx, w) = Telemetry::open(dir, "simulate", dep.telemetry.queue_capacity, meta)?;
            rt = rt.with_telemetry(tx);
            Some(w)
        }
        None => None,
    };
    let wall = Instant::now();
    let duration = rt.profile_duration();
    let bar =
        shaketable_runtime::progress::Progress::start(o.progress && duration > 3.0, status.clone());
    let mut on_cycle = |_: &Runtime<_, _>| {};
    let opts = LoopOptions {
        max_cycles: ((duration + OVERRUN_S) * dep.loop_.rate_hz) as u64,
        fault_hold_cycles: (dep.lifecycle.depressurise_s * dep.loop_.rate_hz) as u64,
    };
    let paced_for_viewer = live.is_some();
    let mut requests: Vec<&mut queue::Rx<shaketable_motion::cycle::Request>> =
        live.as_mut().map(|l| &mut l.requests).into_iter().collect();
    let outcome = if o.realtime {
        // Paced on the real clock, the loop thread (this one: it also steps the plant) takes
        // the deployment's `[loop]` real-time settings exactly as `run` does, so the jitter a
        // paced simulation reports is the one the rack PC's loop would see.
        crate::setup::apply_realtime(&dep.loop_)?;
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
        driver::run_loop_queues(
            &mut rt,
            &mut hw,
            &pace,
            &status,
            &mut requests,
            opts,
            &mut on_cycle,
        )
    } else {
        // On the simulated clock: lock-step, deterministic, nothing dropped (with a
        // console, held to real time between cycles so a viewer can follow it).
        driver::run_lockstep_with(
            &mut rt,
            &mut hw,
            &clock,
            &status,
            &mut requests,
            paced_for_viewer,
            opts,
            &mut on_cycle,
        )
    };
    drop(requests);
    hw.shutdown();
    // The reports and their figures are no real-time work: off the loop's priority (a
    // no-op after a lock-step run, which never took it).
    if o.realtime {
        shaketable_runtime::rt::leave_realtime();
    }
    bar.finish();
    // A simulation logs its events once the loop has ended (the loop's thread is the only
    // one; `run` logs them as they come from a thread of their own).
    let mut events = Vec::new();
    if let Some(rx) = ev_rx.as_mut() {
        while let Some(e) = rx.try_recv() {
            shaketable_runtime::report::log_event(&e);
            events.push(e);
        }
    }
    let wall_s = wall.elapsed().as_secs_f64();
    let sim_s = rt.timing.cycles as f64 / dep.loop_.rate_hz;
    let test = test.map(|t| t.finish());
    let head = Headline {
        mode: "simulate",
        name: &name,
        place: format!("{} plant", o.plant.name()),
    };
    let mut text = base.report(&head, &rt, outcome, (sim_s, wall_s), test.as_ref());
    if let Some(l) = &apart_line {
        // After the headline: which plant ran.
        let at = text.find('\n').map_or(text.len(), |i| i + 1);
        text.insert_str(at, l);
    }
    if let Some(e) = nodes_error(&hw) {
        text.push_str(&format!("simulated nodes: transport error {e}\n"));
    }
    let recorded = Telemetry::finish_into(telemetry, &outcome, &mut text);
    let clipped = rt.clipped();
    let facts = crate::report::run::Facts::of(&rt, dep.loop_.rate_hz);
    // The events thread ends once the runtime's end of the queue is gone.
    drop(rt);
    if let Some(h) = events_thread {
        if let Ok(v) = h.join() {
            events.extend(v);
        }
    }
    drop(live);
    let ending = Ending::of(&outcome, recorded);
    // report.html, after the loop, on this thread.
    crate::report::run::finish(
        record_head,
        facts,
        &outcome,
        &events,
        ending,
        &mut text,
        o.telemetry.as_deref(),
        test.as_ref().zip(test_dir),
    );
    Ok(RunReport {
        ending,
        text,
        final_state: outcome.state.name().into(),
        cause: outcome.cause.map(|c| c.name().to_string()),
        clipped,
        test,
    })
}

/// A live test's name and report directory (`<--out>/<name>/`), before it starts.
pub(crate) fn test_dir(
    what: &What,
    options: Option<&TestOptions>,
) -> Option<crate::report::run::TestDir> {
    match (what, options) {
        (What::Test(t), Some(o)) => Some((t.spec.name.clone(), o.out.join(&t.spec.name))),
        _ => None,
    }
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

/// The `<seconds>@` part of a `--fault` switch: the time and the fault's text.
fn fault_time(s: &str) -> Result<(f64, &str), Error> {
    let fail = |problem| Error::Fault {
        switch: s.to_string(),
        problem,
    };
    let (t, f) = s.split_once('@').ok_or_else(|| fail(FaultProblem::NoAt))?;
    let at: f64 = t.parse().map_err(|e| fail(FaultProblem::Time(e)))?;
    // A time that never comes (NaN, infinite, negative) is a typo, not a fault.
    if !(0.0..=1e6).contains(&at) {
        return Err(fail(FaultProblem::TimeRange(at)));
    }
    Ok((at, f))
}

/// Parses `--fault T@FAULT` switches.
pub fn parse_faults(v: &[String]) -> Result<Vec<FaultAt>, Error> {
    v.iter()
        .map(|s| {
            let fail = |problem| Error::Fault {
                switch: s.clone(),
                problem,
            };
            let (at, f) = fault_time(s)?;
            Ok(FaultAt {
                at,
                kind: shaketable_sim::nodes::FaultKind::parse(f)
                    .map_err(|e| fail(FaultProblem::Kind(e)))?,
            })
        })
        .collect()
}

/// Where the simulated table of a standard deployment rests before homing, m below home.
const STD_REST_BELOW_HOME_M: f64 = 0.02;

/// The standard plan of the deployment at `deployment` (a standard deployment: its nodes
/// have `profile = ...`) and the simulated table of `model` under it, for the simulated
/// standard devices (`shaketable-drive-sim --profile cia408`, `simulate` of a standard
/// deployment). Errors name the file.
pub(crate) fn standard_setup(
    table: Option<&std::path::Path>,
    deployment: Option<&std::path::Path>,
    model: PlantModel,
) -> Result<
    (
        shaketable_canbus::standard::plan::StdPlan,
        shaketable_sim::TablePlant,
    ),
    Error,
> {
    use shaketable_dynamics::hydraulics::Hydraulics;
    use shaketable_dynamics::Dynamics;
    use shaketable_kinematics::{Pose, Vector6};
    use shaketable_runtime::deployment::{Deployment, Plan};

    let table_config = crate::setup::load_table(table)?;
    let t = table_config.table;
    let Some(path) = deployment else {
        return Err(Error::Standard(StandardSetup::NeedsDeployment));
    };
    let dep = Deployment::from_path(path)?;
    let plan = match dep.plan().map_err(|error| Error::Can {
        file: Some(path.to_path_buf()),
        error,
    })? {
        Plan::Standard(p) => *p,
        Plan::Own(_) => {
            return Err(Error::Standard(StandardSetup::NotStandard {
                file: path.to_path_buf(),
            }))
        }
    };
    let controller = dep.controller_config()?;
    let hydraulics = Hydraulics::from_config(&table_config).map_err(Error::Hydraulics)?;
    let truth = Dynamics::with_payload(&t, controller.payload.payload())?;
    let home = t.home().to_vector();
    let rest =
        Pose::from_vector(&(home + Vector6::new(0.0, 0.0, -STD_REST_BELOW_HOME_M, 0.0, 0.0, 0.0)));
    let plant = model.build(
        truth,
        hydraulics,
        &rest,
        shaketable_sim::SensorModel::default(),
    )?;
    Ok((plan, plant))
}

/// Parses the standard devices' `--fault` switches (`<seconds>@<fault>`, see
/// [`shaketable_sim::std_nodes::StdFault::parse`]) against `plan`.
pub fn parse_std_faults(
    v: &[String],
    plan: &shaketable_canbus::standard::plan::StdPlan,
) -> Result<Vec<shaketable_sim::std_nodes::StdFaultAt>, Error> {
    use shaketable_sim::std_nodes::{StdFault, StdFaultAt};
    v.iter()
        .map(|s| {
            let (at, f) = fault_time(s)?;
            let kind = StdFault::parse(f, plan).map_err(|error| {
                Error::Standard(StandardSetup::Fault {
                    switch: s.clone(),
                    error,
                })
            })?;
            Ok(StdFaultAt { at, kind })
        })
        .collect()
}
