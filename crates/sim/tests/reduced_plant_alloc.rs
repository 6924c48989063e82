//! The reduced-fidelity plant (`sim::reduced`, the drive simulator's `--plant reduced`)
//! steps and measures without allocating: a counting global allocator over many closed-loop
//! cycles in both command modes, at the drive simulator's short and long steps.

use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::Dynamics;
use shaketable_kinematics::Table;
use shaketable_motion::control::{build_controller, ControllerConfig};
use shaketable_motion::io::{
    ActuatorCommand, CommandMode, Commands, Measurements, MotionController, Plant,
};
use shaketable_motion::profile;
use shaketable_sim::{PlantModel, SensorModel};

#[global_allocator]
static ALLOC: shaketable_testkit::CountingAllocator = shaketable_testkit::CountingAllocator;

#[test]
fn reduced_plant_step_and_measure_do_not_allocate() {
    let table = Table::reference();
    let hyd = Hydraulics::reference().unwrap_or_else(|e| panic!("{e}"));
    let traj = profile::default_profile(table.home().to_vector()).unwrap_or_else(|e| panic!("{e}"));
    for mode in [CommandMode::Spool, CommandMode::PositionForce] {
        let mut ctrl = build_controller(&ControllerConfig::default(), &table, &hyd, mode)
            .unwrap_or_else(|e| panic!("{e}"));
        let dynamics = Dynamics::new(&table).unwrap_or_else(|e| panic!("{e}"));
        let mut plant = PlantModel::Reduced
            .build(dynamics, hyd, &table.home(), SensorModel::default())
            .unwrap_or_else(|e| panic!("{e}"));
        let mut m = Measurements::zero();
        let mut cmd = Commands {
            mode,
            actuators: shaketable_kinematics::PerActuator([ActuatorCommand::hold(0.0); 6]),
        };
        plant.measure(&mut m);
        ctrl.reset(&m);
        let ((), allocations) = shaketable_testkit::count_allocations(|| {
            for k in 0..400 {
                // Mostly 1 ms steps, every tenth a 50 ms one (the drive simulator's cap).
                let dt = if k % 10 == 9 { 0.05 } else { 1e-3 };
                plant.measure(&mut m);
                let sp = traj.sample(1.0 + k as f64 * 1e-3);
                let _ = ctrl.update(&sp, &m, dt, &mut cmd);
                plant.step(&cmd, dt);
            }
        });
        assert_eq!(plant.fault(), None, "{mode:?}");
        assert_eq!(allocations, 0, "{mode:?}: the reduced plant allocated");
    }
}
