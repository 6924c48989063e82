//! Drive limits: a vibration test's drive (six DOF accelerations at the loop rate) turned
//! into the motion set-point through the drive integrator, exactly as the loop does
//! (`online::LiveSource`, the simulated rig), and checked by the profile pre-check
//! ([`shaketable_motion::precheck`]: workspace, stroke, crank angle, actuator rates, force,
//! valve flow) before it plays.
//!
//! Not real-time safe: it runs before a drive is played, never in the control cycle.

use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::Dynamics;
use shaketable_kinematics::Vector6;
use shaketable_motion::cycle::Reference;
use shaketable_motion::io::Setpoint;
use shaketable_motion::precheck::{precheck_reference, Peaks, Rejection};

use crate::rig::DRIVE_CORNER_HZ;

/// A drive as set-points about home: the drive integrator's offset, rate and acceleration
/// per sample.
#[derive(Clone, Debug)]
pub struct DriveSetpoints {
    fs: f64,
    setpoints: Vec<Setpoint>,
}

impl DriveSetpoints {
    /// `drive` (m/s², rad/s² at `fs` Hz) through the drive integrator d̈ + √2 ω_c ḋ + ω_c² d
    /// = a (corner [`DRIVE_CORNER_HZ`]) from rest at `home`, with the loop's semi-implicit
    /// Euler step. A non-finite drive sample counts as zero, as in the loop.
    pub fn new(drive: &[[f64; 6]], fs: f64, home: Vector6) -> Self {
        let wc = 2.0 * core::f64::consts::PI * DRIVE_CORNER_HZ;
        let z2 = core::f64::consts::SQRT_2;
        let dt = 1.0 / fs;
        let (mut d, mut v) = ([0.0; 6], [0.0; 6]);
        let mut setpoints = Vec::with_capacity(drive.len());
        for x in drive {
            let mut acc = [0.0; 6];
            for i in 0..6 {
                let u = if x[i].is_finite() { x[i] } else { 0.0 };
                acc[i] = u - z2 * wc * v[i] - wc * wc * d[i];
            }
            setpoints.push(Setpoint {
                pose: home + Vector6::from(d),
                rates: Vector6::from(v),
                accel: Vector6::from(acc),
            });
            for i in 0..6 {
                v[i] += acc[i] * dt;
                d[i] += v[i] * dt;
            }
        }
        Self { fs, setpoints }
    }
}

impl Reference for DriveSetpoints {
    fn duration(&self) -> f64 {
        self.setpoints.len().saturating_sub(1) as f64 / self.fs
    }
    fn sample(&self, t: f64) -> Setpoint {
        let i =
            ((t * self.fs).round().max(0.0) as usize).min(self.setpoints.len().saturating_sub(1));
        self.setpoints.get(i).copied().unwrap_or(Setpoint {
            pose: Vector6::zeros(),
            rates: Vector6::zeros(),
            accel: Vector6::zeros(),
        })
    }
}

/// What a drive is checked against: the table with the configured payload, its
/// hydraulics, and the name the messages give the drive's source (the test file).
#[derive(Clone, Debug, PartialEq)]
pub struct DriveLimits {
    /// Table and payload.
    pub dynamics: Dynamics,
    /// The table's hydraulics.
    pub hydraulics: Hydraulics,
    /// Names the drive in messages, e.g. `replicate-6dof.toml (replication drive, iteration 2)`.
    pub file: String,
}

impl DriveLimits {
    /// Pre-checks `drive` at `fs` at every sample (the loop plays every one); `what` is
    /// added to the file's name in the message.
    pub fn check(&self, drive: &[[f64; 6]], fs: f64, what: &str) -> Result<Peaks, Rejection> {
        let home = self.dynamics.table().home().to_vector();
        let sp = DriveSetpoints::new(drive, fs, home);
        let name = if what.is_empty() {
            self.file.clone()
        } else {
            format!("{} ({what})", self.file)
        };
        precheck_reference(
            &sp,
            &self.dynamics,
            &self.hydraulics,
            &name,
            1.0 / fs,
            &mut |_, _| {},
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> DriveLimits {
        let table = shaketable_kinematics::Table::reference();
        DriveLimits {
            dynamics: Dynamics::new(&table).unwrap_or_else(|e| panic!("{e}")),
            hydraulics: Hydraulics::reference().unwrap_or_else(|e| panic!("{e}")),
            file: "t.toml".into(),
        }
    }

    fn sine(f: f64, amp: f64, dof: usize, fs: f64, s: f64) -> Vec<[f64; 6]> {
        (0..(s * fs) as usize)
            .map(|i| {
                let t = i as f64 / fs;
                let ramp = (t / 0.5).min(1.0);
                let mut v = [0.0; 6];
                v[dof] = amp * ramp * (2.0 * core::f64::consts::PI * f * t).sin();
                v
            })
            .collect()
    }

    #[test]
    fn the_integrator_doubles_integrates_a_sine_above_its_corner() {
        // a = A sin ωt at 5 Hz, 20× the corner: the offset's amplitude is A/ω² within 1 %.
        let fs = 1000.0;
        let (f, a) = (5.0, 2.0);
        let drive = sine(f, a, 2, fs, 10.0);
        let sp = DriveSetpoints::new(&drive, fs, Vector6::zeros());
        let w = 2.0 * core::f64::consts::PI * f;
        let peak = (8000..10000)
            .map(|i| sp.sample(i as f64 / fs).pose[2].abs())
            .fold(0.0, f64::max);
        assert!((peak / (a / (w * w)) - 1.0).abs() < 0.01, "{peak}");
    }

    #[test]
    fn a_drive_beyond_the_table_is_refused_with_margin_and_largest_scale() {
        let l = limits();
        let fs = 1000.0;
        // 3 Hz, 40 m/s² in x: about 0.11 m of offset, far beyond the valves at 3 Hz.
        let drive = sine(3.0, 40.0, 0, fs, 4.0);
        let e = l
            .check(&drive, fs, "drive")
            .err()
            .unwrap_or_else(|| panic!("passed"));
        let msg = e.to_string();
        assert!(msg.starts_with("t.toml (drive): at t = "), "{msg}");
        assert!(msg.contains("% over the limit"), "{msg}");
        let s = e
            .detail
            .largest_scale
            .unwrap_or_else(|| panic!("no scale: {msg}"));
        assert!(s > 0.0 && s < 1.0, "{s}");
        let scaled = |k: f64| -> Vec<[f64; 6]> { drive.iter().map(|v| v.map(|x| x * k)).collect() };
        // The largest scale passes; 0.1 % more does not.
        assert!(l.check(&scaled(s), fs, "").is_ok(), "{msg}");
        assert!(l.check(&scaled(s * 1.001), fs, "").is_err(), "{msg}");
    }
}
