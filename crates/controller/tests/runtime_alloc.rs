//! The runtime's cycle allocates nothing: a counting global allocator, armed only inside
//! `Runtime::cycle` on the loop thread, over a whole simulated run (commissioning done, then
//! every lifecycle state of the default 6-DOF sine with the real controller, plant, telemetry
//! and event queues on the in-memory bus, about 11 000 cycles; the control point
//! reconstructed from the accelerometer array's raw TPDO3 channels each cycle; the live
//! console's tap enabled at 50 frames/s, read for half of each 5 s and left full for the
//! other half, so both its send and its drop are counted; each frame's per-node NMT states
//! and heartbeat ages, read through `Hardware::node_health` inside the counted cycle, are
//! checked too). The simulated drives, called back from the cycle, are paused out of the
//! count.

use shaketable_canbus::clock::{Clock, ManualClock};
use std::rc::Rc;

use shaketable_canbus::transport::mem::MemBus;
use shaketable_canbus::transport::mem::{AroundPeers, MemPort};
use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::Dynamics;
use shaketable_kinematics::pose::angular_rate_matrix;
use shaketable_kinematics::{Pose, Table, Vector6};
use shaketable_motion::control::build_controller;
use shaketable_motion::io::Measurements;
use shaketable_runtime::deployment::Deployment;
use shaketable_runtime::driver;
use shaketable_runtime::engine::{Event, Runtime, RuntimeConfig};
use shaketable_runtime::hardware::{Commissioning, Hardware};
use shaketable_runtime::lifecycle::State;
use shaketable_runtime::link::Decode;
use shaketable_runtime::source::{PreparedTest, Source, TestOptions};
use shaketable_sim::hardware::SimHardware;
use shaketable_sim::nodes::SimNodes;
use shaketable_sim::{SensorModel, SimPlant};
use shaketable_vibration::array::Array;

#[global_allocator]
static ALLOC: shaketable_testkit::CountingAllocator = shaketable_testkit::CountingAllocator;

#[test]
fn the_cycle_allocates_nothing_over_a_whole_simulated_run() {
    let (running, _) = counted_run(SensorModel::default(), &mut |home| {
        Source::Profile(shaketable_motion::profile::default_profile(home).unwrap())
    });
    assert!(running > 9_000, "{running} running cycles");
}

/// The control point the runtime reconstructs each cycle from the array's raw channels as
/// they cross the CAN link (TPDO3, 1 mg per count) equals the simulation's own
/// reconstruction of the same sample (the same `Array::pose_accelerations` on the unrounded
/// channels with the true rates) to the link's quantisation: a channel rounded by at most
/// half a count moves coordinate j by at most ½ mg · Σ_k |(T G⁺)_jk| (T the platform-to-base
/// rotation, for the angles also E⁻¹), and that half-count bound is what is asserted: the
/// runtime's rate estimate (the poses' difference quotient carried to now, in the
/// centripetal term) stays within it. Exact plant sensors, so only the wire rounds; the
/// flexible platform, the channels' noise and misalignment are on.
#[test]
fn the_control_point_through_can_is_the_direct_reconstruction_to_the_quantisation() {
    let (_, c) = counted_run(SensorModel::exact(3), &mut |home| {
        Source::Profile(shaketable_motion::profile::default_profile(home).unwrap())
    });
    assert!(c.compared > 9_000, "{} cycles compared", c.compared);
    eprintln!(
        "array through CAN: worst |runtime - direct| / (1/2 count through |T G+|) per coordinate \
         {:?}, worst raw channel difference {:.3} counts, over {} running cycles; \
         worst error x y z {:?} m/s2, roll pitch yaw {:?} rad/s2",
        c.ratio,
        c.raw_counts,
        c.compared,
        &c.worst[..3],
        &c.worst[3..]
    );
    assert!(c.raw_counts <= 0.5 + 1e-9, "{}", c.raw_counts);
    // Measured: 0.73–0.93 of the half-count bound (the rate estimate's share is small).
    for (j, r) in c.ratio.iter().enumerate() {
        assert!(*r <= 1.0, "coordinate {j}: {r} x the half-count bound");
    }
}

/// How the runtime's control point compared with the plant's own reconstruction.
#[derive(Default)]
struct Compared {
    /// Running cycles compared.
    compared: u64,
    /// Worst |runtime − direct| / (½ count through |T G⁺|), per coordinate.
    ratio: [f64; 6],
    /// Worst |runtime − direct| per coordinate.
    worst: [f64; 6],
    /// Worst difference of a raw channel, counts (the wire's rounding: at most ½).
    raw_counts: f64,
}

/// A live vibration test (identification, then random with a response limit on a specimen
/// channel) as the running state's source: the loop's side of the test allocates nothing
/// either (the test controller's thread may, and is not counted).
#[test]
fn a_live_vibration_test_allocates_nothing_in_the_cycle() {
    let d = std::env::temp_dir().join(format!("shaketable-alloc-live-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let spec = d.join("t.toml");
    std::fs::write(
        &spec,
        "schema_version = 1\nname = \"alloc\"\ntype = \"random\"\n\
         [identification]\nframe = 512\naverages = 12\n\
         [levels]\nsteps = [[-6.0, 2.0], [0.0, 6.0]]\n\
         [random]\nframe = 512\nband = [5.0, 40.0]\n\
         [[random.reference]]\ndof = \"x\"\npsd = [[5.0, 0.002], [40.0, 0.002]]\n\
         [[limit]]\nchannel = 0\ndof = \"x\"\npsd = [[1.0, 0.01], [100.0, 0.01]]\n",
    )
    .unwrap();
    let mut test = None;
    let (running, _) = counted_run(SensorModel::default(), &mut |home| {
        let t = PreparedTest::load(
            &TestOptions {
                writer: shaketable_controller::report::test::write_spec,
                spec: spec.clone(),
                frf: None,
                out: d.join("out"),
            },
            1000.0,
            4,
        )
        .unwrap();
        let (src, run) = t.start(1000.0, 4, home).unwrap();
        test = Some(run);
        Source::Test(Box::new(src))
    });
    let outcome = test.unwrap().finish();
    let _ = std::fs::remove_dir_all(&d);
    let r = outcome.result.unwrap();
    assert!(r.abort.is_none(), "{:?}", r.abort);
    assert!(outcome.streamed > 10_000, "{}", outcome.streamed);
    assert!(running > 10_000, "{running} running cycles");
}

/// Runs the source `make(home)` gives through a whole simulated run with the allocation
/// counter armed inside `Runtime::cycle`; returns the running cycles.
fn counted_run(sensors: SensorModel, make: &mut dyn FnMut(Vector6) -> Source) -> (u64, Compared) {
    let table_cfg = shaketable_kinematics::config::TableConfig::reference();
    let table: Table = table_cfg.table;
    let dep = Deployment::default_deployment().unwrap();
    let plan = dep.network().unwrap();
    let ccfg = dep.controller_config().unwrap();
    let hyd = Hydraulics::from_config(&table_cfg).unwrap();
    let ctrl = build_controller(&ccfg, &table, &hyd, dep.can.command_mode).unwrap();
    let home = table.home().to_vector();
    let source = make(home);
    let truth = Dynamics::with_payload(&table, ccfg.payload.payload()).unwrap();
    let rest = Pose::from_vector(&(home + Vector6::new(0.0, 0.0, -0.02, 0.0, 0.0, 0.0)));
    let mut plant = SimPlant::new(truth, hyd, &rest, sensors).unwrap();
    plant
        .set_specimens(&[shaketable_sim::Specimen {
            dof: 0,
            frequency: 18.0,
            damping: 0.05,
        }])
        .unwrap();
    // The deployment's control array on the flexible platform: the simulated sensor node
    // sends its raw channels (TPDO3) and the runtime reconstructs the control point from
    // them in the cycle (`Decode::with_array`), under the count.
    let array = dep.accelerometer_array().unwrap();
    assert!(array.is_some(), "the default deployment has an array");
    plant.set_control_sensor(
        array,
        shaketable_dynamics::flex::FlexModes::from_config(&table_cfg).unwrap(),
        &shaketable_sim::ArrayNoise {
            density: shaketable_sim::CHANNEL_NOISE_DENSITY,
            misalignment_rad: shaketable_sim::MISALIGNMENT_RAD,
            seed: 7,
        },
        dep.loop_.rate_hz,
        table.gravity,
    );

    let clock = ManualClock::new();
    let fd = plan.buses.iter().any(|b| b.is_fd());
    let buses: Vec<MemBus> = plan
        .buses
        .iter()
        .map(|b| MemBus::new(clock.clone(), b.index))
        .collect();
    let master_ports: Vec<MemPort> = buses.iter().map(|b| b.port(fd)).collect();
    // With the hydraulics: the valve-model and pressure checks run under the count too.
    let cfg = RuntimeConfig::new(&dep, &table).with_hydraulics(&hyd);
    let h = [home[0], home[1], home[2], home[3], home[4], home[5]];
    let sim = SimNodes::new(
        &plan,
        buses.iter().map(|b| b.port(fd)).collect(),
        plant,
        cfg.calibration(),
        cfg.sensor_frame(),
        h,
    );
    // The simulated drives answer from the master's transport inside the cycle: they are not
    // the controller's cycle, so they are paused out of the count.
    let around: AroundPeers = Rc::new(|run: &mut dyn FnMut()| shaketable_testkit::paused(run));
    let decode = Decode::new(cfg.calibration(), cfg.sensor_frame(), &h).with_array(
        array.expect("an array"),
        table.gravity,
        dep.loop_.rate_hz,
    );
    let mut hw =
        SimHardware::new(&plan, master_ports, sim, decode, cfg.mode, Some(around)).unwrap();
    hw.commission(&Commissioning {
        heartbeat_period_ms: dep.can.heartbeat_period_ms,
        heartbeat_timeout_ms: dep.can.heartbeat_timeout_ms,
        timeout_ns: 2_000_000_000,
    })
    .unwrap();
    let (ev_tx, mut ev_rx) = shaketable_runtime::queue::bounded::<Event>(4096);
    // One directory per run: the tests run in parallel.
    static RUN: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = RUN.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("shaketable-alloc-{}-{n}", std::process::id()));
    let (tel_tx, writer) = shaketable_runtime::telemetry::open(
        &dir,
        "alloc",
        dep.telemetry.queue_capacity,
        serde_json::json!({}),
    )
    .unwrap();
    // As `shaketable simulate` runs it: the cycles also timed on CLOCK_MONOTONIC.
    let every = shaketable_runtime::tap::decimation(dep.loop_.rate_hz, 50.0);
    let (tap_tx, mut tap_rx) = shaketable_runtime::tap::tap(every);
    let mut rt = Runtime::new(cfg, table, ctrl, source)
        .with_events(ev_tx)
        .with_telemetry(tel_tx)
        .with_console(tap_tx)
        .with_wall_compute();

    let period = rt.config().period_ns;
    let mut next = clock.now() + period;
    let mut cycles = 0u64;
    let mut running = 0u64;
    // (cycle, state after it, allocations in it): named in the failure message.
    let mut at: Vec<(u64, State, usize)> = Vec::new();
    let mut allocations = 0usize;
    let mut compared = Compared::default();
    let array = array.unwrap();
    // Frames of the running state read off the tap, those with every node operational and
    // a heartbeat younger than the period plus five loop periods, and the oldest heartbeat
    // seen in them (ns).
    let hb_bound = u64::from(dep.can.heartbeat_period_ms) * 1_000_000 + 5 * period;
    let (mut run_frames, mut healthy, mut hb_max) = (0u64, 0u64, 0u64);
    for _ in 0..200_000u64 {
        clock.sleep_until(next);
        let wake = clock.now();
        // As the lock-step driver does, outside the cycle: wait for the test controller.
        let t0 = std::time::Instant::now();
        while !rt.ready() && t0.elapsed() < driver::LOCKSTEP_TIMEOUT {
            std::thread::yield_now();
        }
        let ((), n) = shaketable_testkit::count_allocations(|| rt.cycle(&mut hw, next, wake));
        if n != 0 {
            at.push((cycles, rt.state(), n));
            allocations += n;
        }
        cycles += 1;
        if rt.state() == State::Running {
            running += 1;
            compare(
                &mut compared,
                rt.measurements(),
                hw.nodes().measurements(),
                &array,
            );
        }
        // The event queue is drained off the cycle, as the event thread does; the console's
        // tap for half of every 5000 cycles (the other half it fills and drops).
        while ev_rx.try_recv().is_some() {}
        if cycles % 5000 < 2500 {
            while let Some(f) = tap_rx.rx.try_recv() {
                if f.state != State::Running as u8 {
                    continue;
                }
                run_frames += 1;
                let op = shaketable_runtime::hardware::Nmt::Operational.code();
                if f.nmt.iter().all(|n| *n == op)
                    && f.heartbeat_age_ns
                        .iter()
                        .all(|a| a.is_some_and(|a| a < hb_bound))
                {
                    healthy += 1;
                }
                for a in f.heartbeat_age_ns.iter().flatten() {
                    hb_max = hb_max.max(*a);
                }
            }
        }
        if matches!(rt.state(), State::Finalized | State::Fault) {
            break;
        }
        next += period;
    }
    assert_eq!(hw.nodes().error(), None, "the simulated nodes' transport");
    let out = rt.outcome();
    drop(rt);
    let summary = writer.finish(serde_json::json!({}));
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(out.state, State::Finalized, "{:?}", out.cause);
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
    // The tap ran: one frame every `every` cycles, each either queued or dropped.
    use std::sync::atomic::Ordering;
    let sent = tap_rx.stats.sent.load(Ordering::Relaxed);
    let dropped = tap_rx.stats.dropped.load(Ordering::Relaxed);
    assert_eq!(
        sent + dropped,
        cycles.div_ceil(u64::from(every)),
        "console frames"
    );
    assert!(dropped > 0 && sent > 0, "sent {sent}, dropped {dropped}");
    // The node health read inside the counted cycle is the masters' view: every node
    // operational with a fresh heartbeat in every running frame.
    println!(
        "running frames {run_frames}, all nodes operational with a heartbeat < {} ms: \
         {healthy}; oldest heartbeat {:.1} ms",
        hb_bound as f64 * 1e-6,
        hb_max as f64 * 1e-6
    );
    assert!(run_frames > 50, "{run_frames} running frames read");
    assert_eq!(healthy, run_frames, "oldest heartbeat {hb_max} ns");
    (running, compared)
}

/// One cycle's comparison: the runtime's measurements `got` (through CAN) against the
/// sample the nodes sent, `sent` (the plant's direct reconstruction, unrounded).
fn compare(c: &mut Compared, got: &Measurements, sent: &Measurements, array: &Array) {
    if !got.array.fresh {
        return;
    }
    let count = shaketable_canbus::profile::ACCEL_MPS2_PER_COUNT;
    for (g, s) in got.array.values.iter().zip(&sent.array.values) {
        c.raw_counts = c.raw_counts.max((g - s).abs() / count);
    }
    let pose = Pose::from_vector(&sent.platform.pose);
    let rot = pose.rotation();
    let e_inv = angular_rate_matrix(&pose.angles).try_inverse().unwrap();
    let gain = array.pseudo_inverse();
    // ½ count on every channel through |T G⁺|, T = R for a_P, E⁻¹ R for α.
    let mut bound = [0.0; 6];
    for (i, b) in bound.iter_mut().enumerate() {
        let t = if i < 3 { rot } else { e_inv * rot };
        let row = t.row(i % 3) * gain.fixed_rows::<3>(if i < 3 { 0 } else { 3 });
        *b = 0.5 * count * row.iter().map(|v| v.abs()).sum::<f64>();
    }
    let (g, s) = (got.control_accelerations(), sent.control_accelerations());
    for j in 0..6 {
        let e = (g[j] - s[j]).abs();
        c.worst[j] = c.worst[j].max(e);
        c.ratio[j] = c.ratio[j].max(e / bound[j]);
    }
    c.compared += 1;
}
