//! The 19 moving bodies and their order in every per-body array.

/// Number of moving bodies: platform (with payload), 2 per straight leg, 4 per bell crank.
pub const BODY_COUNT: usize = 19;

/// One moving body. The discriminant is its index in every per-body array.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Body {
    /// The platform with its payload.
    Platform = 0,
    /// S1 barrel.
    S1Barrel = 1,
    /// S1 piston with rod.
    S1Rod = 2,
    /// S2 barrel.
    S2Barrel = 3,
    /// S2 piston with rod.
    S2Rod = 4,
    /// S3 barrel.
    S3Barrel = 5,
    /// S3 piston with rod.
    S3Rod = 6,
    /// T1 crank.
    T1Crank = 7,
    /// T1 crank rod.
    T1CrankRod = 8,
    /// T1 cylinder barrel.
    T1Barrel = 9,
    /// T1 piston with rod.
    T1Piston = 10,
    /// T2 crank.
    T2Crank = 11,
    /// T2 crank rod.
    T2CrankRod = 12,
    /// T2 cylinder barrel.
    T2Barrel = 13,
    /// T2 piston with rod.
    T2Piston = 14,
    /// T3 crank.
    T3Crank = 15,
    /// T3 crank rod.
    T3CrankRod = 16,
    /// T3 cylinder barrel.
    T3Barrel = 17,
    /// T3 piston with rod.
    T3Piston = 18,
}

/// All bodies in array order.
pub const BODIES: [Body; BODY_COUNT] = [
    Body::Platform,
    Body::S1Barrel,
    Body::S1Rod,
    Body::S2Barrel,
    Body::S2Rod,
    Body::S3Barrel,
    Body::S3Rod,
    Body::T1Crank,
    Body::T1CrankRod,
    Body::T1Barrel,
    Body::T1Piston,
    Body::T2Crank,
    Body::T2CrankRod,
    Body::T2Barrel,
    Body::T2Piston,
    Body::T3Crank,
    Body::T3CrankRod,
    Body::T3Barrel,
    Body::T3Piston,
];

impl Body {
    /// Index in every per-body array.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Index of straight leg `i`'s barrel (its rod is the next index).
    pub const fn straight_barrel_index(i: usize) -> usize {
        1 + 2 * i
    }

    /// Index of bell crank `i`'s crank (then crank rod, barrel, piston).
    pub const fn crank_index(i: usize) -> usize {
        7 + 4 * i
    }

    /// The name used in messages and tables, e.g. `"T2.crank_rod"`.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Platform => "platform",
            Self::S1Barrel => "S1.barrel",
            Self::S1Rod => "S1.rod",
            Self::S2Barrel => "S2.barrel",
            Self::S2Rod => "S2.rod",
            Self::S3Barrel => "S3.barrel",
            Self::S3Rod => "S3.rod",
            Self::T1Crank => "T1.crank",
            Self::T1CrankRod => "T1.crank_rod",
            Self::T1Barrel => "T1.barrel",
            Self::T1Piston => "T1.piston",
            Self::T2Crank => "T2.crank",
            Self::T2CrankRod => "T2.crank_rod",
            Self::T2Barrel => "T2.barrel",
            Self::T2Piston => "T2.piston",
            Self::T3Crank => "T3.crank",
            Self::T3CrankRod => "T3.crank_rod",
            Self::T3Barrel => "T3.barrel",
            Self::T3Piston => "T3.piston",
        }
    }
}

impl core::fmt::Display for Body {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}
