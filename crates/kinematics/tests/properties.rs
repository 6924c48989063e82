//! Property tests of IK, J, J̇·ẋ, crank rates and FK against finite differences and each other.

mod common;

use approx::assert_relative_eq;
use common::*;
use proptest::prelude::*;
use shaketable_kinematics::{FkOptions, Matrix6, Pose, Table, Vector6};
use shaketable_testkit::strategies::{accelerations, cases, feasible_pose, rates};

fn table() -> Table {
    Table::reference()
}

/// Central-difference Jacobian of the actuator lengths in pose coordinates.
fn fd_jacobian(t: &Table, x: &Vector6, h: f64) -> Matrix6 {
    let mut j = Matrix6::zeros();
    for c in 0..6 {
        let mut xp = *x;
        let mut xm = *x;
        xp[c] += h;
        xm[c] -= h;
        j.set_column(c, &((lengths(t, &xp) - lengths(t, &xm)) / (2.0 * h)));
    }
    j
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases(256)))]

    #[test]
    fn fk_of_ik_returns_the_pose(pose in feasible_pose(table())) {
        let t = table();
        let l = t.ik(&pose).unwrap().lengths;
        // From home (cold) and from a nearby previous pose (warm).
        for guess in [t.home(), pose.offset(&Vector6::repeat(1e-3))] {
            let sol = t.fk(&l, &guess, &FkOptions::default()).unwrap();
            let e = sol.pose.to_vector() - pose.to_vector();
            prop_assert!(e.fixed_rows::<3>(0).amax() < 1e-9, "position error {e}");
            prop_assert!(e.fixed_rows::<3>(3).amax() < 1e-9, "angle error {e}");
        }
    }

    #[test]
    fn analytic_jacobian_matches_central_differences(pose in feasible_pose(table())) {
        let t = table();
        let legs = t.leg_states(&pose).unwrap();
        let j = t.jacobian(&legs);
        let fd = fd_jacobian(&t, &pose.to_vector(), 1e-6);
        let rel = (j - fd).norm() / j.norm();
        prop_assert!(rel < 1e-6, "‖ΔJ‖/‖J‖ = {rel:e}");
    }

    #[test]
    fn jdot_xdot_matches_central_differences(pose in feasible_pose(table()), xd in rates()) {
        let t = table();
        let h = 1e-6;
        let x = pose.to_vector();
        let jp = t.jacobian(&t.leg_states(&Pose::from_vector(&(x + xd * h))).unwrap());
        let jm = t.jacobian(&t.leg_states(&Pose::from_vector(&(x - xd * h))).unwrap());
        let fd = (jp - jm) / (2.0 * h) * xd;
        let an = t.jacobian_dot_times_rates(&t.leg_states(&pose).unwrap(), &xd);
        let scale = (t.jacobian(&t.leg_states(&pose).unwrap()).norm() * xd.norm() * xd.norm()).max(1e-12);
        prop_assert!((an - fd).norm() / scale < 1e-6, "J̇ẋ {an} vs fd {fd}");
    }

    #[test]
    fn leg_accelerations_are_j_xdd_plus_jdot_xd(pose in feasible_pose(table()), xd in rates(), xdd in accelerations()) {
        let t = table();
        let legs = t.leg_states(&pose).unwrap();
        let acc = t.leg_accelerations(&legs, &xd, &xdd);
        let j = t.jacobian(&legs);
        let expect = j * xdd + t.jacobian_dot_times_rates(&legs, &xd);
        prop_assert!((acc.lengths - expect).amax() < 1e-9 * (1.0 + expect.amax()));
        prop_assert!((acc.rates.lengths - j * xd).amax() < 1e-12 * (1.0 + xd.amax()));
    }

    #[test]
    fn crank_rates_match_central_differences(pose in feasible_pose(table()), xd in rates()) {
        let t = table();
        let h = 1e-6;
        let x = pose.to_vector();
        let th = |x: Vector6| {
            let l = t.leg_states(&Pose::from_vector(&x)).unwrap();
            nalgebra::Vector3::new(l.bell_crank[0].theta, l.bell_crank[1].theta, l.bell_crank[2].theta)
        };
        let fd = (th(x + xd * h) - th(x - xd * h)) / (2.0 * h);
        let legs = t.leg_states(&pose).unwrap();
        let an = t.crank_rate_jacobian(&legs) * xd;
        let r = t.leg_rates(&legs, &xd);
        prop_assert!((an - fd).amax() < 1e-7, "θ̇ {an} vs {fd}");
        for i in 0..3 {
            prop_assert!((r.crank[i] - an[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn crank_angle_satisfies_the_rod_constraint(pose in feasible_pose(table())) {
        let t = table();
        let legs = t.leg_states(&pose).unwrap();
        for (leg, st) in t.bell_crank.iter().zip(legs.bell_crank.iter()) {
            let c2 = leg.rod_pin_at(st.theta);
            let gap = (st.platform_joint - c2).norm() - leg.rod_length;
            prop_assert!(gap.abs() < 1e-12, "rod constraint off by {gap:e} m");
            let c1 = leg.cylinder_pin_at(st.theta);
            prop_assert!(((c1 - leg.cylinder_base).norm() - st.length).abs() < 1e-12);
        }
    }

    #[test]
    fn twist_jacobian_times_jm_is_the_paper_j(pose in feasible_pose(table())) {
        let t = table();
        let legs = t.leg_states(&pose).unwrap();
        let jm = shaketable_kinematics::pose::pose_rate_to_twist(&pose.angles);
        assert_relative_eq!(t.jacobian_twist(&legs) * jm, t.jacobian(&legs), epsilon = 1e-13);
    }
}

#[test]
fn straight_lengths_match_eq_5_at_home() {
    let t = table();
    let ik = t.ik(&t.home()).unwrap();
    for (i, leg) in t.straight.iter().enumerate() {
        let b = t.home().position + t.home().rotation() * leg.platform_joint;
        assert_relative_eq!(ik.lengths[i], (b - leg.base_joint).norm(), epsilon = 1e-15);
    }
    for th in ik.crank_angles {
        assert!(
            th.abs() < 1e-12,
            "reference cranks sit at θ = 0 at home, got {th}"
        );
    }
}

#[test]
fn fk_reports_non_convergence_with_iterations_and_residual() {
    let t = table();
    // Lengths no pose can produce: S1 far beyond what the others allow.
    let mut l = t.ik(&t.home()).unwrap().lengths;
    l[0] += 5.0;
    let opts = FkOptions {
        max_iterations: 8,
        ..FkOptions::default()
    };
    match t.fk(&l, &t.home(), &opts) {
        Err(shaketable_kinematics::FkError::NotConverged {
            iterations,
            residual,
        }) => {
            assert!((1..=8).contains(&iterations));
            assert!(residual > 1e-3);
        }
        Err(shaketable_kinematics::FkError::Ik(_))
        | Err(shaketable_kinematics::FkError::Singular { .. }) => {}
        other => panic!("expected a typed failure, got {other:?}"),
    }
    let mut bad = l;
    bad[2] = f64::NAN;
    assert_eq!(
        t.fk(&bad, &t.home(), &opts),
        Err(shaketable_kinematics::FkError::NonFiniteLengths)
    );
}

#[test]
fn ik_errors_name_the_actuator_and_the_reason() {
    use shaketable_kinematics::{Actuator, IkErrorKind};
    let t = table();
    // Heave beyond the straight strokes.
    let e = t
        .ik(&t.home().offset(&Vector6::new(0.0, 0.0, 0.6, 0.0, 0.0, 0.0)))
        .unwrap_err();
    assert_eq!(e.actuator, Actuator::S1);
    assert!(matches!(e.kind, IkErrorKind::StrokeExceeded { .. }));
    assert!(e.to_string().contains("S1") && e.to_string().contains("stroke"));
    // x beyond the crank range of T1.
    let e = t
        .ik(&t.home().offset(&Vector6::new(0.3, 0.0, 0.0, 0.0, 0.0, 0.0)))
        .unwrap_err();
    assert_eq!(e.actuator, Actuator::T1);
    assert!(matches!(e.kind, IkErrorKind::CrankAngleOutOfRange { .. }));
    assert!(e.margin() > 0.0);
    // y so far that T3's rod cannot reach.
    let e = t
        .ik(&t.home().offset(&Vector6::new(0.0, 2.0, 0.0, 0.0, 0.0, 0.0)))
        .unwrap_err();
    assert!(
        matches!(
            e.kind,
            IkErrorKind::RodCannotReach {
                too_short: true,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("cannot reach"));
    let e = t
        .ik(&Pose::from_array([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]))
        .unwrap_err();
    assert!(matches!(e.kind, IkErrorKind::NonFinitePose));
}

#[test]
fn singularity_report_at_home_is_clear_and_flags_dead_centre() {
    let t = table();
    let legs = t.leg_states(&t.home()).unwrap();
    let s = t.singularities(&legs);
    assert!(s.worst.is_none(), "{s:?}");
    for c in s.crank_rod.iter().chain(s.cylinder.iter()) {
        assert!(*c > 0.99, "home is far from dead centre: {c}");
    }
    // Put T1's rod at dead centre: the rod in line with the crank radius to its pin.
    let mut at_dead_centre = legs;
    let leg = &t.bell_crank[0];
    let st = &mut at_dead_centre.bell_crank[0];
    st.rod_direction = (st.rod_pin - leg.crank_pivot).normalize();
    let s = t.singularities(&at_dead_centre);
    assert!(
        matches!(
            s.worst,
            Some(shaketable_kinematics::condition::Singularity::CrankRodDeadCentre { .. })
        ),
        "{s:?}"
    );
}

#[test]
fn scaled_condition_number_uses_the_characteristic_length() {
    let t = table();
    let legs = t.leg_states(&t.home()).unwrap();
    let mut j = t.jacobian(&legs);
    for c in 3..6 {
        let mut col = j.column_mut(c);
        col /= t.characteristic_length;
    }
    let sv = j.singular_values();
    assert_relative_eq!(
        t.condition_number_scaled(&legs),
        sv.max() / sv.min(),
        epsilon = 1e-12
    );
    let sv = t.jacobian(&legs).singular_values();
    assert_relative_eq!(
        t.condition_number(&legs),
        sv.max() / sv.min(),
        epsilon = 1e-12
    );
}

#[test]
fn condition_number_of_a_non_finite_jacobian_is_infinite_not_a_hang() {
    // Regression: nalgebra's SVD never converges on NaN; at exact dead centre the bell-crank
    // row divides by a zero lever.
    let mut j = Matrix6::identity();
    j[(3, 3)] = f64::NAN;
    assert_eq!(
        shaketable_kinematics::condition::condition_number(&j),
        f64::INFINITY
    );
    j[(3, 3)] = f64::INFINITY;
    assert_eq!(
        shaketable_kinematics::condition::condition_number(&j),
        f64::INFINITY
    );
    assert_eq!(
        shaketable_kinematics::condition::condition_number(&Matrix6::zeros()),
        f64::INFINITY
    );
}
