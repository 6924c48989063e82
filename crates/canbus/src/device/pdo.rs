//! The device side's PDO machinery (CiA 301): mapping tables resolved against the object
//! dictionary, packing and unpacking of the mapped objects (LSB first, in mapping order), the
//! checks of mapping entries with their SDO abort codes, and the per-PDO state of the
//! transmission types. Allocation-free: the device runs it for every frame.
#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used)]

use crate::clock::Nanos;
use crate::frame::MAX_FD_LEN;
use crate::od::{self, Access, OdEntry, PdoDir};
use crate::sdo::{abort, ObjAddr};

/// COB-ID bit 31: the PDO does not exist (is invalid).
pub(super) const INVALID: u32 = 0x8000_0000;
/// COB-ID bit 30: no RTR allowed on this PDO (stored as written; this device never answers
/// an RTR, so either value is honest).
const NO_RTR: u32 = 0x4000_0000;
/// COB-ID bit 29: 29-bit identifier (not supported).
const EXTENDED: u32 = 0x2000_0000;

/// Which PDO parameter object an index is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Param {
    /// 0x1400+n / 0x1800+n.
    Comm,
    /// 0x1600+n / 0x1A00+n.
    Map,
}

/// The PDO parameter object at `index`, with its direction and PDO number (0 = PDO1).
pub(super) fn pdo_param(index: u16) -> Option<(Param, PdoDir, u8)> {
    let num = (index & 0x3) as u8;
    match index {
        0x1400..=0x1403 => Some((Param::Comm, PdoDir::Rx, num)),
        0x1600..=0x1603 => Some((Param::Map, PdoDir::Rx, num)),
        0x1800..=0x1803 => Some((Param::Comm, PdoDir::Tx, num)),
        0x1A00..=0x1A03 => Some((Param::Map, PdoDir::Tx, num)),
        _ => None,
    }
}

/// Communication parameter index of a PDO.
pub(super) const fn comm_index(dir: PdoDir, num: u8) -> u16 {
    match dir {
        PdoDir::Rx => 0x1400 + num as u16,
        PdoDir::Tx => 0x1800 + num as u16,
    }
}

/// Mapping parameter index of a PDO.
pub(super) const fn map_index(dir: PdoDir, num: u8) -> u16 {
    match dir {
        PdoDir::Rx => 0x1600 + num as u16,
        PdoDir::Tx => 0x1A00 + num as u16,
    }
}

/// Position of `a` in a dictionary sorted by address ([`od::default_od`] sorts it).
pub(super) fn find(od: &[OdEntry], a: ObjAddr) -> Option<usize> {
    od.binary_search_by_key(&a, |e| e.addr).ok()
}

/// Value of `index:sub` (0 if absent).
pub(super) fn value(od: &[OdEntry], index: u16, sub: u8) -> u32 {
    find(od, ObjAddr { index, sub })
        .and_then(|i| od.get(i))
        .map_or(0, |e| e.value)
}

/// `value` cut to an entry's size (dictionary values are the raw bits, zero-extended).
pub(super) const fn masked(value: u32, size: u8) -> u32 {
    match size {
        1 => value & 0xFF,
        2 => value & 0xFFFF,
        _ => value,
    }
}

/// Transmission types this device supports, for RPDOs and TPDOs alike: 0 (acyclic
/// synchronous), 1..=240 (every n-th SYNC), 254/255 (event-driven). 241..=251 are reserved;
/// 252/253 (RTR-only) are refused because the device answers no remote frames.
pub(super) const fn transmission_type_supported(t: u32) -> bool {
    matches!(t, 0..=240 | 254 | 255)
}

/// Checks a COB-ID written to sub-index 1 of a communication parameter whose current value
/// is `current`. `mapped_bytes` is the PDO's mapped length, `max_bytes` the bus's PDO length.
pub(super) fn check_cob_id(
    current: u32,
    value: u32,
    mapped_bytes: usize,
    max_bytes: usize,
) -> Result<(), u32> {
    if value & EXTENDED != 0 || value & !(INVALID | NO_RTR | EXTENDED | 0x7FF) != 0 {
        return Err(abort::RANGE);
    }
    if value & INVALID != 0 {
        return Ok(());
    }
    if value & 0x7FF == 0 {
        return Err(abort::RANGE);
    }
    if current & INVALID == 0 {
        // CiA 301: bits 0..29 are not changed while the PDO exists.
        return if (current ^ value) & 0x7FF == 0 {
            Ok(())
        } else {
            Err(abort::RANGE)
        };
    }
    if mapped_bytes > max_bytes {
        return Err(abort::MAP_LEN);
    }
    Ok(())
}

/// One resolved mapping entry: where its object is in the dictionary (`None`: a dummy entry,
/// 0x0002..=0x0007, packed as zeros / skipped on receive) and its length.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(super) struct Slot {
    pos: Option<usize>,
    bytes: u8,
    /// The node's TPDO sequence counter (0x2001:02): the transmission's own counter, left out
    /// when an event-driven PDO looks for a change of its data.
    seq_tx: bool,
}

/// Checks one mapping entry (`index << 16 | sub << 8 | bits`) for a PDO of direction `dir`:
/// the object exists (else 0x06040041), is PDO-mappable (0x06040041), is writable for an RPDO
/// and readable for a TPDO (0x06040041), and `bits` is its length (0x06040041; mapping is
/// byte-granular, EDS `Granularity=8`). Dummy entries map data types 0x0002..=0x0007
/// (`[DummyUsage]`; 0x0001 BOOLEAN is not supported).
pub(super) fn entry_slot(od: &[OdEntry], dir: PdoDir, entry: u32) -> Result<Slot, u32> {
    let index = (entry >> 16) as u16;
    let sub = (entry >> 8) as u8;
    let bits = entry as u8;
    if let Some(dummy) = od::dummy_bits(index) {
        let size = dummy / 8;
        return if sub == 0 && bits == size * 8 {
            Ok(Slot {
                pos: None,
                bytes: size,
                seq_tx: false,
            })
        } else {
            Err(abort::CANNOT_MAP)
        };
    }
    let a = ObjAddr { index, sub };
    let pos = find(od, a).ok_or(abort::CANNOT_MAP)?;
    let e = od.get(pos).ok_or(abort::CANNOT_MAP)?;
    let writable = e.access == Access::Rw;
    if !od::describe(index, sub).mappable
        || (dir == PdoDir::Rx && !writable)
        || u16::from(bits) != u16::from(e.size) * 8
    {
        return Err(abort::CANNOT_MAP);
    }
    Ok(Slot {
        pos: Some(pos),
        bytes: e.size,
        seq_tx: a
            == ObjAddr {
                index: 0x2001,
                sub: 2,
            },
    })
}

/// A PDO's mapping, resolved against the dictionary: at most
/// [`od::MAX_MAPPING_CAPACITY`] entries.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(super) struct Mapping {
    slots: [Slot; od::MAX_MAPPING_CAPACITY],
    n: usize,
    /// Mapped length, bytes.
    pub bytes: usize,
    /// The mapping is the project's own default for this PDO ([`od::pdo_set`] for the
    /// device's command mode and bus kind): the profile's encoder and decoder serve it.
    pub own: bool,
}

impl Mapping {
    /// Resolves mapping object `map_index` of `od` with its first `count` entries.
    pub(super) fn resolve(
        od: &[OdEntry],
        dir: PdoDir,
        map_index: u16,
        count: u32,
    ) -> Result<Mapping, u32> {
        let mut m = Mapping::default();
        if count as usize > m.slots.len() {
            return Err(abort::MAP_LEN);
        }
        for (k, slot) in m.slots.iter_mut().enumerate().take(count as usize) {
            let entry = value(od, map_index, k as u8 + 1);
            *slot = entry_slot(od, dir, entry)?;
            m.bytes += usize::from(slot.bytes);
            m.n = k + 1;
        }
        Ok(m)
    }

    /// Number of mapped entries.
    pub(super) fn len(&self) -> usize {
        self.n
    }

    fn entries(&self) -> &[Slot] {
        self.slots.get(..self.n).unwrap_or(&[])
    }

    /// Packs the mapped objects' values into `buf`, LSB first, in mapping order (dummies as
    /// zeros; with `zero_seq` the sequence counter too); returns the length.
    pub(super) fn pack(&self, od: &[OdEntry], buf: &mut [u8; MAX_FD_LEN], zero_seq: bool) -> usize {
        let mut at = 0usize;
        for s in self.entries() {
            let v = match s.pos {
                Some(p) if !(zero_seq && s.seq_tx) => od.get(p).map_or(0, |e| e.value),
                _ => 0,
            };
            let bytes = v.to_le_bytes();
            let n = usize::from(s.bytes);
            if let (Some(to), Some(from)) = (buf.get_mut(at..at + n), bytes.get(..n)) {
                to.copy_from_slice(from);
            }
            at += n;
        }
        at
    }

    /// Writes the mapped objects from a received payload (which holds at least
    /// [`Mapping::bytes`]).
    pub(super) fn unpack(&self, od: &mut [OdEntry], data: &[u8]) {
        let mut at = 0usize;
        for s in self.entries() {
            let n = usize::from(s.bytes);
            if let (Some(p), Some(src)) = (s.pos, data.get(at..at + n)) {
                let mut le = [0u8; 4];
                if let Some(to) = le.get_mut(..n) {
                    to.copy_from_slice(src);
                }
                if let Some(e) = od.get_mut(p) {
                    e.value = u32::from_le_bytes(le);
                }
            }
            at += n;
        }
    }
}

/// Transmission state of one TPDO.
#[derive(Debug, Clone, Copy)]
pub(super) struct TxState {
    /// SYNCs counted towards the next transmission of types 1..=240.
    pub syncs: u32,
    /// Start of the running event-timer period (the last transmission, or when the PDO
    /// became valid or the node operational).
    pub timer_from: Nanos,
    /// The last transmission (for the inhibit time).
    pub last_sent: Option<Nanos>,
    /// The data last sent (sequence counter zeroed), for change detection; `None` before the
    /// first transmission.
    pub sent: Option<([u8; MAX_FD_LEN], usize)>,
}

impl TxState {
    /// Fresh state: as after the PDO became valid at `now`.
    pub(super) const fn new(now: Nanos) -> TxState {
        TxState {
            syncs: 0,
            timer_from: now,
            last_sent: None,
            sent: None,
        }
    }
}

/// A received synchronous RPDO, applied at the next SYNC.
#[derive(Debug, Clone, Copy)]
pub(super) struct RxBuf {
    /// Payload.
    pub data: [u8; MAX_FD_LEN],
    /// Holds a payload not yet applied.
    pub full: bool,
}

impl RxBuf {
    /// Empty.
    pub(super) const EMPTY: RxBuf = RxBuf {
        data: [0; MAX_FD_LEN],
        full: false,
    };
}
