//! `HorizonAllocator`: the receding-horizon allocator in its streaming form, on a linear plant.

use nalgebra::{DMatrix, DVector, Dyn};
use numpy::PyArray2;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use windup_core::{Bounds, Limit, LinearPlant, Weights};
use windup_horizon::{HorizonSettings, PlanLimits};

use crate::convert::{entries, matrix_arg, optional, value_error, Matrix, Vector};
use crate::solve::Allocation;

/// Plans `horizon` ticks of a linear plant y = J·u each tick against the position range and the
/// rate (and acceleration) limits between planned commands, and applies the first. Each tick
/// the caller hands in a preview window of ideal commands (this tick's first) and this tick's
/// box.
#[pyclass(module = "windup")]
pub struct HorizonAllocator {
    inner: windup_horizon::HorizonAllocator<LinearPlant<Dyn, Dyn>>,
    n: usize,
    m: usize,
    out: windup_core::Allocation<Dyn>,
}

fn vector(v: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(v)
}

#[pymethods]
impl HorizonAllocator {
    #[new]
    #[pyo3(signature = (J, Q, R, dt, lower, upper, *, rate=None, acceleration=None, horizon=10, max_iterations=None))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn new(
        J: Bound<'_, PyAny>,
        Q: Vector<'_>,
        R: Vector<'_>,
        dt: f64,
        lower: Vector<'_>,
        upper: Vector<'_>,
        rate: Option<Vector<'_>>,
        acceleration: Option<Vector<'_>>,
        horizon: usize,
        max_iterations: Option<usize>,
    ) -> PyResult<Self> {
        let J = matrix_arg("J", &J)?;
        let j = J.as_array();
        let (m, n) = j.dim();
        let j = DMatrix::from_fn(m, n, |r, c| j[(r, c)]);
        let plant = LinearPlant::new(j).map_err(value_error)?;
        let weights = Weights::new(vector(&entries(&Q)), vector(&entries(&R))).map_err(value_error)?;
        let mut limits =
            PlanLimits::new(dt, vector(&entries(&lower)), vector(&entries(&upper))).map_err(value_error)?;
        if let Some(r) = optional(&rate) {
            limits = limits.with_rate(vector(&r)).map_err(value_error)?;
        }
        if let Some(a) = optional(&acceleration) {
            limits = limits.with_acceleration(vector(&a)).map_err(value_error)?;
        }
        let mut settings = HorizonSettings::default().with_horizon(horizon).map_err(value_error)?;
        if let Some(k) = max_iterations {
            settings = settings.with_max_iterations(k).map_err(value_error)?;
        }
        let inner = windup_horizon::HorizonAllocator::new(plant, weights, limits, settings).map_err(value_error)?;
        Ok(Self {
            inner,
            n,
            m,
            out: windup_core::Allocation::new(Dyn(n)),
        })
    }

    /// Start a run at rest at `initial` (n): forget the plan.
    fn start(&mut self, initial: Vector<'_>) -> PyResult<()> {
        let x = entries(&initial);
        if x.len() != self.n {
            return Err(value_error(format!(
                "initial has {} entries, expected {}",
                x.len(),
                self.n
            )));
        }
        self.inner.start(&vector(&x));
        Ok(())
    }

    /// One tick: `preview` (k × n, k ≥ 1: this tick's ideal command, then the next ones; the
    /// first `horizon` rows are used) and the box `lower`, `upper` (n, actuator units) the
    /// caller allows this tick (the range, an obstacle). The allocator intersects it with its
    /// own rate and acceleration limits from the command it applied last, so the applied command
    /// keeps them whatever box is passed. Returns the applied command's Allocation; the plan is
    /// in `plan`. On error nothing changes: the plan, the warm start and the last command are
    /// the last good tick's.
    fn tick(
        &mut self,
        py: Python<'_>,
        preview: Matrix<'_>,
        lower: Vector<'_>,
        upper: Vector<'_>,
    ) -> PyResult<Allocation> {
        let p = preview.as_array();
        let (k, n) = p.dim();
        if n != self.n {
            return Err(value_error(format!("preview has {n} columns, expected {}", self.n)));
        }
        let rows: Vec<DVector<f64>> = (0..k).map(|r| DVector::from_fn(n, |c, _| p[(r, c)])).collect();
        let (lo, hi) = (entries(&lower), entries(&upper));
        if lo.len() != n || hi.len() != n {
            return Err(value_error(format!(
                "the box has {} and {} entries, expected {n}",
                lo.len(),
                hi.len()
            )));
        }
        let bounds = Bounds::from_bounds(vector(&lo), vector(&hi), Limit::Position).map_err(value_error)?;
        let (inner, out) = (&mut self.inner, &mut self.out);
        let status = py.detach(|| inner.tick(&rows, &bounds, out)).map_err(value_error)?;
        Ok(Allocation::new(status, &self.out, None))
    }

    /// The last plan (h × n): row 0 the applied command.
    #[getter]
    fn plan<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let h = self.inner.planned_len();
        let rows: Vec<Vec<f64>> = (0..h).map(|t| self.inner.planned(t).to_vec()).collect();
        PyArray2::from_vec2(py, &rows).unwrap_or_else(|_| PyArray2::zeros(py, [0, self.n], false))
    }

    /// The last plan's linearised unmet demand J·u_t − J·q_t per planned tick (h × m).
    #[getter]
    fn planned_unmet<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let h = self.inner.planned_len();
        let rows: Vec<Vec<f64>> = (0..h).map(|t| self.inner.planned_unmet(t).to_vec()).collect();
        PyArray2::from_vec2(py, &rows).unwrap_or_else(|_| PyArray2::zeros(py, [0, self.m], false))
    }

    /// The last plan: `planned` ticks, QP `iterations`, `converged`, `active` rows, `rows_off`
    /// and `planned_cost`.
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let r = self.inner.report();
        let d = PyDict::new(py);
        d.set_item("planned", r.planned)?;
        d.set_item("iterations", r.qp.iterations)?;
        d.set_item("converged", r.qp.converged)?;
        d.set_item("active", r.qp.active)?;
        d.set_item("rows_off", r.rows_off)?;
        d.set_item("planned_cost", r.planned_cost)?;
        Ok(d)
    }

    /// Ticks planned per tick.
    #[getter]
    fn horizon(&self) -> usize {
        self.inner.settings().horizon()
    }

    fn __repr__(&self) -> String {
        format!(
            "HorizonAllocator(outputs={}, actuators={}, horizon={})",
            self.m,
            self.n,
            self.horizon()
        )
    }
}
