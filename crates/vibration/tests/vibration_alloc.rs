//! The random controller's per-cycle and per-frame work (drive synthesis, analysis,
//! equalisation, notching, tolerance) allocates nothing: a counting global allocator over
//! 40 frames of 6×6 MIMO random control with a response-limit channel, and again with a
//! correlated reference matrix (cross equalisation, pair checks), kurtosis control and drive
//! clipping; and the planned FFTs (rustfft, realfft) run on the scratch they were planned
//! with.

use shaketable_motion::profile::signal::PsdTable;
use shaketable_vibration::frf::Frf;
use shaketable_vibration::levels::{LevelStep, Schedule};
use shaketable_vibration::random::{RandomConfig, RandomControl, RandomLimit};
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
    let ((), allocations) = shaketable_testkit::count_allocations(|| {
        for _ in 0..40 * frame / 2 {
            let x = rc.next_drive();
            // A resonant-ish "specimen": the x drive, amplified.
            let ch = [3.0 * x[0]];
            if let Some(f) = rc.observe(&x, &ch) {
                frames += 1;
                checked += usize::from(f.checked);
            }
        }
    });
    assert_eq!(allocations, 0, "allocations in {frames} frames");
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
