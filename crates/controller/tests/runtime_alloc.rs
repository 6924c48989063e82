//! The runtime's cycle allocates nothing: a counting global allocator, armed only inside
//! `Runtime::cycle` on the loop thread, over a whole simulated run (commissioning done, then
//! every lifecycle state of the default 6-DOF sine with the real controller, plant, telemetry
//! and event queues on the in-memory bus, about 11 000 cycles). The simulated drives, called
//! back from the cycle, are paused out of the count.

use std::sync::mpsc::sync_channel;

use shaketable_canbus::clock::{Clock, ManualClock};
use shaketable_canbus::master::Network;
use shaketable_canbus::transport::mem::MemBus;
use shaketable_controller::control::build_controller;
use shaketable_controller::deployment::Deployment;
use shaketable_controller::runtime::driver;
use shaketable_controller::runtime::engine::{Event, Runtime, RuntimeConfig};
use shaketable_controller::runtime::lifecycle::State;
use shaketable_controller::runtime::simnodes::SimNodes;
use shaketable_controller::sim::{SensorModel, SimPlant};
use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::Dynamics;
use shaketable_kinematics::{Pose, Table, Vector6};

#[global_allocator]
static ALLOC: shaketable_testkit::CountingAllocator = shaketable_testkit::CountingAllocator;

#[test]
fn the_cycle_allocates_nothing_over_a_whole_simulated_run() {
    let table_cfg = shaketable_kinematics::config::TableConfig::reference();
    let table: Table = table_cfg.table;
    let dep = Deployment::default_deployment().unwrap();
    let plan = dep.network().unwrap();
    let ccfg = dep.controller_config().unwrap();
    let hyd = Hydraulics::from_config(&table_cfg).unwrap();
    let ctrl = build_controller(&ccfg, &table, &hyd, dep.can.command_mode).unwrap();
    let home = table.home().to_vector();
    let traj = shaketable_controller::profile::default_profile(home).unwrap();
    let truth = Dynamics::with_payload(&table, ccfg.payload.payload()).unwrap();
    let rest = Pose::from_vector(&(home + Vector6::new(0.0, 0.0, -0.02, 0.0, 0.0, 0.0)));
    let plant = SimPlant::new(truth, hyd, &rest, SensorModel::default()).unwrap();

    let clock = ManualClock::new();
    let fd = plan.buses.iter().any(|b| b.is_fd());
    let buses: Vec<MemBus> = plan
        .buses
        .iter()
        .map(|b| MemBus::new(clock.clone(), b.index))
        .collect();
    let mut net = Network::new(&plan, buses.iter().map(|b| b.port(fd)).collect());
    let cfg = RuntimeConfig::new(&dep, &table);
    let h = [home[0], home[1], home[2], home[3], home[4], home[5]];
    let mut sim = SimNodes::new(
        &plan,
        buses.iter().map(|b| b.port(fd)).collect(),
        plant,
        cfg.calibration(),
        cfg.sensor_frame(),
        h,
    );
    sim.boot().unwrap();
    driver::commission(
        &mut net,
        dep.can.heartbeat_period_ms,
        dep.can.heartbeat_timeout_ms,
        2_000_000_000,
        &mut || sim.pump().unwrap(),
    )
    .unwrap();
    let (ev_tx, ev_rx) = sync_channel::<Event>(4096);
    let dir = std::env::temp_dir().join(format!("shaketable-alloc-{}", std::process::id()));
    let (tel_tx, writer) = shaketable_controller::telemetry::open(
        &dir,
        "alloc",
        dep.telemetry.queue_capacity,
        false,
        serde_json::json!({}),
    )
    .unwrap();
    // As `shaketable simulate` runs it: the cycles also timed on CLOCK_MONOTONIC.
    let mut rt = Runtime::new(cfg, table, ctrl, traj, &net)
        .with_events(ev_tx)
        .with_telemetry(tel_tx)
        .with_wall_compute();

    let period = rt.config().period_ns;
    let mut next = clock.now() + period;
    let mut cycles = 0u64;
    let mut running = 0u64;
    // (cycle, state after it, allocations in it): named in the failure message.
    let mut at: Vec<(u64, State, usize)> = Vec::new();
    let mut allocations = 0usize;
    for _ in 0..200_000u64 {
        clock.sleep_until(next);
        let wake = clock.now();
        let ((), n) = shaketable_testkit::count_allocations(|| {
            rt.cycle(&mut net, next, wake, &mut || {
                // The simulated drives are not the controller's cycle.
                shaketable_testkit::paused(|| sim.pump().unwrap());
            })
        });
        if n != 0 {
            at.push((cycles, rt.state(), n));
            allocations += n;
        }
        cycles += 1;
        if rt.state() == State::Running {
            running += 1;
        }
        // The event queue is drained off the cycle, as the event thread does.
        while ev_rx.try_recv().is_ok() {}
        if matches!(rt.state(), State::Finalized | State::Fault) {
            break;
        }
        next += period;
    }
    let out = rt.outcome();
    drop(rt);
    let summary = writer.finish(serde_json::json!({})).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(out.state, State::Finalized, "{:?}", out.cause);
    assert!(running > 9_000, "{running} running cycles of {cycles}");
    assert!(cycles > 10_000, "{cycles}");
    assert_eq!(
        summary.written + summary.dropped,
        cycles,
        "telemetry records"
    );
    assert_eq!(
        allocations, 0,
        "allocations inside Runtime::cycle over {cycles} cycles, at (cycle, state, n): {at:?}"
    );
}
