//! Spectral numerics of the vibration controller: planned FFTs (rustfft for complex records,
//! realfft for the real frames of the loop — both allocation-free after planning), the
//! analysis and synthesis windows, and Welch accumulators of the 6×6 cross-spectral matrices
//! that the FRF estimator and the random controller use.
//!
//! Conventions: one-sided spectral densities in unit²/Hz; a frame of `n` samples at `fs`
//! has lines k = 0…n/2 at k·fs/n. `C` is `nalgebra::Complex<f64>`, which is
//! `num_complex::Complex<f64>` — the type rustfft and realfft work on, so spectra pass
//! between them without conversion.

use core::f64::consts::PI;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::FftPlanner;
use shaketable_kinematics::nalgebra::{Complex, Matrix6, Vector6};
use std::sync::Arc;

/// Complex sample.
pub type C = Complex<f64>;
/// 6×6 complex matrix (a cross-spectral density or an FRF at one line).
pub type CMatrix6 = Matrix6<C>;
/// Complex 6-vector (one line of six spectra).
pub(crate) type CVector6 = Vector6<C>;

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

/// Frame lengths stay powers of two, 8 … 2²⁰ (what the test files document and the
/// hand-written radix-2 transform accepted), although rustfft plans any length: the
/// frame-to-line arithmetic (hop n/2, lines n/2 + 1) and the configured limits stay as they
/// were.
fn check_length(n: usize) -> Result<(), SpectralError> {
    if !(8..=1 << 20).contains(&n) || !n.is_power_of_two() {
        return Err(SpectralError::FrameLength {
            n,
            min: 8,
            max: 1 << 20,
        });
    }
    Ok(())
}

/// A planned complex FFT of one length, forward and inverse (rustfft), with the scratch
/// buffer the transforms need allocated at planning time: [`Fft::forward`] and
/// [`Fft::inverse`] then allocate nothing (rustfft's own `process` would allocate its scratch
/// on every call).
#[derive(Clone)]
pub struct Fft {
    n: usize,
    forward: Arc<dyn rustfft::Fft<f64>>,
    inverse: Arc<dyn rustfft::Fft<f64>>,
    scratch: Vec<C>,
}

impl core::fmt::Debug for Fft {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Fft")
            .field("n", &self.n)
            .finish_non_exhaustive()
    }
}

impl Fft {
    /// A plan for `n` points; `n` must be a power of two, 8 … 2²⁰.
    pub fn new(n: usize) -> Result<Self, SpectralError> {
        check_length(n)?;
        let mut planner = FftPlanner::new();
        let forward = planner.plan_fft_forward(n);
        let inverse = planner.plan_fft_inverse(n);
        let len = forward
            .get_inplace_scratch_len()
            .max(inverse.get_inplace_scratch_len());
        Ok(Self {
            n,
            forward,
            inverse,
            scratch: vec![C::default(); len],
        })
    }

    /// Forward transform X_k = Σ x_i e^{−2πjik/n}, in place. `buf` must have the plan's
    /// length (other lengths are left untouched: rustfft would panic on them).
    /// Allocation-free.
    pub fn forward(&mut self, buf: &mut [C]) {
        if buf.len() == self.n {
            self.forward.process_with_scratch(buf, &mut self.scratch);
        }
    }

    /// Inverse transform x_i = (1/n) Σ X_k e^{+2πjik/n}, in place (rustfft does not scale;
    /// the 1/n is applied here). Allocation-free.
    pub fn inverse(&mut self, buf: &mut [C]) {
        if buf.len() == self.n {
            self.inverse.process_with_scratch(buf, &mut self.scratch);
            let s = 1.0 / self.n as f64;
            buf.iter_mut().for_each(|v| *v *= s);
        }
    }
}

/// A planned FFT of real frames (realfft: an n/2-point complex FFT and a twiddle pass, about
/// half the work of the complex transform), for the loop's analysis (real samples →
/// lines 0…n/2) and synthesis (lines 0…n/2 of a Hermitian spectrum → real samples). The
/// scratch is allocated at planning time; the transforms allocate nothing.
#[derive(Clone)]
pub struct RealFft {
    n: usize,
    forward: Arc<dyn RealToComplex<f64>>,
    inverse: Arc<dyn ComplexToReal<f64>>,
    scratch: Vec<C>,
}

impl core::fmt::Debug for RealFft {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("RealFft")
            .field("n", &self.n)
            .finish_non_exhaustive()
    }
}

impl RealFft {
    /// A plan for `n` real samples (n/2 + 1 lines); `n` must be a power of two, 8 … 2²⁰.
    pub fn new(n: usize) -> Result<Self, SpectralError> {
        check_length(n)?;
        let mut planner = RealFftPlanner::new();
        let forward = planner.plan_fft_forward(n);
        let inverse = planner.plan_fft_inverse(n);
        let len = forward.get_scratch_len().max(inverse.get_scratch_len());
        Ok(Self {
            n,
            forward,
            inverse,
            scratch: vec![C::default(); len],
        })
    }

    /// Length of the plan (real samples).
    pub(crate) fn len(&self) -> usize {
        self.n
    }

    /// Number of lines, n/2 + 1.
    fn lines(&self) -> usize {
        self.n / 2 + 1
    }

    /// Forward transform of `frame` (n samples) into `lines` (n/2 + 1): X_k = Σ x_i
    /// e^{−2πjik/n}, the lines 0…n/2 of the complex transform of the real frame. `frame` is
    /// used as working space and holds garbage afterwards. Other lengths leave `lines`
    /// untouched. Allocation-free.
    pub fn forward(&mut self, frame: &mut [f64], lines: &mut [C]) {
        if frame.len() != self.n || lines.len() != self.lines() {
            return;
        }
        // The lengths were checked above, so realfft has nothing left to refuse.
        let _ = self
            .forward
            .process_with_scratch(frame, lines, &mut self.scratch);
    }

    /// Inverse transform of `lines` (n/2 + 1 lines of a Hermitian spectrum) into `frame`
    /// (n samples): x_i = (1/n) Σ X_k e^{+2πjik/n} over the full spectrum the lines imply.
    /// The imaginary parts of DC and Nyquist are taken as zero (a real signal has none);
    /// `lines` is used as working space and holds garbage afterwards. Other lengths leave
    /// `frame` untouched. Allocation-free.
    pub fn inverse(&mut self, lines: &mut [C], frame: &mut [f64]) {
        if frame.len() != self.n || lines.len() != self.lines() {
            return;
        }
        // Zeroing them here is what realfft would do itself before reporting
        // `InputValues`; with the lengths checked above it then has nothing to report.
        for i in [0, self.n / 2] {
            if let Some(c) = lines.get_mut(i) {
                c.im = 0.0;
            }
        }
        let _ = self
            .inverse
            .process_with_scratch(lines, frame, &mut self.scratch);
        let s = 1.0 / self.n as f64;
        frame.iter_mut().for_each(|v| *v *= s);
    }
}

/// Periodic Hann window of `n` points (the analysis window).
pub(crate) fn hann(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / n as f64).cos())
        .collect()
}

/// Sine window sin(π(i + ½)/n) of `n` points (the synthesis window): at 50 % overlap the
/// squares of two neighbours sum to one, so overlap-added independent frames keep a constant
/// variance.
pub(crate) fn sine_window(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| (PI * (i as f64 + 0.5) / n as f64).sin())
        .collect()
}

/// Scale from |FFT|² of a windowed frame to a one-sided PSD line (unit²/Hz): 2 / (fs Σw²)
/// (1 / (fs Σw²) at DC and Nyquist).
pub(crate) fn psd_scale(window: &[f64], fs: f64) -> f64 {
    let u: f64 = window.iter().map(|w| w * w).sum();
    2.0 / (fs * u.max(f64::MIN_POSITIVE))
}

/// Welch accumulator of the cross-spectral matrices of six inputs x and six outputs y over
/// frames: G_xx = Σ X Xᴴ, G_yx = Σ Y Xᴴ, G_yy = Σ Y Yᴴ per line (scaled to one-sided
/// densities when read).
#[derive(Clone, Debug)]
pub(crate) struct CrossSpectra {
    /// Frame length.
    pub(crate) n: usize,
    /// Sample rate, Hz.
    pub(crate) fs: f64,
    gxx: Vec<CMatrix6>,
    gyx: Vec<CMatrix6>,
    gyy: Vec<CMatrix6>,
    frames: usize,
    scale: f64,
}

impl CrossSpectra {
    /// Empty accumulators for frames of `n` at `fs` analysed with `window`.
    pub(crate) fn new(n: usize, fs: f64, window: &[f64]) -> Self {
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
    pub(crate) fn add(&mut self, x: &[Vec<C>; 6], y: &[Vec<C>; 6]) {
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
    pub(crate) fn frames(&self) -> usize {
        self.frames
    }

    /// Number of lines (n/2 + 1).
    pub(crate) fn lines(&self) -> usize {
        self.gxx.len()
    }

    /// Frequency of line `k`, Hz.
    pub(crate) fn frequency(&self, k: usize) -> f64 {
        k as f64 * self.fs / self.n as f64
    }

    fn density(&self, k: usize) -> f64 {
        let one_sided = if k == 0 || k == self.n / 2 { 0.5 } else { 1.0 };
        one_sided * self.scale / self.frames.max(1) as f64
    }

    /// Input cross-spectral density matrix at line `k`.
    pub(crate) fn gxx(&self, k: usize) -> CMatrix6 {
        self.gxx.get(k).copied().unwrap_or_else(CMatrix6::zeros) * C::from(self.density(k))
    }

    /// Output–input cross-spectral density matrix at line `k`.
    pub(crate) fn gyx(&self, k: usize) -> CMatrix6 {
        self.gyx.get(k).copied().unwrap_or_else(CMatrix6::zeros) * C::from(self.density(k))
    }

    /// Output cross-spectral density matrix at line `k`.
    pub(crate) fn gyy(&self, k: usize) -> CMatrix6 {
        self.gyy.get(k).copied().unwrap_or_else(CMatrix6::zeros) * C::from(self.density(k))
    }
}

/// Moore–Penrose inverse of a 6×6 complex matrix by SVD, singular values below
/// `rel_tol`·σ_max treated as zero. Returns the inverse and the condition number σ_max/σ_min
/// (infinite when truncated).
pub(crate) fn pinv6(m: &CMatrix6, rel_tol: f64) -> (CMatrix6, f64) {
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

    /// The direct DFT, with the twiddle angle reduced mod n so that it is exact to rounding.
    fn dft(x: &[C]) -> Vec<C> {
        let n = x.len();
        (0..n)
            .map(|k| {
                (0..n)
                    .map(|i| x[i] * C::from_polar(1.0, -2.0 * PI * ((i * k) % n) as f64 / n as f64))
                    .sum()
            })
            .collect()
    }

    /// Largest |a − b| over the largest |b|.
    fn rel(a: &[C], b: &[C]) -> f64 {
        let m = b.iter().map(|v| v.norm()).fold(0.0, f64::max);
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).norm())
            .fold(0.0, f64::max)
            / m
    }

    fn signal(n: usize) -> Vec<C> {
        (0..n)
            .map(|i| C::new((i as f64 * 0.37).sin() + 0.1 * i as f64, (i as f64).cos()))
            .collect()
    }

    #[test]
    fn fft_matches_a_direct_dft_and_round_trips() {
        // The hand-written radix-2 transform this replaced agreed with the direct DFT to the
        // DFT's own rounding (~5e-15 relative at 4096); rustfft must do the same.
        for n in [8, 64, 1024, 4096] {
            let mut f = Fft::new(n).unwrap();
            let x = signal(n);
            let mut y = x.clone();
            f.forward(&mut y);
            let e = rel(&y, &dft(&x));
            assert!(e < 1e-12, "n = {n}: {e:e}");
            f.inverse(&mut y);
            let e = rel(&y, &x);
            assert!(e < 1e-12, "n = {n}: round trip {e:e}");
        }
    }

    #[test]
    fn real_fft_matches_the_complex_transform_of_a_real_frame() {
        for n in [8, 64, 1024, 4096] {
            let mut f = RealFft::new(n).unwrap();
            let x: Vec<f64> = signal(n).iter().map(|c| c.re).collect();
            let xc: Vec<C> = x.iter().map(|&v| C::new(v, 0.0)).collect();
            let d = dft(&xc);
            let mut frame = x.clone();
            let mut lines = vec![C::default(); f.lines()];
            f.forward(&mut frame, &mut lines);
            let e = rel(&lines, &d[..=n / 2]);
            assert!(e < 1e-12, "n = {n}: {e:e}");
            let mut back = vec![0.0; n];
            f.inverse(&mut lines, &mut back);
            let e = back
                .iter()
                .zip(&x)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
                / x.iter().map(|v| v.abs()).fold(0.0, f64::max);
            assert!(e < 1e-12, "n = {n}: round trip {e:e}");
        }
    }

    #[test]
    fn real_inverse_is_the_complex_inverse_of_the_hermitian_completion() {
        let n = 256;
        let mut rf = RealFft::new(n).unwrap();
        let mut cf = Fft::new(n).unwrap();
        let lines: Vec<C> = (0..=n / 2)
            .map(|k| C::from_polar(1.0 + (k as f64 * 0.1).sin(), 0.7 * k as f64))
            .collect();
        let mut full = vec![C::default(); n];
        for (k, l) in lines.iter().enumerate() {
            full[k] = if k == 0 || k == n / 2 {
                C::new(l.re, 0.0)
            } else {
                *l
            };
            if k > 0 && k < n / 2 {
                full[n - k] = l.conj();
            }
        }
        cf.inverse(&mut full);
        let mut out = vec![0.0; n];
        rf.inverse(&mut lines.clone(), &mut out);
        let m = full.iter().map(|c| c.norm()).fold(0.0, f64::max);
        for (o, c) in out.iter().zip(&full) {
            assert!((o - c.re).abs() < 1e-12 * m && c.im.abs() < 1e-12 * m);
        }
    }

    #[test]
    fn wrong_buffer_lengths_are_left_untouched() {
        let mut f = Fft::new(16).unwrap();
        let mut b = vec![C::new(1.0, 2.0); 8];
        f.forward(&mut b);
        f.inverse(&mut b);
        assert!(b.iter().all(|c| *c == C::new(1.0, 2.0)));
        let mut r = RealFft::new(16).unwrap();
        let mut frame = vec![1.0; 16];
        let mut lines = vec![C::new(3.0, 0.0); 8];
        r.forward(&mut frame, &mut lines);
        assert!(lines.iter().all(|c| *c == C::new(3.0, 0.0)));
        let mut out = vec![5.0; 15];
        r.inverse(&mut [C::default(); 9], &mut out);
        assert!(out.iter().all(|v| *v == 5.0));
    }

    #[test]
    fn bad_lengths_are_refused() {
        assert!(Fft::new(1000).is_err());
        assert!(Fft::new(4).is_err());
        assert!(Fft::new(4096).is_ok());
        assert!(RealFft::new(1000).is_err());
        assert!(RealFft::new(4).is_err());
        assert!(RealFft::new(4096).is_ok());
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
