//! MIMO random control in DOF space.
//!
//! Drive synthesis, every hop of n/2 samples: for each line k of the control band,
//! X_k = Z_k · diag(a_d,k g_d,k n_d,k) · η_k, where a is the line amplitude of the reference
//! PSD (cross-spectra zero: the reference SDM's Cholesky factor is its diagonal square
//! root), η_k six independent unit phasors (fresh random phases every frame), Z_k = H_k⁻¹
//! from the identified FRF, g the equalisation correction and n the response-limit notch.
//! Frames are inverse-FFT'd, sine-windowed and overlap-added (constant variance).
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
use super::levels::{LevelControl, Phase, Schedule};
use super::rig::{Rig, RigFault};
use super::spectral::{CMatrix6, CVector6, C};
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
    frames_steady: usize,
    time: f64,
    last_gain: f64,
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
        let nch = cfg.limits.len();
        let rng = Noise::new(cfg.seed);
        let level = LevelControl::new(cfg.schedule.clone());
        Ok(Self {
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
        self.syn.next_sample().map(|v| v * g)
    }

    /// Synthesises the next frame from the current correction and notches.
    fn synthesise(&mut self) {
        for l in self.lines_buf.iter_mut() {
            *l = CVector6::zeros();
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
        if !self.an.push(control) {
            return None;
        }
        let (gmin, gmax) = (self.gain_min, self.gain_max);
        self.gain_min = f64::INFINITY;
        self.gain_max = 0.0;
        Some(self.update_frame(gmin, gmax))
    }

    /// The per-frame update (equalisation, notching, tolerance). `gmin`/`gmax`: the level
    /// gain's range over the frame's last hop. Allocation-free.
    fn update_frame(&mut self, gmin: f64, gmax: f64) -> FrameRecord {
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
        if checked && self.level.at_last_step() {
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
        };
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
        }
        rec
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
        let x = rc.next_drive();
        match rig.step(&x) {
            Ok(y) => {
                if let Some(f) = rc.observe(&y.control, &y.channels) {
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
