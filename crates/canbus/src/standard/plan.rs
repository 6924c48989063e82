//! The standard part of `[can]` validated against the nodes' EDS files: [`StdPlan`], what the
//! standard master (`standard::master`), the runtime's `StandardProfile` and the simulated
//! standard devices are built from. Each node's PDO layout (greedy packing of the objects the
//! deployment names into its PDOs) and the per-bus load of that PDO set live here too.
//!
//! Not real-time: building a plan reads files and allocates.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use super::cia::{self, Obj};
use super::eds::{Direction, Eds};
use crate::budget::WireFrame;
use crate::cob::NodeCobIds;
use crate::config::{
    err, BusConfig, BusKind, BusLoad, CanConfig, CobIdOverrides, ConfigError, CyclicFrame,
    LoadReport, NodeConfig, NodeKind, SignalConfig,
};
use crate::node::{Actuator, NodeId, MASTER_NODE_ID};
use crate::profile::CommandMode;

/// The CiA device profile of a standard node (`profile = "..."` of `[[can.node]]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StdProfile {
    /// CiA 408 valve electronics (device type 408 = 0x198).
    Cia408,
    /// CiA 406 encoder / position transducer (406 = 0x196).
    Cia406,
    /// CiA 401 generic I/O module (401 = 0x191).
    Cia401,
    /// CiA 404 measuring device (404 = 0x194).
    Cia404,
}

impl StdProfile {
    /// Every profile.
    pub const ALL: [StdProfile; 4] = [
        StdProfile::Cia408,
        StdProfile::Cia406,
        StdProfile::Cia401,
        StdProfile::Cia404,
    ];

    /// The name as the deployment writes it ("cia408").
    pub const fn name(self) -> &'static str {
        match self {
            StdProfile::Cia408 => "cia408",
            StdProfile::Cia406 => "cia406",
            StdProfile::Cia401 => "cia401",
            StdProfile::Cia404 => "cia404",
        }
    }

    /// From the deployment's name.
    pub fn from_name(s: &str) -> Option<StdProfile> {
        StdProfile::ALL.into_iter().find(|p| p.name() == s)
    }

    /// The profile number: the low 16 bits of the device type 0x1000.
    pub const fn number(self) -> u16 {
        match self {
            StdProfile::Cia408 => super::cia::PROFILE_VALVE,
            StdProfile::Cia406 => super::cia::PROFILE_ENCODER,
            StdProfile::Cia401 => super::cia::PROFILE_IO,
            StdProfile::Cia404 => super::cia::PROFILE_MEASURING,
        }
    }
}

/// The data type of a mapped signal (`type = "i16"`), a CiA 301 basic type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SigType {
    /// INTEGER8.
    I8,
    /// UNSIGNED8.
    U8,
    /// INTEGER16.
    I16,
    /// UNSIGNED16.
    U16,
    /// INTEGER32.
    I32,
    /// UNSIGNED32.
    U32,
    /// REAL32.
    F32,
}

impl SigType {
    /// Every type.
    pub const ALL: [SigType; 7] = [
        SigType::I8,
        SigType::U8,
        SigType::I16,
        SigType::U16,
        SigType::I32,
        SigType::U32,
        SigType::F32,
    ];

    /// Width in bits (the mapping entry's length).
    pub const fn bits(self) -> u8 {
        match self {
            SigType::I8 | SigType::U8 => 8,
            SigType::I16 | SigType::U16 => 16,
            SigType::I32 | SigType::U32 | SigType::F32 => 32,
        }
    }

    /// Width in bytes.
    pub const fn bytes(self) -> usize {
        (self.bits() / 8) as usize
    }

    /// The name as the deployment writes it ("i16").
    pub const fn name(self) -> &'static str {
        match self {
            SigType::I8 => "i8",
            SigType::U8 => "u8",
            SigType::I16 => "i16",
            SigType::U16 => "u16",
            SigType::I32 => "i32",
            SigType::U32 => "u32",
            SigType::F32 => "f32",
        }
    }

    /// From the deployment's name.
    pub fn from_name(s: &str) -> Option<SigType> {
        SigType::ALL.into_iter().find(|t| t.name() == s)
    }

    /// The EDS data type of this signal type.
    pub const fn eds_type(self) -> super::eds::EdsType {
        use super::eds::EdsType;
        match self {
            SigType::I8 => EdsType::Integer8,
            SigType::U8 => EdsType::Unsigned8,
            SigType::I16 => EdsType::Integer16,
            SigType::U16 => EdsType::Unsigned16,
            SigType::I32 => EdsType::Integer32,
            SigType::U32 => EdsType::Unsigned32,
            SigType::F32 => EdsType::Real32,
        }
    }

    /// Decodes a little-endian value from the first [`SigType::bytes`] of `b`; `None` when
    /// `b` is shorter.
    pub fn decode(self, b: &[u8]) -> Option<f64> {
        Some(match self {
            SigType::I8 => f64::from(i8::from_le_bytes([*b.first()?])),
            SigType::U8 => f64::from(*b.first()?),
            SigType::I16 => f64::from(i16::from_le_bytes(b.get(..2)?.try_into().ok()?)),
            SigType::U16 => f64::from(u16::from_le_bytes(b.get(..2)?.try_into().ok()?)),
            SigType::I32 => f64::from(i32::from_le_bytes(b.get(..4)?.try_into().ok()?)),
            SigType::U32 => f64::from(u32::from_le_bytes(b.get(..4)?.try_into().ok()?)),
            SigType::F32 => f64::from(f32::from_le_bytes(b.get(..4)?.try_into().ok()?)),
        })
    }

    /// Encodes `v` (rounded and saturated to the type's range; NaN gives 0) little-endian into
    /// the first [`SigType::bytes`] of `out`; false when `out` is shorter.
    pub fn encode(self, v: f64, out: &mut [u8]) -> bool {
        let v = if v.is_finite() { v } else { 0.0 };
        let r = v.round();
        let mut put = |bytes: &[u8]| match out.get_mut(..bytes.len()) {
            Some(o) => {
                o.copy_from_slice(bytes);
                true
            }
            None => false,
        };
        // `as` from f64 saturates and maps NaN to 0.
        match self {
            SigType::I8 => put(&(r as i8).to_le_bytes()),
            SigType::U8 => put(&(r as u8).to_le_bytes()),
            SigType::I16 => put(&(r as i16).to_le_bytes()),
            SigType::U16 => put(&(r as u16).to_le_bytes()),
            SigType::I32 => put(&(r as i32).to_le_bytes()),
            SigType::U32 => put(&(r as u32).to_le_bytes()),
            SigType::F32 => put(&(v as f32).to_le_bytes()),
        }
    }
}

/// One mapped value: where it lives (node, object) and how counts become SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Signal {
    /// Index into [`StdPlan::nodes`].
    pub node: usize,
    /// Object index.
    pub index: u16,
    /// Sub-index.
    pub sub: u8,
    /// Data type on the wire.
    pub ty: SigType,
    /// SI value = `offset + scale · count` (for the spool: `scale = 1 / full_scale`).
    pub scale: f64,
    /// See `scale`.
    pub offset: f64,
}

impl Signal {
    /// Counts to SI.
    pub fn to_si(&self, count: f64) -> f64 {
        self.offset + self.scale * count
    }
    /// SI to counts (not rounded; `SigType::encode` rounds and saturates).
    pub fn to_counts(&self, si: f64) -> f64 {
        if self.scale == 0.0 {
            0.0
        } else {
            (si - self.offset) / self.scale
        }
    }
}

/// One PDO of a node as the plan maps it.
#[derive(Debug, Clone, PartialEq)]
pub struct PdoLayout {
    /// PDO number, 0 = PDO1.
    pub num: u8,
    /// Its COB-ID (predefined connection set).
    pub cob_id: u16,
    /// Mapped objects (index, sub-index, type), packed LSB-first in this order.
    pub entries: Vec<(u16, u8, SigType)>,
}

impl PdoLayout {
    /// Payload length in bytes.
    pub fn len(&self) -> usize {
        self.entries.iter().map(|e| e.2.bytes()).sum()
    }
    /// True when nothing is mapped.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
    /// Byte offset of object (index, sub) in the payload, with its type.
    pub fn offset_of(&self, index: u16, sub: u8) -> Option<(usize, SigType)> {
        let mut at = 0;
        for &(i, s, t) in &self.entries {
            if i == index && s == sub {
                return Some((at, t));
            }
            at += t.bytes();
        }
        None
    }
    /// The mapping entry CiA 301 writes into sub n of 0x1600/0x1A00: index<<16 | sub<<8 | bits.
    pub fn mapping_word(entry: (u16, u8, SigType)) -> u32 {
        (u32::from(entry.0) << 16) | (u32::from(entry.1) << 8) | u32::from(entry.2.bits())
    }
}

/// One standard node, validated against its EDS.
#[derive(Debug, Clone, PartialEq)]
pub struct StdNodePlan {
    /// Name from the deployment ("S1.valve").
    pub name: String,
    /// Its device profile.
    pub profile: StdProfile,
    /// CANopen node id, 1..=127.
    pub node_id: u8,
    /// Index into [`StdPlan::buses`].
    pub bus: usize,
    /// Its parsed EDS.
    pub eds: Eds,
    /// The EDS path as resolved (relative to the deployment file's directory).
    pub eds_path: PathBuf,
    /// Expected 0x1018:01.
    pub vendor_id: u32,
    /// Expected 0x1018:02.
    pub product_code: u32,
    /// Expected 0x1018:03 when given (else only reported).
    pub revision: Option<u32>,
    /// Expected 0x1000.
    pub device_type: u32,
    /// 0x6043 written at commissioning (CiA 408 only).
    pub control_mode: Option<i8>,
    /// RPDOs the master maps (commands to the node).
    pub rpdos: Vec<PdoLayout>,
    /// TPDOs the master maps (measurements from the node).
    pub tpdos: Vec<PdoLayout>,
}

/// Where one actuator's command goes and its measurements come from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorSignals {
    /// Index into [`StdPlan::nodes`] of its CiA 408 valve (control word, status word, EMCY).
    pub valve: usize,
    /// Spool set-point (on the valve, RPDO).
    pub spool: Signal,
    /// Spool actual value, if mapped (TPDO).
    pub spool_actual: Option<Signal>,
    /// Cylinder length, m (TPDO).
    pub position: Signal,
    /// Chamber A pressure, Pa (TPDO).
    pub pressure_a: Signal,
    /// Chamber B pressure, Pa (TPDO).
    pub pressure_b: Signal,
}

/// The power unit and E-stop chain on an I/O node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IoSignals {
    /// Index into [`StdPlan::nodes`].
    pub node: usize,
    /// Digital inputs (bits as `IoInputs`: 0 E-stop chain closed, 1 HPU ready, 2 HPU pressure
    /// ok, 3 HPU fault), TPDO.
    pub inputs: Signal,
    /// Digital outputs (bits as `IoOutputs`: 0 low stage, 1 high stage, 2 dump valve closed),
    /// RPDO.
    pub outputs: Signal,
}

/// The validated standard network.
#[derive(Debug, Clone, PartialEq)]
pub struct StdPlan {
    /// Loop rate, Hz.
    pub rate_hz: f64,
    /// SYNC COB-ID.
    pub sync_cob_id: u16,
    /// 0 = SYNC without counter; 2..=240 = counter overflow value (0x1019).
    pub sync_counter: u8,
    /// Heartbeat producer period of nodes and master, ms.
    pub heartbeat_period_ms: u16,
    /// Heartbeat consumer timeout, ms.
    pub heartbeat_timeout_ms: u16,
    /// Buses in config order.
    pub buses: Vec<BusConfig>,
    /// Standard nodes in config order.
    pub nodes: Vec<StdNodePlan>,
    /// Per actuator, in `Actuator::ALL` order.
    pub actuators: [ActuatorSignals; 6],
    /// The I/O node's signals.
    pub io: IoSignals,
}

/// Classic CAN PDO payload, bits.
pub const PDO_BITS: u32 = 64;

fn hex(index: u16, sub: u8) -> String {
    format!("0x{index:04X}:{sub:02X}")
}

/// The default spool set-point: 0x6300:01 INTEGER16 on the valve, 16384 = 100 %.
fn default_spool() -> SignalConfig {
    SignalConfig {
        node: None,
        object: cia::SPOOL_SET_POINT.index,
        sub: cia::SPOOL_SET_POINT.sub,
        ty: Some("i16".into()),
        scale: None,
        offset: None,
        full_scale: Some(f64::from(cia::SPOOL_FULL_SCALE)),
    }
}

/// Which way a signal travels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Way {
    /// A measurement: TPDO, readable.
    Measure,
    /// A command: RPDO, writable.
    Command,
}

impl StdPlan {
    /// Validates the standard part of `can` at `rate_hz` against the nodes' EDS files
    /// (paths relative to `dir`, the deployment file's directory) and builds the PDO layout
    /// and the plan. Every error names the node, the object and the field.
    pub fn build(can: &CanConfig, rate_hz: f64, dir: &Path) -> Result<StdPlan, ConfigError> {
        if let Some(e) = can.mixed() {
            return Err(e);
        }
        if !can.is_standard() {
            return Err(err(
                "can.node",
                "(no profile)",
                "not a standard deployment: no node names a `profile`",
            ));
        }
        let bus_plans = can.validate_buses(rate_hz)?;
        if can.command_mode != CommandMode::Spool {
            return Err(err(
                "can.command_mode",
                format!("{:?}", can.command_mode),
                "the standard profile drives CiA 408 valves by spool set-point: use \
                 command_mode = \"spool\"",
            ));
        }
        if can.sync_counter == 1 || can.sync_counter > 240 {
            return Err(err(
                "can.sync_counter",
                can.sync_counter,
                "must be 0 (SYNC without counter) or 2..=240 (CiA 301 0x1019)",
            ));
        }
        let buses: Vec<BusConfig> = bus_plans.into_iter().map(|b| b.config).collect();
        let mut nodes: Vec<StdNodePlan> = Vec::new();
        for (i, n) in can.nodes.iter().enumerate() {
            nodes.push(node_plan(i, n, &buses, &nodes, dir)?);
        }
        let find = |field: &str, name: &str| -> Result<usize, ConfigError> {
            nodes.iter().position(|n| n.name == name).ok_or_else(|| {
                err(
                    field,
                    format!("{name:?}"),
                    format!(
                        "no such node; configured: {}",
                        nodes
                            .iter()
                            .map(|n| n.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                )
            })
        };
        let mut acts: [Option<ActuatorSignals>; 6] = [None; 6];
        for (i, a) in can.actuators.iter().enumerate() {
            let at = format!("can.actuator[{i}]");
            let act = Actuator::from_name(&a.name).ok_or_else(|| {
                err(
                    format!("{at}.name"),
                    format!("{:?}", a.name),
                    "must be S1, S2, S3, T1, T2 or T3",
                )
            })?;
            if acts.get(act.index()).copied().flatten().is_some() {
                return Err(err(
                    format!("{at}.name"),
                    &a.name,
                    format!("actuator {act} has two [[can.actuator]] entries"),
                ));
            }
            let missing = |f: &str, what: &str| {
                err(
                    format!("{at}.{f}"),
                    "(missing)",
                    format!("actuator {act} needs `{f}`: {what}"),
                )
            };
            let valve_name = a
                .valve
                .as_deref()
                .ok_or_else(|| missing("valve", "the name of its CiA 408 valve node"))?;
            let valve = find(&format!("{at}.valve"), valve_name)?;
            if nodes.get(valve).map(|n| n.profile) != Some(StdProfile::Cia408) {
                return Err(err(
                    format!("{at}.valve"),
                    valve_name,
                    "must name a node with profile = \"cia408\"",
                ));
            }
            let sig = |f: &str, c: &SignalConfig, way: Way, spool: bool| {
                signal(&format!("{at}.{f}"), c, way, spool, Some(valve), &nodes)
            };
            let spool_cfg = a.spool.clone().unwrap_or_else(default_spool);
            let spool = sig("spool", &spool_cfg, Way::Command, true)?;
            if spool.node != valve {
                return Err(err(
                    format!("{at}.spool.node"),
                    spool_cfg.node.unwrap_or_default(),
                    format!("the spool set-point goes to the actuator's valve {valve_name}"),
                ));
            }
            let spool_actual = match &a.spool_actual {
                Some(c) => Some(sig("spool_actual", c, Way::Measure, true)?),
                None => None,
            };
            let position = a
                .position
                .as_ref()
                .ok_or_else(|| missing("position", "where the cylinder length comes from"))?;
            let pa = a
                .pressure_a
                .as_ref()
                .ok_or_else(|| missing("pressure_a", "where chamber A's pressure comes from"))?;
            let pb = a
                .pressure_b
                .as_ref()
                .ok_or_else(|| missing("pressure_b", "where chamber B's pressure comes from"))?;
            let s = ActuatorSignals {
                valve,
                spool,
                spool_actual,
                position: sig("position", position, Way::Measure, false)?,
                pressure_a: sig("pressure_a", pa, Way::Measure, false)?,
                pressure_b: sig("pressure_b", pb, Way::Measure, false)?,
            };
            if let Some(slot) = acts.get_mut(act.index()) {
                *slot = Some(s);
            }
        }
        let mut actuators = Vec::with_capacity(6);
        for a in Actuator::ALL {
            match acts.get(a.index()).copied().flatten() {
                Some(s) => actuators.push(s),
                None => {
                    return Err(err(
                        "can.actuator",
                        format!("(no {a})"),
                        format!(
                            "every actuator needs a [[can.actuator]] entry with valve, position, \
                             pressure_a and pressure_b; {a} has none"
                        ),
                    ))
                }
            }
        }
        let actuators: [ActuatorSignals; 6] = actuators
            .try_into()
            .map_err(|_| err("can.actuator", "?", "six actuators"))?;
        let io_cfg = can.io.as_ref().ok_or_else(|| {
            err(
                "can.io",
                "(missing)",
                "a standard deployment needs [can.io]: the node and objects of the E-stop \
                 chain and power unit inputs and outputs (the watchdogs read them)",
            )
        })?;
        let io_node = find("can.io.node", &io_cfg.node)?;
        if !matches!(
            nodes.get(io_node).map(|n| n.profile),
            Some(StdProfile::Cia401 | StdProfile::Cia404)
        ) {
            return Err(err(
                "can.io.node",
                &io_cfg.node,
                "must name a node with profile = \"cia401\" or \"cia404\"",
            ));
        }
        let with_node = |c: &SignalConfig| SignalConfig {
            node: Some(io_cfg.node.clone()),
            ty: c.ty.clone().or_else(|| Some("u8".into())),
            scale: Some(c.scale.unwrap_or(1.0)),
            ..c.clone()
        };
        let io = IoSignals {
            node: io_node,
            inputs: signal(
                "can.io.inputs",
                &with_node(&io_cfg.inputs),
                Way::Measure,
                false,
                None,
                &nodes,
            )?,
            outputs: signal(
                "can.io.outputs",
                &with_node(&io_cfg.outputs),
                Way::Command,
                false,
                None,
                &nodes,
            )?,
        };
        // The PDO layout: per node, its commands into RPDOs, its measurements into TPDOs.
        let mut rx: Vec<Vec<(u16, u8, SigType)>> = vec![Vec::new(); nodes.len()];
        let mut tx: Vec<Vec<(u16, u8, SigType)>> = vec![Vec::new(); nodes.len()];
        let add = |v: &mut Vec<Vec<(u16, u8, SigType)>>, node: usize, e: (u16, u8, SigType)| {
            if let Some(l) = v.get_mut(node) {
                if !l.iter().any(|x| x.0 == e.0 && x.1 == e.1) {
                    l.push(e);
                }
            }
        };
        let sig_entry = |s: &Signal| (s.index, s.sub, s.ty);
        for a in &actuators {
            add(
                &mut rx,
                a.valve,
                (cia::CONTROL_WORD.index, cia::CONTROL_WORD.sub, SigType::U16),
            );
            add(&mut rx, a.spool.node, sig_entry(&a.spool));
            add(
                &mut tx,
                a.valve,
                (cia::STATUS_WORD.index, cia::STATUS_WORD.sub, SigType::U16),
            );
            if let Some(s) = &a.spool_actual {
                add(&mut tx, s.node, sig_entry(s));
            }
        }
        for a in &actuators {
            for s in [&a.position, &a.pressure_a, &a.pressure_b] {
                add(&mut tx, s.node, sig_entry(s));
            }
        }
        add(&mut tx, io.node, sig_entry(&io.inputs));
        add(&mut rx, io.node, sig_entry(&io.outputs));
        for (i, n) in nodes.iter_mut().enumerate() {
            let at = format!("can.node[{i}]");
            n.rpdos = pack(&at, n, Direction::Rx, rx.get(i).map_or(&[][..], |v| v))?;
            n.tpdos = pack(&at, n, Direction::Tx, tx.get(i).map_or(&[][..], |v| v))?;
        }
        for (i, n) in nodes.iter().enumerate() {
            if n.rpdos.is_empty() && n.tpdos.is_empty() {
                return Err(err(
                    format!("can.node[{i}].name"),
                    &n.name,
                    "no [[can.actuator]] or [can.io] signal uses this node",
                ));
            }
        }
        let plan = StdPlan {
            rate_hz,
            sync_cob_id: can.sync_cob_id,
            sync_counter: can.sync_counter,
            heartbeat_period_ms: can.heartbeat_period_ms,
            heartbeat_timeout_ms: can.heartbeat_timeout_ms,
            buses,
            nodes,
            actuators,
            io,
        };
        plan.check_collisions()?;
        let report = plan.load_report();
        for (i, l) in report.buses.iter().enumerate() {
            if !l.ok() {
                return Err(err(
                    format!("can.bus[{i}]"),
                    &l.name,
                    format!(
                        "worst-case load of the standard PDO set {:.1} % exceeds the limit \
                         {:.0} %; this bus fits at most {:.0} Hz: lower loop.rate_hz, move \
                         nodes to another bus or map fewer signals (spool_actual is optional)",
                        l.load_percent, l.limit_percent, l.max_rate_hz
                    ),
                ));
            }
        }
        Ok(plan)
    }

    /// Indices into [`StdPlan::nodes`] of the nodes on bus `bus`.
    pub fn nodes_on(&self, bus: usize) -> impl Iterator<Item = (usize, &StdNodePlan)> {
        self.nodes
            .iter()
            .enumerate()
            .filter(move |(_, n)| n.bus == bus)
    }

    fn check_collisions(&self) -> Result<(), ConfigError> {
        for (b, bus) in self.buses.iter().enumerate() {
            let mut used: BTreeMap<u16, String> = BTreeMap::new();
            used.insert(self.sync_cob_id, "can.sync_cob_id".into());
            used.insert(
                0x700 + u16::from(MASTER_NODE_ID),
                "master heartbeat (node id 127)".into(),
            );
            for (i, n) in self.nodes_on(b) {
                let Some(id) = NodeId::new(n.node_id) else {
                    continue;
                };
                for (name, c) in NodeCobIds::predefined(id).all() {
                    let here = format!("can.node[{i}] ({}) {name}", n.name);
                    if let Some(other) = used.insert(c, here.clone()) {
                        return Err(err(
                            here,
                            format!("0x{c:03X}"),
                            format!("collides with {other} on bus {}", bus.name),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// The cyclic message set of bus `bus`: SYNC, master heartbeat, every mapped PDO, the
    /// nodes' heartbeats.
    pub fn cyclic_frames(&self, bus: usize) -> Vec<CyclicFrame> {
        let hb = 1000.0 / (f64::from(self.heartbeat_period_ms.max(1)) * self.rate_hz);
        let mut v = vec![
            CyclicFrame {
                label: "SYNC".into(),
                cob_id: self.sync_cob_id,
                wire: WireFrame::Classic(usize::from(self.sync_counter != 0)),
                per_cycle: 1.0,
            },
            CyclicFrame {
                label: "master heartbeat".into(),
                cob_id: 0x700 + u16::from(MASTER_NODE_ID),
                wire: WireFrame::Classic(1),
                per_cycle: hb,
            },
        ];
        for (_, n) in self.nodes_on(bus) {
            for (what, pdos) in [("RPDO", &n.rpdos), ("TPDO", &n.tpdos)] {
                for p in pdos {
                    v.push(CyclicFrame {
                        label: format!("{} {what}{}", n.name, p.num + 1),
                        cob_id: p.cob_id,
                        wire: WireFrame::Classic(p.len()),
                        per_cycle: 1.0,
                    });
                }
            }
            v.push(CyclicFrame {
                label: format!("{} heartbeat", n.name),
                cob_id: 0x700 + u16::from(n.node_id),
                wire: WireFrame::Classic(1),
                per_cycle: hb,
            });
        }
        v
    }

    /// Worst-case load of every bus (bit stuffing included), as `shaketable check` prints.
    pub fn load_report(&self) -> LoadReport {
        let period = 1.0 / self.rate_hz;
        let buses = self
            .buses
            .iter()
            .enumerate()
            .map(|(b, bus)| {
                let frames = self.cyclic_frames(b);
                let busy_s: f64 = frames
                    .iter()
                    .map(|f| f.per_cycle * f.wire.seconds(bus.bitrate, bus.bitrate))
                    .sum();
                BusLoad {
                    name: bus.name.clone(),
                    interface: bus.interface.clone(),
                    kind: bus.kind,
                    bitrate: bus.bitrate,
                    data_bitrate: bus.bitrate,
                    nodes: self.nodes_on(b).map(|(_, n)| n.name.clone()).collect(),
                    frames_per_cycle: frames.iter().map(|f| f.per_cycle).sum(),
                    busy_us_per_cycle: busy_s * 1e6,
                    load_percent: 100.0 * busy_s / period,
                    limit_percent: bus.load_limit_percent,
                    max_rate_hz: bus.load_limit_percent / 100.0 / busy_s,
                }
            })
            .collect();
        LoadReport {
            rate_hz: self.rate_hz,
            buses,
        }
    }

    /// The COB-IDs the master receives on bus `bus` (the kernel filter): each node's EMCY,
    /// heartbeat / boot-up, SDO answers and mapped TPDOs.
    pub fn accepted_cob_ids(&self, bus: usize) -> Vec<u16> {
        let mut v = Vec::new();
        for (_, n) in self.nodes_on(bus) {
            let id = u16::from(n.node_id);
            v.extend([0x80 + id, 0x700 + id, 0x580 + id]);
            v.extend(n.tpdos.iter().map(|p| p.cob_id));
        }
        v
    }

    /// The actuator whose valve is node `node`, if any.
    pub fn valve_of(&self, node: usize) -> Option<Actuator> {
        Actuator::ALL
            .into_iter()
            .zip(&self.actuators)
            .find(|(_, s)| s.valve == node)
            .map(|(a, _)| a)
    }
}

/// One `[[can.node]]` checked against its EDS.
fn node_plan(
    i: usize,
    n: &NodeConfig,
    buses: &[BusConfig],
    before: &[StdNodePlan],
    dir: &Path,
) -> Result<StdNodePlan, ConfigError> {
    let at = format!("can.node[{i}]");
    let pname = n.profile.as_deref().unwrap_or("");
    let profile = StdProfile::from_name(pname).ok_or_else(|| {
        err(
            format!("{at}.profile"),
            format!("{pname:?}"),
            "must be \"cia408\" (valve), \"cia406\" (position sensor), \"cia401\" (I/O module) \
             or \"cia404\" (measuring device)",
        )
    })?;
    if n.name.is_empty() {
        return Err(err(format!("{at}.name"), "\"\"", "must not be empty"));
    }
    if let Some(j) = before.iter().position(|o| o.name == n.name) {
        return Err(err(
            format!("{at}.name"),
            &n.name,
            format!("can.node[{j}] has this name already"),
        ));
    }
    if n.kind != NodeKind::Drive || n.specimen_channels.is_some() || n.array_channels.is_some() {
        return Err(err(
            format!("{at}.kind"),
            &n.name,
            "standard nodes take `profile`, not `kind`, `specimen_channels` or `array_channels`",
        ));
    }
    if n.cob_id != CobIdOverrides::default() {
        return Err(err(
            format!("{at}.cob_id"),
            &n.name,
            "standard nodes use the predefined connection set; COB-ID overrides are not \
             supported",
        ));
    }
    let id = NodeId::new(n.node_id)
        .filter(|_| n.node_id != MASTER_NODE_ID)
        .ok_or_else(|| {
            err(
                format!("{at}.node_id"),
                n.node_id,
                "must be 1..=126 (127 is the master's heartbeat id)",
            )
        })?;
    let bus = buses.iter().position(|b| b.name == n.bus).ok_or_else(|| {
        err(
            format!("{at}.bus"),
            &n.bus,
            format!(
                "no such bus; configured: {}",
                buses
                    .iter()
                    .map(|b| b.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )
    })?;
    if let Some(b) = buses.get(bus).filter(|b| b.kind != BusKind::Classic) {
        return Err(err(
            format!("{at}.bus"),
            &n.bus,
            format!(
                "bus {} is CAN FD; standard nodes need a classic bus (valve electronics on the \
                 market speak classic CAN, 8-byte PDOs)",
                b.name
            ),
        ));
    }
    if let Some(o) = before
        .iter()
        .find(|o| o.bus == bus && o.node_id == n.node_id)
    {
        return Err(err(
            format!("{at}.node_id"),
            n.node_id,
            format!("node {} on bus {} already has this id", o.name, n.bus),
        ));
    }
    let eds_rel = n.eds.as_deref().ok_or_else(|| {
        err(
            format!("{at}.eds"),
            "(missing)",
            format!("node {}: a standard node needs its EDS file", n.name),
        )
    })?;
    let eds_path = dir.join(eds_rel);
    let eds = Eds::load(&eds_path).map_err(|e| {
        err(
            format!("{at}.eds"),
            eds_rel,
            format!("node {}: {e}", n.name),
        )
    })?;
    let node_err = |field: &str, value: &dyn fmt::Display, msg: String| {
        err(
            format!("{at}.{field}"),
            value,
            format!("node {} ({}): {msg}", n.name, eds_path.display()),
        )
    };
    let vendor_id = n.vendor_id.ok_or_else(|| {
        node_err(
            "vendor_id",
            &"(missing)",
            "the expected vendor id (compared with 0x1018:01) is required".into(),
        )
    })?;
    let product_code = n.product_code.ok_or_else(|| {
        node_err(
            "product_code",
            &"(missing)",
            "the expected product code (compared with 0x1018:02) is required".into(),
        )
    })?;
    let mut needed = vec![
        ("device type", cia::DEVICE_TYPE),
        ("vendor id", cia::VENDOR_ID),
        ("product code", cia::PRODUCT_CODE),
        ("producer heartbeat time", cia::PRODUCER_HEARTBEAT),
    ];
    if n.revision.is_some() {
        needed.push(("revision", cia::REVISION));
    }
    if profile == StdProfile::Cia408 {
        needed.extend([
            ("control word", cia::CONTROL_WORD),
            ("status word", cia::STATUS_WORD),
            ("device mode", cia::DEVICE_MODE),
            ("control mode", cia::CONTROL_MODE),
            ("spool hold set-point", cia::SPOOL_HOLD_SET_POINT),
        ]);
    }
    for (what, o) in needed {
        if eds.get(o).is_none() {
            return Err(node_err(
                "eds",
                &eds_rel,
                format!(
                    "object {} ({what}) is missing from the EDS; the standard profile needs it",
                    hex(o.index, o.sub)
                ),
            ));
        }
    }
    let eds_dt = eds
        .default_value(cia::DEVICE_TYPE, n.node_id)
        .and_then(|v| u32::try_from(v).ok());
    let device_type = match (n.device_type, eds_dt) {
        (Some(d), _) | (None, Some(d)) => d,
        (None, None) => {
            return Err(node_err(
                "device_type",
                &"(missing)",
                "the EDS gives 0x1000 no default value: set device_type".into(),
            ))
        }
    };
    if device_type & 0xFFFF != u32::from(profile.number()) {
        return Err(node_err(
            "device_type",
            &format!("0x{device_type:08X}"),
            format!(
                "object 0x1000: low 16 bits {} are not the profile number {} of {}",
                device_type & 0xFFFF,
                profile.number(),
                profile.name()
            ),
        ));
    }
    let control_mode = match (profile, n.control_mode) {
        (StdProfile::Cia408, None) => Some(cia::CONTROL_MODE_SPOOL_CLOSED_LOOP),
        (StdProfile::Cia408, Some(m)) => {
            if m != 1 && m != 2 {
                return Err(node_err(
                    "control_mode",
                    &m,
                    "object 0x6043: with command_mode \"spool\" must be 1 (spool position open \
                     loop) or 2 (spool position closed loop)"
                        .into(),
                ));
            }
            i8::try_from(m).ok()
        }
        (_, Some(m)) => {
            return Err(node_err(
                "control_mode",
                &m,
                "only CiA 408 valves (profile = \"cia408\") have a control mode".into(),
            ))
        }
        (_, None) => None,
    };
    Ok(StdNodePlan {
        name: n.name.clone(),
        profile,
        node_id: id.get(),
        bus,
        eds,
        eds_path,
        vendor_id,
        product_code,
        revision: n.revision,
        device_type,
        control_mode,
        rpdos: Vec::new(),
        tpdos: Vec::new(),
    })
}

/// One signal checked against its node's EDS.
fn signal(
    field: &str,
    c: &SignalConfig,
    way: Way,
    spool: bool,
    default_node: Option<usize>,
    nodes: &[StdNodePlan],
) -> Result<Signal, ConfigError> {
    let node = match (&c.node, default_node) {
        (Some(name), _) => nodes.iter().position(|n| &n.name == name).ok_or_else(|| {
            err(
                format!("{field}.node"),
                format!("{name:?}"),
                format!(
                    "no such node; configured: {}",
                    nodes
                        .iter()
                        .map(|n| n.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            )
        })?,
        (None, Some(n)) if spool => n,
        (None, _) => {
            return Err(err(
                format!("{field}.node"),
                "(missing)",
                "name the node the value comes from",
            ))
        }
    };
    let Some(n) = nodes.get(node) else {
        return Err(err(format!("{field}.node"), node, "no such node"));
    };
    let obj = hex(c.object, c.sub);
    let at = |f: &str| format!("{field}.{f}");
    let ctx = format!("node {} ({}), object {obj}", n.name, n.eds_path.display());
    let tname = c.ty.as_deref().unwrap_or("");
    let ty = SigType::from_name(tname).ok_or_else(|| {
        err(
            at("type"),
            format!("{tname:?}"),
            format!("{ctx}: must be one of i8, u8, i16, u16, i32, u32, f32"),
        )
    })?;
    let Some(e) = n.eds.get(Obj::new(c.object, c.sub)) else {
        return Err(err(
            at("object"),
            &obj,
            format!("{ctx}: the EDS declares no such object"),
        ));
    };
    match way {
        Way::Measure if !e.access.readable() => {
            return Err(err(
                at("object"),
                &obj,
                format!(
                    "{ctx} ({}): access type {} cannot be read",
                    e.name,
                    e.access.name()
                ),
            ))
        }
        Way::Measure if !e.tpdo_mappable() => {
            return Err(err(
                at("object"),
                &obj,
                format!(
                    "{ctx} ({}): not mappable into a TPDO (PDOMapping={}, access {}); a \
                     measurement must be",
                    e.name,
                    u8::from(e.pdo_mapping),
                    e.access.name()
                ),
            ))
        }
        Way::Command if !e.access.writable() => {
            return Err(err(
                at("object"),
                &obj,
                format!(
                    "{ctx} ({}): access type {} cannot be written",
                    e.name,
                    e.access.name()
                ),
            ))
        }
        Way::Command if !e.rpdo_mappable() => {
            return Err(err(
                at("object"),
                &obj,
                format!(
                    "{ctx} ({}): not mappable into an RPDO (PDOMapping={}, access {}); a \
                     command must be",
                    e.name,
                    u8::from(e.pdo_mapping),
                    e.access.name()
                ),
            ))
        }
        _ => {}
    }
    if e.data_type != ty.eds_type() {
        return Err(err(
            at("type"),
            tname,
            format!(
                "{ctx} ({}): the EDS types it {}, not {}",
                e.name,
                e.data_type.name(),
                ty.eds_type().name()
            ),
        ));
    }
    let (scale, offset) = if spool {
        if c.scale.is_some() || c.offset.is_some() {
            return Err(err(
                at("scale"),
                &obj,
                format!("{ctx}: a spool value takes `full_scale`, not scale/offset"),
            ));
        }
        let fs = c.full_scale.unwrap_or(f64::from(cia::SPOOL_FULL_SCALE));
        if !(fs.is_finite() && fs >= 1.0) {
            return Err(err(
                at("full_scale"),
                fs,
                format!("{ctx}: must be a count ≥ 1 (16384 = 100 % in CiA 408)"),
            ));
        }
        (1.0 / fs, 0.0)
    } else {
        if c.full_scale.is_some() {
            return Err(err(
                at("full_scale"),
                &obj,
                format!("{ctx}: only spool values take `full_scale`; use scale and offset"),
            ));
        }
        let scale = c.scale.ok_or_else(|| {
            err(
                at("scale"),
                "(missing)",
                format!(
                    "{ctx}: SI value = offset + scale · count needs a scale (m or Pa per count)"
                ),
            )
        })?;
        let offset = c.offset.unwrap_or(0.0);
        if !(scale.is_finite() && scale != 0.0) {
            return Err(err(
                at("scale"),
                scale,
                format!("{ctx}: must be finite and nonzero"),
            ));
        }
        if !offset.is_finite() {
            return Err(err(at("offset"), offset, format!("{ctx}: must be finite")));
        }
        (scale, offset)
    };
    Ok(Signal {
        node,
        index: c.object,
        sub: c.sub,
        ty,
        scale,
        offset,
    })
}

/// Greedy packing of a node's objects into its PDOs of one direction: each PDO takes
/// entries in order while they fit 64 bits and its EDS mapping capacity; at most as many
/// PDOs as the EDS declares (and 4, the predefined connection set).
fn pack(
    at: &str,
    n: &StdNodePlan,
    dir: Direction,
    entries: &[(u16, u8, SigType)],
) -> Result<Vec<PdoLayout>, ConfigError> {
    let count = n.eds.pdo_count(dir).min(4);
    let mut out: Vec<PdoLayout> = Vec::new();
    let mut num: u16 = 0;
    let mut cur: Vec<(u16, u8, SigType)> = Vec::new();
    let mut bits: u32 = 0;
    let cob = |num: u16| {
        let base: u16 = match dir {
            Direction::Tx => 0x180,
            Direction::Rx => 0x200,
        };
        base + 0x100 * num + u16::from(n.node_id)
    };
    let over = |e: (u16, u8, SigType), why: String| {
        err(
            format!("{at}.eds"),
            n.eds_path.display(),
            format!(
                "node {}, object {}: the {} set does not fit: {why}",
                n.name,
                hex(e.0, e.1),
                dir.name()
            ),
        )
    };
    for &e in entries {
        loop {
            let cap = if num < count {
                n.eds.mapping_capacity(dir, num).unwrap_or(0)
            } else {
                0
            };
            if num >= count {
                return Err(over(
                    e,
                    format!(
                        "{} {}s of at most 64 bits and their mapping capacity are full (the \
                         EDS declares {count})",
                        count,
                        dir.name()
                    ),
                ));
            }
            if bits + u32::from(e.2.bits()) <= PDO_BITS && cur.len() < usize::from(cap) {
                cur.push(e);
                bits += u32::from(e.2.bits());
                break;
            }
            if !cur.is_empty() {
                out.push(PdoLayout {
                    num: u8::try_from(num).unwrap_or(u8::MAX),
                    cob_id: cob(num),
                    entries: std::mem::take(&mut cur),
                });
            }
            bits = 0;
            num += 1;
        }
    }
    if !cur.is_empty() {
        out.push(PdoLayout {
            num: u8::try_from(num).unwrap_or(u8::MAX),
            cob_id: cob(num),
            entries: cur,
        });
    }
    Ok(out)
}
