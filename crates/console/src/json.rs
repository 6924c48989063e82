//! The page's JSON (crates/console/SCHEMA.md): a tap [`Frame`] as a `frame` object, and the
//! names of the codes it carries.

use serde_json::{json, Value};
use shaketable_canbus::profile::{DriveState, IoOutputs};
use shaketable_motion::safety::Cause;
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

/// `frame` as the page's JSON; `rate_hz` turns stale cycles into seconds.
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
            json!({
                "name": NODE_NAMES.get(i).copied().unwrap_or("?"),
                "nmt": Value::Null,
                "fresh": f.fresh & (1 << i) != 0,
                "stale_cycles": f.stale.get(i).copied().unwrap_or(0),
                "heartbeat_age": f64::from(f.stale.get(i).copied().unwrap_or(0)) / rate_hz,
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
        assert!((v["nodes"][2]["heartbeat_age"].as_f64().unwrap() - 0.005).abs() < 1e-15);
        assert_eq!(v["tap_dropped"], 3);
        assert_eq!(
            cause_name(Cause::OperatorAbort.code()),
            Some("operator_abort")
        );
    }
}
