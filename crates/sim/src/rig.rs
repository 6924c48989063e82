//! The simulated vibration rig: the motion-control issue's closed loop (the controller of the
//! deployment on [`crate::SimPlant`]) with every command passed through the runtime's
//! limiter, the control sensor and simulated specimen accelerometers (single-DOF resonators
//! on the platform) for response limiting.
//!
//! The control sensor is the deployment's accelerometer array when it has one: each channel
//! reads the specific force of its point of the platform along its own, slightly misaligned
//! axis (seeded), plus the platform's flexible modes ([`shaketable_dynamics::flex`]) and white noise of a
//! stated density; the six control accelerations are the array's least-squares
//! reconstruction ([`shaketable_vibration::array`], with the nominal axes, ω and gravity of
//! the kinematic estimate — here the true state), turned into pose-coordinate
//! accelerations. Without an array the six pose accelerations are measured directly with
//! noise (the 6-channel case).

use crate::{SensorModel, SimError, SimPlant};
use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::Dynamics;
use shaketable_kinematics::{Table, Vector6};
use shaketable_motion::control::{build_controller, Controller, ControllerConfig, PayloadConfig};
use shaketable_motion::io::Setpoint;
use shaketable_motion::io::{
    ActuatorCommand, CommandMode, Commands, Measurements, MotionController, Plant,
};
use shaketable_motion::profile::signal::Noise;
use shaketable_motion::safety::{within_limits, Limiter, Limits};
use shaketable_runtime::deployment::SafetyConfig;
use shaketable_vibration::rig::{Response, Rig, RigFault, RigStats, DRIVE_CORNER_HZ, MAX_CHANNELS};

use crate::control_sensor::{ArrayNoise, ControlSensor, CHANNEL_NOISE_DENSITY, MISALIGNMENT_RAD};
use crate::specimen::Resonator;
use crate::Specimen;
use shaketable_dynamics::flex::FlexModes;
use shaketable_vibration::array::Array;

/// What the simulated rig is built from.
#[derive(Clone, Debug)]
pub struct SimRigConfig {
    /// The controller (law, gains, model payload).
    controller: ControllerConfig,
    /// The true payload on the table.
    payload: PayloadConfig,
    /// Limits of the runtime.
    safety: SafetyConfig,
    /// Sensor models.
    pub sensors: SensorModel,
    /// Control accelerometer noise (1σ), m/s² (rotations: this / 0.5 m).
    accel_noise: f64,
    /// Drive integrator corner, Hz.
    corner_hz: f64,
    /// Control rate, Hz.
    rate_hz: f64,
    /// Response-limit channels.
    pub specimens: Vec<Specimen>,
    /// The control accelerometer array (the deployment's; `None`: the 6-channel case).
    pub array: Option<Array>,
    /// The platform's flexible modes (the table file's).
    pub flex: FlexModes,
    /// Noise density of each array channel, m/s²/√Hz (white up to the loop's Nyquist).
    pub channel_noise_density: f64,
    /// Misalignment of each channel's sensitive axis: 1σ of each rotation-vector
    /// component, rad (seeded from the sensor seed).
    pub misalignment_rad: f64,
}

impl SimRigConfig {
    /// The reference table with the rated payload, the default deployment's controller and
    /// safety, default sensors, 1 kHz.
    pub fn reference() -> Result<Self, SimError> {
        let dep = shaketable_runtime::deployment::Deployment::default_deployment()?;
        let mut controller = dep.controller_config()?;
        controller.payload = PayloadConfig::rated();
        Ok(Self {
            controller,
            payload: PayloadConfig::rated(),
            safety: dep.safety.clone(),
            sensors: SensorModel::default(),
            accel_noise: 0.02,
            corner_hz: DRIVE_CORNER_HZ,
            rate_hz: dep.loop_.rate_hz,
            specimens: Vec::new(),
            array: dep.accelerometer_array()?,
            flex: FlexModes::reference()?,
            channel_noise_density: CHANNEL_NOISE_DENSITY,
            misalignment_rad: MISALIGNMENT_RAD,
        })
    }

    /// The same on a rigid platform with the six pose accelerations measured directly
    /// (no array, no flexible modes): the plant before the accelerometer array.
    pub fn rigid(mut self) -> Self {
        self.array = None;
        self.flex = FlexModes::rigid([0.9, 0.9]);
        self
    }

    /// The same without a payload: the bare table, with a controller whose model assumes
    /// none (as a deployment for an empty table would be configured).
    pub fn bare(mut self) -> Self {
        self.payload = PayloadConfig::default();
        self.controller.payload = PayloadConfig::default();
        self
    }
}

/// The simulated table behind the vibration controller.
pub struct SimRig {
    table: Table,
    ctrl: Controller,
    plant: SimPlant,
    limiter: Limiter,
    limits: Limits,
    mode: CommandMode,
    home: Vector6,
    dt: f64,
    wc: f64,
    d: [f64; 6],
    v: [f64; 6],
    last_rates: Vector6,
    last_len: [f64; 6],
    rng: Noise,
    accel_noise: f64,
    specimens: Vec<(Specimen, Resonator)>,
    sensor: ControlSensor,
    meas: Measurements,
    cmd: Commands,
    /// Counters.
    pub stats: RigStats,
}

impl SimRig {
    /// The reference table with `cfg`, at rest at home, hydraulics of the reference table.
    pub fn new(cfg: &SimRigConfig) -> Result<Self, SimError> {
        let table = Table::reference();
        let hyd = Hydraulics::reference()?;
        Self::with(cfg, table, hyd)
    }

    /// `table` on `hyd` with `cfg`.
    fn with(cfg: &SimRigConfig, table: Table, hyd: Hydraulics) -> Result<Self, SimError> {
        if cfg.specimens.len() > MAX_CHANNELS {
            return Err(SimError::TooManyChannels {
                channels: cfg.specimens.len(),
                max: MAX_CHANNELS,
            });
        }
        if !(cfg.rate_hz.is_finite() && cfg.rate_hz > 0.0) {
            return Err(SimError::Rate {
                rate_hz: cfg.rate_hz,
            });
        }
        let mode = CommandMode::Spool;
        let ctrl = build_controller(&cfg.controller, &table, &hyd, mode)?;
        let truth = Dynamics::with_payload(&table, cfg.payload.payload())?;
        let home_pose = table.home();
        let plant = SimPlant::new(truth, hyd, &home_pose, cfg.sensors)?;
        let limits = Limits::new(&table, &cfg.safety);
        let sensor = ControlSensor::new(
            cfg.array,
            cfg.flex,
            &ArrayNoise {
                density: cfg.channel_noise_density,
                misalignment_rad: cfg.misalignment_rad,
                seed: cfg.sensors.seed,
            },
            cfg.rate_hz,
            table.gravity,
        );
        let mut s = Self {
            table,
            ctrl,
            plant,
            limiter: Limiter::new(limits),
            limits,
            mode,
            home: home_pose.to_vector(),
            dt: 1.0 / cfg.rate_hz,
            wc: 2.0 * core::f64::consts::PI * cfg.corner_hz,
            d: [0.0; 6],
            v: [0.0; 6],
            last_rates: Vector6::zeros(),
            last_len: [0.0; 6],
            rng: Noise::new(cfg.sensors.seed ^ 0xACCE1),
            accel_noise: cfg.accel_noise,
            specimens: cfg
                .specimens
                .iter()
                .map(|s| (*s, Resonator::default()))
                .collect(),
            sensor,
            meas: Measurements::zero(),
            cmd: Commands {
                mode,
                actuators: shaketable_kinematics::PerActuator([ActuatorCommand::hold(0.0); 6]),
            },
            stats: RigStats::default(),
        };
        s.plant.measure(&mut s.meas);
        s.ctrl.reset(&s.meas);
        let l = s.meas.lengths();
        s.last_len = core::array::from_fn(|i| l.get(i).copied().unwrap_or(0.0));
        s.limiter.prime(&s.last_len);
        s.last_rates = s.plant.state().rates;
        Ok(s)
    }

    /// The true platform offset from home.
    pub fn offset(&self) -> Vector6 {
        self.plant.pose() - self.home
    }

    /// The platform's flexible modes (to start a free decay in a plant study or a test).
    pub fn flex_mut(&mut self) -> &mut FlexModes {
        self.sensor.flex_mut()
    }

    /// Scales every valve's flow gain by `k` (a plant change mid-test: 0.7 = −30 %).
    pub fn scale_valve_gain(&mut self, k: f64) {
        self.plant.model_mut().hydraulics.scale_valve_flow_gain(k);
    }

    /// Replaces the true payload (a payload shift mid-test); the controller's model keeps
    /// the old one.
    pub fn set_payload(&mut self, p: &PayloadConfig) -> Result<(), SimError> {
        let d = Dynamics::with_payload(&self.table, p.payload())?;
        self.plant.model_mut().dynamics = d;
        Ok(())
    }
}

impl Rig for SimRig {
    fn rate(&self) -> f64 {
        1.0 / self.dt
    }

    fn channels(&self) -> usize {
        self.specimens.len()
    }

    fn stats(&self) -> RigStats {
        self.stats
    }

    fn step(&mut self, drive: &[f64; 6]) -> Result<Response, RigFault> {
        let dt = self.dt;
        let (wc, z2) = (self.wc, core::f64::consts::SQRT_2);
        let mut acc = [0.0; 6];
        for i in 0..6 {
            let (Some(d), Some(v), Some(a), Some(&u)) = (
                self.d.get_mut(i),
                self.v.get_mut(i),
                acc.get_mut(i),
                drive.get(i),
            ) else {
                continue;
            };
            let u = if u.is_finite() { u } else { 0.0 };
            *a = u - z2 * wc * *v - wc * wc * *d;
        }
        let sp = Setpoint {
            pose: self.home + Vector6::from(self.d),
            rates: Vector6::from(self.v),
            accel: Vector6::from(acc),
        };
        for i in 0..6 {
            if let (Some(d), Some(v), Some(a), Some(m)) = (
                self.d.get_mut(i),
                self.v.get_mut(i),
                acc.get(i),
                self.stats.max_offset.get_mut(i),
            ) {
                *v += a * dt;
                *d += *v * dt;
                *m = m.max(d.abs());
            }
        }
        self.plant.measure(&mut self.meas);
        self.ctrl
            .update(&sp, &self.meas, dt, &mut self.cmd)
            .map_err(RigFault::ControllerRefused)?;
        let l = self.meas.lengths();
        let len: [f64; 6] = core::array::from_fn(|i| l.get(i).copied().unwrap_or(f64::NAN));
        let vel: [f64; 6] = core::array::from_fn(|i| {
            (len.get(i).copied().unwrap_or(0.0) - self.last_len.get(i).copied().unwrap_or(0.0)) / dt
        });
        self.last_len = len;
        let before = self.limiter.clipped;
        self.limiter.apply(&mut self.cmd, &len, &vel, dt);
        self.stats.clipped += self.limiter.clipped - before;
        let spool = self.cmd.actuators.map(|a| a.spool);
        let pos = self.cmd.actuators.map(|a| a.position);
        let force = self.cmd.actuators.map(|a| a.force);
        if within_limits(&self.limits, self.mode, &spool, &pos, &force).is_err() {
            self.stats.beyond_limits += 1;
        }
        self.plant.step(&self.cmd, dt);
        if let Some(e) = self.plant.fault() {
            return Err(RigFault::PlantModel(e));
        }
        self.stats.cycles += 1;
        let r = self.plant.state().rates;
        let a = (r - self.last_rates) / dt;
        self.last_rates = r;
        let mut out = Response::ZERO;
        if let Some(c) = self.sensor.sense(&self.plant.state().pose, &r, &a, dt) {
            out.control = c;
        } else {
            for (i, c) in out.control.iter_mut().enumerate() {
                let sd = if i < 3 {
                    self.accel_noise
                } else {
                    self.accel_noise / 0.5
                };
                *c = a.get(i).copied().unwrap_or(0.0) + sd * self.rng.normal();
            }
        }
        // Specimens: z̈ + 2ζω ż + ω² z = −a_base; absolute acceleration a_base + z̈.
        for ((s, r), o) in self.specimens.iter_mut().zip(out.channels.iter_mut()) {
            let ab = a.get(s.dof).copied().unwrap_or(0.0);
            *o = r.step(s, ab, dt) + self.accel_noise * self.rng.normal();
        }
        if out
            .control
            .iter()
            .chain(out.channels.iter())
            .any(|v| !v.is_finite())
        {
            return Err(RigFault::NonFiniteResponse);
        }
        Ok(out)
    }
}
