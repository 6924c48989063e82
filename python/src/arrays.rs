//! NumPy arguments in and out: shape and dtype validation that names the argument, one row
//! or a batch of rows, and the rayon batch runner that fills NaN rows and status codes.

use crate::errors::{Error, NON_FINITE, OK};
use numpy::{
    dtype, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use rayon::prelude::*;
use std::borrow::Cow;

/// Rows smaller than this many per rayon task are not split further: below it the task
/// overhead costs more than the kernel.
const MIN_ROWS_PER_TASK: usize = 2048;

/// Most rows one batch call takes: 2²² (4 194 304), so the largest result (a Jacobian per
/// row, 36 values) stays near 1.2 GB and a copied input near 200 MB. Checked from the
/// shape, before any copy, so a broadcast view of 10⁹ rows raises instead of aborting.
pub const MAX_ROWS: usize = 1 << 22;

/// A validated array argument of rows of `W` floats: shape (W,) or (N, W).
pub struct Rows<'py> {
    array: PyReadonlyArrayDyn<'py, f64>,
    /// True when the argument was a single row of shape (W,).
    pub single: bool,
    /// Number of rows (1 for a single row).
    pub n: usize,
}

impl<'py> Rows<'py> {
    /// Validates `obj` as a float64 array of shape (W,) or (N, W), C- or F-ordered.
    /// Non-array sequences are converted with `numpy.asarray(obj, dtype=float64)`; an
    /// ndarray of another dtype is refused rather than silently cast.
    pub fn parse<const W: usize>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Self> {
        let py = obj.py();
        let arr: Bound<'py, PyUntypedArray> = match obj.cast::<PyUntypedArray>() {
            Ok(a) => a.clone(),
            Err(_) => {
                let np = py.import("numpy")?;
                let kwargs = pyo3::types::PyDict::new(py);
                kwargs.set_item("dtype", np.getattr("float64")?)?;
                let conv = np
                    .call_method("asarray", (obj,), Some(&kwargs))
                    .map_err(|_| {
                        Error::Type(format!(
                            "{name} must be a float64 array of shape ({W},) or (N, {W}), got {}",
                            type_name(obj)
                        ))
                    })?;
                conv.cast_into::<PyUntypedArray>()
                    .map_err(|_| Error::Type(format!("{name} must be an array")))?
            }
        };
        let dt = arr.dtype();
        if !dt.is_equiv_to(&dtype::<f64>(py)) {
            return Err(Error::Type(format!(
                "{name} must have dtype float64, got {}",
                dt.str().map(|s| s.to_string()).unwrap_or_default()
            ))
            .into());
        }
        let shape = arr.shape().to_vec();
        let (single, n) = match shape.as_slice() {
            [w] if *w == W => (true, 1),
            [n, w] if *w == W => (false, *n),
            _ => {
                return Err(Error::Value(format!(
                    "{name} must have shape ({W},) or (N, {W}), got {shape:?}"
                ))
                .into())
            }
        };
        if n > MAX_ROWS {
            return Err(Error::Memory(format!(
                "{name} has {n} rows, at most {MAX_ROWS} per call: split the batch"
            ))
            .into());
        }
        let typed = arr
            .cast_into::<PyArrayDyn<f64>>()
            .map_err(|_| Error::Type(format!("{name} must have dtype float64")))?;
        let array = typed
            .try_readonly()
            .map_err(|e| Error::Value(format!("{name} cannot be borrowed for reading: {e}")))?;
        Ok(Self { array, single, n })
    }

    /// The rows as one C-ordered slice of n·W values: borrowed when the array already is
    /// C-contiguous, copied otherwise (F-ordered or strided input).
    pub fn values(&self) -> Cow<'_, [f64]> {
        match self.array.as_slice() {
            Ok(s) if self.array.is_c_contiguous() => Cow::Borrowed(s),
            _ => Cow::Owned(self.array.as_array().iter().copied().collect()),
        }
    }
}

/// A second argument that must match the first one's shape exactly (`xd`, `xdd`, `forces`).
pub fn check_same(a: &Rows<'_>, b: &Rows<'_>, a_name: &str, b_name: &str) -> PyResult<()> {
    if a.single != b.single || a.n != b.n {
        return Err(Error::Value(format!(
            "{b_name} must have the same shape as {a_name}: {} vs {}",
            shape_str(b),
            shape_str(a)
        ))
        .into());
    }
    Ok(())
}

fn shape_str(r: &Rows<'_>) -> String {
    if r.single {
        "one row".into()
    } else {
        format!("{} rows", r.n)
    }
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// True when every value is finite.
pub fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Runs `f` on rows 0..n in parallel. Row i's `OUT` outputs go to `out[i*OUT..]`; a row
/// whose `f` fails keeps NaN there and gets the failure's status code; rows with non-finite
/// input (`finite_row(i)` false) get `NON_FINITE` without calling `f`.
pub fn run_batch<const OUT: usize, F, G>(n: usize, finite_row: G, f: F) -> (Vec<f64>, Vec<i32>)
where
    F: Fn(usize) -> Result<[f64; OUT], i32> + Sync,
    G: Fn(usize) -> bool + Sync,
{
    // Zeroed allocations come from calloc as untouched pages, so the first touch (and its
    // page fault) happens in the worker that writes the row, not serially up front.
    let mut out = vec![0.0; n * OUT];
    let mut status = vec![OK; n];
    out.par_chunks_mut(OUT.max(1))
        .zip(status.par_iter_mut())
        .enumerate()
        .with_min_len(MIN_ROWS_PER_TASK)
        .for_each(|(i, (o, s))| {
            let result = if finite_row(i) { f(i) } else { Err(NON_FINITE) };
            match result {
                Ok(v) => o.copy_from_slice(&v),
                Err(code) => {
                    o.fill(f64::NAN);
                    *s = code;
                }
            }
        });
    (out, status)
}

/// Wraps batch outputs as NumPy arrays of shape (n, *dims) and (n,).
pub fn batch_result<'py>(
    py: Python<'py>,
    out: Vec<f64>,
    status: Vec<i32>,
    dims: &[usize],
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let n = status.len();
    let mut shape = vec![n];
    shape.extend_from_slice(dims);
    let values = numpy::PyArray1::from_vec(py, out).reshape(shape)?;
    let status = numpy::PyArray1::from_vec(py, status);
    Ok((values.into_any(), status.into_any()))
}

/// Wraps one result row as a NumPy array of shape `dims`.
pub fn single_result<'py>(
    py: Python<'py>,
    out: Vec<f64>,
    dims: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    Ok(numpy::PyArray1::from_vec(py, out)
        .reshape(dims.to_vec())?
        .into_any())
}
