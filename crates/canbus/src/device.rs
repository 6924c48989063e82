//! Device side: a CiA 408-style valve drive and the sensor/I/O node, as the drive simulator and
//! the tests run them. A CiA 301 slave: NMT, SDO server over the object dictionary of
//! [`crate::od`] (sub-index 0 of every record and array included), PDOs with dynamic mapping
//! of any mappable object within the mapping capacity and the CiA 301 transmission types,
//! heartbeat producer and master-heartbeat consumer, EMCY on fault reaction.
//!
//! A PDO whose mapping is the project's own default ([`od::pdo_set`]) is encoded and decoded
//! by [`crate::profile`] exactly as before (sequence bytes, range checks): the own master's
//! wire traffic does not change. Any other mapping packs the mapped objects' dictionary values
//! LSB first, in mapping order (TPDO), or writes them (RPDO).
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
    self, check_sequence, ArrayAccel, CommandMode, ControlWord, DriveCommand, DriveFeedback,
    DriveState, DriveTarget, FaultBits, IoInputs, IoOutputs, MessageKind, SensorAccel,
    SensorFeedback, Setpoint, StatusWord, MAX_ARRAY_LINK_CHANNELS, MAX_SPECIMEN_CHANNELS,
};
use crate::sdo::{self, abort, ObjAddr, SdoRequest, SdoResponse};
use crate::transport::{Transport, TransportError};

mod pdo;

use pdo::{Mapping, Param, RxBuf, TxState};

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
    array_channels: u8,
    inputs_set: u8,
    inputs_clear: u8,
    /// The input word last sent (sensor/I/O node), and a word frozen by fault injection.
    inputs_sent: u8,
    inputs_frozen: Option<u8>,
    /// Interval between the last two SYNCs, and when the last command arrived.
    sync_period: Option<Nanos>,
    last_rpdo: Option<Nanos>,
    /// Resolved mappings of RPDO1..4 and TPDO1..4.
    rx_map: [Mapping; 4],
    tx_map: [Mapping; 4],
    /// Transmission state of TPDO1..4; synchronous RPDOs waiting for the next SYNC.
    tx_state: [TxState; 4],
    rx_buf: [RxBuf; 4],
    /// The feedback published at the last SYNC (the own encoders' input).
    fb_drive: DriveFeedback,
    fb_sensor: SensorFeedback,
    fb_accel: SensorAccel,
    fb_array: ArrayAccel,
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
    /// Raw control-array channels 1..12, counts of 1 mg (TPDO3); only the node plan's
    /// `array_channels` first ones are sent, the rest go out as 0.
    pub array: [i16; MAX_ARRAY_LINK_CHANNELS],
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
            array_channels: plan.array_channels,
            inputs_set: 0,
            inputs_clear: 0,
            inputs_sent: 0,
            inputs_frozen: None,
            sync_period: None,
            last_rpdo: None,
            rx_map: [Mapping::default(); 4],
            tx_map: [Mapping::default(); 4],
            tx_state: [TxState::new(0); 4],
            rx_buf: [RxBuf::EMPTY; 4],
            fb_drive: DriveFeedback {
                status: StatusWord {
                    state: DriveState::NotReady,
                    warning: false,
                    limited: false,
                    pressure_ok: true,
                },
                seq: 0,
                position: 0,
                pressure_a: 0,
                pressure_b: 0,
                faults: FaultBits(0),
            },
            fb_sensor: SensorFeedback {
                seq: 0,
                inputs: IoInputs(0),
                accel: [0; 3],
                pose: [0; 6],
            },
            fb_accel: SensorAccel {
                seq: 0,
                channels: 0,
                angular: [0; 3],
                specimen: [0; MAX_SPECIMEN_CHANNELS],
            },
            fb_array: ArrayAccel {
                seq: 0,
                channels: [0; MAX_ARRAY_LINK_CHANNELS],
            },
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
        self.od_set(od::SPECIMEN_CHANNELS, u32::from(self.specimen_channels));
        self.rebuild_mappings();
        self.tx_state = [TxState::new(now); 4];
        self.rx_buf = [RxBuf::EMPTY; 4];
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
        pdo::find(&self.od, a).and_then(|i| self.od.get(i))
    }

    fn od_value(&self, index: u16, sub: u8) -> u32 {
        pdo::value(&self.od, index, sub)
    }

    /// Sets an existing entry (the value cut to its size); absent entries are left alone.
    fn od_set(&mut self, a: ObjAddr, value: u32) {
        if let Some(e) = pdo::find(&self.od, a).and_then(|i| self.od.get_mut(i)) {
            e.value = pdo::masked(value, e.size);
        }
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
        let v = self.od_value(pdo::comm_index(dir, num), 1);
        if v & pdo::INVALID != 0 {
            None
        } else {
            Some((v & 0x7FF) as u16)
        }
    }

    fn transmission_type(&self, dir: PdoDir, num: u8) -> u32 {
        self.od_value(pdo::comm_index(dir, num), 2)
    }

    fn mapping(&self, dir: PdoDir, num: u8) -> Mapping {
        let maps = match dir {
            PdoDir::Rx => &self.rx_map,
            PdoDir::Tx => &self.tx_map,
        };
        maps.get(usize::from(num)).copied().unwrap_or_default()
    }

    /// True if the mapping object of PDO `num` holds the own default mapping for the current
    /// command mode and bus kind.
    fn mapping_is_own(&self, dir: PdoDir, num: u8) -> bool {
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

    /// Resolves the mapping of one PDO from its mapping object (after a write to it or to the
    /// control mode). A mapping the checks would refuse (never stored) resolves empty.
    fn rebuild_mapping(&mut self, dir: PdoDir, num: u8) {
        let mi = pdo::map_index(dir, num);
        let count = self.od_value(mi, 0);
        let mut m = Mapping::resolve(&self.od, dir, mi, count).unwrap_or_default();
        m.own = self.mapping_is_own(dir, num);
        let maps = match dir {
            PdoDir::Rx => &mut self.rx_map,
            PdoDir::Tx => &mut self.tx_map,
        };
        if let Some(slot) = maps.get_mut(usize::from(num)) {
            *slot = m;
        }
    }

    fn rebuild_mappings(&mut self) {
        for num in 0..4 {
            self.rebuild_mapping(PdoDir::Rx, num);
            self.rebuild_mapping(PdoDir::Tx, num);
        }
    }

    fn sdo(&mut self, now: Nanos, data: &[u8; 8]) -> SdoResponse {
        self.stats.sdo_requests += 1;
        match sdo::parse_request(data) {
            SdoRequest::Upload(a) => match self.od_get(a) {
                Some(e) => SdoResponse::Uploaded {
                    addr: a,
                    value: e.value,
                    size: e.size,
                },
                // The data types dummy entries map: their length in bits (CiA 301).
                None if a.sub == 0 && od::dummy_bits(a.index).is_some() => SdoResponse::Uploaded {
                    addr: a,
                    value: u32::from(od::dummy_bits(a.index).unwrap_or(0)),
                    size: 4,
                },
                None => SdoResponse::Abort {
                    addr: a,
                    code: self.missing(a),
                },
            },
            SdoRequest::Download { addr, value, size } => {
                match self.write(now, addr, value, size) {
                    Ok(()) => SdoResponse::Downloaded(addr),
                    Err(code) => SdoResponse::Abort { addr, code },
                }
            }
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

    /// An SDO download: access and length, then the CiA 301 rules of the PDO parameters, the
    /// control mode's range and state; then the value is stored and acted on.
    fn write(&mut self, now: Nanos, a: ObjAddr, value: u32, size: u8) -> Result<(), u32> {
        if a.sub == 0 && od::dummy_bits(a.index).is_some() {
            return Err(abort::READ_ONLY);
        }
        let e = *self.od_get(a).ok_or_else(|| self.missing(a))?;
        if e.access != Access::Rw {
            return Err(abort::READ_ONLY);
        }
        if e.size != size {
            return Err(abort::LENGTH);
        }
        let param = pdo::pdo_param(a.index);
        match param {
            Some((Param::Comm, dir, num)) => self.check_comm(dir, num, a.sub, value)?,
            Some((Param::Map, dir, num)) => self.check_map(dir, num, a.sub, value)?,
            None => {}
        }
        if a == od::CONTROL_MODE {
            if value != 1 && value != 9 {
                return Err(abort::RANGE);
            }
            if matches!(self.state, DriveState::Active | DriveState::Hold) {
                return Err(abort::STATE);
            }
        }
        let was_valid = param
            .and_then(|(_, dir, num)| self.pdo_cob(dir, num))
            .is_some();
        self.od_set(a, value);
        match param {
            Some((Param::Map, dir, num)) => self.rebuild_mapping(dir, num),
            Some((Param::Comm, dir, num)) => {
                let now_valid = self.pdo_cob(dir, num).is_some();
                if (a.sub == 1 && now_valid != was_valid) || a.sub == 2 {
                    // A PDO made valid or invalid, or given another type, starts afresh.
                    if dir == PdoDir::Tx {
                        if let Some(st) = self.tx_state.get_mut(usize::from(num)) {
                            *st = TxState::new(now);
                        }
                    } else if let Some(b) = self.rx_buf.get_mut(usize::from(num)) {
                        b.full = false;
                    }
                }
            }
            None if a == od::CONTROL_MODE => self.rebuild_mappings(),
            None => self.application_write(a),
        }
        Ok(())
    }

    /// Sub-index `sub` of the communication parameter of PDO `num` takes `value`.
    fn check_comm(&self, dir: PdoDir, num: u8, sub: u8, value: u32) -> Result<(), u32> {
        let valid = self.pdo_cob(dir, num).is_some();
        match sub {
            1 => pdo::check_cob_id(
                self.od_value(pdo::comm_index(dir, num), 1),
                value,
                self.mapping(dir, num).bytes,
                od::pdo_max_bytes(self.fd),
            ),
            2 if !pdo::transmission_type_supported(value) => Err(abort::RANGE),
            // CiA 301: the inhibit time is not changed while the PDO exists.
            3 if valid => Err(abort::STATE),
            _ => Ok(()),
        }
    }

    /// Sub-index `sub` of the mapping parameter of PDO `num` takes `value` (CiA 301: PDO
    /// invalid, sub 0 = 0, entries, sub 0 = n, valid again).
    fn check_map(&self, dir: PdoDir, num: u8, sub: u8, value: u32) -> Result<(), u32> {
        if self.pdo_cob(dir, num).is_some() {
            return Err(abort::STATE);
        }
        let mi = pdo::map_index(dir, num);
        if sub == 0 {
            if value > u32::from(od::mapping_capacity(self.role)) {
                return Err(abort::MAP_LEN);
            }
            let m = Mapping::resolve(&self.od, dir, mi, value)?;
            if m.bytes > od::pdo_max_bytes(self.fd) {
                return Err(abort::MAP_LEN);
            }
            return Ok(());
        }
        if self.od_value(mi, 0) != 0 {
            return Err(abort::STATE);
        }
        if value != 0 {
            pdo::entry_slot(&self.od, dir, value)?;
        }
        Ok(())
    }

    /// The application acts on a command object written by SDO (as on an RPDO): the drive's
    /// control word and set-points become its next command, the I/O node's outputs switch.
    fn application_write(&mut self, a: ObjAddr) {
        match self.role {
            NodeRole::Drive(_) => {
                if matches!(
                    (a.index, a.sub),
                    (0x6040, 0) | (0x6300, 1) | (0x6380, 1) | (0x6390, 1)
                ) {
                    self.pending = Some(self.command_from_od());
                }
            }
            NodeRole::SensorIo => {
                if a == (ObjAddr {
                    index: 0x6200,
                    sub: 1,
                }) {
                    self.io_outputs = self.outputs_from_od();
                }
            }
        }
    }

    /// The drive command the dictionary's command objects hold (control word 0x6040, spool
    /// set-point 0x6300:01 or position/force 0x6380:01/0x6390:01 by the control mode,
    /// sequence 0x2001:01); the spool set-point limited to ±100 %, as a valve limits it.
    fn command_from_od(&self) -> DriveCommand {
        let fs = profile::SPOOL_FULL_SCALE;
        let setpoint = match self.mode() {
            CommandMode::Spool => {
                Setpoint::Spool((self.od_value(0x6300, 1) as u16 as i16).clamp(-fs, fs))
            }
            CommandMode::PositionForce => Setpoint::PositionForce {
                position: self.od_value(0x6380, 1) as i32,
                force: self.od_value(0x6390, 1) as i32,
            },
        };
        DriveCommand {
            control: ControlWord(self.od_value(0x6040, 0) as u16),
            seq: self.od_value(0x2001, 1) as u8,
            setpoint,
        }
    }

    fn outputs_from_od(&self) -> IoOutputs {
        let defined = IoOutputs::LOW_PRESSURE_STAGE
            | IoOutputs::HIGH_PRESSURE_STAGE
            | IoOutputs::DUMP_VALVE_CLOSED;
        IoOutputs(self.od_value(0x6200, 1) as u8 & defined)
    }

    /// Keeps the dictionary's command objects in step with a command the own decoder
    /// accepted, so an SDO read or a foreign TPDO mapping sees it.
    fn store_command(&mut self, c: &DriveCommand) {
        let at = |index, sub| ObjAddr { index, sub };
        self.od_set(at(0x6040, 0), u32::from(c.control.0));
        self.od_set(at(0x2001, 1), u32::from(c.seq));
        match c.setpoint {
            Setpoint::Spool(s) => self.od_set(at(0x6300, 1), u32::from(s as u16)),
            Setpoint::PositionForce { position, force } => {
                self.od_set(at(0x6380, 1), position as u32);
                self.od_set(at(0x6390, 1), force as u32);
            }
        }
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
                        Some(NmtCommand::Start) => {
                            if self.nmt != NmtState::Operational {
                                // The PDOs start afresh: type counters, event timers, and
                                // an event-driven TPDO goes out once with its current data.
                                self.tx_state = [TxState::new(now); 4];
                            }
                            self.nmt = NmtState::Operational
                        }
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
                let r = self.sdo(now, &data);
                out.push(sdo::response_frame(self.cobs.sdo_tx, &r));
            }
            // A write may have changed what an event-driven TPDO maps.
            self.event_tpdos(now, &mut out);
            return out;
        }
        if self.nmt != NmtState::Operational {
            return out;
        }
        if cob == self.sync_cob {
            self.on_sync(now, &mut out);
            return out;
        }
        if let Some(num) = (0..4u8).find(|n| self.pdo_cob(PdoDir::Rx, *n) == Some(cob)) {
            self.on_rpdo(num, now, frame);
            self.event_tpdos(now, &mut out);
        }
        out
    }

    /// An RPDO on PDO `num`: the own decoder for the own default mapping (command latched at
    /// the next SYNC, as ever), else the mapped objects are written — at once for types
    /// 254/255, at the next SYNC for the synchronous types 0..=240 — and acted on.
    fn on_rpdo(&mut self, num: u8, now: Nanos, frame: &CanFrame) {
        let m = self.mapping(PdoDir::Rx, num);
        if m.own {
            match num {
                0 => self.on_rpdo1(now, frame),
                _ => self.on_rpdo2(frame),
            }
            return;
        }
        if m.len() == 0 {
            return;
        }
        let data = frame.payload();
        if data.len() < m.bytes {
            let message = match self.role {
                NodeRole::Drive(_) => MessageKind::DriveCommand,
                NodeRole::SensorIo => MessageKind::IoCommand,
            };
            return self.reject(DecodeError::WrongLength {
                node: self.role,
                message,
                expected: m.bytes,
                got: data.len(),
            });
        }
        if self.transmission_type(PdoDir::Rx, num) >= 254 {
            m.unpack(&mut self.od, data);
            self.apply_rpdo(now);
        } else if let Some(buf) = self.rx_buf.get_mut(usize::from(num)) {
            if let Some(to) = buf.data.get_mut(..data.len()) {
                to.copy_from_slice(data);
            }
            buf.full = true;
        }
    }

    /// The objects a foreign RPDO mapping wrote become the node's command.
    fn apply_rpdo(&mut self, now: Nanos) {
        match self.role {
            NodeRole::Drive(_) => {
                self.pending = Some(self.command_from_od());
                self.last_rpdo = Some(now);
            }
            NodeRole::SensorIo => {
                self.io_outputs = self.outputs_from_od();
                self.syncs_without_rpdo = 0;
            }
        }
        self.stats.rpdo_ok += 1;
    }

    /// Synchronous RPDOs received since the last SYNC take effect now.
    fn apply_synchronous_rpdos(&mut self, now: Nanos) {
        for num in 0..4u8 {
            let Some(buf) = self.rx_buf.get_mut(usize::from(num)) else {
                continue;
            };
            if !buf.full {
                continue;
            }
            buf.full = false;
            let data = buf.data;
            let m = self.mapping(PdoDir::Rx, num);
            m.unpack(&mut self.od, &data);
            self.apply_rpdo(now);
        }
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
                        self.store_command(&c);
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
                        self.od_set(
                            ObjAddr {
                                index: 0x2001,
                                sub: 1,
                            },
                            u32::from(c.seq),
                        );
                        self.od_set(
                            ObjAddr {
                                index: 0x6200,
                                sub: 1,
                            },
                            u32::from(c.outputs.0),
                        );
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
                    } else {
                        return;
                    }
                } else {
                    return;
                }
                self.od_set(
                    ObjAddr {
                        index: 0x6390,
                        sub: 1,
                    },
                    force as u32,
                );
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
        self.apply_synchronous_rpdos(now);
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
        if self.pdo_cob(PdoDir::Tx, 0).is_some() {
            // One sequence number per SYNC (TPDO1 and TPDO2 of one SYNC carry the same).
            self.tx_seq = self.tx_seq.wrapping_add(1);
        }
        self.publish();
        self.sync_tpdos(now, out);
        self.event_tpdos(now, out);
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

    /// This SYNC's feedback: computed once, kept for the own encoders and written to the
    /// dictionary (status word, position, pressures, fault bits, sequence counter; the
    /// sensor/I/O node's inputs, accelerations and pose), which SDO reads and foreign TPDO
    /// mappings serve.
    fn publish(&mut self) {
        let at = |index, sub| ObjAddr { index, sub };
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
                self.fb_drive = fb;
                self.od_set(at(0x6041, 0), u32::from(fb.status.bits()));
                self.od_set(at(0x2001, 2), u32::from(fb.seq));
                self.od_set(at(0x6381, 1), fb.position as u32);
                self.od_set(at(0x6382, 1), u32::from(fb.pressure_a));
                self.od_set(at(0x6382, 2), u32::from(fb.pressure_b));
                self.od_set(at(0x2002, 0), u32::from(fb.faults.0));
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
                let fitted = usize::from(self.array_channels).min(MAX_ARRAY_LINK_CHANNELS);
                let mut r = ArrayAccel {
                    seq: self.tx_seq,
                    channels: [0; MAX_ARRAY_LINK_CHANNELS],
                };
                if let Some(e) = self.external_sensor {
                    for (to, from) in r.channels.iter_mut().zip(&e.array).take(fitted) {
                        *to = *from;
                    }
                }
                self.fb_sensor = s;
                self.fb_accel = a;
                self.fb_array = r;
                self.od_set(at(0x2001, 2), u32::from(s.seq));
                self.od_set(at(0x6000, 1), u32::from(s.inputs.0));
                for (k, v) in (1u8..).zip(s.accel) {
                    self.od_set(at(0x2100, k), u32::from(v as u16));
                }
                for (k, v) in (1u8..).zip(s.pose) {
                    self.od_set(at(0x2101, k), v as u32);
                }
                for (k, v) in (1u8..).zip(a.angular) {
                    self.od_set(at(0x2102, k), u32::from(v as u16));
                }
                for (k, v) in (1u8..).zip(a.specimen) {
                    self.od_set(at(0x2103, k), u32::from(v as u16));
                }
                for (k, v) in (1u8..).zip(r.channels) {
                    self.od_set(at(0x2105, k), u32::from(v as u16));
                }
            }
        }
    }

    /// The TPDOs this SYNC triggers: type 0 when its data changed since it was last sent,
    /// types 1..=240 on every n-th SYNC; 254/255 never on SYNC ([`Device::event_tpdos`]).
    fn sync_tpdos(&mut self, now: Nanos, out: &mut FrameBuf) {
        for num in 0..4u8 {
            if self.pdo_cob(PdoDir::Tx, num).is_none() {
                continue;
            }
            let due = match self.transmission_type(PdoDir::Tx, num) {
                0 => self.tpdo_changed(num),
                n @ 1..=240 => match self.tx_state.get_mut(usize::from(num)) {
                    Some(st) => {
                        st.syncs += 1;
                        let due = st.syncs >= n;
                        if due {
                            st.syncs = 0;
                        }
                        due
                    }
                    None => false,
                },
                _ => false,
            };
            if due {
                self.send_tpdo(num, now, out);
            }
        }
    }

    /// The event-driven TPDOs (types 254/255): sent when the mapped data changed since the
    /// last transmission (the first time, once with the current data) or when the event
    /// timer (0x18xx:05, ms, 0 = off) elapsed, never sooner than the inhibit time
    /// (0x18xx:03, 100 µs) after the last one. Checked after every frame the node acts on and
    /// on every [`Device::tick`].
    fn event_tpdos(&mut self, now: Nanos, out: &mut FrameBuf) {
        if self.nmt != NmtState::Operational {
            return;
        }
        for num in 0..4u8 {
            if self.pdo_cob(PdoDir::Tx, num).is_none()
                || self.transmission_type(PdoDir::Tx, num) < 254
            {
                continue;
            }
            let ci = pdo::comm_index(PdoDir::Tx, num);
            let inhibit = Nanos::from(self.od_value(ci, 3)) * 100_000;
            let timer = Nanos::from(self.od_value(ci, 5)) * 1_000_000;
            let Some(st) = self.tx_state.get(usize::from(num)).copied() else {
                continue;
            };
            if st
                .last_sent
                .is_some_and(|t| now.saturating_sub(t) < inhibit)
            {
                continue;
            }
            let timer_due = timer > 0 && now.saturating_sub(st.timer_from) >= timer;
            if timer_due || self.tpdo_changed(num) {
                self.send_tpdo(num, now, out);
            }
        }
    }

    /// The mapped data of TPDO `num` (sequence counter left out) differs from what it last
    /// sent, or it has sent nothing yet.
    fn tpdo_changed(&self, num: u8) -> bool {
        let mut now = [0u8; 64];
        let len = self.mapping(PdoDir::Tx, num).pack(&self.od, &mut now, true);
        match self.tx_state.get(usize::from(num)).and_then(|st| st.sent) {
            Some((sent, n)) => n != len || sent.get(..len) != now.get(..len),
            None => true,
        }
    }

    /// Sends TPDO `num`: the own encoder's frame for the own default mapping, else the
    /// mapped objects packed from the dictionary. A TPDO with nothing mapped sends nothing.
    fn send_tpdo(&mut self, num: u8, now: Nanos, out: &mut FrameBuf) {
        let Some(cob) = self.pdo_cob(PdoDir::Tx, num) else {
            return;
        };
        let m = self.mapping(PdoDir::Tx, num);
        if m.len() == 0 {
            return;
        }
        let mut buf = [0u8; 64];
        let len = if m.own {
            self.own_tpdo(num, &mut buf)
        } else {
            Some(m.pack(&self.od, &mut buf, false))
        };
        let Some(len) = len else {
            return;
        };
        self.push_pdo(out, cob, &buf, len);
        let mut sent = [0u8; 64];
        let n = m.pack(&self.od, &mut sent, true);
        if let Some(st) = self.tx_state.get_mut(usize::from(num)) {
            st.last_sent = Some(now);
            st.timer_from = now;
            st.sent = Some((sent, n));
        }
    }

    /// The own encoders' frame for TPDO `num` from this SYNC's feedback (`None` if the
    /// encoder refuses the values or has no frame of that number).
    fn own_tpdo(&self, num: u8, buf: &mut [u8; 64]) -> Option<usize> {
        match self.role {
            NodeRole::Drive(_) => {
                let mut second = [0u8; 64];
                let (l1, l2) = profile::encode_drive_feedback(
                    self.role,
                    &self.fb_drive,
                    self.fd,
                    buf,
                    &mut second,
                )
                .ok()?;
                match num {
                    0 => Some(l1),
                    _ => {
                        *buf = second;
                        (l2 > 0).then_some(l2)
                    }
                }
            }
            NodeRole::SensorIo => match num {
                0 => profile::encode_sensor_feedback(self.role, &self.fb_sensor, buf).ok(),
                1 => profile::encode_sensor_accel(self.role, &self.fb_accel, buf).ok(),
                // No array channels configured: the node sends no TPDO3.
                _ if self.array_channels == 0 => None,
                _ => {
                    profile::encode_array_accel(self.role, &self.fb_array, self.array_channels, buf)
                        .ok()
                }
            },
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
        self.event_tpdos(now, &mut out);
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
