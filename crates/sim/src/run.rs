//! Closed-loop runs of a controller on the simulated table, and the verification scenarios
//! (the same 6-DOF sine, short sweep and random profiles; bare table and rated payload) that
//! the tests assert on and `shaketable report control` tabulates. Not real-time (records).
#![allow(clippy::indexing_slicing)]

use super::metrics::{self, PsdFigures, SineFigures, Tracking};
use super::{SensorModel, SimError, SimPlant};
use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::{Dynamics, DynamicsError};
use shaketable_kinematics::{Pose, Table};
use shaketable_motion::control::{
    build_controller, Controller, ControllerConfig, Law, PayloadConfig,
};
use shaketable_motion::io::{
    ActuatorCommand, CommandMode, Commands, ControlFault, Measurements, MotionController, Plant,
};
use shaketable_motion::profile::{self, signal::Signal, Trajectory};
use std::path::Path;

/// Samples of a run (offsets from home).
#[derive(Clone, Debug, Default)]
pub struct Record {
    /// Control period, s.
    dt: f64,
    /// Times, s.
    time: Vec<f64>,
    /// Reference offsets.
    pub reference: Vec<[f64; 6]>,
    /// True platform offsets.
    pub actual: Vec<[f64; 6]>,
    /// Cycles with a saturated spool.
    saturated: usize,
    /// Largest FK vs platform sensor disagreement (translation m, rotation rad).
    fk_disagreement: (f64, f64),
}

/// Why a run stopped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RunError {
    /// The controller refused (at time s).
    Control(ControlFault, f64),
    /// The plant left its model (at time s).
    Plant(DynamicsError, f64),
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunError::Control(c, t) => write!(f, "controller fault at t = {t:.3} s: {c:?}"),
            RunError::Plant(e, t) => write!(f, "plant fault at t = {t:.3} s: {e}"),
        }
    }
}

impl std::error::Error for RunError {}

/// Runs `ctrl` on `plant` through `traj` at period `dt` for `traj.duration()` s.
pub fn run_closed_loop(
    ctrl: &mut Controller,
    plant: &mut SimPlant,
    traj: &Trajectory,
    dt: f64,
    mode: CommandMode,
) -> Result<Record, RunError> {
    let n = (traj.duration() / dt).round() as usize;
    let home = traj.home();
    let mut rec = Record {
        dt,
        ..Record::default()
    };
    let mut m = Measurements::zero();
    let mut cmd = Commands {
        mode,
        actuators: shaketable_kinematics::PerActuator([ActuatorCommand::hold(0.0); 6]),
    };
    plant.measure(&mut m);
    ctrl.reset(&m);
    for k in 0..=n {
        let t = k as f64 * dt;
        let sp = traj.sample(t);
        plant.measure(&mut m);
        rec.time.push(t);
        rec.reference.push((sp.pose - home).into());
        rec.actual.push((plant.pose() - home).into());
        ctrl.update(&sp, &m, dt, &mut cmd)
            .map_err(|e| RunError::Control(e, t))?;
        if cmd.actuators.iter().any(|a| a.spool.abs() >= 1.0) {
            rec.saturated += 1;
        }
        let d = ctrl.diagnostics();
        rec.fk_disagreement.0 = rec.fk_disagreement.0.max(d.fk_translation);
        rec.fk_disagreement.1 = rec.fk_disagreement.1.max(d.fk_rotation);
        plant.step(&cmd, dt);
        if let Some(e) = plant.fault() {
            return Err(RunError::Plant(e, t));
        }
    }
    Ok(rec)
}

/// The verification profiles.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TestProfile {
    /// 6-DOF sine dwell.
    Sine,
    /// Short logarithmic sweep on all DOFs.
    Sweep,
    /// Random on all DOFs.
    Random,
}

impl TestProfile {
    /// All three.
    pub const ALL: [TestProfile; 3] = [TestProfile::Sine, TestProfile::Sweep, TestProfile::Random];

    /// Name in the tables.
    pub fn name(self) -> &'static str {
        match self {
            TestProfile::Sine => "sine",
            TestProfile::Sweep => "sweep",
            TestProfile::Random => "random",
        }
    }

    /// The profile TOML (`configs/profiles/verify-*.toml`).
    fn toml(self) -> &'static str {
        match self {
            TestProfile::Sine => include_str!("../../../configs/profiles/verify-sine.toml"),
            TestProfile::Sweep => include_str!("../../../configs/profiles/verify-sweep.toml"),
            TestProfile::Random => include_str!("../../../configs/profiles/verify-random.toml"),
        }
    }

    /// The trajectory about `table`'s home, its duration scaled to `duration` s when given
    /// (the random and sine profiles only; the sweep keeps its rate).
    fn trajectory(self, table: &Table) -> Result<Trajectory, profile::ProfileError> {
        profile::parse(
            self.toml(),
            &format!("verify-{}.toml", self.name()),
            Path::new("."),
            table.home().to_vector(),
        )
    }
}

/// Bare table or the rated payload.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PayloadCase {
    /// No payload.
    Bare,
    /// 1 t, centre of mass 0.3 m off-centre.
    Rated,
}

impl PayloadCase {
    /// Both.
    pub const ALL: [PayloadCase; 2] = [PayloadCase::Bare, PayloadCase::Rated];

    /// Name in the tables.
    pub fn name(self) -> &'static str {
        match self {
            PayloadCase::Bare => "bare",
            PayloadCase::Rated => "1 t",
        }
    }

    /// The payload.
    fn payload(self) -> PayloadConfig {
        match self {
            PayloadCase::Bare => PayloadConfig::default(),
            PayloadCase::Rated => PayloadConfig::rated(),
        }
    }
}

/// Model errors of a robustness run: the controller's model vs the true plant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelError {
    /// Model payload mass / true.
    pub payload_mass: f64,
    /// Model bulk modulus / true.
    pub bulk_modulus: f64,
}

impl ModelError {
    /// An exact model.
    pub const NONE: Self = Self {
        payload_mass: 1.0,
        bulk_modulus: 1.0,
    };
}

/// The figures of one scenario.
#[derive(Clone, Debug)]
pub struct CaseResult {
    /// Law.
    pub law: Law,
    /// Payload case.
    pub payload: PayloadCase,
    /// Profile.
    pub profile: TestProfile,
    /// Tracking over the window between the fades.
    pub tracking: Tracking,
    /// Sine figures per DOF (sine profile).
    pub sine: Option<[SineFigures; 6]>,
    /// Acceleration PSD figures per DOF over the band (random profile).
    pub psd: Option<[PsdFigures; 6]>,
    /// Cycles with a saturated spool.
    pub saturated: usize,
    /// Largest FK vs platform-sensor disagreement (m, rad).
    pub fk_disagreement: (f64, f64),
}

/// Runs one scenario: `law` with its default gains (as `cfg` sets them) on the reference
/// table with `payload`, through `profile`, with model error `err`, at 1 kHz.
pub fn run_case(
    cfg: &ControllerConfig,
    payload: PayloadCase,
    profile: TestProfile,
    err: ModelError,
    mode: CommandMode,
) -> Result<CaseResult, SimError> {
    let table = Table::reference();
    let hyd = Hydraulics::reference()?;
    let truth = Dynamics::with_payload(&table, payload.payload().payload())?;
    let mut model_cfg = *cfg;
    model_cfg.payload = payload.payload();
    model_cfg.payload.mass *= err.payload_mass;
    let mut model_hyd = hyd;
    model_hyd.supply.bulk_modulus *= err.bulk_modulus;
    let mut ctrl = build_controller(&model_cfg, &table, &model_hyd, mode)?;
    let traj = profile.trajectory(&table)?;
    let home = Pose::from_vector(&traj.home());
    let mut plant = SimPlant::new(truth, hyd, &home, SensorModel::default())?;
    let dt = 1e-3;
    let rec = run_closed_loop(&mut ctrl, &mut plant, &traj, dt, mode)?;
    Ok(evaluate(cfg.law, payload, profile, &traj, &rec))
}

/// Figures of a recorded run, over the window between the fades.
fn evaluate(
    law: Law,
    payload: PayloadCase,
    profile: TestProfile,
    traj: &Trajectory,
    rec: &Record,
) -> CaseResult {
    let fade = 0.5;
    let (t0, t1) = (fade, traj.duration() - fade);
    let idx: Vec<usize> = (0..rec.time.len())
        .filter(|&i| rec.time[i] >= t0 && rec.time[i] <= t1)
        .collect();
    let r: Vec<[f64; 6]> = idx.iter().map(|&i| rec.reference[i]).collect();
    let a: Vec<[f64; 6]> = idx.iter().map(|&i| rec.actual[i]).collect();
    let t: Vec<f64> = idx.iter().map(|&i| rec.time[i]).collect();
    let tracking = metrics::tracking(&r, &a);
    let sine = (profile == TestProfile::Sine).then(|| {
        core::array::from_fn(|d| {
            let f = traj
                .channels()
                .iter()
                .find(|c| c.dof == d)
                .and_then(|c| match c.signal {
                    Signal::Sine { frequency, .. } => Some(frequency),
                    _ => None,
                })
                .unwrap_or(1.0);
            let rr: Vec<f64> = r.iter().map(|v| v[d]).collect();
            let aa: Vec<f64> = a.iter().map(|v| v[d]).collect();
            metrics::sine_figures(&t, &rr, &aa, f)
        })
    });
    let psd = (profile == TestProfile::Random).then(|| {
        core::array::from_fn(|d| {
            let rr: Vec<f64> = r.iter().map(|v| v[d]).collect();
            let aa: Vec<f64> = a.iter().map(|v| v[d]).collect();
            let ra = metrics::second_difference(&rr, rec.dt);
            let aa = metrics::second_difference(&aa, rec.dt);
            metrics::psd_figures(&ra, &aa, 1.0 / rec.dt, RANDOM_BAND, 512)
        })
    });
    CaseResult {
        law,
        payload,
        profile,
        tracking,
        sine,
        psd,
        saturated: rec.saturated,
        fk_disagreement: rec.fk_disagreement,
    }
}

/// The band of `verify-random.toml`, Hz.
const RANDOM_BAND: (f64, f64) = (3.0, 20.0);
