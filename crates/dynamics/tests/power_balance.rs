//! Power balance along random smooth 6-DOF trajectories: the actuators' power Σ hᵢ·l̇ᵢ from
//! the Newton–Euler inverse dynamics equals dE/dt of the independently computed energy.
mod common;

use proptest::prelude::*;
use shaketable_dynamics::Dynamics;
use shaketable_testkit::strategies;

/// dE/dt by the fourth-order central difference of E(t) at step `h`.
fn energy_rate(d: &Dynamics, traj: &common::Trajectory, t: f64, h: f64) -> f64 {
    let e = |t: f64| {
        let (x, xd, _) = traj.at(t);
        d.energy(&x, &xd).unwrap().total()
    };
    (-e(t + 2.0 * h) + 8.0 * e(t + h) - 8.0 * e(t - h) + e(t - 2.0 * h)) / (12.0 * h)
}

/// Largest |Σ hᵢ·l̇ᵢ − dE/dt| / Σ|hᵢ·l̇ᵢ| over sample times of one trajectory.
fn worst_ratio(d: &Dynamics, traj: &common::Trajectory) -> f64 {
    let mut worst: f64 = 0.0;
    for k in 0..8 {
        let t = 0.05 + 0.137 * k as f64;
        let (x, xd, xdd) = traj.at(t);
        let id = d.inverse_dynamics(&x, &xd, &xdd).unwrap();
        let power = id.actuator_power();
        let scale: f64 = id
            .forces
            .iter()
            .zip(id.rates.iter())
            .map(|(h, v)| (h * v).abs())
            .sum();
        let de = energy_rate(d, traj, t, 1e-4);
        worst = worst.max((power - de).abs() / scale);
    }
    worst
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(strategies::cases(48)))]

    #[test]
    fn actuator_power_equals_energy_rate(traj in common::trajectory()) {
        let d = common::loaded();
        let r = worst_ratio(&d, &traj);
        prop_assert!(r <= 1e-6, "power balance off by {r:.3e} of Σ|h·l̇|");
    }

    #[test]
    fn actuator_power_equals_energy_rate_with_spinning_legs(traj in common::trajectory()) {
        // Axial inertias at their physical limit (2 × transverse): the U joints' axial spin
        // q̇₁·sin q₂ then carries enough power for the balance to see a missing spin term
        // (with the reference table's small axial inertias it stays below 1e-6).
        let d = Dynamics::with_payload(&common::spinning_legs(), common::rated_payload()).unwrap();
        let r = worst_ratio(&d, &traj);
        prop_assert!(r <= 1e-6, "power balance off by {r:.3e} of Σ|h·l̇|");
    }

    #[test]
    fn actuator_power_equals_energy_rate_bare_table(traj in common::trajectory()) {
        let d = Dynamics::new(&common::table()).unwrap();
        let r = worst_ratio(&d, &traj);
        prop_assert!(r <= 1e-6, "power balance off by {r:.3e} of Σ|h·l̇|");
    }
}

/// The figure the docs quote: the worst ratio over a fixed set of trajectories.
#[test]
fn power_balance_figure() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let d = common::loaded();
    let mut runner = TestRunner::deterministic();
    let mut worst: f64 = 0.0;
    for _ in 0..16 {
        let traj = common::trajectory()
            .new_tree(&mut runner)
            .unwrap()
            .current();
        worst = worst.max(worst_ratio(&d, &traj));
    }
    println!("power balance: worst |Σh·l̇ − dE/dt| / Σ|h·l̇| = {worst:.3e}");
    assert!(worst <= 1e-6);
}
