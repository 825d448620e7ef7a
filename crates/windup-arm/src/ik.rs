//! Global inverse kinematics: a joint vector inside every limit whose tool pose is a target.
//!
//! Levenberg–Marquardt on the forward map, each step the exact box-constrained least-squares
//! problem of the allocator ([`ActiveSetWls`]): from q, the step du minimises
//! ‖√Q·(J·du − e)‖² + λ·‖du‖² subject to lower ≤ q + du ≤ upper, e the pose error
//! ([`ForwardMap::output_error`]: position, then orientation as a rotation vector, in J's frame).
//! So every iterate, and the answer, is inside the joint limits by construction, not clamped
//! afterwards. An attempt that stalls (λ past its cap, or its iterations spent) restarts from a
//! point drawn uniformly inside the limits, until the tolerance is met, the time budget is spent
//! or the iteration cap is reached. The draws come from [`IkSettings::seed`], so a solve that
//! ends before its timeout is deterministic.
//!
//! | symbol | name | unit |
//! |---|---|---|
//! | q | joint vector | rad (revolute, continuous), length unit (prismatic) |
//! | e | pose error | length unit (rows 1–3), rad (rows 4–6) |
//! | J | Jacobian | per joint unit |
//! | Q | diag(1, 1, 1, w, w, w), w = 0 when only the position counts | |
//! | λ | damping | length unit² per joint unit² |

use std::time::{Duration, Instant};

use nalgebra::{DefaultAllocator, Dim, Matrix4, OMatrix, OVector, U6};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use windup_core::{
    ActiveSetSettings, ActiveSetWls, Allocate, Allocates, Allocation, Bounds, ForwardMap, Limit, Problem, SetupError,
    Weights,
};

/// Settings of [`solve_ik`]. Defaults: TRAC-IK's protocol (tolerance 1e-5, 5 ms).
#[derive(Debug, Clone, PartialEq)]
pub struct IkSettings {
    tolerance: f64,
    timeout: Duration,
    position_only: bool,
    seed: u64,
    attempt_iterations: usize,
    max_iterations: usize,
}

impl Default for IkSettings {
    fn default() -> Self {
        Self {
            tolerance: 1e-5,
            timeout: Duration::from_millis(5),
            position_only: false,
            seed: 0,
            attempt_iterations: 60,
            max_iterations: 100_000,
        }
    }
}

impl IkSettings {
    /// Success when the position error (length unit) and the orientation error (rad) are both
    /// at most `tolerance` (finite, > 0).
    pub fn with_tolerance(mut self, tolerance: f64) -> Result<Self, SetupError> {
        self.tolerance = positive("tolerance", tolerance)?;
        Ok(self)
    }

    /// Wall-clock budget in seconds (finite, > 0): no restart begins after it.
    pub fn with_timeout(mut self, seconds: f64) -> Result<Self, SetupError> {
        self.timeout = Duration::from_secs_f64(positive("timeout", seconds)?);
        Ok(self)
    }

    /// Reach the position only, the orientation left free.
    pub fn with_position_only(mut self, position_only: bool) -> Self {
        self.position_only = position_only;
        self
    }

    /// Seed of the restarts' draws.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Iterations over all attempts (≥ 1): a bound that does not depend on the machine's speed.
    pub fn with_max_iterations(mut self, max_iterations: usize) -> Result<Self, SetupError> {
        self.max_iterations = SetupError::iteration_cap(max_iterations)?;
        Ok(self)
    }

    /// The tolerance (length unit and rad).
    pub fn tolerance(&self) -> f64 {
        self.tolerance
    }

    /// The time budget.
    pub fn timeout(&self) -> Duration {
        self.timeout
    }
}

/// What [`solve_ik`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution<N: Dim>
where
    DefaultAllocator: nalgebra::allocator::Allocator<N>,
{
    /// The best joint vector found (inside every limit; continuous joints wrapped to (−π, π]).
    pub q: OVector<f64, N>,
    /// Whether both errors are within the tolerance.
    pub success: bool,
    /// ‖position error‖ at `q` (length unit).
    pub position_error: f64,
    /// ‖orientation error‖ at `q` (rad; measured even when only the position counted).
    pub orientation_error: f64,
    /// Gauss–Newton steps over all attempts.
    pub iterations: usize,
    /// Attempts after the first.
    pub restarts: usize,
}

/// Finds q with `lower ≤ q ≤ upper` and `plant.forward(q)` = `target` (a 4 × 4 pose in the
/// plant's base frame, its length unit), starting from `seed` (clamped into the limits).
/// Infinite limits mark continuous joints: they are drawn in [−π, π] on a restart and wrapped
/// to (−π, π] in the answer.
///
/// Errors only for inputs of the wrong size or non-finite values.
pub fn solve_ik<P>(
    plant: &P,
    target: &Matrix4<f64>,
    lower: &OVector<f64, P::Actuators>,
    upper: &OVector<f64, P::Actuators>,
    seed: &OVector<f64, P::Actuators>,
    settings: &IkSettings,
) -> Result<IkSolution<P::Actuators>, SetupError>
where
    P: ForwardMap<Outputs = U6, Output = Matrix4<f64>>,
    DefaultAllocator: Allocates<U6, P::Actuators>,
{
    let start = Instant::now();
    let n = lower.len();
    for (what, v) in [("upper limits", upper), ("seed", seed)] {
        if v.len() != n {
            return Err(SetupError::DimensionMismatch {
                what,
                expected: n,
                found: v.len(),
            });
        }
    }
    if let Some(i) = (0..n).find(|&i| lower[i] > upper[i] || lower[i].is_nan() || upper[i].is_nan()) {
        return Err(SetupError::InvalidLimit {
            actuator: i,
            reason: format!("lower {} must not exceed upper {}", lower[i], upper[i]),
        });
    }
    if let Some(i) = seed.iter().position(|v| !v.is_finite()) {
        return Err(SetupError::InvalidSetting {
            name: "seed",
            value: seed[i],
            reason: "every entry must be finite",
        });
    }
    if target.iter().any(|v| !v.is_finite()) {
        return Err(SetupError::InvalidSetting {
            name: "target",
            value: f64::NAN,
            reason: "every entry of the pose must be finite",
        });
    }
    let (dim, _) = lower.shape_generic();
    let w = if settings.position_only { 0.0 } else { 1.0 };
    let q_weights = OVector::<f64, U6>::from_column_slice(&[1.0, 1.0, 1.0, w, w, w]);
    let r_weights = OVector::<f64, P::Actuators>::from_element_generic(dim, nalgebra::U1, 1.0);
    let mut solver = ActiveSetWls::new(Weights::new(q_weights, r_weights)?, ActiveSetSettings::default());
    let bounds = Bounds::from_bounds(lower.clone(), upper.clone(), Limit::Position)?;
    let mut out = Allocation::new(dim);

    let mut j = OMatrix::<f64, U6, P::Actuators>::zeros_generic(U6, dim);
    let mut e = OVector::<f64, U6>::zeros();
    let mut v = OVector::<f64, U6>::zeros();
    let mut q = seed.zip_zip_map(lower, upper, |s, lo, hi| s.clamp(lo, hi));
    let mut candidate = q.clone();
    let mut scaled = j.clone();
    let mut rng = StdRng::seed_from_u64(settings.seed);

    // The weighted error the solve judges by, and the two norms the tolerance reads.
    let measure = |pose: &Matrix4<f64>, e: &mut OVector<f64, U6>| -> (f64, f64, f64) {
        plant.output_error(target, pose, e);
        let p = e.fixed_rows::<3>(0).norm();
        let o = e.fixed_rows::<3>(3).norm();
        (p * p + w * o * o, p, o)
    };
    let met = |p: f64, o: f64| p <= settings.tolerance && (settings.position_only || o <= settings.tolerance);

    let mut pose = plant.forward_and_effectiveness(&q, &mut j);
    let (mut cost, mut p, mut o) = measure(&pose, &mut e);
    // The best point of every attempt so far: its cost, q, and the two error norms.
    let (mut best, mut best_q) = ((cost, p, o), q.clone());
    let (mut iterations, mut restarts, mut attempt) = (0, 0, 0);
    // Damping relative to the scale of JᵀQJ, so that it means the same on any arm.
    let mut lambda = 1e-3;
    while !met(p, o) && iterations < settings.max_iterations {
        let stalled = lambda > 1e6 || attempt >= settings.attempt_iterations;
        if stalled {
            if start.elapsed() >= settings.timeout {
                break;
            }
            for i in 0..n {
                let (lo, hi) = if lower[i].is_finite() && upper[i].is_finite() {
                    (lower[i], upper[i])
                } else {
                    (lower[i].max(-std::f64::consts::PI), upper[i].min(std::f64::consts::PI))
                };
                q[i] = if hi > lo { rng.random_range(lo..=hi) } else { lo };
            }
            pose = plant.forward_and_effectiveness(&q, &mut j);
            (cost, p, o) = measure(&pose, &mut e);
            restarts += 1;
            attempt = 0;
            lambda = 1e-3;
            continue;
        }
        iterations += 1;
        attempt += 1;
        // min ‖√Q(J·du − e)‖² + λ‖du‖² as the allocator's target form with R = I: scale J and
        // the demand by 1/√λ' (λ' = λ·max diag JᵀQJ), prefer u = q, demand J·q + e.
        let scale = j
            .column_iter()
            .map(|c| c.norm_squared())
            .fold(f64::MIN_POSITIVE, f64::max);
        let s = 1.0 / (lambda * scale).sqrt();
        scaled.copy_from(&j);
        scaled *= s;
        v.copy_from(&(&scaled * &q));
        v.axpy(s, &e, 1.0);
        let problem = Problem::target(&scaled, &v, &q, &bounds);
        if solver.allocate(&problem, &mut out).is_err() {
            lambda *= 10.0;
            continue;
        }
        candidate.copy_from(&out.command);
        let trial_pose = plant.forward_and_effectiveness(&candidate, &mut scaled);
        let mut trial_e = OVector::<f64, U6>::zeros();
        let (trial_cost, tp, to) = measure(&trial_pose, &mut trial_e);
        if trial_cost < cost {
            q.copy_from(&candidate);
            j.copy_from(&scaled);
            e.copy_from(&trial_e);
            (cost, p, o) = (trial_cost, tp, to);
            lambda = (lambda / 10.0).max(1e-12);
            if cost < best.0 {
                best = (cost, p, o);
                best_q.copy_from(&q);
            }
        } else {
            lambda *= 10.0;
        }
    }
    if cost < best.0 || met(p, o) {
        best = (cost, p, o);
        best_q.copy_from(&q);
    }
    let ((_, p, o), mut q) = (best, best_q);
    for i in 0..n {
        if !lower[i].is_finite() && !upper[i].is_finite() {
            q[i] = wrap(q[i]);
        }
    }
    Ok(IkSolution {
        q,
        success: met(p, o),
        position_error: p,
        orientation_error: o,
        iterations,
        restarts,
    })
}

/// A finite value > 0 (a tolerance, seconds).
fn positive(name: &'static str, value: f64) -> Result<f64, SetupError> {
    SetupError::check_setting(name, value, value.is_finite() && value > 0.0, "must be finite and > 0")
}

/// An angle in (−π, π].
fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let r = a - t * (a / t).round();
    if r <= -std::f64::consts::PI {
        r + t
    } else {
        r
    }
}
