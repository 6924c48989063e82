//! The vibration test file (TOML, `schema_version = 1`): which test (random, sine or
//! replication), its reference, tolerances, levels, identification and response limits;
//! and the record loader of replication tests. Errors name the file, the line, the field and
//! its value, and say what it must be ([`SpecError`]).
//! docs/vibration.md documents every key; `configs/tests/` holds examples.
//!
//! [`parse`] reads the schema ([`file`]) and hands each section to its validator
//! ([`validate`]): identification, levels, limits and specimens, then the test's own
//! section with its tolerances.

// A `SpecError` (file, line, field, value, problem) is as large as the lint's threshold: it
// is built once and ends the parse, so returning it by value costs nothing worth a box.
#![allow(clippy::result_large_err)]

pub(crate) mod error;
mod file;
mod record;
mod validate;

pub use error::{Problem, RecordError, RecordProblem, SpecError};
pub use record::{load_record, load_record_columns, ALL_DOFS};

use super::frf::IdentConfig;
use super::random::RandomConfig;
use super::rig::Specimen;
use super::sine::SineConfig;
use super::twr::TwrConfig;
use std::path::{Path, PathBuf};
use validate::Ctx;

/// What to run.
#[derive(Clone, Debug)]
pub enum TestKind {
    /// MIMO random.
    Random(RandomConfig),
    /// Sine sweep.
    Sine(SineConfig),
    /// Time-waveform replication of a record (already resampled to the loop rate).
    Replication {
        /// The iteration.
        config: TwrConfig,
        /// The reference record, m/s² and rad/s², at the loop rate.
        reference: Vec<[f64; 6]>,
        /// Where it came from.
        file: PathBuf,
    },
}

/// A parsed, validated test.
#[derive(Clone, Debug)]
pub struct TestSpec {
    /// Name for reports.
    pub name: String,
    /// Free text.
    pub description: String,
    /// The pre-test.
    pub identification: IdentConfig,
    /// The test.
    pub kind: TestKind,
    /// Specimens behind the limit channels (simulation).
    pub specimens: Vec<Specimen>,
    /// The table a random or sine test's drive is pre-checked against once the FRF is
    /// known, before the level schedule starts ([`crate::sequence::run`]); set by the caller
    /// that knows the table (the controller's set-up), `None` from [`parse`].
    pub drive_check: Option<Box<crate::drive_limits::LevelCheck>>,
}

/// The line of `key =` in `[section]` of a test file's `text` (the section's header when
/// the key is not written, `None` without either): for a message about a field found after
/// the parse, as the drive pre-check's.
pub fn field_line(text: &str, section: &str, key: &str) -> Option<usize> {
    Ctx { file: "", text }.line(section, None, key)
}

/// Parses and validates a test file's text; `file` names it in errors, `dir` resolves the
/// replication record, `fs` is the loop rate.
pub fn parse(text: &str, file: &str, dir: &Path, fs: f64) -> Result<TestSpec, SpecError> {
    let ctx = Ctx { file, text };
    let f: file::File = toml::from_str(text).map_err(|e| {
        // The parser names neither the field nor the value of a type error: both from the
        // line.
        let site = e
            .span()
            .map(|s| shaketable_kinematics::config::TomlSite::at(text, s.start));
        SpecError {
            file: PathBuf::from(file),
            line: site.as_ref().map(|s| s.line),
            field: match &site {
                Some(s) if !s.field.is_empty() => s.field.clone(),
                _ => "toml".into(),
            },
            value: site.and_then(|s| s.value),
            problem: Problem::Toml(e.message().to_string()),
        }
    })?;
    validate::schema(&ctx, &f)?;
    let identification = validate::identification(&ctx, &f.identification, fs)?;
    let schedule = validate::schedule(&ctx, &f.levels)?;
    let limits = validate::limits(&ctx, &f.limit, &f.kind, fs)?;
    let specimens = limits.specimens.clone();
    let kind = validate::kind(&ctx, &f, &identification, schedule, limits, dir, fs)?;
    Ok(TestSpec {
        name: if f.name.is_empty() {
            file.to_string()
        } else {
            f.name
        },
        description: f.description,
        identification,
        kind,
        specimens,
        drive_check: None,
    })
}

/// Reads and parses a test file.
pub fn load(path: &Path, fs: f64) -> Result<TestSpec, SpecError> {
    let text = std::fs::read_to_string(path).map_err(|e| SpecError {
        file: path.to_path_buf(),
        line: None,
        field: String::new(),
        value: None,
        problem: Problem::Unreadable {
            kind: e.kind(),
            message: e.to_string(),
        },
    })?;
    parse(
        &text,
        &path.display().to_string(),
        path.parent().unwrap_or(Path::new(".")),
        fs,
    )
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::record::parse_record;
    use super::*;
    use crate::Tolerance;
    use shaketable_motion::profile::signal::G;

    const FS: f64 = 1000.0;

    fn dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/tests")
    }

    #[test]
    fn the_shipped_test_files_parse() {
        for f in [
            "random-6dof",
            "random-notch",
            "random-correlated",
            "sine-6dof",
            "replicate-6dof",
        ] {
            let p = dir().join(format!("{f}.toml"));
            let s = load(&p, FS).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(s.name, f);
        }
        let s = load(&dir().join("random-notch.toml"), FS).unwrap();
        assert_eq!(s.specimens.len(), 1);
        let TestKind::Random(r) = s.kind else {
            panic!("random")
        };
        assert_eq!(r.limits.len(), 1);
        // g²/Hz converted to (m/s²)²/Hz.
        let x = r.reference[0].as_ref().unwrap().at(10.0);
        assert!((x - 0.002 * G * G).abs() < 1e-12);
        let s = load(&dir().join("replicate-6dof.toml"), FS).unwrap();
        let TestKind::Replication { reference, .. } = s.kind else {
            panic!("replication")
        };
        assert_eq!(reference.len(), 9999);
    }

    const SINE: &str = "schema_version = 1\ntype = \"sine\"\n[sine]\nf_start = 2.0\nf_end = 50.0\noctaves_per_minute = 1.0\n[[sine.reference]]\ndof = \"z\"\namplitude_g = 0.2\n";

    #[test]
    fn the_sine_convergence_criterion_takes_defaults_and_refuses_what_is_out_of_range() {
        let s = parse(SINE, "t.toml", Path::new("."), FS).unwrap();
        let TestKind::Sine(c) = s.kind else {
            panic!("sine")
        };
        assert_eq!(
            (
                c.converge_db,
                c.converge_time_constants,
                c.converge_timeout_s
            ),
            (0.5, 5.0, 20.0)
        );
        let with =
            |k: &str| SINE.replace("[[sine.reference]]", &format!("{k}\n[[sine.reference]]"));
        let e = parse_err(&with("converge_db = 1.5"));
        assert_eq!(
            (e.field.as_str(), e.line),
            ("sine.converge_db", Some(7)),
            "{e}"
        );
        assert!(e.to_string().contains("warning_db"), "{e}");
        let e = parse_err(&with("converge_db = 0.0"));
        assert_eq!(e.field, "sine.converge_db", "{e}");
        let e = parse_err(&with("converge_time_constants = 0.5"));
        assert_eq!(e.field, "sine.converge_time_constants", "{e}");
        let e = parse_err(&with("converge_timeout_s = 601.0"));
        assert_eq!(e.field, "sine.converge_timeout_s", "{e}");
        assert_eq!(e.value.as_deref(), Some("601"), "{e}");
    }

    fn parse_err(text: &str) -> SpecError {
        parse(text, "t.toml", Path::new("."), FS).unwrap_err()
    }

    const RANDOM: &str = "schema_version = 1\ntype = \"random\"\n[random]\nband = [3.0, 40.0]\n[[random.reference]]\ndof = \"x\"\npsd = [[3.0, 0.002], [40.0, 0.002]]\n";

    #[test]
    fn a_minimal_random_test_takes_the_defaults() {
        let s = parse(RANDOM, "t.toml", Path::new("."), FS).unwrap();
        let TestKind::Random(r) = s.kind else {
            panic!()
        };
        assert_eq!(r.frame, 1024);
        assert_eq!(r.tolerance, Tolerance::default());
        assert_eq!(r.schedule.steps.len(), 4);
        assert!(r.reference[1].is_none());
    }

    #[test]
    fn errors_name_the_field_and_line() {
        let e = parse_err(&RANDOM.replace("band = [3.0, 40.0]", "band = [40.0, 3.0]"));
        assert_eq!((e.field.as_str(), e.line), ("random.band", Some(4)), "{e}");
        assert_eq!(
            e.to_string(),
            "t.toml:4: random.band = [40, 3]: must be 0 < low < high < 500 Hz (half the loop rate)"
        );
        let e = parse_err(&RANDOM.replace("dof = \"x\"", "dof = \"q\""));
        assert_eq!(
            (e.field.as_str(), e.line),
            ("random.reference[0].dof", Some(6)),
            "{e}"
        );
        assert_eq!(e.value.as_deref(), Some("\"q\""), "{e}");
        assert_eq!(e.problem, Problem::UnknownDof);
        let e = parse_err(&RANDOM.replace("[3.0, 0.002], [40.0", "[30.0, 0.002], [4.0"));
        assert_eq!(e.field, "random.reference[0].psd[1]", "{e}");
        assert_eq!(e.value.as_deref(), Some("[4, 0.002]"), "{e}");
        assert!(e.to_string().contains("increase"), "{e}");
        let e = parse_err(&RANDOM.replace("schema_version = 1", "schema_version = 7"));
        assert_eq!(
            (e.field.as_str(), e.line),
            ("schema_version", Some(1)),
            "{e}"
        );
        let e = parse_err(&format!("{RANDOM}bogus = 1\n"));
        assert!(e.to_string().contains("bogus"), "{e}");
        assert_eq!(e.line, Some(8), "{e}");
        let e = parse_err(&RANDOM.replace("type = \"random\"", "type = \"shock\""));
        assert_eq!(e.field, "type", "{e}");
        let e = parse_err(&RANDOM.replace("band = [3.0, 40.0]", "band = [3.0, 400.0]"));
        assert!(e.to_string().contains("identification.band"), "{e}");
        let e = parse_err(&format!("{RANDOM}[identification]\naverages = 3\n"));
        assert_eq!(
            (e.field.as_str(), e.line),
            ("identification.averages", Some(9)),
            "{e}"
        );
        let e = parse_err(&format!("{RANDOM}[levels]\nsteps = [[-12.0, 0.0]]\n"));
        assert_eq!(e.field, "levels.steps[0]", "{e}");
        assert_eq!(e.value.as_deref(), Some("[-12, 0]"), "{e}");
        let e = parse_err(&format!(
            "{RANDOM}[[limit]]\nchannel = 0\ndof = \"roll\"\npsd = [[1.0, 1.0], [2.0, 1.0]]\n"
        ));
        assert_eq!(
            (e.field.as_str(), e.line),
            ("limit[0].dof", Some(10)),
            "{e}"
        );
        let e = parse_err("schema_version = 1\ntype = \"sine\"\n");
        assert!(e.to_string().contains("[sine]"), "{e}");
        assert_eq!(e.problem, Problem::NoSection("sine"));
        let e = parse_err("schema_version = 1\ntype = \"replication\"\n[replication]\nfile = \"missing.csv\"\nband = [2.0, 20.0]\n");
        assert_eq!(
            (e.field.as_str(), e.line),
            ("replication.file", Some(4)),
            "{e}"
        );
        assert!(
            e.to_string()
                .starts_with("t.toml:4: replication.file = \"missing.csv\": "),
            "{e}"
        );
        let Problem::Record(r) = &e.problem else {
            panic!("{e:?}")
        };
        assert!(
            matches!(r.problem, RecordProblem::Unreadable { kind, .. } if kind == std::io::ErrorKind::NotFound),
            "{e}"
        );
    }

    #[test]
    fn a_replication_correction_band_and_taper_are_range_checked_by_line_and_field() {
        // The shipped record's directory, so the file loads and the band checks decide.
        let base = "schema_version = 1\ntype = \"replication\"\n[identification]\nband = [1.0, 80.0]\n[replication]\nfile = \"../profiles/records/synthetic-6dof.csv\"\nband = [1.5, 30.0]\n";
        let run = |extra: &str| parse(&format!("{base}{extra}"), "t.toml", &dir(), FS);
        let ok = run("correction_band = [1.0, 80.0]\n").unwrap_or_else(|e| panic!("{e}"));
        let TestKind::Replication { config, .. } = ok.kind else {
            panic!("replication")
        };
        assert_eq!((config.band, config.correction), ((1.5, 30.0), (1.0, 80.0)));
        // Absent: the replication band itself.
        let TestKind::Replication { config, .. } = run("").unwrap().kind else {
            panic!("replication")
        };
        assert_eq!(config.correction, (1.5, 30.0));
        for (extra, field, says) in [
            (
                "correction_band = [2.0, 80.0]\n",
                "replication.correction_band",
                "must contain the replication band [1.5, 30] Hz",
            ),
            (
                "correction_band = [1.0, 120.0]\n",
                "replication.correction_band",
                "identification",
            ),
            ("taper_hz = -0.5\n", "replication.taper_hz", "[0, 14.25] Hz"),
            ("taper_hz = 20.0\n", "replication.taper_hz", "[0, 14.25] Hz"),
            ("taper_hz = nan\n", "replication.taper_hz", "[0, 14.25] Hz"),
        ] {
            let e = run(extra)
                .err()
                .unwrap_or_else(|| panic!("{extra} accepted"));
            assert_eq!((e.field.as_str(), e.line), (field, Some(8)), "{e}");
            assert!(e.to_string().starts_with("t.toml:8: "), "{e}");
            assert!(e.to_string().contains(says), "{extra}: {e}");
        }
    }

    /// Three DOFs with a reference and three pairs between them.
    fn correlated(pairs: &str) -> String {
        let mut t = RANDOM.to_string();
        for d in ["y", "z"] {
            t.push_str(&format!(
                "[[random.reference]]\ndof = \"{d}\"\npsd = [[3.0, 0.002], [40.0, 0.002]]\n"
            ));
        }
        t + pairs
    }

    #[test]
    fn a_correlated_reference_is_read_with_its_pairs_and_tolerances() {
        let t = correlated(
            "[[random.pair]]\ndofs = [\"x\", \"z\"]\ncoherence = [[5.0, 0.8], [30.0, 0.8]]\nphase_deg = 30.0\n",
        )
        .replace("[random]\n", "[random]\nclip_sigma = 4.0\nkurtosis = 5.0\n");
        let s = parse(&t, "t.toml", Path::new("."), FS).unwrap_or_else(|e| panic!("{e}"));
        let TestKind::Random(r) = s.kind else {
            panic!()
        };
        assert_eq!(r.matrix.pairs.len(), 1);
        let p = &r.matrix.pairs[0];
        assert_eq!((p.a, p.b), (0, 2));
        let (g2, ph) = p.at(10.0);
        assert!((g2 - 0.8).abs() < 1e-12 && (ph.to_degrees() - 30.0).abs() < 1e-12);
        assert_eq!(p.at(31.0).0, 0.0);
        assert_eq!(r.shaping.clip_sigma, Some(4.0));
        assert_eq!(r.shaping.kurtosis, Some(5.0));
        assert_eq!(r.matrix.tolerance, crate::sdm::PairTolerance::default());
    }

    #[test]
    fn an_infeasible_reference_matrix_is_refused_with_the_pair_and_the_frequency() {
        // x–y and y–z in phase at 0.45, x–z in anti-phase at 0.45 from 12 Hz: no three
        // signals have these coherences (the coherence matrix has the eigenvalue
        // 1 − 2√0.45 < 0; without x–z its smallest is 1 − √0.9 > 0).
        let e = parse_err(&correlated(
            "[[random.pair]]\ndofs = [\"x\", \"y\"]\ncoherence = [[3.0, 0.45], [40.0, 0.45]]\n\
             [[random.pair]]\ndofs = [\"y\", \"z\"]\ncoherence = [[3.0, 0.45], [40.0, 0.45]]\n\
             [[random.pair]]\ndofs = [\"x\", \"z\"]\ncoherence = [[12.0, 0.45], [40.0, 0.45]]\nphase_deg = 180.0\n",
        ));
        assert_eq!(e.field, "random.pair[2].coherence", "{e}");
        assert_eq!(e.line, Some(22), "{e}");
        let Problem::NotPsd {
            pair,
            frequency,
            eigenvalue,
            earlier,
        } = &e.problem
        else {
            panic!("{e:?}")
        };
        assert_eq!(pair, "x–z");
        assert_eq!(earlier, "x–y, y–z");
        // The first control line at or above 12 Hz (1024-point frames at 1 kHz: 0.977 Hz).
        let df = FS / 1024.0;
        assert!((frequency - (12.0 / df).ceil() * df).abs() < 1e-9, "{e}");
        assert!(
            (eigenvalue - (1.0 - 2.0 * 0.45f64.sqrt())).abs() < 1e-9,
            "{e}"
        );
        let msg = e.to_string();
        assert!(
            msg.starts_with("t.toml:22: random.pair[2].coherence = 0.4500 at 12.695 Hz (phase 180.0°): pair x–z with x–y, y–z makes the reference spectral density matrix not positive semi-definite at 12.695 Hz"),
            "{msg}"
        );
        // Pairs that do not name two referenced DOFs, twice the same pair, out-of-range
        // coherence, phase and settings.
        let e = parse_err(&correlated(
            "[[random.pair]]\ndofs = [\"x\", \"roll\"]\ncoherence = [[3.0, 0.5]]\n",
        ));
        assert_eq!(
            (e.field.as_str(), e.problem.clone()),
            ("random.pair[0].dofs", Problem::PairDofs),
            "{e}"
        );
        let e = parse_err(&correlated(
            "[[random.pair]]\ndofs = [\"x\", \"y\"]\ncoherence = [[3.0, 0.5]]\n[[random.pair]]\ndofs = [\"y\", \"x\"]\ncoherence = [[3.0, 0.5]]\n",
        ));
        assert_eq!(
            (e.field.as_str(), e.problem.clone()),
            ("random.pair[1].dofs", Problem::DuplicatePair),
            "{e}"
        );
        let e = parse_err(&correlated(
            "[[random.pair]]\ndofs = [\"x\", \"y\"]\ncoherence = [[3.0, 1.5]]\n",
        ));
        assert_eq!(e.field, "random.pair[0].coherence[0]", "{e}");
        let e = parse_err(&correlated(
            "[[random.pair]]\ndofs = [\"x\", \"y\"]\ncoherence = [[3.0, 0.5]]\nphase_deg = 270.0\n",
        ));
        assert_eq!(e.field, "random.pair[0].phase_deg", "{e}");
        for (key, bad) in [
            ("clip_sigma", "1.5"),
            ("kurtosis", "12.0"),
            ("cross_equalisation_gain", "0.0"),
        ] {
            let e = parse_err(&RANDOM.replace("[random]\n", &format!("[random]\n{key} = {bad}\n")));
            assert_eq!(
                (e.field.as_str(), e.line),
                (format!("random.{key}").as_str(), Some(4)),
                "{e}"
            );
        }
        let e = parse_err(&format!(
            "{RANDOM}[random.tolerance]\ncoherence_warning = 0.4\ncoherence_abort = 0.2\n"
        ));
        assert_eq!(e.field, "random.tolerance.coherence_abort", "{e}");
    }

    #[test]
    fn records_are_checked_row_by_row() {
        let ok = "time,a,b,c,d,e,f\n0,1,0,0,0,0,0\n0.002,0,0,0,0,0,0\n";
        let r = parse_record(ok, "r.csv", true, 1000.0).unwrap();
        assert_eq!(r.len(), 3);
        assert!((r[0][0] - G).abs() < 1e-12 && (r[1][0] - 0.5 * G).abs() < 1e-12);
        let e = parse_record("time,a\n0,1\n", "r.csv", true, 1000.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("r.csv:2") && e.contains("7"), "{e}");
        let e = parse_record(
            "0,1,0,0,0,0,0\n0.001,nan,0,0,0,0,0\n",
            "r.csv",
            true,
            1000.0,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("r.csv:2") && e.contains("column 2"), "{e}");
        let e = parse_record("0,1,0,0,0,0,0\n0,1,0,0,0,0,0\n", "r.csv", true, 1000.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("does not increase"), "{e}");
    }

    #[test]
    fn test_lengths_and_frame_counts_are_bounded_naming_field_value_and_maximum() {
        let e = parse_err(&format!(
            "{RANDOM}[levels]\nsteps = [[-12.0, 3000.0], [0.0, 1e7]]\n"
        ));
        assert_eq!(
            e.to_string(),
            "t.toml:9: levels.steps[1] = [0, 10000000]: the level steps together must be at most 3600 s"
        );
        let e = parse_err(&format!(
            "{RANDOM}[identification]\naverages = 1000000000\n"
        ));
        assert_eq!(
            e.to_string(),
            "t.toml:9: identification.averages = 1000000000: must be 12…10000"
        );
        let e =
            parse_err(&RANDOM.replace("[random]\n", "[random]\naveraging_frames = 4294967296\n"));
        assert_eq!(
            e.to_string(),
            "t.toml:4: random.averaging_frames = 4294967296: must be 1…1000"
        );
        let e = parse_err(&RANDOM.replace("[random]\n", "[random]\nsettle_frames = 100000\n"));
        assert_eq!(e.field, "random.settle_frames", "{e}");
    }

    #[test]
    fn a_record_whose_last_time_is_1e12_is_refused_at_that_line_before_resampling() {
        let e = parse_record(
            "t,x,y,z,roll,pitch,yaw\n0,0,0,0,0,0,0\n0.001,0,0,0,0,0,0\n1e12,0,0,0,0,0,0\n",
            "rec.csv",
            true,
            FS,
        )
        .unwrap_err()
        .to_string();
        assert_eq!(
            e,
            "rec.csv:4: time = 1000000000000: the record spans 1000000000000 s from 0 s, at most 3600 s"
        );
    }
}
