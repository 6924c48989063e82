//! The standard profile (`runtime::standard::StandardProfile`) in memory against simple CiA
//! 301 devices written here (not the project's simulated nodes): commissioning of the
//! default standard deployment (configs/deployment-cia408.toml), the cycle (SYNC, TPDOs,
//! freshness, SI decoding, the CiA 408 state machine driven to ACTIVE), and the
//! configuration errors commissioning must refuse by node, object and value: a wrong vendor
//! id, a missing object, a mapping over the device's capacity, a valve that stays in local
//! mode.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::path::Path;
use std::rc::Rc;

use shaketable_canbus::clock::ManualClock;
use shaketable_canbus::codec::NmtCommand;
use shaketable_canbus::frame::CanFrame;
use shaketable_canbus::profile::{DriveState, DriveTarget, IoOutputs};
use shaketable_canbus::standard::cia::{ControlWord, StatusFlags, StatusWord, ValveState};
use shaketable_canbus::standard::plan::{StdPlan, StdProfile};
use shaketable_canbus::transport::mem::{MemBus, MemPort, Peers, WithPeers};
use shaketable_canbus::transport::Transport;
use shaketable_canbus::Actuator;
use shaketable_kinematics::PerActuator;
use shaketable_motion::io::{ActuatorCommand, CommandMode, Commands, Measurements};
use shaketable_runtime::deployment::{Deployment, Plan};
use shaketable_runtime::hardware::{Commissioning, Hardware, HardwareEvent, ReadStatus};
use shaketable_runtime::standard::StandardProfile;

const MS: u64 = 1_000_000;

fn plan() -> StdPlan {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/deployment-cia408.toml");
    let d = Deployment::from_path(&p).expect("deployment");
    match d.plan().expect("plan") {
        Plan::Standard(p) => *p,
        Plan::Own(_) => panic!("not standard"),
    }
}

/// What a test device does wrong.
#[derive(Clone, Copy, Default)]
struct Quirks {
    vendor: Option<u32>,
    missing: Option<(u16, u8)>,
    map_capacity: Option<u8>,
    local_mode: bool,
    /// Goes silent once started (heartbeat and PDOs), and sends an EMCY first.
    dies_when_started: bool,
}

/// A minimal CiA 301 device: OD from the EDS defaults, expedited SDO server, NMT, heartbeat,
/// TPDOs on SYNC from whatever the master mapped, RPDOs into the OD, a CiA 408 valve's state
/// machine.
struct Dev {
    id: u8,
    port: MemPort,
    od: BTreeMap<(u16, u8), (u32, usize, bool)>,
    operational: bool,
    booted: bool,
    last_hb: u64,
    valve: bool,
    state: ValveState,
    prev_cw: ControlWord,
    q: Quirks,
}

impl Dev {
    fn new(plan: &StdPlan, node: usize, port: MemPort, q: Quirks) -> Dev {
        let n = &plan.nodes[node];
        let mut od = BTreeMap::new();
        for (o, e) in n.eds.entries() {
            if q.missing == Some((o.index, o.sub)) {
                continue;
            }
            let size = usize::from(e.data_type.bits().unwrap_or(32) / 8).max(1);
            let v = n.eds.default_value(o, n.node_id).unwrap_or(0) as u32;
            od.insert((o.index, o.sub), (v, size, e.access.writable()));
        }
        if let Some(v) = q.vendor {
            od.get_mut(&(0x1018, 1)).unwrap().0 = v;
        }
        Dev {
            id: n.node_id,
            port,
            od,
            operational: false,
            booted: false,
            last_hb: 0,
            valve: n.profile == StdProfile::Cia408,
            state: ValveState::Init,
            prev_cw: ControlWord(0),
            q,
        }
    }

    fn get(&self, i: u16, s: u8) -> u32 {
        self.od.get(&(i, s)).map_or(0, |v| v.0)
    }

    fn send(&mut self, id: u16, d: &[u8]) {
        if self.q.dies_when_started && self.operational {
            return;
        }
        self.port.send(&CanFrame::classic(id, d).unwrap()).unwrap();
    }

    fn sdo(&mut self, d: [u8; 8]) {
        let idx = u16::from_le_bytes([d[1], d[2]]);
        let sub = d[3];
        let tx = 0x580 + u16::from(self.id);
        let abort = |code: u32| {
            let c = code.to_le_bytes();
            [0x80, d[1], d[2], sub, c[0], c[1], c[2], c[3]]
        };
        let Some(&(v, size, writable)) = self.od.get(&(idx, sub)) else {
            let code = if self.od.keys().any(|k| k.0 == idx) {
                0x0609_0011
            } else {
                0x0602_0000
            };
            return self.send(tx, &abort(code));
        };
        match d[0] & 0xE0 {
            0x40 => {
                let b = v.to_le_bytes();
                let n = (4 - size.min(4)) as u8;
                self.send(
                    tx,
                    &[0x43 | (n << 2), d[1], d[2], sub, b[0], b[1], b[2], b[3]],
                );
            }
            0x20 => {
                if !writable {
                    return self.send(tx, &abort(0x0601_0002));
                }
                let mut value = u32::from_le_bytes([d[4], d[5], d[6], d[7]]);
                let is_map = (0x1600..0x1604).contains(&idx) || (0x1A00..0x1A04).contains(&idx);
                if let (true, Some(cap)) = (is_map, self.q.map_capacity) {
                    if (sub == 0 && value > u32::from(cap)) || sub > cap {
                        return self.send(tx, &abort(0x0604_0042));
                    }
                }
                if idx == 0x6042 && self.q.local_mode {
                    value = 0; // accepted, but the device keeps its local mode
                }
                self.od.insert((idx, sub), (value, size, writable));
                self.send(tx, &[0x60, d[1], d[2], sub, 0, 0, 0, 0]);
            }
            _ => self.send(tx, &abort(0x0504_0001)),
        }
    }

    fn on_sync(&mut self) {
        if !self.operational {
            return;
        }
        if self.valve {
            let cw = ControlWord(self.get(0x6040, 0) as u16);
            self.state = self.state.next(cw, self.prev_cw, false);
            self.prev_cw = cw;
            let sw = StatusWord::encode(self.state, StatusFlags(0));
            self.od.get_mut(&(0x6041, 0)).unwrap().0 = u32::from(sw);
            // Spool actual follows the set-point.
            let sp = self.get(0x6300, 1);
            self.od.get_mut(&(0x6301, 1)).unwrap().0 = sp;
        }
        for n in 0..4u16 {
            let cob = self.get(0x1800 + n, 1);
            if cob & 0x8000_0000 != 0 || self.get(0x1800 + n, 2) != 1 {
                continue;
            }
            let mut data = Vec::new();
            for k in 1..=self.get(0x1A00 + n, 0) as u8 {
                let e = self.get(0x1A00 + n, k);
                let (i, s, bits) = ((e >> 16) as u16, (e >> 8) as u8, (e & 0xFF) as usize);
                data.extend_from_slice(&self.get(i, s).to_le_bytes()[..bits / 8]);
            }
            self.send((cob & 0x7FF) as u16, &data);
        }
    }

    fn on_rpdo(&mut self, id: u16, p: &[u8]) {
        for n in 0..4u16 {
            let cob = self.get(0x1400 + n, 1);
            if cob & 0x8000_0000 != 0 || (cob & 0x7FF) as u16 != id {
                continue;
            }
            let mut at = 0;
            for k in 1..=self.get(0x1600 + n, 0) as u8 {
                let e = self.get(0x1600 + n, k);
                let (i, s, bytes) = ((e >> 16) as u16, (e >> 8) as u8, (e & 0xFF) as usize / 8);
                let mut b = [0u8; 4];
                b[..bytes].copy_from_slice(&p[at..at + bytes]);
                at += bytes;
                if let Some(v) = self.od.get_mut(&(i, s)) {
                    v.0 = u32::from_le_bytes(b);
                }
            }
        }
    }

    fn run(&mut self) {
        let now = self.port.now();
        while let Some(r) = self.port.try_recv().unwrap() {
            let id = r.frame.cob_id();
            let p = r.frame.payload().to_vec();
            if id == 0 && (p[1] == 0 || p[1] == self.id) {
                match NmtCommand::from_code(p[0]) {
                    Some(NmtCommand::ResetNode | NmtCommand::ResetCommunication) => {
                        self.operational = false;
                        self.booted = false;
                        self.state = ValveState::Init;
                    }
                    Some(NmtCommand::Start) => {
                        if self.q.dies_when_started {
                            // EMCY 0x5000 (device hardware), error register 0x01.
                            self.send(
                                0x80 + u16::from(self.id),
                                &[0x00, 0x50, 0x01, 0, 0, 0, 0, 0],
                            );
                        }
                        self.operational = true;
                    }
                    Some(_) => self.operational = false,
                    None => {}
                }
            } else if id == 0x080 {
                self.on_sync();
            } else if id == 0x600 + u16::from(self.id) {
                let mut d = [0u8; 8];
                d.copy_from_slice(&p[..8]);
                self.sdo(d);
            } else if (0x200..0x580).contains(&id) && self.operational {
                self.on_rpdo(id, &p);
            }
        }
        if !self.booted {
            self.booted = true;
            self.last_hb = now;
            self.send(0x700 + u16::from(self.id), &[0]);
        }
        let period = u64::from(self.get(0x1017, 0)) * MS;
        if period > 0 && now.saturating_sub(self.last_hb) >= period {
            self.last_hb = now;
            let s = if self.operational { 5 } else { 127 };
            self.send(0x700 + u16::from(self.id), &[s]);
        }
        // Sensors move a little: position counts and pressures.
        if let Some(v) = self.od.get_mut(&(0x6004, 0)) {
            v.0 = 1_000_000; // 1 m above the offset
        }
        for s in 1..=12u8 {
            if let Some(v) = self.od.get_mut(&(0x6401, s)) {
                v.0 = u32::from(1000 * u16::from(s));
            }
        }
        if let Some(v) = self.od.get_mut(&(0x6000, 1)) {
            v.0 = 0b0111; // E-stop chain closed, HPU ready, pressure ok
        }
    }
}

/// The devices; with `delay`, each answers a SYNC that long after it (the bus clock moves
/// on by that much before they run once a SYNC is pending), so round trips are measurable.
struct Devs(Vec<Dev>, Option<(ManualClock, u64)>);

impl Peers for Devs {
    fn run(&mut self) {
        if let Some((clock, delay)) = &self.1 {
            clock.advance(*delay);
        }
        for d in &mut self.0 {
            d.run();
        }
    }
}

type Port = WithPeers<MemPort, Devs>;

fn rig(plan: &StdPlan, quirks: &[(&str, Quirks)]) -> (StandardProfile<Port>, ManualClock) {
    let (hw, clock, _) = rig_devs(plan, quirks);
    (hw, clock)
}

type Rig = (StandardProfile<Port>, ManualClock, Rc<RefCell<Devs>>);

/// As [`rig`], with the devices at hand.
fn rig_devs(plan: &StdPlan, quirks: &[(&str, Quirks)]) -> Rig {
    let clock = ManualClock::new();
    let buses: Vec<MemBus> = (0..plan.buses.len())
        .map(|i| MemBus::new(clock.clone(), i))
        .collect();
    let masters: Vec<MemPort> = buses.iter().map(|b| b.port(false)).collect();
    let devs: Vec<Dev> = plan
        .nodes
        .iter()
        .enumerate()
        .map(|(i, n)| {
            let q = quirks
                .iter()
                .find(|(name, _)| *name == n.name)
                .map_or(Quirks::default(), |(_, q)| *q);
            Dev::new(plan, i, buses[n.bus].port(false), q)
        })
        .collect();
    let devs = Rc::new(RefCell::new(Devs(devs, None)));
    let ports: Vec<Port> = masters
        .into_iter()
        .map(|m| WithPeers::new(m, devs.clone()))
        .collect();
    (
        StandardProfile::new(plan.clone(), ports).with_sdo_timeout(50 * MS),
        clock,
        devs,
    )
}

fn commissioning() -> Commissioning {
    Commissioning {
        heartbeat_period_ms: 100,
        heartbeat_timeout_ms: 250,
        timeout_ns: 2_000 * MS,
    }
}

fn commands(spool: f64) -> Commands {
    Commands {
        mode: CommandMode::Spool,
        actuators: PerActuator(
            [ActuatorCommand {
                spool,
                position: 0.0,
                force: 0.0,
            }; 6],
        ),
    }
}

#[test]
fn commissions_every_node_and_runs_the_cycle_to_active() {
    let plan = plan();
    let (mut hw, _clock) = rig(&plan, &[]);
    let n = hw.commission(&commissioning()).expect("commissioning");
    assert_eq!(n, plan.nodes.len());
    assert!(hw
        .identities()
        .iter()
        .all(|i| i.is_some_and(|i| i.vendor_id == 0x2AB)));
    assert!(!hw.platform_sensor());
    let mut m = Measurements::zero();
    let mut st = ReadStatus::default();
    let mut states = Vec::new();
    for k in 0..20 {
        let t0 = hw.now();
        let deadline = t0 + 700_000;
        hw.read(deadline, &mut m, &mut st).expect("read");
        assert!(!m.platform.fresh);
        if k > 0 {
            for a in Actuator::ALL {
                let d = m.drives.at(a);
                assert!(d.fresh, "cycle {k}: {a} feedback stale");
                let offset = if a.name().starts_with('S') { 1.0 } else { 0.5 };
                assert!(
                    (d.length - (offset + 1.0)).abs() < 1e-9,
                    "{a}: {}",
                    d.length
                );
                assert!(d.pressure_a > 0.0 && d.pressure_b > d.pressure_a);
            }
            assert!(st.inputs().is_some(), "cycle {k}: inputs stale");
            assert!(!st.inputs_parity());
        }
        states.push(*st.drive_state().at(Actuator::S1));
        hw.write(&commands(0.25), DriveTarget::Active, IoOutputs(0b011))
            .expect("write");
        // the rest of the period
        let end = t0 + 1_000_000;
        let _ = hw.read(end, &mut Measurements::zero(), &mut ReadStatus::default());
    }
    assert_eq!(
        states.last().copied().flatten(),
        Some(DriveState::Active),
        "{states:?}"
    );
    // Spool actual follows the set-point 0.25 (4096 counts).
    let sa = st.spool_actual().at(Actuator::T3).expect("spool actual");
    assert!((sa - 0.25).abs() < 1e-3, "{sa}");
    // State changes were reported as events.
    let mut saw_active = false;
    while let Some(e) = hw.poll_event() {
        if let HardwareEvent::DriveState {
            to: DriveState::Active,
            ..
        } = e
        {
            saw_active = true;
        }
    }
    assert!(saw_active);
}

#[test]
fn stale_without_a_tpdo_after_this_sync() {
    let plan = plan();
    let (mut hw, clock) = rig(&plan, &[]);
    hw.commission(&commissioning()).expect("commissioning");
    let mut m = Measurements::zero();
    let mut st = ReadStatus::default();
    let t0 = hw.now();
    hw.read(t0 + 700_000, &mut m, &mut st).unwrap();
    assert!(m.drives.at(Actuator::S1).fresh);
    assert!(st.inputs().is_some());
    // The round trip: SYNC to the last TPDO of the period, within the read's deadline.
    assert!(st.rtt_max_ns() <= 700_000, "{}", st.rtt_max_ns());
    // Every node pre-operational: the next period's SYNC finds no TPDO, and last period's
    // values are not taken as this period's.
    hw.shutdown();
    clock.advance(300_000);
    let t1 = hw.now();
    hw.read(t1 + 700_000, &mut m, &mut st).unwrap();
    assert!(Actuator::ALL.iter().all(|a| !m.drives.at(*a).fresh));
    assert!(st.inputs().is_none());
    assert_eq!(st.rtt_max_ns(), 0, "no TPDO after this period's SYNC");
}

fn refused(quirks: Quirks, node: &str) -> String {
    let plan = plan();
    let (mut hw, _clock) = rig(&plan, &[(node, quirks)]);
    let e = hw
        .commission(&commissioning())
        .expect_err("commissioning must refuse");
    e.to_string()
}

#[test]
fn wrong_vendor_id_is_refused_by_name() {
    let m = refused(
        Quirks {
            vendor: Some(0x1234_5678),
            ..Quirks::default()
        },
        "S2.valve",
    );
    assert!(m.contains("S2.valve"), "{m}");
    assert!(m.contains("0x1018:01"), "{m}");
    assert!(m.contains("0x12345678") && m.contains("0x000002AB"), "{m}");
}

#[test]
fn missing_object_is_refused_by_name() {
    let m = refused(
        Quirks {
            missing: Some((0x6314, 1)),
            ..Quirks::default()
        },
        "T1.valve",
    );
    assert!(m.contains("T1.valve") && m.contains("0x6314:01"), "{m}");
    assert!(m.contains("0x06090011") || m.contains("0x06020000"), "{m}");
}

#[test]
fn mapping_over_capacity_is_refused_by_name() {
    let m = refused(
        Quirks {
            map_capacity: Some(2),
            ..Quirks::default()
        },
        "IO1",
    );
    assert!(m.contains("IO1") && m.contains("0x1A00:03"), "{m}");
    assert!(m.contains("0x06040042"), "{m}");
}

#[test]
fn valve_staying_in_local_mode_is_refused_by_name() {
    let m = refused(
        Quirks {
            local_mode: true,
            ..Quirks::default()
        },
        "S3.valve",
    );
    assert!(m.contains("S3.valve") && m.contains("0x6042:00"), "{m}");
    assert!(m.contains("local mode") && m.contains("has 0"), "{m}");
}

#[test]
fn heartbeat_loss_and_emcy_become_events_of_the_actuator() {
    let plan = plan();
    let (mut hw, clock) = rig(
        &plan,
        &[(
            "T2.pos",
            Quirks {
                dies_when_started: true,
                ..Quirks::default()
            },
        )],
    );
    hw.commission(&commissioning()).expect("commissioning");
    let mut m = Measurements::zero();
    let mut st = ReadStatus::default();
    let mut events = Vec::new();
    for _ in 0..40 {
        let t0 = hw.now();
        hw.read(t0 + 700_000, &mut m, &mut st).unwrap();
        assert!(!m.drives.at(Actuator::T2).fresh);
        hw.write(&commands(0.0), DriveTarget::Hold, IoOutputs(0))
            .unwrap();
        while let Some(e) = hw.poll_event() {
            events.push(e);
        }
        clock.advance(10 * MS);
    }
    assert!(
        events.contains(&HardwareEvent::HeartbeatLost(
            shaketable_canbus::NodeRole::Drive(Actuator::T2)
        )),
        "{events:?}"
    );
    // The EMCY sent at start was drained by commissioning; every other actuator is fresh.
    assert!(m.drives.at(Actuator::T1).fresh);
}

#[test]
fn the_round_trip_is_sync_to_the_last_tpdo_of_the_period() {
    let plan = plan();
    let (mut hw, clock, devs) = rig_devs(&plan, &[]);
    hw.commission(&commissioning()).expect("commissioning");
    let mut m = Measurements::zero();
    let mut st = ReadStatus::default();
    // Answered at the SYNC's own instant on the manual clock: a round trip of 0.
    let t0 = hw.now();
    hw.read(t0 + 700_000, &mut m, &mut st).unwrap();
    assert!(m.drives.at(Actuator::S1).fresh);
    assert_eq!(st.rtt_max_ns(), 0);
    // The bus clock moves 40 µs each time the devices run: the round trip is what the
    // receive timestamps give, a multiple of it, within the read's deadline.
    devs.borrow_mut().1 = Some((clock.clone(), 40_000));
    clock.advance(1_000_000);
    let t1 = hw.now();
    hw.read(t1 + 700_000, &mut m, &mut st).unwrap();
    assert!(m.drives.at(Actuator::S1).fresh);
    let rtt = st.rtt_max_ns();
    assert!(
        (40_000..=700_000).contains(&rtt) && rtt % 40_000 == 0,
        "{rtt}"
    );
}
