//! The runtime on a standard deployment (configs/deployment-cia408.toml) in memory: the
//! standard profile (`StandardProfile`) commissions the simulated CiA 408 valves, CiA 406
//! position sensors and CiA 401 I/O modules (`sim::std_nodes`, CiA 301 slaves on the
//! project's EDS files) by SDO and runs a profile through `running` to `finalized`; a fault
//! raised mid-run by a valve (EMCY + status word FAULT_REACTION, then FAULT_HOLD) ends in the
//! emergency stop with no command beyond the limits. Every RPDO the master sent is decoded
//! from the wire by the PDO layout the plan mapped and checked (`support::beyond_limits`).

mod support;

use std::path::Path;

use shaketable_canbus::clock::Clock;
use shaketable_canbus::frame::CanFrame;
use shaketable_canbus::profile::Setpoint as CanSetpoint;
use shaketable_canbus::standard::cia;
use shaketable_canbus::standard::plan::StdPlan;
use shaketable_canbus::transport::mem::{MemBus, MemPort};
use shaketable_canbus::transport::Transport;
use shaketable_canbus::Actuator;
use shaketable_kinematics::Table;
use shaketable_motion::safety::Limits;
use shaketable_runtime::deployment::{Deployment, Plan};
use shaketable_runtime::driver::{self, LoopOptions, Status};
use shaketable_runtime::engine::{Outcome, Runtime, RuntimeConfig};
use shaketable_runtime::hardware::{Commissioning, Hardware};
use shaketable_runtime::lifecycle::State;
use shaketable_sim::hardware::SimStdHardware;
use shaketable_sim::std_nodes::{StdFault, StdFaultAt, StdNodes};

use support::{beyond_limits, SineRef, TestCtrl, TestPlant};

fn deployment() -> (Deployment, StdPlan) {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/deployment-cia408.toml");
    let d = Deployment::from_path(&p).unwrap();
    let plan = match d.plan().unwrap() {
        Plan::Standard(p) => *p,
        Plan::Own(_) => panic!("not a standard deployment"),
    };
    (d, plan)
}

struct Res {
    outcome: Outcome,
    frames: Vec<Vec<CanFrame>>,
    plan: StdPlan,
    deployment: Deployment,
    table: Table,
}

fn run(faults: &[StdFaultAt], max_s: f64) -> Res {
    let (d, plan) = deployment();
    let table = Table::reference();
    let clock = shaketable_canbus::clock::ManualClock::new();
    let buses: Vec<MemBus> = (0..plan.buses.len())
        .map(|i| MemBus::new(clock.clone(), i))
        .collect();
    let mut sniffers: Vec<MemPort> = buses.iter().map(|b| b.port(false)).collect();
    let master: Vec<MemPort> = buses.iter().map(|b| b.port(false)).collect();
    let sim: Vec<MemPort> = buses.iter().map(|b| b.port(false)).collect();
    let nodes = StdNodes::new(&plan, sim, TestPlant::new(table))
        .unwrap()
        .with_faults(faults);
    let mut hw = SimStdHardware::new(&plan, master, nodes, None).unwrap();
    hw.commission(&Commissioning {
        heartbeat_period_ms: d.can.heartbeat_period_ms,
        heartbeat_timeout_ms: d.can.heartbeat_timeout_ms,
        timeout_ns: 2_000_000_000,
    })
    .unwrap();
    let cfg = RuntimeConfig::new(&d, &table);
    let mut rt = Runtime::new(cfg, table, TestCtrl::new(table), SineRef::new(&table, 4.0));
    let status = Status::default();
    let rate = d.loop_.rate_hz;
    let outcome = driver::run_loop(
        &mut rt,
        &mut hw,
        &clock,
        &status,
        LoopOptions {
            max_cycles: (max_s * rate) as u64,
            fault_hold_cycles: 50,
        },
        &mut |_| {},
    );
    assert_eq!(hw.nodes().error(), None, "the simulated devices' transport");
    assert!(clock.now() > 0);
    let mut frames = Vec::new();
    for s in &mut sniffers {
        let mut v = Vec::new();
        while let Some(f) = s.try_recv().unwrap() {
            v.push(f.frame);
        }
        frames.push(v);
    }
    Res {
        outcome,
        frames,
        plan,
        deployment: d,
        table,
    }
}

/// Decodes the spool set-point of every valve RPDO on the wire (by the layout the plan
/// mapped) and checks it against the limits; returns how many were checked.
fn check_commands(r: &Res) -> usize {
    let lim = Limits::new(&r.table, &r.deployment.safety);
    let cal = r.deployment.calibration();
    let mut n = 0;
    for (a, s) in Actuator::ALL.into_iter().zip(&r.plan.actuators) {
        let node = &r.plan.nodes[s.valve];
        let (pdo, (at, _)) = node
            .rpdos
            .iter()
            .find_map(|p| {
                p.offset_of(cia::SPOOL_SET_POINT.index, cia::SPOOL_SET_POINT.sub)
                    .map(|o| (p, o))
            })
            .expect("the spool set-point is mapped");
        for f in &r.frames[node.bus] {
            if f.cob_id() != pdo.cob_id {
                continue;
            }
            let b = f.payload();
            assert_eq!(b.len(), pdo.len(), "{a}: RPDO length");
            let counts = i16::from_le_bytes([b[at], b[at + 1]]);
            if let Some(e) = beyond_limits(&lim, &cal, a, &CanSetpoint::Spool(counts)) {
                panic!("{e}");
            }
            n += 1;
        }
    }
    n
}

#[test]
fn a_standard_deployment_runs_a_profile_to_finalized() {
    let r = run(&[], 20.0);
    assert_eq!(r.outcome.state, State::Finalized, "{:?}", r.outcome);
    for s in [
        State::Pressurising,
        State::Homing,
        State::Running,
        State::Stopping,
        State::Finalized,
    ] {
        assert!(r.outcome.visited & (1 << s as u16) != 0, "never in {s:?}");
    }
    let n = check_commands(&r);
    assert!(n > 6 * 1000, "{n} commands checked");
}

#[test]
fn a_foreign_valve_fault_mid_run_is_an_emergency_stop_within_limits() {
    let r = run(
        &[StdFaultAt {
            at: 3.0,
            kind: StdFault::ValveFault(Actuator::T1),
        }],
        20.0,
    );
    assert_eq!(r.outcome.state, State::Fault, "{:?}", r.outcome);
    assert!(r.outcome.visited & (1 << State::Running as u16) != 0);
    let c = r.outcome.cause.unwrap();
    assert!(matches!(c.name(), "emcy" | "drive_fault"), "{c}");
    // The valve said so on the wire: EMCY 0x5000 and a status word in FAULT_REACTION, then
    // FAULT_HOLD.
    let valve = &r.plan.nodes[r.plan.actuators[3].valve];
    let id = u16::from(valve.node_id);
    let frames = &r.frames[valve.bus];
    assert!(frames
        .iter()
        .any(|f| f.cob_id() == 0x80 + id && f.payload()[..2] == [0x00, 0x50]));
    let tpdo = valve
        .tpdos
        .iter()
        .find_map(|p| {
            p.offset_of(cia::STATUS_WORD.index, 0)
                .map(|o| (p.cob_id, o.0))
        })
        .unwrap();
    let states: Vec<u16> = frames
        .iter()
        .filter(|f| f.cob_id() == tpdo.0)
        .map(|f| u16::from_le_bytes([f.payload()[tpdo.1], f.payload()[tpdo.1 + 1]]) & 0xF)
        .collect();
    let reaction = states
        .iter()
        .position(|s| *s == 0b0111)
        .expect("FAULT_REACTION sent");
    assert!(
        states[reaction..].contains(&0b0011),
        "FAULT_HOLD after the reaction"
    );
    assert!(check_commands(&r) > 0);
}

/// Every fault the simulated standard devices can raise mid-run, on the standard deployment:
/// each ends safe with the cause the fault should give and no command on the wire beyond the
/// limits. An emergency stop ends in the fault state (valves to their hold or fail-safe
/// position, the power unit's dump valve open); the power unit's own fault is a controlled
/// stop home (`Cause::reaction`), which ends finalized as with the own drives
/// (rig_faults.rs). The cause names are the engine's (`Cause::name`).
#[test]
fn every_standard_device_fault_mid_run_ends_safe_with_its_cause() {
    let (_, plan) = deployment();
    let sensor = plan.actuators[1].position.node;
    let valve = plan.actuators[4].valve;
    let io = plan.io.inputs.node;
    use shaketable_motion::safety::Reaction;
    let cases: [(&str, StdFault, &[&str]); 8] = [
        (
            "valve fault (cause stays)",
            StdFault::ValveFault(Actuator::S1),
            &["emcy", "drive_fault"],
        ),
        (
            "valve glitch (cause gone next SYNC)",
            StdFault::ValveGlitch(Actuator::T3),
            &["emcy", "drive_fault"],
        ),
        (
            "position sensor's heartbeat lost",
            StdFault::HeartbeatSilence(sensor),
            &["heartbeat_lost"],
        ),
        (
            "position sensor silent",
            StdFault::Silent(sensor),
            &["heartbeat_lost", "feedback_stale"],
        ),
        (
            "valve TPDOs lost",
            StdFault::DropTpdo(valve),
            &["feedback_stale"],
        ),
        (
            "I/O module silent",
            StdFault::Silent(io),
            &["heartbeat_lost", "feedback_stale"],
        ),
        ("E-stop chain opens", StdFault::EstopOpen, &["estop_open"]),
        (
            "power unit fault",
            StdFault::PowerUnitFault,
            &["power_unit_fault"],
        ),
    ];
    let mut table = Vec::new();
    for (what, kind, causes) in cases {
        let r = run(&[StdFaultAt { at: 3.0, kind }], 20.0);
        let cause = r.outcome.cause.map(|c| c.name()).unwrap_or("none");
        let controlled = r
            .outcome
            .cause
            .is_some_and(|c| c.reaction() == Reaction::ControlledStop);
        let n = check_commands(&r);
        println!(
            "std fault: {what:<38} → {:?}, cause {cause}, {n} commands within limits",
            r.outcome.state
        );
        table.push((what, r.outcome.state, cause, causes, n, controlled));
    }
    for (what, state, cause, causes, n, controlled) in table {
        let want = if controlled {
            State::Finalized
        } else {
            State::Fault
        };
        assert_eq!(state, want, "{what}: final state");
        assert!(
            causes.contains(&cause),
            "{what}: cause {cause}, expected one of {causes:?}"
        );
        assert!(n > 6 * 1000, "{what}: {n} commands checked");
    }
}
