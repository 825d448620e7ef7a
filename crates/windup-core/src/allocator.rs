//! The allocator (solver) role: a [`Problem`] (J, the demand, the box) in, an admissible command
//! and its report ([`Allocation`]) out.
//!
//! Every allocator implements one hook, [`ControlAllocator::solve_raw`], which writes its answer
//! into a [`Draft`]; the one driver, [`Allocate::allocate`] (implemented for every allocator and
//! overridable by none), validates the problem, runs the hook and settles the tick: the box
//! check and final clamp, q*, the cost of the *stated* problem, the unmet demand J·u − v, the
//! box's conflicts and the status. Only a tick that settles becomes the [`Allocation`]'s report
//! and the allocator's warm start; a failed one changes neither. No allocator fills the report
//! by hand.

use alloc::{boxed::Box, vec::Vec};
use nalgebra::{allocator::Allocator, DefaultAllocator, Dim, Dyn, OMatrix, OVector};

use crate::active_set::axpy;
use crate::bounds::{Bounds, Conflict, Limit, Side};
use crate::checked::{column, copy_prefix, out_of_range, try_extend, try_resize};
use crate::error::{Quantity, SetupError, TickError};
use crate::fallible::{try_dvector, try_with_capacity};
use crate::real::Real;
use crate::weights::Weights;

/// Every nalgebra storage an allocator over m outputs and n actuators needs, in one bound:
/// write `DefaultAllocator: Allocates<M, N>` in generic code instead of four `Allocator` bounds.
///
/// ```
/// use windup_core::{Allocate, Allocates, Allocation, ControlAllocator, Problem, TickError};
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

/// What a tick asks for.
#[derive(Debug)]
pub enum Demand<'a, M: Dim, N: Dim, T: Real = f64>
where
    DefaultAllocator: Allocator<N> + Allocator<M>,
{
    /// The paper's form: the ideal command q (actuator units), the command the plant would get
    /// without limits. The criterion is PI(u) = ½‖J(u − q)‖²_Q + ½‖u − clamp(q)‖²_R (eq. 2),
    /// i.e. the control-allocation form with v = J·q and u_p = clamp(q).
    Command(&'a OVector<T, N>),
    /// The control-allocation form that flight-control users write: minimise
    /// ½‖J·u − v‖²_Q + ½‖u − u_p‖²_R over the box.
    Target {
        /// Desired output v (m, output units), e.g. a wrench in N and N·m.
        output: &'a OVector<T, M>,
        /// Preferred command u_p (n, actuator units): where the actuators should sit when the
        /// output leaves them free (trim, the previous command, or the ideal command).
        preferred: &'a OVector<T, N>,
    },
}

impl<M: Dim, N: Dim, T: Real> Clone for Demand<'_, M, N, T>
where
    DefaultAllocator: Allocator<N> + Allocator<M>,
{
    fn clone(&self) -> Self {
        *self
    }
}

impl<M: Dim, N: Dim, T: Real> Copy for Demand<'_, M, N, T> where DefaultAllocator: Allocator<N> + Allocator<M> {}

/// The data of one tick: J, what is asked, and this tick's admissible box.
///
/// Build it with [`Problem::ideal`] (the paper's ideal command) or [`Problem::target`] (a
/// desired output and a preferred command).
#[derive(Debug)]
pub struct Problem<'a, M: Dim, N: Dim, T: Real = f64>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    /// Effectiveness matrix J (m × n): output change per unit actuator change.
    pub jacobian: &'a OMatrix<T, M, N>,
    /// The ideal command, or the desired output with a preferred command.
    pub demand: Demand<'a, M, N, T>,
    /// This tick's admissible box (actuator units).
    pub bounds: &'a Bounds<N, T>,
}

impl<M: Dim, N: Dim, T: Real> Clone for Problem<'_, M, N, T>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    fn clone(&self) -> Self {
        *self
    }
}

impl<M: Dim, N: Dim, T: Real> Copy for Problem<'_, M, N, T> where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>
{
}

impl<'a, M: Dim, N: Dim, T: Real> Problem<'a, M, N, T>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    /// The paper's form: ideal command `command` (actuator units).
    pub fn ideal(jacobian: &'a OMatrix<T, M, N>, command: &'a OVector<T, N>, bounds: &'a Bounds<N, T>) -> Self {
        Self {
            jacobian,
            demand: Demand::Command(command),
            bounds,
        }
    }

    /// The control-allocation form: desired output `output` (output units) and preferred command
    /// `preferred` (actuator units).
    pub fn target(
        jacobian: &'a OMatrix<T, M, N>,
        output: &'a OVector<T, M>,
        preferred: &'a OVector<T, N>,
        bounds: &'a Bounds<N, T>,
    ) -> Self {
        Self {
            jacobian,
            demand: Demand::Target { output, preferred },
            bounds,
        }
    }

    /// The command the tick asks of the actuators (actuator units): q in the paper's form, u_p
    /// in the control-allocation form. Clipping it gives [`Allocation::clipped`], and each
    /// saturation's [`Saturation::overshoot`] is measured from it.
    pub fn asked(&self) -> &'a OVector<T, N> {
        match self.demand {
            Demand::Command(q) => q,
            Demand::Target { preferred, .. } => preferred,
        }
    }

    /// The ideal command q, in the paper's form only.
    pub fn command(&self) -> Option<&'a OVector<T, N>> {
        match self.demand {
            Demand::Command(q) => Some(q),
            Demand::Target { .. } => None,
        }
    }

    /// The same problem with another J (same demand and box).
    pub fn with_jacobian<'b>(&self, jacobian: &'b OMatrix<T, M, N>) -> Problem<'b, M, N, T>
    where
        'a: 'b,
    {
        Problem {
            jacobian,
            demand: self.demand,
            bounds: self.bounds,
        }
    }

    /// Check that the problem is finite, its box non-empty and its sizes consistent (J m × n,
    /// demand, box) and, with `dims` = (m, n) given, those sizes. Returns (m, n).
    pub fn validate(&self, dims: Option<(usize, usize)>) -> Result<(usize, usize), TickError> {
        let (m, n) = self.jacobian.shape();
        if let Some((dm, dn)) = dims {
            check_len(Quantity::Effectiveness, dm, m)?;
            check_len(Quantity::Effectiveness, dn, n)?;
        }
        check_len(Quantity::Bounds, n, self.bounds.len())?;
        match self.demand {
            Demand::Command(q) => {
                check_len(Quantity::Command, n, q.len())?;
                check_finite(Quantity::Command, q.as_slice())?;
            }
            Demand::Target { output, preferred } => {
                check_len(Quantity::Target, m, output.len())?;
                check_len(Quantity::Preferred, n, preferred.len())?;
                check_finite(Quantity::Target, output.as_slice())?;
                check_finite(Quantity::Preferred, preferred.as_slice())?;
            }
        }
        check_finite(Quantity::Effectiveness, self.jacobian.as_slice())?;
        self.bounds.validate()?;
        Ok((m, n))
    }
}

pub(crate) fn check_len(quantity: Quantity, expected: usize, found: usize) -> Result<(), TickError> {
    if expected != found {
        return Err(TickError::DimensionMismatch {
            quantity,
            expected,
            found,
        });
    }
    Ok(())
}

/// The fast path is [`Real::all_finite`]; the culprit is located only on failure.
fn check_finite<T: Real>(quantity: Quantity, values: &[T]) -> Result<(), TickError> {
    if T::all_finite(values) {
        return Ok(());
    }
    match values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        Some((index, &value)) => Err(TickError::NonFinite {
            quantity,
            index,
            value: value.widen(),
        }),
        None => Ok(()),
    }
}

/// One actuator held at a bound during a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Saturation<T: Real = f64> {
    /// 0-based actuator index.
    pub actuator: usize,
    /// Which side of its box it is held at.
    pub side: Side,
    /// Which limit set that side (filled by [`Allocate::allocate`]).
    pub limit: Limit,
    /// How far the command the tick asked for ([`Problem::asked`]: q, or u_p in the
    /// control-allocation form) lies beyond the held bound (actuator units, signed: positive
    /// above the upper bound). Set by [`Allocate::allocate`], the same quantity for every
    /// allocator; zero or of the other sign when the answer holds an actuator whose own request
    /// lay inside its box.
    pub overshoot: T,
    /// How far the allocator's own working command lay beyond the bound when it held the
    /// actuator (actuator units, signed like `overshoot`): for the sequential scheme the paper's
    /// Δq, the demand it redistributes over the actuators still free; for the PX4-style
    /// desaturation the desaturated command's excess. `None` for allocators that solve for the
    /// whole held set at once (the active set, the QPs) and for plain clipping.
    pub redistributed: Option<T>,
    /// The price of the bound: the Lagrange multiplier λ ≥ 0 of the held side at the answer,
    /// i.e. how fast the cost would fall per actuator unit the bound were relaxed (cost units per
    /// actuator unit). `None` for allocators that do not compute it.
    pub multiplier: Option<T>,
}

impl<T: Real> Saturation<T> {
    /// Actuator `i` held at its `side` bound; `limit` and `overshoot` are filled when the tick
    /// settles ([`Allocate::allocate`]), `redistributed` and `multiplier` start as `None`.
    pub fn new(i: usize, side: Side) -> Self {
        Self {
            actuator: i,
            side,
            limit: Limit::None,
            overshoot: T::ZERO,
            redistributed: None,
            multiplier: None,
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
    /// Every status, in the order of their codes (Python's `windup.STATUS`).
    pub const ALL: [TickStatus; 5] = [
        TickStatus::Unsaturated,
        TickStatus::Compensated,
        TickStatus::Exhausted,
        TickStatus::Clipped,
        TickStatus::IterationLimit,
    ];

    /// The status of a tick that held `held` of `n` actuators at a bound.
    pub fn from_held(held: usize, n: usize) -> Self {
        match held {
            0 => TickStatus::Unsaturated,
            k if k >= n => TickStatus::Exhausted,
            _ => TickStatus::Compensated,
        }
    }

    /// Short lower-case name used in JSON, CSV and Python (`unsaturated`, `compensated`, ...).
    pub fn name(self) -> &'static str {
        match self {
            TickStatus::Unsaturated => "unsaturated",
            TickStatus::Compensated => "compensated",
            TickStatus::Exhausted => "exhausted",
            TickStatus::Clipped => "clipped",
            TickStatus::IterationLimit => "iteration-limit",
        }
    }
}

/// What a [`ControlAllocator::solve_raw`] hook reports beside the command it wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Solved {
    iterations: usize,
    converged: bool,
    compensates: bool,
    measured: bool,
}

impl Solved {
    /// A converged, compensating solve after `iterations` linear solves (Windup Feedback
    /// columns, active-set iterations; 0 when nothing saturated).
    pub fn exact(iterations: usize) -> Self {
        Self {
            iterations,
            converged: true,
            compensates: true,
            measured: false,
        }
    }

    /// A solve stopped at its iteration cap after `iterations`
    /// ([`TickStatus::IterationLimit`]).
    pub fn capped(iterations: usize) -> Self {
        Self {
            converged: false,
            ..Self::exact(iterations)
        }
    }

    /// Clipping without redistribution ([`TickStatus::Clipped`] when something saturated).
    pub fn clipped() -> Self {
        Self {
            compensates: false,
            ..Self::exact(0)
        }
    }

    /// The same, with the unmet output measured by the hook (through a plant's forward map,
    /// as the non-linear refinement does) into [`Draft::measured_unmet`]: settling reports and
    /// prices that instead of J·u − v.
    pub fn measured(self) -> Self {
        Self { measured: true, ..self }
    }

    /// Linear solves the hook reported.
    pub fn iterations(&self) -> usize {
        self.iterations
    }
}

/// What happened during a tick: which actuators saturated, in what order, and how much work it took.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TickInfo<T: Real = f64> {
    /// Outcome (also the value [`Allocate::allocate`] returns).
    pub status: TickStatus,
    /// Actuators held at a bound, in order of redistribution. Capacity is reserved once, so
    /// filling it never allocates.
    pub saturations: Vec<Saturation<T>>,
    /// Number of linear solves: Windup Feedback columns for the sequential scheme, subproblem
    /// solves (iterations) for [`crate::ActiveSetWls`]; 0 when nothing saturated.
    pub iterations: usize,
    /// The cost of the stated problem at the result, ½‖J·u − v‖²_Q + ½‖u − u_p‖²_R — in the
    /// paper's form PI(u) = ½‖J(u − q)‖²_Q + ½‖u − clamp(q)‖²_R (eq. 2). `None` for allocators
    /// without weights ([`Clip`], the PX4-style baseline). Through [`crate::Refined`], the output
    /// term is the true output error measured by the plant's forward map.
    pub cost: Option<T>,
    /// Limit conflicts resolved in this tick's box (copied from [`Bounds::conflicts`]).
    pub conflicts: Vec<Conflict<T>>,
    /// Unmet output demand J·u − v, one entry per output (output units): J(u − q) in the paper's
    /// form; what an outer loop's anti-windup needs. Through [`crate::Refined`] it is the true
    /// output error forward(u) ⊖ forward(q) through the plant's forward map. Every allocator
    /// fills it.
    pub unmet: Vec<T>,
    /// The largest distance the final clamp into the box moved any actuator (actuator units):
    /// round-off only, never more than the allocator's boundary tolerance.
    pub final_clamp: T,
    /// What the non-linear refinement did this tick; `None` unless the tick ran through
    /// [`crate::Refined`].
    pub refinement: Option<crate::RefinementInfo>,
}

impl<T: Real> TickInfo<T> {
    /// Info with room for `n` saturations.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            saturations: Vec::with_capacity(n),
            conflicts: Vec::with_capacity(n),
            unmet: Vec::with_capacity(n),
            ..Self::default()
        }
    }

    /// Info with room for `n` saturations and conflicts and `m` outputs' unmet demand, through
    /// [`crate::fallible`]: a full allocator is [`SetupError::OutOfMemory`], not an abort.
    pub fn try_with_capacity(n: usize, m: usize) -> Result<Self, SetupError> {
        Ok(Self {
            saturations: try_with_capacity(n)?,
            conflicts: try_with_capacity(n)?,
            unmet: try_with_capacity(m)?,
            ..Self::default()
        })
    }

    /// Whether actuator `i` was held at a bound.
    pub fn is_saturated(&self, i: usize) -> bool {
        self.saturations.iter().any(|s| s.actuator == i)
    }
}

/// The tick a hook writes ([`ControlAllocator::solve_raw`]) and settling completes: it becomes
/// the [`Allocation`]'s report only once the whole tick succeeded.
#[derive(Debug, Clone, PartialEq)]
pub struct Draft<N: Dim, T: Real = f64>
where
    DefaultAllocator: Allocator<N>,
{
    /// The hook's answer u (actuator units), inside the box up to round-off: settling refuses
    /// a non-finite one or one farther out than the allocator's boundary tolerance, and clamps
    /// the rest.
    pub command: OVector<T, N>,
    /// The actuators the answer holds at a bound, in order of entry, with their multipliers
    /// and redistributed demand where the allocator knows them (limit and overshoot are filled
    /// by settling). Its capacity is n: pushing never allocates.
    pub saturations: Vec<Saturation<T>>,
    clipped: OVector<T, N>,
    supplemental: OVector<T, N>,
    info: TickInfo<T>,
}

impl<N: Dim, T: Real> Draft<N, T>
where
    DefaultAllocator: Allocator<N>,
{
    fn new(n: N) -> Self {
        Self {
            command: OVector::zeros_generic(n, nalgebra::U1),
            saturations: Vec::with_capacity(n.value()),
            clipped: OVector::zeros_generic(n, nalgebra::U1),
            supplemental: OVector::zeros_generic(n, nalgebra::U1),
            info: TickInfo::with_capacity(n.value()),
        }
    }
}

impl<T: Real> Draft<Dyn, T> {
    fn try_new(n: usize, m: usize) -> Result<Self, SetupError> {
        Ok(Self {
            command: try_dvector(n, T::ZERO)?,
            saturations: try_with_capacity(n)?,
            clipped: try_dvector(n, T::ZERO)?,
            supplemental: try_dvector(n, T::ZERO)?,
            info: TickInfo::try_with_capacity(n, m)?,
        })
    }
}

impl<N: Dim, T: Real> Draft<N, T>
where
    DefaultAllocator: Allocator<N>,
{
    /// clamp(asked) into the box: the asked command ([`Problem::asked`]) clipped (actuator
    /// units).
    pub fn clipped(&self) -> &OVector<T, N> {
        &self.clipped
    }

    /// Answer plain clipping: `command` = clamp(asked).
    pub fn command_clipped(&mut self) {
        // (Slices, not nalgebra's `copy_from`, whose shape check links a panic.)
        copy_prefix(self.command.as_mut_slice(), self.clipped.as_slice());
    }

    /// Where a hook that returns [`Solved::measured`] writes the unmet output it measured (one
    /// entry per output, output units); cleared at the start of every tick.
    pub fn measured_unmet(&mut self) -> &mut Vec<T> {
        &mut self.info.unmet
    }

    /// Record what the non-linear refinement did (the refinement's own hook).
    pub(crate) fn set_refinement(&mut self, info: crate::RefinementInfo) {
        self.info.refinement = Some(info);
    }

    /// Start a tick: check the size against the problem's n, write clamp(asked) into
    /// `clipped`, clear the saturations and the unmet demand.
    fn begin<M: Dim>(&mut self, problem: &Problem<'_, M, N, T>) -> Result<(), TickError>
    where
        DefaultAllocator: Allocator<M, N> + Allocator<M>,
    {
        check_len(Quantity::Command, problem.bounds.len(), self.command.len())?;
        problem.bounds.clamp_into(problem.asked(), &mut self.clipped);
        self.saturations.clear();
        self.info.unmet.clear();
        self.info.refinement = None;
        Ok(())
    }

    /// The one tail of every tick, once the hook has written its answer into `command` and its
    /// holds into `saturations`: refuse a non-finite answer or one farther than `tolerance`
    /// (actuator units) outside the box ([`TickError::OutsideBox`]), clamp `command` into the
    /// box (the largest move, round-off only, goes to `final_clamp`), q* = u − clamp(asked),
    /// each saturation's overshoot from the asked command, the box's conflicts, the iteration
    /// count, the unmet demand J·u − v (or the measured one), the cost of the stated problem
    /// (with `weights`) and the status.
    fn settle<M: Dim>(
        &mut self,
        problem: &Problem<'_, M, N, T>,
        weights: Option<&Weights<M, N, T>>,
        solved: Solved,
        (tolerance, name): (T, &'static str),
    ) -> Result<(), TickError>
    where
        DefaultAllocator: Allocator<M, N> + Allocator<M>,
    {
        let bounds = problem.bounds;
        let (actuator, distance) = bounds.clamp_in_place_worst(self.command.as_mut_slice());
        if distance.is_nan_value() || distance > tolerance {
            // A NaN or infinite command moves by NaN or infinity.
            if !distance.is_finite() {
                return Err(TickError::Overflow);
            }
            return Err(TickError::OutsideBox {
                actuator,
                distance: distance.widen(),
                tolerance: tolerance.widen(),
            });
        }
        self.info.final_clamp = distance;
        // On slices: nalgebra's `Dyn` operators cost several times more per entry.
        let (u, clipped) = (self.command.as_slice(), self.clipped.as_slice());
        for ((s, &u), &c) in self.supplemental.as_mut_slice().iter_mut().zip(u).zip(clipped) {
            *s = u - c;
        }
        let asked = problem.asked().as_slice();
        for s in &mut self.saturations {
            let (Some(&asked), Some((bound, limit))) = (asked.get(s.actuator), bounds.get_side(s.actuator, s.side))
            else {
                // A hook that reports a held actuator past n.
                return Err(TickError::Internal { allocator: name });
            };
            (s.overshoot, s.limit) = (asked - bound, limit);
        }
        self.info.conflicts.clear();
        try_extend(&mut self.info.conflicts, bounds.conflicts.iter().cloned())?;
        self.info.iterations = solved.iterations;
        let m = problem.jacobian.nrows();
        // u = q in the paper's form: nothing is unmet and PI is exactly 0.
        let exact = match problem.demand {
            Demand::Command(q) => *q == self.command,
            Demand::Target { .. } => false,
        };
        if exact {
            self.info.unmet.clear();
            try_resize(&mut self.info.unmet, m, T::ZERO)?;
        } else if !solved.measured || self.info.unmet.len() != m {
            self.record_unmet(problem)?;
        }
        self.info.cost = match weights {
            None => None,
            Some(_) if exact => Some(T::ZERO),
            Some(w) => {
                let output: T = self
                    .info
                    .unmet
                    .iter()
                    .zip(w.q().as_slice())
                    .map(|(&e, &q)| q * e * e)
                    .sum();
                let anchor = match problem.demand {
                    Demand::Command(_) => &self.clipped,
                    Demand::Target { preferred, .. } => preferred,
                };
                let actuator: T = self
                    .command
                    .as_slice()
                    .iter()
                    .zip(anchor.as_slice())
                    .zip(w.r().as_slice())
                    .map(|((&u, &a), &r)| r * (u - a) * (u - a))
                    .sum();
                let cost = T::HALF * (output + actuator);
                if !cost.is_finite() {
                    return Err(TickError::Overflow);
                }
                Some(cost)
            }
        };
        if !self.info.unmet.iter().all(|e| e.is_finite()) {
            return Err(TickError::Overflow);
        }
        self.info.status = if !solved.converged {
            TickStatus::IterationLimit
        } else if !solved.compensates && !self.saturations.is_empty() {
            TickStatus::Clipped
        } else {
            TickStatus::from_held(self.saturations.len(), self.command.len())
        };
        Ok(())
    }

    /// J·u − v of the stated problem into `info.unmet`: J(u − q) in the paper's form.
    fn record_unmet<M: Dim>(&mut self, problem: &Problem<'_, M, N, T>) -> Result<(), TickError>
    where
        DefaultAllocator: Allocator<M, N> + Allocator<M>,
    {
        let j = problem.jacobian;
        let (m, n) = j.shape();
        self.info.unmet.clear();
        match problem.demand {
            Demand::Command(_) => try_resize(&mut self.info.unmet, m, T::ZERO)?,
            Demand::Target { output, .. } => try_extend(&mut self.info.unmet, output.as_slice().iter().map(|&v| -v))?,
        }
        let q = problem.command().map(|q| q.as_slice());
        // Column slices of the column-major J, so the inner loop vectorises.
        let (js, e) = (j.as_slice(), self.info.unmet.as_mut_slice());
        for (c, &u) in self.command.as_slice().iter().enumerate().take(n) {
            let d = match q {
                Some(q) => u - q.get(c).copied().unwrap_or_else(|| out_of_range(u)),
                None => u,
            };
            if d != T::ZERO {
                axpy(e, column(js, c, m).unwrap_or_else(|| out_of_range(&js[..0])), d);
            }
        }
        Ok(())
    }
}

/// The output of an allocator for one tick, written in place (no allocation once built and
/// used for one tick: `unmet` takes its length m on the first). It holds the last tick that
/// succeeded: a tick that fails leaves every field as it was.
#[derive(Debug, Clone, PartialEq)]
pub struct Allocation<N: Dim, T: Real = f64>
where
    DefaultAllocator: Allocator<N>,
{
    /// Admissible command u (actuator units), inside the tick's box.
    pub command: OVector<T, N>,
    /// Supplemental command q* = u − clamp(q) (actuator units): what compensation added on top of
    /// plain clipping (u − clamp(u_p) in the control-allocation form).
    pub supplemental: OVector<T, N>,
    /// Plain clipping clamp(q, lower, upper) of the asked command (actuator units).
    pub clipped: OVector<T, N>,
    /// Which actuators saturated, in what order, how many stages.
    pub info: TickInfo<T>,
    /// The tick in progress.
    draft: Draft<N, T>,
}

impl<N: Dim, T: Real> Allocation<N, T>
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
            draft: Draft::new(n),
        }
    }

    /// Room for the unmet demand of `m` outputs in the report and in the tick in progress, so
    /// that not even the first ticks allocate when m > n.
    pub fn reserve_outputs(&mut self, m: usize) {
        self.info.unmet.reserve(m);
        self.draft.info.unmet.reserve(m);
    }

    /// The settled draft becomes the report (swaps, no copy of the vectors' storage).
    fn publish(&mut self) {
        let d = &mut self.draft;
        core::mem::swap(&mut self.command, &mut d.command);
        core::mem::swap(&mut self.supplemental, &mut d.supplemental);
        core::mem::swap(&mut self.clipped, &mut d.clipped);
        core::mem::swap(&mut self.info, &mut d.info);
        core::mem::swap(&mut self.info.saturations, &mut d.saturations);
    }
}

impl<T: Real> Allocation<Dyn, T> {
    /// Storage for `n` actuators and `m` outputs ([`Allocation::new`] with
    /// [`Allocation::reserve_outputs`]) through [`crate::fallible`]: a full allocator is
    /// [`SetupError::OutOfMemory`], not an abort.
    pub fn try_new(n: usize, m: usize) -> Result<Self, SetupError> {
        Ok(Self {
            command: try_dvector(n, T::ZERO)?,
            supplemental: try_dvector(n, T::ZERO)?,
            clipped: try_dvector(n, T::ZERO)?,
            info: TickInfo::try_with_capacity(n, m)?,
            draft: Draft::try_new(n, m)?,
        })
    }
}

/// An allocator: turns the demand and this tick's box into an admissible command.
///
/// Implement [`ControlAllocator::solve_raw`] (and [`ControlAllocator::weights`] if the allocator
/// minimises the weighted criterion); call [`Allocate::allocate`], the one driver every
/// allocator runs through: it validates the problem, runs the hook, settles the tick and only
/// then publishes it. Allocators may keep state between ticks (the previous saturation order, a
/// warm-start active set): the hook stages it, [`ControlAllocator::commit`] makes it current
/// once the tick has succeeded, and [`ControlAllocator::abort`] drops it when it has not, so a
/// failed tick changes nothing. [`ControlAllocator::reset`] forgets it.
pub trait ControlAllocator<M: Dim, N: Dim, T: Real = f64>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    /// The raw solve. Called by [`Allocate::allocate`] with a validated problem (sizes those of
    /// [`ControlAllocator::weights`] when given, entries finite, box non-empty) and `draft`
    /// begun (its [`Draft::clipped`] = clamp(asked), no saturations). Write the answer into
    /// `draft.command` (inside the box up to round-off: settling refuses more and clamps the
    /// rest) and the held actuators into `draft.saturations` (with their multipliers and
    /// redistributed demand where known). State for the next tick is staged here and made
    /// current by [`ControlAllocator::commit`].
    fn solve_raw(&mut self, problem: &Problem<'_, M, N, T>, draft: &mut Draft<N, T>) -> Result<Solved, TickError>;

    /// The weights Q and R of the criterion the allocator minimises: they fix the sizes a
    /// problem must have and price the settled command ([`TickInfo::cost`]). `None` for
    /// allocators without a criterion.
    fn weights(&self) -> Option<&Weights<M, N, T>> {
        None
    }

    /// How far outside the box (actuator units) the hook's answer may lie: round-off the final
    /// clamp removes. Farther is an allocator bug, refused with [`TickError::OutsideBox`]. The
    /// default, 0, suits allocators that clamp their own answer.
    fn boundary_tolerance(&self) -> T {
        T::ZERO
    }

    /// The tick the last [`ControlAllocator::solve_raw`] staged has succeeded: make its state
    /// the one the next tick starts from.
    fn commit(&mut self) {}

    /// The tick the last [`ControlAllocator::solve_raw`] staged has failed: drop its state, so
    /// the next tick starts from the last good one.
    fn abort(&mut self) {}

    /// Forget state carried between ticks (start of a new run).
    fn reset(&mut self) {}

    /// A short name for tables and logs.
    fn name(&self) -> &'static str;
}

/// The driver of every allocator: validate → [`ControlAllocator::solve_raw`] → settle → publish
/// and commit. Implemented for every [`ControlAllocator`] and for nothing else, so no allocator
/// can skip or change a step.
pub trait Allocate<M: Dim, N: Dim, T: Real = f64>: ControlAllocator<M, N, T>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    /// Solve one tick into `out`. On error `out` and the allocator's state are those of the
    /// last tick that succeeded.
    fn allocate(&mut self, problem: &Problem<'_, M, N, T>, out: &mut Allocation<N, T>)
        -> Result<TickStatus, TickError>;
}

impl<M: Dim, N: Dim, T: Real, A: ControlAllocator<M, N, T> + ?Sized> Allocate<M, N, T> for A
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    fn allocate(
        &mut self,
        problem: &Problem<'_, M, N, T>,
        out: &mut Allocation<N, T>,
    ) -> Result<TickStatus, TickError> {
        match staged(self, problem, out) {
            Ok(status) => {
                self.commit();
                Ok(status)
            }
            Err(e) => {
                self.abort();
                Err(e)
            }
        }
    }
}

/// [`Allocate::allocate`] without the commit or abort: for an allocator that runs another inside
/// its own hook ([`crate::Refined`]) and commits or aborts it with its own tick.
pub(crate) fn staged<M: Dim, N: Dim, T: Real, A: ControlAllocator<M, N, T> + ?Sized>(
    solver: &mut A,
    problem: &Problem<'_, M, N, T>,
    out: &mut Allocation<N, T>,
) -> Result<TickStatus, TickError>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    problem.validate(solver.weights().map(|w| (w.outputs(), w.actuators())))?;
    out.draft.begin(problem)?;
    let solved = solver.solve_raw(problem, &mut out.draft)?;
    out.draft.settle(
        problem,
        solver.weights(),
        solved,
        (solver.boundary_tolerance(), solver.name()),
    )?;
    out.publish();
    Ok(out.info.status)
}

/// The performance index of eq. (2) written in terms of the admissible command:
/// PI(u) = ½‖J(u − q)‖²_Q + ½‖u − c‖²_R with c = clamp(q) — computed without allocation for
/// fixed sizes.
pub fn performance_index<M: Dim, N: Dim, T: Real>(
    jacobian: &OMatrix<T, M, N>,
    weights: &Weights<M, N, T>,
    command: &OVector<T, N>,
    clipped: &OVector<T, N>,
    u: &OVector<T, N>,
) -> T
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    let mut output_term = T::ZERO;
    for (row, &qw) in weights.q().iter().enumerate() {
        let mut e = T::ZERO;
        for col in 0..u.len() {
            e += jacobian[(row, col)] * (u[col] - command[col]);
        }
        output_term += qw * e * e;
    }
    let mut actuator_term = T::ZERO;
    for (i, &rw) in weights.r().iter().enumerate() {
        let d = u[i] - clipped[i];
        actuator_term += rw * d * d;
    }
    T::HALF * (output_term + actuator_term)
}

/// A boxed allocator is one: a list of `Box<dyn ControlAllocator<M, N>>` runs through the same
/// loop as a concrete one.
impl<M: Dim, N: Dim, T: Real, A: ControlAllocator<M, N, T> + ?Sized> ControlAllocator<M, N, T> for Box<A>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    fn solve_raw(&mut self, problem: &Problem<'_, M, N, T>, draft: &mut Draft<N, T>) -> Result<Solved, TickError> {
        (**self).solve_raw(problem, draft)
    }

    fn weights(&self) -> Option<&Weights<M, N, T>> {
        (**self).weights()
    }

    fn boundary_tolerance(&self) -> T {
        (**self).boundary_tolerance()
    }

    fn commit(&mut self) {
        (**self).commit();
    }

    fn abort(&mut self) {
        (**self).abort();
    }

    fn reset(&mut self) {
        (**self).reset();
    }

    fn name(&self) -> &'static str {
        (**self).name()
    }
}

/// Plain clipping: u = clamp(q, lower, upper) (clamp(u_p) in the control-allocation form, the
/// target ignored). The "saturated without compensation" case.
#[derive(Debug, Clone, Copy, Default)]
pub struct Clip;

impl<M: Dim, N: Dim, T: Real> ControlAllocator<M, N, T> for Clip
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    fn solve_raw(&mut self, problem: &Problem<'_, M, N, T>, draft: &mut Draft<N, T>) -> Result<Solved, TickError> {
        let (b, asked) = (problem.bounds, problem.asked());
        for i in 0..asked.len() {
            let excess = b.excess(i, asked[i]);
            if excess != T::ZERO {
                let side = if excess > T::ZERO { Side::Upper } else { Side::Lower };
                draft.saturations.push(Saturation::new(i, side));
            }
        }
        draft.command_clipped();
        Ok(Solved::clipped())
    }

    fn name(&self) -> &'static str {
        "clip"
    }
}
