//! Device side: a CiA 408-style valve drive and the sensor/I/O node, as the drive simulator and
//! the tests run them. NMT slave, SDO server over the object dictionary of [`crate::od`],
//! synchronous PDOs, heartbeat producer and master-heartbeat consumer, EMCY on fault reaction.
//!
//! `handle` and `tick` allocate nothing (the object dictionary is allocated once, at boot).
// The control cycle runs this module's code: no panicking indexing, unwrap or expect.
#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used)]

use crate::clock::Nanos;
use crate::cob::NodeCobIds;
use crate::codec::{emcy_frame, heartbeat_frame, Emcy, NmtCommand, NmtState, MASTER_NODE_ID};
use crate::config::NodePlan;
use crate::error::DecodeError;
use crate::frame::CanFrame;
use crate::node::{NodeId, NodeRole};
use crate::od::{self, Access, OdEntry, PdoDir};
use crate::profile::{
    self, check_sequence, CommandMode, ControlWord, DriveCommand, DriveFeedback, DriveState,
    DriveTarget, FaultBits, IoInputs, IoOutputs, MessageKind, SensorAccel, SensorFeedback,
    Setpoint, StatusWord, MAX_SPECIMEN_CHANNELS,
};
use crate::sdo::{self, abort, ObjAddr, SdoRequest, SdoResponse};
use crate::transport::{Transport, TransportError};

/// Up to 8 frames a device emits in answer to one input; fixed capacity, no allocation.
#[derive(Debug, Clone, Copy)]
pub struct FrameBuf {
    frames: [CanFrame; 8],
    len: usize,
    /// Frames that did not fit (never expected; counted rather than panicking).
    pub overflow: u32,
}

impl Default for FrameBuf {
    fn default() -> Self {
        FrameBuf {
            frames: [CanFrame::classic_masked(0, &[]); 8],
            len: 0,
            overflow: 0,
        }
    }
}

impl FrameBuf {
    /// Appends a frame.
    pub fn push(&mut self, f: CanFrame) {
        if let Some(slot) = self.frames.get_mut(self.len) {
            *slot = f;
            self.len += 1;
        } else {
            self.overflow += 1;
        }
    }
    /// The frames.
    pub fn as_slice(&self) -> &[CanFrame] {
        // `push` keeps `len <= frames.len()`, so the fallback is never taken.
        self.frames.get(..self.len).unwrap_or(&self.frames)
    }
}

/// Counters of the device side.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DeviceStats {
    /// SYNCs seen while operational.
    pub syncs: u64,
    /// RPDOs accepted.
    pub rpdo_ok: u64,
    /// RPDOs rejected by the decoder.
    pub rpdo_rejected: u64,
    /// TPDOs sent.
    pub tpdo_sent: u64,
    /// EMCYs sent.
    pub emcy_sent: u64,
    /// SDO requests served.
    pub sdo_requests: u64,
    /// Boot-ups (resets).
    pub boots: u64,
}

/// An emulated node.
#[derive(Debug, Clone)]
pub struct Device {
    role: NodeRole,
    id: NodeId,
    cobs: NodeCobIds,
    fd: bool,
    sync_cob: u16,
    serial: u32,
    od: Vec<OdEntry>,
    nmt: NmtState,
    state: DriveState,
    faults: FaultBits,
    injected: FaultBits,
    pending: Option<DriveCommand>,
    latched: Option<DriveCommand>,
    io_outputs: IoOutputs,
    rx_seq: Option<u8>,
    tx_seq: u8,
    last_cw: ControlWord,
    syncs_without_rpdo: u32,
    last_sync: Option<Nanos>,
    next_hb: Nanos,
    master_hb: Option<Nanos>,
    position: f64,
    spool: f64,
    t: f64,
    external: Option<ExternalFeedback>,
    external_sensor: Option<ExternalSensor>,
    specimen_channels: u8,
    inputs_set: u8,
    inputs_clear: u8,
    /// The input word last sent (sensor/I/O node), and a word frozen by fault injection.
    inputs_sent: u8,
    inputs_frozen: Option<u8>,
    /// Interval between the last two SYNCs, and when the last command arrived.
    sync_period: Option<Nanos>,
    last_rpdo: Option<Nanos>,
    /// Last decode error of an RPDO.
    pub last_error: Option<DecodeError>,
    /// Counters.
    pub stats: DeviceStats,
}

/// Drive feedback supplied from outside (a plant model) instead of the built-in integrator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExternalFeedback {
    /// Actuator position, counts of 0.1 µm.
    pub position: i32,
    /// Chamber A pressure, counts of 0.01 bar.
    pub pressure_a: u16,
    /// Chamber B pressure, counts of 0.01 bar.
    pub pressure_b: u16,
}

/// Platform sensor values supplied from outside (a plant model).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExternalSensor {
    /// Pose x, y, z (1 µm) and roll, pitch, yaw (1 µrad).
    pub pose: [i32; 6],
    /// Linear acceleration x, y, z, counts of 1 mg.
    pub accel: [i16; 3],
    /// Angular acceleration roll, pitch, yaw, counts of 1 mrad/s² (TPDO2).
    pub angular: [i16; 3],
    /// Specimen accelerometers 1..8, counts of 1 mg (TPDO2); only the node plan's
    /// `specimen_channels` first ones are sent, the rest go out as 0.
    pub specimen: [i16; MAX_SPECIMEN_CHANNELS],
}

const RPDO_TIMEOUT_SYNCS: u32 = 3;
/// Shortest time-based command deadline of a drive, ns. With no command for a quarter of
/// its master-heartbeat consumer time (0x1016, as commissioned), but at least
/// `RPDO_TIMEOUT_SYNCS + 1` SYNC periods and this long, an active or holding drive enters its
/// fault reaction (valve to its fail-safe centre) even when no SYNC comes any more (the host
/// stalled, the bus is off): RPDO deadline monitoring on the drive's own clock, not counted in
/// SYNCs that may never arrive. Tied to the consumer time so that a deployment that allows
/// the host long pauses (a VM) allows them here too.
pub const COMMAND_DEADLINE_MIN_NS: Nanos = 10_000_000;

impl Device {
    /// A node as configured; call [`Device::boot`] to power it up.
    pub fn new(plan: &NodePlan, fd: bool, sync_cob: u16, serial: u32) -> Device {
        Device {
            role: plan.role,
            id: plan.id,
            cobs: plan.cobs,
            fd,
            sync_cob,
            serial,
            od: Vec::new(),
            nmt: NmtState::BootUp,
            state: DriveState::NotReady,
            faults: FaultBits(0),
            injected: FaultBits(0),
            pending: None,
            latched: None,
            io_outputs: IoOutputs(0),
            rx_seq: None,
            tx_seq: 0,
            last_cw: ControlWord(0),
            syncs_without_rpdo: 0,
            last_sync: None,
            next_hb: 0,
            master_hb: None,
            position: 0.0,
            spool: 0.0,
            t: 0.0,
            external: None,
            external_sensor: None,
            specimen_channels: plan.specimen_channels,
            inputs_set: 0,
            inputs_clear: 0,
            inputs_sent: 0,
            inputs_frozen: None,
            sync_period: None,
            last_rpdo: None,
            last_error: None,
            stats: DeviceStats::default(),
        }
    }

    /// Role.
    pub fn role(&self) -> NodeRole {
        self.role
    }
    /// NMT state.
    pub fn nmt(&self) -> NmtState {
        self.nmt
    }
    /// Drive state.
    pub fn state(&self) -> DriveState {
        self.state
    }
    /// Current fault bits.
    pub fn faults(&self) -> FaultBits {
        self.faults
    }
    /// Digital outputs last commanded (sensor/I/O node).
    pub fn io_outputs(&self) -> IoOutputs {
        self.io_outputs
    }
    /// Simulated actuator position, counts of 0.1 µm.
    pub fn position(&self) -> i32 {
        self.position as i32
    }

    /// The command latched at the last SYNC (what the drive is executing), if any.
    pub fn latched_command(&self) -> Option<DriveCommand> {
        self.latched
    }

    /// Feeds the drive's feedback from a plant model: the next TPDOs carry these values
    /// instead of the built-in integrator's (`None` returns to it). For the drive simulator.
    pub fn set_external_feedback(&mut self, fb: Option<ExternalFeedback>) {
        self.external = fb;
    }

    /// Feeds the sensor/I/O node's pose and accelerations from a plant model (`None`: the
    /// built-in test signal on TPDO1, zero angular and specimen accelerations on TPDO2).
    pub fn set_external_sensor(&mut self, s: Option<ExternalSensor>) {
        self.external_sensor = s;
    }

    /// Forces digital inputs of the sensor/I/O node: bits in `set` read 1, bits in `clear`
    /// read 0 (fault injection: E-stop chain open, power-unit fault).
    pub fn force_inputs(&mut self, set: u8, clear: u8) {
        self.inputs_set = set & 0x0F;
        self.inputs_clear = clear & 0x0F;
    }

    /// Freezes the sensor/I/O node's input word at the value it last sent (fault injection: a
    /// stuck input latch; the sequence counter goes on advancing), or releases it (`false`).
    pub fn freeze_inputs(&mut self, frozen: bool) {
        self.inputs_frozen = frozen.then_some(self.inputs_sent);
    }

    /// Makes the next TPDO repeat the last sequence number (fault injection: a stale frame).
    pub fn repeat_sequence(&mut self) {
        self.tx_seq = self.tx_seq.wrapping_sub(1);
    }

    /// Power-on or reset: object dictionary to defaults, pre-operational, boot-up message.
    pub fn boot(&mut self, now: Nanos) -> FrameBuf {
        self.od = od::default_od(self.role, self.id.get(), self.serial);
        let channels = u32::from(self.specimen_channels);
        if let Some(e) = self.od.iter_mut().find(|e| e.addr == od::SPECIMEN_CHANNELS) {
            e.value = channels;
        }
        self.nmt = NmtState::PreOperational;
        self.state = DriveState::NotReady;
        self.faults = FaultBits(0);
        self.pending = None;
        self.latched = None;
        self.rx_seq = None;
        self.last_cw = ControlWord(0);
        self.syncs_without_rpdo = 0;
        self.master_hb = None;
        self.last_rpdo = None;
        self.sync_period = None;
        self.next_hb = now;
        self.stats.boots += 1;
        let mut out = FrameBuf::default();
        out.push(heartbeat_frame(self.cobs.heartbeat, NmtState::BootUp));
        out
    }

    /// Injects a fault cause (cleared with [`Device::clear_injected`]); the drive enters fault
    /// reaction at the next SYNC and sends EMCY.
    pub fn inject_fault(&mut self, bits: u16) {
        self.injected.0 |= bits & FaultBits::DEFINED;
    }

    /// Removes injected fault causes (a reset-fault then succeeds).
    pub fn clear_injected(&mut self) {
        self.injected = FaultBits(0);
    }

    fn od_get(&self, a: ObjAddr) -> Option<&OdEntry> {
        self.od.iter().find(|e| e.addr == a)
    }

    fn od_value(&self, index: u16, sub: u8) -> u32 {
        self.od_get(ObjAddr { index, sub })
            .map(|e| e.value)
            .unwrap_or(0)
    }

    fn mode(&self) -> CommandMode {
        if self.od_value(od::CONTROL_MODE.index, od::CONTROL_MODE.sub)
            == od::control_mode_code(CommandMode::PositionForce)
        {
            CommandMode::PositionForce
        } else {
            CommandMode::Spool
        }
    }

    /// COB-ID of an enabled PDO (`None` if disabled).
    fn pdo_cob(&self, dir: PdoDir, num: u8) -> Option<u16> {
        let base = match dir {
            PdoDir::Rx => 0x1400,
            PdoDir::Tx => 0x1800,
        };
        let v = self.od_value(base + u16::from(num), 1);
        if v & 0x8000_0000 != 0 {
            None
        } else {
            Some((v & 0x7FF) as u16)
        }
    }

    fn mapping_matches(&self, dir: PdoDir, num: u8) -> bool {
        let (set, _) = od::pdo_set(self.role, self.mode(), self.fd);
        let Some(spec) = set.iter().flatten().find(|s| s.dir == dir && s.num == num) else {
            return false;
        };
        let mi = spec.map_index();
        self.od_value(mi, 0) as usize == spec.entries.len()
            && spec
                .entries
                .iter()
                .enumerate()
                .all(|(i, e)| self.od_value(mi, i as u8 + 1) == *e)
    }

    fn pdo_enabled(&self, dir: PdoDir, num: u8) -> bool {
        self.pdo_cob(dir, num).is_some()
    }

    fn sdo(&mut self, data: &[u8; 8]) -> SdoResponse {
        self.stats.sdo_requests += 1;
        match sdo::parse_request(data) {
            SdoRequest::Upload(a) => match self.od_get(a) {
                Some(e) => SdoResponse::Uploaded {
                    addr: a,
                    value: e.value,
                    size: e.size,
                },
                None => SdoResponse::Abort {
                    addr: a,
                    code: self.missing(a),
                },
            },
            SdoRequest::Download { addr, value, size } => match self.write(addr, value, size) {
                Ok(()) => SdoResponse::Downloaded(addr),
                Err(code) => SdoResponse::Abort { addr, code },
            },
            SdoRequest::Unsupported(a) => SdoResponse::Abort {
                addr: a,
                code: abort::UNKNOWN_COMMAND,
            },
        }
    }

    fn missing(&self, a: ObjAddr) -> u32 {
        if self.od.iter().any(|e| e.addr.index == a.index) {
            abort::NO_SUBINDEX
        } else {
            abort::NO_OBJECT
        }
    }

    fn write(&mut self, a: ObjAddr, value: u32, size: u8) -> Result<(), u32> {
        let e = *self.od_get(a).ok_or_else(|| self.missing(a))?;
        if e.access == Access::Ro {
            return Err(abort::READ_ONLY);
        }
        if e.size != size {
            return Err(abort::LENGTH);
        }
        let is = |lo: u16, hi: u16| a.index >= lo && a.index <= hi;
        if is(0x1400, 0x1403) || is(0x1800, 0x1803) {
            let dir = if a.index < 0x1800 {
                PdoDir::Rx
            } else {
                PdoDir::Tx
            };
            let num = (a.index & 0x3) as u8;
            if a.sub == 1 && value & 0x8000_0000 == 0 {
                if value & 0x7FF == 0 || value & 0x3FFF_F800 != 0 {
                    return Err(abort::RANGE);
                }
                if !self.mapping_matches(dir, num) {
                    return Err(abort::CANNOT_MAP);
                }
            }
            if a.sub == 2 && !(value == 1 || value >= 0xFE) {
                return Err(abort::RANGE);
            }
        }
        if is(0x1600, 0x1603) || is(0x1A00, 0x1A03) {
            let dir = if a.index < 0x1A00 {
                PdoDir::Rx
            } else {
                PdoDir::Tx
            };
            if self.pdo_enabled(dir, (a.index & 0x3) as u8) {
                return Err(abort::STATE);
            }
            if a.sub == 0 && value > u32::from(od::mapping_capacity(self.role)) {
                return Err(abort::RANGE);
            }
        }
        if a == od::CONTROL_MODE {
            if value != 1 && value != 9 {
                return Err(abort::RANGE);
            }
            if matches!(self.state, DriveState::Active | DriveState::Hold) {
                return Err(abort::STATE);
            }
        }
        if let Some(slot) = self.od.iter_mut().find(|x| x.addr == a) {
            slot.value = value;
        }
        Ok(())
    }

    /// Handles one received frame; returns what the node sends in answer. Allocation-free.
    pub fn handle(&mut self, now: Nanos, frame: &CanFrame) -> FrameBuf {
        let mut out = FrameBuf::default();
        let cob = frame.cob_id();
        let b = frame.payload();
        if cob == crate::cob::NMT {
            if let [cs, target] = b {
                if *target == 0 || *target == self.id.get() {
                    match NmtCommand::from_code(*cs) {
                        Some(NmtCommand::Start) => self.nmt = NmtState::Operational,
                        Some(NmtCommand::Stop) => self.nmt = NmtState::Stopped,
                        Some(NmtCommand::EnterPreOperational) => {
                            self.nmt = NmtState::PreOperational
                        }
                        Some(NmtCommand::ResetNode | NmtCommand::ResetCommunication) => {
                            return self.boot(now)
                        }
                        None => {}
                    }
                }
            }
            return out;
        }
        if cob == 0x700 + u16::from(MASTER_NODE_ID) {
            self.master_hb = Some(now);
            return out;
        }
        if cob == self.cobs.sdo_rx && self.nmt != NmtState::Stopped {
            if let Ok(data) = <[u8; 8]>::try_from(b) {
                let r = self.sdo(&data);
                out.push(sdo::response_frame(self.cobs.sdo_tx, &r));
            }
            return out;
        }
        if self.nmt != NmtState::Operational {
            return out;
        }
        if cob == self.sync_cob {
            self.on_sync(now, &mut out);
            return out;
        }
        if Some(cob) == self.pdo_cob(PdoDir::Rx, 0) {
            self.on_rpdo1(now, frame);
        } else if Some(cob) == self.pdo_cob(PdoDir::Rx, 1) {
            self.on_rpdo2(frame);
        }
        out
    }

    fn reject(&mut self, e: DecodeError) {
        self.stats.rpdo_rejected += 1;
        self.last_error = Some(e);
    }

    fn on_rpdo1(&mut self, now: Nanos, frame: &CanFrame) {
        let node = self.role;
        if frame.is_fd() != self.fd {
            let message = if matches!(node, NodeRole::SensorIo) {
                MessageKind::IoCommand
            } else {
                MessageKind::DriveCommand
            };
            return self.reject(DecodeError::WrongFormat {
                node,
                message,
                expected_fd: self.fd,
            });
        }
        match node {
            NodeRole::Drive(_) => {
                match profile::decode_drive_command(node, self.mode(), self.fd, frame.payload())
                    .and_then(|c| {
                        check_sequence(node, MessageKind::DriveCommand, self.rx_seq, c.seq)
                            .map(|_| c)
                    }) {
                    Ok(c) => {
                        self.rx_seq = Some(c.seq);
                        self.pending = Some(c);
                        self.last_rpdo = Some(now);
                        self.stats.rpdo_ok += 1;
                    }
                    Err(e) => self.reject(e),
                }
            }
            NodeRole::SensorIo => {
                match profile::decode_io_command(node, frame.payload()).and_then(|c| {
                    check_sequence(node, MessageKind::IoCommand, self.rx_seq, c.seq).map(|_| c)
                }) {
                    Ok(c) => {
                        self.rx_seq = Some(c.seq);
                        self.io_outputs = c.outputs;
                        self.syncs_without_rpdo = 0;
                        self.stats.rpdo_ok += 1;
                    }
                    Err(e) => self.reject(e),
                }
            }
        }
    }

    fn on_rpdo2(&mut self, frame: &CanFrame) {
        match profile::decode_drive_force(self.role, frame.payload()) {
            Ok((seq, force)) => {
                if let Some(DriveCommand {
                    seq: s,
                    setpoint: Setpoint::PositionForce { force: f, .. },
                    ..
                }) = &mut self.pending
                {
                    if *s == seq {
                        *f = force;
                    }
                }
            }
            Err(e) => self.reject(e),
        }
    }

    fn enter_fault(&mut self, bits: FaultBits, out: &mut FrameBuf) {
        self.faults.0 |= bits.0;
        self.state = DriveState::FaultReaction;
        let code = if bits.0 & FaultBits::COMMAND_TIMEOUT != 0 {
            0x8250
        } else if bits.0 & FaultBits::MASTER_HEARTBEAT != 0 {
            0x8130
        } else {
            0x5000
        };
        let emcy = Emcy {
            code,
            register: 0x01 | if code & 0xF000 == 0x8000 { 0x10 } else { 0 },
            faults: self.faults,
            state: self.state as u8,
        };
        out.push(emcy_frame(self.cobs.emcy, &emcy));
        self.stats.emcy_sent += 1;
    }

    fn on_sync(&mut self, now: Nanos, out: &mut FrameBuf) {
        self.stats.syncs += 1;
        let dt = match self.last_sync {
            Some(t) => ((now.saturating_sub(t)) as f64 * 1e-9).min(0.01),
            None => 0.0,
        };
        if let Some(t) = self.last_sync {
            self.sync_period = Some(now.saturating_sub(t));
        }
        self.last_sync = Some(now);
        self.t += dt;
        if let NodeRole::Drive(_) = self.role {
            match self.pending.take() {
                Some(c) => {
                    self.latched = Some(c);
                    self.syncs_without_rpdo = 0;
                }
                None => self.syncs_without_rpdo += 1,
            }
            let cw = self.latched.map(|c| c.control).unwrap_or_default();
            let mut cause = FaultBits(self.injected.0);
            if matches!(self.state, DriveState::Active | DriveState::Hold)
                && self.syncs_without_rpdo > RPDO_TIMEOUT_SYNCS
            {
                cause.0 |= FaultBits::COMMAND_TIMEOUT;
            }
            if self.master_heartbeat_lost(now) {
                cause.0 |= FaultBits::MASTER_HEARTBEAT;
            }
            let in_fault = matches!(self.state, DriveState::FaultReaction | DriveState::Fault);
            if !cause.is_empty() && !in_fault && self.state != DriveState::NotReady {
                self.enter_fault(cause, out);
            } else {
                self.state = match self.state {
                    DriveState::NotReady => DriveState::Init,
                    DriveState::FaultReaction => DriveState::Fault,
                    DriveState::Fault => {
                        if cw.reset_fault()
                            && !self.last_cw.reset_fault()
                            && self.injected.is_empty()
                        {
                            self.faults = FaultBits(0);
                            let e = Emcy {
                                code: 0,
                                register: 0,
                                faults: self.faults,
                                state: DriveState::NotReady as u8,
                            };
                            out.push(emcy_frame(self.cobs.emcy, &e));
                            self.stats.emcy_sent += 1;
                            DriveState::NotReady
                        } else {
                            DriveState::Fault
                        }
                    }
                    s => step(s, cw.target()),
                };
            }
            self.last_cw = cw;
            self.simulate(dt);
        }
        self.send_tpdo(out);
    }

    /// The master's heartbeat (consumer object 0x1016) is overdue.
    fn master_heartbeat_lost(&self, now: Nanos) -> bool {
        let timeout_ms = u64::from(self.od_value(0x1016, 1) & 0xFFFF);
        timeout_ms > 0
            && self
                .master_hb
                .is_some_and(|t| now.saturating_sub(t) > timeout_ms * 1_000_000)
    }

    /// The drive's own deadlines, on its own clock, between SYNCs: no command within the
    /// command deadline ([`COMMAND_DEADLINE_MIN_NS`]: a quarter of the heartbeat consumer
    /// time, at least four SYNC periods and 10 ms) or no master heartbeat within the consumer time, while active or holding →
    /// fault reaction and EMCY, exactly as at a SYNC. What a drive does when the host falls
    /// silent (stalled, bus-off): it no longer waits for a SYNC to notice. Allocation-free.
    pub fn watch(&mut self, now: Nanos) -> FrameBuf {
        let mut out = FrameBuf::default();
        if !matches!(self.role, NodeRole::Drive(_))
            || self.nmt != NmtState::Operational
            || !matches!(self.state, DriveState::Active | DriveState::Hold)
        {
            return out;
        }
        let mut cause = FaultBits(0);
        let consumer_ns = u64::from(self.od_value(0x1016, 1) & 0xFFFF) * 1_000_000;
        let deadline = self
            .sync_period
            .map_or(0, |p| p.saturating_mul(Nanos::from(RPDO_TIMEOUT_SYNCS + 1)))
            .max(consumer_ns / 4)
            .max(COMMAND_DEADLINE_MIN_NS);
        if self
            .last_rpdo
            .is_some_and(|t| now.saturating_sub(t) > deadline)
        {
            cause.0 |= FaultBits::COMMAND_TIMEOUT;
        }
        if self.master_heartbeat_lost(now) {
            cause.0 |= FaultBits::MASTER_HEARTBEAT;
        }
        if !cause.is_empty() {
            self.enter_fault(cause, &mut out);
        }
        out
    }

    fn simulate(&mut self, dt: f64) {
        let active = self.state == DriveState::Active;
        match self.latched.map(|c| c.setpoint) {
            Some(Setpoint::Spool(s)) if active => {
                self.spool = f64::from(s) / f64::from(profile::SPOOL_FULL_SCALE);
                // 0.2 m/s at full spool.
                self.position += self.spool * 0.2 * dt / profile::POSITION_M_PER_COUNT;
            }
            Some(Setpoint::PositionForce { position, .. }) if active => {
                let a = (dt / 0.005).min(1.0);
                self.spool = (f64::from(position) - self.position) * 1e-6;
                self.position += a * (f64::from(position) - self.position);
            }
            _ => self.spool = 0.0,
        }
        let lim = 0.9 / profile::POSITION_M_PER_COUNT;
        self.position = self.position.clamp(-lim, lim);
    }

    fn send_tpdo(&mut self, out: &mut FrameBuf) {
        let Some(cob1) = self.pdo_cob(PdoDir::Tx, 0) else {
            return;
        };
        self.tx_seq = self.tx_seq.wrapping_add(1);
        let mut b1 = [0u8; 64];
        let mut b2 = [0u8; 64];
        match self.role {
            NodeRole::Drive(_) => {
                let s = self.spool.clamp(-1.0, 1.0);
                let mut fb = DriveFeedback {
                    status: StatusWord {
                        state: self.state,
                        warning: false,
                        limited: false,
                        pressure_ok: true,
                    },
                    seq: self.tx_seq,
                    position: self.position as i32,
                    pressure_a: (10_000.0 + 8_000.0 * s) as u16,
                    pressure_b: (10_000.0 - 8_000.0 * s) as u16,
                    faults: self.faults,
                };
                if let Some(e) = self.external {
                    fb.position = e.position;
                    fb.pressure_a = e.pressure_a;
                    fb.pressure_b = e.pressure_b;
                }
                if let Ok((l1, l2)) =
                    profile::encode_drive_feedback(self.role, &fb, self.fd, &mut b1, &mut b2)
                {
                    self.push_pdo(out, cob1, &b1, l1);
                    if l2 > 0 {
                        if let Some(cob2) = self.pdo_cob(PdoDir::Tx, 1) {
                            self.push_pdo(out, cob2, &b2, l2);
                        }
                    }
                }
            }
            NodeRole::SensorIo => {
                let w = 2.0 * core::f64::consts::PI * 0.5 * self.t;
                let pressure = self.io_outputs.0
                    & (IoOutputs::LOW_PRESSURE_STAGE | IoOutputs::HIGH_PRESSURE_STAGE)
                    != 0
                    && self.io_outputs.0 & IoOutputs::DUMP_VALVE_CLOSED != 0;
                let mut inputs = IoInputs::ESTOP_CHAIN_CLOSED | IoInputs::HPU_READY;
                if pressure {
                    inputs |= IoInputs::HPU_PRESSURE_OK;
                }
                // The input scan latches the parity of the frame's sequence counter with the
                // inputs: a latch that stops updating no longer follows the counter.
                if self.tx_seq & 1 == 1 {
                    inputs |= IoInputs::SEQ_PARITY;
                }
                let inputs = (inputs | self.inputs_set) & !self.inputs_clear;
                let inputs = self.inputs_frozen.unwrap_or(inputs);
                self.inputs_sent = inputs;
                let mut s = SensorFeedback {
                    seq: self.tx_seq,
                    inputs: IoInputs(inputs),
                    accel: [(w.cos() * 100.0) as i16, 0, 1000],
                    pose: [
                        (w.sin() * 10_000.0) as i32,
                        0,
                        0,
                        0,
                        0,
                        (w.sin() * 1000.0) as i32,
                    ],
                };
                if let Some(e) = self.external_sensor {
                    s.pose = e.pose;
                    s.accel = e.accel;
                }
                if let Ok(l) = profile::encode_sensor_feedback(self.role, &s, &mut b1) {
                    self.push_pdo(out, cob1, &b1, l);
                }
                let channels = usize::from(self.specimen_channels).min(MAX_SPECIMEN_CHANNELS);
                let mut a = SensorAccel {
                    seq: self.tx_seq,
                    channels: channels as u8,
                    angular: [0; 3],
                    specimen: [0; MAX_SPECIMEN_CHANNELS],
                };
                if let Some(e) = self.external_sensor {
                    a.angular = e.angular;
                    let fitted = a.specimen.iter_mut().zip(&e.specimen).take(channels);
                    for (to, from) in fitted {
                        *to = *from;
                    }
                }
                if let Some(cob2) = self.pdo_cob(PdoDir::Tx, 1) {
                    if let Ok(l) = profile::encode_sensor_accel(self.role, &a, &mut b2) {
                        self.push_pdo(out, cob2, &b2, l);
                    }
                }
            }
        }
    }

    /// Sends the first `len` bytes of `buf` (an encoder's buffer and the length it returned).
    fn push_pdo(&mut self, out: &mut FrameBuf, cob: u16, buf: &[u8; 64], len: usize) {
        let frame = buf
            .get(..len)
            .and_then(|data| CanFrame::new_for_bus(cob, data, self.fd));
        if let Some(f) = frame {
            out.push(f);
            self.stats.tpdo_sent += 1;
        }
    }

    /// Time-driven work: the heartbeat producer. Allocation-free.
    pub fn tick(&mut self, now: Nanos) -> FrameBuf {
        let mut out = self.watch(now);
        let period_ms = u64::from(self.od_value(0x1017, 0));
        if period_ms > 0 && now >= self.next_hb && self.nmt != NmtState::BootUp {
            out.push(heartbeat_frame(self.cobs.heartbeat, self.nmt));
            self.next_hb = now + period_ms * 1_000_000;
        }
        out
    }

    /// Drains `t`, answers every frame, runs `tick`. For tests and the drive simulator.
    pub fn service<T: Transport>(&mut self, t: &mut T) -> Result<(), TransportError> {
        while let Some(r) = t.try_recv()? {
            for f in self.handle(r.at, &r.frame).as_slice() {
                send_counted(t, f)?;
            }
        }
        let now = t.now();
        for f in self.tick(now).as_slice() {
            send_counted(t, f)?;
        }
        Ok(())
    }

    /// Sends frames returned by `boot`, `handle` or `tick`.
    pub fn send_all<T: Transport>(t: &mut T, out: &FrameBuf) -> Result<(), TransportError> {
        for f in out.as_slice() {
            send_counted(t, f)?;
        }
        Ok(())
    }
}

fn send_counted<T: Transport>(t: &mut T, f: &CanFrame) -> Result<(), TransportError> {
    match t.send(f) {
        Err(e) if e.kind == crate::transport::TransportErrorKind::TxQueueFull => Ok(()),
        r => r,
    }
}

/// One state-machine step towards `target`: up one state per SYNC, down at once.
fn step(s: DriveState, target: DriveTarget) -> DriveState {
    let rank = |s: DriveState| match s {
        DriveState::Init => 0,
        DriveState::Disabled => 1,
        DriveState::Hold => 2,
        DriveState::Active => 3,
        _ => 0,
    };
    let want = match target {
        DriveTarget::Init => 0,
        DriveTarget::Disabled => 1,
        DriveTarget::Hold => 2,
        DriveTarget::Active => 3,
    };
    let r = rank(s);
    let next = if want > r { r + 1 } else { want };
    match next {
        0 => DriveState::Init,
        1 => DriveState::Disabled,
        2 => DriveState::Hold,
        _ => DriveState::Active,
    }
}
