//! The simulated standard devices of a standard deployment over a [`Plant`]: CiA 408 valves,
//! CiA 406 position sensors and CiA 401 I/O modules, each a generic CiA 301 slave
//! ([`shaketable_canbus::standard::slave`]) on the object dictionary of its EDS, with the
//! device profile's behaviour as its application. As [`crate::nodes::SimNodes`] does for the
//! project's own drives: at every SYNC the plant is stepped under what the valves execute,
//! then its measurements are written, as counts, into the objects the plan names (position
//! 0x6004, analogue inputs 0x6401:n, spool actual 0x6301:01, the power unit's inputs 0x6000:01)
//! and the slaves build their TPDOs from whatever mapping the master gave them: nothing here
//! relies on the plan's PDO layouts.
//!
//! - valve (CiA 408): the device state machine of [`cia::ValveState::next`] on the control
//!   word 0x6040 (written by SDO or RPDO), the status word 0x6041 as flags (bit 4 local, 10
//!   limit touched, 11 control deviation); the spool follows 0x6300:01 only in ACTIVE and
//!   only with device mode 0x6042 = 1, the hold set-point 0x6314:01 in HOLD and the fault
//!   holding states, its fail-safe centre otherwise; spool actual 0x6301:01 is the spool's
//!   first-order response; a fault (injected, or the master's heartbeat lost, 0x1016) sends
//!   EMCY and enters FAULT_REACTION (from ACTIVE, then FAULT_HOLD after
//!   [`REACTION_SYNCS`]), FAULT_HOLD (from HOLD) or FAULT_DISABLED; the R edge with the cause
//!   gone resets to DISABLED with an EMCY error reset;
//! - position sensor (CiA 406): the cylinder length through the plan's scale/offset;
//! - I/O module (CiA 401): digital inputs from the power unit (E-stop chain, HPU ready,
//!   pressure ok, HPU fault), digital outputs to the power unit, chamber pressures on the
//!   analogue inputs through the plan's scale/offset.
//!
//! Fault injection ([`StdFault`]): a valve fault mid-run (EMCY + fault state), a node's
//! heartbeat silence, a node silent altogether, a node's TPDOs dropped, a valve stuck in
//! local mode (0x6042 writes ignored), a wrong vendor id, the E-stop chain open, an HPU fault.
//!
//! Not part of the controller's cycle; allocates only while building.

use shaketable_canbus::clock::Nanos;
use shaketable_canbus::codec::NmtState;
use shaketable_canbus::device::FrameBuf;
use shaketable_canbus::frame::CanFrame;
use shaketable_canbus::profile::{IoInputs, IoOutputs};
use shaketable_canbus::standard::cia::{
    self, ControlWord, Obj, StatusFlags, StatusWord, ValveState,
};
use shaketable_canbus::standard::plan::{Signal, StdPlan, StdProfile};
use shaketable_canbus::standard::slave::{self, App, Od, Slave, SlaveError};
use shaketable_canbus::transport::mem::Peers;
use shaketable_canbus::transport::{Transport, TransportError, TransportErrorKind};
use shaketable_canbus::Actuator;
use shaketable_kinematics::PerActuator;
use shaketable_motion::io::{ActuatorCommand, CommandMode, Commands, Measurements, Plant};

/// SYNCs a valve's own fault reaction lasts (FAULT_REACTION → FAULT_HOLD).
pub const REACTION_SYNCS: u32 = 5;
/// Time constant of the simulated spool's response, s.
const SPOOL_TAU_S: f64 = 0.002;
/// Device mode of a valve in local mode (manufacturer-specific, CiA 408 allows negatives).
pub const DEVICE_MODE_LOCAL: i8 = -1;
/// Vendor id a node with [`StdFault::WrongVendor`] reports.
pub const WRONG_VENDOR_ID: u32 = 0x0BAD_0BAD;
/// EMCY error code of an injected valve fault (device hardware).
pub const EMCY_VALVE_FAULT: u16 = 0x5000;

/// A fault of the simulated standard devices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StdFault {
    /// The actuator's valve detects an internal fault: EMCY, FAULT_REACTION / FAULT_HOLD /
    /// FAULT_DISABLED by the state it was in; the cause stays (a reset is refused).
    ValveFault(Actuator),
    /// As [`StdFault::ValveFault`], but the cause clears after one SYNC (a reset succeeds).
    ValveGlitch(Actuator),
    /// The node (index into the plan's nodes) stops sending heartbeats (its PDOs go on).
    HeartbeatSilence(usize),
    /// The node sends nothing at all (lost power or its transceiver).
    Silent(usize),
    /// The node's TPDOs are lost.
    DropTpdo(usize),
    /// The actuator's valve stays in local mode: writes of 0x6042 are acknowledged and
    /// ignored (a valve shipped so and set by its front panel).
    LocalMode(Actuator),
    /// The node reports another vendor id (0x1018:01 = [`WRONG_VENDOR_ID`]).
    WrongVendor(usize),
    /// The hardware E-stop chain opens (I/O input bit 0 drops).
    EstopOpen,
    /// The power unit reports a fault (I/O input bit 3).
    PowerUnitFault,
}

impl StdFault {
    /// Parses `name[:node]` as the drive simulator's `--fault` switch takes it with
    /// `--profile cia408`: `valve-fault:S1`, `valve-glitch:S1`, `heartbeat-loss:<node>`,
    /// `silent:<node>`, `drop:<node>`, `local:S1`, `vendor:<node>`, `estop`, `hpu-fault`,
    /// where `<node>` is a node's name in the deployment or an actuator (its valve).
    pub fn parse(s: &str, plan: &StdPlan) -> Result<StdFault, StdFaultError> {
        let (name, arg) = match s.split_once(':') {
            Some((n, a)) => (n, Some(a)),
            None => (s, None),
        };
        let fail = |problem: StdFaultProblem| StdFaultError {
            spec: s.to_string(),
            problem,
        };
        let actuator = |a: Option<&str>| -> Result<Actuator, StdFaultError> {
            let a = a.ok_or_else(|| fail(StdFaultProblem::NeedsActuator))?;
            Actuator::from_name(a).ok_or_else(|| fail(StdFaultProblem::NotAnActuator(a.into())))
        };
        let node = |a: Option<&str>| -> Result<usize, StdFaultError> {
            let a = a.ok_or_else(|| fail(StdFaultProblem::NeedsNode))?;
            if let Some(i) = plan.nodes.iter().position(|n| n.name == a) {
                return Ok(i);
            }
            Actuator::from_name(a)
                .and_then(|x| plan.actuators.get(x.index()))
                .map(|x| x.valve)
                .ok_or_else(|| {
                    fail(StdFaultProblem::NoNode {
                        name: a.into(),
                        nodes: plan.nodes.iter().map(|n| n.name.clone()).collect(),
                    })
                })
        };
        Ok(match name {
            "valve-fault" | "emcy" => StdFault::ValveFault(actuator(arg)?),
            "valve-glitch" => StdFault::ValveGlitch(actuator(arg)?),
            "heartbeat-loss" => StdFault::HeartbeatSilence(node(arg)?),
            "silent" => StdFault::Silent(node(arg)?),
            "drop" => StdFault::DropTpdo(node(arg)?),
            "local" => StdFault::LocalMode(actuator(arg)?),
            "vendor" => StdFault::WrongVendor(node(arg)?),
            "estop" => StdFault::EstopOpen,
            "hpu-fault" => StdFault::PowerUnitFault,
            _ => return Err(fail(StdFaultProblem::Unknown)),
        })
    }
}

/// Why a `--fault` switch of the standard devices does not parse.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StdFaultError {
    /// The switch's value, as given.
    pub spec: String,
    /// What is wrong with it.
    pub problem: StdFaultProblem,
}

/// What is wrong with a standard-device fault switch.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StdFaultProblem {
    /// The fault takes an actuator and none was given.
    NeedsActuator,
    /// The name given is not S1…T3.
    NotAnActuator(String),
    /// The fault takes a node and none was given.
    NeedsNode,
    /// No node of that name in the deployment.
    NoNode {
        /// The name given.
        name: String,
        /// The deployment's node names.
        nodes: Vec<String>,
    },
    /// Not a fault the standard devices know.
    Unknown,
}

impl core::fmt::Display for StdFaultError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let s = &self.spec;
        match &self.problem {
            StdFaultProblem::NeedsActuator => write!(f, "fault `{s}`: needs an actuator (S1…T3)"),
            StdFaultProblem::NotAnActuator(a) => write!(f, "fault `{s}`: `{a}` is not S1…T3"),
            StdFaultProblem::NeedsNode => write!(f, "fault `{s}`: needs a node name"),
            StdFaultProblem::NoNode { name, nodes } => write!(
                f,
                "fault `{s}`: no node `{name}` (nodes: {}; or S1…T3)",
                nodes.join(", ")
            ),
            StdFaultProblem::Unknown => write!(
                f,
                "fault `{s}`: unknown (valve-fault, valve-glitch, heartbeat-loss, silent, \
                 drop, local, vendor, estop, hpu-fault)"
            ),
        }
    }
}

impl std::error::Error for StdFaultError {}

/// A scheduled fault.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StdFaultAt {
    /// Bus time it starts, s (identity and local-mode faults act from power-on whatever it
    /// says).
    pub at: f64,
    /// What.
    pub kind: StdFault,
}

/// The CiA 408 behaviour of a simulated valve.
#[derive(Debug, Clone)]
struct Valve {
    state: ValveState,
    prev_cw: ControlWord,
    /// An injected fault cause is present.
    fault: bool,
    /// The master's heartbeat is lost (the slave's consumer says so).
    hb_lost: bool,
    /// Stuck in local mode.
    local: bool,
    reaction_left: u32,
    /// Spool actual, fraction of full opening.
    spool: f64,
    limited: bool,
}

impl Valve {
    fn new() -> Valve {
        Valve {
            state: ValveState::Init,
            prev_cw: ControlWord(0),
            fault: false,
            hb_lost: false,
            local: false,
            reaction_left: 0,
            spool: 0.0,
            limited: false,
        }
    }

    fn bus_mode(od: &Od) -> bool {
        od.get_i64(cia::DEVICE_MODE) == Some(i64::from(cia::DEVICE_MODE_BUS))
    }

    /// The spool position the valve drives to now, fraction (−1..1).
    fn target(&mut self, od: &Od) -> f64 {
        let fs = f64::from(cia::SPOOL_FULL_SCALE);
        let hold = || od.get_i64(cia::SPOOL_HOLD_SET_POINT).unwrap_or(0) as f64 / fs;
        match self.state {
            ValveState::Active => {
                if !Self::bus_mode(od) {
                    return 0.0;
                }
                let raw = od.get_i64(cia::SPOOL_SET_POINT).unwrap_or(0) as f64;
                self.limited = raw.abs() > fs;
                raw.clamp(-fs, fs) / fs
            }
            ValveState::Hold | ValveState::FaultHold | ValveState::FaultReaction => {
                hold().clamp(-1.0, 1.0)
            }
            _ => 0.0,
        }
    }

    /// One evaluation of the state machine on the current control word and causes.
    fn step(&mut self, od: &mut Od) {
        let cw = ControlWord(od.get(cia::CONTROL_WORD).unwrap_or(0) as u16);
        let cause = self.fault || self.hb_lost;
        let before = self.state;
        let next = match before {
            ValveState::NotReady => ValveState::Init,
            ValveState::FaultReaction => before,
            s => s.next(cw, self.prev_cw, cause),
        };
        if next.is_fault() && !before.is_fault() {
            let code = if self.fault {
                EMCY_VALVE_FAULT
            } else {
                slave::emcy_code::HEARTBEAT
            };
            od.raise_emcy(code, [0, 0, 0, 0, next.flags() as u8]);
            self.reaction_left = REACTION_SYNCS;
        } else if before.is_fault() && !next.is_fault() {
            od.raise_emcy(slave::emcy_code::RESET, [0; 5]);
        }
        self.state = next;
        self.prev_cw = cw;
        self.publish(od);
    }

    fn publish(&mut self, od: &mut Od) {
        let mut flags = 0;
        if !Self::bus_mode(od) {
            flags |= StatusFlags::LOCAL;
        }
        let target = self.target(od);
        if self.limited {
            flags |= StatusFlags::LIMIT_TOUCHED;
        }
        if self.state == ValveState::Active && (self.spool - target).abs() > 0.25 {
            flags |= StatusFlags::CONTROL_DEVIATION;
        }
        od.set(
            cia::STATUS_WORD,
            u64::from(StatusWord::encode(self.state, StatusFlags(flags))),
        );
        let actual = (self.spool * f64::from(cia::SPOOL_FULL_SCALE)).round() as i64;
        od.set_i64(cia::SPOOL_ACTUAL, actual);
    }

    /// A SYNC: the fault reaction's own timing.
    fn on_sync(&mut self, od: &mut Od) {
        if self.state == ValveState::FaultReaction {
            self.reaction_left = self.reaction_left.saturating_sub(1);
            if self.reaction_left == 0 {
                self.state = self.state.reaction_done();
            }
        }
        self.step(od);
    }

    /// The spool moves towards its target for `dt` seconds.
    fn advance(&mut self, od: &Od, dt: f64) {
        let target = self.target(od);
        let a = if dt > 0.0 {
            1.0 - (-dt / SPOOL_TAU_S).exp()
        } else {
            0.0
        };
        self.spool += a * (target - self.spool);
    }
}

/// What a node's application is.
#[derive(Debug, Clone)]
enum Kind {
    Valve(Box<Valve>),
    Plain,
}

/// A node's application: its profile's behaviour and its identity.
#[derive(Debug, Clone)]
struct NodeApp {
    kind: Kind,
    serial: u32,
    vendor: Option<u32>,
}

impl NodeApp {
    fn identity(&self, od: &mut Od) {
        od.set(cia::SERIAL, u64::from(self.serial));
        if let Some(v) = self.vendor {
            od.set(cia::VENDOR_ID, u64::from(v));
        }
        if let Kind::Valve(v) = &self.kind {
            if v.local {
                od.set_i64(cia::DEVICE_MODE, i64::from(DEVICE_MODE_LOCAL));
            }
        }
    }
}

impl App for NodeApp {
    fn check_write(&mut self, _od: &Od, obj: Obj, _raw: u64) -> Result<(), u32> {
        if let Kind::Valve(v) = &self.kind {
            // CiA 408: the control structure changes only outside HOLD and ACTIVE.
            let running = matches!(v.state, ValveState::Hold | ValveState::Active);
            if obj == cia::CONTROL_MODE && running {
                return Err(slave::abort::STATE);
            }
        }
        Ok(())
    }

    fn written(&mut self, od: &mut Od, obj: Obj) {
        if let Kind::Valve(v) = &mut self.kind {
            if obj == cia::DEVICE_MODE && v.local {
                od.set_i64(cia::DEVICE_MODE, i64::from(DEVICE_MODE_LOCAL));
            }
            if obj == cia::CONTROL_WORD {
                v.step(od);
            }
        }
    }

    fn on_sync(&mut self, od: &mut Od, _now: Nanos) {
        if let Kind::Valve(v) = &mut self.kind {
            v.on_sync(od);
        }
    }

    fn reset(&mut self, od: &mut Od) {
        if let Kind::Valve(v) = &mut self.kind {
            let local = v.local;
            let fault = v.fault;
            **v = Valve::new();
            v.local = local;
            v.fault = fault;
            v.publish(od);
        }
        self.identity(od);
    }
}

struct Node {
    plan: usize,
    bus: usize,
    slave: Slave,
    app: NodeApp,
    actuator: Option<usize>,
}

/// The simulated standard nodes of every bus, coupled to a plant.
pub struct StdNodes<P: Plant, T: Transport> {
    transports: Vec<T>,
    nodes: Vec<Node>,
    plant: P,
    plan: StdPlan,
    meas: Measurements,
    faults: Vec<StdFaultAt>,
    /// Glitches already cleared (by index into `faults`).
    cleared: Vec<bool>,
    sync_cob: u16,
    half_period: Nanos,
    last_sync: Option<Nanos>,
    last_step: Option<Nanos>,
    /// Plant steps taken.
    pub steps: u64,
    error: Option<TransportError>,
}

impl<P: Plant, T: Transport> StdNodes<P, T> {
    /// The nodes of `plan` (each on the object dictionary of its EDS) on `transports` (one per
    /// bus, in the plan's order), over `plant`.
    pub fn new(plan: &StdPlan, transports: Vec<T>, mut plant: P) -> Result<Self, SlaveError> {
        let mut nodes = Vec::with_capacity(plan.nodes.len());
        for (i, n) in plan.nodes.iter().enumerate() {
            let slave = Slave::new(&n.eds, n.node_id)?;
            let actuator = plan.actuators.iter().position(|a| a.valve == i);
            let kind = match n.profile {
                StdProfile::Cia408 => Kind::Valve(Box::new(Valve::new())),
                _ => Kind::Plain,
            };
            nodes.push(Node {
                plan: i,
                bus: n.bus,
                slave,
                app: NodeApp {
                    kind,
                    serial: 1000 + i as u32,
                    vendor: None,
                },
                actuator,
            });
        }
        let mut meas = Measurements::zero();
        plant.measure(&mut meas);
        let rate = if plan.rate_hz > 0.0 {
            plan.rate_hz
        } else {
            1000.0
        };
        Ok(StdNodes {
            transports,
            nodes,
            plant,
            plan: plan.clone(),
            meas,
            faults: Vec::new(),
            cleared: Vec::new(),
            sync_cob: plan.sync_cob_id,
            half_period: (0.5e9 / rate) as Nanos,
            last_sync: None,
            last_step: None,
            steps: 0,
            error: None,
        })
    }

    /// Schedules faults (identity and local-mode faults act from power-on).
    pub fn with_faults(mut self, faults: &[StdFaultAt]) -> Self {
        self.faults.extend_from_slice(faults);
        self.cleared.resize(self.faults.len(), false);
        for f in faults {
            match f.kind {
                StdFault::WrongVendor(n) => {
                    if let Some(node) = self.nodes.iter_mut().find(|x| x.plan == n) {
                        node.app.vendor = Some(WRONG_VENDOR_ID);
                    }
                }
                StdFault::LocalMode(a) => {
                    for node in &mut self.nodes {
                        if node.actuator == Some(a.index()) {
                            if let Kind::Valve(v) = &mut node.app.kind {
                                v.local = true;
                            }
                        }
                    }
                }
                _ => {}
            }
        }
        self
    }

    /// The faults scheduled.
    pub fn faults(&self) -> &[StdFaultAt] {
        &self.faults
    }

    /// The plant.
    pub fn plant(&self) -> &P {
        &self.plant
    }

    /// The first transport error met while serving as [`Peers`], if any.
    pub fn error(&self) -> Option<TransportError> {
        self.error
    }

    /// Keeps the first transport error met while run from outside.
    pub fn note_error(&mut self, e: TransportError) {
        self.error.get_or_insert(e);
    }

    /// The NMT state of plan node `n` as the node has it.
    pub fn nmt_state(&self, n: usize) -> Option<NmtState> {
        self.nodes
            .iter()
            .find(|x| x.plan == n)
            .map(|x| x.slave.nmt())
    }

    /// The CiA 408 state of an actuator's valve as the valve has it.
    pub fn valve_state(&self, a: Actuator) -> Option<ValveState> {
        self.nodes.iter().find_map(|x| match &x.app.kind {
            Kind::Valve(v) if x.actuator == Some(a.index()) => Some(v.state),
            _ => None,
        })
    }

    /// A value of plan node `n`'s object dictionary (tests).
    pub fn od_value(&self, n: usize, obj: Obj) -> Option<i64> {
        self.nodes
            .iter()
            .find(|x| x.plan == n)
            .and_then(|x| x.slave.od().get_i64(obj))
    }

    /// Powers every node up: boot-up messages, values from the EDS defaults, identity.
    pub fn boot(&mut self) -> Result<(), TransportError> {
        for i in 0..self.nodes.len() {
            let Some(node) = self.nodes.get_mut(i) else {
                continue;
            };
            let Some(t) = self.transports.get_mut(node.bus) else {
                continue;
            };
            let now = t.now();
            let out = node.slave.boot(now);
            node.app.reset(node.slave.od_mut());
            let silent = node_silent(&self.faults, node.plan, now);
            send_out(t, &out, node, &self.faults, now, silent)?;
        }
        self.publish();
        Ok(())
    }

    fn active(&self, now: Nanos, f: impl Fn(&StdFault) -> bool) -> bool {
        let t = now as f64 * 1e-9;
        self.faults.iter().any(|x| x.at <= t && f(&x.kind))
    }

    /// The commands the valves execute now (spool mode).
    fn commands(&self) -> Commands {
        let mut cmd = Commands {
            mode: CommandMode::Spool,
            actuators: PerActuator([ActuatorCommand::hold(0.0); 6]),
        };
        for (i, slot) in cmd.actuators.0.iter_mut().enumerate() {
            let len = self.meas.drives.get(i).map_or(0.0, |d| d.length);
            *slot = ActuatorCommand::hold(len);
        }
        for node in &self.nodes {
            let (Some(a), Kind::Valve(v)) = (node.actuator, &node.app.kind) else {
                continue;
            };
            if let Some(slot) = cmd.actuators.0.get_mut(a) {
                slot.spool = v.spool;
            }
        }
        cmd
    }

    /// Steps the plant from where it was to bus time `to`, one loop period at a time; the
    /// valves' spools respond on the way.
    fn advance_plant(&mut self, to: Nanos) {
        let Some(mut t) = self.last_step else {
            self.last_step = Some(to);
            return;
        };
        let nominal = (2 * self.half_period).max(1);
        let mut left = (60_000_000_000 / nominal).max(1);
        while to > t && left > 0 {
            let next = if to - t > nominal + nominal / 2 {
                t + nominal
            } else {
                to
            };
            let dt = ((next - t) as f64 * 1e-9).min(0.05);
            for node in &mut self.nodes {
                if let Kind::Valve(v) = &mut node.app.kind {
                    v.advance(node.slave.od(), dt);
                }
            }
            // The power unit follows the I/O module's outputs.
            let io = self.plan.io.outputs;
            if let Some(o) = self
                .nodes
                .iter()
                .find(|n| n.plan == io.node)
                .and_then(|n| n.slave.od().get(Obj::new(io.index, io.sub)))
            {
                let o = o as u8;
                let pump =
                    o & (IoOutputs::LOW_PRESSURE_STAGE | IoOutputs::HIGH_PRESSURE_STAGE) != 0;
                self.plant
                    .power_unit(pump, o & IoOutputs::DUMP_VALVE_CLOSED != 0);
            }
            let cmd = self.commands();
            self.plant.step(&cmd, dt);
            self.steps += 1;
            t = next;
            left -= 1;
        }
        self.last_step = Some(to);
        self.plant.measure(&mut self.meas);
    }

    fn put(&mut self, s: Signal, si: f64) {
        let Some(node) = self.nodes.iter_mut().find(|n| n.plan == s.node) else {
            return;
        };
        let mut b = [0u8; 8];
        if s.ty.encode(s.to_counts(si), &mut b) {
            node.slave
                .od_mut()
                .set(Obj::new(s.index, s.sub), u64::from_le_bytes(b));
        }
    }

    /// Writes the current measurements into the objects the plan names.
    fn publish(&mut self) {
        let now = self.transports.first().map_or(0, |t| t.now());
        for (i, a) in self.plan.actuators.clone().iter().enumerate() {
            let Some(d) = self.meas.drives.get(i).copied() else {
                continue;
            };
            self.put(a.position, d.length);
            self.put(a.pressure_a, d.pressure_a);
            self.put(a.pressure_b, d.pressure_b);
            // The valve's own 0x6381:01: p_A − p_B in counts of 10 kPa.
            let dp = ((d.pressure_a - d.pressure_b) / 1.0e4).round();
            if let Some(node) = self.nodes.iter_mut().find(|n| n.plan == a.valve) {
                node.slave
                    .od_mut()
                    .set_i64(cia::PRESSURE_ACTUAL, dp.clamp(-32768.0, 32767.0) as i64);
                if let Kind::Valve(v) = &mut node.app.kind {
                    v.publish(node.slave.od_mut());
                }
            }
            if let Some(sa) = a.spool_actual {
                if sa.index != cia::SPOOL_ACTUAL.index || sa.sub != cia::SPOOL_ACTUAL.sub {
                    let spool = self
                        .nodes
                        .iter()
                        .find(|n| n.plan == a.valve)
                        .and_then(|n| match &n.app.kind {
                            Kind::Valve(v) => Some(v.spool),
                            Kind::Plain => None,
                        })
                        .unwrap_or(0.0);
                    self.put(sa, spool);
                }
            }
        }
        // The power unit's inputs, as the sensor/I/O node of the own profile has them.
        let io = self.plan.io;
        let outputs = self
            .nodes
            .iter()
            .find(|n| n.plan == io.outputs.node)
            .and_then(|n| n.slave.od().get(Obj::new(io.outputs.index, io.outputs.sub)))
            .unwrap_or(0) as u8;
        let pressure = outputs & (IoOutputs::LOW_PRESSURE_STAGE | IoOutputs::HIGH_PRESSURE_STAGE)
            != 0
            && outputs & IoOutputs::DUMP_VALVE_CLOSED != 0;
        let mut inputs = IoInputs::ESTOP_CHAIN_CLOSED | IoInputs::HPU_READY;
        if pressure {
            inputs |= IoInputs::HPU_PRESSURE_OK;
        }
        if self.active(now, |k| *k == StdFault::EstopOpen) {
            inputs &= !IoInputs::ESTOP_CHAIN_CLOSED;
        }
        if self.active(now, |k| *k == StdFault::PowerUnitFault) {
            inputs |= IoInputs::HPU_FAULT;
        }
        if let Some(node) = self.nodes.iter_mut().find(|n| n.plan == io.inputs.node) {
            node.slave
                .od_mut()
                .set(Obj::new(io.inputs.index, io.inputs.sub), u64::from(inputs));
        }
    }

    /// Valve faults due at `now` become causes; glitches clear after one SYNC.
    fn valve_faults(&mut self, now: Nanos) {
        let t = now as f64 * 1e-9;
        for node in &mut self.nodes {
            let (Some(a), Kind::Valve(v)) = (node.actuator, &mut node.app.kind) else {
                continue;
            };
            let mut cause = false;
            for (f, cleared) in self.faults.iter().zip(self.cleared.iter_mut()) {
                if f.at > t {
                    continue;
                }
                match f.kind {
                    StdFault::ValveFault(x) if x.index() == a => cause = true,
                    StdFault::ValveGlitch(x) if x.index() == a && !*cleared => {
                        // Present for the SYNC it is seen at, gone by the next.
                        if v.fault {
                            *cleared = true;
                        } else {
                            cause = true;
                        }
                    }
                    _ => {}
                }
            }
            v.fault = cause;
        }
    }

    /// At a SYNC: step the plant under what the valves execute, write the new measurements.
    fn on_sync(&mut self, at: Nanos) {
        if let Some(last) = self.last_sync {
            if at < last + self.half_period {
                return;
            }
            self.advance_plant(at);
        } else {
            self.last_step = Some(at);
        }
        self.last_sync = Some(at);
        self.valve_faults(at);
        self.publish();
    }

    /// Serves every bus once: answers what arrived, runs the slaves' timers.
    #[allow(clippy::while_let_loop)]
    pub fn pump(&mut self) -> Result<(), TransportError> {
        for bi in 0..self.transports.len() {
            loop {
                let Some(t) = self.transports.get_mut(bi) else {
                    break;
                };
                let Some(r) = t.try_recv()? else {
                    break;
                };
                if r.frame.cob_id() == self.sync_cob {
                    self.on_sync(r.at);
                }
                let Some(t) = self.transports.get_mut(bi) else {
                    break;
                };
                for node in self.nodes.iter_mut().filter(|n| n.bus == bi) {
                    if let Kind::Valve(v) = &mut node.app.kind {
                        v.hb_lost = node.slave.heartbeat_lost();
                    }
                    let out = node.slave.handle(r.at, &r.frame, &mut node.app);
                    let silent = node_silent(&self.faults, node.plan, r.at);
                    send_out(t, &out, node, &self.faults, r.at, silent)?;
                }
            }
        }
        for bi in 0..self.transports.len() {
            let Some(t) = self.transports.get_mut(bi) else {
                continue;
            };
            let now = t.now();
            for node in self.nodes.iter_mut().filter(|n| n.bus == bi) {
                let mut out = node.slave.tick(now, &mut node.app);
                if let Kind::Valve(v) = &mut node.app.kind {
                    let lost = node.slave.heartbeat_lost();
                    if lost != v.hb_lost {
                        v.hb_lost = lost;
                        v.step(node.slave.od_mut());
                        for f in node.slave.tick(now, &mut slave::NoApp).as_slice() {
                            out.push(*f);
                        }
                    }
                }
                let silent = node_silent(&self.faults, node.plan, now);
                send_out(t, &out, node, &self.faults, now, silent)?;
            }
        }
        // No SYNC for a while (the host stalled): the valves and the plant go on.
        let now = self.transports.first().map(|t| t.now());
        if let (Some(now), Some(last)) = (now, self.last_step) {
            if now > last + 4 * self.half_period {
                self.advance_plant(now);
                self.publish();
            }
        }
        Ok(())
    }

    /// Waits for the next frame on any bus until `deadline` (the drive simulator's idle wait).
    pub fn wait(&self, deadline: Nanos) -> Result<bool, TransportError> {
        T::wait_any(self.transports.iter(), deadline)
    }
}

fn node_silent(faults: &[StdFaultAt], plan: usize, now: Nanos) -> bool {
    let t = now as f64 * 1e-9;
    faults
        .iter()
        .any(|f| f.at <= t && f.kind == StdFault::Silent(plan))
}

fn send_out<T: Transport>(
    t: &mut T,
    out: &FrameBuf,
    node: &Node,
    faults: &[StdFaultAt],
    now: Nanos,
    silent: bool,
) -> Result<(), TransportError> {
    if silent {
        return Ok(());
    }
    let ts = now as f64 * 1e-9;
    let hb_silent = faults
        .iter()
        .any(|f| f.at <= ts && f.kind == StdFault::HeartbeatSilence(node.plan));
    let drop_tpdo = faults
        .iter()
        .any(|f| f.at <= ts && f.kind == StdFault::DropTpdo(node.plan));
    let id = u16::from(node.slave.node_id());
    for f in out.as_slice() {
        let cob = f.cob_id();
        if hb_silent && cob == 0x700 + id {
            continue;
        }
        if drop_tpdo && (0x180..0x580).contains(&cob) {
            continue;
        }
        send(t, f)?;
    }
    Ok(())
}

fn send<T: Transport>(t: &mut T, f: &CanFrame) -> Result<(), TransportError> {
    match t.send(f) {
        Err(e) if e.kind == TransportErrorKind::TxQueueFull => Ok(()),
        r => r,
    }
}

/// The nodes answer from the master's transport in a single-threaded simulation.
impl<P: Plant, T: Transport> Peers for StdNodes<P, T> {
    fn run(&mut self) {
        if let Err(e) = self.pump() {
            self.error.get_or_insert(e);
        }
    }
}
