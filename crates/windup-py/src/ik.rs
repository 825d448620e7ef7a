//! `solve_ik`: a global inverse-kinematics solve of an arm, inside its joint limits.

use nalgebra::{DVector, Dyn, Matrix4, OMatrix, OVector, U6};
use numpy::{PyArray1, ToPyArray};
use pyo3::prelude::*;
use windup_arm::{IkSettings, IkSolution};
use windup_core::{ForwardMap, Plant};

use crate::arm::{pose_arg, SerialArm};
use crate::convert::{entries, value_error, Matrix, Vector};

/// Any Python arm as one run-time-sized plant, so that the solve is compiled once.
struct AnyArm<'a>(&'a SerialArm);

impl Plant for AnyArm<'_> {
    type Outputs = U6;
    type Actuators = Dyn;

    fn dims(&self) -> (U6, Dyn) {
        (U6, Dyn(self.0.dof()))
    }

    fn effectiveness(&self, q: &DVector<f64>, j: &mut OMatrix<f64, U6, Dyn>) {
        self.0.pose_and_jacobian(q, j);
    }
}

impl ForwardMap for AnyArm<'_> {
    type Output = Matrix4<f64>;

    fn forward(&self, q: &DVector<f64>) -> Matrix4<f64> {
        let mut j = OMatrix::<f64, U6, Dyn>::zeros(q.len());
        self.0.pose_and_jacobian(q, &mut j)
    }

    fn output_error(&self, desired: &Matrix4<f64>, actual: &Matrix4<f64>, out: &mut OVector<f64, U6>) {
        out.copy_from(&self.0.error(desired, actual));
    }

    fn forward_and_effectiveness(&self, q: &DVector<f64>, j: &mut OMatrix<f64, U6, Dyn>) -> Matrix4<f64> {
        self.0.pose_and_jacobian(q, j)
    }
}

/// What `solve_ik` found.
#[pyclass(module = "windup", frozen, get_all)]
pub struct IkResult {
    /// The joint vector (inside every limit; continuous joints wrapped to (−π, π]).
    q: Py<PyArray1<f64>>,
    /// Whether the position and orientation errors are both within the tolerance.
    success: bool,
    /// (position error in the arm's length unit — metres for URDF arms —, orientation error in rad).
    error: (f64, f64),
    /// Gauss–Newton steps over all attempts.
    iterations: usize,
    /// Random restarts after the first attempt.
    restarts: usize,
}

#[pymethods]
impl IkResult {
    fn __repr__(&self) -> String {
        format!(
            "IkResult(success={}, error=({:.3e}, {:.3e}), iterations={}, restarts={})",
            if self.success { "True" } else { "False" },
            self.error.0,
            self.error.1,
            self.iterations,
            self.restarts
        )
    }
}

/// A joint vector of `arm` whose tool pose is `pose` (4 × 4, the arm's base frame and length
/// unit), inside every joint limit. Levenberg–Marquardt steps solved by the exact box-constrained
/// allocator, random restarts inside the limits until `tolerance` (length unit and rad) is met or
/// `timeout` (seconds) is spent. `seed`: the first start (default: the middle of the limits,
/// 0 for continuous joints); `random_seed`: the restarts' draws (a solve that ends before its
/// timeout is deterministic); `position_only`: leave the orientation free.
#[pyfunction]
#[pyo3(signature = (arm, pose, *, seed=None, tolerance=1e-5, timeout=5e-3, position_only=false, random_seed=0))]
#[allow(clippy::too_many_arguments)]
pub fn solve_ik(
    py: Python<'_>,
    arm: Bound<'_, SerialArm>,
    pose: Matrix<'_>,
    seed: Option<Vector<'_>>,
    tolerance: f64,
    timeout: f64,
    position_only: bool,
    random_seed: u64,
) -> PyResult<IkResult> {
    let target = pose_arg("pose", &pose)?;
    let arm = arm.get();
    let (lower, upper, _) = arm.limits();
    let n = lower.len();
    let start: Vec<f64> = match &seed {
        Some(s) => {
            let s = entries(s);
            crate::arm::check_joints("seed", &s, n)?;
            s.to_vec()
        }
        None => lower
            .iter()
            .zip(&upper)
            .map(|(&lo, &hi)| {
                if lo.is_finite() && hi.is_finite() {
                    0.5 * (lo + hi)
                } else {
                    0.0
                }
            })
            .collect(),
    };
    let settings = IkSettings::default()
        .with_tolerance(tolerance)
        .and_then(|s| s.with_timeout(timeout))
        .map_err(value_error)?
        .with_position_only(position_only)
        .with_seed(random_seed);
    let (lo, hi, start) = (
        DVector::from_vec(lower),
        DVector::from_vec(upper),
        DVector::from_vec(start),
    );
    let solution: IkSolution<Dyn> = py
        .detach(|| windup_arm::solve_ik(&AnyArm(arm), &target, &lo, &hi, &start, &settings))
        .map_err(value_error)?;
    Ok(IkResult {
        q: solution.q.as_slice().to_pyarray(py).unbind(),
        success: solution.success,
        error: (solution.position_error, solution.orientation_error),
        iterations: solution.iterations,
        restarts: solution.restarts,
    })
}
