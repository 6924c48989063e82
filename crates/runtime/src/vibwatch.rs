//! The live test's figures for the console: a [`sequence::Observer`] on the test
//! controller's thread that builds the `vib` JSON (crates/console/SCHEMA.md) at most
//! [`PUBLISH_HZ`] times a second and offers it to the [`VibBoard`] with `try_publish` (a
//! board being read is skipped: the next figures try again). Not real-time safe (it
//! allocates), and never on the loop's thread: it runs between the test's analysis frames.

use std::sync::Arc;
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use shaketable_motion::profile::signal::G;
use shaketable_vibration::frf::Frf;
use shaketable_vibration::levels::{LevelView, Schedule};
use shaketable_vibration::random::RandomLiveView;
use shaketable_vibration::sequence::{Observer, RandomObserver, SineObserver, TwrObserver};
use shaketable_vibration::sine::SinePoint;
use shaketable_vibration::spec::{TestKind, TestSpec};
use shaketable_vibration::twr::TwrIteration;

use crate::tap::VibBoard;

/// Most snapshots a second (the page redraws its spectra no faster).
pub const PUBLISH_HZ: f64 = 4.0;

/// Most points of one curve sent to the page; longer spectra are averaged in bins.
pub const MAX_POINTS: usize = 512;

/// Sine history kept before it is thinned (every other point dropped).
const SINE_HISTORY: usize = 4 * MAX_POINTS;

/// Publishes a live test's figures on a [`VibBoard`].
pub struct VibWatch {
    board: Arc<VibBoard>,
    kind: &'static str,
    schedule: Schedule,
    min_interval: Duration,
    last: Option<Instant>,
    frf: Value,
    psd: Value,
    levels: Value,
    sine: Vec<(f64, [f64; 6], [f64; 6])>,
    sine_level_db: f64,
    replication: Vec<(usize, [f64; 6])>,
    /// Figures built since the last successful publish.
    dirty: bool,
}

impl VibWatch {
    /// A watcher of `spec` publishing on `board`.
    pub fn new(spec: &TestSpec, board: Arc<VibBoard>) -> Self {
        let (kind, schedule) = match &spec.kind {
            TestKind::Random(c) => ("random", c.schedule.clone()),
            TestKind::Sine(c) => ("sine", c.schedule.clone()),
            TestKind::Replication { .. } => (
                "replication",
                Schedule {
                    steps: Vec::new(),
                    ramp_s: 0.0,
                    abort_ramp_s: 0.0,
                },
            ),
        };
        Self {
            board,
            kind,
            schedule,
            min_interval: Duration::from_secs_f64(1.0 / PUBLISH_HZ),
            last: None,
            frf: Value::Null,
            psd: Value::Null,
            levels: Value::Null,
            sine: Vec::new(),
            sine_level_db: f64::NAN,
            replication: Vec::new(),
            dirty: false,
        }
    }

    /// True when a snapshot may go out now.
    fn due(&self) -> bool {
        self.last.is_none_or(|t| t.elapsed() >= self.min_interval)
    }

    /// The `vib` object from the latest figures.
    pub fn snapshot(&self) -> Value {
        let sine = if self.sine.is_empty() {
            Value::Null
        } else {
            let (f, amp, reference) = decimate_sine(&self.sine);
            json!({"f": f, "amp": amp, "reference": reference,
                   "level_db": self.sine_level_db, "units": units_amplitude()})
        };
        let replication = if self.replication.is_empty() {
            Value::Null
        } else {
            json!({
                "iteration": self.replication.iter().map(|r| r.0).collect::<Vec<_>>(),
                "error": self.replication.iter().map(|r| r.1.to_vec()).collect::<Vec<_>>(),
            })
        };
        json!({
            "kind": self.kind,
            "frf": self.frf,
            "psd": self.psd,
            "levels": self.levels,
            "sine": sine,
            "replication": replication,
        })
    }

    /// Offers the snapshot to the board (a busy board leaves it dirty for the next try).
    fn publish(&mut self) {
        self.dirty = true;
        if self.board.try_publish(self.snapshot()) {
            self.dirty = false;
            self.last = Some(Instant::now());
        }
    }

    /// After the test: publishes what a busy board refused, trying for at most 0.2 s.
    pub fn flush(&mut self) {
        for _ in 0..100 {
            if !self.dirty {
                return;
            }
            self.publish();
            if self.dirty {
                std::thread::sleep(Duration::from_millis(2));
            }
        }
    }

    fn levels_json(&self, v: &LevelView) -> Value {
        json!({
            "steps": self.schedule.steps.iter().map(|s| [s.db, s.duration]).collect::<Vec<_>>(),
            "current": v.step,
            "state": v.state,
            "time_in_step": v.time_in_step,
            "time_at_level": v.time_at_level,
            "gain_db": 20.0 * v.gain.log10(),
        })
    }
}

/// The unit of each DOF's PSD as the test file writes it: g²/Hz for x, y, z (the values are
/// converted from SI), (rad/s²)²/Hz for roll, pitch, yaw.
fn units_psd() -> [&'static str; 6] {
    [
        "g²/Hz",
        "g²/Hz",
        "g²/Hz",
        "(rad/s²)²/Hz",
        "(rad/s²)²/Hz",
        "(rad/s²)²/Hz",
    ]
}

fn units_amplitude() -> [&'static str; 6] {
    ["m/s²", "m/s²", "m/s²", "rad/s²", "rad/s²", "rad/s²"]
}

/// SI PSD of DOF `d` to the file's unit.
fn psd_unit(d: usize, v: f64) -> f64 {
    if d < 3 {
        v / (G * G)
    } else {
        v
    }
}

/// Bins of `n` points that give at most [`MAX_POINTS`]: `(start, end)` of each.
pub fn bins(n: usize) -> Vec<(usize, usize)> {
    let per = n.div_ceil(MAX_POINTS).max(1);
    (0..n.div_ceil(per))
        .map(|b| (b * per, ((b + 1) * per).min(n)))
        .collect()
}

/// The mean of `f(i)` over each bin of `n` points (a bin's mean power for a PSD, its mean
/// frequency for the axis).
pub fn binned(n: usize, f: impl Fn(usize) -> f64) -> Vec<f64> {
    bins(n)
        .into_iter()
        .map(|(a, b)| (a..b).map(&f).sum::<f64>() / (b - a) as f64)
        .collect()
}

fn decimate_sine(h: &[(f64, [f64; 6], [f64; 6])]) -> (Vec<f64>, Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let f = binned(h.len(), |i| h[i].0);
    let amp = (0..6).map(|d| binned(h.len(), |i| h[i].1[d])).collect();
    let r = (0..6).map(|d| binned(h.len(), |i| h[i].2[d])).collect();
    (f, amp, r)
}

impl Observer for VibWatch {
    fn identified(&mut self, frf: &Frf) {
        let lines: Vec<usize> = (0..frf.frequency.len())
            .filter(|&k| frf.frequency[k] >= frf.band.0 && frf.frequency[k] <= frf.band.1)
            .collect();
        let n = lines.len();
        let f = binned(n, |i| frf.frequency[lines[i]]);
        let mag: Vec<Vec<f64>> = (0..6)
            .map(|d| binned(n, |i| frf.h[lines[i]][(d, d)].norm()))
            .collect();
        let coh: Vec<Vec<f64>> = (0..6)
            .map(|d| binned(n, |i| frf.coherence[lines[i]][d]))
            .collect();
        self.frf = json!({"f": f, "mag": mag, "coh": coh, "averages": frf.averages,
                          "df": frf.fs / frf.frame as f64});
        self.publish();
    }
}

impl RandomObserver for VibWatch {
    fn random(&mut self, v: &RandomLiveView<'_>) {
        if !self.due() {
            return;
        }
        let n = v.lines();
        let rec = v.record();
        let tol = v.tolerance();
        let active = v.active();
        let curve = |d: usize, g: &dyn Fn(usize) -> [f64; 6]| -> Value {
            if active[d] {
                json!(binned(n, |i| psd_unit(d, g(i)[d])))
            } else {
                Value::Null
            }
        };
        let control: Vec<Value> = (0..6).map(|d| curve(d, &|i| v.control(i))).collect();
        let reference: Vec<Value> = (0..6).map(|d| curve(d, &|i| v.reference(i))).collect();
        let pairs: Vec<Value> = v
            .pairs()
            .enumerate()
            .map(|(q, (a, b))| {
                let at = |j: usize| binned(n, |i| v.pair(q, i).map_or(f64::NAN, |p| p[j]));
                json!({"a": a, "b": b, "coherence": at(0), "phase_deg": at(1),
                       "reference_coherence": at(2), "reference_phase_deg": at(3)})
            })
            .collect();
        let rms = |x: &[f64; 6], d: usize| {
            if d < 3 {
                x[d] / G
            } else {
                x[d]
            }
        };
        self.psd = json!({
            "f": binned(n, |i| v.frequency(i)),
            "df": v.df(),
            "control": control,
            "reference": reference,
            "units": units_psd(),
            "tol_db": [-tol.warning_db, tol.warning_db],
            "abort_db": [-tol.abort_db, tol.abort_db],
            "averages": v.averages(),
            "time": rec.time,
            "level_db": rec.level_db,
            "checked": rec.checked,
            "verified": rec.verified,
            "max_dev_db": rec.max_dev_db,
            "rms": (0..6).map(|d| rms(&rec.rms, d)).collect::<Vec<_>>(),
            "reference_rms": (0..6).map(|d| rms(&rec.reference_rms, d)).collect::<Vec<_>>(),
            "rms_units": ["g", "g", "g", "rad/s²", "rad/s²", "rad/s²"],
            "pairs": if pairs.is_empty() { Value::Null } else { Value::Array(pairs) },
        });
        self.levels = self.levels_json(&v.level());
        self.publish();
    }
}

impl SineObserver for VibWatch {
    fn sine(&mut self, p: &SinePoint, level: &LevelView) {
        if self.sine.len() >= SINE_HISTORY {
            let kept: Vec<_> = self.sine.iter().step_by(2).copied().collect();
            self.sine = kept;
        }
        self.sine.push((p.frequency, p.control, p.reference));
        self.sine_level_db = p.level_db;
        if !self.due() {
            return;
        }
        self.levels = self.levels_json(level);
        self.publish();
    }
}

impl TwrObserver for VibWatch {
    fn iteration(&mut self, it: &TwrIteration) {
        self.replication.push((it.index, it.rms_error));
        self.publish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shaketable_vibration::random::RandomControl;
    use shaketable_vibration::spectral::CMatrix6;
    use std::path::Path;

    /// A flat 4–40 Hz random on x and pitch, on a 1 kHz loop.
    const RANDOM: &str = r#"
schema_version = 1
name = "watch"
type = "random"
[identification]
frame = 512
band = [1.5, 80.0]
averages = 12
[levels]
steps = [[-6.0, 2.0], [0.0, 6.0]]
ramp_s = 0.5
abort_ramp_s = 1.0
[random]
frame = 512
band = [4.0, 40.0]
averaging_frames = 8
settle_frames = 2
[random.tolerance]
warning_db = 3.0
abort_db = 6.0
[[random.reference]]
dof = "x"
psd = [[4.0, 0.002], [40.0, 0.002]]
[[random.reference]]
dof = "pitch"
psd = [[4.0, 0.05], [40.0, 0.05]]
"#;

    #[test]
    fn a_random_test_on_an_identity_table_publishes_the_vib_shape_in_the_files_units() {
        let spec = shaketable_vibration::spec::parse(RANDOM, "watch.toml", Path::new("."), 1000.0)
            .unwrap_or_else(|e| panic!("{e}"));
        let TestKind::Random(cfg) = &spec.kind else {
            panic!("not random")
        };
        let frf = Frf::constant(1000.0, 512, (1.5, 80.0), CMatrix6::identity());
        let board = VibBoard::shared();
        let mut w = VibWatch::new(&spec, board.clone());
        // Every frame is due: the rate limit is the wall clock's, not this test's subject.
        w.min_interval = Duration::ZERO;
        w.identified(&frf);
        let v = board.latest().expect("the FRF is published at once");
        assert_eq!(v["kind"], "random");
        let f = v["frf"]["f"].as_array().unwrap();
        // 1.95 Hz lines inside 1.5–80 Hz: lines 1…40.
        assert_eq!(f.len(), 40);
        assert!((f[0].as_f64().unwrap() - 1000.0 / 512.0).abs() < 1e-12);
        assert_eq!(v["frf"]["mag"][0][0], 1.0);
        assert_eq!(v["frf"]["coh"][5][39], 1.0);
        assert!(v["psd"].is_null() && v["sine"].is_null() && v["replication"].is_null());

        let mut rc =
            RandomControl::new(cfg.clone(), &frf, 1000.0).unwrap_or_else(|e| panic!("{e}"));
        let mut frames = 0;
        let mut at_level = None;
        for _ in 0..7000 {
            let x = rc.next_drive();
            if let Some(rec) = rc.observe(&x, &[]) {
                frames += 1;
                w.random(&RandomLiveView::new(&rc, &rec));
                if rec.checked && rec.level_db == 0.0 && at_level.is_none() {
                    at_level = board.latest();
                }
            }
        }
        assert!(frames > 20, "{frames} frames");
        let v = at_level.expect("a checked frame at full level");
        let p = &v["psd"];
        let n = p["f"].as_array().unwrap().len();
        // 4–40 Hz at 1.95 Hz: lines 3…20 (5.9–39.1 Hz), well under MAX_POINTS.
        assert_eq!(n, 18);
        assert_eq!(p["tol_db"], json!([-3.0, 3.0]));
        assert_eq!(p["abort_db"], json!([-6.0, 6.0]));
        assert_eq!(p["units"][0], "g²/Hz");
        assert!(p["control"][1].is_null(), "y has no reference");
        assert_eq!(p["level_db"], 0.0);
        // The reference at full level in the file's units; the identity table's control
        // within the abort band of it on every line (the running average still holds the
        // first frames').
        for (d, r) in [(0usize, 0.002), (4, 0.05)] {
            let mut worst = 0.0f64;
            for i in 0..n {
                let rf = p["reference"][d][i].as_f64().unwrap();
                let c = p["control"][d][i].as_f64().unwrap();
                assert!((rf / r - 1.0).abs() < 1e-9, "dof {d} line {i}: {rf}");
                let db = 10.0 * (c / rf).log10();
                assert!(db.abs() < 6.0, "dof {d} line {i}: {db} dB");
                worst = worst.max(db.abs());
            }
            // The published curves are the ones the controller's tolerance check read.
            let theirs = p["max_dev_db"][d].as_f64().unwrap();
            assert!(
                (worst - theirs).abs() < 1e-9,
                "dof {d}: {worst} vs {theirs}"
            );
        }
        assert!(p["pairs"].is_null(), "no pairs in this file");
        let l = &v["levels"];
        assert_eq!(l["steps"], json!([[-6.0, 2.0], [0.0, 6.0]]));
        assert_eq!(l["current"], 1);
        assert_eq!(l["state"], "running");
        assert!(l["time_at_level"].as_f64().unwrap() > 0.5);
        assert!(v["frf"]["f"].is_array(), "the FRF stays in every snapshot");
    }

    /// A rig that returns its drive as the control response (an identity table).
    struct Mirror;

    impl shaketable_vibration::rig::Rig for Mirror {
        fn rate(&self) -> f64 {
            1000.0
        }
        fn channels(&self) -> usize {
            0
        }
        fn step(
            &mut self,
            drive: &[f64; 6],
        ) -> Result<shaketable_vibration::rig::Response, shaketable_vibration::rig::RigFault>
        {
            let mut r = shaketable_vibration::rig::Response::ZERO;
            r.control = *drive;
            Ok(r)
        }
    }

    const SINE: &str = r#"
schema_version = 1
name = "watch-sine"
type = "sine"
[identification]
frame = 512
band = [1.5, 80.0]
[levels]
steps = [[-6.0, 1.0], [0.0, 1.0]]
[sine]
f_start = 10.0
f_end = 20.0
octaves_per_minute = 6.0
[[sine.reference]]
dof = "x"
amplitude_g = 0.2
[[sine.reference]]
dof = "roll"
amplitude = 2.0
"#;

    #[test]
    fn a_sine_sweep_publishes_amplitude_against_frequency_so_far() {
        let spec = shaketable_vibration::spec::parse(SINE, "s.toml", Path::new("."), 1000.0)
            .unwrap_or_else(|e| panic!("{e}"));
        let TestKind::Sine(cfg) = &spec.kind else {
            panic!("not sine")
        };
        let frf = Frf::constant(1000.0, 512, (1.5, 80.0), CMatrix6::identity());
        let board = VibBoard::shared();
        let mut w = VibWatch::new(&spec, board.clone());
        w.min_interval = Duration::ZERO;
        let r = shaketable_vibration::sine::run_sine_observed(
            &mut Mirror,
            &frf,
            cfg,
            &mut |_, _, _| {},
            &mut w,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert!(r.abort.is_none(), "{:?}", r.abort);
        w.flush();
        let v = board.latest().expect("published");
        let s = &v["sine"];
        let f: Vec<f64> = s["f"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert!(f.len() <= MAX_POINTS && f.len() > 100, "{}", f.len());
        // The whole test so far: the dwell at 10 Hz, then the sweep up to 20 Hz.
        assert!((f[0] - 10.0).abs() < 1e-9, "{}", f[0]);
        assert!(f.last().unwrap() > &19.0, "{:?}", f.last());
        assert!(f.windows(2).all(|p| p[1] >= p[0] - 1e-9));
        // At full level on the identity table: x tracks 0.2 g, roll 2 rad/s², within the
        // file's default 1 dB warning band; y has no reference (0).
        // Mid-sweep (15 Hz), at full level.
        let mid = f
            .iter()
            .enumerate()
            .fold((0, f64::INFINITY), |(bi, bv), (i, x)| {
                if (x - 15.0).abs() < bv {
                    (i, (x - 15.0).abs())
                } else {
                    (bi, bv)
                }
            })
            .0;
        for (d, want) in [(0usize, 0.2 * G), (3, 2.0)] {
            let a = s["amp"][d][mid].as_f64().unwrap();
            let r = s["reference"][d][mid].as_f64().unwrap();
            assert!((r / want - 1.0).abs() < 1e-6, "dof {d}: reference {r}");
            assert!((20.0 * (a / r).log10()).abs() < 1.0, "dof {d}: {a} vs {r}");
        }
        assert_eq!(s["reference"][1][mid], 0.0);
        assert_eq!(s["units"][0], "m/s²");
        assert_eq!(v["levels"]["steps"][0], json!([-6.0, 1.0]));
        assert_eq!(v["kind"], "sine");
    }

    #[test]
    fn bins_cover_every_point_once_and_keep_at_most_max_points() {
        for n in [0, 1, 19, 511, 512, 513, 1025, 4097] {
            let b = bins(n);
            assert!(b.len() <= MAX_POINTS, "{n}: {}", b.len());
            let covered: usize = b.iter().map(|(a, e)| e - a).sum();
            assert_eq!(covered, n);
            assert!(b.windows(2).all(|w| w[0].1 == w[1].0));
        }
        // 1025 points in bins of 3: the last bin holds the last two.
        assert_eq!(bins(1025).len(), 342);
        assert_eq!(bins(1025).last(), Some(&(1023, 1025)));
        // Means: 0..6 in bins of 2 (n = 6 ≤ 512: bins of 1, the points themselves).
        assert_eq!(binned(6, |i| i as f64), vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        let m = binned(1024, |i| i as f64);
        assert_eq!(m.len(), 512);
        assert_eq!(m[0], 0.5);
        assert_eq!(m[511], 1022.5);
    }
}
