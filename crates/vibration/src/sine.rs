//! Sine control: a logarithmic sweep (octaves per minute) with the acceleration amplitude of
//! every DOF controlled at the sweep frequency.
//!
//! The drive is x_d = Re(X_d e^{jφ}) with φ the sweep phase and X = H⁻¹(f) W: the identified
//! FRF's inverse at the current frequency (feed-forward that follows the table's response as
//! the frequency moves) times the corrected target W in response space. Tracking filters per
//! DOF demodulate the measured control accelerations, Y_d = LP(2 y_d e^{−jφ}) (two one-pole
//! stages at a bandwidth proportional to the frequency), and every update period
//! W ← W + μ (R − Y/L), with R the reference phasors and L the level gain, so the loop removes
//! what the FRF gets wrong. Amplitude tolerance and abort limits are checked on |Y_d| against
//! |R_d|; response-limit channels reduce R where the specimen would exceed its limit.

use super::frf::Frf;
use super::levels::{LevelControl, Phase, Schedule};
use super::rig::{Rig, RigFault, MAX_CHANNELS};
use super::spectral::{CVector6, C};
use super::{VibError, DOF_NAMES};
use core::f64::consts::PI;
use shaketable_kinematics::nalgebra::{Matrix3, Vector3};
use shaketable_motion::profile::signal::PsdTable;

/// Largest integral gain of the amplitude loop, 1/s.
const MAX_LOOP_RATE: f64 = 2.0;

/// Half-width of the FRF smoothing the sweep reads H⁻¹ from, Hz (rounded to lines: ±2
/// lines at 2048-point frames and 1 kHz, where the worst amplitude error of the 2–50 Hz
/// sweep falls from 6.4 % unsmoothed to 2.5 %; ±2 Hz flattens the table's ~38 Hz modes
/// and the loop loses them).
const FRF_SMOOTHING_HZ: f64 = 1.0;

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
    /// integral loop W ← W + μ(R − Y/L) runs at μ = compression · 2π·bw·update_s, slow
    /// enough for the filter's lag.
    pub compression: f64,
    /// Update period, s.
    pub update_s: f64,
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
    /// Tracked limit-channel amplitudes.
    channels: [f64; MAX_CHANNELS],
    /// True when tolerance was checked (filters settled, level steady).
    pub checked: bool,
}

/// An independent amplitude measurement: a least-squares sine fit (a cos φ + b sin φ + c)
/// of the control acceleration over a window of whole periods, not the tracking filter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SineFit {
    /// Mean frequency of the window, Hz.
    pub frequency: f64,
    /// Fitted amplitude per DOF.
    pub amplitude: [f64; 6],
    /// Reference amplitude per DOF (mean over the window, after notching).
    pub reference: [f64; 6],
    /// True when the window lies in the sweep at full level.
    pub full_level: bool,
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
    /// The rig failed.
    Rig(RigFault),
}

impl SineAbort {
    /// The DOF to blame, when one is.
    pub(crate) fn dof(&self) -> Option<usize> {
        match self {
            SineAbort::Amplitude { dof, .. } => Some(*dof),
            SineAbort::Rig(_) => None,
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
            SineAbort::Rig(e) => write!(f, "rig fault: {e}"),
        }
    }
}

/// The result of a sine test.
#[derive(Clone, Debug)]
pub struct SineResult {
    /// Every update.
    pub points: Vec<SinePoint>,
    /// Independent fits.
    pub fits: Vec<SineFit>,
    /// When (s) and why it ended early.
    pub abort: Option<(f64, SineAbort)>,
    /// Time from the abort to zero drive, s.
    pub ramp_down_s: Option<f64>,
    /// Time run, s.
    pub duration: f64,
}

impl SineResult {
    /// Largest |fitted / reference − 1| per DOF over the fits at full level.
    pub fn max_amplitude_error(&self) -> [f64; 6] {
        let mut m = [0.0f64; 6];
        for f in self.fits.iter().filter(|f| f.full_level) {
            for d in 0..6 {
                if f.reference[d] > 0.0 {
                    m[d] = m[d].max((f.amplitude[d] / f.reference[d] - 1.0).abs());
                }
            }
        }
        m
    }
}

/// Least-squares fit of y ≈ a cos φ + b sin φ + c over a window: the normal equations
/// matrix Σ bᵢbⱼ (the same for every DOF) and Σ y·b per DOF.
struct Fit {
    normal: Matrix3<f64>,
    rhs: [Vector3<f64>; 6],
    n: usize,
    f_sum: f64,
    r_sum: [f64; 6],
    cycles: f64,
    all_full: bool,
}

impl Fit {
    fn new() -> Self {
        Self {
            normal: Matrix3::zeros(),
            rhs: [Vector3::zeros(); 6],
            n: 0,
            f_sum: 0.0,
            r_sum: [0.0; 6],
            cycles: 0.0,
            all_full: true,
        }
    }

    fn add(&mut self, phi: f64, y: &[f64; 6]) {
        let b = Vector3::new(phi.cos(), phi.sin(), 1.0);
        self.normal += b * b.transpose();
        for (r, v) in self.rhs.iter_mut().zip(y) {
            *r += b * *v;
        }
        self.n += 1;
    }

    /// Fitted amplitude √(a² + b²) per DOF.
    fn amplitudes(&self) -> Option<[f64; 6]> {
        let inv = self.normal.try_inverse()?;
        Some(core::array::from_fn(|d| {
            let p = inv * self.rhs[d];
            p[0].hypot(p[1])
        }))
    }
}

/// Runs a sine test on `rig`. `hook(t, rig, level)` runs before every cycle.
pub fn run_sine<R: Rig>(
    rig: &mut R,
    frf: &Frf,
    cfg: &SineConfig,
    hook: &mut dyn FnMut(f64, &mut R, &mut LevelControl),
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
    let mut w = reference_at(cfg.f_start);
    let mut notch = [1.0f64; 6];
    let mut y = [C::default(); 6];
    let mut y1 = [C::default(); 6];
    let mut ch = [C::default(); MAX_CHANNELS];
    let mut ch1 = [C::default(); MAX_CHANNELS];
    let mut phi = 0.0f64;
    let mut t = 0.0f64;
    let mut f = cfg.f_start;
    let mut since_update = 0.0;
    let mut settled_for = 0.0f64;
    let mut beyond_for = [0.0f64; 6];
    let mut points = Vec::new();
    let mut fits = Vec::new();
    let mut fit = Fit::new();
    let mut abort: Option<(f64, SineAbort)> = None;
    // The frequency `hinv` was evaluated at (NaN would never compare as moved).
    let mut last_f_for_inv = f;
    let mut sweep_started = false;
    let mut hinv = frf
        .inverse_at(f)
        .map(|v| v.0)
        .ok_or(VibError::FrfNoLine { frequency: f })?;
    let limit_t = dwell_s + sweep_s + 60.0 + 20.0 * cfg.schedule.ramp_s;
    while !matches!(level.phase(), Phase::Done { .. }) && t < limit_t {
        hook(t, rig, &mut level);
        // The sweep starts once the amplitude has converged at the start frequency at the
        // full level (the first settled update of the last step).
        let sweeping = level.at_last_step() && sweep_started;
        let prev_gain = level.gain();
        let gain = level.tick(dt);
        if sweeping {
            let r = cfg.octaves_per_minute / 60.0;
            let dir = if cfg.f_end >= cfg.f_start { 1.0 } else { -1.0 };
            f = (f * 2f64.powf(dir * r * dt)).clamp(lo, hi);
            if f == cfg.f_end.clamp(lo, hi) {
                level.finish();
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
        // Tracking filters (two one-pole stages).
        let bw = (cfg.tracking_bandwidth * f).max(0.5);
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
        let r_full = reference_at(f);
        let r_eff = CVector6::from_fn(|d, _| r_full[d] * notch[d]);
        // Independent fit over windows of ≥ 10 periods and ≥ 0.2 s.
        let full = sweeping && gain > 0.0 && (gain - prev_gain).abs() < 1e-12;
        fit.add(phi, &resp.control);
        fit.f_sum += f;
        for d in 0..6 {
            fit.r_sum[d] += r_eff[d].norm() * gain;
        }
        fit.cycles += f * dt;
        fit.all_full &= full && settled_for > 1.0;
        if fit.cycles >= 10.0 && fit.n as f64 * dt >= 0.2 {
            let n = fit.n as f64;
            if let Some(amp) = fit.amplitudes() {
                fits.push(SineFit {
                    frequency: fit.f_sum / n,
                    amplitude: amp,
                    reference: fit.r_sum.map(|v| v / n),
                    full_level: fit.all_full,
                });
            }
            fit = Fit::new();
        }
        phi = (phi + 2.0 * PI * f * dt) % (2.0 * PI);
        t += dt;
        // Settling: the filters need a few time constants after a level change or a start.
        let steady = gain > 0.0 && (gain - prev_gain).abs() < 1e-12;
        if steady {
            settled_for += dt;
        } else {
            settled_for = 0.0;
        }
        since_update += dt;
        if since_update + 0.5 * dt >= cfg.update_s {
            since_update = 0.0;
            // Tolerances apply once the filters have settled and the loop has had three
            // of its time constants to converge (after the start and every level change).
            let rate = (cfg.compression.clamp(0.0, 1.0) * 2.0 * PI * bw).min(MAX_LOOP_RATE);
            let tau = 3.0 / (2.0 * PI * bw) + 3.0 / rate.max(1e-3);
            let settled = steady && settled_for > tau;
            if settled && level.at_last_step() {
                sweep_started = true;
            }
            if settled && gain > 0.0 {
                // Notches from the limit channels.
                for lim in &cfg.limits {
                    let (Some(c), Some(yd)) = (ch.get(lim.channel), y.get(lim.dof)) else {
                        continue;
                    };
                    let rd = r_full[lim.dof].norm() * gain;
                    let tr = c.norm() / yd.norm().max(1e-12);
                    let lm = lim.limit.at(f) * gain;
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
                    w[d] += (r_eff[d] - y[d] / gain) * mu;
                }
            }
            let mut rec = SinePoint {
                time: t,
                frequency: f,
                level_db: level.level_db().unwrap_or(f64::NAN),
                reference: [0.0; 6],
                control: [0.0; 6],
                drive: [0.0; 6],
                channels: [0.0; MAX_CHANNELS],
                checked: settled,
            };
            for d in 0..6 {
                rec.reference[d] = r_eff[d].norm() * gain;
                rec.control[d] = y[d].norm();
                rec.drive[d] = x[d].norm() * gain;
            }
            for c in 0..nch.min(MAX_CHANNELS) {
                rec.channels[c] = ch[c].norm();
            }
            if settled && abort.is_none() {
                for d in 0..6 {
                    let r = rec.reference[d];
                    if r <= 0.0 {
                        continue;
                    }
                    let db = 20.0 * (rec.control[d] / r).log10();
                    if db.abs() > cfg.abort_db {
                        beyond_for[d] += cfg.update_s;
                        if beyond_for[d] >= cfg.abort_after_s {
                            abort = Some((
                                t,
                                SineAbort::Amplitude {
                                    dof: d,
                                    db,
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
            points.push(rec);
        }
    }
    let ramp_down_s = abort.as_ref().map(|(ta, _)| t - ta);
    Ok(SineResult {
        points,
        fits,
        abort,
        ramp_down_s,
        duration: t,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
