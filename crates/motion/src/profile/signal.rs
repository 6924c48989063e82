//! Signal generation for test profiles: analytic sine and logarithmic sweep, and sampled
// Negated comparisons reject NaN on purpose; the small dense solvers index by row and column.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]
//! signals (random from a PSD, half-sine shock, processed time histories) with the numerics
//! they need — a seeded PRNG, a radix-2 FFT, Butterworth biquads and integration with
//! baseline correction. Everything here runs before motion (not real-time) except
//! [`Signal::eval`], which is allocation-free.

use core::f64::consts::PI;

/// Standard gravity, m/s² per g.
pub const G: f64 = 9.80665;

/// SplitMix64: a small, seeded, portable PRNG (deterministic across platforms).
#[derive(Clone, Copy, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// Seeded generator.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
    }
}

/// In-place iterative radix-2 FFT of (re, im); `inverse` uses e^{+i} and divides by n.
/// The length must be a power of two (callers pad).
pub fn fft(re: &mut [f64], im: &mut [f64], inverse: bool) {
    let n = re.len().min(im.len());
    if n < 2 || !n.is_power_of_two() {
        return;
    }
    let mut j = 0usize;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let sign = if inverse { 1.0 } else { -1.0 };
    let mut len = 2;
    while len <= n {
        let ang = sign * 2.0 * PI / len as f64;
        let (wr, wi) = (ang.cos(), ang.sin());
        for start in (0..n).step_by(len) {
            let (mut cr, mut ci) = (1.0, 0.0);
            for k in 0..len / 2 {
                let (a, b) = (start + k, start + k + len / 2);
                let (xr, xi) = (re[b] * cr - im[b] * ci, re[b] * ci + im[b] * cr);
                re[b] = re[a] - xr;
                im[b] = im[a] - xi;
                re[a] += xr;
                im[a] += xi;
                let t = cr * wr - ci * wi;
                ci = cr * wi + ci * wr;
                cr = t;
            }
        }
        len <<= 1;
    }
    if inverse {
        let s = 1.0 / n as f64;
        re.iter_mut().chain(im.iter_mut()).for_each(|v| *v *= s);
    }
}

/// One-sided PSD by Welch's method (Hann window, 50 % overlap, segments of `nseg`, a power of
/// two): returns (frequencies, PSD in unit²/Hz).
pub fn welch_psd(x: &[f64], fs: f64, nseg: usize) -> (Vec<f64>, Vec<f64>) {
    let nseg = nseg.next_power_of_two().max(8);
    let win: Vec<f64> = (0..nseg)
        .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / nseg as f64).cos())
        .collect();
    let u: f64 = win.iter().map(|w| w * w).sum();
    let mut psd = vec![0.0; nseg / 2 + 1];
    let mut count = 0;
    let mut start = 0;
    while start + nseg <= x.len() {
        let seg = &x[start..start + nseg];
        let mean = seg.iter().sum::<f64>() / nseg as f64;
        let mut re: Vec<f64> = seg.iter().zip(&win).map(|(v, w)| (v - mean) * w).collect();
        let mut im = vec![0.0; nseg];
        fft(&mut re, &mut im, false);
        for (k, p) in psd.iter_mut().enumerate() {
            let m = re[k] * re[k] + im[k] * im[k];
            let one_sided = if k == 0 || k == nseg / 2 { 1.0 } else { 2.0 };
            *p += one_sided * m / (fs * u);
        }
        count += 1;
        start += nseg / 2;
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
    pub fn rms(&self, lo: f64, hi: f64) -> f64 {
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
    pub dt: f64,
    /// Displacement (m or rad).
    pub x: Vec<f64>,
    /// Velocity.
    pub v: Vec<f64>,
    /// Acceleration.
    pub a: Vec<f64>,
}

impl Sampled {
    /// Duration covered, s.
    pub fn duration(&self) -> f64 {
        self.x.len().saturating_sub(1) as f64 * self.dt
    }

    /// From a displacement series: velocity and acceleration by central differences.
    pub fn from_displacement(x: Vec<f64>, dt: f64) -> Self {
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
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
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
    pub fn duration(&self) -> f64 {
        match self {
            Signal::Sine { duration, .. } | Signal::Sweep { duration, .. } => *duration,
            Signal::Sampled(s) => s.duration(),
        }
    }

    /// (displacement, velocity, acceleration) at `t` s after the channel's start; zero
    /// before 0 and after the end. Allocation-free.
    #[inline]
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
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
/// `fs`, by frequency-domain synthesis with uniform random phases (seeded): the amplitude
/// spectrum is exactly the PSD's, the process Gaussian. Displacement and velocity by exact
/// division by (iω)² and iω, so all three are consistent and free of drift.
pub fn random(psd: &PsdTable, band: (f64, f64), duration: f64, fs: f64, seed: u64) -> Sampled {
    let n = ((duration * fs).ceil() as usize + 1)
        .next_power_of_two()
        .max(16);
    let df = fs / n as f64;
    let mut rng = SplitMix64::new(seed);
    let mut spec = [
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
    ];
    for k in 1..n / 2 {
        let f = k as f64 * df;
        let phase = 2.0 * PI * rng.uniform();
        if f < band.0 || f > band.1 {
            continue;
        }
        let amp = (2.0 * psd.at(f) * df).sqrt() * n as f64 / 2.0;
        let (s, c) = phase.sin_cos();
        let (ar, ai) = (amp * c, amp * s);
        let w = 2.0 * PI * f;
        // A, V = A/(iω), X = −A/ω².
        let vals = [(ar, ai), (ai / w, -ar / w), (-ar / (w * w), -ai / (w * w))];
        for (j, (r, i)) in vals.iter().enumerate() {
            spec[2 * j][k] = *r;
            spec[2 * j + 1][k] = *i;
            spec[2 * j][n - k] = *r;
            spec[2 * j + 1][n - k] = -*i;
        }
    }
    let [mut ar, mut ai, mut vr, mut vi, mut xr, mut xi] = spec;
    fft(&mut ar, &mut ai, true);
    fft(&mut vr, &mut vi, true);
    fft(&mut xr, &mut xi, true);
    let m = (duration * fs).ceil() as usize + 1;
    ar.truncate(m);
    vr.truncate(m);
    xr.truncate(m);
    Sampled {
        dt: 1.0 / fs,
        x: xr,
        v: vr,
        a: ar,
    }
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
pub fn band_pass(x: &mut [f64], fs: f64, lo: f64, hi: f64) {
    let hp = Biquad::butterworth(lo, fs, true);
    let lp = Biquad::butterworth(hi.min(0.45 * fs), fs, false);
    for _ in 0..2 {
        hp.run(x);
        lp.run(x);
        x.reverse();
    }
}

/// Least-squares polynomial of degree `deg` (≤ 2) in t removed from `y`.
pub fn detrend(y: &mut [f64], dt: f64, deg: usize) {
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
pub fn integrate(y: &[f64], dt: f64) -> Vec<f64> {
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
pub fn double_integrate(a: &[f64], dt: f64) -> Sampled {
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
pub fn half_sine_shock(peak: f64, width: f64, ratio: f64, fs: f64) -> Sampled {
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
    fn fft_round_trip() {
        let mut re: Vec<f64> = (0..64).map(|i| (i as f64 * 0.3).sin()).collect();
        let orig = re.clone();
        let mut im = vec![0.0; 64];
        fft(&mut re, &mut im, false);
        fft(&mut re, &mut im, true);
        for (a, b) in re.iter().zip(&orig) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn random_matches_its_psd_rms() {
        let psd = PsdTable {
            points: vec![(5.0, 0.01), (50.0, 0.01)],
        };
        let s = random(&psd, (5.0, 50.0), 20.0, 500.0, 7);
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
