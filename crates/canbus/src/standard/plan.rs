//! The standard part of `[can]` validated against the nodes' EDS files: [`StdPlan`], what the
//! standard master (`standard::master`), the runtime's `StandardProfile` and the simulated
//! standard devices are built from. Each node's PDO layout (greedy packing of the objects the
//! deployment names into its PDOs) and the per-bus load of that PDO set live here too.
//!
//! Not real-time: building a plan reads files and allocates.

use std::path::PathBuf;

use super::eds::Eds;
use crate::config::BusConfig;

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
