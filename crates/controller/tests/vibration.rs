//! Vibration-test control verified in simulation on the reference table with the rated 1 t
//! payload (the motion-control issue's plant): random equalisation within ±3 dB, sine sweep
//! amplitude within ±10 %, time-waveform replication below 10 % RMS error in 6 iterations,
//! response limiting, and the abort paths. Short durations; `shaketable report test` runs
//! the full figures.
#![allow(
    clippy::unwrap_used,
    clippy::indexing_slicing,
    clippy::expect_used,
    clippy::needless_range_loop
)]

use shaketable_motion::profile::signal::{PsdTable, G};
use shaketable_sim::rig::{SimRig, SimRigConfig};
use shaketable_vibration::frf::{identify, Frf, IdentConfig};
use shaketable_vibration::levels::{LevelStep, Schedule};
use shaketable_vibration::random::{run_random, RandomConfig};
use shaketable_vibration::{Tolerance, DOF_NAMES};

fn rig() -> SimRig {
    SimRig::new(&SimRigConfig::reference().unwrap()).unwrap()
}

fn frf(rig: &mut SimRig, frame: usize) -> Frf {
    let t = 0.002 * G * G / 16.0;
    let r = 0.05 / 16.0;
    identify(
        rig,
        &IdentConfig {
            frame,
            band: (1.5, 80.0),
            level: [t, t, t, r, r, r],
            averages: 40,
            seed: 11,
        },
    )
    .unwrap()
}

fn flat(level: f64, band: (f64, f64)) -> Option<PsdTable> {
    Some(PsdTable {
        points: vec![(band.0, level), (band.1, level)],
    })
}

#[test]
fn random_equalises_to_within_3_db_on_all_six_dofs() {
    let mut r = rig();
    let h = frf(&mut r, 1024);
    println!("coherence worst {:?}", h.worst_coherence());
    let cfg = random_cfg(1024, 60.0);
    let res = run_random(&mut r, &h, &cfg, &mut |_, _, _| {}).unwrap();
    for f in res.frames.iter().step_by(8) {
        println!(
            "{:6.2} {:6.1} dB max dev {:?} warn {:?}",
            f.time,
            f.level_db,
            f.max_dev_db.map(|v| (v * 10.0).round() / 10.0),
            f.warnings
        );
    }
    let dev = res.max_deviation_db();
    println!(
        "abort {:?}; verification frames {}; max dev {:?}; stats {:?}",
        res.abort, res.verification_frames, dev, r.stats
    );
    assert!(res.abort.is_none(), "{:?}", res.abort);
    assert!(res.verification_frames >= 60);
    for d in 0..6 {
        assert!(dev[d] <= 3.0, "{}: {:.2} dB", DOF_NAMES[d], dev[d]);
    }
}

#[test]
fn sine_sweep_holds_amplitude_within_10_percent_from_2_to_50_hz() {
    use shaketable_vibration::sine::run_sine;
    let mut r = rig();
    let h = frf(&mut r, 1024);
    let cfg = sine_cfg(2.0, 50.0, 2.0);
    let res = run_sine(&mut r, &h, &cfg, &mut |_, _, _| {}).unwrap();
    for f in res.fits.iter().step_by(20) {
        println!(
            "{:6.2} Hz full {} ratio {:?}",
            f.frequency,
            f.full_level,
            core::array::from_fn::<f64, 6, _>(|d| (f.amplitude[d] / f.reference[d] * 1000.0)
                .round()
                / 1000.0)
        );
    }
    let e = res.max_amplitude_error();
    let n = res.fits.iter().filter(|f| f.full_level).count();
    println!(
        "abort {:?}; fits {n}; max error {e:?}; stats {:?}",
        res.abort, r.stats
    );
    assert!(res.abort.is_none(), "{:?}", res.abort);
    assert!(n > 100);
    for d in 0..6 {
        assert!(e[d] <= 0.10, "{}: {:.3}", DOF_NAMES[d], e[d]);
    }
}

#[test]
fn replication_reaches_10_percent_within_6_iterations() {
    use shaketable_vibration::spec::load_record;
    use shaketable_vibration::twr::{run_twr, TwrConfig};
    let mut r = rig();
    let h = frf(&mut r, 1024);
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs/profiles/records/synthetic-6dof.csv");
    let rec = load_record(&path, true, 1000.0).unwrap();
    let cfg = TwrConfig {
        band: (1.5, 30.0),
        // Corrected up to the FRF's edge: the table's own motion above the band is
        // iterated away too, which the full-band bound below counts.
        correction: (1.5, 80.0),
        taper_hz: 0.5,
        alpha: 0.8,
        iterations: 6,
        target: 0.10,
        pre_s: 1.0,
        post_s: 2.0,
        limits: None,
    };
    // Each pass on a rig at rest with its own sensor noise: noise that repeated from pass to
    // pass would be iterated away, which no real table allows.
    let mut pass = 0u64;
    let res = run_twr(
        &mut || {
            pass += 1;
            let mut c = SimRigConfig::reference().unwrap();
            c.sensors.seed = c.sensors.seed.wrapping_add(pass);
            SimRig::new(&c)
        },
        &h,
        &rec,
        &cfg,
    )
    .unwrap();
    for it in &res.iterations {
        println!(
            "iteration {}: error {:?} worst {:.3} stats {:?}",
            it.index,
            it.rms_error.map(|v| (v * 1000.0).round() / 1000.0),
            it.worst(),
            it.stats
        );
    }
    assert!(
        res.converged_at.is_some_and(|k| k < 6),
        "{:?}",
        res.iterations.last()
    );
    // Over the full measured band (0.1 Hz to Nyquist/2 = 250 Hz), not only the replication
    // band: the table's own motion outside 1.5–30 Hz counts against it. Bound from the
    // measured figures (docs/vibration.md) with a margin; the out-of-band residual is part of
    // the full-band error and named on its own.
    let last = res.iterations.last().unwrap();
    assert_eq!(res.full_band, (0.1, 250.0));
    println!(
        "full band {:?}\nout of band {:?}\npeak ratio {:?}\nSRS ratio {:?}",
        last.full_error.map(|v| (v * 1000.0).round() / 1000.0),
        last.out_of_band.map(|v| (v * 1000.0).round() / 1000.0),
        last.peak_ratio.map(|v| (v * 1000.0).round() / 1000.0),
        res.srs_ratio_range()
    );
    for d in 0..6 {
        assert!(
            last.full_error[d] < FULL_BAND_BOUND,
            "{}: full band {:.3}",
            DOF_NAMES[d],
            last.full_error[d]
        );
        // In band plus out of band make the full band (orthogonal spectra, the tapers' overlap
        // aside): within 2 % of the reference RMS.
        let sum = (last.rms_error[d].powi(2) + last.out_of_band[d].powi(2)).sqrt();
        assert!(
            (sum - last.full_error[d]).abs() < 0.02,
            "{}: {sum} vs {}",
            DOF_NAMES[d],
            last.full_error[d]
        );
        let (lo, hi) = res.srs_ratio_range()[d];
        assert!(
            lo > 0.7 && hi < 1.4,
            "{}: SRS ratio {lo}..{hi}",
            DOF_NAMES[d]
        );
    }
}

/// Largest full-band (0.1–250 Hz) replication error of any DOF on the rated payload, the
/// drive corrected over 1.5–80 Hz (measured 16 %, docs/vibration.md; 23.9 % corrected over
/// the replication band only).
const FULL_BAND_BOUND: f64 = 0.20;

fn random_cfg(frame: usize, full_s: f64) -> RandomConfig {
    let band = (3.0, 40.0);
    let t = 0.002 * G * G;
    RandomConfig {
        frame,
        band,
        reference: [
            flat(t, band),
            flat(t, band),
            flat(t, band),
            flat(0.05, band),
            flat(0.05, band),
            flat(0.05, band),
        ],
        tolerance: Tolerance::default(),
        averaging_frames: 8,
        gain: 0.5,
        smoothing: 2,
        settle_frames: 10,
        limits: vec![],
        schedule: Schedule {
            steps: vec![
                LevelStep {
                    db: -12.0,
                    duration: 4.0,
                },
                LevelStep {
                    db: -6.0,
                    duration: 4.0,
                },
                LevelStep {
                    db: -3.0,
                    duration: 4.0,
                },
                LevelStep {
                    db: 0.0,
                    duration: full_s,
                },
            ],
            ramp_s: 0.5,
            abort_ramp_s: 1.0,
        },
        seed: 5,
        matrix: Default::default(),
        shaping: Default::default(),
    }
}

fn sine_cfg(f_start: f64, f_end: f64, opm: f64) -> shaketable_vibration::sine::SineConfig {
    let amp = |a: f64| {
        Some(PsdTable {
            points: vec![(1.0, a), (100.0, a)],
        })
    };
    shaketable_vibration::sine::SineConfig {
        f_start,
        f_end,
        octaves_per_minute: opm,
        amplitude: [
            amp(0.2 * G),
            amp(0.2 * G),
            amp(0.2 * G),
            amp(2.0),
            amp(2.0),
            amp(2.0),
        ],
        phase_deg: [0.0, 30.0, 60.0, 90.0, 120.0, 150.0],
        warning_db: 1.0,
        abort_db: 3.0,
        abort_after_s: 0.5,
        tracking_bandwidth: 0.1,
        compression: 0.3,
        update_s: 0.01,
        converge_db: 0.5,
        converge_time_constants: 5.0,
        converge_timeout_s: 20.0,
        limits: vec![],
        schedule: Schedule {
            steps: vec![
                LevelStep {
                    db: -6.0,
                    duration: 2.0,
                },
                LevelStep {
                    db: 0.0,
                    duration: 0.0,
                },
            ],
            ramp_s: 0.5,
            abort_ramp_s: 1.0,
        },
    }
}

/// After a test the table must come to rest at home under the motion controller.
fn settles_at_home(r: &mut SimRig) {
    use shaketable_vibration::rig::Rig;
    for _ in 0..2000 {
        r.step(&[0.0; 6]).unwrap();
    }
    let o = r.offset();
    for d in 0..6 {
        assert!(
            o[d].abs() < 2e-3,
            "{} offset {:.4} after the stop",
            DOF_NAMES[d],
            o[d]
        );
    }
    assert_eq!(r.stats.beyond_limits, 0, "commands beyond a limit");
}

#[test]
fn valve_gain_loss_mid_sweep_breaks_the_sine_abort_limit_and_stops_within_the_ramp() {
    use shaketable_vibration::sine::run_sine;
    let mut r = rig();
    let h = frf(&mut r, 1024);
    // A tight test (±1.5 dB abort for 0.1 s; the nominal sweep holds ±0.2 dB): the valves
    // losing 30 % of their gain at 25 Hz dips the amplitude ~2.8 dB before the loop recovers.
    let mut cfg = sine_cfg(20.0, 50.0, 2.0);
    cfg.abort_db = 1.5;
    cfg.abort_after_s = 0.1;
    cfg.schedule.abort_ramp_s = 0.5;
    // The abort limits now guard the start too: level ramps of 2 s keep the tracked ratio's
    // lag behind a ramp (the table's group delay against the filtered gain) inside ±1.5 dB.
    cfg.schedule.ramp_s = 2.0;
    // Dwell 2 s, ramp 0.5 s, converge ≈ 1.6 s at 20 Hz, then 2 oct/min to 25 Hz.
    let change = 2.0 + 0.5 + 1.7 + 60.0 * (25.0f64 / 20.0).log2() / 2.0;
    let res = run_sine(&mut r, &h, &cfg, &mut |t, rig: &mut SimRig, _| {
        if (t - change).abs() < 0.5e-3 {
            rig.scale_valve_gain(0.7);
        }
    })
    .unwrap();
    let (ta, why) = res
        .abort
        .clone()
        .expect("the valve loss must abort the test");
    println!(
        "abort at {ta:.3} s (change at {change:.3} s): {why}; ramp {:?}",
        res.ramp_down_s
    );
    assert!(
        ta > change && ta < change + 1.0,
        "abort at {ta}, change at {change}"
    );
    assert!(res.ramp_down_s.unwrap() <= 0.5 + 2e-3);
    settles_at_home(&mut r);
}

#[test]
fn payload_shift_breaks_the_random_abort_limit_and_stops_within_the_ramp() {
    use shaketable_motion::control::PayloadConfig;
    let mut r = rig();
    let h = frf(&mut r, 1024);
    // The 1 t payload's centre of mass slides 0.3 m sideways and rises 0.5 m at 30 s; with
    // a ±1.5 dB RMS abort limit (the nominal run stays within ±0.7 dB) roll breaks it.
    let mut cfg = random_cfg(1024, 30.0);
    cfg.tolerance = Tolerance {
        warning_db: 1.5,
        abort_db: 3.0,
        abort_lines_fraction: 0.05,
        rms_abort_db: 1.5,
    };
    cfg.schedule.abort_ramp_s = 0.5;
    let change = 30.0;
    let res = run_random(&mut r, &h, &cfg, &mut |t, rig: &mut SimRig, _| {
        if (t - change).abs() < 0.5e-3 {
            rig.set_payload(&PayloadConfig {
                mass: 1000.0,
                com: [0.3, 0.3, 0.9],
                size: [0.8, 0.8, 0.8],
            })
            .unwrap();
        }
    })
    .unwrap();
    let (ta, why) = res
        .abort
        .clone()
        .expect("the payload shift must abort the test");
    println!("abort at {ta:.3} s: {why}; ramp {:?}", res.ramp_down_s);
    assert!(ta > change && ta < change + 8.0, "abort at {ta}");
    assert!(res.ramp_down_s.unwrap() <= 0.5 + 2e-3);
    settles_at_home(&mut r);
}

#[test]
fn response_limit_notches_the_reference_at_the_specimen_resonance() {
    use shaketable_vibration::random::RandomLimit;
    use shaketable_vibration::rig::Specimen;
    let mut rc = SimRigConfig::reference().unwrap();
    rc.specimens = vec![Specimen {
        dof: 0,
        frequency: 18.0,
        damping: 0.05,
    }];
    let mut r = SimRig::new(&rc).unwrap();
    let h = frf(&mut r, 1024);
    let t = 0.002 * G * G;
    let limit = 3.0 * t;
    let mut cfg = random_cfg(1024, 40.0);
    cfg.limits = vec![RandomLimit {
        channel: 0,
        name: "specimen x".into(),
        dof: 0,
        limit: PsdTable {
            points: vec![(1.0, limit), (100.0, limit)],
        },
    }];
    let res = run_random(&mut r, &h, &cfg, &mut |_, _, _| {}).unwrap();
    assert!(res.abort.is_none(), "{:?}", res.abort);
    let mut deepest = (0.0, 1.0);
    for (i, f) in res.frequency.iter().enumerate() {
        let n = res.notch[i][0];
        if n < deepest.1 {
            deepest = (*f, n);
        }
        let c = res.channels[0][i];
        // The specimen stays under its limit (+1.5 dB for the estimate's scatter) …
        assert!(
            c <= limit * 1.41,
            "{f:.2} Hz: specimen {c:.3} vs limit {limit:.3}"
        );
        // … the notch is local to the resonance …
        if (*f - 18.0).abs() > 8.0 {
            assert!(n > 0.7, "{f:.2} Hz notched to {n:.3}");
        }
    }
    println!(
        "deepest notch {:.1} dB at {:.2} Hz; max deviation {:?}",
        10.0 * deepest.1.log10(),
        deepest.0,
        res.max_deviation_db()
    );
    assert!(
        (deepest.0 - 18.0).abs() < 2.0 && deepest.1 < 0.2,
        "{deepest:?}"
    );
    // … and the control follows the notched reference.
    for (d, v) in res.max_deviation_db().iter().enumerate() {
        assert!(*v <= 3.0, "{}: {v:.2} dB", DOF_NAMES[d]);
    }
}

#[test]
fn report_test_writes_plots_and_csv_for_each_kind() {
    use shaketable_controller::report::test::run_spec;
    use shaketable_vibration::spec::parse;
    let out = std::env::temp_dir().join(format!("shaketable-report-test-{}", std::process::id()));
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/tests");
    let short = "[identification]\nframe = 512\naverages = 16\n[levels]\nsteps = [[-6.0, 2.0], [0.0, 12.0]]\n";
    let random = format!("schema_version = 1\nname = \"r\"\ntype = \"random\"\n{short}[random]\nframe = 512\nband = [3.0, 40.0]\n[[random.reference]]\ndof = \"z\"\npsd = [[3.0, 0.001], [40.0, 0.001]]\n");
    let sine = format!("schema_version = 1\nname = \"s\"\ntype = \"sine\"\n{short}[sine]\nf_start = 10.0\nf_end = 20.0\noctaves_per_minute = 6.0\n[[sine.reference]]\ndof = \"x\"\namplitude_g = 0.1\n");
    let twr = "schema_version = 1\nname = \"w\"\ntype = \"replication\"\n[identification]\nframe = 512\naverages = 16\n[replication]\nfile = \"../profiles/records/synthetic-6dof.csv\"\nband = [2.0, 30.0]\niterations = 2\n";
    for (text, files) in [
        (
            random.as_str(),
            vec![
                "frf.csv",
                "frf.png",
                "random-psd.csv",
                "random-psd.png",
                "random-frames.csv",
            ],
        ),
        (
            sine.as_str(),
            vec![
                "frf.csv",
                "frf.png",
                "sine.csv",
                "sine-fits.csv",
                "sine-amplitude.png",
                "sine-quality.png",
            ],
        ),
        (
            twr,
            vec![
                "frf.csv",
                "frf.png",
                "replication-error.csv",
                "replication-error.png",
                "replication-time.csv",
                "replication-time.png",
            ],
        ),
    ] {
        let spec = parse(text, "t.toml", &dir, 1000.0).unwrap();
        let md = run_spec(&spec, &out, None).unwrap();
        assert!(md.contains(&format!("#### {}", spec.name)), "{md}");
        for f in files {
            let p = out.join(&spec.name).join(f);
            let bytes = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            if f.ends_with(".png") {
                let dec = png::Decoder::new(std::io::Cursor::new(bytes))
                    .read_info()
                    .unwrap();
                assert!(dec.info().width >= 400 && dec.info().height >= 300, "{f}");
            } else {
                let text = String::from_utf8(bytes).unwrap();
                let rows: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
                let cols = rows[0].split(',').count();
                assert!(rows.len() >= 3, "{f}: {} rows", rows.len());
                assert!(
                    rows.iter().all(|r| r.split(',').count() == cols),
                    "{f}: ragged"
                );
            }
        }
    }
    // The FRF stored with a test seeds the next run instead of a new pre-test.
    let stored = std::fs::read_to_string(out.join("s").join("frf.csv")).unwrap();
    let frf = shaketable_vibration::frf::Frf::from_csv(&stored, "frf.csv").unwrap();
    let spec = parse(&sine, "t.toml", &dir, 1000.0).unwrap();
    let md = run_spec(&spec, &out, Some(&frf)).unwrap();
    assert!(md.contains("Stored FRF"), "{md}");
    // The sine summary states f_start and f_end, the start and the distortion.
    for want in [
        "Sine 10 → 20 Hz",
        "first second at level",
        "THD",
        "started on convergence",
    ] {
        assert!(md.contains(want), "{want}: {md}");
    }
    let fits = std::fs::read_to_string(out.join("s").join("sine-fits.csv")).unwrap();
    assert!(
        fits.starts_with("# independent least-squares fits"),
        "{fits}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// A rig that is nothing but a pure delay of `lag` samples (the live pipeline's shape), which
/// it reports as its latency when `known`.
struct PureDelay {
    lag: usize,
    known: bool,
    sent: std::collections::VecDeque<[f64; 6]>,
    /// Gain of each DOF (1: the pure delay; changed after identification, the FRF is wrong).
    gain: [f64; 6],
}

impl PureDelay {
    fn new(lag: usize, known: bool) -> Self {
        Self {
            lag,
            known,
            sent: std::collections::VecDeque::new(),
            gain: [1.0; 6],
        }
    }
}

impl shaketable_vibration::rig::Rig for PureDelay {
    fn rate(&self) -> f64 {
        1000.0
    }
    fn channels(&self) -> usize {
        0
    }
    fn step(
        &mut self,
        drive: &[f64; 6],
    ) -> Result<shaketable_vibration::rig::Response, shaketable_vibration::rig::RigFault> {
        self.sent.push_back(*drive);
        let mut r = shaketable_vibration::rig::Response::ZERO;
        if self.sent.len() > self.lag {
            let x = self.sent.pop_front().unwrap();
            r.control = core::array::from_fn(|d| x[d] * self.gain[d]);
        }
        Ok(r)
    }
    fn latency(&self) -> usize {
        if self.known {
            self.lag
        } else {
            0
        }
    }
}

fn delay_ident() -> IdentConfig {
    let t = 0.002 * G * G / 16.0;
    let r = 0.05 / 16.0;
    IdentConfig {
        frame: 2048,
        band: (1.0, 80.0),
        level: [t, t, t, r, r, r],
        averages: 24,
        seed: 5,
    }
}

#[test]
fn identification_puts_a_known_latency_back_into_the_frf_without_leakage() {
    use shaketable_vibration::spectral::C;
    let lag = 32;
    let h = identify(&mut PureDelay::new(lag, true), &delay_ident()).unwrap();
    let mut worst = 0.0f64;
    for (f, m) in h.frequency.iter().zip(&h.h) {
        if *f < 1.0 || *f > 80.0 {
            continue;
        }
        let want = C::from_polar(1.0, -2.0 * std::f64::consts::PI * f * lag as f64 / 1000.0);
        for i in 0..6 {
            for j in 0..6 {
                let w = if i == j { want } else { C::new(0.0, 0.0) };
                worst = worst.max((m[(i, j)] - w).norm());
            }
        }
    }
    assert!(worst < 1e-9, "|H − e^(−jωL)·I| up to {worst:.2e}");
    assert!(h.worst_coherence().iter().all(|c| *c > 1.0 - 1e-9));
    // Unaligned, the same delay leaks out of every analysis frame: the estimate is off by
    // about L/N and the coherence drops.
    let raw = identify(&mut PureDelay::new(lag, false), &delay_ident()).unwrap();
    assert!(
        raw.worst_coherence().iter().all(|c| *c < 0.999),
        "{:?}",
        raw.worst_coherence()
    );
}

/// Regression: the sweep once kept H⁻¹ of its start frequency (a NaN "last frequency" never
/// compared as moved), which a delay of 32 ms turned into an unstable amplitude loop near
/// 8 Hz (90° of the delay).
#[test]
fn sine_sweep_holds_amplitude_through_a_pure_delay() {
    use shaketable_vibration::sine::run_sine;
    let mut rig = PureDelay::new(32, true);
    let h = identify(&mut rig, &delay_ident()).unwrap();
    let cfg = sine_cfg(2.0, 50.0, 2.0);
    let res = run_sine(&mut rig, &h, &cfg, &mut |_, _, _| {}).unwrap();
    assert!(res.abort.is_none(), "{:?}", res.abort);
    let e = res.max_amplitude_error();
    let n = res.fits.iter().filter(|f| f.full_level).count();
    assert!(n > 100, "{n} fits");
    for d in 0..6 {
        assert!(e[d] <= 0.03, "{}: {:.4}", DOF_NAMES[d], e[d]);
    }
}

/// The simulated rig with every drive and control sample recorded (for independent
/// recomputation of what the controller reports).
struct Recording {
    rig: SimRig,
    drive: Vec<[f64; 6]>,
    control: Vec<[f64; 6]>,
}

impl shaketable_vibration::rig::Rig for Recording {
    fn rate(&self) -> f64 {
        shaketable_vibration::rig::Rig::rate(&self.rig)
    }
    fn channels(&self) -> usize {
        shaketable_vibration::rig::Rig::channels(&self.rig)
    }
    fn step(
        &mut self,
        drive: &[f64; 6],
    ) -> Result<shaketable_vibration::rig::Response, shaketable_vibration::rig::RigFault> {
        let r = shaketable_vibration::rig::Rig::step(&mut self.rig, drive)?;
        self.drive.push(*drive);
        self.control.push(r.control);
        Ok(r)
    }
    fn latency(&self) -> usize {
        shaketable_vibration::rig::Rig::latency(&self.rig)
    }
    fn stats(&self) -> shaketable_vibration::rig::RigStats {
        shaketable_vibration::rig::Rig::stats(&self.rig)
    }
}

/// The samples of the verification frames' hops (each frame's last n/2 samples).
fn verified_samples(
    res: &shaketable_vibration::random::RandomResult,
    rec: &[[f64; 6]],
    hop: usize,
) -> Vec<[f64; 6]> {
    let mut out = Vec::new();
    for f in res.frames.iter().filter(|f| f.verified) {
        let end = (f.time * 1000.0).round() as usize;
        out.extend_from_slice(&rec[end - hop..end]);
    }
    out
}

/// Kurtosis and crest factor by the direct two-pass formulas.
fn kurtosis_crest(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let m2 = x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n;
    let m4 = x.iter().map(|v| (v - m).powi(4)).sum::<f64>() / n;
    let peak = x.iter().map(|v| (v - m).abs()).fold(0.0, f64::max);
    (m4 / (m2 * m2), peak / m2.sqrt())
}

/// Lowest coherence on the first and last line of the pair's band (reference 0.8, next to
/// the reference's steps to 0). The analysis spreads each line over its neighbours — the
/// Hann frame of the check over the sine-windowed, independently phased synthesis frames
/// weighs lines k±1 by 0.22 each against 0.53 for line k (computed from the two windows) —
/// so a line next to a step from 0 to 0.8 measures about 0.47 when every line is asked for
/// its reference, and no asked-for coherence exceeds 1. These two lines measure 0.43–0.52
/// (rated payload and bare table); ±0.1 is out of reach there (docs/vibration.md).
const EDGE_BOUND: f64 = 0.4;

/// The correlated test (z–pitch γ² = 0.8 at +30° over 5–30 Hz, 60 s at full level, 3σ
/// clip) on the flexible platform with the corner accelerometer array (`plant`), checked
/// against the coherence, phase and PSD tolerances and the run-time (8-frame) history.
fn correlated_sdm_on(plant: SimRigConfig, label: &str) {
    use shaketable_vibration::random::wrap_deg;
    use shaketable_vibration::sdm::{measured_sdm, Breakpoints, PairReference};
    let mut r = SimRig::new(&plant).unwrap();
    let h = frf(&mut r, 1024);
    let mut cfg = random_cfg(1024, 60.0);
    // z–pitch: ordinary coherence 0.8 at +30° over 5–30 Hz, uncorrelated elsewhere; every
    // other pair uncorrelated.
    cfg.matrix.pairs = vec![PairReference {
        a: 2,
        b: 4,
        coherence: Breakpoints {
            points: vec![(5.0, 0.8), (30.0, 0.8)],
        },
        phase_deg: Breakpoints {
            points: vec![(5.0, 30.0)],
        },
    }];
    // A 3σ clip: about 0.3 % of a Gaussian drive's samples are beyond it, so it acts.
    cfg.shaping.clip_sigma = Some(3.0);
    let mut rec = Recording {
        rig: r,
        drive: vec![],
        control: vec![],
    };
    let res = run_random(&mut rec, &h, &cfg, &mut |_, _, _| {}).unwrap();
    let dev = res.max_deviation_db();
    let p = &res.pairs[0];
    println!(
        "{label}: abort {:?}; verification frames {} (ν = {:.0}); max dev {dev:?}; coherence error {:.3}, phase error {:.1}°",
        res.abort,
        res.verification_frames,
        res.verification_dof(),
        p.max_coherence_error(),
        p.max_phase_error_deg()
    );
    let history = res.frame_history();
    for (d, h) in history.iter().enumerate() {
        println!(
            "{label} {}: run-time frames within ±3 dB {}/{}, ±6 dB {}/{}, worst {:.2} dB at {:.1} s; kurtosis {:.2}, crest {:.2}, clipped {}",
            DOF_NAMES[d], h.within_3_db, h.frames, h.within_6_db, h.frames, h.worst.0, h.worst.1,
            res.kurtosis[d], res.crest[d], res.clipped[d]
        );
    }
    println!(
        "{label}: run-time ν {:.1}; samples {}",
        res.running_dof(),
        res.samples
    );
    assert!(res.abort.is_none(), "{label}: {:?}", res.abort);
    assert!(res.verification_frames >= 100, "{label}");
    for d in 0..6 {
        assert!(dev[d] <= 3.0, "{label} {}: {:.2} dB", DOF_NAMES[d], dev[d]);
        // The run-time check (ν = 28.6 per line, the largest of 37 lines) within ±3 dB on
        // at least 90 % of the full-level frames, and never beyond ±6 dB.
        let h = history[d];
        assert!(
            h.within_3_db as f64 >= 0.9 * h.frames as f64,
            "{label} {}: {}/{} frames within ±3 dB",
            DOF_NAMES[d],
            h.within_3_db,
            h.frames
        );
        assert_eq!(h.within_6_db, h.frames, "{label} {}", DOF_NAMES[d]);
    }
    // Tolerances: |γ̂² − γ²| ≤ 0.1 on every line of the band 3–40 Hz (0.8 inside 5–30 Hz, 0
    // outside) but the first and last line of the pair's band (EDGE_BOUND), and the phase
    // within ±10° on every line where the reference coherence is 0.8. With ν ≈ 200 the
    // estimate's own standard deviation is √2·γ(1−γ²)/√(ν/2) ≈ 0.025 at γ² = 0.8, 2° in
    // phase.
    let inside: Vec<usize> = (0..res.frequency.len())
        .filter(|&i| p.reference_coherence[i] > 0.5)
        .collect();
    let edges = [inside[0], *inside.last().unwrap()];
    for (i, f) in res.frequency.iter().enumerate() {
        let (c, rc) = (p.coherence[i], p.reference_coherence[i]);
        println!(
            "{label} {f:6.2} Hz: coherence {c:.3} (ref {rc:.1}), phase {:6.1}°",
            p.phase_deg[i]
        );
        if edges.contains(&i) {
            assert!(
                c >= EDGE_BOUND,
                "{label} {f:.2} Hz (edge): γ² {c:.3} vs {rc}"
            );
        } else {
            assert!(
                (c - rc).abs() <= 0.1,
                "{label} {f:.2} Hz: γ² {c:.3} vs {rc}"
            );
        }
        if rc > 0.5 {
            let e = wrap_deg(p.phase_deg[i] - 30.0);
            assert!(
                e.abs() <= 10.0,
                "{label} {f:.2} Hz: phase {:.1}°",
                p.phase_deg[i]
            );
        }
    }
    assert!(inside.len() >= 20, "{} lines at 0.8", inside.len());
    // Independently: the Welch SDM of the recorded control over the verification frames.
    let hop = cfg.frame / 2;
    let first = res.frames.iter().find(|f| f.verified).unwrap();
    let last = res.frames.iter().rev().find(|f| f.verified).unwrap();
    let (s, e) = (
        (first.time * 1000.0).round() as usize - cfg.frame,
        (last.time * 1000.0).round() as usize,
    );
    let k0 = (res.frequency[0] / (1000.0 / cfg.frame as f64)).round() as usize;
    let m = measured_sdm(
        &rec.control[s..e],
        cfg.frame,
        1000.0,
        (k0, k0 + res.frequency.len() - 1),
        12,
    )
    .unwrap();
    assert_eq!(m.frames, res.verification_frames);
    let zp = m.pairs.iter().find(|q| (q.a, q.b) == (2, 4)).unwrap();
    for (i, f) in res.frequency.iter().enumerate() {
        let (g2, ph) = zp.at(*f);
        assert!(
            (g2 - p.coherence[i]).abs() < 1e-6,
            "{f} Hz: {g2} vs {}",
            p.coherence[i]
        );
        if p.reference_coherence[i] > 0.5 {
            assert!(wrap_deg(ph.to_degrees() - p.phase_deg[i]).abs() < 1e-4);
        }
    }
    // The drive was clipped at 3σ of each frame's expected σ: in every hop of the full-level
    // part no drive sample is beyond 3 of that hop's own standard deviation, with 25 % slack
    // (the clip's σ moves between two frames' across a hop, and a frame's σ is random: H⁻¹
    // mixes the six random sources). It did clip (a Gaussian drive's peak over 60 000
    // samples would be about 4.4σ).
    let full = &rec.drive[s..e];
    for d in 0..6 {
        let mut worst: f64 = 0.0;
        for h in full.chunks(hop) {
            let sd = (h.iter().map(|v| v[d] * v[d]).sum::<f64>() / h.len() as f64).sqrt();
            let peak = h.iter().map(|v| v[d].abs()).fold(0.0, f64::max);
            worst = worst.max(peak / sd);
        }
        println!(
            "{}: worst hop peak {worst:.2}σ, {} clipped",
            DOF_NAMES[d], res.clipped[d]
        );
        assert!(
            worst <= 3.0 * 1.25,
            "{}: hop peak {worst:.2}σ",
            DOF_NAMES[d]
        );
        assert!(
            res.clipped[d] > 20,
            "{}: {} clipped",
            DOF_NAMES[d],
            res.clipped[d]
        );
    }
    // The reported kurtosis and crest factor are those of the verification samples.
    let v = verified_samples(&res, &rec.control, hop);
    assert_eq!(v.len(), res.samples);
    for d in 0..6 {
        let x: Vec<f64> = v.iter().map(|s| s[d]).collect();
        let (k, c) = kurtosis_crest(&x);
        assert!(
            (k - res.kurtosis[d]).abs() < 1e-6 * k,
            "{}: {k} vs {}",
            DOF_NAMES[d],
            res.kurtosis[d]
        );
        assert!((c - res.crest[d]).abs() < 1e-6 * c);
    }
}

#[test]
fn a_correlated_sdm_is_met_within_its_coherence_and_phase_tolerances() {
    // The flexible platform with the corner accelerometer array, rated 1 t payload.
    correlated_sdm_on(SimRigConfig::reference().unwrap(), "rated payload");
}

#[test]
fn a_correlated_sdm_is_met_on_the_bare_flexible_table() {
    correlated_sdm_on(SimRigConfig::reference().unwrap().bare(), "bare table");
}

#[test]
fn kurtosis_control_reaches_its_target_and_keeps_the_psd() {
    use shaketable_vibration::random::KURTOSIS_FRAMES;
    let mut r = rig();
    let h = frf(&mut r, 1024);
    let mut cfg = random_cfg(1024, 60.0);
    cfg.shaping.kurtosis = Some(5.0);
    let mut rec = Recording {
        rig: r,
        drive: vec![],
        control: vec![],
    };
    let res = run_random(&mut rec, &h, &cfg, &mut |_, _, _| {}).unwrap();
    let dev = res.max_deviation_db();
    println!(
        "abort {:?}; max dev {dev:?}; kurtosis {:?}; crest {:?}; samples {}",
        res.abort, res.kurtosis, res.crest, res.samples
    );
    assert!(res.abort.is_none(), "{:?}", res.abort);
    // The loop closes on the kurtosis of the central moments pooled over the last
    // KURTOSIS_FRAMES hops; over the full-level frames that estimate's mean and spread (its
    // standard deviation across frames: the uncertainty of the pooled estimate the loop
    // acts on).
    let pooled: Vec<[f64; 6]> = res
        .frames
        .iter()
        .filter(|f| f.verified)
        .map(|f| f.kurtosis_pooled)
        .collect();
    let hop = cfg.frame / 2;
    let v = verified_samples(&res, &rec.control, hop);
    for d in 0..6 {
        let xs: Vec<f64> = pooled.iter().map(|p| p[d]).collect();
        let m = xs.iter().sum::<f64>() / xs.len() as f64;
        let sd = (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (xs.len() - 1) as f64).sqrt();
        println!(
            "{}: kurtosis {:.2} (target 5), crest {:.2}; pooled over {KURTOSIS_FRAMES} hops: mean {m:.2}, sd {sd:.2} over {} frames",
            DOF_NAMES[d],
            res.kurtosis[d],
            res.crest[d],
            xs.len()
        );
        // The PSD within ±3 dB; the kurtosis over every sample of the full-level part
        // (53 760 samples) within ±0.5 of the target (a Gaussian drive gives 3.0 ± 0.1); the
        // reported figure is the direct formula's on the recorded samples.
        assert!(dev[d] <= 3.0, "{}: {:.2} dB", DOF_NAMES[d], dev[d]);
        let x: Vec<f64> = v.iter().map(|s| s[d]).collect();
        let (k, _) = kurtosis_crest(&x);
        assert!(
            (k - res.kurtosis[d]).abs() < 1e-6 * k,
            "{}: {k}",
            DOF_NAMES[d]
        );
        assert!((k - 5.0).abs() <= 0.5, "{}: kurtosis {k:.2}", DOF_NAMES[d]);
    }
}

/// Amplitude of y ≈ a cos 2πft + b sin 2πft + c by least squares (3×3 normal equations,
/// Cramer's rule), written apart from the controller's fit.
fn ls_amplitude(y: &[f64], fs: f64, f: f64) -> f64 {
    let mut n = [[0.0f64; 3]; 3];
    let mut r = [0.0f64; 3];
    for (i, v) in y.iter().enumerate() {
        let w = 2.0 * std::f64::consts::PI * f * i as f64 / fs;
        let b = [w.cos(), w.sin(), 1.0];
        for j in 0..3 {
            for k in 0..3 {
                n[j][k] += b[j] * b[k];
            }
            r[j] += b[j] * v;
        }
    }
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&n);
    let coef = |c: usize| {
        let mut m = n;
        for j in 0..3 {
            m[j][c] = r[j];
        }
        det(&m) / d
    };
    coef(0).hypot(coef(1))
}

/// The frequency of a window, found without the controller: the one that maximises the
/// fitted sine power summed over the driven DOFs (each normalised by its reference), on a
/// 0.5 % grid over [lo, hi] refined by golden section.
fn ls_frequency(win: &[[f64; 6]], fs: f64, refs: &[f64; 6], lo: f64, hi: f64) -> f64 {
    let power = |f: f64| -> f64 {
        (0..6)
            .filter(|d| refs[*d] > 0.0)
            .map(|d| {
                let y: Vec<f64> = win.iter().map(|r| r[d]).collect();
                (ls_amplitude(&y, fs, f) / refs[d]).powi(2)
            })
            .sum()
    };
    let mut best = (lo, f64::MIN);
    let mut f = lo;
    while f <= hi {
        let p = power(f);
        if p > best.1 {
            best = (f, p);
        }
        f *= 1.005;
    }
    let (mut a, mut b) = (best.0 / 1.005, best.0 * 1.005);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..40 {
        let (c, d) = (b - g * (b - a), a + g * (b - a));
        if power(c) > power(d) {
            b = d;
        } else {
            a = c;
        }
    }
    0.5 * (a + b)
}

/// The requirement: the sine start within ±10 % from t = 0 at full level, measured
/// by an independent least-squares fit of the recorded control accelerations (1 s windows,
/// 2 periods at f_start, stepped by 0.5 s from the first sample at full level, the
/// frequency searched for, not taken from the controller), every DOF, on the rated payload,
/// the level steps of configs/tests/sine-6dof.toml. The controller's own fits must agree:
/// every full-level window from the first, the dwell at f_start included.
#[test]
fn sine_start_holds_10_percent_from_the_first_second_at_full_level() {
    use shaketable_vibration::sine::run_sine;
    let mut rig = Recording {
        rig: rig(),
        drive: Vec::new(),
        control: Vec::new(),
    };
    let h = frf(&mut rig.rig, 1024);
    rig.control.clear();
    let mut cfg = sine_cfg(2.0, 4.0, 1.0);
    cfg.schedule.steps = vec![
        LevelStep {
            db: -12.0,
            duration: 2.0,
        },
        LevelStep {
            db: -6.0,
            duration: 2.0,
        },
        LevelStep {
            db: 0.0,
            duration: 1.0,
        },
    ];
    let res = run_sine(&mut rig, &h, &cfg, &mut |_, _, _| {}).unwrap();
    assert!(res.abort.is_none(), "{:?}", res.abort);
    let t_full = res.full_level_at.expect("reached the full level");
    // The schedule: 2 + 2 s of dwell, then the 0.5 s ramp's last quarter to 0 dB.
    assert!((4.0..4.6).contains(&t_full), "full level at {t_full}");
    let ts = res.sweep_start.expect("the sweep started");
    println!("full level at {t_full:.3} s, sweep from {ts:.3} s");
    let fs = 1000.0;
    let refs = cfg.amplitude.clone().map(|a| a.map_or(0.0, |t| t.at(2.0)));
    let i0 = (t_full * fs).round() as usize;
    // The last window ends before the final ramp-down (the sweep's end at 4 Hz).
    let i_end = (res.duration * fs) as usize - 600;
    let mut worst = [0.0f64; 6];
    let mut windows = 0;
    let mut i = i0;
    while i + 1000 <= i_end {
        let win = &rig.control[i..i + 1000];
        let f = ls_frequency(win, fs, &refs, 1.9, 4.2);
        for d in 0..6 {
            let y: Vec<f64> = win.iter().map(|r| r[d]).collect();
            let e = ls_amplitude(&y, fs, f) / refs[d] - 1.0;
            if windows < 4 || e.abs() > worst[d] {
                println!(
                    "  t {:6.2} s f {f:.3} Hz {} {:+.2} %",
                    i as f64 / fs,
                    DOF_NAMES[d],
                    100.0 * e
                );
            }
            worst[d] = worst[d].max(e.abs());
        }
        windows += 1;
        i += 500;
    }
    println!("independent: {windows} windows, worst per DOF {worst:?}");
    assert!(windows >= 100, "{windows} windows");
    for d in 0..6 {
        assert!(worst[d] <= 0.10, "{}: {:.3}", DOF_NAMES[d], worst[d]);
    }
    // The controller's fits say the same, from the first window at level.
    let first = res.fits.iter().find(|f| f.full_level).unwrap();
    assert!((first.t_start - t_full).abs() < 2e-3, "{first:?}");
    assert!(!first.sweeping && (first.frequency - 2.0).abs() < 1e-12);
    let start = res.start_amplitude_error(1.0);
    let all = res.max_amplitude_error();
    println!("controller fits: first second {start:?}, whole test {all:?}");
    for d in 0..6 {
        assert!(start[d] <= 0.10 && all[d] <= 0.10, "{}", DOF_NAMES[d]);
        // Independent and controller fits agree within 2 % of the reference.
        assert!((all[d] - worst[d]).abs() < 0.02, "{}", DOF_NAMES[d]);
    }
}

/// The sweep starts on measured convergence, not on a timer: a table whose z response is
/// 0.8 of the identified one (−1.9 dB) starts the sweep only when every DOF's tracked
/// amplitude has been within ±0.5 dB for 5 filter time constants; with a loop too slow to
/// correct it (compression 0.001) the test aborts on the time-out naming z and its error,
/// without sweeping; with z at 0.5 (−6 dB) the abort limit ends it during the first
/// low-level step.
#[test]
fn the_sweep_starts_on_convergence_and_a_loop_that_cannot_converge_aborts_by_name() {
    use shaketable_vibration::sine::{run_sine, SineAbort};
    let h = identify(&mut PureDelay::new(32, true), &delay_ident()).unwrap();
    let mut cfg = sine_cfg(2.0, 3.0, 2.0);
    let tau = 1.0 / (2.0 * std::f64::consts::PI * 0.5);
    // Converging.
    let mut rig = PureDelay::new(32, true);
    rig.gain[2] = 0.8;
    let res = run_sine(&mut rig, &h, &cfg, &mut |_, _, _| {}).unwrap();
    assert!(res.abort.is_none(), "{:?}", res.abort);
    let ts = res.sweep_start.unwrap();
    let before: Vec<_> = res.points.iter().filter(|p| p.time < ts - 1e-9).collect();
    assert!(before.iter().all(|p| p.frequency == 2.0));
    let hold: Vec<_> = before
        .iter()
        .filter(|p| p.time > ts - 5.0 * tau + 0.011)
        .collect();
    assert!(hold.len() >= 150, "{}", hold.len());
    for p in &hold {
        for d in 0..6 {
            // The criterion as stated, on every update of the hold …
            assert!(p.checked && p.error_db[d].abs() <= 0.5, "{p:?}");
        }
    }
    // … and, when the sweep starts, against the unfiltered reference too (the tracked
    // amplitude lags the level's last ramp by the filter; 5 τ later that is ~2 %).
    let last = before.last().unwrap();
    for d in 0..6 {
        let db = 20.0 * (last.control[d] / last.reference[d]).log10();
        assert!(
            db.abs() <= 0.75,
            "{:.3} s {}: {db:.2} dB",
            last.time,
            DOF_NAMES[d]
        );
    }
    // Before the hold, z was outside the band (the sweep waited for it).
    assert!(before
        .iter()
        .any(|p| p.checked && p.error_db[2].abs() > 0.5));
    println!(
        "converged: full level {:?}, sweep from {ts:.3} s",
        res.full_level_at
    );
    assert!(ts >= res.full_level_at.unwrap() + 5.0 * tau - 0.011);
    // Not converging: the time-out names z.
    cfg.compression = 0.001;
    cfg.converge_timeout_s = 3.0;
    let mut rig = PureDelay::new(32, true);
    rig.gain[2] = 0.8;
    let res = run_sine(&mut rig, &h, &cfg, &mut |_, _, _| {}).unwrap();
    let (ta, why) = res.abort.clone().expect("no convergence must abort");
    println!("abort at {ta:.2} s: {why}");
    let SineAbort::NotConverged {
        dof, db, after_s, ..
    } = why.clone()
    else {
        panic!("{why}")
    };
    assert_eq!(dof, 2);
    assert!((db - 20.0 * 0.8f64.log10()).abs() < 0.2, "{db}");
    assert!((after_s - 3.0).abs() < 0.011, "{after_s}");
    assert!(why.to_string().starts_with("z: amplitude -1."), "{why}");
    assert!(res.sweep_start.is_none());
    assert!(res.points.iter().all(|p| p.frequency == 2.0));
    assert!(res.fits.iter().all(|f| !f.sweeping));
    // The abort limits act during the start: −6 dB in z aborts at f_start, before the sweep.
    let mut rig = PureDelay::new(32, true);
    rig.gain[2] = 0.5;
    let res = run_sine(&mut rig, &h, &cfg, &mut |_, _, _| {}).unwrap();
    let (ta, why) = res.abort.clone().expect("−6 dB must abort");
    println!("abort at {ta:.2} s: {why}");
    assert!(matches!(why, SineAbort::Amplitude { dof: 2, .. }), "{why}");
    assert!(ta < 5.0 && res.sweep_start.is_none(), "{ta}");
}

/// The shipped sine-6dof.toml through the report (`shaketable report test`'s path), on the
/// rated payload: every full-level fit from the first at f_start to the last at 50 Hz within
/// ±10 %, and the summary states the start, the phase and the distortion. Prints the
/// summary docs/vibration.md quotes.
#[test]
fn the_shipped_sine_test_holds_10_percent_from_its_first_second_and_reports_distortion() {
    use shaketable_controller::report::test::run_spec;
    use shaketable_vibration::spec::load;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let spec = load(&root.join("configs/tests/sine-6dof.toml"), 1000.0).unwrap();
    let out = std::env::temp_dir().join(format!("shaketable-sine-6dof-{}", std::process::id()));
    let md = run_spec(&spec, &out, None).unwrap();
    println!("{md}");
    let fits = std::fs::read_to_string(out.join("sine-6dof").join("sine-fits.csv")).unwrap();
    let rows: Vec<Vec<&str>> = fits
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split(',').collect())
        .collect();
    let col = |name: &str| rows[0].iter().position(|c| *c == name).unwrap();
    let (full, f_low, f_high) = (col("full_level"), col("f_low_hz"), col("f_high_hz"));
    let full_rows: Vec<_> = rows[1..].iter().filter(|r| r[full] == "1").collect();
    let lo = full_rows
        .iter()
        .map(|r| r[f_low].parse::<f64>().unwrap())
        .fold(f64::MAX, f64::min);
    let hi = full_rows
        .iter()
        .map(|r| r[f_high].parse::<f64>().unwrap())
        .fold(0.0, f64::max);
    assert!(lo == 2.0 && hi > 49.9, "fits cover {lo}..{hi} Hz");
    for d in DOF_NAMES {
        let e = col(&format!("error_{d}"));
        let worst = full_rows
            .iter()
            .map(|r| r[e].parse::<f64>().unwrap().abs())
            .fold(0.0, f64::max);
        assert!(worst <= 0.10, "{d}: {worst:.3}");
    }
    let _ = std::fs::remove_dir_all(&out);
}
