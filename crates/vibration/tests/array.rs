//! The control accelerometer array against independent computations: known rigid motions
//! at random layouts reconstructed to 1e-9, rank-deficient and malformed arrays refused by
//! name, channel noise and axis misalignment reaching the control point with the magnitude
//! the normal equations (not the SVD) predict, and the per-cycle reconstruction
//! allocation-free under a counting allocator.

use shaketable_kinematics::nalgebra::{DMatrix, Rotation3};
use shaketable_kinematics::Vector3;
use shaketable_motion::profile::signal::Noise;
use shaketable_vibration::array::{
    corner_channels, Array, ArrayError, Channel, MAX_ARRAY_CHANNELS,
};

#[global_allocator]
static ALLOC: shaketable_testkit::CountingAllocator = shaketable_testkit::CountingAllocator;

fn vec3(rng: &mut Noise, s: f64) -> Vector3 {
    Vector3::new(rng.normal() * s, rng.normal() * s, rng.normal() * s)
}

/// The specific acceleration of point r of a rigid body along n, written out here on its own.
fn point_reading(r: &Vector3, n: &Vector3, a: &Vector3, al: &Vector3, w: &Vector3) -> f64 {
    let tangential = al.cross(r);
    let centripetal = w * w.dot(r) - r * w.norm_squared();
    n.dot(&(a + tangential + centripetal))
}

#[test]
fn reconstructs_a_known_rigid_motion_at_random_layouts_to_1e_9() {
    let mut rng = Noise::new(7);
    let mut accepted = 0;
    let mut worst: f64 = 0.0;
    for _ in 0..300 {
        let n = 6 + (rng.uniform() * 13.0) as usize;
        let channels: Vec<Channel> = (0..n)
            .map(|_| Channel {
                position: vec3(&mut rng, 0.8),
                axis: vec3(&mut rng, 1.0).normalize(),
            })
            .collect();
        let Ok(array) = Array::new(&channels) else {
            continue;
        };
        accepted += 1;
        let (a, al, w) = (
            vec3(&mut rng, 10.0),
            vec3(&mut rng, 20.0),
            vec3(&mut rng, 2.0),
        );
        let mut y = [0.0; MAX_ARRAY_CHANNELS];
        for (yi, c) in y.iter_mut().zip(&channels) {
            *yi = point_reading(&c.position, &c.axis, &a, &al, &w);
        }
        let (ra, ral) = array.reconstruct(&y, &w, &Vector3::zeros());
        worst = worst.max((ra - a).amax()).max((ral - al).amax());
    }
    assert!(
        accepted >= 150,
        "only {accepted} of 300 random layouts accepted"
    );
    assert!(worst < 1e-9, "largest reconstruction error {worst:e}");
}

#[test]
fn the_corner_array_removes_the_centripetal_and_gravity_terms_and_fails_without_them() {
    let array = Array::corners(0.85, 0.15).unwrap();
    assert_eq!(array.count(), 12);
    let (a, al, w) = (
        Vector3::new(1.0, -2.0, 3.0),
        Vector3::new(0.5, 4.0, -1.0),
        Vector3::new(0.3, -0.2, 0.1),
    );
    let g = Vector3::new(0.1, -0.2, -9.80665);
    let mut y = [0.0; MAX_ARRAY_CHANNELS];
    for (i, yi) in y.iter_mut().enumerate().take(12) {
        let c = array.channel(i).unwrap();
        // A DC-coupled sensor reads the specific force a − g.
        *yi = point_reading(&c.position, &c.axis, &(a - g), &al, &w);
    }
    let (ra, ral) = array.reconstruct(&y, &w, &g);
    assert!((ra - a).amax() < 1e-12 && (ral - al).amax() < 1e-12);
    // Without ω the centripetal terms land in a_P, without g gravity does: the test can fail.
    let (ra0, _) = array.reconstruct(&y, &Vector3::zeros(), &g);
    assert!((ra0 - a).amax() > 1e-2, "{ra0} vs {a}");
    let (rag, _) = array.reconstruct(&y, &w, &Vector3::zeros());
    assert!((rag - a).amax() > 9.0, "{rag} vs {a}");
}

#[test]
fn a_rank_deficient_array_is_refused_with_its_singular_value() {
    // All sensors on the x axis: rotation about x is invisible to every channel.
    let line: Vec<Channel> = (0..8)
        .map(|i| Channel {
            position: Vector3::new(-0.8 + 0.2 * i as f64, 0.0, 0.0),
            axis: [Vector3::x(), Vector3::y(), Vector3::z()][i % 3],
        })
        .collect();
    match Array::new(&line) {
        Err(ArrayError::RankDeficient {
            rank,
            singular,
            largest,
        }) => {
            assert_eq!(rank, 5);
            assert!(singular < 1e-9 * largest, "{singular}");
        }
        other => panic!("a line of sensors was accepted: {other:?}"),
    }
    // Only vertical axes: x, y and yaw are invisible.
    let vertical: Vec<Channel> = corner_channels(0.85, 0.15)
        .iter()
        .map(|c| Channel {
            axis: Vector3::z(),
            ..*c
        })
        .collect();
    let e = Array::new(&vertical).unwrap_err();
    assert!(
        matches!(e, ArrayError::RankDeficient { rank: 3, .. }),
        "{e:?}"
    );
    let text = e.to_string();
    assert!(
        text.contains("rank-deficient") && text.contains("rank 3 of 6"),
        "{text}"
    );
    // Too few channels, a non-unit axis.
    let c = corner_channels(0.85, 0.15);
    assert!(matches!(
        Array::new(&c[..5]),
        Err(ArrayError::Count { count: 5, .. })
    ));
    let mut bad = c;
    bad[4].axis = Vector3::new(0.0, 1.1, 0.0);
    assert!(matches!(
        Array::new(&bad),
        Err(ArrayError::Axis { channel: 4, .. })
    ));
    // Within the tolerance the axis is normalised.
    bad[4].axis = Vector3::new(0.0, 1.0005, 0.0);
    let ok = Array::new(&bad).unwrap();
    assert!((ok.channel(4).unwrap().axis.norm() - 1.0).abs() < 1e-15);
}

/// (GᵀG)⁻¹ by the normal equations: the independent route to the noise gain.
fn normal_inverse(array: &Array) -> DMatrix<f64> {
    let n = array.count();
    let mut g = DMatrix::<f64>::zeros(n, 6);
    for i in 0..n {
        let c = array.channel(i).unwrap();
        let m = c.position.cross(&c.axis);
        for j in 0..3 {
            g[(i, j)] = c.axis[j];
            g[(i, 3 + j)] = m[j];
        }
    }
    (g.transpose() * &g).cholesky().unwrap().inverse()
}

#[test]
fn channel_noise_reaches_the_control_point_as_the_normal_equations_predict() {
    let array = Array::corners(0.85, 0.15).unwrap();
    let inv = normal_inverse(&array);
    let sigma = 0.02;
    let samples = 20_000;
    let mut rng = Noise::new(11);
    let mut sum2 = [0.0; 6];
    for _ in 0..samples {
        let mut y = [0.0; MAX_ARRAY_CHANNELS];
        for yi in y.iter_mut().take(12) {
            *yi = sigma * rng.normal();
        }
        let (a, al) = array.reconstruct(&y, &Vector3::zeros(), &Vector3::zeros());
        for j in 0..3 {
            sum2[j] += a[j] * a[j];
            sum2[3 + j] += al[j] * al[j];
        }
    }
    for j in 0..6 {
        let measured = (sum2[j] / samples as f64).sqrt();
        let expected = sigma * inv[(j, j)].sqrt();
        // 20 000 samples: the RMS estimate's own spread is 0.5 %.
        assert!(
            (measured / expected - 1.0).abs() < 0.03,
            "DOF {j}: {measured} vs {expected}"
        );
    }
    // The corner array's noise gain in closed form (d = 0.85 m, h = 0.15 m): z is seen by
    // the four z channels alone (σ/2); roll by the z channels at |y| = d, coupled with y
    // through the y channels at height h: the [y, roll] block [[4, −4h], [−4h, 4(d² + h²)]]
    // has determinant 16 d², so roll gets σ/(2d) and y σ/2 · √(1 + h²/d²).
    let (d, h) = (0.85f64, 0.15f64);
    let gain = |j: usize| sigma * inv[(j, j)].sqrt();
    assert!((gain(2) / (sigma / 2.0) - 1.0).abs() < 1e-9);
    assert!((gain(3) / (sigma / (2.0 * d)) - 1.0).abs() < 1e-9);
    assert!((gain(1) / (sigma / 2.0 * (1.0 + h * h / (d * d)).sqrt()) - 1.0).abs() < 1e-9);
}

#[test]
fn axis_misalignment_reaches_the_control_point_with_the_first_order_magnitude() {
    let array = Array::corners(0.85, 0.15).unwrap();
    let theta = 5e-3;
    let amp = 10.0;
    let a = Vector3::new(amp, 0.0, 0.0);
    let trials = 4000;
    let mut rng = Noise::new(13);
    let mut sum2 = [0.0; 6];
    for _ in 0..trials {
        let mut y = [0.0; MAX_ARRAY_CHANNELS];
        for (i, yi) in y.iter_mut().enumerate().take(12) {
            let c = array.channel(i).unwrap();
            let d = vec3(&mut rng, theta);
            let true_axis = Rotation3::new(d) * c.axis;
            *yi = true_axis.dot(&a);
        }
        let (ra, ral) = array.reconstruct(&y, &Vector3::zeros(), &Vector3::zeros());
        let e = [ra.x - amp, ra.y, ra.z, ral.x, ral.y, ral.z];
        for j in 0..6 {
            sum2[j] += e[j] * e[j];
        }
    }
    // First order: e_i = δ_i · (n_i × a), variance θ² |n_i × a|²; through G⁺.
    let p = array.pseudo_inverse();
    for j in 0..6 {
        let mut var = 0.0;
        for i in 0..12 {
            let c = array.channel(i).unwrap();
            var += p[(j, i)].powi(2) * theta * theta * c.axis.cross(&a).norm_squared();
        }
        let measured = (sum2[j] / trials as f64).sqrt();
        if var == 0.0 {
            // x itself: only the second-order cos term, θ² A.
            assert!(measured < 3.0 * theta * theta * amp, "DOF {j}: {measured}");
            continue;
        }
        let expected = var.sqrt();
        assert!(
            (measured / expected - 1.0).abs() < 0.06,
            "DOF {j}: {measured} vs {expected}"
        );
    }
}

#[test]
fn the_per_cycle_reconstruction_allocates_nothing() {
    let array = Array::corners(0.85, 0.15).unwrap();
    let mut y = [0.0; MAX_ARRAY_CHANNELS];
    let w = Vector3::new(0.1, 0.2, 0.3);
    let ((), n) = shaketable_testkit::count_allocations(|| {
        let mut acc = 0.0;
        for k in 0..10_000 {
            y[k % 12] = k as f64 * 1e-3;
            let (a, al) = array.reconstruct(&y, &w, &Vector3::zeros());
            acc += a.x + al.z;
        }
        assert!(acc.is_finite());
    });
    assert_eq!(n, 0, "reconstruct allocated {n} times");
}

/// `Array::error_gain` of the corner array is the row sums of |G⁺| computed independently
/// (numpy's `pinv` of the same 12 × 6 G: 20/17 for x, y and the angles, 1 for z), the
/// quantisation bound of the raw channels on the CAN link.
#[test]
fn the_corner_arrays_error_gain_is_the_row_sums_of_the_pseudo_inverse() {
    let a = Array::corners(0.85, 0.15).unwrap();
    let want = [
        20.0 / 17.0,
        20.0 / 17.0,
        1.0,
        20.0 / 17.0,
        20.0 / 17.0,
        20.0 / 17.0,
    ];
    for (g, w) in a.error_gain().iter().zip(want) {
        assert!((g - w).abs() < 1e-9, "{:?}", a.error_gain());
    }
}

/// `Array::pose_accelerations` gives back the pose-coordinate accelerations of a known
/// rigid motion (tilted, turning, under gravity) from what its channels read of it: the
/// readings are built point by point in the platform frame from the twist, independently of
/// the reconstruction's G⁺.
#[test]
fn pose_accelerations_give_back_a_known_rigid_motion() {
    use shaketable_kinematics::pose::{twist, twist_derivative};
    use shaketable_kinematics::{Pose, Vector6};
    let a = Array::corners(0.85, 0.15).unwrap();
    let pose = Pose::from_vector(&Vector6::new(0.01, -0.02, 1.3, 0.05, -0.03, 0.08));
    let rates = Vector6::new(0.1, 0.2, -0.1, 0.4, -0.3, 0.25);
    let accel = Vector6::new(1.5, -2.0, 3.0, 4.0, -6.0, 2.5);
    let g = Vector3::new(0.0, 0.0, -9.80665);
    let rt = pose.rotation().transpose();
    let (a_b, dw_b) = twist_derivative(&pose, &rates, &accel);
    let (_, w_b) = twist(&pose, &rates);
    let (ap, dw, w) = (rt * a_b, rt * dw_b, rt * w_b);
    let mut y = [0.0; MAX_ARRAY_CHANNELS];
    for (i, yi) in y.iter_mut().enumerate().take(a.count()) {
        let c = a.channel(i).unwrap();
        *yi = point_reading(&c.position, &c.axis, &(ap - rt * g), &dw, &w);
    }
    let got = a.pose_accelerations(&y, &pose, &rates, &g);
    for (x, w) in got.iter().zip(accel.iter()) {
        assert!((x - w).abs() < 1e-9, "{got:?} vs {accel:?}");
    }
}
