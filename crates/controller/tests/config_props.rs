//! Any accepted configuration is safe to run: a property test over arbitrary valid
//! deployments (every `[loop]`, `[lifecycle]`, `[safety]` and heartbeat value drawn across
//! its documented range, extremes included) runs the cycle on the simulated hardware with a
//! fault, and must neither panic nor send a command beyond the limits; and every ramp phase
//! ends in bounded time at the slowest accepted lifecycle values.
//! `PROPTEST_CASES` sets the number of cases (default 32).

mod support;

use proptest::prelude::*;
use shaketable_canbus::config::NetworkPlan;
use shaketable_canbus::frame::CanFrame;
use shaketable_canbus::profile;
use shaketable_canbus::NodeRole;
use shaketable_motion::safety::Limits;
use shaketable_runtime::deployment::{Deployment, DEFAULT_DEPLOYMENT};
use shaketable_runtime::lifecycle::State;
use shaketable_sim::nodes::{FaultAt, FaultKind};
use support::*;

/// `text` with `key = value` in `[section]` (the key's line replaced, or added first).
fn set(text: &str, section: &str, key: &str, value: &str) -> String {
    let header = format!("[{section}]\n");
    let start = text.find(&header).map(|i| i + header.len()).unwrap_or(0);
    let body_end = text[start..]
        .find("\n[")
        .map_or(text.len(), |i| start + i + 1);
    let body = &text[start..body_end];
    let mut out = String::with_capacity(text.len() + 40);
    out.push_str(&text[..start]);
    let mut done = false;
    for l in body.lines() {
        if !done && l.starts_with(&format!("{key} ")) {
            out.push_str(&format!("{key} = {value}\n"));
            done = true;
        } else {
            out.push_str(l);
            out.push('\n');
        }
    }
    if !done {
        out.insert_str(start, &format!("{key} = {value}\n"));
    }
    out.push_str(&text[body_end..]);
    out
}

/// A float in [lo, hi], log-uniform when the range spans decades, with both ends likely.
fn span(lo: f64, hi: f64) -> BoxedStrategy<f64> {
    let inner = if lo > 0.0 && hi / lo > 100.0 {
        (lo.ln()..=hi.ln()).prop_map(f64::exp).boxed()
    } else {
        (lo..=hi).boxed()
    };
    prop_oneof![1 => Just(lo), 1 => Just(hi), 4 => inner].boxed()
}

/// The lower end of an open range, just inside it.
fn above(lo: f64) -> f64 {
    if lo == 0.0 {
        1e-3
    } else {
        lo * (1.0 + 1e-9)
    }
}

#[derive(Debug, Clone)]
struct Drawn {
    rate: f64,
    values: Vec<(&'static str, &'static str, String)>,
    stale: u32,
    tracking_cycles: u32,
    heartbeat: (u16, u16),
    fault: Option<(f64, u8)>,
}

fn drawn() -> impl Strategy<Value = Drawn> {
    let lifecycle = (
        span(above(0.0), 30.0),
        span(above(0.0), 30.0),
        span(0.001, 0.5),
        span(0.01, 10.0),
        span(1e-6, 0.01),
        span(above(0.0), 10.0),
        span(above(0.0), 10.0),
        span(above(0.0), 60.0),
    );
    let safety = (
        span(0.001, 0.249),
        span(0.01, 1.0),
        span(0.01, 1.0),
        span(0.01, 1.0),
        span(0.01, 1.0),
        span(1e-4, 0.05),
        span(1e-4, 0.05),
        span(1e-4, 0.05),
        span(0.05, 0.95),
    );
    let rate = prop_oneof![Just(100.0), Just(1000.0), 100.0..=1000.0f64];
    (
        rate,
        lifecycle,
        safety,
        0.0..=1.0f64,
        0.0..=1.0f64,
        (10u16..=249),
        0.0..=1.0f64,
        proptest::option::of((0.0..2.0f64, 0u8..8)),
    )
        .prop_map(|(rate, l, s, fs, ft, hp, ht, fault)| {
            let max_cycles = (0.25 * rate + 1e-9).floor().max(1.0);
            let pick = |u: f64| (1.0 + (u * max_cycles).floor()).min(max_cycles) as u32;
            let hb_timeout = (f64::from(hp) + 1.0 + ht * (1000.0 - f64::from(hp) - 1.0)) as u16;
            let f = |v: f64| format!("{v:e}");
            let values = vec![
                ("lifecycle", "low_pressure_s", f(l.0)),
                ("lifecycle", "high_pressure_timeout_s", f(l.1)),
                ("lifecycle", "ramp_velocity", f(l.2)),
                ("lifecycle", "ramp_acceleration", f(l.3)),
                ("lifecycle", "home_tolerance", f(l.4)),
                ("lifecycle", "drive_state_timeout_s", f(l.5)),
                ("lifecycle", "pause_ramp_s", f(l.6)),
                ("lifecycle", "depressurise_s", f(l.7)),
                ("safety", "stroke_margin", f(s.0)),
                ("safety", "velocity_fraction", f(s.1)),
                ("safety", "acceleration_fraction", f(s.2)),
                ("safety", "force_fraction", f(s.3)),
                ("safety", "spool_limit", f(s.4)),
                ("safety", "platform_mismatch_m", f(s.5)),
                ("safety", "platform_mismatch_rad", f(s.6)),
                ("safety", "tracking_error_m", f(s.7)),
                ("loop", "feedback_fraction", f(s.8)),
            ];
            Drawn {
                rate,
                values,
                stale: pick(fs),
                tracking_cycles: pick(ft),
                heartbeat: (hp, hb_timeout),
                fault,
            }
        })
}

fn deployment_text(d: &Drawn) -> String {
    let mut t = set(
        DEFAULT_DEPLOYMENT,
        "loop",
        "rate_hz",
        &format!("{:e}", d.rate),
    );
    for (section, key, v) in &d.values {
        t = set(&t, section, key, v);
    }
    t = set(&t, "safety", "stale_cycles", &d.stale.to_string());
    t = set(
        &t,
        "safety",
        "tracking_error_cycles",
        &d.tracking_cycles.to_string(),
    );
    t = set(&t, "can", "heartbeat_period_ms", &d.heartbeat.0.to_string());
    set(
        &t,
        "can",
        "heartbeat_timeout_ms",
        &d.heartbeat.1.to_string(),
    )
}

fn fault_kind(k: u8) -> FaultKind {
    match k {
        0 => FaultKind::DropFeedback(1),
        1 => FaultKind::StaleSequence(4),
        2 => FaultKind::HeartbeatLoss(5),
        3 => FaultKind::EstopOpen,
        4 => FaultKind::PowerUnitFault,
        5 => FaultKind::SensorNaN,
        6 => FaultKind::SensorOffset(0.2),
        _ => FaultKind::ValveGain(0.05),
    }
}

/// Every drive command frame among `frames` within the limits of `dep`: the number checked,
/// or the first one beyond.
fn commands_within_limits(
    plan: &NetworkPlan,
    dep: &Deployment,
    r: &Rig,
    frames: &[CanFrame],
) -> Result<usize, String> {
    let lim = Limits::new(&r.table, &dep.safety);
    let cal = dep.calibration();
    let mut n = 0;
    for b in &plan.buses {
        for node in &b.nodes {
            let NodeRole::Drive(a) = node.role else {
                continue;
            };
            for f in frames.iter().filter(|f| f.cob_id() == node.cobs.rpdo[0]) {
                let c = profile::decode_drive_command(node.role, plan.mode, b.is_fd(), f.payload())
                    .map_err(|e| format!("{a}: {e:?}"))?;
                if let Some(e) = beyond_limits(&lim, &cal, a, &c.setpoint) {
                    return Err(e);
                }
                n += 1;
            }
        }
    }
    Ok(n)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(32),
        ..ProptestConfig::default()
    })]

    /// Regression (#14): accepted configurations panicked the cycle (a stroke margin of
    /// half the stroke in the limiter's clamp). Any deployment inside the documented ranges
    /// is accepted, runs 3 s of the lifecycle with a fault without a panic, and never sends
    /// a command beyond its limits.
    #[test]
    fn any_accepted_deployment_runs_the_cycle_without_panic_within_limits(d in drawn()) {
        let text = deployment_text(&d);
        let dep = Deployment::from_toml(&text);
        prop_assert!(dep.is_ok(), "refused: {:?}\n{d:?}", dep.err().map(|e| e.to_string()));
        let Ok(dep) = dep else { return Ok(()) };
        let table = shaketable_kinematics::Table::reference();
        prop_assert!(dep.check_against_table(&table).is_ok());
        // The bus-load budget depends on the combination (rate, heartbeat period).
        prop_assume!(dep.network().is_ok());
        let r = rig(dep.clone());
        let faults: Vec<FaultAt> = d
            .fault
            .map(|(t, k)| FaultAt { at: t, kind: fault_kind(k) })
            .into_iter()
            .collect();
        let res = run(
            &r,
            TestCtrl::new(r.table),
            SineRef::new(&r.table, 1.0),
            &faults,
            TestPlant::new(r.table),
            3.0,
            &[],
        );
        let checked = commands_within_limits(&r.plan, &dep, &r, &res.frames);
        prop_assert!(checked.is_ok(), "{checked:?}");
        prop_assert!(res.cycles > 0);
        prop_assert!(shaketable_runtime::lifecycle::STATES.contains(&res.outcome.state));
    }
}

/// Every ramp phase ends, at the slowest accepted lifecycle values (1 mm/s, 0.01 m/s²) and
/// the longest accepted pressure and depressurise stages: the run goes through homing,
/// running, stopping and depressurised to finalized, within the bound the ranges give.
#[test]
fn every_phase_ends_at_the_slowest_accepted_lifecycle_values() {
    let mut t = set(DEFAULT_DEPLOYMENT, "loop", "rate_hz", "100");
    for (k, v) in [
        ("ramp_velocity", "0.001"),
        ("ramp_acceleration", "0.01"),
        ("home_tolerance", "1e-6"),
        ("low_pressure_s", "1.0"),
        ("depressurise_s", "1.0"),
    ] {
        t = set(&t, "lifecycle", k, v);
    }
    let dep = Deployment::from_toml(&t).unwrap_or_else(|e| panic!("{e}"));
    let r = rig(dep);
    // The test plant rests 40 mm below home: homing at 1 mm/s takes about 40 s.
    let res = run(
        &r,
        TestCtrl::new(r.table),
        SineRef::new(&r.table, 1.0),
        &[],
        TestPlant::new(r.table),
        300.0,
        &[],
    );
    assert_eq!(res.outcome.state, State::Finalized, "{:?}", res.outcome);
    for s in [
        State::Homing,
        State::Running,
        State::Stopping,
        State::Depressurised,
    ] {
        assert!(res.outcome.visited & (1 << s as u16) != 0, "never in {s}");
    }
    let secs = res.cycles as f64 / 100.0;
    println!("slowest accepted lifecycle: finalized after {secs:.1} s");
    assert!(secs < 120.0, "{secs} s");
}
