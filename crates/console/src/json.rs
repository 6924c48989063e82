//! The page's JSON (crates/console/SCHEMA.md): a tap [`Frame`] as a `frame` object, and the
//! names of the codes it carries.

use serde_json::{json, Value};
use shaketable_canbus::profile::{DriveState, IoOutputs};
use shaketable_motion::safety::Cause;
use shaketable_runtime::hardware::Nmt;
use shaketable_runtime::lifecycle::State;
use shaketable_runtime::tap::{Frame, NODES, NO_DRIVE_STATE};

/// Node names in frame order.
pub const NODE_NAMES: [&str; NODES] = ["S1", "S2", "S3", "T1", "T2", "T3", "IO"];

/// The state's name (`"?"` for a code this build does not know).
pub fn state_name(code: u8) -> &'static str {
    State::from_code(code).map_or("?", State::name)
}

/// The cause's name, `None` for 0.
pub fn cause_name(code: u16) -> Option<&'static str> {
    if code == 0 {
        return None;
    }
    Some(
        Cause::NAMES
            .iter()
            .find(|(c, _)| *c == code)
            .map_or("?", |(_, n)| n),
    )
}

/// The power-unit stage the I/O node's outputs command.
pub fn hpu_stage(outputs: u8) -> &'static str {
    if outputs & IoOutputs::HIGH_PRESSURE_STAGE != 0 {
        "high"
    } else if outputs & IoOutputs::LOW_PRESSURE_STAGE != 0 {
        "low"
    } else {
        "off"
    }
}

/// `frame` as the page's JSON; `rate_hz` turns stale cycles into seconds (`feedback_age`).
pub fn frame(f: &Frame, seq: u64, rate_hz: f64, tap_dropped: u64) -> Value {
    let mut err = [0.0; 6];
    for ((e, r), m) in err.iter_mut().zip(&f.reference).zip(&f.measured) {
        *e = r - m;
    }
    let nodes: Vec<Value> = (0..NODES)
        .map(|i| {
            let drive = f
                .drive
                .get(i)
                .copied()
                .filter(|c| *c != NO_DRIVE_STATE)
                .and_then(|c| DriveState::from_code(u16::from(c)))
                .map(DriveState::name);
            let emcy = f.emcy.get(i).copied().filter(|c| *c != 0);
            let stale = f.stale.get(i).copied().unwrap_or(0);
            let nmt = Nmt::from_code(f.nmt.get(i).copied().unwrap_or(0));
            let heartbeat_age = f
                .heartbeat_age_ns
                .get(i)
                .copied()
                .flatten()
                .map(|ns| ns as f64 * 1e-9);
            json!({
                "name": NODE_NAMES.get(i).copied().unwrap_or("?"),
                "nmt": nmt.name(),
                "fresh": f.fresh & (1 << i) != 0,
                "stale_cycles": stale,
                "feedback_age": f64::from(stale) / rate_hz,
                "heartbeat_age": heartbeat_age,
                "drive": drive,
                "emcy": emcy.map(|c| format!("0x{c:04X}")),
            })
        })
        .collect();
    json!({
        "seq": seq,
        "cycle": f.cycle,
        "t": f.t,
        "state": state_name(f.state),
        "cause": cause_name(f.cause),
        "paused": f.paused,
        "profile_t": f.profile_t,
        "duration": f.duration,
        "ref": f.reference,
        "meas": f.measured,
        "err": err,
        "len": f.len,
        "ref_len": f.ref_len,
        "force": f.force,
        "pa": f.pa,
        "pb": f.pb,
        "spool": f.spool,
        "clips": f.clipped,
        "period": f.period,
        "jitter": f.jitter,
        "jitter_max": f.jitter_max,
        "overruns": f.overruns,
        "cycles": f.cycles,
        "nodes": nodes,
        "hpu": {
            "stage": hpu_stage(f.outputs),
            "dump_valve_closed": f.outputs & IoOutputs::DUMP_VALVE_CLOSED != 0,
            "outputs": f.outputs,
            "inputs": f.inputs,
        },
        "events_dropped": f.events_dropped,
        "tap_dropped": tap_dropped,
        "track": track(f),
    })
}

/// The final report's tracking figures so far, computed from the runtime's own accumulators
/// exactly as `runtime::report::final_report` does (`sqrt(Σ/n)`, n at least 1), so the page's
/// numbers are the report's: RMS and peak pose error, RMS reference (m, rad), RMS and peak
/// actuator length error (m).
pub fn track(f: &Frame) -> Value {
    let n = f.track_n.max(1) as f64;
    let rms = |s: &[f64; 6]| s.map(|x| (x / n).sqrt());
    json!({
        "n": f.track_n,
        "rms": rms(&f.track_sum_sq_pose),
        "peak": f.track_peak_pose,
        "ref_rms": rms(&f.track_sum_sq_ref),
        "len_rms": rms(&f.track_sum_sq_len),
        "len_peak": f.track_peak_len,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_becomes_the_schema_s_object() {
        let mut f = Frame {
            state: State::Running as u8,
            reference: [0.01, 0.0, 1.2, 0.0, 0.0, 0.0],
            measured: [0.009, 0.0, 1.2, 0.0, 0.0, 0.0],
            outputs: IoOutputs::LOW_PRESSURE_STAGE | IoOutputs::HIGH_PRESSURE_STAGE,
            fresh: 0b100_0001,
            ..Frame::default()
        };
        f.drive[0] = DriveState::Active as u8;
        f.emcy[6] = 0x8110;
        f.stale[2] = 5;
        f.nmt = [Nmt::Operational.code(); NODES];
        f.nmt[3] = Nmt::Stopped.code();
        f.nmt[4] = Nmt::Unknown.code();
        f.nmt[5] = 0xEE;
        f.heartbeat_age_ns = [Some(40_000_000); NODES];
        f.heartbeat_age_ns[1] = Some(312_500_000);
        f.heartbeat_age_ns[6] = None;
        let v = frame(&f, 7, 1000.0, 3);
        assert_eq!(v["seq"], 7);
        assert_eq!(v["state"], "running");
        assert_eq!(v["cause"], Value::Null);
        assert!((v["err"][0].as_f64().unwrap() - 0.001).abs() < 1e-15);
        assert_eq!(v["hpu"]["stage"], "high");
        assert_eq!(v["nodes"][0]["drive"], "active");
        assert_eq!(v["nodes"][0]["fresh"], true);
        assert_eq!(v["nodes"][1]["drive"], Value::Null);
        assert_eq!(v["nodes"][6]["emcy"], "0x8110");
        assert_eq!(v["nodes"][6]["fresh"], true);
        // Feedback staleness and heartbeat age are two figures: 5 stale cycles at 1 kHz are
        // 5 ms of feedback age; the heartbeats' ages are the frame's, ns → s.
        assert_eq!(v["nodes"][2]["stale_cycles"], 5);
        assert!((v["nodes"][2]["feedback_age"].as_f64().unwrap() - 0.005).abs() < 1e-15);
        assert!((v["nodes"][2]["heartbeat_age"].as_f64().unwrap() - 0.04).abs() < 1e-15);
        assert!((v["nodes"][1]["heartbeat_age"].as_f64().unwrap() - 0.3125).abs() < 1e-15);
        assert_eq!(v["nodes"][1]["feedback_age"].as_f64(), Some(0.0));
        assert_eq!(v["nodes"][6]["heartbeat_age"], Value::Null);
        assert_eq!(v["nodes"][0]["nmt"], "operational");
        assert_eq!(v["nodes"][3]["nmt"], "stopped");
        assert_eq!(v["nodes"][4]["nmt"], "unknown");
        assert_eq!(
            v["nodes"][5]["nmt"], "unknown",
            "a code this build does not know"
        );
        // Every state's code goes through the frame and back to its own name.
        let names: Vec<&str> = Nmt::ALL.iter().map(|n| n.name()).collect();
        assert_eq!(
            names,
            [
                "unknown",
                "initialising",
                "pre_operational",
                "operational",
                "stopped"
            ]
        );
        for n in Nmt::ALL {
            assert_eq!(Nmt::from_code(n.code()), n);
        }
        assert_eq!(v["tap_dropped"], 3);
        assert_eq!(
            cause_name(Cause::OperatorAbort.code()),
            Some("operator_abort")
        );
    }

    #[test]
    fn track_is_the_final_report_s_rms_and_peak() {
        let f = Frame {
            track_n: 4,
            track_sum_sq_pose: [4.0 * 0.25e-6, 0.0, 0.0, 0.0, 0.0, 16.0],
            track_peak_pose: [0.0007, 0.0, 0.0, 0.0, 0.0, 3.0],
            track_sum_sq_len: [0.0, 4.0 * 9e-6, 0.0, 0.0, 0.0, 0.0],
            ..Frame::default()
        };
        let v = track(&f);
        assert_eq!(v["n"], 4);
        assert!((v["rms"][0].as_f64().unwrap() - 0.5e-3).abs() < 1e-18);
        assert!((v["rms"][5].as_f64().unwrap() - 2.0).abs() < 1e-15);
        assert!((v["len_rms"][1].as_f64().unwrap() - 3e-3).abs() < 1e-18);
        assert_eq!(v["peak"][0].as_f64(), Some(0.0007));
        // Before the running state: zeros, not NaN (n counts as 1, as in the report).
        assert_eq!(track(&Frame::default())["rms"][0].as_f64(), Some(0.0));
    }
}
