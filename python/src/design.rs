//! `shaketable.Study`: a validated design study file, candidate → table TOML, and the batch
//! candidate evaluation of `shaketable-design` over a NumPy matrix (the GIL released).

use crate::errors::Error;
use numpy::{PyArrayDescrMethods, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use shaketable_design::{Column, Evaluation, Exec, Study, COLUMNS};

/// Most candidates one `evaluate` call takes (each costs milliseconds; larger studies are
/// fanned out in chunks by the study runner).
const MAX_CANDIDATES: usize = 1 << 20;
/// Most threads `evaluate(threads=…)` starts.
const MAX_THREADS: usize = 1024;

/// A design study: the parametric family, the required box, the envelope, constraints,
/// objectives, the search and the robustness settings.
#[pyclass(name = "Study", module = "shaketable", frozen)]
pub struct PyStudy {
    study: Study,
}

fn study_error(e: shaketable_design::StudyError) -> PyErr {
    Error::Value(e.to_string()).into()
}

fn results<'py>(py: Python<'py>, ev: &[Evaluation]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let valid: Vec<bool> = ev.iter().map(|e| e.valid).collect();
    d.set_item("valid", numpy::PyArray1::from_vec(py, valid))?;
    let reason: Vec<String> = ev.iter().map(|e| e.reason.clone()).collect();
    d.set_item("reason", PyList::new(py, reason)?)?;
    for c in COLUMNS {
        if c == Column::BoxFeasible {
            let v: Vec<bool> = ev.iter().map(|e| e.box_feasible).collect();
            d.set_item(c.name(), numpy::PyArray1::from_vec(py, v))?;
        } else {
            let v: Vec<f64> = ev.iter().map(|e| e.column(c)).collect();
            d.set_item(c.name(), numpy::PyArray1::from_vec(py, v))?;
        }
    }
    Ok(d)
}

/// `obj` as a float64 array: an ndarray must already be float64 (no silent cast, as every
/// kernel of the package); other sequences go through `numpy.asarray(obj, dtype=float64)`.
fn float_array<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyAny>> {
    let py = obj.py();
    if let Ok(a) = obj.cast::<numpy::PyUntypedArray>() {
        if !a.dtype().is_equiv_to(&numpy::dtype::<f64>(py)) {
            return Err(Error::Type(format!("{name} must have dtype float64")).into());
        }
        return Ok(obj.clone());
    }
    let np = py.import("numpy")?;
    let kwargs = PyDict::new(py);
    kwargs.set_item("dtype", np.getattr("float64")?)?;
    np.call_method("asarray", (obj,), Some(&kwargs))
        .map_err(|_| Error::Type(format!("{name} must be a float64 array")).into())
}

fn pair(v: [f64; 2]) -> Vec<f64> {
    v.to_vec()
}

#[pymethods]
impl PyStudy {
    /// Reads and validates a study file (ValueError naming file:line: field = value).
    #[staticmethod]
    fn from_toml(path: std::path::PathBuf) -> PyResult<Self> {
        Study::from_path(&path)
            .map(|study| Self { study })
            .map_err(study_error)
    }

    /// Parses and validates study text; relative paths resolve against the working
    /// directory.
    #[staticmethod]
    fn from_toml_str(text: &str) -> PyResult<Self> {
        Study::from_toml_str(text, "<string>", std::path::Path::new("."))
            .map(|study| Self { study })
            .map_err(study_error)
    }

    /// The study's name.
    #[getter]
    fn name(&self) -> String {
        self.study.name.clone()
    }

    /// Parameter names, in parameter-vector order.
    #[getter]
    fn names(&self) -> Vec<String> {
        self.study.names()
    }

    /// What each parameter sets (the family knob), in parameter-vector order.
    #[getter]
    fn sets(&self) -> Vec<&'static str> {
        self.study
            .parameters
            .iter()
            .map(|p| p.knob.name())
            .collect()
    }

    /// Lower bounds, shape (k,).
    #[getter]
    fn lower<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        numpy::PyArray1::from_vec(py, self.study.lower())
    }

    /// Upper bounds, shape (k,).
    #[getter]
    fn upper<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        numpy::PyArray1::from_vec(py, self.study.upper())
    }

    /// The parameter vector of the base table, shape (k,).
    #[getter]
    fn base_vector<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        let s = &self.study;
        let v = s
            .parameters
            .iter()
            .map(|p| {
                let i = shaketable_design::KNOBS
                    .iter()
                    .position(|k| *k == p.knob)
                    .unwrap_or(0);
                s.defaults[i]
            })
            .collect();
        numpy::PyArray1::from_vec(py, v)
    }

    /// dict(algorithm, population, generations, seed).
    #[getter]
    fn search<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = &self.study.search;
        let d = PyDict::new(py);
        d.set_item("algorithm", &s.algorithm)?;
        d.set_item("population", s.population)?;
        d.set_item("generations", s.generations)?;
        d.set_item("seed", s.seed)?;
        Ok(d)
    }

    /// dict(profile, samples, seed, payload_mass, bulk_modulus, valve_gain, friction) or
    /// None.
    #[getter]
    fn robustness<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(r) = &self.study.robustness else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        d.set_item("profile", r.profile.display().to_string())?;
        d.set_item("samples", r.samples)?;
        d.set_item("seed", r.seed)?;
        d.set_item("payload_mass", pair(r.payload_mass))?;
        d.set_item("bulk_modulus", pair(r.bulk_modulus))?;
        d.set_item("valve_gain", pair(r.valve_gain))?;
        d.set_item("friction", pair(r.friction))?;
        Ok(Some(d))
    }

    /// Columns minimised.
    #[getter]
    fn objectives(&self) -> Vec<&'static str> {
        self.study.objectives.iter().map(|c| c.name()).collect()
    }

    /// (column, "<=" | ">=", value) per constraint.
    #[getter]
    fn constraints(&self) -> Vec<(&'static str, &'static str, f64)> {
        self.study
            .constraints
            .iter()
            .map(|c| (c.column.name(), c.op.as_str(), c.value))
            .collect()
    }

    /// Every result column `evaluate` returns, in order (besides `valid` and `reason`).
    #[staticmethod]
    fn columns() -> Vec<&'static str> {
        COLUMNS.iter().map(|c| c.name()).collect()
    }

    /// The required box's samples in unit coordinates, shape (m, 6): corners, face
    /// centres, interior Halton points; a pose is home + offsets + s·half_widths·u.
    fn samples<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<f64> = self
            .study
            .samples
            .iter()
            .flat_map(|u| u.iter().copied())
            .collect();
        let m = self.study.samples.len();
        Ok(numpy::PyArray1::from_vec(py, v).reshape([m, 6])?.into_any())
    }

    /// The required box: dict(half_widths, offsets).
    #[getter]
    fn required<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let r = &self.study.required;
        let d = PyDict::new(py);
        d.set_item(
            "half_widths",
            r.half_widths.iter().copied().collect::<Vec<_>>(),
        )?;
        d.set_item("offsets", r.offsets.iter().copied().collect::<Vec<_>>())?;
        d.set_item("interior", r.interior)?;
        d.set_item("max_scale", r.max_scale)?;
        d.set_item("scale_tolerance", r.scale_tolerance)?;
        Ok(d)
    }

    /// The table TOML of parameter vector `x` (shape (k,)); ValueError("code: message")
    /// when it is not a valid table.
    fn table_toml(&self, py: Python<'_>, x: &Bound<'_, PyAny>) -> PyResult<String> {
        let arr: numpy::PyReadonlyArray1<'_, f64> = float_array(x, "x")?
            .extract()
            .map_err(|_| Error::Value("x must have shape (k,)".into()))?;
        let x: Vec<f64> = arr.as_array().iter().copied().collect();
        let s = &self.study;
        py.detach(|| s.candidate(&x))
            .map(|c| c.toml)
            .map_err(|r| Error::Value(r.to_string()).into())
    }

    /// Evaluates candidates, rows of X (n, k) float64, on `threads` threads (None: rayon's
    /// default pool). Returns dict of arrays (n,): valid, reason (list), reach_<axis>_min /
    /// _max, box_scale, box_feasible, worst_lambda, peak_force, peak_flow, footprint, height.
    #[pyo3(signature = (x, threads = None))]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        threads: Option<usize>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let arr: PyReadonlyArray2<'py, f64> = float_array(x, "X")?
            .extract()
            .map_err(|_| Error::Value("X must have shape (n, k)".into()))?;
        let shape = arr.shape();
        let (n, k) = (shape[0], shape[1]);
        if k != self.study.parameters.len() {
            return Err(Error::Value(format!(
                "X has {k} columns, the study {} parameters ({})",
                self.study.parameters.len(),
                self.study.names().join(", ")
            ))
            .into());
        }
        if n > MAX_CANDIDATES {
            return Err(Error::Memory(format!(
                "X has {n} rows, at most {MAX_CANDIDATES} per call"
            ))
            .into());
        }
        if let Some(t) = threads {
            if !(1..=MAX_THREADS).contains(&t) {
                return Err(Error::Value(format!(
                    "threads = {t}: must be in [1, {MAX_THREADS}] or None"
                ))
                .into());
            }
        }
        let xs: Vec<f64> = arr.as_array().iter().copied().collect();
        let s = &self.study;
        let ev = py.detach(|| match threads {
            None => Ok(shaketable_design::evaluate_batch(s, &xs, Exec::Parallel)),
            Some(t) => rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .map(|pool| {
                    pool.install(|| shaketable_design::evaluate_batch(s, &xs, Exec::Parallel))
                })
                .map_err(|e| e.to_string()),
        });
        let ev = ev.map_err(|e| Error::Value(format!("cannot start {threads:?} threads: {e}")))?;
        results(py, &ev)
    }

    /// The same dict for the base table itself (n = 1).
    fn evaluate_reference<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = &self.study;
        let e = py.detach(|| shaketable_design::evaluate_table(s, &s.base));
        results(py, &[e])
    }

    fn __repr__(&self) -> String {
        format!(
            "Study({:?}, {} parameters)",
            self.study.name,
            self.study.parameters.len()
        )
    }
}
