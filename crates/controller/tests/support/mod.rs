//! Test-only plant, controller and reference for the runtime tests on the in-memory bus.
//! (The shipped plant and control laws are the motion-control issue's; these are small
//! stand-ins so the runtime's tests do not depend on their tuning.)
#![allow(dead_code)]

use shaketable_canbus::clock::{Clock, ManualClock};
use shaketable_canbus::config::NetworkPlan;
use shaketable_canbus::frame::CanFrame;
use shaketable_canbus::transport::mem::{MemBus, MemPort};
use shaketable_canbus::transport::Transport;
use shaketable_kinematics::nalgebra::Vector3;
use shaketable_kinematics::{FkOptions, Pose, Table, Vector6};
use shaketable_motion::cycle::Reference;
use shaketable_motion::io::{
    CommandMode, Commands, ControlFault, DriveFeedback, Measurements, MotionController, Plant,
    PlatformFeedback, Setpoint,
};
use shaketable_runtime::deployment::Deployment;
use shaketable_runtime::driver::{self, LoopOptions, Status};
use shaketable_runtime::engine::{Outcome, Runtime, RuntimeConfig};
use shaketable_runtime::hardware::{Commissioning, Hardware};
use shaketable_runtime::link::Decode;
use shaketable_sim::hardware::SimHardware;
use shaketable_sim::nodes::{FaultAt, SimNodes};

/// Ideal actuators: spool → velocity (0.5 m/s at full spool), position mode → 5 ms lag;
/// the platform follows by FK. Starts resting 40 mm below home.
pub struct TestPlant {
    pub table: Table,
    pub len: [f64; 6],
    pub pose: Pose,
    pub nan_after: Option<f64>,
    pub t: f64,
}

impl TestPlant {
    pub fn new(table: Table) -> Self {
        let rest = table
            .home()
            .offset(&Vector6::new(0.0, 0.0, -0.04, 0.0, 0.0, 0.0));
        let l = table.actuator_lengths(&rest).unwrap();
        TestPlant {
            table,
            len: [l[0], l[1], l[2], l[3], l[4], l[5]],
            pose: rest,
            nan_after: None,
            t: 0.0,
        }
    }
}

impl Plant for TestPlant {
    fn step(&mut self, c: &Commands, dt: f64) {
        self.t += dt;
        for (l, a) in self.len.iter_mut().zip(c.actuators.iter()) {
            match c.mode {
                CommandMode::Spool => *l += a.spool.clamp(-1.0, 1.0) * 0.5 * dt,
                CommandMode::PositionForce => *l += (a.position - *l) * (dt / 0.005).min(1.0),
            }
        }
        let lv = Vector6::from_row_slice(&self.len);
        if let Ok(s) = self.table.fk(&lv, &self.pose, &FkOptions::default()) {
            self.pose = s.pose;
        }
    }

    fn measure(&mut self, out: &mut Measurements) {
        out.time = self.t;
        for (d, l) in out.drives.iter_mut().zip(self.len.iter()) {
            *d = DriveFeedback {
                length: *l,
                pressure_a: 100e5,
                pressure_b: 100e5,
                fresh: true,
            };
        }
        out.platform = PlatformFeedback {
            pose: self.pose.to_vector(),
            acceleration: Vector3::zeros(),
            angular_acceleration: Vector3::zeros(),
            fresh: true,
        };
    }
}

/// Joint-space P control with velocity feed-forward through finite differences of the IK.
pub struct TestCtrl {
    pub table: Table,
    pub kp: f64,
    pub ff: f64,
    pub last_ref: Option<Vector6>,
    pub nan_at: Option<f64>,
}

impl TestCtrl {
    pub fn new(table: Table) -> Self {
        TestCtrl {
            table,
            kp: 60.0,
            ff: 1.0,
            last_ref: None,
            nan_at: None,
        }
    }
}

impl MotionController for TestCtrl {
    fn update(
        &mut self,
        sp: &Setpoint,
        m: &Measurements,
        dt: f64,
        out: &mut Commands,
    ) -> Result<(), ControlFault> {
        let r = self
            .table
            .actuator_lengths(&Pose::from_vector(&sp.pose))
            .map_err(|e| ControlFault::Unreachable {
                actuator: e.actuator,
            })?;
        let v = self.last_ref.map_or(Vector6::zeros(), |p| (r - p) / dt);
        self.last_ref = Some(r);
        for (i, a) in out.actuators.iter_mut().enumerate() {
            let e = r[i] - m.drives[i].length;
            a.spool = (self.kp * e + self.ff * v[i]) / 0.5;
            a.position = r[i];
            a.force = 0.0;
        }
        if self.nan_at.is_some_and(|t| m.time >= t) {
            out.actuators[2].spool = f64::NAN;
        }
        Ok(())
    }

    fn reset(&mut self, _m: &Measurements) {
        self.last_ref = None;
    }
}

/// A small 6-DOF sine about home.
#[derive(Clone, Copy)]
pub struct SineRef {
    pub home: Vector6,
    pub amp: [f64; 6],
    pub freq: f64,
    pub duration: f64,
}

impl SineRef {
    pub fn new(table: &Table, duration: f64) -> Self {
        SineRef {
            home: table.home().to_vector(),
            amp: [0.004, 0.004, 0.005, 0.004, 0.004, 0.004],
            freq: 1.0,
            duration,
        }
    }
}

impl Reference for SineRef {
    fn duration(&self) -> f64 {
        self.duration
    }
    fn sample(&self, t: f64) -> Setpoint {
        let w = 2.0 * std::f64::consts::PI * self.freq;
        // Fade in/out over 0.5 s so velocity starts and ends at zero.
        let fade = (t / 0.5).min(1.0).min(((self.duration - t) / 0.5).max(0.0));
        let mut sp = Setpoint::hold(self.home);
        for i in 0..6 {
            sp.pose[i] += fade * self.amp[i] * (w * t).sin();
            sp.rates[i] = fade * self.amp[i] * w * (w * t).cos();
            sp.accel[i] = -fade * self.amp[i] * w * w * (w * t).sin();
        }
        sp
    }
}

/// A run on the in-memory bus with every frame recorded by a sniffer port.
pub struct Rig {
    pub clock: ManualClock,
    pub buses: Vec<MemBus>,
    pub sniffers: Vec<MemPort>,
    pub plan: NetworkPlan,
    pub deployment: Deployment,
    pub table: Table,
}

pub fn rig(deployment: Deployment) -> Rig {
    let table = Table::reference();
    let plan = deployment.network().unwrap();
    let clock = ManualClock::new();
    let buses: Vec<MemBus> = plan
        .buses
        .iter()
        .map(|b| MemBus::new(clock.clone(), b.index))
        .collect();
    let sniffers = buses.iter().map(|b| b.port(true)).collect();
    Rig {
        clock,
        buses,
        sniffers,
        plan,
        deployment,
        table,
    }
}

pub struct RunResult {
    pub outcome: Outcome,
    pub frames: Vec<CanFrame>,
    /// Every frame per bus with its bus time, ns (as the sniffer received it).
    pub bus_frames: Vec<Vec<(u64, CanFrame)>>,
    pub cycles: u64,
    pub clipped: u64,
    pub overruns: u64,
    pub rms_len: [f64; 6],
    pub peak_len: [f64; 6],
}

pub fn run<R: Reference>(
    r: &Rig,
    ctrl: TestCtrl,
    reference: R,
    faults: &[FaultAt],
    plant: TestPlant,
    max_s: f64,
    requests: &[(f64, u8)],
) -> RunResult {
    run_with(
        r,
        ctrl,
        reference,
        faults,
        plant,
        max_s,
        requests,
        &mut |_, _, _| {},
    )
}

/// What a test can do once per cycle: `(t, runtime, master ports)`, `t` in s from the
/// loop's start; the ports are clones of the master's (e.g. to put one bus-off).
pub type CycleHook<'a, R> = dyn FnMut(f64, &Runtime<TestCtrl, R>, &[MemPort]) + 'a;

/// The simulated nodes with `plant` and `faults` behind the rig's master, commissioned as
/// the deployment says; with the master's bus ports (to read the frames it put on them).
pub fn commissioned_hardware<P: shaketable_motion::io::Plant + 'static>(
    r: &Rig,
    plant: P,
    faults: &[FaultAt],
) -> (SimHardware<P>, Vec<MemPort>) {
    let master_ports: Vec<MemPort> = r.buses.iter().map(|b| b.port(true)).collect();
    let master_handles = master_ports.clone();
    let sim_ports: Vec<MemPort> = r.buses.iter().map(|b| b.port(true)).collect();
    let home = {
        let h = r.table.home().to_vector();
        [h[0], h[1], h[2], h[3], h[4], h[5]]
    };
    let cfg = RuntimeConfig::new(&r.deployment, &r.table);
    let sim = SimNodes::new(
        &r.plan,
        sim_ports,
        plant,
        cfg.calibration(),
        cfg.sensor_frame(),
        home,
    )
    .with_faults(faults);
    let d = &r.deployment;
    let decode = Decode::new(cfg.calibration(), cfg.sensor_frame(), &home);
    let mut hw = SimHardware::new(&r.plan, master_ports, sim, decode, cfg.mode, None).unwrap();
    hw.commission(&Commissioning {
        heartbeat_period_ms: d.can.heartbeat_period_ms,
        heartbeat_timeout_ms: d.can.heartbeat_timeout_ms,
        timeout_ns: 2_000_000_000,
    })
    .unwrap();
    (hw, master_handles)
}

/// [`run`] with `hook` called after every cycle.
#[allow(clippy::too_many_arguments)]
pub fn run_with<R: Reference>(
    r: &Rig,
    ctrl: TestCtrl,
    reference: R,
    faults: &[FaultAt],
    plant: TestPlant,
    max_s: f64,
    requests: &[(f64, u8)],
    hook: &mut CycleHook<'_, R>,
) -> RunResult {
    let (mut hw, master_handles) = commissioned_hardware(r, plant, faults);
    let cfg = RuntimeConfig::new(&r.deployment, &r.table);
    let d = &r.deployment;
    let mut rt = Runtime::new(cfg, r.table, ctrl, reference);
    let status = Status::default();
    let rate = d.loop_.rate_hz;
    let period = 1.0 / rate;
    let mut pending: Vec<(f64, u8)> = requests.to_vec();
    let t0 = r.clock.now() as f64 * 1e-9;
    let outcome = driver::run_loop(
        &mut rt,
        &mut hw,
        &r.clock,
        &status,
        LoopOptions {
            max_cycles: (max_s * rate) as u64,
            fault_hold_cycles: 50,
        },
        &mut |rt| {
            let t = rt.measurements().time - t0;
            if let Some(k) = pending.iter().position(|(at, _)| *at <= t + 0.5 * period) {
                let (_, code) = pending.remove(k);
                status
                    .request
                    .store(code, std::sync::atomic::Ordering::Release);
            }
            hook(t, rt, &master_handles);
        },
    );
    assert_eq!(hw.nodes().error(), None, "the simulated nodes' transport");
    let mut frames = Vec::new();
    let mut bus_frames = Vec::new();
    let mut sn = r.sniffers.clone();
    for s in &mut sn {
        let mut this = Vec::new();
        while let Some(f) = s.try_recv().unwrap() {
            frames.push(f.frame);
            this.push((f.at, f.frame));
        }
        bus_frames.push(this);
    }
    let n = rt.tracking.n.max(1) as f64;
    let rms: [f64; 6] = core::array::from_fn(|i| (rt.tracking.sum_sq_len[i] / n).sqrt());
    RunResult {
        outcome,
        frames,
        bus_frames,
        cycles: rt.timing.cycles,
        clipped: rt.clipped(),
        overruns: rt.timing.overruns,
        rms_len: rms,
        peak_len: rt.tracking.peak_len,
    }
}

/// The first way a decoded drive command breaks the limits every command sent must keep
/// (docs/safety.md, "Limits on every command sent"), naming the actuator and the value;
/// `None` when it keeps them. The fault tests decode every RPDO and call this on each.
pub fn beyond_limits(
    lim: &shaketable_motion::safety::Limits,
    cal: &[shaketable_runtime::deployment::Calib; 6],
    a: shaketable_canbus::Actuator,
    setpoint: &shaketable_canbus::profile::Setpoint,
) -> Option<String> {
    use shaketable_canbus::profile::{self, Setpoint};
    let i = a.index();
    match *setpoint {
        Setpoint::Spool(s) => {
            let x = f64::from(s) / f64::from(profile::SPOOL_FULL_SCALE);
            (x.abs() > lim.spool + 1e-4).then(|| format!("{a}: spool {x} beyond {}", lim.spool))
        }
        Setpoint::PositionForce { position, force } => {
            let c = cal.get(i)?;
            let l = c.zero + c.span * f64::from(position) * profile::POSITION_M_PER_COUNT;
            let fo = f64::from(force) * profile::FORCE_N_PER_COUNT;
            let (lo, hi, fmax) = (
                lim.length_min.get(i)?,
                lim.length_max.get(i)?,
                lim.force.get(i)?,
            );
            if l < lo - 1e-6 || l > hi + 1e-6 {
                Some(format!("{a}: position {l} outside [{lo}, {hi}]"))
            } else if fo.abs() > fmax + 0.1 {
                Some(format!("{a}: force {fo} beyond {fmax}"))
            } else {
                None
            }
        }
    }
}
