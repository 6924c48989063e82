//! Vibration tests run live through the whole runtime (`shaketable simulate --test`): the
//! test controller on its own thread, drives and responses through the lock-free link, the
//! set-point through the lifecycle, limiter and watchdogs, every measurement over the CAN
//! codecs on the in-memory bus (angular accelerations and specimen channels on the sensor
//! node's TPDO2) from the simulated table with the rated 1 t payload.

use std::path::{Path, PathBuf};

use shaketable_controller::simulate::{simulate, RunReport, SimOptions};
use shaketable_runtime::source::{PreparedTest, TestOptions};
use shaketable_sim::nodes::{FaultAt, FaultKind};

mod cli;

fn dir(name: &str) -> PathBuf {
    cli::fresh_dir("live", name)
}

/// The default deployment with the rated payload in the controller's model and on the table.
fn deployment(d: &Path) -> PathBuf {
    let p = d.join("deployment.toml");
    let text = format!(
        "{}\n[controller.payload]\nmass = 1000.0\ncom = [0.3, 0.0, 0.4]\nsize = [0.8, 0.8, 0.8]\n",
        shaketable_runtime::deployment::DEFAULT_DEPLOYMENT
    );
    std::fs::write(&p, text).unwrap();
    p
}

/// A short random test on all six DOFs (1024-point frames, ±3 dB tolerance) with `extra`
/// appended (tolerance overrides, limits).
fn random_spec(d: &Path, name: &str, tolerance: &str, extra: &str) -> PathBuf {
    let p = d.join(format!("{name}.toml"));
    let mut text = format!(
        "schema_version = 1\nname = \"{name}\"\ntype = \"random\"\n\
         [identification]\nframe = 1024\nband = [1.5, 80.0]\naverages = 24\n\
         translation_psd_g2 = 1.25e-4\nrotation_psd = 3.1e-3\n\
         [levels]\nsteps = [[-6.0, 6.0], [0.0, 30.0]]\nramp_s = 0.5\nabort_ramp_s = 0.5\n\
         [random]\nframe = 1024\nband = [5.0, 40.0]\nsettle_frames = 6\n\
         [random.tolerance]\n{tolerance}\n"
    );
    for (dof, psd) in [
        ("x", 0.002),
        ("y", 0.002),
        ("z", 0.002),
        ("roll", 0.05),
        ("pitch", 0.05),
        ("yaw", 0.05),
    ] {
        text.push_str(&format!(
            "[[random.reference]]\ndof = \"{dof}\"\npsd = [[5.0, {psd}], [40.0, {psd}]]\n"
        ));
    }
    text.push_str(extra);
    std::fs::write(&p, text).unwrap();
    p
}

fn run(d: &Path, spec: &Path, faults: Vec<FaultAt>) -> RunReport {
    simulate(&SimOptions {
        deployment: Some(deployment(d)),
        test: Some(TestOptions {
            writer: shaketable_controller::report::test::write_spec,
            spec: spec.to_path_buf(),
            frf: None,
            out: d.join("out"),
        }),
        faults,
        ..SimOptions::default()
    })
    .unwrap()
}

#[test]
fn random_test_runs_live_through_the_runtime_within_3_db() {
    let d = dir("random");
    let spec = random_spec(&d, "live-random", "", "");
    let r = run(&d, &spec, Vec::new());
    println!("{}", r.text);
    assert_eq!(r.final_state, "finalized");
    assert_eq!(r.cause.as_deref(), Some("profile_end"));
    let t = r.test.as_ref().unwrap();
    let res = t.result.as_ref().unwrap();
    assert_eq!(res.abort, None);
    assert!(
        res.figure <= 3.0,
        "largest line deviation {:.2} dB",
        res.figure
    );
    assert_eq!(t.late, 0, "no drive sample may be missing");
    assert!(t.streamed > 40_000, "{} samples streamed", t.streamed);
    assert_eq!(r.clipped, 0, "the limiter had to clip");
    for f in ["frf.csv", "random-psd.csv"] {
        assert!(
            d.join("out/live-random").join(f).exists(),
            "{f} not written"
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_plant_change_that_breaks_an_abort_limit_ramps_down_and_stops_the_run() {
    let d = dir("abort");
    // Qualification-style limits (±3 dB lines, ±1.5 dB RMS): the run without a plant change
    // completes; with the valves losing half their gain 35 s in (the full level), the test
    // aborts, ramps its drive down and the run stops in a controlled way.
    let limits = "warning_db = 1.5\nabort_db = 3.0\nrms_abort_db = 1.5\nabort_lines_fraction = 0.1";
    let spec = random_spec(&d, "live-abort", limits, "");
    let clean = run(&d, &spec, Vec::new());
    assert_eq!(
        clean.cause.as_deref(),
        Some("profile_end"),
        "{}",
        clean.text
    );
    let r = run(
        &d,
        &spec,
        vec![FaultAt {
            at: 35.0,
            kind: FaultKind::ValveGain(0.5),
        }],
    );
    println!("{}", r.text);
    assert_eq!(r.final_state, "finalized", "a controlled stop, not a fault");
    assert_eq!(r.cause.as_deref(), Some("test_abort"));
    let t = r.test.as_ref().unwrap();
    let res = t.result.as_ref().unwrap();
    let (dof, why) = res.abort.clone().unwrap();
    assert!(dof.is_some_and(|d| d < 6), "{why}");
    assert!(
        t.streamed < clean.test.as_ref().unwrap().streamed,
        "the test stopped early"
    );
    assert_eq!(r.clipped, 0);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_limit_channel_the_sensor_node_does_not_carry_is_refused_by_name() {
    let d = dir("channels");
    let spec = random_spec(
        &d,
        "live-channels",
        "",
        "[[limit]]\nchannel = 5\ndof = \"x\"\npsd = [[1.0, 0.01], [100.0, 0.01]]\n",
    );
    let e = PreparedTest::load(
        &TestOptions {
            writer: shaketable_controller::report::test::write_spec,
            spec,
            frf: None,
            out: d.join("out"),
        },
        1000.0,
        4,
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("limit[0].channel = 5"), "{e}");
    assert!(e.contains("specimen_channels"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn notching_runs_live_on_a_specimen_channel_of_the_sensor_node() {
    let d = dir("notch");
    let extra = "[[limit]]\nchannel = 0\nname = \"specimen\"\ndof = \"x\"\n\
                 psd = [[1.0, 0.006], [100.0, 0.006]]\n\
                 simulated_resonance = { frequency = 18.0, damping = 0.05 }\n";
    let spec = random_spec(&d, "live-notch", "", extra);
    let r = run(&d, &spec, Vec::new());
    println!("{}", r.text);
    assert_eq!(r.cause.as_deref(), Some("profile_end"));
    let res = r.test.as_ref().unwrap().result.as_ref().unwrap();
    assert_eq!(res.abort, None);
    // The specimen channel reached the controller over the sensor node's TPDO2: the x
    // reference is notched at the resonance (the summary's "deepest notch" column).
    let line = res
        .summary
        .lines()
        .find(|l| l.starts_with("| x |"))
        .unwrap();
    let notch: f64 = line
        .trim_end_matches(" |")
        .rsplit("| ")
        .next()
        .and_then(|c| c.trim_end_matches(" dB").parse().ok())
        .unwrap_or_else(|| panic!("no notch in {line:?}"));
    assert!(notch < -6.0, "deepest notch {notch} dB: {line}");
    let _ = std::fs::remove_dir_all(&d);
}
