//! Shared helpers of the benchmarks: seeded inputs, so every run measures the same poses.

use shaketable_kinematics::Vector6;

/// `n` pose offsets from home inside the reference workspace, from a fixed seed (SplitMix64).
pub fn seeded_offsets(n: usize, seed: u64) -> Vec<Vector6> {
    let mut s = seed;
    let mut next = move || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let scale = [0.15, 0.15, 0.3, 0.05, 0.05, 0.1];
    (0..n)
        .map(|_| Vector6::from_fn(|i, _| next() * scale[i]))
        .collect()
}

/// Criterion measurement of the calling thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`): what
/// one core spends on a kernel, unaffected by other processes taking turns on a shared
/// machine. Use it for single-threaded kernels; parallel speed-ups need wall time.
pub struct ThreadCpuTime;

fn thread_cpu_ns() -> u64 {
    use nix::time::{clock_gettime, ClockId};
    clock_gettime(ClockId::CLOCK_THREAD_CPUTIME_ID)
        .map(|t| t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64)
        .unwrap_or(0)
}

impl criterion::measurement::Measurement for ThreadCpuTime {
    type Intermediate = u64;
    type Value = u64;

    fn start(&self) -> u64 {
        thread_cpu_ns()
    }
    fn end(&self, i: u64) -> u64 {
        thread_cpu_ns().saturating_sub(i)
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, v: &u64) -> f64 {
        *v as f64
    }
    fn formatter(&self) -> &dyn criterion::measurement::ValueFormatter {
        &CpuNanos
    }
}

/// Formats nanoseconds of CPU time with SI prefixes, like criterion's wall-time formatter.
struct CpuNanos;

impl criterion::measurement::ValueFormatter for CpuNanos {
    fn scale_values(&self, ns: f64, values: &mut [f64]) -> &'static str {
        let (factor, unit) = if ns < 1e3 {
            (1.0, "ns cpu")
        } else if ns < 1e6 {
            (1e-3, "µs cpu")
        } else if ns < 1e9 {
            (1e-6, "ms cpu")
        } else {
            (1e-9, "s cpu")
        };
        for v in values {
            *v *= factor;
        }
        unit
    }

    fn scale_throughputs(
        &self,
        ns: f64,
        throughput: &criterion::Throughput,
        values: &mut [f64],
    ) -> &'static str {
        let per = match *throughput {
            criterion::Throughput::Elements(n)
            | criterion::Throughput::ElementsAndBytes { elements: n, .. } => n as f64,
            criterion::Throughput::Bytes(n) | criterion::Throughput::BytesDecimal(n) => n as f64,
            criterion::Throughput::Bits(n) => n as f64,
        };
        let rate = per * 1e9 / ns.max(1e-9);
        let (factor, unit) = if rate >= 1e6 {
            (1e-6, "M/s cpu")
        } else if rate >= 1e3 {
            (1e-3, "K/s cpu")
        } else {
            (1.0, "/s cpu")
        };
        for v in values {
            *v = per * 1e9 / v.max(1e-9) * factor;
        }
        unit
    }

    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}
