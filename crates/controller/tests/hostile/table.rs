//! Malformed table files: the actuator limits, the top-level and platform values and every
//! field of `[hydraulics]` and `[hydraulics.straight]` tried with the hostile value list,
//! the hydraulics section or a class missing, unknown keys, structural damage. Each through
//! `shaketable check --table`, which validates the whole file, hydraulics included.

use crate::case::{Case, Expect};
use crate::gen::{case, drop_section, first, set, structural, Range};

const BASE: &str = include_str!("../../../../configs/reference-table.toml");
const FILE: &str = "table.toml";
const ARGS: [&str; 3] = ["check", "--table", "{dir}/table.toml"];

const LIMITS: &str = "limits = { velocity = 1.2, acceleration = 15.0, force = 120000.0 }";

const TOP: &[(&str, &str, Range)] = &[
    ("", "clearance", Range::closed(0.0, 0.2)),
    (
        "singularity",
        "condition_threshold",
        Range::closed(1.0, 1e6),
    ),
    (
        "singularity",
        "characteristic_length",
        Range::left_open(0.0, 10.0),
    ),
    ("platform", "mass", Range::left_open(0.0, 1e5)),
];

const LIMIT_FIELDS: &[(&str, Range)] = &[
    ("velocity", Range::left_open(0.0, 5.0)),
    ("acceleration", Range::left_open(0.0, 500.0)),
    ("force", Range::left_open(0.0, 1e7)),
];

const HYDRAULICS: &[(&str, Range)] = &[
    ("supply_pressure", Range::closed(12.5e6, 25e6)),
    ("tank_pressure", Range::closed(3e5, 2e6)),
    ("bulk_modulus", Range::closed(1e8, 2e9)),
    ("laminar_transition", Range::closed(5e4, 1e6)),
    ("min_pressure", Range::closed(0.0, 3e5)),
    ("relief_pressure", Range::closed(21e6, 42e6)),
    ("max_substep", Range::closed(1e-7, 1e-4)),
];

const CLASS: &[(&str, Range)] = &[
    ("bore_diameter", Range::closed(0.06, 0.2)),
    ("rod_diameter", Range::closed(0.01, 0.07)),
    ("dead_volume", Range::left_open(1e-5, 0.01)),
    ("rated_flow", Range::left_open(1e-6, 3e-3)),
    ("rated_pressure_drop", Range::left_open(1e4, 21e6)),
    ("spool_frequency", Range::left_open(1.0, 1000.0)),
    ("spool_damping", Range::left_open(0.05, 5.0)),
    ("internal_leakage", Range::closed(0.0, 1e-10)),
    ("external_leakage", Range::closed(0.0, 1e-10)),
    ("coulomb_friction", Range::closed(0.0, 1e5)),
    ("friction_velocity", Range::left_open(1e-6, 1.0)),
    ("viscous_friction", Range::closed(0.0, 1e5)),
    ("stop_stiffness", Range::closed(0.0, 1e8)),
    ("stop_damping", Range::closed(0.0, 1e6)),
];

pub fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    let file = |t: String| vec![(FILE.to_string(), t)];
    for (section, key, range) in TOP {
        let dotted = if section.is_empty() {
            key.to_string()
        } else {
            format!("{section}.{key}")
        };
        for v in range.values() {
            out.push(case(
                "table",
                &format!("{dotted}={v}"),
                &ARGS,
                file(set(BASE, section, key, &v)),
                range.expect(FILE, &[&dotted], &v),
            ));
        }
    }
    for (key, range) in LIMIT_FIELDS {
        for v in range.values() {
            let line = LIMITS.replacen(
                &format!(
                    "{key} = {}",
                    match *key {
                        "velocity" => "1.2",
                        "acceleration" => "15.0",
                        _ => "120000.0",
                    }
                ),
                &format!("{key} = {v}"),
                1,
            );
            out.push(case(
                "table",
                &format!("straight[0].limits.{key}={v}"),
                &ARGS,
                file(first(BASE, LIMITS, &line)),
                range.expect(FILE, &["limits", key], &v),
            ));
        }
    }
    for (section, fields) in [("hydraulics", HYDRAULICS), ("hydraulics.straight", CLASS)] {
        for (key, range) in fields {
            let dotted = format!("{section}.{key}");
            for v in range.values() {
                out.push(case(
                    "table",
                    &format!("{dotted}={v}"),
                    &ARGS,
                    file(set(BASE, section, key, &v)),
                    range.expect(FILE, &[&dotted], &v),
                ));
            }
        }
    }
    for v in ["\"yes\"", "1", "nan"] {
        out.push(case(
            "table",
            &format!("hydraulics.straight.double_rod={v}"),
            &ARGS,
            file(set(BASE, "hydraulics.straight", "double_rod", v)),
            Expect::Refused(vec![FILE.into(), "double_rod".into(), v.into()]),
        ));
    }
    // A missing [hydraulics] is refused: the pre-check's valve-flow limit and the
    // simulated plant would otherwise silently use another table's values.
    out.push(case(
        "table",
        "missing [hydraulics]",
        &ARGS,
        file(drop_section(BASE, "hydraulics")),
        Expect::Refused(vec![FILE.into(), "hydraulics".into()]),
    ));
    for class in ["straight", "bell_crank"] {
        out.push(case(
            "table",
            &format!("missing [hydraulics.{class}]"),
            &ARGS,
            file(drop_section(BASE, &format!("hydraulics.{class}"))),
            Expect::Refused(vec![FILE.into(), "hydraulics".into(), class.into()]),
        ));
    }
    out.push(case(
        "table",
        "missing hydraulics.supply_pressure",
        &ARGS,
        file(BASE.replace("supply_pressure = 21.0e6\n", "")),
        Expect::Refused(vec![
            FILE.into(),
            "hydraulics".into(),
            "supply_pressure".into(),
        ]),
    ));
    for section in [
        "hydraulics",
        "hydraulics.straight",
        "hydraulics.bell_crank",
        "singularity",
        "platform",
    ] {
        out.push(case(
            "table",
            &format!("unknown key in [{section}]"),
            &ARGS,
            file(set(BASE, section, "bogus_key", "1")),
            Expect::Refused(vec![FILE.into(), "bogus_key".into()]),
        ));
    }
    for section in ["singularity", "platform"] {
        out.push(case(
            "table",
            &format!("missing [{section}]"),
            &ARGS,
            file(drop_section(BASE, section)),
            Expect::Refused(vec![FILE.into(), format!("`{section}`")]),
        ));
    }
    out.extend(structural("table", FILE, BASE, &ARGS, true));
    // The commands that take a table validate it the same way (one validator).
    for cmd in [["geometry", "--table"], ["workspace", "--table"]] {
        let mut args = cmd.to_vec();
        args.push("{dir}/table.toml");
        out.push(case(
            "table",
            &format!("{} with supply_pressure=nan", cmd[0]),
            &args,
            file(set(BASE, "hydraulics", "supply_pressure", "nan")),
            Expect::Refused(vec![
                FILE.into(),
                "hydraulics.supply_pressure".into(),
                "NaN".into(),
            ]),
        ));
    }
    out
}
