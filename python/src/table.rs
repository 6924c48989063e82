//! `shaketable.Table`: a validated table file and the kinematic kernels on it (IK, Jacobian,
//! condition number, FK, workspace), each for one pose or a NumPy batch.

use crate::arrays::{batch_result, finite, run_batch, single_result, Rows};
use crate::dynamics::{self, PyPayload};
use crate::errors::{fk_status, ik_status, Error};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use shaketable_kinematics::config::TableConfig;
use shaketable_kinematics::workspace::{self, SweepOptions};
use shaketable_kinematics::{FkOptions, Pose, Table, Vector6};

/// Which Jacobian `jacobian(frame=…)` returns.
#[derive(Clone, Copy)]
enum Frame {
    Pose,
    Twist,
}

fn frame_arg(frame: &str) -> PyResult<Frame> {
    match frame {
        "pose" => Ok(Frame::Pose),
        "twist" => Ok(Frame::Twist),
        other => Err(Error::Value(format!(
            "frame must be \"pose\" or \"twist\", got {other:?}"
        ))
        .into()),
    }
}

/// Most Newton iterations `fk` takes per row.
const MAX_FK_ITERATIONS: u32 = 1000;

fn pose_of(v: &[f64]) -> Pose {
    Pose::from_array([v[0], v[1], v[2], v[3], v[4], v[5]])
}

fn vector_of(v: &[f64]) -> Vector6 {
    Vector6::from_column_slice(&v[..6])
}

fn require_finite(v: &[f64], name: &str) -> PyResult<()> {
    if finite(v) {
        Ok(())
    } else {
        Err(Error::Value(format!("{name} must be finite, got {v:?}")).into())
    }
}

/// True for a finite value > 0 (false for NaN).
fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

fn matrix_row_major(m: &shaketable_kinematics::Matrix6) -> [f64; 36] {
    let mut o = [0.0; 36];
    for r in 0..6 {
        for c in 0..6 {
            o[r * 6 + c] = m[(r, c)];
        }
    }
    o
}

/// The table model (geometry, limits, inertia) with its kinematic kernels.
#[pyclass(name = "Table", module = "shaketable", frozen)]
pub struct PyTable {
    pub(crate) config: TableConfig,
}

impl PyTable {
    pub(crate) fn table(&self) -> &Table {
        &self.config.table
    }
}

fn jacobian_of(table: &Table, x: &[f64], frame: Frame) -> Result<[f64; 36], Error> {
    let ik = table.ik(&pose_of(x))?;
    let j = match frame {
        Frame::Pose => table.jacobian(&ik.legs),
        Frame::Twist => table.jacobian_twist(&ik.legs),
    };
    Ok(matrix_row_major(&j))
}

#[pymethods]
impl PyTable {
    /// The reference table shipped with the project.
    #[staticmethod]
    fn reference() -> Self {
        Self {
            config: TableConfig::reference(),
        }
    }

    /// Reads and validates a table TOML file.
    #[staticmethod]
    fn from_toml(path: std::path::PathBuf) -> PyResult<Self> {
        let config = TableConfig::from_path(&path).map_err(Error::from)?;
        Ok(Self { config })
    }

    /// Parses and validates table TOML text.
    #[staticmethod]
    fn from_toml_str(text: &str) -> PyResult<Self> {
        let config = TableConfig::from_toml_str(text).map_err(Error::from)?;
        Ok(Self { config })
    }

    /// The table as TOML text.
    fn to_toml(&self) -> String {
        self.config.to_toml()
    }

    /// Pickling: a table is rebuilt from its TOML text.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let ctor = py.get_type::<Self>().getattr("from_toml_str")?;
        let args = PyTuple::new(py, [slf.get().config.to_toml()])?;
        PyTuple::new(py, [ctor, args.into_any()])
    }

    fn __repr__(&self) -> String {
        format!("Table({:?})", self.config.file.name)
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<Self>()
            .map(|o| o.get().config.table == self.config.table)
            .unwrap_or(false)
    }

    /// The table's name from its file.
    #[getter]
    fn name(&self) -> String {
        self.config.file.name.clone()
    }

    /// Home pose [x, y, z, roll, pitch, yaw].
    #[getter]
    fn home<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        single_result(
            py,
            self.table().home().to_vector().as_slice().to_vec(),
            &[6],
        )
    }

    /// Actuator names in array order.
    #[getter]
    fn actuators(&self) -> Vec<&'static str> {
        shaketable_kinematics::ACTUATORS
            .iter()
            .map(|a| a.name())
            .collect()
    }

    /// Actuator lengths S1..T3 (m) at pose(s) `x`.
    fn ik<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let rows = Rows::parse::<6>(x, "x")?;
        let v = rows.values();
        let table = *self.table();
        if rows.single {
            require_finite(&v, "x")?;
            let ik = table.ik(&pose_of(&v)).map_err(Error::from)?;
            return single_result(py, ik.lengths.as_slice().to_vec(), &[6]);
        }
        let (out, status) = py.detach(|| {
            run_batch::<6, _, _>(
                rows.n,
                |_| true,
                |i| {
                    table
                        .ik(&pose_of(&v[6 * i..]))
                        .map(|ik| ik.lengths.into())
                        .map_err(|e| ik_status(&e))
                },
            )
        });
        tuple(py, batch_result(py, out, status, &[6])?)
    }

    /// Crank angles θ of T1..T3 (rad) at pose(s) `x`, with the limits of `ik`.
    fn crank_angles<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let rows = Rows::parse::<6>(x, "x")?;
        let v = rows.values();
        let table = *self.table();
        if rows.single {
            require_finite(&v, "x")?;
            let ik = table.ik(&pose_of(&v)).map_err(Error::from)?;
            return single_result(py, ik.crank_angles.to_vec(), &[3]);
        }
        let (out, status) = py.detach(|| {
            run_batch::<3, _, _>(
                rows.n,
                |_| true,
                |i| {
                    table
                        .ik(&pose_of(&v[6 * i..]))
                        .map(|ik| ik.crank_angles)
                        .map_err(|e| ik_status(&e))
                },
            )
        });
        tuple(py, batch_result(py, out, status, &[3])?)
    }

    /// Jacobian at pose(s) `x`: the paper's J (frame="pose") or J_twist (frame="twist").
    #[pyo3(signature = (x, frame = "pose"))]
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        frame: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let frame = frame_arg(frame)?;
        let rows = Rows::parse::<6>(x, "x")?;
        let v = rows.values();
        let table = *self.table();
        if rows.single {
            require_finite(&v, "x")?;
            let j = jacobian_of(&table, &v, frame)?;
            return single_result(py, j.to_vec(), &[6, 6]);
        }
        let (out, status) = py.detach(|| {
            run_batch::<36, _, _>(
                rows.n,
                |_| true,
                |i| {
                    jacobian_of(&table, &v[6 * i..], frame).map_err(|e| match e {
                        Error::Ik(ik) => ik_status(&ik),
                        _ => crate::errors::DEGENERATE,
                    })
                },
            )
        });
        tuple(py, batch_result(py, out, status, &[6, 6])?)
    }

    /// Condition number λ = ‖J‖₂‖J⁻¹‖₂ of the paper's J (eq. 18) at pose(s) `x`.
    fn condition_number<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let rows = Rows::parse::<6>(x, "x")?;
        let v = rows.values();
        let table = *self.table();
        let lambda = |x: &[f64]| -> Result<[f64; 1], shaketable_kinematics::IkError> {
            let ik = table.ik(&pose_of(x))?;
            Ok([table.condition_number(&ik.legs)])
        };
        if rows.single {
            require_finite(&v, "x")?;
            let l = lambda(&v).map_err(Error::from)?;
            return Ok(l[0].into_pyobject(py)?.into_any());
        }
        let (out, status) = py.detach(|| {
            run_batch::<1, _, _>(
                rows.n,
                |_| true,
                |i| lambda(&v[6 * i..]).map_err(|e| ik_status(&e)),
            )
        });
        tuple(py, batch_result(py, out, status, &[])?)
    }

    /// Forward kinematics: the pose(s) whose actuator lengths are `lengths`.
    #[pyo3(signature = (lengths, guess = None, *, tolerance = 1e-12, max_iterations = 30))]
    fn fk<'py>(
        &self,
        py: Python<'py>,
        lengths: &Bound<'py, PyAny>,
        guess: Option<&Bound<'py, PyAny>>,
        tolerance: f64,
        max_iterations: u32,
    ) -> PyResult<Bound<'py, PyAny>> {
        if !positive(tolerance) {
            return Err(Error::Value(format!("tolerance must be > 0, got {tolerance}")).into());
        }
        if !(1..=MAX_FK_ITERATIONS).contains(&max_iterations) {
            return Err(Error::Value(format!(
                "max_iterations must be 1…{MAX_FK_ITERATIONS}, got {max_iterations}"
            ))
            .into());
        }
        let opts = FkOptions {
            max_iterations,
            tolerance,
            ..FkOptions::default()
        };
        let rows = Rows::parse::<6>(lengths, "lengths")?;
        let l = rows.values();
        let table = *self.table();
        let home = table.home().to_vector();
        let guess_rows = guess.map(|g| Rows::parse::<6>(g, "guess")).transpose()?;
        if let Some(g) = &guess_rows {
            if !g.single && (rows.single || g.n != rows.n) {
                return Err(Error::Value(format!(
                    "guess must have shape (6,) or the shape of lengths ({} rows), got {} rows",
                    rows.n, g.n
                ))
                .into());
            }
        }
        let g_values = guess_rows.as_ref().map(|g| (g.single, g.values()));
        let guess_at = |i: usize| -> Pose {
            match &g_values {
                None => Pose::from_vector(&home),
                Some((true, g)) => pose_of(g),
                Some((false, g)) => pose_of(&g[6 * i..]),
            }
        };
        if rows.single {
            require_finite(&l, "lengths")?;
            let g = guess_at(0);
            if !g.is_finite() {
                return Err(Error::Value("guess must be finite".into()).into());
            }
            let sol = table.fk(&vector_of(&l), &g, &opts).map_err(Error::from)?;
            return single_result(py, sol.pose.to_vector().as_slice().to_vec(), &[6]);
        }
        let (out, status) = py.detach(|| {
            run_batch::<6, _, _>(
                rows.n,
                |i| finite(&l[6 * i..6 * i + 6]) && guess_at(i).is_finite(),
                |i| {
                    table
                        .fk(&vector_of(&l[6 * i..]), &guess_at(i), &opts)
                        .map(|s| s.pose.to_vector().into())
                        .map_err(|e| fk_status(&e))
                },
            )
        });
        tuple(py, batch_result(py, out, status, &[6])?)
    }

    /// Actuator forces (N, positive extends) at pose(s) x, rates xd, accelerations xdd.
    #[pyo3(signature = (x, xd, xdd, payload = None))]
    fn inverse_dynamics<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        xd: &Bound<'py, PyAny>,
        xdd: &Bound<'py, PyAny>,
        payload: Option<PyRef<'py, PyPayload>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        dynamics::inverse_dynamics(self.table(), py, [x, xd, xdd], payload.as_deref())
    }

    /// Pose accelerations at pose(s) x and rates xd under actuator forces (N).
    #[pyo3(signature = (x, xd, forces, payload = None))]
    fn forward_dynamics<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        xd: &Bound<'py, PyAny>,
        forces: &Bound<'py, PyAny>,
        payload: Option<PyRef<'py, PyPayload>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        dynamics::forward_dynamics(self.table(), py, [x, xd, forces], payload.as_deref())
    }

    /// Table 1: per-axis reach from home, (6, 2) [min, max] in m and rad, and the limit
    /// that ends each side.
    #[pyo3(signature = (*, step_translation = 0.002, step_rotation = 0.0005, tolerance = 1e-7))]
    fn workspace_reach<'py>(
        &self,
        py: Python<'py>,
        step_translation: f64,
        step_rotation: f64,
        tolerance: f64,
    ) -> PyResult<Bound<'py, PyTuple>> {
        for (name, v) in [
            ("step_translation", step_translation),
            ("step_rotation", step_rotation),
            ("tolerance", tolerance),
        ] {
            if !positive(v) {
                return Err(Error::Value(format!("{name} must be > 0, got {v}")).into());
            }
        }
        let opts = SweepOptions {
            step_translation,
            step_rotation,
            tolerance,
            ..SweepOptions::default()
        };
        // The steps set the sweep's size: bounded before anything is allocated.
        opts.check().map_err(|e| Error::Value(e.to_string()))?;
        let table = *self.table();
        let reach = py.detach(|| workspace::table1(&table, &opts));
        let mut values = Vec::with_capacity(12);
        let mut labels = Vec::with_capacity(6);
        for r in &reach {
            values.push(r.min.value);
            values.push(r.max.value);
            labels.push((r.min.limited_by.clone(), r.max.limited_by.clone()));
        }
        let values = single_result(py, values, &[6, 2])?;
        PyTuple::new(py, [values, labels.into_pyobject(py)?.into_any()])
    }

    /// Fig. 6: λ over a grid. kind="position": x, y at heave +200 mm; kind="orientation":
    /// roll, pitch at yaw 3°. Returns (u, v, values) with values[j, i] at (u[i], v[j]).
    #[pyo3(signature = (kind, n = 41, half = None))]
    fn condition_map<'py>(
        &self,
        py: Python<'py>,
        kind: &str,
        n: usize,
        half: Option<f64>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        if n < 2 {
            return Err(Error::Value(format!("n must be ≥ 2, got {n}")).into());
        }
        // n² poses: bounded before the grid is allocated.
        workspace::check_map_grid("n", n).map_err(|e| Error::Memory(e.to_string()))?;
        if let Some(h) = half {
            if !positive(h) {
                return Err(Error::Value(format!("half must be > 0, got {h}")).into());
            }
        }
        let table = *self.table();
        let map = match kind {
            "position" => {
                let h = half.unwrap_or(0.25);
                py.detach(|| workspace::position_map(&table, h, n))
            }
            "orientation" => {
                let h = half.unwrap_or(5.0_f64.to_radians());
                py.detach(|| workspace::orientation_map(&table, h, n))
            }
            other => {
                return Err(Error::Value(format!(
                    "kind must be \"position\" or \"orientation\", got {other:?}"
                ))
                .into())
            }
        };
        let u = single_result(py, map.u.clone(), &[n])?;
        let v = single_result(py, map.v.clone(), &[n])?;
        let values = single_result(py, map.values.clone(), &[n, n])?;
        PyTuple::new(py, [u, v, values])
    }
}

/// A (values, status) pair as a Python tuple.
fn tuple<'py>(
    py: Python<'py>,
    pair: (Bound<'py, PyAny>, Bound<'py, PyAny>),
) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyTuple::new(py, [pair.0, pair.1])?.into_any())
}
