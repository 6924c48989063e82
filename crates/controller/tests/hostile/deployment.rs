//! Malformed deployments: every field of `[loop] [lifecycle] [safety] [telemetry] [can]
//! [calibration] [controller]` tried with the hostile value list against its documented
//! range, missing and unknown sections, the sensor/I/O node left out, and structural damage.
//! Each through `shaketable check --deployment`; the values that would keep a phase going
//! for ever also through `simulate`, which must refuse them before it starts.

use crate::case::{Case, Expect};
use crate::gen::{case, drop_section, first, set, structural, Range};

const BASE: &str = include_str!("../../../../configs/deployment.toml");
const FILE: &str = "deployment.toml";
const ARGS: [&str; 3] = ["check", "--deployment", "{dir}/deployment.toml"];

/// Fields set by key in their section, with the range docs/runtime.md and docs/safety.md
/// state for the default 1 kHz loop and the reference table.
const FIELDS: &[(&str, &str, Range)] = &[
    ("loop", "rate_hz", Range::closed(100.0, 1000.0)),
    ("loop", "feedback_fraction", Range::open(0.0, 1.0)),
    ("loop", "fifo_priority", Range::I(1, 99)),
    ("lifecycle", "low_pressure_s", Range::left_open(0.0, 30.0)),
    (
        "lifecycle",
        "high_pressure_timeout_s",
        Range::left_open(0.0, 30.0),
    ),
    ("lifecycle", "ramp_velocity", Range::closed(0.001, 0.5)),
    ("lifecycle", "ramp_acceleration", Range::closed(0.01, 10.0)),
    ("lifecycle", "home_tolerance", Range::closed(1e-6, 0.01)),
    (
        "lifecycle",
        "drive_state_timeout_s",
        Range::left_open(0.0, 10.0),
    ),
    ("lifecycle", "pause_ramp_s", Range::left_open(0.0, 10.0)),
    ("lifecycle", "depressurise_s", Range::left_open(0.0, 60.0)),
    ("safety", "stroke_margin", Range::right_open(0.001, 0.25)),
    ("safety", "velocity_fraction", Range::closed(0.01, 1.0)),
    ("safety", "acceleration_fraction", Range::closed(0.01, 1.0)),
    ("safety", "force_fraction", Range::closed(0.01, 1.0)),
    ("safety", "spool_limit", Range::closed(0.01, 1.0)),
    ("safety", "stale_cycles", Range::I(1, 250)),
    ("safety", "platform_mismatch_m", Range::closed(1e-4, 0.05)),
    ("safety", "platform_mismatch_rad", Range::closed(1e-4, 0.05)),
    ("safety", "tracking_error_m", Range::closed(1e-4, 0.05)),
    ("safety", "tracking_error_cycles", Range::I(1, 250)),
    ("telemetry", "queue_capacity", Range::I(64, 131_072)),
    ("can", "heartbeat_period_ms", Range::I(10, 249)),
    ("can", "heartbeat_timeout_ms", Range::I(101, 1000)),
];

/// Fields of the first `[[calibration.actuator]]` (S1), replaced by their text.
const CALIBRATION: &[(&str, &str, Range)] = &[
    ("span = 1.0", "span", Range::open(0.5, 2.0)),
    (
        "pressure_a_offset = 0.0",
        "pressure_a_offset",
        Range::closed(-5e6, 5e6),
    ),
    (
        "pressure_b_offset = 0.0",
        "pressure_b_offset",
        Range::closed(-5e6, 5e6),
    ),
];

/// `[controller]` fields, added as a section of their own.
const CONTROLLER: &[(&str, &str, Range)] = &[
    ("controller.computed_torque", "kp", Range::closed(0.0, 1e7)),
    (
        "controller.three_variable",
        "dp_corner_hz",
        Range::left_open(0.0, 1e3),
    ),
    ("controller.payload", "mass", Range::closed(0.0, 5000.0)),
];

/// A valid heartbeat period may be too short for a bus of the shipped deployment (the
/// heartbeats add to the sensor node's three TPDOs on can1): then the bus-load check refuses
/// it, naming the bus, the load and the most the bus fits.
fn bus_load(key: &str, e: Expect) -> Expect {
    match e {
        Expect::Accepted if key == "heartbeat_period_ms" => Expect::AcceptedOrBeyondHardware(vec![
            FILE.into(),
            "worst-case load".into(),
            "exceeds the limit 80 %".into(),
            "this bus fits at most".into(),
        ]),
        other => other,
    }
}

pub fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    let file = |t: String| vec![(FILE.to_string(), t)];
    for (section, key, range) in FIELDS {
        let dotted = format!("{section}.{key}");
        for v in range.values() {
            let text = set(BASE, section, key, &v);
            out.push(case(
                "deployment",
                &format!("{dotted}={v}"),
                &ARGS,
                file(text),
                bus_load(key, range.expect(FILE, &[&dotted], &v)),
            ));
        }
    }
    for (line, key, range) in CALIBRATION {
        for v in range.values() {
            let text = first(BASE, line, &format!("{key} = {v}"));
            out.push(case(
                "deployment",
                &format!("calibration.actuator[0].{key}={v}"),
                &ARGS,
                file(text),
                range.expect(FILE, &["calibration.actuator", key], &v),
            ));
        }
    }
    for v in ["nan", "inf", "1e308", "-1e308", "5.0", "\"S1\""] {
        let text = first(BASE, "zero = 2.0", &format!("zero = {v}"));
        let shown = match v {
            "nan" => "NaN".to_string(),
            "\"S1\"" => v.to_string(),
            _ => format!("{}", v.parse::<f64>().unwrap_or(0.0)),
        };
        out.push(case(
            "deployment",
            &format!("calibration.actuator[0].zero={v}"),
            &ARGS,
            file(text),
            Expect::Refused(vec![FILE.into(), "zero".into(), shown]),
        ));
    }
    // `[console]` (absent from the shipped file: off) is added as a section of its own with
    // a listen line to be on: the ranges of update_hz and max_viewers; listen itself only as
    // a socket address IP:PORT (below).
    let console = [
        ("console", "update_hz", Range::closed(20.0, 100.0)),
        ("console", "max_viewers", Range::I(1, 64)),
    ];
    for &(section, key, range) in CONTROLLER.iter().chain(console.iter()) {
        let dotted = format!("{section}.{key}");
        let on = if section == "console" {
            "listen = \"127.0.0.1:0\"\n"
        } else {
            ""
        };
        for v in range.values() {
            let text = format!("{BASE}\n[{section}]\n{on}{key} = {v}\n");
            out.push(case(
                "deployment",
                &format!("{dotted}={v}"),
                &ARGS,
                file(text),
                range.expect(FILE, &[&dotted], &v),
            ));
        }
    }
    for (v, ok) in [
        ("127.0.0.1:8080", true),
        ("[::1]:0", true),
        ("0.0.0.0:8080", true),
        ("", true),
        ("localhost:8080", false),
        ("127.0.0.1", false),
        ("127.0.0.1:99999", false),
        ("http://127.0.0.1:8080/", false),
        ("999.0.0.1:80", false),
    ] {
        let text = format!("{BASE}\n[console]\nlisten = \"{v}\"\n");
        out.push(case(
            "deployment",
            &format!("console.listen={v}"),
            &ARGS,
            file(text),
            if ok {
                Expect::Accepted
            } else {
                Expect::Refused(vec![
                    FILE.into(),
                    "console.listen".into(),
                    v.into(),
                    "IP:PORT".into(),
                ])
            },
        ));
    }
    for (text, what) in [
        (format!("{BASE}\n[console]\nlisten = 8080\n"), "listen"),
        (format!("{BASE}\n[console]\ntoken_file = 1\n"), "token_file"),
        (format!("{BASE}\n[console]\nbogus_key = 1\n"), "bogus_key"),
    ] {
        out.push(case(
            "deployment",
            &format!("console {what} of the wrong kind"),
            &ARGS,
            file(text),
            Expect::Refused(vec![FILE.into(), what.into()]),
        ));
    }
    // Sections: the required ones missing are refused naming them; the others take the
    // documented defaults.
    for (section, required) in [
        ("loop", true),
        ("calibration", true),
        ("can", true),
        ("lifecycle", false),
        ("safety", false),
        ("telemetry", false),
        ("operator", false),
    ] {
        let text = drop_section(BASE, section);
        let expect = if required {
            Expect::Refused(vec![FILE.into(), format!("`{section}`")])
        } else {
            Expect::Accepted
        };
        out.push(case(
            "deployment",
            &format!("missing [{section}]"),
            &ARGS,
            file(text),
            expect,
        ));
        if section != "calibration" && section != "can" {
            let text = if BASE.contains(&format!("[{section}]\n")) {
                set(BASE, section, "bogus_key", "1")
            } else {
                format!("{BASE}\n[{section}]\nbogus_key = 1\n")
            };
            out.push(case(
                "deployment",
                &format!("unknown key in [{section}]"),
                &ARGS,
                file(text),
                Expect::Refused(vec![FILE.into(), "bogus_key".into()]),
            ));
        }
    }
    // The sensor/I/O node carries the E-stop chain, the power unit and the platform sensor
    // the watchdogs read: a deployment without it is refused.
    let no_io = first(
        BASE,
        "[[can.node]]\nname = \"IO\"\nkind = \"sensor_io\"\nnode_id = 16\nbus = \"can1\"\n",
        "",
    )
    .replace("specimen_channels = 4\n", "")
    .replace("array_channels = 12\n", "");
    out.push(case(
        "deployment",
        "no sensor/I/O node",
        &ARGS,
        file(no_io),
        Expect::Refused(vec![FILE.into(), "can.node".into(), "sensor/I/O".into()]),
    ));
    out.push(case(
        "deployment",
        "no calibration entries",
        &ARGS,
        file(drop_section(BASE, "calibration.actuator")),
        Expect::Refused(vec![FILE.into(), "actuator".into()]),
    ));
    out.extend(structural("deployment", FILE, BASE, &ARGS, true));
    // Values that kept a phase going for ever (homing, pressurising, depressurised) or
    // switched a watchdog off: `simulate` refuses them before anything moves.
    for (section, key, v, shown) in [
        ("lifecycle", "ramp_acceleration", "1e-300", "0.0000"),
        ("lifecycle", "ramp_velocity", "1e-300", "0.0000"),
        ("lifecycle", "low_pressure_s", "1e308", "1000000"),
        ("lifecycle", "depressurise_s", "1e308", "1000000"),
        ("safety", "stale_cycles", "4294967295", "4294967295"),
        ("safety", "tracking_error_m", "1e308", "1000000"),
        ("can", "heartbeat_timeout_ms", "65535", "65535"),
    ] {
        let text = set(BASE, section, key, v);
        out.push(case(
            "simulate",
            &format!("{section}.{key}={v}"),
            &["simulate", "--config", "{dir}/deployment.toml"],
            file(text),
            Expect::Refused(vec![FILE.into(), format!("{section}.{key}"), shown.into()]),
        ));
    }
    out
}
