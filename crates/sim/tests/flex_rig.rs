//! The flexible platform as the vibration controller sees it: a bending mode kicked on the
//! simulated rig decays in the array-reconstructed control acceleration at the configured
//! frequency and damping (an AR(2) fit of the rig's own output); the twist mode, which the
//! four-corner array cannot tell from nothing, stays below the noise; and the array's
//! noise reaches the control point with the density stated.

use shaketable_sim::rig::{SimRig, SimRigConfig};
use shaketable_sim::CHANNEL_NOISE_DENSITY;
use shaketable_vibration::rig::Rig;

/// ω_n (Hz) and ζ of a sampled free decay: x[n+1] = c1 x[n] + c2 x[n−1] by least squares,
/// poles e^{(−ζω ± jω_d) T}.
fn prony(x: &[f64], dt: f64) -> (f64, f64) {
    let (mut s11, mut s12, mut s22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for w in x.windows(3) {
        s11 += w[1] * w[1];
        s12 += w[1] * w[0];
        s22 += w[0] * w[0];
        b1 += w[2] * w[1];
        b2 += w[2] * w[0];
    }
    let det = s11 * s22 - s12 * s12;
    let c1 = (b1 * s22 - b2 * s12) / det;
    let c2 = (s11 * b2 - s12 * b1) / det;
    let r = (-c2).sqrt();
    let theta = (c1 / (2.0 * r)).acos();
    let (sigma, wd) = (-r.ln() / dt, theta / dt);
    let wn = (sigma * sigma + wd * wd).sqrt();
    (wn / (2.0 * std::f64::consts::PI), sigma / wn)
}

fn settled_rig() -> SimRig {
    let mut rig = SimRig::new(&SimRigConfig::reference().unwrap()).unwrap();
    for _ in 0..500 {
        rig.step(&[0.0; 6]).unwrap();
    }
    rig
}

#[test]
fn a_kicked_bending_mode_decays_in_the_control_signal_at_its_frequency_and_damping() {
    let mut rig = settled_rig();
    let (f_cfg, z_cfg) = {
        let m = rig.flex_mut().modes().next().unwrap();
        (m.frequency, m.damping)
    };
    // 0.1 mm at the shape's unit point: q̈ ≈ 20 m/s², the corners' φ = 0.84 of it, three
    // orders above the reconstructed z's 0.01 m/s² noise.
    assert!(rig.flex_mut().kick(0, 1e-4));
    let dt = 1.0 / rig.rate();
    let z: Vec<f64> = (0..300)
        .map(|_| rig.step(&[0.0; 6]).unwrap().control[2])
        .collect();
    let peak = z.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(
        peak > 10.0,
        "the mode does not reach the control signal: {peak}"
    );
    let (f, zeta) = prony(&z, dt);
    assert!((f / f_cfg - 1.0).abs() < 0.01, "{f} Hz vs {f_cfg} Hz");
    assert!((zeta / z_cfg - 1.0).abs() < 0.10, "ζ {zeta} vs {z_cfg}");
}

#[test]
fn the_corner_array_does_not_see_the_twist_mode() {
    let mut rig = settled_rig();
    assert!(rig.flex_mut().kick(2, 1e-4));
    let mut worst: f64 = 0.0;
    for _ in 0..200 {
        let c = rig.step(&[0.0; 6]).unwrap().control;
        worst = worst.max(c[2].abs());
    }
    // q̈ ≈ 52 m/s² at the corners, φ = ±0.89 in a (+, −, +, −) pattern that no rigid motion
    // has: the least-squares fit leaves it in the residual. The reconstructed z keeps only
    // its noise (0.01 m/s² RMS, under 0.06 in 200 samples) and the misalignment's share.
    assert!(worst < 0.3, "twist leaks into z: {worst}");
}

#[test]
fn the_array_noise_reaches_the_control_point_at_the_stated_density() {
    // Two rigs on the same seed, one with noiseless channels: the table's own motion at
    // rest (about as large as the noise, and resonating in the bending modes) is the same
    // in both, so their difference is the reconstructed channel noise alone.
    let mut quiet_cfg = SimRigConfig::reference().unwrap();
    quiet_cfg.channel_noise_density = 0.0;
    let mut noisy = SimRig::new(&SimRigConfig::reference().unwrap()).unwrap();
    let mut quiet = SimRig::new(&quiet_cfg).unwrap();
    let n = 4000;
    let mut sum2 = 0.0;
    for _ in 0..n {
        let a = noisy.step(&[0.0; 6]).unwrap().control[2];
        let b = quiet.step(&[0.0; 6]).unwrap().control[2];
        sum2 += (a - b).powi(2);
    }
    let rms = (sum2 / n as f64).sqrt();
    // Four z channels average: σ_ch / 2, σ_ch = density · √(fs/2). 4000 samples: the RMS
    // estimate's own spread is 1.1 %.
    let expected = CHANNEL_NOISE_DENSITY * (noisy.rate() / 2.0).sqrt() / 2.0;
    assert!((rms / expected - 1.0).abs() < 0.05, "{rms} vs {expected}");
}
