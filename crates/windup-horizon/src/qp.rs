//! The horizon QP and its structured exact solver.
//!
//! Over h planned ticks t = 0..h−1 with commands u_t (n actuators each):
//!
//! ```text
//! minimise   Σ_t ½ u_tᵀ H_t u_t + g_tᵀ u_t                       (H_t = J_tᵀ Q J_t + R, block diagonal)
//! subject to lo_t ≤ u_t ≤ hi_t                                    (box of each planned tick)
//!            |u_t − u_{t−1}| ≤ ρ        t ≥ 1                     (rate: ρ = rate·dt)
//!            |u_t − 2u_{t−1} + u_{t−2}| ≤ α   t ≥ 1, u_{−1} = p   (acceleration: α = accel·dt²)
//! ```
//!
//! The tick-0 box is the tick's own (it already holds the rate and acceleration limits from the
//! applied command p); the difference constraints couple consecutive planned ticks of one
//! actuator only. The solver is a primal active-set method in range-space form: for a working
//! set W of constraint rows C_W (each row touches one actuator at ≤ 3 consecutive ticks),
//!
//! ```text
//! (C_W H⁻¹ C_Wᵀ) λ = C_W x_u − b_W,    x = x_u − H⁻¹ C_Wᵀ λ,    x_u = −H⁻¹ g
//! ```
//!
//! With W sorted by tick, C_W H⁻¹ C_Wᵀ is banded (rows more than 1 tick apart, 2 with an
//! acceleration limit, do not meet), so its envelope Cholesky factor costs O(|W|·band²) and a
//! row added or dropped at position p refactors only rows ≥ p. The method starts from a feasible
//! point (the shifted previous plan, projected) and stays feasible, so it never adds a row that
//! depends on W, and it ends at the exact optimum (x solved from the final W, up to round-off).
//! A cold solve (no previous working set) without acceleration rows first runs a few
//! primal–dual active-set rounds, every row's membership decided at once from the multipliers
//! and the violations, to propose one: changing W one row at a time from a poor start costs as
//! many refactorings as rows change, which grows with the horizon.
//! Storage is sized once for the largest horizon: a solve allocates nothing.

use nalgebra::{allocator::Allocator, DefaultAllocator, Dim, OMatrix};

use windup_core::{SetupError, TickError, RANK_TOLERANCE};

/// Kinds of constraint rows (the middle digit of a row id).
const BOX: usize = 0;
const RATE: usize = 1;
const ACCEL: usize = 2;
const KINDS: usize = 3;

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct QpOutcome {
    /// Active-set iterations (equality-constrained solves).
    pub iterations: usize,
    /// Whether the optimality conditions hold (false: iteration cap or a numerically dependent
    /// row; the iterate is still feasible).
    pub converged: bool,
    /// Rows of the working set at the end.
    pub active: usize,
    /// How far the answer lies past its worst row, the ones set aside as dependent included
    /// (actuator units; round-off of the solves).
    pub max_violation: f64,
    /// Rows set aside as dependent on the working set when they would have entered it.
    pub dependent: usize,
}

/// The most primal–dual rounds a cold solve takes before its primal active set.
const PRIMAL_DUAL_ROUNDS: usize = 8;

/// The most steps of refinement of each equality-constrained solve on W's rows (fewer when the
/// rows already hold to round-off).
const REFINEMENTS: usize = 2;

/// How far past its row a solution may lie and still keep it (relative to 1 + |bound|): the
/// round-off of the range-space solves, whose factor carries the conditioning of H. (With R of
/// 1e-6 on a zero column of J, a rate row holds to about 2e-9 after two refinements.)
const ROW_TOLERANCE: f64 = 1e-8;

/// One constraint row: coefficients on up to three consecutive ticks of one actuator (ascending),
/// as `row·x ≤ bound` (a lower side is stored negated).
#[derive(Debug, Clone, Copy, Default)]
struct Row {
    i: usize,
    ticks: [usize; 3],
    coef: [f64; 3],
    len: usize,
    bound: f64,
}

impl Row {
    /// The row as a dense vector over ticks `first..first + v.len()` of its actuator.
    fn write_dense(&self, first: usize, v: &mut [f64]) {
        v.fill(0.0);
        for e in 0..self.len {
            v[self.ticks[e] - first] += self.coef[e];
        }
    }

    fn dot(&self, n: usize, v: &[f64]) -> f64 {
        let mut s = 0.0;
        for e in 0..self.len {
            s += self.coef[e] * v[self.ticks[e] * n + self.i];
        }
        s
    }
}

/// Both sides of one row: `lo ≤ coef·u ≤ hi` over up to three ticks of actuator `i`.
#[derive(Debug, Clone, Copy)]
struct Pair {
    i: usize,
    ticks: [usize; 3],
    coef: [f64; 3],
    len: usize,
    lo: f64,
    hi: f64,
}

impl Pair {
    /// coef·v (v tick-major over n actuators).
    #[inline(always)]
    fn value(&self, n: usize, v: &[f64]) -> f64 {
        (0..self.len)
            .map(|e| self.coef[e] * v[self.ticks[e] * n + self.i])
            .sum()
    }
}

/// The horizon QP's data and workspace (see the [module docs](self)), for up to `capacity`
/// planned ticks of n actuators.
#[derive(Debug, Clone)]
pub struct BandedQp<N: Dim>
where
    DefaultAllocator: Allocator<N, N>,
{
    n: usize,
    capacity: usize,
    h: usize,
    /// H_t per planned tick.
    hess: Vec<OMatrix<f64, N, N>>,
    /// The Cholesky factor L_t of each H_t (lower triangle), and H_t⁻¹ as the inner products of
    /// L_t⁻¹'s columns: C_W·H⁻¹·C_Wᵀ is the Gram matrix of L⁻¹·C_Wᵀ, never formed from an
    /// inverse of H. (`linv` is L_t⁻¹'s scratch.)
    lfac: Vec<OMatrix<f64, N, N>>,
    hinv: Vec<OMatrix<f64, N, N>>,
    linv: OMatrix<f64, N, N>,
    /// The rows of one actuator over the ticks (scratch of the rank test, h entries each).
    chain: Vec<f64>,
    /// g (flat, tick-major: index t·n + i), and the boxes.
    g: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// ρ = rate·dt per actuator (+∞: none).
    rate_step: Vec<f64>,
    /// α = accel·dt² per actuator, when an acceleration limit is configured.
    accel_step: Option<Vec<f64>>,
    /// The applied command before tick 0 (for the tick-1 acceleration row).
    before: Vec<f64>,
    /// Rows switched off for this solve (difference rows the projection could not meet).
    off: Vec<bool>,
    x: Vec<f64>,
    xu: Vec<f64>,
    xeq: Vec<f64>,
    p: Vec<f64>,
    w: Vec<f64>,
    /// Working set: row ids, sorted (tick-major), and their rows (made with the factor: valid
    /// wherever it is).
    work: Vec<usize>,
    work_rows: Vec<Row>,
    in_work: Vec<bool>,
    /// Rows found dependent on W (ignored until W loses a row), and their list.
    skip: Vec<bool>,
    skipped: Vec<usize>,
    /// The next working set of a primal–dual round (row ids, sorted), and the projected start
    /// the rounds began from.
    next_work: Vec<usize>,
    start: Vec<f64>,
    lambda: Vec<f64>,
    y: Vec<f64>,
    /// Envelope Cholesky factor of C_W H⁻¹ C_Wᵀ, row-major with stride `capacity·n`.
    chol: Vec<f64>,
    first: Vec<usize>,
    max_iterations: usize,
}

impl<N: Dim> BandedQp<N>
where
    DefaultAllocator: Allocator<N, N>,
{
    /// Storage for up to `capacity` planned ticks of `n` actuators (`Const::<K>` or `Dyn(k)`),
    /// with or without acceleration rows.
    pub fn new(n: N, capacity: usize, acceleration: bool) -> Result<Self, SetupError> {
        SetupError::at_least_one("horizon", capacity, "must be at least 1 tick")?;
        SetupError::at_least_one("actuators", n.value(), "must be at least 1")?;
        let k = n.value();
        let vars = k * capacity;
        let rows = vars * KINDS * 2;
        Ok(Self {
            n: k,
            capacity,
            h: capacity,
            hess: vec![OMatrix::identity_generic(n, n); capacity],
            lfac: vec![OMatrix::identity_generic(n, n); capacity],
            hinv: vec![OMatrix::identity_generic(n, n); capacity],
            linv: OMatrix::identity_generic(n, n),
            chain: vec![0.0; (capacity + 1) * capacity],
            g: vec![0.0; vars],
            lo: vec![f64::NEG_INFINITY; vars],
            hi: vec![f64::INFINITY; vars],
            rate_step: vec![f64::INFINITY; k],
            accel_step: acceleration.then(|| vec![f64::INFINITY; k]),
            before: vec![0.0; k],
            off: vec![false; vars * KINDS],
            x: vec![0.0; vars],
            xu: vec![0.0; vars],
            xeq: vec![0.0; vars],
            p: vec![0.0; vars],
            w: vec![0.0; vars],
            work: Vec::with_capacity(vars),
            work_rows: Vec::with_capacity(vars),
            in_work: vec![false; rows],
            skip: vec![false; rows],
            skipped: Vec::with_capacity(rows),
            next_work: Vec::with_capacity(rows),
            start: vec![0.0; vars],
            lambda: vec![0.0; vars],
            y: vec![0.0; vars],
            chol: vec![0.0; vars * vars],
            first: vec![0; vars],
            max_iterations: 20 * vars.max(10),
        })
    }

    /// Actuators n.
    pub fn actuators(&self) -> usize {
        self.n
    }

    /// The largest horizon.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The horizon of the current problem.
    pub fn horizon(&self) -> usize {
        self.h
    }

    /// Set the horizon h (1..=capacity) of the next problem.
    pub fn set_horizon(&mut self, h: usize) {
        self.h = h.clamp(1, self.capacity);
    }

    /// Cap on active-set iterations per solve.
    pub fn set_max_iterations(&mut self, max_iterations: usize) {
        self.max_iterations = max_iterations.max(1);
    }

    /// ρ = rate·dt per actuator (actuator units per tick; +∞ for none).
    pub fn rate_step_mut(&mut self) -> &mut [f64] {
        &mut self.rate_step
    }

    /// α = accel·dt² per actuator (actuator units per tick²), if configured.
    pub fn accel_step_mut(&mut self) -> Option<&mut [f64]> {
        self.accel_step.as_deref_mut()
    }

    /// The applied command before tick 0 (actuator units).
    pub fn before_mut(&mut self) -> &mut [f64] {
        &mut self.before
    }

    /// H_t (n × n, symmetric positive definite) of planned tick `t`.
    pub fn hessian_mut(&mut self, t: usize) -> &mut OMatrix<f64, N, N> {
        &mut self.hess[t]
    }

    /// H_t of planned tick `t`.
    pub fn hessian(&self, t: usize) -> &OMatrix<f64, N, N> {
        &self.hess[t]
    }

    /// g_t of planned tick `t`.
    pub fn gradient_mut(&mut self, t: usize) -> &mut [f64] {
        let n = self.n;
        &mut self.g[t * n..(t + 1) * n]
    }

    /// g_t of planned tick `t`.
    pub fn gradient(&self, t: usize) -> &[f64] {
        &self.g[t * self.n..(t + 1) * self.n]
    }

    /// The box (lower, upper) of planned tick `t`.
    pub fn bounds(&self, t: usize) -> (&[f64], &[f64]) {
        let n = self.n;
        (&self.lo[t * n..(t + 1) * n], &self.hi[t * n..(t + 1) * n])
    }

    /// ρ = rate·dt per actuator.
    pub fn rate_step(&self) -> &[f64] {
        &self.rate_step
    }

    /// The box (lower, upper) of planned tick `t` (actuator units).
    pub fn box_mut(&mut self, t: usize) -> (&mut [f64], &mut [f64]) {
        let n = self.n;
        (&mut self.lo[t * n..(t + 1) * n], &mut self.hi[t * n..(t + 1) * n])
    }

    /// The solution (flat, tick-major: entry t·n + i), h·n entries.
    pub fn solution(&self) -> &[f64] {
        &self.x[..self.h * self.n]
    }

    /// The planned command of tick `t`.
    pub fn command(&self, t: usize) -> &[f64] {
        &self.x[t * self.n..(t + 1) * self.n]
    }

    /// Difference rows switched off by the last [`BandedQp::project`] because no command could
    /// meet them (acceleration rows near a position stop): 0 for a feasible plan.
    pub fn rows_off(&self) -> usize {
        self.off[..self.h * self.n * KINDS].iter().filter(|o| **o).count()
    }

    /// The objective Σ ½ u_tᵀ H_t u_t + g_tᵀ u_t at the solution (no constant).
    pub fn objective(&self) -> f64 {
        let n = self.n;
        let mut s = 0.0;
        for t in 0..self.h {
            let x = &self.x[t * n..(t + 1) * n];
            for a in 0..n {
                let hx: f64 = x.iter().enumerate().map(|(b, xb)| self.hess[t][(a, b)] * xb).sum();
                s += 0.5 * x[a] * hx + self.g[t * n + a] * x[a];
            }
        }
        s
    }

    /// The row of id `id`, or `None` when it does not exist in this problem (a difference row at
    /// tick 0, an unconfigured limit, an infinite side, a row switched off).
    fn row(&self, id: usize) -> Option<Row> {
        let rest = id / 2;
        let ti = rest / KINDS;
        self.row_at(ti / self.n, ti % self.n, rest % KINDS, id % 2 == 1)
    }

    /// The row of actuator i at tick t of `kind`, its upper side or its lower: [`BandedQp::row`]
    /// without decoding an id (id = ((t·n + i)·KINDS + kind)·2 + upper).
    #[inline]
    fn row_at(&self, t: usize, i: usize, kind: usize, upper: bool) -> Option<Row> {
        let Pair {
            ticks,
            coef,
            len,
            lo,
            hi,
            ..
        } = self.pair(t, i, kind)?;
        let bound = if upper { hi } else { -lo };
        if !bound.is_finite() {
            return None;
        }
        let mut row = Row {
            i,
            ticks,
            coef,
            len,
            bound,
        };
        if !upper {
            for c in &mut row.coef[..len] {
                *c = -*c;
            }
        }
        Some(row)
    }

    /// Every pair of rows that exists, in id order: `f(lower side's id, pair)` (the upper side's
    /// id is one more).
    #[inline(always)]
    fn for_each_pair(&self, mut f: impl FnMut(usize, Pair)) {
        let mut low = 0;
        for t in 0..self.h {
            for i in 0..self.n {
                for kind in 0..KINDS {
                    if let Some(pair) = self.pair(t, i, kind) {
                        f(low, pair);
                    }
                    low += 2;
                }
            }
        }
    }

    /// Both sides of the rows of actuator i at tick t of `kind`; `None` when the pair does not
    /// exist in this problem.
    #[inline(always)]
    fn pair(&self, t: usize, i: usize, kind: usize) -> Option<Pair> {
        let ti = t * self.n + i;
        if t >= self.h || self.off[ti * KINDS + kind] {
            return None;
        }
        let (ticks, coef, len, lo, hi) = match kind {
            BOX => ([t, 0, 0], [1.0, 0.0, 0.0], 1, self.lo[ti], self.hi[ti]),
            RATE if t >= 1 => {
                let r = self.rate_step[i];
                ([t - 1, t, 0], [-1.0, 1.0, 0.0], 2, -r, r)
            }
            ACCEL if t >= 1 => {
                let a = self.accel_step.as_ref()?[i];
                if t == 1 {
                    // u_1 − 2u_0 + p: the applied command p is a constant.
                    let p = self.before[i];
                    ([0, 1, 0], [-2.0, 1.0, 0.0], 2, -a - p, a - p)
                } else {
                    ([t - 2, t - 1, t], [1.0, -2.0, 1.0], 3, -a, a)
                }
            }
            _ => return None,
        };
        Some(Pair {
            i,
            ticks,
            coef,
            len,
            lo,
            hi,
        })
    }

    /// The last tick a row id touches (its sort key).
    fn tick_of(&self, id: usize) -> usize {
        id / (2 * KINDS * self.n)
    }

    /// Make `guess` (h·n, tick-major) feasible, actuator by actuator, tick by tick: clamp into
    /// each tick's box intersected with the rate and acceleration intervals from the ticks
    /// before. Where that intersection is empty (an acceleration row against a position stop)
    /// the acceleration row, then the rate row, of that tick is switched off for this solve
    /// ([`BandedQp::rows_off`]). The result becomes the start of [`BandedQp::solve`].
    pub fn project(&mut self, guess: &[f64]) {
        let (n, h) = (self.n, self.h);
        self.off[..h * n * KINDS].fill(false);
        for i in 0..n {
            for t in 0..h {
                let k = t * n + i;
                let (mut lo, mut hi) = (self.lo[k], self.hi[k]);
                let eps = ROW_TOLERANCE * (1.0 + self.x[k.saturating_sub(n)].abs());
                if t >= 1 {
                    let prev = self.x[k - n];
                    let r = self.rate_step[i];
                    let (rlo, rhi) = (prev - r, prev + r);
                    let (mut dlo, mut dhi) = (rlo, rhi);
                    if let Some(acc) = &self.accel_step {
                        let before = if t >= 2 { self.x[k - 2 * n] } else { self.before[i] };
                        let centre = 2.0 * prev - before;
                        let (alo, ahi) = (centre - acc[i], centre + acc[i]);
                        if alo.max(dlo).max(lo) <= ahi.min(dhi).min(hi) + eps {
                            (dlo, dhi) = (alo.max(dlo), ahi.min(dhi));
                        } else {
                            self.off[k * KINDS + ACCEL] = true;
                        }
                    }
                    if dlo.max(lo) <= dhi.min(hi) + eps {
                        (lo, hi) = (dlo.max(lo), dhi.min(hi));
                    } else {
                        self.off[k * KINDS + RATE] = true;
                    }
                }
                // An interval empty by round-off only (a start that already keeps every row
                // with equality) is its one point.
                self.x[k] = guess[k].max(lo).min(hi.max(lo));
            }
        }
    }

    /// Solve from the projected start ([`BandedQp::project`]), with the rows of `warm` (ids from
    /// [`BandedQp::shifted_working_set`]) that are active at the start as the first working set,
    /// and without acceleration rows the last tick's rows active at the start.
    /// With no warm rows (a cold solve) the first working set is proposed by primal–dual rounds
    /// (from every row active at the start; see `primal_dual_rounds`): their plan is projected
    /// and the rows it meets start the primal active set. With acceleration rows a cold solve
    /// starts from an empty working set.
    ///
    /// Each H_t is factored (Cholesky); a row that depends on the working set's rows is set aside
    /// (the rank rule below) and checked at the end; the method ends, by the standard argument,
    /// because a full step lowers the cost strictly and Bland's rule (the lowest row id enters
    /// and leaves) decides every step that does not move, so no working set repeats.
    ///
    /// **The rank rule.** A row depends on the working set when its remainder, after the rows of
    /// the same actuator in W are projected out (the rows of different actuators are
    /// orthogonal), is at most [`windup_core::RANK_TOLERANCE`] times its norm: the rows' own
    /// singular values, as for the prioritised allocator's levels, not a pivot of
    /// C_W·H⁻¹·C_Wᵀ, which would square them and carry H's conditioning.
    pub fn solve(&mut self, warm: &[usize]) -> Result<QpOutcome, TickError> {
        let (n, h) = (self.n, self.h);
        let vars = n * h;
        for t in 0..h {
            if !cholesky(&self.hess[t], &mut self.lfac[t], &mut self.linv) {
                return Err(TickError::PlanNotPositiveDefinite { tick: t });
            }
            let (z, hinv) = (&self.linv, &mut self.hinv[t]);
            for a in 0..n {
                for b in 0..n {
                    hinv[(a, b)] = (a.max(b)..n).map(|k| z[(k, a)] * z[(k, b)]).sum();
                }
            }
        }
        self.xu[..vars].copy_from_slice(&self.g[..vars]);
        self.mul_hinv(true);
        for id in self.work.drain(..) {
            self.in_work[id] = false;
        }
        let mut outcome = QpOutcome::default();
        // With acceleration rows a cold solve starts from an empty working set: the projection's
        // forward pass brakes on acceleration rows that the answer mostly releases (on the
        // shipped acceleration scenario, 48 iterations from nothing, 140 from the rows met).
        let guessed = warm.is_empty() && self.accel_step.is_none();
        if guessed || !warm.is_empty() {
            self.seed(warm);
        }
        self.factor_guarded(0, &mut outcome);
        // (Not when the projection had to switch rows off: a start from another plan could
        // switch off others.)
        if guessed && self.rows_off() == 0 && self.primal_dual_rounds(&mut outcome) {
            // Start again from their plan, made feasible, and the rows it meets; from the first
            // start if that plan cannot be made feasible with every row on.
            self.start[..vars].copy_from_slice(&self.x[..vars]);
            let plan = core::mem::take(&mut self.xeq);
            self.project(&plan);
            self.xeq = plan;
            if self.rows_off() > 0 {
                let start = core::mem::take(&mut self.start);
                self.project(&start);
                self.start = start;
            }
            for id in self.work.drain(..) {
                self.in_work[id] = false;
            }
            self.seed(&[]);
            self.factor_guarded(0, &mut outcome);
        }
        self.clear_skips();
        // Bland's rule while the steps do not move.
        let mut stalled = false;
        while outcome.iterations < self.max_iterations {
            outcome.iterations += 1;
            self.equality_solve();
            for k in 0..vars {
                self.p[k] = self.xeq[k] - self.x[k];
            }
            // Ratio test over the rows not in W (the lowest id on a tie).
            let (mut alpha, mut block) = (1.0, None);
            let scale = self.p[..vars].iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let size = self.x[..vars].iter().fold(1.0f64, |m, v| m.max(v.abs()));
            // A step of round-off size is no step: its ratio test would block on noise.
            if scale > 1e-14 * size {
                // Rows in id order (the lowest id wins a tie), by pairs: the two sides of a pair
                // move by ±(coef·p), so at most one of them can block.
                let (p, x, in_work, skip) = (&self.p, &self.x, &self.in_work, &self.skip);
                self.for_each_pair(|low, pair| {
                    let d = pair.value(n, p);
                    let (id, rp, bound, sign) = if d > 0.0 {
                        (low + 1, d, pair.hi, 1.0)
                    } else {
                        (low, -d, -pair.lo, -1.0)
                    };
                    if rp <= 1e-14 * scale || !bound.is_finite() || in_work[id] || skip[id] {
                        return;
                    }
                    let slack = (bound - sign * pair.value(n, x)).max(0.0);
                    if slack < alpha * rp {
                        alpha = slack / rp;
                        block = Some(id);
                    }
                });
            }
            if let Some(id) = block {
                for k in 0..vars {
                    self.x[k] += alpha * self.p[k];
                }
                stalled = alpha == 0.0;
                let row = self.row(id).expect("a blocking row exists");
                if self.depends(&row) {
                    // A combination of W's rows: its value is fixed by them, so it cannot block a
                    // step in W's null space; set aside until W loses a row.
                    self.skip[id] = true;
                    self.skipped.push(id);
                    outcome.dependent += 1;
                    continue;
                }
                let pos = self.work.partition_point(|&w| w < id);
                self.work.insert(pos, id);
                self.in_work[id] = true;
                self.factor_guarded(pos, &mut outcome);
                continue;
            }
            self.x[..vars].copy_from_slice(&self.xeq[..vars]);
            stalled &= scale <= 1e-14 * size;
            // Full step: optimal on W; release a negative multiplier (the most negative, or the
            // lowest row while stalled), if any.
            let big = self.lambda[..self.work.len()]
                .iter()
                .fold(0.0f64, |m, l| m.max(l.abs()));
            let tol = 1e-12 * (1.0 + big);
            let mut release = None;
            let mut most = -tol;
            for (pos, &l) in self.lambda[..self.work.len()].iter().enumerate() {
                if l < most {
                    release = Some(pos);
                    if stalled {
                        break;
                    }
                    most = l;
                }
            }
            match release {
                Some(pos) => {
                    let id = self.work.remove(pos);
                    self.in_work[id] = false;
                    self.factor_guarded(pos, &mut outcome);
                    self.clear_skips();
                }
                None => {
                    outcome.converged = true;
                    break;
                }
            }
        }
        outcome.active = self.work.len();
        // The held box sides exactly, not to the range-space solve's round-off, and every
        // command inside its box (the difference rows keep round-off only).
        for &id in &self.work {
            let rest = id / 2;
            if rest % KINDS == BOX {
                let k = rest / KINDS;
                self.x[k] = if id % 2 == 1 { self.hi[k] } else { self.lo[k] };
            }
        }
        for k in 0..vars {
            self.x[k] = self.x[k].max(self.lo[k]).min(self.hi[k]);
        }
        // The final check: every row, those set aside as dependent included (both sides of a
        // pair at once).
        let (x, mut worst) = (&self.x, outcome.max_violation);
        self.for_each_pair(|_, pair| {
            let (value, lo, hi) = (pair.value(n, x), pair.lo, pair.hi);
            for (over, bound) in [(-value - -lo, -lo), (value - hi, hi)] {
                if bound.is_finite() {
                    worst = worst.max(over / (1.0 + bound.abs()));
                }
            }
        });
        outcome.max_violation = worst;
        outcome.converged &= outcome.max_violation <= ROW_TOLERANCE;
        self.clear_skips();
        Ok(outcome)
    }

    /// The first working set: the rows of `warm` active at the start and, without acceleration
    /// rows, the rows of the last tick active at the start (a shifted working set cannot speak
    /// for that tick); with no warm rows (a cold solve, never with acceleration rows) every row
    /// active at the start. The projection's clamps are most of the answer's working set, which
    /// would otherwise enter one iteration each, by steps of length zero. (Not the last tick's
    /// with acceleration rows: the rows the projection brakes on are mostly released again, and
    /// seeding them costs 8 % more instructions on the `acceleration` scenario at H = 20.) A row
    /// that depends on the rows already taken (both sides of a collapsed box, a rate row between
    /// two held values) is left out: by the graph rule of [`BandedQp::depends`], or with
    /// acceleration rows by Gram–Schmidt against the actuator's rows taken so far, kept
    /// orthonormalised as they are taken.
    fn seed(&mut self, warm: &[usize]) {
        let (n, h) = (self.n, self.h);
        if self.accel_step.is_none() {
            let per_tick = 2 * KINDS * n;
            let first = if warm.is_empty() { 0 } else { h - 1 };
            let every_row = first * per_tick..h * per_tick;
            for id in warm.iter().copied().chain(every_row) {
                if let Some(row) = self.seed_candidate(id) {
                    if !self.depends(&row) {
                        self.take(id);
                    }
                }
            }
            return;
        }
        // With acceleration rows (warm rows only), actuator by actuator: the rows of actuator i
        // taken so far, orthonormalised over the ticks (h entries each), test each candidate
        // once, instead of `depends` orthonormalising its chain again for every row.
        for i in 0..n {
            let mut basis = 0;
            for &id in warm {
                if (id / 2 / KINDS) % n != i {
                    continue;
                }
                if basis == h {
                    // h independent rows span the actuator's ticks: every further one depends.
                    break;
                }
                let Some(row) = self.seed_candidate(id) else { continue };
                let (done, next) = self.chain.split_at_mut(basis * h);
                let v = &mut next[..h];
                row.write_dense(0, v);
                if orthogonalize(v, done, h) > RANK_TOLERANCE {
                    basis += 1;
                    self.take(id);
                }
            }
        }
    }

    /// The row of id `id` when it exists, is not in W and is active at the start.
    fn seed_candidate(&self, id: usize) -> Option<Row> {
        let row = self.row(id)?;
        let active = (row.dot(self.n, &self.x) - row.bound).abs() <= 1e-12 * (1.0 + row.bound.abs());
        (active && !self.in_work[id]).then_some(row)
    }

    /// Put row `id` into W (sorted).
    fn take(&mut self, id: usize) {
        self.in_work[id] = true;
        let pos = self.work.partition_point(|&w| w < id);
        self.work.insert(pos, id);
    }

    /// Primal–dual active-set rounds for a cold start (Hintermüller, Ito and Kunisch's rule):
    /// solve on W, then keep W's rows whose multipliers are positive and add every row the
    /// solution violates, all at once, until W repeats or [`PRIMAL_DUAL_ROUNDS`] have run. The
    /// rounds need not stay feasible or end optimal; they only propose a start, which the
    /// primal active set then makes exact. Returns whether a round ran (`xeq` holds its plan).
    fn primal_dual_rounds(&mut self, outcome: &mut QpOutcome) -> bool {
        let n = self.n;
        let mut ran = false;
        for _ in 0..PRIMAL_DUAL_ROUNDS {
            self.equality_solve();
            outcome.iterations += 1;
            ran = true;
            let big = self.lambda[..self.work.len()]
                .iter()
                .fold(0.0f64, |m, l| m.max(l.abs()));
            let tol = 1e-12 * (1.0 + big);
            let mut next = core::mem::take(&mut self.next_work);
            next.clear();
            let (xeq, work, lambda, mut pos) = (&self.xeq, &self.work, &self.lambda, 0);
            self.for_each_pair(|low, pair| {
                let (value, lo, hi) = (pair.value(n, xeq), pair.lo, pair.hi);
                for (id, over, bound) in [(low, lo - value, lo), (low + 1, value - hi, hi)] {
                    let keep = if work.get(pos) == Some(&id) {
                        pos += 1;
                        lambda[pos - 1] > tol
                    } else {
                        over > 1e-12 * (1.0 + bound.abs())
                    };
                    if keep {
                        next.push(id);
                    }
                }
            });
            self.next_work = next;
            if self.next_work == self.work {
                break;
            }
            for &id in &self.work {
                self.in_work[id] = false;
            }
            core::mem::swap(&mut self.work, &mut self.next_work);
            for &id in &self.work {
                self.in_work[id] = true;
            }
            self.factor_guarded(0, outcome);
        }
        ran
    }

    /// Refactor W from `pos`; a row whose pivot of C_W·H⁻¹·C_Wᵀ is not positive (which the rank
    /// rule leaves to round-off of that matrix) is dropped and counted as dependent.
    fn factor_guarded(&mut self, mut pos: usize, outcome: &mut QpOutcome) {
        while let Err(bad) = self.factor_from(pos) {
            let id = self.work.remove(bad);
            self.in_work[id] = false;
            outcome.dependent += 1;
            pos = bad;
        }
    }

    /// Whether `row` depends on the rows of W of its actuator (see "The rank rule" on
    /// [`BandedQp::solve`]). Without acceleration rows those rows are the edges of a graph on
    /// the actuator's ticks and a ground node (a box row joins its tick to ground, a rate row
    /// two consecutive ticks), and a set of them is dependent exactly when it holds a cycle: the
    /// remainder of such a row over its norm is either zero or at least 1/√(2h) (the matrix-tree
    /// theorem on the Gram determinants), far above [`RANK_TOLERANCE`] for any horizon, so the
    /// graph decides what the remainder would, at the cost of a walk along the rate rows.
    fn depends(&mut self, row: &Row) -> bool {
        if self.accel_step.is_some() {
            return self.depends_numerically(row);
        }
        let (n, h, i) = (self.n, self.h, row.i);
        let held = |t: usize, kind: usize| {
            let id = ((t * n + i) * KINDS + kind) * 2;
            self.in_work[id] || self.in_work[id + 1]
        };
        // Whether the ticks joined to t by W's rate rows include a held box row.
        let grounded = |t: usize| {
            let (mut a, mut b) = (t, t);
            while a >= 1 && held(a, RATE) {
                a -= 1;
            }
            while b + 1 < h && held(b + 1, RATE) {
                b += 1;
            }
            (a..=b).any(|s| held(s, BOX))
        };
        let t = row.ticks[row.len - 1];
        if row.len == 1 {
            grounded(t)
        } else {
            // A rate row: its other side, or two ticks both already tied to ground.
            held(t, RATE) || (grounded(t - 1) && grounded(t))
        }
    }

    /// [`BandedQp::depends`] for any rows: Gram–Schmidt, twice, over W's rows of the actuator
    /// as vectors over the ticks.
    /// Only the rows linked to `row` through overlapping ticks take part, over the window of
    /// ticks they span: the others have no tick in it, so their products with it are exact
    /// zeros and leaving them out changes no bit of the decision.
    fn depends_numerically(&mut self, row: &Row) -> bool {
        let (n, h, i) = (self.n, self.h, row.i);
        let (mut a, mut b) = (row.ticks[0], row.ticks[row.len - 1]);
        // W's rows of actuator i ending at tick t: ids ((t·n + i)·KINDS + kind)·2 + side; a row
        // reaches back at most two ticks, so the ones that can overlap ticks a..=b end in
        // a..=b + 2. Grow the window until no row of W links to it.
        // How far back each kind of row reaches (tick 1's acceleration row: to tick 0).
        let reach: [usize; KINDS] = [0, 1, 2];
        loop {
            let (mut grown_a, mut grown_b) = (a, b);
            for t in a..=(b + 2).min(h - 1) {
                for (kind, &back) in reach.iter().enumerate() {
                    let id = ((t * n + i) * KINDS + kind) * 2;
                    let lo = t.saturating_sub(back);
                    if (self.in_work[id] || self.in_work[id + 1]) && lo <= b {
                        (grown_a, grown_b) = (grown_a.min(lo), grown_b.max(t));
                    }
                }
            }
            if (grown_a, grown_b) == (a, b) {
                break;
            }
            (a, b) = (grown_a, grown_b);
        }
        let len = b - a + 1;
        // Gram–Schmidt over the linked rows in W's order (ascending id).
        let mut basis = 0;
        for t in a..=(b + 2).min(h - 1) {
            for (kind, &back) in reach.iter().enumerate() {
                for side in 0..2 {
                    let id = ((t * n + i) * KINDS + kind) * 2 + side;
                    if !self.in_work[id] || t.saturating_sub(back) > b || basis == len {
                        continue;
                    }
                    let Some(w) = self.row(id) else { continue };
                    let (done, next) = self.chain.split_at_mut(basis * len);
                    let v = &mut next[..len];
                    w.write_dense(a, v);
                    if orthogonalize(v, done, len) > RANK_TOLERANCE {
                        basis += 1;
                    }
                }
            }
        }
        let (done, next) = self.chain.split_at_mut(basis * len);
        let v = &mut next[..len];
        row.write_dense(a, v);
        orthogonalize(v, done, len) <= RANK_TOLERANCE
    }

    /// The final working set (row ids) with the multipliers λ ≥ 0 of its rows, in order.
    pub fn working_set(&self) -> (&[usize], &[f64]) {
        (&self.work, &self.lambda[..self.work.len()])
    }

    /// The box side (actuator, upper?) of a row id when it is a tick-0 box row.
    pub fn tick0_box(&self, id: usize) -> Option<(usize, bool)> {
        let rest = id / 2;
        (rest % KINDS == BOX && self.tick_of(id) == 0).then(|| ((rest / KINDS) % self.n, id % 2 == 1))
    }

    /// The working set shifted one tick earlier, for the next tick's warm start: rows that
    /// touched tick 0 (now the applied command) dropped, the rest moved from t to t − 1. Writes
    /// into `out` (cleared; no allocation once it has capacity h·n).
    pub fn shifted_working_set(&self, out: &mut Vec<usize>) {
        out.clear();
        let per_tick = 2 * KINDS * self.n;
        for &id in &self.work {
            let kind = (id / 2) % KINDS;
            let t = self.tick_of(id);
            let earliest = match kind {
                BOX => t,
                RATE => t.saturating_sub(1),
                _ => t.saturating_sub(2),
            };
            if earliest >= 1 {
                out.push(id - per_tick);
            }
        }
    }

    fn clear_skips(&mut self) {
        for id in self.skipped.drain(..) {
            self.skip[id] = false;
        }
    }

    /// `xu` ← −H⁻¹·`xu` (with `negate`) or `xeq` ← `xu` − H⁻¹·`w`, tick by tick through the
    /// Cholesky factors: two triangular solves per block.
    fn mul_hinv(&mut self, negate: bool) {
        let n = self.n;
        for t in 0..self.h {
            let l = &self.lfac[t];
            let v = if negate {
                &mut self.xu[t * n..(t + 1) * n]
            } else {
                &mut self.w[t * n..(t + 1) * n]
            };
            for a in 0..n {
                let s = (0..a).fold(v[a], |s, b| s - l[(a, b)] * v[b]);
                v[a] = s / l[(a, a)];
            }
            for a in (0..n).rev() {
                let s = (a + 1..n).fold(v[a], |s, b| s - l[(b, a)] * v[b]);
                v[a] = s / l[(a, a)];
            }
            if negate {
                for x in v.iter_mut() {
                    *x = -*x;
                }
            } else {
                for a in 0..n {
                    self.xeq[t * n + a] = self.xu[t * n + a] - self.w[t * n + a];
                }
            }
        }
    }

    /// Entry (r, s) of C_W H⁻¹ C_Wᵀ for two rows: on a shared tick t, H_t⁻¹'s entry (i, j).
    fn m_entry(&self, r: &Row, s: &Row) -> f64 {
        // A row's ticks are consecutive and ascending: the shared ones are one range.
        let (r0, s0) = (r.ticks[0], s.ticks[0]);
        let last = (r0 + r.len).min(s0 + s.len);
        (r0.max(s0)..last)
            .map(|t| r.coef[t - r0] * s.coef[t - s0] * self.hinv[t][(r.i, s.i)])
            .sum()
    }

    /// Refactor rows ≥ `from` of the envelope Cholesky factor of C_W H⁻¹ C_Wᵀ. `Err(pos)`: the
    /// row at `pos` depends (numerically) on the rows before it.
    fn factor_from(&mut self, from: usize) -> Result<(), usize> {
        let n = self.n;
        let stride = self.capacity * n;
        let span = if self.accel_step.is_some() { 2 } else { 1 };
        self.work_rows.truncate(from);
        for r in from..self.work.len() {
            // More rows than variables: dependent, whatever round-off says.
            if r >= n * self.h {
                return Err(r);
            }
            let id_r = self.work[r];
            let row_r = self.row(id_r).expect("working rows exist");
            self.work_rows.push(row_r);
            let t_r = self.tick_of(id_r);
            let lo_tick = t_r.saturating_sub(span);
            let f = self.work.partition_point(|&w| self.tick_of(w) < lo_tick);
            self.first[r] = f;
            for j in f..=r {
                let mut s = self.m_entry(&row_r, &self.work_rows[j]);
                for k in f..j {
                    s -= self.chol[r * stride + k] * self.chol[j * stride + k];
                }
                if j < r {
                    self.chol[r * stride + j] = s / self.chol[j * stride + j];
                } else {
                    let diag = self.m_entry(&row_r, &row_r);
                    // Also refuses a NaN pivot.
                    if s.partial_cmp(&(1e-12 * diag)) != Some(core::cmp::Ordering::Greater) {
                        return Err(r);
                    }
                    self.chol[r * stride + r] = s.sqrt();
                }
            }
        }
        Ok(())
    }

    /// The equality-constrained optimum on W into `xeq`, its multipliers into `lambda`, with
    /// one step of refinement on W's rows (the range-space solve carries H's conditioning).
    fn equality_solve(&mut self) {
        let len = self.work.len();
        for r in 0..len {
            let row = &self.work_rows[r];
            self.y[r] = row.dot(self.n, &self.xu) - row.bound;
        }
        self.m_solve(0.0);
        self.apply_rows();
        for _ in 0..REFINEMENTS {
            // A residual at round-off of the rows' bounds leaves nothing to refine.
            let mut worst = 0.0f64;
            for r in 0..len {
                let row = &self.work_rows[r];
                self.y[r] = row.dot(self.n, &self.xeq) - row.bound;
                worst = worst.max(self.y[r].abs() / (1.0 + row.bound.abs()));
            }
            if worst <= 4.0 * f64::EPSILON {
                break;
            }
            self.m_solve(1.0);
            self.apply_rows();
        }
    }

    /// `lambda` ← `keep`·`lambda` + (C_W H⁻¹ C_Wᵀ)⁻¹·`y` through the banded factor.
    fn m_solve(&mut self, keep: f64) {
        let stride = self.capacity * self.n;
        let len = self.work.len();
        for r in 0..len {
            let mut s = self.y[r];
            for k in self.first[r]..r {
                s -= self.chol[r * stride + k] * self.y[k];
            }
            self.y[r] = s / self.chol[r * stride + r];
        }
        for r in (0..len).rev() {
            let mut s = self.y[r];
            for j in r + 1..len {
                if self.first[j] > r {
                    break;
                }
                s -= self.chol[j * stride + r] * self.y[j];
            }
            self.y[r] = s / self.chol[r * stride + r];
        }
        for r in 0..len {
            self.lambda[r] = keep * self.lambda[r] + self.y[r];
        }
    }

    /// `xeq` ← x_u − H⁻¹·C_Wᵀ·λ.
    fn apply_rows(&mut self) {
        let n = self.n;
        let vars = n * self.h;
        self.w[..vars].fill(0.0);
        for r in 0..self.work.len() {
            let row = self.work_rows[r];
            for e in 0..row.len {
                self.w[row.ticks[e] * n + row.i] += row.coef[e] * self.lambda[r];
            }
        }
        self.mul_hinv(false);
    }
}

/// The Cholesky factor of `a` (n × n, symmetric) into `l` (lower) and L⁻¹ into `linv`; false if
/// `a` is not numerically positive definite.
fn cholesky<N: Dim>(a: &OMatrix<f64, N, N>, l: &mut OMatrix<f64, N, N>, linv: &mut OMatrix<f64, N, N>) -> bool
where
    DefaultAllocator: Allocator<N, N>,
{
    let n = a.nrows();
    for j in 0..n {
        let d = (0..j).fold(a[(j, j)], |d, k| d - l[(j, k)] * l[(j, k)]);
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let dj = d.sqrt();
        l[(j, j)] = dj;
        for i in j + 1..n {
            let s = (0..j).fold(a[(i, j)], |s, k| s - l[(i, k)] * l[(j, k)]);
            l[(i, j)] = s / dj;
        }
    }
    // L⁻¹ column by column (forward substitution on the identity).
    for c in 0..n {
        for r in 0..n {
            linv[(r, c)] = if r < c {
                0.0
            } else {
                let s = (c..r).fold(if r == c { 1.0 } else { 0.0 }, |s, k| s - l[(r, k)] * linv[(k, c)]);
                s / l[(r, r)]
            };
        }
    }
    true
}

/// Take from `v` (h entries) its projections on the `done` orthonormal vectors (each h
/// entries), twice, and normalise what is left; returns the remainder's norm over v's.
fn orthogonalize(v: &mut [f64], done: &[f64], h: usize) -> f64 {
    let norm: f64 = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if norm == 0.0 {
        return 0.0;
    }
    for _ in 0..2 {
        for q in done.chunks_exact(h) {
            let c: f64 = q.iter().zip(v.iter()).map(|(a, b)| a * b).sum();
            for (x, &qk) in v.iter_mut().zip(q) {
                *x -= c * qk;
            }
        }
    }
    let rest: f64 = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if rest > 0.0 {
        for x in v.iter_mut() {
            *x /= rest;
        }
    }
    rest / norm
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Dyn;
    use proptest::prelude::*;

    /// The largest sizes the tests draw, and the row ids they span.
    const MAX_N: usize = 3;
    const MAX_H: usize = 12;
    const MAX_IDS: usize = MAX_H * MAX_N * KINDS * 2;

    proptest! {
        /// The graph rule of `depends` decides as Gram–Schmidt does, whichever box and rate rows
        /// are held (a dependent set too) and whichever row is tested, with some sides infinite
        /// and some actuators without a rate limit.
        #[test]
        fn graph_rank_rule_agrees_with_gram_schmidt(
            n in 1usize..=MAX_N,
            h in 1usize..=MAX_H,
            held in proptest::collection::vec(prop::bool::weighted(0.35), MAX_IDS),
            open in proptest::collection::vec(prop::bool::weighted(0.1), MAX_IDS),
            unlimited in proptest::collection::vec(prop::bool::weighted(0.2), MAX_N),
            candidate in 0usize..MAX_IDS,
        ) {
            let mut qp = BandedQp::new(Dyn(n), h, false).expect("sizes");
            for (step, &none) in qp.rate_step_mut().iter_mut().zip(&unlimited) {
                *step = if none { f64::INFINITY } else { 0.1 };
            }
            for t in 0..h {
                let (lo, hi) = qp.box_mut(t);
                for i in 0..n {
                    lo[i] = if open[2 * (t * n + i)] { f64::NEG_INFINITY } else { -1.0 };
                    hi[i] = if open[2 * (t * n + i) + 1] { f64::INFINITY } else { 1.0 };
                }
            }
            let ids: Vec<usize> = (0..h * n * KINDS * 2).filter(|&id| qp.row(id).is_some()).collect();
            prop_assume!(!ids.is_empty());
            for (k, &id) in ids.iter().enumerate() {
                qp.in_work[id] = held[k];
            }
            let id = ids[candidate % ids.len()];
            qp.in_work[id] = false;
            let row = qp.row(id).expect("exists");
            let by_graph = qp.depends(&row);
            prop_assert_eq!(by_graph, qp.depends_numerically(&row));
        }

        /// A warm seed takes an independent set (each row independent of all the others) and
        /// leaves out only rows that depend on it, with or without acceleration rows, as
        /// `depends_numerically` decides: on a plan of 0, ±1 that holds many box, rate and
        /// acceleration rows at once, from a warm list in any order, with repeats and ids past
        /// the horizon. Without acceleration rows the last tick's active rows are seeded too.
        #[test]
        fn a_seed_takes_an_independent_set_and_leaves_out_only_dependent_rows(
            n in 1usize..=MAX_N,
            h in 1usize..=MAX_H,
            accel in any::<bool>(),
            plan in proptest::collection::vec(-1i8..=1, MAX_H * MAX_N),
            warm in proptest::collection::vec(0usize..2 * MAX_IDS, 0..2 * MAX_IDS),
        ) {
            let mut qp = BandedQp::new(Dyn(n), h, accel).expect("sizes");
            qp.rate_step_mut().fill(1.0);
            if let Some(a) = qp.accel_step_mut() {
                a.fill(1.0);
            }
            qp.before_mut().fill(0.0);
            for t in 0..h {
                let (lo, hi) = qp.box_mut(t);
                lo.fill(-1.0);
                hi.fill(1.0);
            }
            for (x, &v) in qp.x.iter_mut().zip(&plan).take(h * n) {
                *x = f64::from(v);
            }
            qp.seed(&warm);
            let per_tick = 2 * KINDS * n;
            let last_tick = if accel || warm.is_empty() { 0..0 } else { (h - 1) * per_tick..h * per_tick };
            for id in warm.iter().copied().chain(last_tick) {
                let Some(row) = qp.row(id) else {
                    prop_assert!(qp.in_work.get(id) != Some(&true), "row {} does not exist, seeded", id);
                    continue;
                };
                let active = (row.dot(n, &qp.x) - row.bound).abs() <= 1e-12;
                if qp.in_work[id] {
                    prop_assert!(active, "row {} seeded, not active", id);
                    qp.in_work[id] = false;
                    prop_assert!(!qp.depends_numerically(&row), "seeded row {} depends on the others", id);
                    qp.in_work[id] = true;
                } else if active {
                    prop_assert!(qp.depends_numerically(&row), "active row {} left out, independent", id);
                }
            }
            let seeded = qp.in_work.iter().filter(|&&w| w).count();
            prop_assert_eq!(seeded, qp.work.len());
            prop_assert!(qp.work.windows(2).all(|w| w[0] < w[1]), "W sorted, no repeats");
        }
    }
}
