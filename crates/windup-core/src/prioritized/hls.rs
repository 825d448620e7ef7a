//! The hierarchy on a fixed free set: one complete orthogonal decomposition of every sub-level's
//! rows on the free variables F, the step each sub-level takes along its own directions, the
//! final regularisation's step along what is left, and the multipliers of the levels above a
//! sub-level (see "One working set" in the [parent module](super)).
//!
//! | symbol | field | meaning |
//! |---|---|---|
//! | A_s | rows of `c` on `free` | sub-level s's rows on F |
//! | B = [V_1 … V_S N] | `b` | an orthogonal nf × nf matrix: V_s the directions sub-level s fixes, N the ones no sub-level fixes |
//! | T_s = A_s·V_s | `t` | sub-level s's rows in pivot order on V_s: lower triangular on its pivot rows |
//! | r_s | `parts[s].rank` | sub-level s's rank on the directions the sub-levels above left |
//! | Nᵀ·diag(ρ_F)·N | `gram` | the regularisation's normal matrix (LDLᵀ) |

use alloc::vec;
use alloc::vec::Vec;
use core::ops::Range;

use crate::active_set::dot;
use crate::math::sqrt;

/// Where one sub-level sits in `b`: its directions are columns `off..off + rank`.
#[derive(Debug, Clone, Copy, Default)]
struct Part {
    off: usize,
    rank: usize,
}

/// The decomposition's workspace, sized once for `nv` variables and `rows` rows.
#[derive(Debug, Clone)]
pub(super) struct Hls {
    nv: usize,
    /// The free variables, ascending.
    pub(super) free: Vec<usize>,
    /// B, row-major (leading dimension nv): row k belongs to variable `free[k]`.
    b: Vec<f64>,
    /// Each row's projection on the directions left when its sub-level was reached, then its
    /// coordinates after the sub-level's reflectors (row-major, leading dimension nv, the
    /// columns of `b`): T_s's row for a pivot, the remainder (below the rank tolerance) past
    /// the rank for a dependent row.
    t: Vec<f64>,
    /// Rows in pivot order, slots as in the caller's rows (each sub-level its own range).
    perm: Vec<usize>,
    /// Each slot's norm² left on the directions not yet pivoted.
    norm2: Vec<f64>,
    parts: Vec<Part>,
    /// How many sub-levels are factored for `free`, and whether the regularisation is.
    factored: usize,
    final_factored: bool,
    /// LDLᵀ of Nᵀ·diag(ρ_F)·N (leading dimension nv) and 1 / D.
    gram: Vec<f64>,
    inv: Vec<f64>,
    /// The closest any rank decision since [`Hls::reset_margin`] came to its tolerance, as a
    /// factor ≥ 1 (a pivot's norm over the tolerance, or the tolerance over the largest norm
    /// left when the rows remaining count as dependent); +∞ with none.
    margin: f64,
    /// Scratch: a reflector, a sub-level's coordinates, a least-squares copy of T_s.
    refl: Vec<f64>,
    w: Vec<f64>,
    ls: Vec<f64>,
    rhs: Vec<f64>,
}

impl Hls {
    pub(super) fn new(nv: usize, rows: usize, subs: usize) -> Self {
        Self {
            nv,
            free: Vec::with_capacity(nv),
            b: vec![0.0; nv * nv],
            t: vec![0.0; rows * nv],
            perm: vec![0; rows],
            norm2: vec![0.0; rows],
            parts: vec![Part::default(); subs],
            factored: 0,
            final_factored: false,
            margin: f64::INFINITY,
            gram: vec![0.0; nv * nv],
            inv: vec![0.0; nv],
            refl: vec![0.0; nv],
            w: vec![0.0; nv.max(rows)],
            ls: vec![0.0; rows * nv],
            rhs: vec![0.0; rows],
        }
    }

    /// Forget the factor: the free set changed.
    pub(super) fn invalidate(&mut self) {
        self.factored = 0;
        self.final_factored = false;
    }

    /// Start a tick's count of close rank decisions.
    pub(super) fn reset_margin(&mut self) {
        self.margin = f64::INFINITY;
    }

    /// See the field.
    pub(super) fn margin(&self) -> f64 {
        self.margin
    }

    /// How many sub-levels are factored.
    pub(super) fn factored(&self) -> usize {
        self.factored
    }

    /// Sub-level s's rank on F (its pivot count), once factored.
    pub(super) fn rank(&self, s: usize) -> usize {
        self.parts[s].rank
    }

    /// The first column of `b` no sub-level up to `s` (exclusive) fixes.
    fn left_after(&self, s: usize) -> usize {
        match s {
            0 => 0,
            _ => self.parts[s - 1].off + self.parts[s - 1].rank,
        }
    }

    /// Factor the next sub-level, whose rows of `c` (row-major, leading dimension nv) are
    /// `rows`: project them on the directions the sub-levels above left, then a Householder QR
    /// of those projections with row pivoting (largest remaining norm first, the lowest slot on
    /// a tie). A row whose remaining norm is at most `tol` (the rank tolerance times the
    /// sub-level's scale) is dependent, and so are all after it: the rank is decided on the
    /// rows themselves, not on a product of them, so it resolves singular values down to
    /// round-off of the rows.
    pub(super) fn factor_next(&mut self, c: &[f64], rows: Range<usize>, tol: f64) {
        let (nv, nf, s) = (self.nv, self.free.len(), self.factored);
        if s == 0 {
            self.b[..nf * nv].fill(0.0);
            for k in 0..nf {
                self.b[k * nv + k] = 1.0;
            }
        }
        let off = self.left_after(s);
        let z = nf - off;
        for (slot, i) in rows.clone().enumerate() {
            let start = rows.start + slot;
            self.perm[start] = i;
            let (row, ti) = (&c[i * nv..(i + 1) * nv], &mut self.t[i * nv..(i + 1) * nv]);
            if off == 0 {
                // Nothing fixed yet: B = I.
                for (k, &f) in self.free.iter().enumerate() {
                    ti[k] = row[f];
                }
            } else {
                ti[off..nf].fill(0.0);
                for (k, &f) in self.free.iter().enumerate() {
                    let a = row[f];
                    if a != 0.0 {
                        for (x, &bk) in ti[off..nf].iter_mut().zip(&self.b[k * nv + off..k * nv + nf]) {
                            *x += a * bk;
                        }
                    }
                }
            }
            self.norm2[start] = dot(&ti[off..nf], &ti[off..nf]);
        }
        let ns = rows.len();
        let tol2 = tol * tol;
        let mut rank = 0;
        while rank < ns.min(z) {
            let first = rows.start + rank;
            let mut best = first;
            for slot in first + 1..rows.end {
                if self.norm2[slot] > self.norm2[best] {
                    best = slot;
                }
            }
            // (Also stops on NaN.)
            if !(self.norm2[best] > tol2) {
                if self.norm2[best] > 0.0 {
                    self.margin = self.margin.min(tol / sqrt(self.norm2[best]));
                }
                break;
            }
            if tol > 0.0 {
                self.margin = self.margin.min(sqrt(self.norm2[best]) / tol);
            }
            self.perm.swap(first, best);
            self.norm2.swap(first, best);
            let p = self.perm[first];
            let col = off + rank;
            // The reflector H = I − τ·w·wᵀ, w = (1, v), mapping row p's coordinates col..nf to
            // (β, 0, …).
            let tp = &mut self.t[p * nv..(p + 1) * nv];
            let x0 = tp[col];
            let norm = sqrt(dot(&tp[col..nf], &tp[col..nf]));
            let beta = if x0 >= 0.0 { -norm } else { norm };
            let v0 = x0 - beta;
            let tau = -v0 / beta;
            let len = nf - col;
            self.refl[0] = 1.0;
            for (r, &x) in self.refl[1..len].iter_mut().zip(&tp[col + 1..nf]) {
                *r = x / v0;
            }
            tp[col] = beta;
            tp[col + 1..nf].fill(0.0);
            let w = &self.refl[..len];
            for slot in first + 1..rows.end {
                let q = self.perm[slot];
                let tq = &mut self.t[q * nv + col..q * nv + nf];
                reflect(tq, w, tau);
                // Afresh, not downdated: a downdate cancels exactly when the row is dependent.
                self.norm2[slot] = dot(&tq[1..], &tq[1..]);
            }
            for k in 0..nf {
                reflect(&mut self.b[k * nv + col..k * nv + nf], w, tau);
            }
            rank += 1;
        }
        self.parts[s] = Part { off, rank };
        self.factored += 1;
    }

    /// Factor the regularisation ½Σρ_i(x_i − p_i)² on the directions no sub-level fixes
    /// (after all `subs` sub-levels are factored). False if its normal matrix is not
    /// numerically positive definite, which R > 0 rules out unless the data overflowed.
    pub(super) fn factor_final(&mut self, rho: &[f64], subs: usize) -> bool {
        let (nv, nf) = (self.nv, self.free.len());
        let off = self.left_after(subs);
        let z = nf - off;
        for a in 0..z {
            for bcol in a..z {
                let mut s = 0.0;
                for (k, &f) in self.free.iter().enumerate() {
                    s += self.b[k * nv + off + a] * rho[f] * self.b[k * nv + off + bcol];
                }
                self.gram[bcol * nv + a] = s;
            }
        }
        // LDLᵀ, lower triangle (row bcol ≥ a at gram[bcol·nv + a]).
        for j in 0..z {
            let mut d = self.gram[j * nv + j];
            for k in 0..j {
                let l = self.gram[j * nv + k];
                d -= l * l * self.gram[k * nv + k];
            }
            if !(d > 0.0 && d.is_finite()) {
                return false;
            }
            self.gram[j * nv + j] = d;
            self.inv[j] = 1.0 / d;
            for i in j + 1..z {
                let mut s = self.gram[i * nv + j];
                for k in 0..j {
                    s -= self.gram[i * nv + k] * self.gram[j * nv + k] * self.gram[k * nv + k];
                }
                self.gram[i * nv + j] = s * self.inv[j];
            }
        }
        self.final_factored = true;
        true
    }

    /// Whether the regularisation is factored.
    pub(super) fn final_factored(&self) -> bool {
        self.final_factored
    }

    /// Sub-level s's step on F into `delta` (order of `free`): the least-squares fit of its
    /// residual d_s − C_s·x along V_s, through T_s. Returns false (and a zero step) when the
    /// sub-level fixes no direction.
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
        let Part { off, rank } = self.parts[s];
        delta[..nf].fill(0.0);
        if rank == 0 {
            return false;
        }
        let ns = rows.len();
        for (slot, r) in self.rhs[..ns].iter_mut().enumerate() {
            let p = self.perm[rows.start + slot];
            *r = d[p] - dot(&c[p * nv..(p + 1) * nv], x);
        }
        let w = &mut self.w[..rank];
        if ns == rank {
            // Independent rows: T_s is lower triangular; forward substitution.
            for l in 0..rank {
                let tl = &self.t[self.perm[rows.start + l] * nv + off..];
                let mut acc = self.rhs[l];
                for j in 0..l {
                    acc -= tl[j] * w[j];
                }
                w[l] = acc / tl[l];
            }
        } else {
            // Dependent rows: least squares through a Householder QR of T_s (ns × rank,
            // column-major copy in `ls`), never its normal equations.
            let ls = &mut self.ls[..ns * rank];
            for slot in 0..ns {
                let tl = &self.t[self.perm[rows.start + slot] * nv + off..];
                for j in 0..rank {
                    ls[j * ns + slot] = if slot < rank && j > slot { 0.0 } else { tl[j] };
                }
            }
            let rhs = &mut self.rhs[..ns];
            for j in 0..rank {
                let (head, tail) = ls.split_at_mut((j + 1) * ns);
                let colj = &mut head[j * ns..];
                let norm = sqrt(dot(&colj[j..], &colj[j..]));
                let x0 = colj[j];
                let beta = if x0 >= 0.0 { -norm } else { norm };
                let v0 = x0 - beta;
                let tau = -v0 / beta;
                for v in &mut colj[j + 1..] {
                    *v /= v0;
                }
                colj[j] = 1.0;
                for col in tail.chunks_mut(ns).take(rank - j - 1) {
                    reflect(&mut col[j..], &colj[j..], tau);
                }
                reflect(&mut rhs[j..], &colj[j..], tau);
                colj[j] = beta;
            }
            for l in (0..rank).rev() {
                let mut acc = rhs[l];
                for j in l + 1..rank {
                    acc -= ls[j * ns + l] * w[j];
                }
                w[l] = acc / ls[l * ns + l];
            }
        }
        for (k, dk) in delta[..nf].iter_mut().enumerate() {
            *dk = dot(&self.b[k * nv + off..k * nv + off + rank], w);
        }
        true
    }

    /// The regularisation's step into `delta`: min ½Σρ_i(x_i + δ_i − p_i)² along N. Returns
    /// false when no direction is left.
    pub(super) fn final_step(&mut self, subs: usize, rho: &[f64], p: &[f64], x: &[f64], delta: &mut [f64]) -> bool {
        let (nv, nf) = (self.nv, self.free.len());
        let off = self.left_after(subs);
        let z = nf - off;
        delta[..nf].fill(0.0);
        if z == 0 {
            return false;
        }
        let y = &mut self.w[..z];
        y.fill(0.0);
        for (k, &f) in self.free.iter().enumerate() {
            let g = rho[f] * (p[f] - x[f]);
            for (yc, &bk) in y.iter_mut().zip(&self.b[k * nv + off..k * nv + nf]) {
                *yc += bk * g;
            }
        }
        for j in 0..z {
            let mut s = y[j];
            for k in 0..j {
                s -= self.gram[j * nv + k] * y[k];
            }
            y[j] = s;
        }
        for j in (0..z).rev() {
            let mut s = y[j] * self.inv[j];
            for k in j + 1..z {
                s -= self.gram[k * nv + j] * y[k];
            }
            y[j] = s;
        }
        for (k, dk) in delta[..nf].iter_mut().enumerate() {
            *dk = dot(&self.b[k * nv + off..k * nv + nf], y);
        }
        true
    }

    /// Add to the gradient `g` (all variables) the multipliers of sub-levels `0..upto` that
    /// make it vanish on F, from the lowest of them up: for sub-level t, the coordinates of
    /// −g on V_t fix its pivot rows' multipliers through T_tᵀ (its dependent rows get 0), and
    /// C_tᵀ·μ_t is added. Rows are `rows(t)` of `c`. What is left of `g` on the held variables
    /// are their prices.
    pub(super) fn add_multipliers(
        &mut self,
        upto: usize,
        c: &[f64],
        rows: impl Fn(usize) -> Range<usize>,
        g: &mut [f64],
    ) {
        let nv = self.nv;
        for t in (0..upto).rev() {
            let Part { off, rank } = self.parts[t];
            if rank == 0 {
                continue;
            }
            let start = rows(t).start;
            let cv = &mut self.w[..rank];
            cv.fill(0.0);
            for (k, &f) in self.free.iter().enumerate() {
                let gk = g[f];
                for (x, &bk) in cv.iter_mut().zip(&self.b[k * nv + off..k * nv + off + rank]) {
                    *x -= bk * gk;
                }
            }
            // T_tᵀ is upper triangular on the pivot rows: back substitution.
            for l in (0..rank).rev() {
                let mut acc = cv[l];
                for j in l + 1..rank {
                    acc -= self.t[self.perm[start + j] * nv + off + l] * cv[j];
                }
                cv[l] = acc / self.t[self.perm[start + l] * nv + off + l];
            }
            for (l, &mu) in cv.iter().enumerate() {
                let row = &c[self.perm[start + l] * nv..(self.perm[start + l] + 1) * nv];
                for (gi, &ci) in g.iter_mut().zip(row) {
                    *gi += mu * ci;
                }
            }
        }
    }
}

/// x ← (I − τ·w·wᵀ)·x.
#[inline]
fn reflect(x: &mut [f64], w: &[f64], tau: f64) {
    let s = tau * dot(x, w);
    for (xi, &wi) in x.iter_mut().zip(w) {
        *xi -= s * wi;
    }
}
