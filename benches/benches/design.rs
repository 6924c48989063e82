//! Design-study candidates per second: one candidate evaluated at a time on one thread (the
//! serial figure, thread CPU time), then the rayon batch of `Study.evaluate` on pools of 1
//! and 2 threads (wall time, and candidates per CPU-second of the process: on a shared
//! machine the wall-time ratio also measures the other load), with the ratio to the serial
//! figure and the parallel efficiency; and where one candidate's time goes (table build and validation, the Table 1
//! reach sweep, the required-box bisection, the rest). A plain `main`, one run:
//! `cargo bench -p shaketable-benches --bench design` (docs/design.md, "Speed").
//!
//! The study is configs/studies/ci.toml (6 parameters, 140 box samples); the candidates are
//! 32 points of a fixed low-discrepancy sequence over its bounds. Every figure is the best
//! of 3 repeats: the machine is shared and the best repeat is the least disturbed.

use shaketable_benches::thread_cpu_ns;
use shaketable_design::eval::box_scale;
use shaketable_design::{evaluate, evaluate_batch, Exec, Study};
use shaketable_kinematics::workspace::{reach_side_with, SweepOptions};
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

const CANDIDATES: usize = 32;
const REPEATS: usize = 3;

fn candidates(s: &Study) -> Vec<f64> {
    let k = s.parameters.len();
    let mut xs = Vec::with_capacity(CANDIDATES * k);
    for i in 0..CANDIDATES {
        for (j, p) in s.parameters.iter().enumerate() {
            // Weyl sequence with a per-dimension irrational step.
            let a = ((j + 2) as f64).sqrt().fract();
            let f = ((i + 1) as f64 * a).fract();
            xs.push(p.lower + f * (p.upper - p.lower));
        }
    }
    xs
}

fn best<F: FnMut() -> f64>(mut f: F) -> f64 {
    (0..REPEATS).map(|_| f()).fold(f64::INFINITY, f64::min)
}

fn main() {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../configs/studies/ci.toml"
    ));
    let study = match Study::from_path(path) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let xs = candidates(&study);
    let k = study.parameters.len();
    let valid = evaluate_batch(&study, &xs, Exec::Serial)
        .iter()
        .filter(|e| e.valid)
        .count();
    println!(
        "design bench: {} ({} parameters, {} box samples), {CANDIDATES} candidates ({valid} valid), best of {REPEATS}",
        path.display(),
        k,
        study.samples.len()
    );

    // Serial: one candidate at a time on this thread, thread CPU time.
    let serial_s = best(|| {
        let t0 = thread_cpu_ns();
        for x in xs.chunks(k) {
            black_box(evaluate(&study, black_box(x)));
        }
        (thread_cpu_ns() - t0) as f64 * 1e-9
    });
    let serial = CANDIDATES as f64 / serial_s;
    println!(
        "serial, one candidate at a time: {serial:.2} candidates/s per core ({:.1} ms each)",
        1e3 / serial
    );

    for threads in [1usize, 2] {
        let Ok(pool) = rayon::ThreadPoolBuilder::new().num_threads(threads).build() else {
            eprintln!("cannot start {threads} threads");
            continue;
        };
        let mut cpu = f64::INFINITY;
        let wall = best(|| {
            let c0 = process_cpu_s();
            let t0 = Instant::now();
            pool.install(|| black_box(evaluate_batch(&study, &xs, Exec::Parallel)));
            cpu = cpu.min(process_cpu_s() - c0);
            t0.elapsed().as_secs_f64()
        });
        let rate = CANDIDATES as f64 / wall;
        let per_cpu = CANDIDATES as f64 / cpu;
        println!(
            "rayon batch, {threads} thread(s): {rate:.2} candidates/s wall ({:.2} per thread), {:.2}× serial, efficiency {:.0} %; {per_cpu:.2} candidates per CPU-second ({:.2}× serial)",
            rate / threads as f64,
            rate / serial,
            100.0 * rate / serial / threads as f64,
            per_cpu / serial
        );
    }

    // Where one candidate's time goes (serial, thread CPU time over all candidates).
    let mut build = 0.0;
    let mut reach = 0.0;
    let mut boxs = 0.0;
    let mut total = 0.0;
    let opts = SweepOptions::default();
    for x in xs.chunks(k) {
        let t0 = thread_cpu_ns();
        let c = study.candidate(x);
        let t1 = thread_cpu_ns();
        build += (t1 - t0) as f64;
        let Ok(c) = c else { continue };
        let t = &c.config.table;
        for axis in 0..6 {
            for sign in [-1.0, 1.0] {
                black_box(reach_side_with(t, axis, sign, &opts, Exec::Serial));
            }
        }
        let t2 = thread_cpu_ns();
        reach += (t2 - t1) as f64;
        black_box(box_scale(t, &study));
        let t3 = thread_cpu_ns();
        boxs += (t3 - t2) as f64;
        black_box(shaketable_design::evaluate_table(&study, &c.config));
        total += (thread_cpu_ns() - t3) as f64;
    }
    let all = build + total;
    println!(
        "split of a candidate: table build + validation {:.0} %, reach sweep {:.0} %, box bisection {:.0} %, λ + force + flow + footprint {:.0} %",
        100.0 * build / all,
        100.0 * reach / all,
        100.0 * boxs / all,
        100.0 * (total - reach - boxs).max(0.0) / all
    );
    println!(
        "machine: {} logical CPUs ({}), load average {}",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        cpu_model(),
        std::fs::read_to_string("/proc/loadavg")
            .map(|l| l.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
            .unwrap_or_default()
    );
}

/// CPU time of the whole process (every thread), s.
fn process_cpu_s() -> f64 {
    use nix::time::{clock_gettime, ClockId};
    clock_gettime(ClockId::CLOCK_PROCESS_CPUTIME_ID)
        .map(|t| t.tv_sec() as f64 + t.tv_nsec() as f64 * 1e-9)
        .unwrap_or(0.0)
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}
