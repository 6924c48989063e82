//! The test file's schema as serde reads it, with its defaults (docs/vibration.md lists
//! them); the section validators turn it into the controller's configurations.

use super::super::Tolerance;
use serde::Deserialize;

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct File {
    pub(super) schema_version: u32,
    #[serde(default)]
    pub(super) name: String,
    #[serde(default)]
    pub(super) description: String,
    #[serde(rename = "type")]
    pub(super) kind: String,
    #[serde(default)]
    pub(super) identification: IdentFile,
    #[serde(default)]
    pub(super) levels: LevelsFile,
    pub(super) random: Option<RandomFile>,
    pub(super) sine: Option<SineFile>,
    pub(super) replication: Option<TwrFile>,
    #[serde(default)]
    pub(super) limit: Vec<LimitFile>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct IdentFile {
    pub(super) frame: usize,
    pub(super) band: [f64; 2],
    pub(super) translation_psd_g2: f64,
    pub(super) rotation_psd: f64,
    pub(super) averages: usize,
    pub(super) seed: u64,
}

impl Default for IdentFile {
    fn default() -> Self {
        Self {
            frame: 1024,
            band: [1.5, 80.0],
            translation_psd_g2: 1.25e-4,
            rotation_psd: 3.1e-3,
            averages: 40,
            seed: 11,
        }
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct LevelsFile {
    pub(super) steps: Vec<[f64; 2]>,
    pub(super) ramp_s: f64,
    pub(super) abort_ramp_s: f64,
}

impl Default for LevelsFile {
    fn default() -> Self {
        Self {
            steps: vec![[-12.0, 4.0], [-6.0, 4.0], [-3.0, 4.0], [0.0, 60.0]],
            ramp_s: 0.5,
            abort_ramp_s: 1.0,
        }
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ToleranceFile {
    #[serde(default = "d3")]
    pub(super) warning_db: f64,
    #[serde(default = "d6")]
    pub(super) abort_db: f64,
    #[serde(default = "d01")]
    pub(super) abort_lines_fraction: f64,
    #[serde(default = "d3")]
    pub(super) rms_abort_db: f64,
    #[serde(default = "d01")]
    pub(super) coherence_warning: f64,
    #[serde(default = "d03")]
    pub(super) coherence_abort: f64,
    #[serde(default = "d10")]
    pub(super) phase_warning_deg: f64,
    #[serde(default = "d30")]
    pub(super) phase_abort_deg: f64,
}

fn d10() -> f64 {
    10.0
}
fn d30() -> f64 {
    30.0
}

fn d3() -> f64 {
    3.0
}
fn d6() -> f64 {
    6.0
}
fn d01() -> f64 {
    0.1
}

impl Default for ToleranceFile {
    fn default() -> Self {
        let t = Tolerance::default();
        Self {
            warning_db: t.warning_db,
            abort_db: t.abort_db,
            abort_lines_fraction: t.abort_lines_fraction,
            rms_abort_db: t.rms_abort_db,
            coherence_warning: d01(),
            coherence_abort: d03(),
            phase_warning_deg: d10(),
            phase_abort_deg: d30(),
        }
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RandomFile {
    #[serde(default = "d_frame")]
    pub(super) frame: usize,
    pub(super) band: [f64; 2],
    #[serde(default = "d_avg")]
    pub(super) averaging_frames: usize,
    #[serde(default = "d_gain")]
    pub(super) equalisation_gain: f64,
    #[serde(default = "d_smooth")]
    pub(super) smoothing_lines: usize,
    #[serde(default = "d_settle")]
    pub(super) settle_frames: usize,
    #[serde(default = "d_seed")]
    pub(super) seed: u64,
    #[serde(default)]
    pub(super) tolerance: ToleranceFile,
    #[serde(default)]
    pub(super) reference: Vec<RefFile>,
    /// Coherence and phase per DOF pair.
    #[serde(default)]
    pub(super) pair: Vec<PairFile>,
    /// Gain of the cross-spectrum equalisation.
    #[serde(default = "d03")]
    pub(super) cross_equalisation_gain: f64,
    /// Drive clipping, standard deviations.
    pub(super) clip_sigma: Option<f64>,
    /// Target kurtosis of the control accelerations.
    pub(super) kurtosis: Option<f64>,
    /// The reference SDM measured from a six-channel record (instead of `reference`).
    pub(super) reference_record: Option<String>,
    /// Unit of the record's translations.
    #[serde(default = "d_g")]
    pub(super) record_translation_unit: String,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct PairFile {
    /// The two DOFs.
    pub(super) dofs: Vec<String>,
    /// Coherence γ² breakpoints [[Hz, γ²]].
    pub(super) coherence: Vec<[f64; 2]>,
    /// Constant phase, degrees.
    pub(super) phase_deg: Option<f64>,
    /// Phase breakpoints [[Hz, degrees]].
    pub(super) phase: Option<Vec<[f64; 2]>>,
}

fn d_frame() -> usize {
    1024
}
fn d_avg() -> usize {
    8
}
fn d_gain() -> f64 {
    0.5
}
fn d_smooth() -> usize {
    2
}
fn d_settle() -> usize {
    10
}
fn d_seed() -> u64 {
    5
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RefFile {
    pub(super) dof: String,
    /// Random: PSD breakpoints [[Hz, g²/Hz or (rad/s²)²/Hz]].
    pub(super) psd: Option<Vec<[f64; 2]>>,
    /// Sine: constant amplitude, g (translations).
    pub(super) amplitude_g: Option<f64>,
    /// Sine: constant amplitude, m/s² or rad/s².
    pub(super) amplitude: Option<f64>,
    /// Sine: amplitude breakpoints [[Hz, g or rad/s²]].
    pub(super) table: Option<Vec<[f64; 2]>>,
    #[serde(default)]
    pub(super) phase_deg: f64,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SineFile {
    pub(super) f_start: f64,
    pub(super) f_end: f64,
    pub(super) octaves_per_minute: f64,
    #[serde(default = "d1")]
    pub(super) warning_db: f64,
    #[serde(default = "d3")]
    pub(super) abort_db: f64,
    #[serde(default = "d05")]
    pub(super) abort_after_s: f64,
    #[serde(default = "d01")]
    pub(super) tracking_bandwidth: f64,
    #[serde(default = "d03")]
    pub(super) compression: f64,
    #[serde(default = "d001")]
    pub(super) update_s: f64,
    /// Absent: half of `warning_db`, at most 0.5 dB.
    #[serde(default)]
    pub(super) converge_db: Option<f64>,
    #[serde(default = "d_converge_tc")]
    pub(super) converge_time_constants: f64,
    #[serde(default = "d_converge_timeout")]
    pub(super) converge_timeout_s: f64,
    pub(super) reference: Vec<RefFile>,
}

fn d_converge_tc() -> f64 {
    5.0
}
fn d_converge_timeout() -> f64 {
    20.0
}

fn d1() -> f64 {
    1.0
}
fn d05() -> f64 {
    0.5
}
fn d03() -> f64 {
    0.3
}
fn d001() -> f64 {
    0.01
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct TwrFile {
    pub(super) file: String,
    #[serde(default = "d_g")]
    pub(super) translation_unit: String,
    pub(super) band: [f64; 2],
    /// The band the drive is corrected over (default: `band`): wider, the iterations also
    /// cancel the table's own motion there (its distortion), towards the band-limited record.
    #[serde(default)]
    pub(super) correction_band: Option<[f64; 2]>,
    #[serde(default = "d05")]
    pub(super) taper_hz: f64,
    #[serde(default = "d08")]
    pub(super) alpha: f64,
    #[serde(default = "d_it")]
    pub(super) iterations: usize,
    #[serde(default = "d01")]
    pub(super) target: f64,
    #[serde(default = "d1")]
    pub(super) pre_s: f64,
    #[serde(default = "d2")]
    pub(super) post_s: f64,
    /// The record's DOF columns after time (default: all six in order).
    #[serde(default)]
    pub(super) columns: Option<Vec<String>>,
}

fn d_g() -> String {
    "g".into()
}
fn d08() -> f64 {
    0.8
}
fn d_it() -> usize {
    6
}
fn d2() -> f64 {
    2.0
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct LimitFile {
    pub(super) channel: usize,
    #[serde(default)]
    pub(super) name: String,
    pub(super) dof: String,
    /// Random: limit PSD [[Hz, g²/Hz]].
    pub(super) psd: Option<Vec<[f64; 2]>>,
    /// Sine: limit amplitude [[Hz, g]].
    pub(super) amplitude_g: Option<Vec<[f64; 2]>>,
    /// Simulation only: the specimen behind the channel, a resonator on `dof`.
    pub(super) simulated_resonance: Option<ResonanceFile>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ResonanceFile {
    pub(super) frequency: f64,
    pub(super) damping: f64,
}
