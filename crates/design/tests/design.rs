//! The design kernels against independent checks: the family reproduces its base table,
//! the force and flow rules equal brute force over every sign pattern, reach is the CLI's
//! sweep, bad vectors and bad study files are named, serial and parallel batches agree.

use shaketable_design::eval::{footprint_height, peak_flow_at, peak_force_at};
use shaketable_design::family::{self, KNOBS};
use shaketable_design::study::unit_samples;
use shaketable_design::{evaluate, evaluate_batch, evaluate_table, Exec, Study};
use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::motion::PlatformMotion;
use shaketable_dynamics::{Dynamics, Vector6};
use shaketable_kinematics::config::TableConfig;
use shaketable_kinematics::workspace::{self, SweepOptions};
use shaketable_kinematics::PoseRates;
use std::path::Path;

fn ci_text() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/studies/ci.toml"
    ))
    .unwrap()
}

fn ci() -> Study {
    Study::from_path(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/studies/ci.toml"
    )))
    .unwrap()
}

fn defaults_vector(s: &Study) -> Vec<f64> {
    s.parameters
        .iter()
        .map(|p| s.defaults[KNOBS.iter().position(|k| *k == p.knob).unwrap()])
        .collect()
}

#[test]
fn the_family_at_the_base_values_is_the_base_table() {
    let s = ci();
    let f = family::table_file(&s.base.file, &s.defaults);
    let b = &s.base.file;
    let close = |a: &[f64; 3], b: &[f64; 3], what: &str| {
        for i in 0..3 {
            assert!((a[i] - b[i]).abs() < 1e-6, "{what}: {a:?} vs {b:?}");
        }
    };
    for i in 0..3 {
        close(
            &f.straight[i].base_joint,
            &b.straight[i].base_joint,
            "base_joint",
        );
        close(
            &f.straight[i].platform_joint,
            &b.straight[i].platform_joint,
            "platform_joint",
        );
        let (t, r) = (&f.bell_crank[i], &b.bell_crank[i]);
        close(&t.crank_pivot, &r.crank_pivot, "crank_pivot");
        close(&t.crank_axis, &r.crank_axis, "crank_axis");
        close(&t.cylinder_pin, &r.cylinder_pin, "cylinder_pin");
        close(&t.rod_pin, &r.rod_pin, "rod_pin");
        close(&t.cylinder_base, &r.cylinder_base, "cylinder_base");
        close(&t.platform_joint, &r.platform_joint, "platform_joint");
        close(&t.crank.com, &r.crank.com, "crank.com");
        assert_eq!((t.theta_min, t.theta_max), (r.theta_min, r.theta_max));
    }
    assert_eq!(f.platform.home, b.platform.home);
}

#[test]
fn a_candidate_table_round_trips_and_scores_like_the_reference() {
    let s = ci();
    let x = defaults_vector(&s);
    let c = s.candidate(&x).unwrap();
    let again = TableConfig::from_toml_str(&c.toml).unwrap();
    assert_eq!(again.table, c.config.table, "the TOML text is the table");
    let e = evaluate(&s, &x);
    let r = evaluate_table(&s, &s.base);
    assert!(e.valid && r.valid, "{}", e.reason);
    for a in 0..6 {
        for k in 0..2 {
            assert!(
                (e.reach[a][k] - r.reach[a][k]).abs() < 1e-4,
                "{a} {k}: {} vs {}",
                e.reach[a][k],
                r.reach[a][k]
            );
        }
    }
    assert!((e.footprint - r.footprint).abs() < 1e-5);
    // Reach is the CLI's Table 1 sweep (parallel there, serial here): identical.
    let t1 = workspace::table1_with(&s.base.table, &SweepOptions::default(), Exec::Parallel);
    for a in 0..6 {
        assert_eq!(r.reach[a], [t1[a].min.value, t1[a].max.value]);
    }
    // Table 1 of the paper is reached by the reference table.
    assert!(
        r.reach[0][1] >= 0.25 && r.reach[2][1] >= 0.5,
        "{:?}",
        r.reach
    );
}

#[test]
fn the_force_and_flow_rules_equal_brute_force_over_every_sign_pattern() {
    let s = ci();
    let t = &s.base.table;
    let d = Dynamics::with_payload(t, s.envelope.payload).unwrap();
    let h = Hydraulics::from_config(&s.base).unwrap();
    let area: [f64; 6] = core::array::from_fn(|i| h.cylinders[i].area_a.max(h.cylinders[i].area_b));
    let acc = s.envelope.peak_acceleration;
    let vel = s.envelope.peak_velocity;
    for u in unit_samples(8).iter().skip(60).take(12) {
        let pose = t
            .home()
            .offset(&(s.required.half_widths * 0.3).component_mul(u));
        let legs = t.check_pose(&pose).unwrap();
        let fast = peak_force_at(&d, &pose, &legs, &acc).unwrap();
        let flow = peak_flow_at(t, &legs, &vel, &area);
        let (mut brute_f, mut brute_q) = (0.0f64, 0.0f64);
        for sigma in 0..64u32 {
            let sg = Vector6::from_fn(|i, _| if sigma & (1 << i) != 0 { 1.0 } else { -1.0 });
            let a: PoseRates = acc.component_mul(&sg);
            let pm = PlatformMotion::from_pose_rates(&pose, &PoseRates::zeros(), &a);
            let f = d.inverse_dynamics_at(&legs, &pm).unwrap().forces;
            brute_f = brute_f.max(f.amax());
            let rates = t.jacobian(&legs) * vel.component_mul(&sg);
            for i in 0..6 {
                brute_q = brute_q.max(rates[i].abs() * area[i]);
            }
        }
        assert!(
            (fast - brute_f).abs() <= 1e-9 * brute_f,
            "{fast} vs {brute_f}"
        );
        assert!(
            (flow - brute_q).abs() <= 1e-12 * brute_q,
            "{flow} vs {brute_q}"
        );
    }
}

#[test]
fn footprint_is_the_bounding_rectangle_of_the_stated_points() {
    let t = TableConfig::reference().table;
    let (a, h) = footprint_height(&t);
    // Reference: cranks' pivots at x = −2.1 and y = −2.1; platform corners at ±0.9.
    assert!((a - (0.9 + 2.1) * (0.9 + 2.1)).abs() < 1e-9, "{a}");
    // Rod pins at 2.55 m; platform top at 2.55 + 0.15.
    assert!((h - 2.70).abs() < 1e-9, "{h}");
}

#[test]
fn bad_vectors_get_their_reason() {
    let s = ci();
    let mut x = defaults_vector(&s);
    assert!(evaluate(&s, &x[..3]).reason.starts_with("dimension:"));
    x[0] = f64::NAN;
    assert!(evaluate(&s, &x).reason.starts_with("non_finite:"));
    x[0] = 9.0;
    let e = evaluate(&s, &x);
    assert!(e.reason.starts_with("out_of_bounds:"), "{}", e.reason);
    assert!(!e.valid && e.peak_force.is_nan());
    // A stroke shorter than the straights' length at home: the table validator's reason.
    let text = ci_text().replace(
        "sets = \"straight.platform_radius\"\nbounds = [0.5, 0.7]",
        "sets = \"straight.length_max\"\nbounds = [1.6, 2.6]",
    );
    let dir = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/studies"
    ));
    let s = Study::from_toml_str(&text, "ci.toml", dir).unwrap();
    let mut y = defaults_vector(&s);
    y[5] = 1.7;
    let e = evaluate(&s, &y);
    assert!(!e.valid, "{e:?}");
    assert!(e.reason.starts_with("home_infeasible:"), "{}", e.reason);
    assert!(e.reason.contains("stroke:S1"), "{}", e.reason);
    assert!(e.reason.contains("S1"), "{}", e.reason);
}

#[test]
fn serial_and_parallel_batches_are_identical() {
    let s = ci();
    let mut xs = Vec::new();
    for k in 0..4 {
        for (i, p) in s.parameters.iter().enumerate() {
            let f = ((k * 7 + i * 3) % 5) as f64 / 4.0;
            xs.push(p.lower + f * (p.upper - p.lower));
        }
    }
    assert_eq!(
        evaluate_batch(&s, &xs, Exec::Serial),
        evaluate_batch(&s, &xs, Exec::Parallel)
    );
}

#[test]
fn study_errors_name_file_line_field_value_and_range() {
    let text = ci_text();
    let dir = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/studies"
    ));
    let bad = text.replace("bounds = [1.9, 2.3]", "bounds = [1.9, 9.0]");
    let e = Study::from_toml_str(&bad, "ci.toml", dir).unwrap_err();
    assert_eq!(e.field, "family.parameter[0].bounds");
    assert_eq!(e.line, Some(15), "{e}");
    assert!(e.to_string().contains("[0.5, 5]"), "{e}");
    let bad = text.replace("population = 16", "population = 1");
    let e = Study::from_toml_str(&bad, "ci.toml", dir).unwrap_err();
    assert_eq!(e.field, "search.population");
    assert!(e.to_string().starts_with("ci.toml:"), "{e}");
    assert!(
        e.to_string()
            .contains("= 1: must be an integer in [2, 10000]"),
        "{e}"
    );
    let bad = text.replace("population = 16", "population = \"16\"");
    let e = Study::from_toml_str(&bad, "ci.toml", dir).unwrap_err();
    assert_eq!(e.field, "search.population", "{e}");
    let bad = text.replace("sets = \"crank.rod_arm\"", "sets = \"crank.rod_arms\"");
    let e = Study::from_toml_str(&bad, "ci.toml", dir).unwrap_err();
    assert_eq!(e.field, "family.parameter[2].sets", "{e}");
}

#[test]
fn every_shipped_study_validates() {
    let dir = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/studies"
    ));
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let s = Study::from_path(&p).unwrap_or_else(|e| panic!("{e}"));
            assert!(s.robustness.is_some(), "{}", p.display());
            n += 1;
        }
    }
    assert!(n >= 2);
}
