//! Criterion benchmarks of shaketable-kinematics: IK, IK + J, λ, FK (warm), pose check and
//! the workspace sweep per pose (serial and rayon).

use criterion::measurement::Measurement;
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use shaketable_benches::{seeded_offsets, ThreadCpuTime};
use shaketable_kinematics::workspace::{sweep_box, Exec};
use shaketable_kinematics::{FkOptions, Table, Vector6};
use std::hint::black_box;

/// Single-threaded kernels, measured in wall time (`kinematics/…`) or in the thread's CPU time
/// (`kinematics_cpu/…`, robust on a shared machine).
fn kernels<M: Measurement>(c: &mut Criterion<M>, group: &str) {
    let t = Table::reference();
    let poses: Vec<_> = seeded_offsets(1024, 1)
        .into_iter()
        .map(|d| t.home().offset(&d))
        .collect();
    let poses: Vec<_> = poses
        .into_iter()
        .filter(|p| t.check_pose(p).is_ok())
        .collect();
    let n = poses.len();
    let mut g = c.benchmark_group(group);
    g.throughput(Throughput::Elements(1));
    let mut k = 0usize;
    g.bench_function("ik", |b| {
        b.iter(|| {
            k = (k + 1) % n;
            black_box(t.ik(black_box(&poses[k])))
        })
    });
    g.bench_function("ik_plus_jacobian", |b| {
        b.iter(|| {
            k = (k + 1) % n;
            let ik = t.ik(black_box(&poses[k])).unwrap();
            black_box(t.jacobian(&ik.legs))
        })
    });
    let xd = Vector6::new(0.3, -0.2, 0.5, 0.1, 0.2, -0.3);
    g.bench_function("jdot_xdot", |b| {
        let legs = t.leg_states(&poses[0]).unwrap();
        b.iter(|| black_box(t.jacobian_dot_times_rates(black_box(&legs), &xd)))
    });
    g.bench_function("condition_number", |b| {
        let legs = t.leg_states(&poses[0]).unwrap();
        b.iter(|| black_box(t.condition_number(black_box(&legs))))
    });
    // FK warm-started from the previous sample of a 1 kHz trajectory (10 mm/s steps of a
    // 1 m/s, 6-DOF motion): what the control cycle does.
    let traj: Vec<_> = (0..1001)
        .map(|i| {
            let s = i as f64 * 1e-3;
            let w = 2.0 * std::f64::consts::PI * 5.0;
            t.home().offset(&Vector6::new(
                0.03 * (w * s).sin(),
                0.02 * (w * s).cos(),
                0.05 * (w * s).sin(),
                0.01 * (w * s).cos(),
                0.01 * (w * s).sin(),
                0.02 * (w * s).cos(),
            ))
        })
        .collect();
    let lengths: Vec<_> = traj.iter().map(|p| t.ik(p).unwrap().lengths).collect();
    let opts = FkOptions::default();
    g.bench_function("fk_warm_start", |b| {
        b.iter_batched(
            || {
                k = (k + 1) % 1000;
                k
            },
            |i| black_box(t.fk(&lengths[i + 1], &traj[i], &opts)),
            BatchSize::SmallInput,
        )
    });
    g.bench_function("check_pose", |b| {
        b.iter(|| {
            k = (k + 1) % n;
            black_box(t.check_pose(black_box(&poses[k])).is_ok())
        })
    });
    g.finish();
}

fn kinematics(c: &mut Criterion) {
    kernels(c, "kinematics");
}

fn kinematics_cpu(c: &mut Criterion<ThreadCpuTime>) {
    kernels(c, "kinematics_cpu");
}

/// The workspace sweep: 8^6 = 262 144 poses of the discretised box, serial and on rayon (wall
/// time: this is the parallel speed-up).
fn sweep(c: &mut Criterion) {
    let t = Table::reference();
    let lo = Vector6::new(-0.25, -0.25, -0.5, -0.087, -0.087, -0.17);
    let mut g = c.benchmark_group("workspace_sweep");
    g.sample_size(10);
    g.throughput(Throughput::Elements(8u64.pow(6)));
    g.bench_function("serial", |b| {
        b.iter(|| black_box(sweep_box(&t, &lo, &(-lo), 8, Exec::Serial)))
    });
    g.bench_function("parallel", |b| {
        b.iter(|| black_box(sweep_box(&t, &lo, &(-lo), 8, Exec::Parallel)))
    });
    g.finish();
}

criterion_group!(wall, kinematics, sweep);
criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(ThreadCpuTime);
    targets = kinematics_cpu
}
criterion_main!(wall, cpu);
