//! The random controller's per-cycle and per-frame work (drive synthesis, analysis,
//! equalisation, notching, tolerance) allocates nothing: a counting global allocator over
//! 40 frames of 6×6 MIMO random control with a response-limit channel, and again with a
//! correlated reference matrix (cross equalisation, pair checks), kurtosis control and drive
//! clipping; and the planned FFTs (rustfft, realfft) run on the scratch they were planned
//! with. The sine controller's cycles (tracking filters, amplitude loop, convergence,
//! harmonic fits) allocate nothing either: a sweep three times as long makes exactly as many
//! allocations (the set-up's). Both run with the no-op `Observer`, and the random frames
//! read the live view an observer is given (`RandomLiveView`) inside the count.

use shaketable_motion::profile::signal::PsdTable;
use shaketable_vibration::frf::Frf;
use shaketable_vibration::levels::{LevelStep, Schedule};
use shaketable_vibration::random::{RandomConfig, RandomControl, RandomLimit, RandomLiveView};
use shaketable_vibration::sequence::{NoObserver, RandomObserver};
use shaketable_vibration::spectral::{CMatrix6, Fft, RealFft, C};
use shaketable_vibration::Tolerance;

#[global_allocator]
static ALLOC: shaketable_testkit::CountingAllocator = shaketable_testkit::CountingAllocator;

#[test]
fn random_control_cycles_and_frames_do_not_allocate() {
    cycles_and_frames_do_not_allocate(false);
}

#[test]
fn matrix_random_with_kurtosis_and_clipping_does_not_allocate() {
    cycles_and_frames_do_not_allocate(true);
}

fn cycles_and_frames_do_not_allocate(matrix: bool) {
    let (fs, frame) = (1000.0, 512usize);
    let h = CMatrix6::from_fn(|i, j| {
        if i == j {
            C::new(1.0, 0.2)
        } else {
            C::new(0.03, -0.01)
        }
    });
    let frf = Frf::constant(fs, frame, (1.0, 250.0), h);
    let psd = |v: f64| {
        Some(PsdTable {
            points: vec![(3.0, v), (100.0, v)],
        })
    };
    let cfg = RandomConfig {
        frame,
        band: (3.0, 100.0),
        reference: [
            psd(0.1),
            psd(0.1),
            psd(0.1),
            psd(0.01),
            psd(0.01),
            psd(0.01),
        ],
        tolerance: Tolerance::default(),
        averaging_frames: 8,
        gain: 0.5,
        smoothing: 2,
        settle_frames: 2,
        limits: vec![RandomLimit {
            channel: 0,
            name: "specimen".into(),
            dof: 0,
            limit: PsdTable {
                points: vec![(1.0, 0.05), (200.0, 0.05)],
            },
        }],
        schedule: Schedule {
            steps: vec![
                LevelStep {
                    db: -6.0,
                    duration: 2.0,
                },
                LevelStep {
                    db: 0.0,
                    duration: 100.0,
                },
            ],
            ramp_s: 0.2,
            abort_ramp_s: 0.5,
        },
        seed: 3,
        matrix: Default::default(),
        shaping: Default::default(),
    };
    let mut cfg = cfg;
    if matrix {
        use shaketable_vibration::sdm::{Breakpoints, PairReference};
        let pair = |a, b, g2, ph| PairReference {
            a,
            b,
            coherence: Breakpoints {
                points: vec![(5.0, g2), (60.0, g2)],
            },
            phase_deg: Breakpoints {
                points: vec![(5.0, ph)],
            },
        };
        // The third pair makes the asked-for matrix singular (coherence 1): the eigen
        // fallback and the projection run too.
        cfg.matrix.pairs = vec![
            pair(2, 4, 0.8, 30.0),
            pair(0, 1, 0.5, -60.0),
            pair(3, 5, 1.0, 0.0),
        ];
        cfg.shaping.kurtosis = Some(5.0);
        cfg.shaping.clip_sigma = Some(4.0);
        // This plant (the drive fed back) is not the FRF's, so the pairs would abort the
        // test after a frame; the limits are opened so that every frame's full work runs.
        cfg.tolerance.abort_lines_fraction = 0.999;
        cfg.tolerance.rms_abort_db = 1e3;
        cfg.matrix.tolerance.coherence_abort = 1.0;
        cfg.matrix.tolerance.phase_abort_deg = 180.0;
    }
    let mut rc = RandomControl::new(cfg, &frf, fs).unwrap_or_else(|e| panic!("{e}"));
    let mut frames = 0usize;
    let mut checked = 0usize;
    let mut read = 0.0f64;
    let ((), allocations) = shaketable_testkit::count_allocations(|| {
        for _ in 0..40 * frame / 2 {
            let x = rc.next_drive();
            // A resonant-ish "specimen": the x drive, amplified.
            let ch = [3.0 * x[0]];
            if let Some(f) = rc.observe(&x, &ch) {
                frames += 1;
                checked += usize::from(f.checked);
                // What a live observer reads once per frame: the view allocates nothing.
                let v = RandomLiveView::new(&rc, &f);
                let pair = v.pair(0, 3).map_or(0.0, |p| p[0] + p[1]);
                read += v.control(3)[0] + v.reference(3)[0] + v.frequency(3) + pair;
                read += v.level().time_at_level + v.tolerance().abort_db;
                NoObserver.random(&v);
            }
        }
    });
    assert_eq!(allocations, 0, "allocations in {frames} frames");
    assert!(read.is_finite() && read > 0.0);
    // With the matrix the fed-back plant ends the test early on a tolerance (the abort path
    // runs inside the count too); the update, cross equalisation, shaping and pair checks have
    // run on the checked frames before it.
    let min_checked = if matrix { 3 } else { 11 };
    assert!(
        frames >= 38 && checked >= min_checked,
        "{frames} frames, {checked} checked"
    );
}

#[test]
fn planned_ffts_do_not_allocate() {
    let n = 4096;
    let mut fft = Fft::new(n).unwrap_or_else(|e| panic!("{e}"));
    let mut rfft = RealFft::new(n).unwrap_or_else(|e| panic!("{e}"));
    let mut buf: Vec<C> = (0..n).map(|i| C::new((i as f64).sin(), 0.0)).collect();
    let mut frame: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).cos()).collect();
    let mut lines = vec![C::default(); n / 2 + 1];
    let ((), allocations) = shaketable_testkit::count_allocations(|| {
        for _ in 0..4 {
            fft.forward(&mut buf);
            fft.inverse(&mut buf);
            rfft.forward(&mut frame, &mut lines);
            rfft.inverse(&mut lines, &mut frame);
        }
    });
    assert_eq!(allocations, 0);
    assert!(buf.iter().chain(&lines).all(|c| c.re.is_finite()));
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
    ) -> Result<shaketable_vibration::rig::Response, shaketable_vibration::rig::RigFault> {
        let mut r = shaketable_vibration::rig::Response::ZERO;
        r.control = *drive;
        Ok(r)
    }
}

#[test]
fn sine_cycles_and_fits_do_not_allocate() {
    use shaketable_vibration::sine::{run_sine_observed, HarmonicFit, SineConfig, MAX_HARMONICS};
    let frf = Frf::constant(1000.0, 512, (1.0, 250.0), CMatrix6::identity());
    let amp = |a: f64| {
        Some(PsdTable {
            points: vec![(1.0, a), (300.0, a)],
        })
    };
    let cfg = |f_end: f64| SineConfig {
        f_start: 10.0,
        f_end,
        octaves_per_minute: 6.0,
        amplitude: [amp(2.0), amp(2.0), amp(2.0), amp(1.0), None, amp(1.0)],
        phase_deg: [0.0, 30.0, 60.0, 90.0, 0.0, 150.0],
        warning_db: 1.0,
        abort_db: 3.0,
        abort_after_s: 0.5,
        tracking_bandwidth: 0.1,
        compression: 0.3,
        update_s: 0.01,
        converge_db: 0.5,
        converge_time_constants: 5.0,
        converge_timeout_s: 10.0,
        limits: vec![],
        schedule: Schedule {
            steps: vec![
                LevelStep {
                    db: -6.0,
                    duration: 1.0,
                },
                LevelStep {
                    db: 0.0,
                    duration: 1.0,
                },
            ],
            ramp_s: 0.2,
            abort_ramp_s: 0.5,
        },
    };
    let count = |f_end: f64| {
        shaketable_testkit::count_allocations(|| {
            run_sine_observed(
                &mut Mirror,
                &frf,
                &cfg(f_end),
                &mut |_, _, _| {},
                &mut NoObserver,
            )
            .unwrap_or_else(|e| panic!("{e}"))
        })
    };
    let (short, a_short) = count(20.0);
    let (long, a_long) = count(80.0);
    assert!(short.abort.is_none() && long.abort.is_none());
    assert!(
        long.duration > 2.5 * short.duration,
        "{} {}",
        long.duration,
        short.duration
    );
    assert!(long.fits.len() > 2 * short.fits.len());
    assert_eq!(a_short, a_long, "allocations grow with the sweep's cycles");
    let mut fit = HarmonicFit::new();
    let ((), allocations) = shaketable_testkit::count_allocations(|| {
        for i in 0..1000 {
            let phi = 0.05 * i as f64;
            fit.add(phi, &[phi.sin(); 6]);
        }
        assert!(fit.solve(MAX_HARMONICS).is_some());
    });
    assert_eq!(allocations, 0);
}
