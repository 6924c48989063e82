//! Master side (the controller): NMT master, SYNC producer, heartbeat producer and consumer,
//! cyclic PDO exchange with bookkeeping of misses, stale frames and state changes, and SDO
//! commissioning outside the cycle. [`Network`] runs several buses at once, one transport each.
//!
//! Real-time contract: `start_cycle`, `on_frame`, `poll`, `finish_cycle`, the setters and
//! getters are real-time safe (no allocation, no lock, no panic). `new`, `nmt` and
//! `commission` are not: they allocate and wait.
// The control cycle runs this module's code: no panicking indexing, unwrap or expect.
#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used)]

use crate::clock::Nanos;
use crate::codec::{
    master_heartbeat_frame, nmt_frame, sync_frame, BusCodec, Decoded, Emcy, NmtCommand, NmtState,
    MASTER_NODE_ID,
};
use crate::config::{BusPlan, NetworkPlan, NodePlan};
use crate::error::DecodeError;
use crate::frame::CanFrame;
use crate::message::MessageKind;
use crate::node::{Actuator, NodeRole};
use crate::od::{self, PdoDir};
use crate::profile::{
    self, ArrayAccel, CommandMode, ControlWord, DriveCommand, DriveFeedback, DriveState,
    DriveTarget, IoCommand, IoOutputs, SensorAccel, SensorFeedback, Setpoint,
};
use crate::sdo::{self, ObjAddr, SdoError, SdoResponse};
use crate::transport::{BusState, Received, Transport, TransportError, TransportErrorKind};

/// Something the cycle noticed; read them with [`BusMaster::pop_event`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MasterEvent {
    /// A node sent a boot-up message: it reset and must be commissioned again.
    BootUp(NodeRole),
    /// A node's heartbeat did not arrive within the timeout.
    HeartbeatLost(NodeRole),
    /// A node's heartbeat is back.
    HeartbeatBack(NodeRole),
    /// A node reports an emergency.
    Emcy(NodeRole, Emcy),
    /// A drive changed state.
    DriveState {
        /// Which drive.
        actuator: Actuator,
        /// Previous state (None before the first feedback).
        from: Option<DriveState>,
        /// New state.
        to: DriveState,
    },
    /// A frame was rejected.
    Decode(DecodeError),
    /// The bus state changed.
    Bus(BusState),
    /// Two nodes answer on one node's TPDO1 COB-ID: in two consecutive cycles it arrived
    /// more than once with sequence counters out of order (one behind, or one skipping
    /// ahead) or with the same counter and other bytes. A node answers a SYNC exactly once; a
    /// frame merely late arrives with its counter in order, and one received twice (CAN's
    /// double reception) with the same counter and bytes.
    DuplicateTpdo(NodeRole),
}

/// Consecutive cycles of duplicate evidence before [`MasterEvent::DuplicateTpdo`].
const DUPLICATE_CYCLES: u8 = 2;

/// FNV-1a over a payload (allocation-free): tells two frames' bytes apart.
fn payload_sum(p: &[u8]) -> u32 {
    p.iter().fold(0x811c_9dc5u32, |h, b| {
        (h ^ u32::from(*b)).wrapping_mul(0x0100_0193)
    })
}

const EVENTS: usize = 64;

/// Fixed-capacity event ring; overflow drops the newest and is counted.
#[derive(Debug, Clone)]
struct EventRing {
    buf: [Option<MasterEvent>; EVENTS],
    head: usize,
    len: usize,
    dropped: u64,
}

impl EventRing {
    fn new() -> Self {
        EventRing {
            buf: [None; EVENTS],
            head: 0,
            len: 0,
            dropped: 0,
        }
    }
    fn push(&mut self, e: MasterEvent) {
        if self.len == EVENTS {
            self.dropped += 1;
            return;
        }
        // `% EVENTS` keeps the index inside `buf`, so a slot is always found.
        if let Some(slot) = self.buf.get_mut((self.head + self.len) % EVENTS) {
            *slot = Some(e);
            self.len += 1;
        }
    }
    fn pop(&mut self) -> Option<MasterEvent> {
        if self.len == 0 {
            return None;
        }
        let e = self.buf.get_mut(self.head).and_then(Option::take);
        self.head = (self.head + 1) % EVENTS;
        self.len -= 1;
        e
    }
}

/// Per-node bookkeeping.
#[derive(Debug, Clone)]
struct Slot {
    plan: NodePlan,
    /// NMT state the node last reported (heartbeat), or the one last commanded until then.
    nmt: Option<NmtState>,
    /// NMT state the master last commanded; RPDOs go to nodes commanded operational.
    commanded: Option<NmtState>,
    last_hb: Option<Nanos>,
    hb_lost: bool,
    needs_commissioning: bool,
    target: DriveTarget,
    setpoint: Setpoint,
    reset: bool,
    drive: Option<DriveFeedback>,
    state: Option<DriveState>,
    sensor: Option<SensorFeedback>,
    sensor_accel: Option<SensorAccel>,
    array_accel: Option<ArrayAccel>,
    /// TPDO1 arrived this cycle.
    fresh: bool,
    /// TPDO2 arrived this cycle (nodes that send two, [`two_tpdos`]).
    fresh2: bool,
    /// TPDO3 (the raw array channels) arrived this cycle (a sensor node with
    /// `array_channels` > 0).
    fresh3: bool,
    missed: u64,
    /// TPDO1 frames seen since the last SYNC (accepted or rejected as stale), and whether a
    /// counter among them was out of order.
    tpdo1_frames: u8,
    tpdo1_disorder: bool,
    /// FNV-1a sum of the last accepted TPDO1's payload.
    tpdo1_sum: u32,
    /// Consecutive cycles with more than one TPDO1 out of order.
    duplicate_cycles: u8,
}

/// Counters of one bus.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MasterStats {
    /// Cycles run.
    pub cycles: u64,
    /// Cycles in which at least one node's feedback was missing.
    pub incomplete_cycles: u64,
    /// Feedback frames missing, all nodes.
    pub missed_frames: u64,
    /// Frames rejected by the decoder (stale ones included).
    pub decode_errors: u64,
    /// Stale or repeated frames.
    pub stale: u64,
    /// Sends that failed (TX queue full counted here too).
    pub tx_errors: u64,
    /// Events dropped because the ring was full.
    pub events_dropped: u64,
}

/// What one cycle produced.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CycleReport {
    /// Bit `i` set: node `i` of the bus sent no (complete) feedback this cycle.
    pub missing: u16,
    /// Latest feedback arrival after the SYNC was sent, ns (round trip of the slowest node).
    pub rtt_max_ns: u64,
    /// Earliest feedback arrival after the SYNC, ns.
    pub rtt_min_ns: u64,
}

/// Identity object 0x1018 of a node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Identity {
    /// Vendor id.
    pub vendor: u32,
    /// Product code.
    pub product: u32,
    /// Revision.
    pub revision: u32,
    /// Serial number.
    pub serial: u32,
}

/// Master of one bus.
#[derive(Debug, Clone)]
pub struct BusMaster {
    bus: usize,
    fd: bool,
    mode: CommandMode,
    codec: BusCodec,
    slots: Vec<Slot>,
    sync_cob: u16,
    seq: u8,
    hb_period_ns: u64,
    hb_timeout_ns: u64,
    next_hb: Nanos,
    sync_at: Nanos,
    report: CycleReport,
    bus_state: BusState,
    io_outputs: IoOutputs,
    events: EventRing,
    stats: MasterStats,
}

impl BusMaster {
    /// The master of bus `bus` of a validated plan. Not real-time safe.
    pub fn new(net: &NetworkPlan, bus: &BusPlan) -> BusMaster {
        let slots = bus
            .nodes
            .iter()
            .map(|n| Slot {
                plan: n.clone(),
                nmt: None,
                commanded: None,
                last_hb: None,
                hb_lost: false,
                needs_commissioning: true,
                target: DriveTarget::Init,
                setpoint: match net.mode {
                    CommandMode::Spool => Setpoint::Spool(0),
                    CommandMode::PositionForce => Setpoint::PositionForce {
                        position: 0,
                        force: 0,
                    },
                },
                reset: false,
                drive: None,
                state: None,
                sensor: None,
                sensor_accel: None,
                array_accel: None,
                fresh: false,
                fresh2: false,
                fresh3: false,
                missed: 0,
                tpdo1_frames: 0,
                tpdo1_disorder: false,
                tpdo1_sum: 0,
                duplicate_cycles: 0,
            })
            .collect();
        BusMaster {
            bus: bus.index,
            fd: bus.is_fd(),
            mode: net.mode,
            codec: BusCodec::new(bus, net.mode, net.sync_cob_id),
            slots,
            sync_cob: net.sync_cob_id,
            seq: 0,
            hb_period_ns: u64::from(net.heartbeat_period_ms) * 1_000_000,
            hb_timeout_ns: u64::from(net.heartbeat_timeout_ms) * 1_000_000,
            next_hb: 0,
            sync_at: 0,
            report: CycleReport::default(),
            bus_state: BusState::ErrorActive,
            io_outputs: IoOutputs(0),
            events: EventRing::new(),
            stats: MasterStats::default(),
        }
    }

    /// Index of this bus in the deployment.
    pub fn bus_index(&self) -> usize {
        self.bus
    }

    /// COB-IDs this master receives (for kernel filters).
    pub fn accepted_cob_ids(&self) -> Vec<u16> {
        let mut v = Vec::new();
        for s in &self.slots {
            let c = s.plan.cobs;
            v.extend([c.emcy, c.heartbeat, c.sdo_tx, c.tpdo[0], c.tpdo[1]]);
            // The sensor node's raw array channels (TPDO3), when the deployment carries them:
            // a kernel filter without it drops every such frame before the master sees it.
            if s.plan.role == NodeRole::SensorIo && s.plan.array_channels > 0 {
                v.push(c.tpdo[2]);
            }
        }
        v
    }

    /// Nodes on this bus, in order.
    pub fn nodes(&self) -> impl Iterator<Item = &NodePlan> {
        self.slots.iter().map(|s| &s.plan)
    }

    fn slot(&self, role: NodeRole) -> Option<&Slot> {
        self.slots.iter().find(|s| s.plan.role == role)
    }

    fn slot_mut(&mut self, role: NodeRole) -> Option<&mut Slot> {
        self.slots.iter_mut().find(|s| s.plan.role == role)
    }

    /// Sets a drive's target state and setpoint for the next cycles; false if not on this bus.
    pub fn set_drive(&mut self, a: Actuator, target: DriveTarget, setpoint: Setpoint) -> bool {
        match self.slot_mut(NodeRole::Drive(a)) {
            Some(s) => {
                s.target = target;
                s.setpoint = setpoint;
                true
            }
            None => false,
        }
    }

    /// Asks a drive to reset its fault (the R bit goes high for one cycle).
    pub fn reset_fault(&mut self, a: Actuator) {
        if let Some(s) = self.slot_mut(NodeRole::Drive(a)) {
            s.reset = true;
        }
    }

    /// Sets the sensor/I/O node's outputs.
    pub fn set_io_outputs(&mut self, o: IoOutputs) {
        self.io_outputs = o;
    }

    /// Latest feedback of a drive.
    pub fn feedback(&self, a: Actuator) -> Option<DriveFeedback> {
        self.slot(NodeRole::Drive(a)).and_then(|s| s.drive)
    }

    /// Latest state of a drive.
    pub fn drive_state(&self, a: Actuator) -> Option<DriveState> {
        self.slot(NodeRole::Drive(a)).and_then(|s| s.state)
    }

    /// Latest sensor feedback.
    pub fn sensor(&self) -> Option<SensorFeedback> {
        self.slot(NodeRole::SensorIo).and_then(|s| s.sensor)
    }

    /// Latest sensor accelerations (TPDO2: angular and specimen), with the configured channel
    /// count (a frame with another count is rejected and leaves this unchanged).
    pub fn sensor_accel(&self) -> Option<SensorAccel> {
        self.slot(NodeRole::SensorIo).and_then(|s| s.sensor_accel)
    }

    /// The sensor/I/O node's latest raw array channels (TPDO3), if it sends them.
    pub fn array_accel(&self) -> Option<ArrayAccel> {
        self.slot(NodeRole::SensorIo).and_then(|s| s.array_accel)
    }

    /// Latest NMT state a node reported.
    pub fn nmt_state(&self, role: NodeRole) -> Option<NmtState> {
        self.slot(role).and_then(|s| s.nmt)
    }

    /// Bus time a node's last heartbeat arrived (`None` before its first), ns.
    pub fn last_heartbeat(&self, role: NodeRole) -> Option<Nanos> {
        self.slot(role).and_then(|s| s.last_hb)
    }

    /// Nodes that reset (boot-up seen) or were never configured.
    pub fn needs_commissioning(&self) -> impl Iterator<Item = NodeRole> + '_ {
        self.slots
            .iter()
            .filter(|s| s.needs_commissioning)
            .map(|s| s.plan.role)
    }

    /// Missed feedback frames of a node.
    pub fn missed(&self, role: NodeRole) -> u64 {
        self.slot(role).map(|s| s.missed).unwrap_or(0)
    }

    /// Feedback frames known lost: sequence counters that jumped ahead, summed.
    pub fn sequence_gaps(&self) -> u64 {
        self.codec.skipped()
    }

    /// Counters.
    pub fn stats(&self) -> MasterStats {
        MasterStats {
            events_dropped: self.events.dropped,
            ..self.stats
        }
    }

    /// Next event.
    pub fn pop_event(&mut self) -> Option<MasterEvent> {
        self.events.pop()
    }

    fn send<T: Transport>(&mut self, t: &mut T, f: &CanFrame) -> Result<(), TransportError> {
        match t.send(f) {
            Ok(()) => Ok(()),
            Err(e) if e.kind == TransportErrorKind::TxQueueFull => {
                self.stats.tx_errors += 1;
                Ok(())
            }
            Err(e) => {
                self.stats.tx_errors += 1;
                Err(e)
            }
        }
    }

    /// Sends the master heartbeat when due, SYNC, then every RPDO. Real-time safe.
    pub fn start_cycle<T: Transport>(
        &mut self,
        t: &mut T,
        now: Nanos,
    ) -> Result<(), TransportError> {
        self.sync_and_heartbeat(t, now)?;
        self.send_commands(t)
    }

    fn sync_and_heartbeat<T: Transport>(
        &mut self,
        t: &mut T,
        now: Nanos,
    ) -> Result<(), TransportError> {
        let st = t.bus_state();
        if st != self.bus_state {
            self.bus_state = st;
            self.events.push(MasterEvent::Bus(st));
        }
        for s in &mut self.slots {
            s.fresh = false;
            s.fresh2 = false;
            s.fresh3 = false;
            if s.tpdo1_frames > 1 && s.tpdo1_disorder {
                s.duplicate_cycles = s.duplicate_cycles.saturating_add(1);
                if s.duplicate_cycles == DUPLICATE_CYCLES {
                    self.events.push(MasterEvent::DuplicateTpdo(s.plan.role));
                }
            } else {
                s.duplicate_cycles = 0;
            }
            s.tpdo1_frames = 0;
            s.tpdo1_disorder = false;
        }
        self.report = CycleReport {
            missing: 0,
            rtt_max_ns: 0,
            rtt_min_ns: u64::MAX,
        };
        if now >= self.next_hb {
            self.send(t, &master_heartbeat_frame(NmtState::Operational))?;
            self.next_hb = now + self.hb_period_ns;
        }
        self.sync_at = t.now();
        self.send(t, &sync_frame(self.sync_cob))?;
        self.seq = self.seq.wrapping_add(1);
        Ok(())
    }

    /// Sends the master heartbeat when due and SYNC, no RPDOs: the first half of
    /// [`BusMaster::start_cycle`] for a cycle that sends its commands after the control
    /// update ([`BusMaster::send_commands`]), so the drives apply them at the next SYNC.
    /// Real-time safe.
    pub fn begin_cycle<T: Transport>(
        &mut self,
        t: &mut T,
        now: Nanos,
    ) -> Result<(), TransportError> {
        self.sync_and_heartbeat(t, now)
    }

    /// Sends every node's RPDO with the current targets and setpoints. Real-time safe.
    pub fn send_commands<T: Transport>(&mut self, t: &mut T) -> Result<(), TransportError> {
        let (fd, seq) = (self.fd, self.seq);
        for i in 0..self.slots.len() {
            let Some(s) = self.slots.get_mut(i) else {
                break;
            };
            // The commanded state, not the reported one: a heartbeat sent just before the node
            // acted on NMT start still says pre-operational, and arrives after the command.
            if s.commanded != Some(NmtState::Operational) || s.needs_commissioning {
                continue;
            }
            let role = s.plan.role;
            let cobs = s.plan.cobs;
            let mut b1 = [0u8; 64];
            let mut b2 = [0u8; 64];
            let (l1, l2) = match role {
                NodeRole::Drive(_) => {
                    let mut cw = ControlWord::for_target(s.target);
                    if s.reset {
                        cw.0 |= ControlWord::RESET_FAULT;
                        s.reset = false;
                    }
                    let cmd = DriveCommand {
                        control: cw,
                        seq,
                        setpoint: s.setpoint,
                    };
                    match profile::encode_drive_command(role, &cmd, fd, &mut b1, &mut b2) {
                        Ok(l) => l,
                        Err(_) => continue,
                    }
                }
                NodeRole::SensorIo => {
                    match profile::encode_io_command(
                        role,
                        &IoCommand {
                            seq,
                            outputs: self.io_outputs,
                        },
                        &mut b1,
                    ) {
                        Ok(l) => (l, 0),
                        Err(_) => continue,
                    }
                }
            };
            // The encoders return lengths within their 64-byte buffers.
            if let Some(f) = b1
                .get(..l1)
                .and_then(|p| CanFrame::new_for_bus(cobs.rpdo[0], p, fd))
            {
                self.send(t, &f)?;
            }
            if l2 > 0 {
                if let Some(f) = b2
                    .get(..l2)
                    .and_then(|p| CanFrame::new_for_bus(cobs.rpdo[1], p, fd))
                {
                    self.send(t, &f)?;
                }
            }
        }
        Ok(())
    }

    fn expects_feedback(&self, s: &Slot) -> bool {
        s.nmt == Some(NmtState::Operational) && !s.needs_commissioning && !s.hb_lost
    }

    fn complete_slot(&self, s: &Slot) -> bool {
        feedback_complete(self.fd, s)
    }

    /// True when every node that should answer this cycle has.
    pub fn cycle_complete(&self) -> bool {
        self.slots
            .iter()
            .all(|s| !self.expects_feedback(s) || self.complete_slot(s))
    }

    /// Handles one received frame. Real-time safe.
    pub fn on_frame(&mut self, r: &Received) {
        let skipped = self.codec.skipped();
        let d = match self.codec.decode(&r.frame) {
            Ok(d) => d,
            Err(e) => {
                self.stats.decode_errors += 1;
                if let DecodeError::StaleSequence {
                    node,
                    message,
                    last,
                    got,
                } = e
                {
                    self.stats.stale += 1;
                    if matches!(
                        message,
                        MessageKind::DriveFeedback | MessageKind::SensorFeedback
                    ) {
                        // The same counter and the same bytes again is CAN's double
                        // reception of one frame (a retransmission after a late error), not
                        // a second node; the same counter with other bytes is.
                        let same = got == last
                            && self
                                .slot(node)
                                .is_some_and(|s| s.tpdo1_sum == payload_sum(r.frame.payload()));
                        self.note_tpdo1(node, !same);
                    }
                }
                self.events.push(MasterEvent::Decode(e));
                return;
            }
        };
        let rtt = r.at.saturating_sub(self.sync_at);
        match d {
            Decoded::Heartbeat { node, state } => {
                let hb_lost;
                if let Some(s) = self.slot_mut(node) {
                    s.last_hb = Some(r.at);
                    s.nmt = Some(state);
                    hb_lost = s.hb_lost;
                    s.hb_lost = false;
                    if state == NmtState::BootUp {
                        s.needs_commissioning = true;
                        s.commanded = None;
                        s.drive = None;
                        s.state = None;
                    }
                } else {
                    return;
                }
                if state == NmtState::BootUp {
                    self.codec.reset_sequence(node);
                    self.events.push(MasterEvent::BootUp(node));
                } else if hb_lost {
                    self.events.push(MasterEvent::HeartbeatBack(node));
                }
            }
            Decoded::Emcy { node, emcy } => self.events.push(MasterEvent::Emcy(node, emcy)),
            Decoded::DriveFeedback { actuator, feedback } => {
                self.note_rtt(rtt);
                let ahead = self.codec.skipped() != skipped;
                self.note_tpdo1(NodeRole::Drive(actuator), ahead);
                self.accepted_tpdo1(NodeRole::Drive(actuator), r.frame.payload());
                let mut change = None;
                let fd = self.fd;
                if let Some(s) = self.slot_mut(NodeRole::Drive(actuator)) {
                    // On classic CAN pressures and faults come in TPDO2; keep the last ones.
                    s.drive = Some(match (fd, s.drive) {
                        (false, Some(p)) => DriveFeedback {
                            pressure_a: p.pressure_a,
                            pressure_b: p.pressure_b,
                            faults: p.faults,
                            ..feedback
                        },
                        _ => feedback,
                    });
                    s.fresh = true;
                    if s.state != Some(feedback.status.state) {
                        change = Some((s.state, feedback.status.state));
                        s.state = Some(feedback.status.state);
                    }
                }
                if let Some((from, to)) = change {
                    self.events
                        .push(MasterEvent::DriveState { actuator, from, to });
                }
            }
            Decoded::DrivePressure {
                actuator,
                pressure_a,
                pressure_b,
                faults,
                ..
            } => {
                if let Some(s) = self.slot_mut(NodeRole::Drive(actuator)) {
                    if let Some(fb) = &mut s.drive {
                        fb.pressure_a = pressure_a;
                        fb.pressure_b = pressure_b;
                        fb.faults = faults;
                    }
                    s.fresh2 = true;
                }
            }
            Decoded::SensorFeedback(sf) => {
                self.note_rtt(rtt);
                let ahead = self.codec.skipped() != skipped;
                self.note_tpdo1(NodeRole::SensorIo, ahead);
                self.accepted_tpdo1(NodeRole::SensorIo, r.frame.payload());
                if let Some(s) = self.slot_mut(NodeRole::SensorIo) {
                    s.sensor = Some(sf);
                    s.fresh = true;
                }
            }
            Decoded::SensorAccel(sa) => {
                if let Some(s) = self.slot_mut(NodeRole::SensorIo) {
                    s.sensor_accel = Some(sa);
                    s.fresh2 = true;
                }
            }
            Decoded::ArrayAccel(aa) => {
                if let Some(s) = self.slot_mut(NodeRole::SensorIo) {
                    s.array_accel = Some(aa);
                    s.fresh3 = true;
                }
            }
            _ => {}
        }
    }

    /// Counts a TPDO1 of `node` since the last SYNC; `disorder`: its counter was out of order
    /// or its bytes conflict with the accepted frame of the same counter.
    fn note_tpdo1(&mut self, node: NodeRole, disorder: bool) {
        if let Some(s) = self.slot_mut(node) {
            s.tpdo1_frames = s.tpdo1_frames.saturating_add(1);
            s.tpdo1_disorder |= disorder;
        }
    }

    /// Remembers the accepted TPDO1's bytes (their sum) to tell a frame received twice from
    /// a second node's.
    fn accepted_tpdo1(&mut self, node: NodeRole, payload: &[u8]) {
        if let Some(s) = self.slot_mut(node) {
            s.tpdo1_sum = payload_sum(payload);
        }
    }

    fn note_rtt(&mut self, rtt: u64) {
        self.report.rtt_max_ns = self.report.rtt_max_ns.max(rtt);
        self.report.rtt_min_ns = self.report.rtt_min_ns.min(rtt);
    }

    /// Receives until the cycle is complete or `deadline`. Real-time safe.
    pub fn poll<T: Transport>(&mut self, t: &mut T, deadline: Nanos) -> Result<(), TransportError> {
        while !self.cycle_complete() {
            match t.recv(deadline)? {
                Some(r) => self.on_frame(&r),
                None => break,
            }
        }
        // Drain whatever else is already there (heartbeats, EMCY) without waiting.
        while let Some(r) = t.try_recv()? {
            self.on_frame(&r);
        }
        Ok(())
    }

    /// Closes the cycle: counts missing feedback, checks heartbeat timeouts. Real-time safe.
    pub fn finish_cycle(&mut self, now: Nanos) -> CycleReport {
        self.stats.cycles += 1;
        let mut missing = 0u16;
        let timeout = self.hb_timeout_ns;
        let fd = self.fd;
        let mut lost: [Option<NodeRole>; 16] = [None; 16];
        for (i, s) in self.slots.iter_mut().enumerate() {
            let expects =
                s.nmt == Some(NmtState::Operational) && !s.needs_commissioning && !s.hb_lost;
            if expects && !feedback_complete(fd, s) {
                missing |= 1 << i.min(15);
                s.missed += 1;
                self.stats.missed_frames += 1;
            }
            if let Some(t) = s.last_hb {
                if !s.hb_lost && now.saturating_sub(t) > timeout {
                    s.hb_lost = true;
                    if let Some(slot) = lost.get_mut(i) {
                        *slot = Some(s.plan.role);
                    }
                }
            }
        }
        for role in lost.into_iter().flatten() {
            // A node that was away long enough wraps its counter; start its sequence afresh.
            self.codec.reset_sequence(role);
            self.events.push(MasterEvent::HeartbeatLost(role));
        }
        if missing != 0 {
            self.stats.incomplete_cycles += 1;
        }
        self.report.missing = missing;
        if self.report.rtt_min_ns == u64::MAX {
            self.report.rtt_min_ns = 0;
        }
        self.report
    }

    /// Sends an NMT command to one node (`Some`) or all (`None`). Not part of the cycle.
    pub fn nmt<T: Transport>(
        &mut self,
        t: &mut T,
        cmd: NmtCommand,
        node: Option<NodeRole>,
    ) -> Result<(), TransportError> {
        let target = match node {
            Some(r) => match self.slot(r) {
                Some(s) => s.plan.id.get(),
                None => return Ok(()),
            },
            None => 0,
        };
        t.send(&nmt_frame(cmd, target))?;
        // The node's next heartbeat confirms it; until then the master assumes the command took.
        let assumed = match cmd {
            NmtCommand::Start => Some(NmtState::Operational),
            NmtCommand::Stop => Some(NmtState::Stopped),
            NmtCommand::EnterPreOperational => Some(NmtState::PreOperational),
            NmtCommand::ResetNode | NmtCommand::ResetCommunication => None,
        };
        for s in &mut self.slots {
            if node.is_none_or(|r| r == s.plan.role) {
                s.commanded = assumed;
                if let Some(a) = assumed {
                    s.nmt = Some(a);
                }
            }
        }
        Ok(())
    }

    fn sdo_client(&self, role: NodeRole, timeout_ns: u64) -> Result<SdoClient, SdoError> {
        match self.slot(role) {
            Some(s) => Ok(SdoClient {
                node: role,
                rx: s.plan.cobs.sdo_rx,
                tx: s.plan.cobs.sdo_tx,
                timeout_ns,
            }),
            None => Err(SdoError::Transport {
                node: role,
                kind: TransportErrorKind::Os(19),
            }),
        }
    }

    /// Reads one object of a node over SDO (expedited upload). An abort is
    /// [`SdoError::Abort`] with the server's code. Not real-time safe; never inside the cycle.
    pub fn sdo_read<T: Transport>(
        &mut self,
        t: &mut T,
        role: NodeRole,
        addr: ObjAddr,
        timeout_ns: u64,
    ) -> Result<u32, SdoError> {
        let mut c = self.sdo_client(role, timeout_ns)?;
        c.read(t, addr, self)
    }

    /// Writes one object of a node over SDO (expedited download of `size` = 1, 2 or 4 bytes).
    /// Not real-time safe; never inside the cycle.
    #[allow(clippy::too_many_arguments)]
    pub fn sdo_write<T: Transport>(
        &mut self,
        t: &mut T,
        role: NodeRole,
        addr: ObjAddr,
        value: u32,
        size: u8,
        timeout_ns: u64,
    ) -> Result<(), SdoError> {
        let mut c = self.sdo_client(role, timeout_ns)?;
        c.write(t, addr, value, size, self)
    }

    /// Commissions one node over SDO: reads its identity, writes and reads back the PDO
    /// mapping and communication parameters, the control mode and heartbeat times. Not
    /// real-time safe; never call it inside the cycle. In-memory devices answer from their own
    /// transport ([`crate::transport::mem::WithPeers`]).
    pub fn commission<T: Transport>(
        &mut self,
        t: &mut T,
        role: NodeRole,
        timeout_ns: u64,
        hb_period_ms: u16,
        hb_timeout_ms: u16,
    ) -> Result<Identity, SdoError> {
        let mut c = self.sdo_client(role, timeout_ns)?;
        let Some(plan) = self.slot(role).map(|s| s.plan.clone()) else {
            return Err(SdoError::Transport {
                node: role,
                kind: TransportErrorKind::Os(19),
            });
        };
        let mut id = [0u32; 4];
        for (i, v) in id.iter_mut().enumerate() {
            *v = c.read(
                t,
                ObjAddr {
                    index: 0x1018,
                    sub: i as u8 + 1,
                },
                self,
            )?;
        }
        if let NodeRole::Drive(_) = role {
            c.write_check(
                t,
                od::CONTROL_MODE,
                od::control_mode_code(self.mode),
                1,
                self,
            )?;
        }
        let (set, _) = od::pdo_set(role, self.mode, self.fd);
        for spec in set.iter().flatten() {
            let cobs = match spec.dir {
                PdoDir::Rx => &plan.cobs.rpdo,
                PdoDir::Tx => &plan.cobs.tpdo,
            };
            // `od::pdo_set` numbers the PDOs 0 and 1 and a node has four of each, so this
            // error is never returned.
            let Some(&cob) = cobs.get(usize::from(spec.num)) else {
                return Err(SdoError::Transport {
                    node: role,
                    kind: TransportErrorKind::Os(22),
                });
            };
            let comm = |sub| ObjAddr {
                index: spec.comm_index(),
                sub,
            };
            let mapa = |sub| ObjAddr {
                index: spec.map_index(),
                sub,
            };
            c.write(t, comm(1), 0x8000_0000 | u32::from(cob), 4, self)?;
            c.write_check(t, comm(2), 1, 1, self)?;
            c.write(t, mapa(0), 0, 1, self)?;
            for (i, e) in spec.entries.iter().enumerate() {
                c.write_check(t, mapa(i as u8 + 1), *e, 4, self)?;
            }
            c.write_check(t, mapa(0), spec.entries.len() as u32, 1, self)?;
            c.write_check(t, comm(1), u32::from(cob), 4, self)?;
        }
        c.write_check(
            t,
            ObjAddr {
                index: 0x1016,
                sub: 1,
            },
            (u32::from(MASTER_NODE_ID) << 16) | u32::from(hb_timeout_ms),
            4,
            self,
        )?;
        c.write_check(
            t,
            ObjAddr {
                index: 0x1017,
                sub: 0,
            },
            u32::from(hb_period_ms),
            2,
            self,
        )?;
        if let Some(s) = self.slot_mut(role) {
            s.needs_commissioning = false;
        }
        self.codec.reset_sequence(role);
        Ok(Identity {
            vendor: id[0],
            product: id[1],
            revision: id[2],
            serial: id[3],
        })
    }
}

/// True if the node answers each SYNC with two TPDOs: a drive on classic CAN (feedback and
/// pressures) and the sensor/I/O node (feedback and accelerations).
/// The node's feedback of this cycle is whole: TPDO1, TPDO2 where it sends two, TPDO3 where
/// the sensor node sends the raw array channels.
fn feedback_complete(fd: bool, s: &Slot) -> bool {
    s.fresh && (!two_tpdos(fd, s.plan.role) || s.fresh2) && (s.plan.array_channels == 0 || s.fresh3)
}

fn two_tpdos(fd: bool, role: NodeRole) -> bool {
    match role {
        NodeRole::Drive(_) => !fd,
        NodeRole::SensorIo => true,
    }
}

struct SdoClient {
    node: NodeRole,
    rx: u16,
    tx: u16,
    timeout_ns: u64,
}

impl SdoClient {
    fn transfer<T: Transport>(
        &mut self,
        t: &mut T,
        req: CanFrame,
        a: ObjAddr,
        m: &mut BusMaster,
    ) -> Result<SdoResponse, SdoError> {
        let node = self.node;
        t.send(&req)
            .map_err(|e| SdoError::Transport { node, kind: e.kind })?;
        let deadline = t.now() + self.timeout_ns;
        loop {
            let step = (t.now() + 1_000_000).min(deadline);
            match t
                .recv(step)
                .map_err(|e| SdoError::Transport { node, kind: e.kind })?
            {
                Some(r) if r.frame.cob_id() == self.tx => {
                    if let Ok(d) = <[u8; 8]>::try_from(r.frame.payload()) {
                        if let Some(resp) = sdo::parse_response(&d) {
                            let at = match resp {
                                SdoResponse::Uploaded { addr, .. }
                                | SdoResponse::Downloaded(addr)
                                | SdoResponse::Abort { addr, .. } => addr,
                            };
                            if at == a {
                                return Ok(resp);
                            }
                        }
                    }
                }
                // Heartbeats and the like keep the master's books while commissioning runs.
                Some(r) => m.on_frame(&r),
                None if t.now() >= deadline => return Err(SdoError::Timeout { node, addr: a }),
                None => {}
            }
        }
    }

    fn read<T: Transport>(
        &mut self,
        t: &mut T,
        a: ObjAddr,
        m: &mut BusMaster,
    ) -> Result<u32, SdoError> {
        match self.transfer(t, sdo::upload_request(self.rx, a), a, m)? {
            SdoResponse::Uploaded { value, .. } => Ok(value),
            SdoResponse::Abort { code, .. } => Err(SdoError::Abort {
                node: self.node,
                addr: a,
                code,
            }),
            SdoResponse::Downloaded(_) => Err(SdoError::Abort {
                node: self.node,
                addr: a,
                code: sdo::abort::UNKNOWN_COMMAND,
            }),
        }
    }

    fn write<T: Transport>(
        &mut self,
        t: &mut T,
        a: ObjAddr,
        v: u32,
        size: u8,
        m: &mut BusMaster,
    ) -> Result<(), SdoError> {
        match self.transfer(t, sdo::download_request(self.rx, a, v, size), a, m)? {
            SdoResponse::Downloaded(_) => Ok(()),
            SdoResponse::Abort { code, .. } => Err(SdoError::Abort {
                node: self.node,
                addr: a,
                code,
            }),
            SdoResponse::Uploaded { .. } => Err(SdoError::Abort {
                node: self.node,
                addr: a,
                code: sdo::abort::UNKNOWN_COMMAND,
            }),
        }
    }

    fn write_check<T: Transport>(
        &mut self,
        t: &mut T,
        a: ObjAddr,
        v: u32,
        size: u8,
        m: &mut BusMaster,
    ) -> Result<(), SdoError> {
        self.write(t, a, v, size, m)?;
        let got = self.read(t, a, m)?;
        if got != v {
            return Err(SdoError::Mismatch {
                node: self.node,
                addr: a,
                expected: v,
                got,
            });
        }
        Ok(())
    }
}

/// Frames one pass of [`Network::cycle`] reads from one bus before it looks at the others.
pub const DRAIN_PER_PASS: usize = 32;

/// Several buses at once, each with its own master and transport.
#[derive(Debug)]
pub struct Network<T: Transport> {
    /// Masters and transports, in bus order.
    buses: Vec<(BusMaster, T)>,
}

impl<T: Transport> Network<T> {
    /// Number of buses.
    pub fn len(&self) -> usize {
        self.buses.len()
    }

    /// True without buses.
    pub fn is_empty(&self) -> bool {
        self.buses.is_empty()
    }

    /// Bus `i`'s master.
    pub fn master(&self, i: usize) -> Option<&BusMaster> {
        self.buses.get(i).map(|(m, _)| m)
    }

    /// Bus `i`'s master, mutable.
    pub fn master_mut(&mut self, i: usize) -> Option<&mut BusMaster> {
        self.buses.get_mut(i).map(|(m, _)| m)
    }

    /// Bus `i`'s transport.
    pub fn transport(&self, i: usize) -> Option<&T> {
        self.buses.get(i).map(|(_, t)| t)
    }

    /// Bus `i`'s transport, mutable.
    pub fn transport_mut(&mut self, i: usize) -> Option<&mut T> {
        self.buses.get_mut(i).map(|(_, t)| t)
    }

    /// Bus `i`'s master and transport.
    pub fn bus_mut(&mut self, i: usize) -> Option<(&mut BusMaster, &mut T)> {
        self.buses.get_mut(i).map(|(m, t)| (m, t))
    }

    /// Every bus's master and transport, in bus order.
    pub fn buses(&self) -> impl Iterator<Item = (&BusMaster, &T)> {
        self.buses.iter().map(|(m, t)| (m, t))
    }

    /// Every bus's master and transport, mutable, in bus order.
    pub fn buses_mut(&mut self) -> impl Iterator<Item = (&mut BusMaster, &mut T)> {
        self.buses.iter_mut().map(|(m, t)| (m, t))
    }

    /// The clock all transports share (the first bus's), ns.
    pub fn now(&self) -> Nanos {
        self.buses.first().map_or(0, |(_, t)| t.now())
    }

    /// The read half of a cycle that writes after its control update: SYNC (no RPDOs) on
    /// every bus, feedback until all buses are complete or `deadline`, then the books, as
    /// [`Network::cycle`] does. Follow it with [`Network::send_commands`]. Real-time safe given
    /// a real-time transport.
    pub fn exchange(
        &mut self,
        deadline: Nanos,
        reports: &mut [CycleReport],
    ) -> Result<(), TransportError> {
        for (m, t) in &mut self.buses {
            let now = t.now();
            m.begin_cycle(t, now)?;
        }
        self.collect(deadline, reports)
    }

    /// The write half: every bus's RPDOs with the targets and setpoints set since the last
    /// SYNC; the drives apply them at the next SYNC. Real-time safe.
    pub fn send_commands(&mut self) -> Result<(), TransportError> {
        for (m, t) in &mut self.buses {
            m.send_commands(t)?;
        }
        Ok(())
    }

    /// Pairs each bus of `plan` with its transport (in order). Not real-time safe.
    pub fn new(plan: &NetworkPlan, transports: Vec<T>) -> Network<T> {
        Network {
            buses: plan
                .buses
                .iter()
                .map(|b| BusMaster::new(plan, b))
                .zip(transports)
                .collect(),
        }
    }

    /// The master that has this actuator's drive.
    pub fn master_of(&mut self, a: Actuator) -> Option<&mut BusMaster> {
        self.buses
            .iter_mut()
            .map(|(m, _)| m)
            .find(|m| m.slot(NodeRole::Drive(a)).is_some())
    }

    /// One cycle on every bus: SYNC + RPDOs everywhere, then feedback until all buses are
    /// complete or `deadline`, then the books. Real-time safe given a real-time transport.
    ///
    /// Non-blocking against the deadline: each pass drains every bus without waiting (at most
    /// [`DRAIN_PER_PASS`] frames per bus, so a babbling node cannot hold the loop), then waits
    /// once over all sockets ([`Transport::wait_any`], one ppoll(2)) until a frame arrives or
    /// the deadline passes. All transports of a network share one clock.
    pub fn cycle(
        &mut self,
        deadline: Nanos,
        reports: &mut [CycleReport],
    ) -> Result<(), TransportError> {
        for (m, t) in &mut self.buses {
            let now = t.now();
            m.start_cycle(t, now)?;
        }
        self.collect(deadline, reports)
    }

    fn collect(
        &mut self,
        deadline: Nanos,
        reports: &mut [CycleReport],
    ) -> Result<(), TransportError> {
        loop {
            for (m, t) in &mut self.buses {
                for _ in 0..DRAIN_PER_PASS {
                    match t.try_recv()? {
                        Some(r) => m.on_frame(&r),
                        None => break,
                    }
                }
            }
            if self.buses.iter().all(|(m, _)| m.cycle_complete()) {
                break;
            }
            let Some((_, first)) = self.buses.first() else {
                break;
            };
            if first.now() >= deadline {
                break;
            }
            T::wait_any(self.buses.iter().map(|(_, t)| t), deadline)?;
        }
        for (i, (m, t)) in self.buses.iter_mut().enumerate() {
            let now = t.now();
            let r = m.finish_cycle(now);
            if let Some(slot) = reports.get_mut(i) {
                *slot = r;
            }
        }
        Ok(())
    }
}
