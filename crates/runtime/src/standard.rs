//! The standard profile behind the [`Hardware`] seam: vendor CiA 408 valve electronics, CiA
//! 406 position sensors and CiA 401 / 404 I/O modules, configured by SDO from the deployment's
//! [`StdPlan`] and run over one [`StdBus`] per bus.
//!
//! - commissioning (not real-time): NMT reset and boot-up, device type 0x1000 and identity
//!   0x1018 compared with the deployment, valves set to bus mode (0x6042 = 1, read back),
//!   control mode 0x6043 and hold set-point 0x6314:01 = 0, every PDO mapped from standard
//!   objects only (disable, transmission type 1, map, enable, each read back), heartbeat
//!   producer 0x1017 and consumer 0x1016, NMT start;
//! - `read`: SYNC on every bus, TPDOs collected until the deadline, decoded to SI
//!   (`offset + scale · count`), fresh when received after this period's SYNC; the valve's
//!   status word decoded as CiA 408 flags (undefined patterns are a fault);
//! - `write`: control word from the target (the R bit pulsed while a valve is in a fault
//!   state and the target is not ACTIVE: CiA 408 resets a fault on R's rising edge), spool
//!   set-points, I/O outputs.
//!
//! There is no platform pose sensor: [`Hardware::platform_sensor`] is false and
//! `m.platform.fresh` stays false; the engine estimates the pose by FK of the lengths.
//!
//! Real-time contract of `read`, `write` and `poll_event`: no allocation, no lock, no panic;
//! `read` waits only until its deadline. The module denies `unwrap`, `expect` and indexing.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use core::fmt;

use shaketable_canbus::clock::Nanos;
use shaketable_canbus::codec::NmtCommand;
use shaketable_canbus::profile::{DriveState, DriveTarget, IoInputs, IoOutputs};
use shaketable_canbus::sdo::ObjAddr;
use shaketable_canbus::standard::cia::{self, ControlWord, StatusFlags, StatusWord};
use shaketable_canbus::standard::eds::Direction;
use shaketable_canbus::standard::master::{Handle, StdBus, StdEvent};
use shaketable_canbus::standard::plan::{PdoLayout, Signal, StdPlan, StdProfile};
use shaketable_canbus::standard::sdo_client::{SdoClient, SdoClientError};
use shaketable_canbus::transport::{BusState, Transport, TransportError};
use shaketable_canbus::{Actuator, NodeRole};
use shaketable_kinematics::PerActuator;
use shaketable_motion::io::{Commands, Measurements};

use crate::hardware::{
    node_index, BusFault, Commissioning, Hardware, HardwareEvent, Nmt, NodeHealth, ReadStatus,
    NODES,
};

const MS: Nanos = 1_000_000;
const PENDING: usize = 16;

/// Why commissioning a standard device failed: the node, the object and the value.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum StdCommissionError {
    /// A bus failed.
    Transport {
        /// Bus index.
        bus: usize,
        /// What failed.
        error: TransportError,
    },
    /// Nodes that sent no boot-up after the reset.
    NoBootUp {
        /// Their names.
        missing: Vec<String>,
        /// How long was waited, ms.
        timeout_ms: u64,
    },
    /// An SDO transfer failed (its abort code decoded).
    Sdo {
        /// Node name.
        node: String,
        /// The transfer's error (node id, object, abort code).
        error: SdoClientError,
    },
    /// The device refused a value commissioning wrote (its SDO abort decoded).
    Refused {
        /// Node name.
        node: String,
        /// What was written.
        what: &'static str,
        /// The value, as written (a mapping entry decoded).
        value: String,
        /// The transfer's error (node id, object, abort code).
        error: SdoClientError,
    },
    /// The device disagrees with the deployment.
    Mismatch {
        /// Node name.
        node: String,
        /// The object read.
        object: ObjAddr,
        /// What it is ("vendor id", "mapping entry", …).
        what: &'static str,
        /// What the deployment (or the write) expects.
        expected: String,
        /// What the device holds.
        found: String,
    },
}

impl fmt::Display for StdCommissionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StdCommissionError::Transport { bus, error } => write!(f, "bus {bus}: {error}"),
            StdCommissionError::NoBootUp {
                missing,
                timeout_ms,
            } => write!(
                f,
                "no boot-up from {} within {timeout_ms} ms (powered, on the bus and node id \
                 the deployment names?)",
                missing.join(", ")
            ),
            StdCommissionError::Sdo { node, error } => write!(f, "node {node}: {error}"),
            StdCommissionError::Refused {
                node,
                what,
                value,
                error,
            } => write!(f, "node {node}: writing {what} {value}: {error}"),
            StdCommissionError::Mismatch {
                node,
                object,
                what,
                expected,
                found,
            } => write!(
                f,
                "node {node}, object {object} ({what}): expected {expected}, the device has \
                 {found}"
            ),
        }
    }
}

impl std::error::Error for StdCommissionError {}

/// What commissioning read from a node's identity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Identity {
    /// 0x1000.
    pub device_type: u32,
    /// 0x1018:01.
    pub vendor_id: u32,
    /// 0x1018:02.
    pub product_code: u32,
    /// 0x1018:03, if readable.
    pub revision: Option<u32>,
    /// 0x1018:04, if readable.
    pub serial: Option<u32>,
    /// Commissioning time of the node (SDO part), ns.
    pub commission_ns: Nanos,
}

/// A located signal: bus and handle.
#[derive(Debug, Clone, Copy)]
struct At {
    bus: usize,
    h: Handle,
    sig: Signal,
}

#[derive(Debug, Clone, Copy)]
struct ActuatorAt {
    status: Option<(usize, Handle)>,
    control: Option<(usize, Handle)>,
    spool: Option<At>,
    spool_actual: Option<At>,
    position: Option<At>,
    pressure_a: Option<At>,
    pressure_b: Option<At>,
}

/// The standard CiA 408 / 406 / 401 profile over `T`.
pub struct StandardProfile<T: Transport> {
    plan: StdPlan,
    buses: Vec<StdBus<T>>,
    acts: [ActuatorAt; 6],
    inputs: Option<At>,
    outputs: Option<At>,
    /// Last valve state decoded per actuator (for state-change events and the fault reset).
    last_state: PerActuator<Option<DriveState>>,
    /// The R bit sent last cycle per actuator.
    reset_bit: PerActuator<bool>,
    pending: [Option<HardwareEvent>; PENDING],
    pending_len: usize,
    identities: Vec<Option<Identity>>,
    sdo_timeout_ns: Nanos,
}

/// The runtime's node behind device `node` (plan index) of a standard deployment: the drive of
/// the actuator whose valve or position sensor it is, else the sensor/I/O node.
pub fn role_of(plan: &StdPlan, node: usize) -> NodeRole {
    for (a, s) in Actuator::ALL.into_iter().zip(&plan.actuators) {
        if s.valve == node || s.position.node == node {
            return NodeRole::Drive(a);
        }
    }
    NodeRole::SensorIo
}

impl<T: Transport> StandardProfile<T> {
    /// The profile of `plan` on `transports` (one per bus, in the plan's bus order). Not
    /// real-time.
    pub fn new(plan: StdPlan, transports: Vec<T>) -> StandardProfile<T> {
        let buses: Vec<StdBus<T>> = transports
            .into_iter()
            .enumerate()
            .map(|(i, t)| StdBus::new(&plan, i, t))
            .collect();
        let locate = |sig: &Signal, rx: bool| -> Option<At> {
            let bus = plan.nodes.get(sig.node)?.bus;
            let h = buses
                .get(bus)?
                .locate(&plan, sig.node, sig.index, sig.sub, rx)?;
            Some(At { bus, h, sig: *sig })
        };
        let obj = |node: usize, o: cia::Obj, rx: bool| -> Option<(usize, Handle)> {
            let bus = plan.nodes.get(node)?.bus;
            let h = buses.get(bus)?.locate(&plan, node, o.index, o.sub, rx)?;
            Some((bus, h))
        };
        let mut acts = [ActuatorAt {
            status: None,
            control: None,
            spool: None,
            spool_actual: None,
            position: None,
            pressure_a: None,
            pressure_b: None,
        }; 6];
        for (slot, s) in acts.iter_mut().zip(&plan.actuators) {
            *slot = ActuatorAt {
                status: obj(s.valve, cia::STATUS_WORD, false),
                control: obj(s.valve, cia::CONTROL_WORD, true),
                spool: locate(&s.spool, true),
                spool_actual: s.spool_actual.as_ref().and_then(|x| locate(x, false)),
                position: locate(&s.position, false),
                pressure_a: locate(&s.pressure_a, false),
                pressure_b: locate(&s.pressure_b, false),
            };
        }
        let inputs = locate(&plan.io.inputs, false);
        let outputs = locate(&plan.io.outputs, true);
        let n = plan.nodes.len();
        StandardProfile {
            plan,
            buses,
            acts,
            inputs,
            outputs,
            last_state: PerActuator([None; 6]),
            reset_bit: PerActuator([false; 6]),
            pending: [None; PENDING],
            pending_len: 0,
            identities: vec![None; n],
            sdo_timeout_ns: 500 * MS,
        }
    }

    /// The plan.
    pub fn plan(&self) -> &StdPlan {
        &self.plan
    }

    /// What commissioning read from each node (plan order; `None` before commissioning).
    pub fn identities(&self) -> &[Option<Identity>] {
        &self.identities
    }

    /// SDO timeout per request (default 500 ms).
    pub fn with_sdo_timeout(mut self, ns: Nanos) -> Self {
        self.sdo_timeout_ns = ns;
        self
    }

    fn push(&mut self, e: HardwareEvent) {
        if let Some(s) = self.pending.get_mut(self.pending_len) {
            *s = Some(e);
            self.pending_len += 1;
        }
    }

    fn wait_boot_ups(&mut self, timeout_ns: Nanos) -> Result<(), StdCommissionError> {
        let n = self.plan.nodes.len();
        let mut booted = vec![false; n];
        let t0 = self.now();
        for (bi, b) in self.buses.iter_mut().enumerate() {
            b.nmt(NmtCommand::ResetNode, 0)
                .map_err(|error| StdCommissionError::Transport { bus: bi, error })?;
        }
        while booted.iter().any(|b| !*b) {
            for (bi, b) in self.buses.iter_mut().enumerate() {
                let now = b.transport().now();
                b.recv_one(now + MS)
                    .map_err(|error| StdCommissionError::Transport { bus: bi, error })?;
                while let Some(e) = b.poll_event() {
                    if let StdEvent::BootUp { node } = e {
                        if let Some(x) = booted.get_mut(node) {
                            *x = true;
                        }
                    }
                }
            }
            if self.now() > t0 + timeout_ns {
                return Err(StdCommissionError::NoBootUp {
                    missing: self
                        .plan
                        .nodes
                        .iter()
                        .zip(&booted)
                        .filter(|(_, b)| !**b)
                        .map(|(n, _)| n.name.clone())
                        .collect(),
                    timeout_ms: timeout_ns / MS,
                });
            }
        }
        Ok(())
    }

    fn commission_node(
        &mut self,
        i: usize,
        c: &Commissioning,
    ) -> Result<Identity, StdCommissionError> {
        let Some(n) = self.plan.nodes.get(i) else {
            return Err(StdCommissionError::NoBootUp {
                missing: vec![format!("node #{i}")],
                timeout_ms: 0,
            });
        };
        let n = n.clone();
        let Some(bus) = self.buses.get_mut(n.bus) else {
            return Err(StdCommissionError::NoBootUp {
                missing: vec![n.name.clone()],
                timeout_ms: 0,
            });
        };
        let t = bus.transport_mut();
        let t0 = t.now();
        let sdo = SdoClient {
            node: n.node_id,
            timeout_ns: self.sdo_timeout_ns,
        };
        let name = n.name.clone();
        let sdo_err = |error: SdoClientError| StdCommissionError::Sdo {
            node: name.clone(),
            error,
        };
        let mismatch = |object: ObjAddr, what: &'static str, expected: String, found: String| {
            StdCommissionError::Mismatch {
                node: n.name.clone(),
                object,
                what,
                expected,
                found,
            }
        };
        let a = |o: cia::Obj| ObjAddr {
            index: o.index,
            sub: o.sub,
        };
        let read = |t: &mut T, o: ObjAddr| sdo.upload_u32(t, o).map_err(sdo_err);
        let hex = |v: u32| format!("0x{v:08X}");
        // Identity.
        let device_type = read(t, a(cia::DEVICE_TYPE))?;
        if device_type != n.device_type {
            return Err(mismatch(
                a(cia::DEVICE_TYPE),
                "device type",
                hex(n.device_type),
                hex(device_type),
            ));
        }
        let vendor_id = read(t, a(cia::VENDOR_ID))?;
        if vendor_id != n.vendor_id {
            return Err(mismatch(
                a(cia::VENDOR_ID),
                "vendor id",
                hex(n.vendor_id),
                hex(vendor_id),
            ));
        }
        let product_code = read(t, a(cia::PRODUCT_CODE))?;
        if product_code != n.product_code {
            return Err(mismatch(
                a(cia::PRODUCT_CODE),
                "product code",
                hex(n.product_code),
                hex(product_code),
            ));
        }
        let revision = match n.revision {
            Some(r) => {
                let v = read(t, a(cia::REVISION))?;
                if v != r {
                    return Err(mismatch(a(cia::REVISION), "revision", hex(r), hex(v)));
                }
                Some(v)
            }
            None => sdo.upload_u32(t, a(cia::REVISION)).ok(),
        };
        let serial = sdo.upload_u32(t, a(cia::SERIAL)).ok();
        let write = |t: &mut T, o: ObjAddr, v: u32, size: usize| {
            sdo.download_u32(t, o, v, size).map_err(sdo_err)
        };
        let write_check = |t: &mut T, o: ObjAddr, v: u32, size: usize, what: &'static str| {
            sdo.download_u32(t, o, v, size).map_err(|error| {
                let value = if what == "mapping entry" {
                    format!(
                        "0x{v:08X} (object 0x{:04X}:{:02X}, {} bits)",
                        v >> 16,
                        (v >> 8) & 0xFF,
                        v & 0xFF
                    )
                } else {
                    format!("0x{v:X}")
                };
                StdCommissionError::Refused {
                    node: n.name.clone(),
                    what,
                    value,
                    error,
                }
            })?;
            let back = read(t, o)?;
            let mask = if size >= 4 {
                u32::MAX
            } else {
                (1u32 << (8 * size)) - 1
            };
            if back & mask != v & mask {
                return Err(mismatch(
                    o,
                    what,
                    format!("{v} (written)"),
                    back.to_string(),
                ));
            }
            Ok(())
        };
        // The valve: set-point via bus, its control mode, a safe hold set-point.
        if n.profile == StdProfile::Cia408 {
            write(t, a(cia::DEVICE_MODE), cia::DEVICE_MODE_BUS as u32, 1)?;
            let mode = read(t, a(cia::DEVICE_MODE))? as u8 as i8;
            if mode != cia::DEVICE_MODE_BUS {
                return Err(mismatch(
                    a(cia::DEVICE_MODE),
                    "device mode: the valve stays in local mode and would ignore the bus \
                     set-point 0x6300",
                    "1 (set-point via bus)".into(),
                    mode.to_string(),
                ));
            }
            if let Some(m) = n.control_mode {
                write_check(t, a(cia::CONTROL_MODE), m as u8 as u32, 1, "control mode")?;
            }
            write_check(
                t,
                a(cia::SPOOL_HOLD_SET_POINT),
                0,
                2,
                "spool hold set-point",
            )?;
        }
        // PDO maps, standard objects only.
        for (dir, layouts) in [(Direction::Tx, &n.tpdos), (Direction::Rx, &n.rpdos)] {
            let count = n.eds.pdo_count(dir).min(4);
            for num in 0..count {
                let comm = |s: u8| ObjAddr {
                    index: dir.comm_index(num),
                    sub: s,
                };
                let map = |s: u8| ObjAddr {
                    index: dir.map_index(num),
                    sub: s,
                };
                let layout: Option<&PdoLayout> = layouts.iter().find(|l| u16::from(l.num) == num);
                let cob = read(t, comm(1))?;
                write_check(
                    t,
                    comm(1),
                    cob | cia::PDO_INVALID,
                    4,
                    "PDO COB-ID (disable)",
                )?;
                let Some(l) = layout else {
                    continue;
                };
                write_check(
                    t,
                    comm(2),
                    u32::from(cia::TRANSMISSION_SYNC_EVERY),
                    1,
                    "transmission type",
                )?;
                write_check(
                    t,
                    map(0),
                    0,
                    1,
                    "number of mapped objects (0 while mapping)",
                )?;
                for (k, e) in l.entries.iter().enumerate() {
                    let sub = u8::try_from(k + 1).unwrap_or(u8::MAX);
                    write_check(t, map(sub), PdoLayout::mapping_word(*e), 4, "mapping entry")?;
                }
                let entries = u32::try_from(l.entries.len()).unwrap_or(0);
                write_check(t, map(0), entries, 1, "number of mapped objects")?;
                write_check(t, comm(1), u32::from(l.cob_id), 4, "PDO COB-ID (enable)")?;
            }
        }
        // Heartbeats: the node produces, and consumes the master's.
        write_check(
            t,
            a(cia::PRODUCER_HEARTBEAT),
            u32::from(c.heartbeat_period_ms),
            2,
            "producer heartbeat time",
        )?;
        let consumer = ObjAddr {
            index: cia::CONSUMER_HEARTBEAT,
            sub: 1,
        };
        if n.eds.get(cia::Obj::new(consumer.index, 1)).is_some() {
            write_check(
                t,
                consumer,
                (u32::from(shaketable_canbus::node::MASTER_NODE_ID) << 16)
                    | u32::from(c.heartbeat_timeout_ms),
                4,
                "consumer heartbeat time (master)",
            )?;
        }
        if self.plan.sync_counter != 0 && n.eds.get(cia::SYNC_COUNTER_OVERFLOW).is_some() {
            write_check(
                t,
                a(cia::SYNC_COUNTER_OVERFLOW),
                u32::from(self.plan.sync_counter),
                1,
                "synchronous counter overflow",
            )?;
        }
        let commission_ns = t.now().saturating_sub(t0);
        Ok(Identity {
            device_type,
            vendor_id,
            product_code,
            revision,
            serial,
            commission_ns,
        })
    }

    fn decode(&mut self, m: &mut Measurements, status: &mut ReadStatus) {
        let read = |buses: &[StdBus<T>], at: &Option<At>| -> Option<(f64, bool)> {
            let at = at.as_ref()?;
            let (v, fresh) = buses.get(at.bus)?.read(at.h)?;
            Some((at.sig.to_si(v), fresh))
        };
        let mut changes: [Option<(Actuator, DriveState)>; 6] = [None; 6];
        for ((a, at), change) in Actuator::ALL.into_iter().zip(&self.acts).zip(&mut changes) {
            let d = m.drives.at_mut(a);
            d.fresh = false;
            let pos = read(&self.buses, &at.position);
            let pa = read(&self.buses, &at.pressure_a);
            let pb = read(&self.buses, &at.pressure_b);
            let mut all = true;
            for (slot, v) in [
                (&mut d.length, pos),
                (&mut d.pressure_a, pa),
                (&mut d.pressure_b, pb),
            ] {
                match v {
                    Some((x, true)) => *slot = x,
                    _ => all = false,
                }
            }
            *status.spool_actual.at_mut(a) = match read(&self.buses, &at.spool_actual) {
                Some((x, true)) => Some(x),
                _ => None,
            };
            let sw = at
                .status
                .and_then(|(b, h)| self.buses.get(b).and_then(|bus| bus.read(h)));
            // The valve's status word is part of the drive's feedback: a valve whose TPDO
            // stopped arriving may have faulted unseen, so its lengths and pressures do not
            // make the drive fresh on their own (the stale-cycle watchdog counts it).
            d.fresh = all && matches!(sw, Some((_, true)));
            if let Some((raw, _)) = sw {
                let w = StatusWord::decode(raw as u16);
                let state = w.state.map_or(DriveState::Fault, |s| s.drive_state());
                *status.drive_flags.at_mut(a) = w.flags.0 & StatusFlags::REPORTED;
                *status.drive_state.at_mut(a) = Some(state);
                let last = self.last_state.at_mut(a);
                if *last != Some(state) {
                    if last.is_some() {
                        *change = Some((a, state));
                    }
                    *last = Some(state);
                }
            }
        }
        for (a, to) in changes.into_iter().flatten() {
            self.push(HardwareEvent::DriveState { actuator: a, to });
        }
        m.platform.fresh = false;
        m.specimen.fresh = false;
        status.inputs = None;
        status.inputs_parity = false;
        status.inputs_seq = 0;
        if let Some((v, true)) = self.inputs.as_ref().and_then(|at| {
            let (v, fresh) = self.buses.get(at.bus)?.read(at.h)?;
            Some((v, fresh))
        }) {
            status.inputs = Some(IoInputs((v as u8) & 0x0F));
        }
        status.rtt_max_ns = self.buses.iter().map(StdBus::rtt_max_ns).max().unwrap_or(0);
    }
}

fn fault(bus: usize) -> BusFault {
    BusFault {
        bus: u8::try_from(bus).unwrap_or(u8::MAX),
    }
}

impl<T: Transport> Hardware for StandardProfile<T> {
    type CommissionError = StdCommissionError;

    fn commission(&mut self, c: &Commissioning) -> Result<usize, StdCommissionError> {
        for b in &mut self.buses {
            let ids: Vec<usize> = b.node_indices().collect();
            for i in ids {
                b.forget(i);
            }
        }
        self.wait_boot_ups(c.timeout_ns)?;
        for i in 0..self.plan.nodes.len() {
            let id = self.commission_node(i, c)?;
            if let (Some(slot), Some(n)) = (self.identities.get_mut(i), self.plan.nodes.get(i)) {
                tracing::info!(
                    node = %n.name,
                    "commissioned: vendor 0x{:08X} product 0x{:08X} revision {} serial {} in {} ms",
                    id.vendor_id,
                    id.product_code,
                    id.revision.map_or("?".into(), |r| format!("0x{r:08X}")),
                    id.serial.map_or("?".into(), |s| format!("0x{s:08X}")),
                    id.commission_ns / MS
                );
                *slot = Some(id);
            }
        }
        for (bi, b) in self.buses.iter_mut().enumerate() {
            b.nmt(NmtCommand::Start, 0)
                .map_err(|error| StdCommissionError::Transport { bus: bi, error })?;
            // Commissioning's own boot-ups and state changes are not the cycle's events.
            let _ = b.poll();
            while b.poll_event().is_some() {}
            let now = b.transport().now();
            b.supervise(now);
        }
        Ok(self.plan.nodes.len())
    }

    fn shutdown(&mut self) {
        for b in &mut self.buses {
            if let Err(e) = b.nmt(NmtCommand::EnterPreOperational, 0) {
                tracing::warn!(bus = b.index(), "NMT enter pre-operational: {e}");
            }
        }
    }

    fn read(
        &mut self,
        deadline: Nanos,
        m: &mut Measurements,
        status: &mut ReadStatus,
    ) -> Result<(), BusFault> {
        let mut result = Ok(());
        for b in &mut self.buses {
            let now = b.transport().now();
            let r = b.tick(now).and_then(|_| b.sync().map(|_| ()));
            if r.is_err() && result.is_ok() {
                result = Err(fault(b.index()));
            }
        }
        loop {
            let mut all = true;
            for b in &mut self.buses {
                if b.poll().is_err() && result.is_ok() {
                    result = Err(fault(b.index()));
                }
                all &= b.all_fresh();
            }
            if all {
                break;
            }
            match T::wait_any(self.buses.iter().map(|b| b.transport()), deadline) {
                Ok(true) => {}
                Ok(false) => break,
                Err(e) => {
                    if result.is_ok() {
                        result = Err(fault(e.bus));
                    }
                    break;
                }
            }
        }
        self.decode(m, status);
        result
    }

    fn write(
        &mut self,
        cmd: &Commands,
        target: DriveTarget,
        outputs: IoOutputs,
    ) -> Result<(), BusFault> {
        for (a, at) in Actuator::ALL.into_iter().zip(&self.acts) {
            let faulted = self.last_state.at(a).is_some_and(|s| s.is_fault());
            let r = self.reset_bit.at_mut(a);
            // A rising R edge every other cycle while a valve is faulted and not asked to move.
            *r = faulted && target != DriveTarget::Active && !*r;
            let cw = ControlWord::for_target(target, *r);
            if let Some((b, h)) = at.control {
                if let Some(bus) = self.buses.get_mut(b) {
                    bus.set(h, f64::from(cw.0));
                }
            }
            if let Some(s) = &at.spool {
                let full = if s.sig.scale > 0.0 {
                    1.0 / s.sig.scale
                } else {
                    f64::from(cia::SPOOL_FULL_SCALE)
                };
                let fs = full.clamp(1.0, f64::from(i16::MAX)) as i16;
                let counts = cia::spool_counts(cmd.actuators.at(a).spool, fs);
                if let Some(bus) = self.buses.get_mut(s.bus) {
                    bus.set(s.h, f64::from(counts));
                }
            }
        }
        if let Some(o) = &self.outputs {
            if let Some(bus) = self.buses.get_mut(o.bus) {
                bus.set(o.h, f64::from(outputs.0));
            }
        }
        let mut result = Ok(());
        for b in &mut self.buses {
            if b.send_rpdos().is_err() && result.is_ok() {
                result = Err(fault(b.index()));
            }
        }
        result
    }

    fn poll_event(&mut self) -> Option<HardwareEvent> {
        if self.pending_len > 0 {
            let e = self.pending.first_mut().and_then(Option::take);
            self.pending.rotate_left(1);
            self.pending_len -= 1;
            if e.is_some() {
                return e;
            }
        }
        for bi in 0..self.buses.len() {
            while let Some(ev) = self.buses.get_mut(bi).and_then(|b| b.poll_event()) {
                let bus = u8::try_from(bi).unwrap_or(u8::MAX);
                let out = match ev {
                    StdEvent::HeartbeatLost { node } => {
                        Some(HardwareEvent::HeartbeatLost(role_of(&self.plan, node)))
                    }
                    StdEvent::BootUp { node } => {
                        Some(HardwareEvent::NodeRebooted(role_of(&self.plan, node)))
                    }
                    StdEvent::Emcy { node, code, .. } if code != 0 => Some(HardwareEvent::Emcy {
                        node: role_of(&self.plan, node),
                        code,
                    }),
                    StdEvent::Bus(BusState::BusOff) => Some(HardwareEvent::BusOff { bus }),
                    StdEvent::Bus(BusState::Passive) => {
                        Some(HardwareEvent::BusErrorPassive { bus })
                    }
                    _ => None,
                };
                if out.is_some() {
                    return out;
                }
            }
        }
        None
    }

    fn now(&self) -> Nanos {
        self.buses.first().map_or(0, |b| b.transport().now())
    }

    /// Per runtime node, the worst of the devices behind it ([`NodeHealth::worst`]: an
    /// actuator's valve and position sensor, every I/O module): NMT state from their
    /// heartbeats, the oldest last heartbeat.
    fn node_health(&self, out: &mut [NodeHealth; NODES]) {
        let mut seen = [false; NODES];
        *out = [NodeHealth::default(); NODES];
        for (i, n) in self.plan.nodes.iter().enumerate() {
            let Some(bus) = self.buses.get(n.bus) else {
                continue;
            };
            let h = NodeHealth {
                nmt: Nmt::from_state(bus.nmt_state(i)),
                last_heartbeat: bus.last_heartbeat(i),
            };
            let k = node_index(role_of(&self.plan, i));
            if let (Some(o), Some(s)) = (out.get_mut(k), seen.get_mut(k)) {
                *o = if *s { o.worst(h) } else { h };
                *s = true;
            }
        }
    }

    fn platform_sensor(&self) -> bool {
        false
    }
}

/// Read-only views of what [`Hardware::read`] reported (tests and tools outside the crate).
impl ReadStatus {
    /// The I/O node's input word, when fresh this period.
    pub fn inputs(&self) -> Option<IoInputs> {
        self.inputs
    }
    /// Whether the input word carries the own profile's sequence parity bit.
    pub fn inputs_parity(&self) -> bool {
        self.inputs_parity
    }
    /// Each drive's last reported state.
    pub fn drive_state(&self) -> &PerActuator<Option<DriveState>> {
        &self.drive_state
    }
    /// Each valve's CiA 408 status flags (bits 4, 9, 10, 11) this period.
    pub fn drive_flags(&self) -> &PerActuator<u16> {
        &self.drive_flags
    }
    /// Each valve's spool actual value, when fresh this period.
    pub fn spool_actual(&self) -> &PerActuator<Option<f64>> {
        &self.spool_actual
    }
    /// The slowest feedback round trip of this period over all buses, ns (SYNC to the last
    /// fresh TPDO on the standard profile).
    pub fn rtt_max_ns(&self) -> u64 {
        self.rtt_max_ns
    }
}
