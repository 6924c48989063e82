//! A counting global allocator proves IK, J, J̇·ẋ, FK and the pose check allocate nothing.

#[global_allocator]
static ALLOC: shaketable_testkit::CountingAllocator = shaketable_testkit::CountingAllocator;

use shaketable_kinematics::{FkOptions, Table, Vector6};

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
