//! A counting global allocator proves IK, J, J̇·ẋ, FK, the pose check and the batch kernels
//! (scalar and SoA) allocate nothing.

#[global_allocator]
static ALLOC: shaketable_testkit::CountingAllocator = shaketable_testkit::CountingAllocator;

use shaketable_kinematics::{FkOptions, IkJacobianRow, IkRow, Matrix6, Table, Vector6};

#[test]
fn kinematic_kernels_do_not_allocate() {
    let t = Table::reference(); // allocates (TOML parse): before the count starts
    let poses: Vec<_> = (0..50)
        .map(|k| {
            let s = k as f64 / 50.0;
            t.home().offset(&Vector6::new(
                0.1 * s,
                -0.08 * s,
                0.2 * s,
                0.02 * s,
                -0.03 * s,
                0.05 * s,
            ))
        })
        .collect();
    let xd = Vector6::new(0.3, -0.2, 0.5, 0.1, 0.2, -0.3);
    let xdd = Vector6::new(3.0, 2.0, -5.0, 1.0, 2.0, 3.0);
    let opts = FkOptions::default();
    let mut sink = 0.0;
    let mut prev = t.home();
    let ((), allocations) = shaketable_testkit::count_allocations(|| {
        for p in &poses {
            let ik = t.ik(p).unwrap();
            let j = t.jacobian(&ik.legs);
            let acc = t.leg_accelerations(&ik.legs, &xd, &xdd);
            let jd = t.jacobian_dot_times_rates(&ik.legs, &xd);
            let fk = t.fk(&ik.lengths, &prev, &opts).unwrap();
            let lam = t.condition_number(&ik.legs);
            let legs = t.check_pose(p).unwrap();
            let s = t.singularities(&legs);
            prev = fk.pose;
            sink += j[(0, 0)] + acc.lengths[3] + jd[1] + lam + s.condition;
        }
    });
    assert!(sink.is_finite());
    assert_eq!(
        allocations, 0,
        "kinematic kernels allocated {allocations} times"
    );
}

#[test]
fn batch_kernels_do_not_allocate() {
    let t = Table::reference();
    let h = t.home().to_vector();
    // 4k + 3 poses, one infeasible: lane groups, the scalar fallback and the tail all run.
    let mut poses: Vec<[f64; 6]> = (0..43)
        .map(|k| {
            let s = k as f64 / 43.0;
            [
                h[0] + 0.1 * s,
                h[1],
                h[2] - 0.2 * s,
                h[3],
                h[4] + 0.03 * s,
                h[5],
            ]
        })
        .collect();
    poses[5][2] += 5.0;
    let row = IkRow {
        lengths: Vector6::zeros(),
        crank_angles: [0.0; 3],
    };
    let mut ik = vec![Ok(row); poses.len()];
    let mut ikj = vec![
        Ok(IkJacobianRow {
            ik: row,
            jacobian: Matrix6::zeros(),
        });
        poses.len()
    ];
    let ((), allocations) = shaketable_testkit::count_allocations(|| {
        t.ik_batch(&poses, &mut ik).unwrap();
        t.ik_batch_simd(&poses, &mut ik).unwrap();
        t.ik_jacobian_batch(&poses, &mut ikj).unwrap();
        t.ik_jacobian_batch_simd(&poses, &mut ikj).unwrap();
    });
    assert!(ik[5].is_err() && ik[4].is_ok() && ikj[42].is_ok());
    assert_eq!(
        allocations, 0,
        "batch kernels allocated {allocations} times"
    );
}
