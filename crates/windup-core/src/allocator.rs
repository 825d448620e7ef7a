//! The allocator (solver) role: ideal command + admissible box + J in, admissible command out.

use nalgebra::{allocator::Allocator, DefaultAllocator, Dim, OMatrix, OVector};

use crate::bounds::{Bounds, Conflict, Limit, Side};
use crate::error::{Quantity, TickError};
use crate::weights::Weights;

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
        let (m, n) = self.jacobian.shape();
        let checks = [
            (Quantity::Effectiveness, weights.outputs(), m),
            (Quantity::Command, weights.actuators(), self.command.len()),
            (Quantity::Effectiveness, weights.actuators(), n),
            (Quantity::LowerBound, weights.actuators(), self.bounds.len()),
        ];
        for (quantity, expected, found) in checks {
            if expected != found {
                return Err(TickError::DimensionMismatch {
                    quantity,
                    expected,
                    found,
                });
            }
        }
        // Fast path first (a branch-free fold the compiler vectorises); locate the culprit only
        // on failure. 0·v is 0 for finite v and NaN for NaN and ±inf.
        let finite = |s: &[f64]| s.iter().fold(0.0, |acc, v| acc + 0.0 * v) == 0.0;
        if !finite(self.jacobian.as_slice()) {
            if let Some((index, &value)) = self.jacobian.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(TickError::NonFinite {
                    quantity: Quantity::Effectiveness,
                    index,
                    value,
                });
            }
        }
        if !finite(self.command.as_slice()) {
            if let Some((index, &value)) = self.command.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(TickError::NonFinite {
                    quantity: Quantity::Command,
                    index,
                    value,
                });
            }
        }
        self.bounds.validate()
    }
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
    /// How far the command it was asked for lay outside the box when it was held (actuator
    /// units, signed: positive above the upper bound). This is the demand redistributed.
    pub overshoot: f64,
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
    /// Number of Windup Feedback columns computed (factorisations + solves).
    pub stages: usize,
    /// The performance index PI(u) = ½‖J(u − q)‖²_Q + ½‖u − clamp(q)‖²_R at the result (NaN for
    /// allocators without weights, such as [`Clip`]).
    pub cost: f64,
    /// Limit conflicts resolved in this tick's box (copied from [`Bounds::conflicts`]).
    pub conflicts: Vec<Conflict>,
}

impl TickInfo {
    /// Info with room for `n` saturations.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            saturations: Vec::with_capacity(n),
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
    /// Derive what follows from `command` and `clipped`: q* = u − clamp(q) into `supplemental`
    /// and PI(u) into `info.cost`.
    pub fn complete<M: Dim>(&mut self, problem: &Problem<'_, M, N>, weights: &Weights<M, N>)
    where
        DefaultAllocator: Allocator<M, N> + Allocator<M>,
    {
        self.supplemental.copy_from(&self.command);
        self.supplemental -= &self.clipped;
        self.info.cost = performance_index(problem.jacobian, weights, problem.command, &self.clipped, &self.command);
    }
}

/// An allocator: turns the ideal command and this tick's box into an admissible command.
///
/// Allocators may keep state between ticks (the previous saturation order, a warm-start active
/// set); [`ControlAllocator::reset`] forgets it. Implementations must never write a command outside
/// the box into `out.command` when they return `Ok`.
pub trait ControlAllocator<M: Dim, N: Dim>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N>,
{
    /// Solve one tick. On error `out` is unspecified and the allocator's state is unchanged.
    fn allocate(&mut self, problem: &Problem<'_, M, N>, out: &mut Allocation<N>) -> Result<TickStatus, TickError>;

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

/// Plain clipping: u = clamp(q, lower, upper). The "saturated without compensation" case.
#[derive(Debug, Clone, Copy, Default)]
pub struct Clip;

impl<M: Dim, N: Dim> ControlAllocator<M, N> for Clip
where
    DefaultAllocator: Allocator<M, N> + Allocator<N>,
{
    fn allocate(&mut self, problem: &Problem<'_, M, N>, out: &mut Allocation<N>) -> Result<TickStatus, TickError> {
        if let Some((index, &value)) = problem.command.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(TickError::NonFinite {
                quantity: Quantity::Command,
                index,
                value,
            });
        }
        problem.bounds.validate()?;
        let b = problem.bounds;
        b.clamp_into(problem.command, &mut out.clipped);
        out.command.copy_from(&out.clipped);
        out.supplemental.fill(0.0);
        out.info.saturations.clear();
        out.info.conflicts.clear();
        out.info.conflicts.extend_from_slice(&b.conflicts);
        for i in 0..problem.command.len() {
            let excess = b.excess(i, problem.command[i]);
            if excess != 0.0 {
                let (side, limit) = if excess > 0.0 {
                    (Side::Upper, b.upper_limit[i])
                } else {
                    (Side::Lower, b.lower_limit[i])
                };
                out.info.saturations.push(Saturation {
                    actuator: i,
                    side,
                    limit,
                    overshoot: excess,
                });
            }
        }
        out.info.stages = 0;
        out.info.cost = f64::NAN;
        out.info.status = if out.info.saturations.is_empty() {
            TickStatus::Unsaturated
        } else {
            TickStatus::Clipped
        };
        Ok(out.info.status)
    }

    fn name(&self) -> &'static str {
        "clip"
    }
}
