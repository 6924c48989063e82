//! The control update, the trajectory sample and the simulated plant step allocate nothing:
//! a counting global allocator over many cycles of each law.

use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::Dynamics;
use shaketable_kinematics::Table;
use shaketable_motion::control::{build_controller, ControllerConfig, Law};
use shaketable_motion::io::{
    ActuatorCommand, CommandMode, Commands, Measurements, MotionController, Plant,
};
use shaketable_motion::profile;
use shaketable_sim::{SensorModel, SimPlant};

#[global_allocator]
static ALLOC: shaketable_testkit::CountingAllocator = shaketable_testkit::CountingAllocator;

#[test]
fn control_update_trajectory_sample_and_plant_step_do_not_allocate() {
    let table = Table::reference();
    let hyd = Hydraulics::reference().unwrap_or_else(|e| panic!("{e}"));
    let traj = profile::default_profile(table.home().to_vector()).unwrap_or_else(|e| panic!("{e}"));
    for law in Law::ALL {
        for mode in [CommandMode::Spool, CommandMode::PositionForce] {
            let cfg = ControllerConfig {
                law,
                ..ControllerConfig::default()
            };
            let mut ctrl =
                build_controller(&cfg, &table, &hyd, mode).unwrap_or_else(|e| panic!("{e}"));
            let dynamics = Dynamics::new(&table).unwrap_or_else(|e| panic!("{e}"));
            let mut plant = SimPlant::new(dynamics, hyd, &table.home(), SensorModel::default())
                .unwrap_or_else(|e| panic!("{e}"));
            let mut m = Measurements::zero();
            let mut cmd = Commands {
                mode,
                actuators: shaketable_kinematics::PerActuator([ActuatorCommand::hold(0.0); 6]),
            };
            plant.measure(&mut m);
            ctrl.reset(&m);
            let (results, allocations) = shaketable_testkit::count_allocations(|| {
                let mut ok = 0usize;
                for k in 0..300 {
                    let sp = traj.sample(k as f64 * 1e-3 + 1.0);
                    plant.measure(&mut m);
                    ok += usize::from(ctrl.update(&sp, &m, 1e-3, &mut cmd).is_ok());
                    plant.step(&cmd, 1e-3);
                }
                ok
            });
            assert_eq!(results, 300, "{} {:?}: failed updates", law.name(), mode);
            assert_eq!(allocations, 0, "{} {:?} allocated", law.name(), mode);
        }
    }
}
