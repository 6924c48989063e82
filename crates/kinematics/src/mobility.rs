//! Grübler's mobility formula (eq. 1) for the equivalent structure (eq. 2) and the full
//! mechanism.

/// A mechanism count for F = 6(l − j − 1) + f.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MobilityCount {
    /// Links including the base.
    pub links: i32,
    /// Joints.
    pub joints: i32,
    /// Sum of the joints' freedoms.
    pub freedoms: i32,
}

impl MobilityCount {
    /// Grübler's spatial formula, eq. 1.
    pub const fn mobility(&self) -> i32 {
        6 * (self.links - self.joints - 1) + self.freedoms
    }
}

/// The paper's equivalent structure (eq. 2): base, platform and six S–P–U legs of two links
/// each: l = 14, j = 18, f = 6·(3 + 1 + 2) = 36, F = 6.
pub const fn equivalent_structure() -> MobilityCount {
    MobilityCount {
        links: 2 + 6 * 2,
        joints: 6 * 3,
        freedoms: 6 * (3 + 1 + 2),
    }
}

/// The full mechanism: base, platform, three straight legs (barrel, piston) and three bell
/// cranks (crank, crank rod, barrel, piston): l = 20; joints 3·3 + 3·6 = 27; freedoms
/// 3·(2+1+3) + 3·(3+1+2+3·1) = 45; F = −3, because each planar crank–cylinder four-bar loop
/// is counted with six constraint equations where only three are independent.
pub const fn full_mechanism() -> MobilityCount {
    MobilityCount {
        links: 2 + 3 * 2 + 3 * 4,
        joints: 3 * 3 + 3 * 6,
        freedoms: 3 * (2 + 1 + 3) + 3 * (3 + 1 + 2 + 3),
    }
}

/// Redundant constraints of one planar loop counted in the spatial formula.
pub const PLANAR_LOOP_REDUNDANCY: i32 = 3;

/// Mobility of the full mechanism once the 3 × 3 redundant planar-loop constraints are
/// discounted: −3 + 9 = 6.
pub const fn full_mechanism_corrected() -> i32 {
    full_mechanism().mobility() + 3 * PLANAR_LOOP_REDUNDANCY
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equivalent_structure_reproduces_eq_2() {
        let m = equivalent_structure();
        assert_eq!((m.links, m.joints, m.freedoms), (14, 18, 36));
        assert_eq!(m.mobility(), 6);
    }

    #[test]
    fn full_mechanism_is_overconstrained_by_the_planar_loops() {
        let m = full_mechanism();
        assert_eq!((m.links, m.joints, m.freedoms), (20, 27, 45));
        assert_eq!(m.mobility(), -3);
        assert_eq!(full_mechanism_corrected(), 6);
    }
}
