//! Malformed vibration test files: the level schedule's ramps, the random test's tolerance
//! and abort limits, the sine test's abort band, the identification and reference levels
//! (1e308 g²/Hz), each tried with the hostile value list through `shaketable check --test`.

use crate::case::Case;
use crate::gen::{case, first, set, structural, Range};

const RANDOM: &str = include_str!("../../../../configs/tests/random-6dof.toml");
const SINE: &str = include_str!("../../../../configs/tests/sine-6dof.toml");
const FILE: &str = "test.toml";
const ARGS: [&str; 3] = ["check", "--test", "{dir}/test.toml"];

const RANDOM_FIELDS: &[(&str, &str, Range)] = &[
    ("levels", "ramp_s", Range::left_open(0.0, 60.0)),
    ("levels", "abort_ramp_s", Range::left_open(0.0, 10.0)),
    ("random.tolerance", "warning_db", Range::open(0.0, 6.0)),
    ("random.tolerance", "abort_db", Range::left_open(3.0, 12.0)),
    (
        "random.tolerance",
        "rms_abort_db",
        Range::left_open(0.0, 6.0),
    ),
    (
        "random.tolerance",
        "abort_lines_fraction",
        Range::right_open(0.0, 1.0),
    ),
    (
        "identification",
        "translation_psd_g2",
        Range::left_open(0.0, 1.0),
    ),
    (
        "identification",
        "rotation_psd",
        Range::left_open(0.0, 100.0),
    ),
];

const SINE_FIELDS: &[(&str, &str, Range)] = &[
    ("sine", "warning_db", Range::open(0.0, 3.0)),
    ("sine", "abort_db", Range::left_open(1.0, 12.0)),
    ("sine", "abort_after_s", Range::closed(0.0, 10.0)),
    ("sine", "compression", Range::left_open(0.0, 1.0)),
];

pub fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    let file = |t: String| vec![(FILE.to_string(), t)];
    for (base, kind, fields) in [
        (RANDOM, "random", RANDOM_FIELDS),
        (SINE, "sine", SINE_FIELDS),
    ] {
        for (section, key, range) in fields {
            let dotted = format!("{section}.{key}");
            for v in range.values() {
                out.push(case(
                    "test",
                    &format!("{kind}: {dotted}={v}"),
                    &ARGS,
                    file(set(base, section, key, &v)),
                    range.expect(FILE, &[&dotted], &v),
                ));
            }
        }
    }
    // Reference levels: the first DOF's PSD (g²/Hz) and the first sine amplitude (g). A
    // valid level may be beyond the table: the drive pre-check then refuses it at the level
    // step with the largest level that passes.
    let beyond_table = |e: crate::case::Expect| match e {
        crate::case::Expect::Accepted => crate::case::Expect::AcceptedOrBeyondHardware(vec![
            FILE.into(),
            "levels.steps[".into(),
            "% over the limit".into(),
            "largest permissible level: ".into(),
        ]),
        other => other,
    };
    let psd = Range::left_open(0.0, 1.0);
    for v in psd.values() {
        let t = first(
            RANDOM,
            "psd = [[3.0, 0.002], [40.0, 0.002]]",
            &format!("psd = [[3.0, {v}], [40.0, {v}]]"),
        );
        out.push(case(
            "test",
            &format!("random: random.reference[0].psd={v}"),
            &ARGS,
            file(t),
            beyond_table(psd.expect(FILE, &["random.reference", "psd"], &v)),
        ));
    }
    let amp = Range::left_open(0.0, 5.0);
    for v in amp.values() {
        let t = first(SINE, "amplitude_g = 0.2", &format!("amplitude_g = {v}"));
        out.push(case(
            "test",
            &format!("sine: sine.reference[0].amplitude_g={v}"),
            &ARGS,
            file(t),
            beyond_table(amp.expect(FILE, &["sine.reference", "amplitude_g"], &v)),
        ));
    }
    for (base, kind) in [(RANDOM, "random"), (SINE, "sine")] {
        out.push(case(
            "test",
            &format!("{kind}: unknown key in [levels]"),
            &ARGS,
            file(set(base, "levels", "bogus_key", "1")),
            crate::case::Expect::Refused(vec![FILE.into(), "bogus_key".into()]),
        ));
        out.extend(structural(&format!("test {kind}"), FILE, base, &ARGS, true));
    }
    out
}
