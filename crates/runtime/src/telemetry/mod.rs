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

/// Counters shared by the loop side and the writer.
#[derive(Debug, Default)]
struct TelemetryStats {
    /// Records written to the file.
    written: AtomicU64,
    /// Records dropped because the queue was full.
    dropped: AtomicU64,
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

/// The writer thread and its files.
#[derive(Debug)]
pub struct TelemetryWriter {
    handle: Option<JoinHandle<std::io::Result<()>>>,
    stop: Arc<AtomicBool>,
    stats: Arc<TelemetryStats>,
    /// The `.json` sidecar.
    json: PathBuf,
    meta: serde_json::Value,
}

/// Result of closing the telemetry.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TelemetrySummary {
    /// Records written.
    pub written: u64,
    /// Records dropped.
    pub dropped: u64,
}

/// Opens `<dir>/<stem>.npy` and `.json` and starts the writer thread. Not real-time safe.
/// `meta` is the run's metadata (version, hashes…); the field table is added here.
pub fn open(
    dir: &Path,
    stem: &str,
    capacity: usize,
    mut meta: serde_json::Value,
) -> std::io::Result<(TelemetryTx, TelemetryWriter)> {
    std::fs::create_dir_all(dir)?;
    let npy = dir.join(format!("{stem}.npy"));
    let json = dir.join(format!("{stem}.json"));
    let mut f = File::create(&npy)?;
    f.write_all(&npy_header(0))?;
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
    }
    std::fs::write(
        &json,
        serde_json::to_string_pretty(&meta).unwrap_or_default(),
    )?;
    let (tx, rx) = crate::queue::bounded::<Record>(capacity);
    let stats = Arc::new(TelemetryStats::default());
    let stop = Arc::new(AtomicBool::new(false));
    let (s2, st2) = (stats.clone(), stop.clone());
    let handle = std::thread::Builder::new()
        .name("telemetry".into())
        .spawn(move || write_loop(f, rx, s2, st2))?;
    Ok((
        TelemetryTx {
            tx,
            stats: stats.clone(),
        },
        TelemetryWriter {
            handle: Some(handle),
            stop,
            stats,
            json,
            meta,
        },
    ))
}

fn write_loop(
    f: File,
    mut rx: crate::queue::Rx<Record>,
    stats: Arc<TelemetryStats>,
    stop: Arc<AtomicBool>,
) -> std::io::Result<()> {
    let mut w = BufWriter::with_capacity(1 << 20, f);
    let mut buf = [0u8; RECORD_BYTES];
    loop {
        let mut got = 0;
        while let Some(r) = rx.try_recv() {
            r.write_le(&mut buf);
            w.write_all(&buf)?;
            stats.written.fetch_add(1, Ordering::Relaxed);
            got += 1;
        }
        if got == 0 && rx.is_abandoned() {
            return finish_file(w, &stats);
        }
        if got == 0 {
            if stop.load(Ordering::Acquire) {
                // Drain once more after the stop flag, then close.
                while let Some(r) = rx.try_recv() {
                    r.write_le(&mut buf);
                    w.write_all(&buf)?;
                    stats.written.fetch_add(1, Ordering::Relaxed);
                }
                return finish_file(w, &stats);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

fn finish_file(mut w: BufWriter<File>, stats: &TelemetryStats) -> std::io::Result<()> {
    w.flush()?;
    let mut f = w.into_inner().map_err(|e| e.into_error())?;
    f.seek(SeekFrom::Start(0))?;
    f.write_all(&npy_header(stats.written.load(Ordering::Relaxed)))?;
    f.sync_all()
}

impl TelemetryWriter {
    /// Stops the writer after the queue is drained, patches the record count into the
    /// `.npy` header and rewrites the sidecar with `extra` merged in. Not real-time safe.
    pub fn finish(mut self, extra: serde_json::Value) -> std::io::Result<TelemetrySummary> {
        self.stop.store(true, Ordering::Release);
        if let Some(h) = self.handle.take() {
            match h.join() {
                Ok(r) => r?,
                Err(_) => return Err(std::io::Error::other("telemetry writer panicked")),
            }
        }
        let s = TelemetrySummary {
            written: self.stats.written.load(Ordering::Relaxed),
            dropped: self.stats.dropped.load(Ordering::Relaxed),
        };
        if let (Some(m), Some(e)) = (self.meta.as_object_mut(), extra.as_object()) {
            for (k, v) in e {
                m.insert(k.clone(), v.clone());
            }
            m.insert("records".into(), serde_json::json!(s.written));
            m.insert("dropped".into(), serde_json::json!(s.dropped));
        }
        std::fs::write(
            &self.json,
            serde_json::to_string_pretty(&self.meta).unwrap_or_default(),
        )?;
        Ok(s)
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
        let s = w.finish(serde_json::json!({})).unwrap();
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
        let s = w
            .finish(serde_json::json!({"final_state": "finalized"}))
            .unwrap();
        assert_eq!(
            s,
            TelemetrySummary {
                written: 1000,
                dropped: 0
            }
        );
        let bytes = std::fs::read(dir.join("t.npy")).unwrap();
        let h = npy_header(1000);
        assert_eq!(&bytes[..h.len()], &h[..]);
        assert_eq!(bytes.len(), h.len() + 1000 * RECORD_BYTES);
        let meta = std::fs::read_to_string(dir.join("t.json")).unwrap();
        assert!(meta.contains("\"records\": 1000"));
        let _ = std::fs::remove_dir_all(dir);
    }
}
