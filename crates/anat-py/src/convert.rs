//! Argument conversion (Python → nalgebra) and results (nalgebra → numpy), and
//! the mapping of core errors onto Python exceptions.

use anat_core::Error;
use nalgebra::{Dim, Matrix, RawStorage};
use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

pyo3::create_exception!(
    anat,
    UrdfError,
    PyValueError,
    "A URDF problem (parse error or invalid content); the message is the core's."
);

pyo3::create_exception!(
    anat,
    UrdfWarning,
    pyo3::exceptions::PyUserWarning,
    "Something a URDF loaded with (a mimic joint loaded as independent, an inconsistent inertia kept or balanced); the message is the core's."
);

/// Raise each load warning as `anat.UrdfWarning` (`warnings.warn`).
pub fn warn_load(py: Python<'_>, warnings: &[anat_core::LoadWarning]) -> PyResult<()> {
    let category = py.get_type::<UrdfWarning>();
    for w in warnings {
        let msg = std::ffi::CString::new(w.to_string().replace('\0', " "))
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        PyErr::warn(py, &category, &msg, 1)?;
    }
    Ok(())
}

/// A core error as a Python exception: URDF problems → `anat.UrdfError`,
/// everything else (bad lengths, NaN, ranges, singular matrices) → `ValueError`.
pub fn core_err(e: Error) -> PyErr {
    match e {
        Error::Urdf(u) => urdf_err(u),
        other => PyValueError::new_err(other.to_string()),
    }
}

/// A URDF loader error as `anat.UrdfError`.
pub fn urdf_err(e: anat_core::UrdfError) -> PyErr {
    UrdfError::new_err(e.to_string())
}

/// A float vector of any length from a numpy array (any real dtype) or any
/// sequence of numbers. Non-numbers raise `TypeError`, arrays that are not 1-D
/// raise `ValueError`; both name the argument.
pub fn floats(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<f64>> {
    if let Ok(a) = obj.cast::<PyArray1<f64>>() {
        let r = a.try_readonly()?;
        return Ok(r.as_array().to_vec());
    }
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        if a.ndim() != 1 {
            return Err(PyValueError::new_err(format!(
                "`{what}` must be 1-D, got an array of shape {:?}",
                a.shape()
            )));
        }
        let f = a.call_method1("astype", ("float64",)).map_err(|e| {
            PyTypeError::new_err(format!("`{what}`: cannot convert to float64: {e}"))
        })?;
        let f = f.cast_into::<PyArray1<f64>>()?;
        let r = f.try_readonly()?;
        return Ok(r.as_array().to_vec());
    }
    if obj.is_instance_of::<pyo3::types::PyString>() || obj.is_instance_of::<pyo3::types::PyBytes>()
    {
        return Err(PyTypeError::new_err(format!(
            "`{what}` must be a sequence of floats, got a string"
        )));
    }
    obj.extract::<Vec<f64>>().map_err(|_| {
        let tn = obj
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "?".into());
        PyTypeError::new_err(format!("`{what}` must be a sequence of floats, got {tn}"))
    })
}

/// Check that every value is finite; the message names the argument and index.
pub fn check_finite(what: &str, x: &[f64]) -> PyResult<()> {
    match x.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(PyValueError::new_err(format!(
            "`{what}`[{i}] is not finite ({})",
            x[i]
        ))),
    }
}

/// Check a length; the message names the argument.
pub fn check_len(what: &str, x: &[f64], n: usize) -> PyResult<()> {
    if x.len() != n {
        return Err(PyValueError::new_err(format!(
            "`{what}` has length {}, expected {n}",
            x.len()
        )));
    }
    Ok(())
}

/// A finite float vector of exactly `n` entries.
pub fn floats_n(obj: &Bound<'_, PyAny>, what: &str, n: usize) -> PyResult<Vec<f64>> {
    let v = floats(obj, what)?;
    check_len(what, &v, n)?;
    check_finite(what, &v)?;
    Ok(v)
}

/// A new 1-D float64 array.
pub fn array1<'py>(py: Python<'py>, x: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, x)
}

/// A new 2-D float64 array (row-major copy of a column-major matrix, fixed
/// or dynamically sized).
pub fn array2<'py, R: Dim, C: Dim, S: RawStorage<f64, R, C>>(
    py: Python<'py>,
    m: &Matrix<f64, R, C, S>,
) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn(m.shape(), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// A new 2-D float64 array of `rows` rows of `cols` values taken row by row.
pub fn array2_rows<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    flat: Vec<f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let a = Array2::from_shape_vec((rows, cols), flat)
        .map_err(|e| PyValueError::new_err(format!("internal shape error: {e}")))?;
    Ok(a.into_pyarray(py))
}
