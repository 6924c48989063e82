//! Sine control: a logarithmic sweep (octaves per minute) with the acceleration amplitude of
//! every DOF controlled at the sweep frequency from the first moment of drive.
//!
//! The drive is x_d = Re(X_d e^{jφ}) with φ the sweep phase and X = H⁻¹(f) W: the identified
//! FRF's inverse at the current frequency (feed-forward that follows the table's response as
//! the frequency moves) times the corrected target W in response space. Tracking filters per
//! DOF demodulate the measured control accelerations, Y_d = LP(2 y_d e^{−jφ}) (two one-pole
//! stages at a bandwidth proportional to the frequency), and the level gain L goes through
//! the same filter (L_f), so Y/L_f is the response per unit level whatever the level does:
//! every update period W ← W + μ (R − Y/L_f) from two filter time constants after the first
//! level is reached,
//! through the low-level steps and the ramps between them (bumpless: W carries over). The
//! sweep starts on measured convergence at f_start at full level (every driven DOF within
//! `converge_db` for `converge_time_constants` filter time constants) and the test aborts,
//! naming the DOF and its error, when that does not happen within `converge_timeout_s`.
//! Abort limits are checked on |Y_d| against L_f |R_d| from the moment the loop acts.
//! Response-limit channels reduce R where the specimen would exceed its limit.
//!
//! [`HarmonicFit`] is the independent verification: a least-squares fit of the fundamental
//! and its harmonics over windows of whole periods, giving amplitude, phase, total harmonic
//! distortion and the IEC 60068-2-6 distortion ratio of every DOF.

use super::frf::Frf;
use super::levels::{LevelControl, LevelView, Phase, Schedule};
use super::rig::{Rig, RigFault, MAX_CHANNELS};
use super::spectral::{CVector6, C};
use super::{VibError, DOF_NAMES};
use core::f64::consts::PI;
use shaketable_kinematics::nalgebra::{SMatrix, SVector};
use shaketable_motion::profile::signal::PsdTable;

/// Largest integral gain of the amplitude loop, 1/s.
const MAX_LOOP_RATE: f64 = 2.0;

/// Half-width of the FRF smoothing the sweep reads H⁻¹ from, Hz (rounded to lines: ±2
/// lines at 2048-point frames and 1 kHz, where the worst amplitude error of the 2–50 Hz
/// sweep falls from 6.4 % unsmoothed to 2.5 %; ±2 Hz flattens the table's ~38 Hz modes
/// and the loop loses them).
const FRF_SMOOTHING_HZ: f64 = 1.0;

/// Tracking-filter time constants from the first level reached (the end of the ramp from
/// rest) before the loop acts and the abort limits apply: the filters' start-up transient
/// (both Y and L_f start from zero, but the table's own start transient is in Y only).
const START_TIME_CONSTANTS: f64 = 2.0;

/// Most harmonics a [`HarmonicFit`] resolves, the fundamental included.
pub const MAX_HARMONICS: usize = 8;
/// Basis size of a [`HarmonicFit`]: the mean and a cos/sin pair per harmonic.
const NB: usize = 2 * MAX_HARMONICS + 1;

/// Analysis limit of the fits as a fraction of the loop rate (400 Hz at 1 kHz): a window
/// resolves harmonics 2..N with N = min([`MAX_HARMONICS`], ⌊limit / highest frequency⌋).
pub const ANALYSIS_FRACTION: f64 = 0.4;

/// A fit window spans whole periods of the sweep, at least this many …
pub const FIT_MIN_PERIODS: f64 = 2.0;
/// … and at least this long, s (2 periods = 1 s at 2 Hz, 25 periods at 50 Hz).
pub const FIT_MIN_S: f64 = 0.5;

/// A response-limit channel of a sine test.
#[derive(Clone, Debug, PartialEq)]
pub struct SineLimit {
    /// Channel index on the rig.
    pub channel: usize,
    /// Name for reports.
    pub(crate) name: String,
    /// DOF whose amplitude is reduced.
    pub(crate) dof: usize,
    /// Largest amplitude vs frequency (log-log breakpoints), m/s².
    pub(crate) limit: PsdTable,
}

/// A sine sweep test.
#[derive(Clone, Debug, PartialEq)]
pub struct SineConfig {
    /// Start frequency, Hz.
    pub f_start: f64,
    /// End frequency, Hz.
    pub f_end: f64,
    /// Sweep rate, octaves per minute.
    pub octaves_per_minute: f64,
    /// Acceleration amplitude vs frequency per DOF (log-log breakpoints), m/s² or rad/s²;
    /// `None`: controlled to zero.
    pub amplitude: [Option<PsdTable>; 6],
    /// Phase of each DOF, degrees.
    pub phase_deg: [f64; 6],
    /// Amplitude warning band, ±dB.
    pub warning_db: f64,
    /// Amplitude abort band, ±dB.
    pub abort_db: f64,
    /// Time beyond the abort band before aborting, s.
    pub abort_after_s: f64,
    /// Tracking-filter bandwidth as a fraction of the frequency (with a 0.5 Hz floor).
    pub tracking_bandwidth: f64,
    /// Correction loop gain as a fraction of the tracking filter's bandwidth (0, 1]: the
    /// integral loop W ← W + μ(R − Y/L_f) runs at μ = compression · 2π·bw·update_s, slow
    /// enough for the filter's lag.
    pub compression: f64,
    /// Update period, s.
    pub update_s: f64,
    /// Convergence band at f_start at full level before the sweep starts, ±dB.
    pub converge_db: f64,
    /// How long every driven DOF must stay within `converge_db` before the sweep starts, in
    /// tracking-filter time constants (1/(2π·bw) at f_start).
    pub converge_time_constants: f64,
    /// Longest time on the last (full-level) step, its ramp included, before the sweep must
    /// have started, s; then the test aborts naming the DOF furthest from its reference.
    pub converge_timeout_s: f64,
    /// Response-limit channels.
    pub limits: Vec<SineLimit>,
    /// Level steps: every step but the last dwells at `f_start`; the last one holds
    /// `f_start` until the amplitude has converged, then sweeps to `f_end` (its duration is
    /// ignored).
    pub schedule: Schedule,
}

impl SineConfig {
    /// Duration of the sweep, s.
    pub fn sweep_duration(&self) -> f64 {
        60.0 * (self.f_end / self.f_start).log2().abs() / self.octaves_per_minute
    }
}

/// One update's figures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SinePoint {
    /// Time, s.
    pub time: f64,
    /// Frequency, Hz.
    pub frequency: f64,
    /// Level, dB (NaN when not running).
    pub level_db: f64,
    /// Reference amplitude at this level per DOF (after notching).
    pub reference: [f64; 6],
    /// Tracked control amplitude per DOF.
    pub control: [f64; 6],
    /// Drive amplitude per DOF.
    pub drive: [f64; 6],
    /// Tracked control against the reference through the same filter (L_f |R_d|), dB: what
    /// the abort limits and the convergence criterion read (0 for DOFs without reference).
    pub error_db: [f64; 6],
    /// Tracked limit-channel amplitudes.
    channels: [f64; MAX_CHANNELS],
    /// True when the loop acted and the abort limits were checked (from
    /// `START_TIME_CONSTANTS` filter time constants after the first level is reached).
    pub checked: bool,
}

/// An independent measurement over one window of whole periods: a least-squares fit of the
/// fundamental and its harmonics ([`HarmonicFit`]) to the control accelerations, not the
/// tracking filter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SineFit {
    /// Time at the window's first sample, s.
    pub t_start: f64,
    /// Window length, s.
    pub duration: f64,
    /// Periods of the sweep in the window.
    pub periods: f64,
    /// Frequency at the window's first and last sample, Hz.
    pub f_low: f64,
    /// See `f_low`.
    pub f_high: f64,
    /// Mean frequency of the window, Hz.
    pub frequency: f64,
    /// Harmonics resolved (the fundamental included).
    pub harmonics: usize,
    /// Fitted fundamental amplitude per DOF.
    pub amplitude: [f64; 6],
    /// Fundamental phase per DOF against the sweep phase, degrees.
    pub phase_deg: [f64; 6],
    /// Total harmonic distortion per DOF (harmonics 2..`harmonics` over the fundamental).
    pub thd: [f64; 6],
    /// IEC 60068-2-6 distortion ratio per DOF: √(a_tot² − a₁²) / a₁ with a_tot the RMS of
    /// everything up to Nyquist (mean removed) and a₁ the fundamental's RMS.
    pub distortion: [f64; 6],
    /// Reference amplitude per DOF (mean over the window, after notching).
    pub reference: [f64; 6],
    /// True when every sample of the window is at the full level, steady (the dwell at
    /// f_start before the sweep included).
    pub full_level: bool,
    /// True when the window lies in the sweep (false: a dwell at f_start).
    pub sweeping: bool,
}

/// Why a sine test ended early. Not `Copy`, so that a cause with more to say can join it.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum SineAbort {
    /// The tracked amplitude of `dof` stayed beyond the abort band for `abort_after_s`.
    Amplitude {
        /// DOF, 0–5 (x, y, z, roll, pitch, yaw).
        dof: usize,
        /// Control amplitude against the reference, dB.
        db: f64,
        /// Sweep frequency, Hz.
        frequency: f64,
    },
    /// The amplitude loop did not converge at f_start within the time-out: the sweep never
    /// started. `dof` is the DOF furthest from its reference.
    NotConverged {
        /// DOF, 0–5.
        dof: usize,
        /// Its control amplitude against the reference, dB.
        db: f64,
        /// The convergence band, ±dB.
        band_db: f64,
        /// Time on the full-level step, s.
        after_s: f64,
        /// f_start, Hz.
        frequency: f64,
    },
    /// The operator aborted the test.
    Operator,
    /// The rig failed.
    Rig(RigFault),
}

impl SineAbort {
    /// The DOF to blame, when one is.
    pub(crate) fn dof(&self) -> Option<usize> {
        match self {
            SineAbort::Amplitude { dof, .. } | SineAbort::NotConverged { dof, .. } => Some(*dof),
            SineAbort::Operator | SineAbort::Rig(_) => None,
        }
    }
}

impl core::fmt::Display for SineAbort {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SineAbort::Amplitude { dof, db, frequency } => write!(
                f,
                "{}: amplitude {db:+.2} dB from the reference at {frequency:.2} Hz",
                DOF_NAMES.get(*dof).copied().unwrap_or("?")
            ),
            SineAbort::NotConverged {
                dof,
                db,
                band_db,
                after_s,
                frequency,
            } => write!(
                f,
                "{}: amplitude {db:+.2} dB from the reference at {frequency:.2} Hz, not within \
                 ±{band_db} dB after {after_s:.1} s at full level; the sweep did not start",
                DOF_NAMES.get(*dof).copied().unwrap_or("?")
            ),
            SineAbort::Operator => f.write_str("aborted by the operator"),
            SineAbort::Rig(e) => write!(f, "rig fault: {e}"),
        }
    }
}

/// The result of a sine test.
#[derive(Clone, Debug)]
pub struct SineResult {
    /// Every update.
    pub points: Vec<SinePoint>,
    /// Independent fits, in time order, over the whole test.
    pub fits: Vec<SineFit>,
    /// When (s) and why it ended early.
    pub abort: Option<(f64, SineAbort)>,
    /// Time from the abort to zero drive, s.
    pub ramp_down_s: Option<f64>,
    /// Time run, s.
    pub duration: f64,
    /// When the gain first stood at the full level, s.
    pub full_level_at: Option<f64>,
    /// When the sweep started (on convergence), s.
    pub sweep_start: Option<f64>,
    /// The specified phase of each DOF, degrees.
    pub specified_phase_deg: [f64; 6],
    /// The DOFs with a reference amplitude.
    pub driven: [bool; 6],
}

impl SineResult {
    /// Largest |fitted / reference − 1| per DOF over the fits at full level (dwell at
    /// f_start and sweep).
    pub fn max_amplitude_error(&self) -> [f64; 6] {
        self.max_over(|f, d| {
            (f.reference[d] > 0.0).then(|| (f.amplitude[d] / f.reference[d] - 1.0).abs())
        })
    }

    /// Largest |fitted / reference − 1| per DOF over the full-level fits that begin within
    /// `within_s` of the full level (the start of the test at level).
    pub fn start_amplitude_error(&self, within_s: f64) -> [f64; 6] {
        let t0 = self.full_level_at.unwrap_or(f64::INFINITY);
        self.max_over(|f, d| {
            (f.t_start < t0 + within_s && f.reference[d] > 0.0)
                .then(|| (f.amplitude[d] / f.reference[d] - 1.0).abs())
        })
    }

    /// The DOF the relative phases are measured against: the first driven one.
    pub fn phase_reference_dof(&self) -> Option<usize> {
        self.driven.iter().position(|d| *d)
    }

    /// Phase of every driven DOF relative to the phase reference DOF, minus the specified
    /// relative phase, wrapped to (−180, 180] degrees (NaN for DOFs without reference).
    pub fn phase_error_deg(&self, fit: &SineFit) -> [f64; 6] {
        let Some(r) = self.phase_reference_dof() else {
            return [f64::NAN; 6];
        };
        core::array::from_fn(|d| {
            if !self.driven[d] {
                return f64::NAN;
            }
            let measured = fit.phase_deg[d] - fit.phase_deg[r];
            let want = self.specified_phase_deg[d] - self.specified_phase_deg[r];
            wrap_deg(measured - want)
        })
    }

    /// Largest |relative phase error| per DOF over the full-level fits, degrees.
    pub fn max_phase_error_deg(&self) -> [f64; 6] {
        self.max_over(|f, d| {
            let e = self.phase_error_deg(f)[d];
            e.is_finite().then(|| e.abs())
        })
    }

    /// Largest THD per driven DOF over the full-level fits.
    pub fn max_thd(&self) -> [f64; 6] {
        self.max_over(|f, d| self.driven[d].then_some(f.thd[d]))
    }

    /// Largest IEC 60068-2-6 distortion ratio per driven DOF over the full-level fits.
    pub fn max_distortion(&self) -> [f64; 6] {
        self.max_over(|f, d| self.driven[d].then_some(f.distortion[d]))
    }

    fn max_over(&self, v: impl Fn(&SineFit, usize) -> Option<f64>) -> [f64; 6] {
        let mut m = [0.0f64; 6];
        for f in self.fits.iter().filter(|f| f.full_level) {
            for (d, md) in m.iter_mut().enumerate() {
                if let Some(x) = v(f, d) {
                    *md = md.max(x);
                }
            }
        }
        m
    }
}

fn wrap_deg(x: f64) -> f64 {
    let y = x.rem_euclid(360.0);
    if y > 180.0 {
        y - 360.0
    } else {
        y
    }
}

/// One DOF's fitted waveform: y ≈ c + Σₖ Re(Pₖ e^{jkφ}), k = 1..`count`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Harmonics {
    /// Phasor of harmonic k + 1 (index 0: the fundamental); zero beyond `count`.
    pub phasor: [C; MAX_HARMONICS],
    /// Harmonics resolved, the fundamental included.
    pub count: usize,
    /// RMS of the samples about their mean: everything up to Nyquist.
    pub rms: f64,
}

impl Harmonics {
    /// Amplitude of the fundamental.
    pub fn amplitude(&self) -> f64 {
        self.phasor[0].norm()
    }

    /// Phase of the fundamental against φ, degrees.
    pub fn phase_deg(&self) -> f64 {
        self.phasor[0].arg().to_degrees()
    }

    /// Total harmonic distortion: √(Σ_{k=2..count} |Pₖ|²) / |P₁| (NaN without a
    /// fundamental).
    pub fn thd(&self) -> f64 {
        let h: f64 = self
            .phasor
            .iter()
            .take(self.count)
            .skip(1)
            .map(|p| p.norm_sqr())
            .sum();
        h.sqrt() / self.amplitude()
    }

    /// The IEC 60068-2-6 distortion ratio √(a_tot² − a₁²) / a₁ (RMS values; a_tot of
    /// everything the samples hold, harmonics and noise up to Nyquist; NaN without a
    /// fundamental).
    pub fn distortion_ratio(&self) -> f64 {
        let a1 = self.amplitude() / 2f64.sqrt();
        (self.rms * self.rms - a1 * a1).max(0.0).sqrt() / a1
    }
}

/// Least-squares fit of the mean, the fundamental and its harmonics,
/// y ≈ c + Σₖ (aₖ cos kφ + bₖ sin kφ), to six signals at once: the normal equations Σ bbᵀ
/// (the same for every signal) and Σ y·b per signal, accumulated sample by sample.
/// Allocation-free (fixed-size matrices on the stack).
#[derive(Clone, Debug)]
pub struct HarmonicFit {
    normal: SMatrix<f64, NB, NB>,
    rhs: [SVector<f64, NB>; 6],
    sum: [f64; 6],
    sum_sq: [f64; 6],
    n: usize,
}

impl Default for HarmonicFit {
    fn default() -> Self {
        Self::new()
    }
}

impl HarmonicFit {
    /// Empty.
    pub fn new() -> Self {
        Self {
            normal: SMatrix::zeros(),
            rhs: [SVector::zeros(); 6],
            sum: [0.0; 6],
            sum_sq: [0.0; 6],
            n: 0,
        }
    }

    /// Samples added.
    pub fn samples(&self) -> usize {
        self.n
    }

    /// Adds one sample of the six signals at fundamental phase `phi`, rad. Real-time safe:
    /// no allocation, no panic.
    pub fn add(&mut self, phi: f64, y: &[f64; 6]) {
        let b = basis(phi);
        self.normal += b * b.transpose();
        for d in 0..6 {
            self.rhs[d] += b * y[d];
            self.sum[d] += y[d];
            self.sum_sq[d] += y[d] * y[d];
        }
        self.n += 1;
    }

    /// Solves with `harmonics` harmonics (clamped to 1..=[`MAX_HARMONICS`]). `None` without
    /// samples or when the window is too short for the basis (singular normal equations).
    pub fn solve(&self, harmonics: usize) -> Option<[Harmonics; 6]> {
        let h = harmonics.clamp(1, MAX_HARMONICS);
        let m = 2 * h + 1;
        if self.n < m {
            return None;
        }
        // The unused harmonics' rows and columns become identity with zero right-hand side,
        // so their coefficients solve to zero and the rest is the fit with `h` harmonics.
        let mut a = self.normal;
        for i in m..NB {
            for j in 0..NB {
                a[(i, j)] = 0.0;
                a[(j, i)] = 0.0;
            }
            a[(i, i)] = 1.0;
        }
        let chol = a.cholesky()?;
        let n = self.n as f64;
        let mut out = [Harmonics {
            phasor: [C::default(); MAX_HARMONICS],
            count: h,
            rms: 0.0,
        }; 6];
        for (d, o) in out.iter_mut().enumerate() {
            let mut r = self.rhs[d];
            for i in m..NB {
                r[i] = 0.0;
            }
            let p = chol.solve(&r);
            for k in 0..h {
                // a cos kφ + b sin kφ = Re((a − jb) e^{jkφ})
                o.phasor[k] = C::new(p[1 + 2 * k], -p[2 + 2 * k]);
            }
            let mean = self.sum[d] / n;
            o.rms = (self.sum_sq[d] / n - mean * mean).max(0.0).sqrt();
        }
        Some(out)
    }
}

/// [1, cos φ, sin φ, cos 2φ, sin 2φ, …] by the angle-addition recurrence.
fn basis(phi: f64) -> SVector<f64, NB> {
    let (s1, c1) = phi.sin_cos();
    let mut b = SVector::<f64, NB>::zeros();
    b[0] = 1.0;
    let (mut c, mut s) = (c1, s1);
    for k in 0..MAX_HARMONICS {
        b[1 + 2 * k] = c;
        b[2 + 2 * k] = s;
        (c, s) = (c * c1 - s * s1, s * c1 + c * s1);
    }
    b
}

/// The window being accumulated by [`run_sine`].
struct Window {
    fit: HarmonicFit,
    t_start: f64,
    f_low: f64,
    f_high: f64,
    f_sum: f64,
    r_sum: [f64; 6],
    cycles: f64,
    target: f64,
    full: bool,
    sweeping: bool,
}

impl Window {
    fn open(t: f64, f: f64, full: bool, sweeping: bool) -> Self {
        Self {
            fit: HarmonicFit::new(),
            t_start: t,
            f_low: f,
            f_high: f,
            f_sum: 0.0,
            r_sum: [0.0; 6],
            cycles: 0.0,
            target: FIT_MIN_PERIODS.max(FIT_MIN_S * f).ceil(),
            full,
            sweeping,
        }
    }

    /// The fit of a window of at least one period, else `None` (dropped).
    fn close(&self, fs: f64) -> Option<SineFit> {
        if self.cycles < 0.999 {
            return None;
        }
        let n = self.fit.samples() as f64;
        let f_top = self.f_low.max(self.f_high);
        let harmonics = ((ANALYSIS_FRACTION * fs / f_top).floor() as usize).clamp(1, MAX_HARMONICS);
        let h = self.fit.solve(harmonics)?;
        Some(SineFit {
            t_start: self.t_start,
            duration: n / fs,
            periods: self.cycles,
            f_low: self.f_low,
            f_high: self.f_high,
            frequency: self.f_sum / n,
            harmonics,
            amplitude: h.map(|x| x.amplitude()),
            phase_deg: h.map(|x| x.phase_deg()),
            thd: h.map(|x| x.thd()),
            distortion: h.map(|x| x.distortion_ratio()),
            reference: self.r_sum.map(|v| v / n),
            full_level: self.full,
            sweeping: self.sweeping,
        })
    }
}

/// Watches a sine test as it runs (the sine half of `sequence::Observer`): called after
/// each amplitude-loop update on the test controller's thread, never per control cycle.
/// The default does nothing; `()` watches nothing.
pub trait SineObserver {
    /// After each amplitude-loop update.
    fn sine(&mut self, _point: &SinePoint, _level: &LevelView) {}
}

impl SineObserver for () {}

/// Runs a sine test on `rig`. `hook(t, rig, level)` runs before every cycle.
pub fn run_sine<R: Rig>(
    rig: &mut R,
    frf: &Frf,
    cfg: &SineConfig,
    hook: &mut dyn FnMut(f64, &mut R, &mut LevelControl),
) -> Result<SineResult, VibError> {
    run_sine_observed(rig, frf, cfg, hook, &mut ())
}

/// [`run_sine`] telling `observer` of every amplitude-loop update (every `update_s`, with
/// the update's [`SinePoint`] and the level; never per cycle).
pub fn run_sine_observed<R: Rig>(
    rig: &mut R,
    frf: &Frf,
    cfg: &SineConfig,
    hook: &mut dyn FnMut(f64, &mut R, &mut LevelControl),
    observer: &mut dyn SineObserver,
) -> Result<SineResult, VibError> {
    let fs = rig.rate();
    let dt = 1.0 / fs;
    if (frf.fs - fs).abs() > 1e-9 * fs {
        return Err(VibError::FrfRate {
            measured: frf.fs,
            rate: fs,
        });
    }
    let (lo, hi) = (cfg.f_start.min(cfg.f_end), cfg.f_start.max(cfg.f_end));
    if !(lo > 0.0 && hi < 0.5 * fs && cfg.octaves_per_minute > 0.0) {
        return Err(VibError::Sweep {
            low: lo,
            high: hi,
            octaves_per_minute: cfg.octaves_per_minute,
            rate: fs,
        });
    }
    if lo < frf.band.0 || hi > frf.band.1 {
        return Err(VibError::OutsideFrfBand {
            field: "sine.f_start",
            band: (lo, hi),
            identified: frf.band,
            sweep: true,
        });
    }
    // The sweep reads H⁻¹ between lines as it goes: smooth the estimate's line-to-line noise
    // first, or the drive wanders with it faster than the amplitude loop corrects.
    let half = (FRF_SMOOTHING_HZ / frf.df()).round() as usize;
    let smoothed = frf.smoothed(half, rig.latency() as f64 / fs);
    let frf = &smoothed;
    let mut schedule = cfg.schedule.clone();
    let sweep_s = cfg.sweep_duration();
    if let Some(last) = schedule.steps.last_mut() {
        // The sweep ends the test when it reaches the end frequency.
        last.duration = f64::INFINITY;
    } else {
        return Err(VibError::NoLevelStep);
    }
    let dwell_s: f64 = schedule
        .steps
        .iter()
        .rev()
        .skip(1)
        .map(|s| s.duration)
        .sum();
    let mut level = LevelControl::new(schedule);
    let nch = rig.channels();
    let phases: [C; 6] =
        core::array::from_fn(|d| C::from_polar(1.0, cfg.phase_deg[d].to_radians()));
    let reference_at = |f: f64| -> CVector6 {
        CVector6::from_fn(|d, _| {
            let a = cfg
                .amplitude
                .get(d)
                .and_then(|t| t.as_ref())
                .map_or(0.0, |t| t.at(f));
            phases[d] * a
        })
    };
    let driven: [bool; 6] = core::array::from_fn(|d| reference_at(cfg.f_start)[d].norm() > 0.0);
    let mut w = reference_at(cfg.f_start);
    let mut notch = [1.0f64; 6];
    let mut y = [C::default(); 6];
    let mut y1 = [C::default(); 6];
    let mut ch = [C::default(); MAX_CHANNELS];
    let mut ch1 = [C::default(); MAX_CHANNELS];
    // The level gain through the tracking filter: Y / L_f is the response per unit level.
    let (mut gf1, mut gf) = (0.0f64, 0.0f64);
    let mut phi = 0.0f64;
    let mut t = 0.0f64;
    let mut f = cfg.f_start;
    let mut since_update = 0.0;
    let mut drive_for = 0.0f64;
    let mut at_full_for = 0.0f64;
    let mut within_for = 0.0f64;
    let mut beyond_for = [0.0f64; 6];
    let limit_t = dwell_s + sweep_s + cfg.converge_timeout_s + 60.0 + 20.0 * cfg.schedule.ramp_s;
    // Reserved up front so that the cycle's records do not grow the vectors in a nominal run.
    let mut points = Vec::with_capacity((limit_t / cfg.update_s).min(1e6) as usize + 8);
    let mut fits = Vec::with_capacity((limit_t / FIT_MIN_S).min(1e5) as usize + 16);
    let mut win = Window::open(0.0, f, false, false);
    let mut abort: Option<(f64, SineAbort)> = None;
    let mut full_level_at: Option<f64> = None;
    let mut sweep_start: Option<f64> = None;
    // The frequency `hinv` was evaluated at (NaN would never compare as moved).
    let mut last_f_for_inv = f;
    let mut hinv = frf
        .inverse_at(f)
        .map(|v| v.0)
        .ok_or(VibError::FrfNoLine { frequency: f })?;
    while !matches!(level.phase(), Phase::Done { .. }) && t < limit_t {
        hook(t, rig, &mut level);
        // An abort the hook asked for (the operator's) is the result's abort, too.
        if abort.is_none() && level.aborting() {
            abort = Some((t, SineAbort::Operator));
        }
        // The sweep runs once the amplitude has converged at f_start at the full level.
        let sweeping = level.at_last_step() && sweep_start.is_some();
        let gain = level.tick(dt);
        let mut reached_end = false;
        if sweeping {
            let r = cfg.octaves_per_minute / 60.0;
            let dir = if cfg.f_end >= cfg.f_start { 1.0 } else { -1.0 };
            f = (f * 2f64.powf(dir * r * dt)).clamp(lo, hi);
            if f == cfg.f_end.clamp(lo, hi) {
                level.finish();
                reached_end = true;
            }
        }
        if (f - last_f_for_inv).abs() > 1e-4 * f {
            if let Some((m, _)) = frf.inverse_at(f) {
                hinv = m;
            }
            last_f_for_inv = f;
        }
        let x = hinv * w;
        let e = C::from_polar(1.0, phi);
        let drive: [f64; 6] = core::array::from_fn(|d| gain * (x[d] * e).re);
        let resp = match rig.step(&drive) {
            Ok(r) => r,
            Err(er) => {
                abort.get_or_insert((t, SineAbort::Rig(er)));
                break;
            }
        };
        // Tracking filters (two one-pole stages), the level gain through the same filter.
        let bw = (cfg.tracking_bandwidth * f).max(0.5);
        let tau = 1.0 / (2.0 * PI * bw);
        let a = 1.0 - (-2.0 * PI * bw * dt).exp();
        let ec = e.conj();
        for d in 0..6 {
            let z = ec * (2.0 * resp.control[d]);
            y1[d] += (z - y1[d]) * a;
            y[d] += (y1[d] - y[d]) * a;
        }
        for c in 0..nch.min(MAX_CHANNELS) {
            let z = ec * (2.0 * resp.channels[c]);
            ch1[c] += (z - ch1[c]) * a;
            ch[c] += (ch1[c] - ch[c]) * a;
        }
        gf1 += (gain - gf1) * a;
        gf += (gf1 - gf) * a;
        // Counted from the first level reached (the ramp from rest is at no level).
        if gain > 0.0 && (drive_for > 0.0 || level.stable_for() > 0.0) {
            drive_for += dt;
        }
        let r_full = reference_at(f);
        let r_eff = CVector6::from_fn(|d, _| r_full[d] * notch[d]);
        // Independent fits over windows of whole periods; a window never straddles a change
        // of full level or the start of the sweep.
        let full = level.at_last_step() && level.stable_for() > 0.0;
        if full && full_level_at.is_none() {
            full_level_at = Some(t);
        }
        if (full, sweeping) != (win.full, win.sweeping) {
            if let Some(ft) = win.close(fs) {
                fits.push(ft);
            }
            win = Window::open(t, f, full, sweeping);
        }
        win.fit.add(phi, &resp.control);
        win.f_sum += f;
        win.f_high = f;
        for d in 0..6 {
            win.r_sum[d] += r_eff[d].norm() * gain;
        }
        win.cycles += f * dt;
        if win.cycles + 0.5 * f * dt >= win.target || reached_end {
            if let Some(ft) = win.close(fs) {
                fits.push(ft);
            }
            win = Window::open(t + dt, f, full, sweeping);
        }
        phi = (phi + 2.0 * PI * f * dt) % (2.0 * PI);
        t += dt;
        since_update += dt;
        if since_update + 0.5 * dt >= cfg.update_s {
            since_update = 0.0;
            // The loop acts, and the abort limits apply, from a few filter time constants
            // after the first level is reached: through the low-level steps, their ramps and
            // the dwell.
            let live = gain > 0.0 && gf > 1e-3 && drive_for > START_TIME_CONSTANTS * tau;
            let rate = (cfg.compression.clamp(0.0, 1.0) * 2.0 * PI * bw).min(MAX_LOOP_RATE);
            if live {
                // Notches from the limit channels.
                for lim in &cfg.limits {
                    let (Some(c), Some(yd)) = (ch.get(lim.channel), y.get(lim.dof)) else {
                        continue;
                    };
                    let rd = r_full[lim.dof].norm() * gf;
                    let tr = c.norm() / yd.norm().max(1e-12);
                    let lm = lim.limit.at(f) * gf;
                    if rd > 0.0 && tr > 0.0 && lm > 0.0 {
                        let nt = (lm / (tr * rd)).min(1.0);
                        let old = notch[lim.dof];
                        notch[lim.dof] = if nt < old { nt } else { old + 0.1 * (nt - old) };
                    }
                }
                let r_eff = CVector6::from_fn(|d, _| r_full[d] * notch[d]);
                // Integral gain: a fraction of the filter bandwidth, and never above
                // `MAX_LOOP_RATE` (the table's own envelope dynamics near its lightly damped
                // modes are slower than a filter that scales with frequency).
                let mu = rate * cfg.update_s;
                for d in 0..6 {
                    w[d] += (r_eff[d] - y[d] / gf) * mu;
                }
            }
            let mut rec = SinePoint {
                time: t,
                frequency: f,
                level_db: level.level_db().unwrap_or(f64::NAN),
                reference: [0.0; 6],
                control: [0.0; 6],
                drive: [0.0; 6],
                error_db: [0.0; 6],
                channels: [0.0; MAX_CHANNELS],
                checked: live,
            };
            // Control against the reference through the same filter as the control.
            let mut ratio_db = [0.0f64; 6];
            for d in 0..6 {
                rec.reference[d] = r_eff[d].norm() * gain;
                rec.control[d] = y[d].norm();
                rec.drive[d] = x[d].norm() * gain;
                let rf = r_eff[d].norm() * gf;
                ratio_db[d] = if rf > 0.0 {
                    20.0 * (rec.control[d] / rf).log10()
                } else {
                    0.0
                };
            }
            rec.error_db = ratio_db;
            for c in 0..nch.min(MAX_CHANNELS) {
                rec.channels[c] = ch[c].norm();
            }
            // The abort limits apply once the loop has also had three of its own time
            // constants to correct the FRF's error (still during the start: 3.8 s at 2 Hz
            // with the default steps, before the full level).
            // (At most 3 s of it: a slow loop does not put the limits off.)
            let guarded =
                live && drive_for > START_TIME_CONSTANTS * tau + (3.0 / rate.max(1e-3)).min(3.0);
            if guarded && abort.is_none() {
                for (d, db) in ratio_db.iter().enumerate() {
                    if r_eff[d].norm() <= 0.0 {
                        continue;
                    }
                    if db.abs() > cfg.abort_db {
                        beyond_for[d] += cfg.update_s;
                        if beyond_for[d] >= cfg.abort_after_s {
                            abort = Some((
                                t,
                                SineAbort::Amplitude {
                                    dof: d,
                                    db: *db,
                                    frequency: f,
                                },
                            ));
                            level.abort();
                        }
                    } else {
                        beyond_for[d] = 0.0;
                    }
                }
            }
            // Convergence at f_start at full level starts the sweep; the time-out aborts.
            if sweep_start.is_none() && level.at_last_step() && abort.is_none() {
                at_full_for += cfg.update_s;
                let (worst, worst_db) = ratio_db
                    .iter()
                    .enumerate()
                    .filter(|(d, _)| r_eff[*d].norm() > 0.0)
                    .fold((0usize, 0.0f64), |(wd, wv), (d, v)| {
                        if v.abs() > wv.abs() {
                            (d, *v)
                        } else {
                            (wd, wv)
                        }
                    });
                if live && full && worst_db.abs() <= cfg.converge_db {
                    within_for += cfg.update_s;
                } else {
                    within_for = 0.0;
                }
                if within_for + 0.5 * cfg.update_s >= cfg.converge_time_constants * tau {
                    sweep_start = Some(t);
                } else if at_full_for + 0.5 * cfg.update_s >= cfg.converge_timeout_s {
                    abort = Some((
                        t,
                        SineAbort::NotConverged {
                            dof: worst,
                            db: worst_db,
                            band_db: cfg.converge_db,
                            after_s: at_full_for,
                            frequency: f,
                        },
                    ));
                    level.abort();
                }
            }
            observer.sine(&rec, &level.view());
            points.push(rec);
        }
    }
    if let Some(ft) = win.close(fs) {
        fits.push(ft);
    }
    let ramp_down_s = abort.as_ref().map(|(ta, _)| t - ta);
    Ok(SineResult {
        points,
        fits,
        abort,
        ramp_down_s,
        duration: t,
        full_level_at,
        sweep_start,
        specified_phase_deg: cfg.phase_deg,
        driven,
    })
}

/// The drive the sweep plays before its amplitude loop has corrected anything (W = R, no
/// notch): x_d = g·Re((H⁻¹(f) R(f))_d e^{jφ}), H⁻¹ read from the FRF smoothed as
/// [`run_sine`] reads it (`latency` samples of pure delay taken out first), from rest: the
/// gain ramps to `gain` at the schedule's ramp rate at f_start, dwells there `dwell_s`, then
/// the sweep runs to f_end at the file's rate, the phase advanced as the loop advances it;
/// at most `max_s`. What the drive pre-check ([`crate::drive_limits`]) checks. Not
/// real-time safe.
pub(crate) fn open_loop_drive(
    cfg: &SineConfig,
    frf: &Frf,
    fs: f64,
    latency: usize,
    gain: f64,
    dwell_s: f64,
    max_s: f64,
) -> Result<Vec<[f64; 6]>, VibError> {
    let dt = 1.0 / fs;
    let (lo, hi) = (cfg.f_start.min(cfg.f_end), cfg.f_start.max(cfg.f_end));
    if !(lo > 0.0 && hi < 0.5 * fs && cfg.octaves_per_minute > 0.0) {
        return Err(VibError::Sweep {
            low: lo,
            high: hi,
            octaves_per_minute: cfg.octaves_per_minute,
            rate: fs,
        });
    }
    let half = (FRF_SMOOTHING_HZ / frf.df()).round() as usize;
    let frf = frf.smoothed(half, latency as f64 / fs);
    let ramp_s = cfg.schedule.ramp_s.max(dt);
    let total_s = (ramp_s + dwell_s.max(0.0) + cfg.sweep_duration()).min(max_s);
    let n = (total_s * fs).ceil() as usize + 1;
    let phases: [C; 6] =
        core::array::from_fn(|d| C::from_polar(1.0, cfg.phase_deg[d].to_radians()));
    let reference_at = |f: f64| -> CVector6 {
        CVector6::from_fn(|d, _| {
            let a = cfg
                .amplitude
                .get(d)
                .and_then(|t| t.as_ref())
                .map_or(0.0, |t| t.at(f));
            phases[d] * a
        })
    };
    let mut f = cfg.f_start;
    let mut last_f = f;
    let mut hinv = frf
        .inverse_at(f)
        .map(|v| v.0)
        .ok_or(VibError::FrfNoLine { frequency: f })?;
    let (mut g, mut phi) = (0.0f64, 0.0f64);
    let rate = cfg.octaves_per_minute / 60.0;
    let dir = if cfg.f_end >= cfg.f_start { 1.0 } else { -1.0 };
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let t = i as f64 * dt;
        g = (g + gain * dt / ramp_s).min(gain);
        if t > ramp_s + dwell_s {
            f = (f * 2f64.powf(dir * rate * dt)).clamp(lo, hi);
        }
        if (f - last_f).abs() > 1e-4 * f {
            if let Some((m, _)) = frf.inverse_at(f) {
                hinv = m;
            }
            last_f = f;
        }
        let x = hinv * reference_at(f);
        let e = C::from_polar(1.0, phi);
        out.push(core::array::from_fn(|d| g * (x[d] * e).re));
        phi = (phi + 2.0 * PI * f * dt) % (2.0 * PI);
        if f == cfg.f_end.clamp(lo, hi) && t > ramp_s + dwell_s {
            break;
        }
    }
    Ok(out)
}

/// The drive phasors X = H⁻¹(f) R(f) of the open-loop sweep ([`open_loop_drive`]) at
/// `frequencies`, from the FRF smoothed as [`run_sine`] reads it.
pub(crate) fn open_loop_phasors(
    cfg: &SineConfig,
    frf: &Frf,
    fs: f64,
    latency: usize,
    frequencies: &[f64],
) -> Result<Vec<CVector6>, VibError> {
    let half = (FRF_SMOOTHING_HZ / frf.df()).round() as usize;
    let frf = frf.smoothed(half, latency as f64 / fs);
    frequencies
        .iter()
        .map(|&f| {
            let hinv = frf
                .inverse_at(f)
                .map(|v| v.0)
                .ok_or(VibError::FrfNoLine { frequency: f })?;
            let r = CVector6::from_fn(|d, _| {
                let a = cfg
                    .amplitude
                    .get(d)
                    .and_then(|t| t.as_ref())
                    .map_or(0.0, |t| t.at(f));
                C::from_polar(a, cfg.phase_deg[d].to_radians())
            });
            Ok(hinv * r)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y = c + sin φ + 0.1 sin 3φ + 0.05 cos 5φ over three periods: amplitude 1, phase −90°,
    /// THD and distortion ratio √(0.1² + 0.05²); with two harmonics resolved the THD no
    /// longer sees the 3rd and 5th, the distortion ratio (total RMS) still does.
    #[test]
    fn a_known_distorted_signal_gives_its_thd_and_distortion_ratio() {
        let (fs, f) = (1000.0, 10.0);
        let mut fit = HarmonicFit::new();
        for i in 0..300 {
            let phi = 2.0 * PI * f * i as f64 / fs;
            let v = 0.3 + phi.sin() + 0.1 * (3.0 * phi).sin() + 0.05 * (5.0 * phi).cos();
            fit.add(phi, &[v, 2.0 * v, -v, 0.0, v, v]);
        }
        let want = (0.1f64 * 0.1 + 0.05 * 0.05).sqrt();
        let h = fit.solve(MAX_HARMONICS).unwrap();
        assert!(
            (h[0].amplitude() - 1.0).abs() < 1e-9,
            "{}",
            h[0].amplitude()
        );
        assert!(
            (h[0].phase_deg() + 90.0).abs() < 1e-7,
            "{}",
            h[0].phase_deg()
        );
        assert!(
            (h[2].phase_deg() - 90.0).abs() < 1e-7,
            "{}",
            h[2].phase_deg()
        );
        assert!((h[1].amplitude() - 2.0).abs() < 1e-9);
        for d in [0, 1, 2, 4] {
            assert!((h[d].thd() - want).abs() < 1e-9, "{}", h[d].thd());
            assert!((h[d].distortion_ratio() - want).abs() < 1e-9);
        }
        assert!((h[0].phasor[2].norm() - 0.1).abs() < 1e-9);
        assert!(h[3].thd().is_nan(), "no fundamental: THD undefined");
        let two = fit.solve(2).unwrap();
        assert!(two[0].thd() < 1e-9, "{}", two[0].thd());
        assert!((two[0].distortion_ratio() - want).abs() < 1e-9);
        // A window shorter than the basis is refused, not solved.
        let mut short = HarmonicFit::new();
        short.add(0.0, &[1.0; 6]);
        assert!(short.solve(MAX_HARMONICS).is_none());
    }

    #[test]
    fn a_not_converged_abort_names_its_dof_and_error() {
        let a = SineAbort::NotConverged {
            dof: 2,
            db: -1.94,
            band_db: 0.5,
            after_s: 3.0,
            frequency: 2.0,
        };
        assert_eq!(a.dof(), Some(2));
        assert_eq!(
            a.to_string(),
            "z: amplitude -1.94 dB from the reference at 2.00 Hz, not within ±0.5 dB after \
             3.0 s at full level; the sweep did not start"
        );
    }

    #[test]
    fn a_sine_abort_names_its_dof_without_its_text() {
        let a = SineAbort::Amplitude {
            dof: 3,
            db: -3.456,
            frequency: 25.0,
        };
        assert_eq!(a.dof(), Some(3));
        assert_eq!(
            a.to_string(),
            "roll: amplitude -3.46 dB from the reference at 25.00 Hz"
        );
        let r = SineAbort::Rig(RigFault::NoResponse);
        assert_eq!(
            (r.dof(), r.to_string().as_str()),
            (None, "rig fault: no response")
        );
    }
}
