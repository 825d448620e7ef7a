//! `solve`, `Allocator` and `solve_batch`: the allocators on numpy arrays.

use std::borrow::Cow;

use nalgebra::Dyn;
use numpy::ndarray::{ArrayView1, ArrayView2, ArrayView3, ArrayViewD, Axis};
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLike3, PyArrayLikeDyn, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;
use windup_core::{ActiveSetSettings, OrderPolicy, Side, TickStatus, WarmStart, WindupSettings};
use windup_solve::{AirmodeArg, Input, LevelOut, Method, SolveError, Solver};

use crate::convert::{entries, matrix_arg, optional, value_error, Array1, Matrix, Vector};

/// Outcome names, indexed by [`BatchResult`]'s status codes.
pub fn status_names() -> Vec<&'static str> {
    TickStatus::ALL.iter().map(|s| s.name()).collect()
}

fn status_code(s: TickStatus) -> i8 {
    TickStatus::ALL.iter().position(|t| *t == s).map_or(-1, |i| i as i8)
}

/// The answer to one problem.
#[pyclass(module = "windup", frozen)]
pub struct Allocation {
    /// The admissible command u (n), actuator units.
    #[pyo3(get)]
    command: Array1<f64>,
    /// q* = u − clamp(q) (n): what compensation added to plain clipping.
    #[pyo3(get)]
    supplemental: Array1<f64>,
    /// 0-based actuators held at a bound, in order of holding.
    #[pyo3(get)]
    saturated: Vec<usize>,
    /// "lower" or "upper", one per entry of `saturated`.
    #[pyo3(get)]
    sides: Vec<&'static str>,
    /// The price λ ≥ 0 of each held bound, one per entry of `saturated` (None where the method
    /// does not compute it; the JSON protocol's null).
    #[pyo3(get)]
    multipliers: Vec<Option<f64>>,
    /// The demand each held actuator's working command left to redistribute (the sequential
    /// scheme's Δq, the PX4-style excess), one per entry of `saturated` (None where the method
    /// solves for the held set at once).
    #[pyo3(get)]
    redistributed: Vec<Option<f64>>,
    /// Unmet output demand J·u − v (m); J(u − q) in the paper's form.
    #[pyo3(get)]
    unmet: Array1<f64>,
    /// ½‖J·u − v‖²_Q + ½‖u − u_p‖²_R (v = J·q and u_p = clamp(q) in the paper's form); None
    /// for `px4-desaturation`, which has no weighted criterion.
    #[pyo3(get)]
    cost: Option<f64>,
    /// "unsaturated", "compensated", "exhausted", "clipped" or "iteration-limit".
    #[pyo3(get)]
    status: &'static str,
    /// Linear solves: active-set iterations, or Windup Feedback columns.
    #[pyo3(get)]
    iterations: usize,
    /// The largest move of the final clamp into the box (round-off only).
    #[pyo3(get)]
    final_clamp: f64,
    levels: Option<Vec<LevelOut>>,
    /// The first priority level (0-based) whose demand was not met (`prioritized` only).
    #[pyo3(get)]
    first_limited: Option<usize>,
    /// How the tick was solved (`prioritized` only): `active-set`, or `kept` (the previous
    /// tick's working set, solved in one pass and proven optimal); both give the same optimum.
    #[pyo3(get)]
    path: Option<&'static str>,
    /// How close the tick's rank decisions came to the rank tolerance, as a factor ≥ 1
    /// (`prioritized` only; inf when none was made). Below 10 a pivot sat on the rule and
    /// round-off decided the answer: a warm and a cold solve may then differ.
    #[pyo3(get)]
    rank_margin: Option<f64>,
}

impl Allocation {
    pub(crate) fn new(
        status: TickStatus,
        out: &windup_core::Allocation<Dyn>,
        prioritized: Option<&windup_core::Prioritized<Dyn, Dyn>>,
    ) -> Self {
        let sat = &out.info.saturations;
        Self {
            levels: prioritized.map(LevelOut::all),
            first_limited: prioritized.and_then(|p| p.first_limited()),
            path: prioritized.map(|p| p.last_path().name()),
            rank_margin: prioritized.map(|p| p.rank_margin()),
            command: Array1(out.command.as_slice().to_vec()),
            supplemental: Array1(out.supplemental.as_slice().to_vec()),
            saturated: sat.iter().map(|s| s.actuator).collect(),
            sides: sat
                .iter()
                .map(|s| if s.side == Side::Upper { "upper" } else { "lower" })
                .collect(),
            multipliers: sat.iter().map(|s| s.multiplier).collect(),
            redistributed: sat.iter().map(|s| s.redistributed).collect(),
            unmet: Array1(out.info.unmet.clone()),
            cost: out.info.cost,
            status: status.name(),
            iterations: out.info.iterations,
            final_clamp: out.info.final_clamp,
        }
    }
}

#[pymethods]
impl Allocation {
    /// Per priority level, highest first (`prioritized` only; None otherwise): a dict with
    /// `rows`, `cost` (½‖J_k·u − v_k‖²_{Q_k}), `residual` (‖J_k·u − v_k‖_{Q_k}), `alpha` (the
    /// scale of a direction-preserving level, else None) and `limited` (demand not met).
    #[getter]
    fn levels<'py>(&self, py: Python<'py>) -> PyResult<Option<Vec<Bound<'py, PyDict>>>> {
        let Some(levels) = &self.levels else {
            return Ok(None);
        };
        levels
            .iter()
            .map(|l| {
                let d = PyDict::new(py);
                d.set_item("rows", l.rows.clone())?;
                d.set_item("cost", l.cost)?;
                d.set_item("residual", l.residual)?;
                d.set_item("alpha", l.alpha)?;
                d.set_item("limited", l.limited)?;
                Ok(d)
            })
            .collect::<PyResult<Vec<_>>>()
            .map(Some)
    }

    fn __repr__(&self) -> String {
        format!(
            "Allocation(status={:?}, saturated={:?}, cost={:?}, iterations={})",
            self.status, self.saturated, self.cost, self.iterations
        )
    }
}

/// The method's settings from keyword arguments; a setting the method does not have is refused.
#[allow(clippy::too_many_arguments)]
fn configure(
    mut solver: Solver,
    airmode: Option<&str>,
    max_iterations: Option<usize>,
    kkt_tolerance: Option<f64>,
    boundary_tolerance: Option<f64>,
    warm_start: Option<&str>,
    order: Option<&str>,
) -> Result<Solver, SolveError> {
    let method = solver.method();
    let refuse = |name: &str| {
        SolveError::Setting(format!(
            "setting \"{name}\" is not used by method \"{}\"",
            method.name()
        ))
    };
    let bad = |e: windup_core::SetupError| SolveError::Setting(e.to_string());
    if let Some(a) = airmode {
        let mode = match a {
            "off" => AirmodeArg::Off,
            "roll-pitch" => AirmodeArg::RollPitch,
            "full" => AirmodeArg::Full,
            other => {
                return Err(SolveError::Setting(format!(
                    "airmode \"{other}\": expected off, roll-pitch or full"
                )))
            }
        };
        solver = solver.with_airmode(mode)?;
    }
    match method {
        Method::ActiveSet => {
            if order.is_some() {
                return Err(refuse("order"));
            }
            let mut s = ActiveSetSettings::default();
            if let Some(n) = max_iterations {
                s = s.with_max_iterations(n).map_err(bad)?;
            }
            if let Some(t) = kkt_tolerance {
                s = s.with_kkt_tolerance(t).map_err(bad)?;
            }
            if let Some(t) = boundary_tolerance {
                s = s.with_boundary_tolerance(t).map_err(bad)?;
            }
            if let Some(w) = warm_start {
                s = s.with_warm_start(match w {
                    "previous" => WarmStart::PreviousTick,
                    "violators" => WarmStart::Violators,
                    "cold" => WarmStart::Empty,
                    other => {
                        return Err(SolveError::Setting(format!(
                            "warm_start \"{other}\": expected previous, violators or cold"
                        )))
                    }
                });
            }
            solver.with_active_set_settings(s)
        }
        Method::Windup => {
            for (name, given) in [
                ("max_iterations", max_iterations.is_some()),
                ("kkt_tolerance", kkt_tolerance.is_some()),
                ("warm_start", warm_start.is_some()),
            ] {
                if given {
                    return Err(refuse(name));
                }
            }
            let mut s = WindupSettings::default();
            if let Some(o) = order {
                s = s.with_order(match o {
                    "stable" => OrderPolicy::Stable,
                    "by-overshoot" => OrderPolicy::ByOvershoot,
                    other => {
                        return Err(SolveError::Setting(format!(
                            "order \"{other}\": expected stable or by-overshoot"
                        )))
                    }
                });
            }
            if let Some(t) = boundary_tolerance {
                s = s.with_boundary_tolerance(t).map_err(bad)?;
            }
            solver.with_windup_settings(s)
        }
        _ => {
            for (name, given) in [
                ("max_iterations", max_iterations.is_some()),
                ("kkt_tolerance", kkt_tolerance.is_some()),
                ("boundary_tolerance", boundary_tolerance.is_some()),
                ("warm_start", warm_start.is_some()),
                ("order", order.is_some()),
            ] {
                if given {
                    return Err(refuse(name));
                }
            }
            Ok(solver)
        }
    }
}

/// The priority levels of `prioritized` (0-based output rows, highest first) and, per level,
/// whether it preserves its direction.
fn with_levels(
    solver: Solver,
    levels: Option<Vec<Vec<usize>>>,
    scale: Option<Vec<bool>>,
) -> Result<Solver, SolveError> {
    let Some(levels) = levels else {
        return match scale {
            Some(_) => Err(SolveError::Setting("\"scale\" needs \"levels\"".into())),
            // One level of every output is the single-level problem: asked for by name, the
            // levels are what the method is for, so their absence is a mistake, not a default.
            None if solver.method() == Method::Prioritized => Err(SolveError::Setting(
                "method \"prioritized\" needs levels=[[rows], ...] (0-based output rows, highest priority first)"
                    .into(),
            )),
            None => Ok(solver),
        };
    };
    let scale = scale.unwrap_or_else(|| vec![false; levels.len()]);
    if scale.len() != levels.len() {
        return Err(SolveError::Length {
            what: "scale",
            found: scale.len(),
            expected: levels.len(),
        });
    }
    let levels = levels
        .into_iter()
        .zip(scale)
        .map(|(rows, s)| windup_core::Level::new(rows).with_scale(s))
        .collect();
    solver.with_levels(levels)
}

/// Copy J into the solver, refusing a shape that does not match Q and R.
fn load_jacobian(solver: &mut Solver, name: &str, j: ArrayView2<'_, f64>) -> PyResult<()> {
    let (m, n) = solver.inputs();
    if j.shape() != [m, n] {
        return Err(value_error(format!(
            "{name} has shape ({}, {}), expected ({m}, {n}): one row per entry of Q, one column per entry of R",
            j.shape()[0],
            j.shape()[1]
        )));
    }
    let mut dst = solver.jacobian_mut();
    for ((r, c), &v) in j.indexed_iter() {
        dst[(r, c)] = v;
    }
    Ok(())
}

/// Solve one allocation problem.
///
/// J is m × n (output sensitivity to each actuator), Q (m entries, ≥ 0) and R (n, > 0) the
/// diagonal weights. Give either the paper's ideal `command` q (n), or the control-allocation
/// form's `target` v (m) with `preferred` u_p (n). The box is [`lower`, `upper`] (n), actuator
/// units. `method`: "active-set" (default, the exact box-constrained optimum), "windup" (the
/// paper's sequential scheme), "masked" (its one-shot eq. 3), "px4-desaturation" (PX4's mixer;
/// J with six rows roll, pitch, yaw, x, y, z; `airmode` "off", "roll-pitch" or "full").
/// Returns an `Allocation`; bad input raises ValueError with the Rust side's message.
#[pyfunction]
#[pyo3(signature = (J, Q, R, *, command=None, target=None, preferred=None, lower, upper, method="active-set", airmode=None, saturated=None, levels=None, scale=None))]
// Twin of `Allocator::allocate` below (the problem's parameters): kept apart because pyo3 needs
// each Python signature spelled out; both hand the arrays to `Given::solve_with`.
#[allow(non_snake_case, clippy::too_many_arguments)]
pub fn solve(
    py: Python<'_>,
    J: Bound<'_, PyAny>,
    Q: Vector<'_>,
    R: Vector<'_>,
    command: Option<Vector<'_>>,
    target: Option<Vector<'_>>,
    preferred: Option<Vector<'_>>,
    lower: Vector<'_>,
    upper: Vector<'_>,
    method: &str,
    airmode: Option<String>,
    saturated: Option<Vec<usize>>,
    levels: Option<Vec<Vec<usize>>>,
    scale: Option<Vec<bool>>,
) -> PyResult<Allocation> {
    let method = Method::from_name(method).map_err(value_error)?;
    let (q, r) = (entries(&Q), entries(&R));
    let problem = Given {
        j: matrix_arg("J", &J)?,
        command,
        target,
        preferred,
        lower,
        upper,
    };
    if levels.is_some() || scale.is_some() || method == Method::Prioritized {
        // Levels of `prioritized`: a one-off solver, the per-thread one is left alone.
        let s = Solver::new(method, &q, &r).map_err(value_error)?;
        let mut solver = with_levels(s, levels, scale).map_err(value_error)?;
        return problem.solve_with(py, &mut solver);
    }
    if let Some(held) = saturated {
        // `qp-active`'s held set: a one-off solver, the per-thread one is left alone.
        let mut solver = with_held(Solver::new(method, &q, &r).map_err(value_error)?, held)?;
        return problem.solve_with(py, &mut solver);
    }
    LAST.with_borrow_mut(|last| {
        // A call with the method, weights and airmode of the previous one on this thread reuses
        // its solver, reset: the same answer as a fresh one, without rebuilding the workspaces.
        let reuse = last
            .as_ref()
            .is_some_and(|(s, mode)| s.method() == method && *mode == airmode && same_weights(s, &q, &r));
        let solver = match last.take() {
            Some((mut s, mode)) if reuse => {
                s.reset();
                (s, mode)
            }
            _ => {
                let s = Solver::new(method, &q, &r).map_err(value_error)?;
                let s = configure(s, airmode.as_deref(), None, None, None, None, None).map_err(value_error)?;
                (s, airmode)
            }
        };
        let (solver, _) = last.insert(solver);
        problem.solve_with(py, solver)
    })
}

/// One problem's arrays as the caller gave them.
struct Given<'py> {
    j: Matrix<'py>,
    command: Option<Vector<'py>>,
    target: Option<Vector<'py>>,
    preferred: Option<Vector<'py>>,
    lower: Vector<'py>,
    upper: Vector<'py>,
}

impl Given<'_> {
    /// Load J into `solver` and solve without the GIL.
    fn solve_with(&self, py: Python<'_>, solver: &mut Solver) -> PyResult<Allocation> {
        load_jacobian(solver, "J", self.j.as_array())?;
        let (c, t, p) = (
            optional(&self.command),
            optional(&self.target),
            optional(&self.preferred),
        );
        let input = Input::from_parts(c.as_deref(), t.as_deref(), p.as_deref()).map_err(value_error)?;
        let (lo, hi) = (entries(&self.lower), entries(&self.upper));
        let status = py.detach(|| solver.solve(input, &lo, &hi)).map_err(value_error)?;
        Ok(Allocation::new(status, solver.allocation(), solver.prioritized()))
    }
}

#[cfg(feature = "qp")]
fn with_held(solver: Solver, held: Vec<usize>) -> PyResult<Solver> {
    solver.with_held(held).map_err(value_error)
}

#[cfg(not(feature = "qp"))]
fn with_held(solver: Solver, _held: Vec<usize>) -> PyResult<Solver> {
    Err(value_error(SolveError::KeyNotForMethod {
        key: "saturated",
        method: if solver.method() == Method::QpActive {
            "qp-active (a build with the qp feature)"
        } else {
            "qp-active"
        },
    }))
}

thread_local! {
    /// The solver of this thread's previous `solve` call, and its airmode.
    static LAST: std::cell::RefCell<Option<(Solver, Option<String>)>> = const { std::cell::RefCell::new(None) };
}

fn same_weights(s: &Solver, q: &[f64], r: &[f64]) -> bool {
    s.weights().q().as_slice() == q && s.weights().r().as_slice() == r
}

/// How long the Rust side of [`solve`] takes (seconds per call, median of `repeats`): the same
/// solver, built once, then per call reset, given J and solved, as [`solve`] does, on the
/// same arrays without Python. For measuring the binding's overhead.
#[pyfunction]
#[pyo3(signature = (J, Q, R, command, lower, upper, method="active-set", repeats=1000))]
#[allow(non_snake_case, clippy::too_many_arguments)]
pub fn rust_solve_seconds(
    py: Python<'_>,
    J: Matrix<'_>,
    Q: Vector<'_>,
    R: Vector<'_>,
    command: Vector<'_>,
    lower: Vector<'_>,
    upper: Vector<'_>,
    method: &str,
    repeats: usize,
) -> PyResult<f64> {
    let method = Method::from_name(method).map_err(value_error)?;
    let (q, r, c, lo, hi) = (
        entries(&Q),
        entries(&R),
        entries(&command),
        entries(&lower),
        entries(&upper),
    );
    let mut solver = Solver::new(method, &q, &r).map_err(value_error)?;
    load_jacobian(&mut solver, "J", J.as_array())?;
    let j = solver.jacobian().clone_owned();
    let mut times = py
        .detach(|| {
            (0..repeats.max(1))
                .map(|_| {
                    let start = std::time::Instant::now();
                    solver.reset();
                    solver.jacobian_mut().copy_from(&j);
                    let status = solver.solve(Input::Command(&c), &lo, &hi)?;
                    std::hint::black_box((status, solver.allocation().info.cost));
                    Ok(start.elapsed().as_secs_f64())
                })
                .collect::<Result<Vec<f64>, SolveError>>()
        })
        .map_err(value_error)?;
    times.sort_by(f64::total_cmp);
    Ok(times[times.len() / 2])
}

/// A stateful allocator for one size: keeps its workspaces, its warm start (active-set) and its
/// stable saturation order (windup) from call to call, like a control loop's allocator.
#[pyclass(module = "windup")]
pub struct Allocator {
    solver: Solver,
}

#[pymethods]
impl Allocator {
    #[new]
    #[pyo3(signature = (Q, R, method="active-set", *, airmode=None, max_iterations=None, kkt_tolerance=None, boundary_tolerance=None, warm_start=None, order=None, levels=None, scale=None))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn new(
        Q: Vector<'_>,
        R: Vector<'_>,
        method: &str,
        airmode: Option<&str>,
        max_iterations: Option<usize>,
        kkt_tolerance: Option<f64>,
        boundary_tolerance: Option<f64>,
        warm_start: Option<&str>,
        order: Option<&str>,
        levels: Option<Vec<Vec<usize>>>,
        scale: Option<Vec<bool>>,
    ) -> PyResult<Self> {
        let method = Method::from_name(method).map_err(value_error)?;
        let solver = Solver::new(method, &entries(&Q), &entries(&R)).map_err(value_error)?;
        let solver = with_levels(solver, levels, scale).map_err(value_error)?;
        let solver = configure(
            solver,
            airmode,
            max_iterations,
            kkt_tolerance,
            boundary_tolerance,
            warm_start,
            order,
        )
        .map_err(value_error)?;
        Ok(Self { solver })
    }

    /// Solve one tick: J (m × n), either `command` (n) or `target` (m) with `preferred` (n), and
    /// the box `lower`, `upper` (n).
    #[pyo3(signature = (J, *, command=None, target=None, preferred=None, lower, upper))]
    // Twin of `solve` above (the problem's parameters): see there.
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn allocate(
        &mut self,
        py: Python<'_>,
        J: Bound<'_, PyAny>,
        command: Option<Vector<'_>>,
        target: Option<Vector<'_>>,
        preferred: Option<Vector<'_>>,
        lower: Vector<'_>,
        upper: Vector<'_>,
    ) -> PyResult<Allocation> {
        let problem = Given {
            j: matrix_arg("J", &J)?,
            command,
            target,
            preferred,
            lower,
            upper,
        };
        problem.solve_with(py, &mut self.solver)
    }

    /// Forget the warm start and the saturation order (start of a new run).
    fn reset(&mut self) {
        self.solver.reset();
    }

    /// The method's name.
    #[getter]
    fn method(&self) -> &'static str {
        self.solver.method().name()
    }

    /// Number of outputs m (entries of Q).
    #[getter]
    fn outputs(&self) -> usize {
        self.solver.inputs().0
    }

    /// Number of actuators n (entries of R).
    #[getter]
    fn actuators(&self) -> usize {
        self.solver.inputs().1
    }

    fn __repr__(&self) -> String {
        let (m, n) = self.solver.inputs();
        format!("Allocator(method={:?}, outputs={m}, actuators={n})", self.method())
    }
}

/// The answers to a batch: one row per problem.
#[pyclass(module = "windup", frozen)]
pub struct BatchResult {
    k: usize,
    m: usize,
    n: usize,
    command: Vec<f64>,
    supplemental: Vec<f64>,
    unmet: Vec<f64>,
    sides: Vec<i8>,
    /// PI(u) per problem, shape (k,).
    #[pyo3(get)]
    cost: Array1<f64>,
    /// Linear solves per problem, shape (k,).
    #[pyo3(get)]
    iterations: Array1<u32>,
    /// Outcome per problem as an index into `windup.STATUS`, shape (k,).
    #[pyo3(get)]
    status: Array1<i8>,
}

fn rows<'py>(py: Python<'py>, v: &[f64], k: usize, w: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
    PyArray1::from_slice(py, v).reshape([k, w])
}

#[pymethods]
impl BatchResult {
    /// Commands u, shape (k, n).
    #[getter]
    fn command<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        rows(py, &self.command, self.k, self.n)
    }

    /// q* = u − clamp(q), shape (k, n).
    #[getter]
    fn supplemental<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        rows(py, &self.supplemental, self.k, self.n)
    }

    /// Unmet output demand J·u − v, shape (k, m).
    #[getter]
    fn unmet<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        rows(py, &self.unmet, self.k, self.m)
    }

    /// Which bound holds each actuator, shape (k, n): −1 lower, +1 upper, 0 free.
    #[getter]
    fn sides<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<i8>>> {
        PyArray1::from_slice(py, &self.sides).reshape([self.k, self.n])
    }

    /// Whether each actuator is held at a bound, shape (k, n).
    #[getter]
    fn saturated<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<bool>>> {
        let held: Vec<bool> = self.sides.iter().map(|&s| s != 0).collect();
        PyArray1::from_vec(py, held).reshape([self.k, self.n])
    }

    fn __len__(&self) -> usize {
        self.k
    }

    fn __repr__(&self) -> String {
        format!(
            "BatchResult(problems={}, outputs={}, actuators={})",
            self.k, self.m, self.n
        )
    }
}

fn view<'a>(a: &'a Option<PyArrayLikeDyn<'_, f64, AllowTypeChange>>) -> Option<ArrayViewD<'a, f64>> {
    a.as_ref().map(|a| a.as_array())
}

/// A per-problem argument of a batch: one row per problem.
fn per_problem<'a>(name: &str, v: &'a Option<ArrayViewD<'a, f64>>, k: usize) -> PyResult<Option<ArrayView2<'a, f64>>> {
    v.as_ref()
        .map(|a| {
            if a.ndim() != 2 || a.shape()[0] != k {
                return Err(value_error(format!(
                    "{name} has shape {:?}: expected one row per problem ({k} rows)",
                    a.shape()
                )));
            }
            a.view().into_dimensionality::<numpy::Ix2>().map_err(value_error)
        })
        .transpose()
}

/// A per-problem or shared vector argument of a batch.
enum Rows<'a> {
    Shared(Cow<'a, [f64]>),
    PerProblem(ArrayView2<'a, f64>),
}

impl<'a> Rows<'a> {
    fn new(name: &str, a: &'a ArrayViewD<'a, f64>, k: usize) -> PyResult<Self> {
        match a.ndim() {
            1 => {
                let v = a.view().into_dimensionality::<numpy::Ix1>().map_err(value_error)?;
                Ok(Rows::Shared(match v.to_slice() {
                    Some(s) => Cow::Borrowed(s),
                    None => Cow::Owned(v.iter().copied().collect()),
                }))
            }
            2 if a.shape()[0] == k => Ok(Rows::PerProblem(
                a.view().into_dimensionality::<numpy::Ix2>().map_err(value_error)?,
            )),
            _ => Err(value_error(format!(
                "{name} has shape {:?}: expected one vector shared by all {k} problems, or one row per problem",
                a.shape()
            ))),
        }
    }

    /// Row `i`, into `buf` when it is not contiguous.
    fn row<'b>(&'b self, i: usize, buf: &'b mut Vec<f64>) -> &'b [f64] {
        match self {
            Rows::Shared(v) => v,
            Rows::PerProblem(a) => row_of(a.index_axis(Axis(0), i), buf),
        }
    }

    fn shared(&self) -> bool {
        matches!(self, Rows::Shared(_))
    }
}

fn row_of<'b>(v: ArrayView1<'b, f64>, buf: &'b mut Vec<f64>) -> &'b [f64] {
    match v.to_slice() {
        Some(s) => s,
        None => {
            buf.clear();
            buf.extend(v.iter().copied());
            buf
        }
    }
}

/// The read-only inputs of a batch, shared by its threads.
struct Batch<'a> {
    method: Method,
    j: ArrayView3<'a, f64>,
    /// J as one row-major slice, when it is C-contiguous.
    j_rows: Option<&'a [f64]>,
    q: &'a Rows<'a>,
    r: &'a Rows<'a>,
    lower: &'a Rows<'a>,
    upper: &'a Rows<'a>,
    form: &'a BatchForm<'a>,
    weights_shared: bool,
}

/// Where one problem's answer goes.
struct Row<'o> {
    command: &'o mut [f64],
    supplemental: &'o mut [f64],
    unmet: &'o mut [f64],
    sides: &'o mut [i8],
    cost: &'o mut f64,
    iterations: &'o mut u32,
    status: &'o mut i8,
}

impl Batch<'_> {
    fn worker(&self) -> Result<Worker, SolveError> {
        let mut bufs: [Vec<f64>; 8] = Default::default();
        let [bq, br, ..] = &mut bufs;
        Solver::new(self.method, self.q.row(0, bq), self.r.row(0, br)).map(|solver| Worker { solver, bufs })
    }

    /// Solve problem `i` from scratch (as `solve` would) and write its answer into `out`.
    fn solve_one(&self, worker: &mut Result<Worker, SolveError>, i: usize, out: Row<'_>) -> Result<(), SolveError> {
        let w = worker.as_mut().map_err(|e| SolveError::Setting(e.to_string()))?;
        let [bq, br, bc, bt, bp, bl, bh, _] = &mut w.bufs;
        if !self.weights_shared {
            w.solver.set_weights(self.q.row(i, bq), self.r.row(i, br))?;
        }
        w.solver.reset();
        let (_, m, n) = self.j.dim();
        let mut dst = w.solver.jacobian_mut();
        match self.j_rows {
            Some(all) => {
                let rows = &all[i * m * n..(i + 1) * m * n];
                for r in 0..m {
                    for c in 0..n {
                        dst[(r, c)] = rows[r * n + c];
                    }
                }
            }
            None => {
                for ((r, c), &v) in self.j.index_axis(Axis(0), i).indexed_iter() {
                    dst[(r, c)] = v;
                }
            }
        }
        let input = match self.form {
            BatchForm::Command(c) => Input::Command(row_of(c.index_axis(Axis(0), i), bc)),
            BatchForm::Target(t, p) => Input::Target {
                target: row_of(t.index_axis(Axis(0), i), bt),
                preferred: row_of(p.index_axis(Axis(0), i), bp),
            },
        };
        let status = w.solver.solve(input, self.lower.row(i, bl), self.upper.row(i, bh))?;
        let a = w.solver.allocation();
        out.command.copy_from_slice(a.command.as_slice());
        out.supplemental.copy_from_slice(a.supplemental.as_slice());
        out.unmet.copy_from_slice(&a.info.unmet);
        for s in &a.info.saturations {
            out.sides[s.actuator] = if s.side == Side::Upper { 1 } else { -1 };
        }
        // NaN in the batch's float array where the method has no cost (None for one solve).
        *out.cost = a.info.cost.unwrap_or(f64::NAN);
        *out.iterations = u32::try_from(a.info.iterations).unwrap_or(u32::MAX);
        *out.status = status_code(status);
        Ok(())
    }
}

/// The per-thread state of a batch: one solver and row buffers (used only for rows that are not
/// contiguous in memory).
struct Worker {
    solver: Solver,
    bufs: [Vec<f64>; 8],
}

/// The per-problem rows of a batch's problem form.
enum BatchForm<'a> {
    Command(ArrayView2<'a, f64>),
    Target(ArrayView2<'a, f64>, ArrayView2<'a, f64>),
}

/// Solve `k` independent problems, in parallel over the machine's cores (the GIL is released).
///
/// J is (k, m, n); `command` (k, n), or `target` (k, m) with `preferred` (k, n); Q, R, `lower`
/// and `upper` are each one vector shared by all problems or one row per problem. Every problem
/// is solved from scratch, exactly as `solve` would. Returns a `BatchResult`; a bad problem
/// raises ValueError naming the first bad index ("problem i: ...").
#[pyfunction]
#[pyo3(signature = (J, Q, R, *, command=None, target=None, preferred=None, lower, upper, method="active-set"))]
#[allow(non_snake_case, clippy::too_many_arguments)]
pub fn solve_batch(
    py: Python<'_>,
    J: PyArrayLike3<'_, f64, AllowTypeChange>,
    Q: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    R: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    command: Option<PyArrayLikeDyn<'_, f64, AllowTypeChange>>,
    target: Option<PyArrayLikeDyn<'_, f64, AllowTypeChange>>,
    preferred: Option<PyArrayLikeDyn<'_, f64, AllowTypeChange>>,
    lower: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    upper: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    method: &str,
) -> PyResult<BatchResult> {
    let method = Method::from_name(method).map_err(value_error)?;
    let j: ArrayView3<'_, f64> = J.as_array();
    let (k, m, n) = j.dim();
    let (qv, rv, lov, hiv) = (Q.as_array(), R.as_array(), lower.as_array(), upper.as_array());
    let (cv, tv, pv) = (view(&command), view(&target), view(&preferred));
    let q = Rows::new("Q", &qv, k)?;
    let r = Rows::new("R", &rv, k)?;
    let lo = Rows::new("lower", &lov, k)?;
    let hi = Rows::new("upper", &hiv, k)?;
    let opt = |name: &str, v| per_problem(name, v, k);
    let (c, t, p) = (opt("command", &cv)?, opt("target", &tv)?, opt("preferred", &pv)?);
    // The form, the weights and J's shape are checked once, before any thread starts.
    let present = |v: &Option<ArrayView2<'_, f64>>| v.as_ref().map(|_| &[][..]);
    Input::from_parts(present(&c), present(&t), present(&p)).map_err(value_error)?;
    let form = match (c, t, p) {
        (Some(c), _, _) => BatchForm::Command(c),
        (None, Some(t), Some(p)) => BatchForm::Target(t, p),
        _ => return Err(value_error("give command, or target and preferred")),
    };
    let mut bufs: [Vec<f64>; 2] = Default::default();
    if k > 0 {
        let [bq, br] = &mut bufs;
        let first = Solver::new(method, q.row(0, bq), r.row(0, br)).map_err(|e| {
            // Per-problem weights are checked here for problem 0, like any other row later.
            if q.shared() && r.shared() {
                value_error(e)
            } else {
                value_error(format!("problem 0: {e}"))
            }
        })?;
        if first.inputs() != (m, n) {
            return Err(value_error(format!(
                "J has shape ({k}, {m}, {n}); Q and R give {} outputs and {} actuators",
                first.inputs().0,
                first.inputs().1
            )));
        }
    }
    let mut result = BatchResult {
        k,
        m,
        n,
        command: vec![0.0; k * n],
        supplemental: vec![0.0; k * n],
        unmet: vec![0.0; k * m],
        sides: vec![0; k * n],
        cost: Array1(vec![0.0; k]),
        iterations: Array1(vec![0; k]),
        status: Array1(vec![0; k]),
    };
    let batch = Batch {
        method,
        j,
        j_rows: j.as_slice(),
        q: &q,
        r: &r,
        lower: &lo,
        upper: &hi,
        form: &form,
        weights_shared: q.shared() && r.shared(),
    };
    // Problems go to the threads in chunks: one solver per thread, no per-problem scheduling.
    const CHUNK: usize = 256;
    let failure = std::sync::Mutex::new(None::<(usize, SolveError)>);
    py.detach(|| {
        (
            result.command.par_chunks_mut(CHUNK * n.max(1)),
            result.supplemental.par_chunks_mut(CHUNK * n.max(1)),
            result.unmet.par_chunks_mut(CHUNK * m.max(1)),
            result.sides.par_chunks_mut(CHUNK * n.max(1)),
            result.cost.par_chunks_mut(CHUNK),
            result.iterations.par_chunks_mut(CHUNK),
            result.status.par_chunks_mut(CHUNK),
        )
            .into_par_iter()
            .enumerate()
            .for_each_init(
                || batch.worker(),
                |worker, (chunk, (cmd, sup, unm, sides, cost, iterations, status))| {
                    for local in 0..cost.len() {
                        let i = chunk * CHUNK + local;
                        let out = Row {
                            command: &mut cmd[local * n..(local + 1) * n],
                            supplemental: &mut sup[local * n..(local + 1) * n],
                            unmet: &mut unm[local * m..(local + 1) * m],
                            sides: &mut sides[local * n..(local + 1) * n],
                            cost: &mut cost[local],
                            iterations: &mut iterations[local],
                            status: &mut status[local],
                        };
                        if let Err(e) = batch.solve_one(worker, i, out) {
                            let mut f = failure.lock().unwrap_or_else(|p| p.into_inner());
                            if f.as_ref().is_none_or(|(j, _)| i < *j) {
                                *f = Some((i, e));
                            }
                            return;
                        }
                    }
                },
            );
    });
    if let Some((i, e)) = failure.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(value_error(format!("problem {i}: {e}")));
    }
    Ok(result)
}
