//! The lexicographic KKT conditions of a prioritised answer, from J, Q, R, the box and the
//! levels alone (faer's SVD through [`crate::linalg`], nothing of the allocator under test).
//!
//! Over x = (u, one α per scaled level, α ∈ [0, 1]) the hierarchy is a sequence of sub-levels:
//! a plain level's rows √Q_k·J_k with target √Q_k·v_k; a scaled level's rows √Q_k·[J_k, −v_k·e_α]
//! with target 0, then the row e_α with target 1; last the regularisation ½‖u − u_p‖²_R. x is the
//! lexicographic optimum iff, for every sub-level s, x minimises its objective over the box with
//! the rows above held at their values at x: with F the variables strictly inside the box and E
//! those rows, the gradient g_s on F lies in the row space of E_F (stationarity), and where the
//! multipliers μ are unique (E_F of full row rank) every held bound's price g_i + E_iᵀμ has its
//! sign — except a bound a sub-level above priced strictly positive: it holds at every
//! minimiser of that sub-level, so the ones below may not move it.

use nalgebra::{DMatrix, DVector};

use crate::linalg;

// Twin of windup-qp/src/lex.rs's `LexProblem`: see there.
/// One prioritised problem in the control-allocation form.
#[derive(Debug, Clone, Copy)]
pub struct LexProblem<'a> {
    /// J (m × n).
    pub j: &'a DMatrix<f64>,
    /// v (m).
    pub v: &'a DVector<f64>,
    /// Q (m, ≥ 0).
    pub q_w: &'a DVector<f64>,
    /// R (n, > 0).
    pub r_w: &'a DVector<f64>,
    /// u_p (n).
    pub preferred: &'a DVector<f64>,
    /// The box.
    pub lower: &'a DVector<f64>,
    /// Upper bounds.
    pub upper: &'a DVector<f64>,
    /// Levels: rows and whether the level keeps its direction.
    pub levels: &'a [(Vec<usize>, bool)],
}

/// One sub-level: rows over x and their targets, or the regularisation (no rows).
struct Sub {
    rows: DMatrix<f64>,
    target: DVector<f64>,
    /// The singular value a rank rule measures this sub-level's against: the rows' largest; for
    /// an α fit e_α, its value σ/√(σ² + ‖√Q·v_k‖²) past a perfectly conditioned level (σ the
    /// level's largest singular value of √Q·J_k).
    reference: f64,
}

impl LexProblem<'_> {
    fn scaled(&self) -> usize {
        self.levels.iter().filter(|l| l.1).count()
    }

    /// x = (u, α) (α in the order of the scaled levels).
    fn point(&self, u: &DVector<f64>, alphas: &[f64]) -> DVector<f64> {
        let n = self.j.ncols();
        DVector::from_fn(n + self.scaled(), |i, _| if i < n { u[i] } else { alphas[i - n] })
    }

    /// The box over x (each α in [0, 1]) and its span, 1 + the largest finite |bound|: the scale
    /// of the tests whether a variable is strictly inside.
    fn box_of_x(&self) -> (DVector<f64>, DVector<f64>, f64) {
        let n = self.j.ncols();
        let nv = n + self.scaled();
        let lo = DVector::from_fn(nv, |i, _| if i < n { self.lower[i] } else { 0.0 });
        let hi = DVector::from_fn(nv, |i, _| if i < n { self.upper[i] } else { 1.0 });
        let span = 1.0
            + lo.iter()
                .chain(hi.iter())
                .filter(|v| v.is_finite())
                .fold(0.0f64, |a, v| a.max(v.abs()));
        (lo, hi, span)
    }

    /// The sub-levels' rows over x (n + scaled columns), the regularisation last (empty).
    fn subs(&self) -> Vec<Sub> {
        let (n, nv) = (self.j.ncols(), self.j.ncols() + self.scaled());
        let mut subs = Vec::new();
        let mut alpha = n;
        for (rows, scaled) in self.levels {
            let mut a = DMatrix::zeros(rows.len(), nv);
            let mut b = DVector::zeros(rows.len());
            for (t, &r) in rows.iter().enumerate() {
                let w = self.q_w[r].sqrt();
                for c in 0..n {
                    a[(t, c)] = w * self.j[(r, c)];
                }
                if *scaled {
                    a[(t, alpha)] = -w * self.v[r];
                } else {
                    b[t] = w * self.v[r];
                }
            }
            let largest = |m: DMatrix<f64>| {
                if m.nrows() == 0 {
                    0.0
                } else {
                    linalg::singular_values(&m)[0]
                }
            };
            let sigma = largest(a.columns(0, n).into_owned());
            let demand = if *scaled { a.column(alpha).norm() } else { 0.0 };
            let reference = largest(a.clone());
            subs.push(Sub {
                rows: a,
                target: b,
                reference,
            });
            if *scaled {
                let mut e = DMatrix::zeros(1, nv);
                e[(0, alpha)] = 1.0;
                let total = sigma * sigma + demand * demand;
                subs.push(Sub {
                    rows: e,
                    target: DVector::from_element(1, 1.0),
                    // The allocator's floor of 1e-4 (see its rank rule).
                    reference: (if total > 0.0 { sigma / total.sqrt() } else { 1.0 }).max(1e-4),
                });
                alpha += 1;
            }
        }
        subs.push(Sub {
            rows: DMatrix::zeros(0, nv),
            target: DVector::zeros(0),
            reference: 0.0,
        });
        subs
    }

    /// The worst relative violation of the lexicographic KKT conditions at (u, α) (α in the
    /// order of the scaled levels), and how many sub-levels could check their prices (μ unique).
    pub fn violation(&self, u: &DVector<f64>, alphas: &[f64]) -> (f64, usize) {
        let n = self.j.ncols();
        let nv = n + self.scaled();
        let x = self.point(u, alphas);
        let (lo, hi, span) = self.box_of_x();
        let tol_box = 1e-10 * span;
        let inside = |i: usize| x[i] > lo[i] + tol_box && x[i] < hi[i] - tol_box;
        let free: Vec<usize> = (0..nv).filter(|&i| inside(i)).collect();
        let umax = x.amax().max(span);
        let mut pinned = vec![false; nv];
        let mut above = DMatrix::zeros(0, nv);
        let (mut worst, mut priced) = (0.0f64, 0);
        let subs = self.subs();
        let last = subs.len() - 1;
        for (s, sub) in subs.iter().enumerate() {
            let (g, scale) = if s < last {
                let a = &sub.rows;
                let g = a.transpose() * (a * &x - &sub.target);
                let scale = (a.transpose() * &sub.target).amax() + (a.transpose() * a).amax() * umax;
                (g, scale.max(1e-300))
            } else {
                let g = DVector::from_fn(nv, |i, _| {
                    if i < n {
                        self.r_w[i] * (x[i] - self.preferred[i])
                    } else {
                        0.0
                    }
                });
                (g, (self.r_w.amax() * umax).max(1e-300))
            };
            let ef = DMatrix::from_fn(above.nrows(), free.len(), |r, t| above[(r, free[t])]);
            let gf = DVector::from_fn(free.len(), |t, _| g[free[t]]);
            if !free.is_empty() {
                let z = null_space(&ef, free.len());
                worst = worst.max((&z * (z.transpose() * &gf)).amax() / scale);
            }
            let unique = ef.nrows() == 0 || (ef.ncols() > 0 && linalg::rank(&ef, 1e-9) == ef.nrows());
            if unique {
                priced += 1;
                let mu = if ef.nrows() == 0 {
                    DVector::zeros(0)
                } else {
                    linalg::min_norm_solve(&ef.transpose(), &(-&gf), 1e-12)
                };
                for i in (0..nv).filter(|&i| !inside(i) && lo[i] < hi[i]) {
                    let price = g[i] + (0..above.nrows()).map(|r| above[(r, i)] * mu[r]).sum::<f64>();
                    let at_lower = x[i] <= lo[i] + tol_box;
                    let signed = if at_lower { price } else { -price };
                    if !pinned[i] {
                        worst = worst.max((-signed).max(0.0) / scale);
                    }
                    if signed > 1e-9 * scale {
                        pinned[i] = true;
                    }
                }
            }
            if s < last {
                // Each sub-level's rows scaled to unit Frobenius norm: the same row space, and
                // one threshold serves levels of any weight.
                let r0 = above.nrows();
                let rows = &sub.rows / sub.rows.norm().max(1e-300);
                above = above.resize_vertically(r0 + rows.nrows(), 0.0);
                above.view_mut((r0, 0), (rows.nrows(), nv)).copy_from(&rows);
            }
        }
        (worst, priced)
    }
}

/// An orthonormal basis (columns) of the null space of `a` (rows × k): the right singular
/// vectors of singular value at most 1e-10 of the largest, and the directions of the columns
/// that are exactly zero.
fn null_space(a: &DMatrix<f64>, k: usize) -> DMatrix<f64> {
    if a.nrows() == 0 {
        return DMatrix::identity(k, k);
    }
    let cols: Vec<usize> = (0..k).filter(|&c| a.column(c).iter().any(|&x| x != 0.0)).collect();
    let mut basis: Vec<DVector<f64>> = (0..k)
        .filter(|c| !cols.contains(c))
        .map(|c| DVector::from_fn(k, |r, _| if r == c { 1.0 } else { 0.0 }))
        .collect();
    if !cols.is_empty() {
        let nonzero = DMatrix::from_fn(a.nrows(), cols.len(), |r, c| a[(r, cols[c])]);
        let z = linalg::null_space(&nonzero, 1e-10);
        for d in z.column_iter() {
            let mut full = DVector::zeros(k);
            for (c, &col) in cols.iter().enumerate() {
                full[col] = d[c];
            }
            basis.push(full);
        }
    }
    DMatrix::from_fn(k, basis.len(), |r, c| basis[c][r])
}

/// The singular values, relative to the largest singular value of C_s (for an α fit, to its
/// value past a perfectly conditioned level: see the rank rule of `windup_core::prioritized`),
/// of each sub-level's rows
/// on the free variables F projected on the null space of the rows above, F the variables
/// strictly inside the box at any of `answers` (u and the α of each scaled level) or moved
/// between them: what a rank rule decides on there, and on the directions between the
/// answers. Empty entries for the
/// regularisation.
pub fn projected_spreads(problem: &LexProblem<'_>, answers: &[(&DVector<f64>, &[f64])]) -> Vec<Vec<f64>> {
    let nv = problem.j.ncols() + problem.scaled();
    let (lo, hi, span) = problem.box_of_x();
    let inside = |x: &DVector<f64>, i: usize| x[i] > lo[i] + 1e-10 * span && x[i] < hi[i] - 1e-10 * span;
    let points: Vec<DVector<f64>> = answers.iter().map(|(u, alphas)| problem.point(u, alphas)).collect();
    // Free: strictly inside the box at an answer, or moved between two of them.
    let moved = |i: usize| points.iter().any(|x| (x[i] - points[0][i]).abs() > 1e-10 * span);
    let free: Vec<usize> = (0..nv)
        .filter(|&i| moved(i) || points.iter().any(|x| inside(x, i)))
        .collect();
    let mut above = DMatrix::zeros(0, free.len());
    let mut out = Vec::new();
    for sub in problem.subs() {
        if sub.rows.nrows() == 0 {
            out.push(Vec::new());
            continue;
        }
        let norm = sub.reference.max(1e-300);
        let af = DMatrix::from_fn(sub.rows.nrows(), free.len(), |r, t| sub.rows[(r, free[t])]);
        let z = null_space(&above, free.len());
        let projected = &af * &z;
        let sv = if projected.ncols() == 0 || projected.nrows() == 0 {
            Vec::new()
        } else {
            linalg::singular_values(&projected).iter().map(|s| s / norm).collect()
        };
        out.push(sv);
        let r0 = above.nrows();
        let own = linalg::singular_values(&sub.rows)[0].max(1e-300);
        let af = af / own;
        above = above.resize_vertically(r0 + af.nrows(), 0.0);
        above.view_mut((r0, 0), (af.nrows(), free.len())).copy_from(&af);
    }
    out
}
