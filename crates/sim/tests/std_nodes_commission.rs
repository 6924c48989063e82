//! The simulated standard devices behind the standard master, in memory: the default
//! standard deployment (configs/deployment-cia408.toml) commissions by SDO (identity, device
//! and control modes, hold set-points, PDO maps built from standard objects only), the valves
//! follow the control word to ACTIVE and the spool set-point moves the plant; a wrong vendor
//! id and a valve stuck in local mode are refused at commissioning by name; a valve fault
//! mid-run sends EMCY and ends in FAULT_HOLD through FAULT_REACTION; every runtime node
//! reports operational with a heartbeat younger than the producer period through
//! `Hardware::node_health`, and a silent position sensor makes its actuator's heartbeat the
//! oldest of its two devices'.

use std::path::Path;

use shaketable_canbus::clock::{Clock, ManualClock};
use shaketable_canbus::profile::{DriveState, DriveTarget, IoOutputs};
use shaketable_canbus::standard::cia::{self, ValveState};
use shaketable_canbus::standard::plan::StdPlan;
use shaketable_canbus::transport::mem::{MemBus, MemPort};
use shaketable_canbus::{Actuator, NodeRole};
use shaketable_kinematics::PerActuator;
use shaketable_motion::io::{ActuatorCommand, CommandMode, Commands, Measurements, Plant};
use shaketable_runtime::deployment::{Deployment, Plan};
use shaketable_runtime::hardware::{
    Commissioning, Hardware, HardwareEvent, Nmt, NodeHealth, ReadStatus, NODES,
};
use shaketable_sim::hardware::SimStdHardware;
use shaketable_sim::std_nodes::{StdFault, StdFaultAt, StdNodes, REACTION_SYNCS};

/// Six cylinders whose length integrates the spool (0.1 m/s at full opening).
struct Cylinders {
    len: [f64; 6],
}

impl Plant for Cylinders {
    fn step(&mut self, c: &Commands, dt: f64) {
        for (l, a) in self.len.iter_mut().zip(c.actuators.0.iter()) {
            *l += 0.1 * a.spool * dt;
        }
    }
    fn measure(&mut self, out: &mut Measurements) {
        for (d, l) in out.drives.0.iter_mut().zip(self.len) {
            d.length = l;
            d.pressure_a = 8.0e6;
            d.pressure_b = 6.0e6;
        }
    }
}

fn plan() -> StdPlan {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/deployment-cia408.toml");
    let d = Deployment::from_path(&p).unwrap();
    match d.plan().unwrap() {
        Plan::Standard(p) => *p,
        Plan::Own(_) => panic!("not a standard deployment"),
    }
}

struct Rig {
    hw: SimStdHardware<Cylinders>,
    clock: ManualClock,
    plan: StdPlan,
}

fn rig(faults: &[StdFaultAt]) -> (Rig, Result<usize, String>) {
    let plan = plan();
    let clock = ManualClock::new();
    let buses: Vec<MemBus> = (0..plan.buses.len())
        .map(|i| MemBus::new(clock.clone(), i))
        .collect();
    let master: Vec<MemPort> = buses.iter().map(|b| b.port(false)).collect();
    let sim: Vec<MemPort> = buses.iter().map(|b| b.port(false)).collect();
    let nodes = StdNodes::new(&plan, sim, Cylinders { len: [1.0; 6] })
        .unwrap()
        .with_faults(faults);
    let mut hw = SimStdHardware::new(&plan, master, nodes, None).unwrap();
    let r = hw
        .commission(&Commissioning {
            heartbeat_period_ms: 100,
            heartbeat_timeout_ms: 250,
            timeout_ns: 2_000_000_000,
        })
        .map_err(|e| e.to_string());
    (Rig { hw, clock, plan }, r)
}

/// One loop period: read, write `spool` to every actuator with `target`.
fn cycle(r: &mut Rig, target: DriveTarget, spool: f64, events: &mut Vec<HardwareEvent>) {
    let period = (1e9 / r.plan.rate_hz) as u64;
    let mut m = Measurements::zero();
    let mut st = ReadStatus::default();
    let deadline = r.clock.now() + period * 7 / 10;
    r.hw.read(deadline, &mut m, &mut st).unwrap();
    while let Some(e) = r.hw.poll_event() {
        events.push(e);
    }
    let cmd = Commands {
        mode: CommandMode::Spool,
        actuators: PerActuator(
            [ActuatorCommand {
                spool,
                position: 0.0,
                force: 0.0,
            }; 6],
        ),
    };
    let out = IoOutputs(IoOutputs::LOW_PRESSURE_STAGE | IoOutputs::DUMP_VALVE_CLOSED);
    r.hw.write(&cmd, target, out).unwrap();
    let next = r.clock.now().max(deadline) + period * 3 / 10;
    r.clock.advance(next.saturating_sub(r.clock.now()));
    r.hw.nodes_run();
}

#[test]
fn commissions_and_drives_the_valves_to_active() {
    let (mut r, ok) = rig(&[]);
    assert_eq!(ok, Ok(r.plan.nodes.len()));
    // Commissioning wrote device mode 1, the control mode and the hold set-point.
    let s1 = r.plan.actuators[0].valve;
    let n = r.hw.nodes();
    assert_eq!(n.od_value(s1, cia::DEVICE_MODE), Some(1));
    assert_eq!(n.od_value(s1, cia::CONTROL_MODE), Some(2));
    assert_eq!(n.od_value(s1, cia::SPOOL_HOLD_SET_POINT), Some(0));
    drop(n);
    let mut ev = Vec::new();
    for _ in 0..20 {
        cycle(&mut r, DriveTarget::Active, 0.0, &mut ev);
    }
    for a in Actuator::ALL {
        assert_eq!(r.hw.nodes().valve_state(a), Some(ValveState::Active), "{a}");
    }
    assert!(ev.iter().any(|e| matches!(
        e,
        HardwareEvent::DriveState {
            to: DriveState::Active,
            ..
        }
    )));
    // The spool set-point moves the plant (only in ACTIVE with device mode 1).
    let before = r.hw.nodes().plant().len;
    for _ in 0..100 {
        cycle(&mut r, DriveTarget::Active, 0.5, &mut ev);
    }
    let after = r.hw.nodes().plant().len;
    for (b, a) in before.iter().zip(after) {
        let moved = a - b;
        assert!(moved > 0.003 && moved < 0.01, "moved {moved}");
    }
    assert!(r.hw.nodes().error().is_none());
}

#[test]
fn wrong_vendor_and_local_mode_are_refused_at_commissioning() {
    let plan = plan();
    let pos = plan.actuators[2].position.node;
    let name = plan.nodes[pos].name.clone();
    let (_, e) = rig(&[StdFaultAt {
        at: 0.0,
        kind: StdFault::WrongVendor(pos),
    }]);
    let e = e.unwrap_err();
    assert!(e.contains(&name) && e.contains("0x1018"), "{e}");
    let (_, e) = rig(&[StdFaultAt {
        at: 0.0,
        kind: StdFault::LocalMode(Actuator::T1),
    }]);
    let e = e.unwrap_err();
    let valve = &plan.nodes[plan.actuators[3].valve].name;
    assert!(e.contains(valve.as_str()) && e.contains("0x6042"), "{e}");
}

#[test]
fn a_valve_fault_mid_run_sends_emcy_and_ends_in_fault_hold() {
    let (mut r, ok) = rig(&[StdFaultAt {
        at: 1.0,
        kind: StdFault::ValveFault(Actuator::S2),
    }]);
    ok.unwrap();
    let mut ev = Vec::new();
    let mut seen = Vec::new();
    let mut reacting = 0u32;
    let period = 1.0 / r.plan.rate_hz;
    let cycles = (1.5 / period) as usize;
    for _ in 0..cycles {
        cycle(&mut r, DriveTarget::Active, 0.1, &mut ev);
        let s = r.hw.nodes().valve_state(Actuator::S2).unwrap();
        if s == ValveState::FaultReaction {
            reacting += 1;
        }
        if seen.last() != Some(&s) {
            seen.push(s);
        }
    }
    assert_eq!(
        &seen[seen.len() - 3..],
        [
            ValveState::Active,
            ValveState::FaultReaction,
            ValveState::FaultHold
        ]
    );
    assert!(
        ev.iter()
            .any(|e| matches!(e, HardwareEvent::Emcy { code: 0x5000, .. })),
        "{ev:?}"
    );
    assert!(ev.iter().any(|e| matches!(
        e,
        HardwareEvent::DriveState {
            actuator: Actuator::S2,
            to: DriveState::FaultHold
        }
    )));
    // The device's own reaction lasts its SYNCs (one per cycle here).
    assert!(
        (REACTION_SYNCS - 1..=REACTION_SYNCS).contains(&reacting),
        "{reacting}"
    );
    // The others stay active.
    assert_eq!(
        r.hw.nodes().valve_state(Actuator::S1),
        Some(ValveState::Active)
    );
}

/// One phase of the state-machine walk: the target the master asks for, for this many cycles.
struct Phase {
    target: DriveTarget,
    cycles: usize,
}

/// Runs `phases` with `faults` scheduled at cycle numbers (counted from the first cycle after
/// commissioning; the bus time is found by a dry commissioning, which is deterministic on the
/// manual clock); returns S2's states as its status word said (node side) and as the master
/// decoded them (the `DriveState` events), each a list of changes.
fn walk(
    phases: &[Phase],
    faults: &[(usize, StdFault)],
) -> (Vec<ValveState>, Vec<DriveState>, Vec<HardwareEvent>) {
    let (dry, ok) = rig(&[]);
    ok.unwrap();
    let t0 = dry.clock.now() as f64 * 1e-9;
    let period = 1.0 / dry.plan.rate_hz;
    let at: Vec<StdFaultAt> = faults
        .iter()
        .map(|(c, kind)| StdFaultAt {
            at: t0 + (*c as f64 + 0.5) * period,
            kind: *kind,
        })
        .collect();
    let (mut r, ok) = rig(&at);
    ok.unwrap();
    assert_eq!(
        r.clock.now() as f64 * 1e-9,
        t0,
        "commissioning is deterministic"
    );
    let mut ev = Vec::new();
    let mut node_side = Vec::new();
    for p in phases {
        for _ in 0..p.cycles {
            cycle(&mut r, p.target, 0.0, &mut ev);
            let s = r.hw.nodes().valve_state(Actuator::S2).unwrap();
            if node_side.last() != Some(&s) {
                node_side.push(s);
            }
        }
    }
    let master_side = ev
        .iter()
        .filter_map(|e| match e {
            HardwareEvent::DriveState {
                actuator: Actuator::S2,
                to,
            } => Some(*to),
            _ => None,
        })
        .collect();
    (node_side, master_side, ev)
}

#[test]
fn every_cia408_transition_and_fault_sub_state_through_the_master() {
    use DriveTarget as T;
    use ValveState as V;
    let ph = |target, cycles| Phase { target, cycles };
    // The normal states: up through HOLD to ACTIVE, down one step at a time, down from
    // ACTIVE to DISABLED at once, back to INIT; then each fault sub-state entered from the
    // state it belongs to (a glitch: the cause is gone by the next SYNC) and left by the R
    // edge the master sends while the target is not ACTIVE, to DISABLED.
    let phases = [
        ph(T::Init, 10),     // 0..10: INIT (after the boot-up's NOT_READY)
        ph(T::Disabled, 10), // 10..20: INIT → DISABLED
        ph(T::Hold, 10),     // 20..30: DISABLED → HOLD
        ph(T::Active, 10),   // 30..40: HOLD → ACTIVE
        ph(T::Hold, 10),     // 40..50: ACTIVE → HOLD
        ph(T::Disabled, 10), // 50..60: HOLD → DISABLED
        ph(T::Init, 10),     // 60..70: DISABLED → INIT
        ph(T::Active, 20),   // 70..90: INIT → HOLD → ACTIVE (ACTIVE only through HOLD)
        ph(T::Disabled, 20), // 90..110: ACTIVE → DISABLED; glitch at 100: FAULT_DISABLED, R edge → DISABLED
        ph(T::Hold, 20),     // 110..130: HOLD; glitch at 120: FAULT_HOLD, R edge → DISABLED, → HOLD
        ph(T::Active, 20),   // 130..150: ACTIVE; glitch at 140: FAULT_REACTION → FAULT_HOLD
        ph(T::Disabled, 20), // 150..170: R edge → DISABLED
        ph(T::Active, 20),   // 170..190: HOLD → ACTIVE; glitch at 180: FAULT_REACTION → FAULT_HOLD
        ph(T::Init, 20),     // 190..210: R edge → DISABLED → INIT
    ];
    let faults = [
        (100, StdFault::ValveGlitch(Actuator::S2)),
        (120, StdFault::ValveGlitch(Actuator::S2)),
        (140, StdFault::ValveGlitch(Actuator::S2)),
        (180, StdFault::ValveGlitch(Actuator::S2)),
    ];
    let (node_side, master_side, ev) = walk(&phases, &faults);
    // Sampled once per cycle: where a device makes two steps within one period (INIT →
    // HOLD → ACTIVE when asked for ACTIVE; the reset's DISABLED on the way to HOLD or INIT),
    // one period's status word shows only where it arrived.
    let want = [
        V::Init,
        V::Disabled,
        V::Hold,
        V::Active,
        V::Hold,
        V::Disabled,
        V::Init,
        V::Active,
        V::Disabled,
        V::FaultDisabled,
        V::Disabled,
        V::Hold,
        V::FaultHold,
        V::Hold,
        V::Active,
        V::FaultReaction,
        V::FaultHold,
        V::Disabled,
        V::Active,
        V::FaultReaction,
        V::FaultHold,
        V::Init,
    ];
    assert_eq!(node_side, want, "the valve's own states");
    // The master decoded every change the valve made, in order (its first decoded state
    // is the valve's first one, so it reports changes from there).
    let node_as_drive: Vec<DriveState> = node_side.iter().map(|s| s.drive_state()).collect();
    assert_eq!(
        master_side.as_slice(),
        &node_as_drive[node_as_drive.len() - master_side.len()..],
        "master-side DriveState events vs the valve's status words"
    );
    assert!(master_side.len() >= want.len() - 1, "{master_side:?}");
    // Every state of the table but NOT_READY (the self test, before the first SYNC) seen.
    for s in ValveState::ALL {
        if s != V::NotReady {
            assert!(node_side.contains(&s), "{s} never entered");
        }
    }
    // Four EMCYs on entering the faults (and "no error" EMCYs on the resets, CiA 301).
    let emcy: Vec<u16> = ev
        .iter()
        .filter_map(|e| match e {
            HardwareEvent::Emcy { code, .. } => Some(*code),
            _ => None,
        })
        .collect();
    assert_eq!(emcy.iter().filter(|c| **c != 0).count(), 4, "{emcy:?}");
}

#[test]
fn a_persistent_valve_fault_is_not_reset_by_the_r_edge() {
    use DriveTarget as T;
    use ValveState as V;
    let phases = [
        Phase {
            target: T::Active,
            cycles: 40,
        },
        Phase {
            target: T::Hold,
            cycles: 40,
        },
    ];
    let (node_side, master_side, _) = walk(&phases, &[(30, StdFault::ValveFault(Actuator::S2))]);
    assert_eq!(
        node_side,
        [V::Init, V::Active, V::FaultReaction, V::FaultHold],
        "the cause stays: R edges every other cycle for 40 cycles leave it in FAULT_HOLD"
    );
    assert_eq!(master_side.last(), Some(&DriveState::FaultHold));
}

/// Each runtime node's heartbeat age now, s (`None`: none heard), and its NMT state.
fn health(r: &Rig) -> [(Nmt, Option<f64>); NODES] {
    let mut h = [NodeHealth::default(); NODES];
    r.hw.node_health(&mut h);
    let now = r.clock.now();
    h.map(|n| {
        (
            n.nmt,
            n.last_heartbeat
                .map(|t| now.checked_sub(t).expect("a heartbeat from the future") as f64 * 1e-9),
        )
    })
}

#[test]
fn node_health_is_each_node_s_worst_device_and_a_silent_sensor_ages_its_actuator() {
    // The bus time commissioning ends at (deterministic on the manual clock).
    let (dry, ok) = rig(&[]);
    ok.unwrap();
    let t_c = dry.clock.now() as f64 * 1e-9;
    drop(dry);
    let plan = plan();
    let s2_pos = plan.actuators[1].position.node;
    assert_ne!(
        s2_pos, plan.actuators[1].valve,
        "S2's sensor is its own device"
    );
    let (mut r, ok) = rig(&[StdFaultAt {
        at: t_c + 0.5,
        kind: StdFault::HeartbeatSilence(s2_pos),
    }]);
    ok.unwrap();
    let period = 1.0 / r.plan.rate_hz;
    // The producer period (100 ms) plus two loop periods.
    let bound = 0.1 + 2.0 * period;
    let mut ev = Vec::new();
    let mut oldest: f64 = 0.0;
    // The standard master knows a state from the heartbeats only: the first after NMT start
    // (within one producer period) says operational.
    for _ in 0..(0.15 / period) as usize {
        cycle(&mut r, DriveTarget::Active, 0.0, &mut ev);
    }
    for _ in 0..(0.3 / period) as usize {
        cycle(&mut r, DriveTarget::Active, 0.0, &mut ev);
        for (i, (nmt, age)) in health(&r).into_iter().enumerate() {
            assert_eq!(nmt, Nmt::Operational, "node {i}");
            let age = age.expect("a heartbeat heard");
            assert!(age < bound, "node {i}: {age} s");
            oldest = oldest.max(age);
        }
    }
    // Its heartbeats are periodic: the oldest seen is within two loop periods of the period.
    assert!(oldest > 0.1 - 2.0 * period, "oldest heartbeat {oldest} s");
    // 0.2 s into S2's sensor's silence (the consumer timeout is 0.25 s): S2's heartbeat is
    // its sensor's, 0.2 s to 0.3 s old (last sent within one producer period before the
    // silence), the valve's own is young; the others are untouched.
    while (r.clock.now() as f64 * 1e-9) < t_c + 0.7 {
        cycle(&mut r, DriveTarget::Active, 0.0, &mut ev);
    }
    let h = health(&r);
    let s2 = h[1].1.unwrap();
    assert!((0.2..0.3 + 2.0 * period).contains(&s2), "S2: {s2} s");
    assert_eq!(h[1].0, Nmt::Operational, "its last word");
    for (i, (nmt, age)) in h.iter().enumerate().filter(|(i, _)| *i != 1) {
        assert_eq!(*nmt, Nmt::Operational, "node {i}");
        assert!(age.unwrap() < bound, "node {i}: {age:?}");
    }
    assert!(
        !ev.iter()
            .any(|e| matches!(e, HardwareEvent::HeartbeatLost(_))),
        "{ev:?}"
    );
    // Past the consumer timeout the master declares S2 lost, and its age keeps growing.
    while (r.clock.now() as f64 * 1e-9) < t_c + 0.9 {
        cycle(&mut r, DriveTarget::Active, 0.0, &mut ev);
    }
    assert!(
        ev.contains(&HardwareEvent::HeartbeatLost(NodeRole::Drive(Actuator::S2))),
        "{ev:?}"
    );
    let later = health(&r)[1].1.unwrap();
    println!(
        "oldest heartbeat before the silence {:.1} ms; S2 0.2 s into it {:.1} ms, 0.4 s \
         {:.1} ms",
        oldest * 1e3,
        s2 * 1e3,
        later * 1e3
    );
    assert!(later > s2 + 0.19, "{s2} → {later}");
}
