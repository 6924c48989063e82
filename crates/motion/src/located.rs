//! The form every configuration error of the project's input files takes:
//! `file[:line][: field][ = value]: problem`, shared by the deployment's and the test file's
//! errors so the two read alike.

use core::fmt;

/// Writes `file[:line][: field][ = value]: problem`. An empty `field` is left out (the
/// whole file, or a parser error that names no field).
pub fn write_located(
    f: &mut fmt::Formatter<'_>,
    file: &dyn fmt::Display,
    line: Option<u64>,
    field: &str,
    value: Option<&str>,
    problem: &dyn fmt::Display,
) -> fmt::Result {
    write!(f, "{file}")?;
    if let Some(l) = line {
        write!(f, ":{l}")?;
    }
    if !field.is_empty() {
        write!(f, ": {field}")?;
    }
    match value {
        Some(v) => write!(f, " = {v}: {problem}"),
        None => write!(f, ": {problem}"),
    }
}
