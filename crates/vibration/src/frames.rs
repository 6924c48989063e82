//! Frame machinery shared by identification and random control: windowed overlap-add time
//! synthesis of six drive channels from line spectra, and the analyser that turns the last
//! frame of six channels into windowed spectra every hop. Both work on frames of `n` with a
//! hop of n/2 and allocate only when built.

use super::spectral::{hann, psd_scale, sine_window, CVector6, RealFft, SpectralError, C};

/// Amplitude of the FFT coefficient of one line that carries a one-sided PSD `s` (unit²/Hz)
/// with line spacing `df` in an `n`-point frame: n/2 · √(2 s Δf).
pub(crate) fn line_amplitude(s: f64, df: f64, n: usize) -> f64 {
    0.5 * n as f64 * (2.0 * s.max(0.0) * df).sqrt()
}

/// Overlap-add synthesis of six channels: each frame is the inverse real FFT of the given
/// lines (the spectrum of a real frame, Hermitian by construction), multiplied by the sine
/// window and added to the previous frame's second half. Output comes a hop at a time.
#[derive(Clone, Debug)]
pub(crate) struct Synth {
    fft: RealFft,
    window: Vec<f64>,
    /// One channel's lines 0…n/2 and its time frame, reused channel by channel.
    lines: Vec<C>,
    frame: Vec<f64>,
    tail: [Vec<f64>; 6],
    out: [Vec<f64>; 6],
    pos: usize,
    /// Hard clip of the output at this many standard deviations (`None`: off).
    clip: Option<f64>,
    /// Mean square of each channel's previous frame (before windowing).
    last_ms: [f64; 6],
    /// Output samples clipped per channel.
    clipped: [u64; 6],
}

impl Synth {
    /// Synthesis of `n`-point frames.
    pub(crate) fn new(n: usize) -> Result<Self, SpectralError> {
        let fft = RealFft::new(n)?;
        Ok(Self {
            fft,
            window: sine_window(n),
            lines: vec![C::default(); n / 2 + 1],
            frame: vec![0.0; n],
            tail: core::array::from_fn(|_| vec![0.0; n / 2]),
            out: core::array::from_fn(|_| vec![0.0; n / 2]),
            pos: n / 2,
            clip: None,
            last_ms: [0.0; 6],
            clipped: [0; 6],
        })
    }

    /// Clips every output sample at `sigma` times the channel's standard deviation at that
    /// sample (`None`: no clipping). The standard deviation is the expected one, not an
    /// estimate: a frame of random-phase lines has the mean square Σ|x_i|²/n that Parseval
    /// gives its lines, and at sample i of a hop the two overlapping frames contribute
    /// w_late² ms_prev + w_early² ms_new.
    pub(crate) fn set_clip(&mut self, sigma: Option<f64>) {
        self.clip = sigma;
    }

    /// Output samples clipped so far per channel.
    pub(crate) fn clipped(&self) -> [u64; 6] {
        self.clipped
    }

    /// True when the current hop is used up and [`Synth::push_frame`] must be called.
    pub(crate) fn needs_frame(&self) -> bool {
        self.pos >= self.out[0].len()
    }

    /// Adds the next frame: `lines[k]` is the six channels' FFT coefficient at line k
    /// (k = 0…n/2; DC and Nyquist are taken as real). Allocation-free.
    pub(crate) fn push_frame(&mut self, lines: &[CVector6]) {
        let n = self.fft.len();
        let hop = n / 2;
        for d in 0..6 {
            let (Some(tail), Some(out)) = (self.tail.get_mut(d), self.out.get_mut(d)) else {
                continue;
            };
            self.lines.iter_mut().for_each(|c| *c = C::default());
            for (b, l) in self.lines.iter_mut().zip(lines) {
                let v = l.get(d).copied().unwrap_or_default();
                if v.re.is_finite() && v.im.is_finite() {
                    *b = v;
                }
            }
            // The real inverse implies the conjugate upper half and drops the imaginary
            // parts of DC and Nyquist.
            self.fft.inverse(&mut self.lines, &mut self.frame);
            let ms = self.frame.iter().map(|v| v * v).sum::<f64>() / n.max(1) as f64;
            let prev = self.last_ms.get(d).copied().unwrap_or(0.0);
            let mut clipped = 0u64;
            for (i, (o, t)) in out.iter_mut().zip(tail.iter_mut()).enumerate() {
                let w0 = self.window.get(i).copied().unwrap_or(0.0);
                let w1 = self.window.get(i + hop).copied().unwrap_or(0.0);
                let a = self.frame.get(i).copied().unwrap_or(0.0);
                let b = self.frame.get(i + hop).copied().unwrap_or(0.0);
                *o = *t + w0 * a;
                if let Some(k) = self.clip {
                    // w0 rises and w1 = w0 of the previous frame's second half falls:
                    // the previous frame's weight at sample i is cos² = 1 − w0².
                    let lim = k * ((1.0 - w0 * w0) * prev + w0 * w0 * ms).max(0.0).sqrt();
                    if o.abs() > lim {
                        *o = o.signum() * lim;
                        clipped += 1;
                    }
                }
                *t = w1 * b;
            }
            if let Some(m) = self.last_ms.get_mut(d) {
                *m = ms;
            }
            if let Some(c) = self.clipped.get_mut(d) {
                *c += clipped;
            }
        }
        self.pos = 0;
    }

    /// The next output sample of the six channels (zeros when no frame is pending).
    pub(crate) fn next_sample(&mut self) -> [f64; 6] {
        let i = self.pos;
        self.pos = self.pos.saturating_add(1);
        core::array::from_fn(|d| {
            self.out
                .get(d)
                .and_then(|o| o.get(i))
                .copied()
                .unwrap_or(0.0)
        })
    }
}

/// The analyser: keeps the last `n` samples of six channels and, every hop, gives their
/// Hann-windowed spectra.
#[derive(Clone, Debug)]
pub(crate) struct Analyzer {
    fft: RealFft,
    window: Vec<f64>,
    ring: [Vec<f64>; 6],
    /// The windowed frame handed to the transform (its working space).
    frame: Vec<f64>,
    head: usize,
    filled: usize,
    since: usize,
    /// Spectra of the last analysed frame, `spectrum[d][k]`, lines k = 0…n/2 (the upper half
    /// of a real frame's spectrum is their conjugate).
    pub(crate) spectrum: [Vec<C>; 6],
    scale: f64,
}

impl Analyzer {
    /// An analyser of `n`-point frames at `fs`.
    pub(crate) fn new(n: usize, fs: f64) -> Result<Self, SpectralError> {
        let fft = RealFft::new(n)?;
        let window = hann(n);
        let scale = psd_scale(&window, fs);
        Ok(Self {
            fft,
            window,
            ring: core::array::from_fn(|_| vec![0.0; n]),
            frame: vec![0.0; n],
            head: 0,
            filled: 0,
            since: 0,
            spectrum: core::array::from_fn(|_| vec![C::default(); n / 2 + 1]),
            scale,
        })
    }

    /// PSD of line `k` of channel `d` of the last frame, unit²/Hz (one-sided).
    pub(crate) fn psd(&self, d: usize, k: usize) -> f64 {
        let n = self.fft.len();
        let edge = if k == 0 || k == n / 2 { 0.5 } else { 1.0 };
        self.spectrum
            .get(d)
            .and_then(|s| s.get(k))
            .map_or(0.0, |c| edge * self.scale * c.norm_sqr())
    }

    /// Cross-spectral density G_ij of line `k` of the last frame, unit²/Hz (one-sided):
    /// the scaled Y_i Y_j*.
    pub(crate) fn cross(&self, i: usize, j: usize, k: usize) -> C {
        let n = self.fft.len();
        let edge = if k == 0 || k == n / 2 { 0.5 } else { 1.0 };
        let y = |d: usize| {
            self.spectrum
                .get(d)
                .and_then(|s| s.get(k))
                .copied()
                .unwrap_or_default()
        };
        y(i) * y(j).conj() * (edge * self.scale)
    }

    /// Adds one sample; returns true when a new frame was analysed (every hop once the first
    /// `n` samples are in). Allocation-free.
    pub(crate) fn push(&mut self, x: &[f64; 6]) -> bool {
        let n = self.fft.len();
        for (r, v) in self.ring.iter_mut().zip(x) {
            if let Some(s) = r.get_mut(self.head) {
                *s = *v;
            }
        }
        self.head = (self.head + 1) % n;
        self.filled = (self.filled + 1).min(n);
        self.since += 1;
        if self.filled < n || self.since < n / 2 {
            return false;
        }
        self.since = 0;
        for (r, s) in self.ring.iter().zip(self.spectrum.iter_mut()) {
            let mean = r.iter().sum::<f64>() / n as f64;
            for (i, c) in self.frame.iter_mut().enumerate() {
                let v = r.get((self.head + i) % n).copied().unwrap_or(0.0);
                let v = if v.is_finite() { v } else { 0.0 };
                *c = (v - mean) * self.window.get(i).copied().unwrap_or(0.0);
            }
            self.fft.forward(&mut self.frame, s);
        }
        true
    }
}

#[cfg(test)]
#[allow(clippy::indexing_slicing, clippy::unwrap_used)]
mod tests {
    use super::*;
    use shaketable_motion::profile::signal::Noise;

    #[test]
    fn synthesised_random_has_the_requested_psd() {
        let (n, fs) = (256usize, 1000.0);
        let df = fs / n as f64;
        let mut syn = Synth::new(n).unwrap();
        let mut an = Analyzer::new(n, fs).unwrap();
        let mut rng = Noise::new(7);
        let s = 0.01; // unit²/Hz on lines 10..60 of channel 2, 0.04 on channel 5
        let (k0, k1) = (10, 60);
        let mut acc = [vec![0.0; n / 2 + 1], vec![0.0; n / 2 + 1]];
        let mut frames = 0;
        let mut lines = vec![CVector6::zeros(); n / 2 + 1];
        let mut var = [0.0; 2];
        let mut count = 0usize;
        for _ in 0..400 * n / 2 {
            if syn.needs_frame() {
                for (k, l) in lines.iter_mut().enumerate() {
                    *l = CVector6::zeros();
                    if (k0..=k1).contains(&k) {
                        l[2] = C::from_polar(
                            line_amplitude(s, df, n),
                            core::f64::consts::TAU * rng.uniform(),
                        );
                        l[5] = C::from_polar(
                            line_amplitude(4.0 * s, df, n),
                            core::f64::consts::TAU * rng.uniform(),
                        );
                    }
                }
                syn.push_frame(&lines);
            }
            let x = syn.next_sample();
            var[0] += x[2] * x[2];
            var[1] += x[5] * x[5];
            count += 1;
            if an.push(&x) {
                frames += 1;
                for k in 0..=n / 2 {
                    acc[0][k] += an.psd(2, k);
                    acc[1][k] += an.psd(5, k);
                }
            }
        }
        let expect = s * df * (k1 - k0 + 1) as f64;
        let got = var[0] / count as f64;
        assert!(
            (got / expect - 1.0).abs() < 0.05,
            "variance {got} vs {expect}"
        );
        assert!((var[1] / count as f64 / (4.0 * expect) - 1.0).abs() < 0.05);
        for k in k0 + 2..=k1 - 2 {
            let p = acc[0][k] / frames as f64;
            assert!((p / s - 1.0).abs() < 0.3, "line {k}: {p} vs {s}");
        }
        assert!(acc[0][k1 + 10] / frames as f64 / s < 1e-3, "leakage");
    }
}
