//! The simulated table behind the runtime's hardware seam: the simulated nodes ([`SimNodes`])
//! on their own ports of the in-memory bus, answering from the master's transports
//! ([`WithPeers`]) so that nothing in the runtime takes a simulation callback, and the
//! project's own drive profile ([`OwnProfile`]) on the master's ports, exactly as `shaketable
//! run` has it on SocketCAN. The time the nodes and the plant take is kept apart, so the
//! controller's own compute can be timed on a simulated clock. [`SimStdHardware`] is the
//! same for a standard deployment: the standard profile over the simulated CiA 408 / 406 /
//! 401 devices ([`StdNodes`]).

use std::cell::{Cell, Ref, RefCell};
use std::rc::Rc;
use std::time::Instant;

use shaketable_canbus::clock::Nanos;
use shaketable_canbus::config::NetworkPlan;
use shaketable_canbus::master::Network;
use shaketable_canbus::profile::{DriveTarget, IoOutputs};
use shaketable_canbus::transport::mem::{AroundPeers, MemPort, WithPeers};
use shaketable_canbus::transport::TransportError;
use shaketable_motion::io::{CommandMode, Commands, Measurements, Plant};
use shaketable_runtime::hardware::{
    BusFault, Commissioning, Hardware, HardwareEvent, NodeHealth, ReadStatus, NODES,
};
use shaketable_runtime::link::{CommissionError, Decode, OwnProfile};

use shaketable_canbus::standard::plan::StdPlan;
use shaketable_runtime::standard::{StandardProfile, StdCommissionError};

use crate::nodes::{FaultAt, FaultKind, SimNodes};
use crate::std_nodes::StdNodes;

/// The master's transport in a simulation.
type SimTransport<P> = WithPeers<MemPort, SimNodes<P, MemPort>>;

/// The simulated hardware: the own profile over the simulated nodes.
pub struct SimHardware<P: Plant> {
    link: OwnProfile<SimTransport<P>>,
    nodes: Rc<RefCell<SimNodes<P, MemPort>>>,
    peer_ns: Rc<Cell<u64>>,
    /// How the nodes are run (timed, and wrapped as the caller asked).
    around: AroundPeers,
    /// The host's and its CAN controllers' faults ([`FaultKind::on_host`]), each applied once.
    host_faults: Vec<(FaultAt, bool)>,
}

impl<P: Plant + 'static> SimHardware<P> {
    /// The master of `plan` on `master_ports` (one per bus, in order) with `nodes` behind
    /// them; `around` wraps every run of the nodes (e.g. to exclude them from an allocation
    /// count). Boots the nodes. Not real-time safe.
    pub fn new(
        plan: &NetworkPlan,
        master_ports: Vec<MemPort>,
        nodes: SimNodes<P, MemPort>,
        decode: Decode,
        mode: CommandMode,
        around: Option<AroundPeers>,
    ) -> Result<Self, TransportError> {
        let mut nodes = nodes;
        nodes.boot()?;
        let host_faults = nodes
            .faults()
            .iter()
            .filter(|f| f.kind.on_host())
            .map(|f| (*f, false))
            .collect();
        let nodes = Rc::new(RefCell::new(nodes));
        let peer_ns = Rc::new(Cell::new(0u64));
        let acc = peer_ns.clone();
        let timed: AroundPeers = Rc::new(move |run: &mut dyn FnMut()| {
            let t = Instant::now();
            match &around {
                Some(a) => a(run),
                None => run(),
            }
            let ns = u64::try_from(t.elapsed().as_nanos()).unwrap_or(u64::MAX);
            acc.set(acc.get().saturating_add(ns));
        });
        let ports = master_ports
            .into_iter()
            .map(|p| WithPeers::new(p, nodes.clone()).with_around(timed.clone()))
            .collect();
        let net = Network::new(plan, ports);
        Ok(Self {
            link: OwnProfile::new(net, decode, mode),
            nodes,
            peer_ns,
            around: timed,
            host_faults,
        })
    }
}

impl<P: Plant> SimHardware<P> {
    /// Runs the simulated nodes once on the bus clock as it is, the master sending nothing:
    /// what the nodes and the plant do on their own (a test lets them run on after the loop).
    pub fn nodes_run(&self) {
        self.run_nodes();
    }

    /// Runs the nodes once, as the master's transport does.
    fn run_nodes(&self) {
        let Ok(mut n) = self.nodes.try_borrow_mut() else {
            return;
        };
        (self.around)(&mut || {
            if let Err(e) = n.pump() {
                n.note_error(e);
            }
        });
    }

    /// Applies the host faults due by now of kinds `which` selects (allocation-free).
    fn host_faults(&mut self, which: fn(&FaultKind) -> bool) {
        let now = self.link.now() as f64 * 1e-9;
        let net = self.link.network();
        for (f, done) in &mut self.host_faults {
            if *done || f.at > now || !which(&f.kind) {
                continue;
            }
            *done = true;
            let port = |i: usize| net.transport(i).map(|t| t.inner());
            match f.kind {
                FaultKind::HostStall(s) => {
                    if let Some(p) = port(0) {
                        p.bus().clock().advance((s * 1e9) as u64);
                    }
                }
                FaultKind::ErrorPassive(b) => {
                    if let Some(p) = port(usize::from(b)) {
                        // SocketCAN's CAN_ERR_CRTL with CAN_ERR_CRTL_TX_PASSIVE.
                        p.bus().error_frame(0x0004, [0, 0x20, 0, 0, 0, 0, 128, 0]);
                    }
                }
                FaultKind::BusesOff => {
                    for i in 0..net.len() {
                        if let Some(p) = port(i) {
                            p.bus().bus_off(p);
                        }
                    }
                }
                _ => {}
            }
        }
    }

    /// The simulated nodes (their plant, devices and any transport error they met).
    pub fn nodes(&self) -> Ref<'_, SimNodes<P, MemPort>> {
        self.nodes.borrow()
    }
}

impl<P: Plant> Hardware for SimHardware<P> {
    type CommissionError = CommissionError;

    /// Commissions the simulated nodes as `run` commissions real ones.
    fn commission(&mut self, c: &Commissioning) -> Result<usize, CommissionError> {
        self.link.commission(c)
    }

    fn shutdown(&mut self) {
        self.link.shutdown();
    }

    fn read(
        &mut self,
        deadline: Nanos,
        m: &mut Measurements,
        status: &mut ReadStatus,
    ) -> Result<(), BusFault> {
        self.host_faults(|k| matches!(k, FaultKind::ErrorPassive(_) | FaultKind::BusesOff));
        let r = self.link.read(deadline, m, status);
        if r.is_err() {
            // The master could not reach a bus, so nothing ran the nodes from its
            // transport; they live on their own clocks (their deadlines, the plant) all the
            // same.
            self.run_nodes();
        }
        r
    }

    fn write(
        &mut self,
        cmd: &Commands,
        target: DriveTarget,
        outputs: IoOutputs,
    ) -> Result<(), BusFault> {
        let r = self.link.write(cmd, target, outputs);
        // A stall after the commands went out: the next wake-up is that much later.
        self.host_faults(|k| matches!(k, FaultKind::HostStall(_)));
        r
    }

    fn poll_event(&mut self) -> Option<HardwareEvent> {
        self.link.poll_event()
    }

    fn now(&self) -> Nanos {
        self.link.now()
    }

    fn node_health(&self, out: &mut [NodeHealth; NODES]) {
        self.link.node_health(out);
    }

    fn take_peer_time_ns(&mut self) -> u64 {
        self.peer_ns.replace(0)
    }
}

// --- the standard profile ---------------------------------------------------------------------

/// The master's transport in a simulation of a standard deployment.
type StdTransport<P> = WithPeers<MemPort, StdNodes<P, MemPort>>;

/// The simulated hardware of a standard deployment: [`StandardProfile`] on the master's ports
/// of the in-memory bus, the simulated CiA 408 / 406 / 401 devices ([`StdNodes`]) answering
/// from its transports, as [`SimHardware`] has it for the project's own drives.
pub struct SimStdHardware<P: Plant> {
    link: StandardProfile<StdTransport<P>>,
    nodes: Rc<RefCell<StdNodes<P, MemPort>>>,
    peer_ns: Rc<Cell<u64>>,
    around: AroundPeers,
}

impl<P: Plant + 'static> SimStdHardware<P> {
    /// The standard master of `plan` on `master_ports` (one per bus, in order) with `nodes`
    /// behind them; `around` wraps every run of the nodes. Boots the nodes. Not real-time
    /// safe.
    pub fn new(
        plan: &StdPlan,
        master_ports: Vec<MemPort>,
        nodes: StdNodes<P, MemPort>,
        around: Option<AroundPeers>,
    ) -> Result<Self, TransportError> {
        let mut nodes = nodes;
        nodes.boot()?;
        let nodes = Rc::new(RefCell::new(nodes));
        let peer_ns = Rc::new(Cell::new(0u64));
        let acc = peer_ns.clone();
        let timed: AroundPeers = Rc::new(move |run: &mut dyn FnMut()| {
            let t = Instant::now();
            match &around {
                Some(a) => a(run),
                None => run(),
            }
            let ns = u64::try_from(t.elapsed().as_nanos()).unwrap_or(u64::MAX);
            acc.set(acc.get().saturating_add(ns));
        });
        let ports = master_ports
            .into_iter()
            .map(|p| WithPeers::new(p, nodes.clone()).with_around(timed.clone()))
            .collect();
        Ok(Self {
            link: StandardProfile::new(plan.clone(), ports),
            nodes,
            peer_ns,
            around: timed,
        })
    }
}

impl<P: Plant> SimStdHardware<P> {
    /// Runs the simulated devices once on the bus clock as it is, the master sending nothing.
    pub fn nodes_run(&self) {
        let Ok(mut n) = self.nodes.try_borrow_mut() else {
            return;
        };
        (self.around)(&mut || {
            if let Err(e) = n.pump() {
                n.note_error(e);
            }
        });
    }

    /// The simulated devices (their plant, states and any transport error they met).
    pub fn nodes(&self) -> Ref<'_, StdNodes<P, MemPort>> {
        self.nodes.borrow()
    }

    /// The standard master.
    pub fn link(&self) -> &StandardProfile<StdTransport<P>> {
        &self.link
    }
}

impl<P: Plant> Hardware for SimStdHardware<P> {
    type CommissionError = StdCommissionError;

    /// Commissions the simulated devices as `run` commissions real ones (SDO: identity,
    /// device and control modes, hold set-points, PDO maps, heartbeats; NMT start).
    fn commission(&mut self, c: &Commissioning) -> Result<usize, StdCommissionError> {
        self.link.commission(c)
    }

    fn shutdown(&mut self) {
        self.link.shutdown();
    }

    fn read(
        &mut self,
        deadline: Nanos,
        m: &mut Measurements,
        status: &mut ReadStatus,
    ) -> Result<(), BusFault> {
        let r = self.link.read(deadline, m, status);
        if r.is_err() {
            self.nodes_run();
        }
        r
    }

    fn write(
        &mut self,
        cmd: &Commands,
        target: DriveTarget,
        outputs: IoOutputs,
    ) -> Result<(), BusFault> {
        self.link.write(cmd, target, outputs)
    }

    fn poll_event(&mut self) -> Option<HardwareEvent> {
        self.link.poll_event()
    }

    fn now(&self) -> Nanos {
        self.link.now()
    }

    fn node_health(&self, out: &mut [NodeHealth; NODES]) {
        self.link.node_health(out);
    }

    fn platform_sensor(&self) -> bool {
        self.link.platform_sensor()
    }

    fn take_peer_time_ns(&mut self) -> u64 {
        self.peer_ns.replace(0)
    }
}
