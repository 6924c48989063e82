//! `shaketable.Payload` and the dynamics kernels on `Table`: inverse dynamics (actuator
//! forces from pose, rates, accelerations) and forward dynamics (the inverse), one row or a
//! NumPy batch, all through `shaketable-dynamics`.

use crate::arrays::{batch_result, check_same, finite, run_batch, single_result, Rows};
use crate::errors::{ik_status, Error, NON_FINITE, SINGULAR};
use pyo3::prelude::*;
use shaketable_dynamics::{Dynamics, DynamicsError, ModelError, Payload};
use shaketable_kinematics::{Matrix3, Pose, PoseRates, Table, Vector3, Vector6};

impl From<DynamicsError> for Error {
    fn from(e: DynamicsError) -> Self {
        match e {
            DynamicsError::Ik(ik) => Error::Ik(ik),
            DynamicsError::UJointLocked { actuator, .. }
            | DynamicsError::DeadCentre { actuator, .. } => Error::Singular {
                message: e.to_string(),
                actuator: Some(actuator.name()),
            },
            DynamicsError::NonFinite => Error::Value(e.to_string()),
            _ => Error::Singular {
                message: e.to_string(),
                actuator: None,
            },
        }
    }
}

/// Batch status code of a dynamics failure.
pub fn dynamics_status(e: &DynamicsError) -> i32 {
    match e {
        DynamicsError::Ik(ik) => ik_status(ik),
        DynamicsError::NonFinite => NON_FINITE,
        _ => SINGULAR,
    }
}

/// A table's inertial model that cannot be built is a geometry error of the table file;
/// the body name is the closest thing to a field the model has.
pub fn model_error(e: &ModelError) -> Error {
    use shaketable_kinematics::config::GeometryError;
    let field = match e {
        ModelError::BadMass { body, .. } | ModelError::BadInertia { body } => body.name(),
        ModelError::NonPlanarCylinder { actuator, .. } => actuator.name(),
        _ => "platform.home",
    };
    Error::Geometry(GeometryError {
        field: field.into(),
        message: e.to_string(),
    })
}

fn vec3(v: &Bound<'_, PyAny>, name: &str) -> PyResult<Vector3> {
    let a: Vec<f64> = v
        .extract()
        .map_err(|_| Error::Type(format!("{name} must be a sequence of 3 floats")))?;
    if a.len() != 3 {
        return Err(Error::Value(format!("{name} must have 3 values, got {}", a.len())).into());
    }
    Ok(Vector3::new(a[0], a[1], a[2]))
}

fn mat3(v: &Bound<'_, PyAny>, name: &str) -> PyResult<Matrix3> {
    let rows: Vec<Vec<f64>> = v
        .extract()
        .map_err(|_| Error::Type(format!("{name} must be a 3x3 array of floats")))?;
    if rows.len() != 3 || rows.iter().any(|r| r.len() != 3) {
        return Err(Error::Value(format!("{name} must have shape (3, 3)")).into());
    }
    Ok(Matrix3::from_fn(|r, c| rows[r][c]))
}

/// A rigid payload bolted to the platform.
#[pyclass(name = "Payload", module = "shaketable", frozen)]
#[derive(Clone)]
pub struct PyPayload {
    pub(crate) payload: Payload,
}

#[pymethods]
impl PyPayload {
    #[new]
    #[pyo3(signature = (mass, com = None, inertia = None))]
    fn new(
        mass: f64,
        com: Option<&Bound<'_, PyAny>>,
        inertia: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let com = com.map(|c| vec3(c, "com")).transpose()?.unwrap_or_default();
        let inertia = inertia
            .map(|i| mat3(i, "inertia"))
            .transpose()?
            .unwrap_or_else(Matrix3::zeros);
        Self::checked(Payload { mass, com, inertia })
    }

    /// A point mass at `com` (platform frame, relative to P).
    #[staticmethod]
    fn point_mass(mass: f64, com: &Bound<'_, PyAny>) -> PyResult<Self> {
        Self::checked(Payload::point_mass(mass, vec3(com, "com")?))
    }

    /// A solid box of `mass` with edge lengths `size` along the platform axes at `com`.
    #[staticmethod]
    #[pyo3(signature = (mass, size, com = None))]
    fn solid_box(
        mass: f64,
        size: &Bound<'_, PyAny>,
        com: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let com = com.map(|c| vec3(c, "com")).transpose()?.unwrap_or_default();
        Self::checked(Payload::solid_box(mass, vec3(size, "size")?, com))
    }

    #[getter]
    fn mass(&self) -> f64 {
        self.payload.mass
    }

    #[getter]
    fn com<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        single_result(py, self.payload.com.as_slice().to_vec(), &[3])
    }

    #[getter]
    fn inertia<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let i = &self.payload.inertia;
        let rows: Vec<f64> = (0..9).map(|k| i[(k / 3, k % 3)]).collect();
        single_result(py, rows, &[3, 3])
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, pyo3::types::PyTuple>> {
        let py = slf.py();
        let p = slf.get().payload;
        let com = vec![p.com.x, p.com.y, p.com.z];
        let inertia: Vec<Vec<f64>> = (0..3)
            .map(|r| (0..3).map(|c| p.inertia[(r, c)]).collect())
            .collect();
        let args = (p.mass, com, inertia).into_pyobject(py)?;
        pyo3::types::PyTuple::new(py, [py.get_type::<Self>().into_any(), args.into_any()])
    }

    fn __repr__(&self) -> String {
        let p = &self.payload;
        format!(
            "Payload(mass={}, com=[{}, {}, {}])",
            p.mass, p.com.x, p.com.y, p.com.z
        )
    }
}

impl PyPayload {
    fn checked(payload: Payload) -> PyResult<Self> {
        let finite = payload.mass.is_finite()
            && payload.com.iter().all(|v| v.is_finite())
            && payload.inertia.iter().all(|v| v.is_finite());
        if !finite || payload.mass < 0.0 {
            return Err(Error::Value(format!(
                "payload mass, com and inertia must be finite and mass >= 0, got mass {}",
                payload.mass
            ))
            .into());
        }
        Ok(Self { payload })
    }
}

fn model(table: &Table, payload: Option<&PyPayload>) -> PyResult<Dynamics> {
    let p = payload.map(|p| p.payload).unwrap_or(Payload::NONE);
    Dynamics::with_payload(table, p).map_err(|e| match e {
        // The table validated on its own, so a failure that names the platform is the
        // payload's.
        ModelError::BadMass { .. } | ModelError::BadInertia { .. }
            if payload.is_some() && Dynamics::new(table).is_ok() =>
        {
            Error::Value(format!("payload: {e}")).into()
        }
        other => model_error(&other).into(),
    })
}

fn row6(v: &[f64]) -> Vector6 {
    Vector6::from_column_slice(&v[..6])
}

/// Shared driver of inverse and forward dynamics: three (N, 6) inputs, one (N, 6) output.
fn three_rows<'py, F>(
    py: Python<'py>,
    args: [(&Bound<'py, PyAny>, &str); 3],
    f: F,
) -> PyResult<Bound<'py, PyAny>>
where
    F: Fn(&Pose, &PoseRates, &Vector6) -> Result<Vector6, DynamicsError> + Sync,
{
    let a = Rows::parse::<6>(args[0].0, args[0].1)?;
    let b = Rows::parse::<6>(args[1].0, args[1].1)?;
    let c = Rows::parse::<6>(args[2].0, args[2].1)?;
    check_same(&a, &b, args[0].1, args[1].1)?;
    check_same(&a, &c, args[0].1, args[2].1)?;
    let (va, vb, vc) = (a.values(), b.values(), c.values());
    if a.single {
        for (v, (_, name)) in [(&va, args[0]), (&vb, args[1]), (&vc, args[2])] {
            if !finite(v) {
                return Err(
                    Error::Value(format!("{name} must be finite, got {:?}", &v[..])).into(),
                );
            }
        }
        let out = f(&Pose::from_vector(&row6(&va)), &row6(&vb), &row6(&vc)).map_err(Error::from)?;
        return single_result(py, out.as_slice().to_vec(), &[6]);
    }
    let (out, status) = py.detach(|| {
        run_batch::<6, _, _>(
            a.n,
            |i| {
                let r = 6 * i..6 * i + 6;
                finite(&va[r.clone()]) && finite(&vb[r.clone()]) && finite(&vc[r])
            },
            |i| {
                let k = 6 * i;
                f(
                    &Pose::from_vector(&row6(&va[k..])),
                    &row6(&vb[k..]),
                    &row6(&vc[k..]),
                )
                .map(|v| v.into())
                .map_err(|e| dynamics_status(&e))
            },
        )
    });
    let pair = batch_result(py, out, status, &[6])?;
    Ok(pyo3::types::PyTuple::new(py, [pair.0, pair.1])?.into_any())
}

/// `Table.inverse_dynamics`: actuator forces (N, positive extends) at pose(s) x, rates xd,
/// accelerations xdd.
pub fn inverse_dynamics<'py>(
    table: &Table,
    py: Python<'py>,
    args: [&Bound<'py, PyAny>; 3],
    payload: Option<&PyPayload>,
) -> PyResult<Bound<'py, PyAny>> {
    let dynamics = model(table, payload)?;
    three_rows(
        py,
        [(args[0], "x"), (args[1], "xd"), (args[2], "xdd")],
        |p, r, a| dynamics.inverse_dynamics(p, r, a).map(|id| id.forces),
    )
}

/// `Table.forward_dynamics`: pose accelerations at pose(s) x and rates xd under actuator
/// forces (N).
pub fn forward_dynamics<'py>(
    table: &Table,
    py: Python<'py>,
    args: [&Bound<'py, PyAny>; 3],
    payload: Option<&PyPayload>,
) -> PyResult<Bound<'py, PyAny>> {
    let dynamics = model(table, payload)?;
    three_rows(
        py,
        [(args[0], "x"), (args[1], "xd"), (args[2], "forces")],
        |p, r, f| dynamics.forward_dynamics(p, r, f),
    )
}
