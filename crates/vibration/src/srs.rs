//! Shock (acceleration) response spectra: the peak absolute acceleration of a 5 %-damped
//! single-degree-of-freedom oscillator on the base motion, per natural frequency (maximax,
//! ISO 18431-4), by Smallwood's ramp-invariant recursive filter (exact for a base
//! acceleration that is linear between samples).
//!
//! Not real-time safe: a report figure, computed after a run.

/// Damping ratio of the reported spectra.
pub const DAMPING: f64 = 0.05;

/// Fractions of an octave between the reported natural frequencies.
pub const PER_OCTAVE: f64 = 6.0;

/// Natural frequencies from `lo` to `hi` Hz, `per_octave` to the octave (`lo · 2^(k/n)`,
/// the last at or below `hi`).
pub fn frequencies(lo: f64, hi: f64, per_octave: f64) -> Vec<f64> {
    let mut v = Vec::new();
    if !(lo > 0.0 && hi >= lo && per_octave > 0.0) {
        return v;
    }
    let mut k = 0.0;
    loop {
        let f = lo * (2f64).powf(k / per_octave);
        if f > hi * (1.0 + 1e-12) || v.len() >= 1000 {
            return v;
        }
        v.push(f);
        k += 1.0;
    }
}

/// The recursive filter's coefficients for natural frequency `fn_hz`, damping `zeta`, sample
/// rate `fs`: y_i = b0 x_i + b1 x_{i−1} + b2 x_{i−2} + a1 y_{i−1} + a2 y_{i−2}.
pub fn coefficients(fn_hz: f64, zeta: f64, fs: f64) -> ([f64; 3], [f64; 2]) {
    let wn = 2.0 * core::f64::consts::PI * fn_hz;
    let wd = wn * (1.0 - zeta * zeta).sqrt();
    let t = 1.0 / fs;
    let e = (-zeta * wn * t).exp();
    let k = wd * t;
    let (c, s) = (e * k.cos(), e * k.sin());
    let sp = s / k;
    ([1.0 - sp, 2.0 * (sp - c), e * e - sp], [2.0 * c, -e * e])
}

/// Absolute acceleration of the oscillator on base acceleration `x` (at rest before).
pub fn response(x: &[f64], fn_hz: f64, zeta: f64, fs: f64) -> Vec<f64> {
    let (b, a) = coefficients(fn_hz, zeta, fs);
    let (mut x1, mut x2, mut y1, mut y2) = (0.0, 0.0, 0.0, 0.0);
    x.iter()
        .map(|&xi| {
            let y = b[0] * xi + b[1] * x1 + b[2] * x2 + a[0] * y1 + a[1] * y2;
            (x2, x1, y2, y1) = (x1, xi, y1, y);
            y
        })
        .collect()
}

/// Maximax SRS of `x` at each of `freqs`: max |response|.
pub fn srs(x: &[f64], freqs: &[f64], zeta: f64, fs: f64) -> Vec<f64> {
    freqs
        .iter()
        .map(|&f| {
            response(x, f, zeta, fs)
                .iter()
                .fold(0.0, |m: f64, v| m.max(v.abs()))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Independent: the oscillator's ODE in relative displacement, z̈ + 2ζω ż + ω² z = −a(t),
    /// by classical Runge–Kutta at `sub` steps per sample with the base acceleration linear
    /// between samples; absolute acceleration −(2ζω ż + ω² z).
    fn rk4(x: &[f64], fn_hz: f64, zeta: f64, fs: f64, sub: usize) -> Vec<f64> {
        let w = 2.0 * core::f64::consts::PI * fn_hz;
        let h = 1.0 / (fs * sub as f64);
        let f = |z: f64, v: f64, a: f64| (v, -2.0 * zeta * w * v - w * w * z - a);
        let (mut z, mut v) = (0.0, 0.0);
        let mut out = vec![0.0; x.len()];
        out[0] = 0.0;
        for i in 1..x.len() {
            for j in 0..sub {
                let a = |s: f64| x[i - 1] + (x[i] - x[i - 1]) * s;
                let (s0, s1) = (j as f64 / sub as f64, (j + 1) as f64 / sub as f64);
                let sm = 0.5 * (s0 + s1);
                let k1 = f(z, v, a(s0));
                let k2 = f(z + 0.5 * h * k1.0, v + 0.5 * h * k1.1, a(sm));
                let k3 = f(z + 0.5 * h * k2.0, v + 0.5 * h * k2.1, a(sm));
                let k4 = f(z + h * k3.0, v + h * k3.1, a(s1));
                z += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
                v += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
            }
            out[i] = -(2.0 * zeta * w * v + w * w * z);
        }
        out
    }

    #[test]
    fn the_ramp_invariant_filter_matches_an_rk4_integration_of_the_oscillator() {
        let fs = 1000.0;
        // A record-like input: a few tones and a decaying pulse, starting at zero.
        let x: Vec<f64> = (0..4000)
            .map(|i| {
                let t = i as f64 / fs;
                let w = |f: f64| (2.0 * core::f64::consts::PI * f * t).sin();
                (t * 2.0).min(1.0) * (3.0 * w(1.7) + 2.0 * w(7.3) + 1.0 * w(23.0) + 0.5 * w(61.0))
                    + 5.0 * (-(t - 1.2).powi(2) / 0.001).exp()
            })
            .collect();
        for f in [1.0, 4.0, 10.0, 31.5, 100.0] {
            let a = response(&x, f, DAMPING, fs);
            let b = rk4(&x, f, DAMPING, fs, 50);
            let peak = b.iter().fold(0.0, |m: f64, v| m.max(v.abs()));
            let worst = a
                .iter()
                .zip(&b)
                .fold(0.0, |m: f64, (p, q)| m.max((p - q).abs()));
            // Sample by sample within 1e-6 of the peak response.
            assert!(worst < 1e-6 * peak, "{f} Hz: {worst} of {peak}");
            let s = srs(&x, &[f], DAMPING, fs)[0];
            assert!((s / peak - 1.0).abs() < 1e-6, "{f} Hz: {s} vs {peak}");
        }
    }

    #[test]
    fn a_long_sine_at_resonance_gives_the_quality_factor() {
        // Steady state at f = f_n: |H| = sqrt(1 + (2ζ)²) / (2ζ) = 10.05 at ζ = 0.05.
        let fs = 1000.0;
        let x: Vec<f64> = (0..20000)
            .map(|i| (2.0 * core::f64::consts::PI * 10.0 * i as f64 / fs).sin())
            .collect();
        let s = srs(&x, &[10.0], DAMPING, fs)[0];
        let q = (1.0f64 + 0.01).sqrt() / 0.1;
        assert!((s / q - 1.0).abs() < 2e-3, "{s} vs {q}");
    }

    #[test]
    fn frequencies_are_sixth_octaves_within_the_band() {
        let f = frequencies(1.5, 30.0, 6.0);
        assert!((f[0] - 1.5).abs() < 1e-12 && (f[6] - 3.0).abs() < 1e-12);
        assert!(f
            .last()
            .is_some_and(|&l| l <= 30.0 && l * 2f64.powf(1.0 / 6.0) > 30.0));
    }
}
