//! The pre-check of a whole profile before any motion: workspace (kinematics `check_pose`),
//! actuator velocity and acceleration limits (the table's per-leg `rates`), peak actuator
//! force from the inverse dynamics with the configured payload, and valve flow at the load
//! pressure. The first breach is reported with its time, actuator and limit:
//! `random.toml: at t = 12.84 s actuator T2 needs 0.62 m/s, limit 0.50 m/s`.
//!
//! Its work is bounded: one sample per `step` of profile time, whatever the profile's
//! sample rate (oversampling does not add work), at most [`MAX_SAMPLES`] of them (the
//! longest profile, [`crate::profile::MAX_DURATION_S`], at the 1 ms step), and it reports
//! its progress to a callback every [`PROGRESS_EVERY`] samples.

use crate::profile::Trajectory;
use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::motion::PlatformMotion;
use shaketable_dynamics::{Dynamics, DynamicsError};
use shaketable_kinematics::limits::Violation;
use shaketable_kinematics::{Actuator, Pose, ACTUATORS};

/// Most samples one pre-check evaluates: the longest profile at the 1 ms step.
pub const MAX_SAMPLES: usize = 3_600_001;

/// Samples between two calls of the progress callback.
pub const PROGRESS_EVERY: usize = 1000;

/// What broke.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Breach {
    /// The pose is outside the workspace (stroke, joint, collision, singular).
    Workspace(Violation),
    /// The inverse dynamics cannot be evaluated at the pose (a singular mechanism).
    Dynamics(DynamicsError),
    /// |l̇| above the actuator's limit, m/s.
    Velocity {
        /// Actuator.
        actuator: Actuator,
        /// Needed.
        value: f64,
        /// Limit.
        limit: f64,
    },
    /// |l̈| above the actuator's limit, m/s².
    Acceleration {
        /// Actuator.
        actuator: Actuator,
        /// Needed.
        value: f64,
        /// Limit.
        limit: f64,
    },
    /// |force| above the actuator's limit, N.
    Force {
        /// Actuator.
        actuator: Actuator,
        /// Needed.
        value: f64,
        /// Limit.
        limit: f64,
    },
    /// Valve flow above what the valve passes at the load pressure, m³/s.
    Flow {
        /// Actuator.
        actuator: Actuator,
        /// Needed.
        value: f64,
        /// Available.
        limit: f64,
    },
    /// More samples than [`MAX_SAMPLES`] (the profile validator bounds the duration, so
    /// only a step or a trajectory built some other way gets here).
    TooLong {
        /// Samples the duration and step ask for.
        samples: f64,
        /// Most allowed.
        max: usize,
    },
}

/// A rejected profile: file, time and breach.
#[derive(Clone, Debug, PartialEq)]
pub struct Rejection {
    /// Profile file name.
    pub file: String,
    /// Time of the first breach, s.
    pub time: f64,
    /// The breach.
    pub breach: Breach,
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: at t = {:.2} s ", self.file, self.time)?;
        match &self.breach {
            Breach::Workspace(v) => {
                write!(f, "the pose leaves the workspace: {} ({v})", v.label())
            }
            Breach::Dynamics(e) => write!(f, "the pose leaves the workspace: {e}"),
            Breach::Velocity { actuator, value, limit } => {
                write!(f, "actuator {actuator} needs {value:.2} m/s, limit {limit:.2} m/s")
            }
            Breach::Acceleration { actuator, value, limit } => {
                write!(f, "actuator {actuator} needs {value:.1} m/s², limit {limit:.1} m/s²")
            }
            Breach::Force { actuator, value, limit } => write!(
                f,
                "actuator {actuator} needs {:.1} kN, limit {:.1} kN",
                value / 1e3,
                limit / 1e3
            ),
            Breach::TooLong { samples, max } => write!(
                f,
                "the pre-check would take {samples:.0} samples, at most {max}"
            ),
            Breach::Flow { actuator, value, limit } => write!(
                f,
                "actuator {actuator} needs {:.0} L/min valve flow, the valve passes {:.0} L/min at that load",
                value * 60_000.0,
                limit * 60_000.0
            ),
        }
    }
}

impl std::error::Error for Rejection {}

/// Peaks over the whole profile, per actuator S1–T3.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Peaks {
    /// Largest |l̇| and when, (m/s, s).
    pub velocity: [(f64, f64); 6],
    /// Largest |l̈|, (m/s², s).
    pub acceleration: [(f64, f64); 6],
    /// Largest |force|, (N, s).
    pub force: [(f64, f64); 6],
    /// Largest flow / available flow, (ratio, s).
    pub flow_ratio: [(f64, f64); 6],
    /// Samples checked.
    pub samples: usize,
}

/// Checks `traj` every `step` s (and at its end) on `dynamics` (table + configured payload)
/// with `hydraulics`; `file` names the profile in the message.
pub fn precheck(
    traj: &Trajectory,
    dynamics: &Dynamics,
    hydraulics: &Hydraulics,
    file: &str,
    step: f64,
) -> Result<Peaks, Rejection> {
    precheck_with_progress(traj, dynamics, hydraulics, file, step, &mut |_, _| {})
}

/// [`precheck`], calling `progress(t, duration)` (profile seconds checked, of how many)
/// every [`PROGRESS_EVERY`] samples.
pub fn precheck_with_progress(
    traj: &Trajectory,
    dynamics: &Dynamics,
    hydraulics: &Hydraulics,
    file: &str,
    step: f64,
    progress: &mut dyn FnMut(f64, f64),
) -> Result<Peaks, Rejection> {
    let table = dynamics.table();
    let limits: [_; 6] = core::array::from_fn(|i| {
        if i < 3 {
            table.straight[i].rates
        } else {
            table.bell_crank[i - 3].rates
        }
    });
    let mut peaks = Peaks {
        velocity: [(0.0, 0.0); 6],
        acceleration: [(0.0, 0.0); 6],
        force: [(0.0, 0.0); 6],
        flow_ratio: [(0.0, 0.0); 6],
        samples: 0,
    };
    let reject = |time: f64, breach: Breach| Rejection {
        file: file.to_string(),
        time,
        breach,
    };
    let wanted = (traj.duration() / step).ceil();
    if !(step > 0.0 && wanted < MAX_SAMPLES as f64) {
        return Err(reject(
            0.0,
            Breach::TooLong {
                samples: wanted + 1.0,
                max: MAX_SAMPLES,
            },
        ));
    }
    let n = wanted as usize;
    let s = &hydraulics.supply;
    for k in 0..=n {
        let t = (k as f64 * step).min(traj.duration());
        if k % PROGRESS_EVERY == 0 && k > 0 {
            progress(t, traj.duration());
        }
        let sp = traj.sample(t);
        let pose = Pose::from_vector(&sp.pose);
        let legs = table
            .check_pose(&pose)
            .map_err(|v| reject(t, Breach::Workspace(v)))?;
        let acc = table.leg_accelerations(&legs, &sp.rates, &sp.accel);
        let pm = PlatformMotion::from_pose_rates(&pose, &sp.rates, &sp.accel);
        let id = dynamics
            .inverse_dynamics_at(&legs, &pm)
            .map_err(|e| reject(t, Breach::Dynamics(e)))?;
        for (i, a) in ACTUATORS.iter().enumerate() {
            let (v, ac, f) = (acc.rates.lengths[i], acc.lengths[i], id.forces[i]);
            let lim = limits[i];
            let upd = |p: &mut (f64, f64), x: f64| {
                if x > p.0 {
                    *p = (x, t);
                }
            };
            upd(&mut peaks.velocity[i], v.abs());
            upd(&mut peaks.acceleration[i], ac.abs());
            upd(&mut peaks.force[i], f.abs());
            if v.abs() > lim.velocity {
                return Err(reject(
                    t,
                    Breach::Velocity {
                        actuator: *a,
                        value: v.abs(),
                        limit: lim.velocity,
                    },
                ));
            }
            if ac.abs() > lim.acceleration {
                return Err(reject(
                    t,
                    Breach::Acceleration {
                        actuator: *a,
                        value: ac.abs(),
                        limit: lim.acceleration,
                    },
                ));
            }
            if f.abs() > lim.force {
                return Err(reject(
                    t,
                    Breach::Force {
                        actuator: *a,
                        value: f.abs(),
                        limit: lim.force,
                    },
                ));
            }
            // Flow: A·|l̇| through a metering edge whose drop is (p_s − p_t ∓ p_L)/2, the
            // load pressure p_L = F/A opposing the motion when force and rate agree.
            let c = &hydraulics.cylinders[i];
            let q = c.area_a * v.abs();
            let pl = f / c.area_a;
            let opposing = if v >= 0.0 { pl } else { -pl };
            let drop = 0.5 * (s.supply_pressure - s.tank_pressure - opposing);
            let avail = if drop > 0.0 {
                c.orifice * drop.sqrt()
            } else {
                0.0
            };
            upd(
                &mut peaks.flow_ratio[i],
                if avail > 0.0 {
                    q / avail
                } else {
                    f64::INFINITY
                },
            );
            if q > avail {
                return Err(reject(
                    t,
                    Breach::Flow {
                        actuator: *a,
                        value: q,
                        limit: avail,
                    },
                ));
            }
        }
        peaks.samples += 1;
    }
    Ok(peaks)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile;
    use std::path::Path;

    fn run(text: &str) -> Result<Peaks, Rejection> {
        let table = shaketable_kinematics::Table::reference();
        let traj = profile::parse(text, "p.toml", Path::new("."), table.home().to_vector())
            .unwrap_or_else(|e| panic!("{e}"));
        let d = Dynamics::new(&table).unwrap_or_else(|e| panic!("{e}"));
        let h = Hydraulics::reference().unwrap_or_else(|e| panic!("{e}"));
        precheck(&traj, &d, &h, "p.toml", 1e-3)
    }

    #[test]
    fn default_sine6_passes() {
        let r = run(profile::SINE6);
        assert!(
            r.is_ok(),
            "{}",
            r.err().map(|e| e.to_string()).unwrap_or_default()
        );
    }

    #[test]
    fn too_fast_sine_names_time_actuator_and_limit() {
        let r = run("duration = 2.0\nfade_in = 0.0\nfade_out = 0.0\n[[channel]]\ndof = \"x\"\ntype = \"sine\"\nfrequency = 10.0\ndisplacement = 0.05\n");
        let msg = r.err().map(|e| e.to_string()).unwrap_or_default();
        assert!(msg.starts_with("p.toml: at t = "), "{msg}");
        assert!(msg.contains("actuator") && msg.contains("limit"), "{msg}");
    }

    #[test]
    fn large_offset_leaves_the_workspace() {
        let r = run("duration = 10.0\nfade_in = 0.0\nfade_out = 0.0\n[[channel]]\ndof = \"z\"\ntype = \"sine\"\nfrequency = 0.05\ndisplacement = 0.8\n");
        assert!(
            matches!(
                r,
                Err(Rejection {
                    breach: Breach::Workspace(_),
                    ..
                })
            ),
            "{r:?}"
        );
    }

    fn parts() -> (Dynamics, Hydraulics) {
        let table = shaketable_kinematics::Table::reference();
        let d = Dynamics::new(&table).unwrap_or_else(|e| panic!("{e}"));
        let h = Hydraulics::reference().unwrap_or_else(|e| panic!("{e}"));
        (d, h)
    }

    #[test]
    fn progress_is_reported_every_thousand_samples_up_to_the_end() {
        let table = shaketable_kinematics::Table::reference();
        let traj = profile::parse(
            profile::SINE6,
            "p.toml",
            Path::new("."),
            table.home().to_vector(),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let (d, h) = parts();
        let mut calls = Vec::new();
        let r = precheck_with_progress(&traj, &d, &h, "p.toml", 1e-3, &mut |t, total| {
            calls.push((t, total))
        });
        let samples = r.map(|p| p.samples).unwrap_or_default();
        assert_eq!(samples, (traj.duration() / 1e-3).ceil() as usize + 1);
        assert_eq!(calls.len(), (samples - 1) / PROGRESS_EVERY);
        assert!(calls.windows(2).all(|w| w[1].0 > w[0].0));
        assert!(calls.iter().all(|c| c.1 == traj.duration()));
    }

    #[test]
    fn a_step_that_asks_for_more_than_max_samples_is_refused_before_any_work() {
        let table = shaketable_kinematics::Table::reference();
        let traj = profile::parse(
            profile::SINE6,
            "p.toml",
            Path::new("."),
            table.home().to_vector(),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let (d, h) = parts();
        for step in [1e-9, 0.0, f64::NAN, -1.0] {
            let r = precheck(&traj, &d, &h, "p.toml", step);
            assert!(
                matches!(
                    r,
                    Err(Rejection {
                        breach: Breach::TooLong {
                            max: MAX_SAMPLES,
                            ..
                        },
                        ..
                    })
                ),
                "{step}: {r:?}"
            );
        }
        // The longest profile the validator accepts fits the bound at the 1 ms step.
        assert!(crate::profile::MAX_DURATION_S / 1e-3 < MAX_SAMPLES as f64);
    }
}
