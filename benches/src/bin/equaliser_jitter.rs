//! Does MIMO random equalisation fit beside the 1 kHz loop? Runs the control cycle's compute
//! (computed-torque update + the simulated plant's step, as `shaketable simulate` does) on
//! absolute CLOCK_MONOTONIC deadlines for `--seconds` (default 60) pinned to CPU 0, while a
//! second thread pinned to CPU 1 runs the 6×6 random controller with 4096-point frames:
//! `--equaliser off` (nothing), `paced` (one hop of 2048 samples every 2.048 s, as in a test)
//! or `saturate` (hops back to back: the second core fully busy with equalisation). Prints
//! wake-up jitter and cycle compute time (p50/p99/p99.9/max), overruns, and the equaliser's
//! hop count and CPU time per hop.
//!
//! `cargo run --release -p shaketable-benches --bin equaliser-jitter -- --equaliser paced`

use shaketable_canbus::clock::Clock;
use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::Dynamics;
use shaketable_kinematics::Table;
use shaketable_motion::control::{build_controller, ControllerConfig, PayloadConfig};
use shaketable_motion::io::{
    ActuatorCommand, CommandMode, Commands, Measurements, MotionController, Plant,
};
use shaketable_motion::profile;
use shaketable_runtime::rt::{setup, RtClock};
use shaketable_runtime::timing::Histogram;
use shaketable_sim::{SensorModel, SimPlant};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

fn arg(name: &str) -> Option<String> {
    let a: Vec<String> = std::env::args().collect();
    a.iter()
        .position(|x| x == name)
        .and_then(|i| a.get(i + 1).cloned())
}

fn cpu_ns() -> u64 {
    nix::time::clock_gettime(nix::time::ClockId::CLOCK_THREAD_CPUTIME_ID)
        .map(|t| t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64)
        .unwrap_or(0)
}

fn main() {
    let seconds: f64 = arg("--seconds")
        .and_then(|s| s.parse().ok())
        .unwrap_or(60.0);
    let mode = arg("--equaliser").unwrap_or_else(|| "off".into());
    if !["off", "paced", "saturate"].contains(&mode.as_str()) {
        eprintln!("--equaliser: off, paced or saturate");
        std::process::exit(2);
    }
    let stop = Arc::new(AtomicBool::new(false));
    let hops = Arc::new(AtomicU64::new(0));
    let hop_cpu = Arc::new(AtomicU64::new(0));
    let eq = (mode != "off").then(|| {
        let (stop, hops, hop_cpu, paced) =
            (stop.clone(), hops.clone(), hop_cpu.clone(), mode == "paced");
        std::thread::spawn(move || {
            for l in setup(None, &[1], false).lines {
                eprintln!("equaliser thread: {l}");
            }
            let mut rc = shaketable_benches::equaliser(4096);
            let clock = RtClock::new();
            let mut next = clock.now();
            while !stop.load(Ordering::Relaxed) {
                let c0 = cpu_ns();
                std::hint::black_box(shaketable_benches::equaliser_hop(&mut rc, 2048));
                hop_cpu.fetch_add(cpu_ns() - c0, Ordering::Relaxed);
                hops.fetch_add(1, Ordering::Relaxed);
                if paced {
                    next += 2_048_000_000;
                    clock.sleep_until(next);
                }
            }
        })
    });
    for l in setup(None, &[0], true).lines {
        eprintln!("loop thread: {l}");
    }
    let table = Table::reference();
    let hyd = Hydraulics::reference().unwrap_or_else(|e| panic!("{e}"));
    let cfg = ControllerConfig {
        payload: PayloadConfig::rated(),
        ..ControllerConfig::default()
    };
    let mut ctrl =
        build_controller(&cfg, &table, &hyd, CommandMode::Spool).unwrap_or_else(|e| panic!("{e}"));
    let truth = Dynamics::with_payload(&table, PayloadConfig::rated().payload())
        .unwrap_or_else(|e| panic!("{e}"));
    let mut plant = SimPlant::new(truth, hyd, &table.home(), SensorModel::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let traj = profile::default_profile(table.home().to_vector()).unwrap_or_else(|e| panic!("{e}"));
    let mut m = Measurements::zero();
    let mut cmd = Commands {
        mode: CommandMode::Spool,
        actuators: shaketable_kinematics::PerActuator([ActuatorCommand::hold(0.0); 6]),
    };
    plant.measure(&mut m);
    ctrl.reset(&m);
    let clock = RtClock::new();
    let period = 1_000_000u64;
    let n = (seconds * 1000.0) as u64;
    let (mut wake, mut compute) = (Histogram::new(), Histogram::new());
    let mut overruns = 0u64;
    let t0 = clock.now() + period;
    let wall = Instant::now();
    for k in 0..n {
        let deadline = t0 + k * period;
        clock.sleep_until(deadline);
        let woke = clock.now();
        wake.record(woke.saturating_sub(deadline));
        let t = (k as f64 * 1e-3) % traj.duration();
        let sp = traj.sample(t);
        plant.measure(&mut m);
        let _ = ctrl.update(&sp, &m, 1e-3, &mut cmd);
        plant.step(&cmd, 1e-3);
        let done = clock.now();
        compute.record(done - woke);
        if done > deadline + period {
            overruns += 1;
        }
    }
    stop.store(true, Ordering::Relaxed);
    if let Some(h) = eq {
        let _ = h.join();
    }
    let [w50, w99, w999, wmax] = wake.summary_us();
    let [c50, c99, c999, cmax] = compute.summary_us();
    let h = hops.load(Ordering::Relaxed);
    println!(
        "equaliser {mode}: {n} cycles in {:.1} s, {overruns} overruns; wake-up jitter p50/p99/p99.9/max {w50:.0}/{w99:.0}/{w999:.0}/{wmax:.0} µs; compute {c50:.1}/{c99:.1}/{c999:.1}/{cmax:.1} µs; equaliser hops {h} ({:.3} ms CPU per hop)",
        wall.elapsed().as_secs_f64(),
        if h > 0 { hop_cpu.load(Ordering::Relaxed) as f64 / h as f64 * 1e-6 } else { 0.0 }
    );
}
