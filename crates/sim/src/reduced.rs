//! A reduced-fidelity simulated table for machines that cannot run [`super::SimPlant`] in
//! real time (the system stage's emulated VM, where floating point runs ~100× slower than on
//! the host): the six actuators with the same valve and cylinder model as the full plant
//! (`shaketable_dynamics::hydraulics`: second-order spool with saturation, orifice flow with
//! its laminar core, chamber compressibility with stroke-dependent volumes, leakage, Coulomb
//! and viscous friction, end stops), moving the table's rigid-body dynamics linearised at
//! home — the constant joint-space inertia (J M⁻¹ Jᵀ)⁻¹ of all 19 bodies and the static load
//! that holds the table there — with the platform pose from forward kinematics of the six
//! lengths, behind the same sensor models (noise, quantisation, one step of latency).
//!
//! What it leaves out, and the full plant and the in-memory tests cover: the change of
//! inertia and gravity load with the pose, and the velocity-dependent (Coriolis,
//! centrifugal) forces. For the small motions of a test profile about home the two agree
//! closely: the tests below compare them open loop (lengths within 10 %, pressures within
//! 0.3 MPa) and in closed loop (poses within 0.3 mm, tracking errors within half).
//!
//! Integration, per sub-step of at most 0.5 ms (`DEFAULT_MAX_SUBSTEP`): the spool by
//! the trapezoidal rule (solved exactly: its model is linear), each chamber pressure by
//! backward Euler (a scalar Newton solve of the orifice law, so the stiff laminar core needs
//! no small sub-step), then the actuators by symplectic Euler with the friction and end-stop
//! damping taken implicitly along the diagonal; FK once per step, warm-started by the
//! linearised kinematics. About a tenth of the full plant's cost (its RK4 valve and chamber
//! sub-steps at 10 kHz and forward dynamics at 4 kHz). Deterministic, allocation-free, no
//! panics.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use super::error::{NodeError, SimError};
use super::{sense, valve_spool, DriveLoop, SensorModel, SimPlant};
use crate::control_sensor::rigid_readings;
use shaketable_dynamics::hydraulics::{signed_sqrt, Cylinder, CylinderState, Hydraulics, Supply};
use shaketable_dynamics::{Dynamics, DynamicsError};
use shaketable_kinematics::nalgebra::Cholesky;
use shaketable_kinematics::{
    FkError, FkOptions, Matrix6, Pose, PoseRates, Table, Vector3, Vector6,
};
use shaketable_motion::io::{Commands, Measurements, Plant};
use shaketable_motion::profile::signal::Noise;
use shaketable_vibration::array::{Array, MAX_ARRAY_CHANNELS};

/// Why the reduced plant stopped (its state is frozen from then on).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ReducedFault {
    /// Forward kinematics of the lengths failed (the lengths left the mechanism).
    Fk(FkError),
    /// A state went NaN or infinite.
    NonFinite,
}

impl std::fmt::Display for ReducedFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ReducedFault::Fk(e) => write!(f, "forward kinematics of the lengths failed: {e}"),
            ReducedFault::NonFinite => write!(f, "a plant state went non-finite"),
        }
    }
}

/// The first failure of either simulated table's model.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum PlantFault {
    /// The full plant's dynamics failed.
    Full(DynamicsError),
    /// The reduced plant failed.
    Reduced(ReducedFault),
}

impl std::fmt::Display for PlantFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PlantFault::Full(e) => write!(f, "{e}"),
            PlantFault::Reduced(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for PlantFault {}

impl std::error::Error for ReducedFault {}

/// The reduced-fidelity simulated table as a [`Plant`] (see the module documentation).
#[derive(Clone, Debug)]
pub struct ReducedPlant {
    table: Table,
    hydraulics: Hydraulics,
    /// l̈ = mobility · (F − static_load): J M⁻¹ Jᵀ at home, 1/kg.
    mobility: Matrix6,
    /// Actuator forces that hold the table at rest at home, N.
    static_load: Vector6,
    /// J⁻¹ at home: pose accelerations from actuator accelerations (the accelerometer).
    jacobian_inverse: Matrix6,
    max_substep: f64,
    lengths: Vector6,
    rates: Vector6,
    cylinders: [CylinderState; 6],
    pose: Pose,
    forces: Vector6,
    acceleration: Vector6,
    vib: super::VibrationSensors,
    last_dt: f64,
    sensors: SensorModel,
    drive: DriveLoop,
    rng: Noise,
    time: f64,
    delayed: Measurements,
    current: Measurements,
    fault: Option<ReducedFault>,
    power: super::power::PowerUnit,
    /// The deployment's control array and gravity (base frame): its channels read the rigid
    /// motion exactly (no flexible modes, noise or misalignment), the raw TPDO3 channels.
    array: Option<(Array, Vector3)>,
    array_readings: [f64; MAX_ARRAY_CHANNELS],
}

/// Forward kinematics of the lengths each step: warm-started from the last pose, converged
/// to 10 nm, a tenth of the transducers' 0.1 µm count.
const FK: FkOptions = FkOptions {
    max_iterations: 20,
    tolerance: 1.0e-8,
    max_backtracks: 10,
};

/// Newton iterations of a chamber's backward-Euler pressure, at most (it stops below
/// [`PRESSURE_TOLERANCE`]; one or two are usual).
const PRESSURE_ITERATIONS: u32 = 6;
/// Pa.
const PRESSURE_TOLERANCE: f64 = 1.0;

/// d/dΔp of [`signed_sqrt`]: (Δp²/2 + p0²) / (Δp² + p0²)^(5/4).
#[inline]
fn signed_sqrt_slope(dp: f64, p0: f64) -> f64 {
    let s = dp * dp + p0 * p0;
    let r = s.sqrt().sqrt();
    (0.5 * dp * dp + p0 * p0) / (s * r)
}

/// One chamber's pressure after a backward-Euler step of `c` = h·β/V (Pa per m³):
/// p = p₀ + c·(Q_valve(p) + q), with the valve edge open by `x` ≥ 0 from supply into the
/// chamber (`fill`) or from the chamber to tank, and the other flows `q` held.
#[inline]
fn implicit_pressure(
    supply: &Supply,
    orifice: f64,
    x: f64,
    fill: bool,
    p0: f64,
    c: f64,
    q: f64,
) -> f64 {
    let (ps, pt, lam) = (
        supply.supply_pressure,
        supply.tank_pressure,
        supply.laminar_transition,
    );
    let k = orifice * x;
    let mut p = p0;
    for _ in 0..PRESSURE_ITERATIONS {
        // Q(p) and dQ/dp (always ≤ 0: more pressure, less inflow).
        let (qv, dq) = if fill {
            (
                k * signed_sqrt(ps - p, lam),
                -k * signed_sqrt_slope(ps - p, lam),
            )
        } else {
            (
                -k * signed_sqrt(p - pt, lam),
                -k * signed_sqrt_slope(p - pt, lam),
            )
        };
        let g = p - p0 - c * (qv + q);
        let step = g / (1.0 - c * dq);
        p -= step;
        if step.abs() < PRESSURE_TOLERANCE {
            break;
        }
    }
    p.clamp(supply.min_pressure, supply.relief_pressure)
}

/// One sub-step of the spool's second-order model x″ = ω²(u − x) − 2ζω x′ by the trapezoidal
/// rule (solved exactly: the model is linear), then its mechanical stops at ±1.
#[inline]
fn spool_step(cyl: &Cylinder, s: &mut CylinderState, u: f64, h: f64) {
    let w = cyl.spool_frequency;
    let z = cyl.spool_damping;
    let a = 0.5 * h;
    let (x0, v0) = (s.spool, s.spool_rate);
    let den = 1.0 + a * a * w * w + 2.0 * a * z * w;
    let v1 = (v0 * (1.0 - a * a * w * w - 2.0 * a * z * w) + 2.0 * a * w * w * (u - x0)) / den;
    let x1 = x0 + a * (v0 + v1);
    s.spool = x1;
    s.spool_rate = v1;
    if s.spool > 1.0 {
        s.spool = 1.0;
        s.spool_rate = s.spool_rate.min(0.0);
    } else if s.spool < -1.0 {
        s.spool = -1.0;
        s.spool_rate = s.spool_rate.max(0.0);
    }
}

impl ReducedPlant {
    /// Largest sub-step, s (2 kHz).
    const DEFAULT_MAX_SUBSTEP: f64 = 5.0e-4;

    /// The table of `dynamics` (with its true payload) on `hydraulics`, linearised at home,
    /// at rest at `pose` with the pressures that hold the static load.
    fn new(
        dynamics: Dynamics,
        hydraulics: Hydraulics,
        pose: &Pose,
        sensors: SensorModel,
    ) -> Result<Self, DynamicsError> {
        let table = *dynamics.table();
        let home = table.home();
        let ts = dynamics.task_space(&home, &PoseRates::zeros())?;
        let chol = Cholesky::new(ts.mass).ok_or(DynamicsError::MassMatrixNotPositive)?;
        let j = ts.jacobian;
        let mobility = j * chol.solve(&j.transpose());
        // At home the pose-rate and twist coordinates coincide (zero angles), so J_ξ is the
        // paper's J there.
        let jacobian_inverse = j.try_inverse().ok_or(DynamicsError::NonFinite)?;
        let static_load = ts.bias_forces;
        let lengths = table.leg_states(pose)?.lengths();
        let mut s = Self {
            table,
            hydraulics,
            mobility,
            static_load,
            jacobian_inverse,
            max_substep: Self::DEFAULT_MAX_SUBSTEP,
            lengths,
            rates: Vector6::zeros(),
            cylinders: hydraulics.equilibrium(&static_load),
            pose: *pose,
            forces: static_load,
            acceleration: Vector6::zeros(),
            vib: super::VibrationSensors::new(sensors.seed),
            last_dt: 0.0,
            sensors,
            drive: DriveLoop::default(),
            rng: Noise::new(sensors.seed),
            time: 0.0,
            delayed: Measurements::zero(),
            current: Measurements::zero(),
            fault: None,
            power: super::power::PowerUnit::new(
                hydraulics.supply.supply_pressure,
                hydraulics.supply.tank_pressure,
            ),
            array: None,
            array_readings: [0.0; MAX_ARRAY_CHANNELS],
        };
        s.sample();
        s.delayed = s.current;
        Ok(s)
    }

    /// The joint-space mobility J M⁻¹ Jᵀ at home (l̈ per N), 1/kg.
    #[cfg(test)]
    fn mobility(&self) -> &Matrix6 {
        &self.mobility
    }

    /// The static load at home, N.
    #[cfg(test)]
    fn static_load(&self) -> &Vector6 {
        &self.static_load
    }

    /// The true platform pose (absolute): FK of the true lengths.
    #[cfg(test)]
    fn pose(&self) -> Vector6 {
        self.pose.to_vector()
    }

    /// True actuator lengths, m.
    #[cfg(test)]
    fn lengths(&self) -> Vector6 {
        self.lengths
    }

    /// True hydraulic states.
    #[cfg(test)]
    fn cylinders(&self) -> &[CylinderState; 6] {
        &self.cylinders
    }

    /// Simulated time, s.
    #[cfg(test)]
    fn time(&self) -> f64 {
        self.time
    }

    /// The true platform pose (absolute) and actuator lengths S1…T3.
    fn truth(&self) -> (Vector6, Vector6) {
        (self.pose.to_vector(), self.lengths)
    }

    /// The first failure (the state is frozen from then on).
    fn fault(&self) -> Option<ReducedFault> {
        self.fault
    }

    /// The spool command a valve sees: the controller's, or in position + force mode the
    /// drive's own loop (evaluated every sub-step, as a drive's local loop runs much faster
    /// than the bus); saturated and quantised to the CAN spool scaling.
    fn spool_command(&self, commands: &Commands, i: usize) -> f64 {
        let h = &self.hydraulics;
        let (Some(c), Some(cyl), Some(st), Some(l)) = (
            commands.actuators.get(i),
            h.cylinders.get(i),
            self.cylinders.get(i),
            self.lengths.get(i).copied(),
        ) else {
            return 0.0;
        };
        self.power.spool(
            i,
            valve_spool(commands.mode, c, &self.drive, cyl, &h.supply, st, l),
        )
    }

    /// One sub-step of `h` seconds.
    fn substep(&mut self, commands: &Commands, h: f64) {
        let supply = self.hydraulics.supply;
        let beta = supply.bulk_modulus;
        let mut u = [0.0; 6];
        for (i, ui) in u.iter_mut().enumerate() {
            *ui = self.spool_command(commands, i);
        }
        let mut damping = [0.0; 6];
        for i in 0..6 {
            let (Some(cyl), Some(s), Some(&ui), Some(&l), Some(&v), Some(f), Some(d)) = (
                self.hydraulics.cylinders.get(i),
                self.cylinders.get_mut(i),
                u.get(i),
                self.lengths.get(i),
                self.rates.get(i),
                self.forces.get_mut(i),
                damping.get_mut(i),
            ) else {
                continue;
            };
            spool_step(cyl, s, ui, h);
            let (va, vb) = cyl.volumes(l);
            let x = s.spool;
            let internal = cyl.internal_leakage * (s.pressure_a - s.pressure_b);
            let ext_a = cyl.external_leakage * (s.pressure_a - supply.tank_pressure);
            let ext_b = cyl.external_leakage * (s.pressure_b - supply.tank_pressure);
            // x > 0 opens P→A and B→T, x < 0 opens P→B and A→T (critically centred).
            let pa = implicit_pressure(
                &supply,
                cyl.orifice,
                x.abs(),
                x >= 0.0,
                s.pressure_a,
                h * beta / va,
                -cyl.area_a * v - internal - ext_a,
            );
            let pb = implicit_pressure(
                &supply,
                cyl.orifice,
                x.abs(),
                x < 0.0,
                s.pressure_b,
                h * beta / vb,
                cyl.area_b * v + internal - ext_b,
            );
            s.pressure_a = pa;
            s.pressure_b = pb;
            *f = cyl.force(s, l, v);
            // d(−force)/dv: viscous, the Coulomb force's build-up, end-stop contact.
            let v0 = cyl.friction_velocity.max(f64::MIN_POSITIVE);
            let t = (v / v0).tanh();
            let contact = l < cyl.length_min || l > cyl.length_max;
            *d = cyl.viscous_friction
                + cyl.coulomb_friction * (1.0 - t * t) / v0
                + if contact { cyl.stop_damping } else { 0.0 };
        }
        let acc = self.mobility * (self.forces - self.static_load);
        for i in 0..6 {
            let (Some(v), Some(l), Some(&a), Some(&d)) = (
                self.rates.get_mut(i),
                self.lengths.get_mut(i),
                acc.get(i),
                damping.get(i),
            ) else {
                continue;
            };
            let m_inv = self.mobility.get((i, i)).copied().unwrap_or(0.0);
            *v += h * a / (1.0 + h * m_inv * d);
            *l += h * *v;
        }
    }

    fn sample(&mut self) {
        let pose = self.pose.to_vector();
        if let Some((a, g)) = &self.array {
            let rates = self.jacobian_inverse * self.rates;
            self.array_readings = rigid_readings(a, &self.pose, &rates, &self.acceleration, g);
        }
        self.current = sense(
            &self.sensors,
            &mut self.rng,
            &mut self.vib,
            &super::Truth {
                time: self.time,
                dt: self.last_dt,
                lengths: &self.lengths,
                cylinders: &self.cylinders,
                pose: &pose,
                acceleration: &self.acceleration,
                control: None,
                array: self
                    .array
                    .as_ref()
                    .map(|(a, _)| (&self.array_readings, a.count())),
            },
        );
    }

    /// Mounts simulated specimen accelerometers on the sensor node's channels 0.. .
    fn set_specimens(&mut self, specimens: &[super::Specimen]) -> Result<(), NodeError> {
        self.vib.set_specimens(specimens)
    }
}

impl Plant for ReducedPlant {
    /// Advances the table by `dt` with the commands held (zero-order hold), in equal
    /// sub-steps of at most 0.5 ms. After a failure the state stays frozen and
    /// [`TablePlant::fault`] says why. Allocation-free.
    fn step(&mut self, commands: &Commands, dt: f64) {
        if self.fault.is_some() || !(dt > 0.0 && dt.is_finite()) {
            return;
        }
        let n = (dt / self.max_substep).ceil();
        let n = if n.is_finite() && n >= 1.0 {
            n as u32
        } else {
            1
        };
        let h = dt / f64::from(n);
        self.hydraulics.supply.supply_pressure = self.power.step(dt);
        let rates0 = self.rates;
        let lengths0 = self.lengths;
        for _ in 0..n {
            self.substep(commands, h);
        }
        if !(self
            .lengths
            .iter()
            .chain(self.rates.iter())
            .all(|v| v.is_finite()))
        {
            self.fault = Some(ReducedFault::NonFinite);
            return;
        }
        // Warm start from the last pose moved by the linearised kinematics (one Newton step
        // then usually converges), or from the last pose itself after a long step.
        let guess = self
            .pose
            .offset(&(self.jacobian_inverse * (self.lengths - lengths0)));
        let fk = self
            .table
            .fk(&self.lengths, &guess, &FK)
            .or_else(|_| self.table.fk(&self.lengths, &self.pose, &FK));
        match fk {
            Ok(sol) => self.pose = sol.pose,
            Err(e) => {
                self.fault = Some(ReducedFault::Fk(e));
                return;
            }
        }
        self.acceleration = self.jacobian_inverse * ((self.rates - rates0) / dt);
        self.last_dt = dt;
        self.time += dt;
        self.delayed = self.current;
        self.sample();
    }

    /// The sensors' view one step late (the sample taken at the end of the previous step).
    fn measure(&mut self, out: &mut Measurements) {
        *out = self.delayed;
    }

    fn scale_valve_gain(&mut self, k: f64) -> bool {
        self.hydraulics.scale_valve_flow_gain(k);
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

/// Which simulated table a simulator runs (`--plant full|reduced`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PlantModel {
    /// [`SimPlant`]: forward dynamics of the 19 bodies coupled with the six actuators.
    #[default]
    Full,
    /// [`ReducedPlant`]: the same actuators on the rigid-body dynamics linearised at home.
    Reduced,
}

impl PlantModel {
    /// The command-line spelling.
    pub const fn name(self) -> &'static str {
        match self {
            PlantModel::Full => "full",
            PlantModel::Reduced => "reduced",
        }
    }

    /// Parses `full` or `reduced`.
    pub fn parse(s: &str) -> Result<Self, SimError> {
        match s {
            "full" => Ok(PlantModel::Full),
            "reduced" => Ok(PlantModel::Reduced),
            _ => Err(SimError::UnknownPlant { name: s.into() }),
        }
    }

    /// The plant of this model: the table of `dynamics` on `hydraulics`, at rest at `pose`.
    pub fn build(
        self,
        dynamics: Dynamics,
        hydraulics: Hydraulics,
        pose: &Pose,
        sensors: SensorModel,
    ) -> Result<TablePlant, DynamicsError> {
        Ok(match self {
            PlantModel::Full => {
                TablePlant::Full(SimPlant::new(dynamics, hydraulics, pose, sensors)?)
            }
            PlantModel::Reduced => {
                TablePlant::Reduced(ReducedPlant::new(dynamics, hydraulics, pose, sensors)?)
            }
        })
    }
}

/// Either simulated table, as one [`Plant`] (static dispatch: the simulators' type).
// Both variants are ~6 kB (the table and two sample buffers each) and a simulator holds one
// value for its whole run: boxing would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum TablePlant {
    /// The full plant.
    Full(SimPlant),
    /// The reduced-fidelity plant.
    Reduced(ReducedPlant),
}

impl TablePlant {
    /// Mounts simulated specimen accelerometers on the sensor node's channels 0.. .
    pub fn set_specimens(&mut self, specimens: &[super::Specimen]) -> Result<(), NodeError> {
        match self {
            TablePlant::Full(p) => p.set_specimens(specimens),
            TablePlant::Reduced(p) => p.set_specimens(specimens),
        }
    }

    /// Puts the control accelerometer array on the full plant's flexible platform
    /// ([`SimPlant::set_control_sensor`]); the reduced plant keeps the six pose
    /// accelerations measured directly (false) and its array channels read the rigid
    /// motion exactly (the raw TPDO3 channels the runtime reconstructs from).
    pub fn set_control_sensor(
        &mut self,
        array: Option<shaketable_vibration::array::Array>,
        flex: shaketable_dynamics::flex::FlexModes,
        noise: &crate::ArrayNoise,
        rate_hz: f64,
        gravity: shaketable_kinematics::Vector3,
    ) -> bool {
        match self {
            TablePlant::Full(p) => {
                p.set_control_sensor(array, flex, noise, rate_hz, gravity);
                true
            }
            TablePlant::Reduced(p) => {
                p.array = array.map(|a| (a, gravity));
                false
            }
        }
    }

    /// Which one.
    #[cfg(test)]
    fn model(&self) -> PlantModel {
        match self {
            TablePlant::Full(_) => PlantModel::Full,
            TablePlant::Reduced(_) => PlantModel::Reduced,
        }
    }

    /// The model's first failure (the state is frozen from then on).
    pub fn fault(&self) -> Option<PlantFault> {
        match self {
            TablePlant::Full(p) => p.fault().map(PlantFault::Full),
            TablePlant::Reduced(p) => p.fault().map(PlantFault::Reduced),
        }
    }

    /// The true state: the platform pose (absolute) and the actuator lengths S1…T3, for
    /// tests that measure a fault's excursion (the sensors may be the fault).
    pub fn truth(&self) -> (Vector6, Vector6) {
        match self {
            TablePlant::Full(p) => p.truth(),
            TablePlant::Reduced(p) => p.truth(),
        }
    }

    /// The true platform pose (absolute).
    #[cfg(test)]
    fn pose(&self) -> Vector6 {
        match self {
            TablePlant::Full(p) => p.pose(),
            TablePlant::Reduced(p) => p.pose(),
        }
    }
}

impl Plant for TablePlant {
    fn step(&mut self, commands: &Commands, dt: f64) {
        match self {
            TablePlant::Full(p) => p.step(commands, dt),
            TablePlant::Reduced(p) => p.step(commands, dt),
        }
    }

    fn measure(&mut self, out: &mut Measurements) {
        match self {
            TablePlant::Full(p) => p.measure(out),
            TablePlant::Reduced(p) => p.measure(out),
        }
    }

    fn scale_valve_gain(&mut self, k: f64) -> bool {
        match self {
            TablePlant::Full(p) => p.scale_valve_gain(k),
            TablePlant::Reduced(p) => p.scale_valve_gain(k),
        }
    }

    fn power_unit(&mut self, pump: bool, dump_closed: bool) {
        match self {
            TablePlant::Full(p) => p.power_unit(pump, dump_closed),
            TablePlant::Reduced(p) => p.power_unit(pump, dump_closed),
        }
    }

    fn stick_valve(&mut self, index: usize, spool: f64) -> bool {
        match self {
            TablePlant::Full(p) => p.stick_valve(index, spool),
            TablePlant::Reduced(p) => p.stick_valve(index, spool),
        }
    }

    fn lose_supply(&mut self) -> bool {
        match self {
            TablePlant::Full(p) => p.lose_supply(),
            TablePlant::Reduced(p) => p.lose_supply(),
        }
    }
}

#[cfg(test)]
#[allow(clippy::indexing_slicing, clippy::unwrap_used)]
mod tests {
    use super::*;
    use shaketable_motion::control::{build_controller, ControllerConfig, Law};
    use shaketable_motion::io::{ActuatorCommand, CommandMode, MotionController};
    use shaketable_motion::profile;

    fn models() -> (Table, Dynamics, Hydraulics) {
        let table = Table::reference();
        let dynamics = Dynamics::new(&table).unwrap();
        (table, dynamics, Hydraulics::reference().unwrap())
    }

    fn spool(u: [f64; 6]) -> Commands {
        let mut c = Commands {
            mode: CommandMode::Spool,
            actuators: shaketable_kinematics::PerActuator([ActuatorCommand::hold(0.0); 6]),
        };
        for (a, u) in c.actuators.iter_mut().zip(u) {
            a.spool = u;
        }
        c
    }

    fn true_lengths(table: &Table, pose: &Vector6) -> Vector6 {
        table
            .leg_states(&Pose::from_vector(pose))
            .unwrap()
            .lengths()
    }

    #[test]
    fn mobility_is_symmetric_positive_and_the_static_load_carries_the_weight() {
        let (_, d, h) = models();
        let p = ReducedPlant::new(d, h, &d.table().home(), SensorModel::ideal()).unwrap();
        let m = p.mobility();
        assert!((m - m.transpose()).amax() <= 1e-9 * m.amax());
        let eig = m.symmetric_eigen().eigenvalues;
        assert!(eig.iter().all(|&e| e > 0.0), "{eig}");
        // Jᵀh₀ is the generalised force that holds the table: its z force is the weight of
        // what the actuators carry (the platform and part of each leg).
        let ts = d
            .task_space(&d.table().home(), &PoseRates::zeros())
            .unwrap();
        let wrench = ts.jacobian.transpose() * p.static_load();
        let g = 9.80665;
        assert!(
            wrench[2] > d.moving_platform_mass() * g && wrench[2] < d.total_mass() * g,
            "{wrench}"
        );
    }

    /// Same commands on both plants from the same rest state: the reduced plant's lengths
    /// follow the full plant's (open loop: the valves meter the flow, so the hydraulics rule).
    #[test]
    fn open_loop_response_follows_the_full_plant() {
        let (table, d, h) = models();
        let home = table.home();
        let mut full = SimPlant::new(d, h, &home, SensorModel::ideal()).unwrap();
        let mut red = ReducedPlant::new(d, h, &home, SensorModel::ideal()).unwrap();
        let l0 = red.lengths();
        let c = spool([0.03, -0.02, 0.01, 0.02, -0.03, 0.015]);
        for _ in 0..150 {
            full.step(&c, 1e-3);
            red.step(&c, 1e-3);
        }
        assert_eq!(full.fault(), None);
        assert_eq!(red.fault(), None);
        let lf = true_lengths(&table, &full.pose()) - l0;
        let lr = red.lengths() - l0;
        for i in 0..6 {
            // Millimetres of travel; the reduced plant within 10 % of the full one.
            assert!(
                lf[i].abs() > 1e-3,
                "actuator {i}: full plant moved only {}",
                lf[i]
            );
            assert!(
                (lr[i] - lf[i]).abs() <= 0.1 * lf[i].abs(),
                "actuator {i}: reduced {:.4} mm, full {:.4} mm",
                lr[i] * 1e3,
                lf[i] * 1e3
            );
        }
        // Its pose is FK of its lengths.
        let back = true_lengths(&table, &red.pose());
        assert!((back - red.lengths()).amax() < 1e-8);
        // The chamber pressures agree within 0.3 MPa (of a 21 MPa supply).
        let pf = full.state().cylinders;
        for (i, c) in red.cylinders().iter().enumerate() {
            assert!(
                (c.pressure_a - pf[i].pressure_a).abs() < 0.3e6,
                "{i}: {c:?} vs {:?}",
                pf[i]
            );
            assert!(
                (c.pressure_b - pf[i].pressure_b).abs() < 0.3e6,
                "{i}: {c:?} vs {:?}",
                pf[i]
            );
        }
    }

    /// The default 6-DOF sine under `law` at period `dt` on both plants for `seconds`:
    /// per-DOF RMS error of the true pose (full, reduced) and the largest pose difference
    /// between the plants.
    fn closed_loop(
        law: Law,
        mode: CommandMode,
        dt: f64,
        seconds: f64,
    ) -> ([f64; 6], [f64; 6], f64) {
        let (table, d, h) = models();
        let traj = profile::default_profile(table.home().to_vector()).unwrap();
        let cfg = ControllerConfig {
            law,
            ..ControllerConfig::default()
        };
        let rest = table.home();
        let mut full = SimPlant::new(d, h, &rest, SensorModel::default()).unwrap();
        let mut red = ReducedPlant::new(d, h, &rest, SensorModel::default()).unwrap();
        let mut cf = build_controller(&cfg, &table, &h, mode).unwrap();
        let mut cr = build_controller(&cfg, &table, &h, mode).unwrap();
        let (mut mf, mut mr) = (Measurements::zero(), Measurements::zero());
        let mut cmd_f = Commands {
            mode,
            actuators: shaketable_kinematics::PerActuator([ActuatorCommand::hold(0.0); 6]),
        };
        let mut cmd_r = cmd_f;
        full.measure(&mut mf);
        red.measure(&mut mr);
        cf.reset(&mf);
        cr.reset(&mr);
        let (mut sf, mut sr) = ([0.0; 6], [0.0; 6]);
        let mut apart: f64 = 0.0;
        let n = (seconds / dt).round() as usize;
        for k in 0..=n {
            let sp = traj.sample(k as f64 * dt);
            full.measure(&mut mf);
            red.measure(&mut mr);
            cf.update(&sp, &mf, dt, &mut cmd_f).unwrap();
            cr.update(&sp, &mr, dt, &mut cmd_r).unwrap();
            let (ef, er) = (full.pose() - sp.pose, red.pose() - sp.pose);
            for i in 0..6 {
                sf[i] += ef[i] * ef[i];
                sr[i] += er[i] * er[i];
            }
            apart = apart.max((full.pose() - red.pose()).amax());
            full.step(&cmd_f, dt);
            red.step(&cmd_r, dt);
            assert_eq!(full.fault(), None);
            assert_eq!(red.fault(), None);
        }
        let rms = |s: [f64; 6]| s.map(|v| (v / (n + 1) as f64).sqrt());
        (rms(sf), rms(sr), apart)
    }

    /// In closed loop the two plants move within 0.3 mm (mrad) of each other and the
    /// tracking errors agree within half of the full plant's (seen: 0.08–0.14 mm apart,
    /// errors within 1–40 %), for both laws' families, both command modes and 1 kHz or 250 Hz.
    #[test]
    fn closed_loop_sine_tracks_like_the_full_plant() {
        for (law, mode, dt) in [
            (Law::ComputedTorque, CommandMode::Spool, 1e-3),
            (Law::ThreeVariable, CommandMode::Spool, 1e-3),
            (Law::ComputedTorque, CommandMode::PositionForce, 1e-3),
            (Law::ThreeVariable, CommandMode::Spool, 4e-3),
        ] {
            let (f, r, apart) = closed_loop(law, mode, dt, 4.0);
            assert!(apart < 3e-4, "{law:?} {mode:?} {dt}: {apart:.2e} apart");
            for i in 0..6 {
                assert!(
                    (r[i] - f[i]).abs() <= 0.5 * f[i] + 1e-5,
                    "{law:?} {mode:?} {dt} DOF {i}: RMS error reduced {:.4} mm, full {:.4} mm",
                    r[i] * 1e3,
                    f[i] * 1e3
                );
            }
        }
    }

    /// Full opening towards the stops for 3 s in the drive simulator's longest step (50 ms):
    /// the actuators end on their stops (within the contact's few-mm compliance), finite.
    #[test]
    fn long_steps_into_the_end_stops_stay_bounded() {
        let (table, d, h) = models();
        let mut red = ReducedPlant::new(d, h, &table.home(), SensorModel::default()).unwrap();
        let c = spool([1.0, 1.0, 1.0, -1.0, -1.0, -1.0]);
        for _ in 0..60 {
            red.step(&c, 0.05);
        }
        assert_eq!(red.fault(), None);
        let l = red.lengths();
        for (i, cyl) in h.cylinders.iter().enumerate() {
            let stop = if i < 3 {
                cyl.length_max
            } else {
                cyl.length_min
            };
            assert!(
                (l[i] - stop).abs() < 3e-3,
                "actuator {i}: {} vs stop {stop}",
                l[i]
            );
        }
        let mut m = Measurements::zero();
        red.measure(&mut m);
        assert!(m.lengths().iter().all(|v| v.is_finite()));
        assert!(m.platform.pose.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn zero_or_invalid_steps_change_nothing() {
        let (table, d, h) = models();
        let mut red = ReducedPlant::new(d, h, &table.home(), SensorModel::default()).unwrap();
        let (mut a, mut b) = (Measurements::zero(), Measurements::zero());
        red.measure(&mut a);
        let c = spool([0.5; 6]);
        for dt in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
            red.step(&c, dt);
        }
        red.measure(&mut b);
        assert_eq!(a, b);
        assert_eq!(red.time(), 0.0);
    }

    #[test]
    fn deterministic() {
        let (table, d, h) = models();
        let run = || {
            let mut p = ReducedPlant::new(d, h, &table.home(), SensorModel::default()).unwrap();
            let mut m = Measurements::zero();
            for k in 0..500 {
                let u = 0.02 * (k as f64 * 0.01).sin();
                p.step(&spool([u, -u, u, u, -u, u]), 1e-3);
            }
            p.measure(&mut m);
            m
        };
        assert_eq!(run(), run());
    }

    #[test]
    fn plant_model_names_round_trip() {
        for m in [PlantModel::Full, PlantModel::Reduced] {
            assert_eq!(PlantModel::parse(m.name()), Ok(m));
        }
        assert!(PlantModel::parse("fast").is_err_and(|e| e.to_string().contains("full, reduced")));
        assert_eq!(PlantModel::default(), PlantModel::Full);
        let (table, d, h) = models();
        let p = PlantModel::Reduced
            .build(d, h, &table.home(), SensorModel::ideal())
            .unwrap();
        assert_eq!(p.model(), PlantModel::Reduced);
        assert!((p.pose() - table.home().to_vector()).amax() < 1e-12);
    }
}
