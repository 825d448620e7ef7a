//! The exact box-constrained optimum of the paper's criterion: a primal active-set method.
//!
//! [`ActiveSetWls`] minimises
//!
//! ```text
//! PI(u) = ½‖J·u − v‖²_Q + ½‖u − u_p‖²_R      subject to  lower ≤ u ≤ upper
//! ```
//!
//! exactly (to round-off), where the paper's form is v = J·q and u_p = clamp(q). With R > 0 the
//! Hessian H = JᵀQJ + R is positive definite, so the optimum is unique and the KKT conditions
//! characterise it: the gradient g = H·u − b (b = JᵀQ·v + R·u_p) vanishes on the free actuators,
//! is ≥ 0 at a lower bound and ≤ 0 at an upper bound.
//!
//! | symbol | meaning | code |
//! |---|---|---|
//! | W | working set: actuators held at a side | [`TickInfo::saturations`](crate::TickInfo::saturations), in order of entry |
//! | F | free actuators | the others |
//! | H_FF | normal matrix of the free actuators | its LDLᵀ factor is updated, not rebuilt |
//! | λ_i | price of a held bound (multiplier, ≥ 0 at the optimum) | [`Saturation::multiplier`] |
//! | J·u − v | unmet output demand | [`TickInfo::unmet`](crate::TickInfo::unmet) |
//!
//! Each iteration solves H_FF·x_F = b_F − H_FW·u_W for the free actuators with the held ones at
//! their bounds. If x leaves the box the step from the current admissible iterate stops at the
//! first bound it meets (the ratio test) and that actuator joins W; otherwise the iterate moves
//! to x and the held bound with the most negative multiplier is released. Every full step lowers
//! the cost strictly, so no working set repeats at a subproblem minimiser and the method ends in
//! finitely many iterations; ties are broken by the lowest index. The LDLᵀ factor of H_FF is
//! updated in O(k²) per change: a deleted row and column is a rank-one update of the trailing
//! block, an appended one a triangular solve.
//!
//! Seven departures from the textbook method cut iterations and work without giving up
//! exactness:
//!
//! - **Projected steps.** While at most two have been taken in a tick, an iteration whose
//!   subproblem answer leaves the box at two or more actuators clamps it into the box and holds
//!   all of them at once, instead of stepping to the first bound met. Such a step need not
//!   descend, which is why those are few. Past two, a step that leaves the box at four or more
//!   is projected too when the clamped point lowers the cost, so that the cost still falls at
//!   every step and no working set repeats. A warm start from an unrelated tick, or a cold
//!   start, then needs far fewer iterations: on the adversarial draws of
//!   `examples/bound_search.rs` no tick reaches the iteration cap (152 of 352 000 did with two).
//! - **Seed pricing.** When a start held two or more violators of the asked command and the
//!   first subproblem answer leaves the box, the held bounds are first priced at that answer
//!   and those priced negative are released, the iterate staying where it is. A violator that
//!   the others' holds pull back into its box (a compensating joint of the paper's arm) would
//!   otherwise push further actuators out, each held and dropped again at an iteration's cost.
//!   In the paper's form, when fewer actuators are free than there are outputs, the seeds are
//!   also priced where the start stands, before any solve (one product each): the free
//!   actuators then cannot cancel the held ones' output residual, so its sign at the start
//!   predicts the sign at the minimiser. A seed priced negative there whose own Newton step
//!   crosses its box is held at the other side instead of released.
//! - **Bulk release.** At a subproblem minimiser every held bound with a negative price is
//!   released together. The step to the larger free set's minimiser still descends (the iterate
//!   lies in that set's affine hull and the cost is convex along the step).
//! - **Zero steps together.** A step blocked at once (the iterate already on the bound the
//!   answer leaves through) holds every free actuator in that position in one iteration, not
//!   one zero step each: after a bulk release, bounds priced one at a time with the others held
//!   often want back together. The iterate does not move and the working set only grows until
//!   the next full step, so the method stays finite.
//! - **Restart.** A warm start whose first subproblem answer leaves the box at two or more
//!   actuators is taken for the working set of an unrelated tick: that one iteration is counted
//!   and the tick starts again from the violators (as [`WarmStart::Violators`] would).
//! - **Jump test.** A J that moved by more than half its size since the last tick (on a sample
//!   of about n entries) starts the tick from the violators at once, without the restart's
//!   wasted iteration.
//! - **Factor reuse.** When J is the previous tick's, to the bit, and the start's free set is
//!   the previous tick's final one (a multirotor's effectiveness between airframe changes, or the
//!   same problem solved again), √Q·J and the factor of H_FF are kept rather than rebuilt.
//!
//! The iterate is admissible at every iteration, so a hit iteration cap
//! ([`TickStatus::IterationLimit`](crate::TickStatus::IterationLimit)) still returns an admissible command: the best found.

use alloc::vec::Vec;
use core::fmt::Debug;

use nalgebra::{allocator::Allocator, DefaultAllocator, Dim, OVector};

use crate::allocator::{Allocates, ControlAllocator, Demand, Draft, Problem, Saturation, Solved};
use crate::bounds::{Bounds, Side};
use crate::checked::{
    column, column_mut, copy_prefix, move_within, out_of_range, push_or_grow, push_within, remove_at, Room,
};
use crate::error::{SetupError, TickError};
use crate::fallible::{try_vec, try_vec_from_slice};
use crate::real::Real;
use crate::weights::Weights;

/// Where a tick's working set starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WarmStart {
    /// The previous tick's final working set (actuators and sides whose bound is finite this
    /// tick), or the violators when the previous tick held nothing (in the target form: when
    /// it was not solved, e.g. the first tick). Consecutive ticks of a
    /// trajectory usually share their working set, so most need one iteration.
    #[default]
    PreviousTick,
    /// Only the actuators whose asked-for command (ideal in the paper's form, preferred in the
    /// target form) lies outside the box, at the side they violate: the Windup Feedback pass's
    /// first held set. ([`crate::Prioritized`] without scaled levels starts such a tick from
    /// its cold start's guess, which begins from them.)
    Violators,
    /// Nothing held but single-point boxes: a cold start.
    Empty,
}

/// Settings of [`ActiveSetWls`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActiveSetSettings<T: Real = f64> {
    max_iterations: Option<usize>,
    kkt_tolerance: T,
    boundary_tolerance: T,
    warm_start: WarmStart,
}

impl<T: Real> Default for ActiveSetSettings<T> {
    fn default() -> Self {
        Self {
            max_iterations: None,
            kkt_tolerance: T::KKT_TOLERANCE,
            boundary_tolerance: T::BOUNDARY_TOLERANCE,
            warm_start: WarmStart::PreviousTick,
        }
    }
}

impl<T: Real> ActiveSetSettings<T> {
    /// The iteration cap (subproblem solves per tick) set with [`Self::with_max_iterations`];
    /// `None` means [`ActiveSetSettings::iteration_bound`] of the tick's size.
    pub fn max_iterations(&self) -> Option<usize> {
        self.max_iterations
    }

    /// The cap a tick with `n` actuators runs under.
    pub fn cap(&self, n: usize) -> usize {
        self.max_iterations.unwrap_or(ActiveSetSettings::iteration_bound(n))
    }

    /// Cap the iterations per tick (≥ 1).
    pub fn with_max_iterations(mut self, max_iterations: usize) -> Result<Self, SetupError> {
        self.max_iterations = Some(SetupError::iteration_cap(max_iterations)?);
        Ok(self)
    }
}

impl ActiveSetSettings {
    /// The iteration bound for `n` actuators, the default cap: no tick takes more subproblem
    /// solves. At the bound the tick returns its best admissible iterate with
    /// [`TickStatus::IterationLimit`](crate::TickStatus::IterationLimit).
    ///
    /// A primal active-set method has no polynomial bound in theory; 3n + 8 is a cap, checked
    /// by the seeded 10⁵-tick soak (`tests/active_set.rs`, sizes up to 12 × 32, warm and cold
    /// starts; worst share 60 %, median tick 1 iteration) and by an adversarial search over
    /// every size the C ABI accepts (`examples/bound_search.rs`, up to 32 × 64: degenerate J,
    /// demands far outside the box, sides that flip, warm starts from unrelated problems;
    /// worst share 86 %). Neither reaches it.
    pub const fn iteration_bound(n: usize) -> usize {
        3 * n + 8
    }
}

crate::settings_accessors!(@[T: Real] ActiveSetSettings<T> {
    /// Relative tolerance on the multipliers: a held bound is released when its multiplier is
    /// below −tolerance · (max|b| + max H_ii · max|u|).
    fn kkt_tolerance -> T;
    /// Set the relative multiplier tolerance (finite, ≥ 0).
    fn with_kkt_tolerance = |t| SetupError::non_negative("kkt_tolerance", t);

    /// How far outside its box (actuator units) a subproblem solution may lie and still count as
    /// inside (round-off); the final clamp removes at most this much.
    fn boundary_tolerance -> T;
    /// Set the boundary tolerance (actuator units, finite, ≥ 0).
    fn with_boundary_tolerance = |t| SetupError::non_negative("boundary_tolerance", t);

    /// Where each tick's working set starts.
    fn warm_start -> WarmStart;
    /// Set the warm-start policy.
    fn with_warm_start;
});

/// The two dense kernels whose cost grows fastest with size, so that a large-size backend (faer)
/// can replace them; everything else in [`ActiveSetWls`] is O(mn + k²) per iteration.
///
/// Matrices are column-major slices.
pub trait DenseKernels<T: Real = f64>: Debug {
    /// Write the lower triangle of A_FᵀA_F + diag(r_F) (k × k) into the leading block of `l`
    /// (leading dimension `ld`), where `a_free` holds the k free columns of A (m × k).
    fn free_block(&mut self, a_free: &[T], m: usize, k: usize, r_free: &[T], l: &mut [T], ld: usize);

    /// Factor the leading k × k block of `l` (leading dimension `ld`, lower triangle read and
    /// written) in place as L·D·Lᵀ: L unit lower triangular in the strict lower triangle, D on
    /// the diagonal; write 1 / D_jj into `inv_d[..k]`. Returns false if the block is not
    /// numerically positive definite. (No square roots: the factor's critical path is one
    /// division per column.)
    fn ldlt(&mut self, l: &mut [T], ld: usize, k: usize, inv_d: &mut [T]) -> bool;

    /// [`DenseKernels::free_block`] for the columns `free` of A (m × n, column-major) and the
    /// entries `free` of r: by default they are gathered into the scratch `a_free` (m × n) and
    /// `r_free` (n) first; [`PlainKernels`] reads them in place.
    // Twin of `gathered_free_block` and `PlainKernels::free_block_of` below (the parameter list):
    // kept apart because Rust has each implementation restate the trait's signature, and both
    // this default and the override call the free function.
    #[allow(clippy::too_many_arguments)]
    fn free_block_of(
        &mut self,
        a: &[T],
        m: usize,
        free: &[usize],
        r: &[T],
        scratch: (&mut [T], &mut [T]),
        l: &mut [T],
        ld: usize,
    ) {
        gathered_free_block(self, a, m, free, r, scratch, l, ld);
    }
}

/// [`DenseKernels::free_block_of`] by gathering the free columns of A and entries of r into
/// `scratch`, then [`DenseKernels::free_block`].
#[allow(clippy::too_many_arguments)]
fn gathered_free_block<T: Real, K: DenseKernels<T> + ?Sized>(
    kernels: &mut K,
    a: &[T],
    m: usize,
    free: &[usize],
    r: &[T],
    scratch: (&mut [T], &mut [T]),
    l: &mut [T],
    ld: usize,
) {
    let (a_free, r_free) = scratch;
    let k = free.len();
    for ((t, &i), r_free) in free.iter().enumerate().zip(r_free.iter_mut()) {
        let (Some(dst), Some(src), Some(&ri)) = (column_mut(a_free, t, m), column(a, i, m), r.get(i)) else {
            return out_of_range(());
        };
        dst.copy_from_slice(src);
        *r_free = ri;
    }
    let (Some(a_free), Some(r_free)) = (a_free.get(..m * k), r_free.get(..k)) else {
        return out_of_range(());
    };
    kernels.free_block(a_free, m, k, r_free, l, ld);
}

/// `$f::<K>$args` for a run-time `$k` among the listed sizes (compile-time loop bounds, which
/// unroll), else the further arms: the one dispatch behind [`small_sizes!`] and [`mid_sizes!`].
macro_rules! const_sizes {
    ($k:expr, $f:ident::<_> $args:tt, [$($n:literal)*], $($pat:pat => $e:expr),*) => {
        match $k {
            $($n => $f::<_, $n> $args,)*
            $($pat => $e),*
        }
    };
    ($k:expr, $f:ident $args:tt, [$($n:literal)*], $($pat:pat => $e:expr),*) => {
        match $k {
            $($n => $f::<$n> $args,)*
            $($pat => $e),*
        }
    };
}

/// `$f::<K>($args)` for a run-time `$k` of 1 to 8, `$zero` for 0 and `$other` beyond 8.
macro_rules! small_sizes {
    ($k:expr, $f:ident::<_> $args:tt, $zero:expr, $other:expr) => {
        $crate::active_set::const_sizes!($k, $f::<_> $args, [1 2 3 4 5 6 7 8], 0 => $zero, _ => $other)
    };
    ($k:expr, $f:ident $args:tt, $zero:expr, $other:expr) => {
        $crate::active_set::const_sizes!($k, $f $args, [1 2 3 4 5 6 7 8], 0 => $zero, _ => $other)
    };
}

// (`small_sizes!` is reached through `compact_sizes!`, which --cfg windup_compact empties.)
#[cfg_attr(windup_compact, allow(unused_imports))]
pub(crate) use {const_sizes, small_sizes};

/// [`small_sizes!`] for the kernels a flash-bound build can do without (the factor's, by the
/// free block's size k, and the cold ones): with the `compact` feature every size takes the
/// run-time-size loops (the same bits, less code).
#[cfg(not(windup_compact))]
macro_rules! compact_sizes {
    ($k:expr, $f:ident::<_> $args:tt, $zero:expr, $other:expr) => {
        $crate::active_set::small_sizes!($k, $f::<_> $args, $zero, $other)
    };
    ($k:expr, $f:ident $args:tt, $zero:expr, $other:expr) => {
        $crate::active_set::small_sizes!($k, $f $args, $zero, $other)
    };
}

#[cfg(windup_compact)]
macro_rules! compact_sizes {
    ($k:expr, $f:ident::<_> $args:tt, $zero:expr, $other:expr) => {
        match $k {
            0 => $zero,
            _ => $other,
        }
    };
    ($k:expr, $f:ident $args:tt, $zero:expr, $other:expr) => {
        match $k {
            0 => $zero,
            _ => $other,
        }
    };
}

/// [`small_sizes!`]'s next range, 9 to 16, for the factor's kernels: a 6 × 12 tick holds about
/// three bounds, so its free block is 9 to 12 actuators.
#[cfg(not(windup_compact))]
macro_rules! mid_sizes {
    ($k:expr, $f:ident::<_> $args:tt, $other:expr) => {
        $crate::active_set::const_sizes!($k, $f::<_> $args, [9 10 11 12 13 14 15 16], _ => $other)
    };
    ($k:expr, $f:ident $args:tt, $other:expr) => {
        $crate::active_set::const_sizes!($k, $f $args, [9 10 11 12 13 14 15 16], _ => $other)
    };
}

/// With `--cfg windup_compact` (flash-bound firmware: `firmware/.cargo/config.toml`) sizes 9 to 16 take the run-time-size
/// loops, which give the same bits: only the code for them goes.
#[cfg(windup_compact)]
macro_rules! mid_sizes {
    ($k:expr, $f:ident::<_> $args:tt, $other:expr) => {
        $other
    };
    ($k:expr, $f:ident $args:tt, $other:expr) => {
        $other
    };
}

/// Plain loops, written so that the compiler vectorises the inner ones; the right choice up to
/// a few dozen actuators.
#[derive(Debug, Clone, Copy, Default)]
pub struct PlainKernels;

impl<T: Real> DenseKernels<T> for PlainKernels {
    #[inline]
    fn free_block(&mut self, a_free: &[T], m: usize, k: usize, r_free: &[T], l: &mut [T], ld: usize) {
        compact_sizes!(k, free_block_k::<_>(a_free, m, r_free, l, ld), {}, {
            let col = |c: usize| column(a_free, c, m).unwrap_or_else(|| out_of_range(&a_free[..0]));
            for (c, &rc) in r_free.iter().enumerate().take(k) {
                let Some(lc) = column_mut(l, c, ld).and_then(|l| l.get_mut(..k)) else {
                    return out_of_range(());
                };
                for (r, lr) in lc.iter_mut().enumerate().skip(c) {
                    *lr = dot(col(r), col(c));
                }
                if let Some(d) = lc.get_mut(c) {
                    *d += rc;
                }
            }
        })
    }

    #[inline]
    fn ldlt(&mut self, l: &mut [T], ld: usize, k: usize, inv_d: &mut [T]) -> bool {
        // Small blocks get loop nests of constant bounds, which the compiler unrolls.
        compact_sizes!(k, ldlt_k::<_>(l, ld, inv_d), true, ldlt_mid(l, ld, k, inv_d))
    }

    // Twin of the trait's `free_block_of` above (the signature): see there.
    #[inline]
    fn free_block_of(
        &mut self,
        a: &[T],
        m: usize,
        free: &[usize],
        r: &[T],
        scratch: (&mut [T], &mut [T]),
        l: &mut [T],
        ld: usize,
    ) {
        compact_sizes!(free.len(), free_block_of_k::<_>(a, m, free, r, l, ld), {}, {
            // Up to 16 outputs the columns are read in place with a constant length; beyond,
            // contiguous copies make the O(m·k²) products cheaper than indexing scattered ones
            // (measured at 12 × 32, 2 % fewer instructions, before 12 outputs had constant sizes).
            small_sizes!(m, free_block_of_m::<_>(a, free, r, l, ld), {}, {
                mid_sizes!(m, free_block_of_m::<_>(a, free, r, l, ld), {
                    gathered_free_block(self, a, m, free, r, scratch, l, ld)
                })
            })
        })
    }
}

/// [`PlainKernels::free_block_of`] for K free columns known at compile time.
#[inline(always)]
// Unused with --cfg windup_compact, whose kernels take the run-time-size loops.
#[cfg_attr(windup_compact, allow(dead_code))]
fn free_block_of_k<T: Real, const K: usize>(a: &[T], m: usize, free: &[usize], r: &[T], l: &mut [T], ld: usize) {
    let free: &[usize; K] = free.try_into().expect("K free columns");
    let col = |i: usize| &a[i * m..(i + 1) * m];
    for c in 0..K {
        let ac = col(free[c]);
        for row in c..K {
            l[row + c * ld] = dot(col(free[row]), ac);
        }
        l[c + c * ld] += r[free[c]];
    }
}

/// [`PlainKernels::free_block_of`] for M outputs known at compile time and any number of free
/// columns: one dispatch on M for the whole block, not one per product.
#[inline(never)]
fn free_block_of_m<T: Real, const M: usize>(a: &[T], free: &[usize], r: &[T], l: &mut [T], ld: usize) {
    let cols = a.as_chunks::<M>().0;
    for (c, &i) in free.iter().enumerate() {
        // (A miss skips the column rather than reading a stand-in: a reference that may point
        // elsewhere than A costs the products their speed.)
        let (Some(ac), Some(&ri)) = (cols.get(i), r.get(i)) else {
            out_of_range(());
            continue;
        };
        for (row, &j) in free.iter().enumerate().skip(c) {
            if let (Some(aj), Some(x)) = (cols.get(j), l.get_mut(row + c * ld)) {
                *x = dot_k::<_, M>(aj, ac);
            }
        }
        if let Some(x) = l.get_mut(c + c * ld) {
            *x += ri;
        }
    }
}

/// Whether an LDLᵀ pivot is usable: finite and > 0 (false for NaN).
#[inline(always)]
fn positive_pivot<T: Real>(d: T) -> bool {
    d > T::ZERO && d < T::INFINITY
}

/// 1 / D_jj of the factor's j-th pivot, also stored in `inv_d[j]`; `None` unless the pivot is
/// finite and > 0 (the block is not numerically positive definite).
#[inline(always)]
fn pivot_inverse<T: Real>(l: &[T], ld: usize, j: usize, inv_d: &mut [T]) -> Option<T> {
    let (Some(&d), Some(inv_dj)) = (l.get(j + j * ld), inv_d.get_mut(j)) else {
        return out_of_range(None);
    };
    if !positive_pivot(d) {
        return None;
    }
    let inv = T::ONE / d;
    *inv_dj = inv;
    Some(inv)
}

/// The factor beyond the small sizes, out of line like [`ldlt_solve_mid`].
#[inline(never)]
fn ldlt_mid<T: Real>(l: &mut [T], ld: usize, k: usize, inv_d: &mut [T]) -> bool {
    mid_sizes!(k, ldlt_k::<_>(l, ld, inv_d), ldlt_blocked(l, ld, k, inv_d))
}

/// The same factor for a size known only at run time, on column slices so that the inner
/// loops vectorise.
fn ldlt_blocked<T: Real>(l: &mut [T], ld: usize, k: usize, inv_d: &mut [T]) -> bool {
    for j in 0..k {
        let Some(inv) = pivot_inverse(l, ld, j, inv_d) else {
            return false;
        };
        for c in j + 1..k {
            // Column j (rows c..k) from the head, column c from the tail.
            let Some((head, tail)) = l.split_at_mut_checked(c * ld) else {
                return out_of_range(false);
            };
            let (Some(src), Some(dst)) = (head.get(c + j * ld..k + j * ld), tail.get_mut(c..k)) else {
                return out_of_range(false);
            };
            let Some(&f) = src.first() else {
                return out_of_range(false);
            };
            let f = f * inv;
            for (dst, t) in dst.iter_mut().zip(src) {
                *dst -= *t * f;
            }
        }
        for v in l.get_mut(j + 1 + j * ld..k + j * ld).unwrap_or_default() {
            *v *= inv;
        }
    }
    true
}

/// The lower triangle of A_FᵀA_F + R_F, K as for [`ldlt_k`].
#[inline(always)]
// Unused with --cfg windup_compact, whose kernels take the run-time-size loops.
#[cfg_attr(windup_compact, allow(dead_code))]
fn free_block_k<T: Real, const K: usize>(a_free: &[T], m: usize, r_free: &[T], l: &mut [T], ld: usize) {
    let k = K;
    for c in 0..k {
        let ac = &a_free[c * m..(c + 1) * m];
        for r in c..k {
            l[r + c * ld] = dot(&a_free[r * m..(r + 1) * m], ac);
        }
        l[c + c * ld] += r_free[c];
    }
}

/// Right-looking LDLᵀ of the leading K × K block (leading dimension `ld`), K known at compile
/// time so that the loop nest unrolls.
// Index loops over constant ranges: they unroll into straight-line code (the iterator form
// measured 1 % more instructions per tick).
#[allow(clippy::needless_range_loop)]
#[inline(always)]
// Unused with --cfg windup_compact, whose kernels take the run-time-size loops.
#[cfg_attr(windup_compact, allow(dead_code))]
fn ldlt_k<T: Real, const K: usize>(l: &mut [T], ld: usize, inv_d: &mut [T]) -> bool {
    // The block is factored in a local copy: constant indices, no bounds checks in the nest.
    let mut b = [[T::ZERO; K]; K];
    for (c, col) in b.iter_mut().enumerate() {
        if K > 8 {
            // Only the lower triangle: the upper one stays zero (see the update below).
            col[c..].copy_from_slice(&l[c * ld + c..c * ld + K]);
        } else {
            col.copy_from_slice(&l[c * ld..c * ld + K]);
        }
    }
    let mut inv = [T::ZERO; K];
    for j in 0..K {
        let d = b[j][j];
        if !positive_pivot(d) {
            return false;
        }
        inv[j] = T::ONE / d;
        // A_rc −= t_r·t_c / d with t the unscaled column j; then scale it to L's column.
        for c in j + 1..K {
            let f = b[j][c] * inv[j];
            if K > 8 {
                // Whole columns: a loop of constant length, at the price of updating the upper
                // triangle (zero in the copy, never read into the lower one nor copied back).
                // 6 × 12 cold: 5 % fewer instructions per tick; below 9 the triangle's own
                // loops unroll and are cheaper.
                for r in 0..K {
                    b[c][r] -= b[j][r] * f;
                }
            } else {
                for r in c..K {
                    b[c][r] -= b[j][r] * f;
                }
            }
        }
        for r in j + 1..K {
            b[j][r] *= inv[j];
        }
    }
    for (c, col) in b.iter().enumerate() {
        l[c * ld + c..c * ld + K].copy_from_slice(&col[c..]);
    }
    inv_d[..K].copy_from_slice(&inv);
    true
}

/// Solve L·D·Lᵀ·x = x in place for the leading k entries (unit L below the diagonal of `l`,
/// leading dimension `ld`, 1/D in `inv`), K as for [`ldlt_k`].
#[inline(always)]
fn ldlt_solve_k<T: Real, const K: usize>(l: &[T], ld: usize, inv: &[T], x: &mut [T]) {
    // (A miss returns rather than reading a stand-in column: a reference that may point
    // elsewhere than the factor costs the loops their speed.)
    let col = |c: usize| l.get(c * ld..).and_then(|l| l.first_chunk::<K>());
    let (Some(x), Some(inv)) = (x.first_chunk_mut::<K>(), inv.first_chunk::<K>()) else {
        return out_of_range(());
    };
    let mut y = *x;
    for c in 0..K {
        let Some(lc) = col(c) else {
            return out_of_range(());
        };
        let yc = y[c];
        for r in c + 1..K {
            y[r] -= lc[r] * yc;
        }
    }
    for c in 0..K {
        y[c] *= inv[c];
    }
    for c in (0..K).rev() {
        let Some(lc) = col(c) else {
            return out_of_range(());
        };
        let mut d = T::ZERO;
        for r in c + 1..K {
            d += lc[r] * y[r];
        }
        y[c] -= d;
    }
    *x = y;
}

pub(crate) fn ldlt_solve<T: Real>(l: &[T], ld: usize, k: usize, inv: &[T], x: &mut [T]) {
    small_sizes!(
        k,
        ldlt_solve_k::<_>(l, ld, inv, x),
        {},
        ldlt_solve_mid(l, ld, k, inv, x)
    )
}

/// [`ldlt_solve`] beyond the small sizes, out of line so that the small ones' code stays as
/// compact as before.
#[inline(never)]
fn ldlt_solve_mid<T: Real>(l: &[T], ld: usize, k: usize, inv: &[T], x: &mut [T]) {
    mid_sizes!(k, ldlt_solve_k::<_>(l, ld, inv, x), {
        // Run-time size: column slices, so that the inner loops vectorise.
        let Some(x) = x.get_mut(..k) else {
            return out_of_range(());
        };
        let below = |c: usize| {
            l.get(c + 1 + c * ld..k + c * ld)
                .unwrap_or_else(|| out_of_range(&l[..0]))
        };
        for c in 0..k {
            let Some((xc, rest)) = x.get_mut(c..).and_then(|x| x.split_first_mut()) else {
                return out_of_range(());
            };
            for (xr, lr) in rest.iter_mut().zip(below(c)) {
                *xr -= *lr * *xc;
            }
        }
        for (xc, &ic) in x.iter_mut().zip(inv) {
            *xc *= ic;
        }
        for c in (0..k).rev() {
            let Some((xc, rest)) = x.get_mut(c..).and_then(|x| x.split_first_mut()) else {
                return out_of_range(());
            };
            *xc -= dot(below(c), rest);
        }
    })
}

/// What a tick returns past an `out_of_range` miss (see [`crate::checked`]).
const BUG: TickError = TickError::Internal {
    allocator: "active-set",
};

/// max as one instruction, for the scales of validated data: `f64::max` also orders NaN, which
/// such data never holds (an overflow is +inf, which this keeps).
#[inline(always)]
fn fmax<T: Real>(a: T, b: T) -> T {
    if a > b {
        a
    } else {
        b
    }
}

/// Whether `a` and `b` hold the same bits (unlike `==`, +0 and −0 differ, which only costs a
/// redundant refactor, and a NaN equals itself, which validated input never holds): the first
/// entry alone, which settles a J that moved, then one pass without an early exit, which
/// vectorises.
#[inline(always)]
pub(crate) fn same_bits<T: Real>(a: &[T], b: &[T]) -> bool {
    let bits = |x: Option<&T>| x.map(|x| x.bits());
    a.len() == b.len()
        && bits(a.first()) == bits(b.first())
        && a.iter().zip(b).fold(0, |acc, (x, y)| acc | (x.bits() ^ y.bits())) == 0
}

/// aᵀb of two slices of the same length.
#[inline(always)]
pub(crate) fn dot<T: Real>(a: &[T], b: &[T]) -> T {
    // Lengths up to 8 (the outputs of most plants) get constant trip counts, which unroll; the
    // match folds away wherever the length is a compile-time size.
    small_sizes!(a.len(), dot_k::<_>(a, b), T::ZERO, dot_any(a, b))
}

/// y += a·x over y's entries (x at least as long), sizes up to 8 unrolled as for [`dot`].
#[inline(always)]
pub(crate) fn axpy<T: Real>(y: &mut [T], x: &[T], a: T) {
    small_sizes!(y.len(), axpy_k::<_>(y, x, a), {}, {
        for (y, &x) in y.iter_mut().zip(x) {
            *y += x * a;
        }
    })
}

#[inline(always)]
fn axpy_k<T: Real, const M: usize>(y: &mut [T], x: &[T], a: T) {
    let (Some(y), Some(x)) = (y.first_chunk_mut::<M>(), x.first_chunk::<M>()) else {
        return out_of_range(());
    };
    for r in 0..M {
        y[r] += x[r] * a;
    }
}

/// [`dot`] of the first M entries, summed in the same order as [`dot_any`].
#[inline(always)]
pub(crate) fn dot_k<T: Real, const M: usize>(a: &[T], b: &[T]) -> T {
    let (Some(a), Some(b)) = (a.first_chunk::<M>(), b.first_chunk::<M>()) else {
        return out_of_range(T::ZERO);
    };
    let mut s = -T::ZERO;
    for r in 0..M {
        s += a[r] * b[r];
    }
    s
}

#[inline(always)]
pub(crate) fn dot_any<T: Real>(a: &[T], b: &[T]) -> T {
    a.iter().zip(b).map(|(&x, &y)| x * y).sum()
}

/// [`ActiveSetWls::append_to_factor`]'s new row for M outputs known at compile time: column i
/// stays in registers for the k products (see [`append_row`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
// Unused with --cfg windup_compact, whose kernels take the run-time-size loops.
#[cfg_attr(windup_compact, allow(dead_code))]
fn append_row_k<T: Real, const M: usize>(
    a: &[T],
    i: usize,
    ri: T,
    free: &[usize],
    l: &mut [T],
    n: usize,
    x: &mut [T],
    inv_diag: &[T],
) -> T {
    let cols = a.as_chunks::<M>().0;
    let Some(ai) = cols.get(i) else {
        return out_of_range(T::NAN);
    };
    append_row(free, l, n, x, inv_diag, dot_k::<_, M>(ai, ai) + ri, |j| {
        match cols.get(j) {
            Some(aj) => dot_k::<_, M>(aj, ai),
            None => out_of_range(T::ZERO),
        }
    })
}

/// [`append_row_k`] for any number of outputs.
#[allow(clippy::too_many_arguments)]
fn append_row_any<T: Real>(
    a: &[T],
    m: usize,
    i: usize,
    ri: T,
    free: &[usize],
    l: &mut [T],
    n: usize,
    x: &mut [T],
    inv_diag: &[T],
) -> T {
    let col = |j: usize| column(a, j, m).unwrap_or_else(|| out_of_range(&a[..0]));
    append_row(free, l, n, x, inv_diag, dot(col(i), col(i)) + ri, |j| {
        dot(col(j), col(i))
    })
}

/// Solve L·z = A_Fᵀa_i (unit L, `product(j)` = a_jᵀa_i), write ℓ = D⁻¹z into row k of the
/// factor (z kept in `x`) and return the pivot H_ii − zᵀℓ, `h_ii` = a_iᵀa_i + r_i.
#[inline(always)]
fn append_row<T: Real>(
    free: &[usize],
    l: &mut [T],
    n: usize,
    x: &mut [T],
    inv_diag: &[T],
    h_ii: T,
    product: impl Fn(usize) -> T,
) -> T {
    let k = free.len();
    let (Some(x), Some(inv_diag)) = (x.get_mut(..k), inv_diag.get(..k)) else {
        return out_of_range(T::NAN);
    };
    let mut d = h_ii;
    for r in 0..k {
        let mut acc = product(free[r]);
        for (c, &xc) in x.iter().enumerate().take(r) {
            acc -= l.get(r + c * n).copied().unwrap_or_else(|| out_of_range(T::ZERO)) * xc;
        }
        x[r] = acc;
        let lr = acc * inv_diag[r];
        if let Some(l) = l.get_mut(k + r * n) {
            *l = lr;
        }
        d -= acc * lr;
    }
    d
}

/// [`ActiveSetWls::weigh`]'s pass for M outputs known at compile time: the output axis lives in
/// registers, so each column is M products and, in the paper's form, M multiply-adds into √Q·v
/// (the same operations in the same order as [`weigh_any`], so the same bits).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn weigh_k<T: Real, const M: usize>(
    jacobian: &[T],
    sq: &[T],
    q: Option<&[T]>,
    a: &mut [T],
    j_prev: &mut [T],
    sv: &mut [T],
    n: usize,
) -> T {
    let (Some(sq), Some(sv)) = (sq.first_chunk::<M>(), sv.first_chunk_mut::<M>()) else {
        return out_of_range(T::ZERO);
    };
    let mut acc = [T::ZERO; M];
    let mut colmax = T::ZERO;
    // Columns as arrays: no bounds check per column.
    let (Some(src_cols), Some(a_cols)) = (
        jacobian.as_chunks::<M>().0.get(..n),
        a.as_chunks_mut::<M>().0.get_mut(..n),
    ) else {
        return out_of_range(T::ZERO);
    };
    for (c, (src, dst)) in src_cols.iter().zip(a_cols.iter_mut()).enumerate() {
        let mut col = [T::ZERO; M];
        let mut norm = T::ZERO;
        for r in 0..M {
            col[r] = sq[r] * src[r];
            norm += col[r] * col[r];
        }
        colmax = fmax(colmax, norm);
        if let Some(q) = q {
            let qc = q.get(c).copied().unwrap_or_else(|| out_of_range(T::ZERO));
            for r in 0..M {
                acc[r] += col[r] * qc;
            }
        }
        *dst = col;
    }
    copy_prefix(j_prev, jacobian);
    if q.is_some() {
        *sv = acc;
    }
    colmax
}

/// [`weigh_k`] for any number of outputs.
#[allow(clippy::too_many_arguments)]
fn weigh_any<T: Real>(
    jacobian: &[T],
    sq: &[T],
    q: Option<&[T]>,
    a: &mut [T],
    j_prev: &mut [T],
    sv: &mut [T],
    m: usize,
    n: usize,
) -> T {
    copy_prefix(j_prev, jacobian);
    if q.is_some() {
        sv.fill(T::ZERO);
    }
    let mut colmax = T::ZERO;
    // Column slices by index, not `chunks_exact(m)`, which refuses m = 0.
    for c in 0..n {
        let (Some(col), Some(src)) = (column_mut(a, c, m), column(jacobian, c, m)) else {
            return out_of_range(colmax);
        };
        let mut norm = T::ZERO;
        for ((dst, &j), &s) in col.iter_mut().zip(src).zip(sq) {
            *dst = s * j;
            norm += *dst * *dst;
        }
        colmax = fmax(colmax, norm);
        if let Some(&qc) = q.and_then(|q| q.get(c)) {
            for (s, &a) in sv.iter_mut().zip(col.iter()) {
                *s += a * qc;
            }
        }
    }
    colmax
}

/// Whether J moved by more than [`J_JUMP`] of its size since `j_prev`, on a sample: the entries
/// at every (m + 1)-th place of the column-major array, a diagonal that wraps into the next rows
/// (about n entries of different rows and columns).
#[inline(always)]
fn jumped<T: Real>(jacobian: &[T], sample: &[T], m: usize) -> bool {
    let (mut moved, mut size) = (T::ZERO, T::ZERO);
    for (&now, &before) in jacobian.iter().step_by(m.saturating_add(1)).zip(sample) {
        moved += (now - before) * (now - before);
        size += now * now;
    }
    moved > T::lit(J_JUMP * J_JUMP) * size
}

/// J's entries on the jump test's sample (see [`jumped`]) into `sample`.
fn take_sample<T: Real>(jacobian: &[T], sample: &mut [T], m: usize) {
    for (s, &j) in sample.iter_mut().zip(jacobian.iter().step_by(m.saturating_add(1))) {
        *s = j;
    }
}

/// The subproblem's right-hand side x_F = A_Fᵀ(√Q v − A_W·u_W) + R_F·u_p,F (factor order) with M
/// outputs known at compile time: the output vector stays in registers (the same operations in
/// the same order as the run-time-size loop in [`ActiveSetWls::solve_subproblem`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn subproblem_rhs_k<T: Real, const M: usize>(
    a: &[T],
    sv: &[T],
    working: &[usize],
    u: &[T],
    free: &[usize],
    r: &[T],
    anchor: &[T],
    x: &mut [T],
) {
    // Columns as arrays: one bounds check per column, none per entry.
    let cols = a.as_chunks::<M>().0;
    let Some(&sv) = sv.first_chunk::<M>() else {
        return out_of_range(());
    };
    let mut e = sv;
    for &j in working {
        let (Some(&uj), Some(col)) = (u.get(j), cols.get(j)) else {
            return out_of_range(());
        };
        if uj != T::ZERO {
            for r in 0..M {
                e[r] -= col[r] * uj;
            }
        }
    }
    for (x, &i) in x.iter_mut().zip(free) {
        let (Some(col), Some(&ri), Some(&pi)) = (cols.get(i), r.get(i), anchor.get(i)) else {
            return out_of_range(());
        };
        *x = dot_k::<_, M>(col, &e) + ri * pi;
    }
}

/// Whether a seed held as `state[i]` with gradient g at the start stays held: its price
/// (g at a lower bound, −g at an upper one) is not negative; a single-point box always stays.
/// A seed priced negative is released (marked free), unless the Newton step of its own
/// coordinate, −g / h with h = ‖a_i‖² + R_i (`curvature`), crosses its box: then it is held at
/// the other side, where it stays admissible (a compensating joint in a narrow rate box).
#[inline(always)]
fn keeps_seed<T: Real>(
    state: &mut [Held],
    u: &mut [T],
    (lo, hi): (&[T], &[T]),
    i: usize,
    g: T,
    curvature: impl Fn() -> T,
) -> bool {
    let (Some(state), Some(u), Some(&lo), Some(&hi)) = (state.get_mut(i), u.get_mut(i), lo.get(i), hi.get(i)) else {
        return out_of_range(true);
    };
    let price = match *state {
        Held::Lower => g,
        Held::Upper => -g,
        _ => return true,
    };
    if price >= T::ZERO {
        return true;
    }
    let to = *u - g / curvature();
    if *state == Held::Upper && to < lo {
        (*state, *u) = (Held::Lower, lo);
        return true;
    }
    if *state == Held::Lower && to > hi {
        (*state, *u) = (Held::Upper, hi);
        return true;
    }
    *state = Held::Free;
    false
}

/// [`ActiveSetWls::price_seeds_at_start`] for M outputs known at compile time: the start's
/// residual e = Σ_W a_i·(u_i − q_i) in registers, then each held bound's price a_iᵀe; the held
/// bounds kept are compacted to the front of `working`, their number returned.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
// Unused with --cfg windup_compact, whose kernels take the run-time-size loops.
#[cfg_attr(windup_compact, allow(dead_code))]
fn release_seeds_k<T: Real, const M: usize>(
    a: &[T],
    r: &[T],
    working: &mut [usize],
    u: &mut [T],
    q: &[T],
    bounds: (&[T], &[T]),
    state: &mut [Held],
) -> usize {
    let cols = a.as_chunks::<M>().0;
    let mut e = [T::ZERO; M];
    for &i in working.iter() {
        let (Some(&ui), Some(&qi), Some(col)) = (u.get(i), q.get(i), cols.get(i)) else {
            return out_of_range(working.len());
        };
        let d = ui - qi;
        for r in 0..M {
            e[r] += col[r] * d;
        }
    }
    // A seed moved to its other side leaves e as it was: the later seeds are priced at the
    // start either way (a guess the iterations correct).
    retain_seeds(working, |i| {
        let (Some(col), Some(&ri)) = (cols.get(i), r.get(i)) else {
            return out_of_range(true);
        };
        let g = dot_k::<_, M>(col, &e);
        keeps_seed(state, u, bounds, i, g, || dot_k::<_, M>(col, col) + ri)
    })
}

/// Keep the seeds `keep` accepts, in order, at the front of `working`; returns how many.
#[inline(always)]
fn retain_seeds(working: &mut [usize], mut keep: impl FnMut(usize) -> bool) -> usize {
    let mut kept = 0;
    for p in 0..working.len() {
        let i = working[p];
        if keep(i) {
            // kept ≤ p < working.len()
            if let Some(slot) = working.get_mut(kept) {
                *slot = i;
            }
            kept += 1;
        }
    }
    kept
}

/// e = A·u − √Q v with M outputs known at compile time (e in registers; the same operations in
/// the same order as [`residual_any`]).
#[inline(always)]
fn residual_k<T: Real, const M: usize>(a: &[T], u: &[T], sv: &[T], e: &mut [T]) {
    let (Some(sv), Some(e)) = (sv.first_chunk::<M>(), e.first_chunk_mut::<M>()) else {
        return out_of_range(());
    };
    let mut acc = [T::ZERO; M];
    for r in 0..M {
        acc[r] = -sv[r];
    }
    for (col, &uc) in a.as_chunks::<M>().0.iter().zip(u) {
        for r in 0..M {
            acc[r] += col[r] * uc;
        }
    }
    *e = acc;
}

/// [`residual_k`] for any number of outputs.
fn residual_any<T: Real>(a: &[T], u: &[T], sv: &[T], e: &mut [T]) {
    let m = e.len();
    for (e, &s) in e.iter_mut().zip(sv) {
        *e = -s;
    }
    for (c, &uc) in u.iter().enumerate() {
        for (e, &a) in e
            .iter_mut()
            .zip(column(a, c, m).unwrap_or_else(|| out_of_range(&a[..0])))
        {
            *e += a * uc;
        }
    }
}

/// How many projected steps a tick may take whether or not they lower the cost (see the
/// [module docs](self)); later ones must lower it.
const PROJECTED_STEPS: usize = 2;

/// A projected step past [`PROJECTED_STEPS`] is priced only when the answer leaves the box at
/// this many actuators: with two or three the ratio test's single steps cost little, and pricing
/// every such step cost the soak's mean tick 6 % (4: 2.6 %).
const PRICED_PROJECTION_MISSES: usize = 4;

/// A warm start whose first subproblem leaves the box on this many actuators or more is taken
/// for a previous tick unrelated to this one, and the tick restarts from the violators. Along
/// the paper's arm trajectory no tick meets it (1.08 iterations either way); on unrelated random
/// problems it cuts 6 × 6, 6 × 12 and 12 × 32 from 5.6, 10.0 and 28.3 iterations to 3.5, 3.6 and
/// 4.9. One miss is too few: the arm's trajectory then restarts needlessly (1.15).
const RESTART_MISSES: usize = 2;

/// A J that moved by more than this share of its size since the last tick (on a sample of one
/// entry per column) starts the tick cold, from the violators: the last working set belongs to
/// an unrelated problem. Along the paper's arm trajectory J moves by at most a few per cent a
/// tick; between unrelated random problems by about 1.0–1.9. The sample costs about n
/// instructions per tick; the restart above would catch the same ticks one iteration later.
const J_JUMP: f64 = 0.5;

/// A start that seeded at least this many violators has its seeds priced where it stands (see
/// [`ActiveSetWls::price_seeds_at_start`]) and at the first subproblem answer when that answer
/// leaves the box (see [`ActiveSetWls::release_wrong_seeds`]). Along the paper's arm ticks,
/// started cold, the second alone released a wrong seed on 22 of the 23 ticks it ran on
/// (3.29 → 2.19 iterations, 6.21 k → 5.00 k instructions); the first takes them to 1.44
/// iterations and 4.17 k. A lone seed is rarely wrong: pricing it too cost the random 6 × 6
/// family 173 instructions a tick (one release in ten).
const SEEDS_TO_PRICE: usize = 2;

/// Where an actuator stands in the working set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Held {
    Free,
    Lower,
    Upper,
    /// Its box is a single point: held for good.
    Pinned,
}

/// Which problem form a tick was given.
#[derive(Clone, Copy)]
enum Form<'a, T> {
    /// The paper's: the ideal command q (v = J·q, u_p = clamp(q)).
    Ideal(&'a [T]),
    /// The control-allocation form: desired output v and preferred command u_p.
    Target { target: &'a [T], preferred: &'a [T] },
}

impl<T> Form<'_, T> {
    /// The command asked for: ideal q or preferred u_p.
    fn asked(&self) -> &[T] {
        match self {
            Form::Ideal(q) => q,
            Form::Target { preferred, .. } => preferred,
        }
    }
}

/// The exact minimiser of PI(u) over the box, by a warm-started primal active-set method on the
/// reduced normal equations (see the [module docs](self)). Allocation-free per tick on every
/// size once built; accepts both forms of [`Problem`] (the paper's ideal command and the
/// control-allocation form).
///
/// It never forms the full H = JᵀQJ + R: the free block H_FF is built from the free columns of
/// A = √Q·J, the right-hand side as A_Fᵀ(√Q·v − A_W·u_W) + R_F·u_p, and each gradient from the
/// output residual A·u − √Q·v.
///
/// ```
/// use windup_core::{ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, Limit,
///                   Problem, Weights};
/// use windup_core::nalgebra::{SMatrix, SVector, U3};
///
/// let j = SMatrix::<f64, 2, 3>::new(1.0, 1.0, 0.0,
///                                    0.0, 0.0, 1.0);
/// let weights = Weights::new(SVector::from([1.0, 1.0]), SVector::from([0.1, 0.1, 0.1])).unwrap();
/// let bounds = Bounds::from_bounds(SVector::from([-10.0, -10.0, -10.0]), SVector::from([1.0, 10.0, 10.0]),
///                                  Limit::Position).unwrap();
/// let mut solver = ActiveSetWls::new(weights, ActiveSetSettings::default());
/// let mut out = Allocation::new(U3);
/// let q = SVector::from([3.0, 0.0, 0.0]);
/// solver.allocate(&Problem::ideal(&j, &q, &bounds), &mut out).unwrap();
/// assert_eq!(out.command[0], 1.0);                 // held at its upper bound
/// assert!((out.command[1] - 20.0 / 11.0).abs() < 1e-12); // actuator 1 takes over
/// assert!(out.info.saturations[0].multiplier.unwrap() > 0.0); // the bound has a price
/// ```
#[derive(Debug, Clone)]
pub struct ActiveSetWls<M: Dim, N: Dim, K = PlainKernels, T: Real = f64>
where
    DefaultAllocator: Allocator<M> + Allocator<N>,
{
    weights: Weights<M, N, T>,
    /// √Q per output row as this solver weighs J: the weights' own, unless the prioritised
    /// allocator's start guess scaled them by level (see [`ActiveSetWls::scale_output_rows`]).
    sqrt_q: Vec<T>,
    settings: ActiveSetSettings<T>,
    kernels: K,
    /// m and n for `Dyn` sizes (for `Const` sizes [`Self::m`] and [`Self::n`] are constants, so
    /// the loops over them unroll).
    m_len: usize,
    n_len: usize,
    /// √Q·J (m × n, column-major).
    a: Vec<T>,
    /// The free columns of A in factor order, gathered for the kernel (m × k).
    a_free: Vec<T>,
    /// R of the free actuators in factor order.
    r_free: Vec<T>,
    /// √Q·v (m).
    sv: Vec<T>,
    /// An m-vector of scratch: √Q·v − A_W·u_W, or the residual A·u − √Q·v.
    out_scratch: Vec<T>,
    /// The R anchor u_p (clamp(q) in the paper's form).
    anchor: Vec<T>,
    /// A projected step's candidate iterate (n) and its output residual (m), to price it.
    trial: Vec<T>,
    trial_e: Vec<T>,
    /// LDLᵀ factor of H_FF in the order of `free` (leading dimension n): L below the diagonal,
    /// D on it.
    l: Vec<T>,
    /// 1 / D: the solves multiply instead of dividing on their critical path.
    inv_diag: Vec<T>,
    /// Free actuators in factor order.
    free: Room<usize>,
    state: Vec<Held>,
    /// Held actuators in order of entry (pinned ones first).
    working: Room<usize>,
    /// Multiplier of each held actuator at the last optimality check.
    lambda: Vec<T>,
    /// The admissible iterate.
    u: Vec<T>,
    /// Right-hand side, then solution, of a subproblem (factor order).
    x: Vec<T>,
    /// Rank-one update vector of a factor deletion.
    w: Vec<T>,
    /// The scale of the multiplier test, (bmax + hmax · max|u|): see [`Self::scale`].
    bmax: T,
    hmax: T,
    /// The multiplier below which the last pricing releases a held bound.
    release_threshold: T,
    /// The J that `a` was weighed from (m × n), valid when `a_valid`; its max ‖a_i‖².
    j_prev: Vec<T>,
    a_valid: bool,
    colmax: T,
    /// Whether `l`, `inv_diag` and `free` are the factor of the free set in `free` for `a`.
    factor_valid: bool,
    /// The last good tick's final working set, the one the next tick starts from.
    previous: Room<(usize, Side)>,
    /// Whether `previous` is the answer of a solved tick in the target form (an empty set then
    /// means "nothing held", not "no information").
    previous_solved_target: bool,
    /// The working set a solve staged (with its form flag), current once the tick commits; a
    /// second solve before then (the refinement's corrections) starts from it.
    pending: Room<(usize, Side)>,
    pending_solved_target: bool,
    staged: bool,
    /// The last good tick's J on the jump test's sample (see [`J_JUMP`]), once there is one.
    jump_sample: Vec<T>,
    jump_valid: bool,
    /// Whether the staged solve weighed its J into `j_prev` (a tick whose ideal command is
    /// admissible does not).
    weighed: bool,
    /// Whether this tick started from `previous` alone (no violators seeded), and whether its
    /// first iteration then asked for a restart from the violators.
    started_warm: bool,
    restart: bool,
    /// How many violators of the asked command this tick's start held (guesses the first
    /// subproblem answer can price).
    seeded: usize,
    /// Whether this tick's J jumped from the last one (see [`J_JUMP`]): the tick starts cold.
    j_jumped: bool,
}

impl<M: Dim, N: Dim, T: Real> ActiveSetWls<M, N, PlainKernels, T>
where
    DefaultAllocator: Allocator<M> + Allocator<N>,
{
    /// Build the allocator and its workspace for the sizes of `weights`.
    pub fn new(weights: Weights<M, N, T>, settings: ActiveSetSettings<T>) -> Self {
        Self::with_kernels(weights, settings, PlainKernels)
    }
}

impl<M: Dim, N: Dim, T: Real, K: DenseKernels<T>> ActiveSetWls<M, N, K, T>
where
    DefaultAllocator: Allocator<M> + Allocator<N>,
{
    /// Build with other dense kernels (e.g. faer's for hundreds of actuators).
    pub fn with_kernels(weights: Weights<M, N, T>, settings: ActiveSetSettings<T>, kernels: K) -> Self {
        Self::try_with_kernels(weights, settings, kernels).unwrap_or_else(|e| panic!("{e}"))
    }

    /// [`ActiveSetWls::with_kernels`] through [`crate::fallible`]: a full allocator is
    /// [`SetupError::OutOfMemory`], not an abort.
    pub fn try_with_kernels(
        weights: Weights<M, N, T>,
        settings: ActiveSetSettings<T>,
        kernels: K,
    ) -> Result<Self, SetupError> {
        let (m, n) = (weights.outputs(), weights.actuators());
        Ok(Self {
            sqrt_q: try_vec_from_slice(weights.sqrt_q().as_slice())?,
            weights,
            settings,
            kernels,
            m_len: m,
            n_len: n,
            a: try_vec(m * n, T::ZERO)?,
            a_free: try_vec(m * n, T::ZERO)?,
            r_free: try_vec(n, T::ZERO)?,
            sv: try_vec(m, T::ZERO)?,
            out_scratch: try_vec(m, T::ZERO)?,
            anchor: try_vec(n, T::ZERO)?,
            trial: try_vec(n, T::ZERO)?,
            trial_e: try_vec(m, T::ZERO)?,
            l: try_vec(n * n, T::ZERO)?,
            inv_diag: try_vec(n, T::ZERO)?,
            free: Room::try_new(n)?,
            state: try_vec(n, Held::Free)?,
            working: Room::try_new(n)?,
            lambda: try_vec(n, T::ZERO)?,
            u: try_vec(n, T::ZERO)?,
            x: try_vec(n, T::ZERO)?,
            w: try_vec(n, T::ZERO)?,
            bmax: T::ZERO,
            hmax: T::ZERO,
            release_threshold: T::ZERO,
            j_prev: try_vec(m * n, T::ZERO)?,
            a_valid: false,
            colmax: T::ZERO,
            factor_valid: false,
            previous: Room::try_new(n)?,
            previous_solved_target: false,
            pending: Room::try_new(n)?,
            pending_solved_target: false,
            staged: false,
            jump_sample: try_vec(n, T::ZERO)?,
            jump_valid: false,
            weighed: false,
            started_warm: false,
            restart: false,
            seeded: 0,
            j_jumped: false,
        })
    }

    /// The weights Q and R.
    pub fn weights(&self) -> &Weights<M, N, T> {
        &self.weights
    }

    /// Weigh output row r by `factor(r)`² × Q_r from now on (√Q_r by `factor(r)`), while
    /// [`Self::weights`] (which prices the settled command) stays as it was. Forgets the
    /// weighed J.
    pub(crate) fn scale_output_rows(&mut self, factor: impl Fn(usize) -> T) {
        for ((r, s), &w) in self.sqrt_q.iter_mut().enumerate().zip(self.weights.sqrt_q().iter()) {
            *s = w * factor(r);
        }
        self.a_valid = false;
        self.factor_valid = false;
    }

    #[inline(always)]
    fn m(&self) -> usize {
        M::try_to_usize().unwrap_or(self.m_len)
    }

    #[inline(always)]
    fn n(&self) -> usize {
        N::try_to_usize().unwrap_or(self.n_len)
    }

    /// The settings.
    pub fn settings(&self) -> &ActiveSetSettings<T> {
        &self.settings
    }

    /// The previous tick's final working set (actuator, side), the warm start of the next.
    pub fn previous_working_set(&self) -> &[(usize, Side)] {
        &self.previous
    }

    /// Column i of A = √Q·J.
    #[inline(always)]
    fn col(&self, i: usize) -> &[T] {
        column(&self.a, i, self.m()).unwrap_or_else(|| out_of_range(&self.a[..0]))
    }

    /// √Q·J into `a` and √Q·v into `sv` (v = J·q in the paper's form, accumulated in the same
    /// pass); returns max ‖a_i‖² for the scale. When J is the last weighed one, to the bit,
    /// `a` and the factor stay (a multirotor's effectiveness changes only when its airframe
    /// does) and only √Q·v is formed.
    // The tick's stages stay out of line: inlined together into `allocate` they took 9% more
    // instructions per paper arm tick (callgrind), from register pressure.
    #[inline(never)]
    fn weigh(&mut self, jacobian: &[T], form: Form<'_, T>) -> T {
        let m = self.m();
        let same = self.a_valid && same_bits(jacobian, &self.j_prev);
        self.j_jumped = false;
        if same {
            match form {
                Form::Ideal(q) => {
                    let Some(e) = self.sv.get_mut(..m) else {
                        return out_of_range(self.colmax);
                    };
                    e.fill(T::ZERO);
                    for (c, &qc) in q.iter().enumerate() {
                        for (s, &a) in e.iter_mut().zip(column(&self.a, c, m).unwrap_or_default()) {
                            *s += a * qc;
                        }
                    }
                }
                Form::Target { target, .. } => {
                    for ((s, &v), &w) in self.sv.iter_mut().zip(target).zip(&self.sqrt_q) {
                        *s = w * v;
                    }
                }
            }
            return self.colmax;
        }
        self.a_valid = true;
        self.factor_valid = false;
        let n = self.n();
        let sq = &self.sqrt_q[..];
        let q = match form {
            Form::Ideal(q) => Some(q),
            Form::Target { target, .. } => {
                for ((s, &v), &w) in self.sv.iter_mut().zip(target).zip(sq) {
                    *s = w * v;
                }
                None
            }
        };
        let (a, j_prev) = (&mut self.a[..], &mut self.j_prev[..]);
        let Some(sv) = self.sv.get_mut(..m) else {
            return out_of_range(T::ZERO);
        };
        self.weighed = true;
        self.j_jumped = self.jump_valid && jumped(jacobian, &self.jump_sample, m);
        let colmax = small_sizes!(m, weigh_k::<_>(jacobian, sq, q, a, j_prev, sv, n), T::ZERO, {
            mid_sizes!(m, weigh_k::<_>(jacobian, sq, q, a, j_prev, sv, n), {
                weigh_any(jacobian, sq, q, a, j_prev, sv, m, n)
            })
        });
        self.colmax = colmax;
        colmax
    }

    /// The scale of the multiplier test: an upper bound of max|b| (b = Aᵀ·√Q v + R·u_p, by
    /// Cauchy–Schwarz: max ‖a_i‖·‖√Q v‖ + max R_i |u_p,i|) and max H_ii; and the overflow check
    /// of the data.
    fn scale(&mut self, colmax: T) -> Result<(), TickError> {
        let r = self.weights.r().as_slice();
        let svnorm = dot(&self.sv, &self.sv).sqrt();
        let (mut rp, mut rmax) = (T::ZERO, T::ZERO);
        for (&ri, &p) in r.iter().zip(&self.anchor) {
            rp = fmax(rp, ri * p.abs());
            rmax = fmax(rmax, ri);
        }
        let (bmax, hmax) = (colmax.sqrt() * svnorm + rp, colmax + rmax);
        if !(bmax.is_finite() && hmax.is_finite()) {
            return Err(TickError::Overflow);
        }
        (self.bmax, self.hmax) = (bmax, hmax);
        Ok(())
    }

    /// The initial working set and admissible iterate.
    #[inline(never)]
    fn start(&mut self, bounds: &Bounds<N, T>, form: Form<'_, T>, clipped: &[T], cold: bool) {
        let asked = form.asked();
        let (lo, hi) = (bounds.lower.as_slice(), bounds.upper.as_slice());
        self.state.fill(Held::Free);
        self.working.clear();
        for (i, ((state, &l), &h)) in self.state.iter_mut().zip(lo).zip(hi).enumerate() {
            if l == h {
                *state = Held::Pinned;
                push_within(&mut self.working, i);
            }
        }
        let warm = self.settings.warm_start == WarmStart::PreviousTick && !cold;
        // A solve staged earlier in this tick (a refinement's correction) is the warm start;
        // else the last committed tick.
        let (start_len, start_target) = if self.staged {
            (self.pending.len(), self.pending_solved_target)
        } else {
            (self.previous.len(), self.previous_solved_target)
        };
        if warm {
            let from = if self.staged { &self.pending } else { &self.previous };
            for &(i, side) in from {
                let (Some(state), Some(&l), Some(&h)) = (self.state.get_mut(i), lo.get(i), hi.get(i)) else {
                    out_of_range(());
                    continue;
                };
                let finite = match side {
                    Side::Lower => l.is_finite(),
                    Side::Upper => h.is_finite(),
                };
                if *state == Held::Free && finite {
                    *state = if side == Side::Lower { Held::Lower } else { Held::Upper };
                    push_within(&mut self.working, i);
                }
            }
        }
        // Violators seed the set on a cold start, and on a warm one only when the previous tick
        // held nothing: along a trajectory the ideal command of a compensating actuator often
        // lies outside its (rate) box although the optimum leaves it free, and each wrong guess
        // costs an iteration to release. In the target form a solved tick that held nothing is
        // itself the better guess: a preferred command (trim) outside a slew box says little
        // about the optimum.
        let seed_violators = match self.settings.warm_start {
            _ if cold => true,
            WarmStart::PreviousTick => start_len == 0 && !(start_target && matches!(form, Form::Target { .. })),
            WarmStart::Violators => true,
            WarmStart::Empty => false,
        };
        self.started_warm = warm && !seed_violators && start_len > 0;
        self.seeded = 0;
        self.restart = false;
        if seed_violators {
            for (i, (((&x, &l), &h), state)) in asked.iter().zip(lo).zip(hi).zip(&mut self.state).enumerate() {
                let side = if x > h {
                    Held::Upper
                } else if x < l {
                    Held::Lower
                } else {
                    continue;
                };
                match *state {
                    Held::Free => {
                        *state = side;
                        push_within(&mut self.working, i);
                        self.seeded += 1;
                    }
                    Held::Pinned => {}
                    _ => *state = side,
                }
            }
        }
        for ((((u, state), &c), &l), &h) in self.u.iter_mut().zip(&self.state).zip(clipped).zip(lo).zip(hi) {
            *u = match state {
                Held::Free => c,
                Held::Lower | Held::Pinned => l,
                Held::Upper => h,
            };
        }
        if let Form::Ideal(q) = form {
            if self.seeded >= SEEDS_TO_PRICE && self.n() - self.working.len() < self.m() {
                self.price_seeds_at_start(q, (lo, hi));
            }
        }
    }

    /// Release the seeded violators priced negative where the start stands. In the paper's form
    /// the start's output residual is Σ_W a_i·(u_i − q_i) (the free actuators sit at q) and the
    /// R term of a violator held at its bound is zero (u_p = clamp(q) is that bound), so each
    /// price is one product. It predicts the price at the subproblem's minimiser when the free
    /// actuators span less than the output space (k < m): their compensation then leaves part
    /// of the residual. With k ≥ m they can cancel it and the start's prices say little.
    /// Released where they stand (u_i = clamp(q_i)), or held at their other side (see
    /// [`keeps_seed`]), the iterate stays admissible.
    #[inline(never)]
    fn price_seeds_at_start(&mut self, q: &[T], bounds: (&[T], &[T])) {
        let m = self.m();
        let (a, r, u, state) = (
            &self.a[..],
            self.weights.r().as_slice(),
            &mut self.u[..],
            &mut self.state[..],
        );
        let working = &mut self.working[..];
        // (No outputs: every price is zero and every seed stays; the k < m gate never gets here.)
        let kept = compact_sizes!(
            m,
            release_seeds_k::<_>(a, r, working, u, q, bounds, state),
            working.len(),
            {
                let e = self.out_scratch.get_mut(..m).unwrap_or_default();
                e.fill(T::ZERO);
                let col = |i: usize| column(a, i, m).unwrap_or_else(|| out_of_range(&a[..0]));
                for &i in working.iter() {
                    let (Some(&ui), Some(&qi)) = (u.get(i), q.get(i)) else {
                        out_of_range(());
                        continue;
                    };
                    axpy(e, col(i), ui - qi);
                }
                retain_seeds(working, |i| {
                    let ri = r.get(i).copied().unwrap_or_else(|| out_of_range(T::ZERO));
                    keeps_seed(state, u, bounds, i, dot(col(i), e), || dot(col(i), col(i)) + ri)
                })
            }
        );
        self.seeded -= self.working.len() - kept;
        self.working.truncate(kept);
    }

    /// Form H_FF from the free columns of A and factor it.
    #[inline(never)]
    fn refactor(&mut self, stage: usize) -> Result<(), TickError> {
        let (m, n) = (self.m(), self.n());
        self.free.clear();
        for (i, &state) in self.state.iter().enumerate() {
            if state == Held::Free {
                push_within(&mut self.free, i);
            }
        }
        let k = self.free.len();
        self.kernels.free_block_of(
            &self.a,
            m,
            &self.free,
            self.weights.r().as_slice(),
            (&mut self.a_free, &mut self.r_free),
            &mut self.l,
            n,
        );
        if self.kernels.ldlt(&mut self.l, n, k, &mut self.inv_diag) {
            Ok(())
        } else {
            Err(TickError::NotPositiveDefinite { stage })
        }
    }

    /// Refresh 1 / D_jj for positions `from..to` (independent divisions, pipelined).
    fn invert_diagonal(&mut self, from: usize, to: usize) {
        let n = self.n();
        let Some(inv_diag) = self.inv_diag.get_mut(from..to) else {
            return out_of_range(());
        };
        for (j, inv) in (from..to).zip(inv_diag) {
            *inv = T::ONE / self.l.get(j + j * n).copied().unwrap_or_else(|| out_of_range(T::ZERO));
        }
    }

    /// Remove position `p` of the factor: the trailing block takes the rank-one update
    /// d_p·w·wᵀ, w the deleted column of L below the diagonal (Gill, Golub, Murray and
    /// Saunders' method C1, stable for a positive update).
    #[inline(never)]
    fn delete_from_factor(&mut self, p: usize) {
        let (n, k) = (self.n(), self.free.len());
        if p >= k {
            return out_of_range(());
        }
        let l = &mut self.l;
        let len = k - 1 - p;
        let (Some(&d_p), Some(w_p)) = (l.get(p + p * n), l.get(p + 1 + p * n..k + p * n)) else {
            return out_of_range(());
        };
        let mut alpha = d_p;
        copy_prefix(&mut self.w, w_p);
        // Rows below p move up one; columns from p on move left one (and up one).
        for c in 0..p {
            move_within(l, p + 1 + c * n..k + c * n, p + c * n);
        }
        for c in p..k - 1 {
            move_within(l, c + 1 + (c + 1) * n..k + (c + 1) * n, c + c * n);
        }
        let w = self.w.get_mut(..len).unwrap_or_default();
        for j in 0..len {
            let dj = p + j;
            // The pivot and the column below it (rows dj + 1..k), and w's entries j and past it.
            let (Some((d, below)), Some((&mut pj, w_below))) = (
                l.get_mut(dj + dj * n..k + dj * n).and_then(|c| c.split_first_mut()),
                w.get_mut(j..).and_then(|w| w.split_first_mut()),
            ) else {
                return out_of_range(());
            };
            let dbar = *d + alpha * pj * pj;
            let beta = pj * alpha / dbar;
            alpha *= *d / dbar;
            *d = dbar;
            for (wi, lij) in w_below.iter_mut().zip(below) {
                *wi -= pj * *lij;
                *lij += beta * *wi;
            }
        }
        remove_at(&mut self.free, p);
        self.invert_diagonal(p, k - 1);
    }

    /// Append actuator `i` as the factor's last position. Returns false if the new pivot is not
    /// positive (round-off on a nearly singular H_FF): the caller refactors.
    #[inline(never)]
    fn append_to_factor(&mut self, i: usize) -> bool {
        let (m, n, k) = (self.m(), self.n(), self.free.len());
        let Some(&ri) = self.weights.r().as_slice().get(i) else {
            return out_of_range(false);
        };
        let (a, free, l, x, inv_diag) = (
            &self.a[..],
            &self.free[..],
            &mut self.l[..],
            &mut self.x[..],
            &self.inv_diag[..],
        );
        let d = compact_sizes!(
            m,
            append_row_k::<_>(a, i, ri, free, l, n, x, inv_diag),
            { append_row_any(a, m, i, ri, free, l, n, x, inv_diag) },
            {
                mid_sizes!(m, append_row_k::<_>(a, i, ri, free, l, n, x, inv_diag), {
                    append_row_any(a, m, i, ri, free, l, n, x, inv_diag)
                })
            }
        );
        if d.is_nan_value() || d <= T::ZERO {
            return false;
        }
        let (Some(pivot), Some(inv)) = (self.l.get_mut(k + k * n), self.inv_diag.get_mut(k)) else {
            return out_of_range(false);
        };
        *pivot = d;
        *inv = T::ONE / d;
        push_within(&mut self.free, i);
        true
    }

    /// Solve the subproblem for the free actuators into `x` (factor order):
    /// H_FF·x = A_Fᵀ(√Q v − A_W·u_W) + R_F·u_p,F.
    #[inline(never)]
    fn solve_subproblem(&mut self) {
        let (m, n) = (self.m(), self.n());
        let k = self.free.len();
        let r = self.weights.r().as_slice();
        let (a, u, anchor) = (&self.a[..], self.u.as_slice(), &self.anchor[..]);
        let (working, free, x) = (&self.working[..], &self.free[..], &mut self.x[..]);
        let (Some(sv), Some(e)) = (self.sv.get(..m), self.out_scratch.get_mut(..m)) else {
            return out_of_range(());
        };
        small_sizes!(
            m,
            subproblem_rhs_k::<_>(a, sv, working, u, free, r, anchor, x),
            x.iter_mut().take(k).for_each(|x| *x = T::ZERO),
            mid_sizes!(m, subproblem_rhs_k::<_>(a, sv, working, u, free, r, anchor, x), {
                let col = |j: usize| column(a, j, m).unwrap_or_else(|| out_of_range(&a[..0]));
                e.copy_from_slice(sv);
                for &j in working {
                    let uj = u.get(j).copied().unwrap_or_else(|| out_of_range(T::ZERO));
                    if uj != T::ZERO {
                        for (e, &a) in e.iter_mut().zip(col(j)) {
                            *e -= a * uj;
                        }
                    }
                }
                for (x, &i) in x.iter_mut().zip(free) {
                    let (Some(&ri), Some(&pi)) = (r.get(i), anchor.get(i)) else {
                        return out_of_range(());
                    };
                    *x = dot(col(i), e) + ri * pi;
                }
            })
        );
        ldlt_solve(&self.l, n, k, &self.inv_diag, &mut self.x);
    }

    /// Whether clamping the subproblem's answer into the box lowers the cost strictly: past
    /// the first [`PROJECTED_STEPS`], a projected step is taken only then, so that the cost
    /// falls at every step and no working set can repeat.
    fn projection_descends(&mut self, lo: &[T], hi: &[T]) -> bool {
        copy_prefix(&mut self.trial, &self.u);
        for (&xt, &i) in self.x.iter().zip(&self.free) {
            let (Some(trial), Some(&l), Some(&h)) = (self.trial.get_mut(i), lo.get(i), hi.get(i)) else {
                return out_of_range(false);
            };
            *trial = xt.clamp(l, h);
        }
        let r = self.weights.r().as_slice();
        let cost = |u: &[T], e: &mut [T], a: &[T], sv: &[T], anchor: &[T]| {
            residual_any(a, u, sv, e);
            let fit: T = e.iter().map(|&v| v * v).sum();
            let pull: T = u
                .iter()
                .zip(anchor)
                .zip(r)
                .map(|((&u, &p), &r)| r * (u - p) * (u - p))
                .sum();
            fit + pull
        };
        let m = self.m();
        let (a, sv, anchor) = (&self.a[..], self.sv.get(..m).unwrap_or_default(), &self.anchor[..]);
        let now = cost(&self.u, &mut self.trial_e, a, sv, anchor);
        let then = cost(&self.trial, &mut self.trial_e, a, sv, anchor);
        then < now * (T::ONE - T::KKT_TOLERANCE)
    }

    /// The output residual A·u − √Q v into `out_scratch`.
    fn residual(&mut self) {
        let m = self.m();
        let (Some(e), Some(sv)) = (self.out_scratch.get_mut(..m), self.sv.get(..m)) else {
            return out_of_range(());
        };
        let (a, u) = (&self.a[..], self.u.as_slice());
        small_sizes!(m, residual_k::<_>(a, u, sv, e), {}, {
            mid_sizes!(m, residual_k::<_>(a, u, sv, e), residual_any(a, u, sv, e))
        });
    }

    /// The multiplier of held actuator i from the residual in `out_scratch` (≥ 0 at the
    /// optimum); for a single-point box, the magnitude of the gradient.
    fn multiplier(&self, i: usize) -> T {
        let (Some(e), Some(&ri), Some(&ui), Some(&pi), Some(state)) = (
            self.out_scratch.get(..self.m()),
            self.weights.r().as_slice().get(i),
            self.u.get(i),
            self.anchor.get(i),
            self.state.get(i),
        ) else {
            return out_of_range(T::ZERO);
        };
        let g = dot(self.col(i), e) + ri * (ui - pi);
        match state {
            Held::Lower => g,
            Held::Upper => -g,
            Held::Pinned | Held::Free => g.abs(),
        }
    }

    /// The held actuator with the most negative multiplier below the threshold, as its position
    /// in `working`; every held multiplier is stored in `lambda`.
    #[inline(never)]
    fn price_held(&mut self) -> Option<usize> {
        self.residual();
        let umax = self.u.iter().fold(T::ZERO, |acc, v| fmax(acc, v.abs()));
        let threshold = -self.settings.kkt_tolerance * (self.bmax + self.hmax * umax);
        self.release_threshold = threshold;
        let mut release: Option<(usize, T)> = None;
        for (pos, &i) in self.working.iter().enumerate() {
            let lambda = self.multiplier(i);
            let (Some(slot), Some(&state)) = (self.lambda.get_mut(i), self.state.get(i)) else {
                return out_of_range(None);
            };
            *slot = lambda;
            if state != Held::Pinned && lambda < threshold && release.is_none_or(|(_, best)| lambda < best) {
                release = Some((pos, lambda));
            }
        }
        release.map(|(pos, _)| pos)
    }

    /// Price the held bounds at the first subproblem answer x (the minimiser over the start's
    /// affine set, outside the box) and release those whose price is negative there: a seeded
    /// violator that the others' redistribution pulls back inside (a compensating joint) would
    /// otherwise push further actuators out of the box and cost an iteration each to add and
    /// to drop again. The iterate u does not move, so it stays admissible. Returns whether any
    /// bound was released.
    #[inline(never)]
    fn release_wrong_seeds(&mut self, stage: usize) -> Result<bool, TickError> {
        // The residual at x: u's free entries swapped for x's for the pricing, then restored.
        for ((w, &x), &i) in self.w.iter_mut().zip(&self.x).zip(&self.free) {
            let Some(u) = self.u.get_mut(i) else {
                return out_of_range(Err(BUG));
            };
            (*w, *u) = (*u, x);
        }
        let release = self.price_held();
        for (&w, &i) in self.w.iter().zip(&self.free) {
            if let Some(u) = self.u.get_mut(i) {
                *u = w;
            }
        }
        let Some(pos) = release else {
            return Ok(false);
        };
        // Released where they stand, at their bounds: u stays admissible.
        self.release_priced_below_threshold(pos, stage)?;
        Ok(true)
    }

    /// Free every held bound from position `from` of `working` on whose multiplier in `lambda`
    /// is below the last pricing's threshold (single-point boxes stay), appending each to the
    /// factor; refactor if an append meets a non-positive pivot.
    #[inline(always)]
    fn release_priced_below_threshold(&mut self, from: usize, stage: usize) -> Result<(), TickError> {
        let threshold = self.release_threshold;
        let mut factored = true;
        let mut p = from;
        while p < self.working.len() {
            let i = self.working[p];
            let (Some(&state), Some(&lambda)) = (self.state.get(i), self.lambda.get(i)) else {
                return out_of_range(Err(BUG));
            };
            if state != Held::Pinned && lambda < threshold {
                remove_at(&mut self.working, p);
                if let Some(state) = self.state.get_mut(i) {
                    *state = Held::Free;
                }
                factored = factored && self.append_to_factor(i);
            } else {
                p += 1;
            }
        }
        if !factored {
            self.refactor(stage)?;
        }
        Ok(())
    }

    /// Hold the free actuators whose subproblem answer x leaves the box, at the bound it leaves
    /// through. `project`: every such actuator, the others moved to x (a projected step);
    /// otherwise nothing moves and only those already on that bound are held (a zero step).
    fn hold_misses(&mut self, lo: &[T], hi: &[T], project: bool) {
        let tol = self.settings.boundary_tolerance;
        for t in (0..self.free.len()).rev() {
            let (Some(&i), Some(&xi)) = (self.free.get(t), self.x.get(t)) else {
                continue;
            };
            let (Some(&l), Some(&h), Some(u)) = (lo.get(i), hi.get(i), self.u.get_mut(i)) else {
                continue;
            };
            let side = if xi > h + tol && (project || *u >= h) {
                Held::Upper
            } else if xi < l - tol && (project || *u <= l) {
                Held::Lower
            } else {
                if project {
                    *u = xi.clamp(l, h);
                }
                continue;
            };
            *u = if side == Held::Upper { h } else { l };
            if let Some(state) = self.state.get_mut(i) {
                *state = side;
            }
            push_within(&mut self.working, i);
            self.delete_from_factor(t);
        }
    }

    /// The active-set iterations from the start in `state`/`u`. Returns (iterations, converged).
    #[inline(never)]
    fn iterate(&mut self, bounds: &Bounds<N, T>, cap: usize) -> Result<(usize, bool), TickError> {
        let (lo, hi) = (bounds.lower.as_slice(), bounds.upper.as_slice());
        let tol = self.settings.boundary_tolerance;
        // The last tick's factor serves when J and the free set are the same (in any order of
        // entry: the factor's order is `free`'s).
        let reuse = self.factor_valid
            && self.state.iter().filter(|&&s| s == Held::Free).count() == self.free.len()
            && self.free.iter().all(|&i| self.state.get(i) == Some(&Held::Free));
        self.factor_valid = false;
        if !reuse {
            self.refactor(0)?;
        }
        let mut iterations = 0;
        let mut projections = 0;
        while iterations < cap {
            iterations += 1;
            self.solve_subproblem();
            // Ratio test: the first bound the step u → x meets (lowest index on a tie).
            let mut step = T::ONE;
            let mut blocking: Option<(usize, Held)> = None;
            let mut misses = 0;
            for (t, (&xi, &i)) in self.x.iter().zip(&self.free).enumerate() {
                let (Some(&ui), Some(&l), Some(&h)) = (self.u.get(i), lo.get(i), hi.get(i)) else {
                    return out_of_range(Err(BUG));
                };
                let (bound, side) = if xi > h + tol {
                    (h, Held::Upper)
                } else if xi < l - tol {
                    (l, Held::Lower)
                } else {
                    continue;
                };
                misses += 1;
                let ratio = ((bound - ui) / (xi - ui)).clamp(T::ZERO, T::ONE);
                if ratio < step || blocking.is_none() {
                    step = ratio;
                    blocking = Some((t, side));
                }
            }
            if iterations == 1 && self.started_warm && misses >= RESTART_MISSES {
                self.restart = true;
                return Ok((iterations, false));
            }
            if iterations == 1 && self.seeded >= SEEDS_TO_PRICE && misses > 0 && self.release_wrong_seeds(iterations)? {
                continue;
            }
            if misses >= 2
                && (projections < PROJECTED_STEPS
                    || (misses >= PRICED_PROJECTION_MISSES && self.projection_descends(lo, hi)))
            {
                projections += 1;
                // A projected first step: the start need not be a descent step, only
                // admissible, so the first subproblem's answer is clamped into the box and every
                // actuator it leaves the box with joins the working set at once. A warm start
                // from an unrelated tick then costs one iteration where the ratio test would
                // add its misses one per iteration.
                self.hold_misses(lo, hi, true);
                continue;
            }
            if let Some((t, side)) = blocking {
                if step == T::ZERO {
                    // A zero step: the iterate stands on the bounds of every free actuator whose
                    // answer leaves the box through them (a bulk release's prices, each valid
                    // with the others held, need not be valid together). All of them join W at
                    // once instead of one zero step each; the iterate does not move, and W only
                    // grows until the next full step, so the method stays finite.
                    self.hold_misses(lo, hi, false);
                    continue;
                }
                for (&xs, &i) in self.x.iter().zip(&self.free) {
                    if let Some(u) = self.u.get_mut(i) {
                        *u += step * (xs - *u);
                    }
                }
                let Some(&i) = self.free.get(t) else {
                    return out_of_range(Err(BUG));
                };
                let (Some(u), Some(state), Some(&l), Some(&h)) =
                    (self.u.get_mut(i), self.state.get_mut(i), lo.get(i), hi.get(i))
                else {
                    return out_of_range(Err(BUG));
                };
                *u = if side == Held::Upper { h } else { l };
                *state = side;
                push_within(&mut self.working, i);
                self.delete_from_factor(t);
                continue;
            }
            for (&xt, &i) in self.x.iter().zip(&self.free) {
                if let Some(u) = self.u.get_mut(i) {
                    *u = xt;
                }
            }
            // Optimal unless some held bound has a negative price.
            let Some(pos) = self.price_held() else {
                return Ok((iterations, true));
            };
            // Release every held bound whose price is negative, not only the most negative: the
            // step to the larger free set's minimiser still descends (the iterate lies in that
            // set's affine hull, the cost is convex along the step, the ratio test keeps it
            // admissible), and a warm start from an unrelated tick drops its wrong holds in one
            // iteration instead of one each.
            self.release_priced_below_threshold(pos, iterations)?;
        }
        // The cap: price the held bounds at the best admissible iterate for the report.
        self.price_held();
        Ok((iterations, false))
    }

    /// One tick in either form: the answer into `out.command`, the working set into
    /// `out.saturations` with its multipliers; the working set staged for the next tick.
    #[inline(never)]
    fn solve_tick(&mut self, problem: &Problem<'_, M, N, T>, out: &mut Draft<N, T>) -> Result<Solved, TickError>
    where
        DefaultAllocator: Allocates<M, N>,
    {
        let jacobian = problem.jacobian.as_slice();
        let bounds = problem.bounds;
        let form = match problem.demand {
            Demand::Command(q) => Form::Ideal(q.as_slice()),
            Demand::Target { output, preferred } => Form::Target {
                target: output.as_slice(),
                preferred: preferred.as_slice(),
            },
        };
        if let Form::Ideal(q) = form {
            if q == out.clipped().as_slice() {
                // The ideal command is admissible: u = q (the most common tick).
                out.command_clipped();
                self.pending.clear();
                self.pending_solved_target = false;
                self.staged = true;
                return Ok(Solved::exact(0));
            }
        }
        let colmax = self.weigh(jacobian, form);
        let m = self.m();
        // The R anchor: clamp(q) in the paper's form, u_p itself in the target form.
        match form {
            Form::Ideal(_) => copy_prefix(&mut self.anchor, out.clipped().as_slice()),
            Form::Target { preferred, .. } => copy_prefix(&mut self.anchor, preferred),
        }
        self.scale(colmax)?;
        self.start(bounds, form, out.clipped().as_slice(), self.j_jumped);
        let cap = self.settings.cap(self.n());
        let (mut iterations, mut converged) = self.iterate(bounds, cap)?;
        if self.restart {
            self.restart = false;
            self.start(bounds, form, out.clipped().as_slice(), true);
            self.factor_valid = false;
            let (more, done) = self.iterate(bounds, cap - 1)?;
            (iterations, converged) = (iterations + more, done);
        }
        self.factor_valid = true;
        // Report, then stage the working set for the next tick.
        self.pending.clear();
        self.pending_solved_target = matches!(form, Form::Target { .. });
        self.staged = true;
        let (r, e) = (
            self.weights.r().as_slice(),
            self.out_scratch.get(..m).unwrap_or_default(),
        );
        for &i in &self.working {
            let (Some(&state), Some(&ri), Some(&ui), Some(&pi), Some(&lambda)) = (
                self.state.get(i),
                r.get(i),
                self.u.get(i),
                self.anchor.get(i),
                self.lambda.get(i),
            ) else {
                return out_of_range(Err(BUG));
            };
            let side = match state {
                Held::Upper => Side::Upper,
                Held::Lower => Side::Lower,
                // A single-point box: report the side whose relaxation would lower the cost.
                _ if dot(self.col(i), e) + ri * (ui - pi) < T::ZERO => Side::Upper,
                _ => Side::Lower,
            };
            if matches!(state, Held::Lower | Held::Upper) {
                push_within(&mut self.pending, (i, side));
            }
            let mut s = Saturation::new(i, side);
            s.multiplier = Some(lambda);
            push_or_grow(&mut out.saturations, s)?;
        }
        copy_prefix(out.command.as_mut_slice(), &self.u);
        Ok(if converged {
            Solved::exact(iterations)
        } else {
            Solved::capped(iterations)
        })
    }
}

impl<M: Dim, N: Dim, T: Real, K: DenseKernels<T>> ControlAllocator<M, N, T> for ActiveSetWls<M, N, K, T>
where
    DefaultAllocator: Allocates<M, N>,
{
    fn solve_raw(&mut self, problem: &Problem<'_, M, N, T>, draft: &mut Draft<N, T>) -> Result<Solved, TickError> {
        self.weighed = false;
        self.solve_tick(problem, draft)
    }

    fn commit(&mut self) {
        if !self.staged {
            return;
        }
        core::mem::swap(&mut self.previous, &mut self.pending);
        self.previous_solved_target = self.pending_solved_target;
        self.staged = false;
        if self.weighed {
            let m = self.m();
            take_sample(&self.j_prev, &mut self.jump_sample, m);
            self.jump_valid = true;
        }
    }

    fn abort(&mut self) {
        self.staged = false;
    }

    fn weights(&self) -> Option<&Weights<M, N, T>> {
        Some(&self.weights)
    }

    fn boundary_tolerance(&self) -> T {
        self.settings.boundary_tolerance
    }

    fn reset(&mut self) {
        self.previous.clear();
        self.previous_solved_target = false;
        self.staged = false;
        self.jump_valid = false;
        // A cold start remembers nothing, not even the last J's factor.
        self.a_valid = false;
        self.factor_valid = false;
    }

    fn name(&self) -> &'static str {
        "active-set"
    }
}

/// How far `u` is from satisfying the KKT conditions of min ½‖J·u − v‖²_Q + ½‖u − u_p‖²_R over
/// the box (v = J·q and u_p = clamp(q) in the paper's form), relative to the problem's scale
/// max|b| + max|H|·max|u| (dimensionless): the worst of the gradient on actuators strictly inside
/// the box, a wrong-signed gradient at a bound, and the distance outside the box. An independent
/// check for any allocator's answer (it forms H and b itself, allocating); 0 for the exact
/// optimum up to round-off.
pub fn kkt_violation<M: Dim, N: Dim>(problem: &Problem<'_, M, N>, weights: &Weights<M, N>, u: &OVector<f64, N>) -> f64
where
    DefaultAllocator: Allocates<M, N>,
{
    let (m, n) = problem.jacobian.shape();
    let j = problem.jacobian;
    let q = weights.q();
    let b = problem.bounds;
    let (target, preferred): (Vec<f64>, Vec<f64>) = match problem.demand {
        Demand::Command(c) => (
            (0..m).map(|r| (0..n).map(|k| j[(r, k)] * c[k]).sum()).collect(),
            (0..n).map(|k| c[k].clamp(b.lower[k], b.upper[k])).collect(),
        ),
        Demand::Target { output, preferred } => (output.iter().copied().collect(), preferred.iter().copied().collect()),
    };
    // g = Jᵀ Q (J u − v) + R (u − u_p).
    let residual: Vec<f64> = (0..m)
        .map(|r| (0..n).map(|c| j[(r, c)] * u[c]).sum::<f64>() - target[r])
        .collect();
    let mut scale = 0.0_f64;
    let umax = u.iter().fold(0.0_f64, |acc, v| acc.max(v.abs()));
    for c in 0..n {
        let bc: f64 = (0..m).map(|r| j[(r, c)] * q[r] * target[r]).sum::<f64>() + weights.r()[c] * preferred[c];
        let hrow: f64 = (0..n)
            .map(|k| (0..m).map(|r| j[(r, c)] * q[r] * j[(r, k)]).sum::<f64>().abs())
            .fold(0.0, f64::max)
            .max(weights.r()[c]);
        scale = scale.max(bc.abs()).max(hrow * umax);
    }
    let scale = scale.max(f64::MIN_POSITIVE);
    let mut worst = 0.0_f64;
    for c in 0..n {
        let g: f64 =
            (0..m).map(|r| j[(r, c)] * q[r] * residual[r]).sum::<f64>() + weights.r()[c] * (u[c] - preferred[c]);
        let (lo, hi) = (b.lower[c], b.upper[c]);
        let outside = (lo - u[c]).max(u[c] - hi).max(0.0);
        let at_lower = u[c] <= lo;
        let at_upper = u[c] >= hi;
        let wrong = match (at_lower, at_upper) {
            (true, true) => 0.0,
            (true, false) => (-g).max(0.0),
            (false, true) => g.max(0.0),
            (false, false) => g.abs(),
        };
        worst = worst
            .max(wrong / scale)
            .max(outside / (1.0 + lo.abs().max(hi.abs()).min(umax.max(1.0))));
    }
    worst
}
