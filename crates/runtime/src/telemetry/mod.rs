//! Telemetry: one fixed-size record per cycle, handed from the loop to a writer thread through
//! a fixed-capacity queue, written as a NumPy `.npy` file (a structured array that
//! `numpy.load` and `pandas.DataFrame(numpy.load(...))` read directly) with a `.json` sidecar
//! carrying the software version, file hashes, units and code tables. docs/runtime.md
//! documents the columns; `python/shaketable/telemetry.py` reads both files.
//!
//! The loop side ([`TelemetryTx::push`]) is real-time safe: a lock-free ring
//! ([`crate::queue`]) that the writer thread polls; a full queue drops the record and counts
//! it. A lock-step simulation asks for room between cycles ([`TelemetryTx::room`]) instead,
//! so a faster-than-real-time run loses nothing and the cycle still never waits.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// One cycle's record. Every field is 8 bytes (`<f8` or `<u8`), in [`FIELDS`] order.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Record {
    /// Cycle number from 0.
    pub(crate) cycle: u64,
    /// Loop time of the wake-up, s from the start of the loop.
    pub(crate) t: f64,
    /// Lifecycle state code (runtime::lifecycle::State).
    pub(crate) state: u64,
    /// Cause code of the stop/fault in force (0 none).
    pub(crate) cause: u64,
    /// Bit 0 paused, bit 1 previous cycle overran, bit 2 a command was clipped.
    pub(crate) flags: u64,
    /// Measured period since the previous wake-up, s.
    pub(crate) period: f64,
    /// Wake-up lateness after the absolute deadline, s.
    pub(crate) jitter: f64,
    /// Wake-up to commands sent, s.
    pub(crate) compute: f64,
    /// Profile time, s.
    pub(crate) profile_t: f64,
    /// Set-point pose x, y, z, roll, pitch, yaw (m, rad).
    pub(crate) sp_pose: [f64; 6],
    /// Set-point pose rates.
    pub(crate) sp_rates: [f64; 6],
    /// Reference actuator lengths (IK of the set-point), m.
    pub(crate) ref_len: [f64; 6],
    /// Measured (calibrated) actuator lengths, m.
    pub(crate) len: [f64; 6],
    /// Chamber A pressures, Pa.
    pub(crate) pa: [f64; 6],
    /// Chamber B pressures, Pa.
    pub(crate) pb: [f64; 6],
    /// Bit i: node i (S1…T3, 6 = sensor/I/O) sent fresh feedback this cycle.
    pub(crate) fresh: u64,
    /// Platform sensor pose in the platform frame (calibrated).
    pub(crate) pf_pose: [f64; 6],
    /// Platform sensor acceleration, m/s².
    pub(crate) pf_acc: [f64; 3],
    /// FK of the measured lengths.
    pub(crate) fk_pose: [f64; 6],
    /// Spool commands sent, fraction.
    pub(crate) spool: [f64; 6],
    /// Position commands sent, m.
    pub(crate) pos_cmd: [f64; 6],
    /// Force commands sent, N.
    pub(crate) force_cmd: [f64; 6],
    /// Digital inputs of the sensor/I/O node.
    pub(crate) inputs: u64,
    /// Digital outputs sent to the sensor/I/O node.
    pub(crate) outputs: u64,
    /// Slowest feedback arrival after SYNC over the buses, s.
    pub(crate) rtt_max: f64,
}

/// Column kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// `<f8`.
    F64,
    /// `<u8`.
    U64,
}

/// Columns: name, kind, element count, unit.
const FIELDS: [(&str, Kind, usize, &str); 25] = [
    ("cycle", Kind::U64, 1, ""),
    ("t", Kind::F64, 1, "s"),
    ("state", Kind::U64, 1, "code"),
    ("cause", Kind::U64, 1, "code"),
    ("flags", Kind::U64, 1, "bits"),
    ("period", Kind::F64, 1, "s"),
    ("jitter", Kind::F64, 1, "s"),
    ("compute", Kind::F64, 1, "s"),
    ("profile_t", Kind::F64, 1, "s"),
    ("sp_pose", Kind::F64, 6, "m,rad"),
    ("sp_rates", Kind::F64, 6, "m/s,rad/s"),
    ("ref_len", Kind::F64, 6, "m"),
    ("len", Kind::F64, 6, "m"),
    ("pa", Kind::F64, 6, "Pa"),
    ("pb", Kind::F64, 6, "Pa"),
    ("fresh", Kind::U64, 1, "bits"),
    ("pf_pose", Kind::F64, 6, "m,rad"),
    ("pf_acc", Kind::F64, 3, "m/s2"),
    ("fk_pose", Kind::F64, 6, "m,rad"),
    ("spool", Kind::F64, 6, "fraction"),
    ("pos_cmd", Kind::F64, 6, "m"),
    ("force_cmd", Kind::F64, 6, "N"),
    ("inputs", Kind::U64, 1, "bits"),
    ("outputs", Kind::U64, 1, "bits"),
    ("rtt_max", Kind::F64, 1, "s"),
];

/// Bytes per record.
const RECORD_BYTES: usize = 8 * 82;

impl Record {
    /// Little-endian bytes in [`FIELDS`] order. Allocation-free.
    fn write_le(&self, out: &mut [u8; RECORD_BYTES]) {
        let mut w = Words { out, at: 0 };
        w.u(self.cycle);
        w.f(self.t);
        w.u(self.state);
        w.u(self.cause);
        w.u(self.flags);
        w.f(self.period);
        w.f(self.jitter);
        w.f(self.compute);
        w.f(self.profile_t);
        w.fs(&self.sp_pose);
        w.fs(&self.sp_rates);
        w.fs(&self.ref_len);
        w.fs(&self.len);
        w.fs(&self.pa);
        w.fs(&self.pb);
        w.u(self.fresh);
        w.fs(&self.pf_pose);
        w.fs(&self.pf_acc);
        w.fs(&self.fk_pose);
        w.fs(&self.spool);
        w.fs(&self.pos_cmd);
        w.fs(&self.force_cmd);
        w.u(self.inputs);
        w.u(self.outputs);
        w.f(self.rtt_max);
    }
}

struct Words<'a> {
    out: &'a mut [u8; RECORD_BYTES],
    at: usize,
}

impl Words<'_> {
    fn u(&mut self, v: u64) {
        if let Some(s) = self.out.get_mut(self.at..self.at + 8) {
            s.copy_from_slice(&v.to_le_bytes());
        }
        self.at += 8;
    }
    fn f(&mut self, v: f64) {
        self.u(v.to_bits());
    }
    fn fs(&mut self, v: &[f64]) {
        for x in v {
            self.f(*x);
        }
    }
}

/// The NumPy dtype of a record, as the `.npy` header writes it.
fn dtype_descr() -> String {
    let mut s = String::from("[");
    for (name, kind, n, _) in FIELDS {
        let t = match kind {
            Kind::F64 => "<f8",
            Kind::U64 => "<u8",
        };
        if n == 1 {
            s.push_str(&format!("('{name}', '{t}'), "));
        } else {
            s.push_str(&format!("('{name}', '{t}', ({n},)), "));
        }
    }
    s.push(']');
    s
}

const SHAPE_WIDTH: usize = 20;

fn npy_header(records: u64) -> Vec<u8> {
    let dict = format!(
        "{{'descr': {}, 'fortran_order': False, 'shape': ({:>width$},), }}",
        dtype_descr(),
        records,
        width = SHAPE_WIDTH
    );
    let mut h = Vec::new();
    h.extend_from_slice(b"\x93NUMPY\x01\x00");
    let unpadded = 10 + dict.len() + 1;
    let pad = (64 - unpadded % 64) % 64;
    let hlen = dict.len() + pad + 1;
    h.extend_from_slice(&(hlen as u16).to_le_bytes());
    h.extend_from_slice(dict.as_bytes());
    h.extend(std::iter::repeat_n(b' ', pad));
    h.push(b'\n');
    h
}

/// How often the writer hands what it has to the OS and rewrites the header's record count:
/// a process killed at any moment leaves a file whose header names every record written up to
/// this long before (the data written after it stays on disk beyond the count).
const COMMIT_PERIOD: Duration = Duration::from_millis(250);

/// How often the writer rewrites the `.json` sidecar while recording (`"complete": false`,
/// the records so far).
const SIDECAR_PERIOD: Duration = Duration::from_secs(1);

/// Counters shared by the loop side and the writer.
#[derive(Debug, Default)]
struct TelemetryStats {
    /// Records in the file as its header counts them (committed).
    written: AtomicU64,
    /// Records dropped because the queue was full.
    dropped: AtomicU64,
    /// Records taken from the queue but not in the file: a write failed (a full disk) and
    /// the recording stopped; the writer keeps draining the queue so the loop never waits.
    lost: AtomicU64,
}

/// The loop's end of the queue. `push` is real-time safe.
#[derive(Debug)]
pub struct TelemetryTx {
    tx: crate::queue::Tx<Record>,
    stats: Arc<TelemetryStats>,
}

impl TelemetryTx {
    /// Hands a record to the writer; a full queue drops it and counts it. Real-time safe:
    /// no allocation, no lock, no wait.
    pub(crate) fn push(&mut self, r: &Record) {
        if self.tx.try_send(*r).is_err() {
            self.stats.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Free slots in the queue now.
    pub(crate) fn room(&self) -> usize {
        self.tx.room()
    }

    /// Records dropped so far.
    #[cfg(test)]
    fn dropped(&self) -> u64 {
        self.stats.dropped.load(Ordering::Relaxed)
    }
}

/// What the record stream is written to: a file, or in the tests a writer that fails as a
/// full disk does.
pub(crate) trait Medium: Write + Seek + Send + 'static {
    /// Makes the bytes durable at the end of the run (`fsync` for a file).
    fn sync(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Medium for File {
    fn sync(&mut self) -> std::io::Result<()> {
        self.sync_all()
    }
}

/// The `.npy` stream: records appended through a buffer, the header's count rewritten in
/// place at each commit (its shape field is padded to a fixed width, so the header never
/// changes length).
struct Stream<M: Medium> {
    w: BufWriter<M>,
}

impl<M: Medium> Stream<M> {
    fn append(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.w.write_all(bytes)
    }

    /// Hands the buffered records to the OS, then rewrites the header for `records`.
    fn commit(&mut self, records: u64) -> std::io::Result<()> {
        self.w.flush()?;
        let m = self.w.get_mut();
        m.seek(SeekFrom::Start(0))?;
        m.write_all(&npy_header(records))?;
        m.seek(SeekFrom::End(0))?;
        Ok(())
    }

    /// After a failed write: the records wholly in the file (its length says how far the
    /// buffer got, in order), at most `appended`, written into the header (an overwrite in
    /// place, which needs no new space). Returns the count the header now holds: that, or
    /// `committed` if the header cannot be rewritten either.
    fn salvage(&mut self, appended: u64, committed: u64) -> u64 {
        let m = self.w.get_mut();
        let header = npy_header(0).len() as u64;
        let Ok(len) = m.seek(SeekFrom::End(0)) else {
            return committed;
        };
        let whole = (len.saturating_sub(header) / RECORD_BYTES as u64).min(appended);
        let ok = m
            .seek(SeekFrom::Start(0))
            .and_then(|_| m.write_all(&npy_header(whole)))
            .is_ok();
        // Back to the end for whatever the buffer still flushes when it is dropped (it lies
        // past the count, where no reader looks).
        let _ = m.seek(SeekFrom::End(0));
        if ok {
            whole
        } else {
            committed
        }
    }
}

/// Why the recording stopped before the run did.
#[derive(Debug, Clone)]
pub struct WriteFailure {
    /// Records in the file (its header's count) when it failed.
    pub at_record: u64,
    /// The OS error (`ENOSPC` for a full disk).
    pub error: Arc<std::io::Error>,
}

impl core::fmt::Display for WriteFailure {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "writing failed after {} records: {}; recording stopped, the run went on",
            self.at_record, self.error
        )
    }
}

/// The sidecar, rewritten whole through a temporary file and a rename, so a reader (or a
/// kill) never meets half of one.
#[derive(Debug)]
struct Sidecar {
    path: PathBuf,
    meta: serde_json::Value,
}

impl Sidecar {
    fn set(&mut self, key: &str, v: serde_json::Value) {
        if let Some(m) = self.meta.as_object_mut() {
            m.insert(key.into(), v);
        }
    }

    fn write(&self) -> std::io::Result<()> {
        let mut tmp = self.path.clone().into_os_string();
        tmp.push(".tmp");
        let text = serde_json::to_string_pretty(&self.meta).map_err(std::io::Error::other)?;
        std::fs::write(&tmp, text)?;
        std::fs::rename(&tmp, &self.path)
    }
}

/// What the writer thread gives back when it ends.
#[derive(Debug)]
struct WriterEnd {
    sidecar: Sidecar,
    failure: Option<WriteFailure>,
}

/// The writer thread and its files.
#[derive(Debug)]
pub struct TelemetryWriter {
    handle: Option<JoinHandle<WriterEnd>>,
    stop: Arc<AtomicBool>,
    stats: Arc<TelemetryStats>,
    npy: PathBuf,
    /// Held until the files are finished: a second instance on the same stem is refused.
    _lock: crate::lock::InstanceLock,
}

/// Result of closing the telemetry.
#[derive(Debug, Clone)]
pub struct TelemetrySummary {
    /// Records in the file.
    pub written: u64,
    /// Records dropped because the queue was full.
    pub dropped: u64,
    /// Records lost after the recording stopped on a write failure.
    pub lost: u64,
    /// Why the recording stopped early, if it did.
    pub failure: Option<WriteFailure>,
    /// The final sidecar could not be written (a full disk): the report still says it all.
    pub sidecar_error: Option<Arc<std::io::Error>>,
}

impl TelemetrySummary {
    /// True when every record the writer was handed is in the file and the sidecar is
    /// final. Records the loop dropped on a full queue (counted, and said in the report) do
    /// not count against it: that is the loop keeping its period, not the recording failing.
    pub fn recorded(&self) -> bool {
        self.lost == 0 && self.failure.is_none() && self.sidecar_error.is_none()
    }
}

/// Opens `<dir>/<stem>.npy` and `.json` and starts the writer thread. Not real-time safe.
/// `meta` is the run's metadata (version, hashes…); the field table is added here. A second
/// instance on the same `<dir>/<stem>` is refused ([`crate::Error::InUse`], through the lock
/// file `<stem>.lock`) before either file is touched.
pub fn open(
    dir: &Path,
    stem: &str,
    capacity: usize,
    meta: serde_json::Value,
) -> Result<(TelemetryTx, TelemetryWriter), crate::Error> {
    std::fs::create_dir_all(dir).map_err(|e| crate::Error::io(dir, e))?;
    let npy = dir.join(format!("{stem}.npy"));
    let lock = crate::lock::InstanceLock::acquire(&dir.join(format!("{stem}.lock")), &npy)?;
    let mut f = File::create(&npy).map_err(|e| crate::Error::io(&npy, e))?;
    // A disk already full refuses the run here, before anything moves.
    f.write_all(&npy_header(0))
        .map_err(|e| crate::Error::io(&npy, e))?;
    let json = dir.join(format!("{stem}.json"));
    let sidecar = sidecar(json, meta);
    sidecar
        .write()
        .map_err(|e| crate::Error::io(&sidecar.path, e))?;
    let (tx, rx) = crate::queue::bounded::<Record>(capacity);
    let stats = Arc::new(TelemetryStats::default());
    let stop = Arc::new(AtomicBool::new(false));
    let (s2, st2) = (stats.clone(), stop.clone());
    let stream = Stream {
        w: BufWriter::with_capacity(1 << 20, f),
    };
    let path2 = npy.clone();
    let handle = std::thread::Builder::new()
        .name("telemetry".into())
        .spawn(move || write_loop(stream, sidecar, &path2, rx, &s2, &st2))
        .map_err(|e| crate::Error::thread("telemetry", e))?;
    Ok((
        TelemetryTx {
            tx,
            stats: stats.clone(),
        },
        TelemetryWriter {
            handle: Some(handle),
            stop,
            stats,
            npy,
            _lock: lock,
        },
    ))
}

/// The sidecar at `path`: `meta` with the format, the field table and `"complete": false`.
fn sidecar(path: PathBuf, mut meta: serde_json::Value) -> Sidecar {
    if let Some(m) = meta.as_object_mut() {
        m.insert(
            "format".into(),
            serde_json::json!(
                "shaketable telemetry 1: NumPy .npy structured array, one record per cycle"
            ),
        );
        m.insert(
            "fields".into(),
            serde_json::Value::Array(
                FIELDS
                    .iter()
                    .map(|(n, k, c, u)| {
                        serde_json::json!({"name": n, "dtype": if *k == Kind::F64 {"<f8"} else {"<u8"}, "count": c, "unit": u})
                    })
                    .collect(),
            ),
        );
        // `complete` turns true only when the run's end has been written: a file left by a
        // killed process says it was not finished.
        m.insert("complete".into(), serde_json::json!(false));
        m.insert("records".into(), serde_json::json!(0));
    }
    Sidecar { path, meta }
}

/// The writer thread: drains the queue into the stream, commits the header's count every
/// [`COMMIT_PERIOD`] and the sidecar every [`SIDECAR_PERIOD`], and on a write failure stops
/// writing (logged at once) but keeps draining, so the loop never meets a full queue
/// because of it.
fn write_loop<M: Medium>(
    mut stream: Stream<M>,
    mut sidecar: Sidecar,
    npy: &Path,
    mut rx: crate::queue::Rx<Record>,
    stats: &TelemetryStats,
    stop: &AtomicBool,
) -> WriterEnd {
    let mut buf = [0u8; RECORD_BYTES];
    // Records appended to the stream (committed or not) and committed (in the header).
    let (mut appended, mut committed) = (0u64, 0u64);
    let mut failure: Option<WriteFailure> = None;
    let mut last_commit = std::time::Instant::now();
    let mut last_sidecar = last_commit;
    let mut sidecar_warned = false;
    let fail = |e: std::io::Error, committed: u64| {
        let f = WriteFailure {
            at_record: committed,
            error: Arc::new(e),
        };
        tracing::error!("telemetry {}: {f}", npy.display());
        f
    };
    loop {
        // The stop flag is read before draining: what was queued before it is written.
        let stopping = stop.load(Ordering::Acquire) || rx.is_abandoned();
        let mut got = 0u64;
        while let Some(r) = rx.try_recv() {
            got += 1;
            if failure.is_some() {
                stats.lost.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            r.write_le(&mut buf);
            match stream.append(&buf) {
                Ok(()) => appended += 1,
                Err(e) => {
                    committed = stream.salvage(appended, committed);
                    stats.written.store(committed, Ordering::Relaxed);
                    // This record and what the buffer held past the end of the file.
                    stats
                        .lost
                        .fetch_add(appended - committed + 1, Ordering::Relaxed);
                    failure = Some(fail(e, committed));
                }
            }
        }
        let now = std::time::Instant::now();
        if failure.is_none() && (stopping || now - last_commit >= COMMIT_PERIOD) {
            last_commit = now;
            match stream.commit(appended) {
                Ok(()) => {
                    committed = appended;
                    stats.written.store(committed, Ordering::Relaxed);
                }
                Err(e) => {
                    committed = stream.salvage(appended, committed);
                    stats.written.store(committed, Ordering::Relaxed);
                    stats
                        .lost
                        .fetch_add(appended - committed, Ordering::Relaxed);
                    failure = Some(fail(e, committed));
                }
            }
        }
        if stopping {
            if failure.is_none() {
                if let Err(e) = stream.w.get_mut().sync() {
                    failure = Some(fail(e, committed));
                }
            }
            return WriterEnd { sidecar, failure };
        }
        if now - last_sidecar >= SIDECAR_PERIOD {
            last_sidecar = now;
            sidecar.set("records", serde_json::json!(committed));
            if let Some(f) = &failure {
                sidecar.set("recording_error", serde_json::json!(f.to_string()));
            }
            if let Err(e) = sidecar.write() {
                if !sidecar_warned {
                    tracing::warn!("telemetry {}: {e}", sidecar.path.display());
                    sidecar_warned = true;
                }
            }
        }
        if got == 0 {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

impl TelemetryWriter {
    /// Stops the writer after the queue is drained (the header then counts every record in
    /// the file) and rewrites the sidecar with `extra` merged in and `"complete": true`.
    /// Never fails: what could not be written is in the summary, for the report. Not
    /// real-time safe.
    pub fn finish(mut self, extra: serde_json::Value) -> TelemetrySummary {
        self.stop.store(true, Ordering::Release);
        let end = self.handle.take().map(|h| h.join());
        let mut s = TelemetrySummary {
            written: self.stats.written.load(Ordering::Relaxed),
            dropped: self.stats.dropped.load(Ordering::Relaxed),
            lost: self.stats.lost.load(Ordering::Relaxed),
            failure: None,
            sidecar_error: None,
        };
        let Some(Ok(end)) = end else {
            s.failure = Some(WriteFailure {
                at_record: s.written,
                error: Arc::new(std::io::Error::other(
                    "the telemetry writer thread panicked",
                )),
            });
            return s;
        };
        let mut sidecar = end.sidecar;
        s.failure = end.failure;
        if let Some(e) = extra.as_object() {
            for (k, v) in e {
                sidecar.set(k, v.clone());
            }
        }
        sidecar.set("records", serde_json::json!(s.written));
        sidecar.set("dropped", serde_json::json!(s.dropped));
        sidecar.set("lost", serde_json::json!(s.lost));
        sidecar.set(
            "recording_error",
            serde_json::json!(s.failure.as_ref().map(|f| f.to_string())),
        );
        sidecar.set("complete", serde_json::json!(true));
        if let Err(e) = sidecar.write() {
            tracing::error!("telemetry {}: {e}", sidecar.path.display());
            s.sidecar_error = Some(Arc::new(e));
        }
        s
    }

    /// The `.npy` file.
    pub fn npy(&self) -> &Path {
        &self.npy
    }
}

/// SHA-256 of a file's bytes, hex (for the metadata and reports).
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::{Digest, Sha256};
    let d = Sha256::digest(bytes);
    d.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_table_matches_the_record_size() {
        let words: usize = FIELDS.iter().map(|(_, _, n, _)| n).sum();
        assert_eq!(words * 8, RECORD_BYTES);
        let r = Record {
            rtt_max: 1.5,
            ..Record::default()
        };
        let mut b = [0u8; RECORD_BYTES];
        r.write_le(&mut b);
        assert_eq!(&b[RECORD_BYTES - 8..], &1.5f64.to_le_bytes());
    }

    #[test]
    fn header_is_64_byte_aligned_and_names_the_count() {
        for n in [0u64, 7, 123_456_789] {
            let h = npy_header(n);
            assert_eq!(h.len() % 64, 0);
            let text = String::from_utf8_lossy(&h);
            assert!(text.contains(&format!("{n},)")));
        }
    }

    #[test]
    fn a_full_queue_drops_and_counts_without_waiting() {
        let dir = std::env::temp_dir().join(format!("st-tel-full-{}", std::process::id()));
        let (mut tx, w) = open(&dir, "t", 4, serde_json::json!({})).unwrap();
        // The writer may take some records meanwhile: at least 100 - 4 - what it took drop.
        for i in 0..100 {
            tx.push(&Record {
                cycle: i,
                ..Record::default()
            });
        }
        let dropped = tx.dropped();
        drop(tx);
        let s = w.finish(serde_json::json!({}));
        assert_eq!(s.written + s.dropped, 100);
        assert_eq!(s.dropped, dropped);
        assert!(s.dropped > 0, "{s:?}");
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn writer_writes_every_record_and_patches_the_count() {
        let dir = std::env::temp_dir().join(format!("st-tel-{}", std::process::id()));
        let (mut tx, w) = open(&dir, "t", 64, serde_json::json!({"software": "test"})).unwrap();
        for i in 0..1000 {
            // As the lock-step loop does between cycles: wait for room, never inside push.
            while tx.room() == 0 {
                std::thread::yield_now();
            }
            tx.push(&Record {
                cycle: i,
                ..Record::default()
            });
        }
        drop(tx);
        let s = w.finish(serde_json::json!({"final_state": "finalized"}));
        assert_eq!((s.written, s.dropped, s.lost), (1000, 0, 0));
        assert!(s.recorded(), "{s:?}");
        let bytes = std::fs::read(dir.join("t.npy")).unwrap();
        let h = npy_header(1000);
        assert_eq!(&bytes[..h.len()], &h[..]);
        assert_eq!(bytes.len(), h.len() + 1000 * RECORD_BYTES);
        let meta = std::fs::read_to_string(dir.join("t.json")).unwrap();
        assert!(meta.contains("\"records\": 1000"));
        assert!(meta.contains("\"complete\": true"), "{meta}");
        let _ = std::fs::remove_dir_all(dir);
    }

    /// The header's record count in `bytes` (an `.npy` file as written here).
    fn header_count(bytes: &[u8]) -> u64 {
        let text = String::from_utf8_lossy(&bytes[..npy_header(0).len()]).into_owned();
        let at = text.find("'shape': (").unwrap() + "'shape': (".len();
        let end = text[at..].find(',').unwrap();
        text[at..at + end].trim().parse().unwrap()
    }

    #[test]
    fn the_header_and_the_sidecar_follow_the_records_while_the_run_goes_on() {
        let dir = std::env::temp_dir().join(format!("st-tel-live-{}", std::process::id()));
        let (mut tx, w) = open(&dir, "t", 64, serde_json::json!({})).unwrap();
        for i in 0..500 {
            while tx.room() == 0 {
                std::thread::yield_now();
            }
            tx.push(&Record {
                cycle: i,
                ..Record::default()
            });
        }
        // Within a commit and a sidecar period the files on disk say so, with the writer
        // still running (as a killed process would leave them).
        std::thread::sleep(COMMIT_PERIOD + SIDECAR_PERIOD + Duration::from_millis(300));
        let bytes = std::fs::read(dir.join("t.npy")).unwrap();
        assert_eq!(header_count(&bytes), 500);
        assert_eq!(bytes.len(), npy_header(0).len() + 500 * RECORD_BYTES);
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("t.json")).unwrap()).unwrap();
        assert_eq!(meta["complete"], serde_json::json!(false));
        assert_eq!(meta["records"], serde_json::json!(500));
        drop(tx);
        let s = w.finish(serde_json::json!({}));
        assert!(s.recorded(), "{s:?}");
        let _ = std::fs::remove_dir_all(dir);
    }

    /// A medium that holds `limit` bytes, then fails as a full disk does (`ENOSPC`), the
    /// bytes shared with the test.
    struct Full {
        bytes: Arc<std::sync::Mutex<Vec<u8>>>,
        at: usize,
        limit: usize,
    }

    impl Write for Full {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            let mut v = self.bytes.lock().unwrap();
            let room = self.limit.saturating_sub(self.at);
            if room == 0 && !b.is_empty() {
                return Err(std::io::Error::from_raw_os_error(28));
            }
            let n = b.len().min(room);
            let end = self.at + n;
            if v.len() < end {
                v.resize(end, 0);
            }
            v[self.at..end].copy_from_slice(&b[..n]);
            self.at = end;
            Ok(n)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Seek for Full {
        fn seek(&mut self, p: SeekFrom) -> std::io::Result<u64> {
            let len = self.bytes.lock().unwrap().len();
            self.at = match p {
                SeekFrom::Start(n) => n as usize,
                SeekFrom::End(d) => (len as i64 + d) as usize,
                SeekFrom::Current(d) => (self.at as i64 + d) as usize,
            };
            Ok(self.at as u64)
        }
    }

    impl Medium for Full {}

    #[test]
    fn a_full_disk_stops_the_recording_keeps_what_is_on_disk_readable_and_never_stalls_the_loop() {
        let bytes = Arc::new(std::sync::Mutex::new(Vec::new()));
        let header = npy_header(0).len();
        // Room for the header and 1234.5 records.
        let limit = header + 1234 * RECORD_BYTES + RECORD_BYTES / 2;
        let mut medium = Full {
            bytes: bytes.clone(),
            at: 0,
            limit,
        };
        medium.write_all(&npy_header(0)).unwrap();
        let stream = Stream {
            // A small buffer: the failure comes from an append, as well as from a commit.
            w: BufWriter::with_capacity(8 * RECORD_BYTES, medium),
        };
        let dir = std::env::temp_dir().join(format!("st-tel-fulldisk-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let side = sidecar(dir.join("t.json"), serde_json::json!({}));
        let (mut tx, rx) = crate::queue::bounded::<Record>(16);
        let stats = Arc::new(TelemetryStats::default());
        let stop = Arc::new(AtomicBool::new(false));
        let (s2, st2) = (stats.clone(), stop.clone());
        let h =
            std::thread::spawn(move || write_loop(stream, side, Path::new("t.npy"), rx, &s2, &st2));
        let n = 5000u64;
        let t0 = std::time::Instant::now();
        for i in 0..n {
            // The lock-step loop's wait for room: it must never wait long after the failure.
            while tx.room() == 0 {
                assert!(
                    t0.elapsed() < Duration::from_secs(20),
                    "the writer stopped draining"
                );
                std::thread::yield_now();
            }
            assert!(tx
                .try_send(Record {
                    cycle: i,
                    ..Record::default()
                })
                .is_ok());
        }
        drop(tx);
        stop.store(true, Ordering::Release);
        let end = h.join().unwrap();
        let f = end
            .failure
            .expect("the recording must report the full disk");
        assert_eq!(f.error.raw_os_error(), Some(28), "{f}");
        let written = stats.written.load(Ordering::Relaxed);
        let lost = stats.lost.load(Ordering::Relaxed);
        assert_eq!(f.at_record, written);
        assert_eq!(written + lost, n, "every record is written or counted lost");
        // Every record that fit is counted: the buffer's last partial record is not.
        assert_eq!(written, 1234);
        // The file up to the failure reads as a whole: its header counts only records that
        // are all there, in order.
        let b = bytes.lock().unwrap();
        assert_eq!(header_count(&b), written);
        assert!(b.len() >= header + written as usize * RECORD_BYTES);
        for i in 0..written as usize {
            let at = header + i * RECORD_BYTES;
            let cycle = u64::from_le_bytes(b[at..at + 8].try_into().unwrap());
            assert_eq!(cycle, i as u64);
        }
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn a_second_writer_on_the_same_stem_is_refused_naming_the_file_and_the_pid() {
        let dir = std::env::temp_dir().join(format!("st-tel-lock-{}", std::process::id()));
        let (tx, w) = open(&dir, "t", 8, serde_json::json!({})).unwrap();
        match open(&dir, "t", 8, serde_json::json!({})) {
            Err(crate::Error::InUse { path, pid, .. }) => {
                assert_eq!(path, dir.join("t.npy"));
                assert_eq!(pid, Some(std::process::id()));
            }
            other => panic!("expected InUse, got {other:?}"),
        }
        // Another stem in the same directory is another recording.
        let (tx2, w2) = open(&dir, "u", 8, serde_json::json!({})).unwrap();
        drop((tx, tx2));
        assert!(w.finish(serde_json::json!({})).recorded());
        assert!(w2.finish(serde_json::json!({})).recorded());
        let _ = std::fs::remove_dir_all(dir);
    }
}
