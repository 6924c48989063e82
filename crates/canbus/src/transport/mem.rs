//! In-memory multi-node CAN bus with scripted faults and a hand-advanced clock.
//!
//! Test infrastructure, not real-time: ports share the bus through a mutex and queues grow.
//! Every frame sent on one port is delivered to every other port (CAN is a broadcast medium),
//! after the scripted faults: drop, delay, duplicate, corrupt, a silenced node, error frames,
//! bus-off. `recv(deadline)` advances the shared [`ManualClock`] to the next frame's arrival or
//! to the deadline, so a single-threaded test runs in simulated time.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};

use super::{
    bus_state_from_error, BusState, Received, Transport, TransportCounters, TransportError,
    TransportErrorKind,
};
use crate::clock::{Clock, ManualClock, Nanos};
use crate::frame::CanFrame;

/// What a scripted fault does to a matching frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// The frame is lost.
    Drop,
    /// The frame arrives twice.
    Duplicate,
    /// One payload byte is XOR-ed (byte index wraps at the payload length).
    Corrupt {
        /// Byte index.
        byte: usize,
        /// XOR mask.
        xor: u8,
    },
    /// The frame arrives late.
    Delay(Nanos),
}

/// A scripted fault: applies to the next `count` frames with this COB-ID (`None` = any).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FaultRule {
    /// COB-ID to match, or any.
    pub cob_id: Option<u16>,
    /// What happens.
    pub fault: Fault,
    /// How many frames it applies to.
    pub count: u32,
}

#[derive(Debug, Clone, Copy)]
enum Item {
    Data(CanFrame),
    Error { class: u32, data: [u8; 8] },
}

/// Frames a port can hold before its queue would grow (several cycles of a full bus).
const PORT_QUEUE_CAPACITY: usize = 1024;

#[derive(Debug, Default)]
struct Port {
    queue: VecDeque<(Nanos, Item)>,
    state: BusState,
    counters: TransportCounters,
    silenced: bool,
    fd: bool,
}

#[derive(Debug)]
struct Inner {
    ports: Vec<Port>,
    rules: Vec<FaultRule>,
}

/// The shared bus. Clone it to hand it around; all clones are the same bus.
#[derive(Debug, Clone)]
pub struct MemBus {
    inner: Arc<Mutex<Inner>>,
    clock: ManualClock,
    index: usize,
}

impl MemBus {
    /// A bus on `clock`; `index` is the bus index errors report.
    pub fn new(clock: ManualClock, index: usize) -> MemBus {
        MemBus {
            inner: Arc::new(Mutex::new(Inner {
                ports: Vec::new(),
                rules: Vec::new(),
            })),
            clock,
            index,
        }
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // A panic in another test thread poisons the lock; the data is still usable.
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Attaches a node (or the master); `fd` = the port accepts CAN FD frames.
    pub fn port(&self, fd: bool) -> MemPort {
        let mut g = self.lock();
        // Queues sized up front: a port's queue growing would allocate inside the sender's
        // control cycle the first time traffic peaks (e.g. when the I/O node's outputs change).
        g.ports.push(Port {
            fd,
            queue: VecDeque::with_capacity(PORT_QUEUE_CAPACITY),
            ..Port::default()
        });
        MemPort {
            bus: self.clone(),
            id: g.ports.len() - 1,
        }
    }

    /// Adds a scripted fault.
    pub fn script(&self, rule: FaultRule) {
        self.lock().rules.push(rule);
    }

    /// Silences a port: whatever it sends vanishes (a node that lost power or its transceiver).
    pub fn silence(&self, port: &MemPort, silent: bool) {
        if let Some(p) = self.lock().ports.get_mut(port.id) {
            p.silenced = silent;
        }
    }

    /// Delivers a SocketCAN-style error frame to every port (class bits, data bytes).
    pub fn error_frame(&self, class: u32, data: [u8; 8]) {
        let now = self.clock.now();
        for p in &mut self.lock().ports {
            p.queue.push_back((now, Item::Error { class, data }));
        }
    }

    /// Puts one port's controller bus-off (its sends fail) and tells it with an error frame.
    pub fn bus_off(&self, port: &MemPort) {
        let now = self.clock.now();
        if let Some(p) = self.lock().ports.get_mut(port.id) {
            p.queue.push_back((
                now,
                Item::Error {
                    class: 0x0040,
                    data: [0; 8],
                },
            ));
            p.state = BusState::BusOff;
        }
    }

    /// Restarts a bus-off port (CAN_ERR_RESTARTED).
    pub fn restart(&self, port: &MemPort) {
        let now = self.clock.now();
        if let Some(p) = self.lock().ports.get_mut(port.id) {
            p.queue.push_back((
                now,
                Item::Error {
                    class: 0x0100,
                    data: [0; 8],
                },
            ));
        }
    }

    /// The clock.
    pub fn clock(&self) -> &ManualClock {
        &self.clock
    }
}

/// One node's attachment to a [`MemBus`].
#[derive(Debug, Clone)]
pub struct MemPort {
    bus: MemBus,
    id: usize,
}

impl MemPort {
    /// The bus this port is on (a test or a simulation injects bus faults through it).
    pub fn bus(&self) -> &MemBus {
        &self.bus
    }
}

impl Transport for MemPort {
    fn send(&mut self, frame: &CanFrame) -> Result<(), TransportError> {
        let now = self.bus.clock.now();
        let bus = self.bus.index;
        let mut g = self.bus.lock();
        let Inner { ports, rules } = &mut *g;
        let me = ports.get_mut(self.id).ok_or(TransportError {
            bus,
            kind: TransportErrorKind::Os(19),
        })?;
        if me.state == BusState::BusOff {
            return Err(TransportError {
                bus,
                kind: TransportErrorKind::BusOff,
            });
        }
        if frame.is_fd() && !me.fd {
            return Err(TransportError {
                bus,
                kind: TransportErrorKind::FrameFormat,
            });
        }
        me.counters.tx += 1;
        if me.silenced {
            return Ok(());
        }
        let mut f = *frame;
        let mut copies = 1;
        let mut at = now;
        if let Some(r) = rules
            .iter_mut()
            .find(|r| r.count > 0 && r.cob_id.is_none_or(|c| c == frame.cob_id()))
        {
            r.count -= 1;
            match r.fault {
                Fault::Drop => copies = 0,
                Fault::Duplicate => copies = 2,
                Fault::Corrupt { byte, xor } => {
                    // An empty payload has nothing to corrupt.
                    let p = f.payload_mut();
                    if let Some(b) = byte.checked_rem(p.len()).and_then(|i| p.get_mut(i)) {
                        *b ^= xor;
                    }
                }
                Fault::Delay(d) => at = now + d,
            }
        }
        for (i, p) in ports.iter_mut().enumerate() {
            if i == self.id || (f.is_fd() && !p.fd) {
                continue;
            }
            for _ in 0..copies {
                p.queue.push_back((at, Item::Data(f)));
            }
        }
        Ok(())
    }

    fn try_recv(&mut self) -> Result<Option<Received>, TransportError> {
        let now = self.bus.clock.now();
        self.take(now)
    }

    fn recv(&mut self, deadline: Nanos) -> Result<Option<Received>, TransportError> {
        let next = {
            let g = self.bus.lock();
            g.ports
                .get(self.id)
                .and_then(|p| p.queue.iter().map(|(t, _)| *t).min())
        };
        match next {
            Some(t) if t <= deadline => {
                self.bus.clock.advance_to(t);
                match self.take(deadline.min(t.max(self.bus.clock.now())))? {
                    Some(r) => Ok(Some(r)),
                    // An error frame was consumed; look again.
                    None => self.recv(deadline),
                }
            }
            _ => {
                self.bus.clock.advance_to(deadline);
                Ok(None)
            }
        }
    }

    fn wait_any<'a, I>(transports: I, deadline: Nanos) -> Result<bool, TransportError>
    where
        I: IntoIterator<Item = &'a Self>,
        Self: 'a,
    {
        // Simulated time: jump to the earliest arrival on any port, or to the deadline.
        let mut clock = None;
        let mut next: Option<Nanos> = None;
        for p in transports {
            clock.get_or_insert_with(|| p.bus.clock.clone());
            if let Some(t) = p.next_arrival() {
                next = Some(next.map_or(t, |n| n.min(t)));
            }
        }
        let Some(clock) = clock else {
            return Ok(false);
        };
        match next {
            Some(t) if t <= deadline => {
                clock.advance_to(t);
                Ok(true)
            }
            _ => {
                clock.advance_to(deadline);
                Ok(false)
            }
        }
    }

    fn now(&self) -> Nanos {
        self.bus.clock.now()
    }

    fn bus_state(&self) -> BusState {
        self.bus
            .lock()
            .ports
            .get(self.id)
            .map(|p| p.state)
            .unwrap_or_default()
    }

    fn counters(&self) -> TransportCounters {
        self.bus
            .lock()
            .ports
            .get(self.id)
            .map(|p| p.counters)
            .unwrap_or_default()
    }
}

impl MemPort {
    fn next_arrival(&self) -> Option<Nanos> {
        let g = self.bus.lock();
        g.ports
            .get(self.id)
            .and_then(|p| p.queue.iter().map(|(t, _)| *t).min())
    }

    fn take(&mut self, now: Nanos) -> Result<Option<Received>, TransportError> {
        let mut g = self.bus.lock();
        let Some(p) = g.ports.get_mut(self.id) else {
            return Ok(None);
        };
        loop {
            let Some(pos) = p.queue.iter().position(|(t, _)| *t <= now) else {
                return Ok(None);
            };
            let Some((t, item)) = p.queue.remove(pos) else {
                return Ok(None);
            };
            match item {
                Item::Data(frame) => {
                    p.counters.rx += 1;
                    return Ok(Some(Received {
                        frame,
                        at: t.max(now.min(t)),
                        kernel_ns: Some(t),
                    }));
                }
                Item::Error { class, data } => {
                    p.counters.error_frames += 1;
                    if let Some(s) = bus_state_from_error(class, &data) {
                        if s != p.state {
                            p.state = s;
                            p.counters.state_changes += 1;
                        }
                    }
                }
            }
        }
    }
}

/// Simulated devices that answer on their own ports of the in-memory bus, run on the
/// master's thread: [`WithPeers`] lets them run before each of the master's receives, so a
/// single-threaded simulation needs no callback threaded through the master's API.
pub trait Peers {
    /// Handles everything the devices have received and sends their answers.
    fn run(&mut self);
}

/// Around each [`Peers::run`]: lets a test exclude the peers from what it measures (e.g. the
/// allocation counter's `paused`) or time them.
pub type AroundPeers = std::rc::Rc<dyn Fn(&mut dyn FnMut())>;

/// A master's transport whose simulated peers run before each receive ([`Peers`]). Every port of a
/// network shares the one peer set (`Rc<RefCell<_>>`: a single-threaded simulation).
pub struct WithPeers<T: Transport, P: Peers> {
    port: T,
    peers: std::rc::Rc<std::cell::RefCell<P>>,
    around: Option<AroundPeers>,
}

impl<T: Transport, P: Peers> WithPeers<T, P> {
    /// `port` with `peers` behind it.
    pub fn new(port: T, peers: std::rc::Rc<std::cell::RefCell<P>>) -> Self {
        Self {
            port,
            peers,
            around: None,
        }
    }

    /// Runs every [`Peers::run`] through `around`.
    pub fn with_around(mut self, around: AroundPeers) -> Self {
        self.around = Some(around);
        self
    }

    /// The transport inside.
    pub fn inner(&self) -> &T {
        &self.port
    }

    fn run_peers(&self) {
        // A peer that is already running (it sends on a port of its own, never this one)
        // is left alone rather than re-entered.
        let Ok(mut p) = self.peers.try_borrow_mut() else {
            return;
        };
        match &self.around {
            Some(a) => a(&mut || p.run()),
            None => p.run(),
        }
    }
}

impl<T: Transport, P: Peers> Transport for WithPeers<T, P> {
    fn send(&mut self, frame: &CanFrame) -> Result<(), TransportError> {
        self.port.send(frame)
    }

    fn try_recv(&mut self) -> Result<Option<Received>, TransportError> {
        if let Some(r) = self.port.try_recv()? {
            return Ok(Some(r));
        }
        self.run_peers();
        self.port.try_recv()
    }

    fn recv(&mut self, deadline: Nanos) -> Result<Option<Received>, TransportError> {
        self.run_peers();
        self.port.recv(deadline)
    }

    fn wait_any<'a, I>(transports: I, deadline: Nanos) -> Result<bool, TransportError>
    where
        I: IntoIterator<Item = &'a Self>,
        Self: 'a,
    {
        T::wait_any(transports.into_iter().map(|t| &t.port), deadline)
    }

    fn now(&self) -> Nanos {
        self.port.now()
    }

    fn bus_state(&self) -> BusState {
        self.port.bus_state()
    }

    fn counters(&self) -> TransportCounters {
        self.port.counters()
    }
}
