//! Shared helpers of the benchmarks: seeded inputs, so every run measures the same poses.

use shaketable_kinematics::Vector6;

/// `n` pose offsets from home inside the reference workspace, from a fixed seed (the
/// workspace's seeded [`Noise`](shaketable_motion::profile::signal::Noise)).
pub fn seeded_offsets(n: usize, seed: u64) -> Vec<Vector6> {
    let mut rng = shaketable_motion::profile::signal::Noise::new(seed);
    let mut next = move || rng.uniform() * 2.0 - 1.0;
    let scale = [0.15, 0.15, 0.3, 0.05, 0.05, 0.1];
    (0..n)
        .map(|_| Vector6::from_fn(|i, _| next() * scale[i]))
        .collect()
}

/// `n` seeded states (pose, rates, accelerations) inside `t`'s workspace: offsets scaled as
/// [`seeded_offsets`], rates up to 1 m/s and 1 rad/s, accelerations up to 10 m/s² and
/// 20 rad/s² (so the velocity-product terms matter). The dynamics benches and the peers use it.
pub fn seeded_states(
    t: &shaketable_kinematics::Table,
    n: usize,
    seed: u64,
) -> Vec<(shaketable_kinematics::Pose, Vector6, Vector6)> {
    let mut rng = shaketable_motion::profile::signal::Noise::new(seed);
    let mut next = move || rng.uniform() * 2.0 - 1.0;
    let scale = [0.15, 0.15, 0.3, 0.05, 0.05, 0.1];
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let d = Vector6::from_fn(|i, _| next() * scale[i]);
        let xd = Vector6::from_fn(|_, _| next());
        let xdd = Vector6::from_fn(|i, _| next() * if i < 3 { 10.0 } else { 20.0 });
        let p = t.home().offset(&d);
        if t.check_pose(&p).is_ok() {
            out.push((p, xd, xdd));
        }
    }
    out
}

/// The payload every dynamics bench carries: a 1 t box off-centre, so the platform's centre
/// of mass is not at P.
pub fn bench_payload() -> shaketable_dynamics::Payload {
    shaketable_dynamics::Payload::solid_box(
        1000.0,
        shaketable_kinematics::Vector3::new(1.2, 1.2, 0.6),
        shaketable_kinematics::Vector3::new(0.3, 0.0, 0.45),
    )
}

/// The reference table with [`bench_payload`].
pub fn bench_model() -> shaketable_dynamics::Dynamics {
    match shaketable_dynamics::Dynamics::with_payload(
        &shaketable_kinematics::Table::reference(),
        bench_payload(),
    ) {
        Ok(d) => d,
        Err(e) => panic!("reference model: {e}"),
    }
}

/// Criterion measurement of the calling thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`): what
/// one core spends on a kernel, unaffected by other processes taking turns on a shared
/// machine. Use it for single-threaded kernels; parallel speed-ups need wall time.
pub struct ThreadCpuTime;

/// The calling thread's CPU time, ns (0 if the clock cannot be read).
pub fn thread_cpu_ns() -> u64 {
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

/// A MIMO random controller on a synthetic, well-conditioned FRF (identity with a small
/// coupling) for 6 DOFs: flat 3–200 Hz at 1 kHz with `frame`-point frames, running at full
/// level (the schedule's first step is 0 dB). For the per-frame equalisation benchmark and
/// the jitter measurement.
pub fn equaliser(frame: usize) -> shaketable_vibration::random::RandomControl {
    use shaketable_motion::profile::signal::PsdTable;
    use shaketable_vibration::frf::Frf;
    use shaketable_vibration::levels::{LevelStep, Schedule};
    use shaketable_vibration::random::{RandomConfig, RandomControl};
    use shaketable_vibration::spectral::{CMatrix6, C};
    use shaketable_vibration::Tolerance;
    let fs = 1000.0;
    let h = CMatrix6::from_fn(|i, j| {
        if i == j {
            C::new(1.0, 0.1)
        } else {
            C::new(0.02, 0.01)
        }
    });
    let frf = Frf::constant(fs, frame, (1.0, 250.0), h);
    let psd = || {
        Some(PsdTable {
            points: vec![(3.0, 0.1), (200.0, 0.1)],
        })
    };
    let cfg = RandomConfig {
        frame,
        band: (3.0, 200.0),
        reference: [psd(), psd(), psd(), psd(), psd(), psd()],
        tolerance: Tolerance::default(),
        averaging_frames: 8,
        gain: 0.5,
        smoothing: 2,
        settle_frames: 4,
        limits: vec![],
        schedule: Schedule {
            steps: vec![LevelStep {
                db: 0.0,
                duration: 1.0e9,
            }],
            ramp_s: 1e-3,
            abort_ramp_s: 1.0,
        },
        seed: 1,
        matrix: Default::default(),
        shaping: Default::default(),
    };
    RandomControl::new(cfg, &frf, fs).unwrap_or_else(|e| panic!("{e}"))
}

/// One hop (frame/2 samples) of `rc`: drive out, the drive fed back as the response; the
/// last sample triggers the frame's analysis, equalisation update and (on the next call)
/// the next frame's synthesis.
pub fn equaliser_hop(rc: &mut shaketable_vibration::random::RandomControl, hop: usize) -> f64 {
    let mut acc = 0.0;
    for _ in 0..hop {
        let x = rc.next_drive();
        let _ = rc.observe(&x, &[]);
        acc += x[0];
    }
    acc
}
