//! The allocator (solver) role: ideal command + admissible box + J in, admissible command out.

use nalgebra::{allocator::Allocator, DefaultAllocator, Dim, OMatrix, OVector};

use crate::bounds::{Bounds, Conflict, Limit, Side};
use crate::error::{Quantity, TickError};
use crate::weights::Weights;

/// Every nalgebra storage an allocator over m outputs and n actuators needs, in one bound:
/// write `DefaultAllocator: Allocates<M, N>` in generic code instead of four `Allocator` bounds.
///
/// ```
/// use windup_core::{Allocates, Allocation, ControlAllocator, Problem, TickError};
/// use windup_core::nalgebra::{DefaultAllocator, Dim};
///
/// fn solve_twice<M: Dim, N: Dim, A: ControlAllocator<M, N>>(
///     solver: &mut A, problem: &Problem<'_, M, N>, out: &mut Allocation<N>,
/// ) -> Result<(), TickError>
/// where
///     DefaultAllocator: Allocates<M, N>,
/// {
///     solver.allocate(problem, out)?;
///     solver.allocate(problem, out).map(|_| ())
/// }
/// ```
pub trait Allocates<M: Dim, N: Dim>: Allocator<M, N> + Allocator<N, N> + Allocator<N> + Allocator<M> {}

impl<M: Dim, N: Dim, T> Allocates<M, N> for T where T: Allocator<M, N> + Allocator<N, N> + Allocator<N> + Allocator<M> {}

/// The data of one tick.
#[derive(Debug, Clone, Copy)]
pub struct Problem<'a, M: Dim, N: Dim>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N>,
{
    /// Effectiveness matrix J (m × n): output change per unit actuator change.
    pub jacobian: &'a OMatrix<f64, M, N>,
    /// Ideal command q (actuator units), the command the plant would get without limits.
    pub command: &'a OVector<f64, N>,
    /// This tick's admissible box (actuator units).
    pub bounds: &'a Bounds<N>,
}

impl<M: Dim, N: Dim> Problem<'_, M, N>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N>,
{
    /// Check that the problem is finite, its box non-empty and its sizes those of `weights`.
    pub fn validate(&self, weights: &Weights<M, N>) -> Result<(), TickError>
    where
        DefaultAllocator: Allocator<M>,
    {
        check_len(Quantity::Command, weights.actuators(), self.command.len())?;
        check_jacobian_and_bounds(self.jacobian, self.bounds, weights)?;
        check_finite(Quantity::Command, self.command.as_slice())
    }
}

/// The data of one tick in the control-allocation form that flight-control users write: a desired
/// output v and a preferred command u_p, minimising ½‖J·u − v‖²_Q + ½‖u − u_p‖²_R over the box.
///
/// The paper's form ([`Problem`]) is the special case v = J·q, u_p = clamp(q).
#[derive(Debug, Clone, Copy)]
pub struct TargetProblem<'a, M: Dim, N: Dim>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    /// Effectiveness matrix J (m × n): output change per unit actuator change.
    pub jacobian: &'a OMatrix<f64, M, N>,
    /// Desired output v (m, output units), e.g. a wrench in N and N·m.
    pub target: &'a OVector<f64, M>,
    /// Preferred command u_p (n, actuator units): where the actuators should sit when the output
    /// leaves them free (trim, the previous command, or the ideal command).
    pub preferred: &'a OVector<f64, N>,
    /// This tick's admissible box (actuator units).
    pub bounds: &'a Bounds<N>,
}

impl<M: Dim, N: Dim> TargetProblem<'_, M, N>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    /// Check that the problem is finite, its box non-empty and its sizes those of `weights`.
    pub fn validate(&self, weights: &Weights<M, N>) -> Result<(), TickError> {
        check_len(Quantity::Target, weights.outputs(), self.target.len())?;
        check_len(Quantity::Preferred, weights.actuators(), self.preferred.len())?;
        check_jacobian_and_bounds(self.jacobian, self.bounds, weights)?;
        check_finite(Quantity::Target, self.target.as_slice())?;
        check_finite(Quantity::Preferred, self.preferred.as_slice())
    }
}

fn check_len(quantity: Quantity, expected: usize, found: usize) -> Result<(), TickError> {
    if expected != found {
        return Err(TickError::DimensionMismatch {
            quantity,
            expected,
            found,
        });
    }
    Ok(())
}

/// Whether every entry is finite: an integer test of the exponent bits, folded without branches
/// or a floating-point dependency chain, so the compiler vectorises it.
pub(crate) fn all_finite(values: &[f64]) -> bool {
    const EXPONENT: u64 = 0x7ff0_0000_0000_0000;
    !values
        .iter()
        .fold(false, |acc, v| acc | (v.to_bits() & EXPONENT == EXPONENT))
}

/// The fast path is [`all_finite`]; the culprit is located only on failure.
fn check_finite(quantity: Quantity, values: &[f64]) -> Result<(), TickError> {
    if all_finite(values) {
        return Ok(());
    }
    match values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        Some((index, &value)) => Err(TickError::NonFinite { quantity, index, value }),
        None => Ok(()),
    }
}

fn check_jacobian_and_bounds<M: Dim, N: Dim>(
    jacobian: &OMatrix<f64, M, N>,
    bounds: &Bounds<N>,
    weights: &Weights<M, N>,
) -> Result<(), TickError>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    let (m, n) = jacobian.shape();
    check_len(Quantity::Effectiveness, weights.outputs(), m)?;
    check_len(Quantity::Effectiveness, weights.actuators(), n)?;
    check_len(Quantity::Bounds, weights.actuators(), bounds.len())?;
    check_finite(Quantity::Effectiveness, jacobian.as_slice())?;
    bounds.validate()
}

/// One actuator held at a bound during a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Saturation {
    /// 0-based actuator index.
    pub actuator: usize,
    /// Which side of its box it is held at.
    pub side: Side,
    /// Which limit set that side.
    pub limit: Limit,
    /// How far the command the tick asked for lies beyond the held bound (actuator units,
    /// signed: positive above the upper bound): the ideal command q minus the bound in the
    /// paper's form, the preferred command u_p minus the bound in the control-allocation form.
    /// The same quantity for every allocator; zero or of the other sign when the optimum holds an
    /// actuator whose own request lay inside its box.
    pub overshoot: f64,
    /// How far the allocator's own working command lay beyond the bound when it held the
    /// actuator (actuator units, signed like `overshoot`): for the sequential scheme the paper's
    /// Δq, the demand it redistributes over the actuators still free; for the PX4-style
    /// desaturation the desaturated command's excess. NaN for allocators that solve for the
    /// whole held set at once (the active set, the QPs) and for plain clipping.
    pub redistributed: f64,
    /// The price of the bound: the Lagrange multiplier λ ≥ 0 of the held side at the answer, i.e.
    /// how fast the cost would fall per actuator unit the bound were relaxed (cost units per
    /// actuator unit). NaN for allocators that do not compute it.
    pub multiplier: f64,
}

impl Saturation {
    /// Actuator `i` held at the `side` bound of `bounds`, the tick having asked for `asked`
    /// (q or u_p, actuator units). `redistributed` and `multiplier` start as NaN; allocators that
    /// know them set them.
    pub fn held<N: Dim>(bounds: &Bounds<N>, i: usize, side: Side, asked: f64) -> Self
    where
        DefaultAllocator: Allocator<N>,
    {
        let (bound, limit) = bounds.side(i, side);
        Self {
            actuator: i,
            side,
            limit,
            overshoot: asked - bound,
            redistributed: f64::NAN,
            multiplier: f64::NAN,
        }
    }
}

/// Outcome of a tick that produced an admissible command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum TickStatus {
    /// The ideal command was admissible: u = q.
    #[default]
    Unsaturated,
    /// Some actuators were held at bounds and their demand was redistributed.
    Compensated,
    /// Every actuator ended up at a bound: no freedom was left to redistribute the rest.
    Exhausted,
    /// Clipped without redistribution (the plain-clipping allocator).
    Clipped,
    /// An iterative allocator hit its iteration cap: the command is the best admissible iterate
    /// found, not necessarily the optimum.
    IterationLimit,
}

impl TickStatus {
    /// The status of a tick that held `held` of `n` actuators at a bound.
    pub fn from_held(held: usize, n: usize) -> Self {
        match held {
            0 => TickStatus::Unsaturated,
            k if k >= n => TickStatus::Exhausted,
            _ => TickStatus::Compensated,
        }
    }
}

/// What happened during a tick: which actuators saturated, in what order, and how much work it took.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TickInfo {
    /// Outcome.
    pub status: TickStatus,
    /// Actuators held at a bound, in order of redistribution. Capacity is reserved once, so
    /// filling it never allocates.
    pub saturations: Vec<Saturation>,
    /// Number of linear solves: Windup Feedback columns for the sequential scheme, subproblem
    /// solves (iterations) for [`crate::ActiveSetWls`]; 0 when nothing saturated.
    pub iterations: usize,
    /// The performance index PI(u) = ½‖J(u − q)‖²_Q + ½‖u − clamp(q)‖²_R at the result (NaN for
    /// allocators without weights, such as [`Clip`]).
    pub cost: f64,
    /// Limit conflicts resolved in this tick's box (copied from [`Bounds::conflicts`]).
    pub conflicts: Vec<Conflict>,
    /// Unmet output demand J·u − v, one entry per output (output units): J(u − q) in the paper's
    /// form. What an outer loop's anti-windup needs. Empty for allocators that do not compute it.
    pub unmet: Vec<f64>,
    /// The largest distance the final clamp into the box moved any actuator (actuator units):
    /// round-off only, never more than the allocator's boundary tolerance.
    pub final_clamp: f64,
    /// What the non-linear refinement did this tick; `None` unless the tick ran through
    /// [`crate::Refined`].
    pub refinement: Option<crate::RefinementInfo>,
}

impl TickInfo {
    /// Info with room for `n` saturations.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            saturations: Vec::with_capacity(n),
            conflicts: Vec::with_capacity(n),
            unmet: Vec::with_capacity(n),
            ..Self::default()
        }
    }

    /// Whether actuator `i` was held at a bound.
    pub fn is_saturated(&self, i: usize) -> bool {
        self.saturations.iter().any(|s| s.actuator == i)
    }
}

/// The output of an allocator for one tick, written in place (no allocation once built).
#[derive(Debug, Clone, PartialEq)]
pub struct Allocation<N: Dim>
where
    DefaultAllocator: Allocator<N>,
{
    /// Admissible command u (actuator units), inside the tick's box.
    pub command: OVector<f64, N>,
    /// Supplemental command q* = u − clamp(q) (actuator units): what compensation added on top of
    /// plain clipping.
    pub supplemental: OVector<f64, N>,
    /// Plain clipping clamp(q, lower, upper) (actuator units).
    pub clipped: OVector<f64, N>,
    /// Which actuators saturated, in what order, how many stages.
    pub info: TickInfo,
}

impl<N: Dim> Allocation<N>
where
    DefaultAllocator: Allocator<N>,
{
    /// Storage for `n` actuators (`Const::<K>` or `Dyn(k)`).
    pub fn new(n: N) -> Self {
        Self {
            command: OVector::zeros_generic(n, nalgebra::U1),
            supplemental: OVector::zeros_generic(n, nalgebra::U1),
            clipped: OVector::zeros_generic(n, nalgebra::U1),
            info: TickInfo::with_capacity(n.value()),
        }
    }
}

impl<N: Dim> Allocation<N>
where
    DefaultAllocator: Allocator<N>,
{
    /// Write the unmet output demand J·(u − q) of the paper's form into `info.unmet`.
    pub fn record_unmet<M: Dim>(&mut self, jacobian: &OMatrix<f64, M, N>, command: &OVector<f64, N>)
    where
        DefaultAllocator: Allocator<M, N>,
    {
        let (m, n) = jacobian.shape();
        self.info.unmet.clear();
        for r in 0..m {
            let e: f64 = (0..n).map(|c| jacobian[(r, c)] * (self.command[c] - command[c])).sum();
            self.info.unmet.push(e);
        }
    }

    /// Report a tick in the control-allocation form: clamp(u_p) into `clipped`, u − clamp(u_p)
    /// into `supplemental`, J·u − v into `info.unmet` and ½‖J·u − v‖²_Q + ½‖u − u_p‖²_R into
    /// `info.cost`.
    pub fn complete_target<M: Dim>(&mut self, problem: &TargetProblem<'_, M, N>, weights: &Weights<M, N>)
    where
        DefaultAllocator: Allocator<M, N> + Allocator<M>,
    {
        problem.bounds.clamp_into(problem.preferred, &mut self.clipped);
        self.supplemental.copy_from(&self.command);
        self.supplemental -= &self.clipped;
        self.record_target_unmet(problem);
        let output: f64 = self
            .info
            .unmet
            .iter()
            .zip(weights.q().iter())
            .map(|(e, q)| q * e * e)
            .sum();
        let actuator: f64 = (0..self.command.len())
            .map(|i| weights.r()[i] * (self.command[i] - problem.preferred[i]).powi(2))
            .sum();
        self.info.cost = 0.5 * (output + actuator);
    }

    /// J·u − v of the control-allocation form into `info.unmet`.
    pub fn record_target_unmet<M: Dim>(&mut self, problem: &TargetProblem<'_, M, N>)
    where
        DefaultAllocator: Allocator<M, N> + Allocator<M>,
    {
        let (m, n) = problem.jacobian.shape();
        self.info.unmet.clear();
        for r in 0..m {
            let y: f64 = (0..n).map(|c| problem.jacobian[(r, c)] * self.command[c]).sum();
            self.info.unmet.push(y - problem.target[r]);
        }
    }

    /// Derive what follows from `command` and `clipped`: q* = u − clamp(q) into `supplemental`
    /// and PI(u) into `info.cost`.
    pub fn complete<M: Dim>(&mut self, problem: &Problem<'_, M, N>, weights: &Weights<M, N>)
    where
        DefaultAllocator: Allocator<M, N> + Allocator<M>,
    {
        self.supplemental.copy_from(&self.command);
        self.supplemental -= &self.clipped;
        self.info.cost = performance_index(problem.jacobian, weights, problem.command, &self.clipped, &self.command);
        self.record_unmet(problem.jacobian, problem.command);
    }

    /// The tail every allocator ends a tick with, once it has written its answer into `command`
    /// and filled `clipped` and `info.saturations`: refuse a non-finite answer, clamp `command`
    /// into the box (the largest move, round-off only, goes to `info.final_clamp`), q* = u −
    /// clamp(q) into `supplemental`, the box's conflicts, the iteration count and the status
    /// (from the held count, or [`TickStatus::IterationLimit`] when the allocator did not
    /// converge). Cost and unmet demand depend on the form and stay the caller's
    /// ([`Allocation::complete`], [`Allocation::complete_target`] or a cheaper expression the
    /// allocator has at hand).
    pub fn settle(&mut self, bounds: &Bounds<N>, iterations: usize, converged: bool) -> Result<TickStatus, TickError> {
        if !all_finite(self.command.as_slice()) {
            return Err(TickError::Overflow);
        }
        self.info.final_clamp = bounds.clamp_in_place(self.command.as_mut_slice());
        self.supplemental.copy_from(&self.command);
        self.supplemental -= &self.clipped;
        self.info.conflicts.clear();
        self.info.conflicts.extend_from_slice(&bounds.conflicts);
        self.info.iterations = iterations;
        self.info.status = if converged {
            TickStatus::from_held(self.info.saturations.len(), self.command.len())
        } else {
            TickStatus::IterationLimit
        };
        Ok(self.info.status)
    }
}

/// An allocator: turns the ideal command and this tick's box into an admissible command.
///
/// Allocators may keep state between ticks (the previous saturation order, a warm-start active
/// set); [`ControlAllocator::reset`] forgets it. Implementations must never write a command outside
/// the box into `out.command` when they return `Ok`.
pub trait ControlAllocator<M: Dim, N: Dim>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    /// Solve one tick. On error `out` is unspecified and the allocator's state is unchanged.
    fn allocate(&mut self, problem: &Problem<'_, M, N>, out: &mut Allocation<N>) -> Result<TickStatus, TickError>;

    /// Solve one tick in the control-allocation form (desired output, preferred command). The
    /// default refuses with [`TickError::UnsupportedForm`]: the paper's sequential scheme needs an
    /// ideal command.
    fn allocate_target(
        &mut self,
        problem: &TargetProblem<'_, M, N>,
        out: &mut Allocation<N>,
    ) -> Result<TickStatus, TickError> {
        let _ = (problem, out);
        Err(TickError::UnsupportedForm { allocator: self.name() })
    }

    /// Forget state carried between ticks (start of a new run).
    fn reset(&mut self) {}

    /// A short name for tables and logs.
    fn name(&self) -> &'static str;
}

/// The performance index of eq. (2) written in terms of the admissible command:
/// PI(u) = ½‖J(u − q)‖²_Q + ½‖u − c‖²_R with c = clamp(q) — computed without allocation for
/// fixed sizes.
pub fn performance_index<M: Dim, N: Dim>(
    jacobian: &OMatrix<f64, M, N>,
    weights: &Weights<M, N>,
    command: &OVector<f64, N>,
    clipped: &OVector<f64, N>,
    u: &OVector<f64, N>,
) -> f64
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    let mut output_term = 0.0;
    for (row, &qw) in weights.q().iter().enumerate() {
        let mut e = 0.0;
        for col in 0..u.len() {
            e += jacobian[(row, col)] * (u[col] - command[col]);
        }
        output_term += qw * e * e;
    }
    let mut actuator_term = 0.0;
    for (i, &rw) in weights.r().iter().enumerate() {
        let d = u[i] - clipped[i];
        actuator_term += rw * d * d;
    }
    0.5 * (output_term + actuator_term)
}

/// A boxed allocator is one: a list of `Box<dyn ControlAllocator<M, N>>` runs through the same
/// loop as a concrete one.
impl<M: Dim, N: Dim, A: ControlAllocator<M, N> + ?Sized> ControlAllocator<M, N> for Box<A>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    fn allocate(&mut self, problem: &Problem<'_, M, N>, out: &mut Allocation<N>) -> Result<TickStatus, TickError> {
        (**self).allocate(problem, out)
    }

    fn allocate_target(
        &mut self,
        problem: &TargetProblem<'_, M, N>,
        out: &mut Allocation<N>,
    ) -> Result<TickStatus, TickError> {
        (**self).allocate_target(problem, out)
    }

    fn reset(&mut self) {
        (**self).reset();
    }

    fn name(&self) -> &'static str {
        (**self).name()
    }
}

/// Write clamp(asked) into `out` with one saturation per clipped actuator.
fn clip_into<N: Dim>(asked: &OVector<f64, N>, b: &Bounds<N>, out: &mut Allocation<N>) -> TickStatus
where
    DefaultAllocator: Allocator<N>,
{
    b.clamp_into(asked, &mut out.clipped);
    out.info.saturations.clear();
    out.info.unmet.clear();
    for i in 0..asked.len() {
        let excess = b.excess(i, asked[i]);
        if excess != 0.0 {
            let side = if excess > 0.0 { Side::Upper } else { Side::Lower };
            out.info.saturations.push(Saturation::held(b, i, side, asked[i]));
        }
    }
    out.info.cost = f64::NAN;
    out.command.copy_from(&out.clipped);
    // clamp(asked) of a validated problem is finite and inside the box: `settle` cannot fail.
    let _ = out.settle(b, 0, true);
    out.info.status = if out.info.saturations.is_empty() {
        TickStatus::Unsaturated
    } else {
        TickStatus::Clipped
    };
    out.info.status
}

/// Plain clipping: u = clamp(q, lower, upper). The "saturated without compensation" case.
#[derive(Debug, Clone, Copy, Default)]
pub struct Clip;

impl<M: Dim, N: Dim> ControlAllocator<M, N> for Clip
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    fn allocate(&mut self, problem: &Problem<'_, M, N>, out: &mut Allocation<N>) -> Result<TickStatus, TickError> {
        check_finite(Quantity::Command, problem.command.as_slice())?;
        problem.bounds.validate()?;
        Ok(clip_into(problem.command, problem.bounds, out))
    }

    /// u = clamp(u_p): the preferred command clipped, the target ignored.
    fn allocate_target(
        &mut self,
        problem: &TargetProblem<'_, M, N>,
        out: &mut Allocation<N>,
    ) -> Result<TickStatus, TickError> {
        check_finite(Quantity::Preferred, problem.preferred.as_slice())?;
        check_finite(Quantity::Target, problem.target.as_slice())?;
        check_finite(Quantity::Effectiveness, problem.jacobian.as_slice())?;
        problem.bounds.validate()?;
        let status = clip_into(problem.preferred, problem.bounds, out);
        out.record_target_unmet(problem);
        Ok(status)
    }

    fn name(&self) -> &'static str {
        "clip"
    }
}
