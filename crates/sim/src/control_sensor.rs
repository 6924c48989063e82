//! The simulated control sensor: the deployment's accelerometer array on the flexible
//! platform. Each channel reads the specific force of its point of the platform along its
//! own, slightly misaligned axis (seeded), plus the platform's flexible modes
//! ([`shaketable_dynamics::flex`]) and white noise of a stated density; the six control
//! accelerations are the array's least-squares reconstruction
//! ([`shaketable_vibration::array::Array::pose_accelerations`], with the nominal axes and
//! the ω and gravity of the kinematic estimate — here the true state), the same code the
//! runtime applies to the raw channels the simulated sensor node sends in its TPDO3.

use shaketable_dynamics::flex::FlexModes;
use shaketable_kinematics::nalgebra::Rotation3;
use shaketable_kinematics::pose::{twist, twist_derivative};
use shaketable_kinematics::{Pose, Vector3, Vector6};
use shaketable_motion::profile::signal::Noise;
use shaketable_vibration::array::{Array, MAX_ARRAY_CHANNELS};

/// Noise density of a control accelerometer channel, m/s²/√Hz: 0.9 mm/s²/√Hz (92 µg/√Hz,
/// a general-purpose piezoelectric accelerometer with its conditioning and a 16-bit
/// channel), 0.020 m/s² RMS over 0–500 Hz at 1 kHz — the noise the 6-channel case puts on
/// each translation.
pub const CHANNEL_NOISE_DENSITY: f64 = 9.0e-4;

/// Misalignment of a channel's sensitive axis, 1σ per rotation component: 5 mrad (0.3°,
/// a mounting block's machining and the sensor's own transverse sensitivity).
pub const MISALIGNMENT_RAD: f64 = 5.0e-3;

/// The array channels' errors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArrayNoise {
    /// Noise density of each channel, m/s²/√Hz (white up to the loop's Nyquist).
    pub density: f64,
    /// 1σ of each component of a channel axis's misalignment rotation, rad.
    pub misalignment_rad: f64,
    /// Seed of the misalignment and the noise.
    pub seed: u64,
}

/// The array (nominal axes) with each channel's true axis and noise.
#[derive(Clone, Debug)]
struct SimArray {
    array: Array,
    true_axes: [Vector3; MAX_ARRAY_CHANNELS],
    sigma: f64,
}

/// The simulated control sensor: an array on the flexible platform, or none.
#[derive(Clone, Debug)]
pub(crate) struct ControlSensor {
    array: Option<SimArray>,
    flex: FlexModes,
    gravity: Vector3,
    rng: Noise,
    /// The channels' readings of the last [`ControlSensor::sense`], m/s² (first
    /// `Array::count` used): what the sensor node sends raw in its TPDO3.
    readings: [f64; MAX_ARRAY_CHANNELS],
}

impl ControlSensor {
    /// `array` (none: the caller measures the six pose accelerations itself) on a platform
    /// with `flex`, channel errors `noise`, at `rate_hz`, under `gravity` (base frame).
    pub(crate) fn new(
        array: Option<Array>,
        flex: FlexModes,
        noise: &ArrayNoise,
        rate_hz: f64,
        gravity: Vector3,
    ) -> Self {
        let mut rng = Noise::new(noise.seed ^ 0xA11C_0000_0000_0001);
        let array = array.map(|array| {
            let true_axes = core::array::from_fn(|i| {
                let d = Vector3::from_fn(|_, _| noise.misalignment_rad * rng.normal());
                array
                    .channel(i)
                    .map_or_else(Vector3::zeros, |c| Rotation3::new(d) * c.axis)
            });
            SimArray {
                array,
                true_axes,
                sigma: noise.density * (rate_hz / 2.0).sqrt(),
            }
        });
        Self {
            array,
            flex,
            gravity,
            rng,
            readings: [0.0; MAX_ARRAY_CHANNELS],
        }
    }

    /// The channels' readings of the last [`ControlSensor::sense`] and their count (0
    /// without an array).
    pub(crate) fn readings(&self) -> (&[f64; MAX_ARRAY_CHANNELS], usize) {
        let n = self.array.as_ref().map_or(0, |a| a.array.count());
        (&self.readings, n)
    }

    /// The flexible modes.
    pub(crate) fn flex_mut(&mut self) -> &mut FlexModes {
        &mut self.flex
    }

    /// Steps the flexible modes by `dt` under the rigid pose accelerations `accel` and, with
    /// an array, reads its channels of the true state (`pose`, pose rates `rates`) and
    /// returns the reconstructed pose-coordinate accelerations. Allocation-free.
    pub(crate) fn sense(
        &mut self,
        pose: &Pose,
        rates: &Vector6,
        accel: &Vector6,
        dt: f64,
    ) -> Option<[f64; 6]> {
        self.flex.step(accel, dt);
        let sa = self.array.as_ref()?;
        let rt = pose.rotation().transpose();
        let (a_base, dw_base) = twist_derivative(pose, rates, accel);
        let (_, w_base) = twist(pose, rates);
        let (a, dw, w) = (rt * a_base, rt * dw_base, rt * w_base);
        let g = rt * self.gravity;
        let mut y = [0.0; MAX_ARRAY_CHANNELS];
        for (i, (yi, m)) in y.iter_mut().zip(sa.true_axes.iter()).enumerate() {
            let Some(c) = sa.array.channel(i) else {
                break;
            };
            let r = c.position;
            let rigid = a + dw.cross(&r) + w.cross(&w.cross(&r)) - g;
            let elastic = Vector3::new(0.0, 0.0, self.flex.elastic_acceleration(&r));
            *yi = m.dot(&(rigid + elastic)) + sa.sigma * self.rng.normal();
        }
        self.readings = y;
        Some(sa.array.pose_accelerations(&y, pose, rates, &self.gravity))
    }
}

/// What the channels of `array` (nominal axes, no noise) read of the rigid motion at `pose`
/// with pose rates `rates` and accelerations `accel` under `gravity` (base frame): the raw
/// channels of a plant without flexible modes (the reduced plant). Allocation-free.
pub(crate) fn rigid_readings(
    array: &Array,
    pose: &Pose,
    rates: &Vector6,
    accel: &Vector6,
    gravity: &Vector3,
) -> [f64; MAX_ARRAY_CHANNELS] {
    let rt = pose.rotation().transpose();
    let (a_base, dw_base) = twist_derivative(pose, rates, accel);
    let (_, w_base) = twist(pose, rates);
    let (a, dw, w) = (rt * a_base, rt * dw_base, rt * w_base);
    let specific = a - rt * gravity;
    let mut y = [0.0; MAX_ARRAY_CHANNELS];
    for (i, yi) in y.iter_mut().enumerate() {
        *yi = array.rigid_reading(i, &specific, &dw, &w);
    }
    y
}
