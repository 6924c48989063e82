//! The valve-drive profile (CiA 408-style) and the sensor/I/O node: PDO payloads, their
//! fixed-point scalings and their byte layouts. Encode and decode are allocation-free.
//!
//! Layouts are little-endian, as CANopen is. docs/can-protocol.md has the tables; the DBC in
//! `interop/` is generated from [`crate::dbc`] which reads the same constants.

use core::fmt;

use crate::error::{DecodeError, EncodeError};
use crate::node::NodeRole;

/// Which message a frame carries; names appear in every decode error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MessageKind {
    /// NMT command (master → nodes).
    Nmt,
    /// SYNC (master → nodes).
    Sync,
    /// Emergency (node → master).
    Emcy,
    /// Heartbeat or boot-up (node → master).
    Heartbeat,
    /// SDO request (client → server).
    SdoRequest,
    /// SDO response (server → client).
    SdoResponse,
    /// Drive RPDO1: control word and setpoint (position on classic position/force).
    DriveCommand,
    /// Drive RPDO2 on classic CAN in position/force mode: the force feed-forward.
    DriveCommandForce,
    /// Drive TPDO1: status word and feedback (position only on classic CAN).
    DriveFeedback,
    /// Drive TPDO2 on classic CAN: pressures and fault bits.
    DriveFeedbackPressure,
    /// Sensor/I/O TPDO1: platform pose, accelerations, digital inputs.
    SensorFeedback,
    /// Sensor/I/O RPDO1: digital outputs.
    IoCommand,
}

impl MessageKind {
    /// Name as used in the DBC and docs.
    pub const fn name(self) -> &'static str {
        match self {
            MessageKind::Nmt => "NMT",
            MessageKind::Sync => "SYNC",
            MessageKind::Emcy => "EMCY",
            MessageKind::Heartbeat => "heartbeat",
            MessageKind::SdoRequest => "SDO request",
            MessageKind::SdoResponse => "SDO response",
            MessageKind::DriveCommand => "drive command (RPDO1)",
            MessageKind::DriveCommandForce => "drive force command (RPDO2)",
            MessageKind::DriveFeedback => "drive feedback (TPDO1)",
            MessageKind::DriveFeedbackPressure => "drive pressure feedback (TPDO2)",
            MessageKind::SensorFeedback => "sensor feedback (TPDO1)",
            MessageKind::IoCommand => "I/O command (RPDO1)",
        }
    }
}

impl fmt::Display for MessageKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// How the controller commands the drives, chosen in the deployment TOML.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CommandMode {
    /// Spool setpoint; the controller closes the actuator loops. ±16384 = ±100 % spool.
    Spool,
    /// Axis position setpoint plus force feed-forward; the valve closes the position loop
    /// (as CiA 408 control mode 9).
    PositionForce,
}

impl CommandMode {
    /// Name as written in the TOML.
    pub const fn name(self) -> &'static str {
        match self {
            CommandMode::Spool => "spool",
            CommandMode::PositionForce => "position_force",
        }
    }
}

// --- scalings and ranges --------------------------------------------------------------------

/// Spool setpoint: 16384 counts = 100 % spool opening.
pub const SPOOL_FULL_SCALE: i16 = 16384;
/// Actuator position: 1 count = 0.1 µm.
pub const POSITION_M_PER_COUNT: f64 = 1e-7;
/// Largest |position| accepted: ±1 m.
pub const POSITION_LIMIT: i32 = 10_000_000;
/// Force feed-forward: 1 count = 0.1 N.
pub const FORCE_N_PER_COUNT: f64 = 0.1;
/// Largest |force| accepted: ±500 kN.
pub const FORCE_LIMIT: i32 = 5_000_000;
/// Chamber pressure: 1 count = 0.01 bar = 1 kPa.
pub const PRESSURE_PA_PER_COUNT: f64 = 1000.0;
/// Largest pressure accepted: 500 bar.
pub const PRESSURE_LIMIT: u16 = 50_000;
/// Platform translation: 1 count = 1 µm.
pub const TRANSLATION_M_PER_COUNT: f64 = 1e-6;
/// Platform rotation: 1 count = 1 µrad.
pub const ROTATION_RAD_PER_COUNT: f64 = 1e-6;
/// Largest |translation| (±1 m) and |rotation| (±1 rad) accepted, in counts.
pub const POSE_LIMIT: i32 = 1_000_000;
/// Platform acceleration: 1 count = 1 mg (9.80665e-3 m/s²).
pub const ACCEL_MPS2_PER_COUNT: f64 = 9.80665e-3;
/// Largest |acceleration| accepted: 16 g.
pub const ACCEL_LIMIT: i16 = 16_000;

// --- control and status words ---------------------------------------------------------------

/// CiA 408-style device control word (RPDO bytes 0..2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct ControlWord(pub u16);

impl ControlWord {
    /// D: leave init, valve electronics on, spool held in its fail-safe position.
    pub const DISABLE: u16 = 1 << 0;
    /// H: hold the actuator (spool closed-loop at zero / position held).
    pub const HOLD: u16 = 1 << 1;
    /// A: device mode active, follow the setpoint.
    pub const ACTIVE: u16 = 1 << 2;
    /// R: reset fault (acted on at the rising edge).
    pub const RESET_FAULT: u16 = 1 << 3;
    const DEFINED: u16 = 0x000F;

    /// The control word that asks for `target` (reset bit clear).
    pub const fn for_target(target: DriveTarget) -> ControlWord {
        ControlWord(match target {
            DriveTarget::Init => 0,
            DriveTarget::Disabled => Self::DISABLE,
            DriveTarget::Hold => Self::DISABLE | Self::HOLD,
            DriveTarget::Active => Self::DISABLE | Self::HOLD | Self::ACTIVE,
        })
    }

    /// The state these bits ask for.
    pub const fn target(self) -> DriveTarget {
        let d = self.0 & Self::DISABLE != 0;
        let h = self.0 & Self::HOLD != 0;
        let a = self.0 & Self::ACTIVE != 0;
        match (d, h, a) {
            (true, true, true) => DriveTarget::Active,
            (true, true, false) => DriveTarget::Hold,
            (true, false, _) => DriveTarget::Disabled,
            (false, _, _) => DriveTarget::Init,
        }
    }

    /// True if the reset-fault bit is set.
    pub const fn reset_fault(self) -> bool {
        self.0 & Self::RESET_FAULT != 0
    }
}

/// What the controller asks of a drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DriveTarget {
    /// Electronics idle.
    Init,
    /// Ready, spool in fail-safe position.
    Disabled,
    /// Holding.
    Hold,
    /// Following setpoints.
    Active,
}

/// CiA 408-style device state, as reported in the status word.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DriveState {
    /// After power-on or reset, self-test running.
    NotReady = 0,
    /// Self-test passed, waiting for D.
    Init = 1,
    /// D set: electronics on, spool fail-safe.
    Disabled = 2,
    /// D+H: holding.
    Hold = 3,
    /// D+H+A: following setpoints.
    Active = 4,
    /// A fault was detected; the drive moves the spool to fail-safe and sends EMCY.
    FaultReaction = 5,
    /// Fault reaction done; waits for R with the cause cleared.
    Fault = 6,
}

impl DriveState {
    /// From the status word's state code.
    pub const fn from_code(code: u16) -> Option<DriveState> {
        match code {
            0 => Some(DriveState::NotReady),
            1 => Some(DriveState::Init),
            2 => Some(DriveState::Disabled),
            3 => Some(DriveState::Hold),
            4 => Some(DriveState::Active),
            5 => Some(DriveState::FaultReaction),
            6 => Some(DriveState::Fault),
            _ => None,
        }
    }

    /// Name for logs.
    pub const fn name(self) -> &'static str {
        match self {
            DriveState::NotReady => "not-ready",
            DriveState::Init => "init",
            DriveState::Disabled => "disabled",
            DriveState::Hold => "hold",
            DriveState::Active => "active",
            DriveState::FaultReaction => "fault-reaction",
            DriveState::Fault => "fault",
        }
    }
}

impl fmt::Display for DriveState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Status word (TPDO bytes 0..2): bits 0..3 state code, bit 8 warning, bit 9 setpoint limited,
/// bit 10 supply pressure ok; other bits reserved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct StatusWord {
    /// Device state.
    pub state: DriveState,
    /// A warning is present (fault bits may say which).
    pub warning: bool,
    /// The setpoint was clipped to the drive's limits.
    pub limited: bool,
    /// Supply pressure at the valve is above its minimum.
    pub pressure_ok: bool,
}

impl StatusWord {
    /// Raw bits.
    pub const fn bits(self) -> u16 {
        (self.state as u16)
            | ((self.warning as u16) << 8)
            | ((self.limited as u16) << 9)
            | ((self.pressure_ok as u16) << 10)
    }

    fn from_bits(node: NodeRole, bits: u16) -> Result<StatusWord, DecodeError> {
        let reserved = bits & !0x070F;
        if reserved != 0 {
            return Err(DecodeError::Reserved {
                node,
                field: "status_word",
                value: u32::from(reserved),
            });
        }
        let state = DriveState::from_code(bits & 0xF).ok_or(DecodeError::OutOfRange {
            node,
            field: "status_word.state",
            value: i64::from(bits & 0xF),
        })?;
        Ok(StatusWord {
            state,
            warning: bits & (1 << 8) != 0,
            limited: bits & (1 << 9) != 0,
            pressure_ok: bits & (1 << 10) != 0,
        })
    }
}

/// Drive fault bits (TPDO, and EMCY manufacturer bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct FaultBits(pub u16);

impl FaultBits {
    /// Spool position does not follow its setpoint.
    pub const SPOOL_FOLLOWING: u16 = 1 << 0;
    /// A pressure transducer reads out of range.
    pub const PRESSURE_SENSOR: u16 = 1 << 1;
    /// The actuator position sensor failed.
    pub const POSITION_SENSOR: u16 = 1 << 2;
    /// Electronics over temperature.
    pub const OVER_TEMPERATURE: u16 = 1 << 3;
    /// Supply voltage out of range.
    pub const SUPPLY_VOLTAGE: u16 = 1 << 4;
    /// No valid RPDO for the configured number of SYNCs while active.
    pub const COMMAND_TIMEOUT: u16 = 1 << 5;
    /// Position following error too large (position/force mode).
    pub const POSITION_FOLLOWING: u16 = 1 << 6;
    /// Master heartbeat lost (heartbeat consumer on the drive).
    pub const MASTER_HEARTBEAT: u16 = 1 << 7;
    /// Defined bits; the rest are reserved.
    pub const DEFINED: u16 = 0x00FF;

    /// True if no fault bit is set.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }
}

/// Digital inputs of the sensor/I/O node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct IoInputs(pub u8);

impl IoInputs {
    /// The hardware E-stop chain is closed (table may move).
    pub const ESTOP_CHAIN_CLOSED: u8 = 1 << 0;
    /// The hydraulic power unit reports ready.
    pub const HPU_READY: u8 = 1 << 1;
    /// The HPU's supply pressure is within band.
    pub const HPU_PRESSURE_OK: u8 = 1 << 2;
    /// The HPU reports a fault.
    pub const HPU_FAULT: u8 = 1 << 3;
    const DEFINED: u8 = 0x0F;
}

/// Digital outputs of the sensor/I/O node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct IoOutputs(pub u8);

impl IoOutputs {
    /// Energise the HPU's low-pressure stage.
    pub const LOW_PRESSURE_STAGE: u8 = 1 << 0;
    /// Energise the HPU's high-pressure stage.
    pub const HIGH_PRESSURE_STAGE: u8 = 1 << 1;
    /// Close the dump valve (de-energised = dumped, the fail-safe state).
    pub const DUMP_VALVE_CLOSED: u8 = 1 << 2;
    const DEFINED: u8 = 0x07;
}

// --- messages -------------------------------------------------------------------------------

/// The setpoint part of a drive command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Setpoint {
    /// Spool setpoint, ±[`SPOOL_FULL_SCALE`] = ±100 %.
    Spool(i16),
    /// Position (0.1 µm counts) and force feed-forward (0.1 N counts).
    PositionForce {
        /// Axis position setpoint, counts of 0.1 µm.
        position: i32,
        /// Force feed-forward, counts of 0.1 N.
        force: i32,
    },
}

/// Drive RPDO content.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DriveCommand {
    /// Control word.
    pub control: ControlWord,
    /// Master's sequence counter (increments every cycle).
    pub seq: u8,
    /// The setpoint; its variant must match the configured [`CommandMode`].
    pub setpoint: Setpoint,
}

impl DriveCommand {
    /// Spool setpoint from a fraction −1.0..=1.0 of full spool opening.
    pub fn spool_fraction(
        node: NodeRole,
        control: ControlWord,
        seq: u8,
        fraction: f64,
    ) -> Result<DriveCommand, EncodeError> {
        if !fraction.is_finite() || fraction.abs() > 1.0 {
            return Err(EncodeError::OutOfRange {
                node,
                field: "spool",
                value: fraction,
            });
        }
        Ok(DriveCommand {
            control,
            seq,
            setpoint: Setpoint::Spool((fraction * f64::from(SPOOL_FULL_SCALE)).round() as i16),
        })
    }

    /// Position setpoint (m) and force feed-forward (N) in SI units.
    pub fn position_force_si(
        node: NodeRole,
        control: ControlWord,
        seq: u8,
        position_m: f64,
        force_n: f64,
    ) -> Result<DriveCommand, EncodeError> {
        let position = counts(
            node,
            "position_setpoint",
            position_m / POSITION_M_PER_COUNT,
            POSITION_LIMIT,
        )?;
        let force = counts(
            node,
            "force_feedforward",
            force_n / FORCE_N_PER_COUNT,
            FORCE_LIMIT,
        )?;
        Ok(DriveCommand {
            control,
            seq,
            setpoint: Setpoint::PositionForce { position, force },
        })
    }
}

fn counts(node: NodeRole, field: &'static str, value: f64, limit: i32) -> Result<i32, EncodeError> {
    if !value.is_finite() || value.abs() > f64::from(limit) {
        return Err(EncodeError::OutOfRange { node, field, value });
    }
    Ok(value.round() as i32)
}

/// Drive TPDO content.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DriveFeedback {
    /// Status word.
    pub status: StatusWord,
    /// Drive's sequence counter (increments every SYNC answered).
    pub seq: u8,
    /// Actuator position, counts of 0.1 µm.
    pub position: i32,
    /// Chamber A pressure, counts of 0.01 bar.
    pub pressure_a: u16,
    /// Chamber B pressure, counts of 0.01 bar.
    pub pressure_b: u16,
    /// Fault bits.
    pub faults: FaultBits,
}

impl DriveFeedback {
    /// Position in metres.
    pub fn position_m(&self) -> f64 {
        f64::from(self.position) * POSITION_M_PER_COUNT
    }
    /// Chamber pressures A and B in pascal.
    pub fn pressures_pa(&self) -> [f64; 2] {
        [
            f64::from(self.pressure_a) * PRESSURE_PA_PER_COUNT,
            f64::from(self.pressure_b) * PRESSURE_PA_PER_COUNT,
        ]
    }
}

/// Sensor/I/O TPDO content.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SensorFeedback {
    /// Node's sequence counter.
    pub seq: u8,
    /// Digital inputs.
    pub inputs: IoInputs,
    /// Linear acceleration x, y, z, counts of 1 mg.
    pub accel: [i16; 3],
    /// Platform pose x, y, z (1 µm) and roll, pitch, yaw (1 µrad).
    pub pose: [i32; 6],
}

impl SensorFeedback {
    /// Pose in metres and radians: x, y, z, roll, pitch, yaw.
    pub fn pose_si(&self) -> [f64; 6] {
        let mut out = [0.0; 6];
        for (i, v) in self.pose.iter().enumerate() {
            let scale = if i < 3 {
                TRANSLATION_M_PER_COUNT
            } else {
                ROTATION_RAD_PER_COUNT
            };
            out[i] = f64::from(*v) * scale;
        }
        out
    }
    /// Accelerations in m/s².
    pub fn accel_mps2(&self) -> [f64; 3] {
        self.accel.map(|a| f64::from(a) * ACCEL_MPS2_PER_COUNT)
    }
}

/// Sensor/I/O RPDO content.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct IoCommand {
    /// Master's sequence counter.
    pub seq: u8,
    /// Digital outputs.
    pub outputs: IoOutputs,
}

// --- byte layouts ---------------------------------------------------------------------------

/// Payload lengths of each layout.
pub mod len {
    /// Drive command, spool mode (classic and FD).
    pub const DRIVE_COMMAND_SPOOL: usize = 8;
    /// Drive command, position/force mode, CAN FD (one frame).
    pub const DRIVE_COMMAND_POSFORCE_FD: usize = 12;
    /// Drive command RPDO1, position/force mode, classic.
    pub const DRIVE_COMMAND_POSFORCE_CLASSIC: usize = 8;
    /// Drive RPDO2 (force), position/force mode, classic.
    pub const DRIVE_COMMAND_FORCE_CLASSIC: usize = 6;
    /// Drive feedback, CAN FD (14 used, DLC 16).
    pub const DRIVE_FEEDBACK_FD: usize = 16;
    /// Drive TPDO1, classic.
    pub const DRIVE_FEEDBACK_CLASSIC: usize = 8;
    /// Drive TPDO2, classic.
    pub const DRIVE_PRESSURE_CLASSIC: usize = 8;
    /// Sensor feedback (CAN FD only).
    pub const SENSOR_FEEDBACK: usize = 32;
    /// I/O command.
    pub const IO_COMMAND: usize = 2;
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}
fn i16_at(b: &[u8], at: usize) -> i16 {
    i16::from_le_bytes([b[at], b[at + 1]])
}
fn i32_at(b: &[u8], at: usize) -> i32 {
    i32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn need(
    node: NodeRole,
    message: MessageKind,
    b: &[u8],
    expected: usize,
) -> Result<(), DecodeError> {
    if b.len() == expected {
        Ok(())
    } else {
        Err(DecodeError::WrongLength {
            node,
            message,
            expected,
            got: b.len(),
        })
    }
}

fn zero(node: NodeRole, field: &'static str, b: &[u8]) -> Result<(), DecodeError> {
    let mut v: u32 = 0;
    for x in b {
        v = (v << 8) | u32::from(*x);
    }
    if b.iter().any(|x| *x != 0) {
        Err(DecodeError::Reserved {
            node,
            field,
            value: v,
        })
    } else {
        Ok(())
    }
}

fn range_i(node: NodeRole, field: &'static str, v: i64, limit: i64) -> Result<(), DecodeError> {
    if v.abs() > limit {
        Err(DecodeError::OutOfRange {
            node,
            field,
            value: v,
        })
    } else {
        Ok(())
    }
}

fn control_word(node: NodeRole, bits: u16) -> Result<ControlWord, DecodeError> {
    let reserved = bits & !ControlWord::DEFINED;
    if reserved != 0 {
        return Err(DecodeError::Reserved {
            node,
            field: "control_word",
            value: u32::from(reserved),
        });
    }
    Ok(ControlWord(bits))
}

fn check_range_err(
    node: NodeRole,
    field: &'static str,
    v: i64,
    limit: i64,
) -> Result<(), EncodeError> {
    if v.abs() > limit {
        Err(EncodeError::OutOfRange {
            node,
            field,
            value: v as f64,
        })
    } else {
        Ok(())
    }
}

/// Encodes a drive command. Writes RPDO1's payload into `rpdo1` and, on classic CAN in
/// position/force mode, RPDO2's into `rpdo2`. Returns the two payload lengths (0 = not sent).
/// Allocation-free.
pub fn encode_drive_command(
    node: NodeRole,
    cmd: &DriveCommand,
    fd: bool,
    rpdo1: &mut [u8; 64],
    rpdo2: &mut [u8; 64],
) -> Result<(usize, usize), EncodeError> {
    if cmd.control.0 & !ControlWord::DEFINED != 0 {
        return Err(EncodeError::OutOfRange {
            node,
            field: "control_word",
            value: f64::from(cmd.control.0),
        });
    }
    rpdo1[..16].fill(0);
    rpdo1[0..2].copy_from_slice(&cmd.control.0.to_le_bytes());
    rpdo1[2] = cmd.seq;
    match cmd.setpoint {
        Setpoint::Spool(s) => {
            check_range_err(node, "spool", i64::from(s), i64::from(SPOOL_FULL_SCALE))?;
            rpdo1[4..6].copy_from_slice(&s.to_le_bytes());
            Ok((len::DRIVE_COMMAND_SPOOL, 0))
        }
        Setpoint::PositionForce { position, force } => {
            check_range_err(
                node,
                "position_setpoint",
                i64::from(position),
                i64::from(POSITION_LIMIT),
            )?;
            check_range_err(
                node,
                "force_feedforward",
                i64::from(force),
                i64::from(FORCE_LIMIT),
            )?;
            rpdo1[4..8].copy_from_slice(&position.to_le_bytes());
            if fd {
                rpdo1[8..12].copy_from_slice(&force.to_le_bytes());
                Ok((len::DRIVE_COMMAND_POSFORCE_FD, 0))
            } else {
                rpdo2[..8].fill(0);
                rpdo2[0] = cmd.seq;
                rpdo2[2..6].copy_from_slice(&force.to_le_bytes());
                Ok((
                    len::DRIVE_COMMAND_POSFORCE_CLASSIC,
                    len::DRIVE_COMMAND_FORCE_CLASSIC,
                ))
            }
        }
    }
}

/// Decodes a drive RPDO1 payload. On classic CAN in position/force mode the force comes in
/// RPDO2 ([`decode_drive_force`]); this returns `force: 0` until it is merged.
pub fn decode_drive_command(
    node: NodeRole,
    mode: CommandMode,
    fd: bool,
    b: &[u8],
) -> Result<DriveCommand, DecodeError> {
    let m = MessageKind::DriveCommand;
    let expected = match (mode, fd) {
        (CommandMode::Spool, _) => len::DRIVE_COMMAND_SPOOL,
        (CommandMode::PositionForce, true) => len::DRIVE_COMMAND_POSFORCE_FD,
        (CommandMode::PositionForce, false) => len::DRIVE_COMMAND_POSFORCE_CLASSIC,
    };
    need(node, m, b, expected)?;
    let control = control_word(node, u16_at(b, 0))?;
    let seq = b[2];
    zero(node, "reserved", &b[3..4])?;
    let setpoint = match mode {
        CommandMode::Spool => {
            let s = i16_at(b, 4);
            range_i(node, "spool", i64::from(s), i64::from(SPOOL_FULL_SCALE))?;
            zero(node, "reserved", &b[6..8])?;
            Setpoint::Spool(s)
        }
        CommandMode::PositionForce => {
            let position = i32_at(b, 4);
            range_i(
                node,
                "position_setpoint",
                i64::from(position),
                i64::from(POSITION_LIMIT),
            )?;
            let force = if fd { i32_at(b, 8) } else { 0 };
            range_i(
                node,
                "force_feedforward",
                i64::from(force),
                i64::from(FORCE_LIMIT),
            )?;
            Setpoint::PositionForce { position, force }
        }
    };
    Ok(DriveCommand {
        control,
        seq,
        setpoint,
    })
}

/// Decodes drive RPDO2 (classic position/force mode): `(seq, force)`.
pub fn decode_drive_force(node: NodeRole, b: &[u8]) -> Result<(u8, i32), DecodeError> {
    need(
        node,
        MessageKind::DriveCommandForce,
        b,
        len::DRIVE_COMMAND_FORCE_CLASSIC,
    )?;
    zero(node, "reserved", &b[1..2])?;
    let force = i32_at(b, 2);
    range_i(
        node,
        "force_feedforward",
        i64::from(force),
        i64::from(FORCE_LIMIT),
    )?;
    Ok((b[0], force))
}

/// Encodes drive feedback: one 16-byte TPDO1 on CAN FD, TPDO1 + TPDO2 (8 bytes each) on
/// classic CAN. Returns the two lengths (0 = not sent). Allocation-free.
pub fn encode_drive_feedback(
    node: NodeRole,
    fb: &DriveFeedback,
    fd: bool,
    tpdo1: &mut [u8; 64],
    tpdo2: &mut [u8; 64],
) -> Result<(usize, usize), EncodeError> {
    check_range_err(
        node,
        "position",
        i64::from(fb.position),
        i64::from(POSITION_LIMIT),
    )?;
    check_range_err(
        node,
        "pressure_a",
        i64::from(fb.pressure_a),
        i64::from(PRESSURE_LIMIT),
    )?;
    check_range_err(
        node,
        "pressure_b",
        i64::from(fb.pressure_b),
        i64::from(PRESSURE_LIMIT),
    )?;
    if fb.faults.0 & !FaultBits::DEFINED != 0 {
        return Err(EncodeError::OutOfRange {
            node,
            field: "faults",
            value: f64::from(fb.faults.0),
        });
    }
    tpdo1[..16].fill(0);
    tpdo1[0..2].copy_from_slice(&fb.status.bits().to_le_bytes());
    tpdo1[2] = fb.seq;
    tpdo1[4..8].copy_from_slice(&fb.position.to_le_bytes());
    let (tail, at) = if fd {
        (&mut *tpdo1, 8)
    } else {
        (&mut *tpdo2, 2)
    };
    if !fd {
        tail[..8].fill(0);
        tail[0] = fb.seq;
    }
    tail[at..at + 2].copy_from_slice(&fb.pressure_a.to_le_bytes());
    tail[at + 2..at + 4].copy_from_slice(&fb.pressure_b.to_le_bytes());
    tail[at + 4..at + 6].copy_from_slice(&fb.faults.0.to_le_bytes());
    if fd {
        Ok((len::DRIVE_FEEDBACK_FD, 0))
    } else {
        Ok((len::DRIVE_FEEDBACK_CLASSIC, len::DRIVE_PRESSURE_CLASSIC))
    }
}

fn pressures_faults(node: NodeRole, b: &[u8]) -> Result<(u16, u16, FaultBits), DecodeError> {
    let pa = u16_at(b, 0);
    let pb = u16_at(b, 2);
    range_i(node, "pressure_a", i64::from(pa), i64::from(PRESSURE_LIMIT))?;
    range_i(node, "pressure_b", i64::from(pb), i64::from(PRESSURE_LIMIT))?;
    let faults = u16_at(b, 4);
    if faults & !FaultBits::DEFINED != 0 {
        return Err(DecodeError::Reserved {
            node,
            field: "faults",
            value: u32::from(faults & !FaultBits::DEFINED),
        });
    }
    Ok((pa, pb, FaultBits(faults)))
}

/// Decodes drive TPDO1. On classic CAN pressures and faults come in TPDO2
/// ([`decode_drive_pressure`]) and are zero here.
pub fn decode_drive_feedback(
    node: NodeRole,
    fd: bool,
    b: &[u8],
) -> Result<DriveFeedback, DecodeError> {
    let expected = if fd {
        len::DRIVE_FEEDBACK_FD
    } else {
        len::DRIVE_FEEDBACK_CLASSIC
    };
    need(node, MessageKind::DriveFeedback, b, expected)?;
    let status = StatusWord::from_bits(node, u16_at(b, 0))?;
    let seq = b[2];
    zero(node, "reserved", &b[3..4])?;
    let position = i32_at(b, 4);
    range_i(
        node,
        "position",
        i64::from(position),
        i64::from(POSITION_LIMIT),
    )?;
    let (pressure_a, pressure_b, faults) = if fd {
        zero(node, "reserved", &b[14..16])?;
        pressures_faults(node, &b[8..14])?
    } else {
        (0, 0, FaultBits(0))
    };
    Ok(DriveFeedback {
        status,
        seq,
        position,
        pressure_a,
        pressure_b,
        faults,
    })
}

/// Decodes drive TPDO2 (classic): `(seq, pressure_a, pressure_b, faults)`.
pub fn decode_drive_pressure(
    node: NodeRole,
    b: &[u8],
) -> Result<(u8, u16, u16, FaultBits), DecodeError> {
    need(
        node,
        MessageKind::DriveFeedbackPressure,
        b,
        len::DRIVE_PRESSURE_CLASSIC,
    )?;
    zero(node, "reserved", &b[1..2])?;
    let (pa, pb, f) = pressures_faults(node, &b[2..8])?;
    Ok((b[0], pa, pb, f))
}

/// Encodes sensor feedback (32 bytes, CAN FD). Allocation-free.
pub fn encode_sensor_feedback(
    node: NodeRole,
    s: &SensorFeedback,
    out: &mut [u8; 64],
) -> Result<usize, EncodeError> {
    if s.inputs.0 & !IoInputs::DEFINED != 0 {
        return Err(EncodeError::OutOfRange {
            node,
            field: "inputs",
            value: f64::from(s.inputs.0),
        });
    }
    out[..32].fill(0);
    out[0] = s.seq;
    out[1] = s.inputs.0;
    for (i, a) in s.accel.iter().enumerate() {
        check_range_err(node, ACCEL_FIELDS[i], i64::from(*a), i64::from(ACCEL_LIMIT))?;
        out[2 + 2 * i..4 + 2 * i].copy_from_slice(&a.to_le_bytes());
    }
    for (i, p) in s.pose.iter().enumerate() {
        check_range_err(node, POSE_FIELDS[i], i64::from(*p), i64::from(POSE_LIMIT))?;
        out[8 + 4 * i..12 + 4 * i].copy_from_slice(&p.to_le_bytes());
    }
    Ok(len::SENSOR_FEEDBACK)
}

/// Field names of the acceleration components.
pub const ACCEL_FIELDS: [&str; 3] = ["accel_x", "accel_y", "accel_z"];
/// Field names of the pose components.
pub const POSE_FIELDS: [&str; 6] = [
    "pose_x",
    "pose_y",
    "pose_z",
    "pose_roll",
    "pose_pitch",
    "pose_yaw",
];

/// Decodes sensor feedback.
pub fn decode_sensor_feedback(node: NodeRole, b: &[u8]) -> Result<SensorFeedback, DecodeError> {
    need(node, MessageKind::SensorFeedback, b, len::SENSOR_FEEDBACK)?;
    let inputs = b[1];
    if inputs & !IoInputs::DEFINED != 0 {
        return Err(DecodeError::Reserved {
            node,
            field: "inputs",
            value: u32::from(inputs & !IoInputs::DEFINED),
        });
    }
    let mut accel = [0i16; 3];
    for (i, a) in accel.iter_mut().enumerate() {
        *a = i16_at(b, 2 + 2 * i);
        range_i(node, ACCEL_FIELDS[i], i64::from(*a), i64::from(ACCEL_LIMIT))?;
    }
    let mut pose = [0i32; 6];
    for (i, p) in pose.iter_mut().enumerate() {
        *p = i32_at(b, 8 + 4 * i);
        range_i(node, POSE_FIELDS[i], i64::from(*p), i64::from(POSE_LIMIT))?;
    }
    Ok(SensorFeedback {
        seq: b[0],
        inputs: IoInputs(inputs),
        accel,
        pose,
    })
}

/// Encodes the I/O command (2 bytes). Allocation-free.
pub fn encode_io_command(
    node: NodeRole,
    c: &IoCommand,
    out: &mut [u8; 64],
) -> Result<usize, EncodeError> {
    if c.outputs.0 & !IoOutputs::DEFINED != 0 {
        return Err(EncodeError::OutOfRange {
            node,
            field: "outputs",
            value: f64::from(c.outputs.0),
        });
    }
    out[0] = c.seq;
    out[1] = c.outputs.0;
    Ok(len::IO_COMMAND)
}

/// Decodes the I/O command.
pub fn decode_io_command(node: NodeRole, b: &[u8]) -> Result<IoCommand, DecodeError> {
    need(node, MessageKind::IoCommand, b, len::IO_COMMAND)?;
    if b[1] & !IoOutputs::DEFINED != 0 {
        return Err(DecodeError::Reserved {
            node,
            field: "outputs",
            value: u32::from(b[1] & !IoOutputs::DEFINED),
        });
    }
    Ok(IoCommand {
        seq: b[0],
        outputs: IoOutputs(b[1]),
    })
}

/// Sequence check: `got` must be ahead of `last` by 1..=127 (mod 256). Returns how many
/// frames were skipped (0 = none). Equal or behind → [`DecodeError::StaleSequence`].
pub fn check_sequence(
    node: NodeRole,
    message: MessageKind,
    last: Option<u8>,
    got: u8,
) -> Result<u8, DecodeError> {
    match last {
        None => Ok(0),
        Some(last) => {
            let ahead = got.wrapping_sub(last);
            if ahead == 0 || ahead > 127 {
                Err(DecodeError::StaleSequence {
                    node,
                    message,
                    last,
                    got,
                })
            } else {
                Ok(ahead - 1)
            }
        }
    }
}
