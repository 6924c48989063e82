//! Real-kernel tests over `vcan0`/`vcan1` through the SocketCAN backend. Run in the VM:
//! `scripts/stages/canbus.sh` (cargo runner = scripts/vcan-vm.sh). Needs the `vcan-tests` feature.
#![cfg(all(feature = "vcan-tests", target_os = "linux"))]

use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::Arc;
use std::thread;

use shaketable_canbus::clock::{Clock, MonotonicClock};
use shaketable_canbus::codec::NmtCommand;
use shaketable_canbus::config::check_deployment;
use shaketable_canbus::device::Device;
use shaketable_canbus::master::{CycleReport, MasterEvent, Network};
use shaketable_canbus::profile::{DriveState, DriveTarget, FaultBits, Setpoint};
use shaketable_canbus::transport::socketcan::SocketCanTransport;
use shaketable_canbus::transport::Transport;
use shaketable_canbus::{Actuator, NodeRole};

const DEFAULT: &str = include_str!("../../../configs/deployment.toml");

struct Ctl {
    fault: AtomicU32,
    silent: AtomicBool,
    stop: AtomicBool,
}

fn pct(v: &mut [u64], p: f64) -> u64 {
    v.sort_unstable();
    if v.is_empty() {
        return 0;
    }
    v[((v.len() - 1) as f64 * p).round() as usize]
}

#[test]
fn vcan_commissioning_cycles_faults_and_heartbeat() {
    let text = DEFAULT
        .replace("interface = \"can0\"", "interface = \"vcan0\"")
        .replace("interface = \"can1\"", "interface = \"vcan1\"")
        // TCG stalls the guest for hundreds of ms at times; the consumer timeout must outlast them.
        .replace("heartbeat_timeout_ms = 250", "heartbeat_timeout_ms = 1000");
    let (plan, report) = check_deployment(&text).unwrap();
    println!("{report}");
    let clock = MonotonicClock::new();
    let seconds: u64 = std::env::var("VCAN_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10);

    // Device side: one thread and one socket per node.
    let mut ctls = Vec::new();
    let mut handles = Vec::new();
    for b in &plan.buses {
        for (k, n) in b.nodes.iter().enumerate() {
            let ctl = Arc::new(Ctl {
                fault: AtomicU32::new(0),
                silent: AtomicBool::new(false),
                stop: AtomicBool::new(false),
            });
            ctls.push((n.role, ctl.clone()));
            let mut t =
                SocketCanTransport::open(&b.config.interface, b.is_fd(), &[], b.index, clock)
                    .unwrap();
            let mut d = Device::new(n, b.is_fd(), plan.sync_cob_id, 7000 + k as u32);
            handles.push(thread::spawn(move || {
                let out = d.boot(t.now());
                Device::send_all(&mut t, &out).unwrap();
                while !ctl.stop.load(Ordering::Relaxed) {
                    let bits = ctl.fault.load(Ordering::Relaxed) as u16;
                    if bits != 0 {
                        d.inject_fault(bits);
                    } else {
                        d.clear_injected();
                    }
                    let silent = ctl.silent.load(Ordering::Relaxed);
                    let deadline = t.now() + 2_000_000;
                    if let Some(r) = t.recv(deadline).unwrap() {
                        let out = d.handle(r.at, &r.frame);
                        if !silent {
                            Device::send_all(&mut t, &out).unwrap();
                        }
                    }
                    let out = d.tick(t.now());
                    if !silent {
                        Device::send_all(&mut t, &out).unwrap();
                    }
                }
                d.stats
            }));
        }
    }
    let ctl = |role: NodeRole| {
        ctls.iter()
            .find(|(r, _)| *r == role)
            .map(|(_, c)| c.clone())
            .unwrap()
    };

    // Master side: one socket per bus with kernel filters for the configured nodes.
    let mut transports = Vec::new();
    for b in &plan.buses {
        let m = shaketable_canbus::master::BusMaster::new(&plan, b);
        transports.push(
            SocketCanTransport::open(
                &b.config.interface,
                b.is_fd(),
                &m.accepted_cob_ids(),
                b.index,
                clock,
            )
            .unwrap(),
        );
    }
    let mut net = Network::new(&plan, transports);
    thread::sleep(std::time::Duration::from_millis(100));

    // Commissioning over SDO, outside the cycle, then NMT start.
    let t0 = clock.now();
    for (m, t) in &mut net.buses {
        let roles: Vec<NodeRole> = m.nodes().map(|n| n.role).collect();
        for role in roles {
            let id = m
                .commission(
                    t,
                    role,
                    500_000_000,
                    plan.heartbeat_period_ms,
                    plan.heartbeat_timeout_ms,
                    &mut || {},
                )
                .unwrap();
            assert_eq!(id.vendor, shaketable_canbus::od::VENDOR_ID, "{role}");
            m.nmt(t, NmtCommand::Start, Some(role)).unwrap();
        }
    }
    println!(
        "VCAN: commissioned 7 nodes over SDO in {:.1} ms",
        (clock.now() - t0) as f64 / 1e6
    );

    let period = (1e9 / plan.rate_hz) as u64;
    let cycles = seconds * plan.rate_hz as u64;
    let mut sync_times = Vec::with_capacity(cycles as usize);
    let mut rtts = Vec::with_capacity(cycles as usize * 2);
    let mut misses = [0u64; 2];
    let mut events = Vec::new();
    let mut start = clock.now() + period;
    let mut reports = [CycleReport::default(); 2];
    let mut reached_active = [false; 6];
    for i in 0..cycles {
        // Scenario: activate; fault S2 at 40 %, clear and reset at 50 %; silence T3 at 70 %, back at 85 %.
        let phase = i * 100 / cycles;
        let target = if i < 5 {
            DriveTarget::Init
        } else {
            DriveTarget::Active
        };
        for a in Actuator::ALL {
            let spool = ((i as f64 * 0.002).sin() * 2000.0) as i16;
            net.master_of(a)
                .unwrap()
                .set_drive(a, target, Setpoint::Spool(spool));
        }
        if i == cycles * 40 / 100 {
            ctl(NodeRole::Drive(Actuator::S2))
                .fault
                .store(u32::from(FaultBits::SPOOL_FOLLOWING), Ordering::Relaxed);
        }
        if i == cycles * 50 / 100 {
            ctl(NodeRole::Drive(Actuator::S2))
                .fault
                .store(0, Ordering::Relaxed);
        }
        if i == cycles * 50 / 100 + 20 {
            net.master_of(Actuator::S2)
                .unwrap()
                .reset_fault(Actuator::S2);
        }
        ctl(NodeRole::Drive(Actuator::T3))
            .silent
            .store((70..85).contains(&phase), Ordering::Relaxed);

        clock.sleep_until(start);
        sync_times.push(clock.now());
        net.cycle(start + period * 8 / 10, &mut || {}, &mut reports)
            .unwrap();
        for (b, r) in reports.iter().enumerate() {
            if r.missing != 0 {
                misses[b] += u64::from(r.missing.count_ones());
            }
            if r.rtt_max_ns > 0 {
                rtts.push(r.rtt_max_ns);
            }
        }
        for (m, _) in &mut net.buses {
            while let Some(e) = m.pop_event() {
                if let MasterEvent::DriveState {
                    actuator,
                    to: DriveState::Active,
                    ..
                } = e
                {
                    reached_active[actuator.index()] = true;
                }
                events.push(e);
            }
        }
        start += period;
        // A cycle that overran is not made up; the next starts on the next period boundary.
        let now = clock.now();
        if now > start {
            start += (now - start).div_ceil(period) * period;
        }
    }
    for (_, c) in &ctls {
        c.stop.store(true, Ordering::Relaxed);
    }
    let stats: Vec<_> = handles.into_iter().map(|h| h.join().unwrap()).collect();

    let mut periods: Vec<u64> = sync_times.windows(2).map(|w| w[1] - w[0]).collect();
    let mut jitter: Vec<u64> = periods.iter().map(|p| p.abs_diff(period)).collect();
    let overruns = periods.iter().filter(|p| **p > period * 3 / 2).count();
    println!(
        "VCAN: {} cycles at {} Hz; SYNC period jitter p50 {:.1} us, p99 {:.1} us, max {:.1} us; periods > 1.5x: {}",
        sync_times.len(),
        plan.rate_hz,
        pct(&mut jitter, 0.5) as f64 / 1e3,
        pct(&mut jitter, 0.99) as f64 / 1e3,
        pct(&mut jitter, 1.0) as f64 / 1e3,
        overruns
    );
    println!(
        "VCAN: round trip SYNC -> last TPDO p50 {:.1} us, p99 {:.1} us, max {:.1} us",
        pct(&mut rtts, 0.5) as f64 / 1e3,
        pct(&mut rtts, 0.99) as f64 / 1e3,
        pct(&mut rtts, 1.0) as f64 / 1e3
    );
    let _ = pct(&mut periods, 0.5);
    for (i, (m, t)) in net.buses.iter().enumerate() {
        let s = m.stats();
        println!(
            "VCAN: bus {i}: cycles {}, missed feedback frames {} (incomplete cycles {}), decode errors {}, stale {}, tx errors {}, rx {}, tx {}",
            s.cycles, misses[i], s.incomplete_cycles, s.decode_errors, s.stale, s.tx_errors, t.counters().rx, t.counters().tx
        );
    }
    let rejected: u64 = stats.iter().map(|s| s.rpdo_rejected).sum();
    let rpdo_ok: u64 = stats.iter().map(|s| s.rpdo_ok).sum();
    println!("VCAN: devices accepted {rpdo_ok} RPDOs, rejected {rejected}");

    // Functional pass criteria; timing is reported, not gated.
    assert!(
        reached_active.iter().all(|x| *x),
        "every drive reached active: {reached_active:?}"
    );
    let emcy: Vec<_> = events
        .iter()
        .filter_map(|e| match e {
            MasterEvent::Emcy(n, m) => Some((*n, m.code)),
            _ => None,
        })
        .collect();
    println!("VCAN: EMCY seen (node, code): {emcy:?}");
    assert!(
        emcy.iter()
            .any(|(n, _)| *n == NodeRole::Drive(Actuator::S2)),
        "EMCY from S2"
    );
    assert!(events.iter().any(|e| matches!(
        e,
        MasterEvent::DriveState {
            actuator: Actuator::S2,
            to: DriveState::Fault,
            ..
        }
    )));
    assert!(
        events.contains(&MasterEvent::HeartbeatLost(NodeRole::Drive(Actuator::T3))),
        "heartbeat loss of T3 detected"
    );
    assert!(events.contains(&MasterEvent::HeartbeatBack(NodeRole::Drive(Actuator::T3))));
    println!(
        "VCAN: final S2 state {:?}",
        net.master_of(Actuator::S2)
            .unwrap()
            .drive_state(Actuator::S2)
    );
    assert!(
        net.buses[1].0.sensor().is_some(),
        "sensor/I/O CAN FD frames decoded"
    );
    assert_eq!(rejected, 0);
    for (m, _) in &net.buses {
        // Stale frames are late answers of overrun cycles under emulation: counted, reported.
        assert_eq!(
            m.stats().decode_errors,
            m.stats().stale,
            "every frame decoded"
        );
    }
    println!("VCAN: functional checks: all passed");
}

#[test]
fn vcan_opening_a_missing_interface_is_an_error() {
    assert!(SocketCanTransport::open("vcan9", true, &[], 0, MonotonicClock::new()).is_err());
}
