//! The table as the vibration controller sees it: six drive channels in, six control
//! accelerations (and the response-limit channels) out, one sample per control cycle.
//!
//! The drive of each DOF is an acceleration command (m/s² or rad/s², pose coordinates). The
//! drive integrator turns it into the motion controller's set-point — offset d, rate ḋ and
//! acceleration d̈ — through d̈ + 2ζω_c ḋ + ω_c² d = a (ζ = 1/√2): above the corner ω_c this
//! is a double integration, below it the offset stays bounded whatever the drive's DC
//! content. The FRF identified through the rig includes that high-pass.
//!
//! `shaketable_sim::rig::SimRig` is the simulated table behind this trait.

use shaketable_dynamics::DynamicsError;
use shaketable_motion::io::ControlFault;

/// Corner of the drive integrator, Hz (its high-pass keeps the offsets bounded).
pub const DRIVE_CORNER_HZ: f64 = 0.25;

/// Most response-limit channels: the specimen channels the sensor/I/O node carries.
pub use shaketable_motion::io::MAX_SPECIMEN_CHANNELS as MAX_CHANNELS;

/// One cycle's response.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Response {
    /// Control accelerations [ẍ, ÿ, z̈, α̈, β̈, γ̈] at P, m/s² and rad/s².
    pub control: [f64; 6],
    /// Response-limit channels (specimen accelerometers), m/s² (first `channels()` used).
    pub channels: [f64; MAX_CHANNELS],
}

impl Response {
    /// All zero.
    pub const ZERO: Self = Self {
        control: [0.0; 6],
        channels: [0.0; MAX_CHANNELS],
    };
}

/// Why the rig stopped responding: the faults the simulated rig and the live stream rig
/// report, typed so that a test's abort cause keeps what failed (not only its text).
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum RigFault {
    /// The motion controller refused to produce commands for the cycle's set-point.
    ControllerRefused(ControlFault),
    /// The simulated plant left its model (a singular pose, a non-finite state).
    PlantModel(DynamicsError),
    /// A control or response-limit acceleration came back NaN or infinite.
    NonFiniteResponse,
    /// The running table's runtime ended the run while the test still drove it.
    RunEnded,
    /// The response pipeline gave nothing back for a drive sample.
    NoResponse,
}

impl core::fmt::Display for RigFault {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            RigFault::ControllerRefused(c) => write!(f, "controller refused: {c:?}"),
            RigFault::PlantModel(e) => write!(f, "plant left its model: {e}"),
            RigFault::NonFiniteResponse => f.write_str("non-finite control acceleration"),
            RigFault::RunEnded => f.write_str("the run ended (stopped by the runtime)"),
            RigFault::NoResponse => f.write_str("no response"),
        }
    }
}

impl std::error::Error for RigFault {}

impl From<ControlFault> for RigFault {
    fn from(c: ControlFault) -> Self {
        RigFault::ControllerRefused(c)
    }
}

impl From<DynamicsError> for RigFault {
    fn from(e: DynamicsError) -> Self {
        RigFault::PlantModel(e)
    }
}

/// Something driven one cycle at a time.
pub trait Rig {
    /// Cycle rate, Hz.
    fn rate(&self) -> f64;
    /// Response-limit channels served.
    fn channels(&self) -> usize;
    /// One cycle with `drive` (six accelerations); the response measured this cycle.
    fn step(&mut self, drive: &[f64; 6]) -> Result<Response, RigFault>;
    /// Counters (commands clipped, beyond limits, largest offsets) where the rig keeps them.
    fn stats(&self) -> RigStats {
        RigStats::default()
    }
    /// The caller is about to compute for a while without stepping (an FRF, a replication
    /// iteration): a rig on a live table drains what it has in flight and rests the table
    /// until the next step. Simulated rigs, whose time stops with the caller, do nothing.
    fn idle(&mut self) {}
    /// A pure delay inside the rig that is known exactly, in samples (the live pipeline's
    /// lag): identification aligns the response with the drive by it and puts it back into
    /// the FRF analytically, so it costs the estimate no leakage.
    fn latency(&self) -> usize {
        0
    }
}

/// Counters of a simulated run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RigStats {
    /// Cycles run.
    pub cycles: u64,
    /// Commands the limiter had to clip.
    pub clipped: u64,
    /// Commands sent beyond a limit (after the limiter; must stay 0).
    pub beyond_limits: u64,
    /// Largest |offset| of the set-point from home per DOF.
    pub max_offset: [f64; 6],
}

/// A simulated specimen accelerometer: a single-DOF resonator mounted on the platform along
/// one translational DOF (x, y or z), its absolute acceleration measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Specimen {
    /// DOF index 0–2.
    pub dof: usize,
    /// Natural frequency, Hz.
    pub frequency: f64,
    /// Damping ratio.
    pub damping: f64,
}
