//! The host and bus faults of issue #14 on the in-memory bus, each through its `--fault`
//! switch: a host stall, a node rebooting mid-run, an error-passive bus, both buses off, a
//! stuck I/O input word and a duplicate node on a drive's COB-ID. For each: the cause named,
//! how long after the fault, the final state, the plant's peak movement after the fault
//! (platform mm / deg, each actuator mm) and every RPDO on the buses decoded and checked
//! against the limits.

mod support;

use std::cell::RefCell;
use std::rc::Rc;

use shaketable_canbus::clock::{Clock, ManualClock};
use shaketable_canbus::codec::NmtState;
use shaketable_canbus::frame::CanFrame;
use shaketable_canbus::profile::{self, DriveState, Setpoint as CanSetpoint};
use shaketable_canbus::transport::Transport;
use shaketable_canbus::{Actuator, NodeRole};
use shaketable_motion::io::{Commands, Measurements, Plant};
use shaketable_motion::safety::{Cause, Limits, Reaction};
use shaketable_runtime::deployment::Deployment;
use shaketable_runtime::driver::{self, LoopOptions, Status};
use shaketable_runtime::engine::{Event, Outcome, Runtime, RuntimeConfig};
use shaketable_runtime::lifecycle::State;
use shaketable_runtime::queue;
use shaketable_sim::nodes::{FaultAt, FaultKind};
use support::*;

/// Every plant step: bus time (s), actuator lengths (m), platform pose (m, rad).
type Trace = Rc<RefCell<Vec<(f64, [f64; 6], [f64; 6])>>>;

/// The test plant, recording its true state at every step on the bus clock.
struct Watched {
    inner: TestPlant,
    clock: ManualClock,
    trace: Trace,
}

impl Plant for Watched {
    fn step(&mut self, c: &Commands, dt: f64) {
        self.inner.step(c, dt);
        let p = self.inner.pose.to_vector();
        self.trace.borrow_mut().push((
            self.clock.now() as f64 * 1e-9,
            self.inner.len,
            [p[0], p[1], p[2], p[3], p[4], p[5]],
        ));
    }
    fn measure(&mut self, out: &mut Measurements) {
        self.inner.measure(out);
    }
}

struct Scenario {
    outcome: Outcome,
    /// Every stop event: loop time, cause.
    stops: Vec<(f64, Cause)>,
    /// Every frame per bus with its bus time, ns.
    bus_frames: Vec<Vec<(u64, CanFrame)>>,
    trace: Vec<(f64, [f64; 6], [f64; 6])>,
    /// Each node's own NMT state and each drive's own device state at the end.
    nmt: [Option<NmtState>; 7],
    drive: [Option<DriveState>; 6],
    /// Bus time the loop ended, s.
    end_t: f64,
    /// The loop's overruns.
    overruns: u64,
}

/// Runs the 6-DOF test sine with `faults` (bus time, s) through the runtime, the simulated
/// nodes and the test plant; at most `secs` of loop.
fn scenario(faults: &[FaultAt], secs: f64) -> (Rig, Scenario) {
    let r = rig(Deployment::default_deployment().unwrap());
    let trace: Trace = Rc::default();
    let plant = Watched {
        inner: TestPlant::new(r.table),
        clock: r.clock.clone(),
        trace: trace.clone(),
    };
    let (mut hw, _) = commissioned_hardware(&r, plant, faults);
    let cfg = RuntimeConfig::new(&r.deployment, &r.table);
    let d = &r.deployment;
    let (tx, mut rx) = queue::bounded::<Event>(4096);
    let mut rt = Runtime::new(
        cfg,
        r.table,
        TestCtrl::new(r.table),
        SineRef::new(&r.table, 6.0),
    )
    .with_events(tx);
    let rate = d.loop_.rate_hz;
    let outcome = driver::run_loop(
        &mut rt,
        &mut hw,
        &r.clock,
        &Status::default(),
        LoopOptions {
            max_cycles: (secs * rate) as u64,
            fault_hold_cycles: 50,
        },
        &mut |_| {},
    );
    // The nodes and the plant live on after the loop has ended (the fault state holds 50
    // cycles): a quarter of a second more of bus time, the host sending nothing (its
    // buses off, or just quiet), so what the drives do on their own shows.
    for _ in 0..250 {
        r.clock.advance(1_000_000);
        hw.nodes_run();
    }
    let end_t = r.clock.now() as f64 * 1e-9;
    assert_eq!(hw.nodes().error(), None, "the simulated nodes' transport");
    let mut stops = Vec::new();
    while let Some(e) = rx.try_recv() {
        if let Event::Stop { t, cause, .. } = e {
            stops.push((t, cause));
        }
    }
    let mut bus_frames = Vec::new();
    for s in &mut r.sniffers.clone() {
        let mut this = Vec::new();
        while let Some(f) = s.try_recv().unwrap() {
            this.push((f.at, f.frame));
        }
        bus_frames.push(this);
    }
    let nodes = hw.nodes();
    let nmt = core::array::from_fn(|i| nodes.nmt_state(i as u8));
    let drive = core::array::from_fn(|i| nodes.drive_state(i as u8));
    drop(nodes);
    let trace = trace.borrow().clone();
    let s = Scenario {
        outcome,
        stops,
        bus_frames,
        trace,
        nmt,
        drive,
        end_t,
        overruns: rt.timing.overruns,
    };
    let n = check_frames(&r, &s.bus_frames);
    assert!(n > 1000, "only {n} command frames recorded: {:?}", s.stops);
    (r, s)
}

/// Decodes every drive RPDO on every bus and checks it against the limits; returns how many.
fn check_frames(r: &Rig, bus_frames: &[Vec<(u64, CanFrame)>]) -> usize {
    let lim = Limits::new(&r.table, &r.deployment.safety);
    let cal = r.deployment.calibration();
    let mut n = 0;
    for b in &r.plan.buses {
        for node in &b.nodes {
            let NodeRole::Drive(a) = node.role else {
                continue;
            };
            for (_, f) in bus_frames[b.index]
                .iter()
                .filter(|(_, f)| f.cob_id() == node.cobs.rpdo[0])
            {
                let c =
                    profile::decode_drive_command(node.role, r.plan.mode, b.is_fd(), f.payload())
                        .unwrap();
                if let Some(e) = beyond_limits(&lim, &cal, a, &c.setpoint) {
                    panic!("{e}");
                }
                n += 1;
            }
        }
    }
    n
}

/// What a fault did: detection time, peak movement of the plant after the fault.
#[derive(Debug)]
struct Figures {
    cause: Cause,
    detect_ms: f64,
    /// Peak |movement| after the fault: x, y, z in mm, then roll, pitch, yaw in deg.
    platform: [f64; 6],
    /// Peak |length change| after the fault per actuator, mm.
    actuator: [f64; 6],
}

impl Figures {
    fn worst_actuator(&self) -> (Actuator, f64) {
        Actuator::ALL
            .into_iter()
            .map(|a| (a, self.actuator[a.index()]))
            .fold((Actuator::S1, -1.0), |w, x| if x.1 > w.1 { x } else { w })
    }
    fn peak_mm(&self) -> f64 {
        self.platform[..3].iter().fold(0.0f64, |m, v| m.max(*v))
    }
    fn peak_deg(&self) -> f64 {
        self.platform[3..].iter().fold(0.0f64, |m, v| m.max(*v))
    }
}

/// The first stop's cause and time after `fault_at`, and the plant's peak movement from its
/// state at `fault_at` to the end of the run. Printed for the report (`--nocapture`).
fn figures(name: &str, s: &Scenario, fault_at: f64) -> Figures {
    // The cause the run ends with (an emergency replaces a controlled stop's), timed at
    // its own stop event; the first stop, when another, is printed too.
    let cause = s.outcome.cause.expect("a cause");
    let &(t_stop, _) = s.stops.iter().find(|(_, c)| *c == cause).expect("its stop");
    if let Some(&(t0, first)) = s.stops.first().filter(|(_, c)| *c != cause) {
        println!(
            "{name}: first stop {first} after {:.1} ms",
            (t0 - fault_at) * 1e3
        );
    }
    let at = s
        .trace
        .iter()
        .rev()
        .find(|x| x.0 <= fault_at)
        .expect("plant state at the fault");
    let mut platform = [0.0f64; 6];
    let mut actuator = [0.0f64; 6];
    for (_, len, pose) in s.trace.iter().filter(|x| x.0 >= fault_at) {
        for i in 0..6 {
            actuator[i] = actuator[i].max((len[i] - at.1[i]).abs() * 1e3);
            let k = if i < 3 {
                1e3
            } else {
                180.0 / std::f64::consts::PI
            };
            platform[i] = platform[i].max((pose[i] - at.2[i]).abs() * k);
        }
    }
    // The plant ran on to the end (the drives' own behaviour after the fault is covered).
    let last = s.trace.last().unwrap().0;
    assert!(
        last >= s.end_t - 0.005,
        "{name}: plant stopped at {last} of {}",
        s.end_t
    );
    let f = Figures {
        cause,
        detect_ms: (t_stop - fault_at) * 1e3,
        platform,
        actuator,
    };
    let (wa, wv) = f.worst_actuator();
    println!(
        "{name}: {} after {:.1} ms, final {}, peak platform {:.3} mm / {:.4} deg, actuators \
         [S1..T3] {:.3?} mm (worst {wa} {wv:.3} mm)",
        f.cause,
        f.detect_ms,
        s.outcome.state,
        f.peak_mm(),
        f.peak_deg(),
        f.actuator
    );
    f
}

/// The plant stood still over the last 100 ms of the run (each length within 1 µm): the
/// drives hold.
fn holds_at_end(s: &Scenario) {
    let (t_end, l_end, _) = *s.trace.last().unwrap();
    let (_, l_before, _) = *s.trace.iter().find(|x| x.0 >= t_end - 0.1).unwrap();
    for a in Actuator::ALL {
        let d = (l_end[a.index()] - l_before[a.index()]).abs();
        assert!(d < 1e-6, "{a} moved {d} m in the last 100 ms");
    }
}

fn at(t: f64, kind: FaultKind) -> FaultAt {
    FaultAt { at: t, kind }
}

fn switch(s: &str) -> FaultKind {
    FaultKind::parse(s).unwrap()
}

/// Every RPDO a drive was sent after bus time `t` (s) holds (spool 0).
fn commands_after_hold(r: &Rig, s: &Scenario, t: f64) -> usize {
    let mut n = 0;
    for b in &r.plan.buses {
        for node in &b.nodes {
            let NodeRole::Drive(a) = node.role else {
                continue;
            };
            for (at, f) in &s.bus_frames[b.index] {
                if f.cob_id() != node.cobs.rpdo[0] || (*at as f64) * 1e-9 <= t {
                    continue;
                }
                let c =
                    profile::decode_drive_command(node.role, r.plan.mode, b.is_fd(), f.payload())
                        .unwrap();
                assert_eq!(c.setpoint, CanSetpoint::Spool(0), "{a} at {at} ns: {c:?}");
                n += 1;
            }
        }
    }
    n
}

/// Running by then: homing takes about 1.5 s from the rest pose.
const FAULT_AT: f64 = 3.0;

#[test]
fn a_host_stall_is_an_emergency_stop_and_the_drives_hold_on_their_own_deadline() {
    let (r, s) = scenario(&[at(FAULT_AT, switch("stall:2"))], 10.0);
    let f = figures("host stall 2 s", &s, FAULT_AT);
    assert_eq!(s.outcome.state, State::Fault, "{:?}", s.outcome);
    let Cause::PeriodMissed { period_ms } = f.cause else {
        panic!("{}", f.cause);
    };
    // The host sees its stall when it runs again, 2 s on; the cause is its period.
    assert!((period_ms - 2000.0).abs() < 3.0, "{period_ms}");
    assert!(
        f.detect_ms >= 2000.0 && f.detect_ms < 2004.0,
        "{}",
        f.detect_ms
    );
    // Meanwhile every drive held on its own command deadline (a quarter of the 250 ms
    // heartbeat consumer time): fault reaction, valve centred; until then each went on
    // with its last spool command, which bounds the movement.
    for (i, st) in s.drive.iter().enumerate() {
        assert!(
            matches!(st, Some(DriveState::Fault | DriveState::FaultReaction)),
            "{i}: {st:?}"
        );
    }
    assert!(f.actuator.iter().all(|v| *v < 5.0), "{:?}", f.actuator);
    assert!(f.peak_mm() < 3.0 && f.peak_deg() < 0.2, "{f:?}");
    holds_at_end(&s);
    // No set-point step after the stall: every command from its end on holds.
    assert!(commands_after_hold(&r, &s, FAULT_AT + 2.0) >= 6 * 40);
}

#[test]
fn a_late_period_below_the_watchdog_bound_is_not_a_fault() {
    // 2 ms late at 1 kHz: under the default bound of three periods.
    let (_, s) = scenario(&[at(FAULT_AT, switch("stall:0.002"))], 12.0);
    assert_eq!(s.outcome.state, State::Finalized, "{:?}", s.outcome);
    assert_eq!(s.outcome.cause, Some(Cause::ProfileEnd));
    // One cycle ran long (seen by itself) and the driver skipped the deadlines it covered
    // (seen by the next cycle): one overrun, not two.
    assert_eq!(s.overruns, 1, "{:?}", s.outcome);
}

#[test]
fn a_skipped_deadline_is_an_overrun_even_on_a_clock_that_stood_still() {
    // `simulate --realtime`: the bus clock stands still within a cycle, so a cycle that ran
    // long cannot see it on that clock; the next cycle's deadline, one or more periods past
    // the last one's, shows it.
    let r = rig(Deployment::default_deployment().unwrap());
    let (mut hw, _) = commissioned_hardware(&r, TestPlant::new(r.table), &[]);
    let cfg = RuntimeConfig::new(&r.deployment, &r.table);
    let p = cfg.period_ns;
    let mut rt = Runtime::new(
        cfg,
        r.table,
        TestCtrl::new(r.table),
        SineRef::new(&r.table, 6.0),
    );
    let mut t = r.clock.now();
    let mut expect = |skip: u64, overruns: u64| {
        t += (skip + 1) * p;
        r.clock.advance_to(t);
        rt.cycle(&mut hw, t, t);
        assert_eq!(
            rt.timing.overruns,
            overruns,
            "after a step of {} periods",
            skip + 1
        );
    };
    for _ in 0..20 {
        expect(0, 0);
    }
    expect(1, 1); // one deadline skipped
    expect(0, 1);
    expect(3, 2); // three skipped: one cycle (or the time after it) ran long
    for _ in 0..5 {
        expect(0, 2);
    }
}

#[test]
fn a_node_rebooting_mid_run_is_an_emergency_stop_and_stays_pre_operational() {
    let (_, s) = scenario(&[at(FAULT_AT, switch("reboot:S2"))], 10.0);
    let f = figures("node reboot S2", &s, FAULT_AT);
    assert_eq!(s.outcome.state, State::Fault, "{:?}", s.outcome);
    assert_eq!(
        f.cause,
        Cause::NodeRebooted {
            node: NodeRole::Drive(Actuator::S2)
        }
    );
    assert!(f.detect_ms < 2.5, "{}", f.detect_ms);
    // Never restarted: the node is still pre-operational at the end, the others went on.
    assert_eq!(s.nmt[1], Some(NmtState::PreOperational));
    assert_eq!(s.nmt[0], Some(NmtState::Operational));
    assert!(f.actuator.iter().all(|v| *v < 1.0), "{:?}", f.actuator);
}

#[test]
fn an_error_passive_bus_is_a_controlled_stop_home() {
    let (_, s) = scenario(&[at(FAULT_AT, switch("error-passive:1"))], 20.0);
    let f = figures("bus 1 error-passive", &s, FAULT_AT);
    assert_eq!(f.cause, Cause::BusErrorPassive { bus: 1 });
    assert!(f.detect_ms < 2.5, "{}", f.detect_ms);
    // Frames still pass: the loop ramps the table home under control and finalizes.
    assert_eq!(s.outcome.state, State::Finalized, "{:?}", s.outcome);
    assert!(s.outcome.visited & (1 << State::Stopping as u16) != 0);
    // The ramp home from a sine of ±4–5 mm moves the table no more than that.
    assert!(f.peak_mm() < 6.0, "{f:?}");
}

#[test]
fn both_buses_off_is_an_emergency_stop_and_the_drives_hold_on_their_own_deadline() {
    let (_, s) = scenario(&[at(FAULT_AT, switch("buses-off"))], 10.0);
    let f = figures("both buses off", &s, FAULT_AT);
    assert_eq!(s.outcome.state, State::Fault, "{:?}", s.outcome);
    assert!(matches!(f.cause, Cause::BusOff { .. }), "{}", f.cause);
    assert!(f.detect_ms < 2.5, "{}", f.detect_ms);
    // No command reaches a drive any more: each held on its own command deadline.
    for (i, st) in s.drive.iter().enumerate() {
        assert!(
            matches!(st, Some(DriveState::Fault | DriveState::FaultReaction)),
            "{i}: {st:?}"
        );
    }
    assert!(f.actuator.iter().all(|v| *v < 5.0), "{:?}", f.actuator);
    assert!(f.peak_mm() < 3.0 && f.peak_deg() < 0.2, "{f:?}");
    holds_at_end(&s);
}

#[test]
fn a_stuck_input_word_hiding_an_open_estop_chain_is_an_emergency_stop() {
    // The input latch sticks with the chain closed just as the chain opens: the E-stop bit
    // never shows it; the word's sequence parity does.
    let (_, s) = scenario(
        &[
            at(FAULT_AT, switch("stuck-inputs")),
            at(FAULT_AT, switch("estop")),
        ],
        10.0,
    );
    let f = figures("stuck input word", &s, FAULT_AT);
    assert_eq!(s.outcome.state, State::Fault, "{:?}", s.outcome);
    assert_eq!(f.cause, Cause::IoInputsStuck);
    assert!(f.detect_ms < 5.0, "{}", f.detect_ms);
    assert!(
        !s.stops.iter().any(|(_, c)| *c == Cause::EstopOpen),
        "the stuck word shows the chain closed"
    );
    assert!(f.actuator.iter().all(|v| *v < 1.0), "{:?}", f.actuator);
}

#[test]
fn a_duplicate_node_on_a_drives_cob_id_is_an_emergency_stop() {
    let (_, s) = scenario(&[at(FAULT_AT, switch("duplicate:S1"))], 10.0);
    let f = figures("duplicate node on S1", &s, FAULT_AT);
    assert_eq!(s.outcome.state, State::Fault, "{:?}", s.outcome);
    // The duplicate's reading (20 mm off) takes over S1 at once. The platform cross-check
    // sees it in the fault's own cycle and, as a distrusted-sensor trip, is an emergency
    // stop by itself; the master's duplicate check (two cycles, tested on the bus alone in
    // crates/canbus/tests/membus.rs) stands behind it for a duplicate whose reading agrees.
    assert!(
        matches!(
            f.cause,
            Cause::PlatformMismatch { .. }
                | Cause::DuplicateNode {
                    node: NodeRole::Drive(Actuator::S1)
                }
        ),
        "{:?}",
        f.cause
    );
    assert_eq!(f.cause.reaction(), Reaction::EmergencyStop);
    assert!(f.detect_ms < 3.5, "{}", f.detect_ms);
    assert!(
        s.stops.first().is_some_and(|(t, _)| *t - FAULT_AT < 0.0035),
        "{:?}",
        s.stops
    );
    assert!(f.actuator.iter().all(|v| *v < 1.5), "{:?}", f.actuator);
}
