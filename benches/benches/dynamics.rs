//! Criterion benchmarks of shaketable-dynamics: inverse dynamics per pose (serial and
//! per-leg rayon), forward dynamics and the task-space model per pose, energy, a 10 000-pose
//! batch serial vs rayon, rayon's bare fork/join over six tasks, and the hydraulic plant.
//! Single-threaded kernels run twice: in wall time (`dynamics/…`) and in the thread's CPU
//! time (`dynamics_cpu/…`, robust on a shared machine); rayon paths in wall time only.

use criterion::measurement::Measurement;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rayon::prelude::*;
use shaketable_benches::{bench_model as model, seeded_states, ThreadCpuTime};
use shaketable_dynamics::hydraulics::{Hydraulics, Plant};
use shaketable_dynamics::kinematics::Vector6;
use shaketable_dynamics::DynamicsError;
use std::hint::black_box;
use std::time::Duration;

/// Single-threaded per-pose kernels.
fn kernels<M: Measurement>(c: &mut Criterion<M>, group: &str) {
    let d = model();
    let states = seeded_states(d.table(), 1024, 7);
    let forces: Vec<Vector6> = states
        .iter()
        .map(|(x, xd, xdd)| {
            d.inverse_dynamics(x, xd, xdd)
                .map(|r| r.forces)
                .unwrap_or_default()
        })
        .collect();
    let n = states.len();
    let mut g = c.benchmark_group(group);
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    g.throughput(Throughput::Elements(1));
    let mut k = 0usize;
    g.bench_function("inverse_serial", |b| {
        b.iter(|| {
            k = (k + 1) % n;
            let (x, xd, xdd) = &states[k];
            black_box(d.inverse_dynamics(black_box(x), xd, xdd))
        })
    });
    g.bench_function("forward", |b| {
        b.iter(|| {
            k = (k + 1) % n;
            let (x, xd, _) = &states[k];
            black_box(d.forward_dynamics(black_box(x), xd, &forces[k]))
        })
    });
    g.bench_function("task_space", |b| {
        b.iter(|| {
            k = (k + 1) % n;
            let (x, xd, _) = &states[k];
            black_box(d.task_space(black_box(x), xd))
        })
    });
    g.bench_function("energy", |b| {
        b.iter(|| {
            k = (k + 1) % n;
            let (x, xd, _) = &states[k];
            black_box(d.energy(black_box(x), xd))
        })
    });
    g.bench_function("leg_states_only", |b| {
        b.iter(|| {
            k = (k + 1) % n;
            black_box(d.table().leg_states(black_box(&states[k].0)))
        })
    });
    g.finish();
}

fn kernels_wall(c: &mut Criterion) {
    kernels(c, "dynamics");
}

fn kernels_cpu(c: &mut Criterion<ThreadCpuTime>) {
    kernels(c, "dynamics_cpu");
    plant(c, "hydraulics_cpu");
    let d = model();
    let states = seeded_states(d.table(), 10_000, 11);
    let x: Vec<[f64; 6]> = states.iter().map(|s| s.0.to_vector().into()).collect();
    let xd: Vec<[f64; 6]> = states.iter().map(|s| s.1.into()).collect();
    let xdd: Vec<[f64; 6]> = states.iter().map(|s| s.2.into()).collect();
    let mut out = vec![Err(DynamicsError::NonFinite); x.len()];
    let mut g = c.benchmark_group("dynamics_cpu_batch_10000");
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4))
        .sample_size(30);
    g.throughput(Throughput::Elements(x.len() as u64));
    g.bench_function("inverse_serial", |b| {
        b.iter(|| d.inverse_dynamics_batch(black_box(&x), &xd, &xdd, &mut out))
    });
    g.finish();
}

/// The rayon paths (wall time: the parallel speed-up).
fn rayon_paths(c: &mut Criterion) {
    let d = model();
    let states = seeded_states(d.table(), 1024, 7);
    let n = states.len();
    let mut g = c.benchmark_group("dynamics");
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    g.throughput(Throughput::Elements(1));
    let mut k = 0usize;
    g.bench_function("inverse_rayon_per_leg", |b| {
        b.iter(|| {
            k = (k + 1) % n;
            let (x, xd, xdd) = &states[k];
            black_box(d.inverse_dynamics_par(black_box(x), xd, xdd))
        })
    });
    // What per-leg parallelism has to beat: rayon's bare fork/join over six trivial tasks.
    g.bench_function("rayon_fork_join_6_empty_tasks", |b| {
        let mut cells = [0u64; 6];
        b.iter(|| {
            cells.par_iter_mut().for_each(|c| *c = black_box(*c) + 1);
            black_box(&cells);
        })
    });
    g.finish();
}

fn batch(c: &mut Criterion) {
    let d = model();
    let states = seeded_states(d.table(), 10_000, 11);
    let x: Vec<[f64; 6]> = states.iter().map(|s| s.0.to_vector().into()).collect();
    let xd: Vec<[f64; 6]> = states.iter().map(|s| s.1.into()).collect();
    let xdd: Vec<[f64; 6]> = states.iter().map(|s| s.2.into()).collect();
    let mut out = vec![Err(DynamicsError::NonFinite); x.len()];
    let mut g = c.benchmark_group("dynamics_batch_10000");
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4))
        .sample_size(30);
    g.throughput(Throughput::Elements(x.len() as u64));
    g.bench_function("inverse_serial", |b| {
        b.iter(|| d.inverse_dynamics_batch(black_box(&x), &xd, &xdd, &mut out))
    });
    g.bench_function("inverse_rayon", |b| {
        b.iter(|| d.inverse_dynamics_batch_par(black_box(&x), &xd, &xdd, &mut out))
    });
    let h: Vec<[f64; 6]> = out
        .iter()
        .map(|r| r.map(|r| r.forces.into()).unwrap_or([0.0; 6]))
        .collect();
    let mut fd = vec![Err(DynamicsError::NonFinite); x.len()];
    g.bench_function("forward_serial", |b| {
        b.iter(|| d.forward_dynamics_batch(black_box(&x), &xd, &h, &mut fd))
    });
    g.bench_function("forward_rayon", |b| {
        b.iter(|| d.forward_dynamics_batch_par(black_box(&x), &xd, &h, &mut fd))
    });
    g.finish();
}

fn plant<M: Measurement>(c: &mut Criterion<M>, group: &str) {
    let d = model();
    let h = match Hydraulics::reference() {
        Ok(h) => h,
        Err(e) => panic!("reference hydraulics: {e}"),
    };
    let plant = Plant::new(d, h);
    let mut g = c.benchmark_group(group);
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    let cmd = Vector6::new(0.01, -0.01, 0.02, 0.0, 0.01, -0.02);
    // One 1 ms control period of the coupled plant (4 mechanical × 5 hydraulic sub-steps).
    g.bench_function("plant_step_1ms", |b| {
        let rest = plant.rest_state(&d.table().home());
        let Ok(mut s) = rest else { return };
        let start = s;
        let mut k = 0;
        b.iter(|| {
            k += 1;
            if k % 200 == 0 {
                s = start;
            }
            black_box(plant.step(&mut s, black_box(&cmd), 1e-3))
        })
    });
    // The six cylinders' hydraulics alone over 1 ms (20 RK4 sub-steps each).
    g.bench_function("six_cylinders_1ms", |b| {
        let mut states = h.equilibrium(&Vector6::from_element(1.0e4));
        let l = Vector6::new(2.0, 2.0, 2.0, 1.1, 1.1, 1.1);
        let v = Vector6::from_element(0.1);
        b.iter(|| black_box(h.step(&mut states, black_box(&cmd), &l, &v, 1e-3)))
    });
    g.finish();
}

fn plant_wall(c: &mut Criterion) {
    plant(c, "hydraulics");
}

criterion_group!(wall, kernels_wall, rayon_paths, batch, plant_wall);
criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(ThreadCpuTime);
    targets = kernels_cpu
}
criterion_main!(wall, cpu);
