//! Signal generation for test profiles: analytic sine and logarithmic sweep, and sampled
//! signals (random from a PSD, half-sine shock, processed time histories) with the numerics
//! they need — the seeded noise generator ([`Noise`], also the drive synthesis' and the
//! simulated sensors'), real FFTs (realfft), Butterworth biquads and integration with
//! baseline correction. Everything here runs before motion (not real-time) except
//! `Signal::eval` and [`Noise`]'s draws, which are allocation-free.
// Negated comparisons reject NaN on purpose; the small dense solvers index by row and column.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use core::f64::consts::PI;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;
use realfft::num_complex::Complex;
use realfft::RealFftPlanner;

/// Standard gravity, m/s² per g.
pub const G: f64 = 9.80665;

/// The workspace's seeded noise: random-profile phases, the drive synthesis of identification
/// and random control, and the simulated sensors. Built once where its owner is built (a
/// profile channel, a controller, a plant), never in a cycle; a draw allocates nothing.
///
/// The generator is xoshiro256++ (`rand_xoshiro::Xoshiro256PlusPlus`), seeded by
/// `SeedableRng::seed_from_u64`, which rand_xoshiro expands through SplitMix64 as the
/// algorithm's authors recommend. Chosen because its output is fixed by the published
/// algorithm (rand_xoshiro tests it against the reference implementation's vectors) and the
/// Rand project keeps it portable — independent of platform, pointer width and endianness —
/// and value-stable (a change of output would be a breaking release); because it is among
/// the fastest generators of good statistical quality (no 128-bit multiply as `Pcg64`
/// needs); and because its 32-byte state is cloned without allocation.
///
/// Reproducibility: the same seed gives the same sequence of draws — so the same profile,
/// drive and sensor noise — on every run of the same build. [`Noise::uniform`] is the same on
/// every platform; [`Noise::normal`] is too, up to the rounding of the platform's `exp` and
/// `ln` in the ziggurat's rare edge cases, and is value-stable within rand_distr 0.6.x
/// (Cargo.lock pins the exact version).
#[derive(Clone, Debug)]
pub struct Noise(Xoshiro256PlusPlus);

impl Noise {
    /// Seeded generator.
    pub fn new(seed: u64) -> Self {
        Self(Xoshiro256PlusPlus::seed_from_u64(seed))
    }

    /// Uniform in [0, 1): rand's `StandardUniform`, the 53 high bits of one 64-bit draw.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        self.0.random::<f64>()
    }

    /// Standard normal: rand_distr's `StandardNormal` (ziggurat), about a quarter of the
    /// cost of Box–Muller's `ln`, `sqrt` and `cos` per sample (~6 ns against ~22 ns here),
    /// which the simulated plant draws some thirty times a millisecond.
    #[inline]
    pub fn normal(&mut self) -> f64 {
        self.0.sample(StandardNormal)
    }
}

/// A transform of a profile signal that could not run (the buffers disagree with the plan —
/// a defect, reported rather than turned into a silently wrong signal).
#[derive(Debug)]
pub struct TransformError(realfft::FftError);

impl core::fmt::Display for TransformError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "real FFT: {:?}", self.0)
    }
}

impl std::error::Error for TransformError {}

/// One-sided PSD by Welch's method (Hann window, 50 % overlap, segments of `nseg`, a power of
/// two): returns (frequencies, PSD in unit²/Hz).
pub fn welch_psd(x: &[f64], fs: f64, nseg: usize) -> (Vec<f64>, Vec<f64>) {
    let nseg = nseg.next_power_of_two().max(8);
    let win: Vec<f64> = (0..nseg)
        .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / nseg as f64).cos())
        .collect();
    let u: f64 = win.iter().map(|w| w * w).sum();
    let mut psd = vec![0.0; nseg / 2 + 1];
    // One plan and one set of buffers for every segment.
    let plan = RealFftPlanner::<f64>::new().plan_fft_forward(nseg);
    let mut frame = plan.make_input_vec();
    let mut lines = plan.make_output_vec();
    let mut scratch = plan.make_scratch_vec();
    let mut count = 0;
    let mut start = 0;
    while start + nseg <= x.len() {
        let seg = &x[start..start + nseg];
        start += nseg / 2;
        let mean = seg.iter().sum::<f64>() / nseg as f64;
        for ((f, v), w) in frame.iter_mut().zip(seg).zip(&win) {
            *f = (v - mean) * w;
        }
        // The buffers are the plan's own, so this cannot fail; a segment that did would be
        // left out of the average rather than counted as zeros.
        if plan
            .process_with_scratch(&mut frame, &mut lines, &mut scratch)
            .is_err()
        {
            continue;
        }
        for (k, (p, l)) in psd.iter_mut().zip(&lines).enumerate() {
            let one_sided = if k == 0 || k == nseg / 2 { 1.0 } else { 2.0 };
            *p += one_sided * l.norm_sqr() / (fs * u);
        }
        count += 1;
    }
    if count > 0 {
        psd.iter_mut().for_each(|p| *p /= count as f64);
    }
    let f = (0..=nseg / 2)
        .map(|k| k as f64 * fs / nseg as f64)
        .collect();
    (f, psd)
}

/// A PSD breakpoint table, interpolated log-log between breakpoints (straight lines in
/// dB/octave, as test standards draw them), zero outside the table.
#[derive(Clone, Debug, PartialEq)]
pub struct PsdTable {
    /// (frequency Hz, PSD unit²/Hz), frequencies strictly increasing, PSD > 0.
    pub points: Vec<(f64, f64)>,
}

impl PsdTable {
    /// The PSD at `f`.
    pub fn at(&self, f: f64) -> f64 {
        let p = &self.points;
        for w in p.windows(2) {
            let ((f0, s0), (f1, s1)) = (w[0], w[1]);
            if f >= f0 && f <= f1 {
                let k = (s1 / s0).ln() / (f1 / f0).ln();
                return s0 * (f / f0).powf(k);
            }
        }
        match p.as_slice() {
            [(f0, s0)] if (f - f0).abs() < 1e-12 => *s0,
            _ => 0.0,
        }
    }

    /// RMS over [lo, hi] by numeric integration, unit.
    #[cfg(test)]
    fn rms(&self, lo: f64, hi: f64) -> f64 {
        let n = 4000;
        let (a, b) = (lo.ln(), hi.ln());
        let mut s = 0.0;
        for i in 0..n {
            let f0 = (a + (b - a) * i as f64 / n as f64).exp();
            let f1 = (a + (b - a) * (i + 1) as f64 / n as f64).exp();
            s += 0.5 * (self.at(f0) + self.at(f1)) * (f1 - f0);
        }
        s.sqrt()
    }
}

/// A signal sampled at a fixed rate: displacement, velocity and acceleration, consistent.
#[derive(Clone, Debug, PartialEq)]
pub struct Sampled {
    /// Sample period, s.
    dt: f64,
    /// Displacement (m or rad).
    x: Vec<f64>,
    /// Velocity.
    v: Vec<f64>,
    /// Acceleration.
    pub a: Vec<f64>,
}

impl Sampled {
    /// Duration covered, s.
    pub(crate) fn duration(&self) -> f64 {
        self.x.len().saturating_sub(1) as f64 * self.dt
    }

    /// From a displacement series: velocity and acceleration by central differences.
    pub(crate) fn from_displacement(x: Vec<f64>, dt: f64) -> Self {
        let n = x.len();
        let d = |y: &[f64]| -> Vec<f64> {
            (0..n)
                .map(|i| {
                    if n < 2 {
                        0.0
                    } else if i == 0 {
                        (y[1] - y[0]) / dt
                    } else if i == n - 1 {
                        (y[n - 1] - y[n - 2]) / dt
                    } else {
                        (y[i + 1] - y[i - 1]) / (2.0 * dt)
                    }
                })
                .collect()
        };
        let v = d(&x);
        let a = d(&v);
        Self { dt, x, v, a }
    }

    /// Linear interpolation at `t` (0 outside the record). Allocation-free.
    #[inline]
    fn eval(&self, t: f64) -> (f64, f64, f64) {
        if !(t >= 0.0) || self.x.len() < 2 {
            return (0.0, 0.0, 0.0);
        }
        let s = t / self.dt;
        let i = s.floor() as usize;
        let f = s - i as f64;
        match (
            self.x.get(i..i + 2),
            self.v.get(i..i + 2),
            self.a.get(i..i + 2),
        ) {
            (Some(x), Some(v), Some(a)) => (lerp(x, f), lerp(v, f), lerp(a, f)),
            _ => (0.0, 0.0, 0.0),
        }
    }
}

#[inline]
fn lerp(p: &[f64], f: f64) -> f64 {
    match p {
        [a, b] => a + (b - a) * f,
        _ => 0.0,
    }
}

/// What one channel contributes to its DOF, as a function of time since its start.
#[derive(Clone, Debug, PartialEq)]
pub enum Signal {
    /// Sine dwell of displacement amplitude `amplitude` at `frequency` Hz with `phase` rad,
    /// lasting `duration` s (infinite: the whole profile).
    Sine {
        /// Displacement amplitude, m or rad.
        amplitude: f64,
        /// Hz.
        frequency: f64,
        /// rad.
        phase: f64,
        /// s.
        duration: f64,
    },
    /// Logarithmic sweep from `f0` to `f1` over `duration` s; `constant_acceleration` makes
    /// `amplitude` an acceleration amplitude (displacement = a/ω²), else a displacement.
    Sweep {
        /// Amplitude (displacement, or acceleration when `constant_acceleration`).
        amplitude: f64,
        /// Start frequency, Hz.
        f0: f64,
        /// End frequency, Hz.
        f1: f64,
        /// s.
        duration: f64,
        /// Amplitude is an acceleration.
        constant_acceleration: bool,
    },
    /// Pre-computed samples.
    Sampled(Sampled),
}

impl Signal {
    /// Duration of the signal, s.
    pub(crate) fn duration(&self) -> f64 {
        match self {
            Signal::Sine { duration, .. } | Signal::Sweep { duration, .. } => *duration,
            Signal::Sampled(s) => s.duration(),
        }
    }

    /// (displacement, velocity, acceleration) at `t` s after the channel's start; zero
    /// before 0 and after the end. Allocation-free.
    #[inline]
    pub(crate) fn eval(&self, t: f64) -> (f64, f64, f64) {
        if !(t >= 0.0) || t > self.duration() {
            return (0.0, 0.0, 0.0);
        }
        match self {
            Signal::Sine {
                amplitude,
                frequency,
                phase,
                ..
            } => {
                let w = 2.0 * PI * frequency;
                let (s, c) = (w * t + phase).sin_cos();
                (amplitude * s, amplitude * w * c, -amplitude * w * w * s)
            }
            Signal::Sweep {
                amplitude,
                f0,
                f1,
                duration,
                constant_acceleration,
            } => {
                let w0 = 2.0 * PI * f0;
                let c = (f1 / f0).ln() / duration;
                let w = w0 * (c * t).exp();
                let phi = if c.abs() < 1e-12 {
                    w0 * t
                } else {
                    w0 / c * ((c * t).exp() - 1.0)
                };
                let (s, co) = phi.sin_cos();
                let wd = c * w;
                // x = A(t) sin φ, with A constant or a/ω(t)² (then Ȧ = −2cA, Ä = 4c²A).
                let (a, ad, add) = if *constant_acceleration {
                    let a = amplitude / (w * w);
                    (a, -2.0 * c * a, 4.0 * c * c * a)
                } else {
                    (*amplitude, 0.0, 0.0)
                };
                (
                    a * s,
                    ad * s + a * w * co,
                    add * s + 2.0 * ad * w * co + a * wd * co - a * w * w * s,
                )
            }
            Signal::Sampled(sm) => sm.eval(t),
        }
    }
}

/// Random acceleration with one-sided PSD `psd` (unit²/Hz) over `band`, `duration` s at
/// `fs`, by frequency-domain synthesis with uniform random phases drawn from [`Noise`] seeded
/// with `seed` (one phase per line below Nyquist, inside the band or not, so the band does
/// not shift the phases): the amplitude spectrum is exactly the PSD's, the process Gaussian.
/// Displacement and velocity by exact division by (iω)² and iω, so all three are consistent
/// and free of drift. The three records are inverse real FFTs of one planned length.
pub fn random(
    psd: &PsdTable,
    band: (f64, f64),
    duration: f64,
    fs: f64,
    seed: u64,
) -> Result<Sampled, TransformError> {
    let n = ((duration * fs).ceil() as usize + 1)
        .next_power_of_two()
        .max(16);
    let df = fs / n as f64;
    let mut rng = Noise::new(seed);
    let plan = RealFftPlanner::<f64>::new().plan_fft_inverse(n);
    // Lines 0…n/2 of A, V and X; DC and Nyquist stay zero.
    let mut spec = [
        plan.make_input_vec(),
        plan.make_input_vec(),
        plan.make_input_vec(),
    ];
    for k in 1..n / 2 {
        let f = k as f64 * df;
        let phase = 2.0 * PI * rng.uniform();
        if f < band.0 || f > band.1 {
            continue;
        }
        // n/2 · √(2 S Δf) per line, and the inverse's 1/n: ½ √(2 S Δf).
        let amp = 0.5 * (2.0 * psd.at(f) * df).sqrt();
        let a = Complex::from_polar(amp, phase);
        let w = 2.0 * PI * f;
        // A, V = A/(iω), X = −A/ω².
        let vals = [a, Complex::new(a.im / w, -a.re / w), -a / (w * w)];
        for (s, v) in spec.iter_mut().zip(vals) {
            if let Some(c) = s.get_mut(k) {
                *c = v;
            }
        }
    }
    let m = (duration * fs).ceil() as usize + 1;
    let mut scratch = plan.make_scratch_vec();
    let mut out = [Vec::new(), Vec::new(), Vec::new()];
    for (o, s) in out.iter_mut().zip(spec.iter_mut()) {
        let mut t = plan.make_output_vec();
        plan.process_with_scratch(s, &mut t, &mut scratch)
            .map_err(TransformError)?;
        t.truncate(m);
        *o = t;
    }
    let [a, v, x] = out;
    Ok(Sampled {
        dt: 1.0 / fs,
        x,
        v,
        a,
    })
}

/// Second-order section, direct form II transposed.
#[derive(Clone, Copy, Debug)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
}

impl Biquad {
    /// Butterworth (Q = 1/√2) low- or high-pass at `fc` by the bilinear transform.
    fn butterworth(fc: f64, fs: f64, high: bool) -> Self {
        let w = 2.0 * PI * fc / fs;
        let (s, c) = w.sin_cos();
        let alpha = s / (2.0 * core::f64::consts::FRAC_1_SQRT_2);
        let a0 = 1.0 + alpha;
        let b = if high {
            [(1.0 + c) / 2.0, -(1.0 + c), (1.0 + c) / 2.0]
        } else {
            [(1.0 - c) / 2.0, 1.0 - c, (1.0 - c) / 2.0]
        };
        Self {
            b: [b[0] / a0, b[1] / a0, b[2] / a0],
            a: [-2.0 * c / a0, (1.0 - alpha) / a0],
        }
    }

    fn run(&self, x: &mut [f64]) {
        let (mut z1, mut z2) = (0.0, 0.0);
        for v in x.iter_mut() {
            let y = self.b[0] * *v + z1;
            z1 = self.b[1] * *v - self.a[0] * y + z2;
            z2 = self.b[2] * *v - self.a[1] * y;
            *v = y;
        }
    }
}

/// Zero-phase (forward–backward) Butterworth band-pass [lo, hi] Hz: a second-order high-pass
/// and low-pass, run twice (fourth order in magnitude, no phase shift).
pub(crate) fn band_pass(x: &mut [f64], fs: f64, lo: f64, hi: f64) {
    let hp = Biquad::butterworth(lo, fs, true);
    let lp = Biquad::butterworth(hi.min(0.45 * fs), fs, false);
    for _ in 0..2 {
        hp.run(x);
        lp.run(x);
        x.reverse();
    }
}

/// Least-squares polynomial of degree `deg` (≤ 2) in t removed from `y`.
fn detrend(y: &mut [f64], dt: f64, deg: usize) {
    let n = y.len();
    if n <= deg {
        return;
    }
    let k = deg + 1;
    let mut ata = [[0.0; 3]; 3];
    let mut aty = [0.0; 3];
    let tn = (n - 1) as f64 * dt;
    for (i, v) in y.iter().enumerate() {
        let t = i as f64 * dt / tn.max(1e-12);
        let p = [1.0, t, t * t];
        for r in 0..k {
            aty[r] += p[r] * v;
            for c in 0..k {
                ata[r][c] += p[r] * p[c];
            }
        }
    }
    // Gaussian elimination on the k×k normal equations.
    let mut m = ata;
    let mut b = aty;
    for col in 0..k {
        let piv = m[col][col];
        if piv.abs() < 1e-300 {
            return;
        }
        for r in col + 1..k {
            let f = m[r][col] / piv;
            for c in col..k {
                m[r][c] -= f * m[col][c];
            }
            b[r] -= f * b[col];
        }
    }
    let mut coef = [0.0; 3];
    for r in (0..k).rev() {
        let mut s = b[r];
        for c in r + 1..k {
            s -= m[r][c] * coef[c];
        }
        coef[r] = s / m[r][r];
    }
    for (i, v) in y.iter_mut().enumerate() {
        let t = i as f64 * dt / tn.max(1e-12);
        *v -= coef[0] + coef[1] * t + coef[2] * t * t;
    }
}

/// Trapezoidal cumulative integral starting at 0.
fn integrate(y: &[f64], dt: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(y.len());
    let mut s = 0.0;
    let mut prev = None;
    for v in y {
        if let Some(p) = prev {
            s += 0.5 * (p + v) * dt;
        }
        out.push(s);
        prev = Some(*v);
    }
    out
}

/// Acceleration → displacement the way earthquake and shock records are processed:
/// integrate to velocity, remove its linear baseline, integrate to displacement, remove its
/// quadratic baseline; velocity and acceleration then follow from the corrected
/// displacement, so the three stay consistent and the motion ends where it began.
pub(crate) fn double_integrate(a: &[f64], dt: f64) -> Sampled {
    let mut v = integrate(a, dt);
    detrend(&mut v, dt, 1);
    let mut x = integrate(&v, dt);
    detrend(&mut x, dt, 2);
    // Pin both ends to zero with a cosine taper over the first and last 2 % of the record.
    let n = x.len();
    let m = (n / 50).max(1);
    for i in 0..m.min(n) {
        let w = 0.5 - 0.5 * (PI * i as f64 / m as f64).cos();
        x[i] *= w;
        x[n - 1 - i] *= w;
    }
    Sampled::from_displacement(x, dt)
}

/// A half-sine acceleration pulse of `peak` over `width` s, starting `lead` s into the
/// record, with the shaker's usual compensation: opposite half-sine pulses of
/// `ratio`·`peak`, each carrying half the main pulse's velocity change, immediately before
/// and after it, so velocity and displacement return to zero.
pub(crate) fn half_sine_shock(peak: f64, width: f64, ratio: f64, fs: f64) -> Sampled {
    let wc = width / (2.0 * ratio);
    let total = wc + width + wc;
    let n = (total * fs).ceil() as usize + 1;
    let dt = 1.0 / fs;
    let a: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 * dt;
            if t < wc {
                -ratio * peak * (PI * t / wc).sin()
            } else if t < wc + width {
                peak * (PI * (t - wc) / width).sin()
            } else if t <= total {
                -ratio * peak * (PI * (t - wc - width) / wc).sin()
            } else {
                0.0
            }
        })
        .collect();
    let v = integrate(&a, dt);
    let x = integrate(&v, dt);
    Sampled { dt, x, v, a }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_reproducible_and_standard() {
        let (mut a, mut b, mut c) = (Noise::new(7), Noise::new(7), Noise::new(8));
        let (mut same, mut differ) = (true, false);
        for _ in 0..100 {
            let (x, y, z) = (a.uniform(), b.uniform(), c.uniform());
            same &= x == y;
            differ |= x != z;
            assert!((0.0..1.0).contains(&x));
        }
        assert!(same && differ);
        let m = 200_000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..m {
            let v = a.normal();
            s1 += v;
            s2 += v * v;
        }
        let (mean, var) = (s1 / m as f64, s2 / m as f64);
        // 5 standard errors: 5/√m and 5·√2/√m.
        assert!(
            mean.abs() < 0.012 && (var - 1.0).abs() < 0.016,
            "{mean} {var}"
        );
    }

    #[test]
    fn random_is_the_inverse_transform_of_its_lines() {
        // One line at 10 Hz: the record is a cosine of the line's amplitude and phase.
        let psd = PsdTable {
            points: vec![(9.0, 0.01), (11.0, 0.01)],
        };
        let (fs, d) = (64.0, 63.0 / 64.0);
        let s = random(&psd, (9.9, 10.1), d, fs, 3).unwrap();
        let n = 64;
        let df = fs / n as f64;
        let mut rng = Noise::new(3);
        let phase = (1..n / 2).map(|_| 2.0 * PI * rng.uniform()).nth(9).unwrap();
        let amp = (2.0 * 0.01 * df).sqrt();
        for (i, a) in s.a.iter().enumerate() {
            let want = amp * (2.0 * PI * 10.0 * i as f64 / fs + phase).cos();
            assert!((a - want).abs() < 1e-12 * amp, "{i}: {a} vs {want}");
        }
        assert_eq!(s.a, random(&psd, (9.9, 10.1), d, fs, 3).unwrap().a);
    }

    #[test]
    fn random_matches_its_psd_rms() {
        let psd = PsdTable {
            points: vec![(5.0, 0.01), (50.0, 0.01)],
        };
        let s = random(&psd, (5.0, 50.0), 20.0, 500.0, 7).unwrap();
        let rms = (s.a.iter().map(|v| v * v).sum::<f64>() / s.a.len() as f64).sqrt();
        let want = psd.rms(5.0, 50.0);
        assert!((rms / want - 1.0).abs() < 0.05, "{rms} vs {want}");
    }

    #[test]
    fn sweep_derivatives_match_finite_differences() {
        let s = Signal::Sweep {
            amplitude: 2.0,
            f0: 1.0,
            f1: 10.0,
            duration: 5.0,
            constant_acceleration: true,
        };
        let h = 1e-5;
        for t in [0.3, 1.7, 4.2] {
            let (_, v, a) = s.eval(t);
            let (xp, vp, _) = s.eval(t + h);
            let (xm, vm, _) = s.eval(t - h);
            assert!((v - (xp - xm) / (2.0 * h)).abs() < 1e-5 * v.abs().max(1e-3));
            assert!((a - (vp - vm) / (2.0 * h)).abs() < 1e-4 * a.abs().max(1e-2));
        }
    }

    #[test]
    fn shock_returns_to_rest() {
        let s = half_sine_shock(G, 0.02, 0.25, 2000.0);
        let v_end = s.v.last().copied().unwrap_or(1.0);
        let x_end = s.x.last().copied().unwrap_or(1.0);
        assert!(v_end.abs() < 1e-3, "{v_end}");
        assert!(x_end.abs() < 1e-4, "{x_end}");
    }
}
