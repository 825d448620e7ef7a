//! The kept-working-set path of [`Prioritized`]: a tick that holds exactly the bounds the
//! previous tick ended with solves every level in one pass and proves the answer optimal, or
//! declines and leaves the tick to the active-set path (which is always exact).
//!
//! With the held set W fixed and F the free variables, the levels nest, and one Gaussian
//! elimination of the stacked rows C_F, sub-level by sub-level, factors all of them: the pivots
//! of sub-level s are taken among its own rows (the largest entry relative to its row's norm,
//! among the rows whose part on the columns not yet pivoted is above the rank tolerance), and
//! each is eliminated from the rows of its level not yet pivoted and from every row below. So
//! C_F·Π = L·U (rows in pivot order within each level), L block lower triangular by levels:
//! the rank r_s of a level on the directions the levels above left free is its pivot count, and
//! its rows past its pivots are dependent there (their remainders reach no further than the
//! rank tolerance). A level's least squares runs in its pivots' coordinates y_s = U_s·x: a
//! forward substitution when its rows are independent, a fit through L when not (Sherman–
//! Morrison for one dependent row, normal equations of size r_s for more); the columns no level
//! pivoted take ½‖u − u_p‖²_R (through T = U_B⁻¹·U_N); back-substitution through U gives x_F.
//! The multipliers of the pivot rows above a level solve U_Bᵀ·ν = −g_B and L_ρᵀ·μ = ν (the
//! other rows depend on them on F), so the proof of optimality (stationarity on F with the
//! original rows, the sign of every held bound's price, which bounds a level pins for those
//! below) costs about one gradient and two triangular solves per level. A level with no held
//! bound left to price (all pinned above it) needs stationarity only: g_F in the span of the
//! rows above, read from U, and nothing at all when those rows leave no direction of F free.
//! A level met within round-off (the usual case for the top levels) needs neither: its
//! residual's norm bounds its gradient, so μ = 0 proves it, with every held bound priced 0 (see
//! [`met`]).
//!
//! While the working set repeats, the next tick eliminates in the same order (rows, columns,
//! ranks; the free variables already stand in pivot order) without a search, row by row, and
//! keeps that order only if it passes what a search checks: each pivot above the rank tolerance
//! and within [`KEPT_PIVOT_GROWTH`] of its row's largest entry, each multiplier on its level
//! within that growth, each dependent row still dependent. Otherwise it searches again. When
//! no level has more than one dependent row, that elimination takes the steps' forward
//! substitution along, each row's target reduced with its multipliers while the row stands in
//! registers, and each level's fit of its one dependent row (its pivots first as if its rows
//! were independent, then moved along L_P⁻¹·m by the dependent row's reduced target; see
//! [`fuse_one_dependent`]). The steps are then left with the back-substitution. With no
//! direction-preserving level (no α column), the same pass also forms each row from J, with its
//! norm and target, as it reaches it, instead of reading rows formed by a pass of their own.
//!
//! The factors depend on J and W only (and on v where a level keeps its direction), so they are
//! kept while those repeat bit for bit. The steps are then linear in the targets, the held
//! values and u_p: every direction of F is set by exactly one step. So on the [`MAP_AFTER`]th
//! reuse of the same factors that map is formed, and each tick's steps are one product with it.
//! The proof still runs on the answer, so the map's round-off is checked as the steps' is, and
//! a map whose answer is declined is dropped for those factors.
//!
//! | symbol | field | meaning |
//! |---|---|---|
//! | C_s, d_s | `c`, `d` | rows and targets of sub-level s: √Q_k·[J_k, −v_k·e_α] and √Q_k·v_k, or e_α and 1 for the α fit |
//! | L, U, Π | `lu`, `urow`, `free` | the elimination in place (multipliers, then U or the remainder), each pivot's U row, the free variables in pivot order |
//! | P_s, r_s | `perm`, `rank` | sub-level s's rows in pivot order (slots `row_start[s]..`), its pivot count; its first pivot `used[s]` |
//! | m, L_sᵀ·L_s | `lrows`, `lgram` | a dependent level's fit |
//! | T | `t` | U_B⁻¹·U_N, the columns no level pivoted |
//! | G, b | `map` | the steps' map x_F = G·b, b = (d, x_W, u_p,F): G's three column blocks applied to `d`, `x[k..]` and `pf` where they stand |

use alloc::vec;
use alloc::vec::Vec;
use core::ops::Range;

use nalgebra::{allocator::Allocator, DefaultAllocator, Dim};

use super::{dot, Held, Level, Prioritized, TickPath};
use crate::active_set::{axpy, dot_any, dot_k, ldlt_solve, same_bits, small_sizes, DenseKernels, PlainKernels};
use crate::bounds::Side;
use crate::math::sqrt;

/// The stationarity left on the free variables, relative to the level's gradient scale, that
/// still counts as zero. Round-off of a well-conditioned level leaves about 1e-15; an
/// ill-conditioned one that leaves more is declined (the active-set path solves it).
const STATIONARITY: f64 = 1e-10;

/// On which reuse of the same factors the steps' linear map is built (in that tick, which then
/// applies it). Building costs about (rows + nv) runs of the steps: on the 6 × 6 benchmark that
/// tick took 16.3 k instructions, against 7.1 k for a tick that refactored in the kept pivot
/// order (8.8 k with a new search), 4.5 k for one that reused the factors and 3.8 k for one
/// that applied the map (ninth session; since then the refactoring tick takes 6.6 k and the
/// mapped one 3.7 k). The map saves about 0.6 k a tick there, so a J that repeats for fewer
/// than this many ticks never pays for it, one held for a few dozen ticks about breaks even,
/// and a multirotor's fixed effectiveness pays once.
const MAP_AFTER: u32 = 16;

/// The α count of [`Prioritized::solve_kept_sized`] that reads the variable count at run time.
const RUN_TIME: usize = usize::MAX;

/// The kept path's workspace, built once. Per-tick vectors are compact: `f` arrays follow the
/// order of `free`; rows, iterates and gradients over all variables put the free ones first,
/// then the held ones in the order of the allocator's `working` (F and W, k + nw = nv).
#[derive(Debug, Clone)]
pub(super) struct Kept {
    /// Whether `state` holds the final working set of a solved tick.
    pub(super) valid: bool,
    /// That working set (a single-point box counts as free: it is held anew every tick); an α
    /// as it stood after its own level.
    pub(super) state: Vec<Held>,
    /// The level of each sub-level, and whether it is the α fit ½(α − 1)² of a scaled level.
    sub_level: Vec<(usize, bool)>,
    /// First row of each sub-level (one entry more than sub-levels), and the output (row of J)
    /// of each row: a level's rows of Q > 0 only, since a row of weight 0 is zero in every
    /// product (a multirotor's unused force axes); `usize::MAX` for an α fit.
    row_start: Vec<usize>,
    output: Vec<usize>,
    /// Each row's target d_r as an index into `sv` (filled by `kept_targets`; the in-order
    /// pass forms d itself when it forms the rows): this tick's √Q·v per output, then 0 (a
    /// direction-preserving level's rows, which measure J_k·u − α·v_k) and 1 (an α fit).
    target: Vec<usize>,
    sv: Vec<f64>,
    /// 1 / √Q per output (0 for an output of weight 0, which has no row), and the outputs of
    /// weight 0.
    inv_sqrt_q: Vec<f64>,
    unweighted: Vec<usize>,
    /// Whether a direction-preserving level makes the rows depend on v.
    scaled: bool,
    /// The factors below are those of `key_state`, `key_j` (and `key_v` with a scaled level).
    factored: bool,
    /// Whether the pivot order (`perm`, `col_of`, `used`, `rank`) is that of a factorisation of
    /// `key_state`'s working set.
    ordered: bool,
    key_state: Vec<Held>,
    key_j: Vec<f64>,
    key_v: Vec<f64>,
    /// Each row, F then W (row-major, leading dimension nv).
    c: Vec<f64>,
    /// Targets, residuals (at the final iterate after the proof), ‖row‖²; per sub-level
    /// ‖C_s·x − d_s‖² and ‖d_s‖² there.
    d: Vec<f64>,
    res: Vec<f64>,
    row_norm2: Vec<f64>,
    e2: Vec<f64>,
    v2: Vec<f64>,
    /// Each variable's column in the F-then-W order of the rows, and J's columns in that order
    /// (leading dimension m; an α's column −v on its own level's rows, else zero).
    order: Vec<usize>,
    cols: Vec<f64>,
    /// Per sub-level: the largest column norm² of its rows, its first pivot, its rank (pivots).
    cmax2: Vec<f64>,
    used: Vec<usize>,
    rank: Vec<usize>,
    /// Per level: ‖√Q_k·J_k‖²_F, the scale of the report's "limited" test.
    j2: Vec<f64>,
    /// C_F eliminated in place (row-major, leading dimension k, columns in pivot order): each
    /// row's multipliers L on the pivots that reached it, then U (a pivot row) or what is left.
    lu: Vec<f64>,
    /// Each pivot's slot, row and 1 / U_pp; per sub-level, slots `row_start[s]..` of `perm`
    /// hold its rows, its pivot rows first in pivot order. The free variables stand in pivot
    /// order (`free_order`, kept while the working set repeats); `col_of` is the search's
    /// column order while it runs.
    col_of: Vec<usize>,
    free_order: Vec<usize>,
    pivot_slot: Vec<usize>,
    pivot_row: Vec<usize>,
    inv_diag: Vec<f64>,
    /// Each pivot's U row, zeros on and before its diagonal (leading dimension k).
    urow: Vec<f64>,
    perm: Vec<usize>,
    /// For a sub-level whose rows are dependent on F: each row's L on the level's own pivots
    /// (in `perm`'s slots) and the LDLᵀ of L_sᵀ·L_s (columns `used[s]..`, 1 / D in `lgram_inv`).
    lrows: Vec<f64>,
    lgram: Vec<f64>,
    lgram_inv: Vec<f64>,
    /// The free variables, R on them (0 for an α), and T = U_B⁻¹·U_N for the columns no level
    /// pivoted (column c at `nv·c..`).
    free: Vec<usize>,
    rf: Vec<f64>,
    t: Vec<f64>,
    final_used: usize,
    /// LDLᵀ of Tᵀ·R_B·T + R_N.
    rl: Vec<f64>,
    rl_inv: Vec<f64>,
    /// With the factors reused, the steps are one linear map of the targets, the held values and
    /// u_p on F: x_F = G·b, b = (d, x_W, u_p,F), G k × (rows + nv) with leading dimension nv,
    /// built on the [`MAP_AFTER`]th reuse. `mapped` says G belongs to the factors.
    map: Vec<f64>,
    mapped: bool,
    /// Whether a tick on the map declined, so these factors run their steps from then on.
    map_refused: bool,
    /// How this tick's steps run, once the factors are known.
    steps_path: Option<TickPath>,
    /// What the elimination in the kept order takes along, by the ranks the search set:
    /// [`FUSE_STEPS`] when every level with a pivot has its rows independent on F (no fit to
    /// factor), [`FUSE_FITS`] when none has more than one dependent row, else [`NO_FUSE`].
    fusing: u8,
    /// Whether the elimination in the kept order took the steps' forward substitution (and the
    /// fits of one dependent row) along: each pivot's coordinate y_p is then in `y`.
    reduced: bool,
    /// How many ticks have reused the factors (up to [`MAP_AFTER`]).
    reuses: u32,
    /// Where the held values wait until the free count is known, and this tick's x_W and
    /// u_p,F while G is built.
    parked: Vec<f64>,
    /// The iterate (F then W), u_p on F, a gradient with multipliers added (F then W), scratch
    /// (multipliers, a level's fit), the targets and the iterate in pivot coordinates.
    x: Vec<f64>,
    pf: Vec<f64>,
    g: Vec<f64>,
    w: Vec<f64>,
    y: Vec<f64>,
    xs: Vec<f64>,
}

impl Kept {
    /// The workspace for `levels` with output weights `q` (Q's diagonal).
    pub(super) fn new(levels: &[Level], q: &[f64], m: usize, n: usize, nv: usize) -> Self {
        // Sized before they are filled: the C ABI states this memory, and a growing vector takes
        // more than it keeps.
        let scaled = levels.iter().filter(|l| l.scale).count();
        let rows = levels
            .iter()
            .map(|l| l.rows.iter().filter(|&&r| q[r] > 0.0).count())
            .sum::<usize>()
            + scaled;
        let mut sub_level = Vec::with_capacity(levels.len() + scaled);
        let mut row_start = Vec::with_capacity(levels.len() + scaled + 1);
        row_start.push(0);
        let (mut output, mut target) = (Vec::with_capacity(rows), Vec::with_capacity(rows));
        for (k, level) in levels.iter().enumerate() {
            sub_level.push((k, false));
            for r in level.rows.iter().copied().filter(|&r| q[r] > 0.0) {
                output.push(r);
                target.push(if level.scale { m } else { r });
            }
            row_start.push(output.len());
            if level.scale {
                sub_level.push((k, true));
                output.push(usize::MAX);
                target.push(m + 1);
                row_start.push(output.len());
            }
        }
        let subs = sub_level.len();
        let mut unweighted = Vec::with_capacity(q.iter().filter(|&&q| q <= 0.0).count());
        unweighted.extend((0..m).filter(|&r| q[r] <= 0.0));
        Self {
            valid: false,
            state: vec![Held::Free; nv],
            sub_level,
            row_start,
            output,
            target,
            sv: (0..m + 2).map(|i| if i == m + 1 { 1.0 } else { 0.0 }).collect(),
            inv_sqrt_q: q.iter().map(|&q| if q > 0.0 { 1.0 / sqrt(q) } else { 0.0 }).collect(),
            unweighted,
            scaled: levels.iter().any(|l| l.scale),
            factored: false,
            ordered: false,
            key_state: vec![Held::Free; nv],
            key_j: vec![0.0; m * n],
            key_v: vec![0.0; m],
            c: vec![0.0; rows * nv],
            d: vec![0.0; rows],
            res: vec![0.0; rows],
            row_norm2: vec![0.0; rows],
            e2: vec![0.0; subs],
            v2: vec![0.0; subs],
            order: vec![0; nv],
            cols: vec![0.0; nv * m],
            cmax2: vec![0.0; subs],
            used: vec![0; subs],
            rank: vec![0; subs],
            j2: vec![0.0; levels.len()],
            lu: vec![0.0; rows * nv],
            col_of: vec![0; nv],
            free_order: vec![0; nv],
            pivot_slot: vec![0; nv],
            pivot_row: vec![0; nv],
            inv_diag: vec![0.0; nv],
            urow: vec![0.0; nv * nv],
            perm: vec![0; rows],
            lrows: vec![0.0; rows * nv],
            lgram: vec![0.0; nv * nv],
            lgram_inv: vec![0.0; nv],
            free: Vec::with_capacity(nv),
            rf: vec![0.0; nv],
            t: vec![0.0; nv * nv],
            final_used: 0,
            rl: vec![0.0; nv * nv],
            rl_inv: vec![0.0; nv],
            map: vec![0.0; nv * (rows + nv)],
            mapped: false,
            map_refused: false,
            steps_path: None,
            reduced: false,
            fusing: NO_FUSE,
            reuses: 0,
            parked: vec![0.0; nv],
            x: vec![0.0; nv],
            pf: vec![0.0; nv],
            g: vec![0.0; nv],
            w: vec![0.0; nv],
            y: vec![0.0; nv],
            xs: vec![0.0; nv],
        }
    }

    /// Forget the working set and the factors (a new run).
    pub(super) fn forget(&mut self) {
        self.valid = false;
        self.factored = false;
        self.ordered = false;
        self.mapped = false;
        self.map_refused = false;
    }

    /// After a tick the kept path declined: if it declined the map's answer (its round-off, or a
    /// working set that no longer holds), these factors run their steps from now on, so a map
    /// that fails its proof is not paid for again on every tick.
    pub(super) fn declined(&mut self) {
        if self.steps_path == Some(TickPath::KeptMapped) {
            (self.mapped, self.map_refused) = (false, true);
        }
    }

    /// Sub-levels, the final regularisation not counted.
    pub(super) fn subs(&self) -> usize {
        self.sub_level.len()
    }
}

/// C_r·x − d_r for each row r, and each sub-level's ‖C_s·x − d_s‖² and ‖d_s‖² into `sums`
/// (sub-level s holds rows `row_start[s]..row_start[s + 1]`; x and the rows F then W, length nv).
#[inline(always)]
fn residuals(res: &mut [f64], sums: (&mut [f64], &mut [f64]), c: &[f64], d: &[f64], x: &[f64], row_start: &[usize]) {
    let nv = x.len();
    // One dispatch on nv per call, not one per row.
    small_sizes!(
        nv,
        residuals_k(res, sums, c, d, x, row_start),
        residuals_with(res, sums, d, row_start, |_| 0.0),
        residuals_with(res, sums, d, row_start, |r| dot(&c[r * nv..(r + 1) * nv], x))
    )
}

/// [`residuals`] for NV variables known at compile time.
#[inline(always)]
fn residuals_k<const NV: usize>(
    res: &mut [f64],
    sums: (&mut [f64], &mut [f64]),
    c: &[f64],
    d: &[f64],
    x: &[f64],
    row_start: &[usize],
) {
    let c = c.as_chunks::<NV>().0;
    residuals_with(res, sums, d, row_start, |r| dot_k::<NV>(&c[r], x));
}

/// [`residuals`] with row r's product C_r·x from `row_dot`.
#[inline(always)]
fn residuals_with(
    res: &mut [f64],
    (e2, v2): (&mut [f64], &mut [f64]),
    d: &[f64],
    row_start: &[usize],
    row_dot: impl Fn(usize) -> f64,
) {
    for ((bounds, e2), v2) in row_start.windows(2).zip(e2).zip(v2) {
        let (mut e, mut v) = (0.0, 0.0);
        for r in bounds[0]..bounds[1] {
            let rr = row_dot(r) - d[r];
            res[r] = rr;
            e += rr * rr;
            v += d[r] * d[r];
        }
        (*e2, *v2) = (e, v);
    }
}

/// g = Σ_r res_r·C_r over `rows` (F then W, length nv).
#[inline(always)]
fn gradient(g: &mut [f64], c: &[f64], res: &[f64], rows: Range<usize>) {
    let nv = g.len();
    small_sizes!(nv, gradient_k(g, c, res, rows.clone()), {}, {
        g.fill(0.0);
        for r in rows {
            add_row(g, c, r, res[r]);
        }
    })
}

/// [`gradient`] for NV variables known at compile time (g in registers, the same operations
/// in the same order).
#[inline(always)]
fn gradient_k<const NV: usize>(g: &mut [f64], c: &[f64], res: &[f64], rows: Range<usize>) {
    let c = c.as_chunks::<NV>().0;
    let mut acc = [0.0; NV];
    for r in rows {
        let (row, e) = (&c[r], res[r]);
        for i in 0..NV {
            acc[i] += row[i] * e;
        }
    }
    g.copy_from_slice(&acc);
}

/// g += Σ_i w_i·C_(r0 + perm_i) (F then W, length nv).
#[inline(always)]
fn add_rows(g: &mut [f64], c: &[f64], r0: usize, perm: &[usize], w: &[f64]) {
    let nv = g.len();
    small_sizes!(nv, add_rows_k(g, c, r0, perm, w), {}, {
        for (&p, &wi) in perm.iter().zip(w) {
            add_row(g, c, r0 + p, wi);
        }
    })
}

/// [`add_rows`] for NV variables known at compile time.
#[inline(always)]
fn add_rows_k<const NV: usize>(g: &mut [f64], c: &[f64], r0: usize, perm: &[usize], w: &[f64]) {
    let c = c.as_chunks::<NV>().0;
    let mut acc: [f64; NV] = (&*g).try_into().expect("NV variables");
    for (&p, &wi) in perm.iter().zip(w) {
        let row = &c[r0 + p];
        for i in 0..NV {
            acc[i] += row[i] * wi;
        }
    }
    g.copy_from_slice(&acc);
}

/// g += a·C_r (F then W, length nv).
#[inline(always)]
fn add_row(g: &mut [f64], c: &[f64], r: usize, a: f64) {
    let nv = g.len();
    axpy(g, &c[r * nv..(r + 1) * nv], a);
}

/// x_F += Σ_c w_c·(basis column first + c).
#[inline(always)]
fn step(xf: &mut [f64], basis: &[f64], w: &[f64], first: usize, nv: usize) {
    let k = xf.len();
    small_sizes!(k, step_k(xf, basis, w, first, nv), {}, {
        for (c, &wc) in w.iter().enumerate() {
            axpy(xf, &basis[(first + c) * nv..(first + c) * nv + k], wc);
        }
    })
}

/// [`step`] for K free variables known at compile time (x_F in registers, the same sums).
#[inline(always)]
fn step_k<const K: usize>(xf: &mut [f64], basis: &[f64], w: &[f64], first: usize, nv: usize) {
    let mut acc: [f64; K] = (&*xf).try_into().expect("K free");
    for (c, &wc) in w.iter().enumerate() {
        let col: &[f64; K] = basis[(first + c) * nv..(first + c) * nv + K]
            .try_into()
            .expect("K rows");
        for t in 0..K {
            acc[t] += col[t] * wc;
        }
    }
    xf.copy_from_slice(&acc);
}

impl<M: Dim, N: Dim> Prioritized<M, N>
where
    DefaultAllocator: Allocator<M> + Allocator<N>,
{
    /// [`Self::solve_kept_sized`], told how many α there are when there are none or one (a
    /// redundant arm's scaled position level): the variable count is then n or n + 1, a
    /// compile-time size for a `Const` allocator, so every loop over the variables has a
    /// constant trip count (two more copies of the kept path per allocator type; 6–9 % fewer
    /// instructions per tick on the benchmark problems, 7 % on the scaled 6 × 7 one).
    pub(super) fn solve_kept(
        &mut self,
        jacobian: &[f64],
        lower: &[f64],
        upper: &[f64],
        anchor: &[f64],
    ) -> Option<TickPath> {
        match self.nv - self.n() {
            0 => self.solve_kept_sized::<0>(jacobian, lower, upper, anchor),
            1 => self.solve_kept_sized::<1>(jacobian, lower, upper, anchor),
            _ => self.solve_kept_sized::<RUN_TIME>(jacobian, lower, upper, anchor),
        }
    }

    /// The variable count: n + ALPHAS, or `nv` for [`RUN_TIME`].
    #[inline(always)]
    fn nv_for<const ALPHAS: usize>(&self) -> usize {
        if ALPHAS == RUN_TIME {
            self.nv
        } else {
            self.n() + ALPHAS
        }
    }

    /// Hold the previous tick's final working set and solve every level once. The path taken,
    /// with the answer in `x`, the working set in `working`, the prices in `lambda`, the pins,
    /// the sub-levels' working sets in `pending` and the per-level report filled, when the
    /// answer is proven to be the lexicographic optimum; `None` (nothing decided) when not,
    /// after which the caller calls [`Kept::declined`]. `anchor` is u_p (actuator units).
    fn solve_kept_sized<const ALPHAS: usize>(
        &mut self,
        jacobian: &[f64],
        lower: &[f64],
        upper: &[f64],
        anchor: &[f64],
    ) -> Option<TickPath> {
        debug_assert_eq!(self.nv_for::<ALPHAS>(), self.nv, "the α count matches the levels");
        self.kept.steps_path = None;
        let (n, nv) = (self.n(), self.nv_for::<ALPHAS>());
        // Slices of the fields, so that each index is checked against a length known here.
        let (lower, upper, anchor) = (&lower[..n], &upper[..n], &anchor[..n]);
        let (lo_of, hi_of) = (&mut self.lo[..nv], &mut self.hi[..nv]);
        let (pinned, pinned_by, state) = (&mut self.pinned[..nv], &mut self.pinned_by[..nv], &mut self.state[..nv]);
        let kp = &mut self.kept;
        let (kept_state, xk, pf, parked) = (&kp.state[..nv], &mut kp.x[..nv], &mut kp.pf[..nv], &mut kp.parked[..nv]);
        let (free, working) = (&mut kp.free, &mut self.working);
        working.clear();
        free.clear();
        for i in 0..nv {
            let (lo, hi) = if i < n { (lower[i], upper[i]) } else { (0.0, 1.0) };
            (lo_of[i], hi_of[i]) = (lo, hi);
            pinned[i] = lo == hi;
            let held = if lo == hi {
                pinned_by[i] = usize::MAX;
                Held::Lower
            } else {
                kept_state[i]
            };
            state[i] = held;
            let bound = match held {
                Held::Free => {
                    free.push(i);
                    continue;
                }
                Held::Lower => lo,
                Held::Upper => hi,
            };
            if !bound.is_finite() {
                return None;
            }
            // Parked until the free count, where the held part of x begins, is known.
            parked[working.len()] = bound;
            working.push(i);
        }
        let (k, nw) = (free.len(), working.len());
        // While the working set repeats, the free variables stand in the last factorisation's
        // pivot order, so the rows are formed in it and the elimination needs no swaps.
        if kp.ordered && kp.key_state[..nv] == state[..nv] {
            free.copy_from_slice(&kp.free_order[..k]);
        }
        for (p, &i) in pf[..k].iter_mut().zip(free.iter()) {
            *p = if i < n { anchor[i] } else { 0.0 };
        }
        xk[k..k + nw].copy_from_slice(&parked[..nw]);
        let path = self.kept_factors::<ALPHAS>(jacobian)?;
        self.kept.steps_path = Some(path);
        if path == TickPath::KeptMapped {
            self.kept_apply_map::<ALPHAS>();
        } else {
            self.kept_steps::<ALPHAS>();
        }
        // Inside the box within the boundary tolerance; a free variable that close to a bound
        // is put on it (round-off of a level that drives it there), as a held one would be.
        let (tol, kp) = (self.settings.boundary_tolerance, &mut self.kept);
        let (lo_of, hi_of, x) = (&self.lo[..nv], &self.hi[..nv], &mut self.x[..nv]);
        for (&i, xi) in kp.free.iter().zip(&mut kp.x) {
            let (lo, hi) = (lo_of[i], hi_of[i]);
            if !(xi.is_finite() && *xi >= lo - tol && *xi <= hi + tol) {
                return None;
            }
            if *xi >= hi - tol {
                *xi = hi;
            } else if *xi <= lo + tol {
                *xi = lo;
            }
            x[i] = *xi;
        }
        for (&i, &xi) in self.working.iter().zip(&kp.x[k..]) {
            x[i] = xi;
        }
        if !self.kept_verify::<ALPHAS>(anchor) {
            return None;
        }
        self.kept_report();
        Some(path)
    }

    /// The rows of every sub-level and their nested factors, unless J, W (and v) repeat; on
    /// the [`MAP_AFTER`]th reuse of the same factors, the steps' map too; this tick's targets.
    /// The path the steps take, or `None` if a factor meets a non-positive pivot.
    fn kept_factors<const ALPHAS: usize>(&mut self, jacobian: &[f64]) -> Option<TickPath> {
        let (m, n, nv) = (self.m(), self.n(), self.nv_for::<ALPHAS>());
        let kp = &mut self.kept;
        kp.reduced = false;
        // (Slices of known length: compile-time sizes for a `Const` allocator.)
        let same_v = !kp.scaled || same_bits(&kp.key_v[..m], &self.v[..m]);
        let same_state = kp.key_state[..nv] == self.state[..nv];
        if kp.factored && same_v && same_state && same_bits(&kp.key_j[..m * n], &jacobian[..m * n]) {
            if !kp.mapped && !kp.map_refused {
                kp.reuses += 1;
                if kp.reuses >= MAP_AFTER {
                    self.kept_map::<ALPHAS>();
                }
            }
            // (After the map, whose columns run the steps on unit targets.)
            self.kept_targets();
            return Some(if self.kept.mapped {
                TickPath::KeptMapped
            } else {
                TickPath::KeptReused
            });
        }
        // The last factorisation's pivot order serves again while the working set repeats.
        let kept_order = kp.ordered && same_state;
        (kp.factored, kp.ordered, kp.mapped, kp.map_refused, kp.reuses) = (false, false, false, false, 0);
        kp.key_state[..nv].copy_from_slice(&self.state[..nv]);
        kp.key_j[..m * n].copy_from_slice(&jacobian[..m * n]);
        kp.key_v[..m].copy_from_slice(&self.v[..m]);
        // With no scaled level the elimination in the kept order forms the rows as it goes; if
        // that order fails its checks, they are formed apart and searched.
        let formed = ALPHAS == 0 && kept_order && self.kept_rows_in_order(jacobian);
        if !formed {
            // (Before the elimination, which with a scaled level reduces them for the steps in
            // the kept order.)
            self.kept_targets();
            self.kept_rows::<ALPHAS>(jacobian);
        }
        let factored = self.kept_eliminate::<ALPHAS>(kept_order && ALPHAS != 0, formed);
        self.kept.ordered = factored;
        factored.then_some(TickPath::KeptFactored)
    }

    /// The rows of every sub-level split into F and W, their ‖row‖², each sub-level's
    /// largest column norm² and each level's ‖√Q_k·J_k‖²_F.
    #[inline(never)]
    fn kept_rows<const ALPHAS: usize>(&mut self, jacobian: &[f64]) {
        let (m, n, nv) = (self.m(), self.n(), self.nv_for::<ALPHAS>());
        let kp = &mut self.kept;
        let (jacobian, v) = (&jacobian[..m * n], &self.v[..m]);
        // J's columns in the rows' F-then-W order (an α's column is set per level below), so
        // that a row is one entry of each column, written in order; each variable's column.
        let cols = &mut kp.cols[..nv * m];
        for ((t, &i), col) in kp
            .free
            .iter()
            .chain(&self.working)
            .enumerate()
            .zip(cols.chunks_exact_mut(m))
        {
            kp.order[i] = t;
            if i < n {
                col.copy_from_slice(&jacobian[i * m..(i + 1) * m]);
            }
        }
        let pos = &kp.order[..nv];
        // The rows: √Q·[J, −v·e_α] for a level, e_α for an α fit, each entry formed once, with
        // ‖row‖², the column sums of squares (for each sub-level's largest) and ‖√Q_k·J_k‖²_F
        // (a row's norm without its α entry).
        let sq = &self.weights.sqrt_q().as_slice()[..m];
        let colsum = &mut kp.g[..nv];
        for (s, &(level, fit)) in kp.sub_level.iter().enumerate() {
            let alpha = self.alpha_var[level];
            colsum.fill(0.0);
            if !fit {
                // The α columns: −v for this level's, zero for the others.
                for a in n..nv {
                    let col = &mut cols[pos[a] * m..(pos[a] + 1) * m];
                    if alpha == Some(a) {
                        for (c, &x) in col.iter_mut().zip(v) {
                            *c = -x;
                        }
                    } else {
                        col.fill(0.0);
                    }
                }
            }
            let rows = kp.row_start[s]..kp.row_start[s + 1];
            let (c, norms) = (
                &mut kp.c[rows.start * nv..rows.end * nv],
                &mut kp.row_norm2[rows.clone()],
            );
            if fit {
                // (Every entry: the last tick's 1 may stand where a J column is now.)
                c.fill(0.0);
                let a = pos[alpha.expect("an α fit belongs to a scaled level")];
                for (cr, norm2) in c.chunks_exact_mut(nv).zip(norms) {
                    cr[a] = 1.0;
                    colsum[a] += 1.0;
                    *norm2 = 1.0;
                }
            } else {
                let mut j2 = 0.0;
                for ((cr, norm2), &jr) in c.chunks_exact_mut(nv).zip(norms).zip(&kp.output[rows]) {
                    let w = sq[jr];
                    let mut e2 = 0.0;
                    for ((e, sum), col) in cr.iter_mut().zip(colsum.iter_mut()).zip(cols.chunks_exact(m)) {
                        let x = w * col[jr];
                        *e = x;
                        *sum += x * x;
                        e2 += x * x;
                    }
                    *norm2 = e2;
                    j2 += match alpha {
                        Some(a) => e2 - cr[pos[a]] * cr[pos[a]],
                        None => e2,
                    };
                }
                kp.j2[level] = j2;
            }
            kp.cmax2[s] = colsum.iter().fold(0.0_f64, |a, &b| a.max(b));
        }
    }

    /// The nested elimination of every sub-level's rows on F (unless `formed`, done by
    /// [`Self::kept_rows_in_order`], which leaves the dependent fits when its copy took none
    /// along), then the factors of the final regularisation; false if a factor meets a
    /// non-positive pivot.
    fn kept_eliminate<const ALPHAS: usize>(&mut self, kept_order: bool, formed: bool) -> bool {
        let (n, nv) = (self.n(), self.nv_for::<ALPHAS>());
        let tol2 = self.settings.rank_tolerance * self.settings.rank_tolerance;
        let kp = &mut self.kept;
        let eliminated = if formed {
            kp.fusing != NO_FUSE || small_sizes!(kp.free.len(), dependent_fits(kp, nv), true, true)
        } else {
            small_sizes!(
                kp.free.len(),
                eliminate(kp, nv, tol2, kept_order),
                eliminate_any(kp, nv, tol2),
                eliminate_any(kp, nv, tol2)
            )
        };
        // (After the elimination, which may put the free variables in a new order.)
        let rw = self.weights.r().as_slice();
        for (t, &i) in kp.free.iter().enumerate() {
            kp.rf[t] = if i < n { rw[i] } else { 0.0 };
        }
        kp.factored = eliminated && regularisation_factors(kp, nv);
        kp.factored
    }

    /// With no scaled level, in the last factorisation's order: the rows, their targets and
    /// the elimination in one pass (see [`eliminate_in_order`]). False, the rows unfinished, if
    /// that order fails its checks (or the free count is not one the pass is built for).
    fn kept_rows_in_order(&mut self, jacobian: &[f64]) -> bool {
        let (m, n) = (self.m(), self.n());
        debug_assert_eq!(self.nv, n, "no α");
        let tol2 = self.settings.rank_tolerance * self.settings.rank_tolerance;
        let (sq, v) = (&self.weights.sqrt_q().as_slice()[..m], &self.v[..m]);
        let src = Source {
            jacobian: &jacobian[..m * n],
            m,
            sq,
            v,
            working: &self.working,
        };
        let kp = &mut self.kept;
        small_sizes!(kp.free.len(), form_in_order(kp, &src, n, tol2), false, false)
    }

    /// Each sub-level's targets d_s for this tick's demand.
    fn kept_targets(&mut self) {
        let m = self.m();
        let (sq, v) = (&self.weights.sqrt_q().as_slice()[..m], &self.v[..m]);
        let kp = &mut self.kept;
        for ((t, &s), &v) in kp.sv[..m].iter_mut().zip(sq).zip(v) {
            *t = s * v;
        }
        for (d, &t) in kp.d.iter_mut().zip(&kp.target) {
            *d = kp.sv[t];
        }
    }

    /// G, column by column: the steps from x_F = 0 with one entry of b set to 1 and the others 0
    /// (rows + nv runs of [`Self::kept_steps`], once per factorisation).
    #[inline(never)]
    fn kept_map<const ALPHAS: usize>(&mut self) {
        let nv = self.nv_for::<ALPHAS>();
        let kp = &mut self.kept;
        let (k, rows) = (kp.free.len(), kp.row_start[kp.sub_level.len()]);
        let nw = nv - k;
        // This tick's x_W and u_p,F wait in `parked` while the unit vectors run (d is this tick's
        // only after the factors, and x_F is the map's to set).
        kp.parked[..nw].copy_from_slice(&kp.x[k..nv]);
        kp.parked[nw..nv].copy_from_slice(&kp.pf[..k]);
        for col in 0..rows + nv {
            let kp = &mut self.kept;
            kp.d[..rows].fill(0.0);
            kp.x[..nv].fill(0.0);
            kp.pf[..k].fill(0.0);
            match col {
                c if c < rows => kp.d[c] = 1.0,
                c if c < rows + nw => kp.x[k + c - rows] = 1.0,
                c => kp.pf[c - rows - nw] = 1.0,
            }
            self.kept_steps::<ALPHAS>();
            let kp = &mut self.kept;
            kp.map[col * nv..col * nv + k].copy_from_slice(&kp.x[..k]);
        }
        let kp = &mut self.kept;
        kp.x[k..nv].copy_from_slice(&kp.parked[..nw]);
        kp.pf[..k].copy_from_slice(&kp.parked[nw..nv]);
        kp.mapped = true;
    }

    /// The steps as x_F = G·b.
    fn kept_apply_map<const ALPHAS: usize>(&mut self) {
        let nv = self.nv_for::<ALPHAS>();
        let kp = &mut self.kept;
        let (k, rows) = (kp.free.len(), kp.row_start[kp.sub_level.len()]);
        let nw = nv - k;
        // G's three column blocks in turn, b's pieces where they stand (the same sums).
        let (xf, xw) = kp.x[..nv].split_at_mut(k);
        xf.fill(0.0);
        step(xf, &kp.map, &kp.d[..rows], 0, nv);
        step(xf, &kp.map, xw, rows, nv);
        step(xf, &kp.map, &kp.pf[..k], rows + nw, nv);
    }

    /// The steps (see [`steps`]).
    fn kept_steps<const ALPHAS: usize>(&mut self) {
        let (nv, kp) = (self.nv_for::<ALPHAS>(), &mut self.kept);
        small_sizes!(
            kp.free.len(),
            steps(kp, nv),
            steps::<RUN_TIME>(kp, nv),
            steps::<RUN_TIME>(kp, nv)
        )
    }

    /// The proof, level by level: the gradient plus the multipliers of the levels above
    /// vanishes on F; every held bound's price has its sign unless a level above pinned it;
    /// bounds priced above the pin threshold are pinned for the levels below.
    fn kept_verify<const ALPHAS: usize>(&mut self, anchor: &[f64]) -> bool {
        let (n, nv) = (self.n(), self.nv_for::<ALPHAS>());
        let xmax = self.x[..nv].iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        let (rw, anchor) = (&self.weights.r().as_slice()[..n], &anchor[..n]);
        let (pinned, pinned_by, pinned_price) = (
            &mut self.pinned[..nv],
            &mut self.pinned_by[..nv],
            &mut self.pinned_price[..nv],
        );
        let (state, lambda, g_all, working) = (
            &self.state[..nv],
            &mut self.lambda[..nv],
            &mut self.g[..nv],
            &self.working[..],
        );
        let kp = &mut self.kept;
        let (k, subs) = (kp.free.len(), kp.sub_level.len());
        let (c, d, pivot_row) = (&kp.c[..], &kp.d[..], &kp.pivot_row[..]);
        let pivots = Pivots {
            lu: &kp.lu,
            slot: &kp.pivot_slot,
            inv_diag: &kp.inv_diag,
        };
        let (res, w, g, acc) = (&mut kp.res[..], &mut kp.w[..], &mut kp.g[..nv], &mut kp.y[..]);
        let (x, pf, rf) = (&kp.x[..nv], &kp.pf[..k], &kp.rf[..k]);
        residuals(res, (&mut kp.e2, &mut kp.v2), c, d, x, &kp.row_start);
        // The held bounds not pinned, and the single-point boxes (pinned from the start, priced
        // at the last level only for the report).
        let mut unpinned = working.iter().filter(|&&i| !pinned[i]).count();
        let points = working.len() - unpinned;
        let met_tolerance = STATIONARITY
            .min(self.settings.kkt_tolerance)
            .min(self.settings.pin_tolerance);
        let met2 = met_tolerance * met_tolerance;
        for s in 0..=subs {
            // A level with no held bound to price (every one pinned above, and at the last level
            // no single-point box to report) needs stationarity on F alone, and none when the
            // levels above leave no direction of F free.
            let above = if s < subs { kp.used[s] } else { kp.final_used };
            let priced = unpinned > 0 || (s == subs && points > 0);
            if !priced && above == k {
                self.pending[s].clear();
                continue;
            }
            if s < subs && met(kp.e2[s], kp.v2[s], kp.cmax2[s], xmax, met2) {
                // Met within round-off: μ = 0 proves it, every held bound priced 0, none pinned.
                let pending = &mut self.pending[s];
                pending.clear();
                for &i in working.iter().filter(|&&i| i < n && !pinned[i]) {
                    pending.push((
                        i,
                        if state[i] == Held::Lower {
                            Side::Lower
                        } else {
                            Side::Upper
                        },
                    ));
                }
                continue;
            }
            // The raw gradient and its scale (as the active-set path computes them).
            let scale = if s < subs {
                let (r0, r1) = (kp.row_start[s], kp.row_start[s + 1]);
                gradient(g, c, res, r0..r1);
                // (One square root: max‖column‖·‖d_s‖ as √(max‖column‖²·‖d_s‖²).)
                sqrt(kp.cmax2[s] * kp.v2[s]) + kp.cmax2[s] * xmax
            } else {
                let (gf, gw) = g.split_at_mut(k);
                for ((g, &r), (&x, &p)) in gf.iter_mut().zip(rf).zip(x.iter().zip(pf)) {
                    *g = r * (x - p);
                }
                for ((t, &i), &xw) in working.iter().enumerate().zip(&x[k..]) {
                    gw[t] = if i < n { rw[i] * (xw - anchor[i]) } else { 0.0 };
                    g_all[i] = gw[t];
                }
                let (mut b, mut h) = (0.0_f64, 0.0_f64);
                for (&r, &p) in rw.iter().zip(anchor) {
                    b = b.max(r * p.abs());
                    h = h.max(r);
                }
                b + h * xmax
            }
            .max(f64::MIN_POSITIVE);
            // The multipliers of the levels above: of their pivot rows only (the others depend on
            // them on F), μ = L_ρ⁻ᵀ·ν where U_Bᵀ·ν = −g_B on those pivots' columns.
            let tol = STATIONARITY * scale;
            if !priced {
                // Stationarity only: g_F in the span of the rows above, read from their U.
                let in_span = small_sizes!(
                    k,
                    in_span_k(&pivots, &g[..k], above, tol),
                    true,
                    in_span(w, acc, &pivots, &g[..k], above, tol)
                );
                if !in_span {
                    return false;
                }
                self.pending[s].clear();
                continue;
            }
            let mu = &mut w[..above];
            if above > 0 {
                small_sizes!(
                    k,
                    multipliers_k(mu, &pivots, &g[..k]),
                    {},
                    multipliers(mu, acc, &pivots, &g[..k])
                );
                add_rows(g, c, 0, &pivot_row[..above], mu);
            }
            let (gf, gw) = g.split_at(k);
            // (A NaN fails too.)
            if !gf.iter().all(|g| g.abs() <= tol) {
                return false;
            }
            // Each held bound's price; a level pins those priced above the pin threshold for the
            // levels below (none at the last, the final regularisation).
            let threshold = -self.settings.kkt_tolerance * scale;
            let (level, pin) = if s < subs {
                (kp.sub_level[s].0, self.settings.pin_tolerance * scale)
            } else {
                (usize::MAX, f64::INFINITY)
            };
            let pending = &mut self.pending[s];
            pending.clear();
            for (&i, &gw) in working.iter().zip(gw) {
                let lower = state[i] == Held::Lower;
                let price = if lower { gw } else { -gw };
                lambda[i] = price;
                if pinned[i] {
                    continue;
                }
                // (A NaN price fails too.)
                if price.is_nan() || price < threshold {
                    return false;
                }
                if i < n {
                    pending.push((i, if lower { Side::Lower } else { Side::Upper }));
                }
                if price > pin {
                    (pinned[i], pinned_by[i], pinned_price[i]) = (true, level, price);
                    unpinned -= 1;
                }
            }
        }
        true
    }

    /// J·u − v into `unmet` (m entries, output units) from the proof's residuals, as the
    /// single-level allocator reports it: √Q·(J·u − v) on a level's row, √Q·(J·u − α·v) on a
    /// direction-preserving level's, and J·u − v formed from J for an output of weight 0.
    pub(super) fn kept_unmet(&self, jacobian: &[f64], unmet: &mut Vec<f64>) {
        let (m, n) = (self.m(), self.n());
        let (v, x, kp) = (&self.v[..m], &self.x[..], &self.kept);
        let rows = kp.row_start[kp.sub_level.len()];
        let (res, output, inv_sqrt_q) = (&kp.res[..rows], &kp.output[..rows], &kp.inv_sqrt_q[..m]);
        unmet.clear();
        unmet.resize(m, 0.0);
        for (&e, &r) in res.iter().zip(output) {
            // (An α fit's row has no output.)
            if r < m {
                unmet[r] = e * inv_sqrt_q[r];
            }
        }
        if kp.scaled {
            for (&(level, fit), bounds) in kp.sub_level.iter().zip(kp.row_start.windows(2)) {
                if let (false, Some(a)) = (fit, self.alpha_var[level]) {
                    for &r in &output[bounds[0]..bounds[1]] {
                        unmet[r] += (x[a] - 1.0) * v[r];
                    }
                }
            }
        }
        for &r in &kp.unweighted {
            let mut ju = 0.0;
            for (c, &u) in x[..n].iter().enumerate() {
                ju += jacobian[r + c * m] * u;
            }
            unmet[r] = ju - v[r];
        }
    }

    /// The per-level report from the proof's residuals (as [`Prioritized::report`] computes it
    /// from J): a scaled level's rows measure J_k·u − α·v_k, its report J_k·u − v_k.
    fn kept_report(&mut self) {
        let n = self.n();
        let (sq, v, x) = (self.weights.sqrt_q().as_slice(), &self.v[..], &self.x[..]);
        let umax = x[..n].iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        let kp = &self.kept;
        let (res, output) = (&kp.res[..], &kp.output[..]);
        for (s, &(level, fit)) in kp.sub_level.iter().enumerate() {
            if fit {
                continue;
            }
            let alpha = self.alpha_var[level].map(|a| x[a]);
            // (A row of weight 0 adds nothing to either sum.)
            let (e2, v2) = match alpha {
                // The proof's sums: d holds √Q·v on a level's rows.
                None => (kp.e2[s], kp.v2[s]),
                Some(a) => {
                    let (mut e2, mut v2) = (0.0, 0.0);
                    let rows = kp.row_start[s]..kp.row_start[s + 1];
                    for (&e, &r) in res[rows.clone()].iter().zip(&output[rows]) {
                        let wv = sq[r] * v[r];
                        let e = e + (a - 1.0) * wv;
                        e2 += e * e;
                        v2 += wv * wv;
                    }
                    (e2, v2)
                }
            };
            let report = &mut self.reports[level];
            report.measure(e2, (v2, kp.j2[level], umax), alpha);
            (report.iterations, report.converged) = (1 + usize::from(alpha.is_some()), true);
        }
    }
}

/// Whether a sub-level's residual is so small that μ = 0 proves it optimal: then each entry of
/// its gradient, |g_i| ≤ ‖C_i‖·‖C_s·x − d_s‖ ≤ √(`cmax2`·`e2`), is within `met2` = t² of the
/// proof's scale, √(`cmax2`·`v2`) + `cmax2`·`xmax` (squared, the scale's cross term dropped: no
/// square root), where t is the smallest of the stationarity, price and pin tolerances. So
/// stationarity holds with no multiplier of a level above, every held bound's price is within
/// round-off of 0 and none reaches the pin threshold. A NaN is never met.
#[inline(always)]
fn met(e2: f64, v2: f64, cmax2: f64, xmax: f64, met2: f64) -> bool {
    cmax2 * e2 <= met2 * cmax2 * (v2 + cmax2 * xmax * xmax)
}

/// The free count K, or `k` for [`RUN_TIME`].
#[inline(always)]
fn free_count<const K: usize>(k: usize) -> usize {
    if K == RUN_TIME {
        k
    } else {
        K
    }
}

/// How much smaller than the largest entry of its row a kept pivot may be, and how much larger
/// than 1 a multiplier (relative to the rows' norms) may grow, before the kept order is given up
/// for a new search: about the growth of the search's own choices after a small change of J.
const KEPT_PIVOT_GROWTH: f64 = 4.0;

/// The nested elimination of C_F for K free variables (a compile-time size up to 8, so that
/// each row's loops over the columns unroll), in the pivot order of the last factorisation
/// when `kept_order` and that order still passes its checks, else with a new search. False if
/// a dependent level's L_sᵀ·L_s meets a non-positive pivot.
#[inline(never)]
fn eliminate<const K: usize>(kp: &mut Kept, nv: usize, tol2: f64, kept_order: bool) -> bool {
    // The steps' forward substitution, and each level's fit of one dependent row, ride along
    // when no level has more than one dependent row. (One copy per case: tested in the loop,
    // or the fits' code beside independent levels, it costs more than it saves.)
    let in_order = kept_order
        && match kp.fusing {
            FUSE_STEPS => eliminate_in_order::<K, FUSE_STEPS>(kp, nv, tol2, None),
            FUSE_FITS => eliminate_in_order::<K, FUSE_FITS>(kp, nv, tol2, None),
            _ => eliminate_in_order::<K, NO_FUSE>(kp, nv, tol2, None),
        };
    if in_order && kp.fusing != NO_FUSE {
        // (The fits' factors too.)
        return true;
    }
    if !in_order {
        eliminate_with_search::<K>(kp, nv, tol2);
    }
    // (Independent levels have no fit to factor.)
    kp.fusing == FUSE_STEPS || dependent_fits::<K>(kp, nv)
}

/// [`eliminate`] for any free count: always a new search.
#[inline(never)]
fn eliminate_any(kp: &mut Kept, nv: usize, tol2: f64) -> bool {
    eliminate_with_search::<RUN_TIME>(kp, nv, tol2);
    dependent_fits::<RUN_TIME>(kp, nv)
}

/// Pivot p on slot `slot` (its row already reduced by the pivots before): 1 / U_pp, the slot
/// and row, and U_p with zeros on and before the diagonal in `urow`.
#[inline(always)]
fn set_pivot(kp: &mut Kept, k: usize, p: usize, slot: usize) {
    let row = &kp.lu[slot * k..][..k];
    kp.inv_diag[p] = 1.0 / row[p];
    (kp.pivot_slot[p], kp.pivot_row[p]) = (slot, kp.perm[slot]);
    for (j, (u, &a)) in kp.urow[p * k..][..k].iter_mut().zip(row).enumerate() {
        *u = if j > p { a } else { 0.0 };
    }
}

/// A row's part on the columns from p on: its norm² and its largest entry² with its column.
#[inline(always)]
fn remaining(row: &[f64], p: usize) -> (f64, f64, usize) {
    let (mut norm2, mut big, mut at) = (0.0, 0.0, 0);
    for (j, &a) in row.iter().enumerate() {
        let a2 = if j >= p { a * a } else { 0.0 };
        norm2 += a2;
        if a2 > big {
            (big, at) = (a2, j);
        }
    }
    (norm2, big, at)
}

/// What the in-order elimination takes along: nothing, the steps' forward substitution (every
/// level with a pivot independent), or that and each level's fit of one dependent row.
const NO_FUSE: u8 = 0;
const FUSE_STEPS: u8 = 1;
const FUSE_FITS: u8 = 2;

/// The elimination in the last factorisation's order (rows, columns, ranks), row by row (each
/// reduced by every pivot before it while it stands in registers: the same operations in the
/// same order as the search's), if that order still passes what a search checks: each pivot
/// row's remaining part above the rank tolerance, its pivot within [`KEPT_PIVOT_GROWTH`] of its
/// largest entry and each multiplier on its own level within that growth, each dependent row's
/// remaining part at most the tolerance. False (the factors then to be rebuilt) if not.
///
/// With a `source` (no scaled level, so no α column), each row is formed there from J as it is
/// reached, with its ‖row‖², its target and each sub-level's largest column norm² and
/// ‖√Q_k·J_k‖²_F: what [`Prioritized::kept_rows`] and [`Prioritized::kept_targets`] leave for
/// the later passes (their scratch, `sv`, `order` and `cols`, is not filled), unfinished if it
/// fails. Without, the rows are those already formed.
#[inline(always)]
fn eliminate_in_order<const K: usize, const FUSING: u8>(
    kp: &mut Kept,
    nv: usize,
    tol2: f64,
    source: Option<&Source<'_>>,
) -> bool {
    const { assert!(FUSING <= FUSE_FITS) };
    let fuse = FUSING != NO_FUSE;
    let g2 = KEPT_PIVOT_GROWTH * KEPT_PIVOT_GROWTH;
    // Where each free variable's column of J starts, in pivot order; the held variables in
    // the rows' order.
    let mut columns = [0; K];
    let working: &[usize] = match source {
        Some(src) => {
            for (o, &i) in columns.iter_mut().zip(&kp.free) {
                *o = i * src.m;
            }
            &src.working[..nv - K]
        }
        None => &[],
    };
    let (c, d, perm, row_norm2) = (&mut kp.c[..], &mut kp.d[..], &kp.perm[..], &mut kp.row_norm2[..]);
    let (lu, urow) = (kp.lu.as_chunks_mut::<K>().0, kp.urow.as_chunks_mut::<K>().0);
    let inv_diag = &mut kp.inv_diag[..K];
    let (xw, colsum) = (&kp.x[K..nv], &mut kp.g[..nv]);
    // When fusing, the steps' forward substitution too (see `eliminate`), each pivot's
    // coordinate y_p kept in `y`: a dependent level's pivots first as if its rows were
    // independent, then corrected by its fit once its dependent row's target is reduced.
    let subs = kp.sub_level.len();
    let (res, lrows, lgram_inv) = (&mut kp.res[..], &mut kp.lrows[..], &mut kp.lgram_inv[..]);
    let (mut y, mut dependent_target) = ([0.0; K], 0.0);
    // Each pivot row's norm², the scale of its level's multipliers (without a division).
    let mut cap = [0.0; K];
    for s in 0..subs {
        let (r0, r1, u0, r) = (kp.row_start[s], kp.row_start[s + 1], kp.used[s], kp.rank[s]);
        let mut j2 = 0.0;
        if source.is_some() {
            colsum.fill(0.0);
        }
        for slot in r0..r1 {
            let i = perm[slot];
            let ci = &mut c[i * nv..(i + 1) * nv];
            // (The rows' F columns are in pivot order: see `solve_kept_sized`.)
            let (mut row, n_i, di) = match source {
                Some(src) => {
                    // √Q·J's row, F then W, its ‖row‖² summed in the order `kept_rows` sums
                    // it (the column sums and ‖√Q_k·J_k‖²_F in slot order, not row order).
                    let jr = kp.output[i];
                    let (w, jrow) = (src.sq[jr], &src.jacobian[jr..]);
                    let (mut row, mut n_i) = ([0.0; K], 0.0);
                    for (t, &at) in columns.iter().enumerate() {
                        let x = w * jrow[at];
                        (row[t], ci[t]) = (x, x);
                        colsum[t] += x * x;
                        n_i += x * x;
                    }
                    for (t, &h) in working.iter().enumerate() {
                        let x = w * jrow[h * src.m];
                        ci[K + t] = x;
                        colsum[K + t] += x * x;
                        n_i += x * x;
                    }
                    row_norm2[i] = n_i;
                    j2 += n_i;
                    d[i] = w * src.v[jr];
                    (row, n_i, d[i])
                }
                None => (ci[..K].try_into().expect("K free"), row_norm2[i], d[i]),
            };
            // d − C_W·x_W, as `held_targets` forms it.
            let mut target = if fuse { di - dot(&ci[K..], xw) } else { 0.0 };
            let g2n_i = g2 * n_i;
            let own = slot - r0;
            let p = u0 + own.min(r);
            // The multipliers apart from the row: U_b is 0 at b and before, so the updates
            // leave row_b as it was, and the row's wide loads never wait on a narrow store.
            let mut l = [0.0; K];
            for b in 0..p {
                let lb = row[b] * inv_diag[b];
                l[b] = lb;
                for (e, &u) in row.iter_mut().zip(&urow[b]) {
                    *e -= lb * u;
                }
                // A multiplier on the row's own level, l²·‖pivot row‖² / ‖row‖² at most g² (a
                // NaN fails).
                let scaled = lb * lb * cap[b];
                if b >= u0 && (scaled.is_nan() || scaled > g2n_i) {
                    return false;
                }
                if fuse {
                    target -= lb * y[b];
                }
            }
            if fuse {
                res[slot] = target;
            }
            for (j, (out, (&e, &lj))) in lu[slot].iter_mut().zip(row.iter().zip(&l)).enumerate() {
                *out = if j < p { lj } else { e };
            }
            // The part from column p on: its norm² and largest entry², and the pivot's U row.
            let (mut norm2, mut big, mut u) = (0.0, 0.0_f64, [0.0; K]);
            for (j, (&a, uj)) in row.iter().zip(&mut u).enumerate() {
                if j >= p {
                    norm2 += a * a;
                    big = big.max(a * a);
                }
                *uj = if j > p { a } else { 0.0 };
            }
            if own < r {
                let pivot = row[p];
                if !(norm2 > tol2 * n_i && big <= g2 * pivot * pivot) {
                    return false;
                }
                (inv_diag[p], urow[p], cap[p], y[p]) = (1.0 / pivot, u, n_i, target);
                (kp.pivot_slot[p], kp.pivot_row[p]) = (slot, i);
            } else {
                if norm2.is_nan() || norm2 > tol2 * n_i {
                    return false;
                }
                dependent_target = target;
            }
        }
        if source.is_some() {
            kp.cmax2[s] = colsum.iter().fold(0.0_f64, |a, &b| a.max(b));
            kp.j2[kp.sub_level[s].0] = j2;
        }
        if FUSING == FUSE_FITS && r > 0 && r1 - r0 == r + 1 {
            fuse_one_dependent(
                lu,
                (r0, u0, r),
                dependent_target,
                &mut lrows[(r0 + r) * nv..][..r],
                &mut lgram_inv[u0],
                &mut y,
            );
        }
    }
    if fuse {
        kp.y[..K].copy_from_slice(&y);
    }
    kp.reduced = fuse;
    true
}

/// Where [`eliminate_in_order`] forms the rows when it forms them: J (column-major, m rows),
/// √Q and v per output, and the held variables in the rows' order.
struct Source<'a> {
    jacobian: &'a [f64],
    m: usize,
    sq: &'a [f64],
    v: &'a [f64],
    working: &'a [usize],
}

/// [`eliminate_in_order`] forming the rows from `src`, in the copy the ranks chose.
#[inline(always)]
fn form_in_order<const K: usize>(kp: &mut Kept, src: &Source<'_>, nv: usize, tol2: f64) -> bool {
    match kp.fusing {
        FUSE_STEPS => eliminate_in_order::<K, FUSE_STEPS>(kp, nv, tol2, Some(src)),
        FUSE_FITS => eliminate_in_order::<K, FUSE_FITS>(kp, nv, tol2, Some(src)),
        _ => eliminate_in_order::<K, NO_FUSE>(kp, nv, tol2, Some(src)),
    }
}

/// The Sherman–Morrison factors of a level's fit of its one dependent row: m = L_P⁻ᵀ·L_Dᵀ into
/// `m`, and 1 / (1 + m·m) returned. The level's rows are slots r0.. of `lu` (leading dimension
/// k), its q pivots from column u0, its dependent row the last.
#[inline(always)]
fn one_dependent_factor(lu: &[f64], k: usize, (r0, u0, q): (usize, usize, usize), m: &mut [f64]) -> f64 {
    // m_a = D_a − Σ_{b>a} m_b·L_P[b][a], from the last pivot up.
    m.copy_from_slice(&lu[(r0 + q) * k + u0..][..q]);
    for b in (0..q).rev() {
        let mb = m[b];
        axpy(&mut m[..b], &lu[(r0 + b) * k + u0..][..b], -mb);
    }
    1.0 / (1.0 + dot(m, m))
}

/// A level's fit of its one dependent row inside the fused elimination: its Sherman–Morrison
/// factors (see [`one_dependent_factor`]: m into `m`, 1 / (1 + m·m) into `inv`), then its
/// pivots' coordinates, `y` as if its rows were independent (y_P = L_P⁻¹·e_P), moved to the
/// fit: y_P + ρ / (1 + m·m)·L_P⁻¹·m, where ρ = e_D − L_D·y_P is the dependent row's reduced
/// target. The level's rows are slots r0.., its r pivots from u0.
#[inline(always)]
fn fuse_one_dependent<const K: usize>(
    lu: &[[f64; K]],
    (r0, u0, r): (usize, usize, usize),
    rho: f64,
    m: &mut [f64],
    inv: &mut f64,
    y: &mut [f64; K],
) {
    *inv = one_dependent_factor(lu.as_flattened(), K, (r0, u0, r), m);
    let t = rho * *inv;
    let mut q = [0.0; K];
    for a in 0..r {
        let row = &lu[r0 + a][u0..u0 + a];
        let mut qa = m[a];
        for (&l, &qb) in row.iter().zip(&q) {
            qa -= l * qb;
        }
        q[a] = qa;
        y[u0 + a] += t * qa;
    }
}

/// The elimination with a new search, sub-level by sub-level: each pivot is the largest entry,
/// relative to its row's norm, among the level's rows not yet pivoted whose part on the columns
/// not yet pivoted is above the rank tolerance relative to that norm. Rows and columns are
/// swapped into pivot order; K free variables, or the free count for [`RUN_TIME`].
#[inline(always)]
fn eliminate_with_search<const K: usize>(kp: &mut Kept, nv: usize, tol2: f64) {
    let k = free_count::<K>(kp.free.len());
    let rows = kp.row_start[kp.sub_level.len()];
    for (t, i) in kp.perm[..rows].iter_mut().enumerate() {
        *i = t;
    }
    for (j, col) in kp.col_of[..k].iter_mut().enumerate() {
        *col = j;
    }
    for t in 0..rows {
        kp.lu[t * k..][..k].copy_from_slice(&kp.c[t * nv..][..k]);
    }
    let (mut p, mut independent, mut fusable) = (0, true, true);
    for s in 0..kp.sub_level.len() {
        let (r0, r1) = (kp.row_start[s], kp.row_start[s + 1]);
        kp.used[s] = p;
        let mut slot = r0;
        while p < k && slot < r1 {
            // (The largest big / ‖row‖², compared without a division.)
            let (mut best, mut best_col, mut best_big, mut best_n) = (usize::MAX, 0, 0.0, 1.0);
            for t in slot..r1 {
                let (norm2, big, at) = remaining(&kp.lu[t * k..][..k], p);
                let n_t = kp.row_norm2[kp.perm[t]];
                // (A NaN row is never a pivot.)
                if norm2 > tol2 * n_t && big * best_n > best_big * n_t {
                    (best, best_col, best_big, best_n) = (t, at, big, n_t);
                }
            }
            if best == usize::MAX {
                break;
            }
            if best != slot {
                let (head, tail) = kp.lu.split_at_mut(best * k);
                head[slot * k..][..k].swap_with_slice(&mut tail[..k]);
                kp.perm.swap(slot, best);
            }
            if best_col != p {
                for t in 0..rows {
                    kp.lu.swap(t * k + p, t * k + best_col);
                }
                kp.col_of.swap(p, best_col);
            }
            set_pivot(kp, k, p, slot);
            let (inv, u) = (kp.inv_diag[p], &kp.urow[p * k..][..k]);
            for t in slot + 1..rows {
                let row = &mut kp.lu[t * k..][..k];
                let l = row[p] * inv;
                axpy(row, u, -l);
                row[p] = l;
            }
            p += 1;
            slot += 1;
        }
        kp.rank[s] = slot - r0;
        // (A level of rank 0 has neither pivot nor fit; the elimination in this order can take
        // one dependent row's fit along, not the normal equations of more.)
        independent &= slot == r0 || slot == r1;
        fusable &= slot == r0 || slot + 1 >= r1;
    }
    kp.final_used = p;
    kp.fusing = if independent {
        FUSE_STEPS
    } else if fusable {
        FUSE_FITS
    } else {
        NO_FUSE
    };
    // The U rows again: later pivots' column swaps moved their entries in lu.
    for a in 0..p {
        let row = &kp.lu[kp.pivot_slot[a] * k..][..k];
        for (j, (u, &e)) in kp.urow[a * k..][..k].iter_mut().zip(row).enumerate() {
            *u = if j > a { e } else { 0.0 };
        }
    }
    // The free variables, u_p on them and the rows' F columns into pivot order (lu's are), the
    // order the next ticks keep while the working set repeats.
    let col_of = &kp.col_of[..k];
    for (o, &j) in kp.free_order[..k].iter_mut().zip(col_of) {
        *o = kp.free[j];
    }
    kp.free.copy_from_slice(&kp.free_order[..k]);
    let scratch = &mut kp.xs[..k];
    for (e, &j) in scratch.iter_mut().zip(col_of) {
        *e = kp.pf[j];
    }
    kp.pf[..k].copy_from_slice(scratch);
    for t in 0..rows {
        let row = &mut kp.c[t * nv..][..k];
        for (e, &j) in scratch.iter_mut().zip(col_of) {
            *e = row[j];
        }
        row.copy_from_slice(scratch);
    }
}

/// For each sub-level whose rows are dependent on F, its least squares on its own pivots'
/// coordinates y_s: min ‖L_P·y_s − e_P‖² + ‖D·y_s − e_D‖² (L_P the unit lower triangle of its
/// pivot rows' L, D its dependent rows'). With one dependent row (the usual case: a low level
/// with one row more than the directions left to it), z = L_P·y_s solves
/// (I + m·mᵀ)·z = e_P + m·e_D, m = L_P⁻ᵀ·Dᵀ, by Sherman–Morrison: m in the dependent row's
/// `lrows`, 1 / (1 + m·m) in `lgram_inv`. With more, the normal equations L_sᵀ·L_s (L_s all
/// the level's rows of L on its pivots). False if those meet a non-positive pivot.
fn dependent_fits<const K: usize>(kp: &mut Kept, nv: usize) -> bool {
    let k = free_count::<K>(kp.free.len());
    for s in 0..kp.sub_level.len() {
        let (r0, r1, u0, q) = (kp.row_start[s], kp.row_start[s + 1], kp.used[s], kp.rank[s]);
        if q == 0 || q == r1 - r0 {
            continue;
        }
        if r1 - r0 == q + 1 {
            let m = &mut kp.lrows[(r0 + q) * nv..][..q];
            kp.lgram_inv[u0] = one_dependent_factor(&kp.lu, k, (r0, u0, q), m);
            continue;
        }
        for slot in r0..r1 {
            let l = &mut kp.lrows[slot * nv..][..q];
            l.copy_from_slice(&kp.lu[slot * k + u0..][..q]);
            let t = slot - r0;
            if t < q {
                l[t] = 1.0;
                l[t + 1..].fill(0.0);
            }
        }
        let g = &mut kp.lgram[u0 * nv..];
        for a in 0..q {
            for b in 0..=a {
                g[a + b * nv] = (r0..r1)
                    .map(|slot| kp.lrows[slot * nv + a] * kp.lrows[slot * nv + b])
                    .sum();
            }
        }
        if !PlainKernels.ldlt(g, nv, q, &mut kp.lgram_inv[u0..u0 + q]) {
            return false;
        }
    }
    true
}

/// T = U_B⁻¹·U_N for the columns no level pivoted, and the LDLᵀ of Tᵀ·R_B·T + R_N; false if
/// it meets a non-positive pivot.
fn regularisation_factors(kp: &mut Kept, nv: usize) -> bool {
    let (k, p) = (kp.free.len(), kp.final_used);
    let z = k - p;
    if z == 0 {
        return true;
    }
    for c in 0..z {
        let col = &mut kp.t[c * nv..c * nv + p];
        for a in (0..p).rev() {
            let row = &kp.lu[kp.pivot_slot[a] * k..];
            col[a] = (row[p + c] - dot(&row[a + 1..p], &col[a + 1..p])) * kp.inv_diag[a];
        }
    }
    for a in 0..z {
        for b in 0..=a {
            let (ta, tb) = (&kp.t[a * nv..a * nv + p], &kp.t[b * nv..b * nv + p]);
            let mut h: f64 = (0..p).map(|j| kp.rf[j] * ta[j] * tb[j]).sum();
            if a == b {
                h += kp.rf[p + a];
            }
            kp.rl[a + b * nv] = h;
        }
    }
    PlainKernels.ldlt(&mut kp.rl, nv, z, &mut kp.rl_inv)
}

/// The steps for K free variables (as for [`eliminate`]): each row's target less its held
/// part, each level's coordinates along its pivots (forward through L, a least-squares fit
/// where its rows are dependent), the regularisation of the columns no level pivoted, then
/// back-substitution through U.
#[inline(never)]
fn steps<const K: usize>(kp: &mut Kept, nv: usize) {
    let k = free_count::<K>(kp.free.len());
    let (subs, used) = (kp.sub_level.len(), kp.final_used);
    let rows = kp.row_start[subs];
    let (c, d, lu, perm) = (&kp.c[..rows * nv], &kp.d[..rows], &kp.lu[..rows * k], &kp.perm[..rows]);
    let (res, w, x) = (&mut kp.res[..rows], &mut kp.w[..], &mut kp.x[..nv]);
    let (xf, xw) = x.split_at_mut(k);
    // res as scratch, in slot order: d − C_W·x_W (one dispatch on the held count), unless the
    // elimination formed it and took the forward steps.
    if !kp.reduced {
        held_targets(res, d, c, perm, xw, nv);
    }
    // y in pivot coordinates, each pivot's multiple taken from the targets of every slot below
    // it once it is known (so that each y waits on one product, not on a row's sum).
    let y = &mut kp.y[..k];
    let fit = Fit {
        lrows: &kp.lrows,
        lgram: &kp.lgram,
        lgram_inv: &kp.lgram_inv,
        nv,
    };
    // (Every step taken in the elimination, with each pivot's coordinate in `y`, if reduced.)
    if !kp.reduced {
        for s in 0..subs {
            let r = kp.rank[s];
            if r == 0 {
                continue;
            }
            let (r0, r1, u0) = (kp.row_start[s], kp.row_start[s + 1], kp.used[s]);
            let dependent = r < r1 - r0;
            if dependent {
                let (e, ys) = (&res[r0..r1], &mut y[u0..u0 + r]);
                if r1 - r0 == r + 1 {
                    // (One dependent row, the usual case: unrolled for its rank.)
                    let (m, inv) = (&fit.lrows[(r0 + r) * nv..][..r], fit.lgram_inv[u0]);
                    let own = &lu[r0 * k + u0..];
                    small_sizes!(
                        r,
                        fit_one_dependent(m, inv, e, ys, own, k),
                        {},
                        fit_dependent(&fit, e, ys, w, (lu, k), u0, r0)
                    );
                } else {
                    fit_dependent(&fit, e, ys, w, (lu, k), u0, r0);
                }
            }
            for a in 0..r {
                let (p, slot) = (u0 + a, r0 + a);
                // (A dependent level's own rows are done with.)
                let below = if dependent { r1 } else { slot + 1 };
                if !dependent {
                    y[p] = res[slot];
                }
                let yp = y[p];
                for (t, e) in res.iter_mut().enumerate().skip(below) {
                    *e -= lu[t * k + p] * yp;
                }
            }
        }
    }
    // x̄_B = U_B⁻¹·y with the unpivoted columns at 0, in pivot coordinates: each x's multiple
    // taken from the entries above it once it is known.
    let xs = &mut kp.xs[..k];
    xs.fill(0.0);
    xs[..used].copy_from_slice(&y[..used]);
    let urow = &kp.urow[..k * k];
    for a in (0..used).rev() {
        let xa = xs[a] * kp.inv_diag[a];
        xs[a] = xa;
        for (b, x) in xs[..a].iter_mut().enumerate() {
            *x -= urow[b * k + a] * xa;
        }
    }
    if k > used {
        regularise(xs, w, &kp.t, &kp.rf[..k], &kp.pf[..k], (&kp.rl, &kp.rl_inv), used, nv);
    }
    xf.copy_from_slice(xs);
}

/// What a dependent level's fit reads: the fits' factors (see [`dependent_fits`]).
struct Fit<'a> {
    lrows: &'a [f64],
    lgram: &'a [f64],
    lgram_inv: &'a [f64],
    nv: usize,
}

/// The coordinates `y` = y_s of a level whose rows are dependent on F (its `r` pivots from
/// u0, its slots from r0), by the fit of [`dependent_fits`], from its rows' targets `e` less
/// the held part and the levels above; lu (leading dimension k) for L_P, `w` scratch.
#[inline(never)]
fn fit_dependent(f: &Fit<'_>, e: &[f64], y: &mut [f64], w: &mut [f64], lu: (&[f64], usize), u0: usize, r0: usize) {
    let (r, nv, (lu, k)) = (y.len(), f.nv, lu);
    let z = &mut w[..r];
    if e.len() == r + 1 {
        // b = e_P + m·e_D, z = b − m·(m·b)/(1 + m·m).
        let (m, e_d) = (&f.lrows[(r0 + r) * nv..][..r], e[r]);
        for ((za, &ea), &ma) in z.iter_mut().zip(e).zip(m) {
            *za = ea + ma * e_d;
        }
        let t = dot_any(m, z) * f.lgram_inv[u0];
        for (za, &ma) in z.iter_mut().zip(m) {
            *za -= t * ma;
        }
    } else {
        // The normal equations: z = (L_sᵀ·L_s)⁻¹·L_sᵀ·e is y_s itself.
        z.fill(0.0);
        for (t, &et) in e.iter().enumerate() {
            for (za, &l) in z.iter_mut().zip(&f.lrows[(r0 + t) * nv..]) {
                *za += l * et;
            }
        }
        ldlt_solve(&f.lgram[u0 * nv..], nv, r, &f.lgram_inv[u0..], z);
        y.copy_from_slice(z);
        return;
    }
    // y_s = L_P⁻¹·z.
    for a in 0..r {
        let own = &lu[(r0 + a) * k + u0..][..a];
        y[a] = z[a] - dot_any(own, &y[..a]);
    }
}

/// [`fit_dependent`] for one dependent row and a rank R known at compile time: `m` and `inv`
/// its Sherman–Morrison factors, `e` the level's R + 1 targets, `own` its pivot rows of L
/// (leading dimension k, each from the level's first pivot column).
#[inline(never)]
fn fit_one_dependent<const R: usize>(m: &[f64], inv: f64, e: &[f64], y: &mut [f64], own: &[f64], k: usize) {
    let (m, e_p): (&[f64; R], &[f64; R]) = (m.try_into().expect("R"), e[..R].try_into().expect("R"));
    let e_d = e[R];
    // b = e_P + m·e_D, z = b − m·(m·b)/(1 + m·m).
    let mut z = [0.0; R];
    for a in 0..R {
        z[a] = e_p[a] + m[a] * e_d;
    }
    let t = dot_k::<R>(m, &z) * inv;
    for a in 0..R {
        z[a] -= t * m[a];
    }
    // y_s = L_P⁻¹·z.
    let y: &mut [f64; R] = y.try_into().expect("R");
    for a in 0..R {
        let row = &own[a * k..][..a];
        let mut s = 0.0;
        for b in 0..a {
            s += row[b] * y[b];
        }
        y[a] = z[a] - s;
    }
}

/// The regularisation of the columns no level pivoted (xs in pivot coordinates, x̄_B in its
/// first `used` entries): x_N from (Tᵀ·R_B·T + R_N)·x_N = R_N·u_p,N + Tᵀ·R_B·(x̄_B − u_p,B),
/// then x_B = x̄_B − T·x_N (`rl` the LDLᵀ and 1 / D, `w` scratch).
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn regularise(
    xs: &mut [f64],
    w: &mut [f64],
    t: &[f64],
    rf: &[f64],
    pf: &[f64],
    rl: (&[f64], &[f64]),
    used: usize,
    nv: usize,
) {
    let z = xs.len() - used;
    let w = &mut w[..z];
    for (a, wa) in w.iter_mut().enumerate() {
        let ta = &t[a * nv..a * nv + used];
        let mut acc = rf[used + a] * pf[used + a];
        for (j, &tj) in ta.iter().enumerate() {
            acc += tj * rf[j] * (xs[j] - pf[j]);
        }
        *wa = acc;
    }
    ldlt_solve(rl.0, nv, z, rl.1, w);
    for (a, &wa) in w.iter().enumerate() {
        xs[used + a] = wa;
        for (x, &ta) in xs[..used].iter_mut().zip(&t[a * nv..]) {
            *x -= ta * wa;
        }
    }
}

/// The factors the proof reads.
struct Pivots<'a> {
    lu: &'a [f64],
    slot: &'a [usize],
    inv_diag: &'a [f64],
}

/// U_Bᵀ·ν = −g_B on the first `above` pivots' columns, K free variables known at compile time,
/// with the sums in registers: each ν_a goes to `nu` as it is found, and the sums
/// Σ_b U_b·ν_b over all K columns are returned (past `above`, what the rest of g_F must cancel).
#[inline(always)]
fn forward_k<const K: usize>(kp: &Pivots<'_>, gf: &[f64; K], above: usize, mut nu: impl FnMut(usize, f64)) -> [f64; K] {
    let lu = kp.lu.as_chunks::<K>().0;
    let mut acc = [0.0; K];
    for a in 0..K {
        if a == above {
            break;
        }
        let v = (-gf[a] - acc[a]) * kp.inv_diag[a];
        nu(a, v);
        for (s, &u) in acc.iter_mut().zip(&lu[kp.slot[a]]) {
            *s += u * v;
        }
    }
    acc
}

/// [`multipliers`] for K free variables known at compile time: the sums stay in registers
/// (each pivot's index a constant once the loops unroll), so each step of the two triangular
/// solves waits on arithmetic, not on a store read back.
#[inline(never)]
fn multipliers_k<const K: usize>(mu: &mut [f64], kp: &Pivots<'_>, gf: &[f64]) {
    let (above, gf) = (mu.len(), <&[f64; K]>::try_from(gf).expect("K free"));
    let lu = kp.lu.as_chunks::<K>().0;
    forward_k(kp, gf, above, |a, nu| mu[a] = nu);
    let mut acc = [0.0; K];
    for a in (0..K).rev() {
        if a >= above {
            continue;
        }
        let m = mu[a] - acc[a];
        mu[a] = m;
        for (s, &l) in acc.iter_mut().zip(&lu[kp.slot[a]]) {
            *s += l * m;
        }
    }
}

/// The multipliers μ of the first `mu.len()` pivot rows for the gradient on F (`gf`, any free
/// count): U_Bᵀ·ν = −g_B on those pivots' columns, then μ = L_ρ⁻ᵀ·ν. `acc` (k entries) is
/// scratch.
#[inline(never)]
fn multipliers(mu: &mut [f64], acc: &mut [f64], kp: &Pivots<'_>, gf: &[f64]) {
    let k = gf.len();
    let (acc, gf) = (&mut acc[..k], &gf[..k]);
    let (lu, slots) = (kp.lu, &kp.slot[..mu.len()]);
    // Each row's U added once its ν is known: acc_a is then Σ_{b<a} U_ba·ν_b when a is reached.
    acc.fill(0.0);
    for (a, &slot) in slots.iter().enumerate() {
        mu[a] = (-gf[a] - acc[a]) * kp.inv_diag[a];
        axpy(acc, &lu[slot * k..][..k], mu[a]);
    }
    // And each row's L from the last up: acc_a is then Σ_{b>a} L_ba·μ_b.
    acc.fill(0.0);
    for (a, &slot) in slots.iter().enumerate().rev() {
        mu[a] -= acc[a];
        axpy(acc, &lu[slot * k..][..k], mu[a]);
    }
}

/// [`in_span`] for K free variables known at compile time, its sums in registers as in
/// [`multipliers_k`] (ν is not kept: nothing reads it).
#[inline(never)]
fn in_span_k<const K: usize>(kp: &Pivots<'_>, gf: &[f64], above: usize, tol: f64) -> bool {
    let gf = <&[f64; K]>::try_from(gf).expect("K free");
    let acc = forward_k(kp, gf, above, |_, _| {});
    // (A NaN fails too.)
    (0..K).all(|j| j < above || (gf[j] + acc[j]).abs() <= tol)
}

/// U_Bᵀ·ν = −g_B on the first `above` pivots' columns (ν in `nu`), and whether the rest of g_F
/// then vanishes within `tol`: g_F in the span of those pivots' rows on F (any free count;
/// `acc`, k entries, is scratch).
#[inline(never)]
fn in_span(nu: &mut [f64], acc: &mut [f64], kp: &Pivots<'_>, gf: &[f64], above: usize, tol: f64) -> bool {
    let k = gf.len();
    let (acc, gf) = (&mut acc[..k], &gf[..k]);
    acc.fill(0.0);
    for (a, &slot) in kp.slot[..above].iter().enumerate() {
        nu[a] = (-gf[a] - acc[a]) * kp.inv_diag[a];
        axpy(acc, &kp.lu[slot * k..][..k], nu[a]);
    }
    // (A NaN fails too.)
    (above..k).all(|j| (gf[j] + acc[j]).abs() <= tol)
}

/// d − C_W·x_W for each row in `perm`'s slot order into `res` (C's rows F then W, leading
/// dimension nv; W the last `xw.len()` columns), one dispatch on the held count.
#[inline(always)]
fn held_targets(res: &mut [f64], d: &[f64], c: &[f64], perm: &[usize], xw: &[f64], nv: usize) {
    let k = nv - xw.len();
    small_sizes!(
        xw.len(),
        held_part(res, d, c, perm, xw, k, nv),
        {
            for (e, &i) in res.iter_mut().zip(perm) {
                *e = d[i];
            }
        },
        {
            for (e, &i) in res.iter_mut().zip(perm) {
                *e = d[i] - dot_any(&c[i * nv + k..(i + 1) * nv], xw);
            }
        }
    );
}

/// d − C_W·x_W for each row in `perm`'s slot order, NW held variables known at compile time
/// (C's rows F then W, leading dimension nv; W from column k).
#[inline(always)]
fn held_part<const NW: usize>(res: &mut [f64], d: &[f64], c: &[f64], perm: &[usize], xw: &[f64], k: usize, nv: usize) {
    let xw: &[f64; NW] = xw.try_into().expect("NW held");
    for (e, &i) in res.iter_mut().zip(perm) {
        *e = d[i] - dot_k::<NW>(&c[i * nv + k..], xw);
    }
}
