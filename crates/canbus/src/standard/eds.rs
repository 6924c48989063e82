//! Electronic data sheets (CiA 306 EDS): what a vendor says its device's object dictionary
//! holds. The parser reads the INI text into objects with their data type, access, PDO
//! mappability and default value, expands `CompactSubObj` arrays, evaluates `$NODEID`
//! expressions, and keeps the line of every entry for error messages.
//!
//! Written here rather than on an INI crate: the errors must name the file and line (the INI
//! crates on crates.io drop line numbers), and EDS has rules of its own (sub-object sections
//! `[1018sub2]`, compact arrays, `$NODEID+0x180`) that sit on top of any INI reader anyway.
//!
//! Not real-time: parsing allocates. Use it at start-up and in `shaketable check`.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use super::cia::Obj;

/// A CiA 301 data type as an EDS names it (`DataType=0x0007`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EdsType {
    /// BOOLEAN (0x0001).
    Boolean,
    /// INTEGER8 (0x0002).
    Integer8,
    /// INTEGER16 (0x0003).
    Integer16,
    /// INTEGER32 (0x0004).
    Integer32,
    /// UNSIGNED8 (0x0005).
    Unsigned8,
    /// UNSIGNED16 (0x0006).
    Unsigned16,
    /// UNSIGNED32 (0x0007).
    Unsigned32,
    /// REAL32 (0x0008).
    Real32,
    /// VISIBLE_STRING (0x0009).
    VisibleString,
    /// OCTET_STRING (0x000A).
    OctetString,
    /// UNICODE_STRING (0x000B).
    UnicodeString,
    /// DOMAIN (0x000F).
    Domain,
    /// INTEGER24 (0x0010).
    Integer24,
    /// REAL64 (0x0011).
    Real64,
    /// INTEGER64 (0x0015).
    Integer64,
    /// UNSIGNED24 (0x0016).
    Unsigned24,
    /// UNSIGNED64 (0x001B).
    Unsigned64,
    /// Any other code (kept so that an unusual object does not fail the whole file).
    Other(u16),
}

impl EdsType {
    /// From the EDS code.
    pub const fn from_code(c: u16) -> EdsType {
        match c {
            0x0001 => EdsType::Boolean,
            0x0002 => EdsType::Integer8,
            0x0003 => EdsType::Integer16,
            0x0004 => EdsType::Integer32,
            0x0005 => EdsType::Unsigned8,
            0x0006 => EdsType::Unsigned16,
            0x0007 => EdsType::Unsigned32,
            0x0008 => EdsType::Real32,
            0x0009 => EdsType::VisibleString,
            0x000A => EdsType::OctetString,
            0x000B => EdsType::UnicodeString,
            0x000F => EdsType::Domain,
            0x0010 => EdsType::Integer24,
            0x0011 => EdsType::Real64,
            0x0015 => EdsType::Integer64,
            0x0016 => EdsType::Unsigned24,
            0x001B => EdsType::Unsigned64,
            c => EdsType::Other(c),
        }
    }

    /// The EDS code.
    pub const fn code(self) -> u16 {
        match self {
            EdsType::Boolean => 0x0001,
            EdsType::Integer8 => 0x0002,
            EdsType::Integer16 => 0x0003,
            EdsType::Integer32 => 0x0004,
            EdsType::Unsigned8 => 0x0005,
            EdsType::Unsigned16 => 0x0006,
            EdsType::Unsigned32 => 0x0007,
            EdsType::Real32 => 0x0008,
            EdsType::VisibleString => 0x0009,
            EdsType::OctetString => 0x000A,
            EdsType::UnicodeString => 0x000B,
            EdsType::Domain => 0x000F,
            EdsType::Integer24 => 0x0010,
            EdsType::Real64 => 0x0011,
            EdsType::Integer64 => 0x0015,
            EdsType::Unsigned24 => 0x0016,
            EdsType::Unsigned64 => 0x001B,
            EdsType::Other(c) => c,
        }
    }

    /// Size in bits of a fixed-size type (`None` for strings and domains).
    pub const fn bits(self) -> Option<u8> {
        match self {
            EdsType::Boolean | EdsType::Integer8 | EdsType::Unsigned8 => Some(8),
            EdsType::Integer16 | EdsType::Unsigned16 => Some(16),
            EdsType::Integer24 | EdsType::Unsigned24 => Some(24),
            EdsType::Integer32 | EdsType::Unsigned32 | EdsType::Real32 => Some(32),
            EdsType::Integer64 | EdsType::Unsigned64 | EdsType::Real64 => Some(64),
            _ => None,
        }
    }

    /// CiA 301's name.
    pub const fn name(self) -> &'static str {
        match self {
            EdsType::Boolean => "BOOLEAN",
            EdsType::Integer8 => "INTEGER8",
            EdsType::Integer16 => "INTEGER16",
            EdsType::Integer32 => "INTEGER32",
            EdsType::Unsigned8 => "UNSIGNED8",
            EdsType::Unsigned16 => "UNSIGNED16",
            EdsType::Unsigned32 => "UNSIGNED32",
            EdsType::Real32 => "REAL32",
            EdsType::VisibleString => "VISIBLE_STRING",
            EdsType::OctetString => "OCTET_STRING",
            EdsType::UnicodeString => "UNICODE_STRING",
            EdsType::Domain => "DOMAIN",
            EdsType::Integer24 => "INTEGER24",
            EdsType::Real64 => "REAL64",
            EdsType::Integer64 => "INTEGER64",
            EdsType::Unsigned24 => "UNSIGNED24",
            EdsType::Unsigned64 => "UNSIGNED64",
            EdsType::Other(_) => "other",
        }
    }
}

/// `AccessType=`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EdsAccess {
    /// Read only (may change: a measured value).
    Ro,
    /// Write only.
    Wo,
    /// Read and write.
    Rw,
    /// Read and write, mapped only into TPDOs.
    Rwr,
    /// Read and write, mapped only into RPDOs.
    Rww,
    /// Constant.
    Const,
}

impl EdsAccess {
    fn parse(s: &str) -> Option<EdsAccess> {
        match s.to_ascii_lowercase().as_str() {
            "ro" => Some(EdsAccess::Ro),
            "wo" => Some(EdsAccess::Wo),
            "rw" => Some(EdsAccess::Rw),
            "rwr" => Some(EdsAccess::Rwr),
            "rww" => Some(EdsAccess::Rww),
            "const" => Some(EdsAccess::Const),
            _ => None,
        }
    }

    /// Readable by SDO upload.
    pub const fn readable(self) -> bool {
        !matches!(self, EdsAccess::Wo)
    }

    /// Writable by SDO download.
    pub const fn writable(self) -> bool {
        matches!(
            self,
            EdsAccess::Wo | EdsAccess::Rw | EdsAccess::Rwr | EdsAccess::Rww
        )
    }

    /// May be mapped into a TPDO (device → master) when `PDOMapping=1`.
    pub const fn tpdo(self) -> bool {
        matches!(
            self,
            EdsAccess::Ro | EdsAccess::Rw | EdsAccess::Rwr | EdsAccess::Const
        )
    }

    /// May be mapped into an RPDO (master → device) when `PDOMapping=1`.
    pub const fn rpdo(self) -> bool {
        matches!(self, EdsAccess::Wo | EdsAccess::Rw | EdsAccess::Rww)
    }

    /// EDS spelling.
    pub const fn name(self) -> &'static str {
        match self {
            EdsAccess::Ro => "ro",
            EdsAccess::Wo => "wo",
            EdsAccess::Rw => "rw",
            EdsAccess::Rwr => "rwr",
            EdsAccess::Rww => "rww",
            EdsAccess::Const => "const",
        }
    }
}

/// `ObjectType=` of an object section.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ObjectKind {
    /// VAR (0x7): the value lives at sub-index 0.
    Var,
    /// ARRAY (0x8): sub-index 0 is the number of entries, all of one type.
    Array,
    /// RECORD (0x9): sub-index 0 is the highest sub-index.
    Record,
    /// DOMAIN (0x2), DEFTYPE (0x5), DEFSTRUCT (0x6) or NULL (0x0).
    Other(u8),
}

/// One object or sub-object of the dictionary.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// `ParameterName`.
    pub name: String,
    /// `DataType`.
    pub data_type: EdsType,
    /// `AccessType`.
    pub access: EdsAccess,
    /// `PDOMapping=1`.
    pub pdo_mapping: bool,
    /// `DefaultValue`, as written (may hold `$NODEID`).
    pub default: Option<String>,
    /// `LowLimit`, as written.
    pub low_limit: Option<String>,
    /// `HighLimit`, as written.
    pub high_limit: Option<String>,
    /// Line of the entry's section header.
    pub line: usize,
}

impl Entry {
    /// May be mapped into a TPDO.
    pub fn tpdo_mappable(&self) -> bool {
        self.pdo_mapping && self.access.tpdo() && self.data_type.bits().is_some()
    }
    /// May be mapped into an RPDO.
    pub fn rpdo_mappable(&self) -> bool {
        self.pdo_mapping && self.access.rpdo() && self.data_type.bits().is_some()
    }
}

/// `[DeviceInfo]`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DeviceInfo {
    /// `VendorName`.
    pub vendor_name: String,
    /// `VendorNumber` (the identity's vendor id), when given.
    pub vendor_number: Option<u32>,
    /// `ProductName`.
    pub product_name: String,
    /// `ProductNumber` (the identity's product code), when given.
    pub product_number: Option<u32>,
    /// `RevisionNumber`, when given.
    pub revision_number: Option<u32>,
    /// `NrOfRXPDO`.
    pub nr_rx_pdo: u16,
    /// `NrOfTXPDO`.
    pub nr_tx_pdo: u16,
    /// `Granularity` (0: no dynamic mapping; 8: byte granularity).
    pub granularity: u8,
    /// `BaudRate_1000=1` (or absent: not stated).
    pub baud_1000: Option<bool>,
}

/// Why an EDS could not be read. Names the file, the line and what was wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EdsError {
    /// The file.
    pub file: PathBuf,
    /// Line (1-based; 0 = the file as a whole).
    pub line: usize,
    /// What was wrong.
    pub reason: String,
}

impl fmt::Display for EdsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line > 0 {
            write!(f, "{}:{}: {}", self.file.display(), self.line, self.reason)
        } else {
            write!(f, "{}: {}", self.file.display(), self.reason)
        }
    }
}

impl std::error::Error for EdsError {}

/// PDO direction as an EDS describes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Direction {
    /// RPDO (master → device): 0x1400 / 0x1600.
    Rx,
    /// TPDO (device → master): 0x1800 / 0x1A00.
    Tx,
}

impl Direction {
    /// Communication parameter index of PDO `num` (0 = PDO1).
    pub const fn comm_index(self, num: u16) -> u16 {
        match self {
            Direction::Rx => 0x1400 + num,
            Direction::Tx => 0x1800 + num,
        }
    }
    /// Mapping parameter index of PDO `num` (0 = PDO1).
    pub const fn map_index(self, num: u16) -> u16 {
        match self {
            Direction::Rx => 0x1600 + num,
            Direction::Tx => 0x1A00 + num,
        }
    }
    /// "RPDO" / "TPDO".
    pub const fn name(self) -> &'static str {
        match self {
            Direction::Rx => "RPDO",
            Direction::Tx => "TPDO",
        }
    }
}

/// The keys of one section: lower-cased key → (value, line).
type Keys = BTreeMap<String, (String, usize)>;
/// Reads a numeric key of a section.
type NumKey<'a> = &'a dyn Fn(&Keys, &str) -> Result<Option<u32>, EdsError>;

/// A parsed EDS.
#[derive(Debug, Clone, PartialEq)]
pub struct Eds {
    /// Where it was read from.
    pub file: PathBuf,
    /// `[DeviceInfo]`.
    pub device: DeviceInfo,
    kinds: BTreeMap<u16, (ObjectKind, String, usize)>,
    entries: BTreeMap<Obj, Entry>,
}

/// Largest EDS read (vendor files are tens to hundreds of kB).
pub const MAX_EDS_BYTES: u64 = 4 << 20;

impl Eds {
    /// Reads and parses `path`.
    pub fn load(path: &Path) -> Result<Eds, EdsError> {
        let err = |reason: String| EdsError {
            file: path.to_path_buf(),
            line: 0,
            reason,
        };
        let meta = std::fs::metadata(path).map_err(|e| err(format!("cannot read: {e}")))?;
        if meta.len() > MAX_EDS_BYTES {
            return Err(err(format!(
                "{} bytes: larger than the {MAX_EDS_BYTES}-byte limit of an EDS",
                meta.len()
            )));
        }
        let bytes = std::fs::read(path).map_err(|e| err(format!("cannot read: {e}")))?;
        // EDS files are ASCII by CiA 306; vendors ship Latin-1 names: keep them readable.
        let text = match String::from_utf8(bytes) {
            Ok(s) => s,
            Err(e) => e.into_bytes().iter().map(|&b| char::from(b)).collect(),
        };
        Eds::parse(&text, path)
    }

    /// Parses EDS text; `file` names it in errors.
    pub fn parse(text: &str, file: &Path) -> Result<Eds, EdsError> {
        let err = |line: usize, reason: String| EdsError {
            file: file.to_path_buf(),
            line,
            reason,
        };
        // Sections in order, each with its keys (lower-cased) and the line of each.
        let mut sections: Vec<(String, usize, Keys)> = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let line = i + 1;
            let l = raw.trim();
            if l.is_empty() || l.starts_with(';') || l.starts_with('#') {
                continue;
            }
            if let Some(rest) = l.strip_prefix('[') {
                let Some(name) = rest.strip_suffix(']') else {
                    return Err(err(
                        line,
                        format!("section header `{l}` has no closing `]`"),
                    ));
                };
                let name = name.trim().to_ascii_lowercase();
                if sections.iter().any(|(n, _, _)| *n == name) {
                    return Err(err(line, format!("section [{name}] appears twice")));
                }
                sections.push((name, line, BTreeMap::new()));
                continue;
            }
            let Some((k, v)) = l.split_once('=') else {
                return Err(err(
                    line,
                    format!("`{l}` is neither a [section] nor key=value"),
                ));
            };
            let Some((_, _, keys)) = sections.last_mut() else {
                return Err(err(line, format!("`{l}` before the first [section]")));
            };
            let v = v.split(';').next().unwrap_or("").trim().to_string();
            keys.insert(k.trim().to_ascii_lowercase(), (v, line));
        }
        let mut eds = Eds {
            file: file.to_path_buf(),
            device: DeviceInfo::default(),
            kinds: BTreeMap::new(),
            entries: BTreeMap::new(),
        };
        let num = |keys: &BTreeMap<String, (String, usize)>,
                   key: &str|
         -> Result<Option<u32>, EdsError> {
            match keys.get(key) {
                None => Ok(None),
                Some((v, _)) if v.is_empty() => Ok(None),
                Some((v, l)) => parse_u32(v)
                    .map(Some)
                    .ok_or_else(|| err(*l, format!("{key} = `{v}` is not an unsigned number"))),
            }
        };
        for (name, line, keys) in &sections {
            if name == "deviceinfo" {
                let d = &mut eds.device;
                let s = |k: &str| keys.get(k).map(|(v, _)| v.clone()).unwrap_or_default();
                d.vendor_name = s("vendorname");
                d.product_name = s("productname");
                d.vendor_number = num(keys, "vendornumber")?;
                d.product_number = num(keys, "productnumber")?;
                d.revision_number = num(keys, "revisionnumber")?;
                let small = |k: &str, max: u32| -> Result<u32, EdsError> {
                    let v = num(keys, k)?.unwrap_or(0);
                    if v > max {
                        let l = keys.get(k).map_or(*line, |(_, l)| *l);
                        return Err(err(l, format!("{k} = {v}: more than {max}")));
                    }
                    Ok(v)
                };
                d.nr_rx_pdo = small("nrofrxpdo", 512)? as u16;
                d.nr_tx_pdo = small("nroftxpdo", 512)? as u16;
                d.granularity = small("granularity", 64)? as u8;
                d.baud_1000 = num(keys, "baudrate_1000")?.map(|v| v != 0);
                continue;
            }
            let Some((index, sub)) = object_section(name) else {
                continue;
            };
            let kind_code = num(keys, "objecttype")?.unwrap_or(0x7);
            let kind = match kind_code {
                0x7 => ObjectKind::Var,
                0x8 => ObjectKind::Array,
                0x9 => ObjectKind::Record,
                c => ObjectKind::Other(u8::try_from(c).unwrap_or(u8::MAX)),
            };
            let pname = keys
                .get("parametername")
                .map(|(v, _)| v.clone())
                .ok_or_else(|| err(*line, format!("[{name}] has no ParameterName")))?;
            match sub {
                None if matches!(kind, ObjectKind::Array | ObjectKind::Record) => {
                    eds.kinds.insert(index, (kind, pname.clone(), *line));
                    // Compact arrays: sub-objects 1..n of one type, sub 0 their number.
                    if let Some(n) = num(keys, "compactsubobj")? {
                        let n = u8::try_from(n).map_err(|_| {
                            err(*line, format!("CompactSubObj = {n}: more than 254"))
                        })?;
                        let e = entry(&pname, keys, *line, &err, &num)?;
                        eds.entries.insert(
                            Obj::new(index, 0),
                            Entry {
                                name: "Highest sub-index supported".into(),
                                data_type: EdsType::Unsigned8,
                                access: EdsAccess::Ro,
                                pdo_mapping: false,
                                default: Some(n.to_string()),
                                low_limit: None,
                                high_limit: None,
                                line: *line,
                            },
                        );
                        for s in 1..=n {
                            eds.entries.insert(
                                Obj::new(index, s),
                                Entry {
                                    name: format!("{pname} {s}"),
                                    ..e.clone()
                                },
                            );
                        }
                    }
                }
                None => {
                    eds.kinds.insert(index, (kind, pname.clone(), *line));
                    let e = entry(&pname, keys, *line, &err, &num)?;
                    eds.entries.insert(Obj::new(index, 0), e);
                }
                Some(s) => {
                    let e = entry(&pname, keys, *line, &err, &num)?;
                    eds.entries.insert(Obj::new(index, s), e);
                }
            }
        }
        // Every sub-object belongs to an array or record declared in the file.
        for (o, e) in &eds.entries {
            match eds.kinds.get(&o.index) {
                Some((ObjectKind::Array | ObjectKind::Record, _, _)) => {}
                Some(_) if o.sub == 0 => {}
                _ => {
                    return Err(err(
                        e.line,
                        format!(
                            "sub-object {o} has no [{:04X}] section declaring an ARRAY or RECORD",
                            o.index
                        ),
                    ))
                }
            }
        }
        Ok(eds)
    }

    /// The entry at `obj`, if the EDS declares it.
    pub fn get(&self, obj: Obj) -> Option<&Entry> {
        self.entries.get(&obj)
    }

    /// The object's kind and name, if declared.
    pub fn kind(&self, index: u16) -> Option<(ObjectKind, &str)> {
        self.kinds.get(&index).map(|(k, n, _)| (*k, n.as_str()))
    }

    /// Every declared entry, in index order.
    pub fn entries(&self) -> impl Iterator<Item = (Obj, &Entry)> {
        self.entries.iter().map(|(o, e)| (*o, e))
    }

    /// The entry's default value as a number for node `node_id` (`$NODEID` evaluated), or
    /// `None` when it has none or it is not a number.
    pub fn default_value(&self, obj: Obj, node_id: u8) -> Option<i64> {
        let d = self.get(obj)?.default.as_deref()?;
        eval(d, node_id)
    }

    /// Mapping capacity of PDO `num` (0 = PDO1): the number of mapping entries its mapping
    /// record declares (sub-indices 1..), or `None` when the EDS has no such PDO.
    pub fn mapping_capacity(&self, dir: Direction, num: u16) -> Option<u8> {
        let idx = dir.map_index(num);
        self.kinds.get(&idx)?;
        let n = self
            .entries
            .range(Obj::new(idx, 1)..=Obj::new(idx, 0xFF))
            .count();
        Some(u8::try_from(n).unwrap_or(u8::MAX))
    }

    /// Number of PDOs of a direction the EDS declares (mapping records present).
    pub fn pdo_count(&self, dir: Direction) -> u16 {
        (0..512u16)
            .filter(|n| self.kinds.contains_key(&dir.map_index(*n)))
            .count() as u16
    }
}

/// `[1018]` → (0x1018, None); `[1018sub2]` → (0x1018, Some(2)); other sections → None.
fn object_section(name: &str) -> Option<(u16, Option<u8>)> {
    let (idx, sub) = match name.split_once("sub") {
        Some((i, s)) => (i, Some(s)),
        None => (name, None),
    };
    if idx.len() != 4 || !idx.chars().all(|c| c.is_ascii_hexdigit()) {
        return None;
    }
    let index = u16::from_str_radix(idx, 16).ok()?;
    let sub = match sub {
        Some(s) => Some(u8::from_str_radix(s, 16).ok()?),
        None => None,
    };
    Some((index, sub))
}

fn entry(
    pname: &str,
    keys: &Keys,
    line: usize,
    err: &dyn Fn(usize, String) -> EdsError,
    num: NumKey<'_>,
) -> Result<Entry, EdsError> {
    let data_type = match num(keys, "datatype")? {
        Some(c) => EdsType::from_code(u16::try_from(c).unwrap_or(u16::MAX)),
        None => return Err(err(line, format!("`{pname}` has no DataType"))),
    };
    let access = match keys.get("accesstype") {
        Some((v, l)) => EdsAccess::parse(v).ok_or_else(|| {
            err(
                *l,
                format!("AccessType = `{v}` (allowed: ro, wo, rw, rwr, rww, const)"),
            )
        })?,
        None => return Err(err(line, format!("`{pname}` has no AccessType"))),
    };
    let pdo_mapping = num(keys, "pdomapping")?.unwrap_or(0) != 0;
    let s = |k: &str| {
        keys.get(k)
            .map(|(v, _)| v.clone())
            .filter(|v| !v.is_empty())
    };
    Ok(Entry {
        name: pname.to_string(),
        data_type,
        access,
        pdo_mapping,
        default: s("defaultvalue"),
        low_limit: s("lowlimit"),
        high_limit: s("highlimit"),
        line,
    })
}

/// A number as CiA 306 writes it: decimal, or hexadecimal with `0x`.
pub fn parse_u32(s: &str) -> Option<u32> {
    u32::try_from(parse_int(s)?).ok()
}

fn parse_int(s: &str) -> Option<i64> {
    let s = s.trim();
    let (neg, body) = match s.strip_prefix('-') {
        Some(b) => (true, b.trim()),
        None => (false, s),
    };
    let v = if let Some(h) = body.strip_prefix("0x").or_else(|| body.strip_prefix("0X")) {
        i64::from_str_radix(h, 16).ok()?
    } else {
        body.parse::<i64>().ok()?
    };
    Some(if neg { -v } else { v })
}

/// Evaluates a default value: a number, `$NODEID`, or `$NODEID+n` / `n+$NODEID`.
fn eval(s: &str, node_id: u8) -> Option<i64> {
    let s = s.trim();
    let lower = s.to_ascii_lowercase();
    if !lower.contains("$nodeid") {
        return parse_int(s);
    }
    let mut total: i64 = 0;
    for term in lower.split('+') {
        let t = term.trim();
        if t == "$nodeid" {
            total += i64::from(node_id);
        } else {
            total += parse_int(t)?;
        }
    }
    Some(total)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = "\
[FileInfo]
FileName=x.eds
[DeviceInfo]
VendorName=Acme
VendorNumber=0x000A11CE
ProductNumber=408
NrOfRXPDO=1
NrOfTXPDO=1
Granularity=8
[1000]
ParameterName=Device type
ObjectType=0x7
DataType=0x0007
AccessType=ro
DefaultValue=0x00000198
PDOMapping=0
[1016]
ParameterName=Consumer heartbeat time
ObjectType=0x8
DataType=0x0007
AccessType=rw
CompactSubObj=2
[1800]
ParameterName=TPDO1 communication
ObjectType=0x9
SubNumber=2
[1800sub0]
ParameterName=Highest sub-index
DataType=0x0005
AccessType=ro
DefaultValue=2
[1800sub1]
ParameterName=COB-ID
DataType=0x0007
AccessType=rw
DefaultValue=$NODEID+0x180
[1A00]
ParameterName=TPDO1 mapping
ObjectType=0x9
[1A00sub0]
ParameterName=Number of entries
DataType=0x0005
AccessType=rw
[1A00sub1]
ParameterName=Entry 1
DataType=0x0007
AccessType=rw
[1A00sub2]
ParameterName=Entry 2
DataType=0x0007
AccessType=rw
[6041]
ParameterName=Status word
DataType=0x0006
AccessType=ro
PDOMapping=1
";

    #[test]
    fn parses_objects_compact_arrays_and_node_id() {
        let e = Eds::parse(SAMPLE, Path::new("x.eds")).unwrap();
        assert_eq!(e.device.vendor_number, Some(0xA11CE));
        assert_eq!(e.device.product_number, Some(408));
        assert_eq!(e.default_value(Obj::new(0x1000, 0), 1), Some(0x198));
        assert_eq!(e.default_value(Obj::new(0x1800, 1), 5), Some(0x185));
        assert_eq!(e.default_value(Obj::new(0x1016, 0), 5), Some(2));
        assert!(e.get(Obj::new(0x1016, 2)).is_some());
        assert!(e.get(Obj::new(0x1016, 3)).is_none());
        assert_eq!(e.mapping_capacity(Direction::Tx, 0), Some(2));
        assert_eq!(e.mapping_capacity(Direction::Tx, 1), None);
        assert_eq!(e.pdo_count(Direction::Tx), 1);
        let sw = e.get(Obj::new(0x6041, 0)).unwrap();
        assert!(sw.tpdo_mappable() && !sw.rpdo_mappable());
        assert_eq!(sw.line, 52);
    }

    #[test]
    fn errors_name_file_and_line() {
        let bad = SAMPLE.replace(
            "AccessType=ro\nPDOMapping=1",
            "AccessType=read\nPDOMapping=1",
        );
        let e = Eds::parse(&bad, Path::new("v.eds")).unwrap_err();
        assert_eq!(e.line, 55);
        assert!(
            e.to_string().starts_with("v.eds:55: AccessType = `read`"),
            "{e}"
        );
        let orphan = "[1A01sub1]\nParameterName=x\nDataType=0x0007\nAccessType=rw\n";
        let e = Eds::parse(orphan, Path::new("o.eds")).unwrap_err();
        assert!(e.reason.contains("no [1A01] section"), "{e}");
        let dup = "[1000]\nParameterName=a\nDataType=7\nAccessType=ro\n[1000]\n";
        assert_eq!(Eds::parse(dup, Path::new("d.eds")).unwrap_err().line, 5);
    }
}
