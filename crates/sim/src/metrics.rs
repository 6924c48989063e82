//! Tracking figures of a closed-loop run: RMS and peak error per DOF (and normalised by the
// Negated comparisons reject NaN on purpose; the small dense solvers index by row and column.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]
#![allow(clippy::indexing_slicing)]
//! reference RMS), sine amplitude and phase error and THD, achieved vs reference PSD.

use core::f64::consts::PI;
use shaketable_motion::profile::signal::welch_psd;

/// Per-DOF tracking figures over the evaluation window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tracking {
    /// RMS of the reference offsets (m, rad).
    reference_rms: [f64; 6],
    /// RMS of the error (m, rad).
    pub rms: [f64; 6],
    /// Largest |error| (m, rad).
    pub peak: [f64; 6],
}

impl Tracking {
    /// rms / reference_rms per DOF (NaN where the DOF does not move).
    pub fn normalised(&self) -> [f64; 6] {
        core::array::from_fn(|i| {
            if self.reference_rms[i] > 1e-9 {
                self.rms[i] / self.reference_rms[i]
            } else {
                f64::NAN
            }
        })
    }
}

/// RMS and peak error of `actual` vs `reference` (samples of six values).
pub fn tracking(reference: &[[f64; 6]], actual: &[[f64; 6]]) -> Tracking {
    let n = reference.len().min(actual.len()).max(1) as f64;
    let mut t = Tracking {
        reference_rms: [0.0; 6],
        rms: [0.0; 6],
        peak: [0.0; 6],
    };
    for (r, a) in reference.iter().zip(actual) {
        for i in 0..6 {
            let e = a[i] - r[i];
            t.rms[i] += e * e;
            t.reference_rms[i] += r[i] * r[i];
            t.peak[i] = t.peak[i].max(e.abs());
        }
    }
    for i in 0..6 {
        t.rms[i] = (t.rms[i] / n).sqrt();
        t.reference_rms[i] = (t.reference_rms[i] / n).sqrt();
    }
    t
}

/// Least-squares fit of c·sin(ωt) + s·cos(ωt) (+ offset): (amplitude, phase rad).
fn fit_sine(t: &[f64], y: &[f64], f: f64) -> (f64, f64) {
    let w = 2.0 * PI * f;
    // Normal equations of [sin, cos, 1].
    let mut m = [[0.0; 3]; 3];
    let mut b = [0.0; 3];
    for (ti, yi) in t.iter().zip(y) {
        let p = [(w * ti).sin(), (w * ti).cos(), 1.0];
        for r in 0..3 {
            b[r] += p[r] * yi;
            for c in 0..3 {
                m[r][c] += p[r] * p[c];
            }
        }
    }
    let x = solve3(m, b);
    ((x[0] * x[0] + x[1] * x[1]).sqrt(), x[1].atan2(x[0]))
}

fn solve3(mut m: [[f64; 3]; 3], mut b: [f64; 3]) -> [f64; 3] {
    for c in 0..3 {
        let p = (c..3)
            .max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs()))
            .unwrap_or(c);
        m.swap(c, p);
        b.swap(c, p);
        if m[c][c].abs() < 1e-300 {
            return [0.0; 3];
        }
        for r in c + 1..3 {
            let f = m[r][c] / m[c][c];
            for k in c..3 {
                m[r][k] -= f * m[c][k];
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = [0.0; 3];
    for r in (0..3).rev() {
        let mut s = b[r];
        for k in r + 1..3 {
            s -= m[r][k] * x[k];
        }
        x[r] = s / m[r][r];
    }
    x
}

/// Sine figures of one DOF.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SineFigures {
    /// Frequency, Hz.
    frequency: f64,
    /// Achieved / reference amplitude − 1.
    pub amplitude_error: f64,
    /// Achieved − reference phase, degrees.
    pub phase_error_deg: f64,
    /// Total harmonic distortion of the achieved motion (harmonics 2–5 over the fundamental).
    pub thd: f64,
}

/// Amplitude, phase and THD of `actual` vs `reference` at `f`.
pub(crate) fn sine_figures(t: &[f64], reference: &[f64], actual: &[f64], f: f64) -> SineFigures {
    let (ar, pr) = fit_sine(t, reference, f);
    let (aa, pa) = fit_sine(t, actual, f);
    let mut h2 = 0.0;
    for k in 2..=5 {
        let (ak, _) = fit_sine(t, actual, f * k as f64);
        h2 += ak * ak;
    }
    let mut dp = (pa - pr).to_degrees();
    while dp > 180.0 {
        dp -= 360.0;
    }
    while dp < -180.0 {
        dp += 360.0;
    }
    SineFigures {
        frequency: f,
        amplitude_error: aa / ar.max(1e-300) - 1.0,
        phase_error_deg: dp,
        thd: h2.sqrt() / aa.max(1e-300),
    }
}

/// Achieved vs reference acceleration PSD over a band.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PsdFigures {
    /// Mean of 10·log10(achieved/reference) over the band's lines, dB.
    pub mean_db: f64,
    /// Largest |10·log10(achieved/reference)| over the band's lines, dB.
    pub max_abs_db: f64,
    /// Achieved / reference RMS over the band.
    pub rms_ratio: f64,
}

/// PSD comparison of two acceleration series at `fs` over `band`, Welch with `nseg`-point
/// segments.
pub(crate) fn psd_figures(
    reference: &[f64],
    actual: &[f64],
    fs: f64,
    band: (f64, f64),
    nseg: usize,
) -> PsdFigures {
    let (f, pr) = welch_psd(reference, fs, nseg);
    let (_, pa) = welch_psd(actual, fs, nseg);
    let (mut sum, mut max, mut n, mut er, mut ea) = (0.0, 0.0f64, 0, 0.0, 0.0);
    for ((fi, r), a) in f.iter().zip(&pr).zip(&pa) {
        if *fi >= band.0 && *fi <= band.1 && *r > 0.0 && *a > 0.0 {
            let d = 10.0 * (a / r).log10();
            sum += d;
            max = max.max(d.abs());
            n += 1;
            er += r;
            ea += a;
        }
    }
    PsdFigures {
        mean_db: if n > 0 { sum / n as f64 } else { f64::NAN },
        max_abs_db: max,
        rms_ratio: (ea / er.max(1e-300)).sqrt(),
    }
}

/// Acceleration by second differences of a uniformly sampled displacement.
pub(crate) fn second_difference(x: &[f64], dt: f64) -> Vec<f64> {
    x.windows(3)
        .map(|w| (w[2] - 2.0 * w[1] + w[0]) / (dt * dt))
        .collect()
}
