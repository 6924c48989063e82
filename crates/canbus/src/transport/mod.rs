//! The transport trait, bus states, and the two implementations: SocketCAN and an in-memory bus.
// The control cycle runs this module's code: no panicking indexing, unwrap or expect.
#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used)]

use core::fmt;

use crate::clock::Nanos;
use crate::frame::CanFrame;

pub mod mem;
#[cfg(target_os = "linux")]
pub mod socketcan;

/// CAN controller error state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub enum BusState {
    /// Error counters below 96.
    #[default]
    ErrorActive,
    /// An error counter reached 96.
    Warning,
    /// An error counter reached 128: the node may no longer send active error flags.
    Passive,
    /// TX error counter reached 256: the controller is off the bus.
    BusOff,
}

/// What went wrong in a transport call.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TransportErrorKind {
    /// The kernel's TX queue is full (ENOBUFS/EAGAIN); the frame was not sent (counted).
    TxQueueFull,
    /// The controller is bus-off; nothing can be sent.
    BusOff,
    /// The frame does not suit the socket (FD frame on a classic socket).
    FrameFormat,
    /// Any other OS error, by errno.
    Os(i32),
}

impl fmt::Display for TransportErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TransportErrorKind::TxQueueFull => f.write_str("TX queue full (ENOBUFS)"),
            TransportErrorKind::BusOff => f.write_str("bus-off"),
            TransportErrorKind::FrameFormat => {
                f.write_str("frame format not supported by this socket")
            }
            TransportErrorKind::Os(e) => write!(f, "OS error {e}"),
        }
    }
}

/// A transport error with the bus it happened on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TransportError {
    /// Bus index in the deployment.
    pub bus: usize,
    /// What happened.
    pub kind: TransportErrorKind,
}

impl fmt::Display for TransportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "bus {}: {}", self.bus, self.kind)
    }
}

impl std::error::Error for TransportError {}

/// Most transports one [`Transport::wait_any`] waits on (a deployment has two buses).
pub const MAX_WAIT: usize = 8;

/// A received frame with its timestamps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Received {
    /// The frame.
    pub frame: CanFrame,
    /// When the frame arrived, on the caller's clock: from the kernel RX timestamp where the
    /// backend has one (SocketCAN), else when the transport handed it over.
    pub at: Nanos,
    /// Kernel RX timestamp (SO_TIMESTAMPNS, ns since the Unix epoch), if the backend has one.
    pub kernel_ns: Option<u64>,
}

/// Counters every transport keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TransportCounters {
    /// Frames sent.
    pub tx: u64,
    /// Data frames received.
    pub rx: u64,
    /// Sends refused because the TX queue was full.
    pub tx_queue_full: u64,
    /// Error frames received.
    pub error_frames: u64,
    /// Times the bus state changed.
    pub state_changes: u64,
}

/// A CAN transport: one bus, one socket (or port).
///
/// `send`, `try_recv` and `recv` are real-time safe in the SocketCAN backend: no allocation,
/// no lock, and `recv` returns by its deadline. Error frames never reach the caller; they
/// update [`Transport::bus_state`] and the counters.
pub trait Transport {
    /// Sends one frame without blocking. A full TX queue is an error of kind
    /// [`TransportErrorKind::TxQueueFull`], counted, never a hang.
    fn send(&mut self, frame: &CanFrame) -> Result<(), TransportError>;
    /// Returns a frame if one is ready, without waiting.
    fn try_recv(&mut self) -> Result<Option<Received>, TransportError>;
    /// Waits for a frame until `deadline` (on the transport's clock); `None` at the deadline.
    fn recv(&mut self, deadline: Nanos) -> Result<Option<Received>, TransportError>;
    /// Waits once, over all of `transports`, until one of them has something to read or
    /// `deadline` (on the first one's clock) passes; `false` at the deadline. Nothing is
    /// consumed: read with [`Transport::try_recv`]. This is how a cycle over several buses
    /// waits against a single deadline instead of waiting on one bus after another.
    /// Real-time safe in the SocketCAN backend: one ppoll(2) over up to [`MAX_WAIT`] sockets
    /// from a stack array (further ones are not waited on, only read).
    fn wait_any<'a, I>(transports: I, deadline: Nanos) -> Result<bool, TransportError>
    where
        I: IntoIterator<Item = &'a Self>,
        Self: Sized + 'a;
    /// Current time on the transport's clock.
    fn now(&self) -> Nanos;
    /// Current error state.
    fn bus_state(&self) -> BusState;
    /// Counters.
    fn counters(&self) -> TransportCounters;
}

/// Bus state from a SocketCAN error frame (class bits of the id word and 8 data bytes):
/// bus-off (`CAN_ERR_BUSOFF`), controller states (`CAN_ERR_CRTL`, data[1]), restarted,
/// or error counters (`CAN_ERR_CNT`, data[6..8]). `None` if the frame says nothing about state.
pub fn bus_state_from_error(class: u32, data: &[u8]) -> Option<BusState> {
    const CRTL: u32 = 0x0004;
    const BUSOFF: u32 = 0x0040;
    const RESTARTED: u32 = 0x0100;
    const CNT: u32 = 0x0200;
    let byte = |i: usize| data.get(i).copied().unwrap_or(0);
    if class & BUSOFF != 0 {
        return Some(BusState::BusOff);
    }
    if class & RESTARTED != 0 {
        return Some(BusState::ErrorActive);
    }
    if class & CRTL != 0 {
        let c = byte(1);
        if c & (0x10 | 0x20) != 0 {
            return Some(BusState::Passive);
        }
        if c & (0x04 | 0x08) != 0 {
            return Some(BusState::Warning);
        }
        if c & 0x40 != 0 {
            return Some(BusState::ErrorActive);
        }
    }
    if class & CNT != 0 {
        let worst = byte(6).max(byte(7));
        return Some(if worst >= 128 {
            BusState::Passive
        } else if worst >= 96 {
            BusState::Warning
        } else {
            BusState::ErrorActive
        });
    }
    None
}
