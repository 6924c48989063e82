//! Drive limits: a vibration test's drive (six DOF accelerations at the loop rate) turned
//! into the motion set-point through the drive integrator, exactly as the loop does
//! (`online::LiveSource`, the simulated rig), and checked by the profile pre-check
//! ([`shaketable_motion::precheck`]: workspace, stroke, crank angle, actuator rates, force,
//! valve flow) before it plays.
//!
//! Random and sine tests ([`LevelCheck`]) are checked at the top of their level schedule,
//! twice: before any motion, nominally (the table tracks its reference: drive = reference
//! acceleration at the control point), and once the FRF is identified, before the level
//! schedule starts, with the drive that FRF predicts (H⁻¹ R; for random a realisation of
//! H⁻¹ S H⁻ᴴ). Random: a realisation of the reference spectral density matrix by the random
//! controller's own synthesis ([`RandomControl`], its clip included), of the test's time at
//! its top level but at most [`RANDOM_REALISATION_MAX_S`], scaled up (never down) until each
//! DOF's largest peak reaches `clip_sigma` standard deviations when the file sets it,
//! otherwise the expected largest peak of a Gaussian drive over the test's time at that
//! level ([`gaussian_peak_factor`]). Sine: the sweep's drive from rest at the file's
//! amplitudes and phases ([`crate::sine`]). A breach refuses the test at the level step
//! ([`LevelRefusal`]) with every breach, its margin and the largest permissible level.
//!
//! Not real-time safe: it runs before a drive is played, never in the control cycle.

use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::Dynamics;
use shaketable_kinematics::Vector6;
use shaketable_motion::cycle::Reference;
use shaketable_motion::io::Setpoint;
use shaketable_motion::precheck::{precheck_reference, Peaks, Rejection};

use crate::error::LevelRefusal;
use crate::frf::Frf;
use crate::levels::Schedule;
use crate::random::{RandomConfig, RandomControl};
use crate::rig::DRIVE_CORNER_HZ;
use crate::sine::SineConfig;
use crate::spectral::{CMatrix6, C};
use crate::{VibError, DOF_NAMES};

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
        let name = if what.is_empty() {
            self.file.clone()
        } else {
            format!("{} ({what})", self.file)
        };
        self.check_every(drive, fs, 1.0 / fs, &name)
    }

    /// [`DriveLimits::check`] every `step` s of the drive, the message naming `name`.
    fn check_every(
        &self,
        drive: &[[f64; 6]],
        fs: f64,
        step: f64,
        name: &str,
    ) -> Result<Peaks, Rejection> {
        let home = self.dynamics.table().home().to_vector();
        let sp = DriveSetpoints::new(drive, fs, home);
        precheck_reference(
            &sp,
            &self.dynamics,
            &self.hydraulics,
            name,
            step,
            &mut |_, _| {},
        )
    }
}

/// Longest realisation of a random test's reference the pre-check synthesises, s (at most
/// the test's time at its top level): 60 s is 10⁴ periods at 3 Hz and 1.5·10⁵ zero
/// crossings of a 3–40 Hz drive, and 6·10⁴ samples through the pre-check at 1 kHz.
pub const RANDOM_REALISATION_MAX_S: f64 = 60.0;

/// Seconds of a sine sweep (after the hold at f_start) checked sample by sample through the
/// drive integrator, as the loop plays them: five of the integrator's time constants
/// (1/(ζ ω_c) = 0.9 s at its 0.25 Hz corner), so the start transient has died out where
/// the steady state takes over.
pub const SINE_TIME_DOMAIN_SWEEP_S: f64 = 5.0;

/// Frequencies per octave at which the rest of a sweep is checked in steady state: 0.72 %
/// apart, so a lightly damped feature of the identified FRF (2 % damping: ±2 % half-power
/// band) is read within 1.6 % of its peak.
pub const SINE_STEPS_PER_OCTAVE: f64 = 96.0;

/// Phases per cycle of each steady-state frequency: the peak of a sinusoid read within
/// 1 − cos(π/32) = 0.48 % (finer than the loop's own 20 samples per cycle at 50 Hz and 1 kHz).
pub const SINE_SAMPLES_PER_CYCLE: usize = 32;

/// The Euler–Mascheroni constant γ of [`gaussian_peak_factor`].
const EULER_GAMMA: f64 = 0.577_215_664_901_532_9;

/// The expected largest |x|/σ of a stationary zero-mean Gaussian process over `t` s whose
/// mean up-crossing rate of zero is `nu0` Hz (Davenport 1964):
/// √(2 ln ν₀t) + γ/√(2 ln ν₀t), with ν₀t taken as at least e (the formula's range).
pub fn gaussian_peak_factor(nu0: f64, t: f64) -> f64 {
    let x = (nu0 * t).max(core::f64::consts::E);
    let r = (2.0 * x.ln()).sqrt();
    r + EULER_GAMMA / r
}

/// Where a random or sine test's top level is written, for the messages.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelSite {
    /// The test file.
    pub file: String,
    /// 1-based line of `steps =` in `[levels]` (`None`: not written).
    pub line: Option<usize>,
    /// Index of the first step at the top level.
    pub index: usize,
    /// The top level, dB.
    pub db: f64,
    /// That step's time, s.
    pub duration: f64,
}

impl LevelSite {
    /// The first step at the highest level of `schedule`, in `file` at `line`; `None`
    /// without a step.
    pub fn top(file: &str, line: Option<usize>, schedule: &Schedule) -> Option<LevelSite> {
        let mut top: Option<(usize, f64, f64)> = None;
        for (i, s) in schedule.steps.iter().enumerate() {
            if top.is_none_or(|(_, db, _)| s.db > db) {
                top = Some((i, s.db, s.duration));
            }
        }
        top.map(|(index, db, duration)| LevelSite {
            file: file.to_string(),
            line,
            index,
            db,
            duration,
        })
    }
}

/// A random or sine test's drive pre-check: the table, and where the top level is written.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelCheck {
    /// The table, its payload and hydraulics.
    pub limits: DriveLimits,
    /// The top level step.
    pub site: LevelSite,
}

/// What a passing level check found.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelPass {
    /// The drive checked, in words.
    pub what: String,
    /// 1 − the largest value / limit of a rate, force or flow over the actuators and the drive.
    pub margin: f64,
    /// The peaks.
    pub peaks: Peaks,
}

impl core::fmt::Display for LevelPass {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "{}: margin {:.2} % to the nearest actuator rate, force or valve-flow limit",
            self.what,
            100.0 * self.margin
        )
    }
}

/// A realisation of `cfg`'s reference through `frf`'s inverse (`None`: a table that tracks
/// its reference, H = I) at level gain `gain`, `n` samples: the random controller's own
/// open-loop synthesis.
fn random_realisation(
    cfg: &RandomConfig,
    frf: Option<&Frf>,
    fs: f64,
    n: usize,
    gain: f64,
) -> Result<Vec<[f64; 6]>, VibError> {
    let identity;
    let frf = match frf {
        Some(f) => f,
        None => {
            identity = Frf::constant(fs, cfg.frame, cfg.band, CMatrix6::identity());
            &identity
        }
    };
    let mut rc = RandomControl::new(cfg.clone(), frf, fs)?;
    Ok(rc.open_loop_drive(n, gain))
}

/// Per DOF: (RMS, largest |x − mean|, mean up-crossings of the mean per second).
fn statistics(x: &[[f64; 6]], fs: f64) -> [(f64, f64, f64); 6] {
    let n = x.len().max(1) as f64;
    core::array::from_fn(|d| {
        let mean = x.iter().map(|v| v[d]).sum::<f64>() / n;
        let ms = x.iter().map(|v| (v[d] - mean).powi(2)).sum::<f64>() / n;
        let peak = x.iter().map(|v| (v[d] - mean).abs()).fold(0.0, f64::max);
        let ups = x
            .windows(2)
            .filter(|w| w[0][d] - mean < 0.0 && w[1][d] - mean >= 0.0)
            .count();
        (ms.sqrt(), peak, ups as f64 * fs / n)
    })
}

/// The DOF whose `measure` (RMS or peak) of `predicted` is the largest multiple of the
/// nominal drive's, and that multiple.
fn cause(predicted: &[f64; 6], nominal: &[f64; 6]) -> Option<(usize, f64)> {
    let mut best: Option<(usize, f64)> = None;
    for d in 0..6 {
        if nominal[d] > 0.0 {
            let k = predicted[d] / nominal[d];
            if best.is_none_or(|(_, b)| k > b) {
                best = Some((d, k));
            }
        }
    }
    best
}

impl LevelCheck {
    /// `cfg`'s drive at its top level: nominal without `frf`, else predicted from it.
    pub fn random(
        &self,
        cfg: &RandomConfig,
        frf: Option<&Frf>,
        fs: f64,
    ) -> Result<LevelPass, VibError> {
        let db = self.site.db;
        let gain = 10f64.powf(db / 20.0);
        let at_top: f64 = cfg
            .schedule
            .steps
            .iter()
            .filter(|s| s.db == db)
            .map(|s| s.duration)
            .sum();
        let seconds = at_top.min(RANDOM_REALISATION_MAX_S);
        let n = ((seconds * fs).ceil() as usize).max(cfg.frame);
        let nominal = random_realisation(cfg, None, fs, n, gain)?;
        let (drive, cause) = match frf {
            None => (nominal, None),
            Some(h) => {
                let d = random_realisation(cfg, Some(h), fs, n, gain)?;
                let (sp, sn) = (statistics(&d, fs), statistics(&nominal, fs));
                (d, cause(&sp.map(|s| s.0), &sn.map(|s| s.0)))
            }
        };
        // Scaled up until every driven DOF's largest peak reaches the stated sigma.
        let st = statistics(&drive, fs);
        let smax = st.iter().map(|s| s.0).fold(0.0, f64::max);
        let (mut kappa, mut klo, mut khi) = (1.0f64, f64::INFINITY, 0.0f64);
        for (sigma, peak, nu0) in st {
            if sigma > 1e-9 * smax && peak > 0.0 {
                let k = cfg
                    .shaping
                    .clip_sigma
                    .unwrap_or_else(|| gaussian_peak_factor(nu0, at_top));
                kappa = kappa.max(k * sigma / peak);
                (klo, khi) = (klo.min(k), khi.max(k));
            }
        }
        let drive: Vec<[f64; 6]> = drive.iter().map(|v| v.map(|x| x * kappa)).collect();
        let rule = match cfg.shaping.clip_sigma {
            Some(_) => "random.clip_sigma".to_string(),
            None => format!(
                "the expected largest peak of a Gaussian drive over the {at_top:.1} s at this level"
            ),
        };
        let sigma = if khi - klo < 5e-3 {
            format!("{khi:.2}σ")
        } else {
            format!("{klo:.2}–{khi:.2}σ")
        };
        let basis = match frf {
            None => format!(
                "the random drive at {db:.3} dB, nominal (a table that tracks its reference: drive = reference)"
            ),
            Some(_) => format!(
                "the random drive the identified FRF predicts at {db:.3} dB (H⁻¹ S H⁻ᴴ), before the level schedule"
            ),
        };
        let what = format!(
            "{basis}: a {:.1} s realisation of the reference SDM (seed {}) × {kappa:.3}, each DOF's largest peak at {sigma} ({rule})",
            n as f64 / fs,
            cfg.seed
        );
        self.finish(&drive, fs, what, "random", frf.is_some(), cause)
    }

    /// `cfg`'s sweep at its top level: nominal without `frf`, else predicted from it with
    /// the rig's `latency` (samples). The start from rest (ramp, the hold at f_start and the
    /// first [`SINE_TIME_DOMAIN_SWEEP_S`] of sweep) goes through the drive integrator sample
    /// by sample as the loop plays it; the rest of the sweep as its steady state at
    /// [`SINE_STEPS_PER_OCTAVE`] frequencies per octave, [`SINE_SAMPLES_PER_CYCLE`] phases
    /// each (the integrator's response to the drive phasor): its cost is the octaves swept,
    /// not the sweep's duration. Breach times are the sweep's own.
    pub fn sine(
        &self,
        cfg: &SineConfig,
        frf: Option<&Frf>,
        fs: f64,
        latency: usize,
    ) -> Result<LevelPass, VibError> {
        use core::f64::consts::PI;
        let db = self.site.db;
        let gain = 10f64.powf(db / 20.0);
        // The shortest hold at f_start before the sweep: convergence held for
        // `converge_time_constants` tracking-filter time constants.
        let bw = (cfg.tracking_bandwidth * cfg.f_start).max(0.5);
        let dwell = cfg.converge_time_constants / (2.0 * PI * bw);
        let (lo, hi) = (cfg.f_start.min(cfg.f_end), cfg.f_start.max(cfg.f_end));
        let identity = Frf::constant(fs, 4096, (lo, hi), CMatrix6::identity());
        let h = frf.unwrap_or(&identity);
        let lat = if frf.is_some() { latency } else { 0 };
        let sweep_t0 = cfg.schedule.ramp_s.max(1.0 / fs) + dwell;
        let td_s = sweep_t0 + SINE_TIME_DOMAIN_SWEEP_S;
        let drive = crate::sine::open_loop_drive(cfg, h, fs, lat, gain, dwell, td_s)?;
        let home = self.limits.dynamics.table().home().to_vector();
        let mut sp = DriveSetpoints::new(&drive, fs, home);
        let mut times: Vec<f64> = (0..sp.setpoints.len()).map(|i| i as f64 / fs).collect();
        // The rest of the sweep, in steady state.
        let rate = cfg.octaves_per_minute / 60.0;
        let dir = if cfg.f_end >= cfg.f_start { 1.0 } else { -1.0 };
        let f_td = (cfg.f_start * 2f64.powf(dir * rate * SINE_TIME_DOMAIN_SWEEP_S)).clamp(lo, hi);
        let octaves = (cfg.f_end.clamp(lo, hi) / f_td).log2();
        let steps = (octaves.abs() * SINE_STEPS_PER_OCTAVE).ceil() as usize;
        let freqs: Vec<f64> = (0..=steps)
            .map(|i| f_td * 2f64.powf(octaves * i as f64 / steps.max(1) as f64))
            .collect();
        let x = crate::sine::open_loop_phasors(cfg, h, fs, lat, &freqs)?;
        let wc = 2.0 * PI * DRIVE_CORNER_HZ;
        if steps > 0 {
            for (f, xf) in freqs.iter().zip(&x) {
                let w = 2.0 * PI * f;
                let g = C::new(wc * wc - w * w, core::f64::consts::SQRT_2 * wc * w).inv();
                let t_f = sweep_t0 + (f / cfg.f_start).log2().abs() / rate;
                for m in 0..SINE_SAMPLES_PER_CYCLE {
                    let th = 2.0 * PI * m as f64 / SINE_SAMPLES_PER_CYCLE as f64;
                    let e = C::from_polar(gain, th) * g;
                    let d: [f64; 6] = core::array::from_fn(|k| (xf[k] * e).re);
                    let v: [f64; 6] = core::array::from_fn(|k| (xf[k] * e * C::new(0.0, w)).re);
                    sp.setpoints.push(Setpoint {
                        pose: home + Vector6::from(d),
                        rates: Vector6::from(v),
                        accel: Vector6::from(d) * (-w * w),
                    });
                    times.push(t_f + m as f64 / (SINE_SAMPLES_PER_CYCLE as f64 * f));
                }
            }
        }
        let cause = match frf {
            None => None,
            Some(_) => {
                let nominal = crate::sine::open_loop_phasors(cfg, &identity, fs, 0, &freqs)?;
                let peak = |v: &[crate::spectral::CVector6]| -> [f64; 6] {
                    core::array::from_fn(|d| v.iter().map(|p| p[d].norm()).fold(0.0, f64::max))
                };
                cause(&peak(&x), &peak(&nominal))
            }
        };
        let basis = match frf {
            None => format!(
                "the sine drive at {db:.3} dB, nominal (a table that tracks its reference: drive = reference)"
            ),
            Some(_) => format!(
                "the sine drive the identified FRF predicts at {db:.3} dB (H⁻¹ R), before the level schedule"
            ),
        };
        let phases: Vec<String> = (0..6)
            .filter(|d| cfg.amplitude[*d].is_some())
            .map(|d| format!("{} {}°", DOF_NAMES[d], cfg.phase_deg[d]))
            .collect();
        let what = format!(
            "{basis}: from rest, {:.2} s ramp and {dwell:.2} s at {} Hz, then the sweep to {} Hz ({:.1} s; its first {SINE_TIME_DOMAIN_SWEEP_S:.0} s sample by sample, then its steady state at {} frequencies), phases {}",
            cfg.schedule.ramp_s,
            cfg.f_start,
            cfg.f_end,
            cfg.sweep_duration(),
            if steps > 0 { steps + 1 } else { 0 },
            phases.join(", ")
        );
        let r = self.finish_setpoints(&sp, fs, what, "sine", frf.is_some(), cause);
        // Breach times of the steady-state part are the sweep's own.
        let at = |t: f64| {
            times
                .get((t * fs).round().max(0.0) as usize)
                .copied()
                .unwrap_or(t)
        };
        r.map_err(|e| match e {
            VibError::DriveBeyondTable(mut b) => {
                b.rejection.time = at(b.rejection.time);
                for g in b.rejection.detail.groups.iter_mut() {
                    g.first_time = at(g.first_time);
                    g.worst_time = at(g.worst_time);
                }
                VibError::DriveBeyondTable(b)
            }
            other => other,
        })
    }

    /// The pre-check of `drive` (every sample, at `fs`), and the refusal at the level step.
    fn finish(
        &self,
        drive: &[[f64; 6]],
        fs: f64,
        what: String,
        test: &'static str,
        identified: bool,
        cause: Option<(usize, f64)>,
    ) -> Result<LevelPass, VibError> {
        let home = self.limits.dynamics.table().home().to_vector();
        let sp = DriveSetpoints::new(drive, fs, home);
        self.finish_setpoints(&sp, fs, what, test, identified, cause)
    }

    /// The pre-check of set-points `sp` (every one, at `fs`), and the refusal at the level
    /// step.
    fn finish_setpoints(
        &self,
        sp: &DriveSetpoints,
        fs: f64,
        what: String,
        test: &'static str,
        identified: bool,
        cause: Option<(usize, f64)>,
    ) -> Result<LevelPass, VibError> {
        let l = &self.limits;
        match precheck_reference(
            sp,
            &l.dynamics,
            &l.hydraulics,
            &what,
            1.0 / fs,
            &mut |_, _| {},
        ) {
            Ok(peaks) => Ok(LevelPass {
                margin: peaks.margin(&self.limits.dynamics),
                what,
                peaks,
            }),
            Err(rejection) => {
                let s = &self.site;
                let steps_value = format!("[{}, {}]", s.db, s.duration);
                Err(VibError::DriveBeyondTable(Box::new(LevelRefusal {
                    file: s.file.clone(),
                    line: s.line,
                    field: format!("levels.steps[{}]", s.index),
                    value: steps_value,
                    top_db: s.db,
                    test,
                    identified,
                    cause: if identified { cause } else { None },
                    rejection,
                })))
            }
        }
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

    const FS: f64 = 1000.0;

    const RANDOM: &str = "schema_version = 1\ntype = \"random\"\n[identification]\nframe = 1024\nband = [1.5, 80.0]\ntranslation_psd_g2 = 1.25e-4\nrotation_psd = 3.1e-3\n[levels]\nsteps = [[-30.0, 2.0], [0.0, 10.0]]\n[random]\nframe = 1024\nband = [5.0, 40.0]\n[[random.reference]]\ndof = \"x\"\npsd = [[5.0, PSD], [40.0, PSD]]\n[[random.reference]]\ndof = \"z\"\npsd = [[5.0, PSD], [40.0, PSD]]\n";

    const SINE: &str = "schema_version = 1\ntype = \"sine\"\n[identification]\nframe = 1024\nband = [1.0, 80.0]\ntranslation_psd_g2 = 1.25e-4\nrotation_psd = 3.1e-3\n[levels]\nsteps = [[-30.0, 1.0], [0.0, 1.0]]\n[sine]\nf_start = 2.0\nf_end = 20.0\noctaves_per_minute = 4.0\n[[sine.reference]]\ndof = \"x\"\namplitude_g = AMP\n[[sine.reference]]\ndof = \"z\"\namplitude_g = AMP\nphase_deg = 90.0\n";

    /// The test in `text` and its level check on the reference table.
    fn parsed(text: &str) -> (crate::spec::TestSpec, LevelCheck) {
        let spec = crate::spec::parse(text, "t.toml", std::path::Path::new("."), FS)
            .unwrap_or_else(|e| panic!("{e}"));
        let check = check_for(text, &spec);
        (spec, check)
    }

    fn check_for(text: &str, spec: &crate::spec::TestSpec) -> LevelCheck {
        let schedule = match &spec.kind {
            crate::spec::TestKind::Random(c) => &c.schedule,
            crate::spec::TestKind::Sine(c) => &c.schedule,
            crate::spec::TestKind::Replication { .. } => panic!("replication"),
        };
        let line = crate::spec::field_line(text, "levels", "steps");
        LevelCheck {
            limits: limits(),
            site: LevelSite::top("t.toml", line, schedule).unwrap_or_else(|| panic!("steps")),
        }
    }

    /// Runs the check of `spec` with its top level at `db` (nominal, or on `frf`).
    fn at_level(
        text: &str,
        spec: &crate::spec::TestSpec,
        db: f64,
        frf: Option<&Frf>,
    ) -> Result<LevelPass, VibError> {
        let mut spec = spec.clone();
        match &mut spec.kind {
            crate::spec::TestKind::Random(c) => {
                if let Some(s) = c.schedule.steps.last_mut() {
                    s.db = db;
                }
            }
            crate::spec::TestKind::Sine(c) => {
                if let Some(s) = c.schedule.steps.last_mut() {
                    s.db = db;
                }
            }
            crate::spec::TestKind::Replication { .. } => {}
        }
        let check = check_for(text, &spec);
        match &spec.kind {
            crate::spec::TestKind::Random(c) => check.random(c, frf, FS),
            crate::spec::TestKind::Sine(c) => check.sine(c, frf, FS, 0),
            crate::spec::TestKind::Replication { .. } => panic!("replication"),
        }
    }

    fn refusal(r: Result<LevelPass, VibError>) -> LevelRefusal {
        match r {
            Err(VibError::DriveBeyondTable(r)) => *r,
            Ok(p) => panic!("passed: {p}"),
            Err(e) => panic!("{e}"),
        }
    }

    /// A refusal at the level step with margin and largest level; that level passes,
    /// 0.1 % more amplitude does not.
    fn refused_with_the_largest_level_that_passes(text: &str, test: &str) {
        let (spec, check) = parsed(text);
        let r = match &spec.kind {
            crate::spec::TestKind::Random(c) => check.random(c, None, FS),
            crate::spec::TestKind::Sine(c) => check.sine(c, None, FS, 0),
            crate::spec::TestKind::Replication { .. } => panic!("replication"),
        };
        let r = refusal(r);
        let msg = r.to_string();
        println!("{msg}");
        let line = text
            .lines()
            .position(|l| l.starts_with("steps = "))
            .map_or(0, |l| l + 1);
        assert!(
            msg.starts_with(&format!(
                "t.toml:{line}: levels.steps[1] = [0, {}]: the {test} drive at 0.000 dB, nominal",
                if test == "random" { 10 } else { 1 }
            )),
            "{msg}"
        );
        assert!(msg.contains("% over the limit"), "{msg}");
        let level = r.largest_level_db().unwrap_or_else(|| panic!("{msg}"));
        assert!(
            msg.contains(&format!("largest permissible level: {level:.3} dB")),
            "{msg}"
        );
        assert!(level < 0.0 && level > -40.0, "{level}");
        let ok = at_level(text, &spec, level, None);
        assert!(
            ok.is_ok(),
            "{level} dB: {}",
            ok.err().map(|e| e.to_string()).unwrap_or_default()
        );
        let more = level + 20.0 * 1.001f64.log10();
        assert!(
            at_level(text, &spec, more, None).is_err(),
            "{more} dB passed"
        );
    }

    #[test]
    fn a_random_level_beyond_the_table_is_refused_at_its_step_with_the_largest_level_that_passes() {
        refused_with_the_largest_level_that_passes(&RANDOM.replace("PSD", "0.05"), "random");
    }

    #[test]
    fn a_sine_level_beyond_the_table_is_refused_at_its_step_with_the_largest_level_that_passes() {
        refused_with_the_largest_level_that_passes(&SINE.replace("AMP", "3.0"), "sine");
    }

    #[test]
    fn a_drive_the_identified_frf_raises_beyond_the_table_is_refused_naming_the_dof() {
        // z answers 0.3 of its drive: the drive the FRF predicts is 3.33× the nominal in z.
        let mut h = CMatrix6::identity();
        h[(2, 2)] = crate::spectral::C::new(0.3, 0.0);
        for (text, band) in [
            (RANDOM.replace("PSD", "0.002"), (1.5, 80.0)),
            (SINE.replace("AMP", "0.5"), (1.0, 80.0)),
        ] {
            let (spec, _) = parsed(&text);
            let nominal = at_level(&text, &spec, 0.0, None);
            assert!(nominal.is_ok(), "{:?}", nominal.err());
            println!("{}", nominal.map(|p| p.to_string()).unwrap_or_default());
            let frf = Frf::constant(FS, 1024, band, h);
            let r = refusal(at_level(&text, &spec, 0.0, Some(&frf)));
            let msg = r.to_string();
            println!("{msg}");
            assert!(
                msg.contains("the identified FRF predicts at 0.000 dB"),
                "{msg}"
            );
            assert_eq!(r.cause.map(|c| c.0), Some(2), "{msg}");
            let k = r.cause.map_or(0.0, |c| c.1);
            assert!((k - 1.0 / 0.3).abs() < 1e-6 * k, "{k}");
            assert!(msg.contains("asks most of z: its drive is 3.333×"), "{msg}");
        }
    }

    #[test]
    fn a_gaussian_realisation_peaks_near_its_expected_largest_peak() {
        // Without a clip, the 10 s realisation's own largest |x|/σ per DOF lies within 20 %
        // of Davenport's expected peak over 10 s (the spread of the largest peak of a
        // Gaussian process over ν₀T ≈ 270 crossings is about 8 % for one standard
        // deviation); with clip_sigma = 3 every DOF's peak is 3σ within 5 %.
        let text = RANDOM.replace("PSD", "0.002");
        for clip in [None, Some(3.0)] {
            let (spec, _) = parsed(&text);
            let crate::spec::TestKind::Random(mut c) = spec.kind else {
                panic!("random")
            };
            c.shaping.clip_sigma = clip;
            let x = random_realisation(&c, None, FS, 10_000, 1.0).unwrap_or_else(|e| panic!("{e}"));
            for d in [0, 2] {
                let (sigma, peak, nu0) = statistics(&x, FS)[d];
                let expected = clip.unwrap_or_else(|| gaussian_peak_factor(nu0, 10.0));
                let k = peak / sigma;
                let tol = if clip.is_some() { 0.05 } else { 0.2 };
                assert!(
                    (k / expected - 1.0).abs() < tol,
                    "{clip:?} {d}: {k} vs {expected}"
                );
            }
        }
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
