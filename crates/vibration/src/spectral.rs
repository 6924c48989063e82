//! Spectral numerics of the vibration controller: a planned radix-2 complex FFT (allocation-
//! free after planning), the analysis and synthesis windows, and Welch accumulators of the
//! 6×6 cross-spectral matrices that the FRF estimator and the random controller use.
//!
//! Conventions: one-sided spectral densities in unit²/Hz; a frame of `n` samples at `fs`
//! has lines k = 0…n/2 at k·fs/n. `C` is `nalgebra::Complex<f64>`.

use core::f64::consts::PI;
use shaketable_kinematics::nalgebra::{Complex, Matrix6, Vector6};

/// Complex sample.
pub type C = Complex<f64>;
/// 6×6 complex matrix (a cross-spectral density or an FRF at one line).
pub type CMatrix6 = Matrix6<C>;
/// Complex 6-vector (one line of six spectra).
pub type CVector6 = Vector6<C>;

/// Why a spectral plan could not be made.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum SpectralError {
    /// No plan for frames of `n` points: the FFT plans powers of two from `min` to `max`.
    FrameLength {
        /// The frame length asked for.
        n: usize,
        /// Shortest plan.
        min: usize,
        /// Longest plan.
        max: usize,
    },
}

impl core::fmt::Display for SpectralError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SpectralError::FrameLength { n, min, max } => write!(
                f,
                "frame length {n} is not a power of two between {min} and {max}"
            ),
        }
    }
}

impl std::error::Error for SpectralError {}

/// A planned in-place radix-2 FFT of one length (twiddles and bit reversal precomputed).
#[derive(Clone, Debug)]
pub struct Fft {
    n: usize,
    twiddle: Vec<C>,
    rev: Vec<usize>,
}

impl Fft {
    /// A plan for `n` points; `n` must be a power of two, 8 … 2²⁰.
    pub fn new(n: usize) -> Result<Self, SpectralError> {
        if !(8..=1 << 20).contains(&n) || !n.is_power_of_two() {
            return Err(SpectralError::FrameLength {
                n,
                min: 8,
                max: 1 << 20,
            });
        }
        let bits = n.trailing_zeros();
        let rev = (0..n)
            .map(|i| i.reverse_bits() >> (usize::BITS - bits))
            .collect();
        let twiddle = (0..n / 2)
            .map(|k| {
                let a = -2.0 * PI * k as f64 / n as f64;
                C::new(a.cos(), a.sin())
            })
            .collect();
        Ok(Self { n, twiddle, rev })
    }

    /// Length of the plan.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Always false (a plan has at least 8 points).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Forward transform X_k = Σ x_i e^{−2πjik/n}, in place. `buf` must have the plan's
    /// length (other lengths are left untouched). Allocation-free.
    pub fn forward(&self, buf: &mut [C]) {
        self.run(buf, false);
    }

    /// Inverse transform x_i = (1/n) Σ X_k e^{+2πjik/n}, in place. Allocation-free.
    pub fn inverse(&self, buf: &mut [C]) {
        self.run(buf, true);
        let s = 1.0 / self.n as f64;
        buf.iter_mut().for_each(|v| *v *= s);
    }

    fn run(&self, buf: &mut [C], inverse: bool) {
        let n = self.n;
        if buf.len() != n {
            return;
        }
        for (i, &j) in self.rev.iter().enumerate() {
            if i < j {
                buf.swap(i, j);
            }
        }
        let mut len = 2;
        while len <= n {
            let half = len / 2;
            let step = n / len;
            for chunk in buf.chunks_exact_mut(len) {
                let (lo, hi) = chunk.split_at_mut(half);
                for (k, (a, b)) in lo.iter_mut().zip(hi.iter_mut()).enumerate() {
                    let w = self
                        .twiddle
                        .get(k * step)
                        .copied()
                        .unwrap_or(C::new(1.0, 0.0));
                    let w = if inverse { w.conj() } else { w };
                    let t = *b * w;
                    *b = *a - t;
                    *a += t;
                }
            }
            len <<= 1;
        }
    }
}

/// Periodic Hann window of `n` points (the analysis window).
pub fn hann(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / n as f64).cos())
        .collect()
}

/// Sine window sin(π(i + ½)/n) of `n` points (the synthesis window): at 50 % overlap the
/// squares of two neighbours sum to one, so overlap-added independent frames keep a constant
/// variance.
pub fn sine_window(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| (PI * (i as f64 + 0.5) / n as f64).sin())
        .collect()
}

/// Scale from |FFT|² of a windowed frame to a one-sided PSD line (unit²/Hz): 2 / (fs Σw²)
/// (1 / (fs Σw²) at DC and Nyquist).
pub fn psd_scale(window: &[f64], fs: f64) -> f64 {
    let u: f64 = window.iter().map(|w| w * w).sum();
    2.0 / (fs * u.max(f64::MIN_POSITIVE))
}

/// Welch accumulator of the cross-spectral matrices of six inputs x and six outputs y over
/// frames: G_xx = Σ X Xᴴ, G_yx = Σ Y Xᴴ, G_yy = Σ Y Yᴴ per line (scaled to one-sided
/// densities when read).
#[derive(Clone, Debug)]
pub struct CrossSpectra {
    /// Frame length.
    pub n: usize,
    /// Sample rate, Hz.
    pub fs: f64,
    gxx: Vec<CMatrix6>,
    gyx: Vec<CMatrix6>,
    gyy: Vec<CMatrix6>,
    frames: usize,
    scale: f64,
}

impl CrossSpectra {
    /// Empty accumulators for frames of `n` at `fs` analysed with `window`.
    pub fn new(n: usize, fs: f64, window: &[f64]) -> Self {
        let lines = n / 2 + 1;
        Self {
            n,
            fs,
            gxx: vec![CMatrix6::zeros(); lines],
            gyx: vec![CMatrix6::zeros(); lines],
            gyy: vec![CMatrix6::zeros(); lines],
            frames: 0,
            scale: psd_scale(window, fs),
        }
    }

    /// Adds one frame's spectra (`x[d][k]`, `y[d][k]`: DOF d, line k, windowed FFTs).
    pub fn add(&mut self, x: &[Vec<C>; 6], y: &[Vec<C>; 6]) {
        for (k, ((gxx, gyx), gyy)) in self
            .gxx
            .iter_mut()
            .zip(self.gyx.iter_mut())
            .zip(self.gyy.iter_mut())
            .enumerate()
        {
            let xv = CVector6::from_fn(|d, _| x[d].get(k).copied().unwrap_or_default());
            let yv = CVector6::from_fn(|d, _| y[d].get(k).copied().unwrap_or_default());
            *gxx += xv * xv.adjoint();
            *gyx += yv * xv.adjoint();
            *gyy += yv * yv.adjoint();
        }
        self.frames += 1;
    }

    /// Frames accumulated.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Number of lines (n/2 + 1).
    pub fn lines(&self) -> usize {
        self.gxx.len()
    }

    /// Frequency of line `k`, Hz.
    pub fn frequency(&self, k: usize) -> f64 {
        k as f64 * self.fs / self.n as f64
    }

    fn density(&self, k: usize) -> f64 {
        let one_sided = if k == 0 || k == self.n / 2 { 0.5 } else { 1.0 };
        one_sided * self.scale / self.frames.max(1) as f64
    }

    /// Input cross-spectral density matrix at line `k`.
    pub fn gxx(&self, k: usize) -> CMatrix6 {
        self.gxx.get(k).copied().unwrap_or_else(CMatrix6::zeros) * C::from(self.density(k))
    }

    /// Output–input cross-spectral density matrix at line `k`.
    pub fn gyx(&self, k: usize) -> CMatrix6 {
        self.gyx.get(k).copied().unwrap_or_else(CMatrix6::zeros) * C::from(self.density(k))
    }

    /// Output cross-spectral density matrix at line `k`.
    pub fn gyy(&self, k: usize) -> CMatrix6 {
        self.gyy.get(k).copied().unwrap_or_else(CMatrix6::zeros) * C::from(self.density(k))
    }
}

/// Moore–Penrose inverse of a 6×6 complex matrix by SVD, singular values below
/// `rel_tol`·σ_max treated as zero. Returns the inverse and the condition number σ_max/σ_min
/// (infinite when truncated).
pub fn pinv6(m: &CMatrix6, rel_tol: f64) -> (CMatrix6, f64) {
    if !m.iter().all(|c| c.re.is_finite() && c.im.is_finite()) {
        return (CMatrix6::zeros(), f64::INFINITY);
    }
    let svd = m.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return (CMatrix6::zeros(), f64::INFINITY);
    };
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    if smax <= 0.0 {
        return (CMatrix6::zeros(), f64::INFINITY);
    }
    let mut sinv = Matrix6::<C>::zeros();
    let mut truncated = false;
    for i in 0..6 {
        let s = svd.singular_values.get(i).copied().unwrap_or(0.0);
        if let Some(e) = sinv.get_mut((i, i)) {
            if s > rel_tol * smax {
                *e = C::from(1.0 / s);
            } else {
                truncated = true;
            }
        }
    }
    let cond = if truncated {
        f64::INFINITY
    } else {
        smax / smin
    };
    (vt.adjoint() * sinv * u.adjoint(), cond)
}

#[cfg(test)]
#[allow(clippy::indexing_slicing, clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn fft_matches_a_direct_dft_and_round_trips() {
        let n = 64;
        let f = Fft::new(n).unwrap();
        let x: Vec<C> = (0..n)
            .map(|i| C::new((i as f64 * 0.37).sin() + 0.1 * i as f64, (i as f64).cos()))
            .collect();
        let mut y = x.clone();
        f.forward(&mut y);
        for k in 0..n {
            let d: C = (0..n)
                .map(|i| x[i] * C::from_polar(1.0, -2.0 * PI * (i * k) as f64 / n as f64))
                .sum();
            assert!((d - y[k]).norm() < 1e-10, "line {k}: {d} vs {}", y[k]);
        }
        f.inverse(&mut y);
        for i in 0..n {
            assert!((y[i] - x[i]).norm() < 1e-12);
        }
    }

    #[test]
    fn bad_lengths_are_refused() {
        assert!(Fft::new(1000).is_err());
        assert!(Fft::new(4).is_err());
        assert!(Fft::new(4096).is_ok());
    }

    #[test]
    fn sine_windows_overlap_to_unit_power() {
        let n = 128;
        let w = sine_window(n);
        for i in 0..n / 2 {
            assert!((w[i] * w[i] + w[i + n / 2] * w[i + n / 2] - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn pinv_inverts_a_well_conditioned_matrix() {
        let m = CMatrix6::from_fn(|i, j| {
            if i == j {
                C::new(2.0 + i as f64, 0.3)
            } else {
                C::new(0.1 * (i as f64 - j as f64), 0.05 * (i + j) as f64)
            }
        });
        let (inv, cond) = pinv6(&m, 1e-9);
        let e = (m * inv - CMatrix6::identity()).norm();
        assert!(e < 1e-12, "{e}");
        assert!(cond.is_finite() && cond > 1.0);
        let (z, c) = pinv6(&CMatrix6::zeros(), 1e-9);
        assert_eq!(z, CMatrix6::zeros());
        assert!(c.is_infinite());
    }
}
