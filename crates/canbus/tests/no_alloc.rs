//! A counting global allocator proves the real-time paths allocate nothing: encode and decode of
//! every message, the device side's `handle`/`tick`, and the master's cyclic path
//! (`Network::cycle` over two buses: SYNC, RPDOs, feedback, heartbeats, books).

use std::cell::RefCell;
use std::rc::Rc;

use shaketable_canbus::clock::{Clock, ManualClock, Nanos};
use shaketable_canbus::codec::{BusCodec, NmtCommand};
use shaketable_canbus::config::check_deployment;
use shaketable_canbus::device::Device;
use shaketable_canbus::master::{CycleReport, Network};
use shaketable_canbus::profile::{
    self, ArrayAccel, CommandMode, ControlWord, DriveCommand, DriveFeedback, DriveState,
    DriveTarget, FaultBits, IoCommand, IoInputs, IoOutputs, SensorAccel, SensorFeedback, Setpoint,
    StatusWord,
};
use shaketable_canbus::transport::mem::{Peers, WithPeers};
use shaketable_canbus::transport::{
    BusState, Received, Transport, TransportCounters, TransportError,
};
use shaketable_canbus::{Actuator, CanFrame, NodeRole};

#[global_allocator]
static ALLOC: shaketable_testkit::CountingAllocator = shaketable_testkit::CountingAllocator;

/// Allocations this thread made while `f` ran.
fn allocations(f: impl FnOnce()) -> u64 {
    shaketable_testkit::count_allocations(f).1 as u64
}

const DEFAULT: &str = include_str!("../../../configs/deployment.toml");

/// A fixed-capacity queue of frames: the test's wire, allocation-free once built.
struct Queue {
    frames: [Option<(Nanos, CanFrame)>; 64],
    head: usize,
    len: usize,
}

impl Queue {
    fn new() -> Queue {
        Queue {
            frames: [None; 64],
            head: 0,
            len: 0,
        }
    }
    fn push(&mut self, at: Nanos, f: CanFrame) {
        assert!(self.len < self.frames.len(), "test wire overflow");
        self.frames[(self.head + self.len) % 64] = Some((at, f));
        self.len += 1;
    }
    fn pop(&mut self) -> Option<(Nanos, CanFrame)> {
        if self.len == 0 {
            return None;
        }
        let f = self.frames[self.head].take();
        self.head = (self.head + 1) % 64;
        self.len -= 1;
        f
    }
}

/// One bus: frames to the devices and frames to the master.
struct Wire {
    to_devices: Queue,
    to_master: Queue,
}

/// The master's or the devices' end of a [`Wire`].
struct End {
    wire: Rc<RefCell<Wire>>,
    master: bool,
    clock: ManualClock,
}

impl Transport for End {
    fn send(&mut self, frame: &CanFrame) -> Result<(), TransportError> {
        let now = self.clock.now();
        let mut w = self.wire.borrow_mut();
        if self.master {
            w.to_devices.push(now, *frame);
        } else {
            w.to_master.push(now, *frame);
        }
        Ok(())
    }
    fn try_recv(&mut self) -> Result<Option<Received>, TransportError> {
        let mut w = self.wire.borrow_mut();
        let q = if self.master {
            &mut w.to_master
        } else {
            &mut w.to_devices
        };
        Ok(q.pop().map(|(at, frame)| Received {
            frame,
            at,
            kernel_ns: None,
        }))
    }
    fn recv(&mut self, deadline: Nanos) -> Result<Option<Received>, TransportError> {
        match self.try_recv()? {
            Some(r) => Ok(Some(r)),
            None => {
                self.clock.advance_to(deadline);
                Ok(None)
            }
        }
    }
    fn wait_any<'a, I>(transports: I, deadline: Nanos) -> Result<bool, TransportError>
    where
        I: IntoIterator<Item = &'a Self>,
        Self: 'a,
    {
        if let Some(t) = transports.into_iter().next() {
            t.clock.advance_to(deadline);
        }
        Ok(false)
    }
    fn now(&self) -> Nanos {
        self.clock.now()
    }
    fn bus_state(&self) -> BusState {
        BusState::ErrorActive
    }
    fn counters(&self) -> TransportCounters {
        TransportCounters::default()
    }
}

#[test]
fn encode_and_decode_of_every_message_allocate_nothing() {
    let (plan, _) = check_deployment(DEFAULT).unwrap();
    let mut codec = BusCodec::new(&plan.buses[1], plan.mode, plan.sync_cob_id);
    let t1 = NodeRole::Drive(Actuator::T1);
    let channels = plan.buses[1]
        .nodes
        .iter()
        .find(|n| n.role == NodeRole::SensorIo)
        .unwrap()
        .specimen_channels;
    let mut specimen = [1, -2, 3, -4, 5, -6, 7, -8];
    for s in specimen.iter_mut().skip(usize::from(channels)) {
        *s = 0;
    }
    let n = allocations(|| {
        for seq in 0..=255u8 {
            let (mut b1, mut b2) = ([0u8; 64], [0u8; 64]);
            for (mode, setpoint) in [
                (CommandMode::Spool, Setpoint::Spool(1234)),
                (
                    CommandMode::PositionForce,
                    Setpoint::PositionForce {
                        position: -5,
                        force: 7,
                    },
                ),
            ] {
                let cmd = DriveCommand {
                    control: ControlWord::for_target(DriveTarget::Active),
                    seq,
                    setpoint,
                };
                for fd in [false, true] {
                    let (l1, _) =
                        profile::encode_drive_command(t1, &cmd, fd, &mut b1, &mut b2).unwrap();
                    profile::decode_drive_command(t1, mode, fd, &b1[..l1]).unwrap();
                }
            }
            let fb = DriveFeedback {
                status: StatusWord {
                    state: DriveState::Active,
                    warning: false,
                    limited: false,
                    pressure_ok: true,
                },
                seq,
                position: 42,
                pressure_a: 100,
                pressure_b: 200,
                faults: FaultBits(0),
            };
            let (l1, _) = profile::encode_drive_feedback(t1, &fb, true, &mut b1, &mut b2).unwrap();
            let f = CanFrame::new_for_bus(0x184, &b1[..l1], true).unwrap();
            codec.decode(&f).unwrap();
            let s = SensorFeedback {
                seq,
                inputs: IoInputs(1),
                accel: [1, 2, 3],
                pose: [1, 2, 3, 4, 5, 6],
            };
            let l = profile::encode_sensor_feedback(NodeRole::SensorIo, &s, &mut b1).unwrap();
            codec
                .decode(&CanFrame::new_for_bus(0x190, &b1[..l], true).unwrap())
                .unwrap();
            // TPDO2 with the deployment's channel count through the codec, and with all 8
            // fitted through the profile decoder (and its rejections).
            let mut a = SensorAccel {
                seq,
                channels,
                angular: [-4, 5, -6],
                specimen,
            };
            let l = profile::encode_sensor_accel(NodeRole::SensorIo, &a, &mut b1).unwrap();
            codec
                .decode(&CanFrame::new_for_bus(0x290, &b1[..l], true).unwrap())
                .unwrap();
            a.channels = 8;
            a.specimen = [1, -2, 3, -4, 5, -6, 7, -8];
            let l = profile::encode_sensor_accel(NodeRole::SensorIo, &a, &mut b1).unwrap();
            profile::decode_sensor_accel(NodeRole::SensorIo, &b1[..l]).unwrap();
            b1[1] = (channels + 1) % 9;
            assert!(codec
                .decode(&CanFrame::new_for_bus(0x290, &b1[..l], true).unwrap())
                .is_err());
            b1[1] = 2;
            assert!(profile::decode_sensor_accel(NodeRole::SensorIo, &b1[..l]).is_err());
            a.specimen[7] = i16::MAX;
            assert!(profile::encode_sensor_accel(NodeRole::SensorIo, &a, &mut b1).is_err());
            // TPDO3: the raw array channels (12 in the shipped deployment) through the codec,
            // and a refusal.
            let r = ArrayAccel {
                seq,
                channels: [1, -2, 3, -4, 5, -6, 7, -8, 9, -10, 11, -12],
            };
            let l = profile::encode_array_accel(NodeRole::SensorIo, &r, 12, &mut b1).unwrap();
            codec
                .decode(&CanFrame::new_for_bus(0x390, &b1[..l], true).unwrap())
                .unwrap();
            assert!(profile::decode_array_accel(NodeRole::SensorIo, &b1[..l], 11).is_err());
            let c = IoCommand {
                seq,
                outputs: IoOutputs(3),
            };
            let l = profile::encode_io_command(NodeRole::SensorIo, &c, &mut b1).unwrap();
            codec
                .decode(&CanFrame::new_for_bus(0x210, &b1[..l], true).unwrap())
                .unwrap();
            // Rejections are typed values too, built without allocating.
            assert!(codec
                .decode(&CanFrame::new_for_bus(0x184, &b1[..3], true).unwrap())
                .is_err());
            assert!(codec
                .decode(&CanFrame::classic(0x7EE, &[]).unwrap())
                .is_err());
        }
    });
    assert_eq!(n, 0, "allocations in encode/decode");
}

/// The devices of every bus behind their wire ends; they answer from the master's transport.
struct Sides(Vec<(End, Vec<Device>)>);

impl Peers for Sides {
    fn run(&mut self) {
        for (e, devices) in self.0.iter_mut() {
            while let Some(r) = e.try_recv().unwrap() {
                for d in devices.iter_mut() {
                    Device::send_all(e, &d.handle(r.at, &r.frame)).unwrap();
                }
            }
            let now = e.now();
            for d in devices.iter_mut() {
                Device::send_all(e, &d.tick(now)).unwrap();
            }
        }
    }
}

#[test]
fn the_cyclic_path_master_and_devices_allocates_nothing() {
    let (plan, _) = check_deployment(DEFAULT).unwrap();
    let clock = ManualClock::new();
    let wires: Vec<Rc<RefCell<Wire>>> = plan
        .buses
        .iter()
        .map(|_| {
            Rc::new(RefCell::new(Wire {
                to_devices: Queue::new(),
                to_master: Queue::new(),
            }))
        })
        .collect();
    let end = |w: &Rc<RefCell<Wire>>, master| End {
        wire: w.clone(),
        master,
        clock: clock.clone(),
    };
    let sides: Vec<(End, Vec<Device>)> = plan
        .buses
        .iter()
        .zip(&wires)
        .map(|(b, w)| {
            let devices = b
                .nodes
                .iter()
                .map(|n| Device::new(n, b.is_fd(), plan.sync_cob_id, 1))
                .collect();
            (end(w, false), devices)
        })
        .collect();
    let sides = Rc::new(RefCell::new(Sides(sides)));
    // Set-up allocates (object dictionaries, commissioning); the cycle must not.
    for (e, devices) in sides.borrow_mut().0.iter_mut() {
        for d in devices.iter_mut() {
            Device::send_all(e, &d.boot(0)).unwrap();
        }
    }
    sides.borrow_mut().run();
    let mut net = Network::new(
        &plan,
        wires
            .iter()
            .map(|w| WithPeers::new(end(w, true), sides.clone()))
            .collect(),
    );
    for (m, t) in net.buses_mut() {
        let roles: Vec<NodeRole> = m.nodes().map(|n| n.role).collect();
        for role in roles {
            m.commission(t, role, 10_000_000, 100, 250).unwrap();
        }
        m.nmt(t, NmtCommand::Start, None).unwrap();
    }
    let mut reports = [CycleReport::default(); 2];
    let mut run = |cycles: u64, net: &mut Network<WithPeers<End, Sides>>| {
        for _ in 0..cycles {
            let start = clock.now();
            for a in Actuator::ALL {
                if let Some(m) = net.master_of(a) {
                    m.set_drive(a, DriveTarget::Active, Setpoint::Spool(100));
                }
            }
            net.cycle(start + 800_000, &mut reports).unwrap();
            for (m, _) in net.buses_mut() {
                while m.pop_event().is_some() {}
            }
            clock.advance_to(start + 1_000_000);
        }
    };
    run(20, &mut net);
    let n = allocations(|| run(1000, &mut net));
    assert_eq!(n, 0, "allocations in 1000 cycles on two buses");
    for a in Actuator::ALL {
        assert_eq!(
            net.master_of(a).unwrap().drive_state(a),
            Some(DriveState::Active),
            "{a}"
        );
    }
    assert!(reports.iter().all(|r| r.missing == 0));
}
