//! Non-linear refinement through the plant's forward map: track the true output, not its
//! linearisation.
//!
//! An allocator solves a tick on J, a linearisation. When the unmet demand is large the answer's
//! true output (`forward(u)`) misses the desired one (`forward(q)`) by more than the linear model
//! predicts. [`Refined`] wraps any allocator and, after its answer u, repeats up to N times:
//!
//! ```text
//! e  = output_error(forward(q), forward(u))        (in the coordinates of J's rows)
//! J  = effectiveness at u
//! u' = argmin ½‖J·u' − (J·u + e)‖²_Q + ½‖u' − clamp(q)‖²_R   over the same box
//! ```
//!
//! — a Gauss–Newton step on the output, box-constrained, solved exactly by [`ActiveSetWls`] —
//! and takes u' while the weighted output error ‖e‖_Q falls and is above the tolerance. The box
//! is the tick's, so every refined command is as admissible as the first answer.

use crate::math::sqrt;
use nalgebra::{DefaultAllocator, OMatrix, OVector};

use crate::active_set::{ActiveSetSettings, ActiveSetWls};
use crate::allocator::{staged, Allocates, Allocation, ControlAllocator, Draft, Problem, Solved, TickStatus};
use crate::error::{SetupError, TickError};
use crate::plant::ForwardMap;
use crate::weights::Weights;

/// Settings of [`Refined`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineSettings {
    max_refinements: usize,
    tolerance: f64,
}

impl Default for RefineSettings {
    /// Two refinements, stopping early below a weighted output error of 1e-12.
    fn default() -> Self {
        Self {
            max_refinements: 2,
            tolerance: 1e-12,
        }
    }
}

crate::settings_accessors!(RefineSettings {
    /// At most this many corrections per tick (0: the wrapped allocator's answer as it is).
    fn max_refinements -> usize;
    /// Set the number of corrections per tick.
    fn with_max_refinements;

    /// Stop when the weighted output error ‖e‖_Q is at or below this (output units weighted by
    /// √Q).
    fn tolerance -> f64;
    /// Set the tolerance (finite, ≥ 0).
    fn with_tolerance = |t| SetupError::non_negative("tolerance", t);
});

/// What the refinement did in one tick ([`crate::TickInfo::refinement`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RefinementInfo {
    /// Corrections taken (each lowered the error).
    pub refinements: usize,
    /// Weighted output error ‖forward(q) ⊖ forward(u)‖_Q of the wrapped allocator's answer.
    pub error_before: f64,
    /// The same for the refined answer.
    pub error_after: f64,
    /// The cost of the last linear problem whose answer was kept: the wrapped allocator's, or
    /// the last correction's ½‖J·u − v‖²_Q + ½‖u − clamp(q)‖²_R on the linearisation at the
    /// previous answer. The tick's own [`crate::TickInfo::cost`] prices the true output error.
    pub linearized_cost: Option<f64>,
}

/// Any allocator, followed by box-constrained Gauss–Newton corrections through the plant's
/// forward map (see the [module docs](self)). Implements [`ControlAllocator`], so it drops into
/// any loop; the `jacobian` of a tick is used for the first answer only, each correction
/// evaluates J at the current answer with its output
/// ([`ForwardMap::forward_and_effectiveness`]).
///
/// Allocation-free per tick on `Const` sizes when the plant's `forward` is (a serial arm's
/// 4 × 4 pose is).
#[derive(Debug)]
pub struct Refined<'p, P, A>
where
    P: ForwardMap,
    DefaultAllocator: Allocates<P::Outputs, P::Actuators>,
{
    plant: &'p P,
    first: A,
    corrector: ActiveSetWls<P::Outputs, P::Actuators>,
    settings: RefineSettings,
    sqrt_q: OVector<f64, P::Outputs>,
    j: OMatrix<f64, P::Outputs, P::Actuators>,
    /// J at the candidate, evaluated with its output.
    candidate_j: OMatrix<f64, P::Outputs, P::Actuators>,
    error: OVector<f64, P::Outputs>,
    candidate_error: OVector<f64, P::Outputs>,
    target: OVector<f64, P::Outputs>,
    preferred: OVector<f64, P::Actuators>,
    /// The answer kept so far (the wrapped allocator's, then each accepted correction's) and
    /// the correction being tried.
    best: Allocation<P::Actuators>,
    candidate: Allocation<P::Actuators>,
}

impl<'p, P, A> Refined<'p, P, A>
where
    P: ForwardMap,
    A: ControlAllocator<P::Outputs, P::Actuators>,
    DefaultAllocator: Allocates<P::Outputs, P::Actuators>,
{
    /// Wrap `first` (whose answer is refined) for `plant`, with the weights Q and R of the
    /// corrections (usually the wrapped allocator's own).
    pub fn new(plant: &'p P, first: A, weights: Weights<P::Outputs, P::Actuators>, settings: RefineSettings) -> Self {
        let (m, n) = plant.dims();
        Self {
            plant,
            first,
            sqrt_q: weights.sqrt_q().clone(),
            corrector: ActiveSetWls::new(weights, ActiveSetSettings::default()),
            settings,
            j: OMatrix::zeros_generic(m, n),
            candidate_j: OMatrix::zeros_generic(m, n),
            error: OVector::zeros_generic(m, nalgebra::U1),
            candidate_error: OVector::zeros_generic(m, nalgebra::U1),
            target: OVector::zeros_generic(m, nalgebra::U1),
            preferred: OVector::zeros_generic(n, nalgebra::U1),
            best: Allocation::new(n),
            candidate: Allocation::new(n),
        }
    }

    /// The wrapped allocator.
    pub fn first(&self) -> &A {
        &self.first
    }

    /// The settings.
    pub fn settings(&self) -> &RefineSettings {
        &self.settings
    }
}

/// ‖e‖ weighted by √Q.
fn weighted_norm<M: nalgebra::Dim>(e: &OVector<f64, M>, sqrt_q: &OVector<f64, M>) -> f64
where
    DefaultAllocator: nalgebra::allocator::Allocator<M>,
{
    sqrt(e.iter().zip(sqrt_q.iter()).map(|(e, s)| (e * s) * (e * s)).sum::<f64>())
}

impl<P, A> ControlAllocator<P::Outputs, P::Actuators> for Refined<'_, P, A>
where
    P: ForwardMap,
    A: ControlAllocator<P::Outputs, P::Actuators>,
    DefaultAllocator: Allocates<P::Outputs, P::Actuators>,
{
    /// The wrapped allocator's tick, then the corrections; the unmet demand is the true output
    /// error forward(u) ⊖ forward(q) through the plant's forward map (so the cost prices it).
    fn solve_raw(
        &mut self,
        problem: &Problem<'_, P::Outputs, P::Actuators>,
        draft: &mut Draft<P::Actuators>,
    ) -> Result<Solved, TickError> {
        let Some(command) = problem.command() else {
            return Err(TickError::UnsupportedForm { allocator: self.name() });
        };
        // The wrapped allocator and the corrector are staged with this tick and committed or
        // aborted with it.
        staged(&mut self.first, problem, &mut self.best)?;
        let out = &mut self.best;
        let mut iterations = out.info.iterations;
        let mut info = RefinementInfo {
            linearized_cost: out.info.cost,
            ..RefinementInfo::default()
        };
        let converged = out.info.status != TickStatus::IterationLimit;
        draft.command.copy_from(&out.command);
        draft.saturations.clone_from(&out.info.saturations);
        if out.command == *command {
            // The ideal command itself: its output is the desired one, nothing to refine.
            draft.set_refinement(info);
            return Ok(Solved::exact(iterations));
        }
        let max = self.settings.max_refinements;
        let desired = self.plant.forward(command);
        // The output at u, and J at u when a correction may follow (one pass for an arm).
        let actual = if max > 0 {
            self.plant.forward_and_effectiveness(&out.command, &mut self.j)
        } else {
            self.plant.forward(&out.command)
        };
        self.plant.output_error(&desired, &actual, &mut self.error);
        let mut error = weighted_norm(&self.error, &self.sqrt_q);
        (info.error_before, info.error_after) = (error, error);
        // The R anchor stays the paper's clamp(q).
        self.preferred.copy_from(&out.clipped);
        let mut converged = converged;
        while info.refinements < max && error > self.settings.tolerance {
            // v = J·u + e: the output wanted, on the linearisation at u.
            self.target.gemv(1.0, &self.j, &self.best.command, 0.0);
            self.target += &self.error;
            let correction = Problem::target(&self.j, &self.target, &self.preferred, problem.bounds);
            staged(&mut self.corrector, &correction, &mut self.candidate)?;
            iterations += self.candidate.info.iterations;
            let last = info.refinements + 1 == max;
            let reached = if last {
                self.plant.forward(&self.candidate.command)
            } else {
                self.plant
                    .forward_and_effectiveness(&self.candidate.command, &mut self.candidate_j)
            };
            self.plant.output_error(&desired, &reached, &mut self.candidate_error);
            let candidate = weighted_norm(&self.candidate_error, &self.sqrt_q);
            if candidate.is_nan() || candidate >= error {
                break;
            }
            // Take it: swap buffers, no copy, no allocation.
            core::mem::swap(&mut self.best, &mut self.candidate);
            core::mem::swap(&mut self.error, &mut self.candidate_error);
            core::mem::swap(&mut self.j, &mut self.candidate_j);
            error = candidate;
            info.linearized_cost = self.best.info.cost;
            info.refinements += 1;
            converged = self.best.info.status != TickStatus::IterationLimit;
            draft.command.copy_from(&self.best.command);
            draft.saturations.clone_from(&self.best.info.saturations);
        }
        info.error_after = error;
        draft.set_refinement(info);
        // J·(u − q) ≈ −(forward(q) ⊖ forward(u)): the true unmet output, measured.
        let unmet = draft.measured_unmet();
        unmet.clear();
        unmet.extend(self.error.iter().map(|e| -e));
        let solved = if converged {
            Solved::exact(iterations)
        } else {
            Solved::capped(iterations)
        };
        Ok(solved.measured())
    }

    fn commit(&mut self) {
        self.first.commit();
        self.corrector.commit();
    }

    fn abort(&mut self) {
        self.first.abort();
        self.corrector.abort();
    }

    fn weights(&self) -> Option<&Weights<P::Outputs, P::Actuators>> {
        Some(self.corrector.weights())
    }

    fn boundary_tolerance(&self) -> f64 {
        let corrector = self.corrector.settings().boundary_tolerance();
        self.first.boundary_tolerance().max(corrector)
    }

    fn reset(&mut self) {
        self.first.reset();
        self.corrector.reset();
    }

    fn name(&self) -> &'static str {
        "refined"
    }
}
