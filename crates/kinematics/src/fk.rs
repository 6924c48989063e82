//! Forward kinematics (beyond the paper): actuator lengths → pose by Newton–Raphson on the
//! analytic Jacobian, warm-started, with bounded iterations and backtracking.

use crate::{FkError, Pose, Real, Table, Vector6};

/// Stopping rules of [`Table::fk`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FkOptions {
    /// Largest number of Newton steps.
    pub max_iterations: u32,
    /// Converged when max |IK(x) − l| ≤ this, m.
    pub tolerance: Real,
    /// Largest number of step halvings per iteration.
    pub max_backtracks: u32,
}

impl Default for FkOptions {
    fn default() -> Self {
        Self {
            max_iterations: 30,
            tolerance: 1e-12,
            max_backtracks: 30,
        }
    }
}

/// A converged forward-kinematics solution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FkSolution {
    /// The pose.
    pub pose: Pose,
    /// Newton steps taken.
    pub iterations: u32,
    /// Final max |IK(x) − l|, m.
    pub residual: Real,
}

impl Table {
    /// Pose whose actuator lengths are `lengths`, starting from `guess` (the previous pose in
    /// a loop, or home). The iteration uses the geometric solve only, so it also converges for
    /// lengths a little outside the strokes; check the result with [`Table::check_pose`].
    ///
    /// Allocation-free, no panics.
    pub fn fk(
        &self,
        lengths: &Vector6,
        guess: &Pose,
        opts: &FkOptions,
    ) -> Result<FkSolution, FkError> {
        if !lengths.iter().all(|l| l.is_finite()) {
            return Err(FkError::NonFiniteLengths);
        }
        let mut x = guess.to_vector();
        let mut legs = self.leg_states(guess).map_err(FkError::Ik)?;
        let mut r = legs.lengths() - lengths;
        let mut res = r.amax();
        for it in 0..opts.max_iterations {
            if res <= opts.tolerance {
                return Ok(FkSolution {
                    pose: Pose::from_vector(&x),
                    iterations: it,
                    residual: res,
                });
            }
            let j = self.jacobian(&legs);
            let step = j
                .lu()
                .solve(&r)
                .ok_or(FkError::Singular { iterations: it })?;
            let mut alpha = 1.0;
            let mut accepted = false;
            for _ in 0..=opts.max_backtracks {
                let cand = x - step * alpha;
                if let Ok(l) = self.leg_states(&Pose::from_vector(&cand)) {
                    let rc = l.lengths() - lengths;
                    let rn = rc.amax();
                    if rn < res || rn <= opts.tolerance {
                        x = cand;
                        legs = l;
                        r = rc;
                        res = rn;
                        accepted = true;
                        break;
                    }
                }
                alpha *= 0.5;
            }
            if !accepted {
                return Err(FkError::NotConverged {
                    iterations: it + 1,
                    residual: res,
                });
            }
        }
        if res <= opts.tolerance {
            Ok(FkSolution {
                pose: Pose::from_vector(&x),
                iterations: opts.max_iterations,
                residual: res,
            })
        } else {
            Err(FkError::NotConverged {
                iterations: opts.max_iterations,
                residual: res,
            })
        }
    }
}
