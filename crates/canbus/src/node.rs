//! Who is on the bus: the six actuators (S1–S3 straight, T1–T3 bell crank) and the sensor/I/O node.

use core::fmt;

/// One of the six actuators, always in the order S1, S2, S3, T1, T2, T3 (index 0..5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Actuator {
    /// Straight actuator 1.
    S1,
    /// Straight actuator 2.
    S2,
    /// Straight actuator 3.
    S3,
    /// Bell-crank actuator 1.
    T1,
    /// Bell-crank actuator 2.
    T2,
    /// Bell-crank actuator 3.
    T3,
}

impl Actuator {
    /// All six, in the project's fixed order.
    pub const ALL: [Actuator; 6] = [
        Actuator::S1,
        Actuator::S2,
        Actuator::S3,
        Actuator::T1,
        Actuator::T2,
        Actuator::T3,
    ];

    /// Position in [`Actuator::ALL`] (0..5).
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The actuator at `index`, if `index < 6`.
    pub const fn from_index(index: usize) -> Option<Actuator> {
        match index {
            0 => Some(Actuator::S1),
            1 => Some(Actuator::S2),
            2 => Some(Actuator::S3),
            3 => Some(Actuator::T1),
            4 => Some(Actuator::T2),
            5 => Some(Actuator::T3),
            _ => None,
        }
    }

    /// Its name as written in configs and messages: "S1" … "T3".
    pub const fn name(self) -> &'static str {
        match self {
            Actuator::S1 => "S1",
            Actuator::S2 => "S2",
            Actuator::S3 => "S3",
            Actuator::T1 => "T1",
            Actuator::T2 => "T2",
            Actuator::T3 => "T3",
        }
    }

    /// Parses "S1" … "T3".
    pub fn from_name(name: &str) -> Option<Actuator> {
        Actuator::ALL.into_iter().find(|a| a.name() == name)
    }
}

impl fmt::Display for Actuator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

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
