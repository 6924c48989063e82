//! A generic CiA 301 slave on an object dictionary built from an EDS: what a vendor's device
//! does on the bus, for the simulated standard devices (`shaketable-sim`'s `std_nodes`, the
//! drive simulator's `--profile cia408`) and for foreign masters testing against them.
//!
//! - object dictionary ([`Od`]): every entry of the EDS with its data type, access and PDO
//!   mappability, initialised from `DefaultValue` (`$NODEID` evaluated); sub-index 0 of every
//!   ARRAY and RECORD exists and is readable (added as "highest sub-index" when the EDS leaves
//!   it out);
//! - SDO server: expedited and segmented upload and download, CiA 301 abort codes
//!   ([`abort`]); block transfers are answered with "command unknown";
//! - NMT slave: boot-up message, pre-operational / operational / stopped, reset node (every
//!   value back to its default) and reset communication (0x1000–0x1FFF);
//! - heartbeat producer (0x1017) and consumer (0x1016), SYNC consumer (COB-ID 0x1005) with
//!   the optional counter (0x1019), EMCY producer (COB-ID 0x1014, error register 0x1001);
//! - PDOs: dynamic mapping of any mappable object within the EDS's mapping capacity
//!   following CiA 301 (mapping written only while the PDO's COB-ID has bit 31 set and
//!   sub-index 0 is 0; every entry validated; enabling checks the whole map), transmission
//!   types 0 (acyclic synchronous: at a SYNC after a change), 1–240 (every n-th SYNC, with the
//!   SYNC start value 0x18xx:06 when the SYNC carries a counter), 254/255 (event-driven: never
//!   on SYNC; on change, no closer than the inhibit time 0x18xx:03, and on the event timer
//!   0x18xx:05); RPDOs write their mapped objects, synchronous ones at the next SYNC;
//! - classic CAN only: CAN FD frames are not this device's and are ignored.
//!
//! The application (a valve, a sensor) reads and writes its values through [`Od`] between
//! frames and is called back through [`App`] (writes, SYNC, heartbeat loss).
//!
//! Real-time: [`Slave::new`] allocates the dictionary and the per-PDO state once; `boot`,
//! `handle` and `tick` allocate nothing (fixed buffers, [`FrameBuf`] output). The module denies
//! `unwrap`, `expect` and indexing.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use core::fmt;

use super::cia::{self, Obj};
use super::eds::{Direction, Eds, EdsAccess, EdsType, ObjectKind};
use crate::clock::Nanos;
use crate::codec::{NmtCommand, NmtState};
use crate::device::FrameBuf;
use crate::frame::CanFrame;

/// SDO abort codes (CiA 301 §7.2.4.3.17) the server sends.
pub mod abort {
    /// Toggle bit not alternated.
    pub const TOGGLE: u32 = 0x0503_0000;
    /// Client/server command specifier not valid or unknown.
    pub const UNKNOWN_COMMAND: u32 = 0x0504_0001;
    /// Attempt to read a write-only object.
    pub const WRITE_ONLY: u32 = 0x0601_0001;
    /// Attempt to write a read-only object.
    pub const READ_ONLY: u32 = 0x0601_0002;
    /// Object does not exist in the object dictionary.
    pub const NO_OBJECT: u32 = 0x0602_0000;
    /// Object cannot be mapped to the PDO.
    pub const CANNOT_MAP: u32 = 0x0604_0041;
    /// The number and length of the objects to be mapped would exceed the PDO length.
    pub const MAP_LENGTH: u32 = 0x0604_0042;
    /// General parameter incompatibility.
    pub const INCOMPATIBLE: u32 = 0x0604_0043;
    /// Data type does not match, length of service parameter does not match.
    pub const LENGTH: u32 = 0x0607_0010;
    /// Sub-index does not exist.
    pub const NO_SUBINDEX: u32 = 0x0609_0011;
    /// Value range of parameter exceeded (only for write access).
    pub const RANGE: u32 = 0x0609_0030;
    /// Data cannot be transferred or stored because of the present device state.
    pub const STATE: u32 = 0x0800_0022;
}

/// EMCY error codes the slave itself raises.
pub mod emcy_code {
    /// Error reset / no error.
    pub const RESET: u16 = 0x0000;
    /// Heartbeat consumer: life guard or heartbeat error.
    pub const HEARTBEAT: u16 = 0x8130;
    /// PDO not processed due to length error.
    pub const PDO_LENGTH: u16 = 0x8210;
    /// PDO length exceeded.
    pub const PDO_LENGTH_EXCEEDED: u16 = 0x8220;
    /// Unexpected SYNC data length.
    pub const SYNC_LENGTH: u16 = 0x8240;
}

/// Error register (0x1001) bits.
pub mod error_register {
    /// Generic error.
    pub const GENERIC: u8 = 0x01;
    /// Communication error (overrun, error state, heartbeat).
    pub const COMMUNICATION: u8 = 0x10;
    /// Device-profile-specific.
    pub const PROFILE: u8 = 0x20;
}

/// Longest value a segmented transfer carries (strings and domains of the EDS).
pub const SDO_BUF: usize = 256;
/// Room kept for a string or domain entry beyond its default value.
const STRING_ROOM: usize = 64;
/// EMCYs an application may raise between two calls of the slave.
const EMCY_QUEUE: usize = 4;
/// Largest classic PDO, bits.
const PDO_BITS: u32 = 64;

/// Why an EDS cannot be run as a slave.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SlaveError {
    /// The EDS file.
    pub file: String,
    /// What is wrong.
    pub reason: String,
}

impl fmt::Display for SlaveError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.file, self.reason)
    }
}

impl std::error::Error for SlaveError {}

/// One entry of the dictionary.
#[derive(Debug, Clone)]
struct OdEntry {
    obj: Obj,
    ty: EdsType,
    access: EdsAccess,
    pdo_mapping: bool,
    /// Bytes of a fixed-size type; 0 for strings and domains.
    size: u8,
    value: u64,
    default: u64,
    low: Option<i128>,
    high: Option<i128>,
    /// Strings and domains: the value (capacity fixed at construction).
    bytes: Vec<u8>,
    default_bytes: Vec<u8>,
}

impl OdEntry {
    fn signed(&self) -> bool {
        matches!(
            self.ty,
            EdsType::Integer8
                | EdsType::Integer16
                | EdsType::Integer24
                | EdsType::Integer32
                | EdsType::Integer64
        )
    }

    /// The raw value as a number for range checks.
    fn number(&self, raw: u64) -> i128 {
        if self.signed() {
            i128::from(sign_extend(raw, self.size))
        } else {
            i128::from(raw)
        }
    }
}

fn mask(size: u8) -> u64 {
    if size >= 8 {
        u64::MAX
    } else {
        (1u64 << (8 * u32::from(size))) - 1
    }
}

fn sign_extend(raw: u64, size: u8) -> i64 {
    if size == 0 || size >= 8 {
        return raw as i64;
    }
    let shift = 64 - 8 * u32::from(size);
    ((raw << shift) as i64) >> shift
}

fn parse_limit(s: &str, node_id: u8) -> Option<i128> {
    let t = s.trim().to_ascii_lowercase();
    let t = t.replace("$nodeid", &node_id.to_string());
    let mut total: i128 = 0;
    for term in t.split('+') {
        let term = term.trim();
        let (neg, body) = match term.strip_prefix('-') {
            Some(b) => (true, b.trim()),
            None => (false, term),
        };
        let v = match body.strip_prefix("0x") {
            Some(h) => i128::from_str_radix(h, 16).ok()?,
            None => body.parse::<i128>().ok()?,
        };
        total += if neg { -v } else { v };
    }
    Some(total)
}

/// An EMCY the application raised, sent at the slave's next call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EmcyMsg {
    /// CiA 301 error code (0 = error reset).
    pub code: u16,
    /// Manufacturer-specific bytes 3..8.
    pub data: [u8; 5],
}

/// The object dictionary. Sorted by address; lookups are binary searches; no allocation
/// after construction.
#[derive(Debug, Clone)]
pub struct Od {
    entries: Vec<OdEntry>,
    emcy: [Option<EmcyMsg>; EMCY_QUEUE],
}

impl Od {
    /// Builds the dictionary of `eds` for node `node_id`.
    pub fn from_eds(eds: &Eds, node_id: u8) -> Result<Od, SlaveError> {
        let bad = |reason: String| SlaveError {
            file: eds.file.display().to_string(),
            reason,
        };
        let mut entries: Vec<OdEntry> = Vec::new();
        for (obj, e) in eds.entries() {
            let size = e.data_type.bits().map_or(0, |b| b / 8);
            let (default, default_bytes) = match e.data_type {
                EdsType::VisibleString | EdsType::OctetString | EdsType::UnicodeString => {
                    (0, e.default.clone().unwrap_or_default().into_bytes())
                }
                EdsType::Domain | EdsType::Other(_) => (0, Vec::new()),
                EdsType::Real32 => {
                    let v = e
                        .default
                        .as_deref()
                        .and_then(|d| d.trim().parse::<f32>().ok())
                        .map_or(0, |f| u64::from(f.to_bits()));
                    (v, Vec::new())
                }
                EdsType::Real64 => {
                    let v = e
                        .default
                        .as_deref()
                        .and_then(|d| d.trim().parse::<f64>().ok())
                        .map_or(0, f64::to_bits);
                    (v, Vec::new())
                }
                _ => match e.default.as_deref() {
                    None => (0, Vec::new()),
                    Some(d) => {
                        let v = eds.default_value(obj, node_id).ok_or_else(|| {
                            bad(format!(
                                "line {}: {obj} DefaultValue = `{d}` is not a number",
                                e.line
                            ))
                        })?;
                        ((v as u64) & mask(size), Vec::new())
                    }
                },
            };
            let mut bytes = Vec::with_capacity(default_bytes.len() + STRING_ROOM);
            bytes.extend_from_slice(&default_bytes);
            entries.push(OdEntry {
                obj,
                ty: e.data_type,
                access: e.access,
                pdo_mapping: e.pdo_mapping,
                size,
                value: default,
                default,
                low: e.low_limit.as_deref().and_then(|s| parse_limit(s, node_id)),
                high: e
                    .high_limit
                    .as_deref()
                    .and_then(|s| parse_limit(s, node_id)),
                bytes,
                default_bytes,
            });
        }
        // Sub-index 0 of every ARRAY and RECORD: "highest sub-index supported", readable.
        let mut extra = Vec::new();
        let mut idx: Option<u16> = None;
        for e in &entries {
            if idx == Some(e.obj.index) {
                continue;
            }
            idx = Some(e.obj.index);
            let compound = matches!(
                eds.kind(e.obj.index),
                Some((ObjectKind::Array | ObjectKind::Record, _))
            );
            if compound && eds.get(Obj::new(e.obj.index, 0)).is_none() {
                let highest = entries
                    .iter()
                    .filter(|x| x.obj.index == e.obj.index)
                    .map(|x| x.obj.sub)
                    .max()
                    .unwrap_or(0);
                extra.push(OdEntry {
                    obj: Obj::new(e.obj.index, 0),
                    ty: EdsType::Unsigned8,
                    access: EdsAccess::Ro,
                    pdo_mapping: false,
                    size: 1,
                    value: u64::from(highest),
                    default: u64::from(highest),
                    low: None,
                    high: None,
                    bytes: Vec::new(),
                    default_bytes: Vec::new(),
                });
            }
        }
        entries.extend(extra);
        entries.sort_by_key(|e| e.obj);
        Ok(Od {
            entries,
            emcy: [None; EMCY_QUEUE],
        })
    }

    fn find(&self, obj: Obj) -> Option<&OdEntry> {
        let i = self.entries.binary_search_by_key(&obj, |e| e.obj).ok()?;
        self.entries.get(i)
    }

    fn find_mut(&mut self, obj: Obj) -> Option<&mut OdEntry> {
        let i = self.entries.binary_search_by_key(&obj, |e| e.obj).ok()?;
        self.entries.get_mut(i)
    }

    fn has_index(&self, index: u16) -> bool {
        let i = self.entries.partition_point(|e| e.obj < Obj::new(index, 0));
        self.entries.get(i).is_some_and(|e| e.obj.index == index)
    }

    /// The dictionary has `obj`.
    pub fn contains(&self, obj: Obj) -> bool {
        self.find(obj).is_some()
    }

    /// The raw value of a fixed-size entry (zero-extended), `None` if absent.
    pub fn get(&self, obj: Obj) -> Option<u64> {
        self.find(obj).map(|e| e.value)
    }

    /// The value as a signed number (sign-extended for INTEGERn types).
    pub fn get_i64(&self, obj: Obj) -> Option<i64> {
        self.find(obj).map(|e| {
            if e.signed() {
                sign_extend(e.value, e.size)
            } else {
                e.value as i64
            }
        })
    }

    /// Sets a fixed-size entry's raw value whatever its access (the application writes its
    /// measured values); masked to the type's size. `false` if absent.
    pub fn set(&mut self, obj: Obj, raw: u64) -> bool {
        match self.find_mut(obj) {
            Some(e) => {
                e.value = raw & mask(e.size);
                true
            }
            None => false,
        }
    }

    /// Sets a signed value (two's complement in the type's size).
    pub fn set_i64(&mut self, obj: Obj, v: i64) -> bool {
        self.set(obj, v as u64)
    }

    /// The bytes of a string or domain entry.
    pub fn bytes(&self, obj: Obj) -> Option<&[u8]> {
        self.find(obj).map(|e| e.bytes.as_slice())
    }

    /// Queues an EMCY (sent at the slave's next `handle` or `tick`); the oldest is dropped when
    /// the queue is full.
    pub fn raise_emcy(&mut self, code: u16, data: [u8; 5]) {
        let msg = Some(EmcyMsg { code, data });
        if let Some(slot) = self.emcy.iter_mut().find(|s| s.is_none()) {
            *slot = msg;
        } else {
            self.emcy.rotate_left(1);
            if let Some(last) = self.emcy.last_mut() {
                *last = msg;
            }
        }
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// No entries.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Every address, in order.
    pub fn objects(&self) -> impl Iterator<Item = Obj> + '_ {
        self.entries.iter().map(|e| e.obj)
    }

    /// Values back to their defaults; `comm_only`: only 0x1000–0x1FFF (reset communication).
    fn reset(&mut self, comm_only: bool) {
        for e in &mut self.entries {
            if comm_only && !(0x1000..=0x1FFF).contains(&e.obj.index) {
                continue;
            }
            e.value = e.default;
            e.bytes.clear();
            e.bytes.extend_from_slice(&e.default_bytes);
        }
        self.emcy = [None; EMCY_QUEUE];
    }
}

/// The application behind the slave: called back from `handle` and `tick`; every method has
/// a do-nothing default.
pub trait App {
    /// May refuse an SDO download of `raw` to `obj` with an abort code (after the slave's own
    /// checks passed).
    fn check_write(&mut self, _od: &Od, _obj: Obj, _raw: u64) -> Result<(), u32> {
        Ok(())
    }
    /// An SDO download or an RPDO stored `obj`.
    fn written(&mut self, _od: &mut Od, _obj: Obj) {}
    /// A SYNC while operational: synchronous RPDOs are applied, TPDOs not yet built — update
    /// the measured values here.
    fn on_sync(&mut self, _od: &mut Od, _now: Nanos) {}
    /// A heartbeat consumer entry (0x1016) timed out for `node`.
    fn heartbeat_lost(&mut self, _od: &mut Od, _node: u8) {}
    /// NMT reset node (the dictionary is back at its defaults).
    fn reset(&mut self, _od: &mut Od) {}
}

/// An application that does nothing (a bare CiA 301 slave).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoApp;

impl App for NoApp {}

#[derive(Debug, Clone, Copy, Default)]
struct TpdoState {
    sync_count: u8,
    started: bool,
    last: [u8; 8],
    last_len: u8,
    sent_once: bool,
    last_tx: Option<Nanos>,
    pending: bool,
}

#[derive(Debug, Clone, Copy, Default)]
struct RpdoState {
    data: [u8; 8],
    len: u8,
    pending: bool,
}

#[derive(Debug, Clone, Copy)]
enum Session {
    Idle,
    Upload {
        obj: Obj,
        len: usize,
        pos: usize,
        toggle: bool,
    },
    Download {
        obj: Obj,
        size: Option<usize>,
        len: usize,
        toggle: bool,
    },
}

/// Counters of the slave.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SlaveStats {
    /// SYNCs seen while operational.
    pub syncs: u64,
    /// TPDOs sent.
    pub tpdo_sent: u64,
    /// RPDOs accepted.
    pub rpdo_ok: u64,
    /// RPDOs refused (too short).
    pub rpdo_short: u64,
    /// SDO requests served.
    pub sdo_requests: u64,
    /// SDO aborts sent.
    pub sdo_aborts: u64,
    /// EMCYs sent.
    pub emcy_sent: u64,
    /// Heartbeats sent (boot-up included).
    pub heartbeats: u64,
}

/// A CiA 301 slave.
#[derive(Debug, Clone)]
pub struct Slave {
    node_id: u8,
    od: Od,
    nmt: NmtState,
    tpdo: Vec<TpdoState>,
    rpdo: Vec<RpdoState>,
    tpdo_cap: Vec<u8>,
    rpdo_cap: Vec<u8>,
    hb_last: Vec<Option<Nanos>>,
    hb_lost: Vec<bool>,
    next_hb: Nanos,
    session: Session,
    buf: [u8; SDO_BUF],
    sync_counter: u8,
    /// Counters.
    pub stats: SlaveStats,
}

impl Slave {
    /// A slave running `eds` as node `node_id` (1..=127); call [`Slave::boot`] to power it up.
    pub fn new(eds: &Eds, node_id: u8) -> Result<Slave, SlaveError> {
        let file = eds.file.display().to_string();
        if !(1..=127).contains(&node_id) {
            return Err(SlaveError {
                file,
                reason: format!("node id {node_id}: allowed 1..=127"),
            });
        }
        let od = Od::from_eds(eds, node_id)?;
        let count = |dir: Direction| {
            (0..512u16)
                .take_while(|n| od.has_index(dir.comm_index(*n)))
                .count()
        };
        let (nt, nr) = (count(Direction::Tx), count(Direction::Rx));
        let cap = |dir: Direction, n: usize| -> Vec<u8> {
            (0..n as u16)
                .map(|i| eds.mapping_capacity(dir, i).unwrap_or(0))
                .collect()
        };
        let consumers = usize::try_from(
            od.get(Obj::new(cia::CONSUMER_HEARTBEAT, 0))
                .unwrap_or(0)
                .min(127),
        )
        .unwrap_or(0);
        Ok(Slave {
            node_id,
            tpdo_cap: cap(Direction::Tx, nt),
            rpdo_cap: cap(Direction::Rx, nr),
            tpdo: vec![TpdoState::default(); nt],
            rpdo: vec![RpdoState::default(); nr],
            hb_last: vec![None; consumers],
            hb_lost: vec![false; consumers],
            od,
            nmt: NmtState::BootUp,
            next_hb: 0,
            session: Session::Idle,
            buf: [0; SDO_BUF],
            sync_counter: 0,
            stats: SlaveStats::default(),
        })
    }

    /// Node id.
    pub fn node_id(&self) -> u8 {
        self.node_id
    }
    /// NMT state.
    pub fn nmt(&self) -> NmtState {
        self.nmt
    }
    /// The dictionary.
    pub fn od(&self) -> &Od {
        &self.od
    }
    /// The dictionary, to change.
    pub fn od_mut(&mut self) -> &mut Od {
        &mut self.od
    }
    /// Number of TPDOs and RPDOs the EDS declares.
    pub fn pdo_counts(&self) -> (usize, usize) {
        (self.tpdo.len(), self.rpdo.len())
    }
    /// A consumer heartbeat (0x1016 entry `i`, 0-based) is lost.
    pub fn heartbeat_lost(&self) -> bool {
        self.hb_lost.iter().any(|l| *l)
    }

    /// Power-on: every value to its default, pre-operational, boot-up message.
    pub fn boot(&mut self, now: Nanos) -> FrameBuf {
        self.reset_state(now, false);
        let mut out = FrameBuf::default();
        self.push_heartbeat(&mut out, NmtState::BootUp);
        self.nmt = NmtState::PreOperational;
        out
    }

    fn reset_state(&mut self, now: Nanos, comm_only: bool) {
        self.od.reset(comm_only);
        for t in &mut self.tpdo {
            *t = TpdoState::default();
        }
        for r in &mut self.rpdo {
            *r = RpdoState::default();
        }
        for h in &mut self.hb_last {
            *h = None;
        }
        for l in &mut self.hb_lost {
            *l = false;
        }
        self.session = Session::Idle;
        self.sync_counter = 0;
        let period = self.od.get(cia::PRODUCER_HEARTBEAT).unwrap_or(0);
        self.next_hb = now.saturating_add(period * 1_000_000);
    }

    fn push_heartbeat(&mut self, out: &mut FrameBuf, state: NmtState) {
        out.push(CanFrame::classic_masked(
            0x700 + u16::from(self.node_id),
            &[state.code()],
        ));
        self.stats.heartbeats += 1;
    }

    fn sdo_rx(&self) -> u16 {
        0x600 + u16::from(self.node_id)
    }
    fn sdo_tx(&self) -> u16 {
        0x580 + u16::from(self.node_id)
    }
    fn sync_cob(&self) -> u16 {
        (self.od.get(cia::COB_ID_SYNC).unwrap_or(0x80) & 0x7FF) as u16
    }

    /// Handles one received frame; returns what the node sends in answer. Allocation-free.
    pub fn handle<A: App>(&mut self, now: Nanos, frame: &CanFrame, app: &mut A) -> FrameBuf {
        let mut out = FrameBuf::default();
        if frame.is_fd() {
            return out;
        }
        let cob = frame.cob_id();
        let b = frame.payload();
        if cob == crate::cob::NMT {
            if let [cs, target] = b {
                if *target == 0 || *target == self.node_id {
                    self.nmt_command(now, *cs, app, &mut out);
                }
            }
            return out;
        }
        if self.nmt == NmtState::Stopped || self.nmt == NmtState::BootUp {
            self.heartbeat_in(now, cob);
            return out;
        }
        if cob == self.sdo_rx() {
            if let Ok(data) = <[u8; 8]>::try_from(b) {
                self.stats.sdo_requests += 1;
                if let Some(resp) = self.sdo(now, &data, app) {
                    if resp.first() == Some(&0x80) {
                        self.stats.sdo_aborts += 1;
                    }
                    out.push(CanFrame::classic_masked(self.sdo_tx(), &resp));
                }
            }
        } else if cob == self.sync_cob() {
            self.on_sync(now, b, app, &mut out);
        } else if (0x701..=0x77F).contains(&cob) {
            self.heartbeat_in(now, cob);
        } else if self.nmt == NmtState::Operational {
            self.on_rpdo(cob, b, app, &mut out);
        }
        self.drain_emcy(&mut out);
        out
    }

    fn nmt_command<A: App>(&mut self, now: Nanos, cs: u8, app: &mut A, out: &mut FrameBuf) {
        match NmtCommand::from_code(cs) {
            Some(NmtCommand::Start) => {
                if self.nmt != NmtState::Operational {
                    // Event-driven TPDOs go out once on entering operational.
                    for t in &mut self.tpdo {
                        t.pending = true;
                        t.sync_count = 0;
                        t.started = false;
                    }
                }
                self.nmt = NmtState::Operational;
            }
            Some(NmtCommand::Stop) => self.nmt = NmtState::Stopped,
            Some(NmtCommand::EnterPreOperational) => self.nmt = NmtState::PreOperational,
            Some(NmtCommand::ResetNode) => {
                self.reset_state(now, false);
                app.reset(&mut self.od);
                self.push_heartbeat(out, NmtState::BootUp);
                self.nmt = NmtState::PreOperational;
            }
            Some(NmtCommand::ResetCommunication) => {
                self.reset_state(now, true);
                self.push_heartbeat(out, NmtState::BootUp);
                self.nmt = NmtState::PreOperational;
            }
            None => {}
        }
    }

    fn heartbeat_in(&mut self, now: Nanos, cob: u16) {
        if !(0x701..=0x77F).contains(&cob) {
            return;
        }
        let node = u64::from(cob - 0x700);
        for (i, (last, lost)) in self.hb_last.iter_mut().zip(&mut self.hb_lost).enumerate() {
            let v = self
                .od
                .get(Obj::new(cia::CONSUMER_HEARTBEAT, (i + 1) as u8))
                .unwrap_or(0);
            if (v >> 16) & 0xFF == node && v & 0xFFFF != 0 {
                *last = Some(now);
                *lost = false;
            }
        }
    }

    // --- SYNC and PDOs ------------------------------------------------------------------------

    fn on_sync<A: App>(&mut self, now: Nanos, b: &[u8], app: &mut A, out: &mut FrameBuf) {
        let overflow = self.od.get(cia::SYNC_COUNTER_OVERFLOW).unwrap_or(0) as u8;
        let counter = match (overflow, b) {
            (0, []) => None,
            (o, [c]) if o > 1 => Some(*c),
            _ => {
                self.od.raise_emcy(emcy_code::SYNC_LENGTH, [0; 5]);
                self.set_error_bit(error_register::COMMUNICATION);
                return;
            }
        };
        if self.nmt != NmtState::Operational {
            return;
        }
        self.stats.syncs += 1;
        self.sync_counter = counter.unwrap_or(0);
        // Synchronous RPDOs received since the last SYNC take effect now.
        for n in 0..self.rpdo.len() {
            let Some(r) = self.rpdo.get_mut(n) else {
                continue;
            };
            if !r.pending {
                continue;
            }
            r.pending = false;
            let (data, len) = (r.data, usize::from(r.len));
            self.apply_rpdo(n, data.get(..len).unwrap_or(&[]), app);
        }
        app.on_sync(&mut self.od, now);
        for n in 0..self.tpdo.len() {
            let Some((cob, ttype)) = self.pdo_comm(Direction::Tx, n) else {
                continue;
            };
            let send = match ttype {
                0 => {
                    let (data, len) = self.build_tpdo(n);
                    let changed = self.tpdo.get(n).is_some_and(|t| {
                        !t.sent_once || t.pending || t.last.get(..len) != data.get(..len)
                    });
                    changed
                }
                1..=240 => self.sync_due(n, ttype, counter),
                _ => false,
            };
            if send {
                self.send_tpdo(n, cob, now, out);
            }
        }
    }

    /// Counts SYNCs for TPDO `n` of type `every`; true at its every-th.
    fn sync_due(&mut self, n: usize, every: u8, counter: Option<u8>) -> bool {
        let start = self
            .od
            .get(Obj::new(cia::TPDO_COMM + n as u16, 6))
            .unwrap_or(0) as u8;
        let Some(t) = self.tpdo.get_mut(n) else {
            return false;
        };
        if !t.started {
            match counter {
                Some(c) if start != 0 && c != start => return false,
                Some(_) if start != 0 => {
                    // The SYNC whose counter equals the start value carries the first
                    // transmission (as CANopenNode does), then every `every`-th.
                    t.started = true;
                    t.sync_count = every.saturating_sub(1);
                }
                _ => {
                    t.started = true;
                    t.sync_count = 0;
                }
            }
        }
        t.sync_count = t.sync_count.saturating_add(1);
        if t.sync_count >= every {
            t.sync_count = 0;
            true
        } else {
            false
        }
    }

    /// COB-ID and transmission type of an enabled PDO.
    fn pdo_comm(&self, dir: Direction, n: usize) -> Option<(u16, u8)> {
        let idx = dir.comm_index(n as u16);
        let cob = self.od.get(Obj::new(idx, 1))?;
        if cob & u64::from(cia::PDO_INVALID) != 0 {
            return None;
        }
        let ttype = self.od.get(Obj::new(idx, 2)).unwrap_or(255) as u8;
        Some(((cob & 0x7FF) as u16, ttype))
    }

    /// The mapped entries of a PDO: (object, bytes) for i in 1..=sub0; `None` entries are
    /// dummies (RPDO) or invalid.
    fn map_entry(&self, dir: Direction, n: usize, i: u8) -> Option<(Obj, usize)> {
        let v = self.od.get(Obj::new(dir.map_index(n as u16), i))?;
        let obj = Obj::new((v >> 16) as u16, (v >> 8) as u8);
        Some((obj, ((v & 0xFF) / 8) as usize))
    }

    fn map_count(&self, dir: Direction, n: usize) -> u8 {
        self.od
            .get(Obj::new(dir.map_index(n as u16), 0))
            .unwrap_or(0) as u8
    }

    fn build_tpdo(&self, n: usize) -> ([u8; 8], usize) {
        let mut data = [0u8; 8];
        let mut pos = 0usize;
        for i in 1..=self.map_count(Direction::Tx, n) {
            let Some((obj, bytes)) = self.map_entry(Direction::Tx, n, i) else {
                continue;
            };
            let v = self.od.get(obj).unwrap_or(0).to_le_bytes();
            for (d, s) in data.iter_mut().skip(pos).zip(v.iter().take(bytes)) {
                *d = *s;
            }
            pos = (pos + bytes).min(8);
        }
        (data, pos)
    }

    fn send_tpdo(&mut self, n: usize, cob: u16, now: Nanos, out: &mut FrameBuf) {
        let (data, len) = self.build_tpdo(n);
        if len == 0 {
            return;
        }
        let Some(payload) = data.get(..len) else {
            return;
        };
        out.push(CanFrame::classic_masked(cob, payload));
        self.stats.tpdo_sent += 1;
        if let Some(t) = self.tpdo.get_mut(n) {
            t.last = data;
            t.last_len = len as u8;
            t.sent_once = true;
            t.last_tx = Some(now);
            t.pending = false;
        }
    }

    /// Asks for a TPDO of type 0 or 254/255 to be sent (an application event) at the next
    /// SYNC (type 0) or `tick` (event-driven).
    pub fn trigger_tpdo(&mut self, n: usize) {
        if let Some(t) = self.tpdo.get_mut(n) {
            t.pending = true;
        }
    }

    fn on_rpdo<A: App>(&mut self, cob: u16, b: &[u8], app: &mut A, out: &mut FrameBuf) {
        let _ = out;
        for n in 0..self.rpdo.len() {
            let Some((pcob, ttype)) = self.pdo_comm(Direction::Rx, n) else {
                continue;
            };
            if pcob != cob {
                continue;
            }
            let need: usize = (1..=self.map_count(Direction::Rx, n))
                .filter_map(|i| self.map_entry(Direction::Rx, n, i))
                .map(|(_, bytes)| bytes)
                .sum();
            if b.len() < need {
                self.stats.rpdo_short += 1;
                self.od.raise_emcy(emcy_code::PDO_LENGTH, [0; 5]);
                return;
            }
            if b.len() > need {
                self.od.raise_emcy(emcy_code::PDO_LENGTH_EXCEEDED, [0; 5]);
            }
            self.stats.rpdo_ok += 1;
            if ttype <= 240 {
                if let Some(r) = self.rpdo.get_mut(n) {
                    let len = b.len().min(8);
                    for (d, s) in r.data.iter_mut().zip(b) {
                        *d = *s;
                    }
                    r.len = len as u8;
                    r.pending = true;
                }
            } else {
                self.apply_rpdo(n, b, app);
            }
            return;
        }
    }

    fn apply_rpdo<A: App>(&mut self, n: usize, b: &[u8], app: &mut A) {
        let mut pos = 0usize;
        for i in 1..=self.map_count(Direction::Rx, n) {
            let Some((obj, bytes)) = self.map_entry(Direction::Rx, n, i) else {
                continue;
            };
            let mut v = [0u8; 8];
            for (d, s) in v.iter_mut().zip(b.iter().skip(pos).take(bytes)) {
                *d = *s;
            }
            pos += bytes;
            // Dummy entries (data type indices) have no value to store.
            if obj.index >= 0x1000 && self.od.set(obj, u64::from_le_bytes(v)) {
                app.written(&mut self.od, obj);
            }
        }
    }

    /// Time-driven work: heartbeat producer and consumer, event-driven TPDOs (change of
    /// state with the inhibit time, event timer), queued EMCYs. Allocation-free.
    pub fn tick<A: App>(&mut self, now: Nanos, app: &mut A) -> FrameBuf {
        let mut out = FrameBuf::default();
        if self.nmt == NmtState::BootUp {
            return out;
        }
        let period = self.od.get(cia::PRODUCER_HEARTBEAT).unwrap_or(0);
        if period > 0 && now >= self.next_hb {
            self.push_heartbeat(&mut out, self.nmt);
            // Catch up without a burst after a pause.
            let p = period * 1_000_000;
            self.next_hb = self.next_hb.saturating_add(p).max(now.saturating_add(1));
            if self.next_hb <= now {
                self.next_hb = now + p;
            }
        }
        self.consumer_check(now, app);
        if self.nmt == NmtState::Operational {
            for n in 0..self.tpdo.len() {
                self.event_tpdo(n, now, &mut out);
            }
        }
        self.drain_emcy(&mut out);
        out
    }

    fn consumer_check<A: App>(&mut self, now: Nanos, app: &mut A) {
        for i in 0..self.hb_last.len() {
            let v = self
                .od
                .get(Obj::new(cia::CONSUMER_HEARTBEAT, (i + 1) as u8))
                .unwrap_or(0);
            let ms = v & 0xFFFF;
            let node = ((v >> 16) & 0xFF) as u8;
            let (Some(Some(last)), Some(lost)) = (self.hb_last.get(i), self.hb_lost.get(i)) else {
                continue;
            };
            if ms == 0 || *lost || now.saturating_sub(*last) <= ms * 1_000_000 {
                continue;
            }
            if let Some(l) = self.hb_lost.get_mut(i) {
                *l = true;
            }
            self.set_error_bit(error_register::COMMUNICATION);
            self.od.raise_emcy(emcy_code::HEARTBEAT, [node, 0, 0, 0, 0]);
            app.heartbeat_lost(&mut self.od, node);
        }
    }

    fn event_tpdo(&mut self, n: usize, now: Nanos, out: &mut FrameBuf) {
        let Some((cob, ttype)) = self.pdo_comm(Direction::Tx, n) else {
            return;
        };
        if ttype < 254 {
            return;
        }
        let idx = cia::TPDO_COMM + n as u16;
        let inhibit = self.od.get(Obj::new(idx, 3)).unwrap_or(0) * 100_000;
        let timer = self.od.get(Obj::new(idx, 5)).unwrap_or(0) * 1_000_000;
        let (data, len) = self.build_tpdo(n);
        let Some(t) = self.tpdo.get(n) else {
            return;
        };
        let since = t.last_tx.map(|l| now.saturating_sub(l));
        if since.is_some_and(|s| s < inhibit) {
            return;
        }
        let changed = !t.sent_once
            || t.pending
            || t.last.get(..len) != data.get(..len)
            || t.last_len as usize != len;
        let timer_due = timer > 0 && since.is_some_and(|s| s >= timer);
        if changed || timer_due {
            self.send_tpdo(n, cob, now, out);
        }
    }

    fn set_error_bit(&mut self, bit: u8) {
        let r = self.od.get(cia::ERROR_REGISTER).unwrap_or(0) as u8;
        self.od.set(cia::ERROR_REGISTER, u64::from(r | bit));
    }

    fn drain_emcy(&mut self, out: &mut FrameBuf) {
        let cob = self.od.get(Obj::new(0x1014, 0));
        let cob = match cob {
            Some(c) if c & u64::from(cia::PDO_INVALID) != 0 => None,
            Some(c) => Some((c & 0x7FF) as u16),
            None => Some(0x80 + u16::from(self.node_id)),
        };
        for slot in 0..EMCY_QUEUE {
            let Some(m) = self.od.emcy.get_mut(slot).and_then(Option::take) else {
                continue;
            };
            if m.code == emcy_code::RESET {
                self.od.set(cia::ERROR_REGISTER, 0);
            } else {
                let r = self.od.get(cia::ERROR_REGISTER).unwrap_or(0) as u8;
                self.od
                    .set(cia::ERROR_REGISTER, u64::from(r | error_register::GENERIC));
            }
            let Some(cob) = cob else {
                continue;
            };
            let c = m.code.to_le_bytes();
            let reg = self.od.get(cia::ERROR_REGISTER).unwrap_or(0) as u8;
            let d = m.data;
            out.push(CanFrame::classic_masked(
                cob,
                &[c[0], c[1], reg, d[0], d[1], d[2], d[3], d[4]],
            ));
            self.stats.emcy_sent += 1;
        }
    }

    // --- SDO server ---------------------------------------------------------------------------

    fn sdo<A: App>(&mut self, now: Nanos, d: &[u8; 8], app: &mut A) -> Option<[u8; 8]> {
        let _ = now;
        let [cs, i0, i1, sub, ..] = *d;
        let obj = Obj::new(u16::from_le_bytes([i0, i1]), sub);
        let abort_at = |o: Obj, code: u32| -> [u8; 8] {
            let i = o.index.to_le_bytes();
            let c = code.to_le_bytes();
            [0x80, i[0], i[1], o.sub, c[0], c[1], c[2], c[3]]
        };
        match cs >> 5 {
            // Initiate download.
            1 => {
                self.session = Session::Idle;
                let e = cs & 0x02 != 0;
                let s = cs & 0x01 != 0;
                if e {
                    let n = if s { usize::from((cs >> 2) & 3) } else { 0 };
                    let len = 4 - n;
                    let data = d.get(4..4 + len).unwrap_or(&[]);
                    let unspecified = !s;
                    Some(match self.download(obj, data, unspecified, app) {
                        Ok(()) => ack(0x60, obj),
                        Err(code) => abort_at(obj, code),
                    })
                } else {
                    let size = if s {
                        Some(u32::from_le_bytes([d[4], d[5], d[6], d[7]]) as usize)
                    } else {
                        None
                    };
                    if let Err(code) = self.check_download_start(obj, size) {
                        return Some(abort_at(obj, code));
                    }
                    self.session = Session::Download {
                        obj,
                        size,
                        len: 0,
                        toggle: false,
                    };
                    Some(ack(0x60, obj))
                }
            }
            // Download segment.
            0 => {
                let Session::Download {
                    obj: o,
                    size,
                    len,
                    toggle,
                } = self.session
                else {
                    return Some(abort_at(obj, abort::UNKNOWN_COMMAND));
                };
                let t = cs & 0x10 != 0;
                if t != toggle {
                    self.session = Session::Idle;
                    return Some(abort_at(o, abort::TOGGLE));
                }
                let n = usize::from((cs >> 1) & 7);
                let last = cs & 0x01 != 0;
                let seg = d.get(1..8 - n).unwrap_or(&[]);
                let end = len + seg.len();
                let Some(dst) = self.buf.get_mut(len..end) else {
                    self.session = Session::Idle;
                    return Some(abort_at(o, abort::LENGTH));
                };
                dst.copy_from_slice(seg);
                let resp = [0x20 | if t { 0x10 } else { 0 }, 0, 0, 0, 0, 0, 0, 0];
                if !last {
                    self.session = Session::Download {
                        obj: o,
                        size,
                        len: end,
                        toggle: !toggle,
                    };
                    return Some(resp);
                }
                self.session = Session::Idle;
                if size.is_some_and(|s| s != end) {
                    return Some(abort_at(o, abort::LENGTH));
                }
                let data = self.buf;
                match self.download(o, data.get(..end).unwrap_or(&[]), false, app) {
                    Ok(()) => Some(resp),
                    Err(code) => Some(abort_at(o, code)),
                }
            }
            // Initiate upload.
            2 => {
                self.session = Session::Idle;
                match self.upload_start(obj) {
                    Err(code) => Some(abort_at(obj, code)),
                    Ok(len) if len > 0 && len <= 4 => {
                        let mut r = ack(0x43 | (((4 - len) as u8) << 2), obj);
                        for (dst, src) in r.iter_mut().skip(4).zip(self.buf.iter().take(len)) {
                            *dst = *src;
                        }
                        Some(r)
                    }
                    Ok(len) => {
                        self.session = Session::Upload {
                            obj,
                            len,
                            pos: 0,
                            toggle: false,
                        };
                        let mut r = ack(0x41, obj);
                        for (dst, src) in r.iter_mut().skip(4).zip((len as u32).to_le_bytes()) {
                            *dst = src;
                        }
                        Some(r)
                    }
                }
            }
            // Upload segment.
            3 => {
                let Session::Upload {
                    obj: o,
                    len,
                    pos,
                    toggle,
                } = self.session
                else {
                    return Some(abort_at(obj, abort::UNKNOWN_COMMAND));
                };
                let t = cs & 0x10 != 0;
                if t != toggle {
                    self.session = Session::Idle;
                    return Some(abort_at(o, abort::TOGGLE));
                }
                let end = (pos + 7).min(len);
                let chunk = self.buf.get(pos..end).unwrap_or(&[]);
                let n = 7 - chunk.len();
                let last = end >= len;
                let mut r = [0u8; 8];
                r[0] = (if t { 0x10 } else { 0 }) | ((n as u8) << 1) | u8::from(last);
                for (dst, src) in r.iter_mut().skip(1).zip(chunk) {
                    *dst = *src;
                }
                self.session = if last {
                    Session::Idle
                } else {
                    Session::Upload {
                        obj: o,
                        len,
                        pos: end,
                        toggle: !toggle,
                    }
                };
                Some(r)
            }
            // Abort transfer: no answer.
            4 => {
                self.session = Session::Idle;
                None
            }
            _ => {
                self.session = Session::Idle;
                Some(abort_at(obj, abort::UNKNOWN_COMMAND))
            }
        }
    }

    fn missing(&self, obj: Obj) -> u32 {
        if self.od.has_index(obj.index) {
            abort::NO_SUBINDEX
        } else {
            abort::NO_OBJECT
        }
    }

    /// Copies the value of `obj` into the session buffer; its length.
    fn upload_start(&mut self, obj: Obj) -> Result<usize, u32> {
        let e = self.od.find(obj).ok_or_else(|| self.missing(obj))?;
        if !e.access.readable() {
            return Err(abort::WRITE_ONLY);
        }
        if e.size > 0 {
            let v = e.value.to_le_bytes();
            let len = usize::from(e.size);
            for (d, s) in self.buf.iter_mut().zip(v.iter().take(len)) {
                *d = *s;
            }
            Ok(len)
        } else {
            let len = e.bytes.len().min(SDO_BUF);
            let src = e.bytes.get(..len).unwrap_or(&[]);
            if let Some(dst) = self.buf.get_mut(..len) {
                dst.copy_from_slice(src);
            }
            Ok(len)
        }
    }

    fn check_download_start(&self, obj: Obj, size: Option<usize>) -> Result<(), u32> {
        let e = self.od.find(obj).ok_or_else(|| self.missing(obj))?;
        if !e.access.writable() {
            return Err(abort::READ_ONLY);
        }
        match size {
            Some(s) if e.size > 0 && s != usize::from(e.size) => Err(abort::LENGTH),
            Some(s) if e.size == 0 && s > e.bytes.capacity().min(SDO_BUF) => Err(abort::LENGTH),
            _ => Ok(()),
        }
    }

    /// An SDO download of `data` to `obj` with every check; `unspecified`: an expedited
    /// transfer that did not say its size (the value's own size is taken).
    fn download<A: App>(
        &mut self,
        obj: Obj,
        data: &[u8],
        unspecified: bool,
        app: &mut A,
    ) -> Result<(), u32> {
        let e = self.od.find(obj).ok_or_else(|| self.missing(obj))?;
        if !e.access.writable() {
            return Err(abort::READ_ONLY);
        }
        if e.size == 0 {
            if data.len() > e.bytes.capacity() {
                return Err(abort::LENGTH);
            }
            if let Some(e) = self.od.find_mut(obj) {
                e.bytes.clear();
                e.bytes.extend_from_slice(data);
            }
            app.written(&mut self.od, obj);
            return Ok(());
        }
        let size = usize::from(e.size);
        let data = if unspecified {
            data.get(..size).ok_or(abort::LENGTH)?
        } else {
            data
        };
        if data.len() != size {
            return Err(abort::LENGTH);
        }
        let mut v = [0u8; 8];
        for (d, s) in v.iter_mut().zip(data) {
            *d = *s;
        }
        let raw = u64::from_le_bytes(v);
        let num = e.number(raw);
        let out_of_range = e.low.is_some_and(|l| num < l) || e.high.is_some_and(|h| num > h);
        // The communication objects' own rules first: they name the cause more precisely
        // (a mapping over capacity is 0x06040042, not a range error).
        self.check_comm(obj, raw)?;
        if out_of_range {
            return Err(abort::RANGE);
        }
        app.check_write(&self.od, obj, raw)?;
        self.od.set(obj, raw);
        self.after_comm_write(obj);
        app.written(&mut self.od, obj);
        Ok(())
    }

    /// CiA 301 rules of the communication objects.
    fn check_comm(&self, obj: Obj, raw: u64) -> Result<(), u32> {
        let idx = obj.index;
        let pdo = |base: u16, n: usize| idx >= base && usize::from(idx - base) < n;
        if obj == cia::COB_ID_SYNC {
            // This device consumes SYNC only: bit 30 (generate) and 29 (29-bit id) refused.
            if raw & (3 << 29) != 0 {
                return Err(abort::RANGE);
            }
        } else if obj == cia::SYNC_COUNTER_OVERFLOW {
            if raw == 1 || raw > 240 {
                return Err(abort::RANGE);
            }
            if self.nmt == NmtState::Operational {
                return Err(abort::STATE);
            }
        } else if idx == cia::CONSUMER_HEARTBEAT && obj.sub > 0 {
            let node = (raw >> 16) & 0xFF;
            if raw & 0xFF00_0000 != 0 {
                return Err(abort::RANGE);
            }
            let clash = (1..=self.hb_last.len() as u8).any(|s| {
                s != obj.sub
                    && raw & 0xFFFF != 0
                    && self
                        .od
                        .get(Obj::new(idx, s))
                        .is_some_and(|o| (o >> 16) & 0xFF == node && o & 0xFFFF != 0)
            });
            if clash {
                return Err(abort::INCOMPATIBLE);
            }
        } else if pdo(cia::RPDO_COMM, self.rpdo.len()) {
            self.check_pdo_comm(
                Direction::Rx,
                usize::from(idx - cia::RPDO_COMM),
                obj.sub,
                raw,
            )?;
        } else if pdo(cia::TPDO_COMM, self.tpdo.len()) {
            self.check_pdo_comm(
                Direction::Tx,
                usize::from(idx - cia::TPDO_COMM),
                obj.sub,
                raw,
            )?;
        } else if pdo(cia::RPDO_MAP, self.rpdo.len()) {
            self.check_pdo_map(
                Direction::Rx,
                usize::from(idx - cia::RPDO_MAP),
                obj.sub,
                raw,
            )?;
        } else if pdo(cia::TPDO_MAP, self.tpdo.len()) {
            self.check_pdo_map(
                Direction::Tx,
                usize::from(idx - cia::TPDO_MAP),
                obj.sub,
                raw,
            )?;
        }
        Ok(())
    }

    fn pdo_valid(&self, dir: Direction, n: usize) -> bool {
        self.od
            .get(Obj::new(dir.comm_index(n as u16), 1))
            .is_some_and(|c| c & u64::from(cia::PDO_INVALID) == 0)
    }

    fn check_pdo_comm(&self, dir: Direction, n: usize, sub: u8, raw: u64) -> Result<(), u32> {
        match sub {
            1 => {
                let new_valid = raw & u64::from(cia::PDO_INVALID) == 0;
                if raw & (1 << 29) != 0 {
                    return Err(abort::RANGE); // 29-bit identifiers: not on this device.
                }
                if !new_valid {
                    return Ok(());
                }
                let id = (raw & 0x7FF) as u16;
                if restricted_cob(id) {
                    return Err(abort::RANGE);
                }
                if self.pdo_valid(dir, n) {
                    let old = self
                        .od
                        .get(Obj::new(dir.comm_index(n as u16), 1))
                        .unwrap_or(0);
                    // CiA 301: bits 0..29 may not change while the PDO exists.
                    return if old & 0x3FFF_FFFF == raw & 0x3FFF_FFFF {
                        Ok(())
                    } else {
                        Err(abort::RANGE)
                    };
                }
                // Enabling: the whole map must be valid.
                let count = self.map_count(dir, n);
                let mut bits = 0u32;
                for i in 1..=count {
                    let v = self
                        .od
                        .get(Obj::new(dir.map_index(n as u16), i))
                        .unwrap_or(0);
                    bits += self.check_map_entry(dir, v)?;
                }
                if bits > PDO_BITS {
                    return Err(abort::MAP_LENGTH);
                }
                Ok(())
            }
            2 => {
                let ok = match dir {
                    Direction::Tx => raw <= 240 || raw == 254 || raw == 255,
                    Direction::Rx => raw <= 240 || raw == 254 || raw == 255,
                };
                if ok {
                    Ok(())
                } else {
                    Err(abort::RANGE)
                }
            }
            3 if dir == Direction::Tx && self.pdo_valid(dir, n) => Err(abort::STATE),
            6 if raw > 240 => Err(abort::RANGE),
            _ => Ok(()),
        }
    }

    fn check_pdo_map(&self, dir: Direction, n: usize, sub: u8, raw: u64) -> Result<(), u32> {
        if self.pdo_valid(dir, n) {
            return Err(abort::STATE);
        }
        let cap = match dir {
            Direction::Tx => self.tpdo_cap.get(n),
            Direction::Rx => self.rpdo_cap.get(n),
        }
        .copied()
        .unwrap_or(0);
        if sub == 0 {
            if raw > u64::from(cap) {
                return Err(abort::MAP_LENGTH);
            }
            let mut bits = 0u32;
            for i in 1..=(raw as u8) {
                let v = self
                    .od
                    .get(Obj::new(dir.map_index(n as u16), i))
                    .unwrap_or(0);
                bits += self.check_map_entry(dir, v)?;
            }
            if bits > PDO_BITS {
                return Err(abort::MAP_LENGTH);
            }
            return Ok(());
        }
        if self.map_count(dir, n) != 0 {
            return Err(abort::STATE);
        }
        if raw == 0 {
            return Ok(()); // clearing an entry
        }
        self.check_map_entry(dir, raw).map(|_| ())
    }

    /// Validates one mapping entry `index<<16 | sub<<8 | bits`; its length in bits.
    fn check_map_entry(&self, dir: Direction, v: u64) -> Result<u32, u32> {
        let obj = Obj::new((v >> 16) as u16, (v >> 8) as u8);
        let bits = (v & 0xFF) as u32;
        if bits == 0 || !bits.is_multiple_of(8) {
            return Err(abort::CANNOT_MAP);
        }
        if bits > PDO_BITS {
            return Err(abort::MAP_LENGTH);
        }
        // Dummy mapping (a data type index, RPDO only): fills bytes the device ignores.
        if (0x0002..=0x0007).contains(&obj.index) && obj.sub == 0 {
            let ty_bits = EdsType::from_code(obj.index).bits().map_or(0, u32::from);
            return if dir == Direction::Rx && ty_bits == bits {
                Ok(bits)
            } else {
                Err(abort::CANNOT_MAP)
            };
        }
        let e = self.od.find(obj).ok_or_else(|| self.missing(obj))?;
        let dir_ok = match dir {
            Direction::Tx => e.access.tpdo(),
            Direction::Rx => e.access.rpdo(),
        };
        if !e.pdo_mapping || !dir_ok || e.size == 0 || u32::from(e.size) * 8 != bits {
            return Err(abort::CANNOT_MAP);
        }
        Ok(bits)
    }

    fn after_comm_write(&mut self, obj: Obj) {
        if obj == cia::PRODUCER_HEARTBEAT {
            // Restarts the producer at the new period (0 stops it).
            self.next_hb = 0;
        } else if obj.index == cia::CONSUMER_HEARTBEAT && obj.sub > 0 {
            let i = usize::from(obj.sub - 1);
            if let (Some(l), Some(lost)) = (self.hb_last.get_mut(i), self.hb_lost.get_mut(i)) {
                *l = None;
                *lost = false;
            }
        } else if (cia::TPDO_COMM..cia::TPDO_COMM + self.tpdo.len() as u16).contains(&obj.index)
            && obj.sub == 1
        {
            if let Some(t) = self.tpdo.get_mut(usize::from(obj.index - cia::TPDO_COMM)) {
                *t = TpdoState {
                    pending: true,
                    ..TpdoState::default()
                };
            }
        }
    }
}

fn ack(cs: u8, o: Obj) -> [u8; 8] {
    let i = o.index.to_le_bytes();
    [cs, i[0], i[1], o.sub, 0, 0, 0, 0]
}

/// COB-IDs CiA 301 reserves (NMT, SYNC/EMCY default range start, TIME, SDO, heartbeat,
/// LSS) that a PDO may not use.
pub const fn restricted_cob(id: u16) -> bool {
    matches!(id, 0x000 | 0x001..=0x07F | 0x101..=0x180 | 0x581..=0x5FF | 0x601..=0x67F
        | 0x6E0..=0x6FF | 0x701..=0x77F | 0x780..=0x7FF)
}

#[cfg(test)]
#[path = "slave_tests.rs"]
mod tests;
