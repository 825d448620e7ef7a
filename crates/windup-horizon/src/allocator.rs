//! The receding-horizon allocator: one linearised QP over the next h ticks per tick, the first
//! command applied.

use nalgebra::{DefaultAllocator, Dim, OMatrix, OVector};

use windup_core::{
    AccelerationLimiter, Allocate, Allocates, Allocation, Bounds, ControlAllocator, Draft, ForwardMap, Limit, Limiter,
    Problem, RateLimiter, Saturation, SetupError, Side, Solved, TickContext, TickError, TickStatus, Weights,
};

use crate::qp::{BandedQp, QpOutcome};

/// The limits the plan holds at its later ticks (the first planned command gets the tick's own
/// box from the limiters): a position range, and optionally rate and acceleration limits, with
/// the tick period that turns them into per-tick steps.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanLimits<N: nalgebra::Dim>
where
    DefaultAllocator: nalgebra::allocator::Allocator<N>,
{
    dt: f64,
    lower: OVector<f64, N>,
    upper: OVector<f64, N>,
    rate: Option<OVector<f64, N>>,
    acceleration: Option<OVector<f64, N>>,
}

impl<N: nalgebra::Dim> PlanLimits<N>
where
    DefaultAllocator: nalgebra::allocator::Allocator<N>,
{
    /// Tick period `dt` (s, finite, > 0) and the position range [lower, upper] (actuator units;
    /// infinite sides allowed).
    pub fn new(dt: f64, lower: OVector<f64, N>, upper: OVector<f64, N>) -> Result<Self, SetupError> {
        SetupError::check_setting("dt", dt, dt.is_finite() && dt > 0.0, "must be finite and > 0")?;
        windup_core::limiter::check_position_range("plan position upper bounds", &lower, &upper)?;
        Ok(Self {
            dt,
            lower,
            upper,
            rate: None,
            acceleration: None,
        })
    }

    /// Add a rate limit (actuator units per second, each ≥ 0, may be +∞).
    pub fn with_rate(mut self, rate: OVector<f64, N>) -> Result<Self, SetupError> {
        check_len("plan rate limits", self.lower.len(), rate.len())?;
        if let Some((i, r)) = rate.iter().enumerate().find(|(_, r)| r.is_nan() || **r < 0.0) {
            return Err(SetupError::InvalidLimit {
                actuator: i,
                reason: format!("rate limit {r} must be >= 0"),
            });
        }
        self.rate = Some(rate);
        Ok(self)
    }

    /// Add an acceleration limit (actuator units per second², each finite and > 0).
    pub fn with_acceleration(mut self, acceleration: OVector<f64, N>) -> Result<Self, SetupError> {
        check_len("plan acceleration limits", self.lower.len(), acceleration.len())?;
        if let Some((i, a)) = acceleration
            .iter()
            .enumerate()
            .find(|(_, a)| !(a.is_finite() && **a > 0.0))
        {
            return Err(SetupError::InvalidLimit {
                actuator: i,
                reason: format!("acceleration limit {a} must be finite and > 0"),
            });
        }
        self.acceleration = Some(acceleration);
        Ok(self)
    }

    /// Tick period (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }
}

fn check_len(what: &'static str, expected: usize, found: usize) -> Result<(), SetupError> {
    if expected != found {
        return Err(SetupError::DimensionMismatch { what, expected, found });
    }
    Ok(())
}

/// Settings of [`HorizonAllocator`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HorizonSettings {
    horizon: usize,
    max_iterations: Option<usize>,
}

impl Default for HorizonSettings {
    /// A horizon of 10 ticks; the QP's own iteration cap (20 per planned variable).
    fn default() -> Self {
        Self {
            horizon: 10,
            max_iterations: None,
        }
    }
}

impl HorizonSettings {
    /// Planned ticks per QP (the first is applied).
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Set the horizon (≥ 1 tick). A preview shorter than this plans over what it has.
    pub fn with_horizon(mut self, horizon: usize) -> Result<Self, SetupError> {
        self.horizon = SetupError::at_least_one("horizon", horizon, "must be at least 1 tick")?;
        Ok(self)
    }

    /// Cap the active-set iterations of one tick's QP (≥ 1).
    pub fn with_max_iterations(mut self, max_iterations: usize) -> Result<Self, SetupError> {
        self.max_iterations = Some(SetupError::iteration_cap(max_iterations)?);
        Ok(self)
    }
}

/// What the last tick's plan was ([`HorizonAllocator::report`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HorizonReport {
    /// Ticks planned (the horizon, or the preview's length when shorter).
    pub planned: usize,
    /// The QP's active-set iterations, its convergence and final working-set size.
    pub qp: QpOutcome,
    /// Difference rows of later planned ticks the plan could not meet and dropped (acceleration
    /// against a position stop); 0 in a feasible plan. The applied command is never affected:
    /// it keeps the tick's own box.
    pub rows_off: usize,
    /// The plan's linearised cost Σ_t ½‖J_t(u_t − ū_t) − e_t‖²_Q + ½‖u_t − clamp(q_t)‖²_R.
    pub planned_cost: f64,
}

/// A receding-horizon allocator for a plant whose ideal commands are known some ticks ahead.
///
/// Each tick, given the preview q_0..q_{h−1} (q_0 this tick's ideal command) and this tick's box:
///
/// 1. the linearisation points ū_t are the previous tick's plan shifted by one (past its end,
///    its last command moved by the ideal's change since), or the preview itself on the first
///    tick, made feasible ([`BandedQp::project`]);
/// 2. J_t = J(ū_t) and the residual e_t = forward(q_t) ⊖ forward(ū_t) through the forward map;
/// 3. one QP over u_0..u_{h−1}: minimise Σ_t ½‖J_t(u_t − ū_t) − e_t‖²_Q + ½‖u_t − c_t‖²_R
///    (c_t: q_t clamped, see `anchor_into`) with u_0 in the tick's box, u_t (t ≥ 1) in the
///    position range (an actuator the tick's box holds frozen stays at its value) and the rate
///    (and acceleration) limits between consecutive planned commands ([`BandedQp`],
///    warm-started from the previous working set shifted);
/// 4. u_0 is applied; the rest is the plan ([`HorizonAllocator::planned`]) with its linearised
///    unmet demand J_t(u_t − ū_t) − e_t ([`HorizonAllocator::planned_unmet`]).
///
/// The tick's report is the usual [`Allocation`]: u_0 settled into the tick's box (so it keeps
/// the plant's limits exactly), its saturations with the plan's multipliers, and the unmet
/// demand measured through the forward map, −(forward(q_0) ⊖ forward(u_0)), priced by Q.
///
/// Streaming use: [`HorizonAllocator::start`], then [`HorizonAllocator::tick`] with each tick's
/// preview window. [`Previewed`] wraps it as a [`ControlAllocator`] over a known trajectory.
/// Allocation-free per tick on `Const` sizes once built (sized for the horizon).
#[derive(Debug)]
pub struct HorizonAllocator<P>
where
    P: ForwardMap,
    DefaultAllocator: Allocates<P::Outputs, P::Actuators>,
{
    core: Core<P>,
    /// The streaming tick's box: the caller's, tightened by the rate and acceleration limits
    /// from the applied command ([`HorizonAllocator::tick`] settles against it), and a zero J
    /// of the plant's size for its problem.
    limited: Bounds<P::Actuators>,
    frame: OMatrix<f64, P::Outputs, P::Actuators>,
}

/// What one tick leaves for the next: committed when the tick settles.
#[derive(Debug, Clone)]
struct Memory<N: Dim, M: Dim>
where
    DefaultAllocator: nalgebra::allocator::Allocator<N> + nalgebra::allocator::Allocator<M>,
{
    /// The plan (flat, tick-major), its length and its linearised unmet demand.
    plan: Vec<f64>,
    planned_len: usize,
    unmet: Vec<f64>,
    /// The QP's working set shifted one tick, the next tick's warm start.
    warm: Vec<usize>,
    /// The applied command and its rate.
    previous: OVector<f64, N>,
    velocity: OVector<f64, N>,
    report: HorizonReport,
    _outputs: core::marker::PhantomData<M>,
}

/// The allocator's data and workspace; [`HorizonAllocator`] adds the streaming tick's box.
#[derive(Debug)]
struct Core<P>
where
    P: ForwardMap,
    DefaultAllocator: Allocates<P::Outputs, P::Actuators>,
{
    plant: P,
    weights: Weights<P::Outputs, P::Actuators>,
    limits: PlanLimits<P::Actuators>,
    settings: HorizonSettings,
    qp: BandedQp<P::Actuators>,
    jac: Vec<OMatrix<f64, P::Outputs, P::Actuators>>,
    residual: Vec<OVector<f64, P::Outputs>>,
    /// ū (flat, tick-major).
    lin: Vec<f64>,
    guess: Vec<f64>,
    point: OVector<f64, P::Actuators>,
    anchor: OVector<f64, P::Actuators>,
    target: OVector<f64, P::Outputs>,
    /// The plan's rate and acceleration limits as the limiters that tighten the tick's box.
    rate_limiter: Option<RateLimiter<P::Actuators>>,
    acceleration_limiter: Option<AccelerationLimiter<P::Actuators>>,
    /// The last good tick's memory, and the one the tick in progress writes.
    now: Memory<P::Actuators, P::Outputs>,
    next: Memory<P::Actuators, P::Outputs>,
    staged: bool,
}

impl<P> HorizonAllocator<P>
where
    P: ForwardMap,
    DefaultAllocator: Allocates<P::Outputs, P::Actuators>,
{
    /// An allocator owning `plant` (clone a shared one: arms and linear plants are small) with
    /// weights Q, R, the plan's `limits` and `settings`; it starts at rest at zero
    /// ([`HorizonAllocator::start`] sets the start).
    pub fn new(
        plant: P,
        weights: Weights<P::Outputs, P::Actuators>,
        limits: PlanLimits<P::Actuators>,
        settings: HorizonSettings,
    ) -> Result<Self, SetupError> {
        let (m, n) = plant.dims();
        check_len("weights R", n.value(), weights.actuators())?;
        check_len("weights Q", m.value(), weights.outputs())?;
        check_len("plan limits", n.value(), limits.lower.len())?;
        let h = settings.horizon;
        let mut qp = BandedQp::new(n, h, limits.acceleration.is_some())?;
        if let Some(cap) = settings.max_iterations {
            qp.set_max_iterations(cap);
        }
        let k = n.value();
        if let Some(rate) = &limits.rate {
            for (s, r) in qp.rate_step_mut().iter_mut().zip(rate.iter()) {
                *s = r * limits.dt;
            }
        }
        if let (Some(acc), Some(steps)) = (&limits.acceleration, qp.accel_step_mut()) {
            for (s, a) in steps.iter_mut().zip(acc.iter()) {
                *s = a * limits.dt * limits.dt;
            }
        }
        let memory = Memory {
            plan: vec![0.0; k * h],
            planned_len: 0,
            unmet: vec![0.0; m.value() * h],
            warm: Vec::with_capacity(k * h),
            previous: OVector::zeros_generic(n, nalgebra::U1),
            velocity: OVector::zeros_generic(n, nalgebra::U1),
            report: HorizonReport::default(),
            _outputs: core::marker::PhantomData,
        };
        Ok(Self {
            core: Core {
                plant,
                weights,
                qp,
                jac: vec![OMatrix::zeros_generic(m, n); h],
                residual: vec![OVector::zeros_generic(m, nalgebra::U1); h],
                lin: vec![0.0; k * h],
                guess: vec![0.0; k * h],
                point: OVector::zeros_generic(n, nalgebra::U1),
                anchor: OVector::zeros_generic(n, nalgebra::U1),
                target: OVector::zeros_generic(m, nalgebra::U1),
                next: memory.clone(),
                now: memory,
                staged: false,
                rate_limiter: limits.rate.clone().map(RateLimiter::new).transpose()?,
                acceleration_limiter: limits.acceleration.clone().map(AccelerationLimiter::new).transpose()?,
                limits,
                settings,
            },
            limited: Bounds::unbounded(n),
            frame: OMatrix::zeros_generic(m, n),
        })
    }

    /// Start a run at rest at `initial` (actuator units): forget the plan.
    pub fn start(&mut self, initial: &OVector<f64, P::Actuators>) {
        self.core.start(initial);
    }

    /// The last tick's QP (its data and solution), e.g. to hand the same QP to another solver.
    pub fn qp(&self) -> &BandedQp<P::Actuators> {
        &self.core.qp
    }

    /// The plant.
    pub fn plant(&self) -> &P {
        &self.core.plant
    }

    /// The settings.
    pub fn settings(&self) -> &HorizonSettings {
        &self.core.settings
    }

    /// The weights Q and R.
    pub fn weights(&self) -> &Weights<P::Outputs, P::Actuators> {
        &self.core.weights
    }

    /// What the last good tick's plan was.
    pub fn report(&self) -> &HorizonReport {
        &self.core.now.report
    }

    /// Ticks in the last good plan.
    pub fn planned_len(&self) -> usize {
        self.core.now.planned_len
    }

    /// The last good plan's command for planned tick `t` (0: the applied one), actuator units.
    pub fn planned(&self, t: usize) -> &[f64] {
        let n = self.core.now.previous.len();
        &self.core.now.plan[t * n..(t + 1) * n]
    }

    /// The last good plan's linearised unmet demand J_t(u_t − ū_t) − e_t at planned tick `t`
    /// (output units, the rows of J).
    pub fn planned_unmet(&self, t: usize) -> &[f64] {
        let m = self.core.target.len();
        &self.core.now.unmet[t * m..(t + 1) * m]
    }

    /// The command applied last (actuator units): the start, or the last good tick's u_0.
    pub fn previous(&self) -> &OVector<f64, P::Actuators> {
        &self.core.now.previous
    }

    /// One tick of the streaming form: `preview` holds this tick's ideal command first, then
    /// those of the following ticks (as many as known; the first `horizon` are used), `bounds`
    /// this tick's box from the caller's limiters. The allocator tightens that box itself with
    /// its rate (and acceleration) limits from the command it applied last, so the applied
    /// command keeps them whatever box the caller passes; then it validates, plans and settles
    /// into `out` through the one driver ([`Allocate::allocate`]). On error `out` and the plan
    /// are those of the last good tick.
    pub fn tick(
        &mut self,
        preview: &[OVector<f64, P::Actuators>],
        bounds: &Bounds<P::Actuators>,
        out: &mut Allocation<P::Actuators>,
    ) -> Result<TickStatus, TickError> {
        let Some(q0) = preview.first() else {
            return Err(TickError::DimensionMismatch {
                quantity: windup_core::Quantity::Command,
                expected: 1,
                found: 0,
            });
        };
        bounds.validate()?;
        let h = preview.len().min(self.core.settings.horizon);
        for q in &preview[1..h] {
            Problem::ideal(&self.frame, q, bounds).validate(None)?;
        }
        self.core.tighten(bounds, &mut self.limited);
        // The driver's problem: the tick's ideal command in the tightened box. Its J only sizes
        // the tick (the plan linearises along ū and measures the unmet output through the
        // forward map), so it is a zero matrix of the plant's size.
        let problem = Problem::ideal(&self.frame, q0, &self.limited);
        Stream {
            core: &mut self.core,
            preview,
        }
        .allocate(&problem, out)
    }
}

impl<P> Core<P>
where
    P: ForwardMap,
    DefaultAllocator: Allocates<P::Outputs, P::Actuators>,
{
    fn start(&mut self, initial: &OVector<f64, P::Actuators>) {
        self.now.previous.copy_from(initial);
        self.now.velocity.fill(0.0);
        self.now.planned_len = 0;
        self.now.warm.clear();
        self.staged = false;
    }

    /// `bounds` tightened into `out` by the plan's rate and acceleration limits from the
    /// command applied last (the limiters every other allocator's loop runs), conflicts
    /// resolved by the limits' priority.
    fn tighten(&mut self, bounds: &Bounds<P::Actuators>, out: &mut Bounds<P::Actuators>) {
        out.copy_from(bounds);
        let ctx = TickContext {
            previous: &self.now.previous,
            previous_velocity: &self.now.velocity,
            time: 0.0,
            dt: self.limits.dt,
        };
        if let Some(rate) = &mut self.rate_limiter {
            rate.tighten(&ctx, out);
        }
        if let Some(acceleration) = &mut self.acceleration_limiter {
            acceleration.tighten(&ctx, out);
        }
        out.resolve_conflicts();
    }

    /// The plan into `out.command` (u_0), its saturations and measured unmet; `bounds` is the
    /// tick's box already tightened by [`Core::tighten`]. What the next tick starts from is
    /// staged in `next` and made current by [`Core::commit`].
    fn solve_into(
        &mut self,
        preview: &[OVector<f64, P::Actuators>],
        bounds: &Bounds<P::Actuators>,
        out: &mut Draft<P::Actuators>,
    ) -> Result<Solved, TickError> {
        let n = self.now.previous.len();
        let m = self.target.len();
        let h = preview.len().min(self.settings.horizon);
        self.qp.set_horizon(h);
        // Boxes: the tick's own at t = 0, the position range after.
        {
            let (lo, hi) = self.qp.box_mut(0);
            lo.copy_from_slice(bounds.lower.as_slice());
            hi.copy_from_slice(bounds.upper.as_slice());
        }
        for t in 1..h {
            let (lo, hi) = self.qp.box_mut(t);
            lo.copy_from_slice(self.limits.lower.as_slice());
            hi.copy_from_slice(self.limits.upper.as_slice());
            // A failed actuator stays where its fault holds it for the rest of the plan.
            for i in 0..n {
                if bounds.lower_limit[i] == Limit::Frozen && bounds.upper_limit[i] == Limit::Frozen {
                    (lo[i], hi[i]) = (bounds.lower[i], bounds.upper[i]);
                }
            }
        }
        self.qp.before_mut().copy_from_slice(self.now.previous.as_slice());
        // The start: the previous plan shifted, else the preview.
        for t in 0..h {
            let dst = &mut self.guess[t * n..(t + 1) * n];
            if self.now.planned_len >= 2 {
                let last = self.now.planned_len - 1;
                let s = (t + 1).min(last);
                dst.copy_from_slice(&self.now.plan[s * n..(s + 1) * n]);
                if t + 1 > last {
                    // Past the previous plan: its last command, moved as the ideal moves since.
                    for i in 0..n {
                        dst[i] += preview[t][i] - preview[last - 1][i];
                    }
                }
            } else {
                dst.copy_from_slice(preview[t].as_slice());
            }
        }
        self.qp.project(&self.guess[..h * n]);
        self.lin[..h * n].copy_from_slice(&self.qp.solution()[..h * n]);
        // J_t, e_t at ū_t; H_t = J_tᵀQJ_t + R, g_t = −J_tᵀQ(J_t ū_t + e_t) − R·clamp(q_t).
        let mut constant = 0.0;
        for (t, q) in preview.iter().enumerate().take(h) {
            self.point.copy_from_slice(&self.lin[t * n..(t + 1) * n]);
            let desired = self.plant.forward(q);
            let reached = self.plant.forward_and_effectiveness(&self.point, &mut self.jac[t]);
            self.plant.output_error(&desired, &reached, &mut self.residual[t]);
            self.anchor_into(t, q, bounds);
            let j = &self.jac[t];
            self.target.gemv(1.0, j, &self.point, 0.0);
            self.target += &self.residual[t];
            let (q, r) = (self.weights.q(), self.weights.r());
            let hess = self.qp.hessian_mut(t);
            for a in 0..n {
                for b in a..n {
                    let mut s = 0.0;
                    for o in 0..m {
                        s += j[(o, a)] * q[o] * j[(o, b)];
                    }
                    if a == b {
                        s += r[a];
                    }
                    hess[(a, b)] = s;
                    hess[(b, a)] = s;
                }
            }
            let g = self.qp.gradient_mut(t);
            for a in 0..n {
                let mut s = 0.0;
                for o in 0..m {
                    s += j[(o, a)] * q[o] * self.target[o];
                }
                g[a] = -s - r[a] * self.anchor[a];
            }
            for o in 0..m {
                constant += 0.5 * q[o] * self.target[o] * self.target[o];
            }
            for a in 0..n {
                constant += 0.5 * r[a] * self.anchor[a] * self.anchor[a];
            }
        }
        let outcome = self.qp.solve(&self.now.warm)?;
        let x = self.qp.solution();
        if !x.iter().all(|v| v.is_finite()) {
            return Err(TickError::Overflow);
        }
        // Staged: the plan, its unmet demand, the warm start, the applied command.
        let next = &mut self.next;
        next.plan[..h * n].copy_from_slice(x);
        next.planned_len = h;
        for t in 0..h {
            let j = &self.jac[t];
            for o in 0..m {
                let mut s = -self.residual[t][o];
                for a in 0..n {
                    s += j[(o, a)] * (x[t * n + a] - self.lin[t * n + a]);
                }
                next.unmet[t * m + o] = s;
            }
        }
        self.qp.shifted_working_set(&mut next.warm);
        next.report = HorizonReport {
            planned: h,
            qp: outcome,
            rows_off: self.qp.rows_off(),
            planned_cost: self.qp.objective() + constant,
        };
        out.command.copy_from_slice(&x[..n]);
        let (work, lambda) = self.qp.working_set();
        for (&id, &l) in work.iter().zip(lambda) {
            if let Some((i, upper)) = self.qp.tick0_box(id) {
                let side = if upper { Side::Upper } else { Side::Lower };
                let mut s = Saturation::new(i, side);
                s.multiplier = Some(l);
                out.saturations.push(s);
            }
        }
        // The true unmet output of u_0, measured through the forward map.
        let desired = self.plant.forward(&preview[0]);
        let reached = self.plant.forward(&out.command);
        self.plant.output_error(&desired, &reached, &mut self.target);
        let unmet = out.measured_unmet();
        unmet.clear();
        unmet.extend(self.target.iter().map(|e| -e));
        let dt = self.limits.dt;
        for i in 0..n {
            self.next.velocity[i] = (out.command[i] - self.now.previous[i]) / dt;
        }
        self.next.previous.copy_from(&out.command);
        self.staged = true;
        let solved = if outcome.converged {
            Solved::exact(outcome.iterations)
        } else {
            Solved::capped(outcome.iterations)
        };
        Ok(solved.measured())
    }

    /// The R anchor of planned tick `t`: q_t clamped into a box around the plan. At t = 0 the
    /// tick's own box, i.e. the per-tick criterion's clamp(q); at later ticks the position
    /// range intersected with one tick's reach (rate·dt, and accel·dt² where configured) around
    /// ū_t, the linearisation point the plan has for that tick. So R pulls a planned command
    /// toward its ideal by at most what one tick could move it, as the per-tick criterion does,
    /// and a joint the plan deliberately keeps away from its ideal (to compensate a saturated
    /// one) is not dragged back by the full distance. (Measured on the paper's examples against
    /// anchoring at the position range alone, and at one tick's reach around ū_{t−1}: see
    /// docs/horizon.md.)
    fn anchor_into(&mut self, t: usize, q: &OVector<f64, P::Actuators>, bounds: &Bounds<P::Actuators>) {
        let n = q.len();
        let dt = self.limits.dt;
        for i in 0..n {
            let (lo, hi) = if t == 0 {
                (bounds.lower[i], bounds.upper[i])
            } else {
                let (mut lo, mut hi) = (self.limits.lower[i], self.limits.upper[i]);
                let centre = self.lin[t * n + i];
                let mut reach = f64::INFINITY;
                if let Some(rate) = &self.limits.rate {
                    reach = reach.min(rate[i] * dt);
                }
                if let Some(acc) = &self.limits.acceleration {
                    reach = reach.min(acc[i] * dt * dt);
                }
                (lo, hi) = (lo.max(centre - reach), hi.min(centre + reach));
                if lo > hi {
                    (self.limits.lower[i], self.limits.upper[i])
                } else {
                    (lo, hi)
                }
            };
            self.anchor[i] = q[i].clamp(lo, hi);
        }
    }

    fn commit(&mut self) {
        if self.staged {
            core::mem::swap(&mut self.now, &mut self.next);
            self.staged = false;
        }
    }

    fn abort(&mut self) {
        self.staged = false;
    }
}

/// The streaming tick through the driver: the core and this tick's preview window.
struct Stream<'a, P>
where
    P: ForwardMap,
    DefaultAllocator: Allocates<P::Outputs, P::Actuators>,
{
    core: &'a mut Core<P>,
    preview: &'a [OVector<f64, P::Actuators>],
}

impl<P> ControlAllocator<P::Outputs, P::Actuators> for Stream<'_, P>
where
    P: ForwardMap,
    DefaultAllocator: Allocates<P::Outputs, P::Actuators>,
{
    fn solve_raw(
        &mut self,
        problem: &Problem<'_, P::Outputs, P::Actuators>,
        draft: &mut Draft<P::Actuators>,
    ) -> Result<Solved, TickError> {
        self.core.solve_into(self.preview, problem.bounds, draft)
    }

    fn weights(&self) -> Option<&Weights<P::Outputs, P::Actuators>> {
        Some(&self.core.weights)
    }

    fn boundary_tolerance(&self) -> f64 {
        BOUNDARY_TOLERANCE
    }

    fn commit(&mut self) {
        self.core.commit();
    }

    fn abort(&mut self) {
        self.core.abort();
    }

    fn name(&self) -> &'static str {
        "horizon"
    }
}

/// How far outside the tick's box u_0 may come out of the QP (round-off of the range-space
/// solve; actuator units), removed by the final clamp.
const BOUNDARY_TOLERANCE: f64 = 1e-9;

/// A [`HorizonAllocator`] over a trajectory known in advance, as a [`ControlAllocator`]: tick k
/// previews the trajectory from k on, so it drops into [`windup_core`]-style loops
/// (`windup_sim::simulate`) that hand it one ideal command per tick. The horizon shrinks at the
/// end of the trajectory; a horizon of the trajectory's length plans the whole rest of the move.
#[derive(Debug)]
pub struct Previewed<'a, P>
where
    P: ForwardMap,
    DefaultAllocator: Allocates<P::Outputs, P::Actuators>,
{
    inner: HorizonAllocator<P>,
    trajectory: &'a [OVector<f64, P::Actuators>],
    initial: OVector<f64, P::Actuators>,
    /// The next tick (committed), and the one the tick in progress moves it to.
    tick: usize,
    next_tick: usize,
}

impl<'a, P> Previewed<'a, P>
where
    P: ForwardMap,
    DefaultAllocator: Allocates<P::Outputs, P::Actuators>,
{
    /// `inner` following `trajectory` (one ideal command per tick), starting at rest at
    /// `initial`.
    pub fn new(
        mut inner: HorizonAllocator<P>,
        trajectory: &'a [OVector<f64, P::Actuators>],
        initial: &OVector<f64, P::Actuators>,
    ) -> Self {
        inner.start(initial);
        Self {
            inner,
            trajectory,
            initial: initial.clone(),
            tick: 0,
            next_tick: 0,
        }
    }

    /// The wrapped allocator (its plan and report).
    pub fn inner(&self) -> &HorizonAllocator<P> {
        &self.inner
    }
}

impl<P> ControlAllocator<P::Outputs, P::Actuators> for Previewed<'_, P>
where
    P: ForwardMap,
    DefaultAllocator: Allocates<P::Outputs, P::Actuators>,
{
    /// The tick's ideal command must be the trajectory's next one (the preview starts there).
    fn solve_raw(
        &mut self,
        problem: &Problem<'_, P::Outputs, P::Actuators>,
        out: &mut Draft<P::Actuators>,
    ) -> Result<Solved, TickError> {
        let Some(q) = problem.command() else {
            return Err(TickError::UnsupportedForm { allocator: "horizon" });
        };
        let preview = self.trajectory.get(self.tick..).unwrap_or(&[]);
        if preview.first() != Some(q) {
            return Err(TickError::SolverFailed {
                allocator: "horizon",
                reason: format!("tick {}: the ideal command is not the trajectory's next", self.tick),
            });
        }
        let HorizonAllocator { core, limited, .. } = &mut self.inner;
        core.tighten(problem.bounds, limited);
        let solved = core.solve_into(preview, limited, out)?;
        self.next_tick = self.tick + 1;
        Ok(solved)
    }

    fn weights(&self) -> Option<&Weights<P::Outputs, P::Actuators>> {
        Some(&self.inner.core.weights)
    }

    fn commit(&mut self) {
        self.inner.core.commit();
        self.tick = self.next_tick;
    }

    fn abort(&mut self) {
        self.inner.core.abort();
    }

    fn boundary_tolerance(&self) -> f64 {
        BOUNDARY_TOLERANCE
    }

    fn reset(&mut self) {
        self.inner.start(&self.initial);
        self.tick = 0;
    }

    fn name(&self) -> &'static str {
        "horizon"
    }
}
