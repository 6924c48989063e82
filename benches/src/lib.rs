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
