//! numpy in, numpy out, and errors as Python exceptions.

use std::borrow::Cow;
use std::fmt::Display;

use numpy::{AllowTypeChange, PyArray1, PyArrayLike1, PyArrayLike2};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

/// A vector argument: a float64 array, or anything numpy turns into one.
pub type Vector<'py> = PyArrayLike1<'py, f64, AllowTypeChange>;
/// A matrix argument, in any memory order.
pub type Matrix<'py> = PyArrayLike2<'py, f64, AllowTypeChange>;

/// `ValueError` with the Rust side's message.
pub fn value_error(e: impl Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A vector's entries as one slice: borrowed when the array is contiguous, copied otherwise.
pub fn entries<'a>(v: &'a Vector<'_>) -> Cow<'a, [f64]> {
    match v.as_slice() {
        Ok(s) => Cow::Borrowed(s),
        Err(_) => Cow::Owned(v.as_array().iter().copied().collect()),
    }
}

/// The entries of an optional vector argument.
pub fn optional<'a>(v: &'a Option<Vector<'_>>) -> Option<Cow<'a, [f64]>> {
    v.as_ref().map(entries)
}

/// A vector field that Python reads (`#[pyo3(get)]`) as a new 1-D numpy array each time.
pub struct Array1<T>(pub Vec<T>);

impl<T> std::ops::Deref for Array1<T> {
    type Target = Vec<T>;
    fn deref(&self) -> &Vec<T> {
        &self.0
    }
}

impl<T> std::ops::DerefMut for Array1<T> {
    fn deref_mut(&mut self) -> &mut Vec<T> {
        &mut self.0
    }
}

impl<'py, T: numpy::Element + Copy> IntoPyObject<'py> for &Array1<T> {
    type Target = PyArray1<T>;
    type Output = Bound<'py, PyArray1<T>>;
    type Error = std::convert::Infallible;

    fn into_pyobject(self, py: Python<'py>) -> Result<Self::Output, Self::Error> {
        Ok(PyArray1::from_slice(py, &self.0))
    }
}

/// A matrix argument read by name: an array of the wrong dimension is refused naming the
/// argument and the dimension numpy read (the conversion's own error names neither).
pub fn matrix_arg<'py>(name: &str, v: &Bound<'py, PyAny>) -> PyResult<Matrix<'py>> {
    v.extract().map_err(|e: PyErr| {
        let ndim = v
            .py()
            .import("numpy")
            .and_then(|np| np.call_method1("asarray", (v,)))
            .and_then(|a| a.getattr("ndim"))
            .and_then(|d| d.extract::<usize>());
        match ndim {
            Ok(d) if d != 2 => PyTypeError::new_err(format!("{name} must be a 2-D array (rows × columns), got {d}-D")),
            _ => PyTypeError::new_err(format!("{name}: {e}")),
        }
    })
}
