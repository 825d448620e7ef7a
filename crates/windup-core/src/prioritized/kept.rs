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

use nalgebra::{allocator::Allocator, DefaultAllocator, Dim};

use super::{dot, pivoted_qr, Held, Level, Prioritized};
use crate::active_set::{ldlt_solve, DenseKernels, PlainKernels};
use crate::bounds::Side;
use crate::math::sqrt;

/// The stationarity left on the free variables, relative to the level's gradient scale, that
/// still counts as zero. Round-off of a well-conditioned level leaves about 1e-15; an
/// ill-conditioned one that leaves more is declined (the active-set path solves it).
const STATIONARITY: f64 = 1e-10;

/// The kept path's workspace, built once.
#[derive(Debug, Clone)]
pub(super) struct Kept {
    /// Whether `state` holds the final working set of a solved tick.
    pub(super) valid: bool,
    /// That working set (a single-point box counts as free: it is held anew every tick); an α
    /// as it stood after its own level.
    pub(super) state: Vec<Held>,
    /// The level of each sub-level, and whether it is the α fit ½(α − 1)² of a scaled level.
    sub_level: Vec<(usize, bool)>,
    /// First row of each sub-level in `c` (one entry more than sub-levels).
    row_start: Vec<usize>,
    /// Whether a direction-preserving level makes the rows depend on v.
    scaled: bool,
    /// The factors below are those of `key_state`, `key_j` (and `key_v` with a scaled level).
    factored: bool,
    key_state: Vec<Held>,
    key_j: Vec<f64>,
    key_v: Vec<f64>,
    /// Rows (row-major, rows × nv), targets, 1 / ‖row‖² (0 for a zero row), residuals.
    c: Vec<f64>,
    d: Vec<f64>,
    inv_norm2: Vec<f64>,
    res: Vec<f64>,
    /// Per sub-level: the largest column norm of its rows, its first column in `basis`, rank.
    cmax: Vec<f64>,
    used: Vec<usize>,
    rank: Vec<usize>,
    /// Per sub-level s, columns `nv·row_start[s]..`: the pivoted QR (leading dimension nv) and,
    /// when its rows are dependent on F, the LDLᵀ of R_s·R_sᵀ (1 / D in `gram_inv`).
    qr: Vec<f64>,
    tau: Vec<f64>,
    perm: Vec<usize>,
    colnorm: Vec<f64>,
    gram: Vec<f64>,
    gram_inv: Vec<f64>,
    /// The free variables and the orthonormal basis of their space (k × k, leading dimension nv).
    free: Vec<usize>,
    basis: Vec<f64>,
    final_used: usize,
    /// LDLᵀ of Z_Sᵀ·R_F·Z_S.
    rl: Vec<f64>,
    rl_inv: Vec<f64>,
    /// Scratch: coordinates along a block of the basis, a gradient with the multipliers added.
    w: Vec<f64>,
    gp: Vec<f64>,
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
            c: vec![0.0; rows * nv],
            d: vec![0.0; rows],
            inv_norm2: vec![0.0; rows],
            res: vec![0.0; rows],
            cmax: vec![0.0; subs],
            used: vec![0; subs],
            rank: vec![0; subs],
            qr: vec![0.0; rows * nv],
            tau: vec![0.0; rows],
            perm: vec![0; rows],
            colnorm: vec![0.0; rows],
            gram: vec![0.0; rows * nv],
            gram_inv: vec![0.0; rows],
            free: Vec::with_capacity(nv),
            basis: vec![0.0; nv * nv],
            final_used: 0,
            rl: vec![0.0; nv * nv],
            rl_inv: vec![0.0; nv],
            w: vec![0.0; nv],
            gp: vec![0.0; nv],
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

impl<M: Dim, N: Dim> Prioritized<M, N>
where
    DefaultAllocator: Allocator<M> + Allocator<N>,
{
    /// Hold the previous tick's final working set and solve every level once. `true` with the
    /// answer in `x`, the working set in `working`, the prices in `lambda`, the pins and the
    /// sub-levels' working sets in `pending` when the answer is proven to be the lexicographic
    /// optimum; `false` (nothing decided) when not. `start` holds the free actuators' starting
    /// values, `anchor` u_p (actuator units).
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
                    self.x[i] = if i < n { start[i] } else { 1.0 };
                    self.kept.free.push(i);
                    continue;
                }
                Held::Lower => lo,
                Held::Upper => hi,
            };
            if !bound.is_finite() {
                return false;
            }
            self.x[i] = bound;
            self.working.push(i);
        }
        if !self.kept_factors(jacobian) {
            return false;
        }
        self.kept_targets();
        self.kept_steps(anchor);
        let tol = self.settings.boundary_tolerance;
        for &i in &self.kept.free {
            let xi = self.x[i];
            if !(xi.is_finite() && xi >= self.lo[i] - tol && xi <= self.hi[i] + tol) {
                return false;
            }
        }
        self.kept_verify(anchor)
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
        // The rows.
        let sq = self.weights.sqrt_q().as_slice();
        for (s, &(level, fit)) in kp.sub_level.iter().enumerate() {
            let alpha = self.alpha_var[level];
            let r0 = kp.row_start[s];
            let rows = if fit { &[][..] } else { &self.levels[level].rows[..] };
            kp.c[r0 * nv..kp.row_start[s + 1] * nv].fill(0.0);
            if let (true, Some(a)) = (fit, alpha) {
                kp.c[r0 * nv + a] = 1.0;
            }
            for (q, &row) in rows.iter().enumerate() {
                let (w, dst) = (sq[row], &mut kp.c[(r0 + q) * nv..(r0 + q + 1) * nv]);
                for col in 0..n {
                    dst[col] = w * jacobian[row + col * m];
                }
                if let Some(a) = alpha {
                    dst[a] = -w * self.v[row];
                }
            }
            let mut cmax = 0.0_f64;
            for i in 0..nv {
                let col2: f64 = (r0..kp.row_start[s + 1]).map(|r| kp.c[r * nv + i] * kp.c[r * nv + i]).sum();
                cmax = cmax.max(col2);
            }
            kp.cmax[s] = sqrt(cmax);
            for r in r0..kp.row_start[s + 1] {
                let norm2 = dot(&kp.c[r * nv..(r + 1) * nv], &kp.c[r * nv..(r + 1) * nv]);
                kp.inv_norm2[r] = if norm2 > 0.0 { 1.0 / norm2 } else { 0.0 };
            }
        }
        // The nested bases.
        let k = kp.free.len();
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
                let crow = &kp.c[(r0 + q) * nv..(r0 + q + 1) * nv];
                for b in 0..z {
                    let zb = &kp.basis[(used + b) * nv..(used + b) * nv + k];
                    blk[b + q * nv] = kp.free.iter().zip(zb).map(|(&i, &t)| crow[i] * t).sum();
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
        let z = k - used;
        if z > 0 {
            let rw = self.weights.r().as_slice();
            for a in 0..z {
                let za = &kp.basis[(used + a) * nv..(used + a) * nv + k];
                for b in a..z {
                    let zb = &kp.basis[(used + b) * nv..(used + b) * nv + k];
                    kp.rl[b + a * nv] = (0..k)
                        .filter(|&t| kp.free[t] < n)
                        .map(|t| rw[kp.free[t]] * za[t] * zb[t])
                        .sum();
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

    /// C_s·x − d_s into `res` for sub-level s.
    fn kept_residual(&mut self, s: usize) {
        let (nv, kp) = (self.nv, &mut self.kept);
        for r in kp.row_start[s]..kp.row_start[s + 1] {
            kp.res[r] = dot(&kp.c[r * nv..(r + 1) * nv], &self.x) - kp.d[r];
        }
    }

    /// Each level's least-squares step along its Y_s, then the regularisation along Z_S.
    fn kept_steps(&mut self, anchor: &[f64]) {
        let (n, nv) = (self.n(), self.nv);
        for s in 0..self.kept.subs() {
            let r = self.kept.rank[s];
            if r == 0 {
                continue;
            }
            self.kept_residual(s);
            let kp = &mut self.kept;
            let (r0, r1) = (kp.row_start[s], kp.row_start[s + 1]);
            let (rows, blk, perm) = (r1 - r0, &kp.qr[nv * r0..nv * r1], &kp.perm[r0..r1]);
            if r == rows {
                // R_sᵀ·w = −P_sᵀ·res (lower triangular).
                for i in 0..r {
                    let mut acc = -kp.res[r0 + perm[i]];
                    for j in 0..i {
                        acc -= blk[j + i * nv] * kp.w[j];
                    }
                    kp.w[i] = acc / blk[i + i * nv];
                }
            } else {
                // R_s·R_sᵀ·w = −R_s·P_sᵀ·res.
                for i in 0..r {
                    kp.w[i] = -(i..rows).map(|c| blk[i + c * nv] * kp.res[r0 + perm[c]]).sum::<f64>();
                }
                ldlt_solve(&kp.gram[nv * r0..], nv, r, &kp.gram_inv[r0..], &mut kp.w);
            }
            let used = kp.used[s];
            for c in 0..r {
                let (wc, y) = (kp.w[c], &kp.basis[(used + c) * nv..]);
                for (t, &i) in kp.free.iter().enumerate() {
                    self.x[i] += y[t] * wc;
                }
            }
        }
        let kp = &mut self.kept;
        let (k, used) = (kp.free.len(), kp.final_used);
        if k > used {
            let rw = self.weights.r().as_slice();
            for c in 0..k - used {
                let zc = &kp.basis[(used + c) * nv..];
                kp.w[c] = -kp
                    .free
                    .iter()
                    .enumerate()
                    .filter(|&(_, &i)| i < n)
                    .map(|(t, &i)| zc[t] * rw[i] * (self.x[i] - anchor[i]))
                    .sum::<f64>();
            }
            ldlt_solve(&kp.rl, nv, k - used, &kp.rl_inv, &mut kp.w);
            for c in 0..k - used {
                let (wc, zc) = (kp.w[c], &kp.basis[(used + c) * nv..]);
                for (t, &i) in kp.free.iter().enumerate() {
                    self.x[i] += zc[t] * wc;
                }
            }
        }
    }

    /// The proof, level by level: the gradient plus the multipliers of the levels above
    /// vanishes on F; every held bound's price has its sign unless a level above pinned it;
    /// bounds priced above the pin threshold are pinned for the levels below.
    fn kept_verify(&mut self, anchor: &[f64]) -> bool {
        let (n, nv) = (self.n(), self.nv);
        let xmax = self.x.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        let subs = self.kept.subs();
        for s in 0..=subs {
            // The raw gradient and its scale (as the active-set path computes it).
            let scale = (if s < subs {
                self.kept_residual(s);
                let kp = &mut self.kept;
                let (r0, r1) = (kp.row_start[s], kp.row_start[s + 1]);
                kp.gp.fill(0.0);
                for r in r0..r1 {
                    let e = kp.res[r];
                    for (g, &c) in kp.gp.iter_mut().zip(&kp.c[r * nv..(r + 1) * nv]) {
                        *g += c * e;
                    }
                }
                let dnorm = sqrt(dot(&kp.d[r0..r1], &kp.d[r0..r1]));
                kp.cmax[s] * dnorm + kp.cmax[s] * kp.cmax[s] * xmax
            } else {
                let rw = self.weights.r().as_slice();
                let (mut b, mut h) = (0.0_f64, 0.0_f64);
                for i in 0..nv {
                    let gi = if i < n { rw[i] * (self.x[i] - anchor[i]) } else { 0.0 };
                    (self.kept.gp[i], self.g[i]) = (gi, gi);
                    if i < n {
                        b = b.max(rw[i] * anchor[i].abs());
                        h = h.max(rw[i]);
                    }
                }
                b + h * xmax
            })
            .max(f64::MIN_POSITIVE);
            // The multipliers of the levels above, from the lowest up.
            let kp = &mut self.kept;
            for j in (0..s).rev() {
                let r = kp.rank[j];
                if r == 0 {
                    continue;
                }
                let (r0, used) = (kp.row_start[j], kp.used[j]);
                for c in 0..r {
                    let y = &kp.basis[(used + c) * nv..];
                    kp.w[c] = -kp.free.iter().enumerate().map(|(t, &i)| y[t] * kp.gp[i]).sum::<f64>();
                }
                let blk = &kp.qr[nv * r0..];
                for i in (0..r).rev() {
                    let mut acc = kp.w[i];
                    for c in i + 1..r {
                        acc -= blk[i + c * nv] * kp.w[c];
                    }
                    kp.w[i] = acc / blk[i + i * nv];
                    let row = r0 + kp.perm[r0 + i];
                    for (g, &cr) in kp.gp.iter_mut().zip(&kp.c[row * nv..(row + 1) * nv]) {
                        *g += cr * kp.w[i];
                    }
                }
            }
            if !kp.free.iter().all(|&i| kp.gp[i].abs() <= STATIONARITY * scale) {
                return false;
            }
            let threshold = -self.settings.kkt_tolerance * scale;
            self.pending[s].clear();
            for &i in &self.working {
                let lambda = if self.state[i] == Held::Lower { kp.gp[i] } else { -kp.gp[i] };
                self.lambda[i] = lambda;
                if self.pinned[i] {
                    continue;
                }
                if !(lambda >= threshold) {
                    return false;
                }
                if i < n {
                    let side = if self.state[i] == Held::Lower { Side::Lower } else { Side::Upper };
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
}
