//! Closed-loop simulation of a trajectory of ideal commands through limiter + allocator.

use nalgebra::{allocator::Allocator, DefaultAllocator, OMatrix, OVector};
use windup_core::{
    Allocate, Allocation, Bounds, ControlAllocator, Limiter, Plant, Problem, Saturation, TickContext, TickError,
    TickStatus,
};

/// Where the effectiveness matrix J is evaluated each tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Linearization {
    /// At the previous tick's achieved command (the state a real controller knows).
    #[cfg_attr(feature = "clap", value(help = "at the previous tick's achieved command"))]
    Previous,
    /// At this tick's plainly clipped command clamp(q): the admissible point nearest the ideal.
    /// `Linearization::default()`: the linearisation is then taken where the answer will be, which matters
    /// when the unmet demand is large (see `examples/custom_plant.rs`: 0.08 m tip error here
    /// against 1.09 m at the ideal command).
    #[default]
    #[cfg_attr(
        feature = "clap",
        value(help = "at this tick's clipped command clamp(q), where the answer will be")
    )]
    Clipped,
    /// At the ideal command q, as in the paper's Figure 2 where J is computed from the joint
    /// commands. The paper reproduction uses it: on the position-limit example it is the choice
    /// under which joint 4 rides its rate limit for several ticks, as the paper reports (see
    /// `docs/reproduction.md`).
    #[cfg_attr(
        feature = "clap",
        value(help = "at the ideal command q, as in the paper (the reproduction's default)")
    )]
    Ideal,
}

/// One tick of a run, in actuator units.
#[derive(Debug, Clone, PartialEq)]
pub struct TickRecord<N: nalgebra::Dim>
where
    DefaultAllocator: Allocator<N>,
{
    /// Ideal command q.
    pub ideal: OVector<f64, N>,
    /// The tick's box.
    pub bounds: Bounds<N>,
    /// Achieved (admissible) command u.
    pub command: OVector<f64, N>,
    /// Supplemental command q* = u − clamp(q).
    pub supplemental: OVector<f64, N>,
    /// Actuators held at a bound, in order of redistribution.
    pub saturations: Vec<Saturation>,
    /// Outcome.
    pub status: TickStatus,
    /// Number of linear solves ([`windup_core::TickInfo::iterations`]).
    pub iterations: usize,
    /// What the non-linear refinement did, for a refined run.
    pub refinement: Option<windup_core::RefinementInfo>,
}

/// Simulation settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimSettings {
    /// Tick period, seconds.
    pub dt: f64,
    /// Where J is evaluated.
    pub linearization: Linearization,
}

/// One tick of the closed loop, allocation-free once built: the limiters tighten this tick's box
/// from the previous command and velocity, conflicts are resolved by priority, J is evaluated
/// where [`SimSettings::linearization`] says, and the allocator answers. [`simulate`] is this
/// in a loop; a control loop of one's own can call it directly.
#[derive(Debug, Clone)]
pub struct Stepper<M: nalgebra::Dim, N: nalgebra::Dim>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    settings: SimSettings,
    j: OMatrix<f64, M, N>,
    bounds: Bounds<N>,
    /// The tick's answer.
    pub out: Allocation<N>,
    previous: OVector<f64, N>,
    velocity: OVector<f64, N>,
    clipped: OVector<f64, N>,
    tick: usize,
}

impl<M: nalgebra::Dim, N: nalgebra::Dim> Stepper<M, N>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    /// A loop for `plant`, starting at rest at `initial` (actuator units).
    pub fn new<P: Plant<Outputs = M, Actuators = N>>(
        plant: &P,
        initial: &OVector<f64, N>,
        settings: SimSettings,
    ) -> Self {
        let (m, n) = plant.dims();
        Self {
            settings,
            j: OMatrix::zeros_generic(m, n),
            bounds: Bounds::unbounded(n),
            out: Allocation::new(n),
            previous: initial.clone(),
            velocity: OVector::zeros_generic(n, nalgebra::U1),
            clipped: initial.clone(),
            tick: 0,
        }
    }

    /// Start again at rest at `initial`.
    pub fn restart(&mut self, initial: &OVector<f64, N>) {
        self.previous.copy_from(initial);
        self.velocity.fill(0.0);
        self.tick = 0;
    }

    /// This tick's box (after [`Stepper::step`]).
    pub fn bounds(&self) -> &Bounds<N> {
        &self.bounds
    }

    /// One tick toward the ideal command `q`: limiters → box → J → allocation. The answer is in
    /// [`Stepper::out`] and becomes the previous command of the next tick.
    pub fn step<P, L, A>(
        &mut self,
        plant: &P,
        limiter: &mut L,
        allocator: &mut A,
        q: &OVector<f64, N>,
    ) -> Result<TickStatus, TickError>
    where
        P: Plant<Outputs = M, Actuators = N>,
        L: Limiter<N>,
        A: ControlAllocator<M, N>,
    {
        let dt = self.settings.dt;
        self.bounds.reset();
        let ctx = TickContext {
            previous: &self.previous,
            previous_velocity: &self.velocity,
            time: self.tick as f64 * dt,
            dt,
        };
        limiter.tighten(&ctx, &mut self.bounds);
        // Conflicting limits (e.g. a frozen joint outside an obstacle bound) are resolved by
        // priority and recorded in the box, then reported in the tick's info.
        self.bounds.resolve_conflicts();
        self.bounds.validate()?;
        let at = match self.settings.linearization {
            Linearization::Previous => &self.previous,
            Linearization::Clipped => {
                self.bounds.clamp_into(q, &mut self.clipped);
                &self.clipped
            }
            Linearization::Ideal => q,
        };
        plant.effectiveness(at, &mut self.j);
        let status = allocator.allocate(&Problem::ideal(&self.j, q, &self.bounds), &mut self.out)?;
        self.velocity.copy_from(&self.out.command);
        self.velocity -= &self.previous;
        self.velocity /= dt;
        self.previous.copy_from(&self.out.command);
        self.tick += 1;
        Ok(status)
    }
}

/// Run `ideal` (one command per tick, starting at tick 0) through `limiter` and `allocator`.
///
/// The run starts at rest at `initial` (the achieved command before tick 0, usually `ideal[0]`).
pub fn simulate<P, L, A>(
    plant: &P,
    limiter: &mut L,
    allocator: &mut A,
    initial: &OVector<f64, P::Actuators>,
    ideal: &[OVector<f64, P::Actuators>],
    settings: SimSettings,
) -> Result<Vec<TickRecord<P::Actuators>>, TickError>
where
    P: Plant,
    L: Limiter<P::Actuators>,
    A: ControlAllocator<P::Outputs, P::Actuators>,
    DefaultAllocator: Allocator<P::Outputs, P::Actuators> + Allocator<P::Actuators> + Allocator<P::Outputs>,
{
    let mut stepper = Stepper::new(plant, initial, settings);
    limiter.reset();
    allocator.reset();
    let mut records = Vec::with_capacity(ideal.len());
    for q in ideal {
        let status = stepper.step(plant, limiter, allocator, q)?;
        let out = &stepper.out;
        records.push(TickRecord {
            ideal: q.clone(),
            bounds: stepper.bounds().clone(),
            command: out.command.clone(),
            supplemental: out.supplemental.clone(),
            saturations: out.info.saturations.clone(),
            status,
            iterations: out.info.iterations,
            refinement: out.info.refinement,
        });
    }
    Ok(records)
}

/// Which allocator runs the compensated case.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Compensation {
    /// The paper's sequential Windup Feedback.
    Windup(windup_core::WindupSettings),
    /// The exact box-constrained optimum of the same criterion.
    ActiveSet(windup_core::ActiveSetSettings),
    /// The exact lexicographic optimum of prioritised levels of outputs.
    Prioritized(windup_core::PrioritizedSettings, LevelMasks),
}

/// Priority levels as row masks (up to 8 levels of outputs 0..64), so that a [`Compensation`]
/// stays `Copy`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LevelMasks {
    masks: [u64; 8],
    scaled: [bool; 8],
    count: usize,
}

impl LevelMasks {
    /// The most levels.
    pub const MAX_LEVELS: usize = 8;
    /// The most outputs.
    pub const MAX_OUTPUTS: usize = 64;

    /// From levels (rows 0..64, at most 8 levels); `None` beyond those sizes.
    pub fn new(levels: &[windup_core::Level]) -> Option<Self> {
        if levels.len() > Self::MAX_LEVELS {
            return None;
        }
        let mut out = Self {
            count: levels.len(),
            ..Self::default()
        };
        for (k, level) in levels.iter().enumerate() {
            for &r in level.rows() {
                if r >= Self::MAX_OUTPUTS {
                    return None;
                }
                out.masks[k] |= 1 << r;
            }
            out.scaled[k] = level.is_scaled();
        }
        Some(out)
    }

    /// The levels, rows in increasing order.
    pub fn levels(&self) -> Vec<windup_core::Level> {
        (0..self.count)
            .map(|k| {
                let rows: Vec<usize> = (0..Self::MAX_OUTPUTS)
                    .filter(|&r| self.masks[k] >> r & 1 == 1)
                    .collect();
                windup_core::Level::new(rows).with_scale(self.scaled[k])
            })
            .collect()
    }

    /// The prioritised allocator for `weights` (refused levels as a tick error, so that a
    /// run reports it).
    pub fn allocator<M: nalgebra::Dim, N: nalgebra::Dim>(
        &self,
        weights: windup_core::Weights<M, N>,
        settings: windup_core::PrioritizedSettings,
    ) -> Result<windup_core::Prioritized<M, N>, TickError>
    where
        DefaultAllocator: Allocator<M> + Allocator<N>,
    {
        windup_core::Prioritized::new(weights, &self.levels(), settings).map_err(|e| TickError::SolverFailed {
            allocator: "prioritized",
            reason: e.to_string(),
        })
    }
}

impl Default for Compensation {
    /// The paper's scheme, which the reproduction and the shipped scenarios measure.
    fn default() -> Self {
        Compensation::Windup(windup_core::WindupSettings::default())
    }
}

impl Compensation {
    /// The allocator's name (`windup`, `active-set` or `prioritized`).
    pub fn name(&self) -> &'static str {
        match self {
            Compensation::Windup(_) => "windup",
            Compensation::ActiveSet(_) => "active-set",
            Compensation::Prioritized(..) => "prioritized",
        }
    }

    /// The allocator as a figure's legend and a summary say it.
    pub fn title(&self) -> &'static str {
        match self {
            Compensation::Windup(_) => "Windup Feedback",
            Compensation::ActiveSet(_) => "exact allocator",
            Compensation::Prioritized(..) => "prioritised allocator",
        }
    }
}

/// The three cases of a run, tick by tick.
#[derive(Debug, Clone)]
pub struct ThreeCases<N: nalgebra::Dim>
where
    DefaultAllocator: Allocator<N>,
{
    /// No limits.
    pub ideal: Vec<TickRecord<N>>,
    /// Limits with plain clipping.
    pub uncompensated: Vec<TickRecord<N>>,
    /// Limits with Windup Feedback.
    pub compensated: Vec<TickRecord<N>>,
}

/// Run `ideal` (starting at rest at its first command) ideal (no limits), uncompensated (plain
/// clipping) and compensated (the allocator of `compensation` with `weights`), each case with a
/// fresh limiter from `limits`.
pub fn three_cases<P, L>(
    plant: &P,
    weights: windup_core::Weights<P::Outputs, P::Actuators>,
    compensation: Compensation,
    ideal: &[OVector<f64, P::Actuators>],
    settings: SimSettings,
    limits: impl Fn() -> L,
) -> Result<ThreeCases<P::Actuators>, TickError>
where
    P: Plant,
    L: Limiter<P::Actuators>,
    DefaultAllocator: Allocator<P::Outputs, P::Actuators>
        + Allocator<P::Actuators, P::Actuators>
        + Allocator<P::Actuators>
        + Allocator<P::Outputs>,
{
    let Some(start) = ideal.first() else {
        return Err(TickError::DimensionMismatch {
            quantity: windup_core::Quantity::Command,
            expected: 1,
            found: 0,
        });
    };
    let compensated = match compensation {
        Compensation::Windup(s) => {
            let mut solver = windup_core::WindupFeedback::new(weights, s);
            simulate(plant, &mut limits(), &mut solver, start, ideal, settings)?
        }
        Compensation::ActiveSet(s) => {
            let mut solver = windup_core::ActiveSetWls::new(weights, s);
            simulate(plant, &mut limits(), &mut solver, start, ideal, settings)?
        }
        Compensation::Prioritized(s, levels) => {
            let mut solver = levels.allocator(weights, s)?;
            simulate(plant, &mut limits(), &mut solver, start, ideal, settings)?
        }
    };
    Ok(ThreeCases {
        ideal: simulate(
            plant,
            &mut windup_core::Unlimited,
            &mut windup_core::Clip,
            start,
            ideal,
            settings,
        )?,
        uncompensated: simulate(plant, &mut limits(), &mut windup_core::Clip, start, ideal, settings)?,
        compensated,
    })
}

/// Run `ideal` (starting at rest at its first command) with the allocator of `compensation`
/// followed by the non-linear refinement of `refine` through `plant`'s forward map
/// ([`windup_core::Refined`]), with a fresh limiter from `limits`.
pub fn refined_run<P, L>(
    plant: &P,
    weights: windup_core::Weights<P::Outputs, P::Actuators>,
    compensation: Compensation,
    refine: windup_core::RefineSettings,
    ideal: &[OVector<f64, P::Actuators>],
    settings: SimSettings,
    limits: impl Fn() -> L,
) -> Result<Vec<TickRecord<P::Actuators>>, TickError>
where
    P: windup_core::ForwardMap,
    L: Limiter<P::Actuators>,
    DefaultAllocator: windup_core::Allocates<P::Outputs, P::Actuators>,
{
    let Some(start) = ideal.first() else {
        return Err(TickError::DimensionMismatch {
            quantity: windup_core::Quantity::Command,
            expected: 1,
            found: 0,
        });
    };
    let w = weights.clone();
    match compensation {
        Compensation::Windup(s) => {
            let first = windup_core::WindupFeedback::new(weights, s);
            let mut solver = windup_core::Refined::new(plant, first, w, refine);
            simulate(plant, &mut limits(), &mut solver, start, ideal, settings)
        }
        Compensation::ActiveSet(s) => {
            let first = windup_core::ActiveSetWls::new(weights, s);
            let mut solver = windup_core::Refined::new(plant, first, w, refine);
            simulate(plant, &mut limits(), &mut solver, start, ideal, settings)
        }
        Compensation::Prioritized(s, levels) => {
            let first = levels.allocator(weights, s)?;
            let mut solver = windup_core::Refined::new(plant, first, w, refine);
            simulate(plant, &mut limits(), &mut solver, start, ideal, settings)
        }
    }
}
