//! Limiters as objects: each turns its limits and the previous command into this tick's box.

use nalgebra::{DVector, Dyn};
use numpy::PyArray1;
use pyo3::prelude::*;
use windup_core::{Bounds, TickContext};

use crate::convert::{entries, optional, value_error, Vector};

type Inner = Box<dyn windup_core::Limiter<Dyn> + Send + Sync>;

/// A limiter: tightens an admissible box from its limits and the previous tick. The base class
/// of `PositionLimiter`, `RateLimiter`, `AccelerationLimiter`, `FrozenLimiter` and
/// `KeepOutInterval`.
#[pyclass(module = "windup", subclass)]
pub struct Limiter {
    inner: Inner,
    /// What the limiter needs of the tick's size n.
    applies_to: AppliesTo,
}

/// Which actuators a limiter constrains, so that a tick of the wrong size is refused instead of
/// silently ignored (a single-actuator limiter with an index ≥ n would constrain nothing).
#[derive(Debug, Clone, Copy)]
enum AppliesTo {
    /// Every actuator: its limits are vectors of this length, which must equal n.
    All(usize),
    /// One actuator, by 0-based index, which must be < n.
    One(usize),
}

impl Limiter {
    fn initializer<T: pyo3::PyClass<BaseType = Limiter>>(
        inner: impl windup_core::Limiter<Dyn> + Send + Sync + 'static,
        applies_to: AppliesTo,
        subclass: T,
    ) -> PyClassInitializer<T> {
        PyClassInitializer::from(Limiter {
            inner: Box::new(inner),
            applies_to,
        })
        .add_subclass(subclass)
    }
}

type BoxPair<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

#[pymethods]
impl Limiter {
    /// This tick's box `(lower, upper)` from the previous command (actuator units), its rate
    /// (units per second), the tick's time and period (seconds), starting from the box
    /// [`lower`, `upper`] (unbounded by default).
    // Twin of `admissible_box` below (its keyword arguments): kept apart because pyo3 needs
    // each Python signature spelled out; the work is done once, there.
    #[pyo3(signature = (previous, *, previous_velocity=None, time=0.0, dt=0.02, lower=None, upper=None))]
    #[allow(clippy::too_many_arguments)]
    fn tighten<'py>(
        slf: PyRefMut<'_, Self>,
        py: Python<'py>,
        previous: Vector<'_>,
        previous_velocity: Option<Vector<'_>>,
        time: f64,
        dt: f64,
        lower: Option<Vector<'_>>,
        upper: Option<Vector<'_>>,
    ) -> PyResult<BoxPair<'py>> {
        admissible_box(py, vec![slf], previous, previous_velocity, time, dt, lower, upper)
    }

    /// Forget state (a frozen actuator's held value) at the start of a new run.
    fn reset(&mut self) {
        self.inner.reset();
    }
}

/// The box every limiter of `limiters` allows this tick (their intersection), as `(lower, upper)`.
#[pyfunction]
#[pyo3(signature = (limiters, previous, *, previous_velocity=None, time=0.0, dt=0.02, lower=None, upper=None))]
#[allow(clippy::too_many_arguments)]
pub fn admissible_box<'py>(
    py: Python<'py>,
    mut limiters: Vec<PyRefMut<'_, Limiter>>,
    previous: Vector<'_>,
    previous_velocity: Option<Vector<'_>>,
    time: f64,
    dt: f64,
    lower: Option<Vector<'_>>,
    upper: Option<Vector<'_>>,
) -> PyResult<BoxPair<'py>> {
    // Twin of `Limiter::tighten` above (its keyword arguments), which calls this.
    let previous = entries(&previous);
    let (velocity, lower, upper) = (optional(&previous_velocity), optional(&lower), optional(&upper));
    let n = previous.len();
    if !(dt.is_finite() && dt > 0.0) {
        return Err(value_error(format!("dt is {dt}, must be a finite period > 0 (s)")));
    }
    if !time.is_finite() {
        return Err(value_error(format!("time is {time}, must be finite (s)")));
    }
    for (name, v) in [("previous_velocity", &velocity), ("lower", &lower), ("upper", &upper)] {
        if let Some(v) = v.as_ref().filter(|v| v.len() != n) {
            return Err(value_error(format!(
                "{name} has {} entries, expected {n} (as previous)",
                v.len()
            )));
        }
    }
    for (k, l) in limiters.iter().enumerate() {
        match l.applies_to {
            AppliesTo::All(s) if s != n => {
                return Err(value_error(format!(
                    "limiter {k} is for {s} actuators, previous has {n}"
                )));
            }
            AppliesTo::One(i) if i >= n => {
                return Err(value_error(format!(
                    "limiter {k} is for actuator {i} (0-based), previous has only {n} actuators"
                )));
            }
            _ => {}
        }
    }
    if let Some((i, v)) = previous.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(value_error(format!("previous[{i}] is {v}, must be finite")));
    }
    let prev = DVector::from_column_slice(&previous);
    let vel = velocity.map_or_else(|| DVector::zeros(n), |v| DVector::from_column_slice(&v));
    let mut bounds = Bounds::unbounded(Dyn(n));
    if let Some(lo) = &lower {
        bounds.lower.copy_from_slice(lo);
    }
    if let Some(hi) = &upper {
        bounds.upper.copy_from_slice(hi);
    }
    bounds.validate().map_err(value_error)?;
    let ctx = TickContext {
        previous: &prev,
        previous_velocity: &vel,
        time,
        dt,
    };
    for l in limiters.iter_mut() {
        l.inner.tighten(&ctx, &mut bounds);
    }
    bounds.resolve_conflicts();
    Ok((
        PyArray1::from_slice(py, bounds.lower.as_slice()),
        PyArray1::from_slice(py, bounds.upper.as_slice()),
    ))
}

fn vector(v: &Vector<'_>) -> DVector<f64> {
    DVector::from_column_slice(&entries(v))
}

/// Position range lower ≤ u ≤ upper (actuator units; infinite sides allowed).
#[pyclass(module = "windup", extends = Limiter)]
pub struct PositionLimiter;

#[pymethods]
impl PositionLimiter {
    #[new]
    fn new(lower: Vector<'_>, upper: Vector<'_>) -> PyResult<PyClassInitializer<Self>> {
        let (lo, hi) = (vector(&lower), vector(&upper));
        let size = lo.len();
        let inner = windup_core::PositionLimiter::new(lo, hi).map_err(value_error)?;
        Ok(Limiter::initializer(inner, AppliesTo::All(size), Self))
    }
}

/// Rate limit: each command may move at most max_rate·dt from the previous one (units per second).
#[pyclass(module = "windup", extends = Limiter)]
pub struct RateLimiter;

#[pymethods]
impl RateLimiter {
    #[new]
    fn new(max_rate: Vector<'_>) -> PyResult<PyClassInitializer<Self>> {
        let r = vector(&max_rate);
        let size = r.len();
        let inner = windup_core::RateLimiter::new(r).map_err(value_error)?;
        Ok(Limiter::initializer(inner, AppliesTo::All(size), Self))
    }
}

/// Acceleration limit (units per second²), optionally braking in time for the range
/// [`lower`, `upper`].
#[pyclass(module = "windup", extends = Limiter)]
pub struct AccelerationLimiter;

#[pymethods]
impl AccelerationLimiter {
    #[new]
    #[pyo3(signature = (max_acceleration, lower=None, upper=None))]
    fn new(
        max_acceleration: Vector<'_>,
        lower: Option<Vector<'_>>,
        upper: Option<Vector<'_>>,
    ) -> PyResult<PyClassInitializer<Self>> {
        let a = vector(&max_acceleration);
        let size = a.len();
        let mut inner = windup_core::AccelerationLimiter::new(a).map_err(value_error)?;
        match (&lower, &upper) {
            (Some(lo), Some(hi)) => {
                inner = inner.with_stopping_range(vector(lo), vector(hi)).map_err(value_error)?;
            }
            (None, None) => {}
            _ => return Err(value_error("lower and upper (the stopping range) go together")),
        }
        Ok(Limiter::initializer(inner, AppliesTo::All(size), Self))
    }
}

/// A failed actuator (0-based index) frozen from `time` (s) at `value`, or at its last command.
#[pyclass(module = "windup", extends = Limiter)]
pub struct FrozenLimiter;

#[pymethods]
impl FrozenLimiter {
    #[new]
    #[pyo3(signature = (actuator, time, value=None))]
    fn new(actuator: usize, time: f64, value: Option<f64>) -> PyResult<PyClassInitializer<Self>> {
        let inner = windup_core::FrozenLimiter::new(actuator, time, value).map_err(value_error)?;
        Ok(Limiter::initializer(inner, AppliesTo::One(actuator), Self))
    }
}

/// A forbidden interval (lower, upper) of one actuator (0-based index), never crossed.
#[pyclass(module = "windup", extends = Limiter)]
pub struct KeepOutInterval;

#[pymethods]
impl KeepOutInterval {
    #[new]
    fn new(actuator: usize, lower: f64, upper: f64) -> PyResult<PyClassInitializer<Self>> {
        let inner = windup_core::KeepOutInterval::new(actuator, lower, upper).map_err(value_error)?;
        Ok(Limiter::initializer(inner, AppliesTo::One(actuator), Self))
    }
}
