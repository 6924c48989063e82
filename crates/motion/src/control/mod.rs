//! Joint-space motion control (paper §4, Fig. 11): the command generator's references, one of
//! three laws (three-variable with ΔP stabilisation, computed torque, sliding mode), and the
//! inner force/pressure loop with orifice-equation flow feed-forward that produces the spool
//! command — or, in the valve's position-loop mode, position set-points with force
//! feed-forward. Each cycle also cross-checks the platform sensor with FK of the lengths.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

pub mod config;

pub use config::{ConfigError, ControllerConfig, Law, PayloadConfig};

use crate::command::{fault_of, CommandGenerator, JointReference};
use crate::io::{
    ActuatorCommand, CommandMode, Commands, ControlFault, Measurements, MotionController, Setpoint,
};
use shaketable_dynamics::hydraulics::{hydraulic_stiffness, spool_for_flow, Hydraulics};
use shaketable_dynamics::motion::PlatformMotion;
use shaketable_dynamics::Dynamics;
use shaketable_kinematics::{Actuator, FkOptions, Pose, Table, Vector6};

/// What the last update saw and decided, for telemetry and the runtime's watchdogs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Diagnostics {
    /// The references of the last cycle.
    reference: JointReference,
    /// Length error l_d − l, m.
    length_error: Vector6,
    /// Estimated actuator rates, m/s.
    rates: Vector6,
    /// Force the law asked of the inner loop, N.
    desired_force: Vector6,
    /// Force from the measured chamber pressures, N.
    measured_force: Vector6,
    /// FK of the measured lengths vs the platform sensor: largest translation difference, m.
    pub fk_translation: f64,
    /// … and largest rotation difference, rad.
    pub fk_rotation: f64,
    /// Pose from FK of the lengths (absolute).
    fk_pose: Vector6,
    /// False when FK did not converge this cycle (the last pose is kept).
    fk_converged: bool,
}

impl Diagnostics {
    const ZERO: Self = Self {
        reference: JointReference::ZERO,
        length_error: Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        rates: Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        desired_force: Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        measured_force: Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        fk_translation: 0.0,
        fk_rotation: 0.0,
        fk_pose: Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        fk_converged: true,
    };
}

/// Per-actuator filter state.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Axis {
    length: f64,
    rate: f64,
    accel: f64,
    /// Low-passed measured force (the ΔP high-pass is force − this).
    force_lp: f64,
    /// Last cycle's feed-forward force, for its rate.
    ff_prev: f64,
}

impl Axis {
    const ZERO: Self = Self {
        length: 0.0,
        rate: 0.0,
        accel: 0.0,
        force_lp: 0.0,
        ff_prev: 0.0,
    };
}

/// One-pole low-pass coefficient for corner `hz` at step `dt` (backward Euler, always stable).
#[inline]
fn lp_alpha(hz: f64, dt: f64) -> f64 {
    let w = 2.0 * core::f64::consts::PI * hz * dt;
    w / (1.0 + w)
}

/// The motion controller: one of the three laws behind the common command generator,
/// estimator, FK cross-check and inner loop. Build it with [`build_controller`].
#[derive(Clone, Debug)]
pub struct Controller {
    cfg: ControllerConfig,
    generator: CommandGenerator,
    hydraulics: Hydraulics,
    mode: CommandMode,
    axes: [Axis; 6],
    fk_pose: Pose,
    started: bool,
    diag: Diagnostics,
}

/// Builds the controller of `cfg` for `table` (the model carries `cfg.payload`) with the
/// nominal `hydraulics` of the inner loop; `mode` comes from the deployment's `[can]`.
///
/// Not real-time safe (call it while configuring).
pub fn build_controller(
    cfg: &ControllerConfig,
    table: &Table,
    hydraulics: &Hydraulics,
    mode: CommandMode,
) -> Result<Controller, ConfigError> {
    cfg.validate()?;
    let dynamics =
        Dynamics::with_payload(table, cfg.payload.payload()).map_err(|e| ConfigError {
            field: "controller.payload".into(),
            message: e.to_string(),
        })?;
    Ok(Controller::with_dynamics(cfg, dynamics, *hydraulics, mode))
}

impl Controller {
    /// The controller of `cfg` on an explicit model (robustness studies give it a wrong one).
    fn with_dynamics(
        cfg: &ControllerConfig,
        dynamics: Dynamics,
        hydraulics: Hydraulics,
        mode: CommandMode,
    ) -> Self {
        Self {
            cfg: *cfg,
            generator: CommandGenerator::new(dynamics),
            hydraulics,
            mode,
            axes: [Axis::ZERO; 6],
            fk_pose: dynamics.table().home(),
            started: false,
            diag: Diagnostics::ZERO,
        }
    }

    /// What the last update saw and decided. Real-time safe.
    pub fn diagnostics(&self) -> &Diagnostics {
        &self.diag
    }

    fn fk_check(&mut self, m: &Measurements, lengths: &Vector6) {
        let table = self.generator.dynamics().table();
        let opts = FkOptions {
            max_iterations: self.cfg.estimator.fk_iterations,
            tolerance: 1e-10,
            max_backtracks: 4,
        };
        match table.fk(lengths, &self.fk_pose, &opts) {
            Ok(sol) => {
                self.fk_pose = sol.pose;
                self.diag.fk_converged = true;
            }
            Err(_) => self.diag.fk_converged = false,
        }
        let fk = self.fk_pose.to_vector();
        self.diag.fk_pose = fk;
        let d = fk - m.platform.pose;
        self.diag.fk_translation = d.fixed_rows::<3>(0).amax();
        self.diag.fk_rotation = d.fixed_rows::<3>(3).amax();
    }

    /// Actuator accelerations commanded by a model-based law → forces from the inverse
    /// dynamics on the measured state.
    fn model_forces(
        &self,
        pose: &Pose,
        rates: &Vector6,
        accel_cmd: &Vector6,
    ) -> Result<Vector6, ControlFault> {
        let d = self.generator.dynamics();
        let table = d.table();
        let legs = table.leg_states(pose).map_err(|e| fault_of(e.into()))?;
        let lu = table.jacobian(&legs).lu();
        let xd = lu.solve(rates).ok_or(ControlFault::Model)?;
        let jdxd = table.jacobian_dot_times_rates(&legs, &xd);
        let xdd = lu.solve(&(accel_cmd - jdxd)).ok_or(ControlFault::Model)?;
        let pm = PlatformMotion::from_pose_rates(pose, &xd, &xdd);
        Ok(d.inverse_dynamics_at(&legs, &pm).map_err(fault_of)?.forces)
    }
}

fn check_measurements(m: &Measurements) -> Result<(), ControlFault> {
    for (i, d) in m.drives.iter().enumerate() {
        if !(d.length.is_finite() && d.pressure_a.is_finite() && d.pressure_b.is_finite()) {
            return Err(ControlFault::NonFinite {
                actuator: Actuator::from_index(i),
            });
        }
    }
    if !m.platform.pose.iter().all(|v| v.is_finite()) {
        return Err(ControlFault::NonFinite { actuator: None });
    }
    Ok(())
}

impl MotionController for Controller {
    /// One control update: command generation (IK, J, J̇ẋ, inverse-dynamics feed-forward),
    /// estimation, FK cross-check, the law, the inner loops of the six actuators.
    ///
    /// Real-time safe: no allocation, no lock, no panic, no I/O.
    fn update(
        &mut self,
        setpoint: &Setpoint,
        m: &Measurements,
        dt: f64,
        out: &mut Commands,
    ) -> Result<(), ControlFault> {
        check_measurements(m)?;
        let r = self.generator.generate(setpoint)?;
        if !self.started {
            self.reset(m);
            for (a, f) in self.axes.iter_mut().zip(r.forces.iter()) {
                a.ff_prev = *f;
            }
        }
        let dt = if dt.is_finite() && dt > 0.0 {
            dt.clamp(1e-5, 0.1)
        } else {
            1e-3
        };
        let lengths = m.lengths();
        let ev = lp_alpha(self.cfg.estimator.velocity_cutoff_hz, dt);
        let ea = lp_alpha(self.cfg.estimator.acceleration_cutoff_hz, dt);
        let dp = lp_alpha(self.cfg.three_variable.dp_corner_hz, dt);
        let cyl = self.hydraulics.cylinders;
        let supply = self.hydraulics.supply;
        let mut measured_force = [0.0; 6];
        for ((a, d), (f, c)) in self
            .axes
            .iter_mut()
            .zip(m.drives.iter())
            .zip(measured_force.iter_mut().zip(cyl.iter()))
        {
            let raw = (d.length - a.length) / dt;
            let rate = a.rate + ev * (raw - a.rate);
            a.accel += ea * ((rate - a.rate) / dt - a.accel);
            a.rate = rate;
            a.length = d.length;
            *f = d.pressure_a * c.area_a - d.pressure_b * c.area_b;
            a.force_lp += dp * (*f - a.force_lp);
        }
        self.fk_check(m, &lengths);
        let rates = Vector6::from_fn(|i, _| self.axes.get(i).map_or(0.0, |a| a.rate));
        let e: [f64; 6] = (r.lengths - lengths).into();
        let ed: [f64; 6] = (r.rates - rates).into();
        let ld: [f64; 6] = r.rates.into();
        let ldd: [f64; 6] = r.accelerations.into();
        let inner = self.cfg.inner;
        // Velocity command of each actuator (the flow feed-forward) and the force the inner
        // loop holds, with its bandwidth and force-rate feed-forward.
        let mut v_cmd = [0.0; 6];
        let mut f_des = [0.0; 6];
        let (bandwidth, rate_ff) = match self.cfg.law {
            Law::ThreeVariable => {
                let g = self.cfg.three_variable;
                for (i, (v, f)) in v_cmd.iter_mut().zip(f_des.iter_mut()).enumerate() {
                    let Some(a) = self.axes.get(i) else {
                        continue;
                    };
                    let (e, ed, ld, ldd) = (at(&e, i), at(&ed, i), at(&ld, i), at(&ldd, i));
                    *v = g.ff_velocity * ld
                        + g.ff_acceleration * ldd
                        + g.kp * e
                        + g.kv * ed
                        + g.ka * (ldd - a.accel);
                    // ΔP stabilisation: the inner loop holds the slow part of the load force,
                    // so it acts on the high-passed load pressure only.
                    *f = a.force_lp;
                }
                (g.dp_gain, 0.0)
            }
            Law::ComputedTorque | Law::SlidingMode => {
                let (kp_flow, acc_cmd) = if self.cfg.law == Law::ComputedTorque {
                    let g = self.cfg.computed_torque;
                    let acc: [f64; 6] = core::array::from_fn(|i| {
                        at(&ldd, i) + g.kd * at(&ed, i) + g.kp * at(&e, i)
                    });
                    (g.kp_flow, acc)
                } else {
                    let g = self.cfg.sliding_mode;
                    let acc: [f64; 6] = core::array::from_fn(|i| {
                        let s = at(&ed, i) + g.lambda * at(&e, i);
                        at(&ldd, i)
                            + g.lambda * at(&ed, i)
                            + g.k * (s / g.boundary).clamp(-1.0, 1.0)
                    });
                    (g.kp_flow, acc)
                };
                let pose = if self.cfg.estimator.use_platform_sensor {
                    Pose::from_vector(&m.platform.pose)
                } else {
                    self.fk_pose
                };
                let forces = self.model_forces(&pose, &rates, &Vector6::from(acc_cmd))?;
                for (i, (v, f)) in v_cmd.iter_mut().zip(f_des.iter_mut()).enumerate() {
                    *v = at(&ld, i) + inner.ff_acceleration * at(&ldd, i) + kp_flow * at(&e, i);
                    *f = forces.get(i).copied().unwrap_or(0.0);
                }
                (inner.force_bandwidth, inner.force_rate_ff)
            }
        };
        out.mode = self.mode;
        for (i, cmd) in out.actuators.iter_mut().enumerate() {
            let (Some(c), Some(a), Some(d)) = (cyl.get(i), self.axes.get_mut(i), m.drives.get(i))
            else {
                continue;
            };
            let ff = r.forces.get(i).copied().unwrap_or(0.0);
            let ff_rate = (ff - a.ff_prev) / dt;
            a.ff_prev = ff;
            let fm = at(&measured_force, i);
            let fd = at(&f_des, i);
            let kh = hydraulic_stiffness(c, &supply, d.length);
            let q = c.area_a * (at(&v_cmd, i) + (bandwidth * (fd - fm) + rate_ff * ff_rate) / kh);
            let spool = spool_for_flow(
                c,
                &supply,
                q,
                d.pressure_a,
                d.pressure_b,
                inner.min_drop_fraction,
            );
            let position = r.lengths.get(i).copied().unwrap_or(d.length);
            let force = if self.cfg.law == Law::ThreeVariable {
                0.0
            } else {
                fd
            };
            if !(spool.is_finite() && force.is_finite()) {
                return Err(ControlFault::NonFinite {
                    actuator: Actuator::from_index(i),
                });
            }
            *cmd = ActuatorCommand {
                spool,
                position,
                force,
            };
        }
        self.diag.reference = r;
        self.diag.length_error = Vector6::from(e);
        self.diag.rates = rates;
        self.diag.desired_force = Vector6::from(f_des);
        self.diag.measured_force = Vector6::from(measured_force);
        Ok(())
    }

    /// Aligns the estimator with `m` (rates zero, the ΔP low-pass at the measured force,
    /// FK warm start at the platform sensor's pose). Real-time safe.
    fn reset(&mut self, m: &Measurements) {
        for ((a, d), c) in self
            .axes
            .iter_mut()
            .zip(m.drives.iter())
            .zip(self.hydraulics.cylinders.iter())
        {
            let f = d.pressure_a * c.area_a - d.pressure_b * c.area_b;
            *a = Axis {
                length: d.length,
                rate: 0.0,
                accel: 0.0,
                force_lp: f,
                ff_prev: a.ff_prev,
            };
        }
        if m.platform.pose.iter().all(|v| v.is_finite()) && m.platform.pose.norm() > 0.0 {
            self.fk_pose = Pose::from_vector(&m.platform.pose);
        }
        self.started = true;
    }
}

/// Element `i` of a six-array, 0 outside (never happens: every loop runs over 0..6).
#[inline]
fn at(a: &[f64; 6], i: usize) -> f64 {
    a.get(i).copied().unwrap_or(0.0)
}
