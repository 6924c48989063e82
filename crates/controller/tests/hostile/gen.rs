//! Building blocks of the generators: edits of a TOML text (set a key in a section, drop a
//! section, replace the first occurrence of a line) and the expectation of a value against a
//! field's accepted range, so that every case comes from a per-field value list.

use crate::case::{Case, Expect};

/// The values every numeric field is tried with.
pub const FLOATS: [&str; 10] = [
    "nan", "inf", "-inf", "1e308", "-1e308", "0", "-1", "1e-300", "\"text\"", "true",
];
/// The values every integer field is tried with.
pub const INTS: [&str; 9] = [
    "0",
    "-1",
    "65535",
    "4294967295",
    "4294967296",
    "4611686018427387904",
    "1.5",
    "\"5\"",
    "nan",
];

/// The accepted range of a field.
#[derive(Clone, Copy)]
pub enum Range {
    /// A float in `lo…hi`, each end included when its flag says so.
    F(f64, bool, f64, bool),
    /// An integer in `lo..=hi`.
    I(i128, i128),
}

impl Range {
    /// Closed float range.
    pub const fn closed(lo: f64, hi: f64) -> Range {
        Range::F(lo, true, hi, true)
    }
    /// (lo, hi].
    pub const fn left_open(lo: f64, hi: f64) -> Range {
        Range::F(lo, false, hi, true)
    }
    /// (lo, hi).
    pub const fn open(lo: f64, hi: f64) -> Range {
        Range::F(lo, false, hi, false)
    }
    /// [lo, hi).
    pub const fn right_open(lo: f64, hi: f64) -> Range {
        Range::F(lo, true, hi, false)
    }

    /// The values tried on a field with this range: the hostile list and the range's own
    /// accepted extremes (the largest value accepted must be accepted).
    pub fn values(self) -> Vec<String> {
        match self {
            Range::F(lo, li, hi, hi_in) => {
                let mut v: Vec<String> = FLOATS.iter().map(|s| s.to_string()).collect();
                if hi_in {
                    v.push(toml_float(hi));
                }
                if li {
                    v.push(toml_float(lo));
                }
                v
            }
            Range::I(lo, hi) => {
                let mut v: Vec<String> = INTS.iter().map(|s| s.to_string()).collect();
                v.push(hi.to_string());
                v.push(lo.to_string());
                v.push((hi + 1).to_string());
                v
            }
        }
    }

    /// What `raw` should get: accepted inside the range, else a refusal that names `file`,
    /// `field` and the value.
    pub fn expect(self, file: &str, field: &[&str], raw: &str) -> Expect {
        let refused = |shown: String| {
            let mut t: Vec<String> = vec![file.to_string()];
            t.extend(field.iter().map(|s| s.to_string()));
            t.push(shown);
            Expect::Refused(t)
        };
        match self {
            Range::F(lo, li, hi, hi_in) => match parse_float(raw) {
                Some(v) => {
                    let above = if li { v >= lo } else { v > lo };
                    let below = if hi_in { v <= hi } else { v < hi };
                    if above && below {
                        Expect::Accepted
                    } else {
                        refused(format!("{v}"))
                    }
                }
                None => refused(raw.to_string()),
            },
            Range::I(lo, hi) => match raw.parse::<i128>() {
                Ok(v) if v >= lo && v <= hi => Expect::Accepted,
                _ => refused(raw.to_string()),
            },
        }
    }
}

/// A float as TOML writes it.
pub fn toml_float(v: f64) -> String {
    format!("{v:e}")
}

/// A TOML float or integer literal as f64 (TOML's nan and inf included).
fn parse_float(raw: &str) -> Option<f64> {
    match raw {
        "nan" | "+nan" | "-nan" => Some(f64::NAN),
        "inf" | "+inf" => Some(f64::INFINITY),
        "-inf" => Some(f64::NEG_INFINITY),
        _ if raw.starts_with('"') || raw == "true" || raw == "false" => None,
        _ => raw.replace('_', "").parse().ok(),
    }
}

/// `text` with `key = value` in `[section]` ("" = the top level): the key's line replaced,
/// or added after the section's header when the section does not set it. Panics when the
/// section is not in the text (a generator defect).
pub fn set(text: &str, section: &str, key: &str, value: &str) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let header = format!("[{section}]");
    let start = if section.is_empty() {
        0
    } else {
        match lines.iter().position(|l| l.trim() == header) {
            Some(i) => i + 1,
            None => panic!("no section {header}"),
        }
    };
    let end = lines
        .iter()
        .skip(start)
        .position(|l| l.trim_start().starts_with('['))
        .map_or(lines.len(), |p| p + start);
    let mut out: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
    let found = (start..end).find(|&i| {
        let t = lines[i].trim_start();
        t.strip_prefix(key)
            .is_some_and(|r| r.trim_start().starts_with('='))
    });
    match found {
        Some(i) => out[i] = format!("{key} = {value}"),
        None => out.insert(start, format!("{key} = {value}")),
    }
    out.join("\n") + "\n"
}

/// `text` with the first occurrence of `from` replaced by `to`. Panics when absent.
pub fn first(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "{from:?} not in the base text");
    text.replacen(from, to, 1)
}

/// `text` without the tables named `section` (`[s]`, `[[s]]` and their sub-tables `[s.x]`).
pub fn drop_section(text: &str, section: &str) -> String {
    let mut out = String::new();
    let mut skipping = false;
    for l in text.lines() {
        let t = l.trim();
        if t.starts_with('[') {
            let name = t.trim_matches(|c| c == '[' || c == ']');
            skipping = name == section || name.starts_with(&format!("{section}."));
        }
        if !skipping {
            out.push_str(l);
            out.push('\n');
        }
    }
    out
}

/// One case: `args` run on `files`, named `kind/what`.
pub fn case(
    kind: &str,
    what: &str,
    args: &[&str],
    files: Vec<(String, String)>,
    expect: Expect,
) -> Case {
    Case {
        name: format!("{kind}/{what}"),
        args: args.iter().map(|s| s.to_string()).collect(),
        files,
        expect,
    }
}

/// The byte offset of the last `=` in `text` that assigns a key (not one inside a comment).
fn last_assignment(text: &str) -> Option<usize> {
    let mut line_start = 0;
    let mut found = None;
    for (i, c) in text.char_indices() {
        match c {
            '\n' => line_start = i + 1,
            '=' if !text[line_start..i].contains('#') => found = Some(i),
            _ => {}
        }
    }
    found
}

/// Structural damage to a file: empty, truncated at several points, binary garbage, not
/// UTF-8, a NUL byte, a wrong schema version and an unknown top-level key. Each refusal
/// must name the file.
pub fn structural(kind: &str, file: &str, base: &str, args: &[&str], schema: bool) -> Vec<Case> {
    let mut out = Vec::new();
    let f = |t: String| vec![(file.to_string(), t)];
    let named = || Expect::Refused(vec![file.to_string()]);
    out.push(case(kind, "empty file", args, f(String::new()), named()));
    // Each cut moves back to just after the last `=` before it, so a key is left without
    // its value: a cut that landed in a comment or between two whole entries would leave a
    // shorter file that may well be valid (the optional sections at a file's end), which is
    // not damage a reader can detect.
    for pct in [10, 33, 50, 66, 90] {
        let mut cut = base.len() * pct / 100;
        while !base.is_char_boundary(cut) {
            cut -= 1;
        }
        if let Some(eq) = last_assignment(&base[..cut]) {
            cut = eq + 1;
        }
        out.push(case(
            kind,
            &format!("truncated at {pct} %"),
            args,
            f(base[..cut].to_string()),
            named(),
        ));
    }
    // Cut right after the last `=`: a key without its value.
    if let Some(eq) = base.rfind('=') {
        out.push(case(
            kind,
            "truncated after the last =",
            args,
            f(base[..=eq].to_string()),
            named(),
        ));
    }
    let garbage: String = (0..512u32)
        .map(|i| char::from_u32((i.wrapping_mul(2654435761) >> 7) % 0x2FF + 1).unwrap_or('?'))
        .collect();
    out.push(case(kind, "binary garbage", args, f(garbage), named()));
    out.push(case(
        kind,
        "NUL bytes",
        args,
        f(format!("{base}\0\0\0")),
        named(),
    ));
    // Not UTF-8: written as Latin-1 bytes through a marker the runner decodes.
    out.push(case(
        kind,
        "not UTF-8",
        args,
        f(format!("\u{FFFF}LATIN1{base}\u{e9}")),
        named(),
    ));
    if !schema {
        return out;
    }
    out.push(case(
        kind,
        "duplicate key",
        args,
        f(format!("schema_version = 1\n{base}")),
        named(),
    ));
    out.push(case(
        kind,
        "unknown top-level key",
        args,
        f(format!("bogus_top_key = 1\n{base}")),
        Expect::Refused(vec![file.to_string(), "bogus_top_key".into()]),
    ));
    for v in ["0", "2", "4294967295", "-1", "\"1\"", "1.0"] {
        let t = set(base, "", "schema_version", v);
        out.push(case(
            kind,
            &format!("schema_version={v}"),
            args,
            f(t),
            Expect::Refused(vec![file.to_string(), "schema_version".into(), v.into()]),
        ));
    }
    out
}
