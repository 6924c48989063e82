//! The control accelerometer array: the six accelerations of the control point P
//! reconstructed by least squares from single-axis accelerometer channels on the platform
//! (e.g. four triaxial accelerometers at the corners, twelve channels), with the geometry's
//! rank and conditioning checked once at configuration time.
//!
//! Channel i sits at `r_i` (platform frame, from P) with unit sensitive axis `n_i` and, for a
//! rigid platform, reads the specific acceleration along its axis:
//!
//! a_i = n_iᵀ (a_P + α × r_i + ω × (ω × r_i)) = [n_iᵀ, (r_i × n_i)ᵀ] · [a_P; α] + c_i(ω),
//!
//! all vectors in the platform frame. The centripetal term c_i = n_iᵀ (ω × (ω × r_i)) is kept:
//! it is known from the kinematic estimate's angular velocity and subtracted before the
//! pseudo-inverse is applied (at a 1° roll at 5 Hz it is ω² |r| = 0.30 rad/s squared times
//! 1.2 m ≈ 0.11 m/s² at a corner, five times the channel noise — not negligible).
//!
//! The geometry matrix G (one row per channel) is factored once with nalgebra's SVD on a
//! fixed-size matrix (unused rows zero, which changes neither the singular values nor the
//! pseudo-inverse's used columns). Its rotation columns are scaled by the array's RMS radius
//! L so that the singular values and the condition number are dimensionless; an array whose
//! smallest scaled singular value is below [`RANK_TOLERANCE`] times the largest is refused
//! as rank-deficient (all sensors on one line, only vertical axes …), one whose condition
//! number exceeds [`MAX_CONDITION`] as ill-conditioned. [`Array::reconstruct`] is then one
//! fixed-size 6 × [`MAX_ARRAY_CHANNELS`] product per cycle: allocation-free, no panic.

use shaketable_kinematics::nalgebra::{SMatrix, SVector};
use shaketable_kinematics::pose::{angular_rate_bias, angular_rate_matrix, twist};
use shaketable_kinematics::{Pose, Vector3, Vector6};

/// Most channels an array holds (eight triaxial accelerometers).
pub const MAX_ARRAY_CHANNELS: usize = 24;

/// Tolerance of a unit sensitive axis: |‖n‖ − 1| at most this (a typing error beyond it,
/// not rounding); within it the axis is normalised.
pub const AXIS_TOLERANCE: f64 = 1e-3;

/// Smallest scaled singular value, relative to the largest, of an array of full rank.
pub const RANK_TOLERANCE: f64 = 1e-9;

/// Largest condition number (σ_max / σ_min of the scaled geometry) accepted: beyond it the
/// array amplifies channel noise and misalignment by more than this into the control point.
pub const MAX_CONDITION: f64 = 100.0;

/// One accelerometer channel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Channel {
    /// Position from P in the platform frame, m.
    pub position: Vector3,
    /// Sensitive axis in the platform frame (unit vector within [`AXIS_TOLERANCE`]).
    pub axis: Vector3,
}

/// Why an array is refused.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum ArrayError {
    /// Fewer than six channels or more than [`MAX_ARRAY_CHANNELS`].
    Count {
        /// Channels given.
        count: usize,
        /// Most accepted.
        max: usize,
    },
    /// A position or axis component is not finite, or a position is more than 10 m from P.
    Position {
        /// Channel index.
        channel: usize,
    },
    /// An axis whose norm is not 1 within [`AXIS_TOLERANCE`].
    Axis {
        /// Channel index.
        channel: usize,
        /// Its norm.
        norm: f64,
    },
    /// The geometry does not determine all six accelerations.
    RankDeficient {
        /// The rank (singular values above the tolerance).
        rank: usize,
        /// The smallest scaled singular value.
        singular: f64,
        /// The largest.
        largest: f64,
    },
    /// The geometry determines them, but amplifies errors beyond [`MAX_CONDITION`].
    IllConditioned {
        /// Its condition number.
        condition: f64,
        /// The largest accepted.
        max: f64,
    },
}

impl core::fmt::Display for ArrayError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ArrayError::Count { count, max } => {
                write!(f, "needs 6 to {max} channels, got {count}")
            }
            ArrayError::Position { channel } => write!(
                f,
                "channel {channel}: position and axis must be finite, the position within 10 m of P"
            ),
            ArrayError::Axis { channel, norm } => write!(
                f,
                "channel {channel}: the sensitive axis must be a unit vector (norm 1 ± {AXIS_TOLERANCE}), its norm is {norm}"
            ),
            ArrayError::RankDeficient {
                rank,
                singular,
                largest,
            } => write!(
                f,
                "the array is rank-deficient: rank {rank} of 6, smallest singular value {singular:.3e} \
                 (largest {largest:.3e}, rotations scaled by the array's RMS radius): \
                 it cannot separate all six accelerations (sensors on one line, or axes all parallel?)"
            ),
            ArrayError::IllConditioned { condition, max } => write!(
                f,
                "the array is ill-conditioned: condition number {condition:.1} (at most {max}); \
                 spread the sensors or their axes"
            ),
        }
    }
}

impl std::error::Error for ArrayError {}

/// A validated accelerometer array with its precomputed pseudo-inverse.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Array {
    count: usize,
    positions: [Vector3; MAX_ARRAY_CHANNELS],
    axes: [Vector3; MAX_ARRAY_CHANNELS],
    /// G⁺, 6 × MAX (columns beyond `count` zero).
    pinv: SMatrix<f64, 6, MAX_ARRAY_CHANNELS>,
    /// Scaled singular values, largest first.
    singular: [f64; 6],
    /// RMS radius of the positions, m.
    radius: f64,
}

impl Array {
    /// Validates `channels` (axes normalised) and factors the geometry. Not real-time:
    /// called at configuration time.
    pub fn new(channels: &[Channel]) -> Result<Self, ArrayError> {
        let count = channels.len();
        if !(6..=MAX_ARRAY_CHANNELS).contains(&count) {
            return Err(ArrayError::Count {
                count,
                max: MAX_ARRAY_CHANNELS,
            });
        }
        let mut positions = [Vector3::zeros(); MAX_ARRAY_CHANNELS];
        let mut axes = [Vector3::zeros(); MAX_ARRAY_CHANNELS];
        for (i, c) in channels.iter().enumerate() {
            let finite = c
                .position
                .iter()
                .chain(c.axis.iter())
                .all(|v| v.is_finite());
            if !finite || c.position.norm() > 10.0 {
                return Err(ArrayError::Position { channel: i });
            }
            let norm = c.axis.norm();
            if (norm - 1.0).abs() > AXIS_TOLERANCE {
                return Err(ArrayError::Axis { channel: i, norm });
            }
            if let (Some(p), Some(a)) = (positions.get_mut(i), axes.get_mut(i)) {
                *p = c.position;
                *a = c.axis / norm;
            }
        }
        let radius = (positions
            .iter()
            .take(count)
            .map(|p| p.norm_squared())
            .sum::<f64>()
            / count as f64)
            .sqrt();
        // Every sensor at P: the rotations have no lever, the rank check below says so.
        let scale = if radius > 1e-9 { radius } else { 1.0 };
        let mut g = SMatrix::<f64, MAX_ARRAY_CHANNELS, 6>::zeros();
        for i in 0..count {
            let row = geometry_row(&positions[i], &axes[i]);
            for j in 0..6 {
                g[(i, j)] = if j < 3 { row[j] } else { row[j] / scale };
            }
        }
        let svd = g.svd(true, true);
        let mut singular = [0.0; 6];
        for (s, v) in singular.iter_mut().zip(svd.singular_values.iter()) {
            *s = *v;
        }
        singular.sort_by(|a, b| b.total_cmp(a));
        let largest = singular[0];
        let smallest = singular[5];
        let rank = singular
            .iter()
            .filter(|s| **s > RANK_TOLERANCE * largest)
            .count();
        if rank < 6 || !(largest > 0.0) {
            return Err(ArrayError::RankDeficient {
                rank,
                singular: smallest,
                largest,
            });
        }
        let condition = largest / smallest;
        if condition > MAX_CONDITION {
            return Err(ArrayError::IllConditioned {
                condition,
                max: MAX_CONDITION,
            });
        }
        let pinv_s = svd.pseudo_inverse(RANK_TOLERANCE * largest).map_err(|_| {
            ArrayError::RankDeficient {
                rank,
                singular: smallest,
                largest,
            }
        })?;
        // G = G_s D with D = diag(1, 1, 1, L, L, L), full column rank: G⁺ = D⁻¹ G_s⁺.
        let mut pinv = pinv_s;
        for j in 3..6 {
            for k in 0..MAX_ARRAY_CHANNELS {
                pinv[(j, k)] /= scale;
            }
        }
        Ok(Self {
            count,
            positions,
            axes,
            pinv,
            singular,
            radius,
        })
    }

    /// Four triaxial accelerometers (x, y, z each) at the corners (±`half`, ±`half`, `z`)
    /// of the platform: twelve channels, ordered corner by corner (+,+), (−,+), (−,−),
    /// (+,−), axes x, y, z.
    pub fn corners(half: f64, z: f64) -> Result<Self, ArrayError> {
        Self::new(&corner_channels(half, z))
    }

    /// Channels.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Channel `i`'s position and (normalised) axis.
    pub fn channel(&self, i: usize) -> Option<Channel> {
        if i >= self.count {
            return None;
        }
        Some(Channel {
            position: *self.positions.get(i)?,
            axis: *self.axes.get(i)?,
        })
    }

    /// The scaled singular values, largest first (dimensionless: rotation columns scaled by
    /// [`Array::radius`]).
    pub fn singular_values(&self) -> [f64; 6] {
        self.singular
    }

    /// σ_max / σ_min of the scaled geometry.
    pub fn condition(&self) -> f64 {
        self.singular[0] / self.singular[5]
    }

    /// RMS distance of the sensors from P, m.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// The pseudo-inverse G⁺ (6 × [`MAX_ARRAY_CHANNELS`], columns beyond [`Array::count`]
    /// zero): [a_P; α] = G⁺ (readings − centripetal terms).
    pub fn pseudo_inverse(&self) -> &SMatrix<f64, 6, MAX_ARRAY_CHANNELS> {
        &self.pinv
    }

    /// What channel `i` reads of a rigid motion (platform frame): n_iᵀ (a + α × r_i +
    /// ω × (ω × r_i)). 0 beyond [`Array::count`]. Allocation-free.
    pub fn rigid_reading(&self, i: usize, a: &Vector3, alpha: &Vector3, omega: &Vector3) -> f64 {
        match (self.positions.get(i), self.axes.get(i)) {
            (Some(r), Some(n)) if i < self.count => {
                n.dot(&(a + alpha.cross(r) + omega.cross(&omega.cross(r))))
            }
            _ => 0.0,
        }
    }

    /// The control point's linear acceleration a_P and angular acceleration α (platform
    /// frame) from the channels' `readings` (specific force along each axis, m/s², first
    /// [`Array::count`] used), the angular velocity `omega` of the kinematic estimate and
    /// gravity `gravity` (both platform frame; gravity zero for AC-coupled sensors): the
    /// known terms n_iᵀ (ω × (ω × r_i) − g) are removed first, then G⁺ applied. Real-time
    /// safe: allocation-free, no panic.
    pub fn reconstruct(
        &self,
        readings: &[f64; MAX_ARRAY_CHANNELS],
        omega: &Vector3,
        gravity: &Vector3,
    ) -> (Vector3, Vector3) {
        let mut y = SVector::<f64, MAX_ARRAY_CHANNELS>::zeros();
        let zero = Vector3::zeros();
        for (i, (yi, ri)) in y.iter_mut().zip(readings.iter()).enumerate() {
            if i < self.count {
                let known = self.rigid_reading(i, &(-gravity), &zero, omega);
                *yi = ri - known;
            }
        }
        let x = self.pinv * y;
        (
            Vector3::new(x[0], x[1], x[2]),
            Vector3::new(x[3], x[4], x[5]),
        )
    }

    /// The six pose-coordinate accelerations [ẍ, ÿ, z̈, α̈, β̈, γ̈] of P (base frame, m/s²
    /// and rad/s²) from the channels' `readings` at the kinematic estimate `pose` with pose
    /// rates `rates` under `gravity` (base frame; zero for AC-coupled sensors):
    /// [`Array::reconstruct`] in the platform frame, rotated into the base frame, the
    /// angular part turned into pose-coordinate accelerations θ̈ = E⁻¹ (ω̇ − Ė θ̇). The one
    /// reconstruction of the simulated sensor and of the runtime (which reads the raw
    /// channels from the sensor node's TPDO3). Real-time safe: allocation-free, no panic.
    pub fn pose_accelerations(
        &self,
        readings: &[f64; MAX_ARRAY_CHANNELS],
        pose: &Pose,
        rates: &Vector6,
        gravity: &Vector3,
    ) -> [f64; 6] {
        let rot = pose.rotation();
        let rt = rot.transpose();
        let (_, w_base) = twist(pose, rates);
        let (ap, alp) = self.reconstruct(readings, &(rt * w_base), &(rt * gravity));
        let (lin, ang) = (rot * ap, rot * alp);
        let ang_rates: Vector3 = rates.fixed_rows::<3>(3).into_owned();
        let theta_dd = angular_rate_matrix(&pose.angles)
            .try_inverse()
            .map_or(ang, |e| {
                e * (ang - angular_rate_bias(&pose.angles, &ang_rates))
            });
        [lin.x, lin.y, lin.z, theta_dd.x, theta_dd.y, theta_dd.z]
    }

    /// Row sums Σ_k |G⁺_jk| of the pseudo-inverse (platform frame; a_P in m/s² per m/s²,
    /// α in rad/s² per m/s²): an error of at most ε on every channel moves component j of
    /// the reconstruction by at most ε times row sum j (the quantisation bound of the raw
    /// channels on the CAN link, docs/can-protocol.md).
    pub fn error_gain(&self) -> [f64; 6] {
        let mut g = [0.0; 6];
        for (j, gj) in g.iter_mut().enumerate() {
            *gj = self.pinv.row(j).iter().map(|v| v.abs()).sum();
        }
        g
    }
}

/// Row of G for a channel at `r` with axis `n`: [nᵀ, (r × n)ᵀ] (n · (α × r) = α · (r × n)).
fn geometry_row(r: &Vector3, n: &Vector3) -> [f64; 6] {
    let m = r.cross(n);
    [n.x, n.y, n.z, m.x, m.y, m.z]
}

/// The channels of [`Array::corners`].
pub fn corner_channels(half: f64, z: f64) -> [Channel; 12] {
    let corners = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)];
    core::array::from_fn(|k| {
        let (sx, sy) = corners[k / 3];
        let mut axis = Vector3::zeros();
        axis[k % 3] = 1.0;
        Channel {
            position: Vector3::new(sx * half, sy * half, z),
            axis,
        }
    })
}
