//! Batch IK and IK + Jacobian over N poses: the scalar kernel per pose, and a
//! structure-of-arrays form that solves four poses at once in the lanes of a `wide::f64x4`.
//!
//! The SoA form reads the same rows of [x, y, z, α, β, γ], transposes each group of four poses
//! into lanes (x of four poses in one register, and so on), runs the closed form of
//! [`Table::solve_into`] with the vector `sin_cos`, `atan2` and `sqrt` of `wide`, and writes the
//! same rows back. A lane whose pose fails, or comes within [`SIMD_MARGIN`] of any limit or of
//! the rod-reach condition, is solved again by the scalar kernel, so every error (and every
//! decision at a limit) is the scalar kernel's own. A tail of fewer than four poses fills its
//! group's spare lanes with its last pose, so a pose's result is the same bits wherever it
//! sits in a batch.
//!
//! Which instructions the lanes use is fixed when the crate is compiled, by the target features
//! `wide` sees: the default x86-64 build uses SSE2 (a lane group is two 128-bit halves), a build
//! with `-C target-feature=+avx2,+fma` (or `target-cpu=native` on such a machine) uses 256-bit
//! AVX and fused multiply-adds, aarch64 uses NEON, other targets a portable scalar fallback.
//! Correctness never depends on which: [`simd_backend`] names the one compiled in.

use crate::{IkError, Matrix6, Pose, Real, Table, Vector6};
use core::fmt;
use wide::f64x4;

/// Pose coordinates of one row: [x, y, z, α, β, γ].
pub type PoseRow = [Real; 6];

/// Poses solved together by the SoA kernels.
pub const SIMD_LANES: usize = 4;

/// How close (m, rad, or in C/ρ) to a limit or to the rod-reach condition a SoA lane may come
/// before it is handed to the scalar kernel. Far above the kernels' disagreement (≲ 1e-14) and
/// far below any limit's meaning.
pub const SIMD_MARGIN: Real = 1e-9;

/// Largest |roll|, |pitch|, |yaw| (rad) a SoA lane solves itself (NaN never): 4π, beyond
/// every pose the table reaches; a lane past it is solved by the scalar kernel.
pub const LANE_ANGLE_MAX: Real = 4.0 * core::f64::consts::PI;

/// Smallest joint distance (m) or ρ a SoA lane accepts without the scalar kernel's check.
const TINY: Real = 1e-9;

/// The per-pose result of batch IK: what [`crate::Ik`] holds without the leg geometry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkRow {
    /// Actuator lengths S1–T3 between joint centres, m.
    pub lengths: Vector6,
    /// Crank angles of T1–T3, rad.
    pub crank_angles: [Real; 3],
}

/// The per-pose result of batch IK + Jacobian.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkJacobianRow {
    /// Lengths and crank angles.
    pub ik: IkRow,
    /// The paper's J (eq. 17) at the pose, as [`Table::jacobian`].
    pub jacobian: Matrix6,
}

/// A batch's output slice does not hold one entry per pose.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BatchLengthMismatch {
    /// Poses given.
    pub poses: usize,
    /// Output entries given.
    pub out: usize,
}

impl fmt::Display for BatchLengthMismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "batch of {} poses given {} output entries (one per pose needed)",
            self.poses, self.out
        )
    }
}

#[cfg(feature = "std")]
impl std::error::Error for BatchLengthMismatch {}

/// The instruction set the SoA lanes were compiled for: "avx2+fma", "avx+fma", "avx",
/// "sse2", "neon" or "scalar".
pub const fn simd_backend() -> &'static str {
    if cfg!(all(target_feature = "avx2", target_feature = "fma")) {
        "avx2+fma"
    } else if cfg!(all(target_feature = "avx", target_feature = "fma")) {
        "avx+fma"
    } else if cfg!(target_feature = "avx") {
        "avx"
    } else if cfg!(target_feature = "sse2") {
        "sse2"
    } else if cfg!(all(target_arch = "aarch64", target_feature = "neon")) {
        "neon"
    } else {
        "scalar"
    }
}

/// A group of up to [`SIMD_LANES`] poses, the last repeated into the unused lanes: a tail is
/// solved in lanes too, so a pose's result never depends on where it sits in the batch.
#[inline(always)]
fn padded(p: &[PoseRow]) -> [PoseRow; SIMD_LANES] {
    core::array::from_fn(|l| p[l.min(p.len() - 1)])
}

fn check(poses: usize, out: usize) -> Result<(), BatchLengthMismatch> {
    if poses == out {
        Ok(())
    } else {
        Err(BatchLengthMismatch { poses, out })
    }
}

impl Table {
    fn ik_row(&self, pose: &PoseRow) -> Result<IkRow, IkError> {
        self.ik(&Pose::from_array(*pose)).map(|ik| IkRow {
            lengths: ik.lengths,
            crank_angles: ik.crank_angles,
        })
    }

    fn ik_jacobian_row(&self, pose: &PoseRow) -> Result<IkJacobianRow, IkError> {
        let ik = self.ik(&Pose::from_array(*pose))?;
        Ok(IkJacobianRow {
            ik: IkRow {
                lengths: ik.lengths,
                crank_angles: ik.crank_angles,
            },
            jacobian: self.jacobian(&ik.legs),
        })
    }

    /// [`Table::ik`] of N poses into `out`, one result per pose, serially with the scalar
    /// kernel. A failing pose does not stop the batch.
    ///
    /// Allocation-free.
    pub fn ik_batch(
        &self,
        poses: &[PoseRow],
        out: &mut [Result<IkRow, IkError>],
    ) -> Result<(), BatchLengthMismatch> {
        check(poses.len(), out.len())?;
        for (p, o) in poses.iter().zip(out.iter_mut()) {
            *o = self.ik_row(p);
        }
        Ok(())
    }

    /// [`Table::ik_batch`] in the SoA form: four poses per lane group (see the module doc).
    /// Agrees with the scalar kernel to rounding (≲ 1e-14 relative); every error is the
    /// scalar kernel's.
    ///
    /// Allocation-free.
    pub fn ik_batch_simd(
        &self,
        poses: &[PoseRow],
        out: &mut [Result<IkRow, IkError>],
    ) -> Result<(), BatchLengthMismatch> {
        check(poses.len(), out.len())?;
        let k = SoaTable::new(self);
        // One group's lanes, reused: filled anew for every four poses.
        let mut g = Group::new();
        for (p, o) in poses.chunks(SIMD_LANES).zip(out.chunks_mut(SIMD_LANES)) {
            k.solve::<false>(&padded(p), &mut g);
            for (l, (o, p)) in o.iter_mut().zip(p).enumerate() {
                *o = if g.ok & (1 << l) != 0 {
                    Ok(g.ik_row(l))
                } else {
                    self.ik_row(p)
                };
            }
        }
        Ok(())
    }

    /// Which lanes of one group of [`SIMD_LANES`] poses the SoA kernel solves itself (bit l
    /// set) rather than handing to the scalar kernel: for tests that the lanes are used.
    #[doc(hidden)]
    pub fn soa_lanes_solved(&self, group: &[PoseRow; SIMD_LANES]) -> u32 {
        let mut g = Group::new();
        SoaTable::new(self).solve::<false>(group, &mut g);
        g.ok
    }

    /// IK and the paper's J ([`Table::jacobian`]) of N poses into `out`, serially with the
    /// scalar kernels.
    ///
    /// Allocation-free.
    pub fn ik_jacobian_batch(
        &self,
        poses: &[PoseRow],
        out: &mut [Result<IkJacobianRow, IkError>],
    ) -> Result<(), BatchLengthMismatch> {
        check(poses.len(), out.len())?;
        for (p, o) in poses.iter().zip(out.iter_mut()) {
            *o = self.ik_jacobian_row(p);
        }
        Ok(())
    }

    /// [`Table::ik_jacobian_batch`] in the SoA form (see the module doc). Agrees with the
    /// scalar kernels to rounding; every error is the scalar kernel's.
    ///
    /// Allocation-free.
    pub fn ik_jacobian_batch_simd(
        &self,
        poses: &[PoseRow],
        out: &mut [Result<IkJacobianRow, IkError>],
    ) -> Result<(), BatchLengthMismatch> {
        check(poses.len(), out.len())?;
        let k = SoaTable::new(self);
        let mut g = Group::new();
        for (p, o) in poses.chunks(SIMD_LANES).zip(out.chunks_mut(SIMD_LANES)) {
            k.solve::<true>(&padded(p), &mut g);
            let j = k.jacobian(&g);
            for (l, (o, p)) in o.iter_mut().zip(p).enumerate() {
                *o = if g.ok & (1 << l) != 0 {
                    Ok(IkJacobianRow {
                        ik: g.ik_row(l),
                        jacobian: Matrix6::from_fn(|r, c| j[r][c].as_array()[l]),
                    })
                } else {
                    self.ik_jacobian_row(p)
                };
            }
        }
        Ok(())
    }
}

/// A 3-vector of four poses' values, one pose per lane.
#[derive(Clone, Copy)]
struct V3 {
    x: f64x4,
    y: f64x4,
    z: f64x4,
}

impl V3 {
    fn splat(v: &crate::Vector3) -> Self {
        Self {
            x: f64x4::splat(v.x),
            y: f64x4::splat(v.y),
            z: f64x4::splat(v.z),
        }
    }
    fn add(self, o: Self) -> Self {
        Self {
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
        }
    }
    fn sub(self, o: Self) -> Self {
        Self {
            x: self.x - o.x,
            y: self.y - o.y,
            z: self.z - o.z,
        }
    }
    fn scale(self, s: f64x4) -> Self {
        Self {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }
    fn dot(self, o: Self) -> f64x4 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    fn cross(self, o: Self) -> Self {
        Self {
            x: self.y * o.z - self.z * o.y,
            y: self.z * o.x - self.x * o.z,
            z: self.x * o.y - self.y * o.x,
        }
    }
    /// `par + e1·c + e2·s` (a crank point about its pivot, as `CrankPoint::at`).
    fn crank_at(par: Self, e1: Self, e2: Self, s: f64x4, c: f64x4) -> Self {
        par.add(e1.scale(c)).add(e2.scale(s))
    }
}

/// A straight leg's constants, splatted across the lanes.
struct SoaStraight {
    platform_joint: V3,
    base_joint: V3,
    /// Stroke limits pulled in by [`SIMD_MARGIN`].
    min: f64x4,
    max: f64x4,
}

/// A bell-crank leg's constants, splatted across the lanes.
struct SoaBellCrank {
    platform_joint: V3,
    pivot: V3,
    axis: V3,
    /// pivot + c₂'s axial part: w = this − d.
    w0: V3,
    c2: [V3; 3],
    c1: [V3; 3],
    cylinder_base: V3,
    e1_sq: f64x4,
    inv_rod_length: f64x4,
    rod_sq: f64x4,
    sigma: f64x4,
    /// Crank-angle and stroke limits pulled in by [`SIMD_MARGIN`].
    theta_min: f64x4,
    theta_max: f64x4,
    min: f64x4,
    max: f64x4,
}

struct SoaTable {
    straight: [SoaStraight; 3],
    bell_crank: [SoaBellCrank; 3],
}

/// Four poses solved in lanes: the leg geometry the Jacobian needs, and which lanes passed.
struct Group {
    /// Bit l set when lane l passed every check with [`SIMD_MARGIN`] to spare.
    ok: u32,
    /// sin β, sin γ, cos γ, cos γ cos β, sin γ cos β (for E of J_m).
    sb: f64x4,
    sg: f64x4,
    cg: f64x4,
    cgcb: f64x4,
    sgcb: f64x4,
    lengths: [f64x4; 6],
    theta: [f64x4; 3],
    /// Straight directions sᵢ, then rod directions uᵢ of T1–T3.
    direction: [V3; 6],
    /// Arms ᴬR·ᴮbᵢ, ᴬR·ᴮdᵢ.
    arm: [V3; 6],
    /// T1–T3: rod pin and cylinder pin relative to the pivot, cylinder direction.
    r2: [V3; 3],
    r1: [V3; 3],
    cylinder_direction: [V3; 3],
}

impl Group {
    fn new() -> Self {
        let zero = V3 {
            x: f64x4::ZERO,
            y: f64x4::ZERO,
            z: f64x4::ZERO,
        };
        Self {
            ok: 0,
            sb: f64x4::ZERO,
            sg: f64x4::ZERO,
            cg: f64x4::ZERO,
            cgcb: f64x4::ZERO,
            sgcb: f64x4::ZERO,
            lengths: [f64x4::ZERO; 6],
            theta: [f64x4::ZERO; 3],
            direction: [zero; 6],
            arm: [zero; 6],
            r2: [zero; 3],
            r1: [zero; 3],
            cylinder_direction: [zero; 3],
        }
    }

    fn ik_row(&self, l: usize) -> IkRow {
        IkRow {
            lengths: Vector6::from_fn(|i, _| self.lengths[i].as_array()[l]),
            crank_angles: core::array::from_fn(|i| self.theta[i].as_array()[l]),
        }
    }
}

/// `lo ≤ x ≤ hi` lane by lane (false for NaN).
fn inside(x: f64x4, lo: f64x4, hi: f64x4) -> f64x4 {
    x.simd_ge(lo) & x.simd_le(hi)
}

impl SoaTable {
    fn new(t: &Table) -> Self {
        Self {
            straight: core::array::from_fn(|i| {
                let leg = &t.straight[i];
                SoaStraight {
                    platform_joint: V3::splat(&leg.platform_joint),
                    base_joint: V3::splat(&leg.base_joint),
                    min: f64x4::splat(leg.length_min + SIMD_MARGIN),
                    max: f64x4::splat(leg.length_max - SIMD_MARGIN),
                }
            }),
            bell_crank: core::array::from_fn(|i| {
                let leg = &t.bell_crank[i];
                let pts = |p: &crate::table::CrankPoint| {
                    [V3::splat(&p.par), V3::splat(&p.e1), V3::splat(&p.e2)]
                };
                SoaBellCrank {
                    platform_joint: V3::splat(&leg.platform_joint),
                    pivot: V3::splat(&leg.crank_pivot),
                    axis: V3::splat(&leg.crank_axis),
                    w0: V3::splat(&(leg.crank_pivot + leg.c2.par)),
                    c2: pts(&leg.c2),
                    c1: pts(&leg.c1),
                    cylinder_base: V3::splat(&leg.cylinder_base),
                    e1_sq: f64x4::splat(leg.c2.e1.norm_squared()),
                    inv_rod_length: f64x4::splat(1.0 / leg.rod_length),
                    rod_sq: f64x4::splat(leg.rod_length * leg.rod_length),
                    sigma: f64x4::splat(leg.branch.sign()),
                    theta_min: f64x4::splat(leg.theta_min + SIMD_MARGIN),
                    theta_max: f64x4::splat(leg.theta_max - SIMD_MARGIN),
                    min: f64x4::splat(leg.length_min + SIMD_MARGIN),
                    max: f64x4::splat(leg.length_max - SIMD_MARGIN),
                }
            }),
        }
    }

    /// The closed form of `Table::solve_into` plus the limits of `Table::ik`, lane by lane;
    /// the leg directions and pin arms the Jacobian needs only when `JACOBIAN`.
    #[inline(always)]
    fn solve<const JACOBIAN: bool>(&self, p: &[PoseRow], g: &mut Group) {
        let lane = |j: usize| f64x4::new([p[0][j], p[1][j], p[2][j], p[3][j]]);
        let pos = V3 {
            x: lane(0),
            y: lane(1),
            z: lane(2),
        };
        let (alpha, beta, gamma) = (lane(3), lane(4), lane(5));
        // Angles beyond ±LANE_ANGLE_MAX go to the scalar kernel: the vector sin_cos reduces
        // its argument less exactly than libm far from zero, and a far-out angle must get
        // the scalar kernel's verdict (Python's property test found 1.8e308 rad).
        let amax = f64x4::splat(LANE_ANGLE_MAX);
        let mut ok = pos.x.is_finite()
            & pos.y.is_finite()
            & pos.z.is_finite()
            & alpha.abs().simd_le(amax)
            & beta.abs().simd_le(amax)
            & gamma.abs().simd_le(amax);
        let (sa, ca) = alpha.sin_cos();
        let (sb, cb) = beta.sin_cos();
        let (sg, cg) = gamma.sin_cos();
        // ᴬR = R_z(γ) R_y(β) R_x(α), rows as in `pose::rotation_matrix`.
        let (cgcb, sgcb, cgsb, sgsb) = (cg * cb, sg * cb, cg * sb, sg * sb);
        let r = [
            [cgcb, cgsb * sa - sg * ca, cgsb * ca + sg * sa],
            [sgcb, sgsb * sa + cg * ca, sgsb * ca - cg * sa],
            [-sb, cb * sa, cb * ca],
        ];
        let rotate = |v: &V3| V3 {
            x: r[0][0] * v.x + r[0][1] * v.y + r[0][2] * v.z,
            y: r[1][0] * v.x + r[1][1] * v.y + r[1][2] * v.z,
            z: r[2][0] * v.x + r[2][1] * v.y + r[2][2] * v.z,
        };
        if JACOBIAN {
            (g.sb, g.sg, g.cg, g.cgcb, g.sgcb) = (sb, sg, cg, cgcb, sgcb);
        }
        let tiny = f64x4::splat(TINY);
        for (i, leg) in self.straight.iter().enumerate() {
            let arm = rotate(&leg.platform_joint);
            let v = pos.add(arm).sub(leg.base_joint);
            let length = v.dot(v).sqrt();
            ok &= length.simd_gt(tiny) & inside(length, leg.min, leg.max);
            g.lengths[i] = length;
            if JACOBIAN {
                g.direction[i] = v.scale(f64x4::ONE / length);
                g.arm[i] = arm;
            }
        }
        let one = f64x4::ONE;
        let tiny_sq = f64x4::splat(TINY * TINY);
        let reach = f64x4::splat((1.0 - SIMD_MARGIN) * (1.0 - SIMD_MARGIN));
        for (i, leg) in self.bell_crank.iter().enumerate() {
            let arm = rotate(&leg.platform_joint);
            let d = pos.add(arm);
            // |w + e1 cos θ + e2 sin θ|² = L²  ⇔  A cos θ + B sin θ = C  (eq. 6).
            let w = leg.w0.sub(d);
            let a = f64x4::splat(2.0) * w.dot(leg.c2[1]);
            let b = f64x4::splat(2.0) * w.dot(leg.c2[2]);
            let base = w.dot(w) + leg.e1_sq;
            let c = leg.rod_sq - base;
            // ρ itself is never needed: |C/ρ| ≤ 1 − margin is tested as C² ≤ (1 − margin)²ρ²,
            // which saves a square root and a division per leg.
            let rho_sq = a * a + b * b;
            let c_sq = c * c;
            ok &= rho_sq.simd_gt(tiny_sq) & c_sq.simd_le(reach * rho_sq);
            let root = (rho_sq - c_sq).max(f64x4::ZERO).sqrt();
            let inv = one / rho_sq;
            let ct = (a * c - leg.sigma * b * root) * inv;
            let st = (b * c + leg.sigma * a * root) * inv;
            let theta = st.atan2(ct);
            let r2 = V3::crank_at(leg.c2[0], leg.c2[1], leg.c2[2], st, ct);
            let r1 = V3::crank_at(leg.c1[0], leg.c1[1], leg.c1[2], st, ct);
            let cyl = leg.pivot.add(r1).sub(leg.cylinder_base);
            let length = cyl.dot(cyl).sqrt();
            ok &= length.simd_gt(tiny)
                & inside(theta, leg.theta_min, leg.theta_max)
                & inside(length, leg.min, leg.max);
            g.lengths[3 + i] = length;
            g.theta[i] = theta;
            if JACOBIAN {
                let c2 = leg.pivot.add(r2);
                g.direction[3 + i] = d.sub(c2).scale(leg.inv_rod_length);
                g.arm[3 + i] = arm;
                g.r2[i] = r2;
                g.r1[i] = r1;
                g.cylinder_direction[i] = cyl.scale(one / length);
            }
        }
        g.ok = ok.to_bitmask();
    }

    /// The paper's J = J_twist · J_m (eq. 10, 14, 15, 17) of a solved group, row by row: row i
    /// is scaleᵢ·[uᵢ, (armᵢ × uᵢ)ᵀ E] with E = J_m's angular block (its zeros skipped).
    fn jacobian(&self, g: &Group) -> [[f64x4; 6]; 6] {
        let mut j = [[f64x4::ZERO; 6]; 6];
        for (i, row) in j.iter_mut().enumerate() {
            let u = g.direction[i];
            let m = g.arm[i].cross(u);
            let (su, sm) = if i < 3 {
                (u, m)
            } else {
                let leg = &self.bell_crank[i - 3];
                let rod_lever = u.dot(leg.axis.cross(g.r2[i - 3]));
                let cylinder_lever = g.cylinder_direction[i - 3].dot(leg.axis.cross(g.r1[i - 3]));
                let scale = cylinder_lever / rod_lever;
                (u.scale(scale), m.scale(scale))
            };
            // (m·scale)ᵀ E, E = [[cγ cβ, −sγ, 0], [sγ cβ, cγ, 0], [−sβ, 0, 1]].
            *row = [
                su.x,
                su.y,
                su.z,
                sm.x * g.cgcb + sm.y * g.sgcb - sm.z * g.sb,
                sm.y * g.cg - sm.x * g.sg,
                sm.z,
            ];
        }
        j
    }
}
