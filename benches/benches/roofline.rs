//! Batch kernels against the machine's limit, in one run: the machine's peak (nominal from
//! /proc/cpuinfo and measured with an FMA loop), its memory bandwidth (stream copy and triad),
//! and batch IK, IK + J and inverse dynamics per core as poses/s, GFLOP/s and a fraction of the
//! bound that applies; the SoA batch IK against today's batch IK (goal ≥ 4×) and against the
//! bound (goal ≥ 25 %). `cargo bench -p shaketable-benches --bench roofline`.
//!
//! Every time is the best of several repeats of the thread's CPU time (or wall time for the
//! memory and two-thread figures), because the machine is shared: the best repeat is the one
//! least disturbed. The flop counts are written out, term by term, in docs/performance.md
//! ("Batch kernels against the machine's limit").

use rayon::prelude::*;
use shaketable_benches::{bench_model as model, seeded_offsets, thread_cpu_ns};
use shaketable_dynamics::kinematics::batch::{simd_backend, SIMD_LANES};
use shaketable_dynamics::kinematics::{IkError, IkJacobianRow, IkRow, Matrix6, PoseRow, Table};
use shaketable_dynamics::{DynamicsError, InverseDynamics, Vector6};
use std::hint::black_box;
use std::time::Instant;
use wide::f64x4;

/// Floating-point work of one pose, counted from the code (docs/performance.md): adds (and
/// subtractions), multiplies, fused multiply-adds, divides, square roots, sin-cos pairs and
/// atan2 calls.
#[derive(Clone, Copy)]
struct Work {
    add: f64,
    mul: f64,
    fma: f64,
    div: f64,
    sqrt: f64,
    sincos: f64,
    atan2: f64,
}

/// Flops of one `wide` f64 sin-cos pair (8 mul + 16 FMA) and atan2 (8 add + 7 mul + 8 FMA +
/// 3 div), FMA = 2: the polynomial the SoA kernel runs, used for every trig call so the work
/// of a pose is one number whichever kernel computes it.
const SINCOS_FLOPS: f64 = 8.0 + 2.0 * 16.0;
const ATAN2_FLOPS: f64 = 8.0 + 7.0 + 2.0 * 8.0 + 3.0;

impl Work {
    fn flops(&self) -> f64 {
        self.add
            + self.mul
            + 2.0 * self.fma
            + self.div
            + self.sqrt
            + SINCOS_FLOPS * self.sincos
            + ATAN2_FLOPS * self.atan2
    }
    fn divs_and_sqrts(&self) -> f64 {
        self.div + self.sqrt + 3.0 * self.atan2
    }
}

/// Batch IK (lengths and crank angles, limits checked), SoA kernel as written.
const IK: Work = Work {
    add: 160.0,
    mul: 173.0,
    fma: 0.0,
    div: 3.0,
    sqrt: 9.0,
    sincos: 3.0,
    atan2: 3.0,
};
/// Batch IK + the paper's J, SoA kernel as written.
const IK_J: Work = Work {
    add: 262.0,
    mul: 356.0,
    fma: 0.0,
    div: 12.0,
    sqrt: 9.0,
    sincos: 3.0,
    atan2: 3.0,
};
/// Inverse dynamics (IK geometry, twist, 19 body motions, leg parts, 6×6 solve, leg
/// results), scalar kernel as written (no common subexpression credited).
const ID: Work = Work {
    add: 2047.0,
    mul: 2602.0,
    fma: 0.0,
    div: 165.0,
    sqrt: 18.0,
    sincos: 12.0,
    atan2: 3.0,
};

/// Best of `repeats` of the thread CPU time of `f`, in seconds.
fn best_cpu(repeats: usize, mut f: impl FnMut()) -> f64 {
    f();
    (0..repeats)
        .map(|_| {
            let t0 = thread_cpu_ns();
            f();
            (thread_cpu_ns() - t0) as f64 * 1e-9
        })
        .fold(f64::INFINITY, f64::min)
}

/// Best of `repeats` wall-clock times of `f`, in seconds.
fn best_wall(repeats: usize, mut f: impl FnMut()) -> f64 {
    f();
    (0..repeats)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn cpuinfo(key: &str) -> Option<String> {
    let text = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    text.lines()
        .filter_map(|l| l.split_once(':'))
        .find(|(k, _)| k.trim() == key)
        .map(|(_, v)| v.trim().to_string())
}

/// FMA-loop peak of one thread, GFLOP/s: six independent f64x4 chains of acc·a + b.
fn fma_loop(iters: usize) -> f64 {
    let a = black_box(f64x4::splat(0.999_999_9));
    let b = black_box(f64x4::splat(1e-7));
    let mut acc = black_box([f64x4::ONE; 6]);
    let t0 = thread_cpu_ns();
    for _ in 0..iters {
        for x in acc.iter_mut() {
            *x = x.mul_add(a, b);
        }
    }
    // The loop's result must exist before the clock is read again.
    black_box(&acc);
    let s = (thread_cpu_ns() - t0) as f64 * 1e-9;
    (6 * 4 * 2 * iters) as f64 / s * 1e-9
}

/// Stream copy and triad on `threads` threads, GB/s (STREAM's counting: 16 and 24 bytes per
/// element, no write-allocate traffic), best of `repeats`.
fn stream(threads: usize, n: usize, repeats: usize) -> (f64, f64) {
    let a = vec![1.0f64; n];
    let mut b = vec![2.0f64; n];
    let mut c = vec![0.0f64; n];
    let chunk = n.div_ceil(threads);
    let copy = best_wall(repeats, || {
        std::thread::scope(|s| {
            for (src, dst) in a.chunks(chunk).zip(c.chunks_mut(chunk)) {
                s.spawn(move || dst.copy_from_slice(src));
            }
        });
        black_box(&c);
    });
    let triad = best_wall(repeats, || {
        std::thread::scope(|s| {
            for ((x, y), z) in b
                .chunks_mut(chunk)
                .zip(a.chunks(chunk))
                .zip(c.chunks(chunk))
            {
                s.spawn(move || {
                    for ((x, y), z) in x.iter_mut().zip(y).zip(z) {
                        *x = y + 3.0 * z;
                    }
                });
            }
        });
        black_box(&b);
    });
    (
        16.0 * n as f64 / copy * 1e-9,
        24.0 * n as f64 / triad * 1e-9,
    )
}

struct Row {
    name: &'static str,
    poses_per_s: f64,
    work: Work,
    bytes: f64,
}

fn main() {
    // Criterion's harness passes `--bench`; nothing to parse.
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let model_name = cpuinfo("model name").unwrap_or_else(|| "unknown CPU".into());
    let mhz: f64 = cpuinfo("cpu MHz")
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN);
    let flags = cpuinfo("flags").unwrap_or_default();
    let has = |f: &str| flags.split_whitespace().any(|x| x == f);
    let simd_f64 = if has("avx512f") {
        8.0
    } else if has("avx") {
        4.0
    } else {
        2.0
    };
    let fma = if has("fma") { 2.0 } else { 1.0 };
    // AMD family 23 (Zen 1/Zen+) splits a 256-bit FMA into two 128-bit halves on its two FMA
    // pipes: one 256-bit FMA per cycle. Later cores and Intel's AVX2 cores issue two.
    let zen1 = cpuinfo("cpu family").as_deref() == Some("23")
        && cpuinfo("vendor_id").as_deref() == Some("AuthenticAMD")
        && cpuinfo("model").is_some_and(|m| m.parse::<u32>().is_ok_and(|m| m < 0x30));
    let fma_per_cycle = if zen1 { 1.0 } else { 2.0 };
    let peak_core = simd_f64 * fma * fma_per_cycle * mhz * 1e-3;
    println!("# Batch kernels against the machine's limit");
    println!(
        "machine: {model_name}, {cores} cores, {mhz:.0} MHz (/proc/cpuinfo), flags avx2={} fma={} avx512f={}",
        has("avx2"),
        has("fma"),
        has("avx512f")
    );
    println!(
        "SoA lanes: {SIMD_LANES} × f64, compiled for {} (select with RUSTFLAGS=\"-C target-feature=+avx2,+fma\")",
        simd_backend()
    );
    println!(
        "nominal peak: {simd_f64} f64 lanes × {fma} (FMA) × {fma_per_cycle} FMA/cycle{} × {:.3} GHz = {peak_core:.1} GFLOP/s per core, {:.1} GFLOP/s for {cores} cores",
        if zen1 { " (Zen 1: 2 × 128-bit pipes)" } else { "" },
        mhz * 1e-3,
        peak_core * cores as f64
    );
    let fma1 = (0..5).map(|_| fma_loop(20_000_000)).fold(0.0, f64::max);
    let fma_all = (0..3)
        .map(|_| {
            let t0 = Instant::now();
            std::thread::scope(|s| {
                for _ in 0..cores {
                    s.spawn(|| black_box(fma_loop(20_000_000)));
                }
            });
            (cores * 6 * 4 * 2 * 20_000_000) as f64 / t0.elapsed().as_secs_f64() * 1e-9
        })
        .fold(0.0, f64::max);
    println!(
        "measured FMA loop ({}): {fma1:.1} GFLOP/s on 1 core, {fma_all:.1} GFLOP/s on {cores} (best of 5 and 3)",
        if cfg!(target_feature = "fma") { "fused" } else { "mul + add" }
    );
    let peak = peak_core.max(fma1);
    let n = 1 << 23;
    let (copy1, triad1) = stream(1, n, 7);
    let (copy_all, triad_all) = stream(cores, n, 7);
    println!(
        "stream ({} MiB per array, best of 7): copy {copy1:.1} GB/s, triad {triad1:.1} GB/s on 1 core; copy {copy_all:.1}, triad {triad_all:.1} GB/s on {cores}",
        (n * 8) >> 20
    );
    let bw = triad1.max(copy1);
    println!(
        "per-core bound: {peak:.1} GFLOP/s (the larger of nominal and measured), {bw:.1} GB/s; machine balance {:.2} flop/B",
        peak / bw
    );

    let t = Table::reference();
    let poses: Vec<PoseRow> = seeded_offsets(6000, 1)
        .into_iter()
        .map(|d| t.home().offset(&d))
        .filter(|p| t.check_pose(p).is_ok())
        .take(4096)
        .map(|p| p.to_vector().into())
        .collect();
    let np = poses.len();
    let row = IkRow {
        lengths: Vector6::zeros(),
        crank_angles: [0.0; 3],
    };
    let mut ik = vec![Ok(row); np];
    let mut ikj = vec![
        Ok(IkJacobianRow {
            ik: row,
            jacobian: Matrix6::zeros(),
        });
        np
    ];
    let reps = 40;
    let per_s = |s: f64| np as f64 / s;
    let ik_scalar = per_s(best_cpu(reps, || {
        t.ik_batch(black_box(&poses), &mut ik).unwrap_or(())
    }));
    let ik_simd = per_s(best_cpu(reps, || {
        t.ik_batch_simd(black_box(&poses), &mut ik).unwrap_or(())
    }));
    let ikj_scalar = per_s(best_cpu(reps, || {
        t.ik_jacobian_batch(black_box(&poses), &mut ikj)
            .unwrap_or(())
    }));
    let ikj_simd = per_s(best_cpu(reps, || {
        t.ik_jacobian_batch_simd(black_box(&poses), &mut ikj)
            .unwrap_or(())
    }));
    // Both cores, rayon over chunks of 256 poses (wall time).
    let ik_simd_all = per_s(best_wall(reps, || {
        poses
            .par_chunks(256)
            .zip(ik.par_chunks_mut(256))
            .for_each(|(p, o)| t.ik_batch_simd(p, o).unwrap_or(()))
    }));
    // A memory-resident batch: 2²⁰ poses (48 MiB in, 80 MiB out), far beyond the caches.
    let big: Vec<PoseRow> = (0..1 << 20).map(|i| poses[i % np]).collect();
    let mut big_out = vec![Ok(row); big.len()];
    let ik_simd_big = big.len() as f64
        / best_cpu(5, || {
            t.ik_batch_simd(black_box(&big), &mut big_out).unwrap_or(())
        });
    drop((big, big_out));

    let d = model();
    let mut rng = shaketable_motion::profile::signal::Noise::new(11);
    let mut next = move || rng.uniform() * 2.0 - 1.0;
    let xd: Vec<PoseRow> = (0..np).map(|_| [(); 6].map(|_| next())).collect();
    let xdd: Vec<PoseRow> = (0..np)
        .map(|_| core::array::from_fn(|i| next() * if i < 3 { 10.0 } else { 20.0 }))
        .collect();
    let mut id = vec![Err(DynamicsError::NonFinite); np];
    let id_scalar = per_s(best_cpu(10, || {
        d.inverse_dynamics_batch(black_box(&poses), &xd, &xdd, &mut id)
            .unwrap_or(())
    }));
    let id_ok = id.iter().filter(|r| r.is_ok()).count();
    assert!(
        ik.iter().all(|r| r.is_ok()) && id_ok == np,
        "the timed poses must all be feasible"
    );

    let ik_bytes = (size_of::<PoseRow>() + size_of::<Result<IkRow, IkError>>()) as f64;
    let ikj_bytes = (size_of::<PoseRow>() + size_of::<Result<IkJacobianRow, IkError>>()) as f64;
    let id_bytes =
        (3 * size_of::<PoseRow>() + size_of::<Result<InverseDynamics, DynamicsError>>()) as f64;
    let rows = [
        Row {
            name: "batch IK, scalar (today)",
            poses_per_s: ik_scalar,
            work: IK,
            bytes: ik_bytes,
        },
        Row {
            name: "batch IK, SoA",
            poses_per_s: ik_simd,
            work: IK,
            bytes: ik_bytes,
        },
        Row {
            name: "batch IK, SoA, 2^20 poses",
            poses_per_s: ik_simd_big,
            work: IK,
            bytes: ik_bytes,
        },
        Row {
            name: "batch IK + J, scalar",
            poses_per_s: ikj_scalar,
            work: IK_J,
            bytes: ikj_bytes,
        },
        Row {
            name: "batch IK + J, SoA",
            poses_per_s: ikj_simd,
            work: IK_J,
            bytes: ikj_bytes,
        },
        Row {
            name: "batch inverse dynamics, scalar",
            poses_per_s: id_scalar,
            work: ID,
            bytes: id_bytes,
        },
    ];
    println!();
    println!(
        "{np} feasible poses per batch (seeded), one core, best of {reps} repeats of thread CPU time (ID: 10)"
    );
    println!(
        "| kernel | poses/s per core | ns/pose | flop/pose | div+sqrt/pose | B/pose | flop/B | bound | GFLOP/s | fraction of bound |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---|---:|---:|");
    for r in &rows {
        let w = r.work.flops();
        let ai = w / r.bytes;
        let (bound_name, bound) = if ai * bw < peak {
            ("memory", ai * bw)
        } else {
            ("compute", peak)
        };
        let gflops = w * r.poses_per_s * 1e-9;
        println!(
            "| {} | {:.3e} | {:.1} | {w:.0} | {:.0} | {:.0} | {ai:.1} | {bound_name} {bound:.1} GFLOP/s | {gflops:.2} | {:.1} % |",
            r.name,
            r.poses_per_s,
            1e9 / r.poses_per_s,
            r.work.divs_and_sqrts(),
            r.bytes,
            100.0 * gflops / bound
        );
    }
    println!(
        "batch IK, SoA on {cores} cores (rayon, 256-pose chunks, wall time): {ik_simd_all:.3e} poses/s ({:.1} % of the {cores}-core bound {:.1} GFLOP/s)",
        100.0 * IK.flops() * ik_simd_all * 1e-9 / (peak * cores as f64),
        peak * cores as f64
    );
    println!();
    let ratio = ik_simd / ik_scalar;
    let fraction = IK.flops() * ik_simd * 1e-9 / peak;
    let verdict = |ok: bool| if ok { "met" } else { "NOT met" };
    println!(
        "goal: SoA batch IK ≥ 4× today's batch IK per core: {ratio:.2}× — {}",
        verdict(ratio >= 4.0)
    );
    println!(
        "goal: SoA batch IK ≥ 25 % of the per-core bound (compute, {peak:.1} GFLOP/s): {:.1} % — {}",
        100.0 * fraction,
        verdict(fraction >= 0.25)
    );
    println!(
        "IK + J: SoA {:.2}× the scalar kernels; inverse dynamics: scalar only",
        ikj_simd / ikj_scalar
    );
}
