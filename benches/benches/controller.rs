//! Controller benchmarks: one control update (command generation + inverse-dynamics
//! feed-forward + law + inner loops of six actuators + FK cross-check) per law, goal ≤ 10 µs;
//! and one simulated millisecond of the plant (goal ≤ 50 µs, i.e. ≥ 20× real time).

use criterion::measurement::Measurement;
use criterion::{criterion_group, criterion_main, Criterion};
use shaketable_benches::ThreadCpuTime;
use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::Dynamics;
use shaketable_kinematics::Table;
use shaketable_motion::control::{build_controller, ControllerConfig, Law, PayloadConfig};
use shaketable_motion::io::{
    ActuatorCommand, CommandMode, Commands, Measurements, MotionController, Plant,
};
use shaketable_motion::profile;
use shaketable_sim::{SensorModel, SimPlant};
use std::hint::black_box;

fn setup(
    law: Law,
) -> (
    shaketable_motion::control::Controller,
    SimPlant,
    profile::Trajectory,
) {
    let table = Table::reference();
    let hyd = Hydraulics::reference().unwrap_or_else(|e| panic!("{e}"));
    let cfg = ControllerConfig {
        law,
        payload: PayloadConfig::rated(),
        ..ControllerConfig::default()
    };
    let ctrl =
        build_controller(&cfg, &table, &hyd, CommandMode::Spool).unwrap_or_else(|e| panic!("{e}"));
    let truth = Dynamics::with_payload(&table, PayloadConfig::rated().payload())
        .unwrap_or_else(|e| panic!("{e}"));
    let plant = SimPlant::new(truth, hyd, &table.home(), SensorModel::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let traj = profile::default_profile(table.home().to_vector()).unwrap_or_else(|e| panic!("{e}"));
    (ctrl, plant, traj)
}

fn control_update_in<M: Measurement + 'static>(c: &mut Criterion<M>, group: &str) {
    for law in Law::ALL {
        let (mut ctrl, mut plant, traj) = setup(law);
        let mut m = Measurements::zero();
        let mut cmd = Commands {
            mode: CommandMode::Spool,
            actuators: shaketable_kinematics::PerActuator([ActuatorCommand::hold(0.0); 6]),
        };
        plant.measure(&mut m);
        ctrl.reset(&m);
        let sp = traj.sample(3.3);
        c.bench_function(&format!("{group}/update/{}", law.name()), |b| {
            b.iter(|| {
                let r = ctrl.update(black_box(&sp), black_box(&m), 1e-3, &mut cmd);
                black_box((r, cmd.actuators[0].spool))
            })
        });
    }
}

fn simulation_in<M: Measurement + 'static>(c: &mut Criterion<M>, group: &str) {
    let (mut ctrl, mut plant, traj) = setup(Law::ComputedTorque);
    let mut m = Measurements::zero();
    let mut cmd = Commands {
        mode: CommandMode::Spool,
        actuators: shaketable_kinematics::PerActuator([ActuatorCommand::hold(0.0); 6]),
    };
    plant.measure(&mut m);
    ctrl.reset(&m);
    let mut k = 0u64;
    c.bench_function(&format!("{group}/plant_step_1ms"), |b| {
        b.iter(|| {
            plant.step(black_box(&cmd), 1e-3);
        })
    });
    let (mut ctrl2, mut plant2, _) = setup(Law::ComputedTorque);
    plant2.measure(&mut m);
    ctrl2.reset(&m);
    c.bench_function(&format!("{group}/closed_loop_1ms"), |b| {
        b.iter(|| {
            let t = (k % 8000) as f64 * 1e-3 + 1.0;
            k += 1;
            plant2.measure(&mut m);
            let _ = ctrl2.update(&traj.sample(t), &m, 1e-3, &mut cmd);
            plant2.step(&cmd, 1e-3);
        })
    });
    let _ = &mut ctrl;
}

fn control_update(c: &mut Criterion) {
    control_update_in(c, "controller");
}

fn simulation(c: &mut Criterion) {
    simulation_in(c, "controller");
}

/// The same in the thread's CPU time (robust on a shared machine).
fn cpu(c: &mut Criterion<ThreadCpuTime>) {
    control_update_in(c, "controller_cpu");
    simulation_in(c, "controller_cpu");
}

criterion_group!(benches, control_update, simulation);
criterion_group! {
    name = benches_cpu;
    config = Criterion::default().with_measurement(ThreadCpuTime);
    targets = cpu
}
criterion_main!(benches, benches_cpu);
