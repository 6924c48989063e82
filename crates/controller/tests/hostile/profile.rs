//! Malformed motion profiles: the fades and the first channel's frequency and amplitude
//! tried with the hostile value list, unknown keys and DOFs, structural damage; through
//! `shaketable check --profile` (its pre-check included).

use crate::case::{Case, Expect};
use crate::gen::{case, first, set, structural, Range};

/// The default sine dwell: 10 s, whole periods of every channel, so it starts and ends at
/// home and any fade (0 included) is accepted (docs/profiles.md, "Start and end").
fn base() -> String {
    include_str!("../../../../configs/profiles/sine6.toml")
        .replace("fade_in = 1.0", "fade_in = 0.5")
        .replace("fade_out = 1.0", "fade_out = 0.5")
}
const FILE: &str = "profile.toml";
const ARGS: [&str; 3] = ["check", "--profile", "{dir}/profile.toml"];

pub fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    let base = base();
    let base = base.as_str();
    let file = |t: String| vec![(FILE.to_string(), t)];
    for key in ["fade_in", "fade_out"] {
        let range = Range::closed(0.0, 1.0);
        for v in range.values() {
            // A zero fade steps the set-point from home: refused unless the profile starts
            // at home (sine6 starts at its offsets' zero, so 0 is fine here).
            out.push(case(
                "profile",
                &format!("{key}={v}"),
                &ARGS,
                file(set(base, "", key, &v)),
                range.expect(FILE, &[key], &v),
            ));
        }
    }
    for (line, key) in [
        ("frequency = 1.0", "frequency"),
        ("displacement = 0.020", "displacement"),
    ] {
        for v in ["nan", "inf", "-inf", "1e308", "\"text\""] {
            let shown = match v {
                "nan" => "NaN".to_string(),
                "inf" => "inf".to_string(),
                "-inf" => "-inf".to_string(),
                "1e308" => format!("{}", 1e308),
                _ => v.to_string(),
            };
            out.push(case(
                "profile",
                &format!("channel[0].{key}={v}"),
                &ARGS,
                file(first(base, line, &format!("{key} = {v}"))),
                Expect::Refused(vec![FILE.into(), key.into(), shown]),
            ));
        }
    }
    out.push(case(
        "profile",
        "unknown dof",
        &ARGS,
        file(first(base, "dof = \"x\"", "dof = \"w\"")),
        Expect::Refused(vec![FILE.into(), "dof".into(), "w".into()]),
    ));
    out.push(case(
        "profile",
        "unknown key",
        &ARGS,
        file(set(base, "", "bogus_key", "1")),
        Expect::Refused(vec![FILE.into(), "bogus_key".into()]),
    ));
    out.extend(structural("profile", FILE, base, &ARGS, false));
    out
}
