//! The kept-working-set path of [`Prioritized`]: a tick that holds exactly the bounds the
//! previous tick ended with solves every level in one pass and proves the answer optimal, or
//! declines and leaves the tick to the active-set path (which is always exact).
//!
//! With the held set W fixed and F the free variables, the levels nest: sub-level s acts on the
//! directions Z_{s−1} of F the levels above left free (Z₀ = I). A column-pivoted Householder QR
//! of (C_{s,F}·Z_{s−1})ᵀ splits Z_{s−1} into Y_s (the r_s directions level s determines) and
//! Z_s (those it leaves free). The level's least-squares step runs along Y_s (a triangular solve
//! when its rows are independent there, normal equations of size r_s when not), and the final
//! ½‖u − u_p‖²_R along Z_S. [Y₁ … Y_S Z_S] is one orthonormal basis of F and C_{j,F}·Y_s = 0 for
//! j < s, so the multipliers of the levels above any level follow by back-substitution, from the
//! lowest of them up: the proof of optimality (stationarity on F, the sign of every held bound's
//! price, which bounds a level pins for those below) costs about one gradient per level. A
//! level with no held bound left to price (all pinned above it) needs no multipliers at all: as
//! the rows above vanish on Y_s … Z_S, its stationarity is that its gradient has no part there.
//! The factors depend on J and W only (and on v where a level keeps its direction), so they are
//! kept while those repeat bit for bit. The steps are then linear in the targets, the held
//! values and u_p, and the free start drops out: every direction of F is set by exactly one
//! step (up to the rows a rank decision leaves out, which reach no further than the rank
//! tolerance). So on the [`MAP_AFTER`]th reuse of the same factors that map is formed, and each
//! tick's steps are one product with it. The proof still runs on the answer, so the map's
//! round-off is checked as the steps' is, and a map whose answer is declined is dropped for
//! those factors.
//!
//! | symbol | field | meaning |
//! |---|---|---|
//! | C_s, d_s | `c`, `d` | rows and targets of sub-level s: √Q_k·[J_k, −v_k·e_α] and √Q_k·v_k, or e_α and 1 for the α fit |
//! | Y_s, Z_S | `basis` | columns `used[s]..used[s] + rank[s]`, and `final_used..` |
//! | R_s, P_s | `qr`, `perm` | the triangular factor of (C_{s,F}·Z_{s−1})ᵀ and its row order |
//! | G, b | `map` | the steps' map x_F = G·b, b = (d, x_W, u_p,F): G's three column blocks applied to `d`, `x[k..]` and `pf` where they stand |

use alloc::vec;
use alloc::vec::Vec;
use core::ops::Range;

use nalgebra::{allocator::Allocator, DefaultAllocator, Dim};

use super::{dot, pivoted_qr, Held, Level, Prioritized, TickPath};
use crate::active_set::{axpy, dot_k, ldlt_solve, same_bits, small_sizes, DenseKernels, PlainKernels};
use crate::bounds::Side;
use crate::math::sqrt;

/// The stationarity left on the free variables, relative to the level's gradient scale, that
/// still counts as zero. Round-off of a well-conditioned level leaves about 1e-15; an
/// ill-conditioned one that leaves more is declined (the active-set path solves it).
const STATIONARITY: f64 = 1e-10;

/// On which reuse of the same factors the steps' linear map is built (in that tick, which then
/// applies it). Building costs about (rows + nv) runs of the steps: that tick takes 15.0 k
/// instructions on the 6 × 6 benchmark, against 9.4 k for a tick that refactors and 4.0 k for
/// one that applies the map. The map saves 0.2–0.5 k a tick on the benchmark problems, so a J
/// that repeats for fewer than this many ticks never pays for it, one held for a few dozen
/// ticks about breaks even, and a multirotor's fixed effectiveness pays once.
const MAP_AFTER: u32 = 16;

/// The α count of [`Prioritized::solve_kept_sized`] that reads the variable count at run time.
const RUN_TIME: usize = usize::MAX;

/// A row's target: √Q_r·v_r for a level's row r, 0 for a direction-preserving level's rows
/// (they measure J_k·u − α·v_k), 1 for an α fit.
#[derive(Debug, Clone, Copy)]
enum Target {
    Output(usize),
    Zero,
    One,
}

// The C ABI's stated memory counts a target as two words.
const _: () = assert!(core::mem::size_of::<Target>() == 2 * core::mem::size_of::<usize>());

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
    /// Each row's target (d).
    target: Vec<Target>,
    /// Whether a direction-preserving level makes the rows depend on v.
    scaled: bool,
    /// The factors below are those of `key_state`, `key_j` (and `key_v` with a scaled level).
    factored: bool,
    key_state: Vec<Held>,
    key_j: Vec<f64>,
    key_v: Vec<f64>,
    /// Each row, F then W (row-major, leading dimension nv).
    c: Vec<f64>,
    /// Targets, residuals (at the final iterate after the proof), 1 / ‖row‖² (0 for a zero row).
    d: Vec<f64>,
    res: Vec<f64>,
    inv_norm2: Vec<f64>,
    /// Each variable's column in the F-then-W order of the rows.
    order: Vec<usize>,
    /// Per sub-level: the largest column norm of its rows, its first column in `basis`, rank.
    cmax: Vec<f64>,
    used: Vec<usize>,
    rank: Vec<usize>,
    /// Per level: ‖√Q_k·J_k‖²_F, the scale of the report's "limited" test.
    j2: Vec<f64>,
    /// Per sub-level s, columns `nv·row_start[s]..`: the pivoted QR (leading dimension nv) and,
    /// when its rows are dependent on F, the LDLᵀ of R_s·R_sᵀ (1 / D in `gram_inv`).
    qr: Vec<f64>,
    tau: Vec<f64>,
    /// 1 / R_s's diagonal (a multiply, not a divide, in every back-substitution).
    inv_diag: Vec<f64>,
    perm: Vec<usize>,
    colnorm: Vec<f64>,
    gram: Vec<f64>,
    gram_inv: Vec<f64>,
    /// The free variables, R on them (0 for an α) and the orthonormal basis of their space
    /// (k × k, leading dimension nv).
    free: Vec<usize>,
    rf: Vec<f64>,
    basis: Vec<f64>,
    final_used: usize,
    /// LDLᵀ of Z_Sᵀ·R_F·Z_S.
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
    /// How many ticks have reused the factors (up to [`MAP_AFTER`]).
    reuses: u32,
    /// Where the held values wait until the free count is known, and this tick's x_W and
    /// u_p,F while G is built.
    parked: Vec<f64>,
    /// The iterate (F then W), u_p on F, a gradient with multipliers added (F then W),
    /// coordinates along a block of the basis.
    x: Vec<f64>,
    pf: Vec<f64>,
    g: Vec<f64>,
    w: Vec<f64>,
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
                target.push(if level.scale { Target::Zero } else { Target::Output(r) });
            }
            row_start.push(output.len());
            if level.scale {
                sub_level.push((k, true));
                output.push(usize::MAX);
                target.push(Target::One);
                row_start.push(output.len());
            }
        }
        let subs = sub_level.len();
        Self {
            valid: false,
            state: vec![Held::Free; nv],
            sub_level,
            row_start,
            output,
            target,
            scaled: levels.iter().any(|l| l.scale),
            factored: false,
            key_state: vec![Held::Free; nv],
            key_j: vec![0.0; m * n],
            key_v: vec![0.0; m],
            c: vec![0.0; rows * nv],
            d: vec![0.0; rows],
            res: vec![0.0; rows],
            inv_norm2: vec![0.0; rows],
            order: vec![0; nv],
            cmax: vec![0.0; subs],
            used: vec![0; subs],
            rank: vec![0; subs],
            j2: vec![0.0; levels.len()],
            qr: vec![0.0; rows * nv],
            tau: vec![0.0; rows],
            inv_diag: vec![0.0; rows],
            perm: vec![0; rows],
            colnorm: vec![0.0; rows],
            gram: vec![0.0; rows * nv],
            gram_inv: vec![0.0; rows],
            free: Vec::with_capacity(nv),
            rf: vec![0.0; nv],
            basis: vec![0.0; nv * nv],
            final_used: 0,
            rl: vec![0.0; nv * nv],
            rl_inv: vec![0.0; nv],
            map: vec![0.0; nv * (rows + nv)],
            mapped: false,
            map_refused: false,
            steps_path: None,
            reuses: 0,
            parked: vec![0.0; nv],
            x: vec![0.0; nv],
            pf: vec![0.0; nv],
            g: vec![0.0; nv],
            w: vec![0.0; nv],
        }
    }

    /// Forget the working set and the factors (a new run).
    pub(super) fn forget(&mut self) {
        self.valid = false;
        self.factored = false;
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

/// C_r·x − d_r for each row r in `rows` (x and the rows F then W, length nv).
#[inline(always)]
fn residuals(res: &mut [f64], c: &[f64], d: &[f64], x: &[f64], rows: Range<usize>) {
    let nv = x.len();
    // One dispatch on nv per call, not one per row.
    small_sizes!(
        nv,
        residuals_k(res, c, d, x, rows.clone()),
        {
            for r in rows {
                res[r] = -d[r];
            }
        },
        {
            for r in rows {
                res[r] = dot(&c[r * nv..(r + 1) * nv], x) - d[r];
            }
        }
    )
}

/// [`residuals`] for NV variables known at compile time.
#[inline(always)]
fn residuals_k<const NV: usize>(res: &mut [f64], c: &[f64], d: &[f64], x: &[f64], rows: Range<usize>) {
    let c = c.as_chunks::<NV>().0;
    for r in rows {
        res[r] = dot_k::<NV>(&c[r], x) - d[r];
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

/// The columns `cols` (leading dimension nv, K rows each) times the reflector I − τ·w·wᵀ,
/// w = (1, v), from the right: each row's combination summed in the order of v, as for the
/// run-time-size loop in [`Prioritized::kept_bases`]. Returns true.
#[inline(never)]
fn reflect_columns_k<const K: usize>(cols: &mut [f64], nv: usize, tau: f64, v: &[f64]) -> bool {
    let (head, tail) = cols.split_at_mut(nv);
    let head: &mut [f64; K] = (&mut head[..K]).try_into().expect("K rows");
    let mut acc = *head;
    for (col, &vi) in tail.chunks(nv).zip(v) {
        let col: &[f64; K] = col[..K].try_into().expect("K rows");
        for t in 0..K {
            acc[t] += col[t] * vi;
        }
    }
    for t in 0..K {
        acc[t] *= tau;
        head[t] -= acc[t];
    }
    for (col, &vi) in tail.chunks_mut(nv).zip(v) {
        let col: &mut [f64; K] = (&mut col[..K]).try_into().expect("K rows");
        for t in 0..K {
            col[t] -= acc[t] * vi;
        }
    }
    true
}

/// dst = src, moves of a compile-time size for up to 8 entries (not a call to memcpy).
#[inline(always)]
fn copy_small(dst: &mut [f64], src: &[f64]) {
    debug_assert_eq!(dst.len(), src.len());
    small_sizes!(dst.len(), copy_k(dst, src), {}, dst.copy_from_slice(src))
}

#[inline(always)]
fn copy_k<const K: usize>(dst: &mut [f64], src: &[f64]) {
    dst[..K].copy_from_slice(&src[..K]);
}

/// w_c = −(basis column first + c)ᵀ·g_F for c < w.len().
#[inline(always)]
fn project(w: &mut [f64], basis: &[f64], gf: &[f64], first: usize, nv: usize) {
    let k = gf.len();
    small_sizes!(k, project_k(w, basis, gf, first, nv), w.fill(-0.0), {
        for (c, wc) in w.iter_mut().enumerate() {
            *wc = -dot(&basis[(first + c) * nv..(first + c) * nv + k], gf);
        }
    })
}

/// [`project`] for K free variables known at compile time (the same sums).
#[inline(always)]
fn project_k<const K: usize>(w: &mut [f64], basis: &[f64], gf: &[f64], first: usize, nv: usize) {
    let gf: &[f64; K] = gf.try_into().expect("K free");
    for (c, wc) in w.iter_mut().enumerate() {
        *wc = -dot_k::<K>(&basis[(first + c) * nv..], gf);
    }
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
    /// [`Self::solve_kept_sized`], told that there is no α when there is none: the variable
    /// count is then n, a compile-time size for a `Const` allocator, so every loop over the
    /// variables has a constant trip count (one more copy of the kept path per allocator type;
    /// 6–9 % fewer instructions per tick on the benchmark problems).
    pub(super) fn solve_kept(
        &mut self,
        jacobian: &[f64],
        lower: &[f64],
        upper: &[f64],
        start: &[f64],
        anchor: &[f64],
    ) -> Option<TickPath> {
        if self.nv == self.n() {
            self.solve_kept_sized::<0>(jacobian, lower, upper, start, anchor)
        } else {
            self.solve_kept_sized::<RUN_TIME>(jacobian, lower, upper, start, anchor)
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
    /// after which the caller calls [`Kept::declined`]. `start` holds the free actuators'
    /// starting values, `anchor` u_p (actuator units).
    fn solve_kept_sized<const ALPHAS: usize>(
        &mut self,
        jacobian: &[f64],
        lower: &[f64],
        upper: &[f64],
        start: &[f64],
        anchor: &[f64],
    ) -> Option<TickPath> {
        debug_assert_eq!(self.nv_for::<ALPHAS>(), self.nv, "the α count matches the levels");
        self.kept.steps_path = None;
        let (n, nv) = (self.n(), self.nv_for::<ALPHAS>());
        // Slices of the fields, so that each index is checked against a length known here.
        let (lower, upper, start, anchor) = (&lower[..n], &upper[..n], &start[..n], &anchor[..n]);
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
                    let t = free.len();
                    (xk[t], pf[t]) = if i < n { (start[i], anchor[i]) } else { (1.0, 0.0) };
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
        xk[k..k + nw].copy_from_slice(&parked[..nw]);
        let path = self.kept_factors::<ALPHAS>(jacobian)?;
        self.kept.steps_path = Some(path);
        // (The targets after the factors: building the map runs the steps on unit targets.)
        self.kept_targets();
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
    /// the [`MAP_AFTER`]th reuse of the same factors, the steps' map too. The path the steps
    /// take, or `None` if a factor meets a non-positive pivot.
    fn kept_factors<const ALPHAS: usize>(&mut self, jacobian: &[f64]) -> Option<TickPath> {
        let (m, n, nv) = (self.m(), self.n(), self.nv_for::<ALPHAS>());
        let kp = &mut self.kept;
        // (Slices of known length: compile-time sizes for a `Const` allocator.)
        let same_v = !kp.scaled || same_bits(&kp.key_v[..m], &self.v[..m]);
        if kp.factored
            && same_v
            && kp.key_state[..nv] == self.state[..nv]
            && same_bits(&kp.key_j[..m * n], &jacobian[..m * n])
        {
            if !kp.mapped && !kp.map_refused {
                kp.reuses += 1;
                if kp.reuses >= MAP_AFTER {
                    self.kept_map::<ALPHAS>();
                }
            }
            return Some(if self.kept.mapped {
                TickPath::KeptMapped
            } else {
                TickPath::KeptReused
            });
        }
        (kp.factored, kp.mapped, kp.map_refused, kp.reuses) = (false, false, false, 0);
        kp.key_state[..nv].copy_from_slice(&self.state[..nv]);
        kp.key_j[..m * n].copy_from_slice(&jacobian[..m * n]);
        kp.key_v[..m].copy_from_slice(&self.v[..m]);
        self.kept_rows::<ALPHAS>(jacobian);
        self.kept_bases::<ALPHAS>().then_some(TickPath::KeptFactored)
    }

    /// The rows of every sub-level split into F and W, their 1 / ‖row‖², each sub-level's
    /// largest column norm and each level's ‖√Q_k·J_k‖²_F.
    #[inline(never)]
    fn kept_rows<const ALPHAS: usize>(&mut self, jacobian: &[f64]) {
        let (m, n, nv) = (self.m(), self.n(), self.nv_for::<ALPHAS>());
        let kp = &mut self.kept;
        // Each variable's column in the rows' F-then-W order.
        let pos = &mut kp.order[..nv];
        for (t, &i) in kp.free.iter().chain(&self.working).enumerate() {
            pos[i] = t;
        }
        let pos = &kp.order[..nv];
        // The rows, split into F and W: √Q·[J, −v·e_α] for a level, e_α for an α fit, each
        // entry formed once and stored in its column. ‖row‖² and ‖√Q_k·J_k‖²_F sum in the
        // variables' order (the α entries, the only ones past n, last).
        let sq = self.weights.sqrt_q().as_slice();
        let colsum = &mut kp.g[..nv];
        kp.j2.fill(0.0);
        for (s, &(level, fit)) in kp.sub_level.iter().enumerate() {
            let alpha = self.alpha_var[level];
            let (r0, r1) = (kp.row_start[s], kp.row_start[s + 1]);
            colsum.fill(0.0);
            for r in r0..r1 {
                let cr = &mut kp.c[r * nv..(r + 1) * nv];
                let norm2 = if fit {
                    // (Every entry: the last tick's 1 may stand where a J column is now.)
                    cr.fill(0.0);
                    let a = alpha.expect("an α fit belongs to a scaled level");
                    cr[pos[a]] = 1.0;
                    colsum[a] += 1.0;
                    1.0
                } else {
                    // Every J column is written below; the α columns are zero but this level's.
                    for &p in &pos[n..] {
                        cr[p] = 0.0;
                    }
                    let jr = kp.output[r];
                    let w = sq[jr];
                    let mut j2 = 0.0;
                    // J is column-major: row jr of column i is entry jr of the i-th chunk.
                    for ((&p, c), col) in pos[..n].iter().zip(&mut colsum[..n]).zip(jacobian.chunks_exact(m)) {
                        let e = w * col[jr];
                        cr[p] = e;
                        *c += e * e;
                        j2 += e * e;
                    }
                    kp.j2[level] += j2;
                    match alpha {
                        Some(a) => {
                            let e = -w * self.v[jr];
                            cr[pos[a]] = e;
                            colsum[a] += e * e;
                            j2 + e * e
                        }
                        None => j2,
                    }
                };
                kp.inv_norm2[r] = if norm2 > 0.0 { 1.0 / norm2 } else { 0.0 };
            }
            kp.cmax[s] = sqrt(colsum.iter().fold(0.0_f64, |a, &b| a.max(b)));
        }
    }

    /// The nested bases and the factors of every sub-level, then of the final regularisation;
    /// false if a factor meets a non-positive pivot.
    #[inline(never)]
    fn kept_bases<const ALPHAS: usize>(&mut self) -> bool {
        let (n, nv) = (self.n(), self.nv_for::<ALPHAS>());
        let kp = &mut self.kept;
        let k = kp.free.len();
        // The nested bases.
        for col in 0..k {
            let b = &mut kp.basis[col * nv..col * nv + k];
            b.fill(0.0);
            b[col] = 1.0;
        }
        let tol2 = self.settings.rank_tolerance * self.settings.rank_tolerance;
        let mut used = 0;
        for s in 0..kp.sub_level.len() {
            let (r0, r1) = (kp.row_start[s], kp.row_start[s + 1]);
            let rows = r1 - r0;
            (kp.used[s], kp.rank[s]) = (used, 0);
            let z = k - used;
            if z == 0 {
                continue;
            }
            // (C_{s,F}·Z_{s−1})ᵀ, z × rows (C_{s,F}ᵀ itself while Z is still the identity).
            let blk = &mut kp.qr[nv * r0..nv * r1];
            for q in 0..rows {
                let cf = &kp.c[(r0 + q) * nv..(r0 + q) * nv + k];
                let col = &mut blk[q * nv..q * nv + z];
                if used == 0 {
                    copy_small(col, cf);
                } else {
                    for (b, e) in col.iter_mut().enumerate() {
                        *e = dot(&kp.basis[(used + b) * nv..(used + b) * nv + k], cf);
                    }
                }
            }
            let inv_norm2 = &kp.inv_norm2[r0..r1];
            let r = pivoted_qr(
                blk,
                nv,
                z,
                rows,
                &mut kp.tau[r0..r1],
                &mut kp.perm[r0..r1],
                &mut kp.colnorm[..rows],
                tol2,
                |col| inv_norm2[col],
            );
            kp.rank[s] = r;
            for (i, d) in kp.inv_diag[r0..r0 + r].iter_mut().enumerate() {
                *d = 1.0 / blk[i + i * nv];
            }
            // Z_{s−1}·Q = [Y_s Z_s]: each basis row through the reflectors in order.
            for j in 0..r {
                let (tau, v) = (kp.tau[r0 + j], &blk[j * nv + j + 1..j * nv + z]);
                let cols = &mut kp.basis[(used + j) * nv..(used + z) * nv];
                if small_sizes!(k, reflect_columns_k(cols, nv, tau, v), true, false) {
                    continue;
                }
                for t in 0..k {
                    let at = |c: usize| t + (used + c) * nv;
                    let mut acc = kp.basis[at(j)];
                    for (i, &vi) in v.iter().enumerate() {
                        acc += kp.basis[at(j + 1 + i)] * vi;
                    }
                    acc *= tau;
                    kp.basis[at(j)] -= acc;
                    for (i, &vi) in v.iter().enumerate() {
                        kp.basis[at(j + 1 + i)] -= acc * vi;
                    }
                }
            }
            if r < rows {
                // Dependent rows: normal equations R·Rᵀ (R the r × rows upper trapezoid).
                let g = &mut kp.gram[nv * r0..nv * r1];
                for i in 0..r {
                    for jj in 0..=i {
                        g[i + jj * nv] = (i..rows).map(|c| blk[i + c * nv] * blk[jj + c * nv]).sum();
                    }
                }
                if !PlainKernels.ldlt(g, nv, r, &mut kp.gram_inv[r0..r1]) {
                    return false;
                }
            }
            used += r;
        }
        kp.final_used = used;
        let rw = self.weights.r().as_slice();
        for (t, &i) in kp.free.iter().enumerate() {
            kp.rf[t] = if i < n { rw[i] } else { 0.0 };
        }
        let z = k - used;
        if z > 0 {
            for a in 0..z {
                let za = &kp.basis[(used + a) * nv..(used + a) * nv + k];
                for b in a..z {
                    let zb = &kp.basis[(used + b) * nv..(used + b) * nv + k];
                    kp.rl[b + a * nv] = (0..k).map(|t| kp.rf[t] * za[t] * zb[t]).sum();
                }
            }
            if !PlainKernels.ldlt(&mut kp.rl, nv, z, &mut kp.rl_inv) {
                return false;
            }
        }
        kp.factored = true;
        true
    }

    /// Each sub-level's targets d_s for this tick's demand.
    fn kept_targets(&mut self) {
        let (sq, v) = (self.weights.sqrt_q().as_slice(), &self.v[..]);
        let kp = &mut self.kept;
        for (d, target) in kp.d.iter_mut().zip(&kp.target) {
            *d = match *target {
                Target::Output(r) => sq[r] * v[r],
                Target::Zero => 0.0,
                Target::One => 1.0,
            };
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

    /// Each level's least-squares step along its Y_s, then the regularisation along Z_S.
    fn kept_steps<const ALPHAS: usize>(&mut self) {
        let nv = self.nv_for::<ALPHAS>();
        let kp = &mut self.kept;
        let k = kp.free.len();
        // Slices, not the vectors: stores through them then cannot move the vectors' buffers.
        let (c, d, qr, perm, basis) = (&kp.c[..], &kp.d[..], &kp.qr[..], &kp.perm[..], &kp.basis[..]);
        let (res, w, x) = (&mut kp.res[..], &mut kp.w[..], &mut kp.x[..nv]);
        for s in 0..kp.sub_level.len() {
            let r = kp.rank[s];
            if r == 0 {
                continue;
            }
            let (r0, r1) = (kp.row_start[s], kp.row_start[s + 1]);
            residuals(res, c, d, x, r0..r1);
            let (rows, blk, perm) = (r1 - r0, &qr[nv * r0..nv * r1], &perm[r0..r1]);
            let inv_diag = &kp.inv_diag[r0..r1];
            if r == rows {
                // R_sᵀ·w = −P_sᵀ·res (lower triangular).
                for i in 0..r {
                    let mut acc = -res[r0 + perm[i]];
                    for j in 0..i {
                        acc -= blk[j + i * nv] * w[j];
                    }
                    w[i] = acc * inv_diag[i];
                }
            } else {
                // R_s·R_sᵀ·w = −R_s·P_sᵀ·res.
                for i in 0..r {
                    w[i] = -(i..rows).map(|c| blk[i + c * nv] * res[r0 + perm[c]]).sum::<f64>();
                }
                ldlt_solve(&kp.gram[nv * r0..], nv, r, &kp.gram_inv[r0..], w);
            }
            step(&mut x[..k], basis, &w[..r], kp.used[s], nv);
        }
        let used = kp.final_used;
        if k > used {
            let gf = &mut kp.g[..k];
            // g as scratch: R_F·(x_F − u_p,F).
            for ((g, &r), (&x, &p)) in gf.iter_mut().zip(&kp.rf).zip(x.iter().zip(&kp.pf)) {
                *g = r * (x - p);
            }
            project(&mut w[..k - used], basis, gf, used, nv);
            ldlt_solve(&kp.rl, nv, k - used, &kp.rl_inv, w);
            step(&mut x[..k], basis, &w[..k - used], used, nv);
        }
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
        let (c, d, qr, perm, basis) = (&kp.c[..], &kp.d[..], &kp.qr[..], &kp.perm[..], &kp.basis[..]);
        let (res, w, g) = (&mut kp.res[..], &mut kp.w[..], &mut kp.g[..nv]);
        let (x, pf, rf) = (&kp.x[..nv], &kp.pf[..k], &kp.rf[..k]);
        residuals(res, c, d, x, 0..kp.row_start[subs]);
        for s in 0..=subs {
            // The raw gradient and its scale (as the active-set path computes them).
            let scale = if s < subs {
                let (r0, r1) = (kp.row_start[s], kp.row_start[s + 1]);
                gradient(g, c, res, r0..r1);
                let dnorm = sqrt(dot(&d[r0..r1], &d[r0..r1]));
                kp.cmax[s] * dnorm + kp.cmax[s] * kp.cmax[s] * xmax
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
            // A level with no held bound to price (every one pinned above, and at the last level
            // no single-point box to report) needs no multipliers: the levels above span the
            // basis columns before `first`, their rows vanish on the columns from `first` on, so
            // stationarity is that g_F has no part along those columns.
            let first = if s < subs { kp.used[s] } else { kp.final_used };
            let priced = working
                .iter()
                .any(|&i| !pinned[i] || (s == subs && pinned_by[i] == usize::MAX));
            if !priced {
                let along: f64 = (first..k)
                    .map(|col| {
                        let c = dot(&basis[col * nv..col * nv + k], &g[..k]);
                        c * c
                    })
                    .sum();
                // (A NaN fails too.)
                if along.is_nan() || sqrt(along) > STATIONARITY * scale {
                    return false;
                }
                self.pending[s].clear();
                continue;
            }
            // The multipliers of the levels above, from the lowest up.
            for j in (0..s).rev() {
                let r = kp.rank[j];
                if r == 0 {
                    continue;
                }
                let (r0, used) = (kp.row_start[j], kp.used[j]);
                project(&mut w[..r], basis, &g[..k], used, nv);
                // R_j·μ = −Y_jᵀ·g_F, then the rows' multiples into g.
                let (blk, inv_diag) = (&qr[nv * r0..], &kp.inv_diag[r0..]);
                for i in (0..r).rev() {
                    let mut acc = w[i];
                    for c in i + 1..r {
                        acc -= blk[i + c * nv] * w[c];
                    }
                    w[i] = acc * inv_diag[i];
                }
                add_rows(g, c, r0, &perm[r0..r0 + r], &w[..r]);
            }
            let (gf, gw) = g.split_at(k);
            if !gf.iter().all(|g| g.abs() <= STATIONARITY * scale) {
                return false;
            }
            let threshold = -self.settings.kkt_tolerance * scale;
            self.pending[s].clear();
            for (t, &i) in working.iter().enumerate() {
                let price = if state[i] == Held::Lower { gw[t] } else { -gw[t] };
                lambda[i] = price;
                if pinned[i] {
                    continue;
                }
                // (A NaN price fails too.)
                if price.is_nan() || price < threshold {
                    return false;
                }
                if i < n {
                    let side = if state[i] == Held::Lower {
                        Side::Lower
                    } else {
                        Side::Upper
                    };
                    self.pending[s].push((i, side));
                }
            }
            if s < subs {
                let (level, pin) = (kp.sub_level[s].0, self.settings.pin_tolerance * scale);
                for &i in working {
                    if !pinned[i] && lambda[i] > pin {
                        pinned[i] = true;
                        pinned_by[i] = level;
                        pinned_price[i] = lambda[i];
                    }
                }
            }
        }
        true
    }

    /// The per-level report from the proof's residuals (as [`Prioritized::report`] computes it
    /// from J): a scaled level's rows measure J_k·u − α·v_k, its report J_k·u − v_k.
    fn kept_report(&mut self) {
        let n = self.n();
        let (sq, v, x) = (self.weights.sqrt_q().as_slice(), &self.v[..], &self.x[..]);
        let umax = x[..n].iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        let kp = &self.kept;
        let (res, d, output) = (&kp.res[..], &kp.d[..], &kp.output[..]);
        for (&(level, fit), bounds) in kp.sub_level.iter().zip(kp.row_start.windows(2)) {
            if fit {
                continue;
            }
            let rows = bounds[0]..bounds[1];
            let alpha = self.alpha_var[level].map(|a| x[a]);
            let (mut e2, mut v2) = (0.0, 0.0);
            // (A row of weight 0 adds nothing to either sum.)
            match alpha {
                // d holds √Q·v on a level's rows.
                None => {
                    for (&e, &wv) in res[rows.clone()].iter().zip(&d[rows]) {
                        e2 += e * e;
                        v2 += wv * wv;
                    }
                }
                Some(a) => {
                    for (&e, &r) in res[rows.clone()].iter().zip(&output[rows]) {
                        let wv = sq[r] * v[r];
                        let e = e + (a - 1.0) * wv;
                        e2 += e * e;
                        v2 += wv * wv;
                    }
                }
            }
            let report = &mut self.reports[level];
            report.measure(e2, sqrt(v2) + sqrt(kp.j2[level]) * umax, alpha);
            (report.iterations, report.converged) = (1 + usize::from(alpha.is_some()), true);
        }
    }
}
