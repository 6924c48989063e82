//! The control update, the trajectory sample and the simulated plant step allocate nothing:
//! a counting global allocator over many cycles of each law.
#![allow(unsafe_code)]

use shaketable_controller::control::{build_controller, ControllerConfig, Law};
use shaketable_controller::io::{
    ActuatorCommand, CommandMode, Commands, Measurements, MotionController, Plant,
};
use shaketable_controller::profile;
use shaketable_controller::sim::{SensorModel, SimPlant};
use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::Dynamics;
use shaketable_kinematics::Table;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator and only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
                actuators: [ActuatorCommand::hold(0.0); 6],
            };
            plant.measure(&mut m);
            ctrl.reset(&m);
            let before = ALLOCATIONS.load(Ordering::SeqCst);
            for k in 0..300 {
                let sp = traj.sample(k as f64 * 1e-3 + 1.0);
                plant.measure(&mut m);
                let r = ctrl.update(&sp, &m, 1e-3, &mut cmd);
                assert!(r.is_ok(), "{r:?}");
                plant.step(&cmd, 1e-3);
            }
            let after = ALLOCATIONS.load(Ordering::SeqCst);
            assert_eq!(after - before, 0, "{} {:?} allocated", law.name(), mode);
        }
    }
}
