//! Time-waveform replication: the drive that makes the table reproduce a recorded 6-DOF
//! acceleration history, found offline by iteration on the identified FRF.
//!
//! The reference is band-limited to the replication band (cosine tapers at the edges) — the
//! table cannot be asked for what lies outside the identified band. Each iteration plays the
//! whole drive from rest (the real table comes to rest between runs), records the control
//! accelerations and, in the frequency domain over the whole padded record,
//! D_{k+1} = D_k + α H⁻¹ (R − Y_k), D_0 = α H⁻¹ R. The replication error of an iteration is
//! the RMS of the band-limited (reference − response) over the record's window, relative to
//! the reference's RMS, per DOF — and, because the table moves outside the band too, over
//! the full measured band [`FULL_BAND_LOW_HZ`] to a quarter of the loop rate (Nyquist/2),
//! with the response's out-of-band RMS named separately, the peak ratio and the 5 %-damped
//! acceleration response-spectrum ratios ([`crate::srs`]). A DOF whose reference is zero
//! (absent from the record) is held at rest; its relative figures are undefined (NaN, the
//! report's "n/a") and its residual is given in absolute units. With [`TwrConfig::limits`],
//! every iteration's drive is pre-checked ([`crate::drive_limits`]) before it plays.

use super::drive_limits::DriveLimits;
use super::frf::Frf;
use super::rig::{Rig, RigStats};
use super::spectral::{CMatrix6, Fft, C};
use super::VibError;

/// A replication.
#[derive(Clone, Debug, PartialEq)]
pub struct TwrConfig {
    /// Replication band, Hz: the record is asked of the table band-limited to it.
    pub band: (f64, f64),
    /// Correction band, Hz, containing `band`: the drive is corrected over it, so beyond
    /// `band` the iterations cancel the table's own motion (its distortion, towards the
    /// band-limited record's zero there). Equal to `band`: only the replication band.
    pub correction: (f64, f64),
    /// Width of the cosine tapers inside the band edges, Hz.
    pub taper_hz: f64,
    /// Iteration gain α (0, 1].
    pub alpha: f64,
    /// Largest number of iterations (runs).
    pub iterations: usize,
    /// Stop when every DOF's relative RMS error is below this.
    pub target: f64,
    /// Rest before the record in each run, s.
    pub pre_s: f64,
    /// Rest after the record, s (the table settles; the inverse filter's tails).
    pub post_s: f64,
    /// The table every drive is pre-checked against before it plays (`None`: the caller's
    /// rig holds its own limits, e.g. a bare simulation).
    pub limits: Option<Box<DriveLimits>>,
}

/// Lower edge of the full measured band, Hz; its upper edge is a quarter of the loop rate.
pub const FULL_BAND_LOW_HZ: f64 = 0.1;

/// The full measured band at loop rate `fs`: 0.1 Hz to Nyquist/2.
pub fn full_band(fs: f64) -> (f64, f64) {
    (FULL_BAND_LOW_HZ, 0.25 * fs)
}

/// One iteration's figures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwrIteration {
    /// 0 for the first run.
    pub index: usize,
    /// RMS(reference − response) / RMS(reference) per DOF, band-limited (NaN: no reference).
    pub rms_error: [f64; 6],
    /// RMS(reference − response over the full band) / RMS(reference) per DOF.
    pub full_error: [f64; 6],
    /// RMS of the response over the full band outside the replication band (the tapers'
    /// complement) / RMS(reference) per DOF: the out-of-band residual.
    pub out_of_band: [f64; 6],
    /// RMS(reference − response over the full band) per DOF, m/s² or rad/s² (the figure
    /// of a DOF without reference).
    pub residual_rms: [f64; 6],
    /// Peak |response over the full band| / peak |reference| per DOF, over the record's
    /// window.
    pub peak_ratio: [f64; 6],
    /// Drive RMS per DOF.
    drive_rms: [f64; 6],
    /// Peak |response| per DOF.
    response_peak: [f64; 6],
    /// The run's rig counters.
    pub stats: RigStats,
}

impl TwrIteration {
    /// Largest relative error over the DOFs with a reference.
    pub fn worst(&self) -> f64 {
        worst(&self.rms_error)
    }

    /// Largest full-band relative error over the DOFs with a reference.
    pub fn worst_full(&self) -> f64 {
        worst(&self.full_error)
    }
}

fn worst(v: &[f64; 6]) -> f64 {
    v.iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max)
}

impl TwrResult {
    /// Smallest and largest SRS ratio (response / reference) over the frequencies, per DOF
    /// (NaN without a reference).
    pub fn srs_ratio_range(&self) -> [(f64, f64); 6] {
        core::array::from_fn(|d| {
            let mut r = (f64::INFINITY, f64::NEG_INFINITY);
            for (a, b) in self.srs_reference.iter().zip(&self.srs_response) {
                if a[d] > 0.0 && self.reference_rms[d] > 0.0 {
                    let q = b[d] / a[d];
                    r = (r.0.min(q), r.1.max(q));
                }
            }
            if r.0.is_finite() {
                r
            } else {
                (f64::NAN, f64::NAN)
            }
        })
    }
}

/// The result.
#[derive(Clone, Debug)]
pub struct TwrResult {
    /// Sample rate, Hz.
    pub fs: f64,
    /// The band-limited reference over the record's window.
    pub reference: Vec<[f64; 6]>,
    /// The last iteration's band-limited response over the same window.
    pub response: Vec<[f64; 6]>,
    /// The last iteration's response over the full band, same window.
    pub response_full: Vec<[f64; 6]>,
    /// The full measured band, Hz.
    pub full_band: (f64, f64),
    /// The record's own content inside the full band but outside the replication band
    /// (not asked of the table), RMS / RMS(band-limited reference) per DOF.
    pub record_out_of_band: [f64; 6],
    /// RMS of the band-limited reference per DOF (0: no reference).
    pub reference_rms: [f64; 6],
    /// Natural frequencies of the response spectra, Hz ([`crate::srs::frequencies`] over the
    /// replication band, 1/6 octave).
    pub srs_frequencies: Vec<f64>,
    /// 5 %-damped maximax acceleration SRS of the reference per frequency per DOF.
    pub srs_reference: Vec<[f64; 6]>,
    /// The same of the last iteration's full-band response.
    pub srs_response: Vec<[f64; 6]>,
    /// Every iteration.
    pub iterations: Vec<TwrIteration>,
    /// First iteration below the target.
    pub converged_at: Option<usize>,
}

fn taper(f: f64, band: (f64, f64), w: f64) -> f64 {
    if f < band.0 || f > band.1 {
        return 0.0;
    }
    let w = w.max(1e-9);
    let a = ((f - band.0) / w).min(1.0);
    let b = ((band.1 - f) / w).min(1.0);
    let s = |x: f64| 0.5 - 0.5 * (core::f64::consts::PI * x).cos();
    s(a) * s(b)
}

/// A record's rest before and after (`pre_s`, `post_s`, in samples) and the power-of-two
/// length (at least 1024) every pass is padded to, with its planned FFT: one rule for the
/// requested motion and the iterations.
struct Padded {
    pre: usize,
    post: usize,
    n: usize,
    fft: Fft,
}

impl Padded {
    fn new(cfg: &TwrConfig, len: usize, fs: f64) -> Result<Padded, VibError> {
        let pre = (cfg.pre_s.max(0.0) * fs).round() as usize;
        let post = (cfg.post_s.max(0.0) * fs).round() as usize;
        let n = (pre + len + post).next_power_of_two().max(1024);
        let fft = Fft::new(n).map_err(|error| VibError::Spectral {
            field: "twr",
            error,
        })?;
        Ok(Padded { pre, post, n, fft })
    }
}

/// The acceleration a converged replication asks of the table: `reference` band-limited
/// with the replication's tapers, with `pre_s` of rest before and `post_s` after, padded as
/// each pass plays it. Whatever the FRF, the table's motion then is this; its set-point
/// through the drive integrator is what the pre-check judges before anything moves
/// ([`crate::drive_limits`]).
pub fn requested_motion(
    reference: &[[f64; 6]],
    cfg: &TwrConfig,
    fs: f64,
) -> Result<Vec<[f64; 6]>, VibError> {
    let Padded {
        pre,
        post,
        n,
        mut fft,
    } = Padded::new(cfg, reference.len(), fs)?;
    let df = fs / n as f64;
    let mut out = vec![[0.0; 6]; pre + reference.len() + post];
    for d in 0..6 {
        let mut s = vec![C::default(); n];
        for (i, r) in reference.iter().enumerate() {
            if let Some(v) = s.get_mut(pre + i) {
                *v = C::new(if r[d].is_finite() { r[d] } else { 0.0 }, 0.0);
            }
        }
        fft.forward(&mut s);
        for (k, v) in s.iter_mut().enumerate() {
            let kk = if k <= n / 2 { k } else { n - k };
            *v *= taper(kk as f64 * df, cfg.band, cfg.taper_hz);
        }
        fft.inverse(&mut s);
        for (o, v) in out.iter_mut().zip(&s) {
            o[d] = v.re;
        }
    }
    Ok(out)
}

/// Watches a replication as it runs (the replication half of `sequence::Observer`): called
/// as each iteration ends, on the test controller's thread. The default does nothing; `()`
/// watches nothing.
pub trait TwrObserver {
    /// After each iteration.
    fn iteration(&mut self, _iteration: &TwrIteration) {}
}

impl TwrObserver for () {}

/// Replicates `reference` (samples at the rig's rate, m/s² and rad/s²) on rigs from
/// `make_rig` (one fresh rig at rest per run; its error, of the caller's type, is kept as
/// text in [`VibError::RigUnavailable`]).
pub fn run_twr<R: Rig, E: core::fmt::Display>(
    make_rig: &mut dyn FnMut() -> Result<R, E>,
    frf: &Frf,
    reference: &[[f64; 6]],
    cfg: &TwrConfig,
) -> Result<TwrResult, VibError> {
    run_twr_observed(make_rig, frf, reference, cfg, &mut ())
}

/// [`run_twr`] telling `observer` of every iteration as it ends.
pub fn run_twr_observed<R: Rig, E: core::fmt::Display>(
    make_rig: &mut dyn FnMut() -> Result<R, E>,
    frf: &Frf,
    reference: &[[f64; 6]],
    cfg: &TwrConfig,
    observer: &mut dyn TwrObserver,
) -> Result<TwrResult, VibError> {
    let unavailable = |pass: usize, e: E| VibError::RigUnavailable {
        pass,
        reason: e.to_string(),
    };
    let mut rig = make_rig().map_err(|e| unavailable(0, e))?;
    let fs = rig.rate();
    if (frf.fs - fs).abs() > 1e-9 * fs {
        return Err(VibError::FrfRate {
            measured: frf.fs,
            rate: fs,
        });
    }
    if cfg.band.0 < frf.band.0 || cfg.band.1 > frf.band.1 || !(cfg.band.1 > cfg.band.0) {
        return Err(VibError::OutsideFrfBand {
            field: "twr.band",
            band: cfg.band,
            identified: frf.band,
            sweep: false,
        });
    }
    let cb = cfg.correction;
    if cb.0 < frf.band.0 || cb.1 > frf.band.1 || cb.0 > cfg.band.0 || cb.1 < cfg.band.1 {
        return Err(VibError::OutsideFrfBand {
            field: "twr.correction_band",
            band: cb,
            identified: frf.band,
            sweep: false,
        });
    }
    if !(cfg.alpha > 0.0 && cfg.alpha <= 1.0) {
        return Err(VibError::NotFraction {
            field: "twr.alpha",
            value: cfg.alpha,
        });
    }
    if reference.is_empty() {
        return Err(VibError::EmptyRecord);
    }
    let Padded {
        pre,
        post: _,
        n,
        mut fft,
    } = Padded::new(cfg, reference.len(), fs)?;
    let df = fs / n as f64;
    let half = n / 2;
    // Band-limited reference spectrum and the inverse FRF per bin.
    let mut rspec: [Vec<C>; 6] = core::array::from_fn(|_| vec![C::default(); n]);
    for (d, s) in rspec.iter_mut().enumerate() {
        for (i, r) in reference.iter().enumerate() {
            if let Some(v) = s.get_mut(pre + i) {
                *v = C::new(if r[d].is_finite() { r[d] } else { 0.0 }, 0.0);
            }
        }
        fft.forward(s);
    }
    let mut hinv = vec![CMatrix6::zeros(); half + 1];
    let mut wt = vec![0.0; half + 1];
    // The correction's weight: the band's tapers where the correction band shares an edge
    // with it, its own beyond.
    let mut wc = vec![0.0; half + 1];
    for k in 0..=half {
        let f = k as f64 * df;
        wt[k] = taper(f, cfg.band, cfg.taper_hz);
        wc[k] = taper(f, cb, cfg.taper_hz);
        if wc[k] > 0.0 {
            let (m, cond) = frf
                .inverse_at(f)
                .ok_or(VibError::FrfNoLine { frequency: f })?;
            if !cond.is_finite() {
                return Err(VibError::FrfSingular { frequency: f });
            }
            hinv[k] = m;
        }
    }
    let band_limit = |s: &mut [Vec<C>; 6]| {
        for ch in s.iter_mut() {
            for k in 0..n {
                let kk = if k <= half { k } else { n - k };
                if let (Some(v), Some(w)) = (ch.get_mut(k), wt.get(kk)) {
                    *v *= *w;
                }
            }
        }
    };
    let correction_limit = |s: &mut [Vec<C>; 6]| {
        for ch in s.iter_mut() {
            for k in 0..n {
                let kk = if k <= half { k } else { n - k };
                if let (Some(v), Some(w)) = (ch.get_mut(k), wc.get(kk)) {
                    *v *= *w;
                }
            }
        }
    };
    let fb = full_band(fs);
    let full_limit = |s: &mut [Vec<C>; 6]| {
        for ch in s.iter_mut() {
            for (k, v) in ch.iter_mut().enumerate() {
                let kk = if k <= half { k } else { n - k };
                let f = kk as f64 * df;
                if !(f >= fb.0 && f <= fb.1) {
                    *v = C::default();
                }
            }
        }
    };
    // The record over the full band, kept to say how much of it lies outside the
    // replication band (not asked of the table).
    let mut rfull = rspec.clone();
    full_limit(&mut rfull);
    band_limit(&mut rspec);
    // The plan is passed in (its scratch makes the transforms `&mut`), not captured.
    let to_time = |fft: &mut Fft, s: &[Vec<C>; 6]| -> Vec<[f64; 6]> {
        let mut out = vec![[0.0; 6]; n];
        for (d, ch) in s.iter().enumerate() {
            let mut b = ch.clone();
            fft.inverse(&mut b);
            for (o, v) in out.iter_mut().zip(&b) {
                o[d] = v.re;
            }
        }
        out
    };
    let r_time = to_time(&mut fft, &rspec);
    let window = pre..pre + reference.len();
    let r_win: Vec<[f64; 6]> = r_time
        .get(window.clone())
        .map(<[_]>::to_vec)
        .unwrap_or_default();
    let r_rms: [f64; 6] = core::array::from_fn(|d| rms(r_win.iter().map(|v| v[d])));
    let rel = |x: f64, d: usize| {
        if r_rms[d] > 0.0 {
            x / r_rms[d]
        } else {
            f64::NAN
        }
    };
    let rf_time = to_time(&mut fft, &rfull);
    let rf_win = rf_time.get(window.clone()).unwrap_or_default();
    let record_out_of_band: [f64; 6] =
        core::array::from_fn(|d| rel(rms(rf_win.iter().zip(&r_win).map(|(a, b)| a[d] - b[d])), d));
    let r_peak: [f64; 6] =
        core::array::from_fn(|d| r_win.iter().map(|v| v[d].abs()).fold(0.0, f64::max));
    // D_0 = α H⁻¹ R.
    let mut dspec: [Vec<C>; 6] = core::array::from_fn(|_| vec![C::default(); n]);
    let apply = |dspec: &mut [Vec<C>; 6], e: &[Vec<C>; 6], a: f64| {
        for k in 0..=half {
            let ev =
                super::spectral::CVector6::from_fn(|d, _| e[d].get(k).copied().unwrap_or_default());
            let dv = hinv[k] * ev * C::from(a);
            for d in 0..6 {
                if let Some(v) = dspec[d].get_mut(k) {
                    *v += dv[d];
                }
                if k > 0 && k < half {
                    if let Some(v) = dspec[d].get_mut(n - k) {
                        *v += dv[d].conj();
                    }
                }
            }
        }
    };
    apply(&mut dspec, &rspec, cfg.alpha);
    let mut iterations = Vec::new();
    let mut converged_at = None;
    let mut response = Vec::new();
    let mut response_full = Vec::new();
    for it in 0..cfg.iterations.max(1) {
        let drive = to_time(&mut fft, &dspec);
        // Pre-checked before it plays: a breach stops the test with the reason, the table
        // at rest.
        if let Some(l) = &cfg.limits {
            l.check(&drive, fs, &format!("replication drive, iteration {it}"))
                .map_err(|r| VibError::DriveRefused {
                    iteration: it,
                    rejection: Box::new(r),
                })?;
        }
        if it > 0 {
            rig = make_rig().map_err(|e| unavailable(it, e))?;
        }
        let mut y = vec![[0.0; 6]; n];
        for (i, (x, yo)) in drive.iter().zip(y.iter_mut()).enumerate() {
            let r = rig.step(x).map_err(|fault| VibError::Rig {
                phase: "replication",
                time: i as f64 / fs,
                iteration: Some(it),
                fault,
            })?;
            *yo = r.control;
        }
        rig.idle();
        let stats = rig.stats();
        let mut yspec: [Vec<C>; 6] =
            core::array::from_fn(|d| y.iter().map(|v| C::new(v[d], 0.0)).collect());
        for s in yspec.iter_mut() {
            fft.forward(s);
        }
        let mut yfull = yspec.clone();
        full_limit(&mut yfull);
        let mut ycorr = yspec.clone();
        correction_limit(&mut ycorr);
        band_limit(&mut yspec);
        let y_time = to_time(&mut fft, &yspec);
        let y_win: Vec<[f64; 6]> = y_time
            .get(window.clone())
            .map(<[_]>::to_vec)
            .unwrap_or_default();
        let yf_time = to_time(&mut fft, &yfull);
        let yf_win: Vec<[f64; 6]> = yf_time
            .get(window.clone())
            .map(<[_]>::to_vec)
            .unwrap_or_default();
        let rms_error: [f64; 6] = core::array::from_fn(|d| {
            rel(rms(r_win.iter().zip(&y_win).map(|(r, y)| r[d] - y[d])), d)
        });
        let residual_rms: [f64; 6] =
            core::array::from_fn(|d| rms(r_win.iter().zip(&yf_win).map(|(r, y)| r[d] - y[d])));
        let rec = TwrIteration {
            index: it,
            rms_error,
            full_error: core::array::from_fn(|d| rel(residual_rms[d], d)),
            out_of_band: core::array::from_fn(|d| {
                rel(rms(yf_win.iter().zip(&y_win).map(|(a, b)| a[d] - b[d])), d)
            }),
            residual_rms,
            peak_ratio: core::array::from_fn(|d| {
                if r_rms[d] > 0.0 && r_peak[d] > 0.0 {
                    yf_win.iter().map(|v| v[d].abs()).fold(0.0, f64::max) / r_peak[d]
                } else {
                    f64::NAN
                }
            }),
            drive_rms: core::array::from_fn(|d| rms(drive.iter().map(|v| v[d]))),
            response_peak: core::array::from_fn(|d| {
                y.iter().map(|v| v[d].abs()).fold(0.0, f64::max)
            }),
            stats,
        };
        observer.iteration(&rec);
        iterations.push(rec);
        response = y_win;
        response_full = yf_win;
        if rec.worst() < cfg.target {
            converged_at = Some(it);
            break;
        }
        // The error over the correction band: the band-limited record against the response
        // there (beyond the replication band the record asks nothing: the error is the
        // table's own motion).
        let e: [Vec<C>; 6] =
            core::array::from_fn(|d| rspec[d].iter().zip(&ycorr[d]).map(|(r, y)| r - y).collect());
        apply(&mut dspec, &e, cfg.alpha);
    }
    let srs_frequencies = super::srs::frequencies(cfg.band.0, cfg.band.1, super::srs::PER_OCTAVE);
    let spectra = |x: &[[f64; 6]]| -> Vec<[f64; 6]> {
        let per: [Vec<f64>; 6] = core::array::from_fn(|d| {
            let ch: Vec<f64> = x.iter().map(|v| v[d]).collect();
            super::srs::srs(&ch, &srs_frequencies, super::srs::DAMPING, fs)
        });
        (0..srs_frequencies.len())
            .map(|k| core::array::from_fn(|d| per[d].get(k).copied().unwrap_or(0.0)))
            .collect()
    };
    let srs_reference = spectra(&r_win);
    let srs_response = spectra(&response_full);
    Ok(TwrResult {
        fs,
        reference: r_win,
        response,
        response_full,
        full_band: fb,
        record_out_of_band,
        reference_rms: r_rms,
        srs_frequencies,
        srs_reference,
        srs_response,
        iterations,
        converged_at,
    })
}

fn rms(it: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = it.fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
    if n == 0 {
        0.0
    } else {
        (s / n as f64).sqrt()
    }
}
