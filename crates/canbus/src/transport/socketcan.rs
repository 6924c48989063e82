//! SocketCAN backend: one raw socket per bus (classic or FD), kernel id filters for the
//! configured nodes, error frames mapped to bus states, non-blocking sends, RX timestamps.
// The control cycle runs this module's code: no panicking indexing, unwrap or expect.
#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used)]

use std::io;
use std::os::fd::{AsFd, BorrowedFd};
use std::time::{SystemTime, UNIX_EPOCH};

use nix::poll::{ppoll, PollFd, PollFlags};
use nix::sys::time::TimeSpec;
use socketcan::{
    CanAnyFrame, CanDataFrame, CanFdFrame, CanFdSocket, CanFilter, CanFrame as ScFrame, CanSocket,
    EmbeddedFrame, Frame as _, Socket, SocketOptions, StandardId,
};

use super::{
    bus_state_from_error, BusState, Received, Transport, TransportCounters, TransportError,
    TransportErrorKind, MAX_WAIT,
};
use crate::clock::{Clock, MonotonicClock, Nanos};
use crate::frame::CanFrame;

enum Sock {
    Classic(CanSocket),
    Fd(CanFdSocket),
}

/// A SocketCAN socket as a [`Transport`].
pub struct SocketCanTransport {
    sock: Sock,
    bus: usize,
    clock: MonotonicClock,
    state: BusState,
    counters: TransportCounters,
}

impl core::fmt::Debug for SocketCanTransport {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("SocketCanTransport")
            .field("bus", &self.bus)
            .field("state", &self.state)
            .finish_non_exhaustive()
    }
}

fn os(bus: usize, e: &io::Error) -> TransportError {
    let kind = match e.raw_os_error() {
        Some(105) | Some(11) => TransportErrorKind::TxQueueFull, // ENOBUFS, EAGAIN
        Some(n) => TransportErrorKind::Os(n),
        None => TransportErrorKind::Os(0),
    };
    TransportError { bus, kind }
}

impl SocketCanTransport {
    /// Opens `interface` (FD socket if `fd`), accepting only the COB-IDs in `accept` (empty =
    /// all) plus error frames. Not real-time safe (it allocates the filter list).
    pub fn open(
        interface: &str,
        fd: bool,
        accept: &[u16],
        bus: usize,
        clock: MonotonicClock,
    ) -> io::Result<SocketCanTransport> {
        let sock = if fd {
            Sock::Fd(CanFdSocket::open(interface)?)
        } else {
            Sock::Classic(CanSocket::open(interface)?)
        };
        let filters: Vec<CanFilter> = accept
            .iter()
            .map(|id| CanFilter::new(u32::from(*id), 0x7FF))
            .collect();
        macro_rules! setup {
            ($s:expr) => {{
                if !filters.is_empty() {
                    $s.set_filters(&filters)?;
                }
                $s.set_error_filter_accept_all()?;
                $s.set_recv_timestamp(true)?;
                $s.set_nonblocking(true)?;
            }};
        }
        match &sock {
            Sock::Classic(s) => setup!(s),
            Sock::Fd(s) => setup!(s),
        }
        Ok(SocketCanTransport {
            sock,
            bus,
            clock,
            state: BusState::ErrorActive,
            counters: TransportCounters::default(),
        })
    }

    /// Sets the socket's receive buffer to `bytes` (SO_RCVBUFFORCE where the process may,
    /// else SO_RCVBUF, which the kernel caps at `net.core.rmem_max`), so a reader that falls
    /// behind for a while loses no frame. Not real-time safe: call it at set-up.
    pub fn set_rx_buffer(&self, bytes: usize) -> io::Result<()> {
        const SOL_SOCKET: i32 = 1;
        const SO_RCVBUF: i32 = 8;
        const SO_RCVBUFFORCE: i32 = 33;
        let n = i32::try_from(bytes).unwrap_or(i32::MAX);
        let set = |name| match &self.sock {
            Sock::Classic(s) => s.set_socket_option_int(SOL_SOCKET, name, n),
            Sock::Fd(s) => s.set_socket_option_int(SOL_SOCKET, name, n),
        };
        set(SO_RCVBUFFORCE).or_else(|_| set(SO_RCVBUF))
    }

    fn fd(&self) -> BorrowedFd<'_> {
        match &self.sock {
            Sock::Classic(s) => s.as_fd(),
            Sock::Fd(s) => s.as_fd(),
        }
    }

    fn wait(&self, timeout_ns: u64) -> bool {
        let mut fds = [PollFd::new(self.fd(), PollFlags::POLLIN)];
        let ts = TimeSpec::from_duration(std::time::Duration::from_nanos(timeout_ns));
        matches!(ppoll(&mut fds, Some(ts), None), Ok(n) if n > 0)
    }

    fn read_one(&mut self) -> Result<Option<Received>, TransportError> {
        loop {
            let r = match &self.sock {
                Sock::Classic(s) => s
                    .read_frame_with_timestamp()
                    .map(|(f, t)| (CanAnyFrame::from(f), t)),
                Sock::Fd(s) => s.read_frame_with_timestamp(),
            };
            let (frame, ts) = match r {
                Ok(x) => x,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) => return Err(os(self.bus, &e)),
            };
            let kernel_ns = ts
                .duration_since(UNIX_EPOCH)
                .ok()
                .map(|d| d.as_nanos() as u64);
            let at = arrival(self.clock.now(), wall_ns(), kernel_ns);
            let ours = match frame {
                CanAnyFrame::Normal(f) => to_ours(f.raw_id(), f.data(), false),
                CanAnyFrame::Fd(f) => to_ours(f.raw_id(), f.data(), true),
                CanAnyFrame::Remote(_) => None,
                CanAnyFrame::Error(e) => {
                    self.counters.error_frames += 1;
                    if let Some(s) = bus_state_from_error(e.error_bits(), e.data()) {
                        if s != self.state {
                            self.state = s;
                            self.counters.state_changes += 1;
                        }
                    }
                    None
                }
            };
            if let Some(frame) = ours {
                self.counters.rx += 1;
                return Ok(Some(Received {
                    frame,
                    at,
                    kernel_ns,
                }));
            }
        }
    }
}

/// Arrival time on the caller's clock: the kernel's RX timestamp (wall clock) moved onto the
/// monotonic clock by the wall-to-monotonic offset of this moment. A reader that was late (a
/// stalled thread, a long cycle) still sees when the frame arrived, so the heartbeat consumer
/// and the drives' timeouts judge arrival, not reading; frames read in one batch keep their
/// order. Without a timestamp, or after a wall-clock step (age negative or over 10 s), the
/// time of reading.
fn arrival(now: Nanos, wall_now: u64, kernel_ns: Option<u64>) -> Nanos {
    match kernel_ns {
        Some(k) if k <= wall_now && wall_now - k < 10_000_000_000 => {
            now.saturating_sub(wall_now - k)
        }
        _ => now,
    }
}

fn to_ours(raw_id: u32, data: &[u8], fd: bool) -> Option<CanFrame> {
    if raw_id > 0x7FF {
        return None;
    }
    let id = raw_id as u16;
    if fd {
        CanFrame::fd(id, data)
    } else {
        CanFrame::classic(id, data)
    }
}

impl Transport for SocketCanTransport {
    fn send(&mut self, frame: &CanFrame) -> Result<(), TransportError> {
        if self.state == BusState::BusOff {
            return Err(TransportError {
                bus: self.bus,
                kind: TransportErrorKind::BusOff,
            });
        }
        let fmt_err = TransportError {
            bus: self.bus,
            kind: TransportErrorKind::FrameFormat,
        };
        let id = StandardId::new(frame.cob_id()).ok_or(fmt_err)?;
        let r = match (&self.sock, frame.is_fd()) {
            (Sock::Classic(s), false) => {
                let f = CanDataFrame::new(id, frame.payload()).ok_or(fmt_err)?;
                s.write_frame(&ScFrame::Data(f))
            }
            (Sock::Fd(s), false) => {
                let f = CanDataFrame::new(id, frame.payload()).ok_or(fmt_err)?;
                s.write_frame(&f)
            }
            (Sock::Fd(s), true) => {
                let mut f = CanFdFrame::new(id, frame.payload()).ok_or(fmt_err)?;
                f.set_brs(frame.is_brs());
                s.write_frame(&f)
            }
            (Sock::Classic(_), true) => return Err(fmt_err),
        };
        match r {
            Ok(()) => {
                self.counters.tx += 1;
                Ok(())
            }
            Err(e) => {
                let e = os(self.bus, &e);
                if e.kind == TransportErrorKind::TxQueueFull {
                    self.counters.tx_queue_full += 1;
                }
                Err(e)
            }
        }
    }

    fn try_recv(&mut self) -> Result<Option<Received>, TransportError> {
        self.read_one()
    }

    fn recv(&mut self, deadline: Nanos) -> Result<Option<Received>, TransportError> {
        loop {
            if let Some(r) = self.read_one()? {
                return Ok(Some(r));
            }
            let now = self.clock.now();
            if now >= deadline {
                return Ok(None);
            }
            self.wait(deadline - now);
        }
    }

    fn wait_any<'a, I>(transports: I, deadline: Nanos) -> Result<bool, TransportError>
    where
        I: IntoIterator<Item = &'a Self>,
        Self: 'a,
    {
        let mut items: [Option<&SocketCanTransport>; MAX_WAIT] = [None; MAX_WAIT];
        let mut n = 0;
        // Zipping with `items` takes at most MAX_WAIT transports.
        for (item, t) in items.iter_mut().zip(transports) {
            *item = Some(t);
            n += 1;
        }
        let Some(first) = items[0] else {
            return Ok(false);
        };
        let now = first.clock.now();
        if now >= deadline {
            return Ok(false);
        }
        // Unused slots repeat the first socket with no events; only `..n` is polled.
        let mut fds: [PollFd<'_>; MAX_WAIT] = items.map(|item| match item {
            Some(t) => PollFd::new(t.fd(), PollFlags::POLLIN),
            None => PollFd::new(first.fd(), PollFlags::empty()),
        });
        // `n <= MAX_WAIT` (the zip above), so the fallback is never taken.
        let polled = fds.get_mut(..n).unwrap_or_default();
        let ts = TimeSpec::from_duration(std::time::Duration::from_nanos(deadline - now));
        match ppoll(polled, Some(ts), None) {
            Ok(k) => Ok(k > 0),
            // A signal ended the wait early: the caller looks at its sockets and the clock.
            Err(nix::errno::Errno::EINTR) => Ok(true),
            Err(e) => Err(TransportError {
                bus: first.bus,
                kind: TransportErrorKind::Os(e as i32),
            }),
        }
    }

    fn now(&self) -> Nanos {
        self.clock.now()
    }

    fn bus_state(&self) -> BusState {
        self.state
    }

    fn counters(&self) -> TransportCounters {
        self.counters
    }
}

/// Wall-clock now in ns since the Unix epoch, to compare with kernel RX timestamps.
pub fn wall_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::arrival;

    #[test]
    fn arrival_is_the_kernel_timestamp_on_the_monotonic_clock() {
        assert_eq!(arrival(5_000, 1_000_000, Some(999_000)), 4_000);
        assert_eq!(arrival(500, 1_000_000, Some(999_000)), 0);
    }

    #[test]
    fn arrival_falls_back_to_reading_time_after_a_wall_clock_step() {
        assert_eq!(arrival(5_000, 1_000_000, None), 5_000);
        assert_eq!(arrival(5_000, 1_000_000, Some(2_000_000)), 5_000);
        assert_eq!(arrival(5_000, 20_000_000_000, Some(1)), 5_000);
    }
}
