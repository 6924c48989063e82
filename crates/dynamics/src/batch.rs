//! Batch inverse and forward dynamics over N states: serial and, with `parallel`, rayon
//! across states (each state on the serial per-leg path).

use crate::{Dynamics, DynamicsError, InverseDynamics, LengthMismatch, Real};
use shaketable_kinematics::{Pose, PoseRates};

/// Pose coordinates, rates or accelerations of one state: [x, y, z, α, β, γ].
pub type Row = [Real; 6];

#[cfg(feature = "parallel")]
const MIN_CHUNK: usize = 64;

fn check(n: usize, lens: &[usize]) -> Result<(), LengthMismatch> {
    match lens.iter().find(|&&l| l != n) {
        Some(&other) => Err(LengthMismatch { poses: n, other }),
        None => Ok(()),
    }
}

impl Dynamics {
    fn id_row(&self, x: &Row, xd: &Row, xdd: &Row) -> Result<InverseDynamics, DynamicsError> {
        self.inverse_dynamics(
            &Pose::from_array(*x),
            &PoseRates::from(*xd),
            &PoseRates::from(*xdd),
        )
    }

    fn fd_row(&self, x: &Row, xd: &Row, h: &Row) -> Result<Row, DynamicsError> {
        self.forward_dynamics(
            &Pose::from_array(*x),
            &PoseRates::from(*xd),
            &PoseRates::from(*h),
        )
        .map(|a| a.into())
    }

    /// Inverse dynamics of N states (rows of pose coordinates, rates and accelerations) into
    /// `out`, one result per row, serially. A failing row does not stop the batch.
    ///
    /// Allocation-free.
    pub fn inverse_dynamics_batch(
        &self,
        poses: &[Row],
        rates: &[Row],
        accels: &[Row],
        out: &mut [Result<InverseDynamics, DynamicsError>],
    ) -> Result<(), LengthMismatch> {
        check(poses.len(), &[rates.len(), accels.len(), out.len()])?;
        for (((x, xd), xdd), o) in poses.iter().zip(rates).zip(accels).zip(out.iter_mut()) {
            *o = self.id_row(x, xd, xdd);
        }
        Ok(())
    }

    /// [`Dynamics::inverse_dynamics_batch`] in parallel across states on rayon. Identical
    /// results.
    #[cfg(feature = "parallel")]
    pub fn inverse_dynamics_batch_par(
        &self,
        poses: &[Row],
        rates: &[Row],
        accels: &[Row],
        out: &mut [Result<InverseDynamics, DynamicsError>],
    ) -> Result<(), LengthMismatch> {
        use rayon::prelude::*;
        check(poses.len(), &[rates.len(), accels.len(), out.len()])?;
        poses
            .par_iter()
            .zip(rates.par_iter())
            .zip(accels.par_iter())
            .zip(out.par_iter_mut())
            .with_min_len(MIN_CHUNK)
            .for_each(|(((x, xd), xdd), o)| *o = self.id_row(x, xd, xdd));
        Ok(())
    }

    /// Forward dynamics of N states (rows of pose coordinates, rates and actuator forces)
    /// into `out` (pose accelerations), serially.
    ///
    /// Allocation-free.
    pub fn forward_dynamics_batch(
        &self,
        poses: &[Row],
        rates: &[Row],
        forces: &[Row],
        out: &mut [Result<Row, DynamicsError>],
    ) -> Result<(), LengthMismatch> {
        check(poses.len(), &[rates.len(), forces.len(), out.len()])?;
        for (((x, xd), h), o) in poses.iter().zip(rates).zip(forces).zip(out.iter_mut()) {
            *o = self.fd_row(x, xd, h);
        }
        Ok(())
    }

    /// [`Dynamics::forward_dynamics_batch`] in parallel across states on rayon.
    #[cfg(feature = "parallel")]
    pub fn forward_dynamics_batch_par(
        &self,
        poses: &[Row],
        rates: &[Row],
        forces: &[Row],
        out: &mut [Result<Row, DynamicsError>],
    ) -> Result<(), LengthMismatch> {
        use rayon::prelude::*;
        check(poses.len(), &[rates.len(), forces.len(), out.len()])?;
        poses
            .par_iter()
            .zip(rates.par_iter())
            .zip(forces.par_iter())
            .zip(out.par_iter_mut())
            .with_min_len(MIN_CHUNK)
            .for_each(|(((x, xd), h), o)| *o = self.fd_row(x, xd, h));
        Ok(())
    }
}
