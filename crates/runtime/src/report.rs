//! The final report of a run: per-DOF tracking (RMS and peak of the platform pose error from
//! FK of the measured lengths, normalised by the reference RMS; per-actuator length error),
//! loop timing, limiter and telemetry counters, the final state and its cause.

use super::engine::{Outcome, Runtime};
use shaketable_motion::cycle::Reference;
use shaketable_motion::io::MotionController;

const DOF: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];
const ACT: [&str; 6] = shaketable_canbus::Actuator::NAMES;

/// The report text.
#[allow(clippy::needless_range_loop)]
pub fn final_report<C: MotionController, R: Reference>(
    rt: &Runtime<C, R>,
    outcome: Outcome,
    sim_s: f64,
    wall_s: f64,
) -> String {
    let mut s = String::new();
    let tr = &rt.tracking;
    let n = tr.n.max(1) as f64;
    if tr.n == 0 {
        s.push_str("per DOF (running state): the run never reached the running state, no tracking figures\n");
    } else {
        s.push_str("per DOF (running state): RMS error, peak error, RMS reference, RMS error / RMS reference\n");
    }
    for i in (0..6).filter(|_| tr.n > 0) {
        let (k, u) = if i < 3 { (1e3, "mm") } else { (1e3, "mrad") };
        let rms = (tr.sum_sq_pose[i] / n).sqrt();
        let rref = (tr.sum_sq_ref[i] / n).sqrt();
        s.push_str(&format!(
            "  {:<5} {:>9.3} {u:<4} {:>9.3} {u:<4} {:>9.3} {u:<4} {:>7.3}\n",
            DOF[i],
            rms * k,
            tr.peak_pose[i] * k,
            rref * k,
            if rref > 0.0 { rms / rref } else { 0.0 }
        ));
    }
    if tr.n > 0 {
        s.push_str("per actuator: RMS / peak length error\n  ");
    }
    for i in (0..6).filter(|_| tr.n > 0) {
        s.push_str(&format!(
            "{} {:.3}/{:.3} mm  ",
            ACT[i],
            (tr.sum_sq_len[i] / n).sqrt() * 1e3,
            tr.peak_len[i] * 1e3
        ));
    }
    if tr.n > 0 {
        s.push('\n');
    }
    s.push_str(&format!("loop: {}\n", rt.timing.describe()));
    s.push_str(&format!(
        "commands clipped by the limiter: {}; events dropped: {}\n",
        rt.clipped(),
        rt.events_dropped()
    ));
    if wall_s > 0.0 && sim_s > 0.0 {
        s.push_str(&format!(
            "simulated {sim_s:.2} s in {wall_s:.2} s wall ({:.1}× real time)\n",
            sim_s / wall_s
        ));
    } else if wall_s > 0.0 {
        s.push_str(&format!("ran {wall_s:.2} s\n"));
    }
    let states: Vec<&str> = super::lifecycle::STATES
        .iter()
        .filter(|st| outcome.visited & (1 << (**st as u16)) != 0)
        .map(|st| st.name())
        .collect();
    s.push_str(&format!("states visited: {}\n", states.join(" → ")));
    s.push_str(&format!(
        "final state: {}; cause: {}\n",
        outcome.state,
        outcome
            .cause
            .map_or("none".to_string(), |c| format!("{c} [{}]", c.name()))
    ));
    s
}

/// Logs one event with `tracing` and returns its text.
pub fn log_event(e: &super::engine::Event) -> String {
    let line = match *e {
        super::engine::Event::State { t, from, to } => format!("t={t:.3} s state {from} → {to}"),
        super::engine::Event::Stop { t, cause, reaction } => {
            format!("t={t:.3} s {}: {cause} [{}]", reaction.name(), cause.name())
        }
        super::engine::Event::Drive { t, actuator, to } => {
            format!("t={t:.3} s drive {actuator} → {to}")
        }
        super::engine::Event::Request { t, request } => format!("t={t:.3} s request {request:?}"),
    };
    match e {
        super::engine::Event::Stop { cause, .. } if !cause.is_normal() => tracing::warn!("{line}"),
        _ => tracing::info!("{line}"),
    }
    line
}
