//! Workspace: Table 1 targets, limit attribution, Fig. 6 λ bound, serial/parallel parity.

use shaketable_kinematics::workspace::{self, SweepOptions, PAPER_TABLE_1};
use shaketable_kinematics::Table;

#[test]
fn table1_reaches_are_within_ten_percent_of_the_paper() {
    let t = Table::reference();
    let r = workspace::table1(&t, &SweepOptions::default());
    for (i, ax) in r.iter().enumerate() {
        for (side, reach, paper) in [
            ("min", &ax.min, PAPER_TABLE_1[i][0]),
            ("max", &ax.max, PAPER_TABLE_1[i][1]),
        ] {
            let rel = (reach.value - paper).abs() / paper.abs();
            assert!(
                rel <= 0.10,
                "{} {side}: {} vs paper {paper} ({:.1} %)",
                ax.axis,
                reach.value,
                rel * 100.0
            );
            assert_ne!(
                reach.limited_by, "none",
                "{} {side} must end at a limit",
                ax.axis
            );
        }
    }
}

#[test]
fn each_axis_ends_at_the_designed_limit() {
    let t = Table::reference();
    let r = workspace::table1(&t, &SweepOptions::default());
    let by = |i: usize| (r[i].min.limited_by.as_str(), r[i].max.limited_by.as_str());
    assert_eq!(by(0), ("crank_angle:T1", "crank_angle:T1"));
    assert_eq!(by(1), ("crank_angle:T3", "crank_angle:T3"));
    assert_eq!(by(2), ("stroke:S1", "stroke:S1"));
    assert_eq!(by(3), ("joint_tilt:T1", "joint_tilt:T1"));
    assert_eq!(by(4), ("joint_tilt:T3", "joint_tilt:T3"));
    assert_eq!(by(5), ("joint_tilt:T2", "joint_tilt:T1"));
}

#[test]
fn fig6_maps_stay_well_conditioned() {
    let t = Table::reference();
    let pos = workspace::position_map(&t, 0.25, 21);
    let ori = workspace::orientation_map(&t, 5f64.to_radians(), 21);
    for m in [&pos, &ori] {
        assert!(
            m.feasible_count() > m.values.len() / 2,
            "most of the map is feasible"
        );
        let max = m.max_feasible();
        assert!(max < 10.0, "λ max {max} over {:?}", m.axes);
        assert!(max >= 1.0);
    }
    let csv = pos.to_csv();
    assert!(csv.starts_with("x,y,lambda\n"));
    assert_eq!(csv.lines().count(), 1 + 21 * 21);
}

#[test]
fn a_collision_is_detected_and_named() {
    // Move T1's platform joint so its rod passes through S1's piston rod region: the sweep
    // must name the pair.
    let mut t = Table::reference();
    let legs = t.leg_states(&t.home()).unwrap();
    let (a, b, d) = t.closest_links(&legs);
    assert!(d > 0.0, "home is clear: {a:?} {b:?} {d}");
    t.clearance = d + t.clearance + 0.01;
    let v = t.check_pose(&t.home()).unwrap_err();
    let label = v.label().to_string();
    assert!(label.starts_with("collision:"), "{label}");
}

#[cfg(feature = "parallel")]
#[test]
fn parallel_and_serial_sweeps_are_identical() {
    use shaketable_kinematics::workspace::Exec;
    let t = Table::reference();
    let opts = SweepOptions {
        step_translation: 0.01,
        step_rotation: 0.002,
        ..SweepOptions::default()
    };
    assert_eq!(
        workspace::table1_with(&t, &opts, Exec::Serial),
        workspace::table1_with(&t, &opts, Exec::Parallel)
    );
    let fixed = shaketable_kinematics::Vector6::zeros();
    let a = workspace::condition_map(
        &t,
        [0, 1],
        [-0.2, 0.2],
        [-0.2, 0.2],
        15,
        fixed,
        Exec::Serial,
    );
    let b = workspace::condition_map(
        &t,
        [0, 1],
        [-0.2, 0.2],
        [-0.2, 0.2],
        15,
        fixed,
        Exec::Parallel,
    );
    assert_eq!(a.values.len(), b.values.len());
    for (x, y) in a.values.iter().zip(b.values.iter()) {
        assert!(x.to_bits() == y.to_bits(), "{x} vs {y}");
    }
    let lo = shaketable_kinematics::Vector6::new(-0.2, -0.2, -0.4, -0.06, -0.06, -0.12);
    assert_eq!(
        workspace::sweep_box(&t, &lo, &(-lo), 4, Exec::Serial),
        workspace::sweep_box(&t, &lo, &(-lo), 4, Exec::Parallel)
    );
}

#[test]
fn sweep_steps_and_map_grids_are_bounded_before_anything_is_allocated() {
    let opts = SweepOptions {
        step_translation: 1e-12,
        ..SweepOptions::default()
    };
    let e = opts.check().err();
    assert_eq!(
        e.map(|e| (e.field, e.value, e.min)),
        Some((
            "step_translation",
            1e-12,
            1.0 / workspace::MAX_SWEEP_STEPS as f64
        ))
    );
    assert_eq!(SweepOptions::default().check(), Ok(()));
    assert_eq!(
        workspace::check_map_grid("n", 1 << 32)
            .err()
            .map(|e| e.to_string()),
        Some("n = 4294967296: must be in [2, 1001]".to_string())
    );
    assert_eq!(workspace::check_map_grid("n", 41), Ok(()));
    assert!(workspace::check_map_grid("n", 1).is_err());
}

#[test]
fn a_bisection_tolerance_below_f64_resolution_still_ends() {
    // Before: `while |bad − good| > tolerance` never ended once the two were adjacent floats.
    let t = Table::reference();
    let opts = SweepOptions {
        tolerance: 1e-300,
        ..SweepOptions::default()
    };
    let tight = workspace::reach_side(&t, 0, 1.0, &opts);
    let normal = workspace::reach_side(&t, 0, 1.0, &SweepOptions::default());
    assert!(
        (tight.value - normal.value).abs() <= 1e-7,
        "{tight:?} {normal:?}"
    );
    assert_eq!(tight.limited_by, normal.limited_by);
}
