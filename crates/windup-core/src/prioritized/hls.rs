//! The hierarchy on a fixed free set: one complete orthogonal decomposition of every sub-level's
//! rows on the free variables F, the step each sub-level takes along its own directions, the
//! final regularisation's step along what is left, and the multipliers of the levels above a
//! sub-level (see "One working set" in the [parent module](super)).
//!
//! The rows of all sub-levels, restricted to F, go through one Householder QR with row pivoting
//! sub-level by sub-level: sub-level s picks its pivots among its own rows (largest remaining
//! norm first), and each pivot's reflector is applied to every row not yet pivoted, its own
//! sub-level's and all below. So when sub-level s is reached its rows already stand on the
//! directions the sub-levels above left; its r_s pivots are those directions' first r_s
//! coordinates (V_s), and what no sub-level pivots is N. Q = H_0·H_1·… is never formed: a step
//! is Q applied to a vector of coordinates, a multiplier's coordinates are Qᵀ applied to a
//! gradient, and only N's columns are formed, for the regularisation.
//!
//! | symbol | field | meaning |
//! |---|---|---|
//! | A_s | rows of `c` on `free` | sub-level s's rows on F |
//! | H_p = I − τ_p·w_p·w_pᵀ | `refl`, `tau` | pivot p's reflector, on coordinates p.. |
//! | T_s | `t` | sub-level s's rows in pivot order, in the coordinates of Q: lower triangular on its pivot rows at columns off_s.. |
//! | r_s, off_s | `parts` | sub-level s's rank on the directions left above it, its first pivot |
//! | N, Nᵀ·diag(ρ_F)·N | `n_cols`, `gram` | the directions no sub-level fixes, the regularisation's normal matrix (LDLᵀ) |
//!
//! The decomposition depends on the rows and F only, so it is kept while both repeat bit for
//! bit (a multirotor's fixed effectiveness, the same problem again): `key` holds the rows it
//! was made from.

use alloc::vec::Vec;
use core::ops::Range;

use crate::active_set::{axpy, dot};
use crate::checked::{copy_prefix, out_of_range, Room, Span};
use crate::error::SetupError;
use crate::fallible::try_vec;
use crate::math::sqrt;

/// Where one sub-level sits among the pivots: its directions are coordinates `off..off + rank`.
#[derive(Debug, Clone, Copy, Default)]
struct Part {
    off: usize,
    rank: usize,
}

/// x ← (I − τ·w·wᵀ)·x (w at least as long as x).
#[inline(always)]
fn reflect(x: &mut [f64], w: &[f64], tau: f64) {
    let s = tau * dot(x, w);
    axpy(x, w, -s);
}

/// The reflector I − τ·w·wᵀ applied to the segment `col..col + w.len()` of every row of `rows`
/// (consecutive rows of `nv` entries), with each row's norm² past the segment's first entry
/// after it into `norms`.
fn reflect_rows(rows: &mut [f64], nv: usize, col: usize, w: &[f64], tau: f64, norms: &mut [f64]) {
    if nv == 0 {
        return out_of_range(());
    }
    for (row, n) in rows.chunks_exact_mut(nv).zip(norms) {
        let x = row.span_mut(col..col + w.len());
        reflect(x, w, tau);
        *n = dot(x.span(1..), x.span(1..));
    }
}

/// The decomposition's workspace, sized once for `nv` variables and `rows` rows.
#[derive(Debug, Clone)]
pub(super) struct Hls {
    nv: usize,
    /// The free variables, ascending.
    pub(super) free: Room<usize>,
    /// Each slot's row on F, then in the coordinates of Q (leading dimension nv): slots follow
    /// the caller's rows, each sub-level's in pivot order.
    t: Vec<f64>,
    /// The caller's row in each slot.
    perm: Vec<usize>,
    /// Each slot's norm² on the coordinates not yet pivoted.
    norm2: Vec<f64>,
    parts: Vec<Part>,
    /// Pivot p's reflector w_p (coordinates p..nf at `refl[p·nv + p..]`, w_p[p] = 1) and τ_p.
    refl: Vec<f64>,
    tau: Vec<f64>,
    /// Whether the factor is made for `free`.
    valid: bool,
    /// The rows the factor was made from (the key of its reuse).
    key: Vec<f64>,
    /// N's columns (each nf entries, leading dimension nv), the LDLᵀ of Nᵀ·diag(ρ_F)·N (leading
    /// dimension nv) and 1 / D.
    n_cols: Vec<f64>,
    gram: Vec<f64>,
    inv: Vec<f64>,
    /// The closest any rank decision of this tick's factors came to its tolerance, as a factor
    /// ≥ 1 (a pivot's norm over the tolerance, or the tolerance over the largest norm left when
    /// the rows remaining count as dependent); +∞ with none.
    margin: f64,
    /// Scratch: a vector in the coordinates of Q, a point (all variables), a sub-level's
    /// coordinates, a least-squares copy of T_s and its right-hand side.
    v: Vec<f64>,
    point: Vec<f64>,
    w: Vec<f64>,
    ls: Vec<f64>,
    rhs: Vec<f64>,
}

impl Hls {
    pub(super) fn new(nv: usize, rows: usize, subs: usize) -> Result<Self, SetupError> {
        Ok(Self {
            nv,
            free: Room::try_new(nv)?,
            t: try_vec(rows * nv, 0.0)?,
            perm: try_vec(rows, 0)?,
            norm2: try_vec(rows, 0.0)?,
            parts: try_vec(subs, Part::default())?,
            refl: try_vec(nv * nv, 0.0)?,
            tau: try_vec(nv, 0.0)?,
            valid: false,
            key: try_vec(rows * nv, 0.0)?,
            n_cols: try_vec(nv * nv, 0.0)?,
            gram: try_vec(nv * nv, 0.0)?,
            inv: try_vec(nv, 0.0)?,
            margin: f64::INFINITY,
            v: try_vec(nv, 0.0)?,
            point: try_vec(nv, 0.0)?,
            w: try_vec(nv.max(rows), 0.0)?,
            ls: try_vec(rows * (nv + rows), 0.0)?,
            rhs: try_vec(rows, 0.0)?,
        })
    }

    /// Forget the factor: the free set changed.
    pub(super) fn invalidate(&mut self) {
        self.valid = false;
    }

    /// Whether the factor is made for the current free set.
    pub(super) fn valid(&self) -> bool {
        self.valid
    }

    /// Keep the factor for a new tick if it was made on the free set `is_free` marks and on the
    /// same rows `c`, bit for bit (with the closeness of its rank decisions); forget it
    /// otherwise.
    pub(super) fn keep_if_same(&mut self, c: &[f64], is_free: impl Fn(usize) -> bool) {
        let mut k = 0;
        let same_free = (0..self.nv).all(|i| {
            !is_free(i) || {
                k += 1;
                self.free.get(k - 1) == Some(&i)
            }
        }) && k == self.free.len();
        let same_rows = c
            .iter()
            .zip(&self.key)
            .fold(0, |acc, (x, y)| acc | (x.to_bits() ^ y.to_bits()))
            == 0;
        if !(self.valid && same_free && same_rows) {
            self.valid = false;
            self.margin = f64::INFINITY;
        }
    }

    /// See the field.
    pub(super) fn margin(&self) -> f64 {
        self.margin
    }

    /// Sub-level s's rank on F (its pivot count).
    pub(super) fn rank(&self, s: usize) -> usize {
        self.parts.at(s).rank
    }

    /// How many directions of F no sub-level up to s (inclusive) fixes.
    pub(super) fn left_after(&self, s: usize) -> usize {
        let Part { off, rank } = self.parts.at(s);
        self.free.len() - (off + rank)
    }

    /// Factor every sub-level (`subs[s]` its rows of `c`, row-major with leading dimension nv;
    /// `tol[s]` its rank tolerance times its scale) and the regularisation (weights `rho`) on
    /// the free variables in `free`. Sub-level s's pivots are taken among its own rows, largest
    /// remaining norm first (the lowest slot on a tie); a row whose remaining norm is at most
    /// `tol[s]` is dependent, and so are all after it. The rank is decided on the rows
    /// themselves, not on a product of them, so it resolves singular values down to round-off
    /// of the rows. False if the regularisation's normal matrix is not numerically positive
    /// definite, which R > 0 rules out unless the data overflowed.
    pub(super) fn factor(&mut self, c: &[f64], subs: impl Iterator<Item = (Range<usize>, f64)>, rho: &[f64]) -> bool {
        let (nv, nf) = (self.nv, self.free.len());
        if nv == 0 {
            return out_of_range(false);
        }
        copy_prefix(&mut self.key, c);
        let total = self.perm.len();
        // Each row on F and its norm²; from then on each pivot's reflector leaves every row it
        // touches with its norm² on the coordinates past the pivot, which is what the next
        // pivot of any sub-level compares.
        for (slot, ((ti, p), n2)) in self
            .t
            .chunks_exact_mut(nv)
            .zip(&mut self.perm)
            .zip(&mut self.norm2)
            .enumerate()
        {
            *p = slot;
            let row = c.span(slot * nv..(slot + 1) * nv);
            let ti = ti.span_mut(..nf);
            for (x, &f) in ti.iter_mut().zip(&self.free) {
                *x = row.at(f);
            }
            *n2 = dot(ti, ti);
        }
        let mut pivots = 0;
        for (s, (rows, tol)) in subs.enumerate() {
            let off = pivots;
            let tol2 = tol * tol;
            let mut rank = 0;
            while rank < rows.len() && pivots < nf {
                let first = rows.start + rank;
                let mut best = first;
                for slot in first + 1..rows.end {
                    if self.norm2.at(slot) > self.norm2.at(best) {
                        best = slot;
                    }
                }
                let n2 = self.norm2.at(best);
                // (Also stops on NaN.)
                if n2.partial_cmp(&tol2) != Some(core::cmp::Ordering::Greater) {
                    if n2 > 0.0 {
                        self.margin = self.margin.min(tol / sqrt(n2));
                    }
                    break;
                }
                if tol > 0.0 {
                    self.margin = self.margin.min(sqrt(n2) / tol);
                }
                if best != first {
                    self.perm.exchange(first, best);
                    self.norm2.exchange(first, best);
                    let Some((head, tail)) = self.t.split_at_mut_checked(best * nv) else {
                        return out_of_range(false);
                    };
                    for (a, b) in head
                        .span_mut(first * nv..first * nv + nf)
                        .iter_mut()
                        .zip(tail.span_mut(..nf))
                    {
                        core::mem::swap(a, b);
                    }
                }
                // The reflector mapping the pivot's coordinates p..nf to (β, 0, …).
                let col = pivots;
                let Some((pivot, rest)) = self.t.span_mut(first * nv..total * nv).split_at_mut_checked(nv) else {
                    return out_of_range(false);
                };
                let tp = pivot.span_mut(col..nf);
                let norm = sqrt(n2);
                let x0 = tp.at(0);
                let beta = if x0 >= 0.0 { -norm } else { norm };
                let v0 = x0 - beta;
                let tau = -v0 / beta;
                let w = self.refl.span_mut(col * nv + col..col * nv + nf);
                w.put(0, 1.0);
                let inv = 1.0 / v0;
                for (r, x) in w.span_mut(1..).iter_mut().zip(tp.span_mut(1..)) {
                    *r = *x * inv;
                    *x = 0.0;
                }
                tp.put(0, beta);
                self.tau.put(col, tau);
                // Every row not yet pivoted, this sub-level's and all below; their norms
                // afresh (a downdate cancels exactly when a row is dependent).
                reflect_rows(rest, nv, col, w, tau, self.norm2.span_mut(first + 1..total));
                pivots += 1;
                rank += 1;
            }
            self.parts.put(s, Part { off, rank });
        }
        self.valid = self.factor_final(rho, pivots);
        self.valid
    }

    /// x ← Q·x on the coordinates of the first `upto` pivots (x in the coordinates of Q, nf
    /// entries; afterwards on F).
    fn apply_q(&self, x: &mut [f64], upto: usize) {
        let (nv, nf) = (self.nv, x.len());
        for p in (0..upto).rev() {
            reflect(x.span_mut(p..), self.refl.span(p * nv + p..p * nv + nf), self.tau.at(p));
        }
    }

    /// x ← Qᵀ·x through the first `upto` pivots.
    fn apply_qt(&self, x: &mut [f64], upto: usize) {
        let (nv, nf) = (self.nv, x.len());
        for p in 0..upto {
            reflect(x.span_mut(p..), self.refl.span(p * nv + p..p * nv + nf), self.tau.at(p));
        }
    }

    /// N's columns Q·e_j, j = `off`..nf, and the LDLᵀ of Nᵀ·diag(ρ_F)·N.
    fn factor_final(&mut self, rho: &[f64], off: usize) -> bool {
        let (nv, nf) = (self.nv, self.free.len());
        let z = nf - off;
        for j in 0..z {
            let mut col = core::mem::take(&mut self.v);
            col.span_mut(..nf).fill(0.0);
            col.put(off + j, 1.0);
            self.apply_q(col.span_mut(..nf), off);
            copy_prefix(self.n_cols.span_mut(j * nv..j * nv + nf), col.span(..nf));
            self.v = col;
        }
        // Nᵀ·diag(ρ_F)·N, lower triangle (row a: entries 0..=a), then LDLᵀ in place.
        for a in 0..z {
            for b in 0..=a {
                let (na, nb) = (
                    self.n_cols.span(a * nv..a * nv + nf),
                    self.n_cols.span(b * nv..b * nv + nf),
                );
                let g = na
                    .iter()
                    .zip(&self.free)
                    .zip(nb)
                    .map(|((&x, &f), &y)| x * rho.at(f) * y)
                    .sum();
                self.gram.put(a * nv + b, g);
            }
        }
        let gram = &mut self.gram;
        for j in 0..z {
            let Some((done, rowj)) = gram.split_at_mut_checked(j * nv) else {
                return out_of_range(false);
            };
            let rowj = rowj.span_mut(..j + 1);
            for k in 0..j {
                let rowk = done.span(k * nv..k * nv + k + 1);
                let dot_d = rowj
                    .iter()
                    .zip(rowk)
                    .take(k)
                    .enumerate()
                    .map(|(i, (&a, &b))| a * b * done.at(i * nv + i));
                let s = rowj.at(k) - dot_d.sum::<f64>();
                rowj.put(k, s * self.inv.at(k));
            }
            let d = rowj.at(j)
                - rowj
                    .iter()
                    .take(j)
                    .enumerate()
                    .map(|(i, &a)| a * a * done.at(i * nv + i))
                    .sum::<f64>();
            if !(d > 0.0 && d.is_finite()) {
                return false;
            }
            rowj.put(j, d);
            self.inv.put(j, 1.0 / d);
        }
        true
    }

    /// Sub-level s's step on F into `delta` (order of `free`): the least-squares fit of its
    /// residual d_s − C_s·x along its directions, through T_s. Returns false (and a zero step)
    /// when the sub-level fixes no direction.
    pub(super) fn sub_step(
        &mut self,
        s: usize,
        c: &[f64],
        d: &[f64],
        x: &[f64],
        rows: Range<usize>,
        delta: &mut [f64],
    ) -> bool {
        let (nv, nf) = (self.nv, self.free.len());
        let Part { off, rank } = self.parts.at(s);
        let delta = delta.span_mut(..nf);
        delta.fill(0.0);
        if rank == 0 {
            return false;
        }
        for (r, &p) in self.rhs.iter_mut().zip(self.perm.span(rows.clone())) {
            *r = d.at(p) - dot(c.span(p * nv..(p + 1) * nv), x);
        }
        self.fit(s, rows, delta);
        self.apply_q(delta, off + rank);
        true
    }

    /// Every sub-level's step and the regularisation's at once from x, the kept working set's
    /// one pass: each sub-level's residual at x moved by the steps above it (on its rows'
    /// coordinates in Q, no product with C), its fit, then Q once, then the regularisation's
    /// step along N from there. The sum into `delta` (order of `free`).
    pub(super) fn all_steps(
        &mut self,
        (c, d, x): (&[f64], &[f64], &[f64]),
        rows: impl Fn(usize) -> Range<usize>,
        (rho, p): (&[f64], &[f64]),
        delta: &mut [f64],
    ) -> bool {
        let (nv, nf) = (self.nv, self.free.len());
        let delta = delta.span_mut(..nf);
        delta.fill(0.0);
        for s in 0..self.parts.len() {
            let Part { off, rank } = self.parts.at(s);
            if rank == 0 {
                continue;
            }
            let rows = rows(s);
            for ((r, &q), slot) in self.rhs.iter_mut().zip(self.perm.span(rows.clone())).zip(rows.clone()) {
                *r = d.at(q)
                    - dot(c.span(q * nv..(q + 1) * nv), x)
                    - dot(self.t.span(slot * nv..slot * nv + off), delta.span(..off));
            }
            self.fit(s, rows, delta);
        }
        let pivots = self.pivots();
        self.apply_q(delta, pivots);
        if pivots < nf {
            // The regularisation from the point the sub-levels' steps reach.
            let (mut point, mut extra) = (core::mem::take(&mut self.point), core::mem::take(&mut self.v));
            for (&f, &dk) in self.free.iter().zip(delta.iter()) {
                point.put(f, x.at(f) + dk);
            }
            self.final_step(pivots, rho, p, point.span(..nv), &mut extra);
            for (dk, &e) in delta.iter_mut().zip(&extra) {
                *dk += e;
            }
            (self.point, self.v) = (point, extra);
        }
        true
    }

    /// Sub-level s's fit through T_s of the residuals in `rhs` (its slots' order): its pivots'
    /// coordinates into `y[off..off + rank]`.
    fn fit(&mut self, s: usize, rows: Range<usize>, y: &mut [f64]) {
        let nv = self.nv;
        let Part { off, rank } = self.parts.at(s);
        if rank == 0 || nv == 0 {
            return;
        }
        let ns = rows.len();
        let t = self.t.span(rows.start * nv..rows.end * nv);
        let w = y.span_mut(off..off + rank);
        if ns == rank {
            // Independent rows: T_s is lower triangular; forward substitution.
            for (l, tl) in t.chunks_exact(nv).enumerate() {
                let tl = tl.span(off..off + l + 1);
                w.put(l, (self.rhs.at(l) - dot(tl.span(..l), w.span(..l))) / tl.at(l));
            }
            return;
        }
        // Dependent rows: least squares min ‖L·w − r_P‖² + ‖D·w − r_D‖² over the pivot rows' L
        // (lower triangular) and the dependent rows D. With u = L·w and E = D·L⁻¹ (each row
        // eᵀ = dᵀ·L⁻¹, by back substitution), u = r_P + Eᵀ·(I + E·Eᵀ)⁻¹·(r_D − E·r_P), whose
        // matrix is ≥ I: no normal equations of T, no loss of its conditioning squared.
        let k = ns - rank;
        let (Some((e, gram)), Some((rp, rd))) = (
            self.ls.split_at_mut_checked(k * rank),
            self.rhs.span_mut(..ns).split_at_mut_checked(rank),
        ) else {
            return out_of_range(());
        };
        for (j, ej) in e.chunks_exact_mut(rank).enumerate() {
            let d = t.span((rank + j) * nv + off..(rank + j) * nv + off + rank);
            // Lᵀ·e = d: upper triangular.
            for l in (0..rank).rev() {
                let acc = d.at(l) - (l + 1..rank).map(|i| t.at(i * nv + off + l) * ej.at(i)).sum::<f64>();
                ej.put(l, acc / t.at(l * nv + off + l));
            }
            rd.put(j, rd.at(j) - dot(ej, rp));
        }
        // (I + E·Eᵀ)·z = r_D − E·r_P by Cholesky (k × k, lower, row-major).
        let gram = gram.span_mut(..k * k);
        for a in 0..k {
            for b in 0..=a {
                let mut g = dot(e.span(a * rank..(a + 1) * rank), e.span(b * rank..(b + 1) * rank));
                if a == b {
                    g += 1.0;
                }
                g -= dot(gram.span(a * k..a * k + b), gram.span(b * k..b * k + b));
                let entry = if a == b { sqrt(g) } else { g / gram.at(b * k + b) };
                gram.put(a * k + b, entry);
            }
        }
        for a in 0..k {
            let z = (rd.at(a) - dot(gram.span(a * k..a * k + a), rd.span(..a))) / gram.at(a * k + a);
            rd.put(a, z);
        }
        for a in (0..k).rev() {
            let z = (rd.at(a) - (a + 1..k).map(|b| gram.at(b * k + a) * rd.at(b)).sum::<f64>()) / gram.at(a * k + a);
            rd.put(a, z);
        }
        // u = r_P + Eᵀ·z, then L·w = u.
        for (j, &z) in rd.iter().enumerate() {
            axpy(rp, e.span(j * rank..(j + 1) * rank), z);
        }
        for (l, tl) in t.chunks_exact(nv).take(rank).enumerate() {
            let tl = tl.span(off..off + l + 1);
            w.put(l, (rp.at(l) - dot(tl.span(..l), w.span(..l))) / tl.at(l));
        }
    }

    /// The regularisation's step into `delta`: min ½Σρ_i(x_i + δ_i − p_i)² along N (`off` the
    /// pivot count). Returns false when no direction is left.
    pub(super) fn final_step(&mut self, off: usize, rho: &[f64], p: &[f64], x: &[f64], delta: &mut [f64]) -> bool {
        let (nv, nf) = (self.nv, self.free.len());
        let z = nf - off;
        let delta = delta.span_mut(..nf);
        delta.fill(0.0);
        if z == 0 {
            return false;
        }
        let y = self.w.span_mut(..z);
        for (j, yj) in y.iter_mut().enumerate() {
            let nj = self.n_cols.span(j * nv..j * nv + nf);
            *yj = self
                .free
                .iter()
                .zip(nj)
                .map(|(&f, n)| n * rho.at(f) * (p.at(f) - x.at(f)))
                .sum();
        }
        let gram = &self.gram;
        for j in 0..z {
            let v = y.at(j) - dot(gram.span(j * nv..j * nv + j), y.span(..j));
            y.put(j, v);
        }
        for j in (0..z).rev() {
            let v = y.at(j) * self.inv.at(j) - (j + 1..z).map(|k| gram.at(k * nv + j) * y.at(k)).sum::<f64>();
            y.put(j, v);
        }
        for (j, &yj) in y.iter().enumerate() {
            axpy(delta, self.n_cols.span(j * nv..j * nv + nf), yj);
        }
        true
    }

    /// The pivot count: the directions the sub-levels fix.
    pub(super) fn pivots(&self) -> usize {
        self.parts.last().map_or(0, |p| p.off + p.rank)
    }

    /// Add to the gradient `g` (all variables) the multipliers of sub-levels `0..upto` that
    /// make it vanish on F, from the lowest of them up: −g's coordinates in Q give, on each
    /// sub-level's directions, its pivot rows' multipliers through T_tᵀ (its dependent rows get
    /// 0), whose part on the directions above is then taken off, and C_tᵀ·μ_t is added. Rows
    /// are `rows(t)` of `c`. What is left of `g` on the held variables are their prices.
    pub(super) fn add_multipliers(
        &mut self,
        upto: usize,
        c: &[f64],
        rows: impl Fn(usize) -> Range<usize>,
        g: &mut [f64],
    ) {
        let (nv, nf) = (self.nv, self.free.len());
        let last = match upto {
            0 => return,
            _ => self.pivots_through(upto - 1),
        };
        let y = self.v.span_mut(..nf);
        for (yk, &f) in y.iter_mut().zip(&self.free) {
            *yk = -g.at(f);
        }
        let mut v = core::mem::take(&mut self.v);
        self.apply_qt(v.span_mut(..nf), last);
        let y = v.span_mut(..nf);
        for t in (0..upto).rev() {
            let Part { off, rank } = self.parts.at(t);
            if rank == 0 || nv == 0 {
                continue;
            }
            let start = rows(t).start;
            let slots = self.t.span(start * nv..(start + rank) * nv);
            // T_tᵀ is upper triangular on the pivot rows: back substitution, in place.
            for l in (0..rank).rev() {
                let acc = y.at(off + l)
                    - (l + 1..rank)
                        .map(|j| slots.at(j * nv + off + l) * y.at(off + j))
                        .sum::<f64>();
                y.put(off + l, acc / slots.at(l * nv + off + l));
            }
            for (l, tl) in slots.chunks_exact(nv).enumerate() {
                let mu = y.at(off + l);
                axpy(y.span_mut(..off), tl.span(..off), -mu);
                let row = self.perm.at(start + l);
                axpy(g, c.span(row * nv..(row + 1) * nv), mu);
            }
        }
        self.v = v;
    }

    /// The pivots of sub-levels 0..=s.
    fn pivots_through(&self, s: usize) -> usize {
        let Part { off, rank } = self.parts.at(s);
        off + rank
    }
}
