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

use alloc::vec::Vec;
use nalgebra::{allocator::Allocator, Cholesky, DefaultAllocator, Dim, OMatrix, OVector};

use crate::active_set::{ldlt_solve, DenseKernels, PlainKernels};
use crate::allocator::{ControlAllocator, Demand, Draft, Problem, Saturation, Solved};
use crate::bounds::{Bounds, Side};
use crate::error::{Quantity, SetupError, TickError};
use crate::real::Real;
use crate::weights::Weights;

/// The order in which actuators that leave their box are held and redistributed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum OrderPolicy {
    /// An actuator that was saturated on the previous tick keeps its place in the order; actuators
    /// that newly leave their box enter after them, largest overshoot first. Prevents the
    /// limit-cycle that re-sorting causes (see the crate docs).
    #[default]
    #[cfg_attr(
        feature = "clap",
        value(help = "keep last tick's order, newcomers after it by overshoot (default)")
    )]
    Stable,
    /// Re-sort every tick by overshoot, largest first, ignoring the previous tick. Provided to
    /// show why [`OrderPolicy::Stable`] is the default: on the paper's position-limit example it
    /// makes joint 4 chatter on its rate limit.
    #[cfg_attr(
        feature = "clap",
        value(help = "re-sort by overshoot every tick (joint 4 chatters on the position-limit example)")
    )]
    ByOvershoot,
}

impl OrderPolicy {
    /// The name used on the command line and in summaries: `stable` or `by-overshoot`.
    pub fn name(self) -> &'static str {
        match self {
            OrderPolicy::Stable => "stable",
            OrderPolicy::ByOvershoot => "by-overshoot",
        }
    }
}

/// Settings of [`WindupFeedback`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindupSettings<T: Real = f64> {
    order: OrderPolicy,
    boundary_tolerance: T,
}

impl<T: Real> Default for WindupSettings<T> {
    fn default() -> Self {
        Self {
            order: OrderPolicy::Stable,
            boundary_tolerance: T::BOUNDARY_TOLERANCE,
        }
    }
}

crate::settings_accessors!(@[T: Real] WindupSettings<T> {
    /// The order policy.
    fn order -> OrderPolicy;
    /// Set the order policy.
    fn with_order;

    /// How far outside its box (actuator units) a command may lie and still be clamped silently
    /// instead of being treated as a saturation (absorbs round-off of earlier columns).
    fn boundary_tolerance -> T;
    /// Set the boundary tolerance (actuator units, finite and ≥ 0).
    fn with_boundary_tolerance = |t| SetupError::non_negative("boundary_tolerance", t);
});

/// Per-size scratch space, built once; a tick only writes into it.
#[derive(Debug, Clone)]
struct Workspace<M: Dim, N: Dim, T: Real>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N, N> + Allocator<N> + Allocator<M>,
{
    /// √Q·J, so that JᵀQJ = (√Q J)ᵀ(√Q J).
    weighted_j: OMatrix<T, M, N>,
    /// H = JᵀQJ + R, the full normal matrix.
    normal: OMatrix<T, N, N>,
    /// The masked copy of H handed to the Cholesky factorisation (taken and put back each stage).
    factor: Option<OMatrix<T, N, N>>,
    /// The command being built: q plus the supplements so far, held actuators at their bound.
    desired: OVector<T, N>,
    /// Right-hand side, then solution, of one column's solve.
    column: OVector<T, N>,
    /// Unmet demand q − anchor of stage 0.
    demand: OVector<T, N>,
    /// The tick's factor H = L·D·Lᵀ (unit L below the diagonal, D on it), by the exact
    /// allocator's small-size kernels.
    ldl: OMatrix<T, N, N>,
    /// 1 / D.
    ldl_inv: OVector<T, N>,
    /// Whether `ldl` holds this tick's factor.
    factored: bool,
    /// Column l: the inverse column of the actuator held at stage l, downdated for the stages
    /// before it.
    columns: OMatrix<T, N, N>,
    /// Whether each actuator is held at a bound.
    held: OVector<bool, N>,
    /// The control-allocation form's unconstrained optimum, the ideal command handed to the
    /// scheme (taken and put back, so no allocation).
    ideal: Option<OVector<T, N>>,
    /// The closed form's anchor: clamp(q) with the held actuators at their bounds (taken and
    /// put back).
    anchor: Option<OVector<T, N>>,
    /// An m-vector of scratch for that form.
    output: OVector<T, M>,
}

/// The paper's sequential Windup Feedback allocator (eq. 3), allocation-free per tick.
///
/// | paper | code |
/// |---|---|
/// | q | [`Demand::Command`] (ideal command) |
/// | J | `problem.jacobian` |
/// | Q, R | [`Weights::q`], [`Weights::r`] |
/// | I* | the actuators with `held == false` |
/// | Δq | [`Saturation::redistributed`] of each held actuator |
/// | q* | [`crate::Allocation::supplemental`] |
///
/// The scheme starts from the ideal command q (the paper's q* is a supplement to it). Each column
/// re-optimises the free actuators from a stationary point, so given the final held set S the
/// result minimises ½‖J(u − q)‖²_Q + ½‖u − q‖²_R over the free actuators with u_S at its bounds:
/// the order decides *which* actuators are held, not the answer for a given set. When every
/// actuator whose ideal command lies outside its box ends up held (the usual case), that is also
/// the minimiser of the performance index PI(u) = ½‖J(u − q)‖²_Q + ½‖u − clamp(q)‖²_R with u_S
/// at its bounds, [`WindupFeedback::solve_with_held`]. They differ only for an actuator whose
/// ideal command is outside its box but which the supplements bring back inside: the sequential
/// scheme anchors its R penalty at the ideal command, PI at the clipped one.
#[derive(Debug, Clone)]
pub struct WindupFeedback<M: Dim, N: Dim, T: Real = f64>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N, N> + Allocator<N> + Allocator<M>,
{
    weights: Weights<M, N, T>,
    settings: WindupSettings<T>,
    ws: Workspace<M, N, T>,
    /// Saturation order of the previous tick (capacity n, never reallocated).
    previous_order: Vec<usize>,
    /// This tick's order, the next tick's once it commits.
    pending_order: Vec<usize>,
}

impl<M: Dim, N: Dim, T: Real> WindupFeedback<M, N, T>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N, N> + Allocator<N> + Allocator<M>,
{
    /// Build the allocator and its workspace for the sizes of `weights`.
    pub fn new(weights: Weights<M, N, T>, settings: WindupSettings<T>) -> Self {
        let m = M::from_usize(weights.outputs());
        let n = N::from_usize(weights.actuators());
        let ws = Workspace {
            weighted_j: OMatrix::zeros_generic(m, n),
            normal: OMatrix::zeros_generic(n, n),
            factor: Some(OMatrix::zeros_generic(n, n)),
            desired: OVector::zeros_generic(n, nalgebra::U1),
            column: OVector::zeros_generic(n, nalgebra::U1),
            demand: OVector::zeros_generic(n, nalgebra::U1),
            ldl: OMatrix::zeros_generic(n, n),
            ldl_inv: OVector::zeros_generic(n, nalgebra::U1),
            factored: false,
            columns: OMatrix::zeros_generic(n, n),
            held: OVector::from_element_generic(n, nalgebra::U1, false),
            ideal: Some(OVector::zeros_generic(n, nalgebra::U1)),
            anchor: Some(OVector::zeros_generic(n, nalgebra::U1)),
            output: OVector::zeros_generic(m, nalgebra::U1),
        };
        Self {
            weights,
            settings,
            ws,
            previous_order: Vec::with_capacity(n.value()),
            pending_order: Vec::with_capacity(n.value()),
        }
    }

    /// The weights Q and R.
    pub fn weights(&self) -> &Weights<M, N, T> {
        &self.weights
    }

    /// The settings.
    pub fn settings(&self) -> &WindupSettings<T> {
        &self.settings
    }

    /// The previous tick's saturation order (0-based actuator indices), used by
    /// [`OrderPolicy::Stable`].
    pub fn previous_order(&self) -> &[usize] {
        &self.previous_order
    }

    /// Form H = JᵀQJ + R.
    fn form_normal(&mut self, jacobian: &OMatrix<T, M, N>) {
        let ws = &mut self.ws;
        ws.weighted_j.copy_from(jacobian);
        for mut col in ws.weighted_j.column_iter_mut() {
            col.component_mul_assign(self.weights.sqrt_q());
        }
        ws.normal.gemm_tr(T::ONE, &ws.weighted_j, &ws.weighted_j, T::ZERO);
        for (i, &rw) in self.weights.r().iter().enumerate() {
            ws.normal[(i, i)] += rw;
        }
    }

    /// Solve the masked system (I*ᵀHI*) x = I*ᵀ·column in place and add x to `desired` on the
    /// free actuators. The reduced matrix is the full H with held rows/columns set to the
    /// identity: the same solution, a fixed shape, no allocation.
    fn solve_free(&mut self, stage: usize) -> Result<(), TickError> {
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
                a.row_mut(k).fill(T::ZERO);
                a.column_mut(k).fill(T::ZERO);
                a[(k, k)] = T::ONE;
                ws.column[k] = T::ZERO;
            }
        }
        let Some(chol) = Cholesky::new(a) else {
            return Err(TickError::factor_failed(ws.normal.iter(), stage));
        };
        chol.solve_mut(&mut ws.column);
        ws.factor = Some(chol.unpack_dirty());
        for k in 0..n {
            if !ws.held[k] {
                ws.desired[k] += ws.column[k];
            }
        }
        Ok(())
    }

    /// Factorise H = L·D·Lᵀ once per tick, only on ticks with a saturation (or for the target
    /// form's unconstrained optimum): no actuator is held yet, stage 0.
    fn factor_normal(&mut self) -> Result<(), TickError> {
        let ws = &mut self.ws;
        let n = ws.desired.len();
        ws.ldl.copy_from(&ws.normal);
        ws.factored = PlainKernels.ldlt(ws.ldl.as_mut_slice(), n, n, ws.ldl_inv.as_mut_slice());
        if ws.factored {
            Ok(())
        } else {
            Err(TickError::factor_failed(ws.normal.iter(), 0))
        }
    }

    /// x ← H⁻¹x with the tick's factor.
    fn solve_normal(ws: &Workspace<M, N, T>, x: &mut OVector<T, N>) {
        let n = x.len();
        ldlt_solve(ws.ldl.as_slice(), n, n, ws.ldl_inv.as_slice(), x.as_mut_slice());
    }

    /// One column of the Windup Feedback matrix for actuator `i`, held at stage `stage`.
    ///
    /// With B the inverse of the normal matrix of the actuators free before `i` was held, the
    /// block inverse gives (H_F'F')⁻¹ H_F'i = −B_F'i / B_ii (F' = F without i): the column is read
    /// off B. B's column i is H⁻¹e_i (one pair of triangular solves with the tick's single LDLᵀ)
    /// minus the rank-1 downdates of the stages before, c_l·c_l,i / c_l,i_l (entries i and i_l
    /// of c_l) — O(n²) per stage, no refactorisation.
    fn redistribute(&mut self, i: usize, delta: T, stage: usize, earlier: &[Saturation<T>]) {
        let ws = &mut self.ws;
        if !ws.factored {
            return;
        }
        ws.column.fill(T::ZERO);
        ws.column[i] = T::ONE;
        let n = ws.column.len();
        ldlt_solve(ws.ldl.as_slice(), n, n, ws.ldl_inv.as_slice(), ws.column.as_mut_slice());
        for (l, sat) in earlier.iter().enumerate().take(stage) {
            let cl = ws.columns.column(l);
            let coef = cl[i] / cl[sat.actuator];
            ws.column.axpy(-coef, &cl, T::ONE);
        }
        ws.columns.set_column(stage, &ws.column);
        let bii = ws.column[i];
        for (k, held) in ws.held.iter().enumerate() {
            if !held {
                ws.desired[k] -= ws.column[k] / bii * delta;
            }
        }
    }

    /// Set `desired` to the minimiser of PI over the free actuators with the held ones at
    /// `anchor` (their bounds) and the free ones anchored at `anchor` too (clamp(q)):
    /// desired_F = anchor_F + (I*ᵀHI*)⁻¹ I*ᵀ JᵀQJ (q − anchor). Returns the number of solves (0 or 1).
    fn solve_from_anchor(
        &mut self,
        command: &OVector<T, N>,
        anchor: &OVector<T, N>,
        stage: usize,
    ) -> Result<usize, TickError> {
        let ws = &mut self.ws;
        ws.demand.copy_from(command);
        ws.demand -= anchor;
        ws.desired.copy_from(anchor);
        if ws.demand.iter().all(|d| *d == T::ZERO) {
            return Ok(0);
        }
        // JᵀQJ·Δ = H·Δ − R·Δ.
        ws.column.gemv(T::ONE, &ws.normal, &ws.demand, T::ZERO);
        for (k, &rw) in self.weights.r().iter().enumerate() {
            ws.column[k] -= rw * ws.demand[k];
        }
        self.solve_free(stage)?;
        Ok(1)
    }

    /// The closed form for a held set into `ws.desired`: minimise PI(u) for the ideal command
    /// `q` with `u_i` at the `side` bound of each `(i, side)` in `held`, the others free and
    /// unconstrained. Marks `ws.held`; returns the number of solves.
    fn closed_form(
        &mut self,
        jacobian: &OMatrix<T, M, N>,
        q: &OVector<T, N>,
        bounds: &Bounds<N, T>,
        held: &[(usize, Side)],
    ) -> Result<usize, TickError> {
        self.form_normal(jacobian);
        self.ws.held.fill(false);
        // The anchor: clamp(q) on the free actuators, the chosen bound on the held ones.
        let Some(mut anchor) = self.ws.anchor.take() else {
            return Err(TickError::Overflow);
        };
        bounds.clamp_into(q, &mut anchor);
        for &(i, side) in held {
            if i >= anchor.len() {
                self.ws.anchor = Some(anchor);
                return Err(TickError::DimensionMismatch {
                    quantity: Quantity::Command,
                    expected: q.len(),
                    found: i + 1,
                });
            }
            anchor[i] = bounds.side(i, side).0;
            self.ws.held[i] = true;
        }
        let stages = self.solve_from_anchor(q, &anchor, 0);
        self.ws.anchor = Some(anchor);
        stages
    }

    /// The closed form for a *given* held set: minimise PI(u) with `u_i` fixed at the `side` bound
    /// of each `(i, side)` in `held`, the others free and unconstrained (so the result may leave
    /// the box). This is eq. (3) in one shot for that set — what an active-set QP with the same
    /// active set solves. The result goes to `u` *without* clamping; in the control-allocation
    /// form the ideal command is the form's unconstrained optimum.
    pub fn solve_with_held(
        &mut self,
        problem: &Problem<'_, M, N, T>,
        held: &[(usize, Side)],
        u: &mut OVector<T, N>,
    ) -> Result<(), TickError> {
        problem.validate(Some((self.weights.outputs(), self.weights.actuators())))?;
        self.with_ideal(problem, |s, q| s.closed_form(problem.jacobian, q, problem.bounds, held))?;
        u.copy_from(&self.ws.desired);
        Ok(())
    }

    /// Run `tick` on the ideal command of `problem`: q itself in the paper's form, the
    /// unconstrained optimum q = u_p + (JᵀQJ + R)⁻¹·JᵀQ·(v − J·u_p) of the control-allocation
    /// form (which the scheme then supplements as it does the paper's ideal command).
    fn with_ideal<R>(
        &mut self,
        problem: &Problem<'_, M, N, T>,
        tick: impl FnOnce(&mut Self, &OVector<T, N>) -> Result<R, TickError>,
    ) -> Result<R, TickError> {
        let (output, preferred) = match problem.demand {
            Demand::Command(q) => return tick(self, q),
            Demand::Target { output, preferred } => (output, preferred),
        };
        let Some(mut ideal) = self.ws.ideal.take() else {
            return Err(TickError::Overflow);
        };
        let result = self
            .ideal_from_target(problem.jacobian, output, preferred, &mut ideal)
            .and_then(|()| tick(self, &ideal));
        self.ws.ideal = Some(ideal);
        result
    }

    /// The control-allocation form's unconstrained optimum into `ideal`.
    fn ideal_from_target(
        &mut self,
        jacobian: &OMatrix<T, M, N>,
        output: &OVector<T, M>,
        preferred: &OVector<T, N>,
        ideal: &mut OVector<T, N>,
    ) -> Result<(), TickError> {
        self.form_normal(jacobian);
        let ws = &mut self.ws;
        // e = √Q(v − J·u_p), then JᵀQ(v − J·u_p) = (√Q J)ᵀ e.
        ws.output.gemv(-T::ONE, jacobian, preferred, T::ZERO);
        ws.output += output;
        ws.output.component_mul_assign(self.weights.sqrt_q());
        ideal.gemv_tr(T::ONE, &ws.weighted_j, &ws.output, T::ZERO);
        self.factor_normal()?;
        Self::solve_normal(&self.ws, ideal);
        *ideal += preferred;
        if ideal.iter().any(|v| !v.is_finite()) {
            return Err(TickError::Overflow);
        }
        Ok(())
    }

    /// The sequential scheme on the ideal command `q`: start from q, hold violators in order,
    /// redistribute; the answer into `out.command`, the holds into `out.info.saturations`.
    fn sequential(
        &mut self,
        jacobian: &OMatrix<T, M, N>,
        q: &OVector<T, N>,
        bounds: &Bounds<N, T>,
        out: &mut Draft<N, T>,
    ) -> Result<Solved, TickError> {
        self.ws.held.fill(false);
        // The paper's q* is a supplement to the *ideal* command: start from q, hold violators.
        self.ws.desired.copy_from(q);
        let previous = core::mem::take(&mut self.previous_order);
        let settings = self.settings;
        let tick = Problem::ideal(jacobian, q, bounds);
        let result = run_sequential(self, &tick, &settings, &previous, &mut out.saturations);
        self.previous_order = previous;
        let stages = result?;
        self.pending_order.clear();
        self.pending_order.extend(out.saturations.iter().map(|s| s.actuator));
        out.command.copy_from(&self.ws.desired);
        Ok(Solved::exact(stages))
    }
}

/// The linear algebra of one implementation of the sequential scheme (fixed-size nalgebra,
/// faer for large n); [`run_sequential`] is the scheme itself, the same for all.
pub trait SequentialBackend<M: Dim, N: Dim, T: Real = f64>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    /// The command being built (actuator units) and which actuators are held, both of length n.
    fn state(&mut self) -> (&mut [T], &mut [bool]);

    /// Form H = JᵀQJ + R for this tick and factor it: called once, on the first saturation, so
    /// ticks without one pay for neither.
    fn factor(&mut self, problem: &Problem<'_, M, N, T>) -> Result<(), TickError>;

    /// Redistribute the unmet demand `delta` of actuator `i`, just held at stage `stage`, over
    /// the actuators still free (one column of eq. 3); `saturations` lists the holds so far,
    /// `i`'s last.
    fn redistribute(&mut self, i: usize, delta: T, stage: usize, saturations: &[Saturation<T>]);
}

/// The paper's sequential scheme over `backend`, whose command starts at the ideal one: hold
/// the next actuator outside its box in the order of `settings` (the previous tick's order
/// first, `previous_order`, then by overshoot), redistribute its demand, until every actuator
/// is inside its box or held. Fills `saturations` in order of holding (the next tick's
/// `previous_order`) and returns the number of columns computed.
pub fn run_sequential<M: Dim, N: Dim, T: Real, B: SequentialBackend<M, N, T>>(
    backend: &mut B,
    problem: &Problem<'_, M, N, T>,
    settings: &WindupSettings<T>,
    previous_order: &[usize],
    saturations: &mut Vec<Saturation<T>>,
) -> Result<usize, TickError>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    let b = problem.bounds;
    let n = b.len();
    saturations.clear();
    let mut stages = 0;
    let mut cursor = 0;
    let mut factored = false;
    loop {
        let selection = Selection {
            order: settings.order,
            previous_order,
            tolerance: settings.boundary_tolerance,
            lower: b.lower.as_slice(),
            upper: b.upper.as_slice(),
        };
        let next = {
            let (desired, held) = backend.state();
            selection.next(desired, held, &mut cursor)
        };
        let Some((i, side)) = next else { break };
        if !factored {
            backend.factor(problem)?;
            factored = true;
        }
        let delta = {
            let (desired, held) = backend.state();
            hold_at_bound(b, i, side, desired, held, saturations)
        };
        if saturations.len() == n {
            break;
        }
        backend.redistribute(i, delta, stages, saturations);
        stages += 1;
    }
    Ok(stages)
}

/// Hold actuator `i` at the `side` bound of its box: set `desired[i]` to the bound, mark it held,
/// record the saturation, and return the demand δ = desired − bound it leaves to redistribute
/// (the paper's Δq, [`Saturation::redistributed`]).
fn hold_at_bound<N: Dim, T: Real>(
    bounds: &Bounds<N, T>,
    i: usize,
    side: Side,
    desired: &mut [T],
    held: &mut [bool],
    saturations: &mut Vec<Saturation<T>>,
) -> T
where
    DefaultAllocator: Allocator<N>,
{
    let mut s = Saturation::new(i, side);
    let bound = bounds.side(i, side).0;
    let delta = desired[i] - bound;
    s.redistributed = Some(delta);
    desired[i] = bound;
    held[i] = true;
    saturations.push(s);
    delta
}

/// The redistribution order of the sequential scheme, on plain slices.
#[derive(Debug, Clone, Copy)]
struct Selection<'a, T> {
    /// Order policy.
    order: OrderPolicy,
    /// The previous tick's saturation order (0-based indices).
    previous_order: &'a [usize],
    /// How far outside its box a command may lie before it counts (actuator units).
    tolerance: T,
    /// Lower bounds.
    lower: &'a [T],
    /// Upper bounds.
    upper: &'a [T],
}

impl<T: Real> Selection<'_, T> {
    fn side_of(&self, i: usize, x: T) -> Option<Side> {
        if x > self.upper[i] + self.tolerance {
            Some(Side::Upper)
        } else if x < self.lower[i] - self.tolerance {
            Some(Side::Lower)
        } else {
            None
        }
    }

    /// The next actuator to hold given the commands built so far (`desired`) and who is held:
    /// under [`OrderPolicy::Stable`] the previous tick's saturated actuators first, in their order
    /// (`prev_cursor` walks that list and starts at 0 each tick); then the free actuator with the
    /// largest overshoot.
    fn next(&self, desired: &[T], held: &[bool], prev_cursor: &mut usize) -> Option<(usize, Side)> {
        if self.order == OrderPolicy::Stable {
            while *prev_cursor < self.previous_order.len() {
                let i = self.previous_order[*prev_cursor];
                *prev_cursor += 1;
                if i < desired.len() && !held[i] {
                    if let Some(side) = self.side_of(i, desired[i]) {
                        return Some((i, side));
                    }
                }
            }
        }
        let mut best: Option<(usize, Side, T)> = None;
        for (i, &x) in desired.iter().enumerate() {
            if held[i] {
                continue;
            }
            if let Some(side) = self.side_of(i, x) {
                let over = if side == Side::Upper {
                    x - self.upper[i]
                } else {
                    self.lower[i] - x
                };
                if best.is_none_or(|(_, _, o)| over > o) {
                    best = Some((i, side, over));
                }
            }
        }
        best.map(|(i, side, _)| (i, side))
    }
}

impl<M: Dim, N: Dim, T: Real> SequentialBackend<M, N, T> for WindupFeedback<M, N, T>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N, N> + Allocator<N> + Allocator<M>,
{
    fn state(&mut self) -> (&mut [T], &mut [bool]) {
        (self.ws.desired.as_mut_slice(), self.ws.held.as_mut_slice())
    }

    fn factor(&mut self, problem: &Problem<'_, M, N, T>) -> Result<(), TickError> {
        self.form_normal(problem.jacobian);
        self.factor_normal()
    }

    fn redistribute(&mut self, i: usize, delta: T, stage: usize, saturations: &[Saturation<T>]) {
        WindupFeedback::redistribute(self, i, delta, stage, saturations);
    }
}

impl<M: Dim, N: Dim, T: Real> ControlAllocator<M, N, T> for WindupFeedback<M, N, T>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N, N> + Allocator<N> + Allocator<M>,
{
    /// The paper's form as the paper does it; the control-allocation form through its
    /// unconstrained optimum as the ideal command, reported in that form.
    fn solve_raw(&mut self, problem: &Problem<'_, M, N, T>, draft: &mut Draft<N, T>) -> Result<Solved, TickError> {
        self.with_ideal(problem, |s, q| s.sequential(problem.jacobian, q, problem.bounds, draft))
    }

    fn commit(&mut self) {
        core::mem::swap(&mut self.previous_order, &mut self.pending_order);
    }

    fn weights(&self) -> Option<&Weights<M, N, T>> {
        Some(&self.weights)
    }

    fn boundary_tolerance(&self) -> T {
        self.settings.boundary_tolerance
    }

    fn reset(&mut self) {
        self.previous_order.clear();
    }

    fn name(&self) -> &'static str {
        "windup"
    }
}

/// The one-shot masked gain: eq. (3) applied once with *every* actuator whose ideal command is
/// outside its box held at its nearest bound, then clamped into the box.
///
/// Cheaper than [`WindupFeedback`] (at most one solve) but blind to overflow: an actuator pushed
/// out of its box by the supplement is simply clipped, so the result can be worse than the
/// sequential scheme. Provided for comparison (`"method": "masked"` in `windup solve`).
#[derive(Debug, Clone)]
pub struct MaskedGain<M: Dim, N: Dim>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N, N> + Allocator<N> + Allocator<M>,
{
    inner: WindupFeedback<M, N>,
    held: Vec<(usize, Side)>,
}

impl<M: Dim, N: Dim> MaskedGain<M, N>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N, N> + Allocator<N> + Allocator<M>,
{
    /// Build with the weights Q and R.
    pub fn new(weights: Weights<M, N>) -> Self {
        let n = weights.actuators();
        Self {
            inner: WindupFeedback::new(weights, WindupSettings::default()),
            held: Vec::with_capacity(n),
        }
    }
}

/// One tick of the masked gain on the ideal command `q`: every actuator whose ideal command is
/// outside its box held at its nearest bound, eq. (3) once, then what the supplement pushed out
/// of the box clipped (no second column: that is the point).
fn masked_tick<M: Dim, N: Dim>(
    inner: &mut WindupFeedback<M, N>,
    held: &mut Vec<(usize, Side)>,
    problem: &Problem<'_, M, N>,
    q: &OVector<f64, N>,
    out: &mut Draft<N>,
) -> Result<Solved, TickError>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N, N> + Allocator<N> + Allocator<M>,
{
    held.clear();
    let b = problem.bounds;
    for i in 0..q.len() {
        let e = b.excess(i, q[i]);
        if e > 0.0 {
            held.push((i, Side::Upper));
        } else if e < 0.0 {
            held.push((i, Side::Lower));
        }
    }
    let stages = inner.closed_form(problem.jacobian, q, b, held)?;
    b.clamp_into(&inner.ws.desired, &mut out.command);
    for &(i, side) in held.iter() {
        let mut s = Saturation::new(i, side);
        s.redistributed = Some(q[i] - b.side(i, side).0);
        out.saturations.push(s);
    }
    for i in 0..q.len() {
        let x = inner.ws.desired[i];
        if !inner.ws.held[i] && b.excess(i, x) != 0.0 {
            let side = if x > b.upper[i] { Side::Upper } else { Side::Lower };
            out.saturations.push(Saturation::new(i, side));
        }
    }
    Ok(Solved::exact(stages))
}

impl<M: Dim, N: Dim> ControlAllocator<M, N> for MaskedGain<M, N>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N, N> + Allocator<N> + Allocator<M>,
{
    /// As [`WindupFeedback`]'s: the control-allocation form through its unconstrained optimum as
    /// the ideal command.
    fn solve_raw(&mut self, problem: &Problem<'_, M, N>, out: &mut Draft<N>) -> Result<Solved, TickError> {
        let mut held = core::mem::take(&mut self.held);
        let result = self
            .inner
            .with_ideal(problem, |s, q| masked_tick(s, &mut held, problem, q, out));
        self.held = held;
        result
    }

    fn weights(&self) -> Option<&Weights<M, N>> {
        Some(&self.inner.weights)
    }

    fn name(&self) -> &'static str {
        "masked"
    }
}
