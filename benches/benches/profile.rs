//! Profile-generation benchmarks (shaketable-motion's `profile`, run before motion, not in
//! the cycle): the random profile `configs/profiles/verify-random.toml` (six 4 s channels at
//! 1 kHz, each synthesised from its PSD with seeded phases and three inverse FFTs), the
//! time-history replication `configs/profiles/replicate-quake.toml` (resampling, zero-phase
//! band-pass and double integration of three recorded components), a 60 s random channel
//! (65 536-point FFTs) and a Welch PSD of it (the verification figures of a run). Both parse
//! the TOML text each iteration, as `profile::load` does, but read no file. Wall time and
//! thread CPU time (`*_cpu`).

use criterion::measurement::Measurement;
use criterion::{criterion_group, criterion_main, Criterion};
use shaketable_benches::ThreadCpuTime;
use shaketable_kinematics::Table;
use shaketable_motion::profile::{
    self,
    signal::{self, PsdTable},
};
use std::hint::black_box;
use std::path::Path;

const PROFILES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/profiles");

fn generation_in<M: Measurement + 'static>(c: &mut Criterion<M>, group: &str) {
    let home = Table::reference().home().to_vector();
    let dir = Path::new(PROFILES);
    for name in ["verify-random", "replicate-quake"] {
        let file = format!("{name}.toml");
        let text = std::fs::read_to_string(dir.join(&file))
            .unwrap_or_else(|e| panic!("{PROFILES}/{file}: {e}"));
        c.bench_function(&format!("{group}/{name}"), |b| {
            b.iter(|| {
                profile::parse(black_box(&text), &file, dir, home).unwrap_or_else(|e| panic!("{e}"))
            })
        });
    }
    let psd = PsdTable {
        points: vec![(3.0, 0.002), (200.0, 0.002)],
    };
    c.bench_function(&format!("{group}/random_60s"), |b| {
        b.iter(|| signal::random(black_box(&psd), (3.0, 200.0), 60.0, 1000.0, 1))
    });
    let record = signal::random(&psd, (3.0, 200.0), 60.0, 1000.0, 1)
        .unwrap_or_else(|e| panic!("{e}"))
        .a;
    c.bench_function(&format!("{group}/welch_psd_60s/1024"), |b| {
        b.iter(|| signal::welch_psd(black_box(&record), 1000.0, 1024))
    });
}

fn wall(c: &mut Criterion) {
    generation_in(c, "profile");
}

/// The same in the thread's CPU time (robust on a shared machine).
fn cpu(c: &mut Criterion<ThreadCpuTime>) {
    generation_in(c, "profile_cpu");
}

criterion_group!(benches, wall);
criterion_group! {
    name = benches_cpu;
    config = Criterion::default().with_measurement(ThreadCpuTime);
    targets = cpu
}
criterion_main!(benches, benches_cpu);
