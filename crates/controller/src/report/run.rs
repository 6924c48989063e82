//! `report.html`: the self-contained HTML report of a `run`, a `simulate` or a vibration test,
//! written after the loop has ended (never on the real-time path), and `shaketable report run
//! DIR`, which regenerates it from the `report.json` the run left in its output directory.
//!
//! The report is a pure function of one [`RunRecord`]: the run serialises the record to
//! `report.json`, reads it back and renders that, so `report run` on the same directory
//! writes the same bytes. Every number comes from where the text report takes it (the
//! runtime's [`TrackingTable`](shaketable_runtime::report::TrackingTable), the loop's
//! histograms, the test's own files); nothing is recomputed here. The file needs nothing
//! but itself: inline CSS, figures as `data:image/png;base64` URIs (the vibration test's
//! PNGs as its report wrote them, the loop-timing histograms drawn with plotters through
//! [`super::plot`]), no script, no external reference; every text is HTML-escaped.

use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use shaketable_motion::cycle::Reference;
use shaketable_motion::io::MotionController;
use shaketable_runtime::engine::{Event, Outcome, Runtime};
use shaketable_runtime::report::{Ending, TrackingTable};

use super::plot::{Figure, Panel, Scale, Series, Style, PALETTE};
use crate::error::Error;

/// The record a run leaves in each output directory (the report is rendered from it).
pub const RECORD_FILE: &str = "report.json";
/// The report.
pub const REPORT_FILE: &str = "report.html";
/// A vibration test's pass/fail rows, written by its report next to its figures.
pub const VERDICT_FILE: &str = "verdict.json";
/// Version of [`RunRecord`]'s layout.
pub const RECORD_SCHEMA: u32 = 1;

/// A configuration file and its SHA-256 (the telemetry sidecar's hashes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileHash {
    /// `table`, `deployment`, `profile` or `test`.
    pub role: String,
    /// The path as given, or `(embedded …)`.
    pub path: String,
    /// Hex SHA-256 of the bytes read.
    pub sha256: String,
}

/// A lifecycle transition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Transition {
    /// Loop time, s.
    pub t: f64,
    /// From state.
    pub from: String,
    /// To state.
    pub to: String,
}

/// A stop the runtime took.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StopRow {
    /// Loop time, s.
    pub t: f64,
    /// Cause name (`profile_end`, `test_abort`, …).
    pub cause: String,
    /// Cause text.
    pub text: String,
    /// Reaction name.
    pub reaction: String,
}

/// The lifecycle of the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Lifecycle {
    /// Every state visited, in lifecycle order.
    pub visited: Vec<String>,
    /// The transitions as the loop reported them.
    pub transitions: Vec<Transition>,
    /// The stops.
    pub stops: Vec<StopRow>,
    /// Final state.
    pub final_state: String,
    /// Cause of the end (name), if any.
    pub cause: Option<String>,
    /// Cause of the end (text), if any.
    pub cause_text: Option<String>,
    /// How the run ended ([`Ending::describe`]).
    pub ending: String,
    /// The exit status.
    pub exit_status: u8,
}

/// One loop-timing histogram.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HistogramRow {
    /// What it measures.
    pub name: String,
    /// Samples.
    pub samples: u64,
    /// p50, p99, p99.9, max, µs.
    pub summary_us: [f64; 4],
    /// Occupied bins `(lower µs, upper µs, count)`.
    pub bins: Vec<(f64, f64, u64)>,
}

/// Loop timing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Loop rate, Hz.
    pub rate_hz: f64,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles that ran past their next deadline.
    pub overruns: u64,
    /// Commands the limiter clipped.
    pub clipped: u64,
    /// The text report's loop line.
    pub line: String,
    /// The histograms that measured something (a simulated clock's all-zero ones left out).
    pub histograms: Vec<HistogramRow>,
}

/// One pass/fail row of a vibration test.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    /// What is judged.
    pub criterion: String,
    /// DOF, pair or `test`.
    pub dof: String,
    /// The measured value, with its unit.
    pub measured: String,
    /// The tolerance, with its unit.
    pub tolerance: String,
    /// Within it.
    pub pass: bool,
}

/// A PNG of a vibration test, embedded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FigureFile {
    /// File name in the test's directory.
    pub name: String,
    /// Hex SHA-256 of the PNG.
    pub sha256: String,
    /// The PNG, base64.
    pub png_base64: String,
}

/// A vibration test's part of the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TestSection {
    /// The test's name.
    pub name: String,
    /// Its report directory.
    pub directory: String,
    /// How it ended, one line.
    pub outcome: String,
    /// Its Markdown summary, as the text report prints it.
    pub summary: String,
    /// Pass/fail against its tolerances.
    pub verdict: Vec<Verdict>,
    /// Every PNG its report wrote, by name.
    pub figures: Vec<FigureFile>,
}

/// Everything `report.html` shows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// [`RECORD_SCHEMA`].
    pub schema: u32,
    /// `shaketable <version>`.
    pub software: String,
    /// `simulate`, `run` or `report test`.
    pub command: String,
    /// What played: `profile "…"` or `test …`.
    pub what: String,
    /// When the report was made, UTC (ISO 8601).
    pub written_utc: String,
    /// Configuration files and their hashes.
    pub files: Vec<FileHash>,
    /// The pre-check's result.
    pub precheck: String,
    /// States, transitions, the end (none for `report test`: no runtime).
    pub lifecycle: Option<Lifecycle>,
    /// Tracking per DOF and actuator (none if the running state was never reached).
    pub tracking: Option<TrackingTable>,
    /// Loop timing (none for `report test`).
    pub timing: Option<Timing>,
    /// The vibration test, if one ran.
    pub test: Option<TestSection>,
    /// The text report, as printed.
    pub text: String,
}

/// What a run knows before its loop, for its record.
#[derive(Debug, Clone)]
pub(crate) struct RecordHead {
    /// `simulate` or `run`.
    pub(crate) command: &'static str,
    /// What played.
    pub(crate) what: String,
    /// Files and hashes.
    pub(crate) files: Vec<FileHash>,
    /// Pre-check result.
    pub(crate) precheck: String,
}

/// What the record takes from the runtime, taken before the runtime is dropped.
#[derive(Debug, Clone)]
pub(crate) struct Facts {
    tracking: Option<TrackingTable>,
    timing: Timing,
}

impl Facts {
    /// The tracking table and the loop timing of `rt`. Not real-time safe; after the loop.
    pub(crate) fn of<C: MotionController, R: Reference>(rt: &Runtime<C, R>, rate_hz: f64) -> Facts {
        let all = rt.timing.histograms();
        // On a simulated clock the wake-up jitter reads zero and the period is the clock's
        // own step: neither is measured (the text report says "not measured").
        let simulated = all.first().is_some_and(|(_, h)| h.max() == 0);
        let histograms = all
            .iter()
            .enumerate()
            .filter(|(i, (_, h))| h.max() > 0 && !(simulated && *i == all.len() - 1))
            .map(|(_, x)| x)
            .map(|(name, h)| HistogramRow {
                name: (*name).into(),
                samples: h.count(),
                summary_us: h.summary_us(),
                bins: h.occupied_bins_us(),
            })
            .collect();
        Facts {
            tracking: shaketable_runtime::report::tracking_table(&rt.tracking),
            timing: Timing {
                rate_hz,
                cycles: rt.timing.cycles,
                overruns: rt.timing.overruns,
                clipped: rt.clipped(),
                line: rt.timing.describe(),
                histograms,
            },
        }
    }
}

/// The record of a finished run.
fn record(
    head: RecordHead,
    facts: Facts,
    outcome: &Outcome,
    events: &[Event],
    ending: Ending,
    text: &str,
    test: Option<TestSection>,
) -> RunRecord {
    let mut transitions = Vec::new();
    let mut stops = Vec::new();
    for e in events {
        match *e {
            Event::State { t, from, to } => transitions.push(Transition {
                t,
                from: from.name().into(),
                to: to.name().into(),
            }),
            Event::Stop { t, cause, reaction } => stops.push(StopRow {
                t,
                cause: cause.name().into(),
                text: cause.to_string(),
                reaction: reaction.name().into(),
            }),
            _ => {}
        }
    }
    let lifecycle = Lifecycle {
        visited: shaketable_runtime::report::visited_states(outcome.visited)
            .into_iter()
            .map(String::from)
            .collect(),
        transitions,
        stops,
        final_state: outcome.state.name().into(),
        cause: outcome.cause.map(|c| c.name().to_string()),
        cause_text: outcome.cause.map(|c| c.to_string()),
        ending: ending.describe().into(),
        exit_status: ending.exit_code(),
    };
    RunRecord {
        schema: RECORD_SCHEMA,
        software: format!("shaketable {}", env!("CARGO_PKG_VERSION")),
        command: head.command.into(),
        what: head.what,
        written_utc: utc_now(),
        files: head.files,
        precheck: head.precheck,
        lifecycle: Some(lifecycle),
        tracking: facts.tracking,
        timing: Some(facts.timing),
        test,
        text: text.to_string(),
    }
}

/// A live test's name and report directory (`<--out>/<name>/`).
pub(crate) type TestDir = (String, PathBuf);

/// The end of `run` and `simulate`: the record of the run and its `report.html` in every
/// output directory it has (the telemetry directory, a vibration test's report directory);
/// appends a line per report written (or why not) to `text`. Not real-time safe: called on
/// the main thread after the loop has ended.
#[allow(clippy::too_many_arguments)]
pub(crate) fn finish(
    head: RecordHead,
    facts: Facts,
    outcome: &Outcome,
    events: &[Event],
    ending: Ending,
    text: &mut String,
    telemetry: Option<&Path>,
    test: Option<(&shaketable_runtime::source::TestOutcome, TestDir)>,
) {
    let mut dirs: Vec<PathBuf> = telemetry.map(Path::to_path_buf).into_iter().collect();
    let mut section = None;
    if let Some((t, (name, dir))) = test {
        let (how, summary) = match &t.result {
            Ok(r) => (
                r.abort
                    .as_ref()
                    .map_or("The test completed.".to_string(), |(_, why)| {
                        format!("The test was aborted: {why}")
                    }),
                r.summary.clone(),
            ),
            Err(e) => (format!("The test failed: {e}"), String::new()),
        };
        match test_section(&name, &dir, how, summary) {
            Ok(s) => section = Some(s),
            Err(e) => {
                let _ = writeln!(text, "report: the test's figures: {e}");
            }
        }
        dirs.push(dir);
    }
    if dirs.is_empty() {
        return;
    }
    let r = record(head, facts, outcome, events, ending, text, section);
    let lines = write_all(&r, &dirs);
    text.push_str(&lines);
}

/// A vibration test's section from its report directory `dir`: every PNG there (by name)
/// and its [`VERDICT_FILE`]. `outcome` says how it ended; `summary` is its Markdown.
pub fn test_section(
    name: &str,
    dir: &Path,
    outcome: String,
    summary: String,
) -> Result<TestSection, Error> {
    let mut figures = Vec::new();
    let mut verdict = Vec::new();
    if dir.is_dir() {
        let mut names: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| Error::io(dir, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "png"))
            .collect();
        names.sort();
        for p in names {
            let bytes = std::fs::read(&p).map_err(|e| Error::io(&p, e))?;
            figures.push(FigureFile {
                name: p
                    .file_name()
                    .map(|f| f.to_string_lossy().into_owned())
                    .unwrap_or_default(),
                sha256: shaketable_runtime::telemetry::sha256_hex(&bytes),
                png_base64: base64(&bytes),
            });
        }
        let v = dir.join(VERDICT_FILE);
        if v.is_file() {
            let text = std::fs::read_to_string(&v).map_err(|e| Error::io(&v, e))?;
            verdict = serde_json::from_str(&text).map_err(|e| Error::RunReport {
                dir: dir.to_path_buf(),
                file: VERDICT_FILE,
                problem: e.to_string(),
            })?;
        }
    }
    Ok(TestSection {
        name: name.into(),
        directory: dir.display().to_string(),
        outcome,
        summary,
        verdict,
        figures,
    })
}

/// Writes `record` as [`RECORD_FILE`] and the report rendered from it as [`REPORT_FILE`]
/// into each of `dirs`; returns one line per directory for the text report (a failure is
/// said there: the run has happened whatever becomes of its report). Not real-time safe.
pub fn write_all(record: &RunRecord, dirs: &[PathBuf]) -> String {
    let mut lines = String::new();
    for d in dirs {
        match write_one(record, d) {
            Ok(p) => {
                let _ = writeln!(lines, "report: {}", p.display());
            }
            Err(e) => {
                let _ = writeln!(lines, "report: not written: {e}");
            }
        }
    }
    lines
}

/// [`write_all`] for one directory; returns the report's path.
pub(crate) fn write_one(record: &RunRecord, dir: &Path) -> Result<PathBuf, Error> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let json = serde_json::to_string_pretty(record)?;
    let rp = dir.join(RECORD_FILE);
    std::fs::write(&rp, &json).map_err(|e| Error::io(&rp, e))?;
    // Rendered from what was written, as `report run` will render it.
    let back: RunRecord = serde_json::from_str(&json)?;
    let html = render(&back)?;
    let hp = dir.join(REPORT_FILE);
    std::fs::write(&hp, html).map_err(|e| Error::io(&hp, e))?;
    Ok(hp)
}

/// `shaketable report run DIR [--out FILE]`: reads `DIR/report.json`, checks it against the
/// telemetry sidecar next to it (`simulate.json` or `run.json`: the same file hashes) when
/// there is one, and writes the report to `out` (default `DIR/report.html`). Errors name
/// the directory and the missing or corrupt file.
pub fn regenerate(dir: &Path, out: Option<&Path>) -> Result<PathBuf, Error> {
    let fail = |file: &'static str, problem: String| Error::RunReport {
        dir: dir.to_path_buf(),
        file,
        problem,
    };
    if !dir.is_dir() {
        return Err(fail(".", "not a directory".into()));
    }
    let rp = dir.join(RECORD_FILE);
    let text = std::fs::read_to_string(&rp).map_err(|e| {
        fail(
            RECORD_FILE,
            format!("{e} (written at the end of every run, simulation and vibration test)"),
        )
    })?;
    let record: RunRecord =
        serde_json::from_str(&text).map_err(|e| fail(RECORD_FILE, e.to_string()))?;
    if record.schema != RECORD_SCHEMA {
        return Err(fail(
            RECORD_FILE,
            format!(
                "schema {} (this shaketable reads {RECORD_SCHEMA})",
                record.schema
            ),
        ));
    }
    for (stem, file) in [("simulate", "simulate.json"), ("run", "run.json")] {
        let npy = dir.join(format!("{stem}.npy"));
        let side = dir.join(file);
        if !side.is_file() {
            continue;
        }
        if !npy.is_file() {
            return Err(fail(file, format!("its records {stem}.npy are missing")));
        }
        let s = std::fs::read_to_string(&side).map_err(|e| fail(file, e.to_string()))?;
        let v: serde_json::Value =
            serde_json::from_str(&s).map_err(|e| fail(file, e.to_string()))?;
        for f in &record.files {
            let key = format!(
                "{}_sha256",
                if f.role == "test" { "profile" } else { &f.role }
            );
            if let Some(h) = v.get(&key).and_then(|h| h.as_str()) {
                if h != f.sha256 {
                    return Err(fail(
                        file,
                        format!(
                            "{key} = {h}, but {RECORD_FILE} has {} for {}: the two files are not of the same run",
                            f.sha256, f.path
                        ),
                    ));
                }
            }
        }
    }
    let html = render(&record)?;
    let path = out.map_or_else(|| dir.join(REPORT_FILE), Path::to_path_buf);
    std::fs::write(&path, html).map_err(|e| Error::io(&path, e))?;
    Ok(path)
}

/// One cell of a report table; every kind is escaped.
enum Cell {
    /// Plain text.
    Text(String),
    /// A figure, right-aligned (`class="num"`).
    Num(String),
    /// A path or hash, in `<code>`.
    Code(String),
    /// Text with a class of its own.
    Class(&'static str, String),
}

/// Writes a table (`id` if given) with the header row `head` and one row per item of `rows`,
/// each with its optional row class.
fn html_table<I>(h: &mut String, id: Option<&str>, head: &[&str], rows: I)
where
    I: IntoIterator<Item = (Option<&'static str>, Vec<Cell>)>,
{
    match id {
        Some(id) => {
            let _ = writeln!(h, "<table id=\"{}\">", esc(id));
        }
        None => h.push_str("<table>\n"),
    }
    h.push_str("<tr>");
    for c in head {
        let _ = write!(h, "<th>{}</th>", esc(c));
    }
    h.push_str("</tr>\n");
    for (class, cells) in rows {
        match class {
            Some(c) => {
                let _ = write!(h, "<tr class=\"{c}\">");
            }
            None => h.push_str("<tr>"),
        }
        for c in &cells {
            let _ = match c {
                Cell::Text(t) => write!(h, "<td>{}</td>", esc(t)),
                Cell::Num(t) => write!(h, "<td class=\"num\">{}</td>", esc(t)),
                Cell::Code(t) => write!(h, "<td><code>{}</code></td>", esc(t)),
                Cell::Class(k, t) => write!(h, "<td class=\"{k}\">{}</td>", esc(t)),
            };
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n");
}

/// HTML-escapes `s` (text and attribute values).
pub fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c => o.push(c),
        }
    }
    o
}

/// Standard base64 (RFC 4648 §4, with padding).
pub fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut o = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let b = [
            c.first().copied().unwrap_or(0),
            c.get(1).copied().unwrap_or(0),
            c.get(2).copied().unwrap_or(0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for (i, shift) in [18u32, 12, 6, 0].into_iter().enumerate() {
            if i <= c.len() {
                o.push(char::from(A[((n >> shift) & 63) as usize]));
            } else {
                o.push('=');
            }
        }
    }
    o
}

/// Now, UTC, `YYYY-MM-DDTHH:MM:SSZ`.
pub(crate) fn utc_now() -> String {
    let s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    utc(s)
}

/// `secs` since the Unix epoch as `YYYY-MM-DDTHH:MM:SSZ` (proleptic Gregorian; the civil-
/// from-days algorithm of H. Hinnant's date library).
fn utc(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

const CSS: &str = "body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:2em auto;max-width:1200px;padding:0 1em;color:#222}\
h1{font-size:1.5em;border-bottom:2px solid #0072b2;padding-bottom:.2em}h2{font-size:1.2em;margin-top:1.6em;color:#0072b2}\
table{border-collapse:collapse;margin:.5em 0}th,td{border:1px solid #ccc;padding:.25em .6em;text-align:left;vertical-align:top}\
th{background:#f0f4f8}td.num{text-align:right;font-variant-numeric:tabular-nums}\
tr.pass td.verdict{background:#dff3e8;color:#075e3a;font-weight:bold}tr.fail td.verdict{background:#fbe3da;color:#8a2b00;font-weight:bold}\
pre{background:#f7f7f7;border:1px solid #ddd;padding:.6em;overflow-x:auto;font-size:.85em}\
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #ddd}figcaption{font-size:.85em;color:#555}\
.ok{color:#075e3a;font-weight:bold}.bad{color:#8a2b00;font-weight:bold}code{font-size:.95em}";

/// The report of `r`: one HTML document, nothing outside it.
pub fn render(r: &RunRecord) -> Result<String, Error> {
    let mut h = String::new();
    let title = format!("shaketable {}: {}", r.command, r.what);
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>{}</title>\n<style>{CSS}</style>\n</head>\n<body>\n<h1>{}</h1>\n",
        esc(&title),
        esc(&title)
    );
    // Summary line.
    let _ = writeln!(
        h,
        "<p>{} · report written {} UTC{}</p>",
        esc(&r.software),
        esc(&r.written_utc),
        r.lifecycle.as_ref().map_or(String::new(), |l| format!(
            " · <span class=\"{}\">{}</span> (exit status {})",
            if l.exit_status == 0 { "ok" } else { "bad" },
            esc(&l.ending),
            l.exit_status
        ))
    );

    h.push_str("<h2 id=\"configuration\">Configuration</h2>\n");
    html_table(
        &mut h,
        None,
        &["file", "path", "SHA-256"],
        r.files.iter().map(|f| {
            (
                None,
                vec![
                    Cell::Text(f.role.clone()),
                    Cell::Code(f.path.clone()),
                    Cell::Code(f.sha256.clone()),
                ],
            )
        }),
    );
    let _ = writeln!(
        h,
        "<h2 id=\"precheck\">Pre-check</h2>\n<p>{}</p>",
        esc(&r.precheck)
    );

    if let Some(l) = &r.lifecycle {
        h.push_str("<h2 id=\"lifecycle\">Lifecycle</h2>\n");
        let _ = writeln!(
            h,
            "<p>States visited: {}.<br>Final state: <b>{}</b>; cause of the end: <b>{}</b>.</p>",
            esc(&l.visited.join(" → ")),
            esc(&l.final_state),
            esc(&match (&l.cause, &l.cause_text) {
                (Some(c), Some(t)) => format!("{t} [{c}]"),
                (Some(c), None) => c.clone(),
                _ => "none".into(),
            })
        );
        html_table(
            &mut h,
            Some("transitions"),
            &["t (s)", "from", "to"],
            l.transitions.iter().map(|t| {
                (
                    None,
                    vec![
                        Cell::Num(format!("{:.3}", t.t)),
                        Cell::Text(t.from.clone()),
                        Cell::Text(t.to.clone()),
                    ],
                )
            }),
        );
        if !l.stops.is_empty() {
            html_table(
                &mut h,
                Some("stops"),
                &["t (s)", "stop", "cause", "reaction"],
                l.stops.iter().map(|s| {
                    (
                        None,
                        vec![
                            Cell::Num(format!("{:.3}", s.t)),
                            Cell::Text(s.cause.clone()),
                            Cell::Text(s.text.clone()),
                            Cell::Text(s.reaction.clone()),
                        ],
                    )
                }),
            );
        }
    }

    if r.lifecycle.is_some() {
        h.push_str("<h2 id=\"tracking\">Tracking (running state)</h2>\n");
        match &r.tracking {
            None => {
                h.push_str("<p>The run never reached the running state: no tracking figures.</p>\n")
            }
            Some(t) => {
                let _ = writeln!(
                    h,
                    "<p>{} samples in the running state; pose error = forward kinematics of the measured lengths against the set-point; n/a: a reference below 0.010 mm or mrad RMS (a DOF the run holds at rest).</p>",
                    t.samples
                );
                html_table(
                    &mut h,
                    Some("tracking-dof"),
                    &[
                        "DOF",
                        "RMS error",
                        "peak error",
                        "RMS reference",
                        "RMS error / RMS reference",
                        "unit",
                    ],
                    t.dof.iter().map(|d| {
                        (
                            None,
                            vec![
                                Cell::Text(d.dof.clone()),
                                Cell::Num(format!("{:.3}", d.rms)),
                                Cell::Num(format!("{:.3}", d.peak)),
                                Cell::Num(format!("{:.3}", d.rms_reference)),
                                Cell::Num(d.ratio.map_or("n/a".into(), |x| format!("{x:.3}"))),
                                Cell::Text(d.unit.clone()),
                            ],
                        )
                    }),
                );
                html_table(
                    &mut h,
                    Some("tracking-actuator"),
                    &[
                        "actuator",
                        "RMS length error (mm)",
                        "peak length error (mm)",
                    ],
                    t.actuators.iter().map(|a| {
                        (
                            None,
                            vec![
                                Cell::Text(a.actuator.clone()),
                                Cell::Num(format!("{:.3}", a.rms_mm)),
                                Cell::Num(format!("{:.3}", a.peak_mm)),
                            ],
                        )
                    }),
                );
            }
        }
    }

    if let Some(t) = &r.timing {
        h.push_str("<h2 id=\"timing\">Loop timing</h2>\n");
        let _ = writeln!(
            h,
            "<p>{} Hz loop: {} cycles, <b>{}</b> overruns, {} commands clipped by the limiter.</p>\n<p><code>{}</code></p>",
            t.rate_hz,
            t.cycles,
            t.overruns,
            t.clipped,
            esc(&t.line)
        );
        if !t.histograms.is_empty() {
            html_table(
                &mut h,
                Some("timing-quantiles"),
                &[
                    "histogram",
                    "samples",
                    "p50 (µs)",
                    "p99 (µs)",
                    "p99.9 (µs)",
                    "max (µs)",
                ],
                t.histograms.iter().map(|g| {
                    let mut row =
                        vec![Cell::Text(g.name.clone()), Cell::Num(g.samples.to_string())];
                    row.extend(g.summary_us.iter().map(|q| Cell::Num(format!("{q:.1}"))));
                    (None, row)
                }),
            );
            let png = timing_figure(&t.histograms)?;
            let _ = writeln!(
                h,
                "<figure><img id=\"timing-figure\" alt=\"loop timing histograms\" src=\"data:image/png;base64,{}\"><figcaption>Loop timing histograms (1 µs bins below 2 ms, 100 µs bins to 100 ms; log-log axes, each occupied bin a segment at its count, the [0, 1) µs bin drawn from 0.5 µs). On a simulated clock the wake-up jitter, cycle time and period are not measured and not drawn.</figcaption></figure>",
                base64(&png)
            );
        } else {
            h.push_str("<p>No timing histogram measured anything (a simulated clock).</p>\n");
        }
    }

    if let Some(t) = &r.test {
        let _ = writeln!(
            h,
            "<h2 id=\"test\">Vibration test {}</h2>\n<p>{}<br>Report directory: <code>{}</code></p>",
            esc(&t.name),
            esc(&t.outcome),
            esc(&t.directory)
        );
        if t.verdict.is_empty() {
            h.push_str("<p>No pass/fail rows: the test wrote no verdict (it failed before its report).</p>\n");
        } else {
            let passed = t.verdict.iter().all(|v| v.pass);
            let _ = writeln!(
                h,
                "<p>Against its tolerances: <span class=\"{}\">{}</span> ({} of {} criteria met).</p>",
                if passed { "ok" } else { "bad" },
                if passed { "PASS" } else { "FAIL" },
                t.verdict.iter().filter(|v| v.pass).count(),
                t.verdict.len()
            );
            html_table(
                &mut h,
                Some("verdict"),
                &["criterion", "DOF", "measured", "tolerance", "result"],
                t.verdict.iter().map(|v| {
                    let result = if v.pass { "pass" } else { "fail" };
                    (
                        Some(result),
                        vec![
                            Cell::Text(v.criterion.clone()),
                            Cell::Text(v.dof.clone()),
                            Cell::Num(v.measured.clone()),
                            Cell::Text(v.tolerance.clone()),
                            Cell::Class("verdict", result.to_string()),
                        ],
                    )
                }),
            );
        }
        for f in &t.figures {
            let _ = writeln!(
                h,
                "<figure><img class=\"test-figure\" alt=\"{}\" src=\"data:image/png;base64,{}\"><figcaption>{} (SHA-256 {})</figcaption></figure>",
                esc(&f.name),
                f.png_base64,
                esc(&f.name),
                esc(&f.sha256)
            );
        }
        if !t.summary.is_empty() {
            let _ = writeln!(h, "<h3>Test summary</h3>\n<pre>{}</pre>", esc(&t.summary));
        }
    }

    if !r.text.is_empty() {
        let _ = writeln!(
            h,
            "<h2 id=\"text\">Text report</h2>\n<pre>{}</pre>",
            esc(&r.text)
        );
    }
    h.push_str("</body>\n</html>\n");
    Ok(h)
}

/// The loop-timing histograms as one PNG, a panel each on log-log axes (step outline: one
/// horizontal segment per occupied bin, from its lower to its upper edge, at its count; the
/// first bin, [0, 1) µs, is drawn from 0.5 µs, the log axis having no 0).
fn timing_figure(hs: &[HistogramRow]) -> Result<Vec<u8>, Error> {
    let mut fig = Figure::new("Loop timing", 2, (560, 320));
    for (i, g) in hs.iter().enumerate() {
        let mut pts = Vec::with_capacity(3 * g.bins.len());
        for &(lo, hi, n) in &g.bins {
            let lo = if lo > 0.0 { lo } else { 0.5 * hi };
            pts.push((lo, n as f64));
            pts.push((hi, n as f64));
            pts.push((hi, f64::NAN));
        }
        fig = fig.with_panel(
            Panel::new(
                g.name.clone(),
                "µs",
                "cycles per bin",
                Scale::Log10,
                Scale::Log10,
            )
            .with_series(Series::new(
                "",
                pts,
                Style::solid(PALETTE[i % PALETTE.len()], 3),
            )),
        );
    }
    Ok(fig.to_png()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_the_rfc_4648_test_vectors() {
        for (i, o) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(i.as_bytes()), o, "{i}");
        }
        assert_eq!(base64(&[0xff, 0xfe, 0x00]), "//4A");
    }

    #[test]
    fn utc_dates_match_known_instants() {
        assert_eq!(utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(utc(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(utc(1_798_761_599), "2026-12-31T23:59:59Z");
    }

    #[test]
    fn hostile_names_and_messages_reach_the_page_as_text() {
        let bad = "<script>alert('x')</script>&\"";
        let v = Verdict {
            criterion: bad.into(),
            dof: bad.into(),
            measured: bad.into(),
            tolerance: bad.into(),
            pass: false,
        };
        let r = RunRecord {
            schema: RECORD_SCHEMA,
            software: bad.into(),
            command: bad.into(),
            what: bad.into(),
            written_utc: bad.into(),
            files: vec![FileHash {
                role: bad.into(),
                path: bad.into(),
                sha256: bad.into(),
            }],
            precheck: bad.into(),
            lifecycle: Some(Lifecycle {
                visited: vec![bad.into()],
                transitions: vec![Transition {
                    t: 1.0,
                    from: bad.into(),
                    to: bad.into(),
                }],
                stops: vec![StopRow {
                    t: 1.0,
                    cause: bad.into(),
                    text: bad.into(),
                    reaction: bad.into(),
                }],
                final_state: bad.into(),
                cause: Some(bad.into()),
                cause_text: Some(bad.into()),
                ending: bad.into(),
                exit_status: 4,
            }),
            tracking: None,
            timing: None,
            test: Some(TestSection {
                name: bad.into(),
                directory: bad.into(),
                outcome: bad.into(),
                summary: bad.into(),
                verdict: vec![v],
                figures: vec![FigureFile {
                    name: bad.into(),
                    sha256: bad.into(),
                    png_base64: String::new(),
                }],
            }),
            text: bad.into(),
        };
        let h = render(&r).unwrap_or_default();
        assert!(!h.contains("<script") && !h.contains("'x'"), "{h}");
        // Every place the text goes, escaped: the title twice with command and what (4),
        // software, time, ending (3), the file row (3), pre-check (1), visited, final state,
        // cause text and name (4), a transition (2), a stop (3), test name, outcome,
        // directory (3), the verdict row (4), a figure's alt, caption and hash (3), the
        // summary and the text report (2).
        assert_eq!(
            h.matches("&lt;script&gt;alert(&#39;x&#39;)&lt;/script&gt;&amp;&quot;")
                .count(),
            32,
            "{h}"
        );
    }

    #[test]
    fn every_markup_character_is_escaped() {
        assert_eq!(
            esc("<img src=\"x\" onerror='a&b'>"),
            "&lt;img src=&quot;x&quot; onerror=&#39;a&amp;b&#39;&gt;"
        );
    }
}
