//! Loop timing statistics: wake-up jitter and compute time in fixed-size histograms
//! (p50/p99/p99.9/max), overrun counting. Recording is real-time safe: no allocation, no lock.

/// Bins of 1 µs up to 2 ms, then of 100 µs up to 100 ms, then one overflow bin.
const FINE: usize = 2000;
const COARSE: usize = 980;
const BINS: usize = FINE + COARSE + 1;

/// A latency histogram in nanoseconds. `record` is real-time safe.
#[derive(Debug, Clone)]
pub struct Histogram {
    bins: Box<[u64; BINS]>,
    count: u64,
    max: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Histogram::new()
    }
}

impl Histogram {
    /// Empty; allocates its bins once (not real-time safe).
    pub fn new() -> Histogram {
        Histogram {
            bins: Box::new([0; BINS]),
            count: 0,
            max: 0,
        }
    }

    fn bin(ns: u64) -> usize {
        let us = (ns / 1000) as usize;
        if us < FINE {
            us
        } else {
            (FINE + (us - FINE) / 100).min(BINS - 1)
        }
    }

    fn bin_upper_ns(i: usize) -> u64 {
        if i < FINE {
            (i as u64 + 1) * 1000
        } else {
            (FINE as u64 + (i - FINE) as u64 * 100 + 100) * 1000
        }
    }

    /// Adds one sample. Real-time safe.
    /// The largest value recorded, ns (0 before any).
    pub fn max_ns(&self) -> u64 {
        self.max
    }

    pub fn record(&mut self, ns: u64) {
        if let Some(b) = self.bins.get_mut(Self::bin(ns)) {
            *b += 1;
        }
        self.count += 1;
        self.max = self.max.max(ns);
    }

    /// Samples recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Largest sample, ns.
    pub fn max(&self) -> u64 {
        self.max
    }

    /// The bins that hold a sample: `(lower edge, upper edge, count)`, edges in µs, in
    /// order (1 µs bins below 2 ms, 100 µs bins up to 100 ms, then the overflow bin, whose
    /// upper edge is the largest sample). For reports; not real-time safe (allocates).
    pub fn occupied_bins_us(&self) -> Vec<(f64, f64, u64)> {
        let mut v = Vec::new();
        let mut lower = 0u64;
        for (i, n) in self.bins.iter().enumerate() {
            let upper = if i + 1 == BINS {
                self.max.max(lower)
            } else {
                Self::bin_upper_ns(i)
            };
            if *n > 0 {
                v.push((lower as f64 / 1e3, upper as f64 / 1e3, *n));
            }
            lower = upper;
        }
        v
    }

    /// Upper edge of the bin holding quantile `q` (0…1), ns (1 µs resolution below 2 ms),
    /// never above the maximum.
    fn quantile(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let want = ((q * self.count as f64).ceil() as u64).clamp(1, self.count);
        let mut seen = 0;
        for (i, n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= want {
                return Self::bin_upper_ns(i).min(self.max);
            }
        }
        self.max
    }

    /// p50, p99, p99.9 and max in µs.
    pub fn summary_us(&self) -> [f64; 4] {
        [
            self.quantile(0.5) as f64 / 1e3,
            self.quantile(0.99) as f64 / 1e3,
            self.quantile(0.999) as f64 / 1e3,
            self.max as f64 / 1e3,
        ]
    }
}

/// Timing of the whole run.
#[derive(Debug, Clone, Default)]
pub struct LoopTiming {
    /// Wake-up lateness after each absolute deadline, ns.
    pub(crate) jitter: Histogram,
    /// Wake-up to commands sent, ns.
    pub(crate) compute: Histogram,
    /// The cycle's own work on CLOCK_MONOTONIC, ns, without the simulated nodes' (recorded
    /// only by loops on a simulated clock, `Runtime::with_wall_compute`).
    pub(crate) wall_compute: Histogram,
    /// Measured period between wake-ups, ns.
    pub(crate) period: Histogram,
    /// Cycles whose work ran past the next deadline: seen by the cycle itself (its commands
    /// went out after it), or by the next one (the driver skipped a deadline in between).
    pub overruns: u64,
    /// Cycles run.
    pub cycles: u64,
}

impl LoopTiming {
    /// The histograms a report draws: `(name, histogram)` for the wake-up jitter, the cycle
    /// time, the real-clock compute time of a simulated-clock loop and the measured period.
    pub fn histograms(&self) -> [(&'static str, &Histogram); 4] {
        [
            ("wake-up jitter", &self.jitter),
            ("cycle time (wake-up to commands sent)", &self.compute),
            (
                "compute (CLOCK_MONOTONIC, simulated drives excluded)",
                &self.wall_compute,
            ),
            ("measured period", &self.period),
        ]
    }

    /// One line for reports. A histogram that saw only zeros was taken on a simulated clock
    /// (`shaketable simulate` without `--realtime` advances time by hand), so it reads
    /// "not measured" rather than a misleading 0 µs; the compute time measured on the real
    /// clock follows when there is one.
    pub fn describe(&self) -> String {
        let mut s = format!(
            "cycles {}  overruns {}  wake-up jitter p50/p99/p99.9/max {}  cycle time p50/p99/p99.9/max {}",
            self.cycles,
            self.overruns,
            quantiles(&self.jitter),
            quantiles(&self.compute)
        );
        if self.wall_compute.count() > 0 {
            s.push_str(&format!(
                "  compute (CLOCK_MONOTONIC, simulated drives excluded) p50/p99/p99.9/max {}",
                quantiles(&self.wall_compute)
            ));
        }
        s
    }
}

fn quantiles(h: &Histogram) -> String {
    if h.max() == 0 {
        return String::from("not measured (simulated clock)");
    }
    let q = h.summary_us();
    format!("{:.1}/{:.1}/{:.1}/{:.1} µs", q[0], q[1], q[2], q[3])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_a_uniform_sample() {
        let mut h = Histogram::new();
        for us in 1..=1000u64 {
            h.record(us * 1000 - 500);
        }
        assert_eq!(h.quantile(0.5), 500_000);
        assert_eq!(h.quantile(0.99), 990_000);
        assert_eq!(h.max(), 999_500);
        assert_eq!(h.quantile(1.0), 999_500);
        let t = LoopTiming {
            jitter: h.clone(),
            ..LoopTiming::default()
        };
        let line = t.describe();
        assert!(line.contains("500.0/990.0/999.0/999.5 µs"), "{line}");
        assert!(
            line.contains("cycle time p50/p99/p99.9/max not measured"),
            "{line}"
        );
    }

    #[test]
    fn the_real_clock_compute_follows_a_simulated_clock_cycle_time() {
        let mut t = LoopTiming::default();
        t.compute.record(0);
        assert!(!t.describe().contains("CLOCK_MONOTONIC"));
        t.wall_compute.record(12_500);
        t.wall_compute.record(40_200);
        let line = t.describe();
        assert!(
            line.contains("cycle time p50/p99/p99.9/max not measured (simulated clock)"),
            "{line}"
        );
        assert!(
            line.contains(
                "compute (CLOCK_MONOTONIC, simulated drives excluded) p50/p99/p99.9/max 13.0/40.2/40.2/40.2 µs"
            ),
            "{line}"
        );
    }

    #[test]
    fn occupied_bins_hold_every_sample_between_their_edges() {
        let mut h = Histogram::new();
        for ns in [500, 999, 1_000, 2_500_000, 2_599_999, 250_000_000] {
            h.record(ns);
        }
        let b = h.occupied_bins_us();
        assert_eq!(
            b,
            vec![
                (0.0, 1.0, 2),
                (1.0, 2.0, 1),
                (2500.0, 2600.0, 2),
                (100_000.0, 250_000.0, 1)
            ]
        );
        assert_eq!(b.iter().map(|x| x.2).sum::<u64>(), h.count());
    }

    #[test]
    fn large_samples_land_in_coarse_bins_and_overflow() {
        let mut h = Histogram::new();
        h.record(5_000_000);
        h.record(1_000_000_000);
        assert_eq!(h.count(), 2);
        assert_eq!(h.max(), 1_000_000_000);
        assert!(h.quantile(0.5) >= 5_000_000 && h.quantile(0.5) <= 5_100_000);
    }
}
