//! The final report of a run: per-DOF tracking (RMS and peak of the platform pose error from
//! FK of the measured lengths, normalised by the reference RMS; per-actuator length error),
//! loop timing, limiter and telemetry counters, the final state and its cause.

use super::engine::{Outcome, Runtime};
use super::lifecycle::State;
use shaketable_motion::cycle::Reference;
use shaketable_motion::io::MotionController;
use shaketable_motion::safety::Cause;

const DOF: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];
const ACT: [&str; 6] = shaketable_canbus::Actuator::NAMES;

/// Below this RMS a DOF has no reference of its own (held at rest, e.g. z of a two-component
/// record): a ratio to it would only magnify the noise.
const NO_REFERENCE: f64 = 1e-5;

/// One DOF's row of the tracking table, in the report's units (mm for x, y, z; mrad for
/// roll, pitch, yaw).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DofRow {
    /// `x` … `yaw`.
    pub dof: String,
    /// `mm` or `mrad`.
    pub unit: String,
    /// RMS of the pose error (FK of the measured lengths against the set-point).
    pub rms: f64,
    /// Peak |pose error|.
    pub peak: f64,
    /// RMS of the reference about home.
    pub rms_reference: f64,
    /// RMS error / RMS reference; `None` for a reference below 0.010 mm or mrad RMS.
    pub ratio: Option<f64>,
}

/// One actuator's row of the tracking table, mm.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ActuatorRow {
    /// `S1` … `T3`.
    pub actuator: String,
    /// RMS length error, mm.
    pub rms_mm: f64,
    /// Peak |length error|, mm.
    pub peak_mm: f64,
}

/// The tracking figures of the running state, as the text report and the HTML report print
/// them: one computation from [`super::engine::TrackingStats`] for both.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrackingTable {
    /// Samples (cycles in the running state).
    pub samples: u64,
    /// x … yaw.
    pub dof: Vec<DofRow>,
    /// S1 … T3.
    pub actuators: Vec<ActuatorRow>,
}

/// The tracking table of `tr`; `None` when the run never reached the running state.
pub fn tracking_table(tr: &super::engine::TrackingStats) -> Option<TrackingTable> {
    if tr.n == 0 {
        return None;
    }
    let n = tr.n as f64;
    let dof = (0..6)
        .map(|i| {
            let (k, u) = if i < 3 { (1e3, "mm") } else { (1e3, "mrad") };
            let rms = (tr.sum_sq_pose[i] / n).sqrt();
            let rref = (tr.sum_sq_ref[i] / n).sqrt();
            DofRow {
                dof: DOF[i].to_string(),
                unit: u.to_string(),
                rms: rms * k,
                peak: tr.peak_pose[i] * k,
                rms_reference: rref * k,
                ratio: (rref >= NO_REFERENCE).then(|| rms / rref),
            }
        })
        .collect();
    let actuators = (0..6)
        .map(|i| ActuatorRow {
            actuator: ACT[i].to_string(),
            rms_mm: (tr.sum_sq_len[i] / n).sqrt() * 1e3,
            peak_mm: tr.peak_len[i] * 1e3,
        })
        .collect();
    Some(TrackingTable {
        samples: tr.n,
        dof,
        actuators,
    })
}

/// The lifecycle states bit `visited` names, in lifecycle order.
pub fn visited_states(visited: u16) -> Vec<&'static str> {
    super::lifecycle::STATES
        .iter()
        .filter(|st| visited & (1 << (**st as u16)) != 0)
        .map(|st| st.name())
        .collect()
}

/// The report text.
pub fn final_report<C: MotionController, R: Reference>(
    rt: &Runtime<C, R>,
    outcome: Outcome,
    sim_s: f64,
    wall_s: f64,
) -> String {
    let mut s = String::new();
    match tracking_table(&rt.tracking) {
        None => s.push_str("per DOF (running state): the run never reached the running state, no tracking figures\n"),
        Some(t) => {
            s.push_str("per DOF (running state): RMS error, peak error, RMS reference, RMS error / RMS reference (n/a: a reference below 0.010 mm or mrad RMS, a DOF the run holds at rest)\n");
            for r in &t.dof {
                let ratio = match r.ratio {
                    Some(x) => format!("{x:>7.3}"),
                    None => format!("{:>7}", "n/a"),
                };
                s.push_str(&format!(
                    "  {:<5} {:>9.3} {u:<4} {:>9.3} {u:<4} {:>9.3} {u:<4} {ratio}\n",
                    r.dof,
                    r.rms,
                    r.peak,
                    r.rms_reference,
                    u = r.unit
                ));
            }
            s.push_str("per actuator: RMS / peak length error\n  ");
            for a in &t.actuators {
                s.push_str(&format!(
                    "{} {:.3}/{:.3} mm  ",
                    a.actuator, a.rms_mm, a.peak_mm
                ));
            }
            s.push('\n');
        }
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
    let states = visited_states(outcome.visited);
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

/// How a run ended: the one rule behind the exit status of `shaketable run` and
/// `shaketable simulate` (docs/runtime.md, "Exit status and records").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// Finalized at the profile's (or the test's) end, and its record, if one was written,
    /// is whole.
    Completed,
    /// Finalized after a controlled stop an operator or a signal asked for.
    Stopped,
    /// Ended by an emergency stop, or stopped for a cause that is not a normal one.
    Faulted,
    /// The loop ended in another state (a simulation's cycle bound).
    Unfinished,
    /// Completed, but the telemetry recording stopped early (a full disk) or its sidecar
    /// could not be finished.
    Unrecorded,
}

impl Ending {
    /// The ending of a run with `outcome`; `recorded`: its telemetry, if any, is whole.
    pub fn of(outcome: &Outcome, recorded: bool) -> Ending {
        match (outcome.state, outcome.cause) {
            (State::Finalized, None | Some(Cause::ProfileEnd)) if recorded => Ending::Completed,
            (State::Finalized, None | Some(Cause::ProfileEnd)) => Ending::Unrecorded,
            (
                State::Finalized,
                Some(
                    Cause::OperatorAbort
                    | Cause::Signal
                    | Cause::TestAbort {
                        by_operator: true, ..
                    },
                ),
            ) => Ending::Stopped,
            (State::Fault, _) => Ending::Faulted,
            (_, Some(c)) if !c.is_normal() => Ending::Faulted,
            _ => Ending::Unfinished,
        }
    }

    /// The process's exit status (0 completed; 1 is a refusal before the loop and 2 a
    /// command-line error, neither of which reaches here).
    pub const fn exit_code(self) -> u8 {
        match self {
            Ending::Completed => 0,
            Ending::Stopped => 3,
            Ending::Faulted => 4,
            Ending::Unfinished => 5,
            Ending::Unrecorded => 6,
        }
    }

    /// One sentence, as `shaketable` prints it after the report.
    pub const fn describe(self) -> &'static str {
        match self {
            Ending::Completed => "the run completed",
            Ending::Stopped => "the run was stopped before its end (operator or signal)",
            Ending::Faulted => "the run ended in a fault (see the cause above)",
            Ending::Unfinished => "the run did not reach the finalized state",
            Ending::Unrecorded => "the run completed but its telemetry is incomplete",
        }
    }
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
        super::engine::Event::DriveFlags { t, actuator, flags } => {
            let f = shaketable_canbus::standard::cia::StatusFlags(flags);
            let mut names = Vec::new();
            for (bit, name) in [
                (
                    shaketable_canbus::standard::cia::StatusFlags::LOCAL,
                    "local mode",
                ),
                (
                    shaketable_canbus::standard::cia::StatusFlags::RAMP_RUNNING,
                    "ramp running",
                ),
                (
                    shaketable_canbus::standard::cia::StatusFlags::LIMIT_TOUCHED,
                    "limit touched",
                ),
                (
                    shaketable_canbus::standard::cia::StatusFlags::CONTROL_DEVIATION,
                    "control deviation",
                ),
            ] {
                if f.has(bit) {
                    names.push(name);
                }
            }
            if names.is_empty() {
                format!("t={t:.3} s drive {actuator} status flags clear")
            } else {
                format!("t={t:.3} s drive {actuator} status: {}", names.join(", "))
            }
        }
        super::engine::Event::Request { t, request } => format!("t={t:.3} s request {request:?}"),
    };
    match e {
        super::engine::Event::Stop { cause, .. } if !cause.is_normal() => tracing::warn!("{line}"),
        _ => tracing::info!("{line}"),
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(state: State, cause: Option<Cause>) -> Outcome {
        Outcome {
            state,
            cause,
            visited: 0,
        }
    }

    #[test]
    fn only_a_run_finalized_at_its_end_with_its_record_whole_exits_0() {
        let f = State::Finalized;
        let cases = [
            (
                outcome(f, Some(Cause::ProfileEnd)),
                true,
                Ending::Completed,
                0,
            ),
            (
                outcome(f, Some(Cause::ProfileEnd)),
                false,
                Ending::Unrecorded,
                6,
            ),
            (
                outcome(f, Some(Cause::OperatorAbort)),
                true,
                Ending::Stopped,
                3,
            ),
            (outcome(f, Some(Cause::Signal)), true, Ending::Stopped, 3),
            (
                outcome(State::Fault, Some(Cause::EstopOpen)),
                true,
                Ending::Faulted,
                4,
            ),
            (
                outcome(State::Fault, Some(Cause::EmergencyRequest)),
                true,
                Ending::Faulted,
                4,
            ),
            (
                outcome(f, Some(Cause::PowerUnitFault)),
                true,
                Ending::Faulted,
                4,
            ),
            (outcome(State::Running, None), true, Ending::Unfinished, 5),
            (
                outcome(State::Stopping, Some(Cause::OperatorAbort)),
                true,
                Ending::Unfinished,
                5,
            ),
        ];
        for (o, rec, e, code) in cases {
            assert_eq!(Ending::of(&o, rec), e, "{o:?} recorded={rec}");
            assert_eq!(e.exit_code(), code);
        }
    }
}
