//! Fixed-capacity queues between the control cycle and the non-real-time threads (events,
//! operator requests, telemetry): single-producer single-consumer rings from `rtrb`, lock-free
//! and wait-free on both ends, allocated once at creation. The cycle's end never waits and
//! never locks: a full queue refuses the item (the caller counts it), an empty one returns
//! `None`. The other end polls (the event and telemetry threads sleep a few ms between polls).

/// The producing end.
pub struct Tx<T> {
    ring: rtrb::Producer<T>,
}

/// The consuming end.
pub struct Rx<T> {
    ring: rtrb::Consumer<T>,
}

/// A queue of `capacity` items (at least 1). Not real-time safe (it allocates the ring).
pub fn bounded<T>(capacity: usize) -> (Tx<T>, Rx<T>) {
    let (p, c) = rtrb::RingBuffer::new(capacity.max(1));
    (Tx { ring: p }, Rx { ring: c })
}

impl<T> Tx<T> {
    /// Queues `v`, or gives it back when the queue is full. Real-time safe: no allocation,
    /// no lock, no wait. (Public for the console's command path, which feeds the loop's
    /// request queue from outside this crate.)
    pub fn try_send(&mut self, v: T) -> Result<(), T> {
        self.ring.push(v).map_err(|rtrb::PushError::Full(v)| v)
    }

    /// Free slots now.
    pub(crate) fn room(&self) -> usize {
        self.ring.slots()
    }

    /// True once the consuming end has been dropped.
    pub fn is_abandoned(&self) -> bool {
        self.ring.is_abandoned()
    }
}

impl<T> Rx<T> {
    /// The oldest item, if any. Real-time safe: no allocation, no lock, no wait.
    pub fn try_recv(&mut self) -> Option<T> {
        self.ring.pop().ok()
    }

    /// True once the producing end has been dropped (what is still queued can be read).
    pub fn is_abandoned(&self) -> bool {
        self.ring.is_abandoned()
    }
}

impl<T> core::fmt::Debug for Tx<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "queue::Tx {{ room: {} }}", self.room())
    }
}

impl<T> core::fmt::Debug for Rx<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "queue::Rx {{ queued: {} }}", self.ring.slots())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_queue_refuses_and_an_empty_one_returns_none() {
        let (mut tx, mut rx) = bounded::<u32>(2);
        assert_eq!(rx.try_recv(), None);
        assert_eq!(tx.try_send(1), Ok(()));
        assert_eq!(tx.try_send(2), Ok(()));
        assert_eq!(tx.try_send(3), Err(3));
        assert_eq!(rx.try_recv(), Some(1));
        assert_eq!(tx.try_send(3), Ok(()));
        assert_eq!(
            (rx.try_recv(), rx.try_recv(), rx.try_recv()),
            (Some(2), Some(3), None)
        );
        drop(tx);
        assert!(rx.is_abandoned());
    }
}
