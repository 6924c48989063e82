//! Random and sine drives pre-checked before they move the table (#16 item 5): a test whose
//! top level is beyond the table is refused by `check --test` and by `simulate --test`
//! before anything moves, at its level step (`file:line: levels.steps[i] = [dB, s]`), with
//! every breach's margin and the largest permissible level, and that level passes while
//! 0.1 % more amplitude does not; the shipped test files pass with the margins they print;
//! a test the nominal check passes but whose FRF needs more drive than the table can take
//! is refused after identification, before the level schedule starts, naming the DOF.
#![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use shaketable_controller::simulate::{simulate, SimOptions};
use shaketable_runtime::source::TestOptions;

mod cli;
use cli::repo;

fn dir(name: &str) -> PathBuf {
    cli::fresh_dir("dl", name)
}

fn check(p: &Path) -> Output {
    Command::new(cli::bin())
        .args(["check", "--test"])
        .arg(p)
        .output()
        .unwrap()
}

/// A random test on x and z, flat 5–40 Hz at `psd` g²/Hz, its top level `db`.
fn random_text(name: &str, psd: f64, db: f64) -> String {
    format!(
        "schema_version = 1\nname = \"{name}\"\ntype = \"random\"\n\
         [identification]\nframe = 1024\nband = [1.5, 80.0]\naverages = 24\n\
         translation_psd_g2 = 1.25e-4\nrotation_psd = 3.1e-3\n\
         [levels]\nsteps = [[-30.0, 2.0], [{db}, 10.0]]\nramp_s = 0.5\nabort_ramp_s = 0.5\n\
         [random]\nframe = 1024\nband = [5.0, 40.0]\n\
         [[random.reference]]\ndof = \"x\"\npsd = [[5.0, {psd}], [40.0, {psd}]]\n\
         [[random.reference]]\ndof = \"z\"\npsd = [[5.0, {psd}], [40.0, {psd}]]\n"
    )
}

/// A sine test on x and z (z 90° after x), 2–20 Hz at 4 octaves/min, `amp` g, top level `db`.
fn sine_text(name: &str, amp: f64, db: f64) -> String {
    format!(
        "schema_version = 1\nname = \"{name}\"\ntype = \"sine\"\n\
         [identification]\nframe = 1024\nband = [1.0, 80.0]\naverages = 24\n\
         translation_psd_g2 = 1.25e-4\nrotation_psd = 3.1e-3\n\
         [levels]\nsteps = [[-30.0, 1.0], [{db}, 1.0]]\n\
         [sine]\nf_start = 2.0\nf_end = 20.0\noctaves_per_minute = 4.0\n\
         [[sine.reference]]\ndof = \"x\"\namplitude_g = {amp}\n\
         [[sine.reference]]\ndof = \"z\"\namplitude_g = {amp}\nphase_deg = 90.0\n"
    )
}

/// The number after `key` in `text`.
fn number_after(text: &str, key: &str) -> f64 {
    text.split(key)
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no {key:?} in: {text}"))
}

/// `check --test` refuses the file `text(0 dB)` at its level step with margin and largest
/// level; that level passes and 0.1 % more amplitude does not; `simulate --test` refuses
/// it in its set-up, before the loop starts (no telemetry: not one cycle was recorded).
fn refused_before_anything_moves(name: &str, text: &dyn Fn(f64) -> String, test: &str) {
    let d = dir(name);
    let p = d.join(format!("{name}.toml"));
    std::fs::write(&p, text(0.0)).unwrap();
    let out = check(&p);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    println!("{err}");
    assert!(!out.status.success());
    let line = text(0.0)
        .lines()
        .position(|l| l.starts_with("steps = "))
        .unwrap()
        + 1;
    let duration = if test == "random" { 10 } else { 1 };
    assert!(
        err.contains(&format!(
            "{name}.toml:{line}: levels.steps[1] = [0, {duration}]: the {test} drive at 0.000 dB, nominal"
        )),
        "{err}"
    );
    assert!(err.contains("% over the limit"), "{err}");
    let scale = number_after(&err, "largest permissible scale: ");
    assert!(scale > 0.0 && scale < 1.0, "{scale}");
    let level = number_after(&err, "largest permissible level: ");
    // The level is the scale in dB, rounded down to 0.001 dB.
    assert!(
        (level - 20.0 * scale.log10()).abs() < 2e-3,
        "{level} vs {scale}"
    );
    std::fs::write(&p, text(level)).unwrap();
    let ok = check(&p);
    assert!(
        ok.status.success(),
        "{level} dB: {}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let stdout = String::from_utf8_lossy(&ok.stdout);
    assert!(stdout.contains("drive pre-check: the "), "{stdout}");
    let more = level + 20.0 * 1.001f64.log10();
    std::fs::write(&p, text(more)).unwrap();
    assert!(!check(&p).status.success(), "{more} dB passed");
    std::fs::write(&p, text(0.0)).unwrap();
    let tel = d.join("telemetry");
    let r = simulate(&SimOptions {
        test: Some(TestOptions {
            writer: shaketable_controller::report::test::write_spec,
            spec: p.clone(),
            frf: None,
            out: d.join("out"),
        }),
        telemetry: Some(tel.clone()),
        ..SimOptions::default()
    });
    let e = r.err().map(|e| e.to_string()).unwrap_or_default();
    assert!(
        e.contains("levels.steps[1] = [0, ") && e.contains("% over the limit"),
        "{e}"
    );
    let recorded = std::fs::read_dir(&tel).map(|it| it.count()).unwrap_or(0);
    assert_eq!(recorded, 0, "telemetry written: the run started");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_random_level_beyond_the_table_is_refused_by_check_and_simulate_before_anything_moves() {
    refused_before_anything_moves("rnd", &|db| random_text("rnd", 0.05, db), "random");
}

#[test]
fn a_sine_level_beyond_the_table_is_refused_by_check_and_simulate_before_anything_moves() {
    refused_before_anything_moves("sin", &|db| sine_text("sin", 3.0, db), "sine");
}

#[test]
fn the_shipped_tests_pass_the_drive_pre_check_and_print_their_margins() {
    for f in [
        "random-6dof",
        "random-correlated",
        "random-notch",
        "sine-6dof",
        "replicate-6dof",
    ] {
        let out = check(&repo().join(format!("configs/tests/{f}.toml")));
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{f}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let line = stdout
            .lines()
            .find(|l| l.starts_with("drive pre-check: "))
            .unwrap_or_else(|| panic!("{f}: {stdout}"));
        println!("{f}: {line}");
        let margin = number_after(line, "margin ");
        assert!(margin > 0.0 && margin < 100.0, "{f}: {margin}");
    }
}

#[test]
fn a_table_whose_frf_needs_more_drive_than_it_takes_is_refused_after_identification() {
    // A stored FRF in which z answers 0.25 of its drive (a table with a weak vertical, as
    // a weakened valve or a heavy payload make it): the nominal check passes, the drive
    // that FRF predicts (4× the nominal in z) is refused before the level schedule starts,
    // naming z, and no drive sample is played.
    let d = dir("frf");
    let p = d.join("weak.toml");
    std::fs::write(&p, random_text("weak", 0.004, 0.0)).unwrap();
    let out = check(&p);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{}", String::from_utf8_lossy(&out.stdout));
    let mut h = shaketable_vibration::spectral::CMatrix6::identity();
    h[(2, 2)] = shaketable_vibration::spectral::C::new(0.25, 0.0);
    let frf = shaketable_vibration::frf::Frf::constant(1000.0, 1024, (1.5, 80.0), h);
    let fp = d.join("frf.csv");
    std::fs::write(&fp, frf.to_csv()).unwrap();
    let r = simulate(&SimOptions {
        test: Some(TestOptions {
            writer: shaketable_controller::report::test::write_spec,
            spec: p.clone(),
            frf: Some(fp),
            out: d.join("out"),
        }),
        ..SimOptions::default()
    })
    .unwrap();
    let t = r.test.as_ref().expect("a test outcome");
    let e = t
        .result
        .as_ref()
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    println!("{e}");
    assert!(
        e.contains("weak.toml:")
            && e.contains(
                "levels.steps[1] = [0, 10]: the random drive the identified FRF predicts"
            )
            && e.contains("% over the limit")
            && e.contains("asks most of z: its drive is 4.000×")
            && e.contains("largest permissible level: "),
        "{e}"
    );
    assert_eq!(t.streamed, 0, "drive played before the refusal");
    let _ = std::fs::remove_dir_all(&d);
}
