//! `run_scenario`: a scenario file run in its cases, as numpy arrays and a dict.

use std::path::PathBuf;

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::convert::value_error;

/// A JSON value as the Python object `json.loads` would give.
fn to_python<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use serde_json::Value;
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Number(n) => match (n.as_i64(), n.as_f64()) {
            (Some(i), _) => i.into_pyobject(py)?.into_any(),
            (None, Some(f)) => f.into_pyobject(py)?.into_any(),
            (None, None) => n.to_string().into_pyobject(py)?.into_any(),
        },
        Value::String(s) => s.into_pyobject(py)?.into_any(),
        Value::Array(a) => {
            let items = a.iter().map(|x| to_python(py, x)).collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any()
        }
        Value::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, to_python(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// Load, validate and run the scenario file at `path` (writes nothing). Returns a dict:
/// `name`, `plant`, `columns` (column name → per-tick array), `saturated` (per-tick text),
/// `summary` (what `summary.json` holds) and `text` (the lines `windup run` prints).
#[pyfunction]
pub fn run_scenario<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let scenario = windup_scenario::Scenario::load(&path).map_err(value_error)?;
    let report = py.detach(|| scenario.execute()).map_err(value_error)?;
    let summary = serde_json::to_value(&report.summary).map_err(value_error)?;
    let out = PyDict::new(py);
    out.set_item("name", scenario.name())?;
    out.set_item("plant", scenario.plant_kind())?;
    let columns = PyDict::new(py);
    for (c, name) in report.table.columns.iter().enumerate() {
        let v: Vec<f64> = report.table.rows.iter().map(|r| r[c]).collect();
        columns.set_item(name, PyArray1::from_vec(py, v))?;
    }
    out.set_item("columns", columns)?;
    out.set_item("saturated", report.table.saturated.clone())?;
    out.set_item("summary", to_python(py, &summary)?)?;
    out.set_item("text", report.text.clone())?;
    Ok(out)
}
