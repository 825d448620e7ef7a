//! `PoseTracker`: one differential-IK tick of an arm toward a pose, entirely on the Rust side.

use nalgebra::{DVector, Dyn, OMatrix, U6};
use numpy::PyArray1;
use pyo3::prelude::*;
use windup_core::{AccelerationLimiter, Bounds, Level, Limit, Limiter, TickContext};
use windup_solve::{Input, Method, Solver};

use crate::arm::{pose_arg, SerialArm};
use crate::convert::{entries, optional, value_error, Array1, Matrix, Vector};

/// The most Gauss–Newton corrections per tick (the scenarios' cap).
const MAX_REFINE: usize = 20;

/// Drives an arm's tool toward a pose, one tick at a time, inside its position and rate limits.
///
/// Each `step(q, desired, dt)`: the box Δq ∈ [clamp(lower − q), clamp(upper − q)], each clamped
/// to ±max_rate·dt (so an arm that starts outside its position limits moves back toward them,
/// never further out, and the box is never empty); the pose error e = `output_error(desired,
/// forward(q))`; the allocation min ½‖J·Δq − e‖²_Q + ½‖Δq‖²_R over that box (`method`, default
/// the exact active set); then `refine` Gauss–Newton corrections, each re-linearised at q + Δq
/// and solved inside what is left of the box. Returns q + Δq. Units: the arm's (URDF: metres,
/// radians); Q weighs the six rows of the arm's `jacobian`, R the joints.
///
/// Options: `levels` (rows of the jacobian per priority level, highest first; method
/// `prioritized`), `max_acceleration` (per s²: the step's box also keeps |Δq/dt − q̇_prev| ≤
/// a·dt and brakes in time for the position range, q̇_prev the last step's commanded velocity;
/// a joint outside its range returns at that acceleration), `posture` (the step R prefers is
/// posture − q, so the freedom the pose leaves goes there; a single-level method trades a
/// little pose error for it, by R's weight), `lower`/`upper` and `max_rate` in place of the
/// arm's, and `freeze(joint, value)` / `unfreeze(joint)` (a jammed joint). Joint units: rad, m
/// for a prismatic joint.
#[pyclass(module = "windup")]
pub struct PoseTracker {
    arm: Py<SerialArm>,
    solver: Solver,
    refine: usize,
    limits: (Vec<f64>, Vec<f64>, Vec<f64>),
    acceleration: Option<AccelerationLimiter<Dyn>>,
    posture: Option<Vec<f64>>,
    /// Jammed joints and the value (rad) each holds.
    frozen: Vec<(usize, f64)>,
    /// The last step's Δq/dt (rad/s); zero after `reset`.
    velocity: Array1<f64>,
    /// The step's box in joint coordinates, for the acceleration limiter.
    bounds: Bounds<Dyn>,
    previous: DVector<f64>,
    previous_velocity: DVector<f64>,
    j: OMatrix<f64, U6, Dyn>,
    /// The point of linearisation as the arm reads it.
    at: DVector<f64>,
    /// The step R prefers: 0, or posture − q at the point of linearisation.
    preferred: Vec<f64>,
    /// Per-tick buffers (n each), built once: the step's box, the step so far, the point of
    /// linearisation, what is left of the box.
    scratch: [Vec<f64>; 6],
}

impl PoseTracker {
    /// A joint index from Python: an integer from 0 to n − 1.
    fn joint_index(&self, joint: i64) -> PyResult<usize> {
        let n = self.velocity.len();
        usize::try_from(joint)
            .ok()
            .filter(|&i| i < n)
            .ok_or_else(|| value_error(format!("joint = {joint} must be an index from 0 to {}", n - 1)))
    }
}

#[pymethods]
impl PoseTracker {
    #[new]
    #[pyo3(signature = (arm, Q, R, method="active-set", refine=0, *, levels=None, max_acceleration=None, posture=None, lower=None, upper=None, max_rate=None))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn new(
        arm: Bound<'_, SerialArm>,
        Q: Vector<'_>,
        R: Vector<'_>,
        method: &str,
        refine: i64,
        levels: Option<Vec<Vec<usize>>>,
        max_acceleration: Option<Vector<'_>>,
        posture: Option<Vector<'_>>,
        lower: Option<Vector<'_>>,
        upper: Option<Vector<'_>>,
        max_rate: Option<Vector<'_>>,
    ) -> PyResult<Self> {
        let method = Method::from_name(method).map_err(value_error)?;
        // An arm's methods: the exact allocators and the paper's schemes. The PX4 baseline
        // desaturates a multirotor's thrust and yaw rows, which an arm does not have.
        let arm_methods = [
            Method::ActiveSet,
            Method::Windup,
            Method::Masked,
            Method::QpBox,
            Method::QpActive,
            Method::Prioritized,
        ];
        if !arm_methods.contains(&method) || !method.available() {
            let names: Vec<&str> = arm_methods.iter().filter(|m| m.available()).map(|m| m.name()).collect();
            return Err(value_error(format!(
                "method {:?} does not track an arm; one of {}",
                method.name(),
                names.join(", ")
            )));
        }
        let refine = usize::try_from(refine)
            .ok()
            .filter(|&r| r <= MAX_REFINE)
            .ok_or_else(|| {
                value_error(format!(
                    "refine = {refine} must be 0 to {MAX_REFINE} (Gauss–Newton corrections per tick)"
                ))
            })?;
        let (q, r) = (entries(&Q), entries(&R));
        let mut limits = arm.get().limits();
        let n = limits.0.len();
        for (name, given, own) in [
            ("lower", &lower, &mut limits.0),
            ("upper", &upper, &mut limits.1),
            ("max_rate", &max_rate, &mut limits.2),
        ] {
            if let Some(v) = optional(given) {
                crate::arm::check_joints(name, &v, n)?;
                own.copy_from_slice(&v);
            }
        }
        if let Some(i) = (0..n).find(|&i| limits.0[i] > limits.1[i]) {
            return Err(value_error(format!(
                "joint {i}: lower {} > upper {} (rad)",
                limits.0[i], limits.1[i]
            )));
        }
        if let Some(i) = (0..n).find(|&i| limits.2[i] <= 0.0) {
            return Err(value_error(format!(
                "max_rate[{i}] = {} must be > 0 (rad/s)",
                limits.2[i]
            )));
        }
        if q.len() != 6 || r.len() != n {
            return Err(value_error(format!(
                "Q has {} entries and R {}, expected 6 (one per row of the arm's jacobian) and {n} (one per joint)",
                q.len(),
                r.len()
            )));
        }
        let mut solver = Solver::new(method, &q, &r).map_err(value_error)?;
        match levels {
            Some(levels) if method == Method::Prioritized => {
                solver = solver
                    .with_levels(levels.into_iter().map(Level::new).collect())
                    .map_err(value_error)?;
            }
            Some(_) => return Err(value_error("levels need method=\"prioritized\"")),
            None => {}
        }
        let acceleration = optional(&max_acceleration)
            .map(|a| {
                crate::arm::check_joints("max_acceleration", &a, n)?;
                AccelerationLimiter::new(DVector::from_column_slice(&a))
                    .and_then(|l| {
                        l.with_stopping_range(
                            DVector::from_column_slice(&limits.0),
                            DVector::from_column_slice(&limits.1),
                        )
                    })
                    .map_err(value_error)
            })
            .transpose()?;
        let posture = optional(&posture)
            .map(|p| crate::arm::check_joints("posture", &p, n).map(|()| p.to_vec()))
            .transpose()?;
        Ok(Self {
            arm: arm.unbind(),
            solver,
            refine,
            limits,
            acceleration,
            posture,
            frozen: Vec::new(),
            velocity: Array1(vec![0.0; n]),
            bounds: Bounds::unbounded(Dyn(n)),
            previous: DVector::zeros(n),
            previous_velocity: DVector::zeros(n),
            j: OMatrix::<f64, U6, Dyn>::zeros(n),
            at: DVector::zeros(n),
            preferred: vec![0.0; n],
            scratch: core::array::from_fn(|_| vec![0.0; n]),
        })
    }

    /// One tick from joint variables `q` toward the 4 × 4 pose `desired` over `dt` seconds; the
    /// next joint variables.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        q: Vector<'_>,
        desired: Matrix<'_>,
        dt: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = entries(&q);
        let n = self.preferred.len();
        crate::arm::check_joints("q", &q, n)?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(value_error(format!("dt = {dt} must be finite and > 0")));
        }
        let desired = pose_arg("desired", &desired)?;
        let arm = self.arm.get();
        let (lower, upper, rate) = &self.limits;
        let [lo, hi, step, at, l, h] = &mut self.scratch;
        for i in 0..n {
            let reach = rate[i] * dt;
            lo[i] = (lower[i] - q[i]).clamp(-reach, reach);
            hi[i] = (upper[i] - q[i]).clamp(-reach, reach);
        }
        if let Some(limiter) = &mut self.acceleration {
            // The limiter works in joint values: the box about q, tightened, shifted back. A
            // side set by the range or the rate is a hard limit that beats an acceleration it
            // contradicts (braking that came too late stops at the stop), except where it would
            // pull a joint that is outside its range back in: that return then keeps to the
            // acceleration limit instead of jumping (`Limit::None` loses every conflict).
            self.previous.copy_from_slice(&q);
            self.previous_velocity.copy_from_slice(&self.velocity);
            self.bounds.reset();
            for i in 0..n {
                let reach = rate[i] * dt;
                let side = |inward: bool, by_rate: bool| match (inward, by_rate) {
                    (true, _) => Limit::None,
                    (false, true) => Limit::Rate,
                    (false, false) => Limit::Position,
                };
                self.bounds
                    .tighten_lower(i, q[i] + lo[i], side(lower[i] > q[i], lo[i] == -reach));
                self.bounds
                    .tighten_upper(i, q[i] + hi[i], side(upper[i] < q[i], hi[i] == reach));
            }
            let ctx = TickContext {
                previous: &self.previous,
                previous_velocity: &self.previous_velocity,
                time: 0.0,
                dt,
            };
            limiter.tighten(&ctx, &mut self.bounds);
            self.bounds.resolve_conflicts();
            for i in 0..n {
                lo[i] = self.bounds.lower[i] - q[i];
                hi[i] = self.bounds.upper[i] - q[i];
            }
        }
        // A frozen joint goes to its value, no faster than its rate limit (q may not be there).
        for &(i, value) in &self.frozen {
            let reach = rate[i] * dt;
            let to = (value - q[i]).clamp(-reach, reach);
            (lo[i], hi[i]) = (to, to);
        }
        step.fill(0.0);
        at.copy_from_slice(&q);
        for _ in 0..=self.refine {
            self.at.copy_from_slice(at);
            let t = arm.pose_and_jacobian(&self.at, &mut self.j);
            let e = arm.error(&desired, &t);
            self.solver.jacobian_mut().copy_from(&self.j);
            for i in 0..n {
                (l[i], h[i]) = (lo[i] - step[i], hi[i] - step[i]);
            }
            if let Some(posture) = &self.posture {
                for i in 0..n {
                    self.preferred[i] = posture[i] - at[i];
                }
            }
            let input = Input::Target {
                target: e.as_slice(),
                preferred: &self.preferred,
            };
            self.solver.solve(input, l, h).map_err(value_error)?;
            let du = &self.solver.allocation().command;
            for i in 0..n {
                step[i] += du[i];
                at[i] = q[i] + step[i];
            }
        }
        for (v, s) in self.velocity.iter_mut().zip(step.iter()) {
            *v = s / dt;
        }
        Ok(PyArray1::from_slice(py, at))
    }

    /// Hold `joint` (0-based) at `value` (joint units: rad, m for a prismatic joint) from the
    /// next step on: a jammed joint. Its velocity is taken as 0 (it has stopped), so the
    /// acceleration limit asks no braking; a q away from `value` moves there at the rate limit.
    /// `value` must lie in the joint's range.
    fn freeze(&mut self, joint: i64, value: f64) -> PyResult<()> {
        let i = self.joint_index(joint)?;
        let (lower, upper) = (self.limits.0[i], self.limits.1[i]);
        if !(value.is_finite() && lower <= value && value <= upper) {
            return Err(value_error(format!(
                "value = {value} must be finite and in joint {i}'s range [{lower}, {upper}]"
            )));
        }
        self.frozen.retain(|&(k, _)| k != i);
        self.frozen.push((i, value));
        self.velocity[i] = 0.0;
        Ok(())
    }

    /// Free a joint `freeze` held (nothing if it was not frozen).
    fn unfreeze(&mut self, joint: i64) -> PyResult<()> {
        let i = self.joint_index(joint)?;
        self.frozen.retain(|&(k, _)| k != i);
        Ok(())
    }

    /// The last step's velocity Δq/dt (joint units per second): the commanded velocity, which
    /// the next step's acceleration limit starts from.
    #[getter]
    fn velocity(&self) -> &Array1<f64> {
        &self.velocity
    }

    /// Start a new run: the allocator's warm start forgotten, the velocity back to 0, no joint
    /// frozen.
    fn reset(&mut self) {
        self.solver.reset();
        self.velocity.fill(0.0);
        self.frozen.clear();
    }

    /// Gauss–Newton corrections per tick.
    #[getter]
    fn refine(&self) -> usize {
        self.refine
    }

    fn __repr__(&self) -> String {
        format!(
            "PoseTracker(dof={}, method={:?}, refine={})",
            self.preferred.len(),
            self.solver.method().name(),
            self.refine
        )
    }
}
