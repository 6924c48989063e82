//! The console tap: every k-th cycle the cycle copies a fixed-size [`Frame`] of what it knows
//! (state, pose reference / measured / error, per actuator feedback and command, timing,
//! node freshness, NMT states and heartbeat ages, drive states) into a fixed-capacity lock-free queue
//! ([`crate::queue`]) that the console's thread drains. `try_send` only: a full queue drops
//! the frame and counts it; the cycle never waits, never allocates, never locks.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use crate::queue;

/// Nodes in a frame: the drives S1…T3, then the sensor/I/O node.
pub const NODES: usize = 7;

/// `Frame::drive` of a drive that has not reported a state yet.
pub const NO_DRIVE_STATE: u8 = u8::MAX;

/// One console frame: plain data, `Copy`, fixed size (no heap).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Cycle number.
    pub cycle: u64,
    /// Loop time, s.
    pub t: f64,
    /// Lifecycle state code (`lifecycle::State as u8`).
    pub state: u8,
    /// Cause code in force (0 none; `safety::Cause::code`).
    pub cause: u16,
    /// Paused.
    pub paused: bool,
    /// Profile time, s.
    pub profile_t: f64,
    /// Profile duration, s.
    pub duration: f64,
    /// Set-point pose [x, y, z, roll, pitch, yaw], m and rad.
    pub reference: [f64; 6],
    /// Measured pose (forward kinematics of the measured lengths), m and rad.
    pub measured: [f64; 6],
    /// Measured actuator lengths S1…T3, m.
    pub len: [f64; 6],
    /// Reference lengths of the set-point, m.
    pub ref_len: [f64; 6],
    /// Commanded actuator force, N (force-mode laws; 0 otherwise).
    pub force: [f64; 6],
    /// Chamber A pressure, Pa.
    pub pa: [f64; 6],
    /// Chamber B pressure, Pa.
    pub pb: [f64; 6],
    /// Commanded spool opening, fraction of full.
    pub spool: [f64; 6],
    /// Commands the limiter clipped so far.
    pub clipped: u64,
    /// Last loop period, s.
    pub period: f64,
    /// Last wake-up jitter, s.
    pub jitter: f64,
    /// Worst jitter so far, s.
    pub jitter_max: f64,
    /// Overruns so far.
    pub overruns: u64,
    /// Cycles run.
    pub cycles: u64,
    /// Bit `i` set: node `i` (S1…T3, IO) sent fresh feedback this cycle.
    pub fresh: u8,
    /// Cycles since each node's last fresh feedback.
    pub stale: [u32; NODES],
    /// Each drive's CiA 408 device state code (`DriveState as u8`), [`NO_DRIVE_STATE`] before
    /// its first report.
    pub drive: [u8; 6],
    /// Last EMCY error code of each node (0 none seen).
    pub emcy: [u16; NODES],
    /// Each node's NMT state (`hardware::Nmt::code`; 0 unknown), from
    /// `Hardware::node_health` on this frame's cycle.
    pub nmt: [u8; NODES],
    /// Age of each node's last heartbeat at the end of this frame's cycle (bus time), ns;
    /// `None` before its first heartbeat (or on hardware without heartbeats).
    pub heartbeat_age_ns: [Option<u64>; NODES],
    /// The I/O node's output word (power-unit stages, dump valve: `IoOutputs` bits).
    pub outputs: u8,
    /// The I/O node's input word (E-stop chain, power-unit feedback: `IoInputs` bits).
    pub inputs: u8,
    /// Events dropped because the event queue was full.
    pub events_dropped: u64,
    /// The final report's tracking accumulators so far (`engine::TrackingStats`, running
    /// state only): cycles counted.
    pub track_n: u64,
    /// Σ e² of the platform pose error per coordinate.
    pub track_sum_sq_pose: [f64; 6],
    /// Peak |e| of the platform pose error per coordinate.
    pub track_peak_pose: [f64; 6],
    /// Σ r² of the set-point about home per coordinate.
    pub track_sum_sq_ref: [f64; 6],
    /// Σ e² of the actuator length error per actuator.
    pub track_sum_sq_len: [f64; 6],
    /// Peak |e| of the actuator length error per actuator, m.
    pub track_peak_len: [f64; 6],
}

impl Default for Frame {
    fn default() -> Self {
        Frame {
            cycle: 0,
            t: 0.0,
            state: 0,
            cause: 0,
            paused: false,
            profile_t: 0.0,
            duration: 0.0,
            reference: [0.0; 6],
            measured: [0.0; 6],
            len: [0.0; 6],
            ref_len: [0.0; 6],
            force: [0.0; 6],
            pa: [0.0; 6],
            pb: [0.0; 6],
            spool: [0.0; 6],
            clipped: 0,
            period: 0.0,
            jitter: 0.0,
            jitter_max: 0.0,
            overruns: 0,
            cycles: 0,
            fresh: 0,
            stale: [0; NODES],
            drive: [NO_DRIVE_STATE; 6],
            emcy: [0; NODES],
            nmt: [0; NODES],
            heartbeat_age_ns: [None; NODES],
            outputs: 0,
            inputs: 0,
            events_dropped: 0,
            track_n: 0,
            track_sum_sq_pose: [0.0; 6],
            track_peak_pose: [0.0; 6],
            track_sum_sq_ref: [0.0; 6],
            track_sum_sq_len: [0.0; 6],
            track_peak_len: [0.0; 6],
        }
    }
}

/// Counters shared between the tap and its reader.
#[derive(Debug, Default)]
pub struct TapStats {
    /// Frames queued.
    pub sent: AtomicU64,
    /// Frames dropped because the queue was full.
    pub dropped: AtomicU64,
}

/// The cycle's end of the console tap.
#[derive(Debug)]
pub struct TapTx {
    tx: queue::Tx<Frame>,
    every: u32,
    countdown: u32,
    stats: Arc<TapStats>,
}

/// The console's end of the tap.
#[derive(Debug)]
pub struct TapRx {
    /// The frames.
    pub rx: queue::Rx<Frame>,
    /// Sent and dropped counts.
    pub stats: Arc<TapStats>,
}

/// Frames queued at most between two reads of the console's thread (it polls every few ms).
pub const CAPACITY: usize = 64;

/// A tap sending one frame every `every` cycles (at least 1). Not real-time safe (it
/// allocates the ring).
pub fn tap(every: u32) -> (TapTx, TapRx) {
    let (tx, rx) = queue::bounded(CAPACITY);
    let stats = Arc::new(TapStats::default());
    (
        TapTx {
            tx,
            every: every.max(1),
            countdown: 0,
            stats: stats.clone(),
        },
        TapRx { rx, stats },
    )
}

/// The decimation that gives at least `update_hz` frames per second at `rate_hz` cycles
/// per second: `floor(rate / update)`, at least 1.
pub fn decimation(rate_hz: f64, update_hz: f64) -> u32 {
    if !(rate_hz > 0.0 && update_hz > 0.0) {
        return 1;
    }
    ((rate_hz / update_hz).floor() as u32).max(1)
}

impl TapTx {
    /// True when this cycle's frame is due (counts down; call once per cycle). Real-time
    /// safe.
    pub fn due(&mut self) -> bool {
        if self.countdown == 0 {
            self.countdown = self.every - 1;
            true
        } else {
            self.countdown -= 1;
            false
        }
    }

    /// Queues `f`, or drops it and counts it. Real-time safe: no allocation, no lock, no
    /// wait.
    pub fn push(&mut self, f: &Frame) {
        if self.tx.try_send(*f).is_ok() {
            self.stats.sent.fetch_add(1, Ordering::Relaxed);
        } else {
            self.stats.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// The vibration test's latest figures for the console (FRF and coherence, running PSD
/// against its bands, levels, sine amplitude, replication errors), as the JSON the page reads
/// (crates/console/SCHEMA.md, `vib`). The test controller's thread publishes with
/// [`VibBoard::try_publish`], which never blocks it: a board being read is skipped this time.
#[derive(Debug, Default)]
pub struct VibBoard {
    slot: std::sync::Mutex<Option<Arc<serde_json::Value>>>,
    version: AtomicU64,
}

impl VibBoard {
    /// A shared, empty board.
    pub fn shared() -> Arc<VibBoard> {
        Arc::new(VibBoard::default())
    }

    /// Replaces the snapshot unless a reader holds the board now (then `false`: the
    /// publisher tries again with its next figures). Never blocks.
    pub fn try_publish(&self, v: serde_json::Value) -> bool {
        match self.slot.try_lock() {
            Ok(mut g) => {
                *g = Some(Arc::new(v));
                self.version.fetch_add(1, Ordering::Release);
                true
            }
            Err(_) => false,
        }
    }

    /// How many snapshots were published so far.
    pub fn version(&self) -> u64 {
        self.version.load(Ordering::Acquire)
    }

    /// The latest snapshot, if any (the reader's side; holds the lock for a clone of an
    /// `Arc`).
    pub fn latest(&self) -> Option<Arc<serde_json::Value>> {
        self.slot.lock().ok().and_then(|g| g.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tap_sends_every_kth_frame_and_counts_what_a_full_queue_drops() {
        let (mut tx, mut rx) = tap(3);
        let mut due = 0;
        for i in 0..(3 * (CAPACITY as u64 + 5)) {
            if tx.due() {
                due += 1;
                tx.push(&Frame {
                    cycle: i,
                    ..Frame::default()
                });
            }
        }
        assert_eq!(due, CAPACITY as u64 + 5);
        assert_eq!(rx.stats.sent.load(Ordering::Relaxed), CAPACITY as u64);
        assert_eq!(rx.stats.dropped.load(Ordering::Relaxed), 5);
        assert_eq!(rx.rx.try_recv().map(|f| f.cycle), Some(0));
        assert_eq!(rx.rx.try_recv().map(|f| f.cycle), Some(3));
        assert_eq!(decimation(1000.0, 50.0), 20);
        assert_eq!(decimation(1000.0, 30.0), 33);
        assert!(1000.0 / f64::from(decimation(1000.0, 30.0)) >= 30.0);
        assert_eq!(decimation(10.0, 50.0), 1);
        assert_eq!(decimation(f64::NAN, 50.0), 1);
    }
}
