//! `PoseTracker`: one differential-IK tick of an arm toward a pose, entirely on the Rust side.

use nalgebra::{DVector, Dyn, OMatrix, U6};
use numpy::PyArray1;
use pyo3::prelude::*;
use windup_solve::{Input, Method, Solver};

use crate::arm::{pose_arg, SerialArm};
use crate::convert::{entries, value_error, Matrix, Vector};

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
#[pyclass(module = "windup")]
pub struct PoseTracker {
    arm: Py<SerialArm>,
    solver: Solver,
    refine: usize,
    limits: (Vec<f64>, Vec<f64>, Vec<f64>),
    j: OMatrix<f64, U6, Dyn>,
    /// The point of linearisation as the arm reads it.
    at: DVector<f64>,
    zeros: Vec<f64>,
    /// Per-tick buffers (n each), built once: the step's box, the step so far, the point of
    /// linearisation, what is left of the box.
    scratch: [Vec<f64>; 6],
}

#[pymethods]
impl PoseTracker {
    #[new]
    #[pyo3(signature = (arm, Q, R, method="active-set", refine=0))]
    #[allow(non_snake_case)]
    fn new(arm: Bound<'_, SerialArm>, Q: Vector<'_>, R: Vector<'_>, method: &str, refine: i64) -> PyResult<Self> {
        let method = Method::from_name(method).map_err(value_error)?;
        // An arm's methods: the exact allocators and the paper's schemes. The PX4 baseline
        // desaturates a multirotor's thrust and yaw rows, which an arm does not have.
        let arm_methods = [
            Method::ActiveSet,
            Method::Windup,
            Method::Masked,
            Method::QpBox,
            Method::QpActive,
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
        let limits = arm.get().limits();
        let n = limits.0.len();
        if q.len() != 6 || r.len() != n {
            return Err(value_error(format!(
                "Q has {} entries and R {}, expected 6 (one per row of the arm's jacobian) and {n} (one per joint)",
                q.len(),
                r.len()
            )));
        }
        let solver = Solver::new(method, &q, &r).map_err(value_error)?;
        Ok(Self {
            arm: arm.unbind(),
            solver,
            refine,
            limits,
            j: OMatrix::<f64, U6, Dyn>::zeros(n),
            at: DVector::zeros(n),
            zeros: vec![0.0; n],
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
        let n = self.zeros.len();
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
            let input = Input::Target {
                target: e.as_slice(),
                preferred: &self.zeros,
            };
            self.solver.solve(input, l, h).map_err(value_error)?;
            let du = &self.solver.allocation().command;
            for i in 0..n {
                step[i] += du[i];
                at[i] = q[i] + step[i];
            }
        }
        Ok(PyArray1::from_slice(py, at))
    }

    /// Forget the allocator's warm start (start of a new run).
    fn reset(&mut self) {
        self.solver.reset();
    }

    /// Gauss–Newton corrections per tick.
    #[getter]
    fn refine(&self) -> usize {
        self.refine
    }

    fn __repr__(&self) -> String {
        format!(
            "PoseTracker(dof={}, method={:?}, refine={})",
            self.zeros.len(),
            self.solver.method().name(),
            self.refine
        )
    }
}
