//! Who is on the bus: the six actuators (S1–S3 straight, T1–T3 bell crank) and the sensor/I/O node.
// The control cycle runs this module's code: no panicking indexing, unwrap or expect.
#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used)]

use core::fmt;

/// Node id the master uses for its own heartbeat (COB-ID 0x700 + 0x7F); no node may use it.
pub const MASTER_NODE_ID: u8 = 0x7F;

/// The actuators' one name type, shared with the kinematics and the controller.
pub use shaketable_kinematics::Actuator;

/// What a node is: a valve drive of one actuator, or the platform sensor and I/O node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum NodeRole {
    /// The digital servo valve drive of this actuator (CiA 408-style device).
    Drive(Actuator),
    /// Platform pose and accelerations in; E-stop chain and hydraulic power unit I/O.
    SensorIo,
}

impl NodeRole {
    /// "S1" … "T3" for drives, "IO" for the sensor/I/O node.
    pub const fn name(self) -> &'static str {
        match self {
            NodeRole::Drive(a) => a.name(),
            NodeRole::SensorIo => "IO",
        }
    }
}

impl fmt::Display for NodeRole {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A CANopen node id, 1..=127.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(u8);

impl NodeId {
    /// `Some` for 1..=127, the ids CiA 301 allows.
    pub const fn new(id: u8) -> Option<NodeId> {
        if id >= 1 && id <= 127 {
            Some(NodeId(id))
        } else {
            None
        }
    }

    /// The raw id.
    pub const fn get(self) -> u8 {
        self.0
    }
}

impl fmt::Display for NodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}
