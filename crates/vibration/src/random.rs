//! MIMO random control in DOF space.
//!
//! Drive synthesis, every hop of n/2 samples: for each line k of the control band,
//! X_k = Z_k · diag(a_d,k g_d,k n_d,k) · L_k · η_k, where a is the line amplitude of the
//! reference PSD, L_k a factor of the asked-for normalised SDM (the identity without pairs;
//! moved by the cross equalisation, [`sdm::cholesky`] or the projection), η_k six
//! independent unit phasors (fresh random phases every frame; kurtosis-shaped when on),
//! Z_k = H_k⁻¹ from the identified FRF, g the equalisation correction and n the
//! response-limit notch. Frames are inverse-FFT'd, sine-windowed and overlap-added
//! (constant variance).
//!
//! Equalisation, every analysed response frame (Hann, 50 % overlap): the ratio of the
//! control PSD to the PSD the drive was synthesised for, K_d,k = P_y / (S_ref g² n² L²), is
//! averaged exponentially over frames and smoothed over ±`smoothing` lines; then
//! g ← g^(1−β) · K^(−β/2). Because K is a ratio of what came out to what was asked for, it is
//! stationary while g changes, so the loop converges without the lag of averaging the PSD
//! itself. The control PSD (exponential average) is checked against the tolerance lines — around
//! the (notched) reference averaged the same way, so a moving notch is compared like with like — on
//! every frame once the level has been steady for `settle_frames` frames.

use super::frames::{line_amplitude, Analyzer, Synth};
use super::frf::Frf;
use super::levels::{LevelControl, LevelView, Phase, Schedule};
use super::rig::{Rig, RigFault};
use super::sdm::{self, ReferenceMatrix, MAX_PAIRS, MIN_PHASE_COHERENCE};
use super::spectral::{CMatrix6, CVector6, RealFft, C};
use super::{Tolerance, VibError, DOF_NAMES};
use core::f64::consts::PI;
use shaketable_motion::profile::signal::{Noise, PsdTable};

/// A response-limit channel of a random test.
#[derive(Clone, Debug, PartialEq)]
pub struct RandomLimit {
    /// Channel index on the rig.
    pub channel: usize,
    /// Name for reports.
    pub name: String,
    /// The DOF whose reference is notched when the channel exceeds its limit.
    pub dof: usize,
    /// Limit PSD, (m/s²)²/Hz.
    pub limit: PsdTable,
}

/// A random test.
#[derive(Clone, Debug, PartialEq)]
pub struct RandomConfig {
    /// Frame length (power of two).
    pub frame: usize,
    /// Control band, Hz.
    pub band: (f64, f64),
    /// Reference PSD per DOF ((m/s²)²/Hz, (rad/s²)²/Hz); `None`: that DOF is driven to zero
    /// and not checked.
    pub reference: [Option<PsdTable>; 6],
    /// Tolerances.
    pub tolerance: Tolerance,
    /// Exponential averaging of the control PSD and the equalisation ratio, frames.
    pub averaging_frames: usize,
    /// Equalisation gain β (0, 1].
    pub gain: f64,
    /// Smoothing of the equalisation ratio over ±lines.
    pub smoothing: usize,
    /// Frames at a steady level before the tolerance is checked.
    pub settle_frames: usize,
    /// Response-limit channels.
    pub limits: Vec<RandomLimit>,
    /// Level schedule.
    pub schedule: Schedule,
    /// Seed of the phases ([`Noise`]: the same seed gives the same drive).
    pub seed: u64,
    /// The reference's coherence and phase per DOF pair, with their tolerances (default:
    /// none, a diagonal reference).
    pub matrix: ReferenceMatrix,
    /// Drive clipping and kurtosis control (default: off).
    pub shaping: DriveShaping,
}

/// Drive sigma clipping and kurtosis control of a random test.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DriveShaping {
    /// Clip each drive channel at this many of its standard deviations (`None`: off).
    pub clip_sigma: Option<f64>,
    /// Target kurtosis of the control accelerations (`None`: Gaussian drive, kurtosis 3).
    pub kurtosis: Option<f64>,
}

/// The coherence and phase check of one pair on one frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairFrame {
    /// Largest |γ̂² − γ²_ref| over the band.
    pub coherence_dev: f64,
    /// Largest |phase error| over the lines with γ²_ref ≥ [`MIN_PHASE_COHERENCE`], degrees.
    pub phase_dev_deg: f64,
    /// Lines beyond the coherence or phase warning band.
    pub warnings: usize,
    /// Lines beyond the coherence or phase abort band.
    pub aborts: usize,
}

/// One analysed frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameRecord {
    /// Time at the end of the frame, s.
    pub time: f64,
    /// Level of the schedule, dB (NaN when paused, aborting or done).
    pub level_db: f64,
    /// Control RMS over the band per DOF (exponential average), unit.
    pub rms: [f64; 6],
    /// Reference RMS at the current level per DOF, unit.
    pub reference_rms: [f64; 6],
    /// Largest |deviation| of the control PSD from the (notched) reference over the band, dB.
    pub max_dev_db: [f64; 6],
    /// Lines beyond the warning tolerance per DOF.
    pub warnings: [usize; 6],
    /// Lines beyond the abort tolerance per DOF.
    pub aborts: [usize; 6],
    /// True when the tolerance was checked (level steady).
    pub checked: bool,
    /// True when the frame is part of the verification average (checked at full level).
    pub verified: bool,
    /// Kurtosis of each DOF's control acceleration over the frame's hop (the n/2 samples
    /// since the previous frame).
    pub kurtosis: [f64; 6],
    /// Kurtosis of each DOF's control from its central moments pooled over the last
    /// [`KURTOSIS_FRAMES`] hops at a steady level (exponentially; each hop's moments
    /// normalised by the level): what the kurtosis loop closes on (NaN before the first
    /// steady hop).
    pub kurtosis_pooled: [f64; 6],
    /// The specified pairs' check, in their order (the first `matrix.pairs.len()` used).
    pub pairs: [PairFrame; MAX_PAIRS],
}

/// Why a test ended early.
#[derive(Clone, Debug, PartialEq)]
pub enum AbortCause {
    /// Too many lines of `dof` beyond the abort tolerance.
    Lines {
        /// DOF.
        dof: usize,
        /// Lines beyond.
        lines: usize,
        /// Lines in the band.
        of: usize,
    },
    /// The RMS of `dof` beyond its abort limit.
    Rms {
        /// DOF.
        dof: usize,
        /// Deviation, dB.
        db: f64,
    },
    /// Too many lines of a pair beyond its coherence or phase abort band.
    Pair {
        /// First DOF.
        a: usize,
        /// Second DOF.
        b: usize,
        /// Lines beyond.
        lines: usize,
        /// Lines checked.
        of: usize,
    },
    /// The operator.
    Operator,
    /// The rig failed.
    Rig(RigFault),
}

impl AbortCause {
    /// The DOF to blame, when one is.
    pub(crate) fn dof(&self) -> Option<usize> {
        match self {
            AbortCause::Lines { dof, .. } | AbortCause::Rms { dof, .. } => Some(*dof),
            AbortCause::Pair { a, .. } => Some(*a),
            AbortCause::Operator | AbortCause::Rig(_) => None,
        }
    }
}

impl core::fmt::Display for AbortCause {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let name = |d: &usize| DOF_NAMES.get(*d).copied().unwrap_or("?");
        match self {
            AbortCause::Lines { dof, lines, of } => write!(
                f,
                "{}: {lines} of {of} lines beyond the abort tolerance",
                name(dof)
            ),
            AbortCause::Rms { dof, db } => {
                write!(
                    f,
                    "{}: control RMS {db:+.2} dB from the reference",
                    name(dof)
                )
            }
            AbortCause::Pair { a, b, lines, of } => write!(
                f,
                "{}: {lines} of {of} lines beyond the coherence or phase abort band",
                sdm::pair_name(*a, *b)
            ),
            AbortCause::Operator => f.write_str("aborted by the operator"),
            AbortCause::Rig(m) => write!(f, "rig fault: {m}"),
        }
    }
}

/// The result of a random test.
#[derive(Clone, Debug)]
pub struct RandomResult {
    /// Line frequencies of the control band, Hz.
    pub frequency: Vec<f64>,
    /// Reference PSD at full level per line per DOF.
    pub reference: Vec<[f64; 6]>,
    /// Notch factor (PSD ratio ≤ 1) per line per DOF at the end.
    pub notch: Vec<[f64; 6]>,
    /// Control PSD (linear average over the verification frames at full level, normalised
    /// to full level) per line per DOF.
    pub control: Vec<[f64; 6]>,
    /// Frames in that average.
    pub verification_frames: usize,
    /// Limit channels' PSD (same average) per line.
    pub channels: Vec<Vec<f64>>,
    /// Every analysed frame.
    pub frames: Vec<FrameRecord>,
    /// Why it ended early, with the time.
    pub abort: Option<(f64, AbortCause)>,
    /// Time from the abort to zero drive, s.
    pub ramp_down_s: Option<f64>,
    /// Time run, s.
    pub duration: f64,
    /// Each specified pair's reference and achieved (verification average) coherence and
    /// phase per line.
    pub pairs: Vec<PairResult>,
    /// Kurtosis m₄/m₂² of each DOF's control acceleration over the verification frames'
    /// samples (3 for a Gaussian signal; NaN without a verification frame).
    pub kurtosis: [f64; 6],
    /// Crest factor (largest |y − mean| / standard deviation) over the same samples.
    pub crest: [f64; 6],
    /// Samples in those statistics.
    pub samples: usize,
    /// Drive samples clipped per DOF over the whole test.
    pub clipped: [u64; 6],
    /// Drive samples per DOF over the whole test.
    pub drive_samples: u64,
    /// Frame length, for the degrees of freedom.
    pub frame: usize,
    /// The run-time check's exponential average, frames.
    pub averaging_frames: usize,
}

/// A specified pair's coherence and phase, reference and achieved, per line.
#[derive(Clone, Debug, PartialEq)]
pub struct PairResult {
    /// First DOF.
    pub a: usize,
    /// Second DOF.
    pub b: usize,
    /// Reference γ² per line.
    pub reference_coherence: Vec<f64>,
    /// Reference phase per line, degrees.
    pub reference_phase_deg: Vec<f64>,
    /// Achieved γ̂² per line (verification average).
    pub coherence: Vec<f64>,
    /// Achieved phase per line, degrees.
    pub phase_deg: Vec<f64>,
}

impl PairResult {
    /// Largest |γ̂² − γ²_ref| over the band.
    pub fn max_coherence_error(&self) -> f64 {
        self.coherence
            .iter()
            .zip(&self.reference_coherence)
            .map(|(c, r)| (c - r).abs())
            .fold(0.0, f64::max)
    }

    /// Largest |phase error| over the lines with γ²_ref ≥ [`MIN_PHASE_COHERENCE`], degrees.
    pub fn max_phase_error_deg(&self) -> f64 {
        self.phase_deg
            .iter()
            .zip(&self.reference_phase_deg)
            .zip(&self.reference_coherence)
            .filter(|(_, g)| **g >= MIN_PHASE_COHERENCE)
            .map(|((p, r), _)| wrap_deg(p - r).abs())
            .fold(0.0, f64::max)
    }
}

/// An angle in degrees wrapped to (−180, 180].
pub fn wrap_deg(x: f64) -> f64 {
    let y = (x + 180.0).rem_euclid(360.0) - 180.0;
    if y == -180.0 {
        180.0
    } else {
        y
    }
}

/// The run-time (per-frame) tolerance history of one DOF over the checked frames at full
/// level: what the 8-frame check the controller warns on saw, next to the long average.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameHistory {
    /// Checked frames at full level.
    pub frames: usize,
    /// Of them, with every line within ±3 dB.
    pub within_3_db: usize,
    /// Of them, with every line within ±6 dB.
    pub within_6_db: usize,
    /// The worst frame's largest |deviation|, dB, and its time, s.
    pub worst: (f64, f64),
}

impl RandomResult {
    /// Largest |10 log10(control / notched reference)| per DOF over the verification average.
    pub fn max_deviation_db(&self) -> [f64; 6] {
        let mut m = [0.0f64; 6];
        for ((c, r), n) in self.control.iter().zip(&self.reference).zip(&self.notch) {
            for d in 0..6 {
                let (cv, rv) = (c[d], r[d] * n[d]);
                if rv > 0.0 && self.verification_frames > 0 {
                    m[d] = m[d].max((10.0 * (cv / rv).log10()).abs());
                }
            }
        }
        m
    }

    /// The run-time tolerance history per DOF ([`FrameHistory`]).
    pub fn frame_history(&self) -> [FrameHistory; 6] {
        let mut h = [FrameHistory::default(); 6];
        for f in self.frames.iter().filter(|f| f.verified) {
            for (d, hd) in h.iter_mut().enumerate() {
                let v = f.max_dev_db[d];
                hd.frames += 1;
                hd.within_3_db += usize::from(v <= 3.0);
                hd.within_6_db += usize::from(v <= 6.0);
                if v > hd.worst.0 {
                    hd.worst = (v, f.time);
                }
            }
        }
        h
    }

    /// Statistical degrees of freedom of each line of the verification PSD ([`sdm::welch_dof`]).
    pub fn verification_dof(&self) -> f64 {
        sdm::welch_dof(self.verification_frames, self.frame)
    }

    /// Degrees of freedom of the run-time check's exponential average ([`sdm::ema_dof`]).
    pub fn running_dof(&self) -> f64 {
        sdm::ema_dof(self.averaging_frames, self.frame)
    }
}

/// The random controller; drive it with [`RandomControl::next_drive`] and
/// [`RandomControl::observe`] every cycle. Allocation-free after construction.
pub struct RandomControl {
    cfg: RandomConfig,
    fs: f64,
    df: f64,
    k0: usize,
    amp: Vec<[f64; 6]>,
    sref: Vec<[f64; 6]>,
    zinv: Vec<CMatrix6>,
    g: Vec<[f64; 6]>,
    notch: Vec<[f64; 6]>,
    kavg: Vec<[f64; 6]>,
    avg_count: usize,
    pending_abort: Option<(f64, AbortCause)>,
    ctl: Vec<[f64; 6]>,
    tavg: Vec<[f64; 6]>,
    ch_ratio_c: Vec<Vec<f64>>,
    ch_ratio_y: Vec<Vec<f64>>,
    ver: Vec<[f64; 6]>,
    ver_ch: Vec<Vec<f64>>,
    ver_frames: usize,
    smooth: Vec<f64>,
    lines_buf: Vec<CVector6>,
    syn: Synth,
    an: Analyzer,
    an_ch: Option<Analyzer>,
    rng: Noise,
    level: LevelControl,
    /// Smallest level gain over the samples of the current analysis frame.
    gain_min: f64,
    gain_max: f64,
    /// The level gain at the end of the last analysis frame (the live view's scale).
    frame_gain: f64,
    frames_steady: usize,
    time: f64,
    last_gain: f64,
    /// DOFs with a reference.
    active: [bool; 6],
    /// Cross-spectrum equalisation on (the test specifies pairs).
    cross: bool,
    /// Per line (cross only): the reference's normalised matrix C, the asked-for one, its
    /// factor, the asked-for one averaged over [`CROSS_AVERAGING`] × `averaging_frames`, the
    /// response SDM (exponential average over `averaging_frames`, full level: the run-time
    /// check's), the same over the longer average (the offset's) and its verification sum.
    cref: Vec<CMatrix6>,
    cask: Vec<CMatrix6>,
    fac: Vec<CMatrix6>,
    coff: Vec<CMatrix6>,
    pavg: Vec<CMatrix6>,
    plong: Vec<CMatrix6>,
    pver: Vec<CMatrix6>,
    cbuf: Vec<C>,
    csmooth: Vec<C>,
    /// Each specified pair's (γ², φ rad) per line.
    pref: Vec<Vec<(f64, f64)>>,
    /// Moments of the control over the current hop per DOF: n, Σy, Σy², Σy³, Σy⁴, max, min.
    hop: [[f64; 7]; 6],
    /// The same over the verification frames' hops.
    ver_mom: [[f64; 7]; 6],
    /// Kurtosis control: coefficient c of the sources' shaping u + c·u³ per DOF.
    kc: [f64; 6],
    /// Kurtosis control's transform, buffers and calibration (only when on).
    shape: Option<Shaping>,
    /// Kurtosis control: the kurtosis asked of the calibration per DOF (the target, trimmed
    /// by the loop), the pooled normalised central moments (m₂, m₄) of the last hops and
    /// how many hops are in them.
    kask: [f64; 6],
    kmom: [[f64; 2]; 6],
    kframes: usize,
    drive_samples: u64,
}

/// Moments as kept per hop, empty.
const NO_MOMENTS: [f64; 7] = [0.0, 0.0, 0.0, 0.0, 0.0, f64::NEG_INFINITY, f64::INFINITY];

/// Kurtosis m₄/m₂² (central moments) and crest factor max|y − mean| / σ from raw moments.
fn kurtosis_crest(m: &[f64; 7]) -> (f64, f64) {
    let n = m[0];
    if n < 2.0 {
        return (f64::NAN, f64::NAN);
    }
    let mu = m[1] / n;
    let (e2, e3, e4) = (m[2] / n, m[3] / n, m[4] / n);
    let c2 = e2 - mu * mu;
    let c4 = e4 - 4.0 * mu * e3 + 6.0 * mu * mu * e2 - 3.0 * mu.powi(4);
    if !(c2 > 0.0) {
        return (f64::NAN, f64::NAN);
    }
    (c4 / (c2 * c2), (m[5] - mu).max(mu - m[6]) / c2.sqrt())
}

/// The cross equalisation's offset is averaged over this many times `averaging_frames`
/// (linearly at first, then exponentially): it is a property of the plant and the FRF's
/// error, so it can be averaged long; for an uncorrelated pair one frame's normalised
/// cross-spectrum has unit magnitude, and over 8 frames the offset's noise (|ρ̂| ≈ 0.27)
/// moved the asked-for matrix, and with the plant's small cross-coupling the auto-spectra,
/// from frame to frame.
const CROSS_AVERAGING: usize = 4;

/// A change of the reference's normalised cross-spectrum between neighbouring lines beyond
/// this is a step: the cross equalisation's smoothing does not reach across it.
const CROSS_STEP: f64 = 0.1;

/// Hops whose central moments the kurtosis loop pools (exponential average with weight
/// 1/16): 16 × n/2 samples, 8.2 s of 1024-point frames at 1 kHz.
pub const KURTOSIS_FRAMES: usize = 16;
/// Gain of the kurtosis loop's trim: change of the kurtosis asked of the calibration per
/// frame per unit of error of the pooled estimate. With the pooling's lag of 16 frames this
/// is a damping ratio near 0.9 (the trim corrects only what the plant and the mixing do
/// to the calibrated kurtosis).
const KURTOSIS_TRIM: f64 = 0.02;

impl RandomControl {
    /// The drive this controller synthesises before it has observed a response (no
    /// equalisation correction, no notch; the kurtosis shaping as calibrated for the first frame
    /// and the clip as set): `samples`
    /// at the constant level gain `gain`, from the first hop. What the drive pre-check
    /// ([`crate::drive_limits`]) checks before the test plays; the loop's own synthesis, not
    /// a second one. Not real-time safe (it allocates the result).
    pub(crate) fn open_loop_drive(&mut self, samples: usize, gain: f64) -> Vec<[f64; 6]> {
        let mut out = Vec::with_capacity(samples);
        for _ in 0..samples {
            if self.syn.needs_frame() {
                self.synthesise();
            }
            out.push(self.syn.next_sample().map(|v| v * gain));
        }
        out
    }
}

/// Largest shaping coefficient (u + 0.5 u³ gives a kurtosis far beyond the 8 allowed).
const MAX_SHAPING: f64 = 0.5;
/// Points of the shaping's calibration, c = 0 … [`MAX_SHAPING`] evenly.
const CAL_POINTS: usize = 26;
/// Frames of unit sources shaped and overlap-added per calibration point.
const CAL_FRAMES: usize = 48;

/// Kurtosis control's transform and buffers, and the calibration of the shaping: the
/// kurtosis of the overlap-added output of unit sources shaped with c (common random
/// phases for every c, so the curve is smooth; made non-decreasing).
struct Shaping {
    fft: RealFft,
    frame: Vec<f64>,
    work: Vec<C>,
    src: Vec<C>,
    table: [f64; CAL_POINTS],
}

impl Shaping {
    /// The transform and buffers for `n`-point frames, calibrated on the lines `band` with
    /// phases from `seed`. Allocates (construction only).
    fn new(n: usize, band: core::ops::Range<usize>, seed: u64) -> Result<Self, VibError> {
        let fft = RealFft::new(n).map_err(|error| VibError::Spectral {
            field: "random.frame",
            error,
        })?;
        let mut s = Self {
            fft,
            frame: vec![0.0; n],
            work: vec![C::default(); n / 2 + 1],
            src: vec![C::default(); n / 2 + 1],
            table: [3.0; CAL_POINTS],
        };
        let win = super::spectral::sine_window(n);
        let hop = n / 2;
        let mut tail = vec![0.0; hop];
        for j in 0..CAL_POINTS {
            let c = MAX_SHAPING * j as f64 / (CAL_POINTS - 1) as f64;
            let mut rng = Noise::new(seed);
            tail.iter_mut().for_each(|v| *v = 0.0);
            let mut m = NO_MOMENTS;
            for f in 0..CAL_FRAMES {
                s.src.iter_mut().for_each(|v| *v = C::default());
                for k in band.clone() {
                    if let Some(v) = s.src.get_mut(k) {
                        *v = C::from_polar(1.0, 2.0 * PI * rng.uniform());
                    }
                }
                if c > 0.0 {
                    shape_lines(
                        &mut s.fft,
                        &mut s.frame,
                        &mut s.work,
                        &mut s.src,
                        band.clone(),
                        c,
                    );
                }
                s.work.copy_from_slice(&s.src);
                s.fft.inverse(&mut s.work, &mut s.frame);
                for (i, t) in tail.iter_mut().enumerate() {
                    let at = |v: &[f64], j: usize| v.get(j).copied().unwrap_or(0.0);
                    let y = *t + at(&win, i) * at(&s.frame, i);
                    *t = at(&win, i + hop) * at(&s.frame, i + hop);
                    if f > 0 {
                        add_moment(&mut m, y);
                    }
                }
            }
            s.table[j] = kurtosis_crest(&m).0;
        }
        for j in 1..CAL_POINTS {
            s.table[j] = s.table[j].max(s.table[j - 1]);
        }
        Ok(s)
    }

    /// The shaping coefficient whose calibrated kurtosis is `k` (linear between the
    /// calibration points; 0 below the first, [`MAX_SHAPING`] above the last).
    fn coefficient(&self, k: f64) -> f64 {
        let t = &self.table;
        let step = MAX_SHAPING / (CAL_POINTS - 1) as f64;
        if !(k > t[0]) {
            return 0.0;
        }
        for j in 1..CAL_POINTS {
            if k <= t[j] {
                let span = t[j] - t[j - 1];
                let x = if span > 0.0 {
                    (k - t[j - 1]) / span
                } else {
                    1.0
                };
                return step * ((j - 1) as f64 + x);
            }
        }
        MAX_SHAPING
    }
}

/// Adds the sample `v` to raw moments kept as n, Σy, Σy², Σy³, Σy⁴, max, min.
fn add_moment(h: &mut [f64; 7], v: f64) {
    let v2 = v * v;
    h[0] += 1.0;
    h[1] += v;
    h[2] += v2;
    h[3] += v2 * v;
    h[4] += v2 * v2;
    h[5] = h[5].max(v);
    h[6] = h[6].min(v);
}

/// Central moments (m₂, m₄) from raw moments (zeros for fewer than two samples).
fn central_moments(m: &[f64; 7]) -> (f64, f64) {
    let n = m[0];
    if n < 2.0 {
        return (0.0, 0.0);
    }
    let mu = m[1] / n;
    let (e2, e3, e4) = (m[2] / n, m[3] / n, m[4] / n);
    (
        e2 - mu * mu,
        e4 - 4.0 * mu * e3 + 6.0 * mu * mu * e2 - 3.0 * mu.powi(4),
    )
}

/// Kurtosis shaping of one source's unit-magnitude band lines `src` (0…n/2): its time
/// frame through the memoryless u + c·u³ (u = x/σ), back to lines with their magnitudes
/// reset to one — twice. Allocation-free.
fn shape_lines(
    fft: &mut RealFft,
    frame: &mut [f64],
    work: &mut [C],
    src: &mut [C],
    band: core::ops::Range<usize>,
    c: f64,
) {
    for _ in 0..2 {
        work.iter_mut().for_each(|v| *v = C::default());
        for k in band.clone() {
            if let (Some(v), Some(l)) = (work.get_mut(k), src.get(k)) {
                *v = *l;
            }
        }
        fft.inverse(work, frame);
        let ms = frame.iter().map(|v| v * v).sum::<f64>() / frame.len().max(1) as f64;
        if !(ms > 0.0) {
            return;
        }
        let s = ms.sqrt();
        frame.iter_mut().for_each(|x| {
            let u = *x / s;
            *x = s * (u + c * u * u * u);
        });
        fft.forward(frame, work);
        for k in band.clone() {
            if let (Some(v), Some(l)) = (work.get(k), src.get_mut(k)) {
                let m = v.norm();
                if m > 0.0 && m.is_finite() {
                    *l = v / m;
                }
            }
        }
    }
}

impl RandomControl {
    /// A controller for `cfg` from `frf` (measured at the same rate) at rate `fs`.
    pub fn new(cfg: RandomConfig, frf: &Frf, fs: f64) -> Result<Self, VibError> {
        let n = cfg.frame;
        let syn = Synth::new(n).map_err(|error| VibError::Spectral {
            field: "random.frame",
            error,
        })?;
        let an = Analyzer::new(n, fs).map_err(|error| VibError::Spectral {
            field: "random.frame",
            error,
        })?;
        let an_ch = if cfg.limits.is_empty() {
            None
        } else {
            Some(Analyzer::new(n, fs).map_err(|error| VibError::Spectral {
                field: "random.frame",
                error,
            })?)
        };
        if (frf.fs - fs).abs() > 1e-9 * fs {
            return Err(VibError::FrfRate {
                measured: frf.fs,
                rate: fs,
            });
        }
        let df = fs / n as f64;
        let (k0, k1) = (
            (cfg.band.0 / df).ceil() as usize,
            ((cfg.band.1 / df).floor() as usize).min(n / 2 - 1),
        );
        if !(cfg.band.0 > 0.0 && cfg.band.1 > cfg.band.0) || k1 < k0 + 4 {
            return Err(VibError::TooFewLines {
                field: "random.band",
                band: cfg.band,
                resolution: df,
                min: 5,
            });
        }
        if cfg.band.0 < frf.band.0 || cfg.band.1 > frf.band.1 {
            return Err(VibError::OutsideFrfBand {
                field: "random.band",
                band: cfg.band,
                identified: frf.band,
                sweep: false,
            });
        }
        let lines = k1 - k0 + 1;
        let mut amp = vec![[0.0; 6]; lines];
        let mut sref = vec![[0.0; 6]; lines];
        let mut zinv = vec![CMatrix6::zeros(); lines];
        for (i, ((a, s), z)) in amp
            .iter_mut()
            .zip(sref.iter_mut())
            .zip(zinv.iter_mut())
            .enumerate()
        {
            let f = (k0 + i) as f64 * df;
            for d in 0..6 {
                let v = cfg
                    .reference
                    .get(d)
                    .and_then(|r| r.as_ref())
                    .map_or(0.0, |r| r.at(f));
                if let (Some(sd), Some(ad)) = (s.get_mut(d), a.get_mut(d)) {
                    *sd = v;
                    *ad = line_amplitude(v, df, n);
                }
            }
            let (inv, cond) = frf
                .inverse_at(f)
                .ok_or(VibError::FrfNoLine { frequency: f })?;
            if !cond.is_finite() {
                return Err(VibError::FrfSingular { frequency: f });
            }
            *z = inv;
        }
        let active: [bool; 6] =
            core::array::from_fn(|d| sref.iter().any(|s| s.get(d).is_some_and(|v| *v > 0.0)));
        let pairs = &cfg.matrix.pairs;
        if pairs.len() > MAX_PAIRS {
            return Err(VibError::PairUnusable {
                a: 0,
                b: 0,
                why: "more than 15 pairs (each pair of the six DOFs once)",
            });
        }
        for (i, p) in pairs.iter().enumerate() {
            let why = if p.a >= 6 || p.b >= 6 || p.a == p.b {
                Some("its DOFs must be two different DOFs")
            } else if !(active[p.a] && active[p.b]) {
                Some("both DOFs need a reference PSD")
            } else if pairs
                .iter()
                .take(i)
                .any(|q| (q.a.min(q.b), q.a.max(q.b)) == (p.a.min(p.b), p.a.max(p.b)))
            {
                Some("the pair is given twice")
            } else {
                None
            };
            if let Some(why) = why {
                return Err(VibError::PairUnusable {
                    a: p.a,
                    b: p.b,
                    why,
                });
            }
        }
        let freqs = |i: usize| (k0 + i) as f64 * df;
        sdm::check_psd(pairs, &active, (0..lines).map(freqs)).map_err(|e| {
            VibError::NotPositiveSemidefinite {
                a: e.a,
                b: e.b,
                frequency: e.frequency,
                eigenvalue: e.eigenvalue,
            }
        })?;
        let cross = !pairs.is_empty();
        let cl = if cross { lines } else { 0 };
        let cref: Vec<CMatrix6> = (0..cl)
            .map(|i| sdm::normalised(pairs, pairs.len(), &active, freqs(i)))
            .collect();
        let mut fac = Vec::with_capacity(cl);
        for (i, c) in cref.iter().enumerate() {
            fac.push(sdm::factor(c).ok_or(VibError::NotPositiveSemidefinite {
                a: 0,
                b: 0,
                frequency: freqs(i),
                eigenvalue: f64::NAN,
            })?);
        }
        let pref = pairs
            .iter()
            .map(|p| (0..lines).map(|i| p.at(freqs(i))).collect())
            .collect();
        let mut syn = syn;
        syn.set_clip(cfg.shaping.clip_sigma);
        let shape = match cfg.shaping.kurtosis {
            Some(_) => Some(Shaping::new(n, k0..k0 + lines, cfg.seed ^ 0x6B75_7274)?),
            None => None,
        };
        let target = cfg.shaping.kurtosis.unwrap_or(3.0);
        let kc = match shape.as_ref() {
            Some(sh) => core::array::from_fn(|d| {
                if active[d] {
                    sh.coefficient(target)
                } else {
                    0.0
                }
            }),
            None => [0.0; 6],
        };
        let nch = cfg.limits.len();
        let rng = Noise::new(cfg.seed);
        let level = LevelControl::new(cfg.schedule.clone());
        Ok(Self {
            active,
            cross,
            cask: cref.clone(),
            cref,
            fac,
            coff: vec![CMatrix6::zeros(); cl],
            pavg: vec![CMatrix6::zeros(); cl],
            plong: vec![CMatrix6::zeros(); cl],
            pver: vec![CMatrix6::zeros(); cl],
            cbuf: vec![C::default(); cl],
            csmooth: vec![C::default(); cl],
            pref,
            hop: [NO_MOMENTS; 6],
            ver_mom: [NO_MOMENTS; 6],
            kc,
            shape,
            kask: [target; 6],
            kmom: [[0.0; 2]; 6],
            kframes: 0,
            drive_samples: 0,
            fs,
            df,
            k0,
            g: vec![[1.0; 6]; lines],
            notch: vec![[1.0; 6]; lines],
            kavg: vec![[1.0; 6]; lines],
            avg_count: 0,
            pending_abort: None,
            ctl: vec![[0.0; 6]; lines],
            tavg: vec![[0.0; 6]; lines],
            ch_ratio_c: vec![vec![0.0; lines]; nch],
            ch_ratio_y: vec![vec![0.0; lines]; nch],
            ver: vec![[0.0; 6]; lines],
            ver_ch: vec![vec![0.0; lines]; nch],
            ver_frames: 0,
            smooth: vec![0.0; lines],
            lines_buf: vec![CVector6::zeros(); n / 2 + 1],
            amp,
            sref,
            zinv,
            syn,
            an,
            an_ch,
            rng,
            level,
            gain_min: f64::INFINITY,
            gain_max: 0.0,
            frame_gain: 0.0,
            frames_steady: 0,
            time: 0.0,
            last_gain: 0.0,
            cfg,
        })
    }

    /// The level controller (pause, resume, abort).
    fn level(&mut self) -> &mut LevelControl {
        &mut self.level
    }

    /// True once the schedule has finished (normally or through an abort).
    fn done(&self) -> bool {
        matches!(self.level.phase(), Phase::Done { .. })
    }

    /// The next drive sample. Allocation-free.
    pub fn next_drive(&mut self) -> [f64; 6] {
        if self.syn.needs_frame() {
            self.synthesise();
        }
        let dt = 1.0 / self.fs;
        let g = self.level.tick(dt);
        self.last_gain = g;
        self.gain_min = self.gain_min.min(g);
        self.gain_max = self.gain_max.max(g);
        self.time += dt;
        self.drive_samples += 1;
        self.syn.next_sample().map(|v| v * g)
    }

    /// Synthesises the next frame from the current correction and notches.
    fn synthesise(&mut self) {
        for l in self.lines_buf.iter_mut() {
            *l = CVector6::zeros();
        }
        if self.cross || self.shape.is_some() {
            self.synthesise_matrix();
            return;
        }
        for (i, ((a, g), (nt, z))) in self
            .amp
            .iter()
            .zip(&self.g)
            .zip(self.notch.iter().zip(&self.zinv))
            .enumerate()
        {
            let base = CVector6::from_fn(|d, _| {
                let m = a[d] * g[d] * nt[d].sqrt();
                C::from_polar(m, 2.0 * PI * self.rng.uniform())
            });
            if let Some(l) = self.lines_buf.get_mut(self.k0 + i) {
                *l = z * base;
            }
        }
        self.syn.push_frame(&self.lines_buf);
    }

    /// Synthesis from the full matrix: six unit sources η per line (kurtosis-shaped when on),
    /// X_k = Z_k · diag(a g √n) · L_k · η_k with L_k Lᴴ_k the asked-for normalised matrix.
    /// Allocation-free.
    fn synthesise_matrix(&mut self) {
        let lines = self.amp.len();
        for i in 0..lines {
            if let Some(l) = self.lines_buf.get_mut(self.k0 + i) {
                *l = CVector6::from_fn(|_, _| C::from_polar(1.0, 2.0 * PI * self.rng.uniform()));
            }
        }
        if self.shape.is_some() {
            for d in 0..6 {
                if self.active[d] && self.kc[d] > 0.0 {
                    self.shape_source(d);
                }
            }
        }
        for i in 0..lines {
            let (Some(a), Some(g), Some(nt), Some(z)) = (
                self.amp.get(i),
                self.g.get(i),
                self.notch.get(i),
                self.zinv.get(i),
            ) else {
                continue;
            };
            let Some(l) = self.lines_buf.get_mut(self.k0 + i) else {
                continue;
            };
            let eta = match self.fac.get(i) {
                Some(f) => f * *l,
                None => *l,
            };
            let base = CVector6::from_fn(|d, _| eta[d] * (a[d] * g[d] * nt[d].sqrt()));
            *l = z * base;
        }
        self.syn.push_frame(&self.lines_buf);
    }

    /// Kurtosis shaping of source `d` (its unit-magnitude band lines in `lines_buf`) by
    /// [`shape_lines`]. The frame's spectrum (and so the PSD and every cross-spectrum the
    /// mixing gives) is exactly what it was; only the phases change, and with them the
    /// amplitude distribution (the bursts the cubic term makes survive the projection in
    /// part; the calibration and the loop on the pooled kurtosis set c). Allocation-free.
    fn shape_source(&mut self, d: usize) {
        let Some(sh) = self.shape.as_mut() else {
            return;
        };
        let band = self.k0..self.k0 + self.amp.len();
        sh.src.iter_mut().for_each(|v| *v = C::default());
        for k in band.clone() {
            if let (Some(v), Some(l)) = (sh.src.get_mut(k), self.lines_buf.get(k)) {
                *v = l[d];
            }
        }
        shape_lines(
            &mut sh.fft,
            &mut sh.frame,
            &mut sh.work,
            &mut sh.src,
            band.clone(),
            self.kc[d],
        );
        for k in band {
            if let (Some(v), Some(l)) = (sh.src.get(k), self.lines_buf.get_mut(k)) {
                l[d] = *v;
            }
        }
    }

    /// Feeds this cycle's response; on a new analysis frame runs the equalisation update and
    /// the tolerance check and returns the frame's record.
    pub fn observe(&mut self, control: &[f64; 6], channels: &[f64]) -> Option<FrameRecord> {
        if let Some(a) = self.an_ch.as_mut() {
            let mut c = [0.0; 6];
            for (ci, v) in c.iter_mut().zip(channels) {
                *ci = *v;
            }
            a.push(&c);
        }
        for (h, v) in self.hop.iter_mut().zip(control) {
            add_moment(h, if v.is_finite() { *v } else { 0.0 });
        }
        if !self.an.push(control) {
            return None;
        }
        let (gmin, gmax) = (self.gain_min, self.gain_max);
        self.frame_gain = gmax;
        self.gain_min = f64::INFINITY;
        self.gain_max = 0.0;
        let kurt: [f64; 6] = core::array::from_fn(|d| kurtosis_crest(&self.hop[d]).0);
        let rec = self.update_frame(gmin, gmax, kurt);
        if rec.verified {
            for (v, h) in self.ver_mom.iter_mut().zip(&self.hop) {
                for j in 0..5 {
                    v[j] += h[j];
                }
                v[5] = v[5].max(h[5]);
                v[6] = v[6].min(h[6]);
            }
        }
        self.hop = [NO_MOMENTS; 6];
        Some(rec)
    }

    /// The per-frame update (equalisation, notching, tolerance). `gmin`/`gmax`: the level
    /// gain's range over the frame's last hop. Allocation-free.
    fn update_frame(&mut self, gmin: f64, gmax: f64, kurt: [f64; 6]) -> FrameRecord {
        let steady_gain = gmax > 0.0 && (gmax - gmin) <= 1e-9 * gmax;
        let running = matches!(self.level.phase(), Phase::Running { .. });
        if steady_gain && running && self.level.stable_for() * self.fs >= self.cfg.frame as f64 {
            self.frames_steady += 1;
        } else {
            self.frames_steady = 0;
        }
        let l2 = gmax * gmax;
        let update = self.frames_steady >= 1;
        let lines = self.g.len();
        if update {
            self.avg_count += 1;
        }
        // Linear averaging over the first frames, exponential after `averaging_frames`.
        let alpha = 1.0 / (self.avg_count.min(self.cfg.averaging_frames.max(1)).max(1)) as f64;
        if update {
            // Ratio achieved / asked for (stationary while g changes) and the control PSD
            // normalised to full level.
            for i in 0..lines {
                let k = self.k0 + i;
                for d in 0..6 {
                    let py = self.an.psd(d, k);
                    let target = self.sref[i][d] * self.g[i][d].powi(2) * self.notch[i][d] * l2;
                    if target > 0.0 {
                        let r = py / target;
                        let kv = &mut self.kavg[i][d];
                        *kv += alpha * (r - *kv);
                    }
                    let c = &mut self.ctl[i][d];
                    *c += alpha * (py / l2 - *c);
                    // The (notched) reference averaged the same way, so the tolerance
                    // compares like with like while a notch moves.
                    let ta = &mut self.tavg[i][d];
                    *ta += alpha * (self.sref[i][d] * self.notch[i][d] - *ta);
                }
            }
            if self.cross {
                let long = self.cfg.averaging_frames.max(1) * CROSS_AVERAGING;
                let alpha_c = 1.0 / self.avg_count.min(long).max(1) as f64;
                self.average_cross(alpha, alpha_c, l2);
            }
            // The hop's central moments, normalised to full level, pooled over the last
            // `KURTOSIS_FRAMES` steady hops (a ratio of pooled moments, not an average of
            // each hop's kurtosis, which is biased low for a heavy-tailed signal).
            self.kframes += 1;
            let ak = 1.0 / self.kframes.min(KURTOSIS_FRAMES) as f64;
            for (km, h) in self.kmom.iter_mut().zip(&self.hop) {
                let (m2, m4) = central_moments(h);
                km[0] += ak * (m2 / l2 - km[0]);
                km[1] += ak * (m4 / (l2 * l2) - km[1]);
            }
            // Limit channels: transmissibility from the DOF's control to the channel.
            if let Some(a) = self.an_ch.as_ref() {
                for (c, lim) in self.cfg.limits.iter().enumerate() {
                    let (Some(rcv), Some(ryv)) =
                        (self.ch_ratio_c.get_mut(c), self.ch_ratio_y.get_mut(c))
                    else {
                        continue;
                    };
                    for (i, (rc, ry)) in rcv.iter_mut().zip(ryv.iter_mut()).enumerate() {
                        let k = self.k0 + i;
                        *rc += alpha * (a.psd(lim.channel, k) - *rc);
                        *ry += alpha * (self.an.psd(lim.dof, k) - *ry);
                    }
                }
            }
        }
        // Correction g from the smoothed ratio, once two frames are in.
        if update && self.avg_count >= 2 {
            let beta = self.cfg.gain.clamp(0.0, 1.0);
            let m = self.cfg.smoothing;
            for d in 0..6 {
                for i in 0..lines {
                    let (lo, hi) = (i.saturating_sub(m), (i + m + 1).min(lines));
                    let sum: f64 = self.kavg[lo..hi].iter().map(|k| k[d]).sum();
                    self.smooth[i] = sum / (hi - lo) as f64;
                }
                for i in 0..lines {
                    let kv = self.smooth[i];
                    if !(kv > 0.0 && kv.is_finite()) {
                        continue;
                    }
                    let g = &mut self.g[i][d];
                    let next = g.powf(1.0 - beta) * kv.powf(-0.5 * beta);
                    // At most ±3 dB per update, within ±20 dB of the model's drive.
                    *g = next.clamp(*g * 0.707, *g * 1.414).clamp(0.1, 10.0);
                }
            }
            if self.cross {
                self.correct_cross();
            }
            if let (Some(target), Some(sh)) = (self.cfg.shaping.kurtosis, self.shape.as_ref()) {
                if self.kframes >= KURTOSIS_FRAMES / 2 {
                    for d in 0..6 {
                        let (m2, m4) = (self.kmom[d][0], self.kmom[d][1]);
                        if self.active[d] && m2 > 0.0 {
                            let k = m4 / (m2 * m2);
                            self.kask[d] = (self.kask[d] + KURTOSIS_TRIM * (target - k))
                                .clamp(3.0, 2.0 * target);
                            self.kc[d] = sh.coefficient(self.kask[d]);
                        }
                    }
                }
            }
            // Notches: the channel's PSD predicted at full level vs its limit.
            for (c, lim) in self.cfg.limits.iter().enumerate() {
                for i in 0..lines {
                    let f = (self.k0 + i) as f64 * self.df;
                    let rc = self
                        .ch_ratio_c
                        .get(c)
                        .and_then(|v| v.get(i))
                        .copied()
                        .unwrap_or(0.0);
                    let ry = self
                        .ch_ratio_y
                        .get(c)
                        .and_then(|v| v.get(i))
                        .copied()
                        .unwrap_or(0.0);
                    let s = self.sref[i][lim.dof];
                    let limit = lim.limit.at(f);
                    if ry > 0.0 && rc > 0.0 && s > 0.0 && limit > 0.0 {
                        let nt = (limit / (rc / ry * s)).min(1.0);
                        // Deepen at once, release slowly (a notch that comes and goes beats).
                        let old = self.notch[i][lim.dof];
                        self.notch[i][lim.dof] = if nt < old {
                            nt
                        } else {
                            old + 0.25 * (nt - old)
                        };
                    }
                }
            }
        }
        // Verification average at the full level.
        let checked = update && self.frames_steady > self.cfg.settle_frames;
        let verified = checked && self.level.at_last_step();
        if verified {
            for (i, pv) in self.pver.iter_mut().enumerate() {
                let k = self.k0 + i;
                for a in 0..6 {
                    for b in a..6 {
                        if self.active[a] && self.active[b] {
                            let v = self.an.cross(a, b, k) / l2;
                            pv[(a, b)] += v;
                            if a != b {
                                pv[(b, a)] += v.conj();
                            }
                        }
                    }
                }
            }
        }
        if verified {
            self.ver_frames += 1;
            for i in 0..lines {
                let k = self.k0 + i;
                for d in 0..6 {
                    self.ver[i][d] += self.an.psd(d, k) / l2;
                }
                if let Some(a) = self.an_ch.as_ref() {
                    for (c, lim) in self.cfg.limits.iter().enumerate() {
                        if let Some(v) = self.ver_ch.get_mut(c).and_then(|v| v.get_mut(i)) {
                            *v += a.psd(lim.channel, k) / l2;
                        }
                    }
                }
            }
        }
        // Tolerance.
        let mut rec = FrameRecord {
            time: self.time,
            level_db: self.level.level_db().unwrap_or(f64::NAN),
            rms: [0.0; 6],
            reference_rms: [0.0; 6],
            max_dev_db: [0.0; 6],
            warnings: [0; 6],
            aborts: [0; 6],
            checked,
            verified,
            kurtosis: kurt,
            kurtosis_pooled: core::array::from_fn(|d| {
                let (m2, m4) = (self.kmom[d][0], self.kmom[d][1]);
                if m2 > 0.0 {
                    m4 / (m2 * m2)
                } else {
                    f64::NAN
                }
            }),
            pairs: [PairFrame::default(); MAX_PAIRS],
        };
        self.check_pairs(&mut rec.pairs);
        let tol = self.cfg.tolerance;
        for d in 0..6 {
            let (mut pc, mut pr) = (0.0, 0.0);
            for i in 0..lines {
                let r = self.tavg[i][d];
                let c = self.ctl[i][d];
                pc += c * self.df;
                pr += r * self.df;
                if r > 0.0 && c > 0.0 {
                    let dev = 10.0 * (c / r).log10();
                    rec.max_dev_db[d] = rec.max_dev_db[d].max(dev.abs());
                    if dev.abs() > tol.warning_db {
                        rec.warnings[d] += 1;
                    }
                    if dev.abs() > tol.abort_db {
                        rec.aborts[d] += 1;
                    }
                }
            }
            rec.rms[d] = pc.sqrt() * gmax;
            rec.reference_rms[d] = pr.sqrt() * gmax;
        }
        if checked {
            for d in 0..6 {
                let of = lines;
                if self.sref.iter().all(|s| s[d] == 0.0) {
                    continue;
                }
                if rec.aborts[d] as f64 > tol.abort_lines_fraction * of as f64 {
                    self.abort_with(AbortCause::Lines {
                        dof: d,
                        lines: rec.aborts[d],
                        of,
                    });
                    break;
                }
                let db = 20.0 * (rec.rms[d] / rec.reference_rms[d]).log10();
                if db.abs() > tol.rms_abort_db {
                    self.abort_with(AbortCause::Rms { dof: d, db });
                    break;
                }
            }
            for (q, pf) in rec.pairs.iter().enumerate().take(self.pref.len()) {
                if pf.aborts as f64 > tol.abort_lines_fraction * lines as f64 {
                    let (a, b) = self.cfg.matrix.pairs.get(q).map_or((0, 0), |p| (p.a, p.b));
                    self.abort_with(AbortCause::Pair {
                        a,
                        b,
                        lines: pf.aborts,
                        of: lines,
                    });
                    break;
                }
            }
        }
        rec
    }

    /// Adds this frame's response SDM (normalised to full level `l2`) to the exponential
    /// average and the offset of its normalised cross-spectra from the asked-for ones.
    /// Allocation-free.
    fn average_cross(&mut self, alpha: f64, alpha_c: f64, l2: f64) {
        let (a_, ac) = (C::from(alpha), C::from(alpha_c));
        for i in 0..self.pavg.len() {
            let k = self.k0 + i;
            let mut p = CMatrix6::zeros();
            for a in 0..6 {
                for b in a..6 {
                    if self.active[a] && self.active[b] {
                        let v = self.an.cross(a, b, k) / l2;
                        p[(a, b)] = v;
                        p[(b, a)] = v.conj();
                    }
                }
            }
            let (Some(pa), Some(pl), Some(co), Some(ca)) = (
                self.pavg.get_mut(i),
                self.plong.get_mut(i),
                self.coff.get_mut(i),
                self.cask.get(i),
            ) else {
                continue;
            };
            // The asked-for normalised matrix averaged over the same frames as the response
            // SDM: the offset (measured − asked) is formed from the two averages in
            // `correct_cross`. Normalising each frame's cross-spectrum by the averaged
            // auto-spectra instead (which hold the frame itself) biases the offset low in
            // magnitude — a frame with large auto-spectra has a large cross-spectrum and is
            // divided by a larger number — and the loop then asks for too much (γ̂² 0.87–0.93
            // for a reference of 0.8).
            *pa += (p - *pa) * a_;
            *pl += (p - *pl) * ac;
            *co += (*ca - *co) * ac;
        }
    }

    /// The cross equalisation: per pair of referenced DOFs, the offset (measured − asked,
    /// each averaged over the same frames) smoothed over ±`smoothing` lines, never across a
    /// step of the reference; the asked-for normalised cross-spectrum moves by
    /// β_c towards reference − offset; the asked matrix is kept a valid correlation matrix
    /// (|ρ| ≤ 1, projected when not definite) and re-factored. Allocation-free.
    fn correct_cross(&mut self) {
        let beta = self.cfg.matrix.gain.clamp(0.0, 1.0);
        let m = self.cfg.smoothing;
        let lines = self.cask.len();
        for a in 0..6 {
            for b in a + 1..6 {
                if !(self.active[a] && self.active[b]) {
                    continue;
                }
                for ((c, o), pa) in self.cbuf.iter_mut().zip(&self.coff).zip(&self.plong) {
                    let s = (pa[(a, a)].re * pa[(b, b)].re).sqrt();
                    *c = if s > 0.0 {
                        pa[(a, b)] / s - o[(a, b)]
                    } else {
                        C::default()
                    };
                }
                // The window stops at a step of the reference (the offset next to a step is
                // the analysis window's leakage across it, not a smooth plant error).
                // A line next to a step smooths no line beyond itself: its offset is mostly
                // the analysis window's leakage across the step.
                let jump = |j: usize| match (self.cref.get(j), self.cref.get(j + 1)) {
                    (Some(x), Some(y)) => (x[(a, b)] - y[(a, b)]).norm() > CROSS_STEP,
                    _ => false,
                };
                let at_step = |j: usize| (j > 0 && jump(j - 1)) || jump(j);
                for i in 0..lines {
                    let (mut lo, mut hi) = (i, i + 1);
                    let own = at_step(i);
                    while lo > i.saturating_sub(m) && !jump(lo - 1) && (own || !at_step(lo - 1)) {
                        lo -= 1;
                    }
                    while hi < (i + m + 1).min(lines) && !jump(hi - 1) && (own || !at_step(hi)) {
                        hi += 1;
                    }
                    let sum: C = self
                        .cbuf
                        .get(lo..hi)
                        .map_or(C::default(), |v| v.iter().sum());
                    if let Some(s) = self.csmooth.get_mut(i) {
                        *s = sum / (hi - lo) as f64;
                    }
                }
                for ((ca, cr), s) in self.cask.iter_mut().zip(&self.cref).zip(&self.csmooth) {
                    let target = cr[(a, b)] - s;
                    let mut v = ca[(a, b)] * (1.0 - beta) + target * beta;
                    let r = v.norm();
                    if r > 1.0 {
                        v /= r;
                    }
                    if v.re.is_finite() && v.im.is_finite() {
                        ca[(a, b)] = v;
                        ca[(b, a)] = v.conj();
                    }
                }
            }
        }
        for (ca, f) in self.cask.iter_mut().zip(self.fac.iter_mut()) {
            // Not nalgebra's Cholesky: for complex matrices it never refuses an indefinite
            // one ([`sdm::cholesky`]), and its "factor" then blows the drive up.
            if let Some(l) = sdm::cholesky(ca) {
                *f = l;
            } else if let Some(p) = sdm::project_correlation(ca, 1e-4) {
                if let Some(l) = sdm::factor(&p) {
                    *ca = p;
                    *f = l;
                }
            }
        }
    }

    /// The specified pairs' coherence and phase against the run-time (exponentially
    /// averaged) response SDM. Allocation-free.
    fn check_pairs(&self, out: &mut [PairFrame; MAX_PAIRS]) {
        let tol = self.cfg.matrix.tolerance;
        for ((pf, p), pr) in out.iter_mut().zip(&self.cfg.matrix.pairs).zip(&self.pref) {
            for (pa, (g2r, phr)) in self.pavg.iter().zip(pr) {
                let (paa, pbb, pab) = (pa[(p.a, p.a)].re, pa[(p.b, p.b)].re, pa[(p.a, p.b)]);
                if !(paa > 0.0 && pbb > 0.0) {
                    continue;
                }
                let dc = (pab.norm_sqr() / (paa * pbb) - g2r).abs();
                let dp = if *g2r >= MIN_PHASE_COHERENCE {
                    wrap_deg((pab.arg() - phr).to_degrees()).abs()
                } else {
                    0.0
                };
                pf.coherence_dev = pf.coherence_dev.max(dc);
                pf.phase_dev_deg = pf.phase_dev_deg.max(dp);
                if dc > tol.coherence_warning || dp > tol.phase_warning_deg {
                    pf.warnings += 1;
                }
                if dc > tol.coherence_abort || dp > tol.phase_abort_deg {
                    pf.aborts += 1;
                }
            }
        }
    }

    fn abort_with(&mut self, cause: AbortCause) {
        if self.pending_abort.is_none() {
            self.pending_abort = Some((self.time, cause));
        }
        self.level.abort();
    }
}

impl RandomControl {
    /// The abort that ended (or is ending) the test, with its time.
    fn abort_cause(&self) -> Option<&(f64, AbortCause)> {
        self.pending_abort.as_ref()
    }

    /// Aborts on the operator's request (or the rig's failure).
    fn abort(&mut self, cause: AbortCause) {
        self.abort_with(cause);
    }

    /// Time since the start, s.
    fn time(&self) -> f64 {
        self.time
    }

    /// The result so far.
    fn result(&self, frames: Vec<FrameRecord>, ramp_down_s: Option<f64>) -> RandomResult {
        let lines = self.g.len();
        let vf = self.ver_frames.max(1) as f64;
        RandomResult {
            frequency: (0..lines).map(|i| (self.k0 + i) as f64 * self.df).collect(),
            reference: self.sref.clone(),
            notch: self.notch.clone(),
            control: self.ver.iter().map(|c| c.map(|v| v / vf)).collect(),
            verification_frames: self.ver_frames,
            channels: self
                .ver_ch
                .iter()
                .map(|c| c.iter().map(|v| v / vf).collect())
                .collect(),
            frames,
            abort: self.pending_abort.clone(),
            ramp_down_s,
            duration: self.time,
            pairs: self
                .cfg
                .matrix
                .pairs
                .iter()
                .zip(&self.pref)
                .map(|(p, pr)| {
                    let (mut coherence, mut phase_deg) = (Vec::new(), Vec::new());
                    for pv in &self.pver {
                        let (paa, pbb, pab) =
                            (pv[(p.a, p.a)].re, pv[(p.b, p.b)].re, pv[(p.a, p.b)]);
                        let ok = paa > 0.0 && pbb > 0.0;
                        coherence.push(if ok {
                            pab.norm_sqr() / (paa * pbb)
                        } else {
                            f64::NAN
                        });
                        phase_deg.push(if ok { pab.arg().to_degrees() } else { f64::NAN });
                    }
                    PairResult {
                        a: p.a,
                        b: p.b,
                        reference_coherence: pr.iter().map(|v| v.0).collect(),
                        reference_phase_deg: pr
                            .iter()
                            .map(|v| wrap_deg(v.1.to_degrees()))
                            .collect(),
                        coherence,
                        phase_deg,
                    }
                })
                .collect(),
            kurtosis: core::array::from_fn(|d| kurtosis_crest(&self.ver_mom[d]).0),
            crest: core::array::from_fn(|d| kurtosis_crest(&self.ver_mom[d]).1),
            samples: self.ver_mom[0][0] as usize,
            clipped: self.syn.clipped(),
            drive_samples: self.drive_samples,
            frame: self.cfg.frame,
            averaging_frames: self.cfg.averaging_frames,
        }
    }
}

/// Runs a random test on `rig` to the end of its schedule (or its abort). `hook(t, rig)` runs
/// before every cycle (plant changes in tests, operator requests).
pub fn run_random<R: Rig>(
    rig: &mut R,
    frf: &Frf,
    cfg: &RandomConfig,
    hook: &mut dyn FnMut(f64, &mut R, &mut LevelControl),
) -> Result<RandomResult, VibError> {
    run_random_observed(rig, frf, cfg, hook, &mut ())
}

/// [`run_random`] telling `observer` of every analysis frame (once per frame, after its
/// update, with a [`RandomLiveView`]; never per cycle).
pub fn run_random_observed<R: Rig>(
    rig: &mut R,
    frf: &Frf,
    cfg: &RandomConfig,
    hook: &mut dyn FnMut(f64, &mut R, &mut LevelControl),
    observer: &mut dyn RandomObserver,
) -> Result<RandomResult, VibError> {
    let mut rc = RandomControl::new(cfg.clone(), frf, rig.rate())?;
    let mut frames = Vec::new();
    let limit =
        cfg.schedule.duration() + cfg.schedule.abort_ramp_s + 10.0 * cfg.schedule.ramp_s + 1.0;
    while !rc.done() {
        let t = rc.time();
        if t > limit {
            break;
        }
        hook(t, rig, rc.level());
        // An abort the hook asked for (the operator's) is the result's abort, too.
        if rc.pending_abort.is_none() && rc.level.aborting() {
            rc.pending_abort = Some((t, AbortCause::Operator));
        }
        let x = rc.next_drive();
        match rig.step(&x) {
            Ok(y) => {
                if let Some(f) = rc.observe(&y.control, &y.channels) {
                    observer.random(&RandomLiveView::new(&rc, &f));
                    frames.push(f);
                }
            }
            Err(e) => {
                rc.abort(AbortCause::Rig(e));
                // The rig is gone: nothing more can be sent.
                break;
            }
        }
    }
    let ramp = rc.abort_cause().map(|(t, _)| rc.time() - t);
    Ok(rc.result(frames, ramp))
}

/// Watches a random test as it runs (the random half of `sequence::Observer`): called once
/// per analysis frame, after its update and tolerance check, on the test controller's
/// thread, never per control cycle. The default does nothing; `()` watches nothing.
pub trait RandomObserver {
    /// After each analysis frame's update and tolerance check.
    fn random(&mut self, _view: &RandomLiveView<'_>) {}
}

impl RandomObserver for () {}

/// The random controller's figures after one analysis frame, for a live display (the
/// console's `vib.psd`): the running control PSD (the controller's own average, the one its
/// tolerance check reads) and the (notched) reference averaged the same way, both scaled to
/// the frame's level, the tolerance bands, the specified pairs' coherence and phase, and
/// the level schedule. Every read is allocation-free.
pub struct RandomLiveView<'a> {
    rc: &'a RandomControl,
    record: &'a FrameRecord,
}

impl<'a> RandomLiveView<'a> {
    /// The view of `rc` after the frame whose record is `record`.
    pub fn new(rc: &'a RandomControl, record: &'a FrameRecord) -> Self {
        Self { rc, record }
    }

    /// The frame's record (time, level, RMS, deviations, checked/verified).
    pub fn record(&self) -> &FrameRecord {
        self.record
    }

    /// Control lines (the band's).
    pub fn lines(&self) -> usize {
        self.rc.g.len()
    }

    /// Frequency of line `i`, Hz.
    pub fn frequency(&self, i: usize) -> f64 {
        (self.rc.k0 + i) as f64 * self.rc.df
    }

    /// Line spacing, Hz.
    pub fn df(&self) -> f64 {
        self.rc.df
    }

    /// The level gain (amplitude) at the end of the frame.
    pub fn gain(&self) -> f64 {
        self.rc.frame_gain
    }

    /// Frames in the running average so far (linear up to the test's `averaging_frames`,
    /// exponential over that many after); 0 before the first steady frame.
    pub fn averages(&self) -> usize {
        self.rc.avg_count.min(self.rc.cfg.averaging_frames.max(1))
    }

    /// The running control PSD of line `i` per DOF at the frame's level, SI ((m/s²)²/Hz,
    /// (rad/s²)²/Hz); 0 before the first steady frame.
    pub fn control(&self, i: usize) -> [f64; 6] {
        let l2 = self.rc.frame_gain * self.rc.frame_gain;
        self.rc.ctl.get(i).map_or([0.0; 6], |c| c.map(|v| v * l2))
    }

    /// The reference PSD of line `i` per DOF at the frame's level (notched, averaged as the
    /// control is: what the tolerance compares it with), SI.
    pub fn reference(&self, i: usize) -> [f64; 6] {
        let l2 = self.rc.frame_gain * self.rc.frame_gain;
        self.rc.tavg.get(i).map_or([0.0; 6], |c| c.map(|v| v * l2))
    }

    /// The reference of line `i` per DOF at the frame's level as specified (no notch, no
    /// averaging), SI.
    pub fn specified(&self, i: usize) -> [f64; 6] {
        let l2 = self.rc.frame_gain * self.rc.frame_gain;
        self.rc.sref.get(i).map_or([0.0; 6], |c| c.map(|v| v * l2))
    }

    /// DOFs with a reference.
    pub fn active(&self) -> [bool; 6] {
        self.rc.active
    }

    /// The test's tolerance (warning and abort bands, ±dB about the reference).
    pub fn tolerance(&self) -> Tolerance {
        self.rc.cfg.tolerance
    }

    /// The specified pairs (DOF a, DOF b), in the test file's order.
    pub fn pairs(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.rc.cfg.matrix.pairs.iter().map(|p| (p.a, p.b))
    }

    /// Pair `q` at line `i`: the running ordinary coherence γ² and phase (degrees) of the
    /// response, and the reference's; `None` without cross equalisation, or while either
    /// auto-spectrum is still zero.
    pub fn pair(&self, q: usize, i: usize) -> Option<[f64; 4]> {
        let p = self.rc.cfg.matrix.pairs.get(q)?;
        let pa = self.rc.pavg.get(i)?;
        let &(g2r, phr) = self.rc.pref.get(q)?.get(i)?;
        let (paa, pbb, pab) = (pa[(p.a, p.a)].re, pa[(p.b, p.b)].re, pa[(p.a, p.b)]);
        if !(paa > 0.0 && pbb > 0.0) {
            return None;
        }
        Some([
            pab.norm_sqr() / (paa * pbb),
            pab.arg().to_degrees(),
            g2r,
            phr.to_degrees(),
        ])
    }

    /// The level schedule as the test file gives it.
    pub fn schedule(&self) -> &Schedule {
        &self.rc.cfg.schedule
    }

    /// Where the level controller is.
    pub fn level(&self) -> LevelView {
        self.rc.level.view()
    }
}
