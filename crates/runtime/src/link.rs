//! The project's own drive profile behind the [`Hardware`] seam: the CANopen network of
//! `shaketable-canbus` (SYNC, TPDO feedback with sequence bytes, RPDO commands, the drives'
//! fault word), the bus each node sits on, freshness by sequence number, calibration of
//! lengths and pressures, the platform sensor's frame, and count scaling of the commands.
//!
//! Real-time contract of [`OwnProfile::read`], [`OwnProfile::write`] and
//! [`OwnProfile::poll_event`]: no allocation, no lock, no panic; `read` waits only until its
//! deadline. The module denies `unwrap`, `expect` and indexing.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use shaketable_canbus::clock::Nanos;
use shaketable_canbus::codec::NmtCommand;
use shaketable_canbus::master::{CycleReport, MasterEvent, Network};
use shaketable_canbus::profile::{
    DriveTarget, IoOutputs, Setpoint as CanSetpoint, FORCE_LIMIT, FORCE_N_PER_COUNT,
    POSITION_LIMIT, POSITION_M_PER_COUNT, SPOOL_FULL_SCALE,
};
use shaketable_canbus::sdo::SdoError;
use shaketable_canbus::transport::{BusState, Transport, TransportError};
use shaketable_canbus::{Actuator, NodeRole};
use shaketable_kinematics::Vector3;
use shaketable_kinematics::{PerActuator, Pose, Vector6};
use shaketable_motion::io::{
    ArrayFeedback, CommandMode, Commands, DriveFeedback, Measurements, PlatformFeedback,
    SpecimenFeedback,
};
use shaketable_vibration::array::{Array, MAX_ARRAY_CHANNELS};

use crate::calib;
use crate::deployment::Calib;
use crate::hardware::{
    node_index, BusFault, Commissioning, Hardware, HardwareEvent, Nmt, NodeHealth, ReadStatus,
    NODES,
};

const MS: Nanos = 1_000_000;
/// Most buses a deployment has (the cycle reports per bus are kept in a fixed array).
const MAX_BUSES: usize = 4;

/// Calibration and sensor frame, applied at decode.
#[derive(Debug, Clone, Copy)]
pub struct Decode {
    /// Per actuator.
    calib: PerActuator<Calib>,
    /// Sensor frame in platform axes (roll/pitch/yaw), rad.
    rot: [f64; 3],
    /// Sensor frame origin in platform axes, m.
    trans: [f64; 3],
    /// Pose of the sensor frame with the platform at home.
    home_s: [f64; 6],
    /// The control accelerometer array the control point is reconstructed from (the
    /// deployment's `[[accelerometer]]`, channels on the sensor node's TPDO3).
    array: Option<ControlArray>,
}

/// The control array with what its reconstruction needs besides the channels.
#[derive(Debug, Clone, Copy)]
struct ControlArray {
    array: Array,
    /// Gravity, base frame, m/s² (the sensors are DC-coupled: they read it).
    gravity: Vector3,
    /// The loop period, s: the pose rates are the backward difference of the platform
    /// sensor's poses over the SYNCs between them.
    period_s: f64,
}

impl Decode {
    /// From the calibration, the sensor frame (rotation, translation) and the home pose.
    pub fn new(calib: [Calib; 6], frame: ([f64; 3], [f64; 3]), home: &[f64; 6]) -> Decode {
        let (rot, trans) = frame;
        Decode {
            calib: PerActuator(calib),
            rot,
            trans,
            home_s: calib::platform_to_sensor(home, &rot, &trans),
            array: None,
        }
    }

    /// The same, with the control point reconstructed each cycle from the control array's
    /// raw channels (the sensor node's TPDO3) through `array` ([`Array::pose_accelerations`],
    /// the simulation's own reconstruction) under `gravity` (base frame) at `rate_hz`; the
    /// node's six accelerations (TPDO1, TPDO2) are then not the control point's.
    pub fn with_array(mut self, array: Array, gravity: Vector3, rate_hz: f64) -> Decode {
        self.array = Some(ControlArray {
            array,
            gravity,
            period_s: 1.0 / rate_hz,
        });
        self
    }
}

/// Why commissioning failed (not real-time: it names the nodes that did not boot).
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum CommissionError {
    /// An NMT command could not be sent.
    Nmt {
        /// Which command.
        command: &'static str,
        /// The transport's error (it names the bus).
        error: TransportError,
    },
    /// Nodes that sent no boot-up in time.
    NoBootUp {
        /// The nodes.
        missing: Vec<NodeRole>,
        /// The time-out, ms.
        timeout_ms: u64,
    },
    /// A node's SDO configuration failed.
    Node {
        /// The node.
        node: NodeRole,
        /// What the SDO client reported (it names the object).
        error: SdoError,
    },
    /// Receiving failed.
    Transport(TransportError),
}

impl core::fmt::Display for CommissionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CommissionError::Nmt { command, error } => write!(f, "NMT {command}: {error}"),
            CommissionError::NoBootUp {
                missing,
                timeout_ms,
            } => {
                f.write_str("no boot-up from ")?;
                for (i, r) in missing.iter().enumerate() {
                    if i > 0 {
                        f.write_str(", ")?;
                    }
                    write!(f, "{r}")?;
                }
                write!(
                    f,
                    " within {timeout_ms} ms (are the drives powered and on the bus the \
                     deployment names?)"
                )
            }
            CommissionError::Node { node, error } => write!(f, "commissioning {node}: {error}"),
            CommissionError::Transport(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for CommissionError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            CommissionError::Nmt { error, .. } | CommissionError::Transport(error) => Some(error),
            CommissionError::Node { error, .. } => Some(error),
            CommissionError::NoBootUp { .. } => None,
        }
    }
}

/// The project's own drive profile on a CANopen network.
pub struct OwnProfile<T: Transport> {
    net: Network<T>,
    decode: Decode,
    mode: CommandMode,
    bus_of_drive: PerActuator<usize>,
    bus_of_io: usize,
    last_seq: PerActuator<Option<u8>>,
    last_io_seq: Option<u8>,
    last_accel_seq: Option<u8>,
    last_array_seq: Option<u8>,
    /// The platform pose of the last sensor frame and its counter: the pose rates of the
    /// array's reconstruction are their backward difference.
    last_pose: Option<(Vector6, u8)>,
    rates: Vector6,
    /// The last reconstructed pose accelerations.
    pose_acc: Vector6,
    reports: [CycleReport; MAX_BUSES],
    /// Bus whose events are being drained, and whether its bus-off state was reported.
    event_bus: usize,
    bus_off_told: [bool; MAX_BUSES],
}

impl<T: Transport> OwnProfile<T> {
    /// The profile on `net` with this decode and command mode. Not real-time safe.
    pub fn new(net: Network<T>, decode: Decode, mode: CommandMode) -> Self {
        let mut bus_of_drive = PerActuator([0usize; 6]);
        let mut bus_of_io = 0usize;
        for (bi, (m, _)) in net.buses().enumerate() {
            for n in m.nodes() {
                match n.role {
                    NodeRole::Drive(a) => *bus_of_drive.at_mut(a) = bi,
                    NodeRole::SensorIo => bus_of_io = bi,
                }
            }
        }
        OwnProfile {
            net,
            decode,
            mode,
            bus_of_drive,
            bus_of_io,
            last_seq: PerActuator([None; 6]),
            last_io_seq: None,
            last_accel_seq: None,
            last_array_seq: None,
            last_pose: None,
            rates: Vector6::zeros(),
            pose_acc: Vector6::zeros(),
            reports: [CycleReport::default(); MAX_BUSES],
            event_bus: 0,
            bus_off_told: [false; MAX_BUSES],
        }
    }

    /// The network (tests, bus statistics for reports).
    pub fn network(&self) -> &Network<T> {
        &self.net
    }

    /// Commissioning: NMT reset of every node, wait for their boot-ups, SDO configuration of
    /// each, NMT start; returns the number of nodes. Not real-time safe.
    fn commission_all(
        &mut self,
        hb_period_ms: u16,
        hb_timeout_ms: u16,
        timeout_ns: Nanos,
    ) -> Result<usize, CommissionError> {
        let mut expected: Vec<NodeRole> = Vec::new();
        for (m, t) in self.net.buses_mut() {
            expected.extend(m.nodes().map(|n| n.role));
            m.nmt(t, NmtCommand::ResetNode, None)
                .map_err(|error| CommissionError::Nmt {
                    command: "reset",
                    error,
                })?;
        }
        let t0 = self.net.now();
        let mut booted: Vec<NodeRole> = Vec::new();
        while booted.len() < expected.len() {
            for (m, t) in self.net.buses_mut() {
                let now = t.now();
                if let Some(r) = t.recv(now + MS).map_err(CommissionError::Transport)? {
                    m.on_frame(&r);
                }
                while let Some(e) = m.pop_event() {
                    if let MasterEvent::BootUp(role) = e {
                        if !booted.contains(&role) {
                            booted.push(role);
                        }
                    }
                }
            }
            if self.net.now() > t0 + timeout_ns {
                return Err(CommissionError::NoBootUp {
                    missing: expected
                        .iter()
                        .filter(|r| !booted.contains(r))
                        .copied()
                        .collect(),
                    timeout_ms: timeout_ns / MS,
                });
            }
        }
        for (m, t) in self.net.buses_mut() {
            let roles: Vec<NodeRole> = m.nodes().map(|n| n.role).collect();
            for role in roles {
                m.commission(t, role, 500 * MS, hb_period_ms, hb_timeout_ms)
                    .map_err(|error| CommissionError::Node { node: role, error })?;
            }
            m.nmt(t, NmtCommand::Start, None)
                .map_err(|error| CommissionError::Nmt {
                    command: "start",
                    error,
                })?;
        }
        // The boot-ups of commissioning's own reset (a node may send two: power-up and
        // reset) are no reboot mid-run: the cycle's first events are its own.
        for (m, _) in self.net.buses_mut() {
            while let Some(e) = m.pop_event() {
                if !matches!(e, MasterEvent::BootUp(_)) {
                    tracing::debug!(bus = m.bus_index(), "event during commissioning: {e:?}");
                }
            }
        }
        Ok(expected.len())
    }

    fn decode_drives(&mut self, m: &mut Measurements, status: &mut ReadStatus) {
        for a in Actuator::ALL {
            let fb = self
                .net
                .master(*self.bus_of_drive.at(a))
                .and_then(|m| m.feedback(a));
            let d = m.drives.at_mut(a);
            d.fresh = false;
            let Some(fb) = fb else { continue };
            let seq = self.last_seq.at_mut(a);
            let fresh = *seq != Some(fb.seq);
            *seq = Some(fb.seq);
            if fresh {
                let c = self.decode.calib.at(a);
                let [pa, pb] = fb.pressures_pa();
                *d = DriveFeedback {
                    length: c.zero + c.span * fb.position_m(),
                    pressure_a: pa + c.pressure_offset[0],
                    pressure_b: pb + c.pressure_offset[1],
                    fresh: true,
                };
            }
            *status.drive_state.at_mut(a) = Some(fb.status.state);
        }
    }

    fn decode_sensor(&mut self, m: &mut Measurements, status: &mut ReadStatus) {
        m.platform.fresh = false;
        status.inputs = None;
        let master = self.net.master(self.bus_of_io);
        if let Some(s) = master.and_then(|m| m.sensor()) {
            let fresh = self.last_io_seq != Some(s.seq);
            self.last_io_seq = Some(s.seq);
            if fresh {
                status.inputs = Some(s.inputs);
                status.inputs_seq = s.seq;
                status.inputs_parity = true;
                let rel = s.pose_si();
                let acc = s.accel_mps2();
                let d = &self.decode;
                let abs = calib::add(&rel, &d.home_s);
                let p = calib::sensor_to_platform(&abs, &d.rot, &d.trans);
                let pose = Vector6::from_row_slice(&p);
                if let Some(ca) = &d.array {
                    // The difference quotient over the SYNCs since the last frame (a missed
                    // frame counts its period) is the rate half-way; the last reconstructed
                    // acceleration carries it to now (second order in the period). None
                    // yet: at rest.
                    self.rates = match self.last_pose {
                        Some((last, seq)) => {
                            let h = f64::from(s.seq.wrapping_sub(seq).max(1)) * ca.period_s;
                            (pose - last) / h + self.pose_acc * (0.5 * h)
                        }
                        None => Vector6::zeros(),
                    };
                    self.last_pose = Some((pose, s.seq));
                }
                // With the array the control point comes from TPDO3 alone (the last one
                // until the next arrives), never from the node's own estimate.
                let acceleration = if d.array.is_some() {
                    m.platform.acceleration
                } else {
                    Vector3::new(acc[0], acc[1], acc[2])
                };
                m.platform = PlatformFeedback {
                    pose,
                    acceleration,
                    angular_acceleration: m.platform.angular_acceleration,
                    fresh: true,
                };
            }
        }
        // The sensor node's second TPDO: angular accelerations and specimen channels.
        m.specimen.fresh = false;
        if let Some(a) = master.and_then(|m| m.sensor_accel()) {
            if self.last_accel_seq != Some(a.seq) {
                self.last_accel_seq = Some(a.seq);
                if self.decode.array.is_none() {
                    let w = a.angular_radps2();
                    m.platform.angular_acceleration = Vector3::new(w[0], w[1], w[2]);
                }
                m.specimen = SpecimenFeedback {
                    values: a.specimen_mps2(),
                    channels: a.channels,
                    fresh: true,
                };
            }
        }
        // The sensor node's third TPDO: the control array's raw channels, reconstructed here.
        m.array.fresh = false;
        let Some(ca) = &self.decode.array else {
            return;
        };
        if let Some(a) = master.and_then(|m| m.array_accel()) {
            if self.last_array_seq != Some(a.seq) {
                self.last_array_seq = Some(a.seq);
                let values = a.channels_mps2();
                let mut readings = [0.0; MAX_ARRAY_CHANNELS];
                for (r, v) in readings.iter_mut().zip(&values) {
                    *r = *v;
                }
                let pose = Pose::from_vector(&m.platform.pose);
                let acc = ca
                    .array
                    .pose_accelerations(&readings, &pose, &self.rates, &ca.gravity);
                self.pose_acc = Vector6::from(acc);
                m.platform.acceleration = Vector3::new(acc[0], acc[1], acc[2]);
                m.platform.angular_acceleration = Vector3::new(acc[3], acc[4], acc[5]);
                m.array = ArrayFeedback {
                    values,
                    channels: ca.array.count().min(values.len()) as u8,
                    fresh: true,
                };
            }
        }
    }

    fn setpoint(&self, a: Actuator, spool: f64, position: f64, force: f64) -> CanSetpoint {
        match self.mode {
            CommandMode::Spool => CanSetpoint::Spool(
                (spool * f64::from(SPOOL_FULL_SCALE))
                    .round()
                    .clamp(-f64::from(SPOOL_FULL_SCALE), f64::from(SPOOL_FULL_SCALE))
                    as i16,
            ),
            CommandMode::PositionForce => {
                let Calib { zero, span, .. } = *self.decode.calib.at(a);
                let raw = (position - zero) / span;
                let lim_p = f64::from(POSITION_LIMIT);
                let lim_f = f64::from(FORCE_LIMIT);
                CanSetpoint::PositionForce {
                    position: (raw / POSITION_M_PER_COUNT).round().clamp(-lim_p, lim_p) as i32,
                    force: (force / FORCE_N_PER_COUNT).round().clamp(-lim_f, lim_f) as i32,
                }
            }
        }
    }
}

impl<T: Transport> Hardware for OwnProfile<T> {
    type CommissionError = CommissionError;

    fn commission(&mut self, c: &Commissioning) -> Result<usize, CommissionError> {
        self.commission_all(c.heartbeat_period_ms, c.heartbeat_timeout_ms, c.timeout_ns)
    }

    /// NMT "enter pre-operational" to every node on every bus: the drives stop their PDOs
    /// and keep answering SDO and sending heartbeats; the lifecycle has already left them
    /// holding with the power unit off.
    fn shutdown(&mut self) {
        for (m, t) in self.net.buses_mut() {
            if let Err(e) = m.nmt(t, NmtCommand::EnterPreOperational, None) {
                tracing::warn!(bus = m.bus_index(), "NMT enter pre-operational: {e}");
            }
        }
    }

    fn read(
        &mut self,
        deadline: Nanos,
        m: &mut Measurements,
        status: &mut ReadStatus,
    ) -> Result<(), BusFault> {
        let mut reports = self.reports;
        let r = self.net.exchange(deadline, &mut reports);
        self.reports = reports;
        status.rtt_max_ns = self.reports.iter().map(|r| r.rtt_max_ns).max().unwrap_or(0);
        self.decode_drives(m, status);
        self.decode_sensor(m, status);
        r.map_err(|e| BusFault {
            bus: u8::try_from(e.bus).unwrap_or(u8::MAX),
        })
    }

    fn write(
        &mut self,
        cmd: &Commands,
        target: DriveTarget,
        outputs: IoOutputs,
    ) -> Result<(), BusFault> {
        for a in Actuator::ALL {
            let c = cmd.actuators.at(a);
            let sp = self.setpoint(a, c.spool, c.position, c.force);
            if let Some(m) = self.net.master_mut(*self.bus_of_drive.at(a)) {
                m.set_drive(a, target, sp);
            }
        }
        for (m, _) in self.net.buses_mut() {
            m.set_io_outputs(outputs);
        }
        self.net.send_commands().map_err(|e| BusFault {
            bus: u8::try_from(e.bus).unwrap_or(u8::MAX),
        })
    }

    fn poll_event(&mut self) -> Option<HardwareEvent> {
        while self.event_bus < self.net.len() {
            let bi = self.event_bus;
            let bus = u8::try_from(bi).unwrap_or(u8::MAX);
            while let Some(ev) = self.net.master_mut(bi).and_then(|m| m.pop_event()) {
                let out = match ev {
                    MasterEvent::HeartbeatLost(role) => Some(HardwareEvent::HeartbeatLost(role)),
                    MasterEvent::Emcy(node, e) if e.code != 0 => {
                        Some(HardwareEvent::Emcy { node, code: e.code })
                    }
                    MasterEvent::Bus(BusState::BusOff) => Some(HardwareEvent::BusOff { bus }),
                    MasterEvent::Bus(BusState::Passive) => {
                        Some(HardwareEvent::BusErrorPassive { bus })
                    }
                    MasterEvent::BootUp(role) => Some(HardwareEvent::NodeRebooted(role)),
                    MasterEvent::DuplicateTpdo(role) => Some(HardwareEvent::DuplicateNode(role)),
                    MasterEvent::DriveState { actuator, to, .. } => {
                        Some(HardwareEvent::DriveState { actuator, to })
                    }
                    _ => None,
                };
                if out.is_some() {
                    return out;
                }
            }
            // A transport that stays bus-off is reported every cycle (the event above only
            // marks the transition).
            let off = self
                .net
                .transport(bi)
                .is_some_and(|t| t.bus_state() == BusState::BusOff);
            let told = self.bus_off_told.get(bi).copied().unwrap_or(true);
            self.event_bus += 1;
            if off && !told {
                if let Some(b) = self.bus_off_told.get_mut(bi) {
                    *b = true;
                }
                return Some(HardwareEvent::BusOff { bus });
            }
        }
        // Drained: start over next cycle.
        self.event_bus = 0;
        self.bus_off_told = [false; MAX_BUSES];
        None
    }

    fn now(&self) -> Nanos {
        self.net.now()
    }

    /// The master of each node's bus: the state its last heartbeat reported (or the one last
    /// commanded until then) and that heartbeat's arrival time.
    fn node_health(&self, out: &mut [NodeHealth; NODES]) {
        let roles = Actuator::ALL
            .into_iter()
            .map(|a| (NodeRole::Drive(a), *self.bus_of_drive.at(a)))
            .chain(core::iter::once((NodeRole::SensorIo, self.bus_of_io)));
        *out = [NodeHealth::default(); NODES];
        for (role, bus) in roles {
            let (Some(o), Some(m)) = (out.get_mut(node_index(role)), self.net.master(bus)) else {
                continue;
            };
            *o = NodeHealth {
                nmt: Nmt::from_state(m.nmt_state(role)),
                last_heartbeat: m.last_heartbeat(role),
            };
        }
    }
}
