//! numpy in, numpy out, and errors as Python exceptions.

use std::borrow::Cow;
use std::fmt::Display;

use numpy::{AllowTypeChange, PyArrayLike1, PyArrayLike2};
use pyo3::exceptions::PyValueError;
use pyo3::PyErr;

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
