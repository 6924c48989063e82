//! Plant-level faults of a real hydraulic rig, each injected with its `--fault` switch into
//! the deployment's control law on the simulated hydraulic table (reduced plant: the same
//! valves, chambers and power unit with its dump valve as the full one) behind the drives
//! and the sensor/I/O node on the in-memory bus. For each fault: what is detected (the
//! `Cause`), after how long, the final state, the peak excursion of the true platform and of
//! each true actuator from where they were when the fault struck, and every drive command
//! frame decoded and checked against the limits. The existing watchdogs' faults
//! (runtime_membus.rs) run here too, for the same figures.

mod support;

use std::cell::RefCell;
use std::rc::Rc;

use shaketable_canbus::frame::CanFrame;
use shaketable_canbus::profile::{self, Setpoint as CanSetpoint};
use shaketable_canbus::transport::mem::MemPort;
use shaketable_canbus::transport::Transport;
use shaketable_canbus::{Actuator, NodeRole};
use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::Dynamics;
use shaketable_kinematics::{Pose, Vector6};
use shaketable_motion::control::build_controller;
use shaketable_motion::io::{Commands, Measurements, Plant};
use shaketable_motion::safety::{Cause, Limits, Reaction};
use shaketable_runtime::deployment::Deployment;
use shaketable_runtime::driver::{self, LoopOptions, Status};
use shaketable_runtime::engine::{Outcome, Runtime, RuntimeConfig};
use shaketable_runtime::hardware::{Commissioning, Hardware};
use shaketable_runtime::lifecycle::State;
use shaketable_runtime::link::Decode;
use shaketable_sim::hardware::SimHardware;
use shaketable_sim::nodes::{FaultAt, FaultKind, SimNodes};
use shaketable_sim::{PlantModel, SensorModel, TablePlant};
use support::{beyond_limits, rig, Rig, SineRef};

/// The simulated table with its true state shared with the test (the sensors may be the
/// fault, so the excursion is measured on the truth).
struct Tracked {
    inner: TablePlant,
    truth: Rc<RefCell<(Vector6, Vector6)>>,
}

impl Plant for Tracked {
    fn step(&mut self, c: &Commands, dt: f64) {
        self.inner.step(c, dt);
        *self.truth.borrow_mut() = self.inner.truth();
    }
    fn measure(&mut self, out: &mut Measurements) {
        self.inner.measure(out);
    }
    fn scale_valve_gain(&mut self, k: f64) -> bool {
        self.inner.scale_valve_gain(k)
    }
    fn power_unit(&mut self, pump: bool, dump_closed: bool) {
        self.inner.power_unit(pump, dump_closed);
    }
    fn stick_valve(&mut self, index: usize, spool: f64) -> bool {
        self.inner.stick_valve(index, spool)
    }
    fn lose_supply(&mut self) -> bool {
        self.inner.lose_supply()
    }
}

/// What one fault did.
#[derive(Debug)]
struct Figures {
    outcome: Outcome,
    /// First fault cause and the time from the fault to it, s.
    detected: Option<(Cause, f64)>,
    /// Peak |Δ| of the true platform from the set-point from the fault on: translation
    /// (norm), m, and rotation (largest angle), rad.
    platform: (f64, f64),
    /// Peak |Δ| of each true actuator length from the set-point's, from the fault on, m.
    actuators: [f64; 6],
    /// Drive command frames decoded, and how many were beyond the limits.
    commands: usize,
    beyond: usize,
    /// Drive commands after the detection (plus two periods) that were not a closed spool.
    servoed_after: usize,
}

impl Figures {
    fn row(&self, name: &str) -> String {
        let (a, mm) =
            self.actuators
                .iter()
                .zip(Actuator::ALL)
                .fold(
                    (Actuator::S1, 0.0),
                    |acc, (v, a)| {
                        if *v > acc.1 {
                            (a, *v)
                        } else {
                            acc
                        }
                    },
                );
        format!(
            "{name}: {} after {:.0} ms, final {}, platform {:.2} mm / {:.3} deg, actuator {:.2} mm ({a}), {} of {} commands beyond limits",
            self.detected.map_or("none".into(), |(c, _)| c.name().to_string()),
            self.detected.map_or(f64::NAN, |(_, t)| t * 1e3),
            self.outcome.state,
            self.platform.0 * 1e3,
            self.platform.1.to_degrees(),
            mm * 1e3,
            self.beyond,
            self.commands,
        )
    }
}

fn deployment() -> Deployment {
    Deployment::default_deployment().unwrap()
}

/// Counts the drive RPDOs among `frames` and those beyond the limits.
fn check_frames(r: &Rig, frames: &[(u64, CanFrame)], after: Option<u64>) -> (usize, usize, usize) {
    let lim = Limits::new(&r.table, &r.deployment.safety);
    let cal = r.deployment.calibration();
    let (mut n, mut beyond, mut servoed) = (0, 0, 0);
    for b in &r.plan.buses {
        for node in &b.nodes {
            let NodeRole::Drive(a) = node.role else {
                continue;
            };
            for (at, f) in frames
                .iter()
                .filter(|(_, f)| f.cob_id() == node.cobs.rpdo[0])
            {
                let c =
                    profile::decode_drive_command(node.role, r.plan.mode, b.is_fd(), f.payload())
                        .unwrap();
                if let CanSetpoint::Spool(s) = c.setpoint {
                    if after.is_some_and(|t| *at > t) && s != 0 {
                        servoed += 1;
                    }
                }
                let ok = beyond_limits(&lim, &cal, a, &c.setpoint).is_none();
                n += 1;
                if !ok {
                    beyond += 1;
                }
            }
        }
    }
    (n, beyond, servoed)
}

/// The deployment's law on the reduced hydraulic table resting 20 mm below home, playing
/// the small 6-DOF sine for `secs`, with `faults`; the loop holds an emergency stop for
/// `hold_s` before it returns.
fn scenario(dep: Deployment, faults: &[FaultAt], secs: f64, hold_s: f64) -> Figures {
    let r = rig(dep);
    let table = r.table;
    let hyd = Hydraulics::reference().unwrap();
    let ccfg = r.deployment.controller_config().unwrap();
    let ctrl = build_controller(&ccfg, &table, &hyd, r.deployment.can.command_mode).unwrap();
    let truth_model = Dynamics::with_payload(&table, ccfg.payload.payload()).unwrap();
    let home = table.home().to_vector();
    let rest = Pose::from_vector(&(home + Vector6::new(0.0, 0.0, -0.02, 0.0, 0.0, 0.0)));
    let plant = PlantModel::Reduced
        .build(truth_model, hyd, &rest, SensorModel::default())
        .unwrap();
    let truth = Rc::new(RefCell::new(plant.truth()));
    let plant = Tracked {
        inner: plant,
        truth: truth.clone(),
    };
    let master_ports: Vec<MemPort> = r.buses.iter().map(|b| b.port(true)).collect();
    let sim_ports: Vec<MemPort> = r.buses.iter().map(|b| b.port(true)).collect();
    let h = [home[0], home[1], home[2], home[3], home[4], home[5]];
    let cfg = RuntimeConfig::new(&r.deployment, &table).with_hydraulics(&hyd);
    let sim = SimNodes::new(
        &r.plan,
        sim_ports,
        plant,
        cfg.calibration(),
        cfg.sensor_frame(),
        h,
    )
    .with_faults(faults);
    let decode = Decode::new(cfg.calibration(), cfg.sensor_frame(), &h);
    let mut hw = SimHardware::new(&r.plan, master_ports, sim, decode, cfg.mode, None).unwrap();
    let d = &r.deployment;
    hw.commission(&Commissioning {
        heartbeat_period_ms: d.can.heartbeat_period_ms,
        heartbeat_timeout_ms: d.can.heartbeat_timeout_ms,
        timeout_ns: 2_000_000_000,
    })
    .unwrap();
    let rate = d.loop_.rate_hz;
    let mut rt = Runtime::new(cfg, table, ctrl, SineRef::new(&table, secs));
    let status = Status::default();
    let fault_at = faults.iter().map(|f| f.at).fold(f64::INFINITY, f64::min);
    let mut detected: Option<(Cause, f64)> = None;
    let mut peak_pf = (0.0f64, 0.0f64);
    let mut peak_len = [0.0f64; 6];
    let outcome = driver::run_loop(
        &mut rt,
        &mut hw,
        &r.clock,
        &status,
        LoopOptions {
            max_cycles: ((secs + 30.0) * rate) as u64,
            fault_hold_cycles: (hold_s * rate) as u64,
        },
        &mut |rt| {
            let t = rt.measurements().time;
            if t < fault_at {
                return;
            }
            // From where the table is meant to be: the set-point (after an emergency stop,
            // the one it stopped at) and its inverse kinematics.
            let (pose, len) = *truth.borrow();
            let p0 = rt.setpoint().pose;
            let Ok(l0) = table.actuator_lengths(&Pose::from_vector(&p0)) else {
                return;
            };
            let dp = pose - p0;
            peak_pf.0 = peak_pf.0.max(dp.fixed_rows::<3>(0).norm());
            peak_pf.1 = peak_pf.1.max(dp.fixed_rows::<3>(3).amax());
            for (p, (a, b)) in peak_len.iter_mut().zip(len.iter().zip(l0.iter())) {
                *p = p.max((a - b).abs());
            }
            if detected.is_none() {
                if let Some(c) = rt.outcome().cause.filter(|c| !c.is_normal()) {
                    detected = Some((c, t - fault_at));
                }
            }
        },
    );
    assert_eq!(hw.nodes().error(), None, "the simulated nodes' transport");
    assert_eq!(hw.nodes().plant().inner.fault(), None, "the plant model");
    let mut frames = Vec::new();
    let mut sn = r.sniffers.clone();
    for s in &mut sn {
        while let Some(f) = s.try_recv().unwrap() {
            frames.push((f.at, f.frame));
        }
    }
    let period_ns = (1e9 / rate) as u64;
    let after = detected
        .filter(|(c, _)| c.reaction() == Reaction::EmergencyStop)
        .map(|(_, t)| ((fault_at + t) * 1e9) as u64 + 2 * period_ns);
    let (commands, beyond, servoed_after) = check_frames(&r, &frames, after);
    Figures {
        outcome,
        detected,
        platform: peak_pf,
        actuators: peak_len,
        commands,
        beyond,
        servoed_after,
    }
}

fn at(t: f64, kind: FaultKind) -> [FaultAt; 1] {
    [FaultAt { at: t, kind }]
}

fn fault(s: &str) -> FaultKind {
    FaultKind::parse(s).unwrap()
}

/// The common assertions: an emergency stop on `want`, within `within_s`, every command in
/// limits, none servoed after the stop, excursions within `platform_mm` and `actuator_mm`.
fn ends_safe(f: &Figures, want: &str, within_s: f64, platform_mm: f64, actuator_mm: f64) {
    let (c, t) = f.detected.expect("the fault is detected");
    assert_eq!(c.name(), want, "{c}");
    assert!(t <= within_s, "{c} after {t} s");
    assert!(f.commands > 1000, "{} commands", f.commands);
    assert_eq!(f.beyond, 0, "commands beyond the limits");
    if c.reaction() == Reaction::EmergencyStop {
        assert_eq!(f.outcome.state, State::Fault, "{:?}", f.outcome);
        assert_eq!(
            f.servoed_after, 0,
            "spool commands after the emergency stop"
        );
    }
    assert!(
        f.platform.0 * 1e3 <= platform_mm,
        "platform {:.2} mm",
        f.platform.0 * 1e3
    );
    let worst = f.actuators.iter().fold(0.0f64, |a, b| a.max(*b));
    assert!(worst * 1e3 <= actuator_mm, "actuator {:.2} mm", worst * 1e3);
}

/// Without a fault the run ends normally: no plausibility check trips on the healthy rig.
#[test]
fn a_clean_run_trips_no_plausibility_check() {
    let f = scenario(deployment(), &[], 8.0, 1.0);
    assert_eq!(f.outcome.state, State::Finalized, "{:?}", f.outcome);
    assert_eq!(f.outcome.cause, Some(Cause::ProfileEnd));
    assert_eq!(f.beyond, 0);
}

#[test]
fn frozen_length_transducer_is_an_emergency_stop_that_servoes_nothing() {
    // Before: the platform cross-check's controlled stop closed the loop on the frozen
    // reading and drove S1 182 mm, the platform to -11.6 deg roll, and ended `finalized`.
    let f = scenario(deployment(), &at(3.0, fault("frozen:S1")), 8.0, 1.0);
    println!("{}", f.row("frozen:S1"));
    let (c, _) = f.detected.expect("detected");
    ends_safe(&f, c.name(), 0.05, 1.0, 2.0);
    assert!(
        matches!(
            c,
            Cause::ValveModelMismatch {
                actuator: Actuator::S1,
                ..
            } | Cause::LengthMismatch {
                actuator: Actuator::S1,
                ..
            }
        ),
        "{c}"
    );
}

#[test]
fn frozen_length_transducer_is_caught_by_the_platform_sensor_alone() {
    // The valve model at the widest tolerances validation accepts: the length transducer
    // against the platform sensor's inverse kinematics still names S1.
    let mut d = deployment();
    d.safety.valve_model_tolerance_m = 0.005;
    d.safety.valve_model_gain_tolerance = 0.9;
    let f = scenario(d, &at(3.0, fault("frozen:S1")), 8.0, 1.0);
    println!("{}", f.row("frozen:S1 (platform sensor)"));
    ends_safe(&f, "length_mismatch", 0.1, 2.0, 3.0);
    assert!(matches!(
        f.detected,
        Some((
            Cause::LengthMismatch {
                actuator: Actuator::S1,
                ..
            },
            _
        ))
    ));
}

#[test]
fn frozen_length_transducer_is_caught_by_the_valve_model_alone() {
    // The platform sensor checks switched off (bounds no deployment may set): the valve
    // flow model against the measured length change alone names S1.
    let mut d = deployment();
    d.safety.length_mismatch_m = 1.0;
    d.safety.platform_mismatch_m = 1.0;
    d.safety.platform_mismatch_rad = 1.0;
    let f = scenario(d, &at(3.0, fault("frozen:S1")), 8.0, 1.0);
    println!("{}", f.row("frozen:S1 (valve model)"));
    ends_safe(&f, "valve_model_mismatch", 0.15, 4.0, 10.0);
    assert!(matches!(
        f.detected,
        Some((
            Cause::ValveModelMismatch {
                actuator: Actuator::S1,
                ..
            },
            _
        ))
    ));
}

#[test]
fn drifting_length_transducer_is_caught_at_a_millimetre() {
    let f = scenario(deployment(), &at(3.0, fault("drift:S2:0.001")), 8.0, 1.0);
    println!("{}", f.row("drift:S2:0.001"));
    // Before: unseen until ~5 mm. Now 1 mm at 1 mm/s, plus the persistence cycles.
    ends_safe(&f, "length_mismatch", 1.1, 1.0, 1.5);
}

#[test]
fn failed_pressure_transducer_is_an_emergency_stop() {
    let f = scenario(
        deployment(),
        &at(3.0, fault("pressure-sensor:T1:a")),
        8.0,
        1.0,
    );
    println!("{}", f.row("pressure-sensor:T1:a"));
    // Before: unnoticed (tracking 9.4 mm peak).
    ends_safe(&f, "pressure_implausible", 0.01, 1.5, 2.0);
    assert!(matches!(
        f.detected,
        Some((
            Cause::PressureImplausible {
                actuator: Actuator::T1,
                ..
            },
            _
        ))
    ));
}

#[test]
fn supply_lost_with_pressure_ok_still_set_is_an_emergency_stop() {
    let f = scenario(deployment(), &at(3.0, fault("supply-lost")), 8.0, 1.0);
    println!("{}", f.row("supply-lost"));
    // Before: caught only by the tracking error after 235 ms.
    ends_safe(&f, "supply_pressure_low", 0.25, 1.0, 1.0);
}

#[test]
fn pressure_ok_dropping_is_an_emergency_stop() {
    let f = scenario(deployment(), &at(3.0, fault("pressure-ok-drop")), 8.0, 1.0);
    println!("{}", f.row("pressure-ok-drop"));
    ends_safe(&f, "pressure_lost", 0.01, 1.0, 1.0);
}

#[test]
fn stuck_open_valve_stops_within_a_bounded_excursion_once_the_dump_valve_vents() {
    // Before: S3 kept extending 155 mm after the emergency stop (no dump valve in the
    // plant). Now the valve model sees S3 run away within milliseconds; the stop opens the
    // dump valve, and once the supply is below the pilot pressure of S3's check valves its
    // chambers are blocked: it stops where the dump left it. The loop holds the fault 3 s,
    // long enough for a sag to show.
    let f = scenario(deployment(), &at(3.0, fault("stuck-open:S3")), 8.0, 3.0);
    println!("{}", f.row("stuck-open:S3"));
    ends_safe(&f, "valve_model_mismatch", 0.04, 30.0, 80.0);
    assert!(matches!(
        f.detected,
        Some((
            Cause::ValveModelMismatch {
                actuator: Actuator::S3,
                ..
            },
            _
        ))
    ));
}

/// The faults the existing watchdogs handle (runtime_membus.rs), on the hydraulic table
/// with the shipped law, for the same figures.
#[test]
fn the_existing_watchdogs_faults_end_safe_on_the_hydraulic_table() {
    for (switch, want, within) in [
        ("drop:S2", "feedback_stale", 0.02),
        ("delay:T2:0.010", "feedback_stale", 0.02),
        ("stale:S1", "feedback_stale", 0.02),
        ("heartbeat-loss:T3", "heartbeat_lost", 0.5),
        ("emcy:T1", "emcy", 0.02),
        ("estop", "estop_open", 0.02),
        ("hpu-fault", "power_unit_fault", 0.02),
        ("sensor-offset:0.02", "platform_mismatch", 0.02),
        ("sensor-nan", "feedback_stale", 0.02),
    ] {
        let f = scenario(deployment(), &at(3.0, fault(switch)), 8.0, 0.5);
        println!("{}", f.row(switch));
        let (c, _) = f.detected.expect("detected");
        let want = if switch.starts_with("emcy") && c.name() == "drive_fault" {
            "drive_fault"
        } else {
            want
        };
        ends_safe(&f, want, within, 1.0, 1.0);
        if c.reaction() == Reaction::ControlledStop {
            assert_eq!(
                f.outcome.state,
                State::Finalized,
                "{switch}: {:?}",
                f.outcome
            );
        }
    }
}
