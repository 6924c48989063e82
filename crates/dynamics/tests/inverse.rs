//! Inverse dynamics: quasi-static check against J⁻ᵀ, parity of the serial, per-leg rayon and
//! batch paths, and internal consistency of the joint reactions.
mod common;

use approx::assert_relative_eq;
use proptest::prelude::*;
use shaketable_dynamics::kinematics::pose::pose_rate_to_twist;
use shaketable_dynamics::kinematics::{Actuator, Pose, PoseRates, Vector3, Vector6};
use shaketable_dynamics::{Dynamics, DynamicsError, InverseDynamics, ModelError, Payload};
use shaketable_testkit::strategies;

/// J⁻ᵀ · (the wrench that holds the platform's weight) in pose coordinates.
fn quasi_static_reference(d: &Dynamics, pose: &Pose) -> Vector6 {
    let t = d.table();
    let legs = t.leg_states(pose).unwrap();
    let j = t.jacobian(&legs);
    let m = d.moving_platform_mass();
    let c = pose.rotation() * d.moving_platform_com();
    let weight = t.gravity * m;
    let mut wrench = Vector6::zeros();
    wrench.fixed_rows_mut::<3>(0).copy_from(&(-weight));
    wrench
        .fixed_rows_mut::<3>(3)
        .copy_from(&(-c.cross(&weight)));
    // Generalised force in pose coordinates: J_mᵀ · twist wrench; h = J⁻ᵀ of it.
    let q = pose_rate_to_twist(&pose.angles).transpose() * wrench;
    j.transpose().lu().solve(&q).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(strategies::cases(64)))]

    #[test]
    fn quasi_static_massless_legs_is_inverse_transpose_jacobian(pose in strategies::feasible_pose(common::table())) {
        let d = Dynamics::with_payload(&common::massless_legs(), common::rated_payload()).unwrap();
        let id = d.inverse_dynamics(&pose, &PoseRates::zeros(), &PoseRates::zeros()).unwrap();
        let h = quasi_static_reference(&d, &pose);
        let err = (id.forces - h).amax();
        prop_assert!(err <= 1e-9 * h.amax(), "quasi-static off by {err:.3e} N");
    }

    #[test]
    fn serial_rayon_and_batch_paths_are_identical(
        pose in strategies::feasible_pose(common::table()),
        xd in strategies::rates(),
        xdd in strategies::accelerations(),
    ) {
        let d = common::loaded();
        let serial = d.inverse_dynamics(&pose, &xd, &xdd);
        let par = d.inverse_dynamics_par(&pose, &xd, &xdd);
        prop_assert_eq!(serial, par);
        let x: [f64; 6] = pose.to_vector().into();
        let mut out = [Err(DynamicsError::NonFinite); 1];
        d.inverse_dynamics_batch(&[x], &[xd.into()], &[xdd.into()], &mut out).unwrap();
        prop_assert_eq!(serial, out[0]);
    }

    #[test]
    fn reactions_balance_every_body(
        pose in strategies::feasible_pose(common::table()),
        xd in strategies::rates(),
        xdd in strategies::accelerations(),
    ) {
        let d = common::loaded();
        let id = d.inverse_dynamics(&pose, &xd, &xdd).unwrap();
        // A free revolute pivot carries no moment about its axis.
        for (i, m) in id.crank_pivot_moments.iter().enumerate() {
            let n = d.table().bell_crank[i].crank_axis;
            prop_assert!(m.dot(&n).abs() <= 1e-9 * (1.0 + m.norm()), "T{} pivot moment about n {}", i + 1, m.dot(&n));
        }
        // The wrench on the platform equals its own Newton–Euler requirement.
        let mb = d.body_motions(&pose, &xd, &xdd).unwrap();
        let p = &mb.bodies[0];
        let force = (p.acceleration - d.table().gravity) * d.moving_platform_mass();
        let wrench_force = Vector3::new(id.wrench[0], id.wrench[1], id.wrench[2]);
        prop_assert!((force - wrench_force).norm() <= 1e-9 * force.norm().max(1.0));
    }
}

#[test]
fn serial_rayon_and_batch_parity_on_a_trajectory_batch() {
    let d = common::loaded();
    let n = 2000;
    let mut poses = Vec::with_capacity(n);
    let mut rates = Vec::with_capacity(n);
    let mut accels = Vec::with_capacity(n);
    let home = d.table().home().to_vector();
    for k in 0..n {
        let t = k as f64 * 1e-3;
        let w = 2.0 * std::f64::consts::PI * 1.5;
        let a = Vector6::new(0.1, 0.08, 0.15, 0.03, 0.03, 0.05);
        let (s, c) = (w * t).sin_cos();
        poses.push((home + a * s).into());
        rates.push((a * (w * c)).into());
        accels.push((a * (-w * w * s)).into());
    }
    let mut serial = vec![Err(DynamicsError::NonFinite); n];
    let mut par = vec![Err(DynamicsError::NonFinite); n];
    d.inverse_dynamics_batch(&poses, &rates, &accels, &mut serial)
        .unwrap();
    d.inverse_dynamics_batch_par(&poses, &rates, &accels, &mut par)
        .unwrap();
    assert_eq!(serial, par);
    for k in (0..n).step_by(97) {
        let one = d.inverse_dynamics_par(
            &Pose::from_array(poses[k]),
            &PoseRates::from(rates[k]),
            &PoseRates::from(accels[k]),
        );
        assert_eq!(one, serial[k]);
    }
    let mut fd_s = vec![Err(DynamicsError::NonFinite); n];
    let mut fd_p = vec![Err(DynamicsError::NonFinite); n];
    let forces: Vec<[f64; 6]> = serial.iter().map(|r| r.unwrap().forces.into()).collect();
    d.forward_dynamics_batch(&poses, &rates, &forces, &mut fd_s)
        .unwrap();
    d.forward_dynamics_batch_par(&poses, &rates, &forces, &mut fd_p)
        .unwrap();
    assert_eq!(fd_s, fd_p);
}

/// The U joint turns its leg about the leg's own axis at q̇₁·sin q₂, with the hinge angles
/// read off the geometry and differentiated numerically.
#[test]
fn u_joint_axial_spin_is_hinge1_rate_times_sine_of_hinge2() {
    let d = common::loaded();
    let traj = common::Trajectory {
        terms: [
            [(0.05, 6.0, 0.3), (0.0, 1.0, 0.0), (0.0, 1.0, 0.0)],
            [(0.05, 9.0, 1.1), (0.0, 1.0, 0.0), (0.0, 1.0, 0.0)],
            [(0.08, 5.0, 0.2), (0.0, 1.0, 0.0), (0.0, 1.0, 0.0)],
            [(0.015, 7.0, 2.0), (0.0, 1.0, 0.0), (0.0, 1.0, 0.0)],
            [(0.015, 8.0, 0.7), (0.0, 1.0, 0.0), (0.0, 1.0, 0.0)],
            [(0.03, 4.0, 1.5), (0.0, 1.0, 0.0), (0.0, 1.0, 0.0)],
        ],
        home: d.table().home().to_vector(),
    };
    // Hinge angles of straight leg i: q₂ = asin(h₁·s); q₁ = angle of s's projection on the
    // plane ⟂ h₁, about h₁, from a fixed reference.
    let hinges = |t: f64, i: usize| {
        let (x, _, _) = traj.at(t);
        let legs = d.table().leg_states(&x).unwrap();
        let s = legs.straight[i].direction;
        let h1 = d.table().straight[i].u_axis;
        let e1 = if h1.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::z()
        };
        let e1 = (e1 - h1 * h1.dot(&e1)).normalize();
        let e2 = h1.cross(&e1);
        let q1 = s.dot(&e2).atan2(s.dot(&e1));
        let q2 = h1.dot(&s).asin();
        (q1, q2, s)
    };
    for k in 0..20 {
        let t = 0.05 * k as f64;
        let h = 1e-6;
        for i in 0..3 {
            let (q1p, _, _) = hinges(t + h, i);
            let (q1m, _, _) = hinges(t - h, i);
            let (_, q2, s) = hinges(t, i);
            let q1d = (q1p - q1m) / (2.0 * h);
            let (x, xd, xdd) = traj.at(t);
            let m = d.body_motions(&x, &xd, &xdd).unwrap();
            let w = m.bodies[1 + 2 * i].angular_velocity;
            let spin = w.dot(&s);
            assert!(
                (spin - q1d * q2.sin()).abs() <= 1e-7 * (1.0 + q1d.abs()),
                "S{}: spin {spin:.6e} vs q1' sin q2 {:.6e}",
                i + 1,
                q1d * q2.sin()
            );
        }
    }
}

#[test]
fn batch_length_mismatch_is_reported() {
    let d = common::loaded();
    let x: [f64; 6] = d.table().home().to_vector().into();
    let mut out: [Result<InverseDynamics, DynamicsError>; 1] = [Err(DynamicsError::NonFinite)];
    let e = d
        .inverse_dynamics_batch(&[x, x], &[x, x], &[x], &mut out)
        .unwrap_err();
    assert_eq!((e.poses, e.other), (2, 1));
}

#[test]
fn straight_legs_push_up_at_rest() {
    let d = common::loaded();
    let id = d
        .inverse_dynamics(&d.table().home(), &PoseRates::zeros(), &PoseRates::zeros())
        .unwrap();
    for i in 0..3 {
        assert!(id.forces[i] > 0.0, "S{} force {}", i + 1, id.forces[i]);
    }
    // At rest the legs carry the whole weight of the platform and payload.
    assert_relative_eq!(
        id.wrench[2],
        d.moving_platform_mass() * 9.80665,
        max_relative = 1e-12
    );
}

#[test]
fn unreachable_pose_names_the_actuator() {
    let d = common::loaded();
    let far = d
        .table()
        .home()
        .offset(&Vector6::new(2.0, 0.0, 0.0, 0.0, 0.0, 0.0));
    match d.inverse_dynamics(&far, &PoseRates::zeros(), &PoseRates::zeros()) {
        Err(DynamicsError::Ik(e)) => assert!(e.actuator.is_bell_crank()),
        other => panic!("expected an IK error, got {other:?}"),
    }
    let nan = PoseRates::from_element(f64::NAN);
    assert_eq!(
        d.inverse_dynamics(&d.table().home(), &nan, &PoseRates::zeros()),
        Err(DynamicsError::NonFinite)
    );
}

#[test]
fn bad_model_parameters_are_named() {
    let mut t = common::table();
    t.bell_crank[1].cylinder_base.y += 0.01;
    match Dynamics::new(&t) {
        Err(ModelError::NonPlanarCylinder { actuator, offset }) => {
            assert_eq!(actuator, Actuator::T2);
            assert_relative_eq!(offset, -0.01, max_relative = 1e-9);
        }
        other => panic!("expected NonPlanarCylinder, got {other:?}"),
    }
    let bad = Payload::point_mass(-1.0, Vector3::zeros());
    assert!(matches!(
        Dynamics::with_payload(&common::table(), bad),
        Err(ModelError::BadMass { mass, .. }) if mass == -1.0
    ));
}
