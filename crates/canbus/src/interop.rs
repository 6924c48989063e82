//! Interop files generated from the Rust definitions, so they cannot drift from the codec: the
//! DBC (cantools, CAN tools) from the signal layouts below, which read the scalings and limits
//! of [`crate::profile`], and the EDS per node type (python-canopen) from the object
//! dictionary of [`crate::od`]. `tests/interop.rs` checks the layouts against the encoders and
//! the files in `interop/` against this output (`UPDATE_INTEROP=1` rewrites them).
//!
//! Not real-time: everything here builds strings.

use core::fmt::Write as _;

use crate::codec::MASTER_NODE_ID;
use crate::config::NodePlan;
use crate::node::NodeRole;
use crate::od::{self, Access, PdoDir};
use crate::profile::{
    len, CommandMode, MessageKind, ACCEL_LIMIT, ACCEL_MPS2_PER_COUNT, ANGULAR_ACCEL_LIMIT,
    ANGULAR_ACCEL_RADPS2_PER_COUNT, FORCE_LIMIT, FORCE_N_PER_COUNT, MAX_SPECIMEN_CHANNELS,
    POSE_LIMIT, POSITION_LIMIT, POSITION_M_PER_COUNT, PRESSURE_LIMIT, PRESSURE_PA_PER_COUNT,
    ROTATION_RAD_PER_COUNT, SPECIMEN_ACCEL_LIMIT, SPOOL_FULL_SCALE, TRANSLATION_M_PER_COUNT,
};

/// One signal of a cyclic message: little-endian bit field and its physical scaling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Signal {
    /// DBC signal name.
    pub name: &'static str,
    /// First bit (little-endian bit numbering, as DBC `@1`).
    pub start: u16,
    /// Width in bits.
    pub bits: u8,
    /// Two's complement.
    pub signed: bool,
    /// Physical value per count.
    pub scale: f64,
    /// Physical unit.
    pub unit: &'static str,
    /// Largest |raw| (signed) or raw (unsigned) the decoder accepts; `None` = the field's range.
    pub limit: Option<i64>,
}

const fn raw(name: &'static str, start: u16, bits: u8) -> Signal {
    Signal {
        name,
        start,
        bits,
        signed: false,
        scale: 1.0,
        unit: "",
        limit: None,
    }
}

const fn phys(
    name: &'static str,
    start: u16,
    bits: u8,
    signed: bool,
    scale: f64,
    unit: &'static str,
    limit: i64,
) -> Signal {
    Signal {
        name,
        start,
        bits,
        signed,
        scale,
        unit,
        limit: Some(limit),
    }
}

const SPOOL_PERCENT: f64 = 100.0 / SPOOL_FULL_SCALE as f64;
const BAR: f64 = PRESSURE_PA_PER_COUNT / 1e5;

const STATUS: [Signal; 4] = [
    raw("StatusState", 0, 4),
    raw("StatusWarning", 8, 1),
    raw("StatusLimited", 9, 1),
    raw("StatusPressureOk", 10, 1),
];
const POSITION: Signal = phys(
    "Position",
    32,
    32,
    true,
    POSITION_M_PER_COUNT,
    "m",
    POSITION_LIMIT as i64,
);

const fn pressure(name: &'static str, start: u16) -> Signal {
    phys(name, start, 16, false, BAR, "bar", PRESSURE_LIMIT as i64)
}

static DRIVE_COMMAND_SPOOL: [Signal; 3] = [
    raw("ControlWord", 0, 16),
    raw("Seq", 16, 8),
    phys(
        "Spool",
        32,
        16,
        true,
        SPOOL_PERCENT,
        "%",
        SPOOL_FULL_SCALE as i64,
    ),
];
static DRIVE_COMMAND_PF_FD: [Signal; 4] = [
    raw("ControlWord", 0, 16),
    raw("Seq", 16, 8),
    phys(
        "PositionSetpoint",
        32,
        32,
        true,
        POSITION_M_PER_COUNT,
        "m",
        POSITION_LIMIT as i64,
    ),
    phys(
        "ForceFeedForward",
        64,
        32,
        true,
        FORCE_N_PER_COUNT,
        "N",
        FORCE_LIMIT as i64,
    ),
];
static DRIVE_COMMAND_PF_CLASSIC: [Signal; 3] = [
    raw("ControlWord", 0, 16),
    raw("Seq", 16, 8),
    phys(
        "PositionSetpoint",
        32,
        32,
        true,
        POSITION_M_PER_COUNT,
        "m",
        POSITION_LIMIT as i64,
    ),
];
static DRIVE_FORCE_CLASSIC: [Signal; 2] = [
    raw("Seq", 0, 8),
    phys(
        "ForceFeedForward",
        16,
        32,
        true,
        FORCE_N_PER_COUNT,
        "N",
        FORCE_LIMIT as i64,
    ),
];
static DRIVE_FEEDBACK_FD: [Signal; 9] = [
    STATUS[0],
    STATUS[1],
    STATUS[2],
    STATUS[3],
    raw("Seq", 16, 8),
    POSITION,
    pressure("PressureA", 64),
    pressure("PressureB", 80),
    raw("Faults", 96, 16),
];
static DRIVE_FEEDBACK_CLASSIC: [Signal; 6] = [
    STATUS[0],
    STATUS[1],
    STATUS[2],
    STATUS[3],
    raw("Seq", 16, 8),
    POSITION,
];
static DRIVE_PRESSURE_CLASSIC: [Signal; 4] = [
    raw("Seq", 0, 8),
    pressure("PressureA", 16),
    pressure("PressureB", 32),
    raw("Faults", 48, 16),
];
const fn accel(name: &'static str, start: u16) -> Signal {
    phys(
        name,
        start,
        16,
        true,
        ACCEL_MPS2_PER_COUNT,
        "m/s2",
        ACCEL_LIMIT as i64,
    )
}
const fn pose(name: &'static str, start: u16, scale: f64, unit: &'static str) -> Signal {
    phys(name, start, 32, true, scale, unit, POSE_LIMIT as i64)
}
static SENSOR_FEEDBACK: [Signal; 15] = [
    raw("Seq", 0, 8),
    raw("EstopChainClosed", 8, 1),
    raw("HpuReady", 9, 1),
    raw("HpuPressureOk", 10, 1),
    raw("HpuFault", 11, 1),
    raw("SeqParity", 12, 1),
    accel("AccelX", 16),
    accel("AccelY", 32),
    accel("AccelZ", 48),
    pose("PoseX", 64, TRANSLATION_M_PER_COUNT, "m"),
    pose("PoseY", 96, TRANSLATION_M_PER_COUNT, "m"),
    pose("PoseZ", 128, TRANSLATION_M_PER_COUNT, "m"),
    pose("PoseRoll", 160, ROTATION_RAD_PER_COUNT, "rad"),
    pose("PosePitch", 192, ROTATION_RAD_PER_COUNT, "rad"),
    pose("PoseYaw", 224, ROTATION_RAD_PER_COUNT, "rad"),
];
const fn angular(name: &'static str, start: u16) -> Signal {
    phys(
        name,
        start,
        16,
        true,
        ANGULAR_ACCEL_RADPS2_PER_COUNT,
        "rad/s2",
        ANGULAR_ACCEL_LIMIT as i64,
    )
}
const fn specimen(name: &'static str, start: u16) -> Signal {
    phys(
        name,
        start,
        16,
        true,
        ACCEL_MPS2_PER_COUNT,
        "m/s2",
        SPECIMEN_ACCEL_LIMIT as i64,
    )
}
static SENSOR_ACCEL: [Signal; 13] = [
    raw("Seq", 0, 8),
    phys(
        "Channels",
        8,
        8,
        false,
        1.0,
        "",
        MAX_SPECIMEN_CHANNELS as i64,
    ),
    angular("AngularRoll", 16),
    angular("AngularPitch", 32),
    angular("AngularYaw", 48),
    specimen("Specimen1", 64),
    specimen("Specimen2", 80),
    specimen("Specimen3", 96),
    specimen("Specimen4", 112),
    specimen("Specimen5", 128),
    specimen("Specimen6", 144),
    specimen("Specimen7", 160),
    specimen("Specimen8", 176),
];
static ARRAY_ACCEL: [Signal; 13] = [
    raw("Seq", 0, 8),
    specimen("Array1", 8),
    specimen("Array2", 24),
    specimen("Array3", 40),
    specimen("Array4", 56),
    specimen("Array5", 72),
    specimen("Array6", 88),
    specimen("Array7", 104),
    specimen("Array8", 120),
    specimen("Array9", 136),
    specimen("Array10", 152),
    specimen("Array11", 168),
    specimen("Array12", 184),
];
static IO_COMMAND: [Signal; 4] = [
    raw("Seq", 0, 8),
    raw("LowPressureStage", 8, 1),
    raw("HighPressureStage", 9, 1),
    raw("DumpValveClosed", 10, 1),
];
static HEARTBEAT: [Signal; 1] = [raw("NmtState", 0, 8)];
static EMCY: [Signal; 4] = [
    raw("ErrorCode", 0, 16),
    raw("ErrorRegister", 16, 8),
    raw("Faults", 24, 16),
    raw("DriveState", 40, 8),
];

/// A cyclic PDO's layout: which message, which PDO, its length and signals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    /// The message.
    pub kind: MessageKind,
    /// Direction and PDO number (0 = PDO1), as [`od::pdo_set`] counts them.
    pub dir: PdoDir,
    /// PDO number.
    pub num: u8,
    /// Payload length in bytes.
    pub len: usize,
    /// Signals.
    pub signals: &'static [Signal],
}

/// The cyclic PDO layouts of a node for a command mode and bus kind (as the codec encodes them).
pub fn layouts(role: NodeRole, mode: CommandMode, fd: bool) -> Vec<Layout> {
    let l = |kind, dir, num, len, signals| Layout {
        kind,
        dir,
        num,
        len,
        signals,
    };
    use MessageKind as K;
    use PdoDir::{Rx, Tx};
    match (role, mode, fd) {
        (NodeRole::SensorIo, _, _) => vec![
            l(K::IoCommand, Rx, 0, len::IO_COMMAND, &IO_COMMAND[..]),
            l(
                K::SensorFeedback,
                Tx,
                0,
                len::SENSOR_FEEDBACK,
                &SENSOR_FEEDBACK[..],
            ),
            l(K::SensorAccel, Tx, 1, len::SENSOR_ACCEL, &SENSOR_ACCEL[..]),
            l(K::ArrayAccel, Tx, 2, len::ARRAY_ACCEL, &ARRAY_ACCEL[..]),
        ],
        (NodeRole::Drive(_), _, _) => {
            let mut v = vec![match (mode, fd) {
                (CommandMode::Spool, _) => l(
                    K::DriveCommand,
                    Rx,
                    0,
                    len::DRIVE_COMMAND_SPOOL,
                    &DRIVE_COMMAND_SPOOL[..],
                ),
                (CommandMode::PositionForce, true) => l(
                    K::DriveCommand,
                    Rx,
                    0,
                    len::DRIVE_COMMAND_POSFORCE_FD,
                    &DRIVE_COMMAND_PF_FD[..],
                ),
                (CommandMode::PositionForce, false) => l(
                    K::DriveCommand,
                    Rx,
                    0,
                    len::DRIVE_COMMAND_POSFORCE_CLASSIC,
                    &DRIVE_COMMAND_PF_CLASSIC[..],
                ),
            }];
            if mode == CommandMode::PositionForce && !fd {
                v.push(l(
                    K::DriveCommandForce,
                    Rx,
                    1,
                    len::DRIVE_COMMAND_FORCE_CLASSIC,
                    &DRIVE_FORCE_CLASSIC[..],
                ));
            }
            if fd {
                v.push(l(
                    K::DriveFeedback,
                    Tx,
                    0,
                    len::DRIVE_FEEDBACK_FD,
                    &DRIVE_FEEDBACK_FD[..],
                ));
            } else {
                v.push(l(
                    K::DriveFeedback,
                    Tx,
                    0,
                    len::DRIVE_FEEDBACK_CLASSIC,
                    &DRIVE_FEEDBACK_CLASSIC[..],
                ));
                v.push(l(
                    K::DriveFeedbackPressure,
                    Tx,
                    1,
                    len::DRIVE_PRESSURE_CLASSIC,
                    &DRIVE_PRESSURE_CLASSIC[..],
                ));
            }
            v
        }
    }
}

/// Raw value of a signal in a payload (little-endian bit field, sign-extended if signed).
pub fn extract(s: &Signal, payload: &[u8]) -> i64 {
    let mut v: u64 = 0;
    for i in 0..u16::from(s.bits) {
        let bit = s.start + i;
        let byte = payload.get(usize::from(bit / 8)).copied().unwrap_or(0);
        if byte >> (bit % 8) & 1 != 0 {
            v |= 1 << i;
        }
    }
    if s.signed && s.bits < 64 && v >> (s.bits - 1) & 1 != 0 {
        (v | (u64::MAX << s.bits)) as i64
    } else {
        v as i64
    }
}

fn suffix(kind: MessageKind) -> &'static str {
    match kind {
        MessageKind::DriveCommand => "Command",
        MessageKind::DriveCommandForce => "ForceCommand",
        MessageKind::DriveFeedback => "Feedback",
        MessageKind::DriveFeedbackPressure => "PressureFeedback",
        MessageKind::SensorFeedback => "Feedback",
        MessageKind::SensorAccel => "AccelFeedback",
        MessageKind::ArrayAccel => "ArrayFeedback",
        MessageKind::IoCommand => "Command",
        MessageKind::Heartbeat => "Heartbeat",
        MessageKind::Emcy => "Emcy",
        _ => "Message",
    }
}

fn write_signal(out: &mut String, s: &Signal) {
    let (lo, hi) = match (s.limit, s.signed) {
        (Some(l), true) => (-l as f64 * s.scale, l as f64 * s.scale),
        (Some(l), false) => (0.0, l as f64 * s.scale),
        (None, true) => (
            -(2f64.powi(i32::from(s.bits) - 1)) * s.scale,
            (2f64.powi(i32::from(s.bits) - 1) - 1.0) * s.scale,
        ),
        (None, false) => (0.0, (2f64.powi(i32::from(s.bits)) - 1.0) * s.scale),
    };
    let _ = writeln!(
        out,
        " SG_ {} : {}|{}@1{} ({},0) [{}|{}] \"{}\" Vector__XXX",
        s.name,
        s.start,
        s.bits,
        if s.signed { "-" } else { "+" },
        s.scale,
        lo,
        hi,
        s.unit
    );
}

/// The DBC of a deployment's nodes for one command mode and bus kind: every cyclic PDO, the
/// heartbeats (the master's too) and the EMCYs, with the nodes' COB-IDs. CAN FD messages carry
/// `VFrameFormat` = `StandardCAN_FD`. SYNC, NMT and SDO are not signals and are left out.
pub fn dbc(nodes: &[NodePlan], mode: CommandMode, fd: bool) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "VERSION \"shaketable-canbus: {} mode, {}\"\n",
        mode.name(),
        if fd { "CAN FD" } else { "classic CAN" }
    );
    out.push_str("NS_ :\n\nBS_:\n\n");
    let names: Vec<&str> = nodes.iter().map(|n| n.name.as_str()).collect();
    let _ = writeln!(out, "BU_: Controller {}\n", names.join(" "));
    let mut fd_ids = Vec::new();
    for n in nodes {
        if n.role == NodeRole::SensorIo && !fd {
            // The sensor frames need CAN FD (32 and 24 bytes); validation keeps the node off
            // classic.
            continue;
        }
        for l in layouts(n.role, mode, fd) {
            let (cob, sender) = match l.dir {
                PdoDir::Rx => (n.cobs.rpdo[usize::from(l.num)], "Controller"),
                PdoDir::Tx => (n.cobs.tpdo[usize::from(l.num)], n.name.as_str()),
            };
            let _ = writeln!(
                out,
                "BO_ {cob} {}_{}: {} {sender}",
                n.name,
                suffix(l.kind),
                l.len
            );
            for s in l.signals {
                write_signal(&mut out, s);
            }
            out.push('\n');
            if fd {
                fd_ids.push(cob);
            }
        }
        let _ = writeln!(
            out,
            "BO_ {} {}_Heartbeat: 1 {}",
            n.cobs.heartbeat, n.name, n.name
        );
        write_signal(&mut out, &HEARTBEAT[0]);
        out.push('\n');
        let _ = writeln!(out, "BO_ {} {}_Emcy: 8 {}", n.cobs.emcy, n.name, n.name);
        for s in &EMCY {
            write_signal(&mut out, s);
        }
        out.push('\n');
    }
    let _ = writeln!(
        out,
        "BO_ {} Controller_Heartbeat: 1 Controller",
        0x700 + u16::from(MASTER_NODE_ID)
    );
    write_signal(&mut out, &HEARTBEAT[0]);
    out.push('\n');
    out.push_str(
        "BA_DEF_ BO_ \"VFrameFormat\" ENUM \"StandardCAN\",\"ExtendedCAN\",\"reserved\",\
         \"J1939PG\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\
         \"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"StandardCAN_FD\",\
         \"ExtendedCAN_FD\";\n",
    );
    out.push_str("BA_DEF_DEF_ \"VFrameFormat\" \"StandardCAN\";\n");
    for id in fd_ids {
        let _ = writeln!(out, "BA_ \"VFrameFormat\" BO_ {id} 14;");
    }
    out
}

fn eds_value(e: &od::OdEntry) -> String {
    let is_cob = e.addr.sub == 1 && matches!(e.addr.index, 0x1400..=0x1403 | 0x1800..=0x1803);
    if is_cob {
        // The COB-ID of the predefined connection set: relative to the node id.
        format!("$NODEID+0x{:08X}", e.value)
    } else if e.size == 4 {
        format!("0x{:08X}", e.value)
    } else {
        format!("{}", e.value)
    }
}

/// The EDS of a node type (CiA 306 text), from the object dictionary the device side boots
/// with ([`od::default_od`]); PDO COB-IDs relative to `$NODEID`. Mapping objects hold the
/// shipped default mapping (spool mode, CAN FD); commissioning writes the deployment's.
pub fn eds(role: NodeRole) -> String {
    let entries = od::default_od(role, 0, 0);
    let (name, product) = match role {
        NodeRole::Drive(_) => ("shaketable valve drive", od::PRODUCT_DRIVE),
        NodeRole::SensorIo => (
            "shaketable platform sensor and I/O node",
            od::PRODUCT_SENSOR_IO,
        ),
    };
    let mut out = String::new();
    let _ = write!(
        out,
        "[FileInfo]\nFileName={}.eds\nFileVersion=1\nFileRevision=0\nEDSVersion=4.0\n\
         Description={name} (generated by shaketable-canbus, src/interop.rs)\n\
         CreatedBy=shaketable-canbus\n\n\
         [DeviceInfo]\nVendorName=shaketable\nVendorNumber=0x{:08X}\nProductName={name}\n\
         ProductNumber=0x{product:08X}\nRevisionNumber=0x00010000\nOrderCode=\n\
         BaudRate_10=0\nBaudRate_20=0\nBaudRate_50=0\nBaudRate_125=0\nBaudRate_250=0\n\
         BaudRate_500=0\nBaudRate_800=0\nBaudRate_1000=1\nSimpleBootUpMaster=0\n\
         SimpleBootUpSlave=1\nGranularity=8\nDynamicChannelsSupported=0\nGroupMessaging=0\n\
         NrOfRXPDO=4\nNrOfTXPDO=4\nLSS_Supported=0\n\n[DummyUsage]\n",
        match role {
            NodeRole::Drive(_) => "valve-drive",
            NodeRole::SensorIo => "sensor-io",
        },
        od::VENDOR_ID,
    );
    for i in 1..=7u16 {
        let _ = writeln!(
            out,
            "Dummy{i:04X}={}",
            u8::from(od::dummy_bits(i).is_some())
        );
    }
    out.push('\n');
    let mut indices: Vec<u16> = entries.iter().map(|e| e.addr.index).collect();
    indices.dedup();
    let class = |i: u16| match i {
        0x1000 | 0x1001 | 0x1018 => 0,
        0x1000..=0x1FFF => 1,
        0x2000..=0x5FFF => 2,
        _ => 1,
    };
    for (c, title) in [
        (0, "MandatoryObjects"),
        (1, "OptionalObjects"),
        (2, "ManufacturerObjects"),
    ] {
        let list: Vec<u16> = indices.iter().copied().filter(|i| class(*i) == c).collect();
        let _ = writeln!(out, "[{title}]\nSupportedObjects={}", list.len());
        for (k, i) in list.iter().enumerate() {
            let _ = writeln!(out, "{}=0x{i:04X}", k + 1);
        }
        out.push('\n');
    }
    for index in indices {
        let subs: Vec<&od::OdEntry> = entries.iter().filter(|e| e.addr.index == index).collect();
        let code = od::object_code(&entries, index);
        let var = |out: &mut String, e: &od::OdEntry, section: &str, name: &str| {
            let d = od::describe(e.addr.index, e.addr.sub);
            let _ = write!(
                out,
                "[{section}]\nParameterName={name}\nObjectType=0x7\nDataType=0x{:04X}\n\
                 AccessType={}\nDefaultValue={}\nPDOMapping={}\n",
                d.data_type as u16,
                match e.access {
                    Access::Ro => "ro",
                    Access::Rw => "rw",
                    Access::Const => "const",
                },
                eds_value(e),
                u8::from(d.mappable),
            );
            if e.addr.sub == 0 && od::is_mapping_index(e.addr.index) {
                // The mapping capacity: how many entries the object holds.
                let _ = write!(out, "LowLimit=0\nHighLimit={}\n", subs.len() - 1);
            }
            out.push('\n');
        };
        if code == od::ObjectCode::Var {
            if let Some(e) = subs.first() {
                var(&mut out, e, &format!("{index:04X}"), od::object_name(index));
            }
            continue;
        }
        // Records and arrays: every entry, sub-index 0 included, is in the dictionary.
        let _ = write!(
            out,
            "[{index:04X}]\nParameterName={}\nObjectType=0x{:X}\nSubNumber={}\n\n",
            od::object_name(index),
            code.eds_code(),
            subs.len(),
        );
        for e in &subs {
            let d = od::describe(index, e.addr.sub);
            var(
                &mut out,
                e,
                &format!("{index:04X}sub{:X}", e.addr.sub),
                d.name,
            );
        }
    }
    out
}

/// Every interop file: `(file name in interop/, content)`.
pub fn files(nodes: &[NodePlan]) -> Vec<(&'static str, String)> {
    vec![
        ("shaketable.dbc", dbc(nodes, CommandMode::Spool, true)),
        (
            "shaketable-position-force.dbc",
            dbc(nodes, CommandMode::PositionForce, true),
        ),
        (
            "shaketable-classic-spool.dbc",
            dbc(nodes, CommandMode::Spool, false),
        ),
        (
            "shaketable-classic-position-force.dbc",
            dbc(nodes, CommandMode::PositionForce, false),
        ),
        (
            "valve-drive.eds",
            eds(NodeRole::Drive(crate::node::Actuator::S1)),
        ),
        ("sensor-io.eds", eds(NodeRole::SensorIo)),
    ]
}
