//! Actuator names S1–S3 (straight) and T1–T3 (bell crank), the order of every 6-array.

use core::fmt;

/// One of the six actuators. The discriminant is its index in every 6-array.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Actuator {
    /// Straight actuator 1.
    S1 = 0,
    /// Straight actuator 2.
    S2 = 1,
    /// Straight actuator 3.
    S3 = 2,
    /// Bell-crank actuator 1.
    T1 = 3,
    /// Bell-crank actuator 2.
    T2 = 4,
    /// Bell-crank actuator 3.
    T3 = 5,
}

/// All six actuators in array order.
pub const ACTUATORS: [Actuator; 6] = [
    Actuator::S1,
    Actuator::S2,
    Actuator::S3,
    Actuator::T1,
    Actuator::T2,
    Actuator::T3,
];

impl Actuator {
    /// Index 0–5 in every per-actuator array.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The actuator at `index`, or `None` past 5.
    pub const fn from_index(index: usize) -> Option<Self> {
        match index {
            0 => Some(Self::S1),
            1 => Some(Self::S2),
            2 => Some(Self::S3),
            3 => Some(Self::T1),
            4 => Some(Self::T2),
            5 => Some(Self::T3),
            _ => None,
        }
    }

    /// Straight actuator `i` (0–2); indices past 2 saturate at S3.
    pub const fn straight(i: usize) -> Self {
        match i {
            0 => Self::S1,
            1 => Self::S2,
            _ => Self::S3,
        }
    }

    /// Bell-crank actuator `i` (0–2); indices past 2 saturate at T3.
    pub const fn bell_crank(i: usize) -> Self {
        match i {
            0 => Self::T1,
            1 => Self::T2,
            _ => Self::T3,
        }
    }

    /// The name used in every message: `"S1"` … `"T3"`.
    pub const fn name(self) -> &'static str {
        match self {
            Self::S1 => "S1",
            Self::S2 => "S2",
            Self::S3 => "S3",
            Self::T1 => "T1",
            Self::T2 => "T2",
            Self::T3 => "T3",
        }
    }

    /// Parses `"S1"` … `"T3"`.
    pub fn from_name(name: &str) -> Option<Self> {
        ACTUATORS.iter().copied().find(|a| a.name() == name)
    }

    /// True for T1–T3.
    pub const fn is_bell_crank(self) -> bool {
        self.index() >= 3
    }
}

impl fmt::Display for Actuator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
