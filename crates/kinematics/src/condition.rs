//! Condition number λ = ‖J‖₂‖J⁻¹‖₂ (eq. 18) and singularity detection.

use crate::ik::LegStates;
use crate::{Actuator, Matrix6, Real, Table};

/// Largest SVD sweeps before giving up; a finite 6×6 converges in far fewer.
const SVD_MAX_ITERATIONS: usize = 200;

/// Condition number of a 6×6 matrix in the 2-norm: σ_max/σ_min (∞ when singular, non-finite
/// or when the SVD does not converge — a matrix with NaN never does).
pub fn condition_number(j: &Matrix6) -> Real {
    if !j.iter().all(|v| v.is_finite()) {
        return Real::INFINITY;
    }
    let Some(svd) = nalgebra::SVD::try_new(*j, false, false, Real::EPSILON, SVD_MAX_ITERATIONS)
    else {
        return Real::INFINITY;
    };
    let sv = svd.singular_values;
    let max = sv.max();
    let min = sv.min();
    if min > 0.0 {
        max / min
    } else {
        Real::INFINITY
    }
}

/// Which singularity a pose is near.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum Singularity {
    /// Crank rod nearly in line with the crank radius to its pin: the rod cannot turn the
    /// crank (crank/rod dead centre). `cosine` is |uᵀ·t̂₂|.
    CrankRodDeadCentre {
        /// The bell crank.
        actuator: Actuator,
        /// |cos| of the transmission angle.
        cosine: Real,
    },
    /// Cylinder nearly in line with the crank radius to its pin (cylinder dead centre).
    CylinderDeadCentre {
        /// The bell crank.
        actuator: Actuator,
        /// |cos| of the transmission angle.
        cosine: Real,
    },
    /// The legs' lines of action nearly lose independence: λ above the threshold.
    LegAlignment {
        /// Condition number of J_twist (scaled by the characteristic length).
        condition: Real,
    },
}

/// Singularity measures at a pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SingularityReport {
    /// |cos| of the rod–crank transmission angle, T1–T3 (1 is best, 0 is dead centre).
    pub crank_rod: [Real; 3],
    /// |cos| of the cylinder–crank transmission angle, T1–T3.
    pub cylinder: [Real; 3],
    /// λ of the paper's J in SI units.
    pub condition: Real,
    /// λ with rotations scaled by the characteristic length.
    pub condition_scaled: Real,
    /// The worst problem found, if any measure crosses its threshold.
    pub worst: Option<Singularity>,
}

impl Table {
    /// λ of the paper's J at `legs`, SI units (m, rad) as eq. 18 uses them.
    pub fn condition_number(&self, legs: &LegStates) -> Real {
        condition_number(&self.jacobian(legs))
    }

    /// λ of the paper's J with the rotation columns divided by the characteristic length, so
    /// both halves of ẋ are in m/s.
    pub fn condition_number_scaled(&self, legs: &LegStates) -> Real {
        let mut j = self.jacobian(legs);
        let l = self.characteristic_length;
        for c in 3..6 {
            let mut col = j.column_mut(c);
            col /= l;
        }
        condition_number(&j)
    }

    /// Dead-centre and alignment measures against the table's thresholds.
    pub fn singularities(&self, legs: &LegStates) -> SingularityReport {
        let tr = self.crank_transmissions(legs);
        let mut crank_rod = [0.0; 3];
        let mut cylinder = [0.0; 3];
        let mut worst: Option<Singularity> = None;
        let mut worst_margin = Real::INFINITY;
        for i in 0..3 {
            let t = &tr[i];
            crank_rod[i] = (t.rod_lever / t.rod_pin_tangent.norm()).abs();
            cylinder[i] = (t.cylinder_lever / t.cylinder_pin_tangent.norm()).abs();
            let a = Actuator::bell_crank(i);
            let m1 = crank_rod[i] / self.dead_centre_threshold;
            if m1 < 1.0 && m1 < worst_margin {
                worst_margin = m1;
                worst = Some(Singularity::CrankRodDeadCentre {
                    actuator: a,
                    cosine: crank_rod[i],
                });
            }
            let m2 = cylinder[i] / self.dead_centre_threshold;
            if m2 < 1.0 && m2 < worst_margin {
                worst_margin = m2;
                worst = Some(Singularity::CylinderDeadCentre {
                    actuator: a,
                    cosine: cylinder[i],
                });
            }
        }
        let condition = self.condition_number(legs);
        let condition_scaled = self.condition_number_scaled(legs);
        if worst.is_none() && condition_scaled > self.condition_threshold {
            worst = Some(Singularity::LegAlignment {
                condition: condition_scaled,
            });
        }
        SingularityReport {
            crank_rod,
            cylinder,
            condition,
            condition_scaled,
            worst,
        }
    }
}
