//! The runtime on the in-memory bus: a whole run through every lifecycle state, pause,
//! resume and abort, and one fault-injection scenario per watchdog, each ending in its
//! intended safe state, with every recorded command frame checked against the limits.

mod support;

use shaketable_canbus::clock::Clock;
use shaketable_canbus::codec::{BusCodec, Decoded};
use shaketable_canbus::frame::CanFrame;
use shaketable_canbus::profile::{self, Setpoint as CanSetpoint};
use shaketable_canbus::NodeRole;
use shaketable_motion::cycle::Request;
use shaketable_motion::safety::{Cause, Limits};
use shaketable_runtime::deployment::{Deployment, DEFAULT_DEPLOYMENT};
use shaketable_runtime::lifecycle::State;
use shaketable_sim::nodes::{FaultAt, FaultKind};
use support::*;

fn deployment() -> Deployment {
    Deployment::default_deployment().unwrap()
}

/// Decodes every drive RPDO among `frames` and checks it against the limits; returns how
/// many were checked.
fn check_frames(r: &Rig, frames: &[CanFrame]) -> usize {
    let lim = Limits::new(&r.table, &r.deployment.safety);
    let cal = r.deployment.calibration();
    let mut n = 0;
    for b in &r.plan.buses {
        for node in &b.nodes {
            let NodeRole::Drive(a) = node.role else {
                continue;
            };
            for f in frames.iter().filter(|f| f.cob_id() == node.plan_rpdo()) {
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
    let _ = BusCodec::new;
    let _: Option<Decoded> = None;
    n
}

trait RpdoCob {
    fn plan_rpdo(&self) -> u16;
}
impl RpdoCob for shaketable_canbus::config::NodePlan {
    fn plan_rpdo(&self) -> u16 {
        self.cobs.rpdo[0]
    }
}

fn scenario(faults: &[FaultAt], secs: f64) -> (Rig, RunResult) {
    let r = rig(deployment());
    let res = run(
        &r,
        TestCtrl::new(r.table),
        SineRef::new(&r.table, 4.0),
        faults,
        TestPlant::new(r.table),
        secs,
        &[],
    );
    let n = check_frames(&r, &res.frames);
    assert!(n > 0, "no command frames recorded");
    (r, res)
}

fn at(t: f64, kind: FaultKind) -> [FaultAt; 1] {
    [FaultAt { at: t, kind }]
}

#[test]
fn a_clean_run_goes_through_every_state_and_tracks() {
    let (_, res) = scenario(&[], 20.0);
    assert_eq!(res.outcome.state, State::Finalized, "{:?}", res.outcome);
    assert_eq!(res.outcome.cause, Some(Cause::ProfileEnd));
    for s in [
        State::Inactive,
        State::Pressurising,
        State::Homing,
        State::Running,
        State::Stopping,
        State::Depressurised,
        State::Finalized,
    ] {
        assert!(res.outcome.visited & (1 << s as u16) != 0, "never in {s}");
    }
    for i in 0..6 {
        assert!(
            res.peak_len[i] < 0.005,
            "actuator {i} peak {}",
            res.peak_len[i]
        );
    }
}

#[test]
fn pause_resume_and_abort_end_in_a_controlled_stop() {
    let r = rig(deployment());
    // Homing takes about 1.5 s from rest; pause at 3 s, resume at 5 s, abort at 6 s.
    let res = run(
        &r,
        TestCtrl::new(r.table),
        SineRef::new(&r.table, 20.0),
        &[],
        TestPlant::new(r.table),
        30.0,
        &[
            (3.0, Request::Pause as u8),
            (5.0, Request::Resume as u8),
            (6.0, Request::Abort as u8),
        ],
    );
    check_frames(&r, &res.frames);
    assert_eq!(res.outcome.state, State::Finalized);
    assert_eq!(res.outcome.cause, Some(Cause::OperatorAbort));
}

fn expect(res: &RunResult, state: State, name: &str) {
    assert_eq!(res.outcome.state, state, "{:?}", res.outcome);
    let c = res.outcome.cause.expect("a cause is recorded");
    assert_eq!(c.name(), name, "{c}");
}

#[test]
fn feedback_dropped_is_an_emergency_stop() {
    let (_, res) = scenario(&at(3.0, FaultKind::DropFeedback(1)), 10.0);
    expect(&res, State::Fault, "feedback_stale");
}

#[test]
fn feedback_delayed_past_the_deadline_is_an_emergency_stop() {
    let (_, res) = scenario(&at(3.0, FaultKind::DelayFeedback(4, 0.010)), 10.0);
    expect(&res, State::Fault, "feedback_stale");
}

#[test]
fn stale_sequence_is_an_emergency_stop() {
    let (_, res) = scenario(&at(3.0, FaultKind::StaleSequence(0)), 10.0);
    expect(&res, State::Fault, "feedback_stale");
}

#[test]
fn heartbeat_loss_is_an_emergency_stop() {
    let (_, res) = scenario(&at(3.0, FaultKind::HeartbeatLoss(5)), 10.0);
    expect(&res, State::Fault, "heartbeat_lost");
}

#[test]
fn emcy_is_an_emergency_stop() {
    let (_, res) = scenario(&at(3.0, FaultKind::Emcy(3)), 10.0);
    assert_eq!(res.outcome.state, State::Fault);
    let c = res.outcome.cause.unwrap();
    assert!(matches!(c.name(), "emcy" | "drive_fault"), "{c}");
}

#[test]
fn a_drive_stuck_in_fault_never_moves_the_table() {
    let (_, res) = scenario(&at(0.0, FaultKind::StuckDrive(2)), 10.0);
    assert_eq!(res.outcome.state, State::Fault);
    let c = res.outcome.cause.unwrap();
    // The drive announces its fault with an EMCY; either watchdog may see it first.
    assert!(matches!(c.name(), "emcy" | "drive_fault"), "{c}");
    assert!(res.outcome.visited & (1 << State::Homing as u16) == 0);
}

#[test]
fn estop_chain_open_is_an_emergency_stop() {
    let (_, res) = scenario(&at(3.0, FaultKind::EstopOpen), 10.0);
    expect(&res, State::Fault, "estop_open");
}

#[test]
fn power_unit_fault_is_a_controlled_stop() {
    let (_, res) = scenario(&at(3.0, FaultKind::PowerUnitFault), 20.0);
    expect(&res, State::Finalized, "power_unit_fault");
}

/// One of the two position measurements is wrong and nothing says which: a controlled stop
/// would servo on a sensor it has reason to distrust, so it is an emergency stop (was a
/// controlled stop; a frozen length transducer then drove S1 182 mm).
#[test]
fn platform_sensor_disagreeing_with_fk_is_an_emergency_stop() {
    let (_, res) = scenario(&at(3.0, FaultKind::SensorOffset(0.02)), 20.0);
    expect(&res, State::Fault, "platform_mismatch");
}

#[test]
fn nan_from_the_platform_sensor_is_an_emergency_stop() {
    // CAN's fixed-point fields cannot carry NaN: the simulator sends it out of range, the
    // decoder rejects the frame and the sensor's feedback goes stale.
    let (_, res) = scenario(&at(3.0, FaultKind::SensorNaN), 10.0);
    expect(&res, State::Fault, "feedback_stale");
}

#[test]
fn nan_in_the_control_path_is_an_emergency_stop() {
    let r = rig(deployment());
    let mut c = TestCtrl::new(r.table);
    c.nan_at = Some(3.0);
    let res = run(
        &r,
        c,
        SineRef::new(&r.table, 4.0),
        &[],
        TestPlant::new(r.table),
        10.0,
        &[],
    );
    check_frames(&r, &res.frames);
    expect(&res, State::Fault, "non_finite");
}

#[test]
fn tracking_error_is_a_controlled_stop() {
    let r = rig(deployment());
    let mut c = TestCtrl::new(r.table);
    c.kp = 2.0; // far too soft and no feed-forward: the table lags the sine
    c.ff = 0.0;
    let mut s = SineRef::new(&r.table, 10.0);
    s.amp = [0.03; 6];
    s.amp[3..].copy_from_slice(&[0.02; 3]);
    let res = run(&r, c, s, &[], TestPlant::new(r.table), 30.0, &[]);
    check_frames(&r, &res.frames);
    assert!(
        res.outcome
            .cause
            .is_some_and(|c| c.name().starts_with("tracking_error")),
        "{:?}",
        res.outcome
    );
}

#[test]
fn bad_profile_leaving_the_workspace_is_a_controlled_stop() {
    let r = rig(deployment());
    let mut s = SineRef::new(&r.table, 10.0);
    s.amp = [0.0, 0.0, 2.0, 0.0, 0.0, 0.0];
    s.freq = 0.05;
    let res = run(
        &r,
        TestCtrl::new(r.table),
        s,
        &[],
        TestPlant::new(r.table),
        30.0,
        &[],
    );
    check_frames(&r, &res.frames);
    let c = res.outcome.cause.unwrap();
    assert!(
        matches!(c.name(), "unreachable" | "tracking_error" | "control_fault"),
        "{c}"
    );
}

#[test]
fn position_force_mode_commands_stay_in_limits() {
    // Without the control array: position/force's 12-byte drive commands and the sensor
    // node's 32-byte TPDO3 load can1 to 80.7 % at 1 kHz, over its 80 % limit
    // (docs/can-protocol.md, "Bus-load budget"); these commands are what this test checks.
    let cut = DEFAULT_DEPLOYMENT.find("\n[[accelerometer]]").unwrap();
    let text = DEFAULT_DEPLOYMENT[..cut]
        .replace("array_channels = 12\n", "")
        .replace(
            "command_mode = \"spool\"",
            "command_mode = \"position_force\"",
        );
    let r = rig(Deployment::from_toml(&text).unwrap());
    let res = run(
        &r,
        TestCtrl::new(r.table),
        SineRef::new(&r.table, 3.0),
        &[],
        TestPlant::new(r.table),
        20.0,
        &[],
    );
    assert!(check_frames(&r, &res.frames) > 1000);
    assert_eq!(res.outcome.state, State::Finalized, "{:?}", res.outcome);
}

#[test]
fn bus_off_is_an_emergency_stop_and_the_other_bus_holds() {
    // The master's controller on can1 (T1–T3 and the I/O node) goes bus-off while running:
    // the runtime sees the error frame and its sends failing, stops at once (fault, cause
    // bus_off on bus 1), and the drives it still reaches, S1–S3 on can0, are commanded to
    // hold with a closed spool from the next cycle on.
    let r = rig(deployment());
    let off_bus = 1;
    let mut off_at: Option<(u64, State)> = None;
    let res = run_with(
        &r,
        TestCtrl::new(r.table),
        SineRef::new(&r.table, 6.0),
        &[],
        TestPlant::new(r.table),
        12.0,
        &[],
        &mut |t, rt, ports| {
            if t >= 3.0 && off_at.is_none() {
                r.buses[off_bus].bus_off(&ports[off_bus]);
                off_at = Some((r.clock.now(), rt.state()));
            }
        },
    );
    assert!(check_frames(&r, &res.frames) > 0);
    let (t_off, state_then) = off_at.expect("bus-off injected");
    assert_eq!(
        state_then,
        State::Running,
        "bus-off injected outside running"
    );
    expect(&res, State::Fault, "bus_off");
    let cause = res.outcome.cause.unwrap();
    assert_eq!(cause, Cause::BusOff { bus: off_bus as u8 }, "{cause}");
    assert!(
        res.outcome.visited & (1 << State::Stopping as u16) == 0,
        "an emergency stop goes straight to fault"
    );
    let period_ns = (1e9 / r.deployment.loop_.rate_hz) as u64;
    let healthy = &r.plan.buses[1 - off_bus];
    let mut after = 0;
    for node in &healthy.nodes {
        let NodeRole::Drive(a) = node.role else {
            continue;
        };
        for (at, f) in &res.bus_frames[healthy.index] {
            if f.cob_id() != node.plan_rpdo() || *at <= t_off + period_ns {
                continue;
            }
            let c =
                profile::decode_drive_command(node.role, r.plan.mode, healthy.is_fd(), f.payload())
                    .unwrap();
            assert_eq!(
                c.setpoint,
                CanSetpoint::Spool(0),
                "{a}: {c:?} after the bus-off"
            );
            after += 1;
        }
    }
    // The loop holds the fault for 50 cycles before it returns: 3 drives × ~50 commands.
    assert!(
        after >= 100,
        "only {after} commands on the healthy bus after the bus-off"
    );
}
