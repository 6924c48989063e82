//! The simulated table behind the runtime's hardware seam: the simulated nodes ([`SimNodes`])
//! on their own ports of the in-memory bus, answering from the master's transports
//! ([`WithPeers`]) so that nothing in the runtime takes a simulation callback, and the
//! project's own drive profile ([`OwnProfile`]) on the master's ports, exactly as `shaketable
//! run` has it on SocketCAN. The time the nodes and the plant take is kept apart, so the
//! controller's own compute can be timed on a simulated clock.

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
use shaketable_runtime::hardware::{BusFault, Commissioning, Hardware, HardwareEvent, ReadStatus};
use shaketable_runtime::link::{CommissionError, Decode, OwnProfile};

use crate::nodes::SimNodes;

/// The master's transport in a simulation.
type SimTransport<P> = WithPeers<MemPort, SimNodes<P, MemPort>>;

/// The simulated hardware: the own profile over the simulated nodes.
pub struct SimHardware<P: Plant> {
    link: OwnProfile<SimTransport<P>>,
    nodes: Rc<RefCell<SimNodes<P, MemPort>>>,
    peer_ns: Rc<Cell<u64>>,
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
        })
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
        self.link.read(deadline, m, status)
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

    fn take_peer_time_ns(&mut self) -> u64 {
        self.peer_ns.replace(0)
    }
}
