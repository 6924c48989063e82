//! A counting global allocator proves the inverse dynamics, forward dynamics, task-space
//! model, energy, serial batches and the hydraulic plant allocate nothing on the calling
//! thread.

mod common;

#[global_allocator]
static ALLOC: shaketable_testkit::CountingAllocator = shaketable_testkit::CountingAllocator;

use shaketable_dynamics::kinematics::Vector6;
use shaketable_dynamics::DynamicsError;

#[test]
fn dynamics_kernels_do_not_allocate() {
    let d = common::loaded(); // allocates (TOML parse): before the count starts
    let poses: Vec<_> = (0..50)
        .map(|k| {
            let s = k as f64 / 50.0;
            d.table().home().offset(&Vector6::new(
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
    let rows: Vec<[f64; 6]> = poses.iter().map(|p| p.to_vector().into()).collect();
    let rates = vec![<[f64; 6]>::from(xd); rows.len()];
    let accels = vec![<[f64; 6]>::from(xdd); rows.len()];
    let mut out = vec![Err(DynamicsError::NonFinite); rows.len()];
    let mut fd_out = vec![Err(DynamicsError::NonFinite); rows.len()];
    let forces = vec![[1e4; 6]; rows.len()];
    let plant = shaketable_dynamics::hydraulics::Plant::new(
        d,
        shaketable_dynamics::hydraulics::Hydraulics::reference().unwrap(),
    );
    let mut state = plant.rest_state(&d.table().home()).unwrap();
    let cmd = Vector6::new(0.01, -0.01, 0.02, 0.0, 0.01, -0.02);
    let mut sink = 0.0;
    let ((), allocations) = shaketable_testkit::count_allocations(|| {
        for p in &poses {
            let id = d.inverse_dynamics(p, &xd, &xdd).unwrap();
            let a = d.forward_dynamics(p, &xd, &id.forces).unwrap();
            let ts = d.task_space(p, &xd).unwrap();
            let e = d.energy(p, &xd).unwrap();
            let m = d.body_motions(p, &xd, &xdd).unwrap();
            sink += a[0] + ts.mass[(0, 0)] + e.total() + m.bodies[3].acceleration.x;
        }
        for _ in 0..20 {
            sink += plant.step(&mut state, &cmd, 1e-3).unwrap()[0];
        }
        d.inverse_dynamics_batch(&rows, &rates, &accels, &mut out)
            .unwrap();
        d.forward_dynamics_batch(&rows, &rates, &forces, &mut fd_out)
            .unwrap();
    });
    assert!(sink.is_finite());
    assert!(out.iter().all(|r| r.is_ok()) && fd_out.iter().all(|r| r.is_ok()));
    assert_eq!(
        allocations, 0,
        "the dynamics kernels allocated {allocations} times"
    );
}
