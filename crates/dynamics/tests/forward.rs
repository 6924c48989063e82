//! Forward dynamics: FD∘ID round trip, the mass matrix against the inverse dynamics'
//! acceleration dependence, and errors as values.
mod common;

use proptest::prelude::*;
use shaketable_dynamics::kinematics::pose::twist;
use shaketable_dynamics::kinematics::{PoseRates, Vector3, Vector6};
use shaketable_dynamics::motion::PlatformMotion;
use shaketable_dynamics::DynamicsError;
use shaketable_testkit::strategies;

/// ‖FD(x, ẋ, ID(x, ẋ, ẍ)) − ẍ‖ / max(1, ‖ẍ‖) for the translational and rotational parts.
fn round_trip(
    d: &shaketable_dynamics::Dynamics,
    x: &shaketable_dynamics::kinematics::Pose,
    xd: &Vector6,
    xdd: &Vector6,
) -> (f64, f64) {
    let h = d.inverse_dynamics(x, xd, xdd).unwrap().forces;
    let back = d.forward_dynamics(x, xd, &h).unwrap();
    let e = back - xdd;
    let lin = e.fixed_rows::<3>(0).norm() / xdd.fixed_rows::<3>(0).norm().max(1.0);
    let ang = e.fixed_rows::<3>(3).norm() / xdd.fixed_rows::<3>(3).norm().max(1.0);
    (lin, ang)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(strategies::cases(128)))]

    #[test]
    fn forward_of_inverse_returns_the_accelerations(
        pose in strategies::feasible_pose(common::table()),
        xd in strategies::rates(),
        xdd in strategies::accelerations(),
    ) {
        let d = common::loaded();
        let (lin, ang) = round_trip(&d, &pose, &xd, &xdd);
        prop_assert!(lin <= 1e-9, "translational round trip {lin:.3e}");
        prop_assert!(ang <= 1e-9, "rotational round trip {ang:.3e}");
    }

    #[test]
    fn mass_matrix_is_the_acceleration_dependence_of_the_inverse_dynamics(
        pose in strategies::feasible_pose(common::table()),
        xd in strategies::rates(),
    ) {
        // h(ξ̇) − h(0) = J_ξ⁻ᵀ M ξ̇ for every twist acceleration ξ̇: checked column by column.
        let d = common::loaded();
        let legs = d.table().leg_states(&pose).unwrap();
        let (v, w) = twist(&pose, &xd);
        let ts = d.task_space_at(&legs, &v, &w).unwrap();
        prop_assert!((ts.mass - ts.mass.transpose()).amax() <= 1e-9 * ts.mass.amax());
        prop_assert!(ts.mass.cholesky().is_some());
        for k in 0..6 {
            let mut xi = Vector6::zeros();
            xi[k] = 1.0;
            let pm = PlatformMotion {
                v,
                w,
                a: Vector3::new(xi[0], xi[1], xi[2]),
                dw: Vector3::new(xi[3], xi[4], xi[5]),
            };
            let h = d.inverse_dynamics_at(&legs, &pm).unwrap().forces;
            let col = ts.jacobian.transpose() * (h - ts.bias_forces);
            let err = (col - ts.mass.column(k)).amax();
            prop_assert!(err <= 1e-9 * ts.mass.amax(), "column {k} off by {err:.3e}");
        }
    }
}

/// The figures the docs quote.
#[test]
fn round_trip_figure() {
    use proptest::strategy::{Strategy, ValueTree};
    use proptest::test_runner::TestRunner;
    let d = common::loaded();
    let mut runner = TestRunner::deterministic();
    let s = (
        strategies::feasible_pose(common::table()),
        strategies::rates(),
        strategies::accelerations(),
    );
    let (mut lin, mut ang): (f64, f64) = (0.0, 0.0);
    for _ in 0..500 {
        let (x, xd, xdd) = s.new_tree(&mut runner).unwrap().current();
        let (l, a) = round_trip(&d, &x, &xd, &xdd);
        lin = lin.max(l);
        ang = ang.max(a);
    }
    println!("FD∘ID round trip: translational {lin:.3e}, rotational {ang:.3e}");
    assert!(lin <= 1e-9 && ang <= 1e-9);
}

#[test]
fn non_finite_forces_are_an_error() {
    let d = common::loaded();
    let home = d.table().home();
    let h = Vector6::new(f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0);
    assert_eq!(
        d.forward_dynamics(&home, &PoseRates::zeros(), &h),
        Err(DynamicsError::NonFinite)
    );
}

#[test]
fn static_forces_hold_the_platform_still() {
    let d = common::loaded();
    let home = d.table().home();
    let zero = PoseRates::zeros();
    let h = d.inverse_dynamics(&home, &zero, &zero).unwrap().forces;
    let a = d.forward_dynamics(&home, &zero, &h).unwrap();
    assert!(a.amax() <= 1e-12, "accelerations {a:?}");
    // One more kN on S1 lifts the platform: ż̈ > 0.
    let mut more = h;
    more[0] += 1000.0;
    assert!(d.forward_dynamics(&home, &zero, &more).unwrap()[2] > 0.0);
}
