//! The vibration-test channels of the simulated sensor/I/O node: the accelerometer array's
//! angular accelerations and specimen accelerometers (single-DOF resonators mounted on the
//! platform). They draw their noise from their own seeded stream, so adding them leaves
//! every other simulated sensor's noise sequence as it was.

use shaketable_canbus::profile::{ACCEL_MPS2_PER_COUNT, ANGULAR_ACCEL_RADPS2_PER_COUNT};
use shaketable_kinematics::{Vector3, Vector6};
use shaketable_motion::io::{SpecimenFeedback, MAX_SPECIMEN_CHANNELS};
use shaketable_motion::profile::signal::Noise;
pub use shaketable_vibration::rig::Specimen;

use super::{quantise, SensorModel};
use crate::error::{NodeError, NodeProblem};

/// One resonator's state: relative displacement and velocity.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub(crate) struct Resonator {
    z: f64,
    zd: f64,
}

impl Resonator {
    /// Advances by `dt` under base acceleration `ab` (10 explicit sub-steps) and returns the
    /// absolute acceleration ab + z̈ of z̈ + 2ζω ż + ω² z = −ab.
    pub(crate) fn step(&mut self, s: &Specimen, ab: f64, dt: f64) -> f64 {
        let sub = 10;
        let h = dt / sub as f64;
        let w = 2.0 * core::f64::consts::PI * s.frequency;
        let mut zdd = 0.0;
        for _ in 0..sub {
            zdd = -ab - 2.0 * s.damping * w * self.zd - w * w * self.z;
            self.zd += zdd * h;
            self.z += self.zd * h;
        }
        ab + zdd
    }
}

/// The sensor/I/O node, as the drive simulator's switches name it.
const NODE: &str = "IO";

/// Checks a specimen list against the channels the sensor/I/O node carries.
fn check_specimens(specimens: &[Specimen]) -> Result<(), NodeError> {
    let err = |problem| NodeError {
        node: NODE,
        problem,
    };
    if specimens.len() > MAX_SPECIMEN_CHANNELS {
        return Err(err(NodeProblem::TooManySpecimens {
            count: specimens.len(),
            max: MAX_SPECIMEN_CHANNELS,
        }));
    }
    for (i, s) in specimens.iter().enumerate() {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if s.dof > 2 || !positive(s.frequency) || !positive(s.damping) {
            return Err(err(NodeProblem::Specimen {
                channel: i,
                dof: s.dof,
                frequency: s.frequency,
                damping: s.damping,
            }));
        }
    }
    Ok(())
}

/// The angular-acceleration and specimen channels of a simulated sensor/I/O node.
#[derive(Clone, Debug)]
pub(crate) struct VibrationSensors {
    rng: Noise,
    specimens: [Option<(Specimen, Resonator)>; MAX_SPECIMEN_CHANNELS],
    channels: u8,
}

impl VibrationSensors {
    /// No specimens; noise seeded from `seed`.
    pub(crate) fn new(seed: u64) -> Self {
        Self {
            rng: Noise::new(seed ^ 0x5EC1_3E45_0000_0001),
            specimens: [None; MAX_SPECIMEN_CHANNELS],
            channels: 0,
        }
    }

    /// Mounts `specimens` on channels 0.. (at rest).
    pub(crate) fn set_specimens(&mut self, specimens: &[Specimen]) -> Result<(), NodeError> {
        check_specimens(specimens)?;
        self.specimens = [None; MAX_SPECIMEN_CHANNELS];
        for (slot, s) in self.specimens.iter_mut().zip(specimens) {
            *slot = Some((*s, Resonator::default()));
        }
        self.channels = specimens.len() as u8;
        Ok(())
    }

    /// Advances the specimens by `dt` under the platform's pose-coordinate accelerations
    /// `acc` and reads the angular accelerations (the array's reconstruction `control`
    /// instead, when there is one) and specimen channels with noise and CAN
    /// quantisation. Allocation-free.
    pub(crate) fn sense(
        &mut self,
        m: &SensorModel,
        acc: &Vector6,
        control: Option<&Vector6>,
        dt: f64,
    ) -> (Vector3, SpecimenFeedback) {
        let q = m.quantise;
        let angular = Vector3::from_fn(|i, _| {
            let direct =
                acc.get(3 + i).copied().unwrap_or(0.0) + m.accel_noise / 0.5 * self.rng.normal();
            let v = control
                .and_then(|c| c.get(3 + i).copied())
                .unwrap_or(direct);
            quantise(v, ANGULAR_ACCEL_RADPS2_PER_COUNT, q)
        });
        let mut out = SpecimenFeedback {
            channels: self.channels,
            fresh: true,
            ..SpecimenFeedback::NONE
        };
        for (slot, o) in self.specimens.iter_mut().zip(out.values.iter_mut()) {
            if let Some((s, r)) = slot {
                let ab = acc.get(s.dof).copied().unwrap_or(0.0);
                let a = if dt > 0.0 { r.step(s, ab, dt) } else { ab };
                *o = quantise(
                    a + m.accel_noise * self.rng.normal(),
                    ACCEL_MPS2_PER_COUNT,
                    q,
                );
            }
        }
        (angular, out)
    }
}
