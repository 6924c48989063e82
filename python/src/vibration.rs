//! Vibration-test analysis over NumPy: the 6×6 H1 frequency response estimate of the
//! controller's system identification (`shaketable_vibration::frf::estimate`),
//! for drive and response records such as the controller's telemetry.

use crate::arrays::Rows;
use crate::errors::Error;
use numpy::{Complex64, PyArray1, PyArrayMethods};
use pyo3::prelude::*;

fn rows6(v: &[f64]) -> Vec<[f64; 6]> {
    v.chunks_exact(6)
        .map(|c| core::array::from_fn(|i| c.get(i).copied().unwrap_or(f64::NAN)))
        .collect()
}

/// `frf_h1(drive, response, fs, frame=1024, band=None)`: H1 = G_yx G_xx⁻¹ and the multiple
/// coherence of each output from drive and response records of shape (N, 6), Welch frames
/// of `frame` points (Hann, 50 % overlap, mean removed per frame). Returns
/// `(frequency (K,), h (K, 6, 6) complex, coherence (K, 6))` over the lines in `band`
/// (default: all lines above DC).
#[pyfunction]
#[pyo3(signature = (drive, response, fs, frame = 1024, band = None))]
#[allow(clippy::type_complexity)]
pub fn frf_h1<'py>(
    py: Python<'py>,
    drive: &Bound<'py, PyAny>,
    response: &Bound<'py, PyAny>,
    fs: f64,
    frame: usize,
    band: Option<(f64, f64)>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let x = Rows::parse::<6>(drive, "drive")?;
    let y = Rows::parse::<6>(response, "response")?;
    if x.single || y.single {
        return Err(Error::Value("drive and response must have shape (N, 6)".into()).into());
    }
    let (xv, yv) = (rows6(&x.values()), rows6(&y.values()));
    let band = band.unwrap_or((f64::MIN_POSITIVE, 0.5 * fs));
    let frf = py
        .detach(|| shaketable_vibration::frf::estimate(&xv, &yv, fs, frame, band))
        .map_err(|e| Error::Value(e.to_string()))?;
    let keep: Vec<usize> = frf
        .frequency
        .iter()
        .enumerate()
        .filter(|(_, f)| **f >= band.0 && **f <= band.1)
        .map(|(k, _)| k)
        .collect();
    let k = keep.len();
    let freq: Vec<f64> = keep.iter().map(|&i| frf.frequency[i]).collect();
    let mut h = Vec::with_capacity(k * 36);
    let mut coh = Vec::with_capacity(k * 6);
    for &i in &keep {
        let m = frf.h[i];
        for o in 0..6 {
            for j in 0..6 {
                let v = m[(o, j)];
                h.push(Complex64::new(v.re, v.im));
            }
        }
        coh.extend_from_slice(&frf.coherence[i]);
    }
    let freq = PyArray1::from_vec(py, freq).into_any();
    let h = PyArray1::from_vec(py, h).reshape([k, 6, 6])?.into_any();
    let coh = PyArray1::from_vec(py, coh).reshape([k, 6])?.into_any();
    Ok((freq, h, coh))
}
