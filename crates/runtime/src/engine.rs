//! The cycle: read → update → write, as ros2_control's node does it, on the [`Hardware`]
//! seam. Read: this period's feedback in SI units with its freshness, and the hardware's
//! events. Update: lifecycle, watchdogs, set-point (ramp or profile), control law, command
//! limits. Write: the six commands, the drives' target and the I/O node's outputs; one
//! telemetry record into the queue.
//!
//! Real-time contract of [`Runtime::cycle`]: no allocation, no lock, no panic, no disk or
//! blocking socket I/O (the transport waits only until the feedback deadline). The module
//! denies `unwrap`, `expect` and indexing.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use shaketable_canbus::clock::Nanos;
use shaketable_canbus::profile::{DriveState, DriveTarget, IoInputs, IoOutputs};
use shaketable_canbus::{Actuator, NodeRole};
use shaketable_kinematics::{Dof, FkOptions, Pose, Table, Vector6};

use super::lifecycle::{io_outputs, State};
use super::timing::LoopTiming;
use crate::deployment::{Calib, Deployment, LifecycleConfig, SafetyConfig};
use crate::hardware::{Hardware, HardwareEvent, ReadStatus};
use crate::queue;
use crate::tap::{Frame, TapTx};
use crate::telemetry::{Record, TelemetryTx};
use shaketable_motion::cycle::{Reference, Request};
use shaketable_motion::io::{
    ActuatorCommand, CommandMode, Commands, ControlFault, Measurements, MotionController, Setpoint,
};
use shaketable_motion::safety::{Cause, Limiter, Limits, NonFiniteIn, Reaction};

/// Something the non-real-time side logs (through a fixed-capacity lock-free queue; the cycle
/// never waits on it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// Lifecycle transition.
    State {
        /// Loop time, s.
        t: f64,
        /// From.
        from: State,
        /// To.
        to: State,
    },
    /// A watchdog, request or profile end caused a stop.
    Stop {
        /// Loop time, s.
        t: f64,
        /// Why.
        cause: Cause,
        /// What the runtime does about it.
        reaction: Reaction,
    },
    /// A drive changed CiA 408 state.
    Drive {
        /// Loop time, s.
        t: f64,
        /// Actuator.
        actuator: Actuator,
        /// New state.
        to: DriveState,
    },
    /// A valve's CiA 408 status-word flags changed (standard profile: bit 4 local mode, 9
    /// ramp running, 10 limit touched, 11 control deviation).
    DriveFlags {
        /// Loop time, s.
        t: f64,
        /// Actuator.
        actuator: Actuator,
        /// The flags now (`cia::StatusFlags` bits).
        flags: u16,
    },
    /// Pause or resume took effect.
    Request {
        /// Loop time, s.
        t: f64,
        /// Which.
        request: Request,
    },
}

/// Everything the runtime needs, derived once from the deployment and the table.
#[derive(Debug, Clone)]
pub struct RuntimeConfig {
    /// Loop period, ns.
    pub period_ns: u64,
    /// Feedback window after SYNC, ns.
    feedback_ns: u64,
    /// Longest period between two wake-ups before the period watchdog stops the run, ns.
    max_period_ns: u64,
    /// Command mode.
    pub mode: CommandMode,
    /// Lifecycle timings.
    lifecycle: LifecycleConfig,
    /// Safety bounds.
    safety: SafetyConfig,
    /// Command limits.
    limits: Limits,
    calib: [Calib; 6],
    sensor_rotation: [f64; 3],
    sensor_translation: [f64; 3],
    /// The table's hydraulics as the plausibility checks use them (`None`: no hydraulic
    /// model given, so the valve-model and chamber-pressure checks are off).
    hydraulics: Option<HydraulicModel>,
}

/// What the valve-model and chamber-pressure checks know of the hydraulics: nominal supply
/// and tank pressure, and per actuator (S1…T3) the piston areas and the valves' orifice
/// coefficient (`shaketable_dynamics::hydraulics`' critically centred four-way valve).
#[derive(Debug, Clone, Copy, PartialEq)]
struct HydraulicModel {
    supply: f64,
    tank: f64,
    bulk_modulus: f64,
    area_a: [f64; 6],
    area_b: [f64; 6],
    orifice: [f64; 6],
    dead_a: [f64; 6],
    dead_b: [f64; 6],
    length_min: [f64; 6],
    stroke: [f64; 6],
}

impl HydraulicModel {
    /// The valve-balance pressure of actuator `i` and what it is with the supply at `ps`:
    /// in steady flow through a critically centred valve with equal edges,
    /// A_B²(p_s − p_A) = A_A²(p_B − p_t), so A_B²·p_A + A_A²·p_B = A_B²·p_s + A_A²·p_t
    /// whatever the load and the flow (and at rest with the spool centred, from the
    /// equilibrium); normalised so that it reads p_A + p_B for equal areas.
    fn balance(&self, i: usize, pa: f64, pb: f64) -> Option<(f64, f64, f64)> {
        let (a, b) = (*self.area_a.get(i)?, *self.area_b.get(i)?);
        let n = a * a + b * b;
        if n.is_nan() || n <= 0.0 {
            return None;
        }
        let (wa, wb) = (2.0 * b * b / n, 2.0 * a * a / n);
        // (measured balance, its weight on p_s, its tank part).
        Some((wa * pa + wb * pb, wa, wb * self.tank))
    }

    /// Length change the oil columns of actuator `i` at length `l` take up when its chamber
    /// pressures change by `dpa`, `dpb` (compressibility: the valve's flow fills them
    /// instead of moving the piston), m: (V_A·Δp_A − V_B·Δp_B) / (β·(A_A + A_B)).
    fn compression(&self, i: usize, l: f64, dpa: f64, dpb: f64) -> f64 {
        let (Some(&a), Some(&b), Some(&va), Some(&vb), Some(&l0), Some(&st)) = (
            self.area_a.get(i),
            self.area_b.get(i),
            self.dead_a.get(i),
            self.dead_b.get(i),
            self.length_min.get(i),
            self.stroke.get(i),
        ) else {
            return 0.0;
        };
        let y = (l - l0).max(0.0).min(st);
        let c = ((va + a * y) * dpa - (vb + b * (st - y)) * dpb) / (self.bulk_modulus * (a + b));
        if c.is_finite() {
            c
        } else {
            0.0
        }
    }

    /// Piston velocity the valve of actuator `i` gives at spool `x` with the nominal supply
    /// and the measured load pressure, m/s (the orifice law with equal drops on both
    /// edges, as `spool_for_flow` inverts it).
    fn velocity(&self, i: usize, x: f64, pa: f64, pb: f64) -> f64 {
        let (Some(&a), Some(&b), Some(&k)) =
            (self.area_a.get(i), self.area_b.get(i), self.orifice.get(i))
        else {
            return 0.0;
        };
        let span = self.supply - self.tank;
        let load = pa - pb;
        let drop = if x >= 0.0 {
            0.5 * (span - load)
        } else {
            0.5 * (span + load)
        };
        let drop = drop.clamp(0.05 * span, span);
        let area = if x >= 0.0 { a } else { b };
        let v = k * x * drop.sqrt() / area;
        if v.is_finite() {
            v
        } else {
            0.0
        }
    }
}

impl RuntimeConfig {
    /// From a validated deployment and the table.
    pub fn new(d: &Deployment, table: &Table) -> RuntimeConfig {
        let period_ns = (1e9 / d.loop_.rate_hz).round() as u64;
        RuntimeConfig {
            period_ns,
            feedback_ns: (period_ns as f64 * d.loop_.feedback_fraction) as u64,
            max_period_ns: (d.max_period_s() * 1e9).round() as u64,
            mode: d.can.command_mode,
            lifecycle: d.lifecycle.clone(),
            safety: d.safety.clone(),
            limits: Limits::new(table, &d.safety),
            calib: d.calibration(),
            sensor_rotation: d.calibration.platform_sensor.rotation,
            sensor_translation: d.calibration.platform_sensor.translation,
            hydraulics: None,
        }
    }

    /// With the table's hydraulics: arms the valve-model check (spool mode) and the
    /// chamber-pressure and supply checks (docs/safety.md). `run` and `simulate` always give
    /// them; only tests on plants without hydraulics leave them out.
    pub fn with_hydraulics(mut self, h: &shaketable_dynamics::hydraulics::Hydraulics) -> Self {
        self.hydraulics = Some(HydraulicModel {
            supply: h.supply.supply_pressure,
            tank: h.supply.tank_pressure,
            bulk_modulus: h.supply.bulk_modulus,
            area_a: h.cylinders.map(|c| c.area_a),
            area_b: h.cylinders.map(|c| c.area_b),
            orifice: h.cylinders.map(|c| c.orifice),
            dead_a: h.cylinders.map(|c| c.dead_volume_a),
            dead_b: h.cylinders.map(|c| c.dead_volume_b),
            length_min: h.cylinders.map(|c| c.length_min),
            stroke: h.cylinders.map(|c| c.stroke()),
        });
        self
    }

    /// Calibration of S1…T3.
    pub fn calibration(&self) -> [Calib; 6] {
        self.calib
    }

    /// Sensor frame in the platform frame: rotation (roll, pitch, yaw) and translation.
    pub fn sensor_frame(&self) -> ([f64; 3], [f64; 3]) {
        (self.sensor_rotation, self.sensor_translation)
    }
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// Final state (finalized or fault).
    pub state: State,
    /// First cause of the stop (profile end for a completed run).
    pub cause: Option<Cause>,
    /// Every state the run went through, bit i = state code i.
    pub visited: u16,
}

/// Per-DOF statistics accumulated by the cycle (allocation-free).
#[derive(Debug, Clone, Copy, Default)]
pub struct TrackingStats {
    /// Samples (running state only).
    pub n: u64,
    /// Σ e² of the actuator length error, per actuator.
    pub sum_sq_len: [f64; 6],
    /// Peak |e| per actuator, m.
    pub peak_len: [f64; 6],
    /// Σ e² of the platform pose error (FK of the measured lengths vs the set-point).
    pub sum_sq_pose: [f64; 6],
    /// Peak |e| per pose coordinate.
    pub(crate) peak_pose: [f64; 6],
    /// Σ r² of the set-point about home (for normalised errors).
    pub(crate) sum_sq_ref: [f64; 6],
}

/// A per-coordinate second-order ramp (velocity and acceleration limited) to a target pose.
#[derive(Debug, Clone, Copy)]
struct Ramp {
    pos: [f64; 6],
    vel: [f64; 6],
}

impl Ramp {
    fn step(&mut self, target: &[f64; 6], vmax: f64, amax: f64, dt: f64) -> Setpoint {
        let mut acc = [0.0; 6];
        for ((p, v), (tg, a)) in self
            .pos
            .iter_mut()
            .zip(self.vel.iter_mut())
            .zip(target.iter().zip(acc.iter_mut()))
        {
            let e = tg - *p;
            // Fastest velocity from which the target can still be reached at amax, and never
            // more than lands on it this step: without that bound the discrete braking curve
            // (√ of the distance, infinitely steep at the target) overshoots by about amax·dt
            // every step and chatters around the target for ever at low loop rates.
            let v_des = e.signum() * vmax.min((2.0 * amax * e.abs()).sqrt()).min(e.abs() / dt);
            // Not `f64::clamp`: it panics on NaN bounds; the cycle never panics.
            let dv = (v_des - *v).max(-amax * dt).min(amax * dt);
            *a = dv / dt;
            *v += dv;
            *p += *v * dt;
            if (tg - *p).abs() < 1e-12 && v.abs() <= amax * dt && e.abs() < 1e-12 {
                *p = *tg;
                *v = 0.0;
            }
        }
        Setpoint {
            pose: Vector6::from_row_slice(&self.pos),
            rates: Vector6::from_row_slice(&self.vel),
            accel: Vector6::from_row_slice(&acc),
        }
    }

    /// Time the ramp needs, at most, from where it is to `target` at `vmax` and `amax`:
    /// braking its velocity, the distance at `vmax` and the two velocity ramps, per
    /// coordinate. Non-finite for a non-finite start.
    fn time_to(&self, target: &[f64; 6], vmax: f64, amax: f64) -> f64 {
        self.pos
            .iter()
            .zip(self.vel.iter())
            .zip(target.iter())
            .map(|((p, v), t)| {
                let brake = v.abs() / amax;
                let d = (t - p).abs() + v * v / (2.0 * amax);
                brake + d / vmax + 2.0 * vmax / amax
            })
            .fold(
                0.0,
                |a: f64, b| if b.is_nan() { f64::NAN } else { a.max(b) },
            )
    }

    fn reached(&self, target: &[f64; 6], tol: f64) -> bool {
        self.pos
            .iter()
            .zip(target.iter())
            .zip(self.vel.iter())
            .all(|((p, t), v)| (p - t).abs() <= tol && v.abs() <= 1e-3)
    }
}

fn arr(v: &Vector6) -> [f64; 6] {
    [v[0], v[1], v[2], v[3], v[4], v[5]]
}

/// How far the measured length may lag the valve flow model's prediction, s: the command's
/// and the feedback's latency on the bus, the spool's dynamics and the mechanics' (measured
/// on the full simulated plant: up to ~15 ms at a reversal of the default profile). The
/// valve-model check accepts a measured change anywhere between its prediction and its
/// prediction this much later.
const VALVE_MODEL_LAG_S: f64 = 0.02;

/// Cycles of the valve model's prediction kept (the longest lag it allows, plus one).
const VM_RING: usize = 64;

/// The valve-model check's history (allocation-free: fixed arrays).
#[derive(Debug, Clone, Copy)]
struct ValveModelState {
    /// Predicted valve displacement since the history started, m (S1…T3).
    cum: [f64; 6],
    /// Chamber pressures when it started (the compression's reference), Pa.
    ref_p: [[f64; 2]; 6],
    /// The last predictions (compression included), newest at `head`.
    ring: [[f64; 6]; VM_RING],
    head: usize,
    len: usize,
    /// Cycles into the current window; its start: measured lengths, prediction now and
    /// late.
    cycles: u32,
    start_m: [f64; 6],
    start_now: [f64; 6],
    start_late: [f64; 6],
}

impl Default for ValveModelState {
    fn default() -> Self {
        ValveModelState {
            cum: [0.0; 6],
            ref_p: [[0.0; 2]; 6],
            ring: [[0.0; 6]; VM_RING],
            head: 0,
            len: 0,
            cycles: 0,
            start_m: [0.0; 6],
            start_now: [0.0; 6],
            start_late: [0.0; 6],
        }
    }
}

/// Longest homing or controlled stop whatever the ramp's own time (a non-finite start
/// included), s: the lifecycle's ranges keep the computed time-outs far below it.
const MAX_PHASE_S: f64 = 600.0;

/// Time-out of a ramp phase (homing, controlled stop) that needs `ramp_s` by itself:
/// twice that, plus `slack_s`, never more than [`MAX_PHASE_S`] (NaN gives the maximum).
fn phase_timeout(ramp_s: f64, slack_s: f64) -> f64 {
    (2.0 * ramp_s + slack_s).min(MAX_PHASE_S)
}

const NODES: usize = 7;
/// The sensor/I/O node's index in the per-node books (and its bit in telemetry's `fresh`).
const IO: usize = 6;

/// The runtime: lifecycle, watchdogs, limits and the control law around one
/// [`MotionController`]. Build it (not real-time), then call [`Runtime::cycle`] every period.
pub struct Runtime<C: MotionController, R: Reference> {
    cfg: RuntimeConfig,
    table: Table,
    home: [f64; 6],
    ctrl: C,
    reference: R,
    state: State,
    visited: u16,
    state_since: f64,
    /// Time-out of the ramp phase in force (homing, stopping), s in the state.
    phase_limit_s: f64,
    cause: Option<Cause>,
    paused: bool,
    time_rate: f64,
    profile_t: f64,
    ramp: Ramp,
    setpoint: Setpoint,
    meas: Measurements,
    prev_len: [f64; 6],
    vel: [f64; 6],
    inputs: IoInputs,
    io_fresh_seen: bool,
    /// The hardware has a platform pose sensor (`Hardware::platform_sensor`, read each cycle).
    platform_sensor: bool,
    /// Each valve's status-word flags last reported (`ReadStatus::drive_flags`).
    drive_flags: [u16; 6],
    /// Last 8 fresh input words: bit set where the word's sequence parity was wrong.
    inputs_parity_bad: u8,
    /// The loop's last period exceeded `max_period_ns` (ns measured), for the watchdog.
    missed_period: Option<u64>,
    read: ReadStatus,
    stale: [u32; NODES],
    seen: [bool; NODES],
    track_over: u32,
    /// Consecutive cycles over the bound: length vs platform sensor, chamber pressures per
    /// actuator, supply.
    len_over: u32,
    pressure_over: [u32; 6],
    supply_over: u32,
    vm: ValveModelState,
    fk_pose: Pose,
    ref_len: [f64; 6],
    cmd: Commands,
    limiter: Limiter,
    outputs: IoOutputs,
    cycle_no: u64,
    last_wake: Option<Nanos>,
    events: Option<queue::Tx<Event>>,
    events_dropped: u64,
    telemetry: Option<TelemetryTx>,
    /// The console tap (one frame every k-th cycle).
    tap: Option<TapTx>,
    /// Last EMCY code of each node (S1…T3, IO), for the console.
    emcy: [u16; NODES],
    /// Also time each cycle's own work on CLOCK_MONOTONIC (loops on a simulated clock).
    wall_compute: bool,
    /// Loop timing.
    pub timing: LoopTiming,
    /// Tracking statistics of the running state.
    pub tracking: TrackingStats,
    overran: bool,
    /// The deadline of the last cycle, ns (a deadline the driver skipped shows against it).
    last_deadline: Option<Nanos>,
    flags_clipped: bool,
}

impl<C: MotionController, R: Reference> Runtime<C, R> {
    /// A runtime around `ctrl` playing `reference`. Not real-time safe.
    pub fn new(cfg: RuntimeConfig, table: Table, ctrl: C, reference: R) -> Self {
        let home = arr(&table.home().to_vector());
        let limiter = Limiter::new(cfg.limits);
        let mode = cfg.mode;
        Runtime {
            cfg,
            home,
            ctrl,
            reference,
            state: State::Inactive,
            visited: (1 << State::Unconfigured as u16)
                | (1 << State::Commissioning as u16)
                | (1 << State::Inactive as u16),
            state_since: 0.0,
            phase_limit_s: MAX_PHASE_S,
            cause: None,
            paused: false,
            time_rate: 1.0,
            profile_t: 0.0,
            ramp: Ramp {
                pos: home,
                vel: [0.0; 6],
            },
            setpoint: Setpoint::hold(table.home().to_vector()),
            meas: Measurements::zero(),
            prev_len: [f64::NAN; 6],
            vel: [0.0; 6],
            inputs: IoInputs(0),
            io_fresh_seen: false,
            platform_sensor: true,
            drive_flags: [0; 6],
            inputs_parity_bad: 0,
            missed_period: None,
            read: ReadStatus::default(),
            stale: [0; NODES],
            seen: [false; NODES],
            track_over: 0,
            len_over: 0,
            pressure_over: [0; 6],
            supply_over: 0,
            vm: ValveModelState::default(),
            fk_pose: table.home(),
            ref_len: [f64::NAN; 6],
            cmd: Commands {
                mode,
                actuators: shaketable_kinematics::PerActuator([ActuatorCommand::hold(0.0); 6]),
            },
            limiter,
            outputs: IoOutputs(0),
            cycle_no: 0,
            last_wake: None,
            events: None,
            events_dropped: 0,
            telemetry: None,
            tap: None,
            emcy: [0; NODES],
            wall_compute: false,
            timing: LoopTiming::default(),
            tracking: TrackingStats::default(),
            overran: false,
            last_deadline: None,
            flags_clipped: false,
            table,
        }
    }

    /// Sends events to `tx` (fixed capacity, lock-free; full = dropped and counted).
    pub fn with_events(mut self, tx: queue::Tx<Event>) -> Self {
        self.events = Some(tx);
        self
    }

    /// Sends one record per cycle to `tx`.
    pub fn with_telemetry(mut self, tx: TelemetryTx) -> Self {
        self.telemetry = Some(tx);
        self
    }

    /// Sends one [`Frame`] every k-th cycle to the console's tap (fixed capacity,
    /// lock-free; full = dropped and counted in the tap's stats).
    pub fn with_console(mut self, tx: TapTx) -> Self {
        self.tap = Some(tx);
        self
    }

    /// Also measures each cycle's compute time on CLOCK_MONOTONIC, without the time spent in
    /// simulated peers ([`Hardware::take_peer_time_ns`]: the simulated nodes and plant), into
    /// [`LoopTiming::wall_compute`]: for loops on a simulated clock, whose own compute
    /// figure is zero. Nothing else changes (telemetry keeps the loop clock's figure).
    pub fn with_wall_compute(mut self) -> Self {
        self.wall_compute = true;
        self
    }

    /// True when the next cycle can run without dropping a telemetry record or the
    /// reference missing data it would wait for on a simulated clock
    /// ([`Reference::ready`]). Only the lock-step driver asks, between cycles; the cycle
    /// itself never waits.
    pub fn ready(&self) -> bool {
        self.telemetry.as_ref().is_none_or(|t| t.room() > 0)
            && (self.state != State::Running || self.reference.ready())
    }

    /// Current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// The cause in force, if any.
    pub(crate) fn cause(&self) -> Option<Cause> {
        self.cause
    }

    /// True while paused.
    pub(crate) fn paused(&self) -> bool {
        self.paused
    }

    /// Profile time, s.
    pub(crate) fn profile_time(&self) -> f64 {
        self.profile_t
    }

    /// Profile duration, s.
    pub fn profile_duration(&self) -> f64 {
        self.reference.duration()
    }

    /// Commands clipped by the limiter.
    pub fn clipped(&self) -> u64 {
        self.limiter.clipped
    }

    /// Events dropped because the event queue was full.
    pub(crate) fn events_dropped(&self) -> u64 {
        self.events_dropped
    }

    /// The configuration.
    pub fn config(&self) -> &RuntimeConfig {
        &self.cfg
    }

    /// The set-point in force (after an emergency stop, the one the table stopped at).
    pub fn setpoint(&self) -> &Setpoint {
        &self.setpoint
    }

    /// The last measurements.
    pub fn measurements(&self) -> &Measurements {
        &self.meas
    }

    /// How the run ended so far.
    pub fn outcome(&self) -> Outcome {
        Outcome {
            state: self.state,
            cause: self.cause,
            visited: self.visited,
        }
    }

    fn emit(&mut self, e: Event) {
        if let Some(tx) = &mut self.events {
            if tx.try_send(e).is_err() {
                self.events_dropped += 1;
            }
        }
    }

    fn now_s(&self) -> f64 {
        self.meas.time
    }

    fn enter(&mut self, to: State) {
        if to == self.state {
            return;
        }
        let from = self.state;
        self.state = to;
        self.visited |= 1 << (to as u16);
        self.state_since = self.now_s();
        let t = self.now_s();
        self.emit(Event::State { t, from, to });
    }

    /// Reacts to `cause`: controlled stop or emergency stop. The first cause is kept.
    fn trip(&mut self, cause: Cause) {
        let reaction = cause.reaction();
        if self.state == State::Fault
            || (reaction == Reaction::ControlledStop
                && matches!(
                    self.state,
                    State::Stopping | State::Depressurised | State::Finalized
                ))
        {
            return;
        }
        // The first cause is the one reported, unless an emergency follows a controlled or
        // normal stop, or a fault follows a normal stop.
        let replace = match self.cause {
            None => true,
            Some(c) => {
                (reaction == Reaction::EmergencyStop && c.reaction() != Reaction::EmergencyStop)
                    || (c.is_normal() && !cause.is_normal())
            }
        };
        if replace {
            self.cause = Some(cause);
        }
        let t = self.now_s();
        self.emit(Event::Stop { t, cause, reaction });
        match reaction {
            Reaction::EmergencyStop => self.enter(State::Fault),
            Reaction::ControlledStop => match self.state {
                State::Homing | State::Running => {
                    // The ramp starts from the set-point in force, with its velocity.
                    self.ramp = Ramp {
                        pos: arr(&self.setpoint.pose),
                        vel: arr(&self.setpoint.rates),
                    };
                    let lc = &self.cfg.lifecycle;
                    let ramp_s = self.ramp.time_to(
                        &self.home,
                        lc.ramp_velocity,
                        lc.ramp_acceleration.max(2.0),
                    );
                    self.phase_limit_s = phase_timeout(ramp_s, 1.0);
                    self.enter(State::Stopping);
                }
                State::Inactive | State::Pressurising => self.enter(State::Depressurised),
                _ => {}
            },
        }
    }

    /// Applies an operator or signal request. Real-time safe.
    pub(crate) fn request(&mut self, r: Request) {
        let t = self.now_s();
        match r {
            Request::None => {}
            Request::Pause if self.state == State::Running && !self.paused => {
                self.paused = true;
                self.emit(Event::Request { t, request: r });
            }
            Request::Resume if self.paused => {
                self.paused = false;
                self.emit(Event::Request { t, request: r });
            }
            Request::Abort if self.state == State::Running && self.reference.live() => {
                // A vibration test ramps its drive down first (its abort ramp), then stops.
                self.reference.request(r);
                self.emit(Event::Request { t, request: r });
            }
            Request::Abort => self.trip(Cause::OperatorAbort),
            Request::Emergency => self.trip(Cause::EmergencyRequest),
            _ => {}
        }
        if matches!(r, Request::Pause | Request::Resume) && self.reference.live() {
            self.reference.request(r);
        }
    }

    /// After the hardware's read: which nodes have answered at all, the I/O word. Real-time
    /// safe.
    fn books(&mut self) {
        let t = self.now_s();
        for (a, now) in Actuator::ALL.into_iter().zip(self.read.drive_flags.0) {
            let Some(last) = self.drive_flags.get_mut(a.index()) else {
                continue;
            };
            if *last != now {
                *last = now;
                self.emit(Event::DriveFlags {
                    t,
                    actuator: a,
                    flags: now,
                });
            }
        }
        for (seen, d) in self.seen.iter_mut().zip(self.meas.drives.iter()) {
            *seen |= d.fresh;
        }
        if let Some(i) = self.read.inputs {
            self.inputs = i;
            self.io_fresh_seen = true;
            let odd = self.read.inputs_seq & 1 == 1;
            let bad = self.read.inputs_parity && (i.0 & IoInputs::SEQ_PARITY != 0) != odd;
            self.inputs_parity_bad = (self.inputs_parity_bad << 1) | u8::from(bad);
            if let Some(seen) = self.seen.get_mut(IO) {
                *seen = true;
            }
        }
    }

    fn lengths(&self) -> [f64; 6] {
        let mut l = [f64::NAN; 6];
        for (o, d) in l.iter_mut().zip(self.meas.drives.iter()) {
            *o = d.length;
        }
        l
    }

    /// Watchdogs over what was read. Real-time safe.
    fn watch<H: Hardware>(&mut self, hw: &mut H) {
        // Period watchdog, first (a stall explains the drives' timeouts reported below): a
        // wake-up this late means the host stalled; the drives held on their own command
        // deadline meanwhile, and nothing the loop computed before is current. An
        // emergency stop, never a catch-up of the reference.
        if let Some(ns) = self.missed_period.take() {
            self.trip(Cause::PeriodMissed {
                period_ms: ns as f64 * 1e-6,
            });
        }
        // Hardware events: heartbeats, EMCY, bus state, drive states.
        let t = self.now_s();
        while let Some(ev) = hw.poll_event() {
            match ev {
                HardwareEvent::HeartbeatLost(node) => self.trip(Cause::HeartbeatLost { node }),
                HardwareEvent::Emcy { node, code } => {
                    let i = match node {
                        NodeRole::Drive(a) => a.index(),
                        NodeRole::SensorIo => IO,
                    };
                    if let Some(e) = self.emcy.get_mut(i) {
                        *e = code;
                    }
                    self.trip(Cause::Emcy { node, code });
                }
                HardwareEvent::BusOff { bus } => self.trip(Cause::BusOff { bus }),
                HardwareEvent::DriveState { actuator, to } => {
                    self.emit(Event::Drive { t, actuator, to });
                }
                HardwareEvent::NodeRebooted(node) => self.trip(Cause::NodeRebooted { node }),
                HardwareEvent::BusErrorPassive { bus } => self.trip(Cause::BusErrorPassive { bus }),
                HardwareEvent::DuplicateNode(node) => self.trip(Cause::DuplicateNode { node }),
            }
        }
        // The I/O word must follow the frame's sequence counter (its parity bit): two wrong
        // in the last eight fresh words and the inputs are stuck. Checked before the E-stop
        // and pressure bits below, which a stuck word would report wrongly.
        if self.inputs_parity_bad.count_ones() >= 2 {
            self.trip(Cause::IoInputsStuck);
        }
        // Stale or missing feedback, per node, once the node has answered at all (before
        // that the start-up timeout covers it).
        let n_stale = self.cfg.safety.stale_cycles;
        let mut stale_cause = None;
        for node in 0..NODES {
            let fresh = if node < 6 {
                self.meas.drives.get(node).is_some_and(|d| d.fresh)
            } else if self.platform_sensor {
                self.meas.platform.fresh
            } else {
                // Without a pose sensor the I/O node's freshness is its input word's.
                self.read.inputs.is_some()
            };
            let Some(c) = self.stale.get_mut(node) else {
                continue;
            };
            if fresh {
                *c = 0;
            } else if self.seen.get(node).copied().unwrap_or(false) {
                *c += 1;
                if *c >= n_stale && stale_cause.is_none() {
                    stale_cause = Some(Cause::FeedbackStale {
                        node: role_of(node),
                        cycles: *c,
                    });
                }
            }
        }
        if let Some(c) = stale_cause {
            self.trip(c);
        }
        // Drives in fault.
        for (a, s) in Actuator::ALL.into_iter().zip(self.read.drive_state) {
            if let Some(
                s @ (DriveState::Fault | DriveState::FaultReaction | DriveState::FaultHold),
            ) = s
            {
                self.trip(Cause::DriveFault {
                    actuator: a,
                    state: Some(s),
                });
                break;
            }
        }
        // Non-finite measurements.
        for (a, d) in Actuator::ALL.into_iter().zip(self.meas.drives) {
            if d.fresh
                && !(d.length.is_finite() && d.pressure_a.is_finite() && d.pressure_b.is_finite())
            {
                self.trip(Cause::NonFinite {
                    at: NonFiniteIn::Measurements,
                    actuator: Some(a),
                });
                break;
            }
        }
        if self.meas.platform.fresh
            && !(self.meas.platform.pose.iter().all(|v| v.is_finite())
                && self
                    .meas
                    .platform
                    .acceleration
                    .iter()
                    .all(|v| v.is_finite()))
        {
            self.trip(Cause::NonFinite {
                at: NonFiniteIn::PlatformSensor,
                actuator: None,
            });
        }
        // E-stop chain and power unit (once the I/O node has reported).
        if self.io_fresh_seen && self.state != State::Fault {
            let i = self.inputs.0;
            if i & IoInputs::ESTOP_CHAIN_CLOSED == 0 {
                self.trip(Cause::EstopOpen);
            }
            if i & IoInputs::HPU_FAULT != 0 && self.state.pressurised() {
                self.trip(Cause::PowerUnitFault);
            }
            if self.state.pressurised() && i & IoInputs::HPU_PRESSURE_OK == 0 {
                self.trip(Cause::PressureLost);
            }
        }
    }

    /// Platform sensor vs FK and tracking error (states under control). Real-time safe.
    fn cross_check(&mut self) {
        let l = self.lengths();
        if !l.iter().all(|v| v.is_finite()) {
            return;
        }
        let lv = Vector6::from_row_slice(&l);
        if let Ok(sol) = self.table.fk(
            &lv,
            &self.fk_pose,
            &FkOptions {
                max_iterations: 8,
                tolerance: 1e-9,
                max_backtracks: 8,
            },
        ) {
            self.fk_pose = sol.pose;
        }
        if !self.platform_sensor {
            // No pose sensor (the standard profile): the platform pose is the FK of the
            // lengths, never fresh, so the cross-checks against an independent pose below
            // do not run (there is none to check against).
            self.meas.platform.pose = self.fk_pose.to_vector();
            self.meas.platform.fresh = false;
        }
        if !self.state.controlled() {
            return;
        }
        if self.meas.platform.fresh {
            let fk = self.fk_pose.to_vector();
            let d = self.meas.platform.pose - fk;
            let mut worst: Option<(Dof, f64)> = None;
            for (dof, e) in Dof::ALL.into_iter().zip(d.iter()) {
                let bound = if dof.is_translation() {
                    self.cfg.safety.platform_mismatch_m
                } else {
                    self.cfg.safety.platform_mismatch_rad
                };
                if e.abs() > bound && worst.is_none_or(|(_, w)| e.abs() > w) {
                    worst = Some((dof, e.abs()));
                }
            }
            if let Some((axis, error)) = worst {
                self.trip(Cause::PlatformMismatch { axis, error });
            }
            self.length_check(&l);
        }
        let mut worst: Option<(Actuator, f64)> = None;
        for (a, (r, m)) in Actuator::ALL
            .into_iter()
            .zip(self.ref_len.iter().zip(l.iter()))
        {
            let e = r - m;
            if e.abs() > self.cfg.safety.tracking_error_m
                && worst.is_none_or(|(_, w)| e.abs() > w.abs())
            {
                worst = Some((a, e));
            }
        }
        match worst {
            Some((actuator, error)) => {
                self.track_over += 1;
                if self.track_over >= self.cfg.safety.tracking_error_cycles {
                    // A tracking error that keeps growing while already stopping is escalated.
                    if self.state == State::Stopping
                        && error.abs() > 3.0 * self.cfg.safety.tracking_error_m
                    {
                        self.trip(Cause::TrackingErrorStopping { actuator, error });
                    } else {
                        self.trip(Cause::TrackingError { actuator, error });
                    }
                }
            }
            None => self.track_over = 0,
        }
    }

    /// Each length transducer against the inverse kinematics of the platform sensor's pose
    /// (fresh this cycle): a single transducer's error shows in its own actuator at full
    /// size, where the pose check sees it only through FK. Real-time safe.
    fn length_check(&mut self, l: &[f64; 6]) {
        let Ok(r) = self
            .table
            .actuator_lengths(&Pose::from_vector(&self.meas.platform.pose))
        else {
            // A platform pose without IK is far from every measured length.
            self.len_over = 0;
            return;
        };
        let mut worst: Option<(Actuator, f64)> = None;
        for (a, (ri, li)) in Actuator::ALL.into_iter().zip(r.iter().zip(l.iter())) {
            let e = ri - li;
            if e.abs() > self.cfg.safety.length_mismatch_m
                && worst.is_none_or(|(_, w)| e.abs() > w.abs())
            {
                worst = Some((a, e));
            }
        }
        match worst {
            Some((actuator, error)) => {
                self.len_over += 1;
                if self.len_over >= self.cfg.safety.plausibility_cycles {
                    self.trip(Cause::LengthMismatch { actuator, error });
                }
            }
            None => self.len_over = 0,
        }
    }

    /// Chamber pressures against the supply, the tank and the other actuators, and the
    /// supply estimated from them (running and stopping: by then the valves have moved and
    /// every chamber pair is in valve balance). Real-time safe.
    fn pressures(&mut self) {
        let Some(h) = self.cfg.hydraulics else {
            return;
        };
        if !matches!(self.state, State::Running | State::Stopping)
            || !self.meas.drives.iter().all(|d| d.fresh)
        {
            self.pressure_over = [0; 6];
            self.supply_over = 0;
            return;
        }
        let span = h.supply - h.tank;
        let (min_fraction, tolerance, cycles) = (
            self.cfg.safety.supply_pressure_min_fraction,
            self.cfg.safety.pressure_balance_tolerance,
            self.cfg.safety.plausibility_cycles,
        );
        // Per actuator: the supply its balance implies, and its deviation from nominal.
        let mut implied = [h.supply; 6];
        let mut dev = [0.0; 6];
        for (i, d) in self.meas.drives.iter().enumerate() {
            if let (Some((m, w, t)), Some(p), Some(e)) = (
                h.balance(i, d.pressure_a, d.pressure_b),
                implied.get_mut(i),
                dev.get_mut(i),
            ) {
                *p = (m - t) / w;
                *e = m - (w * h.supply + t);
            }
        }
        let median = |mut v: [f64; 6]| {
            v.sort_unstable_by(f64::total_cmp);
            match (v.get(2), v.get(3)) {
                (Some(a), Some(b)) => 0.5 * (a + b),
                _ => f64::NAN,
            }
        };
        let supply = median(implied);
        let common = median(dev);
        if supply < min_fraction * h.supply {
            self.supply_over += 1;
            if self.supply_over >= cycles {
                self.trip(Cause::SupplyPressureLow { pressure: supply });
            }
        } else {
            self.supply_over = 0;
        }
        // One actuator out of balance with the others, or a chamber outside what the
        // supply and the tank allow.
        let (lo, hi) = (0.5 * h.tank, h.supply + tolerance * span);
        let mut worst: Option<(usize, f64)> = None;
        for (i, (d, e)) in self.meas.drives.iter().zip(dev.iter()).enumerate() {
            let off = (e - common).abs();
            let outside = [d.pressure_a, d.pressure_b]
                .iter()
                .any(|p| !(*p >= lo && *p <= hi));
            let bad = outside || off > tolerance * span;
            let Some(c) = self.pressure_over.get_mut(i) else {
                continue;
            };
            if bad {
                *c += 1;
                if *c >= cycles && worst.is_none_or(|(_, w)| off > w) {
                    worst = Some((i, off));
                }
            } else {
                *c = 0;
            }
        }
        if let Some((i, _)) = worst {
            if let (Some(actuator), Some(d)) = (Actuator::from_index(i), self.meas.drives.get(i)) {
                self.trip(Cause::PressureImplausible {
                    actuator,
                    pressure_a: d.pressure_a,
                    pressure_b: d.pressure_b,
                });
            }
        }
    }

    /// The valve flow model against the transducers (spool mode, under control): the
    /// length change the spool commands sent predict (orifice law at the nominal supply and
    /// the measured load pressure, less what the oil columns' compressibility takes up at
    /// the measured chamber pressures) against the measured change, over windows of
    /// `valve_model_window_s`, checked every cycle. The measured change may lag the
    /// prediction by up to [`VALVE_MODEL_LAG_S`]: it must lie between the prediction and
    /// the prediction that late, widened by the tolerances. A frozen transducer measures
    /// nothing where the model predicts motion; a jammed valve moves where it predicts none
    /// or the other way. Real-time safe.
    fn valve_model(&mut self, dt: f64, period: Nanos) {
        let l = self.lengths();
        let Some(h) = self.cfg.hydraulics else {
            return;
        };
        // After a late period (over 1.5 nominal ones) how long each drive held its last
        // command is not known (a drive may have gone to its own deadline meanwhile): the
        // prediction starts again rather than compare a guess. Each restart delays this
        // check by one window; the platform and length cross-checks do not depend on timing.
        if self.cycle_no > 0 && period.saturating_mul(2) > self.cfg.period_ns.saturating_mul(3) {
            self.vm_restart();
            return;
        }
        // Drives not yet (or no longer) active ignore their spool commands.
        if !self.state.controlled()
            || !self.all_drives(DriveState::Active)
            || self.cfg.mode != CommandMode::Spool
            || !l.iter().all(|v| v.is_finite())
        {
            self.vm_restart();
            return;
        }
        if self.vm.len == 0 {
            for (p, d) in self.vm.ref_p.iter_mut().zip(self.meas.drives.iter()) {
                *p = [d.pressure_a, d.pressure_b];
            }
        }
        // The prediction to now: the commands in force over the period just measured (last
        // cycle's), less the compression since the reference.
        let mut now = [0.0; 6];
        for (i, ((n, cum), (c, d))) in now
            .iter_mut()
            .zip(self.vm.cum.iter_mut())
            .zip(self.cmd.actuators.iter().zip(self.meas.drives.iter()))
            .enumerate()
        {
            *cum += h.velocity(i, c.spool, d.pressure_a, d.pressure_b) * dt;
            let p0 = self.vm.ref_p.get(i).copied().unwrap_or([0.0; 2]);
            let li = l.get(i).copied().unwrap_or(0.0);
            *n = *cum - h.compression(i, li, d.pressure_a - p0[0], d.pressure_b - p0[1]);
        }
        let lag = ((VALVE_MODEL_LAG_S * 1e9 / self.cfg.period_ns as f64).round() as usize)
            .min(VM_RING - 1);
        self.vm.head = (self.vm.head + 1) % VM_RING;
        if let Some(slot) = self.vm.ring.get_mut(self.vm.head) {
            *slot = now;
        }
        self.vm.len = (self.vm.len + 1).min(VM_RING);
        let late = if self.vm.len > lag {
            self.vm
                .ring
                .get((self.vm.head + VM_RING - lag) % VM_RING)
                .copied()
                .unwrap_or(now)
        } else {
            self.vm
                .ring
                .get((self.vm.head + VM_RING + 1 - self.vm.len) % VM_RING)
                .copied()
                .unwrap_or(now)
        };
        if self.vm.cycles == 0 {
            self.vm.start_m = l;
            self.vm.start_now = now;
            self.vm.start_late = late;
        }
        self.vm.cycles += 1;
        let sf = &self.cfg.safety;
        let (tol, gain) = (sf.valve_model_tolerance_m, sf.valve_model_gain_tolerance);
        let mut worst: Option<(Actuator, f64, f64, f64)> = None;
        for (i, a) in Actuator::ALL.into_iter().enumerate() {
            // Its prediction stands on the chamber pressures: while the pressure check
            // doubts them, that check (a few cycles) has the word.
            if self.pressure_over.get(i).is_some_and(|c| *c > 0) {
                continue;
            }
            let (Some(li), Some(m0), Some(n), Some(n0), Some(t), Some(t0)) = (
                l.get(i),
                self.vm.start_m.get(i),
                now.get(i),
                self.vm.start_now.get(i),
                late.get(i),
                self.vm.start_late.get(i),
            ) else {
                continue;
            };
            let m = li - m0;
            let (p, q) = (n - n0, t - t0);
            let allow = tol + gain * p.abs().max(q.abs());
            let off = (p.min(q) - allow - m).max(m - p.max(q) - allow);
            if off > 0.0 && worst.is_none_or(|(_, _, _, w)| off > w) {
                worst = Some((a, p, m, off));
            }
        }
        let window = (sf.valve_model_window_s * 1e9 / self.cfg.period_ns as f64)
            .round()
            .max(1.0);
        if f64::from(self.vm.cycles) >= window {
            self.vm.cycles = 0;
        }
        if let Some((actuator, predicted, measured, _)) = worst {
            self.trip(Cause::ValveModelMismatch {
                actuator,
                predicted,
                measured,
            });
        }
    }

    /// Forgets the valve model's history (its next cycle starts a window).
    fn vm_restart(&mut self) {
        self.vm = ValveModelState::default();
    }

    fn all_drives(&self, want: DriveState) -> bool {
        self.read.drive_state.iter().all(|s| *s == Some(want))
    }

    /// The lifecycle's own transitions. Real-time safe.
    fn sequence(&mut self, dt: f64) {
        let t = self.now_s();
        let in_state = t - self.state_since;
        let lc = &self.cfg.lifecycle;
        let state_timeout = lc.drive_state_timeout_s;
        match self.state {
            State::Inactive => {
                let ready = self.all_drives(DriveState::Hold) && self.io_fresh_seen;
                if ready {
                    self.enter(State::Pressurising);
                } else if in_state > 4.0 * state_timeout {
                    let c = self
                        .stuck_drive(DriveState::Hold)
                        .unwrap_or(Cause::StartupTimeout);
                    self.trip(c);
                    if self.state != State::Fault {
                        self.trip(Cause::StartupTimeout);
                    }
                }
            }
            State::Pressurising => {
                let high = in_state >= lc.low_pressure_s;
                if high && self.inputs.0 & IoInputs::HPU_PRESSURE_OK != 0 {
                    // The table starts from where it rests; the ramp takes it home.
                    self.ramp = Ramp {
                        pos: arr(&self.fk_pose.to_vector()),
                        vel: [0.0; 6],
                    };
                    let ramp_s =
                        self.ramp
                            .time_to(&self.home, lc.ramp_velocity, lc.ramp_acceleration);
                    self.phase_limit_s = phase_timeout(ramp_s, state_timeout + 1.0);
                    self.setpoint = Setpoint::hold(self.fk_pose.to_vector());
                    self.enter(State::Homing);
                    let l = self.lengths();
                    self.limiter.prime(&l);
                    self.ctrl.reset(&self.meas);
                } else if in_state > lc.low_pressure_s + lc.high_pressure_timeout_s {
                    self.trip(Cause::PressureTimeout);
                }
            }
            State::Homing if in_state > self.phase_limit_s => {
                // Never homing for ever: the ramp cannot take longer by itself.
                self.trip(Cause::HomingTimeout);
            }
            State::Stopping if in_state > self.phase_limit_s => {
                // A stop that does not arrive is not under control: emergency stop.
                self.trip(Cause::StopTimeout);
            }
            State::Homing => {
                if !self.all_drives(DriveState::Active) {
                    self.ramp.vel = [0.0; 6];
                    if in_state > state_timeout {
                        let c = self
                            .stuck_drive(DriveState::Active)
                            .unwrap_or(Cause::StartupTimeout);
                        self.trip(c);
                        if self.state != State::Fault {
                            self.trip(Cause::StartupTimeout);
                        }
                    }
                    self.setpoint = Setpoint::hold(Vector6::from_row_slice(&self.ramp.pos));
                    return;
                }
                let (v, a) = (lc.ramp_velocity, lc.ramp_acceleration);
                let home = self.home;
                self.setpoint = self.ramp.step(&home, v, a, dt);
                if self.ramp.reached(&home, lc.home_tolerance) {
                    self.profile_t = 0.0;
                    self.time_rate = 1.0;
                    self.enter(State::Running);
                }
            }
            State::Running if self.reference.live() => {
                self.profile_t += dt;
                let t = self.profile_t;
                let end = self.reference.advance(t, dt, &self.meas);
                self.setpoint = self.reference.sample(t);
                if let Some(c) = end {
                    self.trip(c);
                }
            }
            State::Running => {
                let ramp = lc.pause_ramp_s;
                let target = if self.paused { 0.0 } else { 1.0 };
                let step = dt / ramp;
                self.time_rate += (target - self.time_rate).max(-step).min(step);
                let r = self.time_rate;
                self.profile_t += r * dt;
                let dur = self.reference.duration();
                if self.profile_t >= dur {
                    self.profile_t = dur;
                    self.setpoint = self.reference.sample(dur);
                    self.trip(Cause::ProfileEnd);
                    return;
                }
                let mut sp = self.reference.sample(self.profile_t);
                // Time warp: d/dt x(τ(t)) = x'(τ)·r (the ṙ·x' term is small and bounded by
                // the pause ramp; the limiter holds the rest).
                sp.rates *= r;
                sp.accel *= r * r;
                self.setpoint = sp;
            }
            State::Stopping => {
                let (v, a) = (lc.ramp_velocity, lc.ramp_acceleration);
                let home = self.home;
                // Decelerate with the stronger of the ramp and the table's own limit.
                self.setpoint = self.ramp.step(&home, v, a.max(2.0), dt);
                if self.ramp.reached(&home, lc.home_tolerance) {
                    self.enter(State::Depressurised);
                }
            }
            State::Depressurised if in_state >= lc.depressurise_s => {
                self.enter(State::Finalized);
            }
            _ => {}
        }
    }

    fn stuck_drive(&self, want: DriveState) -> Option<Cause> {
        self.read
            .drive_state
            .iter()
            .zip(Actuator::ALL)
            .find(|(s, _)| **s != Some(want))
            .map(|(s, a)| Cause::DriveFault {
                actuator: a,
                state: *s,
            })
    }

    /// Control update and limits into `self.cmd`. Real-time safe.
    fn update(&mut self, dt: f64) {
        let l = self.lengths();
        // Reference lengths of the set-point (tracking check, telemetry).
        if !(self.setpoint.pose.iter().all(|v| v.is_finite())
            && self.setpoint.rates.iter().all(|v| v.is_finite())
            && self.setpoint.accel.iter().all(|v| v.is_finite()))
        {
            self.trip(Cause::NonFinite {
                at: NonFiniteIn::Setpoint,
                actuator: None,
            });
            self.setpoint = Setpoint::hold(Vector6::from_row_slice(&self.ramp.pos));
        }
        match self
            .table
            .actuator_lengths(&Pose::from_vector(&self.setpoint.pose))
        {
            Ok(r) => self.ref_len = arr(&r),
            Err(e) => {
                // Homing and stopping ramps start at the rest pose on the end stops, where IK
                // may just miss the stroke; only the profile is held to the workspace.
                if self.state == State::Running {
                    self.trip(Cause::Unreachable {
                        actuator: e.actuator,
                    });
                }
            }
        }
        let mut hold = true;
        if self.state.controlled() {
            let mut out = self.cmd;
            match self.ctrl.update(&self.setpoint, &self.meas, dt, &mut out) {
                Ok(()) => {
                    if out.actuators.iter().all(|a| {
                        a.spool.is_finite() && a.position.is_finite() && a.force.is_finite()
                    }) {
                        out.mode = self.cfg.mode;
                        self.cmd = out;
                        hold = false;
                    } else {
                        self.trip(Cause::NonFinite {
                            at: NonFiniteIn::Commands,
                            actuator: None,
                        });
                    }
                }
                Err(ControlFault::NonFinite { actuator }) => self.trip(Cause::NonFinite {
                    at: NonFiniteIn::Measurements,
                    actuator,
                }),
                Err(_) => self.trip(Cause::ControlFault),
            }
        }
        if hold {
            self.cmd.mode = self.cfg.mode;
            for (a, len) in self.cmd.actuators.iter_mut().zip(l.iter()) {
                let p = if len.is_finite() { *len } else { a.position };
                *a = ActuatorCommand::hold(p);
            }
            self.limiter.prime(&l);
        }
        let before = self.limiter.clipped;
        self.limiter.apply(&mut self.cmd, &l, &self.vel, dt);
        if self.limiter.clipped != before {
            self.flags_clipped = true;
        }
    }

    /// Write: drive targets and set-points, I/O outputs. Real-time safe.
    fn write<H: Hardware>(&mut self, hw: &mut H) {
        let high = self.state != State::Pressurising
            || self.now_s() - self.state_since >= self.cfg.lifecycle.low_pressure_s;
        self.outputs = io_outputs(self.state, high);
        // A drive that reports a fault gets the reset bit only while inactive; in motion a
        // fault is a stop.
        let target = if self.state == State::Fault {
            DriveTarget::Hold
        } else {
            self.state.drive_target()
        };
        if let Err(e) = hw.write(&self.cmd, target, self.outputs) {
            self.trip(Cause::BusOff { bus: e.bus });
        }
    }

    /// One cycle. `wake` is the loop time of the wake-up and `deadline` the wake-up's absolute
    /// deadline (both on the transports' clock); feedback is collected until
    /// `deadline + feedback window`. Real-time safe: no allocation, no lock, no panic.
    pub fn cycle<H: Hardware>(&mut self, hw: &mut H, deadline: Nanos, wake: Nanos) {
        let wall_start = self.wall_compute.then(std::time::Instant::now);
        let period = self
            .last_wake
            .map_or(self.cfg.period_ns, |w| wake.saturating_sub(w));
        self.last_wake = Some(wake);
        // A deadline the driver skipped (missed deadlines are skipped, not caught up) means
        // the last cycle, or the time after it, ran past the next deadline: an overrun, even
        // when that cycle could not see it on its own clock (a stall after its commands went
        // out; a simulated bus clock that stands still within a cycle, as under
        // `simulate --realtime`). Counted once: not again when that cycle counted itself.
        let skipped = self
            .last_deadline
            .is_some_and(|d| deadline > d.saturating_add(self.cfg.period_ns));
        self.last_deadline = Some(deadline);
        if skipped && !self.overran {
            self.timing.overruns += 1;
        }
        let jitter = wake.saturating_sub(deadline);
        self.timing.jitter.record(jitter);
        self.timing.period.record(period);
        self.timing.cycles += 1;
        if self.cycle_no > 0 && period > self.cfg.max_period_ns {
            self.missed_period = Some(period);
        }
        // Time the set-point advances by: never more than the watchdog's bound, so a late
        // period below it moves the reference by at most that, and one beyond it (which
        // stops the run) not at all further.
        let dt = if self.cycle_no == 0 {
            self.cfg.period_ns as f64 * 1e-9
        } else {
            period.min(self.cfg.max_period_ns) as f64 * 1e-9
        };
        let dt_measured = if self.cycle_no == 0 {
            dt
        } else {
            period as f64 * 1e-9
        };
        self.meas.time = wake as f64 * 1e-9;
        self.flags_clipped = false;

        // Read.
        let fb_deadline = deadline + self.cfg.feedback_ns;
        let mut read = self.read;
        if let Err(e) = hw.read(fb_deadline, &mut self.meas, &mut read) {
            self.trip(Cause::BusOff { bus: e.bus });
        }
        self.read = read;
        self.platform_sensor = hw.platform_sensor();
        self.books();
        let l = self.lengths();
        for ((v, p), n) in self
            .vel
            .iter_mut()
            .zip(self.prev_len.iter_mut())
            .zip(l.iter())
        {
            if p.is_finite() && n.is_finite() && dt_measured > 0.0 {
                // First-order filtered difference (≈ 5 ms), for the limiter's guards.
                let raw = (n - *p) / dt_measured;
                let k = (dt_measured / 0.005).min(1.0);
                *v += k * (raw - *v);
            }
            *p = *n;
        }

        // Update.
        self.watch(hw);
        self.cross_check();
        self.pressures();
        self.valve_model(dt, period);
        self.sequence(dt);
        self.update(dt);

        // Write.
        self.write(hw);
        let done = hw.now();
        let compute = done.saturating_sub(wake);
        self.timing.compute.record(compute);
        if let Some(t0) = wall_start {
            let peers = std::time::Duration::from_nanos(hw.take_peer_time_ns());
            let own = t0.elapsed().saturating_sub(peers);
            self.timing
                .wall_compute
                .record(u64::try_from(own.as_nanos()).unwrap_or(u64::MAX));
        }
        let overran = done > deadline + self.cfg.period_ns;
        if overran {
            self.timing.overruns += 1;
        }
        self.account(l);
        self.record(period, jitter, compute);
        self.tap_frame(hw, period, jitter, done);
        self.overran = overran;
        self.cycle_no += 1;
    }

    fn account(&mut self, l: [f64; 6]) {
        if self.state != State::Running {
            return;
        }
        let s = &mut self.tracking;
        s.n += 1;
        let fk = self.fk_pose.to_vector();
        for i in 0..6 {
            let (Some(r), Some(m)) = (self.ref_len.get(i), l.get(i)) else {
                continue;
            };
            let e = r - m;
            if let (Some(q), Some(p)) = (s.sum_sq_len.get_mut(i), s.peak_len.get_mut(i)) {
                *q += e * e;
                *p = p.max(e.abs());
            }
            let (Some(sp), Some(f), Some(h)) =
                (self.setpoint.pose.get(i), fk.get(i), self.home.get(i))
            else {
                continue;
            };
            let ep = sp - f;
            if let (Some(q), Some(p), Some(rr)) = (
                s.sum_sq_pose.get_mut(i),
                s.peak_pose.get_mut(i),
                s.sum_sq_ref.get_mut(i),
            ) {
                *q += ep * ep;
                *p = p.max(ep.abs());
                *rr += (sp - h) * (sp - h);
            }
        }
    }

    fn record(&mut self, period: u64, jitter: u64, compute: u64) {
        let Some(tx) = &mut self.telemetry else {
            return;
        };
        let mut r = Record {
            cycle: self.cycle_no,
            t: self.meas.time,
            state: self.state as u64,
            cause: self.cause.map_or(0, |c| u64::from(c.code())),
            flags: u64::from(self.paused)
                | (u64::from(self.overran) << 1)
                | (u64::from(self.flags_clipped) << 2),
            period: period as f64 * 1e-9,
            jitter: jitter as f64 * 1e-9,
            compute: compute as f64 * 1e-9,
            profile_t: self.profile_t,
            sp_pose: arr(&self.setpoint.pose),
            sp_rates: arr(&self.setpoint.rates),
            ref_len: self.ref_len,
            pf_pose: arr(&self.meas.platform.pose),
            pf_acc: [
                self.meas.platform.acceleration.x,
                self.meas.platform.acceleration.y,
                self.meas.platform.acceleration.z,
            ],
            fk_pose: arr(&self.fk_pose.to_vector()),
            inputs: u64::from(self.inputs.0),
            outputs: u64::from(self.outputs.0),
            rtt_max: self.read.rtt_max_ns as f64 * 1e-9,
            ..Record::default()
        };
        let mut fresh = 0u64;
        for (i, d) in self.meas.drives.iter().enumerate() {
            if let (Some(l), Some(a), Some(b)) =
                (r.len.get_mut(i), r.pa.get_mut(i), r.pb.get_mut(i))
            {
                *l = d.length;
                *a = d.pressure_a;
                *b = d.pressure_b;
            }
            if d.fresh {
                fresh |= 1 << i;
            }
        }
        if self.meas.platform.fresh {
            fresh |= 1 << IO;
        }
        r.fresh = fresh;
        for (i, c) in self.cmd.actuators.iter().enumerate() {
            if let (Some(s), Some(p), Some(f)) = (
                r.spool.get_mut(i),
                r.pos_cmd.get_mut(i),
                r.force_cmd.get_mut(i),
            ) {
                *s = c.spool;
                *p = c.position;
                *f = c.force;
            }
        }
        tx.push(&r);
    }
}

impl<C: MotionController, R: Reference> Runtime<C, R> {
    /// The console's frame, every k-th cycle, with each node's NMT state and heartbeat age
    /// at `now` (bus time) read from `hw` on that cycle only. Real-time safe: fills a `Copy`
    /// frame on the stack and `try_send`s it.
    fn tap_frame<H: Hardware>(&mut self, hw: &H, period: u64, jitter: u64, now: Nanos) {
        let Some(tx) = &mut self.tap else {
            return;
        };
        if !tx.due() {
            return;
        }
        let mut health = [crate::hardware::NodeHealth::default(); crate::tap::NODES];
        hw.node_health(&mut health);
        let mut nmt = [0u8; crate::tap::NODES];
        let mut heartbeat_age_ns = [None; crate::tap::NODES];
        for ((n, a), h) in nmt.iter_mut().zip(heartbeat_age_ns.iter_mut()).zip(health) {
            *n = h.nmt.code();
            *a = h.last_heartbeat.map(|t| now.saturating_sub(t));
        }
        let reference = arr(&self.setpoint.pose);
        let measured = arr(&self.fk_pose.to_vector());
        let mut f = Frame {
            cycle: self.cycle_no,
            t: self.meas.time,
            state: self.state as u8,
            cause: self.cause.map_or(0, |c| c.code()),
            paused: self.paused,
            profile_t: self.profile_t,
            duration: self.reference.duration(),
            reference,
            measured,
            ref_len: self.ref_len,
            clipped: self.limiter.clipped,
            period: period as f64 * 1e-9,
            jitter: jitter as f64 * 1e-9,
            jitter_max: self.timing.jitter.max_ns() as f64 * 1e-9,
            overruns: self.timing.overruns,
            cycles: self.timing.cycles,
            stale: self.stale,
            emcy: self.emcy,
            nmt,
            heartbeat_age_ns,
            outputs: self.outputs.0,
            inputs: self.inputs.0,
            events_dropped: self.events_dropped,
            track_n: self.tracking.n,
            track_sum_sq_pose: self.tracking.sum_sq_pose,
            track_peak_pose: self.tracking.peak_pose,
            track_sum_sq_ref: self.tracking.sum_sq_ref,
            track_sum_sq_len: self.tracking.sum_sq_len,
            track_peak_len: self.tracking.peak_len,
            ..Frame::default()
        };
        let mut fresh = 0u8;
        for (i, d) in self.meas.drives.iter().enumerate() {
            if let (Some(l), Some(a), Some(b)) =
                (f.len.get_mut(i), f.pa.get_mut(i), f.pb.get_mut(i))
            {
                *l = d.length;
                *a = d.pressure_a;
                *b = d.pressure_b;
            }
            if d.fresh {
                fresh |= 1 << i;
            }
        }
        if self.meas.platform.fresh {
            fresh |= 1 << IO;
        }
        f.fresh = fresh;
        for (i, c) in self.cmd.actuators.iter().enumerate() {
            if let (Some(s), Some(fo)) = (f.spool.get_mut(i), f.force.get_mut(i)) {
                *s = c.spool;
                *fo = c.force;
            }
        }
        for (o, s) in f.drive.iter_mut().zip(self.read.drive_state.0.iter()) {
            *o = s.map_or(crate::tap::NO_DRIVE_STATE, |s| s as u8);
        }
        tx.push(&f);
    }
}

/// The node behind index `i` of the engine's per-node books (0–5 the drives S1…T3, 6 the
/// sensor/I/O node).
fn role_of(i: usize) -> NodeRole {
    Actuator::from_index(i).map_or(NodeRole::SensorIo, NodeRole::Drive)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::indexing_slicing)]
mod ramp_tests {
    use super::{phase_timeout, Ramp, MAX_PHASE_S};

    /// Homing and the controlled stop cannot last for ever (#14: `ramp_acceleration =
    /// 1e-300` once kept the table homing for ever): at the extremes of the accepted ramp
    /// ranges the ramp arrives within the time `time_to` predicts, the phase's time-out is
    /// longer than that, and a non-finite start gets the finite maximum.
    #[test]
    fn the_ramp_arrives_within_its_predicted_time_at_the_extremes_of_the_accepted_ranges() {
        let dt = 1e-3;
        // Homing starts at rest with the configured acceleration; the stop starts with the
        // set-point's velocity and brakes with at least 2 m/s² (`sequence`).
        let homing = [(0.02, 0.0), (-0.05, 0.0)];
        let stopping = [(0.01, 0.3), (0.0, -0.2), (0.03, 1.2)];
        for (vmax, amax) in [(0.001, 0.01), (0.5, 10.0), (0.001, 10.0), (0.5, 0.01)] {
            let cases = homing
                .iter()
                .map(|c| (*c, amax))
                .chain(stopping.iter().map(|c| (*c, f64::max(amax, 2.0))));
            for ((e, v), amax) in cases {
                let mut r = Ramp {
                    pos: [e; 6],
                    vel: [v; 6],
                };
                let target = [0.0; 6];
                let predicted = r.time_to(&target, vmax, amax);
                assert!(predicted.is_finite() && predicted < 400.0, "{predicted}");
                let mut t = 0.0;
                while !r.reached(&target, 1e-6) {
                    r.step(&target, vmax, amax, dt);
                    t += dt;
                    assert!(
                        t <= predicted + 2.0 * dt,
                        "v {vmax} a {amax} from ({e}, {v}): not there after {t} s \
                         (predicted {predicted} s)"
                    );
                }
                assert!(phase_timeout(predicted, 1.0) > t);
            }
        }
        let nan = Ramp {
            pos: [f64::NAN; 6],
            vel: [0.0; 6],
        };
        let t = nan.time_to(&[0.0; 6], 0.05, 0.2);
        assert!(t.is_nan());
        assert_eq!(phase_timeout(t, 1.0), MAX_PHASE_S);
    }

    /// The controlled-stop ramp settles on its target from wherever a vibration test left
    /// the set-point, at any loop rate, within the acceleration limit (it once chattered
    /// ±amax·dt around the target at 100 Hz and never reached it).
    #[test]
    fn the_ramp_settles_from_an_offset_and_a_velocity_at_every_rate() {
        for rate in [80.0, 100.0, 250.0, 1000.0] {
            let dt = 1.0 / rate;
            for (k, (e, v)) in [(0.005, 0.01), (-0.003, 0.02), (1e-4, -0.05), (0.0, 0.004)]
                .into_iter()
                .enumerate()
            {
                let mut r = Ramp {
                    pos: [e; 6],
                    vel: [v; 6],
                };
                let target = [0.0; 6];
                let (vmax, amax) = (0.05, 2.0);
                let mut steps = 0;
                while !r.reached(&target, 1e-5) {
                    let sp = r.step(&target, vmax, amax, dt);
                    assert!(
                        sp.accel.iter().all(|a| a.abs() <= amax * (1.0 + 1e-9)),
                        "{rate} Hz case {k}: acceleration {:?}",
                        sp.accel
                    );
                    steps += 1;
                    assert!(
                        steps < (3.0 * rate) as usize,
                        "{rate} Hz case {k}: no settle in 3 s: {r:?}"
                    );
                }
                // And it stays there.
                for _ in 0..100 {
                    r.step(&target, vmax, amax, dt);
                }
                assert!(
                    r.reached(&target, 1e-9),
                    "{rate} Hz case {k}: left the target {r:?}"
                );
            }
        }
    }
}

/// Every lifecycle phase ends in a safe state in bounded time, on a scripted rig (six
/// drives that hold or activate as told, an I/O node with or without "pressure ok").
#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::indexing_slicing)]
mod phase_tests {
    use super::*;
    use crate::deployment::Deployment;

    struct Scripted {
        t: Nanos,
        len: [f64; 6],
        home: Vector6,
        pressure_ok: bool,
        activate: bool,
        target: DriveTarget,
    }

    #[derive(Debug)]
    struct Never;
    impl core::fmt::Display for Never {
        fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
            f.write_str("never")
        }
    }
    impl std::error::Error for Never {}

    impl Hardware for Scripted {
        type CommissionError = Never;
        fn commission(
            &mut self,
            _: &crate::hardware::Commissioning,
        ) -> Result<usize, Self::CommissionError> {
            Ok(0)
        }
        fn shutdown(&mut self) {}
        fn read(
            &mut self,
            _deadline: Nanos,
            m: &mut Measurements,
            st: &mut ReadStatus,
        ) -> Result<(), crate::hardware::BusFault> {
            for (d, l) in m.drives.iter_mut().zip(self.len) {
                d.length = l;
                d.pressure_a = 1e7;
                d.pressure_b = 1e7;
                d.fresh = true;
            }
            m.platform.pose = self.home;
            m.platform.fresh = true;
            let ok = if self.pressure_ok {
                IoInputs::HPU_PRESSURE_OK
            } else {
                0
            };
            st.inputs = Some(IoInputs(IoInputs::ESTOP_CHAIN_CLOSED | ok));
            let s = match self.target {
                DriveTarget::Active if self.activate => DriveState::Active,
                _ => DriveState::Hold,
            };
            for d in st.drive_state.iter_mut() {
                *d = Some(s);
            }
            Ok(())
        }
        fn write(
            &mut self,
            _: &Commands,
            target: DriveTarget,
            _: IoOutputs,
        ) -> Result<(), crate::hardware::BusFault> {
            self.target = target;
            Ok(())
        }
        fn poll_event(&mut self) -> Option<HardwareEvent> {
            None
        }
        fn now(&self) -> Nanos {
            self.t
        }
    }

    struct Hold;
    impl MotionController for Hold {
        fn update(
            &mut self,
            _: &Setpoint,
            _: &Measurements,
            _: f64,
            _: &mut Commands,
        ) -> Result<(), ControlFault> {
            Ok(())
        }
        fn reset(&mut self, _: &Measurements) {}
    }

    struct AtHome(Vector6);
    impl Reference for AtHome {
        fn duration(&self) -> f64 {
            0.5
        }
        fn sample(&self, _: f64) -> Setpoint {
            Setpoint::hold(self.0)
        }
    }

    /// Runs until finalized or fault (or 120 s): the outcome and the loop time, s.
    fn run(pressure_ok: bool, activate: bool) -> (Outcome, f64) {
        let d = Deployment::default_deployment().unwrap();
        let table = Table::reference();
        let home = table.home().to_vector();
        let len = arr(&table.actuator_lengths(&table.home()).unwrap());
        let cfg = RuntimeConfig::new(&d, &table);
        let period = cfg.period_ns;
        let mut rt = Runtime::new(cfg, table, Hold, AtHome(home));
        let mut hw = Scripted {
            t: 0,
            len,
            home,
            pressure_ok,
            activate,
            target: DriveTarget::Hold,
        };
        for _ in 0..120_000 {
            hw.t += period;
            let now = hw.t;
            rt.cycle(&mut hw, now, now);
            if matches!(rt.state(), State::Finalized | State::Fault) {
                break;
            }
        }
        (rt.outcome(), hw.t as f64 * 1e-9)
    }

    #[test]
    fn pressurising_without_pressure_ok_ends_in_fault_within_its_time_out() {
        let (o, t) = run(false, true);
        assert_eq!(
            (o.state, o.cause),
            (State::Fault, Some(Cause::PressureTimeout))
        );
        // low_pressure_s + high_pressure_timeout_s of the default deployment.
        assert!(t <= 2.5 + 0.01, "{t} s");
    }

    #[test]
    fn homing_with_drives_that_never_activate_ends_in_fault_within_the_state_time_out() {
        let (o, t) = run(true, false);
        assert_eq!(o.state, State::Fault, "{o:?}");
        assert!(matches!(o.cause, Some(Cause::DriveFault { .. })), "{o:?}");
        assert!(o.visited & (1 << State::Homing as u16) != 0);
        // low_pressure_s + drive_state_timeout_s.
        assert!(t <= 0.5 + 0.5 + 0.01, "{t} s");
    }

    #[test]
    fn a_clean_sequence_stops_depressurises_and_finalizes_in_bounded_time() {
        let (o, t) = run(true, true);
        assert_eq!(
            (o.state, o.cause),
            (State::Finalized, Some(Cause::ProfileEnd))
        );
        for s in [
            State::Homing,
            State::Running,
            State::Stopping,
            State::Depressurised,
        ] {
            assert!(o.visited & (1 << s as u16) != 0, "never in {s}");
        }
        // Pressure stage, the profile, the stop (already home) and depressurise_s.
        assert!(t <= 0.5 + 0.5 + 0.2 + 0.1, "{t} s");
    }
}
