//! Hostile command-line switches: unknown plant models and reports, fault switches with
//! non-finite or negative times and unknown faults, files that do not exist or are
//! directories. Each refusal names the switch (or the file) and the value.

use crate::case::{Case, Expect};
use crate::gen::case;

pub fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    let refused = |t: &[&str]| Expect::Refused(t.iter().map(|s| s.to_string()).collect());
    for v in ["bogus", "", "FULL"] {
        out.push(case(
            "cli",
            &format!("simulate --plant {v:?}"),
            &["simulate", "--plant", v],
            vec![],
            refused(&["--plant", v]),
        ));
    }
    for v in [
        "nan@heartbeat-loss:T2",
        "inf@heartbeat-loss:T2",
        "-1@heartbeat-loss:T2",
        "1e308@heartbeat-loss:T2",
        "5@heartbeat-loss:X9",
        "5@bogus",
        "5",
        "@",
        "5@",
        "x@heartbeat-loss:T2",
    ] {
        out.push(case(
            "cli",
            &format!("simulate --fault {v}"),
            &["simulate", format!("--fault={v}").as_str()],
            vec![],
            refused(&["--fault", v]),
        ));
    }
    out.push(case(
        "cli",
        "report bogus",
        &["report", "bogus"],
        vec![],
        refused(&["bogus"]),
    ));
    for (sw, sub) in [
        ("--table", "check"),
        ("--deployment", "check"),
        ("--profile", "check"),
        ("--test", "check"),
        ("--config", "simulate"),
    ] {
        out.push(case(
            "cli",
            &format!("{sub} {sw} missing file"),
            &[sub, sw, "{dir}/no-such-file.toml"],
            vec![],
            refused(&["no-such-file.toml"]),
        ));
        out.push(case(
            "cli",
            &format!("{sub} {sw} a directory"),
            &[sub, sw, "{dir}"],
            vec![],
            refused(&["shaketable: error"]),
        ));
    }
    out.push(case(
        "cli",
        "no subcommand",
        &[],
        vec![],
        refused(&["Usage"]),
    ));
    out.push(case(
        "cli",
        "unknown switch",
        &["check", "--bogus"],
        vec![],
        refused(&["--bogus"]),
    ));
    out
}
