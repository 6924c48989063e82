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

/// Largest full-band (0.1–250 Hz) replication error of any DOF on the rated payload.
const FULL_BAND_BOUND: f64 = 0.25;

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
    let _ = std::fs::remove_dir_all(&out);
}

/// A rig that is nothing but a pure delay of `lag` samples (the live pipeline's shape), which
/// it reports as its latency when `known`.
struct PureDelay {
    lag: usize,
    known: bool,
    sent: std::collections::VecDeque<[f64; 6]>,
}

impl PureDelay {
    fn new(lag: usize, known: bool) -> Self {
        Self {
            lag,
            known,
            sent: std::collections::VecDeque::new(),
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
            r.control = self.sent.pop_front().unwrap();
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
