//! Vibration-control benchmarks: the per-frame cost of MIMO random control (6×6, 4096-point
//! frames at 1 kHz: one hop of 2048 cycles, which holds six windowed FFTs of the response,
//! the equalisation update over every line, the synthesis of the next frame — 2049 6×6
//! complex matrix–vector products and six inverse FFTs — and the per-cycle overlap-add),
//! against the 2.048 s a hop lasts; a planned 4096-point complex FFT and the real one the
//! loop uses (forward and inverse each); and the per-cycle exchange of a
//! live test through the link's rings (both ends on one thread here). Wall time and thread CPU
//! time (`*_cpu`). The jitter of the 1 kHz loop with the equaliser beside it:
//! `cargo run --release -p shaketable-benches --bin equaliser-jitter`.

use criterion::measurement::Measurement;
use criterion::{criterion_group, criterion_main, Criterion};
use shaketable_benches::{equaliser, equaliser_hop, ThreadCpuTime};
use shaketable_vibration::online::{Ring, RESPONSE_WIDTH};
use shaketable_vibration::spectral::{Fft, RealFft, C};
use std::hint::black_box;

fn frames_in<M: Measurement + 'static>(c: &mut Criterion<M>, group: &str) {
    for frame in [1024usize, 4096] {
        let mut rc = equaliser(frame);
        // Past the first frames (the averages start).
        for _ in 0..6 {
            equaliser_hop(&mut rc, frame / 2);
        }
        c.bench_function(&format!("{group}/random_hop/{frame}"), |b| {
            b.iter(|| black_box(equaliser_hop(&mut rc, frame / 2)))
        });
    }
    let mut fft = Fft::new(4096).unwrap_or_else(|e| panic!("{e}"));
    let mut rfft = RealFft::new(4096).unwrap_or_else(|e| panic!("{e}"));
    let mut buf: Vec<C> = (0..4096)
        .map(|i| C::new((i as f64 * 0.1).sin(), 0.0))
        .collect();
    // The loop's share of a live test's data exchange per cycle: one response record pushed
    // and one drive record taken through the link's lock-free rings (here on one thread).
    let drives: Ring<6> = Ring::new(33);
    let responses: Ring<RESPONSE_WIDTH> = Ring::new(72);
    c.bench_function(&format!("{group}/link_cycle"), |b| {
        b.iter(|| {
            let _ = drives.push(black_box(&[0.1; 6]));
            let _ = responses.push(black_box(&[0.2; RESPONSE_WIDTH]));
            black_box(drives.pop());
            black_box(responses.pop());
        })
    });
    c.bench_function(&format!("{group}/fft/4096"), |b| {
        b.iter(|| {
            fft.forward(black_box(&mut buf));
            fft.inverse(&mut buf);
        })
    });
    // The loop's own transforms: a real frame's analysis and a frame's synthesis.
    let mut frame: Vec<f64> = (0..4096).map(|i| (i as f64 * 0.1).sin()).collect();
    let mut lines = vec![C::default(); 2049];
    c.bench_function(&format!("{group}/real_fft/4096"), |b| {
        b.iter(|| {
            rfft.forward(black_box(&mut frame), &mut lines);
            rfft.inverse(&mut lines, &mut frame);
        })
    });
}

fn wall(c: &mut Criterion) {
    frames_in(c, "vibration");
}

fn cpu(c: &mut Criterion<ThreadCpuTime>) {
    frames_in(c, "vibration_cpu");
}

criterion_group!(benches, wall);
criterion_group! {
    name = benches_cpu;
    config = Criterion::default().with_measurement(ThreadCpuTime);
    targets = cpu
}
criterion_main!(benches, benches_cpu);
