//! The whole protocol on the in-memory bus: commissioning, NMT, cycles on two buses, the drive
//! state machine, and every scripted fault (drop, delay, duplicate, corrupt, silence, error
//! frames, bus-off, reset with re-commissioning).

use shaketable_canbus::clock::{Clock, ManualClock};
use shaketable_canbus::codec::NmtCommand;
use shaketable_canbus::config::{check_deployment, NetworkPlan};
use shaketable_canbus::device::{Device, ExternalFeedback, ExternalSensor};
use shaketable_canbus::master::{CycleReport, MasterEvent, Network};
use shaketable_canbus::profile::{DriveState, DriveTarget, FaultBits, MessageKind, Setpoint};
use std::cell::RefCell;
use std::rc::Rc;

use shaketable_canbus::transport::mem::{Fault, FaultRule, MemBus, MemPort, Peers, WithPeers};
use shaketable_canbus::transport::{BusState, Transport};
use shaketable_canbus::{Actuator, DecodeError, NodeRole};

mod common;
use common::{without_specimen_channels, DEFAULT};
const PERIOD: u64 = 1_000_000;

/// The devices on their own ports; they answer from the master's transports.
struct Devices(Vec<(Device, MemPort)>);

impl Peers for Devices {
    fn run(&mut self) {
        for (d, p) in self.0.iter_mut() {
            d.service(p).unwrap();
        }
    }
}

struct Rig {
    clock: ManualClock,
    buses: Vec<MemBus>,
    net: Network<WithPeers<MemPort, Devices>>,
    devices: Rc<RefCell<Devices>>,
    plan: NetworkPlan,
}

fn rig(text: &str) -> Rig {
    rig_apart(text, text)
}

/// A rig whose devices are built from another deployment than the master (a node fitted
/// differently from what the controller's file says). Both must have the same buses and nodes.
fn rig_apart(master_text: &str, devices_text: &str) -> Rig {
    let (plan, _) = check_deployment(master_text).unwrap();
    let (device_plan, _) = check_deployment(devices_text).unwrap();
    let clock = ManualClock::new();
    let mut buses = Vec::new();
    let mut masters = Vec::new();
    let mut devices = Vec::new();
    for (b, db) in plan.buses.iter().zip(&device_plan.buses) {
        let bus = MemBus::new(clock.clone(), b.index);
        masters.push(bus.port(b.is_fd()));
        for (k, n) in db.nodes.iter().enumerate() {
            let mut port = bus.port(b.is_fd());
            let mut d = Device::new(n, b.is_fd(), plan.sync_cob_id, 1000 + k as u32);
            let out = d.boot(clock.now());
            Device::send_all(&mut port, &out).unwrap();
            devices.push((d, port));
        }
        buses.push(bus);
    }
    let devices = Rc::new(RefCell::new(Devices(devices)));
    let masters = masters
        .into_iter()
        .map(|p| WithPeers::new(p, devices.clone()))
        .collect();
    let net = Network::new(&plan, masters);
    Rig {
        clock,
        buses,
        net,
        devices,
        plan,
    }
}

impl Rig {
    fn commission_all(&mut self) {
        let (hb, hbt) = (
            self.plan.heartbeat_period_ms,
            self.plan.heartbeat_timeout_ms,
        );
        for (m, t) in self.net.buses_mut() {
            let roles: Vec<NodeRole> = m.needs_commissioning().collect();
            for role in roles {
                let id = m.commission(t, role, 50_000_000, hb, hbt).unwrap();
                assert_eq!(id.vendor, shaketable_canbus::od::VENDOR_ID);
                m.nmt(t, NmtCommand::Start, Some(role)).unwrap();
            }
        }
        self.devices.borrow_mut().run();
    }

    fn cycles(&mut self, n: usize) -> Vec<[CycleReport; 2]> {
        let mut out = Vec::new();
        for _ in 0..n {
            let t0 = self.clock.now();
            let mut reports = [CycleReport::default(); 2];
            self.net.cycle(t0 + PERIOD * 8 / 10, &mut reports).unwrap();
            self.clock.advance_to(t0 + PERIOD);
            out.push(reports);
        }
        out
    }

    fn events(&mut self) -> Vec<MasterEvent> {
        let mut v = Vec::new();
        for (m, _) in self.net.buses_mut() {
            while let Some(e) = m.pop_event() {
                v.push(e);
            }
        }
        v
    }

    fn all_drives(&mut self, target: DriveTarget, spool: i16) {
        for a in Actuator::ALL {
            assert!(self
                .net
                .master_of(a)
                .unwrap()
                .set_drive(a, target, Setpoint::Spool(spool)));
        }
    }

    fn device(&mut self, role: NodeRole) -> usize {
        self.devices
            .borrow()
            .0
            .iter()
            .position(|(d, _)| d.role() == role)
            .unwrap()
    }
}

fn activated() -> Rig {
    activate(rig(DEFAULT))
}

fn activate(mut r: Rig) -> Rig {
    r.commission_all();
    r.cycles(3);
    r.all_drives(DriveTarget::Active, 1000);
    r.cycles(6);
    for a in Actuator::ALL {
        assert_eq!(
            r.net.master_of(a).unwrap().drive_state(a),
            Some(DriveState::Active),
            "{a}"
        );
    }
    r
}

#[test]
fn commissioning_nmt_and_cycles_on_two_buses() {
    let mut r = activated();
    let ev = r.events();
    assert!(ev.iter().any(|e| matches!(
        e,
        MasterEvent::DriveState {
            actuator: Actuator::T3,
            to: DriveState::Active,
            ..
        }
    )));
    let reports = r.cycles(100);
    assert!(reports
        .iter()
        .all(|c| c[0].missing == 0 && c[1].missing == 0));
    let m = r.net.master_of(Actuator::S1).unwrap();
    assert!(
        m.feedback(Actuator::S1).unwrap().position > 0,
        "spool 1000 moves S1 forward"
    );
    assert_eq!(m.stats().decode_errors, 0);
    let sensor = r.net.master_mut(1).unwrap().sensor().unwrap();
    assert!(sensor.inputs.0 & shaketable_canbus::profile::IoInputs::ESTOP_CHAIN_CLOSED != 0);
    // Hold stops the motion.
    r.all_drives(DriveTarget::Hold, 1000);
    r.cycles(3);
    let p0 = r
        .net
        .master_of(Actuator::T2)
        .unwrap()
        .feedback(Actuator::T2)
        .unwrap()
        .position;
    r.cycles(10);
    let p1 = r
        .net
        .master_of(Actuator::T2)
        .unwrap()
        .feedback(Actuator::T2)
        .unwrap()
        .position;
    assert_eq!(p0, p1);
}

/// The default deployment with `n` specimen channels on the sensor/I/O node (whatever it
/// ships with).
fn with_specimen_channels(n: u8) -> String {
    let text = without_specimen_channels();
    let io = "kind = \"sensor_io\"\n";
    assert!(text.contains(io));
    text.replacen(io, &format!("{io}specimen_channels = {n}\n"), 1)
}

#[test]
fn sensor_accelerations_arrive_with_the_configured_channels() {
    let mut r = activate(rig(&with_specimen_channels(3)));
    // Without a plant model: TPDO2 still runs, zero accelerations.
    let a = r.net.master_mut(1).unwrap().sensor_accel().unwrap();
    assert_eq!((a.channels, a.angular, a.specimen), (3, [0; 3], [0; 8]));
    let i = r.device(NodeRole::SensorIo);
    r.devices.borrow_mut().0[i]
        .0
        .set_external_sensor(Some(ExternalSensor {
            pose: [1, 2, 3, 4, 5, 6],
            accel: [10, 20, 1000],
            angular: [1500, -2500, 31_000],
            // Channels 4..8 are not fitted: the node sends 0 there whatever the model says.
            specimen: [100, -200, 30_000, 7, 7, 7, 7, 7],
            array: [0; 12],
        }));
    let reports = r.cycles(5);
    assert!(reports.iter().all(|c| c[1].missing == 0));
    let m = r.net.master(1).unwrap();
    let a = m.sensor_accel().unwrap();
    assert_eq!(a.channels, 3);
    assert_eq!(a.angular, [1500, -2500, 31_000]);
    assert_eq!(a.specimen, [100, -200, 30_000, 0, 0, 0, 0, 0]);
    assert_eq!(
        a.seq,
        m.sensor().unwrap().seq,
        "TPDO2 carries TPDO1's sequence number"
    );
    let si = a.specimen_mps2();
    assert!(
        (si[2] - 30.0 * 9.80665).abs() < 1e-9 && si[3] == 0.0,
        "{si:?}"
    );
    assert!((a.angular_radps2()[1] + 2.5).abs() < 1e-12);
    assert_eq!(m.sensor().unwrap().accel, [10, 20, 1000]);
    assert_eq!(m.stats().decode_errors, 0);
    assert_eq!(m.sequence_gaps(), 0);
    // The node serves its channel count over SDO too (object 0x2104, mapped into TPDO2).
    let (m, t) = r.net.bus_mut(1).unwrap();
    let n = m
        .sdo_read(
            t,
            NodeRole::SensorIo,
            shaketable_canbus::od::SPECIMEN_CHANNELS,
            50_000_000,
        )
        .unwrap();
    assert_eq!(n, 3);
}

#[test]
fn a_channel_count_other_than_configured_is_a_decode_error_not_a_panic() {
    // The controller's file says 2 channels, the node has 3 fitted.
    let mut r = activate(rig_apart(
        &with_specimen_channels(2),
        &with_specimen_channels(3),
    ));
    let before = r.net.master_mut(1).unwrap().stats().decode_errors;
    let reports = r.cycles(4);
    let m = r.net.master(1).unwrap();
    assert_eq!(m.stats().decode_errors, before + 4);
    assert!(m.sensor_accel().is_none(), "every TPDO2 was dropped");
    assert!(m.sensor().is_some(), "TPDO1 is unaffected");
    // The sensor node is the last on can1; without its TPDO2 its feedback is incomplete.
    assert!(
        reports.iter().all(|c| c[1].missing == 1 << 3),
        "{reports:?}"
    );
    let ev = r.events();
    let want = MasterEvent::Decode(DecodeError::NotAsConfigured {
        node: NodeRole::SensorIo,
        field: "channels",
        configured: 2,
        got: 3,
    });
    assert!(ev.contains(&want), "{ev:?}");
    let MasterEvent::Decode(e) = want else {
        unreachable!()
    };
    let text = e.to_string();
    assert!(
        text.contains("node IO") && text.contains("field channels"),
        "{text}"
    );
}

#[test]
fn duplicated_sensor_accelerations_are_rejected_as_stale() {
    let mut r = activated();
    r.buses[1].script(FaultRule {
        cob_id: Some(0x290),
        fault: Fault::Duplicate,
        count: 2,
    });
    r.cycles(5);
    let ev = r.events();
    assert!(ev.iter().any(|e| matches!(
        e,
        MasterEvent::Decode(DecodeError::StaleSequence {
            node: NodeRole::SensorIo,
            message: MessageKind::SensorAccel,
            ..
        })
    )));
    assert_eq!(r.net.master_mut(1).unwrap().stats().stale, 2);
}

#[test]
fn dropped_sensor_accelerations_are_counted_as_a_miss() {
    let mut r = activated();
    r.buses[1].script(FaultRule {
        cob_id: Some(0x290),
        fault: Fault::Drop,
        count: 2,
    });
    let reports = r.cycles(6);
    let missed: u32 = reports
        .iter()
        .map(|c| u32::from((c[1].missing >> 3) & 1))
        .sum();
    assert_eq!(missed, 2);
    assert_eq!(r.net.master_mut(1).unwrap().missed(NodeRole::SensorIo), 2);
    assert_eq!(r.net.master_mut(1).unwrap().sequence_gaps(), 2);
}

/// The shipped deployment's sensor node sends the control array's 12 raw channels in
/// TPDO3 (0x390) with TPDO1's counter; a model's values arrive as set.
#[test]
fn array_channels_arrive_in_tpdo3() {
    let mut r = activated();
    let i = r.device(NodeRole::SensorIo);
    let array: [i16; 12] = core::array::from_fn(|k| (k as i16 - 6) * 2500);
    r.devices.borrow_mut().0[i]
        .0
        .set_external_sensor(Some(ExternalSensor {
            pose: [0; 6],
            accel: [0; 3],
            angular: [0; 3],
            specimen: [0; 8],
            array,
        }));
    let reports = r.cycles(5);
    assert!(reports.iter().all(|c| c[1].missing == 0), "{reports:?}");
    let m = r.net.master(1).unwrap();
    let a = m.array_accel().unwrap();
    assert_eq!(a.channels, array);
    assert_eq!(
        a.seq,
        m.sensor().unwrap().seq,
        "TPDO3 carries TPDO1's counter"
    );
    assert_eq!(m.stats().decode_errors, 0);
    assert_eq!(m.sequence_gaps(), 0);
}

#[test]
fn the_kernel_filter_lets_the_array_channels_through() {
    // SocketCAN's receive filters are built from `accepted_cob_ids`: without TPDO3 there the
    // kernel dropped every array frame (the VM test saw one frame per SYNC missing).
    let r = activated();
    let m = r.net.master(1).unwrap();
    let io = m
        .nodes()
        .find(|n| n.role == NodeRole::SensorIo)
        .expect("the sensor node is on bus 1");
    assert!(io.array_channels > 0);
    let ids = m.accepted_cob_ids();
    for c in [io.cobs.tpdo[0], io.cobs.tpdo[1], io.cobs.tpdo[2]] {
        assert!(ids.contains(&c), "{c:#x} not in {ids:x?}");
    }
}

/// A missing TPDO3 (raw array channels) makes the sensor node's feedback incomplete: a
/// miss, counted as a missing TPDO2 is, and the skipped counter as a sequence gap.
#[test]
fn dropped_array_channels_are_counted_as_a_miss() {
    let mut r = activated();
    r.buses[1].script(FaultRule {
        cob_id: Some(0x390),
        fault: Fault::Drop,
        count: 2,
    });
    let reports = r.cycles(6);
    let missed: u32 = reports
        .iter()
        .map(|c| u32::from((c[1].missing >> 3) & 1))
        .sum();
    assert_eq!(missed, 2);
    assert_eq!(r.net.master_mut(1).unwrap().missed(NodeRole::SensorIo), 2);
    assert_eq!(r.net.master_mut(1).unwrap().sequence_gaps(), 2);
}

#[test]
fn dropped_feedback_is_counted_as_a_miss() {
    let mut r = activated();
    r.buses[0].script(FaultRule {
        cob_id: Some(0x182),
        fault: Fault::Drop,
        count: 3,
    });
    let reports = r.cycles(10);
    let missed: u32 = reports
        .iter()
        .map(|c| (c[0].missing >> 1) & 1)
        .map(u32::from)
        .sum();
    assert_eq!(missed, 3);
    assert_eq!(
        r.net
            .master_mut(0)
            .unwrap()
            .missed(NodeRole::Drive(Actuator::S2)),
        3
    );
}

#[test]
fn duplicated_feedback_is_rejected_as_stale() {
    let mut r = activated();
    r.buses[1].script(FaultRule {
        cob_id: Some(0x184),
        fault: Fault::Duplicate,
        count: 2,
    });
    r.cycles(5);
    let ev = r.events();
    assert!(ev.iter().any(|e| matches!(
        e,
        MasterEvent::Decode(DecodeError::StaleSequence {
            node: NodeRole::Drive(Actuator::T1),
            ..
        })
    )));
    assert_eq!(r.net.master_mut(1).unwrap().stats().stale, 2);
}

#[test]
fn a_frame_received_twice_is_stale_and_no_duplicate_node() {
    let mut r = activated();
    r.buses[0].script(FaultRule {
        cob_id: Some(0x181),
        fault: Fault::Duplicate,
        count: 5,
    });
    r.cycles(8);
    let ev = r.events();
    assert!(
        !ev.iter()
            .any(|e| matches!(e, MasterEvent::DuplicateTpdo(_))),
        "{ev:?}"
    );
}

#[test]
fn a_second_node_answering_on_a_drives_cob_id_is_reported_after_two_cycles() {
    for same_counter in [false, true] {
        let mut r = activated();
        // Another S2, configured as S2 is (a copy of it), on a port of its own: with its
        // counter one behind, or with the same counter and a reading 20 mm off.
        let i = r.device(NodeRole::Drive(Actuator::S2));
        let mut dup = r.devices.borrow().0[i].0.clone();
        if same_counter {
            dup.set_external_feedback(Some(ExternalFeedback {
                position: dup.position() + 200_000,
                pressure_a: 10_000,
                pressure_b: 10_000,
            }));
        } else {
            dup.repeat_sequence();
        }
        let port = r.buses[0].port(true);
        r.devices.borrow_mut().0.push((dup, port));
        // One cycle with the second node answering is not yet a report.
        r.cycles(1);
        let ev = r.events();
        assert!(
            !ev.iter()
                .any(|e| matches!(e, MasterEvent::DuplicateTpdo(_))),
            "{ev:?}"
        );
        r.cycles(2);
        let ev = r.events();
        assert_eq!(
            ev.iter()
                .filter(|e| **e == MasterEvent::DuplicateTpdo(NodeRole::Drive(Actuator::S2)))
                .count(),
            1,
            "same counter {same_counter}: {ev:?}"
        );
    }
}

#[test]
fn a_drive_holds_on_its_own_clock_when_no_sync_comes() {
    let mut r = activated();
    // The master falls silent (no SYNC, no RPDO, no heartbeat); the drives' clock goes on.
    let t0 = r.clock.now();
    let i = r.device(NodeRole::Drive(Actuator::S1));
    // A quarter of the 250 ms consumer time, then the drive faults on its own.
    r.clock.advance_to(t0 + 60_000_000);
    r.devices.borrow_mut().run();
    assert_eq!(r.devices.borrow().0[i].0.state(), DriveState::Active);
    r.clock.advance_to(t0 + 64_000_000);
    r.devices.borrow_mut().run();
    let d = &r.devices.borrow().0[i].0;
    assert_eq!(d.state(), DriveState::FaultReaction);
    assert_ne!(d.faults().0 & FaultBits::COMMAND_TIMEOUT, 0);
}

#[test]
fn corrupted_feedback_is_rejected_with_the_field() {
    let mut r = activated();
    // Byte 1 is the status word's high byte: reserved bits.
    r.buses[0].script(FaultRule {
        cob_id: Some(0x183),
        fault: Fault::Corrupt { byte: 1, xor: 0x80 },
        count: 1,
    });
    r.cycles(3);
    let ev = r.events();
    let e = ev.iter().find_map(|e| match e {
        MasterEvent::Decode(d) => Some(*d),
        _ => None,
    });
    assert_eq!(
        e,
        Some(DecodeError::Reserved {
            node: NodeRole::Drive(Actuator::S3),
            field: "status_word",
            value: 0x8000
        })
    );
    assert!(e.unwrap().to_string().contains("S3"));
}

#[test]
fn delayed_feedback_past_the_deadline_is_a_miss_then_stale() {
    let mut r = activated();
    r.buses[0].script(FaultRule {
        cob_id: Some(0x181),
        fault: Fault::Delay(900_000),
        count: 1,
    });
    let reports = r.cycles(3);
    assert_eq!(reports[0][0].missing & 1, 1);
    assert_eq!(reports[1][0].missing & 1, 0);
}

#[test]
fn silenced_node_loses_heartbeat_and_drives_fault_on_command_timeout() {
    let mut r = activated();
    let i = r.device(NodeRole::Drive(Actuator::T2));
    r.buses[1].silence(&r.devices.borrow_mut().0[i].1, true);
    r.cycles(400);
    let ev = r.events();
    assert!(ev.contains(&MasterEvent::HeartbeatLost(NodeRole::Drive(Actuator::T2))));
    r.buses[1].silence(&r.devices.borrow_mut().0[i].1, false);
    r.cycles(150);
    let ev = r.events();
    assert!(
        ev.contains(&MasterEvent::HeartbeatBack(NodeRole::Drive(Actuator::T2))),
        "{ev:?}"
    );
}

#[test]
fn injected_fault_sends_emcy_and_reset_recovers() {
    let mut r = activated();
    let i = r.device(NodeRole::Drive(Actuator::S1));
    r.devices.borrow_mut().0[i]
        .0
        .inject_fault(FaultBits::OVER_TEMPERATURE);
    r.cycles(3);
    let ev = r.events();
    assert!(ev.iter().any(
        |e| matches!(e, MasterEvent::Emcy(NodeRole::Drive(Actuator::S1), m) if m.code == 0x5000)
    ));
    assert!(ev.iter().any(|e| matches!(
        e,
        MasterEvent::DriveState {
            actuator: Actuator::S1,
            to: DriveState::FaultReaction,
            ..
        }
    )));
    let m = r.net.master_of(Actuator::S1).unwrap();
    assert_eq!(m.drive_state(Actuator::S1), Some(DriveState::Fault));
    assert!(m.feedback(Actuator::S1).unwrap().faults.0 & FaultBits::OVER_TEMPERATURE != 0);
    // Reset does nothing while the cause is present.
    m.reset_fault(Actuator::S1);
    r.cycles(3);
    assert_eq!(
        r.net
            .master_of(Actuator::S1)
            .unwrap()
            .drive_state(Actuator::S1),
        Some(DriveState::Fault)
    );
    r.devices.borrow_mut().0[i].0.clear_injected();
    r.net
        .master_of(Actuator::S1)
        .unwrap()
        .reset_fault(Actuator::S1);
    r.cycles(8);
    assert_eq!(
        r.net
            .master_of(Actuator::S1)
            .unwrap()
            .drive_state(Actuator::S1),
        Some(DriveState::Active)
    );
    assert!(r
        .events()
        .iter()
        .any(|e| matches!(e, MasterEvent::Emcy(_, m) if m.code == 0)));
}

#[test]
fn error_frames_map_to_bus_states_and_bus_off_refuses_sends() {
    let mut r = activated();
    // CAN_ERR_CRTL with RX/TX warning, then passive.
    r.buses[0].error_frame(0x0004, [0, 0x0C, 0, 0, 0, 0, 0, 0]);
    r.cycles(2);
    assert_eq!(
        r.net.transport_mut(0).unwrap().bus_state(),
        BusState::Warning
    );
    r.buses[0].error_frame(0x0004, [0, 0x30, 0, 0, 0, 0, 0, 0]);
    r.cycles(2);
    assert_eq!(
        r.net.transport_mut(0).unwrap().bus_state(),
        BusState::Passive
    );
    assert!(r.events().contains(&MasterEvent::Bus(BusState::Warning)));
    let master_port = r.net.transport(0).unwrap().inner().clone();
    r.buses[0].bus_off(&master_port);
    let _ = r.net.transport_mut(0).unwrap().try_recv();
    let mut reports = [CycleReport::default(); 2];
    let now = r.clock.now();
    let e = r.net.cycle(now + 800_000, &mut reports).unwrap_err();
    assert_eq!(
        e.kind,
        shaketable_canbus::transport::TransportErrorKind::BusOff
    );
    r.buses[0].restart(&master_port);
    let _ = r.net.transport_mut(0).unwrap().try_recv();
    assert_eq!(
        r.net.transport_mut(0).unwrap().bus_state(),
        BusState::ErrorActive
    );
}

#[test]
fn node_reset_sends_boot_up_and_is_commissioned_again() {
    let mut r = activated();
    let i = r.device(NodeRole::SensorIo);
    let now = r.clock.now();
    let out = r.devices.borrow_mut().0[i].0.boot(now);
    Device::send_all(&mut r.devices.borrow_mut().0[i].1, &out).unwrap();
    r.cycles(2);
    assert!(r
        .events()
        .contains(&MasterEvent::BootUp(NodeRole::SensorIo)));
    assert_eq!(
        r.net
            .master_mut(1)
            .unwrap()
            .needs_commissioning()
            .collect::<Vec<_>>(),
        vec![NodeRole::SensorIo]
    );
    r.commission_all();
    let before = r.net.master_mut(1).unwrap().stats().missed_frames;
    r.cycles(20);
    assert_eq!(r.net.master_mut(1).unwrap().stats().missed_frames, before);
    assert!(r.net.master_mut(1).unwrap().sensor().is_some());
}

#[test]
fn classic_position_force_deployment_runs_two_frame_pdos() {
    // can0 (S1–S3) classic; can1 stays CAN FD for the sensor/I/O node every deployment has.
    let text = without_specimen_channels()
        .replacen(
            "kind = \"fd\"\nbitrate = 1_000_000\ndata_bitrate = 5_000_000",
            "kind = \"classic\"\nbitrate = 1_000_000",
            1,
        )
        .replace("rate_hz = 1000", "rate_hz = 400")
        .replace(
            "command_mode = \"spool\"",
            "command_mode = \"position_force\"",
        );
    let mut r = rig(&text);
    r.commission_all();
    r.cycles(3);
    for a in Actuator::ALL {
        r.net.master_of(a).unwrap().set_drive(
            a,
            DriveTarget::Active,
            Setpoint::PositionForce {
                position: 50_000,
                force: 1234,
            },
        );
    }
    let reports = r.cycles(40);
    assert!(reports[30..]
        .iter()
        .all(|c| c[0].missing == 0 && c[1].missing == 0));
    let fb = r
        .net
        .master_of(Actuator::S1)
        .unwrap()
        .feedback(Actuator::S1)
        .unwrap();
    assert!((fb.position - 50_000).abs() < 100, "{}", fb.position);
    assert!(fb.pressure_a > 0);
}

#[test]
fn commissioning_an_absent_node_times_out_naming_it() {
    let mut r = rig(DEFAULT);
    // The devices answer from the master's transport: silence S2's.
    let i = r.device(NodeRole::Drive(Actuator::S2));
    r.buses[0].silence(&r.devices.borrow().0[i].1, true);
    let (m, t) = r.net.bus_mut(0).unwrap();
    let e = m
        .commission(t, NodeRole::Drive(Actuator::S2), 5_000_000, 100, 250)
        .unwrap_err();
    assert!(
        e.to_string()
            .starts_with("node S2, object 0x1018:01: SDO timeout"),
        "{e}"
    );
}

#[test]
fn sdo_aborts_name_node_object_and_code_and_the_server_keeps_answering() {
    use shaketable_canbus::sdo::{abort, ObjAddr, SdoError};
    let mut r = rig(DEFAULT);
    r.commission_all();
    let (m, t) = r.net.bus_mut(1).unwrap();
    let t2 = NodeRole::Drive(Actuator::T2);
    let at = |index, sub| ObjAddr { index, sub };
    let cases = [
        (
            m.sdo_write(t, t2, at(0x1018, 2), 5, 4, 50_000_000),
            at(0x1018, 2),
            abort::READ_ONLY,
        ),
        (
            m.sdo_write(t, t2, at(0x1017, 0), 5, 4, 50_000_000),
            at(0x1017, 0),
            abort::LENGTH,
        ),
        (
            m.sdo_write(t, t2, at(0x6043, 0), 3, 1, 50_000_000),
            at(0x6043, 0),
            abort::RANGE,
        ),
        (
            m.sdo_read(t, t2, at(0x5555, 0), 50_000_000).map(|_| ()),
            at(0x5555, 0),
            abort::NO_OBJECT,
        ),
        (
            m.sdo_read(t, t2, at(0x1018, 7), 50_000_000).map(|_| ()),
            at(0x1018, 7),
            abort::NO_SUBINDEX,
        ),
    ];
    for (got, addr, code) in cases {
        let want = SdoError::Abort {
            node: t2,
            addr,
            code,
        };
        assert_eq!(got, Err(want));
        assert!(want.to_string().starts_with("node T2, object 0x"), "{want}");
    }
    assert_eq!(
        m.sdo_read(t, t2, at(0x1017, 0), 50_000_000),
        Ok(u32::from(r.plan.heartbeat_period_ms))
    );
}

/// Regression (seen in the VM): a heartbeat the node sent just before it acted on NMT start
/// still says pre-operational and reaches the master after the command; the master stopped
/// sending that node RPDOs until the next heartbeat.
#[test]
fn a_heartbeat_older_than_nmt_start_does_not_stop_the_rpdos() {
    use shaketable_canbus::codec::{heartbeat_frame, NmtState};
    use shaketable_canbus::transport::Received;
    let mut r = rig(DEFAULT);
    r.commission_all();
    r.cycles(2);
    let t2 = NodeRole::Drive(Actuator::T2);
    let k = r.device(t2);
    let before = r.devices.borrow_mut().0[k].0.stats.rpdo_ok;
    let stale = Received {
        frame: heartbeat_frame(0x705, NmtState::PreOperational),
        at: r.clock.now(),
        kernel_ns: None,
    };
    r.net.master_mut(1).unwrap().on_frame(&stale);
    r.cycles(3);
    assert_eq!(r.devices.borrow_mut().0[k].0.stats.rpdo_ok, before + 3);
}
