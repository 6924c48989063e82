//! Object dictionary layout shared by the device side and commissioning: identity, PDO
//! communication and mapping objects, and the profile objects the PDOs map.

use crate::node::NodeRole;
use crate::profile::CommandMode;
use crate::sdo::ObjAddr;

/// Device type (0x1000) of a valve drive: CiA 408 profile.
pub const DEVICE_TYPE_DRIVE: u32 = 0x0000_0198;
/// Device type of the sensor/I/O node: CiA 401-style generic I/O.
pub const DEVICE_TYPE_SENSOR_IO: u32 = 0x0000_0191;
/// Vendor id the emulated devices report (0x1018:01).
pub const VENDOR_ID: u32 = 0x0053_5442;
/// Product code of the emulated drive (0x1018:02).
pub const PRODUCT_DRIVE: u32 = 0x0000_0408;
/// Product code of the emulated sensor/I/O node.
pub const PRODUCT_SENSOR_IO: u32 = 0x0000_0401;
/// Control mode object (0x6043:00): 1 = spool setpoint, 9 = position + force feed-forward.
pub const CONTROL_MODE: ObjAddr = ObjAddr {
    index: 0x6043,
    sub: 0,
};

/// Control mode code of a command mode.
pub const fn control_mode_code(m: CommandMode) -> u32 {
    match m {
        CommandMode::Spool => 1,
        CommandMode::PositionForce => 9,
    }
}

/// A mapping entry: `index << 16 | sub << 8 | bits`.
pub const fn map(index: u16, sub: u8, bits: u8) -> u32 {
    ((index as u32) << 16) | ((sub as u32) << 8) | bits as u32
}

/// Receive or transmit PDO.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PdoDir {
    /// Master → node.
    Rx,
    /// Node → master.
    Tx,
}

/// One PDO: which (0-based), direction, and its mapping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PdoSpec {
    /// Direction.
    pub dir: PdoDir,
    /// 0 = PDO1.
    pub num: u8,
    /// Mapping entries.
    pub entries: &'static [u32],
}

impl PdoSpec {
    /// Communication parameter index (0x1400+n / 0x1800+n).
    pub const fn comm_index(&self) -> u16 {
        match self.dir {
            PdoDir::Rx => 0x1400 + self.num as u16,
            PdoDir::Tx => 0x1800 + self.num as u16,
        }
    }
    /// Mapping parameter index (0x1600+n / 0x1A00+n).
    pub const fn map_index(&self) -> u16 {
        match self.dir {
            PdoDir::Rx => 0x1600 + self.num as u16,
            PdoDir::Tx => 0x1A00 + self.num as u16,
        }
    }
    /// Mapped bytes.
    pub fn bytes(&self) -> usize {
        self.entries
            .iter()
            .map(|e| (e & 0xFF) as usize)
            .sum::<usize>()
            / 8
    }
}

/// RPDO sequence counter (master's).
pub const SEQ_RX: u32 = map(0x2001, 1, 8);
/// TPDO sequence counter (node's).
pub const SEQ_TX: u32 = map(0x2001, 2, 8);
const DUMMY8: u32 = map(0x0005, 0, 8);
const DUMMY16: u32 = map(0x0006, 0, 16);
const CONTROL_WORD: u32 = map(0x6040, 0, 16);
const STATUS_WORD: u32 = map(0x6041, 0, 16);
const SPOOL_SETPOINT: u32 = map(0x6300, 1, 16);
const POSITION_SETPOINT: u32 = map(0x6380, 1, 32);
const FORCE_FEEDFORWARD: u32 = map(0x6390, 1, 32);
const POSITION_ACTUAL: u32 = map(0x6381, 1, 32);
const PRESSURE_A: u32 = map(0x6382, 1, 16);
const PRESSURE_B: u32 = map(0x6382, 2, 16);
const FAULT_BITS: u32 = map(0x2002, 0, 16);

static DRIVE_RPDO_SPOOL: [u32; 5] = [CONTROL_WORD, SEQ_RX, DUMMY8, SPOOL_SETPOINT, DUMMY16];
static DRIVE_RPDO_PF_FD: [u32; 5] = [
    CONTROL_WORD,
    SEQ_RX,
    DUMMY8,
    POSITION_SETPOINT,
    FORCE_FEEDFORWARD,
];
static DRIVE_RPDO_PF_CLASSIC: [u32; 4] = [CONTROL_WORD, SEQ_RX, DUMMY8, POSITION_SETPOINT];
static DRIVE_RPDO2_PF_CLASSIC: [u32; 3] = [SEQ_RX, DUMMY8, FORCE_FEEDFORWARD];
static DRIVE_TPDO_FD: [u32; 8] = [
    STATUS_WORD,
    SEQ_TX,
    DUMMY8,
    POSITION_ACTUAL,
    PRESSURE_A,
    PRESSURE_B,
    FAULT_BITS,
    DUMMY16,
];
static DRIVE_TPDO1_CLASSIC: [u32; 4] = [STATUS_WORD, SEQ_TX, DUMMY8, POSITION_ACTUAL];
static DRIVE_TPDO2_CLASSIC: [u32; 5] = [SEQ_TX, DUMMY8, PRESSURE_A, PRESSURE_B, FAULT_BITS];
static SENSOR_TPDO: [u32; 11] = [
    SEQ_TX,
    map(0x6000, 1, 8),
    map(0x2100, 1, 16),
    map(0x2100, 2, 16),
    map(0x2100, 3, 16),
    map(0x2101, 1, 32),
    map(0x2101, 2, 32),
    map(0x2101, 3, 32),
    map(0x2101, 4, 32),
    map(0x2101, 5, 32),
    map(0x2101, 6, 32),
];
static SENSOR_TPDO2: [u32; 13] = [
    SEQ_TX,
    map(0x2104, 0, 8),
    map(0x2102, 1, 16),
    map(0x2102, 2, 16),
    map(0x2102, 3, 16),
    map(0x2103, 1, 16),
    map(0x2103, 2, 16),
    map(0x2103, 3, 16),
    map(0x2103, 4, 16),
    map(0x2103, 5, 16),
    map(0x2103, 6, 16),
    map(0x2103, 7, 16),
    map(0x2103, 8, 16),
];
/// TPDO3: the counter and the 12 raw array channels (sent only with `array_channels` > 0).
static SENSOR_TPDO3: [u32; 13] = [
    SEQ_TX,
    map(0x2105, 1, 16),
    map(0x2105, 2, 16),
    map(0x2105, 3, 16),
    map(0x2105, 4, 16),
    map(0x2105, 5, 16),
    map(0x2105, 6, 16),
    map(0x2105, 7, 16),
    map(0x2105, 8, 16),
    map(0x2105, 9, 16),
    map(0x2105, 10, 16),
    map(0x2105, 11, 16),
    map(0x2105, 12, 16),
];
static SENSOR_RPDO: [u32; 2] = [SEQ_RX, map(0x6200, 1, 8)];

/// Specimen channels fitted (0x2104:00), mapped into the sensor/I/O node's TPDO2.
pub const SPECIMEN_CHANNELS: ObjAddr = ObjAddr {
    index: 0x2104,
    sub: 0,
};

/// Mapping entries a PDO mapping object of this node type holds (sub-indices 1..=n): 11 on a
/// valve drive, 13 on the sensor/I/O node (its TPDO2 maps 13 objects).
pub const fn mapping_capacity(role: NodeRole) -> u8 {
    match role {
        NodeRole::Drive(_) => 11,
        NodeRole::SensorIo => 13,
    }
}

/// The largest [`mapping_capacity`] of any node type: the device side sizes its mapping
/// tables with it.
pub const MAX_MAPPING_CAPACITY: usize = 13;

/// Bytes a PDO carries at most: 8 on classic CAN, 64 on CAN FD.
pub const fn pdo_max_bytes(fd: bool) -> usize {
    if fd {
        64
    } else {
        8
    }
}

/// The PDOs a node runs for this mode and bus kind (at most 4).
pub fn pdo_set(role: NodeRole, mode: CommandMode, fd: bool) -> ([Option<PdoSpec>; 4], usize) {
    let rx = |num, entries| {
        Some(PdoSpec {
            dir: PdoDir::Rx,
            num,
            entries,
        })
    };
    let tx = |num, entries| {
        Some(PdoSpec {
            dir: PdoDir::Tx,
            num,
            entries,
        })
    };
    let v: [Option<PdoSpec>; 4] = match (role, mode, fd) {
        (NodeRole::Drive(_), CommandMode::Spool, true) => [
            rx(0, &DRIVE_RPDO_SPOOL[..]),
            tx(0, &DRIVE_TPDO_FD[..]),
            None,
            None,
        ],
        (NodeRole::Drive(_), CommandMode::Spool, false) => [
            rx(0, &DRIVE_RPDO_SPOOL[..]),
            tx(0, &DRIVE_TPDO1_CLASSIC[..]),
            tx(1, &DRIVE_TPDO2_CLASSIC[..]),
            None,
        ],
        (NodeRole::Drive(_), CommandMode::PositionForce, true) => [
            rx(0, &DRIVE_RPDO_PF_FD[..]),
            tx(0, &DRIVE_TPDO_FD[..]),
            None,
            None,
        ],
        (NodeRole::Drive(_), CommandMode::PositionForce, false) => [
            rx(0, &DRIVE_RPDO_PF_CLASSIC[..]),
            rx(1, &DRIVE_RPDO2_PF_CLASSIC[..]),
            tx(0, &DRIVE_TPDO1_CLASSIC[..]),
            tx(1, &DRIVE_TPDO2_CLASSIC[..]),
        ],
        (NodeRole::SensorIo, _, _) => [
            rx(0, &SENSOR_RPDO[..]),
            tx(0, &SENSOR_TPDO[..]),
            tx(1, &SENSOR_TPDO2[..]),
            tx(2, &SENSOR_TPDO3[..]),
        ],
    };
    let n = v.iter().filter(|p| p.is_some()).count();
    (v, n)
}

/// Access rights of an object.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Read only.
    Ro,
    /// Read/write.
    Rw,
    /// Constant (read only, never changes): sub-index 0 of the fixed records and arrays.
    Const,
}

/// One object dictionary entry of the device side.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OdEntry {
    /// Address.
    pub addr: ObjAddr,
    /// Value.
    pub value: u32,
    /// Size in bytes (1, 2, 4).
    pub size: u8,
    /// Access.
    pub access: Access,
}

const fn e(index: u16, sub: u8, value: u32, size: u8, access: Access) -> OdEntry {
    OdEntry {
        addr: ObjAddr { index, sub },
        value,
        size,
        access,
    }
}

/// The object dictionary of a node after reset. PDOs start disabled (COB-ID bit 31 set,
/// no mapping): commissioning configures them.
pub fn default_od(role: NodeRole, node_id: u8, serial: u32) -> Vec<OdEntry> {
    let (dtype, product) = match role {
        NodeRole::Drive(_) => (DEVICE_TYPE_DRIVE, PRODUCT_DRIVE),
        NodeRole::SensorIo => (DEVICE_TYPE_SENSOR_IO, PRODUCT_SENSOR_IO),
    };
    let mut v = vec![
        e(0x1000, 0, dtype, 4, Access::Ro),
        e(0x1001, 0, 0, 1, Access::Ro),
        e(0x1016, 1, 0, 4, Access::Rw),
        e(0x1017, 0, 0, 2, Access::Rw),
        e(0x1018, 1, VENDOR_ID, 4, Access::Ro),
        e(0x1018, 2, product, 4, Access::Ro),
        e(0x1018, 3, 0x0001_0000, 4, Access::Ro),
        e(0x1018, 4, serial, 4, Access::Ro),
    ];
    let id = u32::from(node_id);
    for n in 0..4u16 {
        v.push(e(
            0x1400 + n,
            1,
            0x8000_0000 | (0x200 + 0x100 * u32::from(n) + id),
            4,
            Access::Rw,
        ));
        v.push(e(0x1400 + n, 2, 0xFF, 1, Access::Rw));
        v.push(e(
            0x1800 + n,
            1,
            0x8000_0000 | (0x180 + 0x100 * u32::from(n) + id),
            4,
            Access::Rw,
        ));
        v.push(e(0x1800 + n, 2, 0xFF, 1, Access::Rw));
        // Inhibit time (100 µs) and event timer (ms) of the event-driven types 254/255.
        v.push(e(0x1800 + n, 3, 0, 2, Access::Rw));
        v.push(e(0x1800 + n, 5, 0, 2, Access::Rw));
        for base in [0x1600u16, 0x1A00] {
            v.push(e(base + n, 0, 0, 1, Access::Rw));
            for s in 1..=mapping_capacity(role) {
                v.push(e(base + n, s, 0, 4, Access::Rw));
            }
        }
    }
    // The mapping objects hold the shipped default mapping (spool mode, CAN FD), with every
    // PDO disabled: commissioning writes the deployment's mapping and enables them.
    let (set, _) = pdo_set(role, CommandMode::Spool, true);
    for spec in set.iter().flatten() {
        let mi = spec.map_index();
        for x in v.iter_mut().filter(|x| x.addr.index == mi) {
            x.value = match x.addr.sub {
                0 => spec.entries.len() as u32,
                s => spec.entries.get(usize::from(s) - 1).copied().unwrap_or(0),
            };
        }
    }
    // The application objects the PDOs map; the SDO server serves their power-on values.
    for p in PROFILE
        .iter()
        .filter(|p| p.drive == matches!(role, NodeRole::Drive(_)))
    {
        v.push(e(p.index, p.sub, p.default, p.data_type.size(), p.access));
    }
    // Sub-index 0 of every record and array: the highest sub-index supported (the mapping
    // objects hold theirs above: the number of mapped entries, writable).
    let mut composite: Vec<(u16, u8)> = Vec::new();
    for x in v.iter().filter(|x| x.addr.sub > 0) {
        match composite.iter_mut().find(|(i, _)| *i == x.addr.index) {
            Some((_, hi)) => *hi = (*hi).max(x.addr.sub),
            None => composite.push((x.addr.index, x.addr.sub)),
        }
    }
    for (index, highest) in composite {
        if !v.iter().any(|x| x.addr == ObjAddr { index, sub: 0 }) {
            v.push(e(index, 0, u32::from(highest), 1, Access::Const));
        }
    }
    // Ascending (index, sub-index): the device side finds entries by binary search, the EDS
    // lists them in this order.
    v.sort_by_key(|x| x.addr);
    v
}

/// Bit length of the data type a dummy mapping entry names: the CiA 301 data type indices
/// 0x0002..=0x0007 (INTEGER8/16/32, UNSIGNED8/16/32; EDS `[DummyUsage]`). BOOLEAN (0x0001) is
/// not supported. An SDO read of such an index answers this length as UNSIGNED32 (CiA 301).
pub const fn dummy_bits(index: u16) -> Option<u8> {
    match index {
        0x0002 | 0x0005 => Some(8),
        0x0003 | 0x0006 => Some(16),
        0x0004 | 0x0007 => Some(32),
        _ => None,
    }
}

/// True for the PDO mapping parameters 0x1600..=0x1603 and 0x1A00..=0x1A03.
pub const fn is_mapping_index(index: u16) -> bool {
    matches!(index, 0x1600..=0x1603 | 0x1A00..=0x1A03)
}

/// How an object is structured (EDS `ObjectType`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObjectCode {
    /// A single value at sub-index 0 (0x7).
    Var,
    /// Sub-entries of one data type after sub-index 0 (0x8).
    Array,
    /// Sub-entries of several data types after sub-index 0 (0x9): identity, PDO
    /// communication and mapping parameters.
    Record,
}

impl ObjectCode {
    /// The EDS `ObjectType` code.
    pub const fn eds_code(self) -> u8 {
        match self {
            ObjectCode::Var => 0x7,
            ObjectCode::Array => 0x8,
            ObjectCode::Record => 0x9,
        }
    }
}

/// The object code of `index` in a dictionary: a record for the identity and the PDO
/// parameters, an array for any other object with sub-entries, else a variable.
pub fn object_code(entries: &[OdEntry], index: u16) -> ObjectCode {
    if matches!(index, 0x1018 | 0x1400..=0x1403 | 0x1600..=0x1603 | 0x1800..=0x1803 | 0x1A00..=0x1A03)
    {
        ObjectCode::Record
    } else if entries
        .iter()
        .any(|x| x.addr.index == index && x.addr.sub > 0)
    {
        ObjectCode::Array
    } else {
        ObjectCode::Var
    }
}

/// CiA 301 data types used in the dictionaries (EDS `DataType` codes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataType {
    /// INTEGER8.
    Integer8 = 0x0002,
    /// INTEGER16.
    Integer16 = 0x0003,
    /// INTEGER32.
    Integer32 = 0x0004,
    /// UNSIGNED8.
    Unsigned8 = 0x0005,
    /// UNSIGNED16.
    Unsigned16 = 0x0006,
    /// UNSIGNED32.
    Unsigned32 = 0x0007,
}

impl DataType {
    /// Size in bytes.
    pub const fn size(self) -> u8 {
        match self {
            DataType::Integer8 | DataType::Unsigned8 => 1,
            DataType::Integer16 | DataType::Unsigned16 => 2,
            DataType::Integer32 | DataType::Unsigned32 => 4,
        }
    }
}

/// Name, type and PDO-mappability of an object or sub-object, for the EDS.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ObjDesc {
    /// Parameter name.
    pub name: &'static str,
    /// Data type.
    pub data_type: DataType,
    /// May be mapped into a PDO.
    pub mappable: bool,
}

struct Profile {
    drive: bool,
    index: u16,
    sub: u8,
    obj: &'static str,
    name: &'static str,
    data_type: DataType,
    access: Access,
    default: u32,
    mappable: bool,
}

const fn p(
    drive: bool,
    index: u16,
    sub: u8,
    obj: &'static str,
    name: &'static str,
    data_type: DataType,
    access: Access,
) -> Profile {
    Profile {
        drive,
        index,
        sub,
        obj,
        name,
        data_type,
        access,
        default: 0,
        mappable: true,
    }
}

use DataType::{Integer16 as I16, Integer32 as I32, Unsigned16 as U16, Unsigned8 as U8};

/// The application objects of each node type (`drive` = valve drive, else sensor/I/O).
static PROFILE: [Profile; 49] = [
    p(
        true,
        0x2001,
        1,
        "Sequence counters",
        "RPDO sequence counter",
        U8,
        Access::Rw,
    ),
    p(
        true,
        0x2001,
        2,
        "Sequence counters",
        "TPDO sequence counter",
        U8,
        Access::Ro,
    ),
    p(true, 0x2002, 0, "Fault bits", "Fault bits", U16, Access::Ro),
    p(
        true,
        0x6040,
        0,
        "Device control word",
        "Device control word",
        U16,
        Access::Rw,
    ),
    p(
        true,
        0x6041,
        0,
        "Device status word",
        "Device status word",
        U16,
        Access::Ro,
    ),
    // Not mappable: a PDO must not switch the control mode under a running drive (an SDO
    // write is refused while holding or active).
    Profile {
        default: 1,
        mappable: false,
        ..p(
            true,
            CONTROL_MODE.index,
            CONTROL_MODE.sub,
            "Device control mode",
            "Device control mode",
            DataType::Integer8,
            Access::Rw,
        )
    },
    p(
        true,
        0x6300,
        1,
        "Spool setpoint",
        "Spool setpoint",
        I16,
        Access::Rw,
    ),
    p(
        true,
        0x6380,
        1,
        "Axis position setpoint",
        "Axis position setpoint",
        I32,
        Access::Rw,
    ),
    p(
        true,
        0x6381,
        1,
        "Axis position actual",
        "Axis position actual",
        I32,
        Access::Ro,
    ),
    p(
        true,
        0x6382,
        1,
        "Chamber pressures",
        "Pressure A",
        U16,
        Access::Ro,
    ),
    p(
        true,
        0x6382,
        2,
        "Chamber pressures",
        "Pressure B",
        U16,
        Access::Ro,
    ),
    p(
        true,
        0x6390,
        1,
        "Force feed-forward",
        "Force feed-forward",
        I32,
        Access::Rw,
    ),
    p(
        false,
        0x2001,
        1,
        "Sequence counters",
        "RPDO sequence counter",
        U8,
        Access::Rw,
    ),
    p(
        false,
        0x2001,
        2,
        "Sequence counters",
        "TPDO sequence counter",
        U8,
        Access::Ro,
    ),
    p(
        false,
        0x2100,
        1,
        "Platform acceleration",
        "Acceleration x",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2100,
        2,
        "Platform acceleration",
        "Acceleration y",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2100,
        3,
        "Platform acceleration",
        "Acceleration z",
        I16,
        Access::Ro,
    ),
    p(false, 0x2101, 1, "Platform pose", "Pose x", I32, Access::Ro),
    p(false, 0x2101, 2, "Platform pose", "Pose y", I32, Access::Ro),
    p(false, 0x2101, 3, "Platform pose", "Pose z", I32, Access::Ro),
    p(
        false,
        0x2101,
        4,
        "Platform pose",
        "Pose roll",
        I32,
        Access::Ro,
    ),
    p(
        false,
        0x2101,
        5,
        "Platform pose",
        "Pose pitch",
        I32,
        Access::Ro,
    ),
    p(
        false,
        0x2101,
        6,
        "Platform pose",
        "Pose yaw",
        I32,
        Access::Ro,
    ),
    p(
        false,
        0x2102,
        1,
        "Platform angular acceleration",
        "Angular acceleration roll",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2102,
        2,
        "Platform angular acceleration",
        "Angular acceleration pitch",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2102,
        3,
        "Platform angular acceleration",
        "Angular acceleration yaw",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2103,
        1,
        "Specimen acceleration",
        "Specimen acceleration 1",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2103,
        2,
        "Specimen acceleration",
        "Specimen acceleration 2",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2103,
        3,
        "Specimen acceleration",
        "Specimen acceleration 3",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2103,
        4,
        "Specimen acceleration",
        "Specimen acceleration 4",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2103,
        5,
        "Specimen acceleration",
        "Specimen acceleration 5",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2103,
        6,
        "Specimen acceleration",
        "Specimen acceleration 6",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2103,
        7,
        "Specimen acceleration",
        "Specimen acceleration 7",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2103,
        8,
        "Specimen acceleration",
        "Specimen acceleration 8",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2105,
        1,
        "Array acceleration",
        "Array acceleration 1",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2105,
        2,
        "Array acceleration",
        "Array acceleration 2",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2105,
        3,
        "Array acceleration",
        "Array acceleration 3",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2105,
        4,
        "Array acceleration",
        "Array acceleration 4",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2105,
        5,
        "Array acceleration",
        "Array acceleration 5",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2105,
        6,
        "Array acceleration",
        "Array acceleration 6",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2105,
        7,
        "Array acceleration",
        "Array acceleration 7",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2105,
        8,
        "Array acceleration",
        "Array acceleration 8",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2105,
        9,
        "Array acceleration",
        "Array acceleration 9",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2105,
        10,
        "Array acceleration",
        "Array acceleration 10",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2105,
        11,
        "Array acceleration",
        "Array acceleration 11",
        I16,
        Access::Ro,
    ),
    p(
        false,
        0x2105,
        12,
        "Array acceleration",
        "Array acceleration 12",
        I16,
        Access::Ro,
    ),
    p(
        false,
        SPECIMEN_CHANNELS.index,
        SPECIMEN_CHANNELS.sub,
        "Specimen channels",
        "Specimen channels fitted",
        U8,
        Access::Ro,
    ),
    p(
        false,
        0x6000,
        1,
        "Digital inputs",
        "Digital inputs 1-8",
        U8,
        Access::Ro,
    ),
    p(
        false,
        0x6200,
        1,
        "Digital outputs",
        "Digital outputs 1-8",
        U8,
        Access::Rw,
    ),
];

/// Name of object `index` (the EDS `ParameterName` of the object; of a variable, the
/// variable's).
pub fn object_name(index: u16) -> &'static str {
    if let Some(p) = PROFILE.iter().find(|p| p.index == index) {
        return p.obj;
    }
    match index {
        0x1000 => "Device type",
        0x1001 => "Error register",
        0x1016 => "Consumer heartbeat time",
        0x1017 => "Producer heartbeat time",
        0x1018 => "Identity object",
        0x1400..=0x1403 => "RPDO communication parameter",
        0x1800..=0x1803 => "TPDO communication parameter",
        0x1600..=0x1603 => "RPDO mapping parameter",
        0x1A00..=0x1A03 => "TPDO mapping parameter",
        _ => "Object",
    }
}

/// Name, data type and mappability of the entry at `index`, sub-index `sub`. Sub-index 0 of
/// a record or array is its highest sub-index supported (UNSIGNED8; of a mapping object, the
/// number of mapped objects).
pub fn describe(index: u16, sub: u8) -> ObjDesc {
    let d = |name, data_type, mappable| ObjDesc {
        name,
        data_type,
        mappable,
    };
    use DataType::Unsigned32 as U32;
    if let Some(p) = PROFILE.iter().find(|p| p.index == index && p.sub == sub) {
        return d(p.name, p.data_type, p.mappable);
    }
    match (index, sub) {
        (0x1600..=0x1603 | 0x1A00..=0x1A03, 0) => d("Number of mapped objects", U8, false),
        (0x1000, 0) => d("Device type", U32, false),
        (0x1001, 0) => d("Error register", U8, false),
        (0x1017, 0) => d("Producer heartbeat time", U16, false),
        (_, 0) => d("Highest sub-index supported", U8, false),
        (0x1016, _) => d("Consumer heartbeat time 1", U32, false),
        (0x1018, 1) => d("Vendor-ID", U32, false),
        (0x1018, 2) => d("Product code", U32, false),
        (0x1018, 3) => d("Revision number", U32, false),
        (0x1018, _) => d("Serial number", U32, false),
        (0x1400..=0x1403 | 0x1800..=0x1803, 1) => d("COB-ID used by PDO", U32, false),
        (0x1400..=0x1403 | 0x1800..=0x1803, 2) => d("Transmission type", U8, false),
        (0x1800..=0x1803, 3) => d("Inhibit time", U16, false),
        (0x1800..=0x1803, 5) => d("Event timer", U16, false),
        (0x1600..=0x1603 | 0x1A00..=0x1A03, s) => {
            d(MAPPED[usize::from(s).min(MAPPED.len() - 1)], U32, false)
        }
        _ => d("Object", U32, false),
    }
}

static MAPPED: [&str; 14] = [
    "Number of mapped objects",
    "Mapped object 1",
    "Mapped object 2",
    "Mapped object 3",
    "Mapped object 4",
    "Mapped object 5",
    "Mapped object 6",
    "Mapped object 7",
    "Mapped object 8",
    "Mapped object 9",
    "Mapped object 10",
    "Mapped object 11",
    "Mapped object 12",
    "Mapped object 13",
];
