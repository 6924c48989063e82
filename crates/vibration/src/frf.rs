//! System identification: a low-level broadband random pre-test with six independent drive
//! channels, and the 6×6 frequency response matrix from acceleration command (drive) to
//! measured control acceleration by the H1 estimator, H1 = G_yx G_xx⁻¹, with Welch averaging
//! (Hann, 50 % overlap) and the multiple coherence of each output,
//! γ²_i = (G_yx G_xx⁻¹ G_xy)_ii / G_yy,ii.

use super::error::{FrfFileError, FrfFileProblem, FRF_COLUMNS};
use super::frames::{line_amplitude, Analyzer, Synth};
use super::rig::Rig;
use super::spectral::{pinv6, CMatrix6, CVector6, CrossSpectra, C};
use super::{VibError, DOF_NAMES};
use core::f64::consts::PI;
use shaketable_motion::profile::signal::Noise;
use std::fmt::Write as _;

/// Fewest frames of a 6×6 H1 estimate: twice the six inputs, so that the drive's averaged
/// cross-spectral matrix is full rank with a margin.
pub(crate) const MIN_FRAMES: usize = 12;

/// The pre-test.
#[derive(Clone, Debug, PartialEq)]
pub struct IdentConfig {
    /// Frame length (power of two).
    pub frame: usize,
    /// Band of the pre-test drive, Hz.
    pub band: (f64, f64),
    /// Flat drive PSD per DOF in the band, (m/s²)²/Hz or (rad/s²)²/Hz.
    pub level: [f64; 6],
    /// Frames averaged (after two settling frames).
    pub averages: usize,
    /// Seed of the drive phases ([`Noise`]: the same seed gives the same drive).
    pub seed: u64,
}

/// A measured 6×6 FRF with coherence.
#[derive(Clone, Debug, PartialEq)]
pub struct Frf {
    /// Sample rate, Hz.
    pub fs: f64,
    /// Frame length of the estimate.
    pub frame: usize,
    /// Band in which it was excited, Hz.
    pub band: (f64, f64),
    /// Line frequencies, Hz (lines 0…frame/2).
    pub frequency: Vec<f64>,
    /// H1 per line, H[out][in].
    pub h: Vec<CMatrix6>,
    /// Multiple coherence of each output per line.
    pub coherence: Vec<[f64; 6]>,
    /// Frames averaged.
    pub averages: usize,
}

impl Frf {
    /// H1 and coherence from accumulated cross-spectra; lines outside `band` are zero.
    fn from_spectra(cs: &CrossSpectra, band: (f64, f64)) -> Self {
        let lines = cs.lines();
        let mut h = vec![CMatrix6::zeros(); lines];
        let mut coherence = vec![[0.0; 6]; lines];
        let frequency: Vec<f64> = (0..lines).map(|k| cs.frequency(k)).collect();
        for (k, (hk, ck)) in h.iter_mut().zip(coherence.iter_mut()).enumerate() {
            let f = cs.frequency(k);
            if f < band.0 || f > band.1 {
                continue;
            }
            let gxx = cs.gxx(k);
            let gyx = cs.gyx(k);
            let gyy = cs.gyy(k);
            let (gxx_inv, _) = pinv6(&gxx, 1e-10);
            *hk = gyx * gxx_inv;
            let num = gyx * gxx_inv * gyx.adjoint();
            for (i, c) in ck.iter_mut().enumerate() {
                let d = gyy.get((i, i)).map_or(0.0, |v| v.re);
                let n = num.get((i, i)).map_or(0.0, |v| v.re);
                *c = if d > 0.0 {
                    (n / d).clamp(0.0, 1.0)
                } else {
                    0.0
                };
            }
        }
        Self {
            fs: cs.fs,
            frame: cs.n,
            band,
            frequency,
            h,
            coherence,
            averages: cs.frames(),
        }
    }

    /// The same matrix `h` on every line of `band` (a frequency-independent system: for
    /// tests and benchmarks), coherence 1, as if from `averages` frames.
    pub fn constant(fs: f64, frame: usize, band: (f64, f64), h: CMatrix6) -> Self {
        let lines = frame / 2 + 1;
        Self {
            fs,
            frame,
            band,
            frequency: (0..lines).map(|k| k as f64 * fs / frame as f64).collect(),
            h: vec![h; lines],
            coherence: vec![[1.0; 6]; lines],
            averages: 40,
        }
    }

    /// Line spacing, Hz.
    pub(crate) fn df(&self) -> f64 {
        self.fs / self.frame as f64
    }

    /// H at `f` (complex linear interpolation between lines); `None` outside the band.
    fn at(&self, f: f64) -> Option<CMatrix6> {
        if !(f >= self.band.0 && f <= self.band.1) {
            return None;
        }
        let x = f / self.df();
        let k = x.floor() as usize;
        let t = x - k as f64;
        let estimated = |k: usize| {
            self.frequency
                .get(k)
                .is_some_and(|f| *f >= self.band.0 && *f <= self.band.1)
        };
        // Between the band's edge and the first (last) estimated line, that line: its
        // neighbour outside the band holds no estimate.
        let (a, b) = match (estimated(k), estimated(k + 1)) {
            (false, true) => (self.h.get(k + 1)?, self.h.get(k + 1)?),
            (true, false) | (false, false) => (self.h.get(k)?, self.h.get(k)?),
            (true, true) => (self.h.get(k)?, self.h.get(k + 1)?),
        };
        // Interpolate in magnitude and phase per element: a linear complex interpolation
        // would shrink the magnitude between lines where the phase turns quickly.
        Some(CMatrix6::from_fn(|i, j| {
            let (p, q) = (a[(i, j)], b[(i, j)]);
            let (mp, mq) = (p.norm(), q.norm());
            let (ap, mut aq) = (p.arg(), q.arg());
            while aq - ap > PI {
                aq -= 2.0 * PI;
            }
            while aq - ap < -PI {
                aq += 2.0 * PI;
            }
            C::from_polar(mp + t * (mq - mp), ap + t * (aq - ap))
        }))
    }

    /// The FRF averaged over ±`half_width` lines inside the identified band (complex mean
    /// per element, after taking out a known pure delay `delay_s` and putting it back): the
    /// estimate's line-to-line noise down by about √(2·half_width + 1) where the true
    /// response is smooth. Coherence is kept as measured.
    pub(crate) fn smoothed(&self, half_width: usize, delay_s: f64) -> Frf {
        let turn = |f: f64, sign: f64| C::from_polar(1.0, sign * 2.0 * PI * f * delay_s);
        let flat: Vec<CMatrix6> = self
            .h
            .iter()
            .zip(&self.frequency)
            .map(|(h, f)| h * turn(*f, 1.0))
            .collect();
        let mut out = self.clone();
        let n = flat.len();
        // Exactly the lines `from_spectra` estimated: a line up to half a line below the band
        // (which an earlier tolerance let in) holds H = 0, and averaging it into the lines at
        // the band's lower edge made H⁻¹ there 25 % high (±2 lines: 4/5 of H): the audit's
        // sine start 20–27 % high at 2 Hz with a 1 Hz identification band.
        let inside = |k: usize| {
            self.frequency
                .get(k)
                .is_some_and(|f| *f >= self.band.0 && *f <= self.band.1)
        };
        for (k, (h, f)) in out.h.iter_mut().zip(&self.frequency).enumerate() {
            if !inside(k) {
                continue;
            }
            // Only lines inside the identified band (outside it H is not estimated).
            let (lo, hi) = (k.saturating_sub(half_width), (k + half_width + 1).min(n));
            let mut acc = CMatrix6::zeros();
            let mut count = 0usize;
            for (j, m) in flat.iter().enumerate().take(hi).skip(lo) {
                if inside(j) {
                    acc += m;
                    count += 1;
                }
            }
            *h = acc * C::from(count.max(1) as f64).inv() * turn(*f, -1.0);
        }
        out
    }

    /// H⁻¹ at `f` (SVD, relative tolerance 1e-6) and its condition number.
    pub(crate) fn inverse_at(&self, f: f64) -> Option<(CMatrix6, f64)> {
        self.at(f).map(|h| pinv6(&h, 1e-6))
    }

    /// Worst (lowest) coherence in the band of each output.
    pub fn worst_coherence(&self) -> [f64; 6] {
        let mut w = [1.0f64; 6];
        for (f, c) in self.frequency.iter().zip(&self.coherence) {
            if *f >= self.band.0 && *f <= self.band.1 {
                for (wi, ci) in w.iter_mut().zip(c) {
                    *wi = wi.min(*ci);
                }
            }
        }
        w
    }

    /// CSV: `frequency_hz`, the six coherences, then re/im of H[out][in] for every pair;
    /// band lines only. The first line is a `#` comment with rate, frame and averages.
    pub fn to_csv(&self) -> String {
        let mut s = format!(
            "# shaketable FRF (H1): fs = {} Hz, frame = {}, averages = {}, band = {}..{} Hz\nfrequency_hz",
            self.fs, self.frame, self.averages, self.band.0, self.band.1
        );
        for d in DOF_NAMES {
            let _ = write!(s, ",coh_{d}");
        }
        for o in DOF_NAMES {
            for i in DOF_NAMES {
                let _ = write!(s, ",h_{o}_{i}_re,h_{o}_{i}_im");
            }
        }
        s.push('\n');
        for ((f, h), c) in self.frequency.iter().zip(&self.h).zip(&self.coherence) {
            if *f < self.band.0 || *f > self.band.1 {
                continue;
            }
            let _ = write!(s, "{f:.9}");
            for v in c {
                let _ = write!(s, ",{v:.6}");
            }
            for o in 0..6 {
                for i in 0..6 {
                    let v = h[(o, i)];
                    let _ = write!(s, ",{:.9e},{:.9e}", v.re, v.im);
                }
            }
            s.push('\n');
        }
        s
    }
}

/// Longest frame a stored FRF may have: the test file's largest `identification.frame`.
pub const MAX_FILE_FRAME: usize = 65_536;

impl Frf {
    /// Reads [`Frf::to_csv`]'s format back (an FRF stored with a test); `name` names the
    /// file in errors, which give the line.
    pub fn from_csv(text: &str, name: &str) -> Result<Self, FrfFileError> {
        let bad = |line: usize, problem: FrfFileProblem| FrfFileError {
            file: name.into(),
            line,
            problem,
        };
        let mut lines = text.lines().enumerate();
        let (_, head) = lines.next().ok_or_else(|| bad(1, FrfFileProblem::Empty))?;
        let number = |key: &'static str| -> Result<f64, FrfFileError> {
            let i = head
                .find(key)
                .ok_or_else(|| bad(1, FrfFileProblem::NoKey { key }))?;
            let v: String = head
                .get(i + key.len()..)
                .unwrap_or("")
                .trim_start()
                .chars()
                .take_while(|c| c.is_ascii_digit() || matches!(c, '.' | 'e' | '-' | '+'))
                .collect();
            v.parse::<f64>()
                .map_err(|_| bad(1, FrfFileProblem::NotANumber { key }))
        };
        let fs = number("fs =")?;
        // The frame sizes the FRF's lines: bounded before anything is allocated.
        let frame = number("frame =")?;
        if !(frame >= 8.0 && frame <= MAX_FILE_FRAME as f64 && (frame as usize).is_power_of_two())
            || frame.fract() != 0.0
        {
            return Err(bad(
                1,
                FrfFileProblem::Frame {
                    frame,
                    max: MAX_FILE_FRAME,
                },
            ));
        }
        let frame = frame as usize;
        let averages = number("averages =")? as usize;
        let band = {
            let txt = head
                .split("band =")
                .nth(1)
                .ok_or_else(|| bad(1, FrfFileProblem::NoKey { key: "band =" }))?;
            let mut b = txt.trim().trim_end_matches("Hz").trim().split("..");
            match (
                b.next().map(|v| v.trim().parse::<f64>()),
                b.next().map(|v| v.trim().parse::<f64>()),
            ) {
                (Some(Ok(lo)), Some(Ok(hi))) if hi > lo => (lo, hi),
                _ => return Err(bad(1, FrfFileProblem::Band)),
            }
        };
        if !(fs > 0.0 && fs.is_finite() && frame.is_power_of_two() && frame >= 8) {
            return Err(bad(1, FrfFileProblem::Unusable { fs, frame }));
        }
        let mut frf = Frf::constant(fs, frame, band, CMatrix6::zeros());
        frf.averages = averages;
        frf.coherence.iter_mut().for_each(|c| *c = [0.0; 6]);
        let (_, cols) = lines
            .next()
            .ok_or_else(|| bad(2, FrfFileProblem::NoColumnHeader))?;
        let found = cols.split(',').count();
        if found != FRF_COLUMNS {
            return Err(bad(2, FrfFileProblem::Columns { found }));
        }
        let df = fs / frame as f64;
        let mut seen = 0usize;
        for (i, l) in lines {
            let v: Vec<f64> = l
                .split(',')
                .map(|c| c.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| bad(i + 1, FrfFileProblem::NotNumeric))?;
            let (Some(&f), true) = (
                v.first(),
                v.len() == FRF_COLUMNS && v.iter().all(|x| x.is_finite()),
            ) else {
                return Err(bad(i + 1, FrfFileProblem::Values { found: v.len() }));
            };
            let k = (f / df).round() as usize;
            let (Some(h), Some(c)) = (frf.h.get_mut(k), frf.coherence.get_mut(k)) else {
                return Err(bad(i + 1, FrfFileProblem::AboveNyquist { frequency: f }));
            };
            // Frequencies are written with 9 decimals; a line is df away from the next.
            if (k as f64 * df - f).abs() > 1e-3 * df {
                return Err(bad(
                    i + 1,
                    FrfFileProblem::NotALine {
                        frequency: f,
                        frame,
                        fs,
                    },
                ));
            }
            for (d, cd) in c.iter_mut().enumerate() {
                *cd = v.get(1 + d).copied().unwrap_or(0.0);
            }
            *h = CMatrix6::from_fn(|o, j| {
                let at = 7 + 2 * (6 * o + j);
                C::new(
                    v.get(at).copied().unwrap_or(0.0),
                    v.get(at + 1).copied().unwrap_or(0.0),
                )
            });
            seen += 1;
        }
        if seen == 0 {
            return Err(bad(3, FrfFileProblem::NoLines));
        }
        Ok(frf)
    }
}

/// H1 and coherence from recorded drive `x` and response `y` (rows of six, equal lengths) at
/// `fs`: Welch frames of `frame` (Hann, 50 % overlap, mean removed per frame — as
/// `scipy.signal.csd` with its defaults), every frame used. For telemetry analysed offline.
pub fn estimate(
    x: &[[f64; 6]],
    y: &[[f64; 6]],
    fs: f64,
    frame: usize,
    band: (f64, f64),
) -> Result<Frf, VibError> {
    if x.len() != y.len() {
        return Err(VibError::RowsMismatch {
            drive: x.len(),
            response: y.len(),
        });
    }
    if !(fs.is_finite() && fs > 0.0) {
        return Err(VibError::NotPositive {
            field: "fs",
            value: fs,
        });
    }
    if !(band.0 >= 0.0 && band.1 > band.0) {
        return Err(VibError::EmptyBand {
            field: "band",
            band,
        });
    }
    let mut ax = Analyzer::new(frame, fs).map_err(|error| VibError::Spectral {
        field: "frame",
        error,
    })?;
    let mut ay = Analyzer::new(frame, fs).map_err(|error| VibError::Spectral {
        field: "frame",
        error,
    })?;
    let frames = if x.len() >= frame {
        (x.len() - frame) / (frame / 2) + 1
    } else {
        0
    };
    if frames < MIN_FRAMES {
        return Err(VibError::TooFewFrames {
            rows: x.len(),
            frames,
            frame,
            min: MIN_FRAMES,
            min_rows: frame + (MIN_FRAMES - 1) * (frame / 2),
        });
    }
    if let Some(i) = x
        .iter()
        .chain(y)
        .position(|r| r.iter().any(|v| !v.is_finite()))
    {
        let (which, row) = if i < x.len() {
            ("drive", i)
        } else {
            ("response", i - x.len())
        };
        return Err(VibError::NonFiniteRow { record: which, row });
    }
    let mut cs = CrossSpectra::new(frame, fs, &super::spectral::hann(frame));
    for (a, b) in x.iter().zip(y) {
        let nx = ax.push(a);
        let ny = ay.push(b);
        if nx && ny {
            cs.add(&ax.spectrum, &ay.spectrum);
        }
    }
    Ok(Frf::from_spectra(&cs, (band.0, band.1.min(0.5 * fs))))
}

/// Runs the pre-test on `rig`: independent flat random drives at `cfg.level` in `cfg.band`
/// on all six DOFs, two settling frames, then `cfg.averages` frames into the H1 estimate.
pub fn identify<R: Rig>(rig: &mut R, cfg: &IdentConfig) -> Result<Frf, VibError> {
    let n = cfg.frame;
    let fs = rig.rate();
    let df = fs / n as f64;
    if cfg.averages < MIN_FRAMES {
        return Err(VibError::TooFewAverages {
            averages: cfg.averages,
            min: MIN_FRAMES,
        });
    }
    let mut syn = Synth::new(n).map_err(|error| VibError::Spectral {
        field: "identification.frame",
        error,
    })?;
    let mut ax = Analyzer::new(n, fs).map_err(|error| VibError::Spectral {
        field: "identification.frame",
        error,
    })?;
    let mut ay = Analyzer::new(n, fs).map_err(|error| VibError::Spectral {
        field: "identification.frame",
        error,
    })?;
    let mut cs = CrossSpectra::new(n, fs, &super::spectral::hann(n));
    let mut rng = Noise::new(cfg.seed);
    let mut lines = vec![CVector6::zeros(); n / 2 + 1];
    let amp: [f64; 6] = core::array::from_fn(|d| line_amplitude(cfg.level[d], df, n));
    let mut analysed = 0usize;
    let lat = rig.latency();
    let mut sent: std::collections::VecDeque<[f64; 6]> =
        std::collections::VecDeque::with_capacity(lat + 1);
    // Fade the drive in over the first frame.
    let mut t = 0usize;
    while cs.frames() < cfg.averages {
        if syn.needs_frame() {
            for (k, l) in lines.iter_mut().enumerate() {
                let f = k as f64 * df;
                *l = if f >= cfg.band.0 && f <= cfg.band.1 {
                    CVector6::from_fn(|d, _| C::from_polar(amp[d], 2.0 * PI * rng.uniform()))
                } else {
                    CVector6::zeros()
                };
            }
            syn.push_frame(&lines);
        }
        let fade = (t as f64 / n as f64).min(1.0);
        let x = syn.next_sample().map(|v| v * fade);
        t += 1;
        let y = rig.step(&x).map_err(|fault| VibError::Rig {
            phase: "identification",
            time: t as f64 / fs,
            iteration: None,
            fault,
        })?;
        // The response answers the drive `lat` samples back: analyse it against that one.
        sent.push_back(x);
        if sent.len() <= lat {
            continue;
        }
        let x = sent.pop_front().unwrap_or([0.0; 6]);
        let new_x = ax.push(&x);
        let new_y = ay.push(&y.control);
        if new_x && new_y {
            analysed += 1;
            if analysed > 2 {
                cs.add(&ax.spectrum, &ay.spectrum);
            }
        }
    }
    rig.idle();
    let mut frf = Frf::from_spectra(&cs, cfg.band);
    // The known delay back in: H(f) = H₀(f)·e^(−j2πf·lat/fs).
    for (h, f) in frf.h.iter_mut().zip(&frf.frequency) {
        *h *= C::from_polar(1.0, -2.0 * PI * f * lat as f64 / fs);
    }
    Ok(frf)
}

#[cfg(test)]
#[allow(clippy::indexing_slicing, clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::rig::{Response, RigFault};

    /// Regression: smoothing averaged the zero line just below the band (0.977 Hz for a
    /// 1 Hz band at 0.488 Hz lines) into the lines at its edge, H at 2 Hz 0.8 of the truth.
    #[test]
    fn smoothing_at_the_band_edge_averages_only_estimated_lines() {
        let mut frf = Frf::constant(1000.0, 2048, (1.0, 80.0), CMatrix6::identity());
        for (h, f) in frf.h.iter_mut().zip(&frf.frequency) {
            if *f < 1.0 || *f > 80.0 {
                *h = CMatrix6::zeros();
            }
        }
        let s = frf.smoothed(2, 0.0);
        for f in [1.0, 1.5, 2.0, 2.5, 79.5] {
            let h = s.at(f).unwrap_or_else(|| panic!("{f}"));
            assert!((h - CMatrix6::identity()).norm() < 1e-9, "{f} Hz: {h}");
        }
    }

    /// A known linear 6×6 system: y = G x with G a fixed coupling and a one-sample delay per
    /// channel through first-order filters.
    struct Linear {
        g: [[f64; 6]; 6],
        state: [f64; 6],
        a: f64,
    }

    impl Rig for Linear {
        fn rate(&self) -> f64 {
            1000.0
        }
        fn channels(&self) -> usize {
            0
        }
        fn step(&mut self, drive: &[f64; 6]) -> Result<Response, RigFault> {
            let mut out = Response::ZERO;
            for i in 0..6 {
                out.control[i] = self.state[i];
            }
            for i in 0..6 {
                let u: f64 = (0..6).map(|j| self.g[i][j] * drive[j]).sum();
                self.state[i] = self.a * self.state[i] + (1.0 - self.a) * u;
            }
            Ok(out)
        }
    }

    #[test]
    fn h1_recovers_a_known_coupled_system() {
        let mut g = [[0.0; 6]; 6];
        for (i, row) in g.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = if i == j {
                    1.0 + 0.1 * i as f64
                } else {
                    0.05 * (i as f64 - j as f64)
                };
            }
        }
        let a = 0.8;
        let mut rig = Linear {
            g,
            state: [0.0; 6],
            a,
        };
        let cfg = IdentConfig {
            frame: 1024,
            band: (5.0, 200.0),
            level: [0.01; 6],
            averages: 40,
            seed: 3,
        };
        let frf = identify(&mut rig, &cfg).unwrap();
        let fs = 1000.0;
        for (k, f) in frf.frequency.iter().enumerate() {
            if *f < 10.0 || *f > 190.0 {
                continue;
            }
            let z = C::from_polar(1.0, -2.0 * PI * f / fs);
            // y_k = s_k, s_{k+1} = a s_k + (1-a) G x_k → H = (1-a) z / (1 - a z) · G
            let tf = C::from(1.0 - a) * z / (C::from(1.0) - C::from(a) * z);
            for i in 0..6 {
                // Leakage of the Hann-windowed frames biases H1 by about (impulse response
                // length / frame) of the row's largest element.
                let row = (tf * g[i][i]).norm();
                for j in 0..6 {
                    let want = tf * g[i][j];
                    let got = frf.h[k][(i, j)];
                    assert!(
                        (got - want).norm() < 1e-2 * row,
                        "{f} Hz H[{i}][{j}]: {got} vs {want}"
                    );
                }
                assert!(frf.coherence[k][i] > 0.999, "{f} Hz coherence {i}");
            }
        }
        let csv = frf.to_csv();
        assert!(csv
            .lines()
            .nth(1)
            .unwrap()
            .starts_with("frequency_hz,coh_x"));
        assert_eq!(csv.lines().nth(1).unwrap().split(',').count(), 1 + 6 + 72);
        // Stored and read back: the same FRF over the band (to the CSV's 10 digits).
        let back = Frf::from_csv(&csv, "frf.csv").unwrap();
        assert_eq!(
            (back.fs, back.frame, back.band, back.averages),
            (frf.fs, frf.frame, frf.band, frf.averages)
        );
        for (k, f) in frf.frequency.iter().enumerate() {
            if *f >= frf.band.0 && *f <= frf.band.1 {
                let e = (back.h[k] - frf.h[k]).norm();
                assert!(e < 1e-8 * frf.h[k].norm().max(1e-3), "{f}: {e}");
                assert!((back.coherence[k][0] - frf.coherence[k][0]).abs() < 1e-6);
            }
        }
        let e = Frf::from_csv(&csv.replacen(",", ",x", 200), "frf.csv").unwrap_err();
        assert!(e.to_string().starts_with("frf.csv:"), "{e}");
        assert_eq!(e.line, 3, "{e}");
        assert_eq!(e.problem, FrfFileProblem::NotNumeric, "{e}");
    }

    #[test]
    fn too_few_averages_is_a_config_error() {
        let mut rig = Linear {
            g: [[0.0; 6]; 6],
            state: [0.0; 6],
            a: 0.5,
        };
        let cfg = IdentConfig {
            frame: 256,
            band: (5.0, 200.0),
            level: [0.01; 6],
            averages: 4,
            seed: 3,
        };
        let e = identify(&mut rig, &cfg).unwrap_err().to_string();
        assert!(e.contains("identification.averages"), "{e}");
    }

    #[test]
    fn a_stored_frf_header_frame_of_2_to_the_40_is_refused_before_allocating() {
        let head = |frame: &str| {
            format!("# shaketable FRF (H1): fs = 1000 Hz, frame = {frame}, averages = 12, band = 2..100 Hz\nfrequency_hz\n")
        };
        for frame in ["1099511627776", "131072", "1000", "4.5", "4"] {
            let e = Frf::from_csv(&head(frame), "frf.csv").unwrap_err();
            assert_eq!(e.line, 1, "{e}");
            assert!(
                matches!(
                    e.problem,
                    FrfFileProblem::Frame {
                        max: MAX_FILE_FRAME,
                        ..
                    }
                ),
                "{frame}: {e}"
            );
        }
        let e = Frf::from_csv(&head("1099511627776"), "frf.csv").unwrap_err();
        assert_eq!(
            e.to_string(),
            "frf.csv:1: frame = 1099511627776: must be a power of two from 8 to 65536"
        );
    }
}
