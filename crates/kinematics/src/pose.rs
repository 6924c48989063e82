//! Platform pose x = [x, y, z, α, β, γ] with R = R(γ)R(β)R(α) (eq. 3) and pose-rate ↔ twist maps.

use crate::{Matrix3, Real, Vector3, Vector6};
use nalgebra::Rotation3;

/// Pose of the platform frame origin P (the platform's centre of mass) in the base frame:
/// position in m and roll α, pitch β, yaw γ in rad, R = R_z(γ) R_y(β) R_x(α).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Position of P in the base frame, m.
    pub position: Vector3,
    /// [α, β, γ], rad.
    pub angles: Vector3,
}

/// Time derivatives of the pose coordinates: [ẋ, ẏ, ż, α̇, β̇, γ̇].
pub type PoseRates = Vector6;

impl Pose {
    /// The pose with P at the base origin and no rotation.
    pub fn identity() -> Self {
        Self {
            position: Vector3::zeros(),
            angles: Vector3::zeros(),
        }
    }

    /// From [x, y, z, α, β, γ].
    pub fn from_vector(v: &Vector6) -> Self {
        Self {
            position: Vector3::new(v[0], v[1], v[2]),
            angles: Vector3::new(v[3], v[4], v[5]),
        }
    }

    /// From an array [x, y, z, α, β, γ].
    pub fn from_array(v: [Real; 6]) -> Self {
        Self::from_vector(&Vector6::from(v))
    }

    /// As [x, y, z, α, β, γ].
    pub fn to_vector(&self) -> Vector6 {
        Vector6::new(
            self.position.x,
            self.position.y,
            self.position.z,
            self.angles.x,
            self.angles.y,
            self.angles.z,
        )
    }

    /// This pose offset by `delta` coordinate-wise (workspace and profile coordinates are
    /// offsets from home in exactly this sense).
    pub fn offset(&self, delta: &Vector6) -> Self {
        Self::from_vector(&(self.to_vector() + delta))
    }

    /// True when all six coordinates are finite.
    pub fn is_finite(&self) -> bool {
        self.position
            .iter()
            .chain(self.angles.iter())
            .all(|v| v.is_finite())
    }

    /// The rotation matrix ᴬR of eq. 3.
    pub fn rotation(&self) -> Matrix3 {
        rotation_matrix(self.angles.x, self.angles.y, self.angles.z)
    }
}

/// ᴬR(α, β, γ) = R_z(γ) R_y(β) R_x(α), written out as in eq. 3.
pub fn rotation_matrix(alpha: Real, beta: Real, gamma: Real) -> Matrix3 {
    let (sa, ca) = crate::math::sincos(alpha);
    let (sb, cb) = crate::math::sincos(beta);
    let (sg, cg) = crate::math::sincos(gamma);
    Matrix3::new(
        cg * cb,
        cg * sb * sa - sg * ca,
        cg * sb * ca + sg * sa,
        sg * cb,
        sg * sb * sa + cg * ca,
        sg * sb * ca - cg * sa,
        -sb,
        cb * sa,
        cb * ca,
    )
}

/// Roll, pitch, yaw of a rotation matrix (inverse of [`rotation_matrix`] for |β| < π/2).
pub fn angles_of(r: &Matrix3) -> Vector3 {
    let rot = Rotation3::from_matrix_unchecked(*r);
    let (roll, pitch, yaw) = rot.euler_angles();
    Vector3::new(roll, pitch, yaw)
}

/// E(α, β, γ): ω = E · [α̇, β̇, γ̇] (the lower-right block of eq. 9's J_m).
///
/// Columns: R_z(γ)R_y(β)x̂, R_z(γ)ŷ, ẑ.
pub fn angular_rate_matrix(angles: &Vector3) -> Matrix3 {
    let (sb, cb) = crate::math::sincos(angles.y);
    let (sg, cg) = crate::math::sincos(angles.z);
    Matrix3::new(cg * cb, -sg, 0.0, sg * cb, cg, 0.0, -sb, 0.0, 1.0)
}

/// Ė · [α̇, β̇, γ̇]: the part of the angular acceleration that does not come from angle
/// accelerations, so ω̇ = E·ë + Ė·ė.
pub fn angular_rate_bias(angles: &Vector3, rates: &Vector3) -> Vector3 {
    let (sb, cb) = crate::math::sincos(angles.y);
    let (sg, cg) = crate::math::sincos(angles.z);
    let (da, db, dg) = (rates.x, rates.y, rates.z);
    // d/dt of the columns of E, contracted with the angle rates.
    let dcol0 = Vector3::new(
        -sg * cb * dg - cg * sb * db,
        cg * cb * dg - sg * sb * db,
        -cb * db,
    );
    let dcol1 = Vector3::new(-cg * dg, -sg * dg, 0.0);
    dcol0 * da + dcol1 * db
}

/// J_m of eq. 9: pose-coordinate rates → platform twist [v; ω].
pub fn pose_rate_to_twist(angles: &Vector3) -> nalgebra::Matrix6<Real> {
    let mut jm = nalgebra::Matrix6::<Real>::identity();
    jm.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&angular_rate_matrix(angles));
    jm
}

/// Platform twist [v; ω] (v of P, ω, both in the base frame) from pose and pose rates.
pub fn twist(pose: &Pose, rates: &PoseRates) -> (Vector3, Vector3) {
    let v = Vector3::new(rates[0], rates[1], rates[2]);
    let w = angular_rate_matrix(&pose.angles) * Vector3::new(rates[3], rates[4], rates[5]);
    (v, w)
}

/// Platform acceleration [a_P; ω̇] from pose, pose rates and pose accelerations.
pub fn twist_derivative(pose: &Pose, rates: &PoseRates, accel: &PoseRates) -> (Vector3, Vector3) {
    let a = Vector3::new(accel[0], accel[1], accel[2]);
    let ang_rates = Vector3::new(rates[3], rates[4], rates[5]);
    let ang_acc = Vector3::new(accel[3], accel[4], accel[5]);
    let dw =
        angular_rate_matrix(&pose.angles) * ang_acc + angular_rate_bias(&pose.angles, &ang_rates);
    (a, dw)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn rotation_matches_nalgebra_euler_convention() {
        let (a, b, g) = (0.1, -0.2, 0.3);
        let r = rotation_matrix(a, b, g);
        let n = Rotation3::from_euler_angles(a, b, g);
        assert_relative_eq!(r, *n.matrix(), epsilon = 1e-15);
        assert_relative_eq!(angles_of(&r), Vector3::new(a, b, g), epsilon = 1e-14);
    }

    #[test]
    fn angular_rate_matrix_matches_finite_difference_of_rotation() {
        let ang = Vector3::new(0.07, -0.11, 0.25);
        let rates = Vector3::new(0.3, -0.5, 0.7);
        let h = 1e-6;
        let rp = rotation_matrix(
            ang.x + h * rates.x,
            ang.y + h * rates.y,
            ang.z + h * rates.z,
        );
        let rm = rotation_matrix(
            ang.x - h * rates.x,
            ang.y - h * rates.y,
            ang.z - h * rates.z,
        );
        let rdot = (rp - rm) / (2.0 * h);
        let r = rotation_matrix(ang.x, ang.y, ang.z);
        let wx = rdot * r.transpose();
        let w_fd = Vector3::new(wx[(2, 1)], wx[(0, 2)], wx[(1, 0)]);
        let w = angular_rate_matrix(&ang) * rates;
        assert_relative_eq!(w, w_fd, epsilon = 1e-9);
    }

    #[test]
    fn angular_rate_bias_matches_finite_difference() {
        let ang = Vector3::new(0.07, -0.11, 0.25);
        let rates = Vector3::new(0.3, -0.5, 0.7);
        let h = 1e-6;
        let ep = angular_rate_matrix(&(ang + rates * h));
        let em = angular_rate_matrix(&(ang - rates * h));
        let fd = (ep - em) / (2.0 * h) * rates;
        assert_relative_eq!(angular_rate_bias(&ang, &rates), fd, epsilon = 1e-9);
    }
}
