//! Time-history replication end to end: a recorded 3-component acceleration record (CSV, g)
//! through the profile's processing (band-pass, double integration with baseline correction),
//! the pre-check, and the closed loop on the simulated table.

use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::Dynamics;
use shaketable_kinematics::{Pose, Table};
use shaketable_motion::control::{build_controller, ControllerConfig, Law};
use shaketable_motion::io::CommandMode;
use shaketable_motion::precheck::precheck;
use shaketable_motion::profile;
use shaketable_sim::run::run_closed_loop;
use shaketable_sim::{metrics, SensorModel, SimPlant};
use std::path::Path;

const G: f64 = 9.80665;

fn profile_path() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/profiles/replicate-quake.toml")
}

/// Peak |a| of one column of the shipped record, m/s².
fn record_peak(column: usize) -> f64 {
    let csv = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs/profiles/records/synthetic-quake.csv");
    let text = std::fs::read_to_string(csv).unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("time"))
        .map(|l| {
            l.split(',')
                .nth(column)
                .unwrap()
                .parse::<f64>()
                .unwrap()
                .abs()
                * G
        })
        .fold(0.0, f64::max)
}

#[test]
fn recorded_time_history_is_processed_prechecked_and_tracked() {
    let table = Table::reference();
    let traj = profile::load(&profile_path(), table.home().to_vector()).unwrap();
    assert!((traj.duration() - 8.0).abs() < 1e-9);

    // Processing: the displacement and velocity come back to rest at the end (baseline
    // correction), and the band-passed acceleration keeps most of the record's peak.
    let (x_end, v_end, _) = traj.offsets(traj.duration());
    for d in 0..3 {
        assert!(
            x_end[d].abs() < 1e-4,
            "DOF {d} ends {:.2e} m off home",
            x_end[d]
        );
        assert!(
            v_end[d].abs() < 1e-3,
            "DOF {d} ends moving at {:.2e} m/s",
            v_end[d]
        );
    }
    for (d, col) in [(0usize, 1usize), (1, 2), (2, 3)] {
        let peak = (0..8000)
            .map(|k| traj.offsets(k as f64 * 1e-3).2[d].abs())
            .fold(0.0, f64::max);
        let rec = record_peak(col);
        assert!(
            peak > 0.7 * rec && peak < 1.3 * rec,
            "DOF {d}: processed peak {peak:.3} m/s² vs record {rec:.3} m/s²"
        );
    }

    // Pre-check passes on the bare table.
    let dynamics = Dynamics::new(&table).unwrap();
    let hyd = Hydraulics::reference().unwrap();
    precheck(&traj, &dynamics, &hyd, "replicate-quake.toml", 1e-3).unwrap();

    // Closed loop, computed torque, bare table: the platform replicates the displacement.
    let cfg = ControllerConfig {
        law: Law::ComputedTorque,
        ..ControllerConfig::default()
    };
    let mut ctrl = build_controller(&cfg, &table, &hyd, CommandMode::Spool).unwrap();
    let home = Pose::from_vector(&traj.home());
    let mut plant = SimPlant::new(dynamics, hyd, &home, SensorModel::default()).unwrap();
    let rec = run_closed_loop(&mut ctrl, &mut plant, &traj, 1e-3, CommandMode::Spool).unwrap();
    let t = metrics::tracking(&rec.reference, &rec.actual);
    let n = t.normalised();
    for (d, v) in n.iter().enumerate().take(3) {
        assert!(
            *v < 0.1,
            "DOF {d}: replication RMS error {v:.4} of the reference RMS"
        );
    }
}
