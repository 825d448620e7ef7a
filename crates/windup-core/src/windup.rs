//! The paper's closed-form Windup Feedback allocator (eq. 3), applied sequentially.
//!
//! When an actuator's command leaves its box it is held at the bound and its unmet demand δ is
//! redistributed over the actuators still free with one column of the Windup Feedback matrix,
//!
//! ```text
//! q* = I* (I*ᵀ Jᵀ Q J I* + I*ᵀ R I*)⁻¹ I*ᵀ Jᵀ Q J e_i δ_i          (eq. 3)
//! ```
//!
//! where I* is the identity without the columns of the actuators held so far. If that pushes
//! another actuator out of its box, a second column redistributes its overflow over the rest, and
//! so on while any actuator is free.
//!
//! Instead of deleting rows and columns, the reduced matrix is formed in place at full size with
//! the held rows and columns replaced by the identity: the same solve, no allocation, and a fixed
//! shape for `Const` dimensions.

use nalgebra::{allocator::Allocator, Cholesky, DefaultAllocator, Dim, OMatrix, OVector};

use crate::allocator::{performance_index, Allocation, ControlAllocator, Problem, Saturation, TickStatus};
use crate::bounds::Side;
use crate::error::{SetupError, TickError};
use crate::weights::Weights;

/// The order in which actuators that leave their box are held and redistributed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OrderPolicy {
    /// An actuator that was saturated on the previous tick keeps its place in the order; actuators
    /// that newly leave their box enter after them, largest overshoot first. Prevents the
    /// limit-cycle that re-sorting causes (see the crate docs).
    #[default]
    Stable,
    /// Re-sort every tick by overshoot, largest first, ignoring the previous tick. Provided to
    /// show why [`OrderPolicy::Stable`] is the default: on the paper's position-limit example it
    /// makes joint 4 chatter on its rate limit.
    ByOvershoot,
}

/// Settings of [`WindupFeedback`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindupSettings {
    order: OrderPolicy,
    boundary_tolerance: f64,
}

impl Default for WindupSettings {
    fn default() -> Self {
        Self { order: OrderPolicy::Stable, boundary_tolerance: 1e-12 }
    }
}

impl WindupSettings {
    /// The order policy.
    pub fn order(&self) -> OrderPolicy {
        self.order
    }

    /// How far outside its box (actuator units) a command may lie and still be clamped silently
    /// instead of being treated as a saturation (absorbs round-off of earlier columns).
    pub fn boundary_tolerance(&self) -> f64 {
        self.boundary_tolerance
    }

    /// Set the order policy.
    pub fn with_order(mut self, order: OrderPolicy) -> Self {
        self.order = order;
        self
    }

    /// Set the boundary tolerance (actuator units, finite and ≥ 0).
    pub fn with_boundary_tolerance(mut self, tolerance: f64) -> Result<Self, SetupError> {
        if !(tolerance.is_finite() && tolerance >= 0.0) {
            return Err(SetupError::InvalidSetting {
                name: "boundary_tolerance",
                value: tolerance,
                reason: "must be finite and >= 0",
            });
        }
        self.boundary_tolerance = tolerance;
        Ok(self)
    }
}

/// Per-size scratch space, built once; a tick only writes into it.
#[derive(Debug, Clone)]
struct Workspace<M: Dim, N: Dim>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N, N> + Allocator<N>,
{
    /// √Q·J, so that JᵀQJ = (√Q J)ᵀ(√Q J).
    weighted_j: OMatrix<f64, M, N>,
    /// H = JᵀQJ + R, the full normal matrix.
    normal: OMatrix<f64, N, N>,
    /// The masked copy of H handed to the Cholesky factorisation (taken and put back each stage).
    factor: Option<OMatrix<f64, N, N>>,
    /// The command being built: q plus the supplements so far, held actuators at their bound.
    desired: OVector<f64, N>,
    /// Right-hand side, then solution, of one column's solve.
    column: OVector<f64, N>,
    /// Whether each actuator is held at a bound.
    held: OVector<bool, N>,
}

/// The paper's sequential Windup Feedback allocator (eq. 3), allocation-free per tick.
///
/// | paper | code |
/// |---|---|
/// | q | `problem.command` (ideal command) |
/// | J | `problem.jacobian` |
/// | Q, R | [`Weights::q`], [`Weights::r`] |
/// | I* | the actuators with `held == false` |
/// | Δq | [`Saturation::overshoot`] of each held actuator |
/// | q* | [`Allocation::supplemental`] |
///
/// Given the final held set S, the result is exactly the minimiser of the performance index
/// with u_S at its bounds (each column re-optimises the free actuators from a stationary point),
/// so the order decides *which* actuators are held, not the answer for a given set.
#[derive(Debug, Clone)]
pub struct WindupFeedback<M: Dim, N: Dim>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N, N> + Allocator<N> + Allocator<M>,
{
    weights: Weights<M, N>,
    settings: WindupSettings,
    ws: Workspace<M, N>,
    /// Saturation order of the previous tick (capacity n, never reallocated).
    previous_order: Vec<usize>,
}

impl<M: Dim, N: Dim> WindupFeedback<M, N>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N, N> + Allocator<N> + Allocator<M>,
{
    /// Build the allocator and its workspace for the sizes of `weights`.
    pub fn new(weights: Weights<M, N>, settings: WindupSettings) -> Self {
        let m = M::from_usize(weights.outputs());
        let n = N::from_usize(weights.actuators());
        let ws = Workspace {
            weighted_j: OMatrix::zeros_generic(m, n),
            normal: OMatrix::zeros_generic(n, n),
            factor: Some(OMatrix::zeros_generic(n, n)),
            desired: OVector::zeros_generic(n, nalgebra::U1),
            column: OVector::zeros_generic(n, nalgebra::U1),
            held: OVector::from_element_generic(n, nalgebra::U1, false),
        };
        Self { weights, settings, ws, previous_order: Vec::with_capacity(n.value()) }
    }

    /// The weights Q and R.
    pub fn weights(&self) -> &Weights<M, N> {
        &self.weights
    }

    /// The settings.
    pub fn settings(&self) -> &WindupSettings {
        &self.settings
    }

    /// The previous tick's saturation order (0-based actuator indices), used by
    /// [`OrderPolicy::Stable`].
    pub fn previous_order(&self) -> &[usize] {
        &self.previous_order
    }

    /// Form H = JᵀQJ + R.
    fn form_normal(&mut self, jacobian: &OMatrix<f64, M, N>) {
        let ws = &mut self.ws;
        ws.weighted_j.copy_from(jacobian);
        for (mut row, &qw) in ws.weighted_j.row_iter_mut().zip(self.weights.q().iter()) {
            row *= qw.sqrt();
        }
        ws.normal.gemm_tr(1.0, &ws.weighted_j, &ws.weighted_j, 0.0);
        for (i, &rw) in self.weights.r().iter().enumerate() {
            ws.normal[(i, i)] += rw;
        }
    }

    /// Redistribute the overshoot `delta` of the just-held actuator `i` over the free actuators:
    /// one column of the Windup Feedback matrix, added to `desired`.
    fn redistribute(&mut self, i: usize, delta: f64, stage: usize) -> Result<(), TickError> {
        let ws = &mut self.ws;
        let n = ws.desired.len();
        let mut a = match ws.factor.take() {
            Some(a) => a,
            None => {
                let d = N::from_usize(n);
                OMatrix::zeros_generic(d, d)
            }
        };
        a.copy_from(&ws.normal);
        for k in 0..n {
            if ws.held[k] {
                a.row_mut(k).fill(0.0);
                a.column_mut(k).fill(0.0);
                a[(k, k)] = 1.0;
                ws.column[k] = 0.0;
            } else {
                // I*ᵀ JᵀQJ e_i δ: R is diagonal, so H's off-diagonal column i is JᵀQJ's.
                ws.column[k] = ws.normal[(k, i)] * delta;
            }
        }
        let chol = Cholesky::new(a).ok_or(TickError::NotPositiveDefinite { stage })?;
        chol.solve_mut(&mut ws.column);
        ws.factor = Some(chol.unpack_dirty());
        for k in 0..n {
            if !ws.held[k] {
                ws.desired[k] += ws.column[k];
            }
        }
        Ok(())
    }

    /// The next actuator to hold, if any: `(index, side)`.
    fn next_to_hold(&self, problem: &Problem<'_, M, N>, prev_cursor: &mut usize) -> Option<(usize, Side)> {
        let b = problem.bounds;
        let ws = &self.ws;
        let tol = self.settings.boundary_tolerance;
        let side_of = |i: usize| {
            let x = ws.desired[i];
            if x > b.upper[i] + tol {
                Some(Side::Upper)
            } else if x < b.lower[i] - tol {
                Some(Side::Lower)
            } else {
                None
            }
        };
        if self.settings.order == OrderPolicy::Stable {
            while *prev_cursor < self.previous_order.len() {
                let i = self.previous_order[*prev_cursor];
                *prev_cursor += 1;
                if !ws.held[i] {
                    if let Some(side) = side_of(i) {
                        return Some((i, side));
                    }
                }
            }
        }
        let mut best: Option<(usize, Side, f64)> = None;
        for i in 0..ws.desired.len() {
            if ws.held[i] {
                continue;
            }
            if let Some(side) = side_of(i) {
                let over = b.excess(i, ws.desired[i]).abs();
                if best.is_none_or(|(_, _, o)| over > o) {
                    best = Some((i, side, over));
                }
            }
        }
        best.map(|(i, side, _)| (i, side))
    }
}

impl<M: Dim, N: Dim> ControlAllocator<M, N> for WindupFeedback<M, N>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N, N> + Allocator<N> + Allocator<M>,
{
    fn allocate(&mut self, problem: &Problem<'_, M, N>, out: &mut Allocation<N>) -> Result<TickStatus, TickError> {
        problem.validate(&self.weights)?;
        if out.command.len() != problem.command.len() {
            return Err(TickError::DimensionMismatch {
                quantity: crate::error::Quantity::Command,
                expected: problem.command.len(),
                found: out.command.len(),
            });
        }
        let b = problem.bounds;
        let n = problem.command.len();
        self.form_normal(problem.jacobian);
        self.ws.desired.copy_from(problem.command);
        self.ws.held.fill(false);
        out.info.saturations.clear();

        let mut prev_cursor = 0;
        let mut stages = 0;
        let mut held_count = 0;
        while let Some((i, side)) = self.next_to_hold(problem, &mut prev_cursor) {
            let (bound, limit) = match side {
                Side::Upper => (b.upper[i], b.upper_limit[i]),
                Side::Lower => (b.lower[i], b.lower_limit[i]),
            };
            let delta = self.ws.desired[i] - bound;
            self.ws.desired[i] = bound;
            self.ws.held[i] = true;
            held_count += 1;
            out.info.saturations.push(Saturation { actuator: i, side, limit, overshoot: delta });
            if held_count == n {
                break;
            }
            if let Err(e) = self.redistribute(i, delta, stages) {
                return Err(e);
            }
            stages += 1;
        }

        // Everything left is inside its box up to the tolerance; clamping removes that slop.
        b.clamp_into(&self.ws.desired, &mut out.command);
        b.clamp_into(problem.command, &mut out.clipped);
        out.supplemental.copy_from(&out.command);
        out.supplemental -= &out.clipped;
        out.info.stages = stages;
        out.info.cost = performance_index(problem.jacobian, &self.weights, problem.command, &out.clipped, &out.command);
        out.info.status = if held_count == 0 {
            TickStatus::Unsaturated
        } else if held_count == n {
            TickStatus::Exhausted
        } else {
            TickStatus::Compensated
        };
        self.previous_order.clear();
        self.previous_order.extend(out.info.saturations.iter().map(|s| s.actuator));
        Ok(out.info.status)
    }

    fn reset(&mut self) {
        self.previous_order.clear();
    }

    fn name(&self) -> &'static str {
        "windup"
    }
}
