//! The simulated table: the dynamics crate's forward dynamics coupled with the six hydraulic
//! actuator models, a model of the drives' own position loop (for the position + force
//! mode), and sensor models with seeded noise, quantisation at the CAN scalings and one
//! cycle of latency. Deterministic; runs many times faster than real time. [`reduced`] is a
//! reduced-fidelity variant for machines too slow to run this one in real time.
#![doc = include_str!("../README.md")]
#![warn(unreachable_pub)]
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

mod control_sensor;
pub mod error;
pub mod hardware;
pub mod metrics;
pub mod nodes;
mod power;
pub mod reduced;
pub mod rig;
pub mod run;
mod specimen;
pub mod std_nodes;

pub use control_sensor::{ArrayNoise, CHANNEL_NOISE_DENSITY, MISALIGNMENT_RAD};
pub use error::{NodeError, SimError};
pub use reduced::{PlantFault, PlantModel, ReducedPlant, TablePlant};
pub use specimen::Specimen;
use specimen::VibrationSensors;

use control_sensor::ControlSensor;
use shaketable_canbus::profile::{
    ACCEL_MPS2_PER_COUNT, POSITION_M_PER_COUNT, PRESSURE_PA_PER_COUNT, ROTATION_RAD_PER_COUNT,
    SPOOL_FULL_SCALE, TRANSLATION_M_PER_COUNT,
};
use shaketable_dynamics::flex::FlexModes;
use shaketable_dynamics::hydraulics::{
    self, Cylinder, CylinderState, Hydraulics, PlantState, Supply,
};
use shaketable_dynamics::hydraulics::{hydraulic_stiffness, spool_for_flow};
use shaketable_dynamics::{Dynamics, DynamicsError};
use shaketable_kinematics::{PerActuator, Pose, Vector3, Vector6};
use shaketable_motion::io::{
    ActuatorCommand, ArrayFeedback, CommandMode, Commands, DriveFeedback, Measurements, Plant,
    PlatformFeedback, MAX_ARRAY_LINK_CHANNELS,
};
use shaketable_motion::profile::signal::Noise;
use shaketable_vibration::array::Array;

/// Sensor noise (standard deviations, before quantisation) and the drives' position loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorModel {
    /// Seed of the noise ([`Noise`]: the same seed gives the same noise, so runs repeat bit
    /// for bit).
    pub seed: u64,
    /// Position transducers, m.
    length_noise: f64,
    /// Chamber pressure transducers, Pa.
    pressure_noise: f64,
    /// Platform sensor translation, m.
    translation_noise: f64,
    /// Platform sensor rotation, rad.
    rotation_noise: f64,
    /// Platform accelerometers, m/s².
    accel_noise: f64,
    /// Quantise at the CAN scalings.
    quantise: bool,
}

impl SensorModel {
    /// Exact sensors: no noise, no quantisation (only the wire's scaling quantises what the
    /// simulated nodes send); a test's reference. The control array's own channel noise
    /// ([`ArrayNoise`]) is apart.
    pub fn exact(seed: u64) -> Self {
        Self {
            seed,
            length_noise: 0.0,
            pressure_noise: 0.0,
            translation_noise: 0.0,
            rotation_noise: 0.0,
            accel_noise: 0.0,
            quantise: false,
        }
    }
}

impl Default for SensorModel {
    fn default() -> Self {
        Self {
            seed: 1,
            length_noise: 1.0e-6,
            pressure_noise: 2.0e4,
            translation_noise: 5.0e-6,
            rotation_noise: 1.0e-5,
            accel_noise: 0.02,
            quantise: true,
        }
    }
}

impl SensorModel {
    /// Perfect sensors (no noise, no quantisation); latency stays.
    #[cfg(test)]
    fn ideal() -> Self {
        Self {
            seed: 0,
            length_noise: 0.0,
            pressure_noise: 0.0,
            translation_noise: 0.0,
            rotation_noise: 0.0,
            accel_noise: 0.0,
            quantise: false,
        }
    }
}

/// Gains of the drive's internal loop in [`CommandMode::PositionForce`]: flow from the
/// position error plus a force loop on the force feed-forward.
#[derive(Clone, Copy, Debug, PartialEq)]
struct DriveLoop {
    /// Position gain, 1/s.
    kp: f64,
    /// Force-loop bandwidth, rad/s.
    force_bandwidth: f64,
}

impl Default for DriveLoop {
    fn default() -> Self {
        Self {
            kp: 60.0,
            force_bandwidth: 100.0,
        }
    }
}

#[inline]
fn quantise(v: f64, step: f64, on: bool) -> f64 {
    if on {
        (v / step).round() * step
    } else {
        v
    }
}

/// The true state a simulated plant's sensors read.
#[derive(Clone, Copy)]
struct Truth<'a> {
    /// Plant time, s.
    time: f64,
    /// The step just taken, s (0 before the first).
    dt: f64,
    /// Actuator lengths S1–T3, m.
    lengths: &'a Vector6,
    /// Cylinder states.
    cylinders: &'a [CylinderState; 6],
    /// Absolute platform pose.
    pose: &'a Vector6,
    /// Pose-coordinate accelerations.
    acceleration: &'a Vector6,
    /// The control accelerometer array's reconstruction of them (with its own noise), which
    /// the node then reports instead of `acceleration` plus noise; `None`: the 6-channel case.
    control: Option<&'a Vector6>,
    /// The control array's raw channel readings and their count (what the sensor node sends
    /// in its TPDO3); `None` without an array.
    array: Option<(
        &'a [f64; shaketable_vibration::array::MAX_ARRAY_CHANNELS],
        usize,
    )>,
}

/// What the sensors report of a true state (actuator lengths, chamber pressures, platform
/// pose and the six pose-coordinate accelerations, specimens stepped by `dt`): Gaussian
/// noise from `rng` in a fixed order (per actuator length, p_A, p_B; then the pose; then
/// the linear acceleration), the angular accelerations and specimen channels from `vib`'s
/// own stream, and quantisation at the CAN scalings. Shared by every simulated plant so they sense alike. Allocation-free.
fn sense(
    s: &SensorModel,
    rng: &mut Noise,
    vib: &mut VibrationSensors,
    truth: &Truth<'_>,
) -> Measurements {
    let Truth {
        time,
        dt,
        lengths,
        cylinders,
        pose,
        acceleration,
        control,
        array,
    } = *truth;
    let q = s.quantise;
    let mut drives = [DriveFeedback::ZERO; 6];
    for (i, d) in drives.iter_mut().enumerate() {
        let l = lengths.get(i).copied().unwrap_or(0.0) + s.length_noise * rng.normal();
        let (pa, pb) = cylinders
            .get(i)
            .map_or((0.0, 0.0), |c| (c.pressure_a, c.pressure_b));
        let pa = pa + s.pressure_noise * rng.normal();
        let pb = pb + s.pressure_noise * rng.normal();
        *d = DriveFeedback {
            length: quantise(l, POSITION_M_PER_COUNT, q),
            pressure_a: quantise(pa, PRESSURE_PA_PER_COUNT, q),
            pressure_b: quantise(pb, PRESSURE_PA_PER_COUNT, q),
            fresh: true,
        };
    }
    let pose = Vector6::from_fn(|i, _| {
        let (sd, step) = if i < 3 {
            (s.translation_noise, TRANSLATION_M_PER_COUNT)
        } else {
            (s.rotation_noise, ROTATION_RAD_PER_COUNT)
        };
        quantise(
            pose.get(i).copied().unwrap_or(0.0) + sd * rng.normal(),
            step,
            q,
        )
    });
    let linear = Vector3::from_fn(|i, _| {
        // The noise is drawn either way, so the other sensors' sequence stays as it was.
        let direct = acceleration.get(i).copied().unwrap_or(0.0) + s.accel_noise * rng.normal();
        let v = control.and_then(|c| c.get(i).copied()).unwrap_or(direct);
        quantise(v, ACCEL_MPS2_PER_COUNT, q)
    });
    // The vibration channels draw on their own noise stream (the order above is kept).
    let (angular_acceleration, specimen) = vib.sense(s, acceleration, control, dt);
    Measurements {
        time,
        drives: PerActuator(drives),
        platform: PlatformFeedback {
            pose,
            acceleration: linear,
            angular_acceleration,
            fresh: true,
        },
        specimen,
        array: array.map_or(ArrayFeedback::NONE, |(y, n)| {
            let n = n.min(MAX_ARRAY_LINK_CHANNELS);
            let mut values = [0.0; MAX_ARRAY_LINK_CHANNELS];
            for (v, r) in values.iter_mut().zip(y.iter()).take(n) {
                *v = quantise(*r, ACCEL_MPS2_PER_COUNT, q);
            }
            ArrayFeedback {
                values,
                channels: n as u8,
                fresh: true,
            }
        }),
    }
}

/// The spool one valve sees: the controller's in spool mode, or in position + force mode the
/// drive's own loop at actuator length `l` (position gain plus a force loop on the force
/// feed-forward, through the orifice-flow inversion); saturated to ±1 and quantised to the
/// CAN spool scaling. Shared by every simulated plant.
fn valve_spool(
    mode: CommandMode,
    c: &ActuatorCommand,
    drive: &DriveLoop,
    cyl: &Cylinder,
    supply: &Supply,
    st: &CylinderState,
    l: f64,
) -> f64 {
    let u = match mode {
        CommandMode::Spool => c.spool,
        CommandMode::PositionForce => {
            let fm = cyl.pressure_force(st);
            let kh = hydraulic_stiffness(cyl, supply, l);
            let q = cyl.area_a
                * (drive.kp * (c.position - l) + drive.force_bandwidth * (c.force - fm) / kh);
            spool_for_flow(cyl, supply, q, st.pressure_a, st.pressure_b, 0.05)
        }
    };
    let u = if u.is_finite() {
        u.clamp(-1.0, 1.0)
    } else {
        0.0
    };
    let full = f64::from(SPOOL_FULL_SCALE);
    (u * full).round() / full
}

/// The simulated table as a [`Plant`].
#[derive(Clone, Debug)]
pub struct SimPlant {
    plant: hydraulics::Plant,
    state: PlantState,
    sensors: SensorModel,
    drive: DriveLoop,
    rng: Noise,
    time: f64,
    /// What `measure` returns: the sample taken one step ago.
    delayed: Measurements,
    /// The sample of the current state (delivered after the next step).
    current: Measurements,
    last_rates: Vector6,
    acceleration: Vector6,
    vib: VibrationSensors,
    last_dt: f64,
    forces: Vector6,
    fault: Option<DynamicsError>,
    power: power::PowerUnit,
    /// The control accelerometer array on the flexible platform (none: the 6-channel case).
    control: Option<ControlSensor>,
    control_acc: Vector6,
}

impl SimPlant {
    /// The table of `dynamics` (with its true payload) on `hydraulics`, at rest at `pose`
    /// with the holding pressures.
    pub fn new(
        dynamics: Dynamics,
        hydraulics: Hydraulics,
        pose: &Pose,
        sensors: SensorModel,
    ) -> Result<Self, DynamicsError> {
        let plant = hydraulics::Plant::new(dynamics, hydraulics);
        let state = plant.rest_state(pose)?;
        let power = power::PowerUnit::new(
            hydraulics.supply.supply_pressure,
            hydraulics.supply.tank_pressure,
        );
        let mut s = Self {
            plant,
            state,
            sensors,
            drive: DriveLoop::default(),
            rng: Noise::new(sensors.seed),
            time: 0.0,
            delayed: Measurements::zero(),
            current: Measurements::zero(),
            last_rates: Vector6::zeros(),
            acceleration: Vector6::zeros(),
            vib: VibrationSensors::new(sensors.seed),
            last_dt: 0.0,
            forces: Vector6::zeros(),
            fault: None,
            power,
            control: None,
            control_acc: Vector6::zeros(),
        };
        s.sample();
        s.delayed = s.current;
        Ok(s)
    }

    /// Mounts simulated specimen accelerometers on the sensor node's channels 0.. .
    pub fn set_specimens(&mut self, specimens: &[Specimen]) -> Result<(), NodeError> {
        self.vib.set_specimens(specimens)
    }

    /// Puts the control accelerometer `array` on the platform with its flexible modes
    /// `flex` and channel errors `noise` (at `rate_hz`, under `gravity`, base frame): the
    /// sensor node then reports the array's reconstruction as its six accelerations and the
    /// raw channels (`Measurements::array`, its TPDO3), from which the runtime reconstructs
    /// the control point itself. `None` keeps the six pose accelerations measured directly.
    pub fn set_control_sensor(
        &mut self,
        array: Option<Array>,
        flex: FlexModes,
        noise: &ArrayNoise,
        rate_hz: f64,
        gravity: Vector3,
    ) {
        self.control = array
            .is_some()
            .then(|| ControlSensor::new(array, flex, noise, rate_hz, gravity));
    }

    /// The true state.
    fn state(&self) -> &PlantState {
        &self.state
    }

    /// The plant model (mechanics and hydraulics), for plant changes mid-run (valve gain,
    /// payload). The state is kept.
    fn model_mut(&mut self) -> &mut hydraulics::Plant {
        &mut self.plant
    }

    /// The true platform pose (absolute).
    fn pose(&self) -> Vector6 {
        self.state.pose.to_vector()
    }

    /// The true platform pose (absolute) and actuator lengths S1…T3 (the lengths of the
    /// last good sample when the pose has no IK).
    fn truth(&self) -> (Vector6, Vector6) {
        let l = self
            .plant
            .actuator_motion(&self.state)
            .map_or_else(|_| self.current.lengths(), |(l, _)| l);
        (self.pose(), l)
    }

    /// The first failure of the model (the state is frozen from then on).
    fn fault(&self) -> Option<DynamicsError> {
        self.fault
    }

    fn sample(&mut self) {
        let lengths = self
            .plant
            .actuator_motion(&self.state)
            .map(|(l, _)| l)
            .unwrap_or_else(|_| self.current.lengths());
        let pose = self.state.pose.to_vector();
        self.current = sense(
            &self.sensors,
            &mut self.rng,
            &mut self.vib,
            &Truth {
                time: self.time,
                dt: self.last_dt,
                lengths: &lengths,
                cylinders: &self.state.cylinders,
                pose: &pose,
                acceleration: &self.acceleration,
                control: self.control.is_some().then_some(&self.control_acc),
                array: self.control.as_ref().map(|c| c.readings()),
            },
        );
    }

    /// Spool commands the valves see this step: the controller's, or the drives' own loop's
    /// in position + force mode; quantised to the CAN spool scaling.
    fn spools(&self, commands: &Commands) -> Vector6 {
        let h = &self.plant.hydraulics;
        let motion = self.plant.actuator_motion(&self.state).ok();
        Vector6::from_fn(|i, _| {
            let (Some(c), Some(cyl), Some(st)) = (
                commands.actuators.get(i),
                h.cylinders.get(i),
                self.state.cylinders.get(i),
            ) else {
                return 0.0;
            };
            let l = motion.map_or(c.position, |(l, _)| l.get(i).copied().unwrap_or(0.0));
            self.power.spool(
                i,
                valve_spool(commands.mode, c, &self.drive, cyl, &h.supply, st, l),
            )
        })
    }
}

impl Plant for SimPlant {
    /// Advances the table by `dt` with the commands held (zero-order hold). After a model
    /// failure the state stays frozen and [`TablePlant::fault`] says why. Allocation-free.
    fn step(&mut self, commands: &Commands, dt: f64) {
        if self.fault.is_some() || !(dt > 0.0 && dt.is_finite()) {
            return;
        }
        self.plant.hydraulics.supply.supply_pressure = self.power.step(dt);
        let u = self.spools(commands);
        match self.plant.step(&mut self.state, &u, dt) {
            Ok(f) => self.forces = f,
            Err(e) => {
                self.fault = Some(e);
                return;
            }
        }
        self.time += dt;
        let r = self.state.rates;
        self.acceleration = (r - self.last_rates) / dt;
        if let Some(c) = self.control.as_mut() {
            if let Some(a) = c.sense(&self.state.pose, &r, &self.acceleration, dt) {
                self.control_acc = Vector6::from(a);
            }
        }
        self.last_dt = dt;
        self.last_rates = r;
        self.delayed = self.current;
        self.sample();
    }

    /// The sensors' view one cycle late (the sample taken at the end of the previous step).
    fn measure(&mut self, out: &mut Measurements) {
        *out = self.delayed;
    }

    fn scale_valve_gain(&mut self, k: f64) -> bool {
        self.plant.hydraulics.scale_valve_flow_gain(k);
        true
    }

    fn power_unit(&mut self, pump: bool, dump_closed: bool) {
        self.power.set_outputs(pump, dump_closed);
    }

    fn stick_valve(&mut self, index: usize, spool: f64) -> bool {
        self.power.stick(index, spool);
        true
    }

    fn lose_supply(&mut self) -> bool {
        self.power.lose();
        true
    }
}
