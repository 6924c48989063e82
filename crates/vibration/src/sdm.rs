//! The reference spectral density matrix (SDM) of a MIMO random test: per-DOF PSDs (the
//! [`crate::random::RandomConfig::reference`] tables) plus, per DOF pair, coherence and
//! phase profiles; its positive semi-definite check line by line; its factorisation for
//! drive synthesis; a measured record turned into an SDM by Welch's method; and the
//! statistical degrees of freedom of the Welch and exponential averages the controller
//! reports.
//!
//! Conventions: the coherence of a pair is the ordinary coherence γ²_ij = |G_ij|² / (G_ii
//! G_jj), in [0, 1]; the phase φ_ij is the angle of G_ij (j's lag behind i is −φ). The
//! reference cross-spectrum is G_ij = γ_ij √(G_ii G_jj) e^{jφ_ij}. Everything the controller
//! touches per frame works on the *normalised* matrix C = D⁻¹ G D⁻¹ (D = diag √G_ii, unit
//! diagonal, C_ij = γ_ij e^{jφ_ij}): G is positive semi-definite exactly when C is, and C
//! does not change with the level, the equalisation gains or the notches.

use crate::spectral::{hann, CMatrix6, C};
use crate::DOF_NAMES;
use shaketable_kinematics::nalgebra::SymmetricEigen;
use shaketable_motion::profile::signal::PsdTable;

/// Most DOF pairs (every pair of six DOFs once).
pub const MAX_PAIRS: usize = 15;

/// Smallest eigenvalue of the normalised matrix still taken as positive semi-definite
/// (rounding of a coherence of exactly 1).
pub const PSD_TOLERANCE: f64 = 1e-9;

/// Reference coherence below which a pair's phase is not checked: the phase of a weak
/// correlation is not estimable (its standard deviation √((1−γ²)/(2 n_d γ²)) rad exceeds 40°
/// at γ² = 0.1 with 16 averages).
pub const MIN_PHASE_COHERENCE: f64 = 0.1;

/// Breakpoints [[Hz, value]] interpolated linearly in frequency.
#[derive(Clone, Debug, PartialEq)]
pub struct Breakpoints {
    /// (Hz, value), frequencies increasing.
    pub points: Vec<(f64, f64)>,
}

impl Breakpoints {
    /// The value at `f`, `None` outside the first and last breakpoint.
    pub fn at(&self, f: f64) -> Option<f64> {
        let (first, last) = (self.points.first()?, self.points.last()?);
        if f < first.0 || f > last.0 {
            return None;
        }
        for w in self.points.windows(2) {
            if let [(f0, v0), (f1, v1)] = w {
                if f <= *f1 {
                    let t = if f1 > f0 { (f - f0) / (f1 - f0) } else { 0.0 };
                    return Some(v0 + t * (v1 - v0));
                }
            }
        }
        Some(last.1)
    }

    /// The value at `f`, held at the first or last breakpoint outside them.
    pub fn held(&self, f: f64) -> f64 {
        match (self.points.first(), self.points.last()) {
            (Some(a), _) if f <= a.0 => a.1,
            (_, Some(b)) if f >= b.0 => b.1,
            _ => self.at(f).unwrap_or(0.0),
        }
    }
}

/// The coherence and phase of one DOF pair of the reference SDM.
#[derive(Clone, Debug, PartialEq)]
pub struct PairReference {
    /// First DOF (0…5).
    pub a: usize,
    /// Second DOF (0…5, ≠ a).
    pub b: usize,
    /// Ordinary coherence γ² in [0, 1]; 0 (uncorrelated) outside its breakpoints.
    pub coherence: Breakpoints,
    /// Phase of G_ab, degrees; held at the first or last breakpoint outside them.
    pub phase_deg: Breakpoints,
}

impl PairReference {
    /// (γ², φ in radians) at `f`.
    pub fn at(&self, f: f64) -> (f64, f64) {
        let g2 = self.coherence.at(f).unwrap_or(0.0).clamp(0.0, 1.0);
        (g2, self.phase_deg.held(f).to_radians())
    }

    /// "z–pitch".
    pub fn name(&self) -> String {
        pair_name(self.a, self.b)
    }
}

/// "z–pitch" for DOFs `a`, `b`.
pub fn pair_name(a: usize, b: usize) -> String {
    format!(
        "{}–{}",
        DOF_NAMES.get(a).copied().unwrap_or("?"),
        DOF_NAMES.get(b).copied().unwrap_or("?")
    )
}

/// Tolerances and abort limits of the pairs' coherence and phase.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairTolerance {
    /// Warning band of |γ̂² − γ²_ref|.
    pub coherence_warning: f64,
    /// Abort band of |γ̂² − γ²_ref|.
    pub coherence_abort: f64,
    /// Warning band of the phase error, degrees (lines with γ²_ref ≥ [`MIN_PHASE_COHERENCE`]).
    pub phase_warning_deg: f64,
    /// Abort band of the phase error, degrees.
    pub phase_abort_deg: f64,
}

impl Default for PairTolerance {
    fn default() -> Self {
        Self {
            coherence_warning: 0.1,
            coherence_abort: 0.3,
            phase_warning_deg: 10.0,
            phase_abort_deg: 30.0,
        }
    }
}

/// The cross-spectral part of a random test's reference.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceMatrix {
    /// The specified pairs (at most [`MAX_PAIRS`], each pair once); every other pair is
    /// uncorrelated. Empty: the reference is diagonal and so is the drive synthesis.
    pub pairs: Vec<PairReference>,
    /// Their tolerances.
    pub tolerance: PairTolerance,
    /// Gain of the cross-spectrum equalisation (0, 1].
    pub gain: f64,
}

impl Default for ReferenceMatrix {
    fn default() -> Self {
        Self {
            pairs: Vec::new(),
            tolerance: PairTolerance::default(),
            gain: 0.3,
        }
    }
}

/// Where a reference SDM is not positive semi-definite: adding pair `pair` (its index in
/// the list) to the pairs before it breaks it at `frequency`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NotPsd {
    /// Index of the pair.
    pub pair: usize,
    /// First DOF of the pair.
    pub a: usize,
    /// Second DOF of the pair.
    pub b: usize,
    /// Line frequency, Hz.
    pub frequency: f64,
    /// Smallest eigenvalue of the normalised matrix there.
    pub eigenvalue: f64,
}

/// The normalised reference C (unit diagonal) at `f` from the first `upto` pairs; DOFs
/// not `active` keep a unit diagonal and no correlation. Allocation-free.
pub fn normalised(pairs: &[PairReference], upto: usize, active: &[bool; 6], f: f64) -> CMatrix6 {
    let mut c = CMatrix6::identity();
    for p in pairs.iter().take(upto) {
        if !(active.get(p.a) == Some(&true) && active.get(p.b) == Some(&true)) {
            continue;
        }
        let (g2, phi) = p.at(f);
        let v = C::from_polar(g2.sqrt(), phi);
        if let Some(e) = c.get_mut((p.a, p.b)) {
            *e = v;
        }
        if let Some(e) = c.get_mut((p.b, p.a)) {
            *e = v.conj();
        }
    }
    c
}

/// Eigen-decomposition of a Hermitian 6×6 matrix (`None` when it does not converge, e.g. on
/// a non-finite entry). Allocation-free (fixed-size).
fn eigen(m: &CMatrix6) -> Option<SymmetricEigen<C, shaketable_kinematics::nalgebra::U6>> {
    if !m.iter().all(|c| c.re.is_finite() && c.im.is_finite()) {
        return None;
    }
    SymmetricEigen::try_new(*m, 1e-14, 1000)
}

/// Smallest eigenvalue of a Hermitian matrix (−∞ when it cannot be computed).
pub fn min_eigenvalue(m: &CMatrix6) -> f64 {
    eigen(m).map_or(f64::NEG_INFINITY, |e| e.eigenvalues.min())
}

/// Checks the reference SDM at every line frequency in `lines`: the first line where the
/// normalised matrix has an eigenvalue below −[`PSD_TOLERANCE`], and the pair that breaks it
/// (the first pair whose addition to the ones before it makes the matrix indefinite).
pub fn check_psd(
    pairs: &[PairReference],
    active: &[bool; 6],
    lines: impl Iterator<Item = f64>,
) -> Result<(), NotPsd> {
    if pairs.is_empty() {
        return Ok(());
    }
    for f in lines {
        let full = min_eigenvalue(&normalised(pairs, pairs.len(), active, f));
        if full >= -PSD_TOLERANCE {
            continue;
        }
        for (i, p) in pairs.iter().enumerate() {
            let e = min_eigenvalue(&normalised(pairs, i + 1, active, f));
            if e < -PSD_TOLERANCE {
                return Err(NotPsd {
                    pair: i,
                    a: p.a,
                    b: p.b,
                    frequency: f,
                    eigenvalue: e,
                });
            }
        }
    }
    Ok(())
}

/// A factor L with L Lᴴ = `c` for a Hermitian positive semi-definite `c`: the Cholesky
/// factor when `c` is positive definite (lower triangular, so DOF i's drive draws only on
/// the sources 1…i); otherwise — a coherence of exactly 1 makes it singular — V Λ^½ from
/// its eigen-decomposition with rounding's negative eigenvalues set to zero, which exists for
/// every semi-definite matrix. `None` only for a matrix with non-finite entries.
/// Allocation-free.
pub fn factor(c: &CMatrix6) -> Option<CMatrix6> {
    if let Some(l) = cholesky(c) {
        return Some(l);
    }
    let e = eigen(c)?;
    let mut l = e.eigenvectors;
    for (j, lam) in e.eigenvalues.iter().enumerate() {
        let s = lam.max(0.0).sqrt();
        for i in 0..6 {
            if let Some(v) = l.get_mut((i, j)) {
                *v *= s;
            }
        }
    }
    Some(l)
}

/// Smallest Cholesky pivot (relative to the largest diagonal entry) taken as definite.
const MIN_PIVOT: f64 = 1e-12;

/// The lower-triangular Cholesky factor L (L Lᴴ = `c`, real positive diagonal) of a
/// Hermitian positive definite `c` (its lower triangle is read), or `None` when a pivot
/// c_jj − Σ_k |L_jk|² is not above 10⁻¹² of the largest diagonal entry, or not finite:
/// the matrix is not (numerically) positive definite. nalgebra's `Cholesky::new` is not
/// this test for complex matrices: its pivot square root is the complex one, which always
/// exists, so an indefinite Hermitian matrix gets a "factor" with a complex diagonal whose
/// L Lᴴ is not the matrix. Allocation-free.
pub fn cholesky(c: &CMatrix6) -> Option<CMatrix6> {
    let scale = (0..6)
        .map(|i| c.get((i, i)).map_or(0.0, |v| v.re))
        .fold(0.0f64, f64::max);
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    let mut l = CMatrix6::zeros();
    for j in 0..6 {
        let mut d = c.get((j, j)).map_or(0.0, |v| v.re);
        for k in 0..j {
            d -= l.get((j, k)).map_or(0.0, |v| v.norm_sqr());
        }
        if !(d > MIN_PIVOT * scale && d.is_finite()) {
            return None;
        }
        let djj = d.sqrt();
        if let Some(v) = l.get_mut((j, j)) {
            *v = C::from(djj);
        }
        for i in j + 1..6 {
            let mut s = c.get((i, j)).copied().unwrap_or_default();
            for k in 0..j {
                let (a, b) = (
                    l.get((i, k)).copied().unwrap_or_default(),
                    l.get((j, k)).copied().unwrap_or_default(),
                );
                s -= a * b.conj();
            }
            if let Some(v) = l.get_mut((i, j)) {
                *v = s / djj;
            }
        }
    }
    Some(l)
}

/// The nearest-by-eigenvalue correlation matrix to a Hermitian `c`: eigenvalues below
/// `floor` raised to it, then rescaled to a unit diagonal (the asked-for correlation of the
/// cross equalisation stays a valid, slightly definite coherence matrix). Allocation-free.
pub fn project_correlation(c: &CMatrix6, floor: f64) -> Option<CMatrix6> {
    let e = eigen(c)?;
    let mut lam = e.eigenvalues;
    lam.iter_mut().for_each(|l| *l = l.max(floor));
    let v = e.eigenvectors;
    let mut m = CMatrix6::zeros();
    for k in 0..6 {
        let l = lam.get(k).copied().unwrap_or(0.0);
        let col = v.column(k);
        m += col * col.adjoint() * C::from(l);
    }
    let d: [f64; 6] = core::array::from_fn(|i| m.get((i, i)).map_or(1.0, |v| v.re.max(1e-300)));
    for i in 0..6 {
        for j in 0..6 {
            let s = (d[i] * d[j]).sqrt();
            if let Some(v) = m.get_mut((i, j)) {
                *v /= s;
            }
        }
    }
    Some(m)
}

/// Correlation ρ̂² between neighbouring Hann frames at 50 % overlap (Welch 1967): the
/// square of Σ w_i w_{i+n/2} over the overlap divided by Σ w_i²; 1/36 for the periodic
/// Hann window (the overlap correlation 1/6).
pub fn overlap_correlation(n: usize) -> f64 {
    let w = hann(n);
    let h = n / 2;
    let u: f64 = w.iter().map(|v| v * v).sum();
    let c: f64 = (0..h)
        .map(|i| w.get(i).copied().unwrap_or(0.0) * w.get(i + h).copied().unwrap_or(0.0))
        .sum();
    if u > 0.0 {
        (c / u).powi(2)
    } else {
        0.0
    }
}

/// Statistical degrees of freedom of a linear Welch average of `k` Hann frames at 50 %
/// overlap: ν = 2k / (1 + 2ρ (k−1)/k), ρ = [`overlap_correlation`] (each frame's PSD line is
/// χ² with 2 degrees of freedom; only neighbouring frames overlap). 0 for no frame.
pub fn welch_dof(k: usize, n: usize) -> f64 {
    if k == 0 {
        return 0.0;
    }
    let k = k as f64;
    let rho = overlap_correlation(n);
    2.0 * k / (1.0 + 2.0 * rho * (k - 1.0) / k)
}

/// Degrees of freedom of the controller's run-time estimate in steady state: an
/// exponential average with weight α = 1/`frames` over 50 %-overlapped Hann frames,
/// ν = 2(2−α) / (α (1 + 2ρ(1−α))) (the variance of the average is α/(2−α) (1 + 2ρ(1−α))
/// times a frame's).
pub fn ema_dof(frames: usize, n: usize) -> f64 {
    let a = 1.0 / frames.max(1) as f64;
    let rho = overlap_correlation(n);
    2.0 * (2.0 - a) / (a * (1.0 + 2.0 * rho * (1.0 - a)))
}

/// A reference SDM measured from a six-channel record: the Welch estimate (Hann, 50 %
/// overlap, `n`-point frames at `fs`, mean removed per frame) at the control lines
/// k0…k1, as the random test's reference tables: a PSD table per DOF with a breakpoint on
/// every line, and every pair's coherence and phase on every line.
#[derive(Clone, Debug)]
pub struct MeasuredSdm {
    /// Per-DOF PSD tables (a DOF whose record is zero: `None`).
    pub psd: [Option<PsdTable>; 6],
    /// All pairs among the DOFs with a PSD.
    pub pairs: Vec<PairReference>,
    /// Frames averaged.
    pub frames: usize,
    /// Statistical degrees of freedom of each PSD line ([`welch_dof`]).
    pub dof: f64,
}

/// Welch's estimate of the SDM of `record` (rows of six channels at `fs`) with `n`-point
/// Hann frames at 50 % overlap, at lines `k0..=k1`. `None` when the record holds fewer than
/// `min_frames` frames. Not real-time (allocates).
pub fn measured_sdm(
    record: &[[f64; 6]],
    n: usize,
    fs: f64,
    (k0, k1): (usize, usize),
    min_frames: usize,
) -> Option<MeasuredSdm> {
    let mut fft = crate::spectral::RealFft::new(n).ok()?;
    let w = hann(n);
    let scale = crate::spectral::psd_scale(&w, fs);
    let hop = n / 2;
    let lines = k1.checked_sub(k0)? + 1;
    let mut acc = vec![CMatrix6::zeros(); lines];
    let mut frame = vec![0.0; n];
    let mut spec: [Vec<C>; 6] = core::array::from_fn(|_| vec![C::default(); n / 2 + 1]);
    let mut frames = 0usize;
    let mut start = 0usize;
    while start + n <= record.len() {
        let seg = record.get(start..start + n)?;
        for (d, s) in spec.iter_mut().enumerate() {
            let mean = seg.iter().map(|r| r[d]).sum::<f64>() / n as f64;
            for ((x, r), wi) in frame.iter_mut().zip(seg).zip(&w) {
                *x = (r[d] - mean) * wi;
            }
            fft.forward(&mut frame, s);
        }
        for (i, a) in acc.iter_mut().enumerate() {
            let k = k0 + i;
            let y = crate::spectral::CVector6::from_fn(|d, _| {
                spec.get(d)
                    .and_then(|s| s.get(k))
                    .copied()
                    .unwrap_or_default()
            });
            *a += y * y.adjoint();
        }
        frames += 1;
        start += hop;
    }
    if frames < min_frames.max(1) {
        return None;
    }
    let df = fs / n as f64;
    let norm = scale / frames as f64;
    let freq = |i: usize| (k0 + i) as f64 * df;
    let mut psd: [Option<PsdTable>; 6] = Default::default();
    for (d, p) in psd.iter_mut().enumerate() {
        let pts: Vec<(f64, f64)> = acc
            .iter()
            .enumerate()
            .map(|(i, a)| (freq(i), a.get((d, d)).map_or(0.0, |v| v.re) * norm))
            .collect();
        // A DOF the record does not move (all lines zero) stays without reference.
        if pts.iter().all(|(_, v)| *v > 0.0) {
            *p = Some(PsdTable { points: pts });
        }
    }
    let mut pairs = Vec::new();
    for a in 0..6 {
        for b in a + 1..6 {
            if psd[a].is_none() || psd[b].is_none() {
                continue;
            }
            let mut coh = Vec::with_capacity(lines);
            let mut ph = Vec::with_capacity(lines);
            for (i, m) in acc.iter().enumerate() {
                let gab = m.get((a, b)).copied().unwrap_or_default();
                let gaa = m.get((a, a)).map_or(0.0, |v| v.re);
                let gbb = m.get((b, b)).map_or(0.0, |v| v.re);
                let g2 = if gaa > 0.0 && gbb > 0.0 {
                    (gab.norm_sqr() / (gaa * gbb)).min(1.0)
                } else {
                    0.0
                };
                coh.push((freq(i), g2));
                ph.push((freq(i), gab.arg().to_degrees()));
            }
            pairs.push(PairReference {
                a,
                b,
                coherence: Breakpoints { points: coh },
                phase_deg: Breakpoints { points: ph },
            });
        }
    }
    Some(MeasuredSdm {
        psd,
        pairs,
        frames,
        dof: welch_dof(frames, n),
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::indexing_slicing)]
mod tests {
    use super::*;

    fn pair(a: usize, b: usize, g2: f64, phase: f64) -> PairReference {
        PairReference {
            a,
            b,
            coherence: Breakpoints {
                points: vec![(5.0, g2), (30.0, g2)],
            },
            phase_deg: Breakpoints {
                points: vec![(5.0, phase)],
            },
        }
    }

    #[test]
    fn a_consistent_pair_is_psd_and_its_factor_reproduces_it() {
        let p = vec![pair(2, 4, 0.8, 30.0)];
        let act = [true; 6];
        assert!(check_psd(&p, &act, [4.0, 10.0, 29.0].into_iter()).is_ok());
        let c = normalised(&p, 1, &act, 10.0);
        let l = factor(&c).unwrap();
        assert!((l * l.adjoint() - c).norm() < 1e-12);
        // γ² = 0.8, 30°: |C_24| = √0.8.
        assert!((c[(2, 4)].norm() - 0.8f64.sqrt()).abs() < 1e-15);
        assert!((c[(2, 4)].arg().to_degrees() - 30.0).abs() < 1e-12);
        // Outside the breakpoints: uncorrelated.
        assert_eq!(normalised(&p, 1, &act, 40.0), CMatrix6::identity());
    }

    /// The yaw bursts of the correlated random test on the flexible plant: the cross
    /// equalisation's asked-for matrix, clamped pair by pair, was jointly indefinite;
    /// nalgebra's complex Cholesky "factored" it (complex pivots), the projection never ran,
    /// and the last rows of the bogus factor reached |L_ij| ≈ 49 on some lines.
    #[test]
    fn an_indefinite_hermitian_matrix_has_no_cholesky_factor_and_factor_reproduces_its_projection()
    {
        use shaketable_kinematics::nalgebra::Cholesky;
        // Three DOFs: 0–1 and 1–2 at ρ = 0.9 e^{j·30°}, 0–2 at 0.9 e^{j·240°} (in anti-phase
        // with the 60° the first two imply): each pair valid, the whole indefinite
        // (eigenvalue 1 − 1.8 = −0.8).
        let mut c = CMatrix6::identity();
        for (a, b, deg) in [(0, 1, 30.0f64), (1, 2, 30.0), (0, 2, 240.0)] {
            let r = C::from_polar(0.9, deg.to_radians());
            c[(a, b)] = r;
            c[(b, a)] = r.conj();
        }
        assert!(min_eigenvalue(&c) < -0.7);
        // What nalgebra does: a "factor" that does not reproduce the matrix.
        let bogus = Cholesky::new(c).map(|ch| ch.l());
        if let Some(l) = bogus {
            assert!((l * l.adjoint() - c).norm() > 0.1);
        }
        assert!(cholesky(&c).is_none());
        let p = project_correlation(&c, 1e-4).unwrap();
        assert!(min_eigenvalue(&p) > 0.0);
        let l = factor(&p).unwrap();
        assert!((l * l.adjoint() - p).norm() < 1e-12);
        for i in 0..6 {
            assert!((p[(i, i)].re - 1.0).abs() < 1e-12);
            for j in 0..6 {
                assert!(
                    l[(i, j)].norm() <= 1.0 + 1e-12,
                    "|L_{i}{j}| = {}",
                    l[(i, j)].norm()
                );
            }
        }
        // A positive definite one: the same factor as nalgebra's (real positive pivots).
        let q = normalised(&[pair(2, 4, 0.8, 30.0)], 1, &[true; 6], 10.0);
        let (mine, theirs) = (cholesky(&q).unwrap(), Cholesky::new(q).unwrap().l());
        assert!((mine - theirs).norm() < 1e-14);
    }

    #[test]
    fn a_coherence_of_one_is_semidefinite_and_factored_by_the_eigen_fallback() {
        let p = vec![pair(0, 1, 1.0, 90.0)];
        let c = normalised(&p, 1, &[true; 6], 10.0);
        assert!(cholesky(&c).is_none());
        assert!(check_psd(&p, &[true; 6], [10.0].into_iter()).is_ok());
        let l = factor(&c).unwrap();
        assert!((l * l.adjoint() - c).norm() < 1e-12);
    }

    #[test]
    fn three_inconsistent_coherences_name_the_third_pair_and_the_frequency() {
        // x–y and y–z in phase at γ² = 0.45 (r = 0.671; alone they are consistent: the
        // smallest eigenvalue is 1 − r√2 = 0.051), x–z in anti-phase at 0.45: C has the
        // eigenvalue 1 − 2r < 0. Only from 10 Hz on (the x–z breakpoints).
        let mut xz = pair(0, 2, 0.45, 180.0);
        xz.coherence.points = vec![(10.0, 0.45), (30.0, 0.45)];
        let p = vec![pair(0, 1, 0.45, 0.0), pair(1, 2, 0.45, 0.0), xz];
        let e = check_psd(&p, &[true; 6], (0..100).map(|k| 5.0 + 0.25 * k as f64)).unwrap_err();
        assert_eq!((e.pair, e.a, e.b), (2, 0, 2));
        assert!((e.frequency - 10.0).abs() < 1e-12, "{e:?}");
        assert!(e.eigenvalue < -0.3, "{e:?}");
        // The direct eigenvalue of [[1, r, −r], [r, 1, r], [−r, r, 1]] is 1 − 2r.
        let r = 0.45f64.sqrt();
        assert!((e.eigenvalue - (1.0 - 2.0 * r)).abs() < 1e-9, "{e:?}");
    }

    #[test]
    fn projection_gives_a_unit_diagonal_definite_matrix() {
        let mut c = CMatrix6::identity();
        c[(0, 1)] = C::new(0.99, 0.0);
        c[(1, 0)] = C::new(0.99, 0.0);
        c[(1, 2)] = C::new(0.99, 0.0);
        c[(2, 1)] = C::new(0.99, 0.0);
        c[(0, 2)] = C::new(-0.99, 0.0);
        c[(2, 0)] = C::new(-0.99, 0.0);
        assert!(min_eigenvalue(&c) < 0.0);
        let p = project_correlation(&c, 1e-3).unwrap();
        assert!(min_eigenvalue(&p) > 0.0);
        for i in 0..6 {
            assert!((p[(i, i)].re - 1.0).abs() < 1e-12);
        }
        assert!(cholesky(&p).is_some());
    }

    #[test]
    fn hann_overlap_correlation_is_one_sixth_squared() {
        assert!((overlap_correlation(1024) - 1.0 / 36.0).abs() < 1e-12);
        // k = 1: 2 degrees of freedom; large k: 2k / (1 + 1/18).
        assert!((welch_dof(1, 1024) - 2.0).abs() < 1e-12);
        let k = 1000;
        assert!((welch_dof(k, 1024) / (2.0 * k as f64 / (1.0 + 2.0 / 36.0)) - 1.0).abs() < 1e-3);
        // Exponential over 8 frames: 2·15 / (1 + 2·0.875/36).
        assert!((ema_dof(8, 1024) - 30.0 / (1.0 + 1.75 / 36.0)).abs() < 1e-9);
    }

    #[test]
    fn a_measured_record_gives_the_coherence_and_phase_of_its_channels() {
        // z white; pitch = √0.5·(z delayed by 2 samples) + √0.5·independent white: γ² = 0.5 on
        // every line; G_z,pitch = Z·conj(Z e^{−2jω/fs}) √0.5 has the phase +2·2πf/fs.
        let (fs, n) = (1000.0, 256usize);
        let mut rng = shaketable_motion::profile::signal::Noise::new(3);
        let len = 400 * n / 2 + n;
        let z: Vec<f64> = (0..len).map(|_| rng.normal()).collect();
        let rec: Vec<[f64; 6]> = (0..len)
            .map(|i| {
                let d = if i >= 2 { z[i - 2] } else { 0.0 };
                let p = 0.5f64.sqrt() * d + 0.5f64.sqrt() * rng.normal();
                [
                    rng.normal(),
                    rng.normal(),
                    z[i],
                    rng.normal(),
                    p,
                    rng.normal(),
                ]
            })
            .collect();
        let (k0, k1) = (10, 60);
        let m = measured_sdm(&rec, n, fs, (k0, k1), 12).unwrap();
        assert_eq!(m.frames, 401);
        assert_eq!(m.pairs.len(), 15);
        let zp = m.pairs.iter().find(|p| (p.a, p.b) == (2, 4)).unwrap();
        let df = fs / n as f64;
        for k in k0..=k1 {
            let f = k as f64 * df;
            let (g2, ph) = zp.at(f);
            // 400 frames, ν ≈ 758: the coherence estimate's standard deviation is
            // √2 γ (1−γ²)/√(ν/2) ≈ 0.026 at γ² = 0.5: 5 σ.
            assert!((g2 - 0.5).abs() < 0.13, "{f} Hz: γ² {g2}");
            let expect = 2.0 * core::f64::consts::TAU * f / fs;
            let e = (ph - expect + core::f64::consts::PI).rem_euclid(core::f64::consts::TAU)
                - core::f64::consts::PI;
            assert!(e.abs() < 0.2, "{f} Hz: phase error {e} rad");
            // PSD of unit white noise, one-sided: 2/fs.
            let p = m.psd[2].as_ref().unwrap().at(f);
            assert!((p * fs / 2.0 - 1.0).abs() < 0.35, "{f} Hz: {p}");
        }
        let xy = m.pairs.iter().find(|p| (p.a, p.b) == (0, 1)).unwrap();
        let mean: f64 =
            (k0..=k1).map(|k| xy.at(k as f64 * df).0).sum::<f64>() / (k1 - k0 + 1) as f64;
        // Independent channels: E γ̂² ≈ 1/n_d with n_d ≈ ν/2 ≈ 379.
        assert!(mean < 0.01, "{mean}");
    }
}
