//! The pre-check of a whole profile before any motion: workspace (kinematics `check_pose`),
//! actuator velocity and acceleration limits (the table's per-leg `rates`), peak actuator
//! force from the inverse dynamics with the configured payload, and valve flow at the load
//! pressure. The first breach is reported with its time, actuator, limit and margin, then
//! every breach grouped by limit and actuator, and the largest scale of the input's
//! amplitudes that passes (found by bisection on the same pre-check):
//! `p.toml: at t = 12.840 s actuator T2 needs 0.620 m/s, limit 0.500 m/s (24.0 % over the
//! limit)`. Values print with as many decimals as it takes for value and limit to differ.
//!
//! Its work is bounded: one sample per `step` of profile time, whatever the profile's
//! sample rate (oversampling does not add work), at most [`MAX_SAMPLES`] of them (the
//! longest profile, [`crate::profile::MAX_DURATION_S`], at the 1 ms step), and it reports
//! its progress to a callback every [`PROGRESS_EVERY`] samples.

use crate::cycle::Reference;
use crate::profile::Trajectory;
use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::motion::PlatformMotion;
use shaketable_dynamics::{Dynamics, DynamicsError};
use shaketable_kinematics::limits::Violation;
use shaketable_kinematics::{Actuator, Pose, Vector6, ACTUATORS};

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

/// Breach groups a rejection lists at most (the rest are counted).
pub const MAX_GROUPS: usize = 12;

/// Every sample that broke one limit of one actuator (or one workspace label): how many,
/// from when, and the worst.
#[derive(Clone, Debug, PartialEq)]
pub struct BreachGroup {
    /// The worst breach of the group (the first, for workspace and dynamics breaches).
    pub worst: Breach,
    /// When it happened, s.
    pub worst_time: f64,
    /// The first breach's time, s.
    pub first_time: f64,
    /// Samples of the group.
    pub samples: usize,
}

/// A rejected profile or drive: file, the first breach, every breach grouped, and the
/// largest scale of the input that passes.
#[derive(Clone, Debug, PartialEq)]
pub struct Rejection {
    /// Profile file name.
    pub file: String,
    /// Time of the first breach, s.
    pub time: f64,
    /// The breach.
    pub breach: Breach,
    /// Every breach and the largest scale (boxed: a rejection travels in `Result`s).
    pub detail: Box<Detail>,
}

/// A rejection's every breach and the largest scale that passes.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Detail {
    /// Every breach, grouped by limit and actuator, in order of first occurrence (at most
    /// [`MAX_GROUPS`]; `more_groups` counts the rest).
    pub groups: Vec<BreachGroup>,
    /// Groups beyond [`MAX_GROUPS`].
    pub more_groups: usize,
    /// Largest factor on the input's amplitudes (offsets, rates and accelerations about
    /// home) that passes the pre-check, to 1e-4 relative; `None` when it was not sought (a
    /// sampling bound) or none does.
    pub largest_scale: Option<f64>,
}

/// `value` and `limit` with `decimals` decimals, more when they would print equal.
fn two(value: f64, limit: f64, decimals: usize) -> (String, String) {
    let mut d = decimals;
    loop {
        let (a, b) = (format!("{value:.d$}"), format!("{limit:.d$}"));
        if a != b || d >= decimals + 8 {
            return (a, b);
        }
        d += 1;
    }
}

/// How far over the limit, as a sentence fragment.
fn over(value: f64, limit: f64) -> String {
    if limit > 0.0 {
        let p = 100.0 * (value / limit - 1.0);
        let (a, _) = two(p, 0.0, if p < 10.0 { 2 } else { 1 });
        format!("{a} % over the limit")
    } else {
        "no flow available".into()
    }
}

impl Breach {
    /// What broke, without the time: `actuator T2 needs 0.620 m/s, limit 0.500 m/s (24.0 %
    /// over the limit)`.
    fn describe(&self) -> String {
        match self {
            Breach::Workspace(v) => {
                format!("the pose leaves the workspace: {} ({v})", v.label())
            }
            Breach::Dynamics(e) => format!("the pose leaves the workspace: {e}"),
            Breach::Velocity {
                actuator,
                value,
                limit,
            } => {
                let (a, b) = two(*value, *limit, 3);
                format!(
                    "actuator {actuator} needs {a} m/s, limit {b} m/s ({})",
                    over(*value, *limit)
                )
            }
            Breach::Acceleration {
                actuator,
                value,
                limit,
            } => {
                let (a, b) = two(*value, *limit, 1);
                format!(
                    "actuator {actuator} needs {a} m/s², limit {b} m/s² ({})",
                    over(*value, *limit)
                )
            }
            Breach::Force {
                actuator,
                value,
                limit,
            } => {
                let (a, b) = two(value / 1e3, limit / 1e3, 1);
                format!(
                    "actuator {actuator} needs {a} kN, limit {b} kN ({})",
                    over(*value, *limit)
                )
            }
            Breach::TooLong { samples, max } => {
                format!("the pre-check would take {samples:.0} samples, at most {max}")
            }
            Breach::Flow {
                actuator,
                value,
                limit,
            } => {
                let (a, b) = two(value * 60_000.0, limit * 60_000.0, 1);
                format!(
                    "actuator {actuator} needs {a} L/min valve flow, the valve passes {b} L/min at that load ({})",
                    over(*value, *limit)
                )
            }
        }
    }

    /// Which limit of which actuator: breaches with the same key are one group.
    fn key(&self) -> (u8, String) {
        match self {
            Breach::Workspace(v) => (0, v.label().to_string()),
            Breach::Dynamics(_) => (1, String::new()),
            Breach::Velocity { actuator, .. } => (2, actuator.name().into()),
            Breach::Acceleration { actuator, .. } => (3, actuator.name().into()),
            Breach::Force { actuator, .. } => (4, actuator.name().into()),
            Breach::Flow { actuator, .. } => (5, actuator.name().into()),
            Breach::TooLong { .. } => (6, String::new()),
        }
    }

    /// value / limit for the breaches that have one.
    fn ratio(&self) -> Option<f64> {
        match self {
            Breach::Velocity { value, limit, .. }
            | Breach::Acceleration { value, limit, .. }
            | Breach::Force { value, limit, .. }
            | Breach::Flow { value, limit, .. } => Some(value / limit),
            _ => None,
        }
    }
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: at t = {:.3} s {}",
            self.file,
            self.time,
            self.breach.describe()
        )?;
        let total = self.detail.groups.len() + self.detail.more_groups;
        if total > 1 || self.detail.groups.first().is_some_and(|g| g.samples > 1) {
            let samples: usize = self.detail.groups.iter().map(|g| g.samples).sum();
            write!(
                f,
                "\n  every breach ({total} limit(s), {samples} sample(s) listed):"
            )?;
            for g in &self.detail.groups {
                write!(
                    f,
                    "\n  - {} sample(s) from t = {:.3} s, worst at t = {:.3} s: {}",
                    g.samples,
                    g.first_time,
                    g.worst_time,
                    g.worst.describe()
                )?;
            }
            if self.detail.more_groups > 0 {
                write!(f, "\n  - and {} more limit(s)", self.detail.more_groups)?;
            }
        }
        match self.detail.largest_scale {
            Some(s) => write!(
                f,
                "\n  largest permissible scale: {s:.4} (the amplitudes × {s:.4} pass the pre-check)"
            ),
            None => Ok(()),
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

impl Peaks {
    /// The smallest margin to a rate, force or flow limit over the actuators: 1 − the
    /// largest value / limit (0.2: 20 % below the nearest limit).
    pub fn margin(&self, dynamics: &Dynamics) -> f64 {
        let table = dynamics.table();
        let mut worst: f64 = 0.0;
        for i in 0..6 {
            let lim = if i < 3 {
                table.straight[i].rates
            } else {
                table.bell_crank[i - 3].rates
            };
            worst = worst
                .max(self.velocity[i].0 / lim.velocity)
                .max(self.acceleration[i].0 / lim.acceleration)
                .max(self.force[i].0 / lim.force)
                .max(self.flow_ratio[i].0);
        }
        1.0 - worst
    }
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
    precheck_reference(traj, dynamics, hydraulics, file, step, progress)
}

/// [`precheck`] of any set-point source (a profile, or a vibration drive turned into
/// set-points): on a breach, every breach grouped and the largest scale of its amplitudes
/// about home that passes.
pub fn precheck_reference(
    traj: &dyn Reference,
    dynamics: &Dynamics,
    hydraulics: &Hydraulics,
    file: &str,
    step: f64,
    progress: &mut dyn FnMut(f64, f64),
) -> Result<Peaks, Rejection> {
    let home = dynamics.table().home().to_vector();
    let reject = |time: f64, breach: Breach| Rejection {
        file: file.to_string(),
        time,
        breach,
        detail: Box::default(),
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
    let sc = Scan {
        traj,
        dynamics,
        hydraulics,
        step,
        n: wanted as usize,
        home,
    };
    let mut groups: Vec<BreachGroup> = Vec::new();
    let mut keys: Vec<(u8, String)> = Vec::new();
    let mut more = std::collections::BTreeSet::new();
    let mut first: Option<(f64, Breach)> = None;
    // The samples that broke a limit at full scale, once each, with their worst ratio
    // (workspace and dynamics breaches: infinite).
    let mut broke: Vec<(usize, f64)> = Vec::new();
    let peaks = sc.run(None, 1.0, progress, &mut |k, t, b: &Breach| {
        if first.is_none() {
            first = Some((t, b.clone()));
        }
        let r = b.ratio().unwrap_or(f64::INFINITY);
        match broke.last_mut() {
            Some(last) if last.0 == k => last.1 = last.1.max(r),
            _ => broke.push((k, r)),
        }
        let k = b.key();
        match keys.iter().position(|x| *x == k) {
            Some(i) => {
                if let Some(g) = groups.get_mut(i) {
                    g.samples += 1;
                    if b.ratio().unwrap_or(0.0) > g.worst.ratio().unwrap_or(0.0) {
                        g.worst = b.clone();
                        g.worst_time = t;
                    }
                }
            }
            None if groups.len() < MAX_GROUPS => {
                keys.push(k);
                groups.push(BreachGroup {
                    worst: b.clone(),
                    worst_time: t,
                    first_time: t,
                    samples: 1,
                });
            }
            None => {
                more.insert(k);
            }
        }
        true
    });
    let Some((time, breach)) = first else {
        return Ok(peaks);
    };
    // Bisection on the scale: 0 is the table at rest at home (every sample the same, so one
    // tells); the lower end always passes. It runs on a few samples first, the worst at
    // full scale; the whole input is then checked at the scale found, and every sample that
    // breaks there joins the few for the next round (a long drive's bisection costs a
    // pass or two over it, not fourteen). After `ROUNDS` rounds it runs on every sample.
    const FIRST: usize = 256;
    const ROUNDS: usize = 6;
    let passes = |only: Option<&[usize]>, s: f64| {
        let mut broke = false;
        sc.run(only, s, &mut |_, _| {}, &mut |_, _, _| {
            broke = true;
            false
        });
        !broke
    };
    let bisect = |only: Option<&[usize]>, mut lo: f64, mut hi: f64| {
        while hi - lo > 1e-4 * hi.max(1e-6) {
            let mid = 0.5 * (lo + hi);
            if passes(only, mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    };
    let largest_scale = if passes(Some(&[0]), 0.0) {
        broke.sort_by(|a, b| b.1.total_cmp(&a.1));
        let mut few: Vec<usize> = broke.iter().take(FIRST).map(|b| b.0).collect();
        let mut found = None;
        for _ in 0..ROUNDS {
            few.sort_unstable();
            few.dedup();
            let lo = bisect(Some(&few), 0.0, 1.0);
            let mut more = Vec::new();
            sc.run(None, lo, &mut |_, _| {}, &mut |k, _, _| {
                if more.last() != Some(&k) {
                    more.push(k);
                }
                true
            });
            if more.is_empty() {
                found = Some(lo);
                break;
            }
            few.extend(more);
        }
        Some(found.unwrap_or_else(|| bisect(None, 0.0, 1.0)))
    } else {
        None
    };
    Err(Rejection {
        file: file.to_string(),
        time,
        breach,
        detail: Box::new(Detail {
            groups,
            more_groups: more.len(),
            largest_scale,
        }),
    })
}

/// One pass of the pre-check over a source.
struct Scan<'a> {
    traj: &'a dyn Reference,
    dynamics: &'a Dynamics,
    hydraulics: &'a Hydraulics,
    step: f64,
    n: usize,
    home: Vector6,
}

impl Scan<'_> {
    /// Every sample (or the samples `only`, by index) at amplitude `scale` about home;
    /// each breach goes to `found` with the sample's index and time, which returns false to
    /// stop the pass.
    fn run(
        &self,
        only: Option<&[usize]>,
        scale: f64,
        progress: &mut dyn FnMut(f64, f64),
        found: &mut dyn FnMut(usize, f64, &Breach) -> bool,
    ) -> Peaks {
        let table = self.dynamics.table();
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
        let s = &self.hydraulics.supply;
        let duration = self.traj.duration();
        let n = self.n;
        let samples: Box<dyn Iterator<Item = usize> + '_> = match only {
            Some(o) => Box::new(o.iter().copied().filter(move |k| *k <= n)),
            None => Box::new(0..=n),
        };
        'samples: for k in samples {
            let t = (k as f64 * self.step).min(duration);
            if k % PROGRESS_EVERY == 0 && k > 0 {
                progress(t, duration);
            }
            let mut sp = self.traj.sample(t);
            if scale != 1.0 {
                sp.pose = self.home + (sp.pose - self.home) * scale;
                sp.rates *= scale;
                sp.accel *= scale;
            }
            let pose = Pose::from_vector(&sp.pose);
            let legs = match table.check_pose(&pose) {
                Ok(l) => l,
                Err(v) => {
                    if !found(k, t, &Breach::Workspace(v)) {
                        break 'samples;
                    }
                    peaks.samples += 1;
                    continue;
                }
            };
            let acc = table.leg_accelerations(&legs, &sp.rates, &sp.accel);
            let pm = PlatformMotion::from_pose_rates(&pose, &sp.rates, &sp.accel);
            let id = match self.dynamics.inverse_dynamics_at(&legs, &pm) {
                Ok(id) => id,
                Err(e) => {
                    if !found(k, t, &Breach::Dynamics(e)) {
                        break 'samples;
                    }
                    peaks.samples += 1;
                    continue;
                }
            };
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
                let mut breaches: [Option<Breach>; 4] = Default::default();
                if v.abs() > lim.velocity {
                    breaches[0] = Some(Breach::Velocity {
                        actuator: *a,
                        value: v.abs(),
                        limit: lim.velocity,
                    });
                }
                if ac.abs() > lim.acceleration {
                    breaches[1] = Some(Breach::Acceleration {
                        actuator: *a,
                        value: ac.abs(),
                        limit: lim.acceleration,
                    });
                }
                if f.abs() > lim.force {
                    breaches[2] = Some(Breach::Force {
                        actuator: *a,
                        value: f.abs(),
                        limit: lim.force,
                    });
                }
                // Flow: A·|l̇| through a metering edge whose drop is (p_s − p_t ∓ p_L)/2, the
                // load pressure p_L = F/A opposing the motion when force and rate agree.
                let c = &self.hydraulics.cylinders[i];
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
                    breaches[3] = Some(Breach::Flow {
                        actuator: *a,
                        value: q,
                        limit: avail,
                    });
                }
                for b in breaches.iter().flatten() {
                    if !found(k, t, b) {
                        break 'samples;
                    }
                }
            }
            peaks.samples += 1;
        }
        peaks
    }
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

    /// A profile's amplitudes about home × `k`.
    struct Scaled<'a>(&'a Trajectory, f64);
    impl Reference for Scaled<'_> {
        fn duration(&self) -> f64 {
            self.0.duration()
        }
        fn sample(&self, t: f64) -> crate::io::Setpoint {
            let mut s = self.0.sample(t);
            let h = self.0.home();
            s.pose = h + (s.pose - h) * self.1;
            s.rates *= self.1;
            s.accel *= self.1;
            s
        }
    }

    #[test]
    fn a_rejection_gives_the_margin_every_breach_and_the_largest_scale_that_passes() {
        let table = shaketable_kinematics::Table::reference();
        // Two channels beyond the table: x at 10 Hz, 50 mm (rates) and z at 10 Hz, 40 mm.
        let text = "duration = 2.0\nfade_in = 0.0\nfade_out = 0.0\n[[channel]]\ndof = \"x\"\ntype = \"sine\"\nfrequency = 10.0\ndisplacement = 0.05\n[[channel]]\ndof = \"z\"\ntype = \"sine\"\nfrequency = 10.0\ndisplacement = 0.04\n";
        let traj = profile::parse(text, "p.toml", Path::new("."), table.home().to_vector())
            .unwrap_or_else(|e| panic!("{e}"));
        let (d, h) = parts();
        let e = precheck(&traj, &d, &h, "p.toml", 1e-3)
            .err()
            .unwrap_or_else(|| panic!("passed"));
        let msg = e.to_string();
        assert!(msg.contains("% over the limit"), "{msg}");
        assert!(e.detail.groups.len() > 1, "{msg}");
        assert!(msg.contains("every breach"), "{msg}");
        assert!(e.detail.groups.len() <= MAX_GROUPS);
        let s = e.detail.largest_scale.unwrap_or_else(|| panic!("{msg}"));
        assert!(s > 0.0 && s < 1.0, "{msg}");
        assert!(
            msg.contains(&format!("largest permissible scale: {s:.4}")),
            "{msg}"
        );
        let check =
            |k: f64| precheck_reference(&Scaled(&traj, k), &d, &h, "p.toml", 1e-3, &mut |_, _| {});
        assert!(check(s).is_ok(), "{s}");
        assert!(check(s * 1.001).is_err(), "{s}");
    }

    #[test]
    fn value_and_limit_print_with_digits_that_differ() {
        // The audit's message: "needs 196 L/min, the valve passes 196 L/min".
        let b = Breach::Flow {
            actuator: Actuator::T3,
            value: 196.04 / 60_000.0,
            limit: 195.98 / 60_000.0,
        };
        let m = b.describe();
        assert!(
            m.contains("needs 196.04 L/min") && m.contains("passes 195.98 L/min"),
            "{m}"
        );
        assert!(m.contains("0.03 % over the limit"), "{m}");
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
