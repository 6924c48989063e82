//! The real-time bus side of the standard profile, one [`StdBus`] per bus: SYNC producer
//! (with the CiA 301 counter when configured), master heartbeat producer, heartbeat consumer
//! per node with its timeout, boot-up and EMCY decoding into [`StdEvent`]s, RPDO packing of
//! counts per the plan's [`PdoLayout`]s and TPDO unpacking.
//!
//! Freshness without a sequence byte: a TPDO is fresh in this period when its receive time
//! (the kernel RX timestamp on SocketCAN, [`crate::transport::Received::at`]) is at or after
//! this period's SYNC send time; anything older is stale.
//!
//! Everything the cycle calls allocates nothing (fixed tables sized at [`StdBus::new`]) and
//! never blocks beyond the deadline it is given.
#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used)]

use crate::clock::Nanos;
use crate::codec::{nmt_frame, NmtCommand, NmtState};
use crate::frame::CanFrame;
use crate::node::MASTER_NODE_ID;
use crate::transport::{BusState, Transport, TransportError};

use super::plan::{SigType, StdPlan};

/// Events a bus reports between cycles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StdEvent {
    /// A node's heartbeat stayed away longer than the consumer timeout.
    HeartbeatLost {
        /// Index into `StdPlan::nodes`.
        node: usize,
    },
    /// A node sent its boot-up message (it reset: pre-operational, PDO maps maybe lost).
    BootUp {
        /// Index into `StdPlan::nodes`.
        node: usize,
    },
    /// A node's heartbeat reports another NMT state than before.
    NmtState {
        /// Index into `StdPlan::nodes`.
        node: usize,
        /// The new state.
        state: NmtState,
    },
    /// An emergency message (code 0 = error reset / no error).
    Emcy {
        /// Index into `StdPlan::nodes`.
        node: usize,
        /// CiA 301 error code.
        code: u16,
        /// Error register 0x1001.
        register: u8,
    },
    /// The controller's bus state changed (passive, bus-off, back to active).
    Bus(BusState),
}

/// Where a mapped value sits: which PDO slot of the bus, byte offset and type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Handle {
    slot: usize,
    offset: usize,
    ty: SigType,
}

#[derive(Debug, Clone, Copy)]
struct PdoSlot {
    cob_id: u16,
    node: usize,
    len: usize,
    data: [u8; 8],
    at: Option<Nanos>,
}

#[derive(Debug, Clone, Copy)]
struct NodeSlot {
    plan_index: usize,
    node_id: u8,
    last_heartbeat: Option<Nanos>,
    /// Bus time of the last heartbeat received (`last_heartbeat` also counts the start of
    /// supervision, this only a frame).
    heard: Option<Nanos>,
    nmt: Option<NmtState>,
    lost: bool,
}

const EVENTS: usize = 64;

/// One bus of the standard profile.
pub struct StdBus<T: Transport> {
    index: usize,
    transport: T,
    sync_cob_id: u16,
    sync_counter_max: u8,
    sync_counter: u8,
    sync_at: Option<Nanos>,
    hb_period_ns: Nanos,
    hb_timeout_ns: Nanos,
    last_master_hb: Option<Nanos>,
    nodes: Vec<NodeSlot>,
    tpdos: Vec<PdoSlot>,
    rpdos: Vec<PdoSlot>,
    events: [Option<StdEvent>; EVENTS],
    ev_head: usize,
    ev_len: usize,
    events_dropped: u64,
    bus_state: BusState,
    supervise: bool,
}

impl<T: Transport> StdBus<T> {
    /// The bus `index` of `plan` on `transport`. Not real-time (sizes its tables).
    pub fn new(plan: &StdPlan, index: usize, transport: T) -> StdBus<T> {
        let mut nodes = Vec::new();
        let mut tpdos = Vec::new();
        let mut rpdos = Vec::new();
        for (i, n) in plan.nodes_on(index) {
            nodes.push(NodeSlot {
                plan_index: i,
                node_id: n.node_id,
                last_heartbeat: None,
                heard: None,
                nmt: None,
                lost: false,
            });
            for (out, pdos) in [(&mut tpdos, &n.tpdos), (&mut rpdos, &n.rpdos)] {
                for p in pdos {
                    out.push(PdoSlot {
                        cob_id: p.cob_id,
                        node: i,
                        len: p.len().min(8),
                        data: [0; 8],
                        at: None,
                    });
                }
            }
        }
        StdBus {
            index,
            transport,
            sync_cob_id: plan.sync_cob_id,
            sync_counter_max: plan.sync_counter,
            sync_counter: 0,
            sync_at: None,
            hb_period_ns: u64::from(plan.heartbeat_period_ms) * 1_000_000,
            hb_timeout_ns: u64::from(plan.heartbeat_timeout_ms) * 1_000_000,
            last_master_hb: None,
            nodes,
            tpdos,
            rpdos,
            events: [None; EVENTS],
            ev_head: 0,
            ev_len: 0,
            events_dropped: 0,
            bus_state: BusState::ErrorActive,
            supervise: false,
        }
    }

    /// Bus index in the deployment.
    pub fn index(&self) -> usize {
        self.index
    }

    /// The transport (commissioning's SDO client and NMT use it; not in the cycle).
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }

    /// The transport.
    pub fn transport(&self) -> &T {
        &self.transport
    }

    /// Indices into `StdPlan::nodes` of this bus's nodes.
    pub fn node_indices(&self) -> impl Iterator<Item = usize> + '_ {
        self.nodes.iter().map(|n| n.plan_index)
    }

    /// Where node `node`'s object (index, sub) sits in this bus's TPDOs (`rx = false`) or
    /// RPDOs (`rx = true`), as the plan mapped it.
    pub fn locate(
        &self,
        plan: &StdPlan,
        node: usize,
        index: u16,
        sub: u8,
        rx: bool,
    ) -> Option<Handle> {
        let n = plan.nodes.get(node)?;
        let layouts = if rx { &n.rpdos } else { &n.tpdos };
        let slots = if rx { &self.rpdos } else { &self.tpdos };
        for l in layouts {
            if let Some((offset, ty)) = l.offset_of(index, sub) {
                let slot = slots
                    .iter()
                    .position(|s| s.cob_id == l.cob_id && s.node == node)?;
                return Some(Handle { slot, offset, ty });
            }
        }
        None
    }

    /// Starts heartbeat supervision from `now` (after commissioning): each node's timeout
    /// runs from here.
    pub fn supervise(&mut self, now: Nanos) {
        for n in &mut self.nodes {
            n.last_heartbeat = Some(n.last_heartbeat.map_or(now, |t| t.max(now)));
            n.lost = false;
        }
        self.supervise = true;
    }

    /// Sends SYNC (with the counter when configured) and starts the period: every TPDO
    /// received from now on is fresh. Returns the send time.
    pub fn sync(&mut self) -> Result<Nanos, TransportError> {
        let at = self.transport.now();
        let f = if self.sync_counter_max >= 2 {
            self.sync_counter = if self.sync_counter >= self.sync_counter_max {
                1
            } else {
                self.sync_counter + 1
            };
            CanFrame::classic(self.sync_cob_id, &[self.sync_counter])
        } else {
            CanFrame::classic(self.sync_cob_id, &[])
        };
        self.sync_at = Some(at);
        if let Some(f) = f {
            self.transport.send(&f)?;
        }
        Ok(at)
    }

    /// True when every TPDO of this bus arrived in this period.
    pub fn all_fresh(&self) -> bool {
        self.tpdos.iter().all(|s| self.is_fresh_at(s.at))
    }

    /// The longest time from this period's SYNC to a TPDO that arrived after it, ns (0 when
    /// none has): the bus's round trip, SYNC to the slowest device's answer, as the receive
    /// timestamps give it. Allocation-free.
    pub fn rtt_max_ns(&self) -> Nanos {
        let Some(s) = self.sync_at else {
            return 0;
        };
        self.tpdos
            .iter()
            .filter_map(|p| p.at)
            .filter(|a| *a >= s)
            .map(|a| a - s)
            .max()
            .unwrap_or(0)
    }

    fn is_fresh_at(&self, at: Option<Nanos>) -> bool {
        matches!((at, self.sync_at), (Some(a), Some(s)) if a >= s)
    }

    /// Reads and dispatches whatever is ready without waiting.
    pub fn poll(&mut self) -> Result<(), TransportError> {
        while let Some(r) = self.transport.try_recv()? {
            self.dispatch(&r.frame, r.at);
        }
        self.check_bus_state();
        Ok(())
    }

    /// Reads and dispatches one frame, waiting at most until `deadline`; false at the
    /// deadline (nothing read).
    pub fn recv_one(&mut self, deadline: Nanos) -> Result<bool, TransportError> {
        match self.transport.recv(deadline)? {
            Some(r) => {
                self.dispatch(&r.frame, r.at);
                Ok(true)
            }
            None => Ok(false),
        }
    }

    /// Collects frames until every TPDO is fresh or `deadline` passes.
    pub fn collect(&mut self, deadline: Nanos) -> Result<(), TransportError> {
        self.poll()?;
        while !self.all_fresh() {
            if !self.recv_one(deadline)? {
                break;
            }
        }
        self.check_bus_state();
        Ok(())
    }

    fn dispatch(&mut self, f: &CanFrame, at: Nanos) {
        let id = f.cob_id();
        let p = f.payload();
        if let Some(s) = self.tpdos.iter_mut().find(|s| s.cob_id == id) {
            let n = p.len().min(8);
            if let (Some(dst), Some(src)) = (s.data.get_mut(..n), p.get(..n)) {
                dst.copy_from_slice(src);
            }
            // A shorter PDO than mapped is not taken as fresh.
            if n >= s.len {
                s.at = Some(at);
            }
            return;
        }
        let node_id = (id & 0x7F) as u8;
        let Some(k) = self.nodes.iter().position(|n| n.node_id == node_id) else {
            return;
        };
        match id & 0x780 {
            0x700 => {
                let state = p.first().and_then(|c| NmtState::from_code(*c & 0x7F));
                let Some(n) = self.nodes.get_mut(k) else {
                    return;
                };
                n.last_heartbeat = Some(at);
                n.heard = Some(at);
                n.lost = false;
                let plan_index = n.plan_index;
                if state == Some(NmtState::BootUp) {
                    n.nmt = Some(NmtState::PreOperational);
                    self.push(StdEvent::BootUp { node: plan_index });
                } else if let Some(s) = state {
                    if n.nmt != Some(s) {
                        let before = n.nmt;
                        n.nmt = Some(s);
                        if before.is_some() {
                            self.push(StdEvent::NmtState {
                                node: plan_index,
                                state: s,
                            });
                        }
                    }
                }
            }
            0x080 if id != self.sync_cob_id => {
                let code = match (p.first(), p.get(1)) {
                    (Some(a), Some(b)) => u16::from_le_bytes([*a, *b]),
                    _ => 0,
                };
                let register = p.get(2).copied().unwrap_or(0);
                let node = self.nodes.get(k).map_or(0, |n| n.plan_index);
                self.push(StdEvent::Emcy {
                    node,
                    code,
                    register,
                });
            }
            _ => {}
        }
    }

    fn check_bus_state(&mut self) {
        let s = self.transport.bus_state();
        if s != self.bus_state {
            self.bus_state = s;
            self.push(StdEvent::Bus(s));
        }
    }

    fn push(&mut self, e: StdEvent) {
        if self.ev_len >= EVENTS {
            self.events_dropped += 1;
            return;
        }
        let i = (self.ev_head + self.ev_len) % EVENTS;
        if let Some(slot) = self.events.get_mut(i) {
            *slot = Some(e);
            self.ev_len += 1;
        }
    }

    /// The next event, oldest first.
    pub fn poll_event(&mut self) -> Option<StdEvent> {
        if self.ev_len == 0 {
            return None;
        }
        let e = self.events.get_mut(self.ev_head).and_then(Option::take);
        self.ev_head = (self.ev_head + 1) % EVENTS;
        self.ev_len -= 1;
        e
    }

    /// Events lost because the queue was full.
    pub fn events_dropped(&self) -> u64 {
        self.events_dropped
    }

    /// The master heartbeat when due, and the heartbeat consumer's timeouts at `now`.
    pub fn tick(&mut self, now: Nanos) -> Result<(), TransportError> {
        let due = self
            .last_master_hb
            .is_none_or(|t| now.saturating_sub(t) >= self.hb_period_ns);
        if due {
            self.last_master_hb = Some(now);
            if let Some(f) = CanFrame::classic(
                0x700 + u16::from(MASTER_NODE_ID),
                &[NmtState::Operational.code()],
            ) {
                self.transport.send(&f)?;
            }
        }
        if self.supervise {
            let timeout = self.hb_timeout_ns;
            let mut lost: [Option<usize>; 8] = [None; 8];
            let mut k = 0;
            for n in &mut self.nodes {
                let silent = n
                    .last_heartbeat
                    .is_none_or(|t| now.saturating_sub(t) > timeout);
                if silent && !n.lost {
                    // Reported next tick when more than 8 go at once.
                    if let Some(s) = lost.get_mut(k) {
                        n.lost = true;
                        *s = Some(n.plan_index);
                        k += 1;
                    }
                }
            }
            for node in lost.into_iter().flatten() {
                self.push(StdEvent::HeartbeatLost { node });
            }
        }
        Ok(())
    }

    /// The value at `h` in counts, and whether it is fresh this period (`None` before the
    /// first reception).
    pub fn read(&self, h: Handle) -> Option<(f64, bool)> {
        let s = self.tpdos.get(h.slot)?;
        s.at?;
        let v = h.ty.decode(s.data.get(h.offset..)?)?;
        Some((v, self.is_fresh_at(s.at)))
    }

    /// Puts `counts` (rounded, saturated) at `h` in its RPDO.
    pub fn set(&mut self, h: Handle, counts: f64) {
        if let Some(b) = self
            .rpdos
            .get_mut(h.slot)
            .and_then(|s| s.data.get_mut(h.offset..))
        {
            h.ty.encode(counts, b);
        }
    }

    /// Sends every RPDO of the bus.
    pub fn send_rpdos(&mut self) -> Result<(), TransportError> {
        for s in &self.rpdos {
            if let Some(f) = s
                .data
                .get(..s.len)
                .and_then(|d| CanFrame::classic(s.cob_id, d))
            {
                self.transport.send(&f)?;
            }
        }
        Ok(())
    }

    /// Sends an NMT command to node id `node_id` (0 = all). Not part of the cycle.
    pub fn nmt(&mut self, cmd: NmtCommand, node_id: u8) -> Result<(), TransportError> {
        self.transport.send(&nmt_frame(cmd, node_id))
    }

    /// Last NMT state node `node` (plan index) reported.
    pub fn nmt_state(&self, node: usize) -> Option<NmtState> {
        self.nodes
            .iter()
            .find(|n| n.plan_index == node)
            .and_then(|n| n.nmt)
    }

    /// Bus time node `node` (plan index)'s last heartbeat arrived (`None` before its first
    /// or after [`StdBus::forget`]), ns.
    pub fn last_heartbeat(&self, node: usize) -> Option<Nanos> {
        self.nodes
            .iter()
            .find(|n| n.plan_index == node)
            .and_then(|n| n.heard)
    }

    /// Forgets what was heard from node `node` (plan index), before resetting it.
    pub fn forget(&mut self, node: usize) {
        if let Some(n) = self.nodes.iter_mut().find(|n| n.plan_index == node) {
            n.nmt = None;
            n.last_heartbeat = None;
            n.heard = None;
        }
    }
}
