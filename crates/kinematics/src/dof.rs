//! The six degrees of freedom of the pose x = [x, y, z, roll α, pitch β, yaw γ], the order
//! of every pose 6-vector.

use core::fmt;

/// One pose coordinate. The discriminant is its index in every pose 6-vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Dof {
    /// Translation along x, m.
    X = 0,
    /// Translation along y, m.
    Y = 1,
    /// Translation along z, m.
    Z = 2,
    /// Rotation about x (α), rad.
    Roll = 3,
    /// Rotation about y (β), rad.
    Pitch = 4,
    /// Rotation about z (γ), rad.
    Yaw = 5,
}

impl Dof {
    /// All six, in pose-vector order.
    pub const ALL: [Dof; 6] = [Dof::X, Dof::Y, Dof::Z, Dof::Roll, Dof::Pitch, Dof::Yaw];

    /// The names used in every file and message, in order.
    pub const NAMES: [&'static str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

    /// Index 0–5 in every pose 6-vector.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The DOF at `index`, or `None` past 5.
    pub const fn from_index(index: usize) -> Option<Dof> {
        match index {
            0 => Some(Dof::X),
            1 => Some(Dof::Y),
            2 => Some(Dof::Z),
            3 => Some(Dof::Roll),
            4 => Some(Dof::Pitch),
            5 => Some(Dof::Yaw),
            _ => None,
        }
    }

    /// `"x"` … `"yaw"`.
    pub const fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    /// Parses `"x"` … `"yaw"`.
    pub fn from_name(name: &str) -> Option<Dof> {
        Dof::ALL.into_iter().find(|d| d.name() == name)
    }

    /// True for x, y, z (m); false for the rotations (rad).
    pub const fn is_translation(self) -> bool {
        (self as usize) < 3
    }
}

impl fmt::Display for Dof {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
