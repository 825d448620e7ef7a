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
//! price, which bounds a level pins for those below) costs about one gradient per level. The
//! factors depend on J and W only (and on v where a level keeps its direction), so they are
//! kept while those repeat bit for bit.
//!
//! | symbol | field | meaning |
//! |---|---|---|
//! | C_s, d_s | `c`, `d` | rows and targets of sub-level s: √Q_k·[J_k, −v_k·e_α] and √Q_k·v_k, or e_α and 1 for the α fit |
//! | Y_s, Z_S | `basis` | columns `used[s]..used[s] + rank[s]`, and `final_used..` |
//! | R_s, P_s | `qr`, `perm` | the triangular factor of (C_{s,F}·Z_{s−1})ᵀ and its row order |

use alloc::vec;
use alloc::vec::Vec;
use core::ops::Range;

use nalgebra::{allocator::Allocator, DefaultAllocator, Dim};

use super::{dot, pivoted_qr, Held, Level, Prioritized};
use crate::active_set::{ldlt_solve, DenseKernels, PlainKernels};
use crate::bounds::Side;
use crate::math::sqrt;

/// The stationarity left on the free variables, relative to the level's gradient scale, that
/// still counts as zero. Round-off of a well-conditioned level leaves about 1e-15; an
/// ill-conditioned one that leaves more is declined (the active-set path solves it).
const STATIONARITY: f64 = 1e-10;

/// The kept path's workspace, built once. Per-tick vectors are compact: `f` arrays follow the
/// order of `free`, `w` arrays that of the allocator's `working`.
#[derive(Debug, Clone)]
pub(super) struct Kept {
    /// Whether `state` holds the final working set of a solved tick.
    pub(super) valid: bool,
    /// That working set (a single-point box counts as free: it is held anew every tick); an α
    /// as it stood after its own level.
    pub(super) state: Vec<Held>,
    /// The level of each sub-level, and whether it is the α fit ½(α − 1)² of a scaled level.
    sub_level: Vec<(usize, bool)>,
    /// First row of each sub-level (one entry more than sub-levels).
    row_start: Vec<usize>,
    /// Whether a direction-preserving level makes the rows depend on v.
    scaled: bool,
    /// The factors below are those of `key_state`, `key_j` (and `key_v` with a scaled level).
    factored: bool,
    key_state: Vec<Held>,
    key_j: Vec<f64>,
    key_v: Vec<f64>,
    /// Each row on the free and on the held variables (row-major, leading dimension nv).
    cf: Vec<f64>,
    cw: Vec<f64>,
    /// Targets, residuals (at the final iterate after the proof), 1 / ‖row‖² (0 for a zero row).
    d: Vec<f64>,
    res: Vec<f64>,
    inv_norm2: Vec<f64>,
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
    /// The iterate on F and on W, u_p on F, a gradient with multipliers added on F and on W,
    /// coordinates along a block of the basis.
    xf: Vec<f64>,
    xw: Vec<f64>,
    pf: Vec<f64>,
    gf: Vec<f64>,
    gw: Vec<f64>,
    w: Vec<f64>,
}

impl Kept {
    pub(super) fn new(levels: &[Level], m: usize, n: usize, nv: usize) -> Self {
        let mut sub_level = Vec::new();
        let mut row_start = vec![0];
        for (k, level) in levels.iter().enumerate() {
            sub_level.push((k, false));
            row_start.push(row_start[row_start.len() - 1] + level.rows.len());
            if level.scale {
                sub_level.push((k, true));
                row_start.push(row_start[row_start.len() - 1] + 1);
            }
        }
        let (subs, rows) = (sub_level.len(), row_start[row_start.len() - 1]);
        Self {
            valid: false,
            state: vec![Held::Free; nv],
            sub_level,
            row_start,
            scaled: levels.iter().any(|l| l.scale),
            factored: false,
            key_state: vec![Held::Free; nv],
            key_j: vec![0.0; m * n],
            key_v: vec![0.0; m],
            cf: vec![0.0; rows * nv],
            cw: vec![0.0; rows * nv],
            d: vec![0.0; rows],
            res: vec![0.0; rows],
            inv_norm2: vec![0.0; rows],
            cmax: vec![0.0; subs],
            used: vec![0; subs],
            rank: vec![0; subs],
            j2: vec![0.0; levels.len()],
            qr: vec![0.0; rows * nv],
            tau: vec![0.0; rows],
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
            xf: vec![0.0; nv],
            xw: vec![0.0; nv],
            pf: vec![0.0; nv],
            gf: vec![0.0; nv],
            gw: vec![0.0; nv],
            w: vec![0.0; nv],
        }
    }

    /// Forget the working set and the factors (a new run).
    pub(super) fn forget(&mut self) {
        self.valid = false;
        self.factored = false;
    }

    /// Sub-levels, the final regularisation not counted.
    pub(super) fn subs(&self) -> usize {
        self.sub_level.len()
    }
}

/// C_r·x − d_r for each row r in `rows` (x = (x_F, x_W)).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn residuals(
    res: &mut [f64],
    cf: &[f64],
    cw: &[f64],
    d: &[f64],
    xf: &[f64],
    xw: &[f64],
    rows: Range<usize>,
    nv: usize,
) {
    for r in rows {
        let (f, w) = (&cf[r * nv..r * nv + xf.len()], &cw[r * nv..r * nv + xw.len()]);
        res[r] = dot(f, xf) + dot(w, xw) - d[r];
    }
}

/// g += a·C_r on F and on W.
#[inline(always)]
fn add_row(gf: &mut [f64], gw: &mut [f64], cf: &[f64], cw: &[f64], r: usize, nv: usize, a: f64) {
    let (k, nw) = (gf.len(), gw.len());
    for (g, &c) in gf.iter_mut().zip(&cf[r * nv..r * nv + k]) {
        *g += c * a;
    }
    for (g, &c) in gw.iter_mut().zip(&cw[r * nv..r * nv + nw]) {
        *g += c * a;
    }
}

/// w_c = −(basis column first + c)ᵀ·g_F for c < w.len().
#[inline(always)]
fn project(w: &mut [f64], basis: &[f64], gf: &[f64], first: usize, nv: usize) {
    let k = gf.len();
    for (c, wc) in w.iter_mut().enumerate() {
        *wc = -dot(&basis[(first + c) * nv..(first + c) * nv + k], gf);
    }
}

/// x_F += Σ_c w_c·(basis column first + c).
#[inline(always)]
fn step(xf: &mut [f64], basis: &[f64], w: &[f64], first: usize, nv: usize) {
    let k = xf.len();
    for (c, &wc) in w.iter().enumerate() {
        for (x, &t) in xf.iter_mut().zip(&basis[(first + c) * nv..(first + c) * nv + k]) {
            *x += t * wc;
        }
    }
}

impl<M: Dim, N: Dim> Prioritized<M, N>
where
    DefaultAllocator: Allocator<M> + Allocator<N>,
{
    /// Hold the previous tick's final working set and solve every level once. `true` with the
    /// answer in `x`, the working set in `working`, the prices in `lambda`, the pins, the
    /// sub-levels' working sets in `pending` and the per-level report filled when the answer is
    /// proven to be the lexicographic optimum; `false` (nothing decided) when not. `start`
    /// holds the free actuators' starting values, `anchor` u_p (actuator units).
    pub(super) fn solve_kept(
        &mut self,
        jacobian: &[f64],
        lower: &[f64],
        upper: &[f64],
        start: &[f64],
        anchor: &[f64],
    ) -> bool {
        let (n, nv) = (self.n(), self.nv);
        self.working.clear();
        self.kept.free.clear();
        for i in 0..nv {
            let (lo, hi) = if i < n { (lower[i], upper[i]) } else { (0.0, 1.0) };
            (self.lo[i], self.hi[i]) = (lo, hi);
            self.pinned[i] = lo == hi;
            let held = if lo == hi {
                self.pinned_by[i] = usize::MAX;
                Held::Lower
            } else {
                self.kept.state[i]
            };
            self.state[i] = held;
            let bound = match held {
                Held::Free => {
                    let t = self.kept.free.len();
                    (self.kept.xf[t], self.kept.pf[t]) = if i < n { (start[i], anchor[i]) } else { (1.0, 0.0) };
                    self.kept.free.push(i);
                    continue;
                }
                Held::Lower => lo,
                Held::Upper => hi,
            };
            if !bound.is_finite() {
                return false;
            }
            self.kept.xw[self.working.len()] = bound;
            self.working.push(i);
        }
        if !self.kept_factors(jacobian) {
            return false;
        }
        self.kept_targets();
        self.kept_steps();
        // Inside the box within the boundary tolerance; a free variable that close to a bound
        // is put on it (round-off of a level that drives it there), as a held one would be.
        let (tol, kp) = (self.settings.boundary_tolerance, &mut self.kept);
        for (&i, xi) in kp.free.iter().zip(&mut kp.xf) {
            let (lo, hi) = (self.lo[i], self.hi[i]);
            if !(xi.is_finite() && *xi >= lo - tol && *xi <= hi + tol) {
                return false;
            }
            if *xi >= hi - tol {
                *xi = hi;
            } else if *xi <= lo + tol {
                *xi = lo;
            }
            self.x[i] = *xi;
        }
        for (&i, &xi) in self.working.iter().zip(&kp.xw) {
            self.x[i] = xi;
        }
        if !self.kept_verify(anchor) {
            return false;
        }
        self.kept_report();
        true
    }

    /// The rows of every sub-level and their nested factors, unless J, W (and v) repeat.
    fn kept_factors(&mut self, jacobian: &[f64]) -> bool {
        let (m, n, nv) = (self.m(), self.n(), self.nv);
        let kp = &mut self.kept;
        let same_v = !kp.scaled || kp.key_v[..] == self.v[..];
        if kp.factored && same_v && kp.key_state[..] == self.state[..] && kp.key_j[..] == jacobian[..m * n] {
            return true;
        }
        kp.factored = false;
        kp.key_state.copy_from_slice(&self.state);
        kp.key_j.copy_from_slice(&jacobian[..m * n]);
        kp.key_v.copy_from_slice(&self.v);
        let (k, nw) = (kp.free.len(), self.working.len());
        // The rows, split into F and W: √Q·[J, −v·e_α] for a level, e_α for an α fit.
        let sq = self.weights.sqrt_q().as_slice();
        kp.j2.fill(0.0);
        for (s, &(level, fit)) in kp.sub_level.iter().enumerate() {
            let alpha = self.alpha_var[level];
            let (r0, r1) = (kp.row_start[s], kp.row_start[s + 1]);
            let rows = if fit { &[][..] } else { &self.levels[level].rows[..] };
            let entry = |q: usize, i: usize| -> f64 {
                if fit {
                    return if Some(i) == alpha { 1.0 } else { 0.0 };
                }
                let row = rows[q];
                if i < n {
                    sq[row] * jacobian[row + i * m]
                } else if Some(i) == alpha {
                    -sq[row] * self.v[row]
                } else {
                    0.0
                }
            };
            for q in 0..r1 - r0 {
                let r = r0 + q;
                for (t, &i) in kp.free.iter().enumerate() {
                    kp.cf[r * nv + t] = entry(q, i);
                }
                for (t, &i) in self.working.iter().enumerate() {
                    kp.cw[r * nv + t] = entry(q, i);
                }
                let norm2 = dot(&kp.cf[r * nv..r * nv + k], &kp.cf[r * nv..r * nv + k])
                    + dot(&kp.cw[r * nv..r * nv + nw], &kp.cw[r * nv..r * nv + nw]);
                kp.inv_norm2[r] = if norm2 > 0.0 { 1.0 / norm2 } else { 0.0 };
                if !fit {
                    kp.j2[level] += (0..n).map(|i| entry(q, i) * entry(q, i)).sum::<f64>();
                }
            }
            let cmax = (0..nv)
                .map(|i| (0..r1 - r0).map(|q| entry(q, i) * entry(q, i)).sum::<f64>())
                .fold(0.0_f64, f64::max);
            kp.cmax[s] = sqrt(cmax);
        }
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
            // (C_{s,F}·Z_{s−1})ᵀ, z × rows.
            let blk = &mut kp.qr[nv * r0..nv * r1];
            for q in 0..rows {
                let cf = &kp.cf[(r0 + q) * nv..(r0 + q) * nv + k];
                for b in 0..z {
                    blk[b + q * nv] = dot(&kp.basis[(used + b) * nv..(used + b) * nv + k], cf);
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
            // Z_{s−1}·Q = [Y_s Z_s]: each basis row through the reflectors in order.
            for j in 0..r {
                let (tau, v) = (kp.tau[r0 + j], &blk[j * nv + j + 1..j * nv + z]);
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
        let sq = self.weights.sqrt_q().as_slice();
        let kp = &mut self.kept;
        for (s, &(level, fit)) in kp.sub_level.iter().enumerate() {
            let r0 = kp.row_start[s];
            if fit {
                kp.d[r0] = 1.0;
                continue;
            }
            let scaled = self.alpha_var[level].is_some();
            for (q, &row) in self.levels[level].rows.iter().enumerate() {
                kp.d[r0 + q] = if scaled { 0.0 } else { sq[row] * self.v[row] };
            }
        }
    }

    /// Each level's least-squares step along its Y_s, then the regularisation along Z_S.
    fn kept_steps(&mut self) {
        let (nv, nw) = (self.nv, self.working.len());
        let kp = &mut self.kept;
        let k = kp.free.len();
        // Slices, not the vectors: stores through them then cannot move the vectors' buffers.
        let (cf, cw, d, qr, perm, basis) = (
            &kp.cf[..],
            &kp.cw[..],
            &kp.d[..],
            &kp.qr[..],
            &kp.perm[..],
            &kp.basis[..],
        );
        let (res, w, xf, xw) = (&mut kp.res[..], &mut kp.w[..], &mut kp.xf[..k], &kp.xw[..nw]);
        for s in 0..kp.sub_level.len() {
            let r = kp.rank[s];
            if r == 0 {
                continue;
            }
            let (r0, r1) = (kp.row_start[s], kp.row_start[s + 1]);
            residuals(res, cf, cw, d, xf, xw, r0..r1, nv);
            let (rows, blk, perm) = (r1 - r0, &qr[nv * r0..nv * r1], &perm[r0..r1]);
            if r == rows {
                // R_sᵀ·w = −P_sᵀ·res (lower triangular).
                for i in 0..r {
                    let mut acc = -res[r0 + perm[i]];
                    for j in 0..i {
                        acc -= blk[j + i * nv] * w[j];
                    }
                    w[i] = acc / blk[i + i * nv];
                }
            } else {
                // R_s·R_sᵀ·w = −R_s·P_sᵀ·res.
                for i in 0..r {
                    w[i] = -(i..rows).map(|c| blk[i + c * nv] * res[r0 + perm[c]]).sum::<f64>();
                }
                ldlt_solve(&kp.gram[nv * r0..], nv, r, &kp.gram_inv[r0..], w);
            }
            step(xf, basis, &w[..r], kp.used[s], nv);
        }
        let used = kp.final_used;
        if k > used {
            let gf = &mut kp.gf[..k];
            // gf as scratch: R_F·(x_F − u_p,F).
            for ((g, &r), (&x, &p)) in gf.iter_mut().zip(&kp.rf).zip(xf.iter().zip(&kp.pf)) {
                *g = r * (x - p);
            }
            project(&mut w[..k - used], basis, gf, used, nv);
            ldlt_solve(&kp.rl, nv, k - used, &kp.rl_inv, w);
            step(xf, basis, &w[..k - used], used, nv);
        }
    }

    /// The proof, level by level: the gradient plus the multipliers of the levels above
    /// vanishes on F; every held bound's price has its sign unless a level above pinned it;
    /// bounds priced above the pin threshold are pinned for the levels below.
    fn kept_verify(&mut self, anchor: &[f64]) -> bool {
        let (n, nv, nw) = (self.n(), self.nv, self.working.len());
        let xmax = self.x.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        let rw = self.weights.r().as_slice();
        let kp = &mut self.kept;
        let (k, subs) = (kp.free.len(), kp.sub_level.len());
        let (cf, cw, d, qr, perm, basis) = (
            &kp.cf[..],
            &kp.cw[..],
            &kp.d[..],
            &kp.qr[..],
            &kp.perm[..],
            &kp.basis[..],
        );
        let (res, w, gf, gw) = (&mut kp.res[..], &mut kp.w[..], &mut kp.gf[..k], &mut kp.gw[..nw]);
        let (xf, xw, pf, rf) = (&kp.xf[..k], &kp.xw[..nw], &kp.pf[..k], &kp.rf[..k]);
        residuals(res, cf, cw, d, xf, xw, 0..kp.row_start[subs], nv);
        for s in 0..=subs {
            // The raw gradient and its scale (as the active-set path computes them).
            let scale = if s < subs {
                gf.fill(0.0);
                gw.fill(0.0);
                let (r0, r1) = (kp.row_start[s], kp.row_start[s + 1]);
                for (r, &e) in res.iter().enumerate().take(r1).skip(r0) {
                    add_row(gf, gw, cf, cw, r, nv, e);
                }
                let dnorm = sqrt(dot(&d[r0..r1], &d[r0..r1]));
                kp.cmax[s] * dnorm + kp.cmax[s] * kp.cmax[s] * xmax
            } else {
                for ((g, &r), (&x, &p)) in gf.iter_mut().zip(rf).zip(xf.iter().zip(pf)) {
                    *g = r * (x - p);
                }
                for (t, &i) in self.working.iter().enumerate() {
                    gw[t] = if i < n { rw[i] * (xw[t] - anchor[i]) } else { 0.0 };
                    self.g[i] = gw[t];
                }
                let (mut b, mut h) = (0.0_f64, 0.0_f64);
                for (&r, &p) in rw.iter().zip(&anchor[..n]) {
                    b = b.max(r * p.abs());
                    h = h.max(r);
                }
                b + h * xmax
            }
            .max(f64::MIN_POSITIVE);
            // The multipliers of the levels above, from the lowest up.
            for j in (0..s).rev() {
                let r = kp.rank[j];
                if r == 0 {
                    continue;
                }
                let (r0, used) = (kp.row_start[j], kp.used[j]);
                project(&mut w[..r], basis, gf, used, nv);
                // R_j·μ = −Y_jᵀ·g_F, then the rows' multiples into g.
                let blk = &qr[nv * r0..];
                for i in (0..r).rev() {
                    let mut acc = w[i];
                    for c in i + 1..r {
                        acc -= blk[i + c * nv] * w[c];
                    }
                    w[i] = acc / blk[i + i * nv];
                }
                for i in 0..r {
                    add_row(gf, gw, cf, cw, r0 + perm[r0 + i], nv, w[i]);
                }
            }
            if !gf.iter().all(|g| g.abs() <= STATIONARITY * scale) {
                return false;
            }
            let threshold = -self.settings.kkt_tolerance * scale;
            self.pending[s].clear();
            for (t, &i) in self.working.iter().enumerate() {
                let lambda = if self.state[i] == Held::Lower { gw[t] } else { -gw[t] };
                self.lambda[i] = lambda;
                if self.pinned[i] {
                    continue;
                }
                // (A NaN price fails too.)
                if lambda.is_nan() || lambda < threshold {
                    return false;
                }
                if i < n {
                    let side = if self.state[i] == Held::Lower {
                        Side::Lower
                    } else {
                        Side::Upper
                    };
                    self.pending[s].push((i, side));
                }
            }
            if s < subs {
                let (level, pin) = (kp.sub_level[s].0, self.settings.pin_tolerance * scale);
                for &i in &self.working {
                    if !self.pinned[i] && self.lambda[i] > pin {
                        self.pinned[i] = true;
                        self.pinned_by[i] = level;
                        self.pinned_price[i] = self.lambda[i];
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
        let sq = self.weights.sqrt_q().as_slice();
        let umax = self.x[..n].iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        let kp = &self.kept;
        for (s, &(level, fit)) in kp.sub_level.iter().enumerate() {
            if fit {
                continue;
            }
            let alpha = self.alpha_var[level].map(|a| self.x[a]);
            let (mut e2, mut v2) = (0.0, 0.0);
            for (q, &row) in self.levels[level].rows.iter().enumerate() {
                let wv = sq[row] * self.v[row];
                let e = kp.res[kp.row_start[s] + q] + alpha.map_or(0.0, |a| (a - 1.0) * wv);
                e2 += e * e;
                v2 += wv * wv;
            }
            let report = &mut self.reports[level];
            report.measure(e2, sqrt(v2) + sqrt(kp.j2[level]) * umax, alpha);
            (report.iterations, report.converged) = (1 + usize::from(alpha.is_some()), true);
        }
    }
}
