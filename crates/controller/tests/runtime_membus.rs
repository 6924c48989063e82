//! The runtime on the in-memory bus: a whole run through every lifecycle state, pause,
//! resume and abort, and one fault-injection scenario per watchdog, each ending in its
//! intended safe state, with every recorded command frame checked against the limits.

mod support;

use shaketable_canbus::codec::{BusCodec, Decoded};
use shaketable_canbus::frame::CanFrame;
use shaketable_canbus::profile::{self, Setpoint as CanSetpoint};
use shaketable_canbus::NodeRole;
use shaketable_controller::deployment::{Deployment, DEFAULT_DEPLOYMENT};
use shaketable_controller::runtime::lifecycle::{Request, State};
use shaketable_controller::runtime::safety::{Cause, Limits};
use shaketable_controller::runtime::simnodes::{FaultAt, FaultKind};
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
            let i = a.index();
            for f in frames.iter().filter(|f| f.cob_id() == node.plan_rpdo()) {
                let c =
                    profile::decode_drive_command(node.role, r.plan.mode, b.is_fd(), f.payload())
                        .unwrap();
                match c.setpoint {
                    CanSetpoint::Spool(s) => {
                        let x = f64::from(s) / f64::from(profile::SPOOL_FULL_SCALE);
                        assert!(x.abs() <= lim.spool + 1e-4, "{a}: spool {x}");
                    }
                    CanSetpoint::PositionForce { position, force } => {
                        let l = cal[i].zero
                            + cal[i].span * f64::from(position) * profile::POSITION_M_PER_COUNT;
                        assert!(
                            l >= lim.length_min[i] - 1e-6 && l <= lim.length_max[i] + 1e-6,
                            "{a}: position {l}"
                        );
                        let fo = f64::from(force) * profile::FORCE_N_PER_COUNT;
                        assert!(fo.abs() <= lim.force[i] + 0.1, "{a}: force {fo}");
                    }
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

#[test]
fn platform_sensor_disagreeing_with_fk_is_a_controlled_stop() {
    let (_, res) = scenario(&at(3.0, FaultKind::SensorOffset(0.02)), 20.0);
    expect(&res, State::Finalized, "platform_mismatch");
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
    let text = DEFAULT_DEPLOYMENT.replace(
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
