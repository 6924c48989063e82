//! Real-kernel tests over `vcan0`/`vcan1` through the SocketCAN backend. Run in the VM:
//! `scripts/test.sh canbus` (cargo runner = scripts/vcan-vm.sh). Needs the `vcan-tests` feature
//! of `shaketable-canbus-vcan`.
//!
//! One thread is the controller (NMT master, SYNC producer, one socket per bus with kernel
//! filters); one thread is the drive simulator, serving all seven emulated nodes from one
//! filtered socket per bus. Why the first version failed (drives faulting on master-heartbeat
//! and command timeouts, "EMCY from S2" never seen): seven device threads on unfiltered
//! sockets, each woken by every frame, and candump writing to an emulated serial port left the
//! guest seconds behind; frames were stamped when read, so a device working off a backlog saw
//! a SYNC "later" than the master heartbeat queued behind it. Now frames carry their kernel
//! arrival time, candump logs to guest RAM, and two threads share the two vCPUs.
#![cfg(all(feature = "vcan-tests", target_os = "linux"))]

use std::sync::atomic::{AtomicBool, AtomicU16, Ordering};
use std::sync::Arc;
use std::thread;

use shaketable_canbus::clock::{Clock, MonotonicClock, Nanos};
use shaketable_canbus::codec::{NmtCommand, NmtState, MASTER_NODE_ID};
use shaketable_canbus::config::{check_deployment, NetworkPlan};
use shaketable_canbus::device::{Device, FrameBuf};
use shaketable_canbus::master::{BusMaster, CycleReport, MasterEvent, Network};
use shaketable_canbus::od;
use shaketable_canbus::profile::{
    DriveState, DriveTarget, FaultBits, IoInputs, IoOutputs, Setpoint,
};
use shaketable_canbus::sdo::{abort, ObjAddr, SdoError};
use shaketable_canbus::transport::socketcan::SocketCanTransport;
use shaketable_canbus::transport::Transport;
use shaketable_canbus::{Actuator, NodeRole};

const DEFAULT: &str = include_str!("../../../configs/deployment.toml");
const MS: Nanos = 1_000_000;

/// What the controller thread tells the simulator: scripted faults and silences per node.
struct NodeCtl {
    role: NodeRole,
    fault: AtomicU16,
    silent: AtomicBool,
}

struct SimCtl {
    nodes: Vec<NodeCtl>,
    stop: AtomicBool,
}

impl SimCtl {
    fn node(&self, role: NodeRole) -> &NodeCtl {
        self.nodes.iter().find(|n| n.role == role).unwrap()
    }
}

/// What the simulator reports after it stops.
struct SimResult {
    devices: Vec<Device>,
    /// Frames the simulator put on each bus.
    sent: [u64; 2],
    /// Longest time between two passes of the simulator loop (a guest stall, VM figure).
    max_pass_gap: Nanos,
}

fn pct(v: &mut [u64], p: f64) -> f64 {
    v.sort_unstable();
    if v.is_empty() {
        return 0.0;
    }
    v[((v.len() - 1) as f64 * p).round() as usize] as f64 / 1e3
}

/// Heartbeat consumer timeout in the VM, both directions. The deployment's 250 ms allows a
/// heartbeat 150 ms late; an emulated guest on a busy 2-core host stalls that long at times
/// (the simulator's longest pass gap is printed), so here a timeout is 1 s. The 250 ms path
/// runs in the in-memory tests, in simulated time.
const VM_HEARTBEAT_TIMEOUT_MS: u16 = 1000;
/// Socket receive buffers: a guest stall of a few hundred ms must not overflow them (the
/// checks count every frame).
const RX_BUFFER: usize = 4 << 20;
/// How long T3 stays silent: well past the consumer timeout.
const SILENCE: Nanos = 2_500 * MS;
/// Specimen channels the VM's sensor/I/O node has fitted (its TPDO2 carries them).
const VM_SPECIMEN_CHANNELS: u8 = 2;

fn vcan_plan() -> NetworkPlan {
    // The VM's own channel count, whatever the shipped file fits.
    let text: String = DEFAULT
        .lines()
        .filter(|l| !l.trim_start().starts_with("specimen_channels"))
        .flat_map(|l| [l, "\n"])
        .collect();
    let text = text
        .replace("interface = \"can0\"", "interface = \"vcan0\"")
        .replace("interface = \"can1\"", "interface = \"vcan1\"")
        .replace(
            "heartbeat_timeout_ms = 250",
            &format!("heartbeat_timeout_ms = {VM_HEARTBEAT_TIMEOUT_MS}"),
        )
        .replacen(
            "kind = \"sensor_io\"\n",
            &format!("kind = \"sensor_io\"\nspecimen_channels = {VM_SPECIMEN_CHANNELS}\n"),
            1,
        );
    let (plan, report) = check_deployment(&text).unwrap();
    assert_eq!(plan.heartbeat_timeout_ms, VM_HEARTBEAT_TIMEOUT_MS);
    assert!(plan
        .buses
        .iter()
        .flat_map(|b| &b.nodes)
        .any(|n| n.role == NodeRole::SensorIo && n.specimen_channels == VM_SPECIMEN_CHANNELS));
    println!("{report}");
    plan
}

/// The drive simulator: every node of every bus, one socket per bus, one wait over both.
fn simulator(plan: &NetworkPlan, clock: MonotonicClock, ctl: Arc<SimCtl>) -> SimResult {
    let mut buses: Vec<(SocketCanTransport, Vec<Device>)> = Vec::new();
    for b in &plan.buses {
        // Only what a node listens to: NMT, SYNC, the master heartbeat, its RPDOs and SDO.
        let mut accept = vec![0x000, plan.sync_cob_id, 0x700 + u16::from(MASTER_NODE_ID)];
        let mut devices = Vec::new();
        for (k, n) in b.nodes.iter().enumerate() {
            accept.extend([n.cobs.rpdo[0], n.cobs.rpdo[1], n.cobs.sdo_rx]);
            devices.push(Device::new(
                n,
                b.is_fd(),
                plan.sync_cob_id,
                7000 + 100 * b.index as u32 + k as u32,
            ));
        }
        let t = SocketCanTransport::open(&b.config.interface, b.is_fd(), &accept, b.index, clock)
            .unwrap();
        t.set_rx_buffer(RX_BUFFER).unwrap();
        buses.push((t, devices));
    }
    let mut sent = [0u64; 2];
    let mut send = |t: &mut SocketCanTransport, out: &FrameBuf, silent: bool, bus: usize| {
        if silent {
            return;
        }
        for f in out.as_slice() {
            t.send(f).unwrap();
            sent[bus] += 1;
        }
    };
    for (bus, (t, devices)) in buses.iter_mut().enumerate() {
        for d in devices.iter_mut() {
            let out = d.boot(t.now());
            send(t, &out, false, bus);
        }
    }
    let mut max_pass_gap = 0;
    let mut last_pass = clock.now();
    // After `stop`, one more wait of 100 ms with nothing arriving ends the loop: every frame
    // the controller sent is answered before the books are compared, however slow the guest.
    let mut stopping = false;
    loop {
        let now = clock.now();
        if !stopping {
            max_pass_gap = max_pass_gap.max(now - last_pass);
            stopping = ctl.stop.load(Ordering::Relaxed);
        }
        last_pass = now;
        let wait = if stopping { 100 * MS } else { 2 * MS };
        let ready = SocketCanTransport::wait_any(buses.iter().map(|(t, _)| t), now + wait).unwrap();
        if stopping && !ready {
            break;
        }
        for (bus, (t, devices)) in buses.iter_mut().enumerate() {
            for d in devices.iter_mut() {
                let c = ctl.node(d.role());
                match c.fault.load(Ordering::Relaxed) {
                    0 => d.clear_injected(),
                    bits => d.inject_fault(bits),
                }
            }
            // A node's timers run beside its frame handling, so the simulator ticks after
            // every frame. While a backlog is drained (the simulator thread was descheduled,
            // the master was not) it ticks at the frame's kernel arrival time, as a device
            // that had kept up would have; at the clock only once the queue is empty. Ticking
            // at the clock mid-backlog faulted every drive of a bus on a command timeout
            // (last command "older" than 250 ms) whenever this thread stalled that long.
            for _ in 0..64 {
                let r = t.try_recv().unwrap();
                let now = r.as_ref().map_or_else(|| t.now(), |r| r.at);
                for d in devices.iter_mut() {
                    let silent = ctl.node(d.role()).silent.load(Ordering::Relaxed);
                    if let Some(r) = &r {
                        let out = d.handle(r.at, &r.frame);
                        send(t, &out, silent, bus);
                    }
                    let out = d.tick(now);
                    send(t, &out, silent, bus);
                }
                if r.is_none() {
                    break;
                }
            }
        }
    }
    SimResult {
        devices: buses.into_iter().flat_map(|(_, d)| d).collect(),
        sent,
        max_pass_gap,
    }
}

/// A drive's state changes as the master saw them, `(from, to)`.
type Transitions = Vec<(Option<DriveState>, DriveState)>;

#[test]
fn vcan_commissioning_cycles_faults_and_heartbeat() {
    let plan = vcan_plan();
    let clock = MonotonicClock::new();
    let seconds: u64 = std::env::var("VCAN_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10)
        .max(10);
    let roles: Vec<NodeRole> = plan
        .buses
        .iter()
        .flat_map(|b| b.nodes.iter().map(|n| n.role))
        .collect();
    let ctl = Arc::new(SimCtl {
        nodes: roles
            .iter()
            .map(|r| NodeCtl {
                role: *r,
                fault: AtomicU16::new(0),
                silent: AtomicBool::new(false),
            })
            .collect(),
        stop: AtomicBool::new(false),
    });

    // Master side first, so no boot-up message is missed.
    let mut transports = Vec::new();
    for b in &plan.buses {
        let m = BusMaster::new(&plan, b);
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
    for t in &transports {
        t.set_rx_buffer(RX_BUFFER).unwrap();
    }
    let mut net = Network::new(&plan, transports);
    let sim = {
        let (plan, ctl) = (plan.clone(), ctl.clone());
        thread::spawn(move || simulator(&plan, clock, ctl))
    };

    // Boot-up of every node, then commissioning over SDO (outside the cycle), then NMT start.
    let t0 = clock.now();
    let mut booted = Vec::new();
    while booted.len() < roles.len() && clock.now() < t0 + 5_000 * MS {
        for (m, t) in net.buses_mut() {
            if let Some(r) = t.recv(t.now() + 10 * MS).unwrap() {
                m.on_frame(&r);
            }
            while let Some(e) = m.pop_event() {
                if let MasterEvent::BootUp(role) = e {
                    booted.push(role);
                }
            }
        }
    }
    assert_eq!(
        booted.len(),
        roles.len(),
        "boot-up of every node: {booted:?}"
    );
    let t0 = clock.now();
    for (m, t) in net.buses_mut() {
        let on_bus: Vec<NodeRole> = m.nodes().map(|n| n.role).collect();
        for role in on_bus {
            let id = m
                .commission(
                    t,
                    role,
                    2_000 * MS,
                    plan.heartbeat_period_ms,
                    plan.heartbeat_timeout_ms,
                )
                .unwrap_or_else(|e| panic!("commissioning {role}: {e}"));
            assert_eq!(id.vendor, od::VENDOR_ID, "{role}");
            let product = match role {
                NodeRole::Drive(_) => od::PRODUCT_DRIVE,
                NodeRole::SensorIo => od::PRODUCT_SENSOR_IO,
            };
            assert_eq!(id.product, product, "{role}");
        }
    }
    let commissioning_ms = (clock.now() - t0) as f64 / 1e6;
    println!(
        "VCAN: commissioned {} nodes over SDO in {commissioning_ms:.1} ms",
        roles.len()
    );

    // SDO aborts: a read-only object, a missing object, a missing sub-index; each names the
    // node and object, and the server keeps answering afterwards.
    {
        let (m, t) = net.bus_mut(0).unwrap();
        let s1 = NodeRole::Drive(Actuator::S1);
        let vendor = ObjAddr {
            index: 0x1018,
            sub: 1,
        };
        let cases = [
            (
                m.sdo_write(t, s1, vendor, 1, 4, 2_000 * MS),
                vendor,
                abort::READ_ONLY,
            ),
            (
                m.sdo_read(
                    t,
                    s1,
                    ObjAddr {
                        index: 0x2FFF,
                        sub: 0,
                    },
                    2_000 * MS,
                )
                .map(|_| ()),
                ObjAddr {
                    index: 0x2FFF,
                    sub: 0,
                },
                abort::NO_OBJECT,
            ),
            (
                m.sdo_read(
                    t,
                    s1,
                    ObjAddr {
                        index: 0x1018,
                        sub: 9,
                    },
                    2_000 * MS,
                )
                .map(|_| ()),
                ObjAddr {
                    index: 0x1018,
                    sub: 9,
                },
                abort::NO_SUBINDEX,
            ),
        ];
        for (got, addr, code) in cases {
            assert_eq!(
                got,
                Err(SdoError::Abort {
                    node: s1,
                    addr,
                    code
                })
            );
        }
        assert_eq!(m.sdo_read(t, s1, vendor, 2_000 * MS), Ok(od::VENDOR_ID));
        println!("VCAN: SDO aborts READ_ONLY, NO_OBJECT, NO_SUBINDEX received from S1");
    }
    for (m, t) in net.buses_mut() {
        m.nmt(t, NmtCommand::Start, None).unwrap();
    }

    // The cycle: SYNC every period for `seconds`, by the clock. A cycle that overruns its
    // period is not made up: the SYNCs of the periods it covered are missed and counted.
    // Scenario (fractions of the run): drives to active; the I/O outputs switch the HPU on at
    // 10 %; S2 faults at 40 %, its cause clears at 50 % and the master resets it 20 cycles
    // later, so it climbs back to active; T3 falls silent at 60 % for `SILENCE`.
    let period = (1e9 / plan.rate_hz) as u64;
    let run = seconds * 1_000_000_000;
    let first = clock.now() + 10 * MS;
    let at = |f: u64| first + run * f / 100;
    let (fault_at, clear_at, silent_from) = (at(40), at(50), at(60));
    let silent_to = silent_from + SILENCE;
    let mut reset_at = None;
    let mut sync_times: Vec<Nanos> = Vec::with_capacity((seconds * 1100) as usize);
    let mut rtts: Vec<u64> = Vec::with_capacity((seconds * 2200) as usize);
    let mut missed_syncs = 0u64;
    let mut release_late: Vec<u64> = Vec::with_capacity((seconds * 1100) as usize);
    let mut cycle_time: Vec<u64> = Vec::with_capacity((seconds * 1100) as usize);
    let mut missing_feedback = [0u64; 2];
    let mut events = Vec::new();
    let mut reports = [CycleReport::default(); 2];
    let mut slot = 0u64;
    let mut cycles = 0u64;
    let mut hpu_pressure_ok = false;
    loop {
        let start = first + slot * period;
        if start >= first + run {
            break;
        }
        let target = if cycles < 5 {
            DriveTarget::Init
        } else {
            DriveTarget::Active
        };
        for a in Actuator::ALL {
            let spool = ((cycles as f64 * 0.002 + a.index() as f64).sin() * 2000.0) as i16;
            net.master_of(a)
                .unwrap()
                .set_drive(a, target, Setpoint::Spool(spool));
        }
        if start >= at(10) {
            net.master_mut(1).unwrap().set_io_outputs(IoOutputs(
                IoOutputs::LOW_PRESSURE_STAGE
                    | IoOutputs::HIGH_PRESSURE_STAGE
                    | IoOutputs::DUMP_VALVE_CLOSED,
            ));
        }
        let s2 = ctl.node(NodeRole::Drive(Actuator::S2));
        if (fault_at..clear_at).contains(&start) {
            s2.fault
                .store(FaultBits::SPOOL_FOLLOWING, Ordering::Relaxed);
        } else {
            s2.fault.store(0, Ordering::Relaxed);
        }
        if start >= clear_at && reset_at.is_none() {
            reset_at = Some(cycles + 20);
        }
        if reset_at == Some(cycles) {
            net.master_of(Actuator::S2)
                .unwrap()
                .reset_fault(Actuator::S2);
        }
        ctl.node(NodeRole::Drive(Actuator::T3))
            .silent
            .store((silent_from..silent_to).contains(&start), Ordering::Relaxed);

        clock.sleep_until(start);
        let released = clock.now();
        sync_times.push(released);
        release_late.push(released.saturating_sub(start));
        net.cycle(start + period * 8 / 10, &mut reports).unwrap();
        cycle_time.push(clock.now() - released);
        cycles += 1;
        for (b, r) in reports.iter().enumerate() {
            missing_feedback[b] += u64::from(r.missing.count_ones());
            if r.rtt_max_ns > 0 {
                rtts.push(r.rtt_max_ns);
            }
        }
        for (m, _) in net.buses_mut() {
            while let Some(e) = m.pop_event() {
                events.push(e);
            }
        }
        if let Some(s) = net.master_mut(1).unwrap().sensor() {
            hpu_pressure_ok |= s.inputs.0 & IoInputs::HPU_PRESSURE_OK != 0;
        }
        slot += 1;
        let now = clock.now();
        let next = first + slot * period;
        if now > next {
            let skip = (now - next).div_ceil(period);
            missed_syncs += skip;
            slot += skip;
        }
    }

    // Stop the simulator once it has answered everything, then collect what it sent last.
    ctl.stop.store(true, Ordering::Relaxed);
    let sim = sim.join().unwrap();
    for (m, t) in net.buses_mut() {
        while let Some(r) = t.recv(t.now() + 20 * MS).unwrap() {
            m.on_frame(&r);
        }
        while let Some(e) = m.pop_event() {
            events.push(e);
        }
    }

    // Figures: VM figures (TCG), reported, not gated.
    let periods: Vec<u64> = sync_times.windows(2).map(|w| w[1] - w[0]).collect();
    let mut jitter: Vec<u64> = periods.iter().map(|p| p.abs_diff(period)).collect();
    println!(
        "VCAN: {:.1} s at {} Hz: {} SYNCs sent, {} periods missed (overrun); SYNC period jitter p50 {:.1} us, p99 {:.1} us, max {:.1} us (VM figures)",
        run as f64 / 1e9,
        plan.rate_hz,
        sync_times.len(),
        missed_syncs,
        pct(&mut jitter, 0.5),
        pct(&mut jitter, 0.99),
        pct(&mut jitter, 1.0),
    );
    println!(
        "VCAN: SYNC sent after its scheduled time p50 {:.1} us, p99 {:.1} us; time in Network::cycle p50 {:.1} us, p99 {:.1} us (VM figures)",
        pct(&mut release_late, 0.5),
        pct(&mut release_late, 0.99),
        pct(&mut cycle_time, 0.5),
        pct(&mut cycle_time, 0.99),
    );
    println!(
        "VCAN: round trip SYNC -> last TPDO of the bus p50 {:.1} us, p99 {:.1} us, max {:.1} us (VM figures)",
        pct(&mut rtts, 0.5),
        pct(&mut rtts, 0.99),
        pct(&mut rtts, 1.0)
    );
    for (i, (m, t)) in net.buses().enumerate() {
        let s = m.stats();
        let c = t.counters();
        println!(
            "VCAN: bus {i}: cycles {}, feedback missing at the deadline {} (incomplete cycles {}), sequence gaps {}, decode errors {}, master rx {} tx {} tx errors {}, simulator tx {}",
            s.cycles,
            missing_feedback[i],
            s.incomplete_cycles,
            m.sequence_gaps(),
            s.decode_errors,
            c.rx,
            c.tx,
            s.tx_errors,
            sim.sent[i]
        );
    }
    println!(
        "VCAN: longest simulator pass gap {:.1} ms (VM figure)",
        sim.max_pass_gap as f64 / 1e6
    );
    for d in &sim.devices {
        println!(
            "VCAN: node {}: {:?}, {:?}, SYNCs {}, RPDOs accepted {} rejected {}, TPDOs {}, EMCYs {}, SDO requests {}",
            d.role(),
            d.nmt(),
            d.state(),
            d.stats.syncs,
            d.stats.rpdo_ok,
            d.stats.rpdo_rejected,
            d.stats.tpdo_sent,
            d.stats.emcy_sent,
            d.stats.sdo_requests
        );
    }
    let emcy: Vec<(NodeRole, u16, u16)> = events
        .iter()
        .filter_map(|e| match e {
            MasterEvent::Emcy(n, m) => Some((*n, m.code, m.faults.0)),
            _ => None,
        })
        .collect();
    println!("VCAN: EMCY (node, code, faults): {emcy:04x?}");
    let hb: Vec<&MasterEvent> = events
        .iter()
        .filter(|e| {
            matches!(
                e,
                MasterEvent::HeartbeatLost(_) | MasterEvent::HeartbeatBack(_)
            )
        })
        .collect();
    println!("VCAN: heartbeat events: {hb:?}");
    let transitions = |a: Actuator| -> Transitions {
        events
            .iter()
            .filter_map(|e| match e {
                MasterEvent::DriveState { actuator, from, to } if *actuator == a => {
                    Some((*from, *to))
                }
                _ => None,
            })
            .collect()
    };
    for a in Actuator::ALL {
        let names: Vec<&str> = transitions(a).iter().map(|(_, to)| to.name()).collect();
        println!("VCAN: {a} states: {}", names.join(" -> "));
    }

    // Functional pass criteria.
    let mut failed = Vec::new();
    let mut check = |ok: bool, what: String| {
        println!("VCAN: check {}: {what}", if ok { "ok  " } else { "FAIL" });
        if !ok {
            failed.push(what);
        }
    };
    // Every frame the simulator sent reached the master and decoded; the master's events
    // hold no decode error (stale, wrong length, out of range...).
    for (i, (m, t)) in net.buses().enumerate() {
        check(
            t.counters().rx == sim.sent[i],
            format!(
                "bus {i}: master received every frame the simulator sent ({} of {})",
                t.counters().rx,
                sim.sent[i]
            ),
        );
        check(
            m.stats().decode_errors == 0 && m.sequence_gaps() == 0,
            format!(
                "bus {i}: every frame decoded, no stale or skipped sequence ({} errors, {} gaps)",
                m.stats().decode_errors,
                m.sequence_gaps()
            ),
        );
    }
    let decode_events: Vec<_> = events
        .iter()
        .filter(|e| matches!(e, MasterEvent::Decode(_)))
        .collect();
    check(
        decode_events.is_empty(),
        format!("no decode error events: {decode_events:?}"),
    );
    // Every node took part in the cycle and answered every SYNC with its PDO.
    for d in &sim.devices {
        check(
            d.nmt() == NmtState::Operational,
            format!("{}: operational after NMT start", d.role()),
        );
        check(
            d.stats.syncs == sync_times.len() as u64
                && d.stats.rpdo_ok == d.stats.syncs
                && d.stats.rpdo_rejected == 0,
            format!(
                "{}: every SYNC ({} sent) and RPDO seen ({} SYNCs, {} RPDOs, {} rejected)",
                d.role(),
                sync_times.len(),
                d.stats.syncs,
                d.stats.rpdo_ok,
                d.stats.rpdo_rejected
            ),
        );
        // CAN FD: one TPDO per SYNC from a drive, TPDO1, TPDO2 and (with the shipped
        // deployment's 12 raw array channels) TPDO3 from the sensor/I/O node.
        let per_sync = match d.role() {
            NodeRole::Drive(_) => 1,
            NodeRole::SensorIo => 3,
        };
        check(
            d.stats.tpdo_sent == per_sync * d.stats.syncs,
            format!(
                "{}: {per_sync} TPDO(s) for every SYNC ({})",
                d.role(),
                d.stats.tpdo_sent
            ),
        );
    }
    // Every state transition of the CiA 408 machine, in order.
    use DriveState::*;
    let up: Transitions = vec![
        (None, Init),
        (Some(Init), Disabled),
        (Some(Disabled), Hold),
        (Some(Hold), Active),
    ];
    for a in Actuator::ALL {
        let mut want = up.clone();
        if a == Actuator::S2 {
            want.extend([
                (Some(Active), FaultReaction),
                (Some(FaultReaction), Fault),
                (Some(Fault), NotReady),
                (Some(NotReady), Init),
                (Some(Init), Disabled),
                (Some(Disabled), Hold),
                (Some(Hold), Active),
            ]);
        }
        let seen = transitions(a);
        check(
            seen == want,
            if seen == want {
                format!("{a}: every state transition seen, in order")
            } else {
                format!(
                    "{a}: every state transition seen, in order (seen: {})",
                    seen.iter()
                        .map(|(_, to)| to.name())
                        .collect::<Vec<_>>()
                        .join(" -> ")
                )
            },
        );
    }
    // EMCY: S2's fault reaction and its error reset, nothing else (no drive faulted on a
    // master-heartbeat or command timeout).
    check(
        emcy == vec![
            (
                NodeRole::Drive(Actuator::S2),
                0x5000,
                FaultBits::SPOOL_FOLLOWING,
            ),
            (NodeRole::Drive(Actuator::S2), 0x0000, 0),
        ],
        format!(
            "EMCY from S2 on fault reaction and on reset, no other EMCY (seen {}; longest \
             simulator pass gap {:.1} ms)",
            emcy.iter()
                .map(|(r, c, f)| format!("{r} {c:04X} {f:04X}"))
                .collect::<Vec<_>>()
                .join(", "),
            sim.max_pass_gap as f64 / 1e6
        ),
    );
    // Heartbeat consumer: T3's silence detected once and its return too.
    let t3 = NodeRole::Drive(Actuator::T3);
    check(
        hb == vec![
            &MasterEvent::HeartbeatLost(t3),
            &MasterEvent::HeartbeatBack(t3),
        ],
        "heartbeat loss of T3 detected, then its return; no other".into(),
    );
    // CAN FD: every drive's 16-byte feedback and the 32-byte sensor frame decoded.
    for a in Actuator::ALL {
        let fb = net.master_of(a).unwrap().feedback(a);
        check(
            fb.is_some_and(|f| f.position != 0 && f.pressure_a > 0),
            format!("{a}: CAN FD feedback decoded (position and pressures)"),
        );
    }
    check(
        hpu_pressure_ok,
        "sensor/I/O: CAN FD feedback decoded, outputs applied (HPU pressure ok seen)".into(),
    );
    let accel = net.master_mut(1).unwrap().sensor_accel();
    check(
        accel.is_some_and(|a| a.channels == VM_SPECIMEN_CHANNELS),
        format!(
            "sensor/I/O: CAN FD TPDO2 (accelerations) decoded with {VM_SPECIMEN_CHANNELS} \
             specimen channels ({accel:?})"
        ),
    );
    let passed_note = if failed.is_empty() {
        "all passed".to_string()
    } else {
        format!("{} failed", failed.len())
    };
    println!("VCAN: functional checks: {passed_note}");
    assert!(failed.is_empty(), "functional checks failed: {failed:#?}");
}

#[test]
fn vcan_opening_a_missing_interface_is_an_error() {
    assert!(SocketCanTransport::open("vcan9", true, &[], 0, MonotonicClock::new()).is_err());
}
