//! The six valve drives and the sensor/I/O node, emulated (the canbus crate's device side)
//! on top of a [`Plant`]: at every SYNC the plant is stepped under the commands the drives
//! had latched, then its measurements are encoded (calibration inverted) into the drives'
//! and the sensor's TPDOs. Used by `shaketable simulate` on the in-memory bus and by
//! `shaketable-drive-sim` on SocketCAN, with the same fault-injection switches.
//!
//! Not part of the controller's cycle; it allocates only while building and for delayed
//! frames (fault injection).

use shaketable_canbus::clock::Nanos;
use shaketable_canbus::config::NetworkPlan;
use shaketable_canbus::device::{Device, ExternalFeedback, ExternalSensor};
use shaketable_canbus::frame::CanFrame;
use shaketable_canbus::profile::{
    DriveState, FaultBits, IoInputs, IoOutputs, Setpoint as CanSetpoint, ACCEL_MPS2_PER_COUNT,
    ANGULAR_ACCEL_LIMIT, ANGULAR_ACCEL_RADPS2_PER_COUNT, ARRAY_ACCEL_LIMIT, FORCE_N_PER_COUNT,
    POSITION_M_PER_COUNT, PRESSURE_PA_PER_COUNT, ROTATION_RAD_PER_COUNT, SPECIMEN_ACCEL_LIMIT,
    SPOOL_FULL_SCALE, TRANSLATION_M_PER_COUNT,
};
use shaketable_canbus::transport::mem::Peers;
use shaketable_canbus::transport::{Transport, TransportError};
use shaketable_canbus::NodeRole;

use shaketable_motion::io::{ActuatorCommand, CommandMode, Commands, Measurements, Plant};
use shaketable_runtime::deployment::Calib;

use crate::error::{FaultSpecError, FaultSpecProblem};

/// Which node a fault applies to: 0–5 drives S1–T3, 6 the sensor/I/O node.
pub type Node = u8;

/// A fault switched on at `at` seconds of bus time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultKind {
    /// The node's TPDOs stop (feedback missing).
    DropFeedback(Node),
    /// The node's TPDOs arrive this many seconds late.
    DelayFeedback(Node, f64),
    /// The node's TPDOs repeat their sequence number (stale).
    StaleSequence(Node),
    /// The drive enters fault reaction and sends EMCY (fault bits: position sensor); it
    /// clears when reset.
    Emcy(Node),
    /// The node's heartbeat stops (its PDOs go on).
    HeartbeatLoss(Node),
    /// The drive is in fault and stays there (reset refused).
    StuckDrive(Node),
    /// The hardware E-stop chain opens.
    EstopOpen,
    /// The power unit reports a fault.
    PowerUnitFault,
    /// The platform sensor reads NaN (sent as an out-of-range value: CAN's fixed-point
    /// fields cannot carry NaN).
    SensorNaN,
    /// The platform sensor reads an offset of this many metres in x (disagrees with FK).
    SensorOffset(f64),
    /// The plant changes: every servo valve's flow gain times this factor (e.g. 0.7 for
    /// −30 %), once, from the fault's time on.
    ValveGain(f64),
    /// The drive's length transducer freezes at its reading at the fault's time (its TPDOs
    /// go on, sequence counter advancing).
    FrozenLength(Node),
    /// The drive's length transducer drifts at this rate, m/s, from the fault's time on.
    LengthDrift(Node, f64),
    /// One chamber pressure transducer of the drive fails and reads 0 Pa.
    PressureSensor(Node, Chamber),
    /// The power unit's pump stops delivering while its pressure switch still reports
    /// HPU_PRESSURE_OK: the supply decays as the accumulator drains (plant change, once).
    SupplyLost,
    /// The power unit's HPU_PRESSURE_OK input drops (the pressure switch opens).
    PressureOkDrop,
    /// The drive's servo valve jams with its spool at this opening (±1), whatever it is
    /// commanded (plant change, once).
    StuckOpen(Node, f64),
    // Host and bus faults (issue #14). The host's and the buses' own are applied on the
    // host's side of the in-memory bus (`SimHardware`; [`FaultKind::on_host`]), the others by
    // the nodes.
    /// The host stalls this many seconds once (its loop thread does not run; the bus time
    /// goes on).
    HostStall(f64),
    /// The node resets once: boot-up message (0x700 + id, 0x00), pre-operational, no PDOs.
    Reboot(Node),
    /// The master's CAN controller on this bus goes error-passive (an error counter at 128).
    ErrorPassive(u8),
    /// The master's CAN controllers on every bus go bus-off.
    BusesOff,
    /// The sensor/I/O node's input word freezes at its value then (the input latch stops);
    /// its sequence counter goes on.
    StuckInputs,
    /// A second node answers on this node's TPDO COB-ID at every SYNC, with a counter of its
    /// own and a position 20 mm off.
    DuplicateNode(Node),
}

pub use crate::error::MAX_STALL_S;

impl FaultKind {
    /// True for a fault of the host or of the master's CAN controllers, which the host's
    /// side applies (`SimHardware`); the nodes, and so the drive simulator, cannot.
    pub fn on_host(&self) -> bool {
        matches!(
            self,
            FaultKind::HostStall(_) | FaultKind::ErrorPassive(_) | FaultKind::BusesOff
        )
    }
}

/// A cylinder chamber, for the pressure-transducer fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Chamber {
    /// Cap side (extension chamber).
    A,
    /// Rod side.
    B,
}

/// The spool opening a `stuck-open` fault jams at when the switch names none.
const STUCK_OPEN_DEFAULT: f64 = 0.3;

impl FaultKind {
    /// Parses `name[:node[:value]]` as the drive simulator's `--fault` switch takes it, e.g.
    /// `heartbeat-loss:T2`, `delay:S1:0.004`, `estop`, `sensor-offset:0.02`. Errors give the
    /// column of the part at fault.
    pub fn parse(s: &str) -> Result<FaultKind, FaultSpecError> {
        // The parts with their 1-based columns; a missing part is "at" the end of the text.
        let mut parts = s.split(':').scan(1usize, |col, p| {
            let at = *col;
            *col += p.chars().count() + 1;
            Some((p, at))
        });
        let end = s.chars().count() + 1;
        let err = |column: usize, problem: FaultSpecProblem| FaultSpecError {
            text: s.to_string(),
            column,
            problem,
        };
        let (name, _) = parts.next().unwrap_or(("", 1));
        let node = |v: Option<(&str, usize)>| -> Result<Node, FaultSpecError> {
            let (v, at) = v.ok_or_else(|| err(end, FaultSpecProblem::NeedsNode))?;
            match v {
                "IO" | "io" => Ok(6),
                _ => shaketable_canbus::Actuator::from_name(v)
                    .map(|a| a.index() as u8)
                    .ok_or_else(|| err(at, FaultSpecProblem::UnknownNode)),
            }
        };
        let num = |v: Option<(&str, usize)>| -> Result<(f64, usize), FaultSpecError> {
            let (v, at) = v.ok_or_else(|| err(end, FaultSpecProblem::NeedsValue))?;
            v.parse::<f64>()
                .map(|x| (x, at))
                .map_err(|e| err(at, FaultSpecProblem::Number(e)))
        };
        // The transducer and valve faults are a drive's.
        let drive = |v: Option<(&str, usize)>| -> Result<Node, FaultSpecError> {
            let at = v.map_or(end, |(_, at)| at);
            match node(v)? {
                6 => Err(err(at, FaultSpecProblem::NeedsDrive)),
                n => Ok(n),
            }
        };
        Ok(match name {
            "drop" => FaultKind::DropFeedback(node(parts.next())?),
            "delay" => {
                let n = node(parts.next())?;
                FaultKind::DelayFeedback(n, num(parts.next())?.0)
            }
            "stale" => FaultKind::StaleSequence(node(parts.next())?),
            "emcy" => FaultKind::Emcy(node(parts.next())?),
            "heartbeat-loss" => FaultKind::HeartbeatLoss(node(parts.next())?),
            "stuck" => FaultKind::StuckDrive(node(parts.next())?),
            "estop" => FaultKind::EstopOpen,
            "hpu-fault" => FaultKind::PowerUnitFault,
            "sensor-nan" => FaultKind::SensorNaN,
            "sensor-offset" => FaultKind::SensorOffset(num(parts.next())?.0),
            "valve-gain" => {
                let (k, at) = num(parts.next())?;
                if !(k > 0.0 && k.is_finite()) {
                    return Err(err(at, FaultSpecProblem::Factor(k)));
                }
                FaultKind::ValveGain(k)
            }
            "frozen" => FaultKind::FrozenLength(drive(parts.next())?),
            "drift" => {
                let n = drive(parts.next())?;
                let (r, at) = num(parts.next())?;
                if !r.is_finite() {
                    return Err(err(at, FaultSpecProblem::Rate(r)));
                }
                FaultKind::LengthDrift(n, r)
            }
            "pressure-sensor" => {
                let n = drive(parts.next())?;
                let (c, at) = parts
                    .next()
                    .ok_or_else(|| err(end, FaultSpecProblem::NeedsValue))?;
                let chamber = match c {
                    "a" | "A" => Chamber::A,
                    "b" | "B" => Chamber::B,
                    _ => return Err(err(at, FaultSpecProblem::UnknownChamber)),
                };
                FaultKind::PressureSensor(n, chamber)
            }
            "supply-lost" => FaultKind::SupplyLost,
            "pressure-ok-drop" => FaultKind::PressureOkDrop,
            "stuck-open" => {
                let n = drive(parts.next())?;
                let x = match parts.next() {
                    None => STUCK_OPEN_DEFAULT,
                    Some(v) => {
                        let (x, at) = num(Some(v))?;
                        if !(x.is_finite() && x.abs() <= 1.0) {
                            return Err(err(at, FaultSpecProblem::Opening(x)));
                        }
                        x
                    }
                };
                FaultKind::StuckOpen(n, x)
            }
            "stall" => {
                let (d, at) = num(parts.next())?;
                if !(d > 0.0 && d <= MAX_STALL_S) {
                    return Err(err(at, FaultSpecProblem::Stall(d)));
                }
                FaultKind::HostStall(d)
            }
            "reboot" => FaultKind::Reboot(node(parts.next())?),
            "error-passive" => {
                let (v, at) = parts
                    .next()
                    .ok_or_else(|| err(end, FaultSpecProblem::NeedsValue))?;
                FaultKind::ErrorPassive(
                    v.parse::<u8>()
                        .map_err(|_| err(at, FaultSpecProblem::UnknownBus))?,
                )
            }
            "buses-off" => FaultKind::BusesOff,
            "stuck-inputs" => FaultKind::StuckInputs,
            "duplicate" => FaultKind::DuplicateNode(node(parts.next())?),
            _ => return Err(err(1, FaultSpecProblem::UnknownFault)),
        })
    }
}

/// A scheduled fault.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultAt {
    /// Bus time it starts, s.
    pub at: f64,
    /// What.
    pub kind: FaultKind,
}

/// One bus with its transport and the emulated nodes on it.
struct SimBus<T: Transport> {
    t: T,
    nodes: Vec<(usize, Device)>,
    delayed: Vec<(Nanos, CanFrame)>,
    /// Second nodes answering on a node's COB-IDs (fault injection), with the fault's time.
    duplicates: Vec<(usize, Device, f64)>,
}

/// The emulated nodes of every bus, coupled to a plant.
pub struct SimNodes<P: Plant, T: Transport> {
    buses: Vec<SimBus<T>>,
    plant: P,
    calib: [Calib; 6],
    sensor_rot: [f64; 3],
    sensor_trans: [f64; 3],
    home_s: [f64; 6],
    mode: CommandMode,
    sync_cob: u16,
    half_period: Nanos,
    last_sync: Option<Nanos>,
    /// Bus time up to which the plant has been stepped.
    last_step: Option<Nanos>,
    plan: NetworkPlan,
    meas: Measurements,
    last_cmd: Commands,
    faults: Vec<FaultAt>,
    /// One-shot plant changes already applied (by index into `faults`).
    applied: Vec<bool>,
    /// Plant steps taken.
    pub steps: u64,
    /// The first transport error met while serving as [`Peers`] (which has no error path).
    error: Option<TransportError>,
    /// Bus time of the last SYNC served, s (the sensor faults' clock).
    now_s: f64,
    /// The readings frozen length transducers hold, S1…T3.
    frozen: [Option<f64>; 6],
}

fn node_index(role: NodeRole) -> usize {
    match role {
        NodeRole::Drive(a) => a.index(),
        NodeRole::SensorIo => 6,
    }
}

impl<P: Plant, T: Transport> SimNodes<P, T> {
    /// Nodes of `plan` on `transports` (one per bus, in order), over `plant`.
    pub fn new(
        plan: &NetworkPlan,
        transports: Vec<T>,
        mut plant: P,
        calib: [Calib; 6],
        sensor_frame: ([f64; 3], [f64; 3]),
        home: [f64; 6],
    ) -> Self {
        let buses = plan
            .buses
            .iter()
            .zip(transports)
            .map(|(b, t)| SimBus {
                t,
                nodes: b
                    .nodes
                    .iter()
                    .enumerate()
                    .map(|(i, n)| {
                        (
                            node_index(n.role),
                            Device::new(n, b.is_fd(), plan.sync_cob_id, 1000 + i as u32),
                        )
                    })
                    .collect(),
                delayed: Vec::new(),
                duplicates: Vec::new(),
            })
            .collect();
        let mut meas = Measurements::zero();
        plant.measure(&mut meas);
        let mut s = SimNodes {
            buses,
            plant,
            calib,
            sensor_rot: sensor_frame.0,
            sensor_trans: sensor_frame.1,
            home_s: shaketable_runtime::calib::platform_to_sensor(
                &home,
                &sensor_frame.0,
                &sensor_frame.1,
            ),
            mode: plan.mode,
            sync_cob: plan.sync_cob_id,
            half_period: (0.5e9 / plan.rate_hz) as Nanos,
            last_sync: None,
            last_step: None,
            plan: plan.clone(),
            meas,
            last_cmd: Commands {
                mode: plan.mode,
                actuators: shaketable_kinematics::PerActuator([ActuatorCommand::hold(0.0); 6]),
            },
            faults: Vec::new(),
            applied: Vec::new(),
            steps: 0,
            error: None,
            now_s: 0.0,
            frozen: [None; 6],
        };
        s.publish();
        s
    }

    /// Schedules faults.
    pub fn with_faults(mut self, faults: &[FaultAt]) -> Self {
        self.faults.extend_from_slice(faults);
        self.applied.resize(self.faults.len(), false);
        for f in faults {
            let FaultKind::DuplicateNode(n) = f.kind else {
                continue;
            };
            for (bp, b) in self.plan.buses.iter().zip(self.buses.iter_mut()) {
                for np in &bp.nodes {
                    if node_index(np.role) != usize::from(n) {
                        continue;
                    }
                    // The same node plan (so the same COB-IDs), another serial number and
                    // its own counters; started at once, like a node that was always there.
                    let mut d = Device::new(np, bp.is_fd(), self.plan.sync_cob_id, 9000);
                    let _ = d.boot(0);
                    let start = shaketable_canbus::codec::nmt_frame(
                        shaketable_canbus::codec::NmtCommand::Start,
                        0,
                    );
                    let _ = d.handle(0, &start);
                    b.duplicates.push((usize::from(n), d, f.at));
                }
            }
        }
        self
    }

    /// Keeps the first transport error met while run from outside (see [`Self::error`]).
    pub fn note_error(&mut self, e: TransportError) {
        self.error.get_or_insert(e);
    }

    /// The faults scheduled.
    pub fn faults(&self) -> &[FaultAt] {
        &self.faults
    }

    /// The NMT state of node `n` (0–5 the drives S1–T3, 6 the sensor/I/O node) as the node
    /// itself has it.
    pub fn nmt_state(&self, n: Node) -> Option<shaketable_canbus::codec::NmtState> {
        self.buses
            .iter()
            .flat_map(|b| b.nodes.iter())
            .find(|(i, _)| *i == usize::from(n))
            .map(|(_, d)| d.nmt())
    }

    /// The device state of drive `n` (0–5) as the drive itself has it.
    pub fn drive_state(&self, n: Node) -> Option<DriveState> {
        self.buses
            .iter()
            .flat_map(|b| b.nodes.iter())
            .find(|(i, _)| *i == usize::from(n))
            .map(|(_, d)| d.state())
    }

    /// The first transport error the nodes met while answering from the master's transport
    /// ([`Peers`]), if any.
    pub fn error(&self) -> Option<TransportError> {
        self.error
    }

    /// The plant's measurements the nodes published at the last SYNC (what this period's
    /// TPDOs carry, before the wire's scaling).
    pub fn measurements(&self) -> &Measurements {
        &self.meas
    }

    /// The plant.
    pub fn plant(&self) -> &P {
        &self.plant
    }

    /// Powers every node up (boot-up messages).
    pub fn boot(&mut self) -> Result<(), TransportError> {
        for b in &mut self.buses {
            let now = b.t.now();
            for (_, d) in &mut b.nodes {
                let out = d.boot(now);
                Device::send_all(&mut b.t, &out)?;
            }
        }
        Ok(())
    }

    fn active(&self, now: Nanos, f: impl Fn(&FaultKind) -> bool) -> bool {
        let t = now as f64 * 1e-9;
        self.faults.iter().any(|x| x.at <= t && f(&x.kind))
    }

    fn encode_len(&self, i: usize, len: f64) -> i32 {
        let Some(c) = self.calib.get(i) else {
            return i32::MAX;
        };
        let raw = (len - c.zero) / c.span / POSITION_M_PER_COUNT;
        if raw.is_finite() {
            raw.round().clamp(i32::MIN as f64, i32::MAX as f64) as i32
        } else {
            i32::MAX
        }
    }

    fn decode_command(&self, i: usize, d: &Device) -> ActuatorCommand {
        let len = self.meas.drives.get(i).map_or(0.0, |x| x.length);
        let hold = ActuatorCommand::hold(len);
        if d.state() != DriveState::Active {
            return hold;
        }
        let Some(c) = self.calib.get(i) else {
            return hold;
        };
        match d.latched_command().map(|c| c.setpoint) {
            Some(CanSetpoint::Spool(s)) => ActuatorCommand {
                spool: f64::from(s) / f64::from(SPOOL_FULL_SCALE),
                position: len,
                force: 0.0,
            },
            Some(CanSetpoint::PositionForce { position, force }) => ActuatorCommand {
                spool: 0.0,
                position: c.zero + c.span * f64::from(position) * POSITION_M_PER_COUNT,
                force: f64::from(force) * FORCE_N_PER_COUNT,
            },
            None => hold,
        }
    }

    /// The commands the drives execute now: the latched one of an active drive, else hold.
    fn commands(&self) -> Commands {
        let mut cmd = Commands {
            mode: self.mode,
            actuators: shaketable_kinematics::PerActuator([ActuatorCommand::hold(0.0); 6]),
        };
        for b in &self.buses {
            for (i, d) in &b.nodes {
                if *i < 6 {
                    if let Some(slot) = cmd.actuators.get_mut(*i) {
                        *slot = self.decode_command(*i, d);
                    }
                }
            }
        }
        cmd
    }

    /// Steps the plant from where it was to bus time `to`, one loop period at a time, with
    /// the drives' own deadlines checked at every step ([`Device::watch`]): when SYNCs stop
    /// (the host stalled, its controllers bus-off) the drives go on executing their last
    /// command until their command deadline, then hold, and the plant moves as they make it.
    fn advance_plant(&mut self, to: Nanos) {
        let Some(mut t) = self.last_step else {
            self.last_step = Some(to);
            return;
        };
        let nominal = (2 * self.half_period).max(1);
        // A bound on the catch-up's work (60 s of periods); beyond it the plant jumps.
        let mut left = (60_000_000_000 / nominal).max(1);
        while to > t && left > 0 {
            let next = if to - t > nominal + nominal / 2 {
                t + nominal
            } else {
                to
            };
            for b in &mut self.buses {
                for (i, d) in &mut b.nodes {
                    if *i < 6 {
                        let out = d.watch(next);
                        if let Err(e) = Device::send_all(&mut b.t, &out) {
                            self.error.get_or_insert(e);
                        }
                    }
                }
            }
            let cmd = self.commands();
            let now = next as f64 * 1e-9;
            for (f, done) in self.faults.iter().zip(self.applied.iter_mut()) {
                if *done || f.at > now {
                    continue;
                }
                // A plant without the change just runs on unchanged.
                match f.kind {
                    FaultKind::ValveGain(k) => {
                        let _ = self.plant.scale_valve_gain(k);
                    }
                    FaultKind::SupplyLost => {
                        let _ = self.plant.lose_supply();
                    }
                    FaultKind::StuckOpen(n, x) => {
                        let _ = self.plant.stick_valve(usize::from(n), x);
                    }
                    _ => continue,
                }
                *done = true;
            }
            // The power unit follows the I/O node's outputs (pressure stages, dump valve).
            if let Some(o) = self
                .buses
                .iter()
                .flat_map(|b| b.nodes.iter())
                .find(|(i, _)| *i == 6)
                .map(|(_, d)| d.io_outputs().0)
            {
                let pump =
                    o & (IoOutputs::LOW_PRESSURE_STAGE | IoOutputs::HIGH_PRESSURE_STAGE) != 0;
                self.plant
                    .power_unit(pump, o & IoOutputs::DUMP_VALVE_CLOSED != 0);
            }
            self.last_cmd = cmd;
            self.plant.step(&cmd, ((next - t) as f64 * 1e-9).min(0.05));
            self.steps += 1;
            t = next;
            left -= 1;
        }
        self.last_step = Some(to);
        self.plant.measure(&mut self.meas);
    }

    /// At a SYNC: step the plant under the latched commands, encode the new measurements.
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
        self.now_s = at as f64 * 1e-9;
        self.publish();
        // Faults that act on the devices.
        let nan = self.active(at, |k| *k == FaultKind::SensorNaN);
        let offset: f64 = self
            .faults
            .iter()
            .filter(|f| f.at <= at as f64 * 1e-9)
            .filter_map(|f| match f.kind {
                FaultKind::SensorOffset(x) => Some(x),
                _ => None,
            })
            .sum();
        let estop = self.active(at, |k| *k == FaultKind::EstopOpen);
        let hpu = self.active(at, |k| *k == FaultKind::PowerUnitFault);
        let ok_drop = self.active(at, |k| *k == FaultKind::PressureOkDrop);
        let t = at as f64 * 1e-9;
        let faults = self.faults.clone();
        for b in &mut self.buses {
            for (i, d) in &mut b.nodes {
                let me = *i as u8;
                for f in &faults {
                    if f.at > t {
                        continue;
                    }
                    match f.kind {
                        FaultKind::StaleSequence(n) if n == me => d.repeat_sequence(),
                        FaultKind::Emcy(n) if n == me && d.state() == DriveState::Active => {
                            d.inject_fault(FaultBits::POSITION_SENSOR);
                        }
                        FaultKind::StuckDrive(n) if n == me => {
                            d.inject_fault(FaultBits::SPOOL_FOLLOWING)
                        }
                        _ => {}
                    }
                }
                if *i == 6 {
                    let mut clear = 0;
                    let mut set = 0;
                    if estop {
                        clear |= IoInputs::ESTOP_CHAIN_CLOSED;
                    }
                    if hpu {
                        set |= IoInputs::HPU_FAULT;
                    }
                    if ok_drop {
                        clear |= IoInputs::HPU_PRESSURE_OK;
                    }
                    d.force_inputs(set, clear);
                    if nan || offset != 0.0 {
                        let mut s =
                            sensor_of(&self.meas, self.sensor_rot, self.sensor_trans, &self.home_s);
                        if nan {
                            s.pose[0] = i32::MAX;
                        } else {
                            s.pose[0] =
                                s.pose[0].saturating_add((offset / TRANSLATION_M_PER_COUNT) as i32);
                        }
                        d.set_external_sensor(Some(s));
                    }
                }
            }
        }
    }

    /// Encodes the current measurements into every device.
    fn publish(&mut self) {
        let mut fbs = [ExternalFeedback {
            position: 0,
            pressure_a: 0,
            pressure_b: 0,
        }; 6];
        let t = self.now_s;
        for (i, f) in fbs.iter_mut().enumerate() {
            let Some(mut d) = self.meas.drives.get(i).copied() else {
                continue;
            };
            // Transducer faults change what the drive reports, not the plant.
            for x in &self.faults {
                if x.at > t {
                    continue;
                }
                match x.kind {
                    FaultKind::FrozenLength(n) if usize::from(n) == i => {
                        if let Some(v) = self.frozen.get_mut(i) {
                            d.length = *v.get_or_insert(d.length);
                        }
                    }
                    FaultKind::LengthDrift(n, r) if usize::from(n) == i => {
                        d.length += r * (t - x.at);
                    }
                    FaultKind::PressureSensor(n, c) if usize::from(n) == i => match c {
                        Chamber::A => d.pressure_a = 0.0,
                        Chamber::B => d.pressure_b = 0.0,
                    },
                    _ => {}
                }
            }
            let off = self.calib.get(i).map_or([0.0; 2], |c| c.pressure_offset);
            let p = |v: f64, o: f64| {
                let c = ((v - o) / PRESSURE_PA_PER_COUNT).round();
                if c.is_finite() {
                    c.clamp(0.0, 50_000.0) as u16
                } else {
                    u16::MAX
                }
            };
            *f = ExternalFeedback {
                position: self.encode_len(i, d.length),
                pressure_a: p(d.pressure_a, off[0]),
                pressure_b: p(d.pressure_b, off[1]),
            };
        }
        let sensor = sensor_of(&self.meas, self.sensor_rot, self.sensor_trans, &self.home_s);
        for b in &mut self.buses {
            for (i, d) in &mut b.nodes {
                if let Some(f) = fbs.get(*i) {
                    d.set_external_feedback(Some(*f));
                } else {
                    d.set_external_sensor(Some(sensor));
                }
            }
        }
    }

    /// Serves every bus once: answers what arrived, runs heartbeats, sends delayed frames.
    #[allow(clippy::while_let_loop)]
    pub fn pump(&mut self) -> Result<(), TransportError> {
        self.one_shot_faults()?;
        for bi in 0..self.buses.len() {
            loop {
                let Some(b) = self.buses.get_mut(bi) else {
                    break;
                };
                let Some(r) = b.t.try_recv()? else {
                    break;
                };
                if r.frame.cob_id() == self.sync_cob {
                    self.on_sync(r.at);
                }
                let drop_of = |n: u8, faults: &[FaultAt], t: f64| {
                    faults
                        .iter()
                        .any(|f| f.at <= t && f.kind == FaultKind::DropFeedback(n))
                };
                let delay_of = |n: u8, faults: &[FaultAt], t: f64| {
                    faults.iter().find_map(|f| match f.kind {
                        FaultKind::DelayFeedback(m, d) if m == n && f.at <= t => Some(d),
                        _ => None,
                    })
                };
                let t = r.at as f64 * 1e-9;
                let faults = &self.faults;
                let Some(b) = self.buses.get_mut(bi) else {
                    break;
                };
                for (n, d, from) in &mut b.duplicates {
                    let out = d.handle(r.at, &r.frame);
                    if *from > t {
                        continue;
                    }
                    // Its own counter, and a reading 20 mm off the real one's.
                    if let Some(m) = self.meas.drives.get(*n) {
                        let c = self.calib.get(*n).copied().unwrap_or(Calib {
                            zero: 0.0,
                            span: 1.0,
                            pressure_offset: [0.0; 2],
                        });
                        let raw = (m.length + 0.02 - c.zero) / c.span / POSITION_M_PER_COUNT;
                        d.set_external_feedback(Some(ExternalFeedback {
                            position: raw.round().clamp(-1e9, 1e9) as i32,
                            pressure_a: 10_000,
                            pressure_b: 10_000,
                        }));
                    }
                    for f in out.as_slice() {
                        if (0x180..0x580).contains(&f.cob_id()) {
                            send(&mut b.t, f)?;
                        }
                    }
                }
                for (i, d) in &mut b.nodes {
                    let out = d.handle(r.at, &r.frame);
                    for f in out.as_slice() {
                        let is_pdo = (0x180..0x580).contains(&f.cob_id());
                        if is_pdo && drop_of(*i as u8, faults, t) {
                            continue;
                        }
                        if let (true, Some(dl)) = (is_pdo, delay_of(*i as u8, faults, t)) {
                            b.delayed.push((r.at + (dl * 1e9) as Nanos, *f));
                            continue;
                        }
                        send(&mut b.t, f)?;
                    }
                }
            }
        }
        for b in &mut self.buses {
            let now = b.t.now();
            let t = now as f64 * 1e-9;
            let mut k = 0;
            while k < b.delayed.len() {
                if b.delayed.get(k).is_some_and(|(at, _)| *at <= now) {
                    let (_, f) = b.delayed.remove(k);
                    send(&mut b.t, &f)?;
                } else {
                    k += 1;
                }
            }
            for (i, d) in &mut b.nodes {
                let out = d.tick(now);
                let lost = self
                    .faults
                    .iter()
                    .any(|f| f.at <= t && f.kind == FaultKind::HeartbeatLoss(*i as u8));
                for f in out.as_slice() {
                    // A lost heartbeat loses only the heartbeat (an EMCY still goes out).
                    if !(lost && (0x700..0x780).contains(&f.cob_id())) {
                        send(&mut b.t, f)?;
                    }
                }
            }
        }
        // No SYNC for two periods (the host stalled or cannot send): the drives and the
        // plant go on on their own.
        let now = self.buses.first().map(|b| b.t.now());
        if let (Some(now), Some(last)) = (now, self.last_step) {
            if now > last + 4 * self.half_period {
                self.advance_plant(now);
                self.publish();
            }
        }
        Ok(())
    }

    /// Faults that happen once at their time: a node's reset, the I/O latch freezing.
    fn one_shot_faults(&mut self) -> Result<(), TransportError> {
        for (f, done) in self.faults.iter().zip(self.applied.iter_mut()) {
            if *done || !matches!(f.kind, FaultKind::Reboot(_) | FaultKind::StuckInputs) {
                continue;
            }
            for b in &mut self.buses {
                let now = b.t.now();
                if (now as f64) * 1e-9 < f.at {
                    continue;
                }
                *done = true;
                for (i, d) in &mut b.nodes {
                    match f.kind {
                        FaultKind::Reboot(n) if usize::from(n) == *i => {
                            let out = d.boot(now);
                            Device::send_all(&mut b.t, &out)?;
                        }
                        FaultKind::StuckInputs if *i == 6 => d.freeze_inputs(true),
                        _ => {}
                    }
                }
            }
        }
        Ok(())
    }

    /// Waits for the next frame on any bus until `deadline` (drive simulator's idle wait).
    pub fn wait(&self, deadline: Nanos) -> Result<bool, TransportError> {
        T::wait_any(self.buses.iter().map(|b| &b.t), deadline)
    }
}

fn send<T: Transport>(t: &mut T, f: &CanFrame) -> Result<(), TransportError> {
    match t.send(f) {
        Err(e) if e.kind == shaketable_canbus::transport::TransportErrorKind::TxQueueFull => Ok(()),
        r => r,
    }
}

/// The sensor's reading of the plant: the platform pose moved into the sensor frame,
/// relative to the sensor's pose at home, in counts.
fn sensor_of(
    m: &Measurements,
    rot: [f64; 3],
    trans: [f64; 3],
    home_s: &[f64; 6],
) -> ExternalSensor {
    let p = &m.platform.pose;
    let pa = [p[0], p[1], p[2], p[3], p[4], p[5]];
    let rel = shaketable_runtime::calib::sub(
        &shaketable_runtime::calib::platform_to_sensor(&pa, &rot, &trans),
        home_s,
    );
    let c = |v: f64, k: f64| {
        let x = (v / k).round();
        if x.is_finite() {
            x.clamp(-2e9, 2e9) as i32
        } else {
            i32::MAX
        }
    };
    let acc = |v: f64| {
        (v / ACCEL_MPS2_PER_COUNT)
            .round()
            .clamp(-16_000.0, 16_000.0) as i16
    };
    ExternalSensor {
        pose: [
            c(rel[0], TRANSLATION_M_PER_COUNT),
            c(rel[1], TRANSLATION_M_PER_COUNT),
            c(rel[2], TRANSLATION_M_PER_COUNT),
            c(rel[3], ROTATION_RAD_PER_COUNT),
            c(rel[4], ROTATION_RAD_PER_COUNT),
            c(rel[5], ROTATION_RAD_PER_COUNT),
        ],
        accel: [
            acc(m.platform.acceleration.x),
            acc(m.platform.acceleration.y),
            acc(m.platform.acceleration.z),
        ],
        angular: {
            let w = &m.platform.angular_acceleration;
            [w.x, w.y, w.z].map(|v| {
                // The accelerometer array saturates at the frame's range.
                let lim = f64::from(ANGULAR_ACCEL_LIMIT);
                (v / ANGULAR_ACCEL_RADPS2_PER_COUNT)
                    .round()
                    .clamp(-lim, lim) as i16
            })
        },
        specimen: m.specimen.values.map(|v| {
            let lim = f64::from(SPECIMEN_ACCEL_LIMIT);
            (v / ACCEL_MPS2_PER_COUNT).round().clamp(-lim, lim) as i16
        }),
        // The control array's raw channels (TPDO3): the runtime reconstructs from them.
        array: m.array.values.map(|v| {
            let lim = f64::from(ARRAY_ACCEL_LIMIT);
            (v / ACCEL_MPS2_PER_COUNT).round().clamp(-lim, lim) as i16
        }),
    }
}

/// The nodes answer from the master's transport in a single-threaded simulation.
impl<P: Plant, T: Transport> Peers for SimNodes<P, T> {
    fn run(&mut self) {
        if let Err(e) = self.pump() {
            self.error.get_or_insert(e);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_switches_parse_and_their_errors_give_the_column() {
        assert_eq!(
            FaultKind::parse("delay:S1:0.004"),
            Ok(FaultKind::DelayFeedback(0, 0.004))
        );
        assert_eq!(
            FaultKind::parse("heartbeat-loss:IO"),
            Ok(FaultKind::HeartbeatLoss(6))
        );
        assert_eq!(FaultKind::parse("estop"), Ok(FaultKind::EstopOpen));
        let e = FaultKind::parse("delay:S9:1").unwrap_err();
        assert_eq!((e.column, &e.problem), (7, &FaultSpecProblem::UnknownNode));
        assert_eq!(
            e.to_string(),
            "fault \"delay:S9:1\", column 7: unknown node (S1…T3 or IO)"
        );
        let e = FaultKind::parse("delay:S1").unwrap_err();
        assert_eq!((e.column, e.problem), (9, FaultSpecProblem::NeedsValue));
        let e = FaultKind::parse("valve-gain:x").unwrap_err();
        assert!(
            matches!(e.problem, FaultSpecProblem::Number(_)) && e.column == 12,
            "{e}"
        );
        let e = FaultKind::parse("valve-gain:-1").unwrap_err();
        assert_eq!((e.column, e.problem), (12, FaultSpecProblem::Factor(-1.0)));
        assert_eq!(
            FaultKind::parse("frozen:S1"),
            Ok(FaultKind::FrozenLength(0))
        );
        assert_eq!(
            FaultKind::parse("drift:S2:0.001"),
            Ok(FaultKind::LengthDrift(1, 0.001))
        );
        assert_eq!(
            FaultKind::parse("pressure-sensor:T1:a"),
            Ok(FaultKind::PressureSensor(3, Chamber::A))
        );
        assert_eq!(FaultKind::parse("supply-lost"), Ok(FaultKind::SupplyLost));
        assert_eq!(
            FaultKind::parse("pressure-ok-drop"),
            Ok(FaultKind::PressureOkDrop)
        );
        assert_eq!(
            FaultKind::parse("stuck-open:S3"),
            Ok(FaultKind::StuckOpen(2, STUCK_OPEN_DEFAULT))
        );
        assert_eq!(
            FaultKind::parse("stuck-open:T2:-0.5"),
            Ok(FaultKind::StuckOpen(4, -0.5))
        );
        let e = FaultKind::parse("frozen:IO").unwrap_err();
        assert_eq!((e.column, e.problem), (8, FaultSpecProblem::NeedsDrive));
        let e = FaultKind::parse("pressure-sensor:T1:c").unwrap_err();
        assert_eq!(
            (e.column, e.problem),
            (20, FaultSpecProblem::UnknownChamber)
        );
        let e = FaultKind::parse("stuck-open:S3:2").unwrap_err();
        assert_eq!((e.column, e.problem), (15, FaultSpecProblem::Opening(2.0)));
        // The host and bus faults (issue #14).
        assert_eq!(FaultKind::parse("stall:2"), Ok(FaultKind::HostStall(2.0)));
        assert_eq!(FaultKind::parse("reboot:S2"), Ok(FaultKind::Reboot(1)));
        assert_eq!(
            FaultKind::parse("error-passive:1"),
            Ok(FaultKind::ErrorPassive(1))
        );
        assert_eq!(FaultKind::parse("buses-off"), Ok(FaultKind::BusesOff));
        assert_eq!(FaultKind::parse("stuck-inputs"), Ok(FaultKind::StuckInputs));
        assert_eq!(
            FaultKind::parse("duplicate:T3"),
            Ok(FaultKind::DuplicateNode(5))
        );
        assert!(FaultKind::HostStall(1.0).on_host() && !FaultKind::Reboot(0).on_host());
        let e = FaultKind::parse("stall:0").unwrap_err();
        assert_eq!((e.column, e.problem), (7, FaultSpecProblem::Stall(0.0)));
        let e = FaultKind::parse("stall:1e9").unwrap_err();
        assert_eq!(e.problem, FaultSpecProblem::Stall(1e9));
        let e = FaultKind::parse("error-passive:x").unwrap_err();
        assert_eq!((e.column, e.problem), (15, FaultSpecProblem::UnknownBus));
        let e = FaultKind::parse("quake").unwrap_err();
        assert_eq!((e.column, e.problem), (1, FaultSpecProblem::UnknownFault));
    }
}
