//! The exception tree (`ShakeTableError` and its subclasses) and the one conversion from the
//! Rust errors into it; the integer status codes of batch rows.
//!
//! Every Rust error reaches Python through [`Error`] and its single `From<Error> for PyErr`,
//! so the mapping from a Rust variant to an exception class and its attributes lives here and
//! nowhere else (the layout of polars' `exceptions.rs` + `error.rs`).

use pyo3::exceptions::{PyException, PyMemoryError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::BoundObject;
use shaketable_kinematics::config::GeometryError as RustGeometryError;
use shaketable_kinematics::{FkError, IkError, IkErrorKind};

pyo3::create_exception!(
    shaketable,
    ShakeTableError,
    PyException,
    "Root of every error the shaketable kernels raise."
);
pyo3::create_exception!(
    shaketable,
    UnreachablePose,
    ShakeTableError,
    "A pose the table cannot attain: `.actuator` names the first actuator (S1..T3) that \
     cannot, `.margin` says by how much (m or rad), `.kind` says which limit."
);
pyo3::create_exception!(
    shaketable,
    GeometryError,
    ShakeTableError,
    "A table file that cannot be used: `.field` is the dotted path of the offending field."
);
pyo3::create_exception!(
    shaketable,
    NotConverged,
    ShakeTableError,
    "An iterative solve (forward kinematics) stopped without meeting its tolerance: \
     `.iterations` and `.residual` (m)."
);
pyo3::create_exception!(
    shaketable,
    SingularPose,
    ShakeTableError,
    "The mechanism is singular at the state (dead centre, locked U joint, dependent leg \
     lines): the quantity asked for is not determined. `.actuator` names the leg when one is \
     to blame, else None."
);

/// Status code of a batch row: the computation succeeded.
pub const OK: i32 = 0;
/// Status: an actuator left its stroke.
pub const STROKE: i32 = 1;
/// Status: a crank angle left its range.
pub const CRANK_ANGLE: i32 = 2;
/// Status: a crank rod cannot reach its platform joint.
pub const ROD_REACH: i32 = 3;
/// Status: two joint centres coincide.
pub const DEGENERATE: i32 = 4;
/// Status: an input of the row is NaN or infinite.
pub const NON_FINITE: i32 = 5;
/// Status: forward kinematics did not converge.
pub const NOT_CONVERGED: i32 = 6;
/// Status: the mechanism is singular at the row's state.
pub const SINGULAR: i32 = 7;

/// The codes with their names, exported to Python as `STATUS_CODES`.
pub const STATUS_CODES: [(&str, i32); 8] = [
    ("OK", OK),
    ("STROKE", STROKE),
    ("CRANK_ANGLE", CRANK_ANGLE),
    ("ROD_REACH", ROD_REACH),
    ("DEGENERATE", DEGENERATE),
    ("NON_FINITE", NON_FINITE),
    ("NOT_CONVERGED", NOT_CONVERGED),
    ("SINGULAR", SINGULAR),
];

/// Everything that can go wrong below the Python boundary.
#[derive(Debug)]
pub enum Error {
    /// IK failed.
    Ik(IkError),
    /// FK failed.
    Fk(FkError),
    /// The table file is unusable.
    Geometry(RustGeometryError),
    /// The mechanism is singular at a state; `actuator` is the leg to blame, if any.
    Singular {
        /// Message.
        message: String,
        /// Leg name.
        actuator: Option<&'static str>,
    },
    /// An argument has the wrong shape or value (→ `ValueError`).
    Value(String),
    /// An argument has the wrong type or dtype (→ `TypeError`).
    Type(String),
    /// An argument asks for more than a call computes or allocates (→ `MemoryError`,
    /// raised before anything is allocated).
    Memory(String),
}

impl From<IkError> for Error {
    fn from(e: IkError) -> Self {
        Self::Ik(e)
    }
}

impl From<FkError> for Error {
    fn from(e: FkError) -> Self {
        Self::Fk(e)
    }
}

impl From<RustGeometryError> for Error {
    fn from(e: RustGeometryError) -> Self {
        Self::Geometry(e)
    }
}

/// Short name of an IK failure, the `.kind` attribute of `UnreachablePose`.
fn ik_kind(kind: &IkErrorKind) -> &'static str {
    match kind {
        IkErrorKind::StrokeExceeded { .. } => "stroke",
        IkErrorKind::CrankAngleOutOfRange { .. } => "crank_angle",
        IkErrorKind::RodCannotReach { .. } => "rod_reach",
        IkErrorKind::NonFinitePose => "non_finite",
        _ => "degenerate",
    }
}

/// Batch status code of an IK failure.
pub fn ik_status(e: &IkError) -> i32 {
    match e.kind {
        IkErrorKind::StrokeExceeded { .. } => STROKE,
        IkErrorKind::CrankAngleOutOfRange { .. } => CRANK_ANGLE,
        IkErrorKind::RodCannotReach { .. } => ROD_REACH,
        IkErrorKind::NonFinitePose => NON_FINITE,
        _ => DEGENERATE,
    }
}

/// Batch status code of an FK failure.
pub fn fk_status(e: &FkError) -> i32 {
    match e {
        FkError::NotConverged { .. } => NOT_CONVERGED,
        FkError::Singular { .. } => SINGULAR,
        FkError::Ik(ik) => ik_status(ik),
        FkError::NonFiniteLengths => NON_FINITE,
        _ => NOT_CONVERGED,
    }
}

fn py_obj<'py, T: IntoPyObject<'py>>(py: Python<'py>, v: T) -> Option<Py<PyAny>> {
    v.into_pyobject(py).ok().map(|b| b.into_any().unbind())
}

fn raise<T: pyo3::PyTypeInfo, const N: usize>(
    py: Python<'_>,
    message: String,
    attrs: [(&str, Option<Py<PyAny>>); N],
) -> PyErr {
    let err = PyErr::new::<T, _>(message);
    let value = err.value(py);
    for (name, v) in attrs {
        // Setting an attribute on a fresh exception instance fails only when memory is
        // exhausted; the exception still carries its message then.
        if let Some(v) = v {
            let _ = value.setattr(name, v.bind(py));
        }
    }
    err
}

fn unreachable(py: Python<'_>, e: &IkError) -> PyErr {
    raise::<UnreachablePose, 3>(
        py,
        e.to_string(),
        [
            ("actuator", py_obj(py, e.actuator.name())),
            ("margin", py_obj(py, e.margin())),
            ("kind", py_obj(py, ik_kind(&e.kind))),
        ],
    )
}

impl From<Error> for PyErr {
    fn from(e: Error) -> Self {
        Python::attach(|py| match e {
            Error::Ik(e) => unreachable(py, &e),
            Error::Fk(FkError::Ik(ik)) => unreachable(py, &ik),
            Error::Fk(fe) => {
                let (iterations, residual) = match fe {
                    FkError::NotConverged {
                        iterations,
                        residual,
                    } => (iterations, residual),
                    FkError::Singular { iterations } => (iterations, f64::NAN),
                    _ => (0, f64::NAN),
                };
                raise::<NotConverged, 2>(
                    py,
                    fe.to_string(),
                    [
                        ("iterations", py_obj(py, iterations)),
                        ("residual", py_obj(py, residual)),
                    ],
                )
            }
            Error::Geometry(g) => raise::<GeometryError, 1>(
                py,
                g.to_string(),
                [("field", py_obj(py, g.field.clone()))],
            ),
            Error::Singular { message, actuator } => {
                raise::<SingularPose, 1>(py, message, [("actuator", py_obj(py, actuator))])
            }
            Error::Value(m) => PyValueError::new_err(m),
            Error::Type(m) => PyTypeError::new_err(m),
            Error::Memory(m) => PyMemoryError::new_err(m),
        })
    }
}

/// Adds the exception classes and the status codes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("ShakeTableError", py.get_type::<ShakeTableError>())?;
    m.add("UnreachablePose", py.get_type::<UnreachablePose>())?;
    m.add("GeometryError", py.get_type::<GeometryError>())?;
    m.add("NotConverged", py.get_type::<NotConverged>())?;
    m.add("SingularPose", py.get_type::<SingularPose>())?;
    let codes = pyo3::types::PyDict::new(py);
    for (name, code) in STATUS_CODES {
        codes.set_item(name, code)?;
    }
    m.add("STATUS_CODES", codes)?;
    Ok(())
}
