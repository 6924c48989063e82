//! Which message a frame carries: the name every decode error and the DBC use.
// The control cycle runs this module's code: no panicking indexing, unwrap or expect.
#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used)]

use core::fmt;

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
    /// Sensor/I/O TPDO2: platform angular accelerations and specimen accelerometers.
    SensorAccel,
    /// Sensor/I/O TPDO3: the raw channels of the control accelerometer array.
    ArrayAccel,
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
            MessageKind::SensorAccel => "sensor accelerations (TPDO2)",
            MessageKind::ArrayAccel => "array channels (TPDO3)",
            MessageKind::IoCommand => "I/O command (RPDO1)",
        }
    }
}

impl fmt::Display for MessageKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
