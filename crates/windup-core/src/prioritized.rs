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
//! adds its rows as equality rows for the levels below it. Each level is one convex QP over the
//! box with those equality rows, solved exactly by a primal active-set method (below); the
//! last, with R > 0, has a unique answer.
//!
//! A level may instead be **direction-preserving** ([`Level::scaled`]): it keeps the direction
//! of its demand v_k and scales its magnitude, J_k·u = α·v_k with α ∈ [0, 1] as large as the box
//! and the higher levels allow (the SNS / scaled-IK behaviour). It is solved as two lexicographic
//! sub-levels over (u, α): first ½‖J_k·u − α·v_k‖²_{Q_k} (zero when the direction is reachable),
//! then ½(α − 1)²; α then stays fixed for the levels below.
//!
//! ## One level's QP
//!
//! Variables x (the n actuators and one α per scaled level), box lo ≤ x ≤ hi, equality rows
//! E·x = const (the higher levels' rows, unit norm), objective ½‖C·x − d‖² + ½Σρ_i(x_i − p_i)².
//! The iterate is always admissible and satisfies the equality rows; with W the held actuators
//! and F the free ones, each iteration takes the step d_F minimising the objective with
//! E_F·d_F = 0: a column-pivoted Householder QR of E_Fᵀ gives the rank of the equality rows on the
//! free actuators (rows dependent there are implied and dropped, which also keeps the
//! multipliers unique) and an orthonormal basis Z of its null space; the reduced Hessian ZᵀHZ is
//! factored as LDLᵀ, a pivot below the rank tolerance counting as an exact zero (a rank-deficient
//! level: the objective is flat along that direction, and the step takes no part of it). A step
//! that leaves the box stops at the first bound (ratio test), which joins W; a full step is
//! priced: the equality multipliers μ = −(E_Fᵀ)⁺g_F and the bound prices λ_i = ±(g_i + E_iᵀμ), and
//! the most negative below the tolerance is released. Bounds a level prices strictly positive
//! hold at every minimiser of that level, so they are pinned for the levels below (false
//! negatives are harmless: the equality rows still describe S_k exactly).
//!
//! ## The kept working set
//!
//! A tick first tries the previous tick's final working set as it stands: with those bounds
//! held, one Gaussian elimination of every level's rows on the free actuators, its pivots taken
//! level by level, factors all the levels at once, each level is solved once along the
//! directions the levels above left free, and the answer is then *proven* — for every
//! level, the gradient plus the multipliers of the levels above vanishes on the free actuators
//! and every held bound's price has its sign (see `kept.rs`). Only a tick whose working set
//! changed, or whose proof fails, runs the active-set iterations above; the answer is the same
//! lexicographic optimum either way. The nested factors are kept while J and the working set
//! repeat bit for bit (and v, where a level keeps its direction); on their 16th reuse (a
//! multirotor's fixed effectiveness) the levels' steps are replaced by their linear map from
//! the targets, the held values and u_p, built once in that tick; while only J moves (an arm),
//! the elimination keeps its pivot order without a search as long as that order passes the
//! search's own checks. A tick on the kept working
//! set, however its steps ran, reports one iteration per sub-level (two for a scaled level, one
//! for the final regularisation); [`Prioritized::last_path`] says which path ran.

use alloc::vec;
use alloc::vec::Vec;

use nalgebra::{allocator::Allocator, DefaultAllocator, Dim};

use crate::active_set::{dot, dot_k, iteration_cap, ldlt_solve, non_negative, small_sizes};
use crate::allocator::{Allocates, Allocation, ControlAllocator, Demand, Problem, Saturation, Solved, UnmetSource};
use crate::bounds::Side;
use crate::error::{SetupError, TickError};
use crate::weights::Weights;

// The square root of the norms for the Householder reflectors and the scales.
use crate::math::sqrt;

mod kept;
use kept::Kept;

/// Householder QR with column pivoting of the k × ne block `a` (column-major, leading dimension
/// `ld`): R on and above the diagonal, each reflector H = I − τ·w·wᵀ, w = (1, v), with v below
/// the diagonal and τ in `tau`, the column order in `perm`. The next column is the one of
/// largest remaining norm² times its `weight` (by original index); once that is at most `tol2`
/// (or NaN) the remaining columns count as dependent on the ones before. Returns the rank.
#[allow(clippy::too_many_arguments)]
fn pivoted_qr(
    a: &mut [f64],
    ld: usize,
    k: usize,
    ne: usize,
    tau: &mut [f64],
    perm: &mut [usize],
    colnorm: &mut [f64],
    tol2: f64,
    weight: impl Fn(usize) -> f64,
) -> usize {
    small_sizes!(
        k,
        pivoted_qr_k(a, ld, ne, tau, perm, colnorm, tol2, &weight),
        0,
        pivoted_qr_any(a, ld, k, ne, tau, perm, colnorm, tol2, weight)
    )
}

/// [`pivoted_qr`] for K rows known at compile time: each column an array, the same operations
/// in the same order as [`pivoted_qr_any`] (so the same bits).
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn pivoted_qr_k<const K: usize>(
    a: &mut [f64],
    ld: usize,
    ne: usize,
    tau: &mut [f64],
    perm: &mut [usize],
    colnorm: &mut [f64],
    tol2: f64,
    weight: &impl Fn(usize) -> f64,
) -> usize {
    let column = |a: &[f64], col: usize| -> [f64; K] { a[col * ld..col * ld + K].try_into().expect("K rows") };
    for col in 0..ne {
        perm[col] = col;
        colnorm[col] = dot_k::<K>(&column(a, col), &column(a, col));
    }
    let mut rank = 0;
    while rank < K.min(ne) {
        let j = rank;
        if !pivot_into_place(a, ld, K, j, ne, perm, colnorm, tol2, &weight) {
            break;
        }
        let mut cj = column(a, j);
        let norm = sqrt(colnorm[j]);
        let x0 = cj[j];
        let beta = if x0 >= 0.0 { -norm } else { norm };
        let v0 = x0 - beta;
        let inv = 1.0 / v0;
        for t in &mut cj[j + 1..] {
            *t *= inv;
        }
        tau[j] = -v0 / beta;
        cj[j] = beta;
        a[j * ld..j * ld + K].copy_from_slice(&cj);
        for c in j + 1..ne {
            let mut col = column(a, c);
            // (An empty dot is +0, a non-empty one starts from −0, as in `dot`.)
            let zero = if j + 1 < K { -0.0 } else { 0.0 };
            let mut d = zero;
            for t in j + 1..K {
                d += cj[t] * col[t];
            }
            let s = tau[j] * (col[j] + d);
            col[j] -= s;
            let mut norm2 = zero;
            for t in j + 1..K {
                col[t] -= s * cj[t];
                norm2 += col[t] * col[t];
            }
            colnorm[c] = norm2;
            a[c * ld..c * ld + K].copy_from_slice(&col);
        }
        rank += 1;
    }
    rank
}

/// Move the column of largest remaining norm² times its weight, from column j on, to column
/// j (the `k` rows of `a`, its order in `perm`, its norm in `colnorm` with it). False if that
/// largest value is at most `tol2` or NaN: the remaining columns are dependent.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn pivot_into_place(
    a: &mut [f64],
    ld: usize,
    k: usize,
    j: usize,
    ne: usize,
    perm: &mut [usize],
    colnorm: &mut [f64],
    tol2: f64,
    weight: &impl Fn(usize) -> f64,
) -> bool {
    let (mut best, mut best_w) = (j, colnorm[j] * weight(perm[j]));
    for col in j + 1..ne {
        let w = colnorm[col] * weight(perm[col]);
        if w > best_w {
            (best, best_w) = (col, w);
        }
    }
    if best_w.is_nan() || best_w <= tol2 {
        return false;
    }
    if best != j {
        let (head, tail) = a.split_at_mut(best * ld);
        head[j * ld..j * ld + k].swap_with_slice(&mut tail[..k]);
        perm.swap(j, best);
        colnorm.swap(j, best);
    }
    true
}

/// [`pivoted_qr`] for any number of rows.
#[allow(clippy::too_many_arguments)]
fn pivoted_qr_any(
    a: &mut [f64],
    ld: usize,
    k: usize,
    ne: usize,
    tau: &mut [f64],
    perm: &mut [usize],
    colnorm: &mut [f64],
    tol2: f64,
    weight: impl Fn(usize) -> f64,
) -> usize {
    for col in 0..ne {
        perm[col] = col;
        let c = &a[col * ld..col * ld + k];
        colnorm[col] = dot(c, c);
    }
    let mut rank = 0;
    while rank < k.min(ne) {
        let j = rank;
        if !pivot_into_place(a, ld, k, j, ne, perm, colnorm, tol2, &weight) {
            break;
        }
        // The reflector mapping column j to (β, 0, ...).
        let (head, tail) = a.split_at_mut((j + 1) * ld);
        let cj = &mut head[j * ld..j * ld + k];
        let norm = sqrt(colnorm[j]);
        let x0 = cj[j];
        let beta = if x0 >= 0.0 { -norm } else { norm };
        let v0 = x0 - beta;
        let inv = 1.0 / v0;
        for t in &mut cj[j + 1..] {
            *t *= inv;
        }
        tau[j] = -v0 / beta;
        cj[j] = beta;
        let w = &cj[j + 1..];
        for (c, col) in tail.chunks_mut(ld).take(ne - j - 1).enumerate() {
            let col = &mut col[j..k];
            let s = tau[j] * (col[0] + dot(w, &col[1..]));
            col[0] -= s;
            for (x, &wt) in col[1..].iter_mut().zip(w) {
                *x -= s * wt;
            }
            // The trailing norm of the column, computed afresh: a downdate would cancel
            // catastrophically exactly when the column is dependent.
            colnorm[j + 1 + c] = dot(&col[1..], &col[1..]);
        }
        rank += 1;
    }
    rank
}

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

/// Relative round-off of a pivot of a formed Gram matrix (ZᵀHZ): below this share of its
/// largest diagonal a pivot is indistinguishable from zero.
const GRAM_ROUND_OFF: f64 = 1e3 * f64::EPSILON;

/// Settings of [`Prioritized`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrioritizedSettings {
    max_iterations: Option<usize>,
    kkt_tolerance: f64,
    pin_tolerance: f64,
    rank_tolerance: f64,
    boundary_tolerance: f64,
    warm_start: bool,
}

impl Default for PrioritizedSettings {
    fn default() -> Self {
        Self {
            max_iterations: None,
            kkt_tolerance: 1e-12,
            pin_tolerance: 1e-8,
            rank_tolerance: 1e-10,
            boundary_tolerance: 1e-12,
            warm_start: true,
        }
    }
}

impl PrioritizedSettings {
    /// The iteration cap per level (subproblem solves); `None` means 4·(n + scaled levels) + 16.
    pub fn max_iterations(&self) -> Option<usize> {
        self.max_iterations
    }

    /// Relative tolerance on the bound prices: a held bound is released when its price is below
    /// −tolerance · (the level's gradient scale).
    pub fn kkt_tolerance(&self) -> f64 {
        self.kkt_tolerance
    }

    /// Relative price above which a level's held bound is pinned for the levels below it.
    pub fn pin_tolerance(&self) -> f64 {
        self.pin_tolerance
    }

    /// Relative tolerance of the rank decisions (equality rows dependent on the free actuators,
    /// flat directions of a level's objective).
    pub fn rank_tolerance(&self) -> f64 {
        self.rank_tolerance
    }

    /// How far outside its box (actuator units) an iterate may lie and still count as inside.
    pub fn boundary_tolerance(&self) -> f64 {
        self.boundary_tolerance
    }

    /// Whether each level starts from the previous tick's working set.
    pub fn warm_start(&self) -> bool {
        self.warm_start
    }

    /// Cap the iterations per level (≥ 1).
    pub fn with_max_iterations(mut self, max_iterations: usize) -> Result<Self, SetupError> {
        self.max_iterations = Some(iteration_cap(max_iterations)?);
        Ok(self)
    }

    /// Set the relative price tolerance (finite, ≥ 0).
    pub fn with_kkt_tolerance(mut self, tolerance: f64) -> Result<Self, SetupError> {
        self.kkt_tolerance = non_negative("kkt_tolerance", tolerance)?;
        Ok(self)
    }

    /// Set the relative pinning threshold (finite, ≥ 0; keep it well above the KKT tolerance:
    /// pinning a bound whose price is round-off would wrongly fix it for the levels below).
    pub fn with_pin_tolerance(mut self, tolerance: f64) -> Result<Self, SetupError> {
        self.pin_tolerance = non_negative("pin_tolerance", tolerance)?;
        Ok(self)
    }

    /// Set the relative rank tolerance (finite, in [0, 1)).
    pub fn with_rank_tolerance(mut self, tolerance: f64) -> Result<Self, SetupError> {
        if tolerance.is_nan() || tolerance >= 1.0 {
            return Err(SetupError::InvalidSetting {
                name: "rank_tolerance",
                value: tolerance,
                reason: "must be finite, >= 0 and < 1",
            });
        }
        self.rank_tolerance = non_negative("rank_tolerance", tolerance)?;
        Ok(self)
    }

    /// Set the boundary tolerance (actuator units, finite, ≥ 0).
    pub fn with_boundary_tolerance(mut self, tolerance: f64) -> Result<Self, SetupError> {
        self.boundary_tolerance = non_negative("boundary_tolerance", tolerance)?;
        Ok(self)
    }

    /// Start each level from the previous tick's working set (`true`, the default) or from the
    /// violators of the box.
    pub fn with_warm_start(mut self, warm_start: bool) -> Self {
        self.warm_start = warm_start;
        self
    }
}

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
    /// Whether the level's demand was not met: its residual above 1e-9 of its scale, or α < 1.
    /// The first such level is the one the box (or the rank of J, or the higher levels) limited.
    pub limited: bool,
    /// Active-set iterations the level took (both sub-levels of a scaled level); a tick that
    /// kept the previous working set counts one solve per sub-level.
    pub iterations: usize,
    /// Whether the level's iterations converged.
    pub converged: bool,
}

impl LevelReport {
    /// Cost, residual, α and the "limited" test from the level's squared weighted error `e2`
    /// and the scale of its demand, ‖√Q_k·v_k‖ + ‖√Q_k·J_k‖_F·max|u|, given as ‖√Q_k·v_k‖²
    /// (`v2`), ‖√Q_k·J_k‖²_F (`j2`) and max|u| (`umax`).
    fn measure(&mut self, e2: f64, (v2, j2, umax): (f64, f64, f64), alpha: Option<f64>) {
        self.cost = 0.5 * e2;
        self.residual = sqrt(e2);
        self.alpha = alpha;
        // ‖e‖ > 10⁻⁹·scale, squared. The square without its cross term, s, bounds it: s ≤
        // scale² ≤ 2s, which decides all but a residual within a factor √2 of the threshold
        // without the cross term's square root.
        let s = v2 + j2 * umax * umax;
        let limited = if e2 > 2e-18 * s {
            true
        } else if e2 <= 1e-18 * s {
            false
        } else {
            e2 > 1e-18 * (s + 2.0 * umax * sqrt(v2 * j2))
        };
        self.limited = limited || alpha.is_some_and(|a| a < 1.0 - 1e-9);
    }
}

/// How the last tick was solved (see "The kept working set" in the module docs): for monitoring
/// a real-time loop, and for tests that must see which path ran. Every path gives the same
/// lexicographic optimum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum TickPath {
    /// The active-set iterations (no tick yet, a changed working set, or a declined proof).
    #[default]
    ActiveSet,
    /// The previous tick's working set, its nested factors formed this tick.
    KeptFactored,
    /// The previous tick's working set on the factors of an earlier tick (J, the working set
    /// and, with a scaled level, v repeated bit for bit).
    KeptReused,
    /// As [`TickPath::KeptReused`], the steps run as their linear map.
    KeptMapped,
}

impl TickPath {
    /// The path's name in the Python package's reports: `active-set`, `kept-factored`,
    /// `kept-reused` or `kept-mapped`.
    pub fn name(self) -> &'static str {
        match self {
            Self::ActiveSet => "active-set",
            Self::KeptFactored => "kept-factored",
            Self::KeptReused => "kept-reused",
            Self::KeptMapped => "kept-mapped",
        }
    }
}

/// Where a variable stands in the working set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Held {
    Free,
    Lower,
    Upper,
}

/// The exact lexicographic optimum of prioritised levels over the box (see the
/// [module docs](self)). Same contract as the other allocators; allocation-free per tick once
/// built; both problem forms (the paper's ideal command: v = J·q, u_p = clamp(q)).
///
/// ```
/// use windup_core::{Allocation, Bounds, ControlAllocator, Level, Limit, Prioritized,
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
    weights: Weights<M, N>,
    settings: PrioritizedSettings,
    levels: Vec<Level>,
    /// The α variable of each level (its index in x), for scaled levels.
    alpha_var: Vec<Option<usize>>,
    m_len: usize,
    n_len: usize,
    /// n + the number of scaled levels.
    nv: usize,
    reports: Vec<LevelReport>,
    /// Iterate (nv) and its box.
    x: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    state: Vec<Held>,
    /// Held for the rest of the tick (single-point box, a bound a higher level priced, an α).
    pinned: Vec<bool>,
    /// The level that pinned a variable (`usize::MAX`: its box is a single point).
    pinned_by: Vec<usize>,
    /// Price of each held bound at the last pricing.
    lambda: Vec<f64>,
    /// Price of a pinned bound at the level that pinned it.
    pinned_price: Vec<f64>,
    /// The demanded output v (m; J·q in the paper's form).
    v: Vec<f64>,
    /// Equality rows (row-major, ne × nv, each of unit norm).
    e: Vec<f64>,
    ne: usize,
    /// The level objective's rows C (row-major, nc × nv), d, ρ and the anchor p.
    c: Vec<f64>,
    nc: usize,
    d: Vec<f64>,
    rho: Vec<f64>,
    p: Vec<f64>,
    /// C·x − d (nc) and the gradient (nv).
    res: Vec<f64>,
    g: Vec<f64>,
    free: Vec<usize>,
    working: Vec<usize>,
    /// QR of E_Fᵀ (k × ne, column-major, leading dimension nv): R above the diagonal, the
    /// reflectors below (with `tau`), the column order in `perm`, the rank in `rank`.
    qr: Vec<f64>,
    tau: Vec<f64>,
    perm: Vec<usize>,
    colnorm: Vec<f64>,
    rank: usize,
    mu: Vec<f64>,
    /// Null-space basis Z (k × z, column-major, leading dimension nv).
    z: Vec<f64>,
    /// C_F·Z (nc × z, column-major, leading dimension m).
    cz: Vec<f64>,
    /// LDLᵀ of ZᵀHZ (leading dimension nv) and 1 / D (0 for a flat direction).
    l: Vec<f64>,
    inv: Vec<f64>,
    y: Vec<f64>,
    step: Vec<f64>,
    /// The previous tick's final working set of each sub-level (actuator, side).
    previous: Vec<Vec<(usize, Side)>>,
    /// This tick's, swapped into `previous` only when the tick succeeds (a failed tick leaves
    /// the allocator's state unchanged).
    pending: Vec<Vec<(usize, Side)>>,
    /// The kept-working-set path's workspace (see [`kept`]).
    kept: Kept,
    /// How the last tick was solved.
    path: TickPath,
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
        let mut owner: Vec<Option<usize>> = vec![None; m];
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
                if let Some(first) = owner[row] {
                    return Err(SetupError::OverlappingLevels { row, first, second: k });
                }
                owner[row] = Some(k);
            }
        }
        if let Some(row) = owner.iter().position(Option::is_none) {
            return Err(SetupError::MissingRow { row });
        }
        let mut nv = n;
        let alpha_var = levels
            .iter()
            .map(|l| {
                l.scale.then(|| {
                    nv += 1;
                    nv - 1
                })
            })
            .collect();
        // Two sub-levels per scaled level, one per other level, one for R.
        let subs = levels.iter().map(|l| 1 + usize::from(l.scale)).sum::<usize>() + 1;
        let mm = m.max(1);
        let kept = Kept::new(levels, weights.q().as_slice(), m, n, nv);
        Ok(Self {
            weights,
            settings,
            levels: levels.to_vec(),
            alpha_var,
            m_len: m,
            n_len: n,
            nv,
            reports: vec![LevelReport::default(); levels.len()],
            x: vec![0.0; nv],
            lo: vec![0.0; nv],
            hi: vec![0.0; nv],
            state: vec![Held::Free; nv],
            pinned: vec![false; nv],
            pinned_by: vec![0; nv],
            lambda: vec![0.0; nv],
            pinned_price: vec![0.0; nv],
            v: vec![0.0; m],
            e: vec![0.0; mm * nv],
            ne: 0,
            c: vec![0.0; mm * nv],
            nc: 0,
            d: vec![0.0; mm],
            rho: vec![0.0; nv],
            p: vec![0.0; nv],
            res: vec![0.0; mm],
            g: vec![0.0; nv],
            free: Vec::with_capacity(nv),
            working: Vec::with_capacity(nv),
            qr: vec![0.0; nv * mm],
            tau: vec![0.0; mm],
            perm: vec![0; mm],
            colnorm: vec![0.0; mm],
            rank: 0,
            mu: vec![0.0; mm],
            z: vec![0.0; nv * nv],
            cz: vec![0.0; mm * nv],
            l: vec![0.0; nv * nv],
            inv: vec![0.0; nv],
            y: vec![0.0; nv],
            step: vec![0.0; nv],
            previous: (0..subs).map(|_| Vec::with_capacity(nv)).collect(),
            pending: (0..subs).map(|_| Vec::with_capacity(nv)).collect(),
            kept,
            path: TickPath::ActiveSet,
        })
    }

    /// The weights Q and R.
    pub fn weights(&self) -> &Weights<M, N> {
        &self.weights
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

    /// The iteration cap of each sub-level: the setting, or 4·(n + scaled levels) + 16.
    fn level_cap(&self) -> usize {
        self.settings.max_iterations.unwrap_or(4 * self.nv + 16)
    }

    /// The most iterations (subproblem solves) a tick takes: the cap of each sub-level (two per
    /// direction-preserving level, one per other level, one for the final regularisation)
    /// times their number. A tick that reaches a cap returns its best admissible iterate,
    /// reported as not converged.
    pub fn iteration_bound(&self) -> usize {
        let subs = self.levels.len() + (self.nv - self.n_len) + 1;
        self.level_cap() * subs
    }

    /// How the last tick was solved.
    pub fn last_path(&self) -> TickPath {
        self.path
    }

    /// The first level (0-based) whose demand the last tick did not meet, if any.
    pub fn first_limited(&self) -> Option<usize> {
        self.reports.iter().position(|r| r.limited)
    }

    /// The level (0-based) whose price pinned actuator `i` in the last tick: `Some(k)` if level k
    /// held it with a positive price, `None` if it was free, held only by the final
    /// regularisation, or its box is a single point.
    pub fn pinned_by(&self, i: usize) -> Option<usize> {
        (i < self.n_len && self.pinned[i] && self.pinned_by[i] != usize::MAX && self.pinned_by[i] < self.levels.len())
            .then(|| self.pinned_by[i])
    }

    #[inline(always)]
    fn m(&self) -> usize {
        M::try_to_usize().unwrap_or(self.m_len)
    }

    #[inline(always)]
    fn n(&self) -> usize {
        N::try_to_usize().unwrap_or(self.n_len)
    }

    /// ½‖C·x − d‖² + ½Σρ(x − p)²'s gradient into `g` (all variables), C·x − d into `res`.
    fn gradient(&mut self) {
        let nv = self.nv;
        for r in 0..self.nc {
            self.res[r] = dot(&self.c[r * nv..(r + 1) * nv], &self.x) - self.d[r];
        }
        for i in 0..nv {
            self.g[i] = self.rho[i] * (self.x[i] - self.p[i]);
        }
        for r in 0..self.nc {
            let e = self.res[r];
            if e != 0.0 {
                for (g, &c) in self.g.iter_mut().zip(&self.c[r * nv..(r + 1) * nv]) {
                    *g += c * e;
                }
            }
        }
    }

    /// The scale of the price tests: max_i (‖C_i‖·‖d‖ + ρ_i|p_i|) + max_i (‖C_i‖² + ρ_i)·max|x|.
    fn gradient_scale(&self) -> f64 {
        let nv = self.nv;
        let dnorm = sqrt(dot(&self.d[..self.nc], &self.d[..self.nc]));
        let xmax = self.x.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        let (mut b, mut h) = (0.0_f64, 0.0_f64);
        for i in 0..nv {
            let ci: f64 = (0..self.nc).map(|r| self.c[r * nv + i] * self.c[r * nv + i]).sum();
            b = b.max(sqrt(ci) * dnorm + self.rho[i] * self.p[i].abs());
            h = h.max(ci + self.rho[i]);
        }
        (b + h * xmax).max(f64::MIN_POSITIVE)
    }

    /// Householder QR with column pivoting of E_Fᵀ (k × ne): its rank and, in `z`, an
    /// orthonormal basis of the null space of E_F (k × (k − rank)); with no equality rows left on
    /// the free actuators Z = I, which [`Self::reduced_step`] then skips.
    fn factor_constraints(&mut self) {
        let (nv, k, ne) = (self.nv, self.free.len(), self.ne);
        let qr = &mut self.qr[..nv * ne.max(1)];
        for col in 0..ne {
            let (dst, row) = (&mut qr[col * nv..col * nv + k], &self.e[col * nv..(col + 1) * nv]);
            for (d, &i) in dst.iter_mut().zip(&self.free) {
                *d = row[i];
            }
        }
        // The rows are unit vectors on all variables, so a small norm on the free actuators
        // means the row is dependent there.
        let tol2 = self.settings.rank_tolerance * self.settings.rank_tolerance;
        let rank = pivoted_qr(
            qr,
            nv,
            k,
            ne,
            &mut self.tau,
            &mut self.perm,
            &mut self.colnorm,
            tol2,
            |_| 1.0,
        );
        self.rank = rank;
        if rank == 0 {
            return;
        }
        // Z = Q·[0; I]: the identity's last k − rank columns through the reflectors in reverse.
        let zc = k - rank;
        for c in 0..zc {
            let col = &mut self.z[c * nv..c * nv + k];
            col.fill(0.0);
            col[rank + c] = 1.0;
        }
        for j in (0..rank).rev() {
            let (tau, w) = (self.tau[j], &qr[j * nv + j + 1..j * nv + k]);
            for col in self.z.chunks_mut(nv).take(zc) {
                let col = &mut col[j..k];
                let s = tau * (col[0] + dot(w, &col[1..]));
                col[0] -= s;
                for (x, &wt) in col[1..].iter_mut().zip(w) {
                    *x -= s * wt;
                }
            }
        }
    }

    /// The step d_F = Z·y, y minimising the objective along Z (flat directions take no part),
    /// into `step` (order of `free`).
    fn reduced_step(&mut self) {
        let (nv, m, k) = (self.nv, self.m().max(1), self.free.len());
        let zc = k - self.rank;
        let identity = self.rank == 0;
        // C_F·Z (C_F itself when Z = I).
        for c in 0..zc {
            let dst = &mut self.cz[c * m..c * m + self.nc];
            if identity {
                let i = self.free[c];
                for (r, d) in dst.iter_mut().enumerate() {
                    *d = self.c[r * nv + i];
                }
            } else {
                let z = &self.z[c * nv..c * nv + k];
                for (r, d) in dst.iter_mut().enumerate() {
                    let row = &self.c[r * nv..(r + 1) * nv];
                    *d = self.free.iter().zip(z).map(|(&i, &zt)| row[i] * zt).sum();
                }
            }
        }
        // ZᵀHZ = (C_F Z)ᵀ(C_F Z) + Zᵀ diag(ρ_F) Z (lower triangle) and −Zᵀg_F.
        let mut diag = 0.0_f64;
        for c in 0..zc {
            let cc = &self.cz[c * m..c * m + self.nc];
            for r in c..zc {
                let mut s = dot(&self.cz[r * m..r * m + self.nc], cc);
                if identity {
                    if r == c {
                        s += self.rho[self.free[c]];
                    }
                } else {
                    let (zr, zc_) = (&self.z[r * nv..r * nv + k], &self.z[c * nv..c * nv + k]);
                    for ((&i, &a), &b) in self.free.iter().zip(zr).zip(zc_) {
                        s += self.rho[i] * a * b;
                    }
                }
                self.l[r + c * nv] = s;
            }
            diag = diag.max(self.l[c + c * nv]);
            self.y[c] = if identity {
                -self.g[self.free[c]]
            } else {
                -self
                    .free
                    .iter()
                    .zip(&self.z[c * nv..c * nv + k])
                    .map(|(&i, &zt)| zt * self.g[i])
                    .sum::<f64>()
            };
        }
        // LDLᵀ; a pivot at the rank tolerance of the largest diagonal is a flat direction. The
        // pivots are squares of the level's singular values, so the tolerance enters squared,
        // floored at the round-off of the formed ZᵀHZ: a level whose singular values span 1.8e5
        // (pivots 3e-11 of the diagonal) is not flat, and stepping along it moved a draw's
        // top-level cost by 2e-5.
        let floor = (self.settings.rank_tolerance * self.settings.rank_tolerance).max(GRAM_ROUND_OFF) * diag;
        for j in 0..zc {
            let dj = self.l[j + j * nv];
            if dj.is_nan() || dj <= floor {
                for r in j..zc {
                    self.l[r + j * nv] = 0.0;
                }
                self.l[j + j * nv] = 1.0;
                self.inv[j] = 0.0;
                continue;
            }
            let inv = 1.0 / dj;
            self.inv[j] = inv;
            let (head, tail) = self.l.split_at_mut((j + 1) * nv);
            let lj = &head[j * nv..j * nv + zc];
            for (c, col) in tail.chunks_mut(nv).take(zc - j - 1).enumerate() {
                let c = j + 1 + c;
                let f = lj[c] * inv;
                for (x, &t) in col[c..zc].iter_mut().zip(&lj[c..zc]) {
                    *x -= t * f;
                }
            }
            for t in &mut head[j * nv + j + 1..j * nv + zc] {
                *t *= inv;
            }
        }
        ldlt_solve(&self.l, nv, zc, &self.inv, &mut self.y);
        if identity {
            self.step[..k].copy_from_slice(&self.y[..k]);
        } else {
            self.step[..k].fill(0.0);
            for c in 0..zc {
                let yc = self.y[c];
                for (s, &zt) in self.step[..k].iter_mut().zip(&self.z[c * nv..c * nv + k]) {
                    *s += zt * yc;
                }
            }
        }
    }

    /// The equality multipliers μ = −(E_Fᵀ)⁺·g_F from the QR (dependent rows get 0), then each
    /// held variable's price into `lambda`; returns the position in `working` of the most
    /// negative price below `threshold` among the releasable ones.
    fn price_held(&mut self, threshold: f64) -> Option<usize> {
        let (nv, k, rank) = (self.nv, self.free.len(), self.rank);
        // Qᵀ·g_F through the reflectors, kept in `step`.
        for (t, &i) in self.free.iter().enumerate() {
            self.step[t] = self.g[i];
        }
        for j in 0..rank {
            let mut s = self.step[j];
            for t in j + 1..k {
                s += self.qr[t + j * nv] * self.step[t];
            }
            s *= self.tau[j];
            self.step[j] -= s;
            for t in j + 1..k {
                self.step[t] -= s * self.qr[t + j * nv];
            }
        }
        // R·μ_Π = −(Qᵀg_F)[..rank], R upper triangular in `qr`.
        self.mu[..self.ne].fill(0.0);
        for j in (0..rank).rev() {
            let mut s = -self.step[j];
            for c in j + 1..rank {
                s -= self.qr[j + c * nv] * self.y[c];
            }
            self.y[j] = s / self.qr[j + j * nv];
        }
        for j in 0..rank {
            self.mu[self.perm[j]] = self.y[j];
        }
        let mut release: Option<(usize, f64)> = None;
        for pos in 0..self.working.len() {
            let i = self.working[pos];
            let mut gi = self.g[i];
            for r in 0..self.ne {
                gi += self.e[r * nv + i] * self.mu[r];
            }
            let lambda = if self.state[i] == Held::Lower { gi } else { -gi };
            self.lambda[i] = lambda;
            if !self.pinned[i] && lambda < threshold && release.is_none_or(|(_, best)| lambda < best) {
                release = Some((pos, lambda));
            }
        }
        release.map(|(pos, _)| pos)
    }

    /// One level's QP from the admissible iterate and working set in `x`/`state`. Returns
    /// (iterations, converged, gradient scale).
    fn solve_level(&mut self) -> (usize, bool, f64) {
        let nv = self.nv;
        let tol = self.settings.boundary_tolerance;
        let cap = self.level_cap();
        let scale = self.gradient_scale();
        let threshold = -self.settings.kkt_tolerance * scale;
        let mut iterations = 0;
        while iterations < cap {
            iterations += 1;
            self.free.clear();
            for i in 0..nv {
                if self.state[i] == Held::Free {
                    self.free.push(i);
                }
            }
            self.gradient();
            self.factor_constraints();
            self.reduced_step();
            // Ratio test: the first bound the step meets (lowest position on a tie).
            let mut alpha = 1.0;
            let mut blocking: Option<(usize, Held)> = None;
            for (t, &i) in self.free.iter().enumerate() {
                let (xi, di) = (self.x[i], self.step[t]);
                let target = xi + di;
                let (bound, side) = if target > self.hi[i] + tol {
                    (self.hi[i], Held::Upper)
                } else if target < self.lo[i] - tol {
                    (self.lo[i], Held::Lower)
                } else {
                    continue;
                };
                let ratio = ((bound - xi) / di).clamp(0.0, 1.0);
                if ratio < alpha || blocking.is_none() {
                    alpha = ratio;
                    blocking = Some((t, side));
                }
            }
            for (t, &i) in self.free.iter().enumerate() {
                self.x[i] += alpha * self.step[t];
            }
            if let Some((t, side)) = blocking {
                let i = self.free[t];
                self.x[i] = if side == Held::Upper { self.hi[i] } else { self.lo[i] };
                self.state[i] = side;
                self.working.push(i);
                continue;
            }
            self.gradient();
            let Some(pos) = self.price_held(threshold) else {
                return (iterations, true, scale);
            };
            let i = self.working.remove(pos);
            self.state[i] = Held::Free;
        }
        // The cap: price the held bounds at the best admissible iterate for the report.
        self.free.clear();
        for i in 0..nv {
            if self.state[i] == Held::Free {
                self.free.push(i);
            }
        }
        self.gradient();
        self.factor_constraints();
        self.price_held(threshold);
        (iterations, false, scale)
    }

    /// Hold variable i at `side` (it is at that bound) unless it is already held.
    fn hold(&mut self, i: usize, side: Side) {
        if self.state[i] == Held::Free {
            self.state[i] = if side == Side::Lower { Held::Lower } else { Held::Upper };
            self.x[i] = if side == Side::Lower { self.lo[i] } else { self.hi[i] };
            self.working.push(i);
        }
    }

    /// Start the next sub-level from the current iterate: its previous-tick working set where
    /// the iterate lies at those bounds (the first sub-level moves the iterate there).
    fn warm(&mut self, sub: usize, first: bool) {
        if !self.settings.warm_start {
            return;
        }
        for t in 0..self.previous[sub].len() {
            let (i, side) = self.previous[sub][t];
            let bound = if side == Side::Lower { self.lo[i] } else { self.hi[i] };
            if bound.is_finite() && (first || self.x[i] == bound) {
                self.hold(i, side);
            }
        }
    }

    /// Keep this sub-level's final working set for the next tick.
    fn remember(&mut self, sub: usize) {
        let n = self.n();
        self.pending[sub].clear();
        for &i in &self.working {
            if i < n && !self.pinned[i] {
                let side = if self.state[i] == Held::Lower {
                    Side::Lower
                } else {
                    Side::Upper
                };
                self.pending[sub].push((i, side));
            }
        }
    }

    /// Pin the held bounds this level priced above the pin threshold; append the objective's
    /// rows (unit norm) to the equality rows.
    fn close_level(&mut self, level: usize, scale: f64) {
        let nv = self.nv;
        let threshold = self.settings.pin_tolerance * scale;
        for &i in &self.working {
            if !self.pinned[i] && self.lambda[i] > threshold {
                self.pinned[i] = true;
                self.pinned_by[i] = level;
                self.pinned_price[i] = self.lambda[i];
            }
        }
        for r in 0..self.nc {
            let row = &self.c[r * nv..(r + 1) * nv];
            let norm2 = dot(row, row);
            if norm2 > 0.0 {
                let s = 1.0 / sqrt(norm2);
                for (dst, &c) in self.e[self.ne * nv..(self.ne + 1) * nv].iter_mut().zip(row) {
                    *dst = c * s;
                }
                self.ne += 1;
            }
        }
    }

    /// The level's objective rows: √Q_k·[J_k, −v_k·e_α] and d = √Q_k·v_k (0 for a scaled level).
    fn level_objective(&mut self, level: usize, jacobian: &[f64], target: &[f64]) {
        let (m, nv, n) = (self.m(), self.nv, self.n());
        let sq = self.weights.sqrt_q().as_slice();
        let alpha = self.alpha_var[level];
        self.nc = 0;
        for t in 0..self.levels[level].rows.len() {
            let row = self.levels[level].rows[t];
            let w = sq[row];
            let dst = &mut self.c[self.nc * nv..(self.nc + 1) * nv];
            dst.fill(0.0);
            for col in 0..n {
                dst[col] = w * jacobian[row + col * m];
            }
            match alpha {
                Some(a) => {
                    dst[a] = -w * target[row];
                    self.d[self.nc] = 0.0;
                }
                None => self.d[self.nc] = w * target[row],
            }
            self.nc += 1;
        }
        self.rho.fill(0.0);
    }

    /// One tick: the answer into `out.command`, the held actuators with their prices into
    /// `out.info.saturations`, the per-level report into `reports`.
    fn solve_tick(&mut self, problem: &Problem<'_, M, N>, out: &mut Allocation<N>) -> Result<Solved, TickError>
    where
        DefaultAllocator: Allocates<M, N>,
    {
        let (m, n, nv) = (self.m(), self.n(), self.nv);
        let jacobian = problem.jacobian.as_slice();
        let bounds = problem.bounds;
        // v (J·q in the paper's form) and the R anchor u_p (clamp(q) in the paper's form).
        let anchor: &[f64] = match problem.demand {
            Demand::Command(q) => {
                for r in 0..m {
                    self.v[r] = (0..n).map(|c| jacobian[r + c * m] * q[c]).sum();
                }
                out.clipped.as_slice()
            }
            Demand::Target { output, preferred } => {
                self.v[..m].copy_from_slice(output.as_slice());
                preferred.as_slice()
            }
        };
        // The previous tick's working set, held throughout: one pass and a proof, or nothing.
        self.path = TickPath::ActiveSet;
        if self.settings.warm_start && self.kept.valid {
            if let Some(path) = self.solve_kept(jacobian, bounds.lower.as_slice(), bounds.upper.as_slice(), anchor) {
                self.path = path;
                self.kept_unmet(jacobian, &mut out.info.unmet);
                let solved = Solved::exact(self.kept.subs() + 1).with_unmet(UnmetSource::AtCommand);
                return self.finish(out, solved);
            }
            self.kept.declined();
        }
        let asked = problem.asked().as_slice();
        self.working.clear();
        self.ne = 0;
        for i in 0..n {
            (self.lo[i], self.hi[i]) = (bounds.lower[i], bounds.upper[i]);
            self.x[i] = out.clipped[i];
            self.state[i] = Held::Free;
            self.pinned[i] = false;
            if self.lo[i] == self.hi[i] {
                self.state[i] = Held::Lower;
                self.pinned[i] = true;
                self.pinned_by[i] = usize::MAX;
                self.working.push(i);
            }
        }
        // An α waits, pinned and outside the working set, for its level.
        for i in n..nv {
            (self.lo[i], self.hi[i], self.x[i]) = (1.0, 1.0, 1.0);
            self.state[i] = Held::Lower;
            self.pinned[i] = true;
        }
        self.warm(0, true);
        // Violators seed the first level on a cold start (as for the single-level allocator).
        if !self.settings.warm_start || self.previous[0].is_empty() {
            for (i, &a) in asked.iter().enumerate() {
                if a > self.hi[i] {
                    self.hold(i, Side::Upper);
                } else if a < self.lo[i] {
                    self.hold(i, Side::Lower);
                }
            }
        }
        let mut sub = 0;
        let (mut total, mut converged) = (0, true);
        let target = core::mem::take(&mut self.v);
        for level in 0..self.levels.len() {
            self.level_objective(level, jacobian, &target);
            if let Some(a) = self.alpha_var[level] {
                (self.lo[a], self.hi[a], self.x[a]) = (0.0, 1.0, 1.0);
                self.state[a] = Held::Free;
                self.pinned[a] = false;
            }
            if sub > 0 {
                self.warm(sub, false);
            }
            let (mut it, mut ok, scale) = self.solve_level();
            self.remember(sub);
            self.close_level(level, scale);
            sub += 1;
            if let Some(a) = self.alpha_var[level] {
                // Then the largest α among the best fits: ½(α − 1)².
                self.nc = 0;
                self.rho.fill(0.0);
                (self.rho[a], self.p[a]) = (1.0, 1.0);
                self.warm(sub, false);
                let (it2, ok2, scale2) = self.solve_level();
                self.remember(sub);
                self.close_level(level, scale2);
                sub += 1;
                (it, ok) = (it + it2, ok && ok2);
                self.kept.state[a] = self.state[a];
                let value = self.x[a].clamp(0.0, 1.0);
                (self.lo[a], self.hi[a], self.x[a]) = (value, value, value);
                if self.state[a] == Held::Free {
                    self.state[a] = Held::Lower;
                }
                self.pinned[a] = true;
            }
            self.reports[level].iterations = it;
            self.reports[level].converged = ok;
            total += it;
            converged &= ok;
        }
        // The final regularisation ½‖u − u_p‖²_R over the lexicographic solution set.
        self.nc = 0;
        self.rho.fill(0.0);
        self.rho[..n].copy_from_slice(self.weights.r().as_slice());
        self.p[..n].copy_from_slice(anchor);
        self.warm(sub, false);
        let (it, ok, _) = self.solve_level();
        self.remember(sub);
        total += it;
        converged &= ok;
        self.report(jacobian, &target);
        self.v = target;
        let solved = if converged {
            Solved::exact(total)
        } else {
            Solved::capped(total)
        };
        let result = self.finish(out, solved);
        if result.is_ok() {
            for i in 0..n {
                self.kept.state[i] = if self.lo[i] == self.hi[i] {
                    Held::Free
                } else {
                    self.state[i]
                };
            }
            self.kept.valid = true;
        }
        result
    }

    /// The answer, the held actuators with their prices and the sub-levels' working sets for the
    /// next tick, from `x`, `working`, `lambda` and the pins.
    fn finish(&mut self, out: &mut Allocation<N>, solved: Solved) -> Result<Solved, TickError>
    where
        DefaultAllocator: Allocates<M, N>,
    {
        let n = self.n();
        if !self.x[..n].iter().all(|v| v.is_finite()) {
            return Err(TickError::Overflow);
        }
        core::mem::swap(&mut self.previous, &mut self.pending);
        out.command.as_mut_slice().copy_from_slice(&self.x[..n]);
        for pos in 0..self.working.len() {
            let i = self.working[pos];
            if i >= n {
                continue;
            }
            let side = if self.lo[i] == self.hi[i] {
                // A single-point box: the side whose relaxation would lower the final cost.
                if self.g[i] < 0.0 {
                    Side::Upper
                } else {
                    Side::Lower
                }
            } else if self.state[i] == Held::Lower {
                Side::Lower
            } else {
                Side::Upper
            };
            let mut s = Saturation::new(i, side);
            s.multiplier = Some(if self.pinned[i] && self.pinned_by[i] != usize::MAX {
                self.pinned_price[i]
            } else {
                self.lambda[i]
            });
            out.info.saturations.push(s);
        }
        Ok(solved)
    }

    /// Each level's achieved error and α at the tick's command.
    fn report(&mut self, jacobian: &[f64], target: &[f64]) {
        let (m, n) = (self.m(), self.n());
        let sq = self.weights.sqrt_q().as_slice();
        let umax = self.x[..n].iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        for (k, level) in self.levels.iter().enumerate() {
            let (mut e2, mut v2, mut j2) = (0.0, 0.0, 0.0);
            for &row in &level.rows {
                let w = sq[row];
                let mut ju = 0.0;
                for c in 0..n {
                    let a = w * jacobian[row + c * m];
                    ju += a * self.x[c];
                    j2 += a * a;
                }
                let e = ju - w * target[row];
                e2 += e * e;
                v2 += w * w * target[row] * target[row];
            }
            let alpha = self.alpha_var[k].map(|a| self.x[a]);
            self.reports[k].measure(e2, (v2, j2, umax), alpha);
        }
    }
}

impl<M: Dim, N: Dim> ControlAllocator<M, N> for Prioritized<M, N>
where
    DefaultAllocator: Allocates<M, N>,
{
    fn solve_raw(&mut self, problem: &Problem<'_, M, N>, out: &mut Allocation<N>) -> Result<Solved, TickError> {
        self.solve_tick(problem, out)
    }

    fn weights(&self) -> Option<&Weights<M, N>> {
        Some(&self.weights)
    }

    fn boundary_tolerance(&self) -> f64 {
        self.settings.boundary_tolerance
    }

    fn reset(&mut self) {
        for p in self.previous.iter_mut().chain(&mut self.pending) {
            p.clear();
        }
        self.kept.forget();
    }

    fn name(&self) -> &'static str {
        "prioritized"
    }
}
