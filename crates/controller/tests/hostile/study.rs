//! Malformed design study files: the required box, the envelope, the search and the
//! robustness counts tried with the hostile value lists, bad parameter entries (bounds
//! outside the knob's range, reversed, unknown or repeated knobs), unknown columns and
//! operators, a missing base table, unknown keys, structural damage. Each through
//! `shaketable check --study`, the one validator every command that reads a study calls.

use crate::case::{Case, Expect};
use crate::gen::{case, drop_section, first, set, structural, Range};

const FILE: &str = "study.toml";
const ARGS: [&str; 3] = ["check", "--study", "{dir}/study.toml"];
const PROFILE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../configs/profiles/sine6.toml"
);

/// configs/studies/ci.toml with its profile named by an absolute path (the case runs in a
/// temporary directory).
fn base() -> String {
    include_str!("../../../../configs/studies/ci.toml")
        .replace("\"../profiles/sine6.toml\"", &format!("\"{PROFILE}\""))
}

const SCALARS: &[(&str, &str, Range)] = &[
    ("required", "max_scale", Range::closed(1.0, 4.0)),
    ("required", "scale_tolerance", Range::closed(1e-6, 0.1)),
    ("required", "interior", Range::I(0, 4096)),
    ("envelope", "payload_mass", Range::closed(0.0, 1e5)),
    ("search", "population", Range::I(2, 10_000)),
    ("search", "generations", Range::I(1, 100_000)),
    ("robustness", "samples", Range::I(1, 100_000)),
];

pub fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    let base = base();
    let base = base.as_str();
    let file = |t: String| vec![(FILE.to_string(), t)];
    let refused = |texts: &[&str]| {
        let mut t = vec![FILE.to_string()];
        t.extend(texts.iter().map(|s| s.to_string()));
        Expect::Refused(t)
    };
    for (section, key, range) in SCALARS {
        let dotted = format!("{section}.{key}");
        let mut values = range.values();
        // A range's own end may be in the shared list already (0 for a count from 0).
        let mut seen = std::collections::HashSet::new();
        values.retain(|v| seen.insert(v.clone()));
        for v in values {
            out.push(case(
                "study",
                &format!("{dotted}={v}"),
                &ARGS,
                file(set(base, section, key, &v)),
                range.expect(FILE, &[&dotted], &v),
            ));
        }
    }
    let bounds = "bounds = [1.9, 2.3]";
    for (what, to, texts) in [
        (
            "below the knob's range",
            "bounds = [0.1, 2.3]",
            vec!["[0.1, 2.3]", "[0.5, 5] m"],
        ),
        (
            "reversed",
            "bounds = [2.3, 1.9]",
            vec!["[2.3, 1.9]", "lower < upper"],
        ),
        ("nan", "bounds = [nan, 2.3]", vec!["[NaN, 2.3]"]),
        ("one value", "bounds = [1.9]", vec!["bounds"]),
        ("text", "bounds = [\"a\", 2.3]", vec!["bounds"]),
    ] {
        let mut t = vec!["family.parameter"];
        t.extend(texts);
        out.push(case(
            "study",
            &format!("parameter bounds {what}"),
            &ARGS,
            file(first(base, bounds, to)),
            refused(&t),
        ));
    }
    out.push(case(
        "study",
        "unknown knob",
        &ARGS,
        file(first(
            base,
            "sets = \"crank.rod_arm\"",
            "sets = \"crank.rod_arms\"",
        )),
        refused(&[
            "family.parameter[2].sets",
            "crank.rod_arms",
            "crank.rod_arm,",
        ]),
    ));
    out.push(case(
        "study",
        "knob set twice",
        &ARGS,
        file(first(
            base,
            "sets = \"crank.rod_arm\"",
            "sets = \"crank.rod_length\"",
        )),
        refused(&[
            "family.parameter[2].sets",
            "already set by parameter \"rod_length\"",
        ]),
    ));
    out.push(case(
        "study",
        "parameter named twice",
        &ARGS,
        file(first(base, "name = \"rod_arm\"", "name = \"rod_length\"")),
        refused(&["family.parameter[2].name", "twice"]),
    ));
    out.push(case(
        "study",
        "parameter named as a column",
        &ARGS,
        file(first(base, "name = \"rod_arm\"", "name = \"footprint\"")),
        refused(&["family.parameter[2].name", "footprint"]),
    ));
    out.push(case(
        "study",
        "unknown objective",
        &ARGS,
        file(first(
            base,
            "\"worst_lambda\", \"peak_force\"]",
            "\"worst_lamda\"]",
        )),
        refused(&["objectives.minimise", "worst_lamda", "must be one of"]),
    ));
    out.push(case(
        "study",
        "unknown constraint column",
        &ARGS,
        file(first(
            base,
            "column = \"reach_x_max\"",
            "column = \"reach_w_max\"",
        )),
        refused(&["constraint[0].column", "reach_w_max"]),
    ));
    out.push(case(
        "study",
        "constraint operator",
        &ARGS,
        file(first(base, "op = \">=\"", "op = \">\"")),
        refused(&["constraint[0].op", "\">\"", "\"<=\" or \">=\""]),
    ));
    out.push(case(
        "study",
        "constraint value nan",
        &ARGS,
        file(first(base, "value = 0.25", "value = nan")),
        refused(&["constraint[0].value", "NaN"]),
    ));
    out.push(case(
        "study",
        "unknown algorithm",
        &ARGS,
        file(set(base, "search", "algorithm", "\"ga\"")),
        refused(&["search.algorithm", "\"ga\"", "nsga2"]),
    ));
    out.push(case(
        "study",
        "missing base table",
        &ARGS,
        file(set(base, "family", "base", "\"missing.toml\"")),
        refused(&["family.base", "missing.toml", "cannot read"]),
    ));
    out.push(case(
        "study",
        "base table not a table",
        &ARGS,
        vec![
            (
                FILE.to_string(),
                set(base, "family", "base", "\"other.toml\""),
            ),
            ("other.toml".to_string(), "schema_version = 1\n".to_string()),
        ],
        refused(&["family.base", "not a valid table"]),
    ));
    out.push(case(
        "study",
        "missing profile",
        &ARGS,
        file(set(base, "robustness", "profile", "\"nowhere.toml\"")),
        refused(&["robustness.profile", "nowhere.toml"]),
    ));
    out.push(case(
        "study",
        "reversed bulk modulus",
        &ARGS,
        file(set(base, "robustness", "bulk_modulus", "[1.6e9, 0.8e9]")),
        refused(&["robustness.bulk_modulus", "low <= high"]),
    ));
    out.push(case(
        "study",
        "half width of zero",
        &ARGS,
        file(first(base, "half_widths = [0.25,", "half_widths = [0.0,")),
        refused(&["required.half_widths", "element 0 (x)", "(0, 1] m"]),
    ));
    out.push(case(
        "study",
        "negative peak acceleration",
        &ARGS,
        file(first(
            base,
            "peak_acceleration = [9.80665,",
            "peak_acceleration = [-9.80665,",
        )),
        refused(&[
            "envelope.peak_acceleration",
            "element 0 (x)",
            "[0, 200] m/s²",
        ]),
    ));
    out.push(case(
        "study",
        "indefinite payload inertia",
        &ARGS,
        file(first(base, "[[100.0, 0.0, 0.0]", "[[-100.0, 0.0, 0.0]")),
        refused(&["envelope.payload_inertia", "positive semi-definite"]),
    ));
    out.push(case(
        "study",
        "no parameters",
        &ARGS,
        file(drop_section(base, "family.parameter")),
        refused(&["family.parameter", "0 entries"]),
    ));
    out.push(case(
        "study",
        "no robustness section",
        &ARGS,
        file(drop_section(base, "robustness")),
        Expect::Accepted,
    ));
    for v in ["0", "2", "-1", "\"1\"", "1.0"] {
        out.push(case(
            "study",
            &format!("schema={v}"),
            &ARGS,
            file(set(base, "", "schema", v)),
            refused(&["schema", v]),
        ));
    }
    out.push(case(
        "study",
        "unknown key",
        &ARGS,
        file(set(base, "search", "bogus_key", "1")),
        refused(&["bogus_key"]),
    ));
    out.extend(structural("study", FILE, base, &ARGS, false));
    out
}
