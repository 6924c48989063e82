//! The `shaketable._shaketable` extension module: the Rust kernels behind the Python package.
//!
//! Nothing is computed here: every function forwards to `shaketable-kinematics`,
//! `shaketable-dynamics` or the controller's vibration analysis, adding only argument
//! validation, batching over NumPy rows with rayon (the GIL released) and the conversion of
//! Rust errors into the exception tree.
#![doc = include_str!("../README.md")]

mod arrays;
mod design;
mod dynamics;
mod errors;
mod table;
mod vibration;

use pyo3::prelude::*;

#[pymodule]
fn _shaketable(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<table::PyTable>()?;
    m.add_class::<dynamics::PyPayload>()?;
    m.add_class::<design::PyStudy>()?;
    m.add_function(wrap_pyfunction!(vibration::frf_h1, m)?)?;
    errors::register(m)?;
    Ok(())
}
