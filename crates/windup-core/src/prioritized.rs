//! Prioritised (lexicographic) allocation: the outputs split into ordered levels, each level's
//! weighted error as small as the box and the higher levels allow, exactly.
//!
//! With the rows of J split into levels 1..p (each row in exactly one level, Q weighting each
//! row), [`Prioritized`] returns the lexicographic optimum over the box B:
//!
//! ```text
//! S₀ = B
//! S_k = argmin_{u ∈ S_{k−1}} ½‖J_k·u − v_k‖²_{Q_k}        (k = 1..p)
//! u*  = argmin_{u ∈ S_p}     ½‖u − u_p‖²_R
//! ```
//!
//! Because the level-k error depends on u only through J_k·u, and J_k·u is the same at every
//! minimiser (strict convexity in the output), S_k = {u ∈ S_{k−1} : J_k·u = J_k·u_k*}: each level
//! adds its rows as equality rows for the levels below it. The last problem, with R > 0, has a
//! unique answer.
//!
//! A level may instead be **direction-preserving** ([`Level::scaled`]): it keeps the direction
//! of its demand v_k and scales its magnitude, J_k·u = α·v_k with α ∈ [0, 1] as large as the box
//! and the higher levels allow (the SNS / scaled-IK behaviour). It is two sub-levels over
//! (u, α): first ½‖J_k·u − α·v_k‖²_{Q_k} (zero when the direction is reachable), then ½(α − 1)².
//! Every other level is one sub-level, and the regularisation ½‖u − u_p‖²_R is the last.
//!
//! | symbol | meaning | code |
//! |---|---|---|
//! | x | the actuators and one α per scaled level | `x` (nv = n + scaled levels) |
//! | C_s, d_s | sub-level s's rows √Q_k·[J_k, −v_k·e_α] and targets √Q_k·v_k (or e_α and 1) | `c`, `d` |
//! | W, F | held and free variables | `state`, `working` |
//! | μ, λ_i | multipliers of the levels above; a held bound's price | [`Saturation::multiplier`] |
//!
//! ## One working set
//!
//! For a working set W (variables held at a bound) and the free variables F, the hierarchy
//! restricted to F is solved by one complete orthogonal decomposition (`hls.rs`): each
//! sub-level's rows, projected on the directions the sub-levels above left free, take a
//! Householder QR with row pivoting, which splits those directions into the ones the
//! sub-level fixes (V_s, as many as its rank) and the ones it leaves. The sub-level's step is
//! its least-squares fit along V_s; the regularisation's is along what no sub-level fixes. The
//! multipliers that price a held bound at sub-level s come from the same factor: the gradient's
//! coordinates on V_t, for t = s − 1 down to 1, through the triangular factors.
//!
//! **The rank rule.** A sub-level's direction counts as fixed when its pivot (the remaining
//! norm of its row on the directions not yet fixed) exceeds τ times the sub-level's largest
//! row norm, τ = [`PrioritizedSettings::rank_tolerance`] ([`RANK_TOLERANCE`], 1e-8, by
//! default); otherwise the row is dependent and its remainder is treated as zero. The pivots
//! are of the rows themselves (never of a Gram matrix, which would square them), so a level
//! whose singular values spread by 1e-6 sits 100× clear of the rule. The largest row norm lies
//! between σ_max/√rows and σ_max, so the rule cuts at τ/√rows to τ of the level's largest
//! singular value. An α fit's row e_α is measured against σ/√(σ² + ‖√Q·v_k‖²), its pivot past
//! a perfectly conditioned level (σ the level's widest row of √Q·J_k, the reference at least
//! 1e-4): it is then decided on the level's spread, whatever the size of the demand. Below the rule the level's objective
//! is taken as flat: the answer's level cost exceeds the exact optimum by at most about
//! (τ·σ_max·‖Δx‖)², where Δx is how far the lower levels move the variables. The rule depends
//! only on J, the levels and F, so every tick that ends on the same working set decides every
//! rank the same way, whatever it started from.
//!
//! What the rule decides on is each sub-level *projected* past the levels above and restricted
//! to the free variables, whose singular values can be much smaller than the level's own (a
//! lower level nearly parallel to a higher one, few actuators left free). Where one of them
//! lies within a few times τ, round-off decides it, and two ticks that reach the answer from
//! different starts may decide it differently: [`Prioritized::rank_margin`] says how close the
//! last tick came (below 10, treat its answer as decided by round-off).
//! `crates/windup-core/tests/warm_equals_cold.rs` counts such ticks per level spread.
//!
//! ## The active set
//!
//! Sub-level by sub-level, from the working set the previous one ended with, a primal active
//! set: each iteration takes the sub-level's step with the levels above held at their outputs
//! (their directions V_t are not moved); a step that leaves the box stops at the first bound
//! (lowest index on a tie), which joins W; a full step prices the held bounds, and the most
//! negative price below −[`ActiveSetSettings::kkt_tolerance`] × the sub-level's gradient scale is
//! released. A released bound whose next step would leave the box at once through the same
//! bound is held again and not released again in that sub-level (the price came from a
//! multiplier that is not unique: the rows above fix that variable), which rules out cycling
//! between the two. When a sub-level ends, the bounds it priced above
//! [`PrioritizedSettings::pin_tolerance`] × its scale hold at every minimiser of it and are
//! pinned for the sub-levels below.
//!
//! A warm tick starts from the working set the previous tick ended with; a cold one (the
//! first, or after [`reset`](crate::ControlAllocator::reset)) without scaled levels from a
//! guess, the held bounds of the single-level optimum ([`crate::ActiveSetWls`]) with each
//! level's rows weighed 100× in Q over the next's, and otherwise from the actuators whose
//! asked command leaves the box. When the start is optimal every sub-level takes one
//! iteration on one factor ([`TickPath::Kept`]); otherwise the iterations move it ([`TickPath::ActiveSet`]),
//! from the violators after a wrong guess. Both end on a working set whose every sub-level's
//! KKT conditions hold, so a warm tick gives the cold tick's answer.

use alloc::vec::Vec;
use core::ops::Range;

use nalgebra::{allocator::Allocator, DefaultAllocator, Dim};

use crate::active_set::{axpy, dot, ActiveSetSettings, ActiveSetWls, PlainKernels, WarmStart};
use crate::allocator::{Allocates, ControlAllocator, Demand, Draft, Problem, Saturation, Solved};
use crate::bounds::Side;
use crate::checked::{copy_prefix, out_of_range, push_or_grow, push_within, remove_at, Room, Span};
use crate::error::{SetupError, TickError};
use crate::fallible::{try_vec, try_vec_from_slice, try_with_capacity};
use crate::math::sqrt;
use crate::weights::Weights;

mod hls;
use hls::Hls;

/// One priority level: the output rows it contains and whether it preserves its direction.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Level {
    rows: Vec<usize>,
    scale: bool,
}

impl Level {
    /// A level minimising ½‖J_k·u − v_k‖²_{Q_k} over its `rows` (0-based output indices).
    pub fn new(rows: impl Into<Vec<usize>>) -> Self {
        Self {
            rows: rows.into(),
            scale: false,
        }
    }

    /// A direction-preserving level over `rows`: J_k·u = α·v_k with α ∈ [0, 1] as large as the box
    /// and the higher levels allow.
    pub fn scaled(rows: impl Into<Vec<usize>>) -> Self {
        Self {
            rows: rows.into(),
            scale: true,
        }
    }

    /// The same level with direction-preserving scaling on or off.
    pub fn with_scale(mut self, scale: bool) -> Self {
        self.scale = scale;
        self
    }

    /// The output rows (0-based).
    pub fn rows(&self) -> &[usize] {
        &self.rows
    }

    /// Whether the level preserves its direction (scales its magnitude).
    pub fn is_scaled(&self) -> bool {
        self.scale
    }
}

/// The rank tolerance τ of [`Prioritized`] by default: see "The rank rule" in the
/// [module docs](self).
pub const RANK_TOLERANCE: f64 = 1e-8;

/// The least reference of an α fit's rank decision (see "The rank rule" in the module docs):
/// with τ = 1e-8 its tolerance is then at least 1e-12, 10⁴ above the round-off of e_α's pivot.
const ALPHA_FIT_FLOOR: f64 = 1e-4;

/// A cold tick's guess weighs each level's rows 10² in Q (10 in √Q) over the next level's, up to
/// four levels apart: enough for right guesses, far from the conditioning larger ratios cost.
const GUESS_LEVEL_FACTOR: f64 = 10.0;

/// The default relative price tolerance of [`Prioritized`]: ten round-offs. A level whose
/// singular values spread by s moves the answer by about (tolerance / s²) for a price the
/// tolerance lets stand, so it must sit at round-off for a warm tick to give the cold tick's
/// answer on an ill-conditioned level; a release that round-off triggers costs an iteration
/// (and the anti-cycling rule keeps it from repeating).
pub const PRICE_TOLERANCE: f64 = 10.0 * f64::EPSILON;

/// Settings of [`Prioritized`]: the active-set settings it shares with [`crate::ActiveSetWls`]
/// (iteration cap per tick, price tolerance, boundary tolerance, warm start) and the two of
/// its own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrioritizedSettings {
    active_set: ActiveSetSettings,
    pin_tolerance: f64,
    rank_tolerance: f64,
}

impl Default for PrioritizedSettings {
    fn default() -> Self {
        Self {
            active_set: ActiveSetSettings::default()
                .with_kkt_tolerance(PRICE_TOLERANCE)
                .expect("a valid tolerance"),
            pin_tolerance: 1e-8,
            rank_tolerance: RANK_TOLERANCE,
        }
    }
}

impl PrioritizedSettings {
    /// The shared active-set settings. Their iteration cap, when set, caps a whole tick; the
    /// default cap is [`Prioritized::iteration_bound`].
    pub fn active_set(&self) -> &ActiveSetSettings {
        &self.active_set
    }

    /// Whether each tick starts from the previous tick's working set.
    pub fn warm_start(&self) -> WarmStart {
        self.active_set.warm_start()
    }

    /// Replace the shared active-set settings.
    pub fn with_active_set(mut self, active_set: ActiveSetSettings) -> Self {
        self.active_set = active_set;
        self
    }

    /// Where each tick's working set starts ([`WarmStart::PreviousTick`] by default).
    pub fn with_warm_start(mut self, warm_start: WarmStart) -> Self {
        self.active_set = self.active_set.with_warm_start(warm_start);
        self
    }
}

crate::settings_accessors!(PrioritizedSettings {
    /// Relative price above which a level's held bound is pinned for the levels below it.
    fn pin_tolerance -> f64;
    /// Set the relative pinning threshold (finite, ≥ 0; keep it well above the KKT tolerance:
    /// pinning a bound whose price is round-off would wrongly fix it for the levels below).
    fn with_pin_tolerance = |t| SetupError::non_negative("pin_tolerance", t);

    /// The rank tolerance τ, relative to each sub-level's ‖C_s‖_F (see "The rank rule" in the
    /// [module docs](self)).
    fn rank_tolerance -> f64;
    /// Set the rank tolerance τ (finite, in [0, 1e-4]: a larger one would call independent
    /// rows of an ordinary level dependent).
    fn with_rank_tolerance = |t: f64| {
        SetupError::check_setting("rank_tolerance", t, (0.0..=1e-4).contains(&t), "must be finite, >= 0 and <= 1e-4")
    };
});

/// What one level achieved in the last tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LevelReport {
    /// The level's weighted error ½‖J_k·u − v_k‖²_{Q_k} at the tick's command (output units² ×
    /// weight).
    pub cost: f64,
    /// The level's weighted residual norm ‖J_k·u − v_k‖_{Q_k} (output units × √weight).
    pub residual: f64,
    /// The scale α ∈ [0, 1] of the demanded direction, for a direction-preserving level.
    pub alpha: Option<f64>,
    /// Whether the level's demand was not met: its residual above 1e-9 of its scale
    /// ‖√Q_k·v_k‖ + ‖√Q_k·J_k‖_F·max|u|, or α < 1 − 1e-9. The first such level is the one the
    /// box (or the rank of J, or the higher levels) limited.
    pub limited: bool,
    /// Active-set iterations the level took (both sub-levels of a scaled level).
    pub iterations: usize,
    /// Whether the level's iterations converged.
    pub converged: bool,
}

/// How the last tick was solved, for monitoring a real-time loop and for tests that must see
/// which path ran. Both give the same lexicographic optimum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum TickPath {
    /// The working set moved during the tick (or no tick was solved yet).
    #[default]
    ActiveSet,
    /// The start's working set (the previous tick's, or a cold tick's guess) was optimal: one
    /// factor, one iteration per sub-level.
    Kept,
}

impl TickPath {
    /// The path's name in reports: `active-set` or `kept`.
    pub fn name(self) -> &'static str {
        match self {
            Self::ActiveSet => "active-set",
            Self::Kept => "kept",
        }
    }
}

/// What a tick returns past an `out_of_range` miss (see [`crate::checked`]).
const BUG: TickError = TickError::Internal {
    allocator: "prioritized",
};

/// Sub-level t's rows of `c` (none past the last).
#[inline(always)]
fn rows_of(subs: &[Sub], t: usize) -> Range<usize> {
    subs.get(t).map_or(0..0, |sub| sub.rows.clone())
}

/// Where a variable stands in the working set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
enum Held {
    #[default]
    Free,
    Lower,
    Upper,
}

/// One sub-level: its level, its rows of `c`, whether it is a scaled level's α fit.
#[derive(Debug, Clone)]
struct Sub {
    level: usize,
    rows: Range<usize>,
    alpha_fit: bool,
}

/// What each row of `c` is: an output of J (with its level's α variable when scaled) or the
/// α fit of a scaled level.
#[derive(Debug, Clone, Copy)]
enum RowKind {
    Output { output: usize, alpha: Option<usize> },
    AlphaFit { alpha: usize },
}

/// The exact lexicographic optimum of prioritised levels over the box (see the
/// [module docs](self)). Same contract as the other allocators; allocation-free per tick once
/// built; both problem forms (the paper's ideal command: v = J·q, u_p = clamp(q)).
///
/// ```
/// use windup_core::{Allocate, Allocation, Bounds, Level, Limit, Prioritized,
///                   PrioritizedSettings, Problem, Weights};
/// use windup_core::nalgebra::{SMatrix, SVector, U2};
///
/// // Two outputs, both driven by the same two actuators; only output 0 can be met.
/// let j = SMatrix::<f64, 2, 2>::new(1.0, 1.0,
///                                    1.0, -1.0);
/// let weights = Weights::new(SVector::from([1.0, 1.0]), SVector::from([1e-3, 1e-3])).unwrap();
/// let bounds = Bounds::from_bounds(SVector::from([0.0, 0.0]), SVector::from([1.0, 1.0]),
///                                  Limit::Position).unwrap();
/// let levels = [Level::new([0]), Level::new([1])];
/// let mut solver = Prioritized::new(weights, &levels, PrioritizedSettings::default()).unwrap();
/// let (v, up) = (SVector::from([1.0, 2.0]), SVector::from([0.0, 0.0]));
/// let mut out = Allocation::new(U2);
/// solver.allocate(&Problem::target(&j, &v, &up, &bounds), &mut out).unwrap();
/// assert!((out.command[0] + out.command[1] - 1.0).abs() < 1e-12); // level 1 exact
/// assert!((out.command[0] - 1.0).abs() < 1e-12);                  // level 2 as close as it can
/// assert_eq!(solver.first_limited(), Some(1));
/// ```
#[derive(Debug, Clone)]
pub struct Prioritized<M: Dim, N: Dim>
where
    DefaultAllocator: Allocator<M> + Allocator<N>,
{
    /// The cold start's guess of the working set: the single-level allocator on Q scaled by
    /// level. It holds the weights (Q and R as given), which price the settled command.
    guess: ActiveSetWls<M, N>,
    settings: PrioritizedSettings,
    levels: Vec<Level>,
    /// The α variable of each level (its index in x), for scaled levels.
    alpha_var: Vec<Option<usize>>,
    n: usize,
    /// n + the number of scaled levels.
    nv: usize,
    subs: Vec<Sub>,
    kinds: Vec<RowKind>,
    reports: Vec<LevelReport>,
    /// Rows (row-major, leading dimension nv) and targets of every sub-level; each
    /// sub-level's ‖C_s‖_F (the scale of its prices) and its largest row norm (of its rank
    /// decisions).
    c: Vec<f64>,
    d: Vec<f64>,
    norm: Vec<f64>,
    widest: Vec<f64>,
    /// The regularisation's weights and anchor on every variable (0 on an α).
    rho: Vec<f64>,
    p: Vec<f64>,
    /// The admissible iterate, its box and working set (held variables in order of entry);
    /// the largest finite bound or start value (at least 1, an α's upper bound).
    x: Vec<f64>,
    span: f64,
    lo: Vec<f64>,
    hi: Vec<f64>,
    state: Vec<Held>,
    working: Room<usize>,
    /// Held for the rest of the tick: a single-point box, or a bound a level priced; the level
    /// that pinned it (`usize::MAX` for a single-point box) and its price there.
    pinned: Vec<bool>,
    pinned_by: Vec<usize>,
    pinned_price: Vec<f64>,
    /// Not to be released again in this sub-level (see the anti-cycling rule).
    stuck: Vec<bool>,
    /// Each held variable's price at the last pricing, and the gradient with multipliers.
    lambda: Vec<f64>,
    g: Vec<f64>,
    delta: Vec<f64>,
    hls: Hls,
    /// The demanded output v (J·q in the paper's form).
    v: Vec<f64>,
    /// The last good tick's final working set, and this tick's until it settles.
    previous: Room<(usize, Side)>,
    pending: Room<(usize, Side)>,
    solved_once: bool,
    path: TickPath,
}

/// Where a tick's working set starts: the previous tick's, a cold tick's guess, the
/// actuators whose asked command leaves the box, or nothing held.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Start {
    Previous,
    Guess,
    Violators,
    Empty,
}

impl<M: Dim, N: Dim> Prioritized<M, N>
where
    DefaultAllocator: Allocator<M> + Allocator<N>,
{
    /// Build the allocator for the sizes of `weights` (Q weighs each output row within its
    /// level, R the actuators in the final regularisation). Every output row must be in exactly
    /// one level, and no level may be empty.
    pub fn new(weights: Weights<M, N>, levels: &[Level], settings: PrioritizedSettings) -> Result<Self, SetupError> {
        let (m, n) = (weights.outputs(), weights.actuators());
        if levels.is_empty() {
            return Err(SetupError::NoLevels);
        }
        // Every vector through `try_` (crate::fallible): a full allocator is an error, not an
        // abort, so the firmware build links no allocation failure handler.
        let mut owner: Vec<Option<usize>> = try_vec(m, None)?;
        for (k, level) in levels.iter().enumerate() {
            if level.rows.is_empty() {
                return Err(SetupError::EmptyLevel { level: k });
            }
            for &row in &level.rows {
                if row >= m {
                    return Err(SetupError::RowOutOfRange {
                        level: k,
                        row,
                        outputs: m,
                    });
                }
                if let Some(first) = owner.at(row) {
                    return Err(SetupError::OverlappingLevels { row, first, second: k });
                }
                owner.put(row, Some(k));
            }
        }
        if let Some(row) = owner.iter().position(Option::is_none) {
            return Err(SetupError::MissingRow { row });
        }
        let mut nv = n;
        let mut alpha_var: Vec<Option<usize>> = try_vec(levels.len(), None)?;
        for (alpha, level) in alpha_var.iter_mut().zip(levels) {
            if level.scale {
                *alpha = Some(nv);
                nv += 1;
            }
        }
        // A row of weight 0 is zero in every product (a multirotor's unused force axes): no row.
        let q = weights.q().as_slice();
        // At most one row per output and an α fit per level; two sub-levels per level.
        let (mut subs, mut kinds) = (
            try_with_capacity(2 * levels.len())?,
            try_with_capacity(m + levels.len())?,
        );
        let mut copies = try_with_capacity(levels.len())?;
        let sub = |level, rows, alpha_fit| Sub { level, rows, alpha_fit };
        for ((k, level), &alpha) in levels.iter().enumerate().zip(&alpha_var) {
            let start = kinds.len();
            for &output in level.rows.iter().filter(|&&r| q.at(r) > 0.0) {
                push_within(&mut kinds, RowKind::Output { output, alpha });
            }
            push_within(&mut subs, sub(k, start..kinds.len(), false));
            if let Some(alpha) = alpha {
                push_within(&mut kinds, RowKind::AlphaFit { alpha });
                push_within(&mut subs, sub(k, kinds.len() - 1..kinds.len(), true));
            }
            push_within(
                &mut copies,
                Level::new(try_vec_from_slice(&level.rows)?).with_scale(level.scale),
            );
        }
        let rows = kinds.len();
        let mut rho = try_vec(nv, 0.0)?;
        copy_prefix(&mut rho, weights.r().as_slice());
        let guess_settings = settings.active_set.with_warm_start(WarmStart::Violators);
        let mut guess = ActiveSetWls::try_with_kernels(weights, guess_settings, PlainKernels)?;
        let below = |r| (levels.len() - 1 - owner.at(r).unwrap_or(levels.len() - 1)).min(4);
        guess.scale_output_rows(|r| (0..below(r)).fold(1.0, |f, _| f * GUESS_LEVEL_FACTOR));
        Ok(Self {
            settings,
            levels: copies,
            alpha_var,
            n,
            nv,
            reports: try_vec(levels.len(), LevelReport::default())?,
            c: try_vec(rows * nv, 0.0)?,
            d: try_vec(rows, 0.0)?,
            norm: try_vec(subs.len(), 0.0)?,
            widest: try_vec(subs.len(), 0.0)?,
            hls: Hls::new(nv, rows, subs.len())?,
            subs,
            kinds,
            rho,
            p: try_vec(nv, 0.0)?,
            x: try_vec(nv, 0.0)?,
            span: 1.0,
            lo: try_vec(nv, 0.0)?,
            hi: try_vec(nv, 0.0)?,
            state: try_vec(nv, Held::Free)?,
            working: Room::try_new(nv)?,
            pinned: try_vec(nv, false)?,
            pinned_by: try_vec(nv, 0)?,
            pinned_price: try_vec(nv, 0.0)?,
            stuck: try_vec(nv, false)?,
            lambda: try_vec(nv, 0.0)?,
            g: try_vec(nv, 0.0)?,
            delta: try_vec(nv, 0.0)?,
            v: try_vec(m, 0.0)?,
            previous: Room::try_new(nv)?,
            pending: Room::try_new(nv)?,
            solved_once: false,
            path: TickPath::ActiveSet,
            guess,
        })
    }

    /// The weights Q and R.
    pub fn weights(&self) -> &Weights<M, N> {
        self.guess.weights()
    }

    /// The settings.
    pub fn settings(&self) -> &PrioritizedSettings {
        &self.settings
    }

    /// The levels, highest priority first.
    pub fn levels(&self) -> &[Level] {
        &self.levels
    }

    /// What each level achieved in the last tick, highest priority first.
    pub fn reports(&self) -> &[LevelReport] {
        &self.reports
    }

    /// The most iterations (subproblem solves) a tick takes, a cold tick's guess (module docs)
    /// included: the iteration cap of the settings, or by default 4·nv + 16 per sub-level (two
    /// per direction-preserving level, one per other level, one for the final regularisation),
    /// nv = n + the scaled levels, plus the single-level bound of n for the guess
    /// ([`ActiveSetSettings::iteration_bound`]). A tick that reaches it returns its best
    /// admissible iterate, reported as not converged.
    pub fn iteration_bound(&self) -> usize {
        let per_sub = 4 * self.nv + 16;
        self.settings
            .active_set
            .max_iterations()
            .unwrap_or(per_sub * (self.subs.len() + 1) + ActiveSetSettings::iteration_bound(self.n))
    }

    /// How the last tick was solved.
    pub fn last_path(&self) -> TickPath {
        self.path
    }

    /// The closest any rank decision of the last tick came to the rank tolerance, as a factor
    /// ≥ 1: a direction's pivot over the tolerance where it counted as fixed, the tolerance over
    /// the largest remainder where the rest counted as dependent; +∞ when no decision was made.
    /// Below 10 the tick sat on the rule: its answer depends on which side of it round-off put a
    /// pivot (from a warm start and from a cold one the answers may differ). From 10 to 100 the
    /// answer is the cold solve's, and its KKT conditions may hold only to a few 1e-9.
    pub fn rank_margin(&self) -> f64 {
        self.hls.margin()
    }

    /// The first level (0-based) whose demand the last tick did not meet, if any.
    pub fn first_limited(&self) -> Option<usize> {
        self.reports.iter().position(|r| r.limited)
    }

    /// The level (0-based) whose price pinned actuator `i` in the last tick: `Some(k)` if level k
    /// held it with a positive price, `None` if it was free, held only by the final
    /// regularisation, or its box is a single point.
    pub fn pinned_by(&self, i: usize) -> Option<usize> {
        (i < self.n && self.pinned.at(i) && self.pinned_by.at(i) < self.levels.len()).then(|| self.pinned_by.at(i))
    }

    /// The rows and targets of this tick: √Q·J (and −√Q·v in an α column) per output row,
    /// e_α and 1 per α fit; each sub-level's ‖C_s‖_F. A row whose squared norm overflows f64
    /// is [`TickError::Overflow`]: the rank rule could decide nothing on it.
    fn form_rows(&mut self, jacobian: &[f64], m: usize) -> Result<(), TickError> {
        let (nv, n) = (self.nv, self.n);
        if nv == 0 || m == 0 {
            return out_of_range(Err(BUG));
        }
        let sq = self.guess.weights().sqrt_q().as_slice();
        // Per sub-level, in one pass: ‖C_s‖²_F, the widest row², the widest √Q·J row² and
        // ‖√Q·v_k‖² (a row's α part is one entry: −√Q·v in its level's column, or the fit's 1).
        let (mut widest_j2, mut demand2) = (0.0_f64, 0.0);
        for ((sub, norm), widest) in self.subs.iter().zip(&mut self.norm).zip(&mut self.widest) {
            let (mut frobenius, mut max, mut max_j, mut v2) = (0.0, 0.0_f64, 0.0_f64, 0.0);
            let rows = self
                .c
                .span_mut(sub.rows.start * nv..sub.rows.end * nv)
                .chunks_exact_mut(nv);
            let targets = self.d.span_mut(sub.rows.clone());
            for ((row, d), kind) in rows
                .zip(targets)
                .zip(self.kinds.get(sub.rows.clone()).unwrap_or_else(|| out_of_range(&[])))
            {
                row.span_mut(n..).fill(0.0);
                let (j2, a2) = match *kind {
                    RowKind::Output { output, alpha } => {
                        let w = sq.at(output);
                        let mut j2 = 0.0;
                        // J is column-major: entry (output, c) of column c.
                        for (x, column) in row.span_mut(..n).iter_mut().zip(jacobian.chunks_exact(m)) {
                            *x = w * column.at(output);
                            j2 += *x * *x;
                        }
                        let wv = w * self.v.at(output);
                        match alpha {
                            Some(a) => {
                                row.put(a, -wv);
                                *d = 0.0;
                                (j2, wv * wv)
                            }
                            None => {
                                *d = wv;
                                (j2, 0.0)
                            }
                        }
                    }
                    RowKind::AlphaFit { alpha } => {
                        row.span_mut(..n).fill(0.0);
                        row.put(alpha, 1.0);
                        *d = 1.0;
                        (0.0, 1.0)
                    }
                };
                frobenius += j2 + a2;
                max = max.max(j2 + a2);
                max_j = max_j.max(j2);
                v2 += a2;
            }
            if !frobenius.is_finite() {
                return Err(TickError::Overflow);
            }
            *norm = sqrt(frobenius);
            *widest = if sub.alpha_fit {
                // e_α's pivot past the level's rows is σ/√(σ² + ‖√Q·v_k‖²) for rows of singular
                // value σ: measured against the widest row's, the α fit is decided on the
                // level's spread (not on the spread times σ/‖v_k‖). At least ALPHA_FIT_FLOOR,
                // so that the tolerance stays far above the round-off of a pivot of size 1.
                let total = widest_j2 + demand2;
                let reference = if total > 0.0 { sqrt(widest_j2 / total) } else { 1.0 };
                reference.max(ALPHA_FIT_FLOOR)
            } else {
                sqrt(max)
            };
            (widest_j2, demand2) = (max_j, v2);
        }
        Ok(())
    }

    /// Hold variable i at `side` (moving it there) unless it is held. (The caller forgets
    /// the factor: the free set changed.)
    fn hold(&mut self, i: usize, side: Held) {
        if self.state.at(i) == Held::Free {
            self.state.put(i, side);
            self.x.put(
                i,
                if side == Held::Lower {
                    self.lo.at(i)
                } else {
                    self.hi.at(i)
                },
            );
            push_within(&mut self.working, i);
        }
    }

    /// The start of a tick: the box, single-point boxes pinned, the working set `from` says,
    /// the iterate at clamp(asked) with the held variables at their bounds.
    fn start(&mut self, lower: &[f64], upper: &[f64], clipped: &[f64], asked: &[f64], from: Start) {
        let n = self.n;
        self.working.clear();
        copy_prefix(&mut self.lo, lower);
        copy_prefix(&mut self.hi, upper);
        copy_prefix(&mut self.x, clipped);
        self.lo.span_mut(n..).fill(0.0);
        self.hi.span_mut(n..).fill(1.0);
        self.x.span_mut(n..).fill(1.0);
        self.state.fill(Held::Free);
        self.pinned.fill(false);
        let mut span = 1.0_f64;
        for i in 0..n {
            let (lo, hi) = (self.lo.at(i), self.hi.at(i));
            // (The box is validated: no NaN; an infinite side does not count.)
            for v in [lo.abs(), hi.abs()] {
                if v > span && v < f64::INFINITY {
                    span = v;
                }
            }
            if lo == hi {
                self.hold(i, Held::Lower);
                self.pinned.put(i, true);
                self.pinned_by.put(i, usize::MAX);
            }
        }
        self.span = span;
        if matches!(from, Start::Previous | Start::Guess) {
            for t in 0.. {
                let entry = match from {
                    Start::Previous => self.previous.get(t),
                    _ => self.guess.previous_working_set().get(t),
                };
                let Some(&(i, side)) = entry else {
                    break;
                };
                let bound = if side == Side::Lower {
                    self.lo.at(i)
                } else {
                    self.hi.at(i)
                };
                if bound.is_finite() {
                    self.hold(i, if side == Side::Lower { Held::Lower } else { Held::Upper });
                }
            }
        } else if from == Start::Violators {
            for (i, &a) in asked.iter().enumerate() {
                if a > self.hi.at(i) {
                    self.hold(i, Held::Upper);
                } else if a < self.lo.at(i) {
                    self.hold(i, Held::Lower);
                }
            }
        }
        // The last tick's factor serves if it was made on these rows and this free set.
        let state = &self.state;
        self.hls.keep_if_same(&self.c, |i| state.at(i) == Held::Free);
    }

    /// Factor the levels on the free set, unless the factor is made for it.
    fn ensure_factored(&mut self) -> Result<(), TickError> {
        if self.hls.valid() {
            return Ok(());
        }
        self.hls.free.clear();
        for (i, &state) in self.state.iter().enumerate() {
            if state == Held::Free {
                push_within(&mut self.hls.free, i);
            }
        }
        let tau = self.settings.rank_tolerance;
        let subs = self
            .subs
            .iter()
            .zip(&self.widest)
            .map(|(sub, &w)| (sub.rows.clone(), tau * w));
        if !self.hls.factor(&self.c, subs, &self.rho) {
            return Err(TickError::Overflow);
        }
        Ok(())
    }

    /// Sub-level s's gradient at x into `g` (all variables); the scale of its price tests, which
    /// uses the size of the box (`span`, which bounds |x|) rather than of x: a level's gradient is
    /// not small because x is (a scaled level's rows have no target, so at x = 0 it would
    /// vanish).
    fn gradient(&mut self, s: usize) -> f64 {
        let nv = self.nv;
        if s == self.subs.len() {
            let (mut rp, mut rmax) = (0.0_f64, 0.0_f64);
            for (((g, &rho), &x), &p) in self.g.iter_mut().zip(&self.rho).zip(&self.x).zip(&self.p).take(nv) {
                *g = rho * (x - p);
                rp = rp.max(rho * p.abs());
                rmax = rmax.max(rho);
            }
            return (rp + rmax * self.span).max(f64::MIN_POSITIVE);
        }
        self.g.fill(0.0);
        let (Some(sub), false) = (self.subs.get(s), nv == 0) else {
            return out_of_range(f64::MIN_POSITIVE);
        };
        let rows = sub.rows.clone();
        let mut d2 = 0.0;
        for (row, &d) in self
            .c
            .span(rows.start * nv..rows.end * nv)
            .chunks_exact(nv)
            .zip(self.d.span(rows))
        {
            let e = dot(row, &self.x) - d;
            d2 += d * d;
            axpy(&mut self.g, row, e);
        }
        let norm = self.norm.at(s);
        (norm * sqrt(d2) + norm * norm * self.span).max(f64::MIN_POSITIVE)
    }

    /// Whether sub-level s has nothing to price: its rows independent on F (a full step then
    /// meets them exactly, so its gradient is zero), or every held bound pinned (the
    /// regularisation still prices a single-point box, whose side its price tells).
    fn prices_nothing(&self, s: usize) -> bool {
        let last = s == self.subs.len();
        (!last && self.subs.get(s).is_some_and(|sub| self.hls.rank(s) == sub.rows.len()))
            || self
                .working
                .iter()
                .all(|&i| self.pinned.at(i) && (!last || self.lo.at(i) != self.hi.at(i)))
    }

    /// Price sub-level s's held bounds at x: its gradient with the multipliers of the levels
    /// above. Returns the position in `working` of the most negative price below the KKT
    /// threshold among the releasable bounds, or `None` — and then the bounds it priced above
    /// the pin threshold are pinned for the sub-levels below.
    fn price(&mut self, s: usize) -> Option<usize> {
        let scale = self.gradient(s);
        let threshold = -self.settings.active_set.kkt_tolerance() * scale;
        let gmax = self.g.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        if gmax > -threshold {
            let (c, subs) = (&self.c, &self.subs);
            self.hls
                .add_multipliers(s.min(subs.len()), c, |t| rows_of(subs, t), &mut self.g);
        }
        let mut release: Option<(usize, f64)> = None;
        for (pos, &i) in self.working.iter().enumerate() {
            let price = if self.state.at(i) == Held::Lower {
                self.g.at(i)
            } else {
                -self.g.at(i)
            };
            self.lambda.put(i, price);
            if !self.pinned.at(i) && !self.stuck.at(i) && price < threshold && release.is_none_or(|(_, b)| price < b) {
                release = Some((pos, price));
            }
        }
        if let (None, Some(sub)) = (release, self.subs.get(s)) {
            let (level, pin) = (sub.level, self.settings.pin_tolerance * scale);
            for &i in &self.working {
                if !self.pinned.at(i) && self.lambda.at(i) > pin {
                    self.pinned.put(i, true);
                    self.pinned_by.put(i, level);
                    self.pinned_price.put(i, self.lambda.at(i));
                }
            }
        }
        release.map(|(pos, _)| pos)
    }

    /// Sub-level s's step from x, as far as the box lets it: returns the bound that stopped it,
    /// or `None` after a full step (or none, when the sub-level fixes no direction).
    fn step(&mut self, s: usize) -> Option<(usize, Held, f64)> {
        let moved = if let Some(sub) = self.subs.get(s) {
            let rows = sub.rows.clone();
            self.hls.sub_step(s, &self.c, &self.d, &self.x, rows, &mut self.delta)
        } else {
            let pivots = self.hls.pivots();
            self.hls
                .final_step(pivots, &self.rho, &self.p, &self.x, &mut self.delta)
        };
        if !moved {
            return None;
        }
        // Ratio test: the first bound the step meets (lowest position on a tie).
        let tol = self.settings.active_set.boundary_tolerance();
        let (mut alpha, mut blocking) = (1.0, None);
        for (&i, &di) in self.hls.free.iter().zip(&self.delta) {
            let (xi, lo, hi) = (self.x.at(i), self.lo.at(i), self.hi.at(i));
            let (bound, side) = if xi + di > hi + tol {
                (hi, Held::Upper)
            } else if xi + di < lo - tol {
                (lo, Held::Lower)
            } else {
                continue;
            };
            let ratio = ((bound - xi) / di).clamp(0.0, 1.0);
            if ratio < alpha || blocking.is_none() {
                (alpha, blocking) = (ratio, Some((i, side)));
            }
        }
        for (&i, &di) in self.hls.free.iter().zip(&self.delta) {
            let xi = self.x.at(i);
            self.x.put(i, xi + alpha * di);
        }
        blocking.map(|(i, side)| (i, side, alpha))
    }

    /// One sub-level's active set from the current iterate and working set. Returns its
    /// iterations and whether it converged; `budget` is what is left of the tick's cap.
    fn solve_sub(&mut self, s: usize, budget: usize) -> Result<(usize, bool), TickError> {
        self.stuck.fill(false);
        let mut released: Option<usize> = None;
        let mut iterations = 0;
        while iterations < budget {
            iterations += 1;
            self.ensure_factored()?;
            if let Some((i, side, alpha)) = self.step(s) {
                // The anti-cycling rule: a bound just released that stops the next step at
                // once is held again for good in this sub-level.
                if released == Some(i) && alpha == 0.0 {
                    self.stuck.put(i, true);
                }
                released = None;
                self.hold(i, side);
                self.hls.invalidate();
                continue;
            }
            if self.prices_nothing(s) {
                return Ok((iterations, true));
            }
            let Some(pos) = self.price(s) else {
                return Ok((iterations, true));
            };
            let Some(&i) = self.working.get(pos) else {
                return out_of_range(Err(BUG));
            };
            remove_at(&mut self.working, pos);
            self.state.put(i, Held::Free);
            self.hls.invalidate();
            released = Some(i);
        }
        Ok((iterations, false))
    }

    /// The kept working set in one pass: every sub-level's step at once (the steps' sum along
    /// the directions each fixes, then the regularisation's), and the proof that the answer
    /// is the lexicographic optimum: inside the box, and every sub-level's held bounds priced
    /// with their signs. True if it holds (x is the answer, the pins set); false leaves x and
    /// the pins for the caller to start again.
    fn solve_kept(&mut self) -> Result<bool, TickError> {
        self.ensure_factored()?;
        // An α whose fit fixed nothing with directions left would have to be held by value
        // (see `pin_alpha`): the active set does that.
        for (s, sub) in self.subs.iter().enumerate().filter(|(_, sub)| sub.alpha_fit) {
            let Some(a) = self.alpha_var.at(sub.level) else {
                return out_of_range(Err(BUG));
            };
            if self.state.at(a) == Held::Free && self.hls.rank(s) == 0 && self.hls.left_after(s) > 0 {
                return Ok(false);
            }
        }
        let (c, d, x, subs) = (&self.c, &self.d, &self.x, &self.subs);
        self.hls
            .all_steps((c, d, x), |t| rows_of(subs, t), (&self.rho, &self.p), &mut self.delta);
        let tol = self.settings.active_set.boundary_tolerance();
        for (&i, &di) in self.hls.free.iter().zip(&self.delta) {
            let to = self.x.at(i) + di;
            if !(to >= self.lo.at(i) - tol && to <= self.hi.at(i) + tol) {
                return Ok(false);
            }
        }
        for (&i, &di) in self.hls.free.iter().zip(&self.delta) {
            let xi = self.x.at(i);
            self.x.put(i, xi + di);
        }
        self.stuck.fill(false);
        for s in 0..=self.subs.len() {
            if !self.prices_nothing(s) && self.price(s).is_some() {
                return Ok(false);
            }
            if let Some(sub) = self.subs.get(s).filter(|sub| sub.alpha_fit) {
                let Some(a) = self.alpha_var.at(sub.level) else {
                    return out_of_range(Err(BUG));
                };
                self.pin_alpha(a, s);
            }
        }
        Ok(true)
    }

    /// One tick: the answer into `out.command`, the held actuators with their prices into
    /// `out.info.saturations`, the per-level report into `reports`.
    fn solve_tick(&mut self, problem: &Problem<'_, M, N>, out: &mut Draft<N>) -> Result<Solved, TickError>
    where
        DefaultAllocator: Allocates<M, N>,
    {
        let (m, n) = (problem.jacobian.nrows(), self.n);
        let jacobian = problem.jacobian.as_slice();
        let bounds = problem.bounds;
        let anchor: &[f64] = match problem.demand {
            Demand::Command(q) => {
                let q = q.as_slice();
                for (r, v) in self.v.iter_mut().enumerate().take(m) {
                    *v = q
                        .iter()
                        .enumerate()
                        .take(n)
                        .map(|(c, &qc)| jacobian.at(r + c * m) * qc)
                        .sum();
                }
                out.clipped().as_slice()
            }
            Demand::Target { output, preferred } => {
                copy_prefix(&mut self.v, output.as_slice());
                preferred.as_slice()
            }
        };
        copy_prefix(&mut self.p, anchor);
        self.form_rows(jacobian, m)?;
        let (from, mut guessing) = match self.settings.warm_start() {
            WarmStart::PreviousTick if self.solved_once => (Start::Previous, 0),
            WarmStart::Empty => (Start::Empty, 0),
            // α is outside the guess's criterion (right on 1/6 of random cold ticks with it, 2/3 without).
            _ if self.nv > self.n => (Start::Violators, 0),
            _ => {
                // The guess (module docs) writes `out`, cleared for the tick; failed, the violators.
                let guessed = self.guess.solve_raw(problem, out);
                self.guess.commit();
                out.saturations.clear();
                guessed.map_or((Start::Violators, 0), |g| (Start::Guess, g.iterations()))
            }
        };
        let (lower, upper) = (bounds.lower.as_slice(), bounds.upper.as_slice());
        let (clipped, asked) = (out.clipped().as_slice(), problem.asked().as_slice());
        self.start(lower, upper, clipped, asked, from);
        for r in &mut self.reports {
            (r.iterations, r.converged) = (0, true);
        }
        // The kept pass counts one iteration per sub-level: only within the cap.
        let tried = matches!(from, Start::Previous | Start::Guess)
            && self.iteration_bound().saturating_sub(guessing) > self.subs.len();
        let kept = tried && self.solve_kept()?;
        if !kept && (tried || from == Start::Guess) {
            // A wrong guess is dropped, not corrected: from it the iterations can end on another
            // decision of a level near the rank rule than from the violators.
            let guessed = from == Start::Guess;
            let again = if guessed { Start::Violators } else { from };
            guessing += usize::from(guessed && tried) * (self.subs.len() + 1);
            self.start(lower, upper, clipped, asked, again);
        }
        let cap = self.iteration_bound().saturating_sub(guessing);
        let (mut total, mut converged) = (0, true);
        if kept {
            // One solve per sub-level.
            for sub in &self.subs {
                if let Some(report) = self.reports.get_mut(sub.level) {
                    report.iterations += 1;
                }
            }
            self.path = TickPath::Kept;
            self.report();
            self.finish(out)?;
            return Ok(Solved::exact(guessing + self.subs.len() + 1));
        }
        for s in 0..=self.subs.len() {
            let (it, ok) = self.solve_sub(s, cap.saturating_sub(total))?;
            total += it;
            converged &= ok;
            if let Some(sub) = self.subs.get(s) {
                if let Some(report) = self.reports.get_mut(sub.level) {
                    report.iterations += it;
                    report.converged &= ok;
                }
                if sub.alpha_fit {
                    // α stays where its fit left it for the levels below.
                    let Some(a) = self.alpha_var.at(sub.level) else {
                        return out_of_range(Err(BUG));
                    };
                    self.pin_alpha(a, s);
                }
            }
        }
        self.path = TickPath::ActiveSet;
        self.report();
        self.finish(out)?;
        Ok(if converged {
            Solved::exact(guessing + total)
        } else {
            Solved::capped(guessing + total)
        })
    }

    /// After its level α stays where its fit left it. A held α is pinned, so no level below
    /// prices it. A free one is fixed by the fit's row on F, or by its level's rows when no
    /// direction is left; but when the fit's row was dependent with directions left (the level's
    /// rows fixed α up to the rank tolerance), the levels below could still move it along that
    /// remainder, by up to τ times their step, so it is held where it is.
    fn pin_alpha(&mut self, a: usize, fit: usize) {
        if self.state.at(a) == Held::Free {
            if self.hls.valid() && (self.hls.rank(fit) > 0 || self.hls.left_after(fit) == 0) {
                return;
            }
            let value = self.x.at(a).clamp(0.0, 1.0);
            for bound in [&mut self.lo, &mut self.hi, &mut self.x] {
                bound.put(a, value);
            }
            self.hold(a, Held::Lower);
            self.hls.invalidate();
        }
        self.pinned.put(a, true);
        self.pinned_by.put(a, usize::MAX);
    }

    /// The answer and the held actuators with their prices; this tick's working set staged
    /// for the next.
    fn finish(&mut self, out: &mut Draft<N>) -> Result<(), TickError> {
        let n = self.n;
        let x = self.x.span(..n);
        if !x.iter().all(|v| v.is_finite()) {
            return Err(TickError::Overflow);
        }
        copy_prefix(out.command.as_mut_slice(), x);
        self.pending.clear();
        for &i in &self.working {
            let single_point = self.lo.at(i) == self.hi.at(i);
            let held = if self.state.at(i) == Held::Lower {
                Side::Lower
            } else {
                Side::Upper
            };
            if i >= n {
                // An α at a bound of [0, 1] (not one held where its fit left it).
                if !single_point {
                    push_within(&mut self.pending, (i, held));
                }
                continue;
            }
            let g = self.g.at(i);
            // A single-point box: the side whose relaxation would lower the final cost.
            let side = match single_point {
                true if g < 0.0 => Side::Upper,
                true => Side::Lower,
                false => held,
            };
            if !single_point {
                push_within(&mut self.pending, (i, side));
            }
            let mut s = Saturation::new(i, side);
            s.multiplier = Some(if self.pinned.at(i) && self.pinned_by.at(i) != usize::MAX {
                self.pinned_price.at(i)
            } else if side == Side::Lower {
                g
            } else {
                -g
            });
            push_or_grow(&mut out.saturations, s)?;
        }
        Ok(())
    }

    /// Each level's achieved error and α at the tick's command, from its rows √Q_k·[J_k, −v_k]:
    /// J_k·u − v_k = (C_r·x + c_α·(1 − α)) / √Q on a scaled level's row, C_r·x − d_r on another.
    fn report(&mut self) {
        let nv = self.nv;
        if nv == 0 {
            return out_of_range(());
        }
        let umax = self.x.span(..self.n).iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        for (report, alpha) in self.reports.iter_mut().zip(&self.alpha_var) {
            (report.cost, report.alpha) = (0.0, alpha.map(|a| self.x.at(a)));
        }
        let mut sums = [0.0; 3];
        let mut level = usize::MAX;
        for (s, sub) in self.subs.iter().enumerate().filter(|(_, sub)| !sub.alpha_fit) {
            let alpha = self.alpha_var.at(sub.level);
            let (mut e2, mut v2) = (0.0, 0.0);
            for (row, &d) in self
                .c
                .span(sub.rows.start * nv..sub.rows.end * nv)
                .chunks_exact(nv)
                .zip(self.d.span(sub.rows.clone()))
            {
                let (e, wv) = match alpha {
                    Some(a) => (dot(row, &self.x) + row.at(a) * (1.0 - self.x.at(a)), -row.at(a)),
                    None => (dot(row, &self.x) - d, d),
                };
                e2 += e * e;
                v2 += wv * wv;
            }
            // ‖√Q_k·J_k‖²_F: the rows' norms without an α column.
            let a2 = alpha.map_or(0.0, |_| v2);
            let j2 = self.norm.at(s) * self.norm.at(s) - a2;
            if level != sub.level {
                level = sub.level;
                sums = [0.0; 3];
            }
            sums = [sums[0] + e2, sums[1] + v2, sums[2] + j2];
            let Some(r) = self.reports.get_mut(level) else {
                return out_of_range(());
            };
            r.cost = 0.5 * sums[0];
            r.residual = sqrt(sums[0]);
            let scale = sqrt(sums[1]) + sqrt(sums[2].max(0.0)) * umax;
            r.limited = r.residual > 1e-9 * scale || r.alpha.is_some_and(|a| a < 1.0 - 1e-9);
        }
    }
}

impl<M: Dim, N: Dim> ControlAllocator<M, N> for Prioritized<M, N>
where
    DefaultAllocator: Allocates<M, N>,
{
    fn solve_raw(&mut self, problem: &Problem<'_, M, N>, draft: &mut Draft<N>) -> Result<Solved, TickError> {
        self.solve_tick(problem, draft)
    }

    fn commit(&mut self) {
        core::mem::swap(&mut self.previous, &mut self.pending);
        self.solved_once = true;
    }

    fn weights(&self) -> Option<&Weights<M, N>> {
        Some(self.guess.weights())
    }

    fn boundary_tolerance(&self) -> f64 {
        self.settings.active_set.boundary_tolerance()
    }

    fn reset(&mut self) {
        self.previous.clear();
        self.pending.clear();
        self.solved_once = false;
        self.guess.reset();
    }

    fn name(&self) -> &'static str {
        "prioritized"
    }
}
