//! Replication reported honestly and pre-checked before it moves the table: a
//! two-component record (x and y only, as every earthquake record without vertical) runs
//! and writes its summary and every figure with "n/a" for the DOFs it does not carry; a
//! record × 10 that the profile pre-check refuses is refused by `check --test` and by
//! `simulate --test` before anything moves (no telemetry record, no lifecycle); the
//! vm-random test, valid at the VM's 100 Hz, is refused by `check --test` at the default
//! 1 kHz in the file:line:field form instead of failing after identification moved the
//! table.
#![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use shaketable_controller::simulate::{simulate, SimOptions};
use shaketable_runtime::source::TestOptions;

mod cli;
use cli::repo;

fn dir(name: &str) -> PathBuf {
    cli::fresh_dir("twr", name)
}

/// The shipped 6-DOF record's data rows, split into columns.
fn record_rows() -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(repo().join("configs/profiles/records/synthetic-6dof.csv"))
        .unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("time"))
        .map(|l| {
            l.split(',')
                .map(|c| c.trim().parse::<f64>().unwrap())
                .collect()
        })
        .collect()
}

/// A replication test file over `rec.csv` with `extra` in `[replication]`.
fn test_file(d: &Path, name: &str, record: &str, extra: &str) -> PathBuf {
    let p = d.join(format!("{name}.toml"));
    std::fs::write(
        &p,
        format!(
            "schema_version = 1\nname = \"{name}\"\ntype = \"replication\"\n\
             [identification]\nframe = 1024\nband = [1.0, 80.0]\naverages = 24\n\
             translation_psd_g2 = 1.25e-4\nrotation_psd = 3.1e-3\n\
             [replication]\nfile = \"{record}\"\ntranslation_unit = \"g\"\n\
             band = [1.5, 30.0]\nalpha = 0.8\niterations = 4\ntarget = 0.10\n{extra}"
        ),
    )
    .unwrap();
    p
}

/// The shipped record with every value × `k`, as `name`.
fn scaled_record(d: &Path, name: &str, k: f64) {
    let mut s = String::from("time,x,y,z,roll,pitch,yaw\n");
    for r in record_rows() {
        s.push_str(&format!("{}", r[0]));
        for v in &r[1..] {
            s.push_str(&format!(",{}", v * k));
        }
        s.push('\n');
    }
    std::fs::write(d.join(name), s).unwrap();
}

#[test]
fn a_two_component_record_runs_and_reports_every_figure_with_na_for_the_missing_dofs() {
    let d = dir("two");
    let mut s = String::from("time,ax_g,ay_g\n");
    for r in record_rows() {
        s.push_str(&format!("{},{},{}\n", r[0], r[1], r[2]));
    }
    std::fs::write(d.join("xy.csv"), s).unwrap();
    let p = test_file(&d, "two-component", "xy.csv", "columns = [\"x\", \"y\"]\n");
    let spec = shaketable_vibration::spec::load(&p, 1000.0).unwrap();
    let out = d.join("out");
    let md = shaketable_controller::report::test::run_spec(&spec, &out, None).unwrap();
    println!("{md}");
    for dof in ["z", "roll", "pitch", "yaw"] {
        assert!(
            md.contains(&format!("| {dof} | n/a (no reference")),
            "{dof} not n/a:\n{md}"
        );
    }
    assert!(md.contains("| x | ") && md.contains("| y | "), "{md}");
    assert!(md.contains("full measured band** 0.1–250 Hz"), "{md}");
    for f in [
        "replication-error.csv",
        "replication-error.png",
        "replication-time.csv",
        "replication-time.png",
        "replication-srs.csv",
        "replication-srs.png",
    ] {
        let p = out.join("two-component").join(f);
        assert!(
            p.metadata().map(|m| m.len() > 0).unwrap_or(false),
            "{f} not written"
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_record_beyond_the_table_is_refused_by_check_test_and_by_simulate_before_anything_moves() {
    let d = dir("x3");
    scaled_record(&d, "x3.csv", 10.0);
    scaled_record(&d, "x1.csv", 1.0);
    let bad = test_file(&d, "x3", "x3.csv", "");
    let good = test_file(&d, "x1", "x1.csv", "");
    // The record as shipped passes `check --test`; × 10 it is refused, naming the test file,
    // the field, the breach with its margin and the largest scale that would pass.
    let check = |p: &Path| {
        Command::new(cli::bin())
            .args(["check", "--test"])
            .arg(p)
            .output()
            .unwrap()
    };
    let ok = check(&good);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let out = check(&bad);
    let err = String::from_utf8_lossy(&out.stderr);
    println!("{err}");
    assert!(!out.status.success());
    assert!(
        err.contains("x3.toml") && err.contains("replication.file = \"x3.csv\""),
        "{err}"
    );
    assert!(err.contains("% over the limit"), "{err}");
    let scale: f64 = err
        .split("largest permissible scale: ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no scale in: {err}"));
    // × 10 fails and × 1 passes: the largest scale lies between 1/10 and 1 of × 10 (the
    // shipped record passes up to × 6.03 on the bare table, docs/vibration.md).
    assert!(scale > 0.1 && scale < 1.0, "{scale}");
    // `simulate --test` refuses it in its set-up, before the loop starts: no telemetry was
    // opened, so not one cycle (no lifecycle state, no motion) was recorded.
    let tel = d.join("telemetry");
    let r = simulate(&SimOptions {
        test: Some(TestOptions {
            writer: shaketable_controller::report::test::write_spec,
            spec: bad.clone(),
            frf: None,
            out: d.join("out"),
        }),
        telemetry: Some(tel.clone()),
        ..SimOptions::default()
    });
    let e = r.err().map(|e| e.to_string()).unwrap_or_default();
    assert!(
        e.contains("replication.file = \"x3.csv\"") && e.contains("at t = "),
        "{e}"
    );
    let recorded = std::fs::read_dir(&tel).map(|it| it.count()).unwrap_or(0);
    assert_eq!(recorded, 0, "telemetry written: the run started");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn vm_random_is_refused_by_check_test_at_1_khz_and_accepted_at_the_vm_rate() {
    let spec = repo().join("configs/tests/vm-random.toml");
    let out = Command::new(cli::bin())
        .args(["check", "--test"])
        .arg(&spec)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    println!("{err}");
    assert!(!out.status.success());
    // file:line: field = value: the rule.
    let line = std::fs::read_to_string(&spec)
        .unwrap()
        .lines()
        .position(|l| l.starts_with("band = [2.0, 10.0]"))
        .unwrap()
        + 1;
    assert!(
        err.contains(&format!("vm-random.toml:{line}: random.band = [2, 10]"))
            && err.contains("3.906 Hz resolution")
            && err.contains("at least 5"),
        "{err}"
    );
    // At the VM deployment's 100 Hz the same file is valid.
    let s = shaketable_vibration::spec::load(&spec, 100.0);
    assert!(s.is_ok(), "{:?}", s.err());
}
