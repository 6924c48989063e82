//! The SoA batch kernels against the scalar kernel: same values to 1e-12 (relative; crank
//! angles relative to max(|θ|, 1 rad), Jacobian entries to their row's largest) on random poses
//! inside, across and at the edges of the workspace, the same error for every infeasible or
//! non-finite pose, and the length check.

use shaketable_kinematics::batch::{simd_backend, BatchLengthMismatch, SIMD_LANES};
use shaketable_kinematics::{IkError, IkJacobianRow, IkRow, PoseRow, Table};

const REL: f64 = 1e-12;

/// SplitMix64: a seeded, dependency-free source of uniform numbers for the pose sets.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, half: f64) -> f64 {
        half * (2.0 * self.next() - 1.0)
    }
}

/// Half-widths of a box around home larger than the workspace on every axis, so a good share
/// of its poses are infeasible for each of the reasons IK reports.
const WIDE_BOX: [f64; 6] = [0.45, 0.45, 0.8, 0.35, 0.35, 0.6];

fn home(t: &Table) -> PoseRow {
    let h = t.home().to_vector();
    [h[0], h[1], h[2], h[3], h[4], h[5]]
}

fn offset(h: &PoseRow, d: &[f64; 6], s: f64) -> PoseRow {
    core::array::from_fn(|j| h[j] + s * d[j])
}

/// Random poses in [`WIDE_BOX`], poses at the workspace edge along random directions (the
/// feasibility boundary bisected to 1e-15 of the step, then stepped by ±1e-13…±1e-5 of it),
/// and non-finite poses (NaN, ±∞ in each coordinate).
fn pose_set(t: &Table, n_random: usize, n_edges: usize, seed: u64) -> Vec<PoseRow> {
    let mut rng = Rng(seed);
    let h = home(t);
    let mut poses = Vec::new();
    for _ in 0..n_random {
        let d: [f64; 6] = core::array::from_fn(|j| rng.range(WIDE_BOX[j]));
        poses.push(offset(&h, &d, 1.0));
    }
    let feasible = |p: &PoseRow| t.ik(&shaketable_kinematics::Pose::from_array(*p)).is_ok();
    for _ in 0..n_edges {
        let d: [f64; 6] = core::array::from_fn(|j| rng.range(WIDE_BOX[j]));
        let (mut lo, mut hi) = (0.0, 1.0);
        if !feasible(&offset(&h, &d, lo)) || feasible(&offset(&h, &d, hi)) {
            continue;
        }
        while hi - lo > 1e-15 {
            let mid = 0.5 * (lo + hi);
            if feasible(&offset(&h, &d, mid)) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        for step in [0.0, 1e-13, 1e-11, 1e-9, 1e-7, 1e-5] {
            poses.push(offset(&h, &d, lo - step));
            poses.push(offset(&h, &d, hi + step));
        }
    }
    for j in 0..6 {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut p = h;
            p[j] = bad;
            poses.push(p);
        }
    }
    // Not a multiple of the lane count: the scalar tail is exercised too.
    if poses.len() % SIMD_LANES == 0 {
        poses.push(h);
    }
    poses
}

fn close(a: f64, b: f64, scale: f64) -> bool {
    (a - b).abs() <= REL * scale
}

/// Compares one pose's results; returns whether it was feasible.
fn same_ik(
    i: usize,
    p: &PoseRow,
    s: &Result<IkRow, IkError>,
    v: &Result<IkRow, IkError>,
    worst: &mut f64,
) -> bool {
    match (s, v) {
        (Ok(s), Ok(v)) => {
            for k in 0..6 {
                let (a, b) = (s.lengths[k], v.lengths[k]);
                let scale = a.abs().max(b.abs());
                *worst = worst.max((a - b).abs() / scale);
                assert!(close(a, b, scale), "pose {i} {p:?}: length {k} {a} vs {b}");
            }
            for k in 0..3 {
                let (a, b) = (s.crank_angles[k], v.crank_angles[k]);
                // Relative above 1 rad, 1e-12 rad below: near θ = 0 the angle is a difference
                // of O(1) terms (sin θ ∝ B·C + σ·A·√(ρ² − C²)), so both kernels carry
                // ~5e-16 rad of rounding there whatever θ's size.
                let scale = a.abs().max(b.abs()).max(1.0);
                *worst = worst.max((a - b).abs() / scale);
                assert!(close(a, b, scale), "pose {i} {p:?}: crank {k} {a} vs {b}");
            }
            true
        }
        (Err(s), Err(v)) => {
            assert_eq!(format!("{s:?}"), format!("{v:?}"), "pose {i} {p:?}");
            false
        }
        _ => panic!("pose {i} {p:?}: scalar {s:?} but SoA {v:?}"),
    }
}

#[test]
fn soa_ik_agrees_with_the_scalar_kernel_inside_across_and_at_the_edges_of_the_workspace() {
    let t = Table::reference();
    let poses = pose_set(&t, 20_000, 400, 17);
    let mut scalar = vec![Ok(IkRow::default_nan()); poses.len()];
    let mut soa = scalar.clone();
    t.ik_batch(&poses, &mut scalar).unwrap();
    t.ik_batch_simd(&poses, &mut soa).unwrap();
    let mut worst = 0.0f64;
    let mut feasible = 0;
    let mut kinds = std::collections::BTreeSet::new();
    for (i, ((p, s), v)) in poses.iter().zip(&scalar).zip(&soa).enumerate() {
        if same_ik(i, p, s, v, &mut worst) {
            feasible += 1;
        }
        if let Err(e) = s {
            kinds.insert(
                format!("{:?}", e.kind)
                    .split([' ', '{'])
                    .next()
                    .unwrap()
                    .to_string(),
            );
        }
    }
    println!(
        "{} poses ({} feasible), backend {}, worst relative disagreement {worst:.2e}, errors seen {kinds:?}",
        poses.len(),
        feasible,
        simd_backend()
    );
    // The set must hold both kinds of pose in quantity, and every kind of failure IK reports
    // for this table, or the test checks less than it says.
    assert!(feasible > 2_000 && poses.len() - feasible > 2_000);
    for kind in ["StrokeExceeded", "CrankAngleOutOfRange", "NonFinitePose"] {
        assert!(kinds.contains(kind), "no {kind} pose in the set: {kinds:?}");
    }
}

#[test]
fn soa_ik_plus_jacobian_agrees_with_the_scalar_kernels() {
    let t = Table::reference();
    let poses = pose_set(&t, 8_000, 200, 29);
    let nan = IkJacobianRow {
        ik: IkRow::default_nan(),
        jacobian: shaketable_kinematics::Matrix6::from_element(f64::NAN),
    };
    let mut scalar = vec![Ok(nan); poses.len()];
    let mut soa = scalar.clone();
    t.ik_jacobian_batch(&poses, &mut scalar).unwrap();
    t.ik_jacobian_batch_simd(&poses, &mut soa).unwrap();
    let mut worst = 0.0f64;
    let mut feasible = 0;
    for (i, ((p, s), v)) in poses.iter().zip(&scalar).zip(&soa).enumerate() {
        let ik = |r: &Result<IkJacobianRow, IkError>| r.map(|r| r.ik);
        if !same_ik(i, p, &ik(s), &ik(v), &mut worst) {
            continue;
        }
        feasible += 1;
        let (js, jv) = (s.unwrap().jacobian, v.unwrap().jacobian);
        // Relative to the row's largest entry: single entries of J can be zero by symmetry.
        for r in 0..6 {
            let scale = js.row(r).amax().max(jv.row(r).amax());
            for c in 0..6 {
                let (a, b) = (js[(r, c)], jv[(r, c)]);
                worst = worst.max((a - b).abs() / scale);
                assert!(close(a, b, scale), "pose {i} {p:?}: J[{r},{c}] {a} vs {b}");
            }
        }
    }
    println!(
        "{} poses ({feasible} feasible), worst relative disagreement {worst:.2e}",
        poses.len()
    );
    assert!(feasible > 1_000 && poses.len() - feasible > 1_000);
}

#[test]
fn soa_lanes_solve_feasible_poses_themselves_and_hand_only_edges_to_the_scalar_kernel() {
    let t = Table::reference();
    // (lanes used, feasible poses handed back, feasible poses) over a pose set.
    let tally = |poses: &[PoseRow]| {
        let (mut lanes, mut handed_back, mut feasible) = (0, 0, 0);
        for g in poses.chunks_exact(SIMD_LANES) {
            let g: &[PoseRow; SIMD_LANES] = g.try_into().unwrap();
            let solved = t.soa_lanes_solved(g);
            for (l, p) in g.iter().enumerate() {
                let ok = t.ik(&shaketable_kinematics::Pose::from_array(*p)).is_ok();
                let in_lane = solved & (1 << l) != 0;
                // A lane never claims a pose the scalar kernel rejects.
                assert!(ok || !in_lane, "lane {l} solved infeasible pose {p:?}");
                feasible += ok as usize;
                lanes += in_lane as usize;
                handed_back += (ok && !in_lane) as usize;
            }
        }
        (lanes, handed_back, feasible)
    };
    // Random poses: none lies within SIMD_MARGIN of a limit, so every feasible one is solved
    // in its lane.
    let (lanes, handed_back, feasible) = tally(&pose_set(&t, 16_000, 0, 5));
    println!("random: {feasible} feasible, {lanes} in lanes, {handed_back} handed back");
    assert!(feasible > 500 && lanes == feasible && handed_back == 0);
    // Edge poses: those within the margin go back to the scalar kernel, the rest stay.
    let (lanes, handed_back, feasible) = tally(&pose_set(&t, 0, 200, 7));
    println!("edges: {feasible} feasible, {lanes} in lanes, {handed_back} handed back");
    assert!(lanes > 0 && handed_back > 0);
}

#[test]
fn a_poses_soa_result_does_not_depend_on_its_place_in_the_batch() {
    let t = Table::reference();
    // 4k + 3 poses: reversed, every pose changes lane and the tail holds other poses.
    let mut poses = pose_set(&t, 1_000, 20, 41);
    while poses.len() % SIMD_LANES != 3 {
        poses.push(home(&t));
    }
    let rev: Vec<PoseRow> = poses.iter().rev().copied().collect();
    let mut a = vec![Ok(IkRow::default_nan()); poses.len()];
    let mut b = a.clone();
    t.ik_batch_simd(&poses, &mut a).unwrap();
    t.ik_batch_simd(&rev, &mut b).unwrap();
    for (i, (x, y)) in a.iter().zip(b.iter().rev()).enumerate() {
        // Bit for bit (Debug prints every f64 exactly, NaN included).
        assert_eq!(
            format!("{x:?}"),
            format!("{y:?}"),
            "pose {i} {:?}",
            poses[i]
        );
    }
}

#[test]
fn batch_kernels_reject_an_output_of_the_wrong_length() {
    let t = Table::reference();
    let poses = vec![home(&t); 5];
    let mut out = vec![Ok(IkRow::default_nan()); 4];
    let want = Err(BatchLengthMismatch { poses: 5, out: 4 });
    assert_eq!(t.ik_batch(&poses, &mut out), want);
    assert_eq!(t.ik_batch_simd(&poses, &mut out), want);
    let row = IkJacobianRow {
        ik: IkRow::default_nan(),
        jacobian: shaketable_kinematics::Matrix6::zeros(),
    };
    let mut out = vec![Ok(row); 6];
    let want = Err(BatchLengthMismatch { poses: 5, out: 6 });
    assert_eq!(t.ik_jacobian_batch(&poses, &mut out), want);
    assert_eq!(t.ik_jacobian_batch_simd(&poses, &mut out), want);
}

trait NanRow {
    fn default_nan() -> Self;
}

impl NanRow for IkRow {
    fn default_nan() -> Self {
        IkRow {
            lengths: shaketable_kinematics::Vector6::from_element(f64::NAN),
            crank_angles: [f64::NAN; 3],
        }
    }
}

#[test]
fn far_out_angles_get_the_scalar_kernels_verdict_and_values() {
    // Python's property test fed the batch NumPy's nan_to_num of ±inf (±1.8e308 rad): the
    // vector sin_cos is not libm's far from zero, so such lanes go to the scalar kernel.
    let t = Table::reference();
    let h = home(&t);
    let mut poses = Vec::new();
    for a in [
        1.0e308,
        -1.7e308,
        1.0e6,
        -3.0e4,
        13.0,
        4.0 * core::f64::consts::PI + 1e-9,
    ] {
        for j in 3..6 {
            let mut p = h;
            p[j] = a;
            poses.push(p);
        }
    }
    let mut scalar = vec![Ok(IkRow::default_nan()); poses.len()];
    let mut soa = scalar.clone();
    t.ik_batch(&poses, &mut scalar).unwrap();
    t.ik_batch_simd(&poses, &mut soa).unwrap();
    for (i, ((p, s), v)) in poses.iter().zip(&scalar).zip(&soa).enumerate() {
        // The same path, so the same bits, not only the same verdict.
        assert_eq!(format!("{s:?}"), format!("{v:?}"), "pose {i} {p:?}");
    }
}
