//! The prioritised allocator: the lexicographic KKT conditions checked independently of the
//! solver, agreement with a brute-force oracle (every working set enumerated at every level),
//! each top level no worse than the single-level exact allocator on that level alone, warm
//! starts, direction-preserving levels, bad input.

use nalgebra::{DMatrix, DVector, Dyn, SMatrix, SVector, U2, U4};
use proptest::prelude::*;
use windup_core::{
    ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, Level, Limit, Prioritized, PrioritizedSettings,
    Problem, SetupError, TickPath, TickStatus, WarmStart, Weights,
};
use windup_testkit::outside;

#[path = "../benches/common/prioritized_problems.rs"]
mod problems;

/// One prioritised problem in the control-allocation form (dynamic sizes).
#[derive(Debug, Clone)]
struct Lex {
    j: DMatrix<f64>,
    q_w: DVector<f64>,
    r_w: DVector<f64>,
    v: DVector<f64>,
    preferred: DVector<f64>,
    lower: DVector<f64>,
    upper: DVector<f64>,
    /// Rows of each level and whether it is direction-preserving.
    levels: Vec<(Vec<usize>, bool)>,
}

impl Lex {
    fn n(&self) -> usize {
        self.r_w.len()
    }

    fn levels(&self) -> Vec<Level> {
        self.levels
            .iter()
            .map(|(r, s)| Level::new(r.clone()).with_scale(*s))
            .collect()
    }

    fn bounds(&self) -> Bounds<Dyn> {
        Bounds::from_bounds(self.lower.clone(), self.upper.clone(), Limit::Position).unwrap()
    }

    fn weights(&self) -> Weights<Dyn, Dyn> {
        Weights::new(self.q_w.clone(), self.r_w.clone()).unwrap()
    }

    /// √Q_k·J_k and √Q_k·v_k of level k.
    fn level_rows(&self, k: usize) -> (DMatrix<f64>, DVector<f64>) {
        let rows = &self.levels[k].0;
        let a = DMatrix::from_fn(rows.len(), self.n(), |r, c| {
            self.q_w[rows[r]].sqrt() * self.j[(rows[r], c)]
        });
        let b = DVector::from_fn(rows.len(), |r, _| self.q_w[rows[r]].sqrt() * self.v[rows[r]]);
        (a, b)
    }

    /// ½‖J_k·u − v_k‖²_{Q_k}.
    fn level_cost(&self, k: usize, u: &DVector<f64>) -> f64 {
        let (a, b) = self.level_rows(k);
        0.5 * (a * u - b).norm_squared()
    }

    /// Scale of level k's gradient: ‖A_kᵀb_k‖∞ + ‖A_kᵀA_k‖·‖u‖∞ (and 1e-300).
    fn level_scale(&self, k: usize, u: &DVector<f64>) -> f64 {
        let (a, b) = self.level_rows(k);
        let umax = u.amax().max(self.lower.amax()).max(self.upper.amax());
        ((a.transpose() * &b).amax() + (a.transpose() * &a).amax() * umax).max(1e-300)
    }

    fn solve(&self, settings: PrioritizedSettings) -> (Prioritized<Dyn, Dyn>, Allocation<Dyn>) {
        let mut solver = Prioritized::new(self.weights(), &self.levels(), settings).unwrap();
        let mut out = Allocation::new(Dyn(self.n()));
        let b = self.bounds();
        let status = solver
            .allocate(&Problem::target(&self.j, &self.v, &self.preferred, &b), &mut out)
            .unwrap();
        assert_ne!(status, TickStatus::IterationLimit);
        assert!(out.info.iterations <= solver.iteration_bound());
        (solver, out)
    }
}

/// Random prioritised problems, m ≤ 4 and n ≤ 4 with finite boxes, and the degenerate draws
/// the issue lists: a rank-deficient level (a row twice another in the same level), conflicting
/// levels (a row repeated in another level with another target), single-point boxes, levels
/// exactly achievable inside the box, rank-one J, repeated columns, a zero row, Q = 0 rows.
fn lex(max_m: usize, max_n: usize, scaled: bool) -> impl Strategy<Value = Lex> {
    lex_sized(1..=max_m, 1..=max_n, scaled)
}

/// [`lex`] with m and n drawn from the given ranges.
fn lex_sized(
    m_range: core::ops::RangeInclusive<usize>,
    n_range: core::ops::RangeInclusive<usize>,
    scaled: bool,
) -> impl Strategy<Value = Lex> {
    (m_range, n_range, 0u8..9).prop_flat_map(move |(m, n, kind)| {
        (
            proptest::collection::vec(-3.0f64..3.0, m * n),
            proptest::collection::vec(prop_oneof![1 => Just(0.0), 6 => 0.01f64..100.0], m),
            proptest::collection::vec(1e-3f64..10.0, n),
            proptest::collection::vec(-3.0f64..3.0, m),
            proptest::collection::vec(-3.0f64..3.0, n),
            proptest::collection::vec((-2.0f64..0.5, -0.5f64..2.0), n),
            Just(()).prop_perturb(move |_, mut rng| {
                // A random order of the rows cut into 1–3 levels, one perhaps scaled.
                let mut rows: Vec<usize> = (0..m).collect();
                for i in (1..m).rev() {
                    rows.swap(i, rng.random_range(0..=i));
                }
                let count = rng.random_range(1..=m.min(3));
                let mut cuts: Vec<usize> = (1..m).collect();
                for i in (1..cuts.len()).rev() {
                    cuts.swap(i, rng.random_range(0..=i));
                }
                let mut cuts: Vec<usize> = cuts.into_iter().take(count - 1).collect();
                cuts.sort_unstable();
                let mut levels = Vec::new();
                let mut start = 0;
                for &c in cuts.iter().chain(core::iter::once(&m)) {
                    levels.push((rows[start..c].to_vec(), false));
                    start = c;
                }
                if scaled && rng.random_bool(0.5) {
                    let k = rng.random_range(0..levels.len());
                    levels[k].1 = true;
                }
                levels
            }),
            proptest::collection::vec(0.0f64..1.0, n),
        )
            .prop_map(move |(jv, q_w, r_w, v, preferred, bx, levels, inside)| {
                let mut j = DMatrix::from_vec(m, n, jv);
                let mut v = DVector::from_vec(v);
                let mut lower = DVector::from_fn(n, |i, _| bx[i].0.min(bx[i].1));
                let mut upper = DVector::from_fn(n, |i, _| bx[i].0.max(bx[i].1));
                let level_of = |row: usize| levels.iter().position(|(r, _)| r.contains(&row)).unwrap();
                match kind {
                    // A rank-deficient level: a row twice another row of the same level.
                    1 => {
                        if let Some((rows, _)) = levels.iter().find(|(r, _)| r.len() >= 2) {
                            let (a, b) = (rows[0], rows[1]);
                            let row = j.row(a) * 2.0;
                            j.set_row(b, &row);
                        }
                    }
                    // Conflicting levels: row 1 repeats row 0 in another level, another target.
                    2 if m >= 2 && level_of(0) != level_of(1) => {
                        let row = j.row(0).clone_owned();
                        j.set_row(1, &row);
                        v[1] = -v[0] - 1.0;
                    }
                    3 => upper[0] = lower[0],
                    // Every level exactly achievable inside the box.
                    4 => {
                        let u0 = DVector::from_fn(n, |i, _| lower[i] + inside[i] * (upper[i] - lower[i]));
                        v = &j * u0;
                    }
                    5 => {
                        let (a, b) = (j.column(0).clone_owned(), j.row(0).clone_owned());
                        j = &a * &b;
                    }
                    6 if n > 1 => {
                        let c = j.column(0).clone_owned();
                        j.set_column(n - 1, &c);
                    }
                    7 => j.row_mut(0).fill(0.0),
                    8 => {
                        lower[n - 1] = upper[n - 1];
                        if n > 1 {
                            upper[0] = lower[0];
                        }
                    }
                    _ => {}
                }
                Lex {
                    j,
                    q_w: DVector::from_vec(q_w),
                    r_w: DVector::from_vec(r_w),
                    v,
                    preferred: DVector::from_vec(preferred),
                    lower,
                    upper,
                    levels,
                }
            })
    })
}

/// The rows and columns of A that are not exactly zero. nalgebra's SVD can return wrong
/// singular vectors for a matrix with a zero row or column (dimforge/nalgebra#1117: `solve`
/// then misses a consistent right-hand side by 4e-3 on one of this file's draws), so the
/// helpers below decompose only the rest; a zero row constrains nothing, a zero column's
/// variable is 0 in a minimum-norm solution and a free direction of the null space.
fn nonzero_lines(a: &DMatrix<f64>) -> (Vec<usize>, Vec<usize>) {
    let rows = (0..a.nrows()).filter(|&r| a.row(r).iter().any(|&x| x != 0.0)).collect();
    let cols = (0..a.ncols())
        .filter(|&c| a.column(c).iter().any(|&x| x != 0.0))
        .collect();
    (rows, cols)
}

/// Minimum-norm solution of A·x ≈ b through nalgebra's SVD (singular values below 1e-11 of the
/// largest dropped), and a basis of the null space of A (columns).
fn pinv_solve(a: &DMatrix<f64>, b: &DVector<f64>) -> DVector<f64> {
    let (rows, cols) = nonzero_lines(a);
    let mut x = DVector::zeros(a.ncols());
    if rows.is_empty() || cols.is_empty() {
        return x;
    }
    let sub = DMatrix::from_fn(rows.len(), cols.len(), |r, c| a[(rows[r], cols[c])]);
    let rhs = DVector::from_fn(rows.len(), |r, _| b[rows[r]]);
    let svd = sub.clone().svd(true, true);
    let tol = 1e-11 * svd.singular_values.max().max(1e-300);
    let mut y = svd.solve(&rhs, tol).unwrap();
    // Two steps of iterative refinement: nalgebra's SVD solve of a 2 × 2 system of condition
    // 1.2e5 was off by 2e-6 relative (numpy's, 2e-11), enough to move the oracle's answer.
    for _ in 0..2 {
        let correction = svd.solve(&(&rhs - &sub * &y), tol).unwrap();
        y += correction;
    }
    for (t, &c) in cols.iter().enumerate() {
        x[c] = y[t];
    }
    x
}

fn null_space(a: &DMatrix<f64>, k: usize) -> DMatrix<f64> {
    if k == 0 {
        return DMatrix::zeros(0, 0);
    }
    let (rows, cols) = nonzero_lines(a);
    let mut basis: Vec<DVector<f64>> = (0..k)
        .filter(|c| !cols.contains(c))
        .map(|c| DVector::from_fn(k, |r, _| if r == c { 1.0 } else { 0.0 }))
        .collect();
    if !cols.is_empty() {
        // Pad to at least as many rows as columns so that V is square.
        let mut padded = DMatrix::zeros(rows.len().max(cols.len()), cols.len());
        for (r, &row) in rows.iter().enumerate() {
            for (c, &col) in cols.iter().enumerate() {
                padded[(r, c)] = a[(row, col)];
            }
        }
        let svd = padded.svd(false, true);
        let v_t = svd.v_t.unwrap();
        let smax = svd.singular_values.max().max(1e-300);
        for i in (0..cols.len()).filter(|&i| svd.singular_values[i] <= 1e-11 * smax) {
            let mut z = DVector::zeros(k);
            for (c, &col) in cols.iter().enumerate() {
                z[col] = v_t[(i, c)];
            }
            basis.push(z);
        }
    }
    DMatrix::from_fn(k, basis.len(), |r, c| basis[c][r])
}

/// One sub-level of the brute-force oracle: minimise ½‖C·x − d‖² + ½Σρ(x − p)² over the box
/// with E·x = e, by trying every assignment lower / upper / free of every variable: on the free
/// ones, the minimum-norm point of E_F x_F = e − E_W x_W plus the best null-space move (SVD);
/// the admissible candidate of least objective wins. (Some vertex of the minimisers is such a
/// candidate, so the least value is exact even for a rank-deficient level.)
#[allow(clippy::too_many_arguments)]
fn oracle_level(
    lo: &[f64],
    hi: &[f64],
    e: &DMatrix<f64>,
    e_rhs: &DVector<f64>,
    c: &DMatrix<f64>,
    d: &DVector<f64>,
    rho: &[f64],
    p: &[f64],
) -> DVector<f64> {
    let nv = lo.len();
    let mut best: Option<(f64, DVector<f64>)> = None;
    for code in 0..3usize.pow(nv as u32) {
        let mut state = vec![0u8; nv];
        let mut t = code;
        for s in state.iter_mut() {
            *s = (t % 3) as u8;
            t /= 3;
        }
        if (0..nv).any(|i| state[i] == 0 && lo[i] == hi[i]) {
            continue;
        }
        let free: Vec<usize> = (0..nv).filter(|&i| state[i] == 0).collect();
        let mut x = DVector::from_fn(nv, |i, _| match state[i] {
            1 => lo[i],
            2 => hi[i],
            _ => 0.0,
        });
        let ef = DMatrix::from_fn(e.nrows(), free.len(), |r, t| e[(r, free[t])]);
        let erhs = e_rhs - e * &x;
        let x0 = pinv_solve(&ef, &erhs);
        let scale = 1.0 + erhs.amax() + e.amax();
        if (&ef * &x0 - &erhs).amax() > 1e-9 * scale {
            continue;
        }
        let z = null_space(&ef, free.len());
        // Least squares in the null-space coordinates y: [C_F Z; √ρ_F Z]·y ≈ [d − C x; √ρ(p − x)].
        for (t, &i) in free.iter().enumerate() {
            x[i] = x0[t];
        }
        let rows = c.nrows() + free.len();
        let mut a = DMatrix::zeros(rows, z.ncols());
        let mut b = DVector::zeros(rows);
        let cf = DMatrix::from_fn(c.nrows(), free.len(), |r, t| c[(r, free[t])]);
        a.view_mut((0, 0), (c.nrows(), z.ncols())).copy_from(&(&cf * &z));
        b.rows_mut(0, c.nrows()).copy_from(&(d - c * &x));
        for (t, &i) in free.iter().enumerate() {
            let s = rho[i].sqrt();
            for col in 0..z.ncols() {
                a[(c.nrows() + t, col)] = s * z[(t, col)];
            }
            b[c.nrows() + t] = s * (p[i] - x[i]);
        }
        let y = pinv_solve(&a, &b);
        let step = &z * y;
        for (t, &i) in free.iter().enumerate() {
            x[i] += step[t];
        }
        if (0..nv).any(|i| x[i] < lo[i] - 1e-9 * (1.0 + lo[i].abs()) || x[i] > hi[i] + 1e-9 * (1.0 + hi[i].abs())) {
            continue;
        }
        for i in 0..nv {
            x[i] = x[i].clamp(lo[i], hi[i]);
        }
        let f = 0.5 * (c * &x - d).norm_squared() + 0.5 * (0..nv).map(|i| rho[i] * (x[i] - p[i]).powi(2)).sum::<f64>();
        if best.as_ref().is_none_or(|(bf, _)| f < *bf) {
            best = Some((f, x));
        }
    }
    best.expect("some assignment is admissible").1
}

/// The lexicographic optimum by brute force: every level's sub-levels through
/// [`oracle_level`], each adding its rows with their fitted values as equality rows; a scaled
/// level over (u, α) as ½‖A_k u − α b_k‖² then ½(α − 1)². Returns u and each scaled level's α.
fn oracle(c: &Lex) -> (DVector<f64>, Vec<Option<f64>>) {
    let n = c.n();
    let scaled = c.levels.iter().filter(|(_, s)| *s).count();
    let nv = n + scaled;
    let mut lo: Vec<f64> = c
        .lower
        .iter()
        .copied()
        .chain(core::iter::repeat_n(1.0, scaled))
        .collect();
    let mut hi: Vec<f64> = c
        .upper
        .iter()
        .copied()
        .chain(core::iter::repeat_n(1.0, scaled))
        .collect();
    let mut e = DMatrix::zeros(0, nv);
    let mut e_rhs = DVector::zeros(0);
    let mut x: DVector<f64>;
    let mut alphas = Vec::new();
    let mut next_alpha = n;
    let append = |e: &mut DMatrix<f64>, e_rhs: &mut DVector<f64>, rows: &DMatrix<f64>, x: &DVector<f64>| {
        let t = rows * x;
        let (r0, k) = (e.nrows(), rows.nrows());
        *e = e.clone().resize_vertically(r0 + k, 0.0);
        e.view_mut((r0, 0), (k, nv)).copy_from(rows);
        *e_rhs = e_rhs.clone().resize_vertically(r0 + k, 0.0);
        e_rhs.rows_mut(r0, k).copy_from(&t);
    };
    for (k, (_, is_scaled)) in c.levels.iter().enumerate() {
        let (a, b) = c.level_rows(k);
        let mut cm = DMatrix::zeros(a.nrows(), nv);
        cm.view_mut((0, 0), (a.nrows(), n)).copy_from(&a);
        let zero = vec![0.0; nv];
        if *is_scaled {
            let ai = next_alpha;
            next_alpha += 1;
            (lo[ai], hi[ai]) = (0.0, 1.0);
            for r in 0..a.nrows() {
                cm[(r, ai)] = -b[r];
            }
            x = oracle_level(&lo, &hi, &e, &e_rhs, &cm, &DVector::zeros(a.nrows()), &zero, &zero);
            append(&mut e, &mut e_rhs, &cm, &x);
            let mut rho = zero.clone();
            rho[ai] = 1.0;
            let mut p = zero.clone();
            p[ai] = 1.0;
            x = oracle_level(
                &lo,
                &hi,
                &e,
                &e_rhs,
                &DMatrix::zeros(0, nv),
                &DVector::zeros(0),
                &rho,
                &p,
            );
            (lo[ai], hi[ai]) = (x[ai], x[ai]);
            alphas.push(Some(x[ai]));
        } else {
            x = oracle_level(&lo, &hi, &e, &e_rhs, &cm, &b, &zero, &zero);
            append(&mut e, &mut e_rhs, &cm, &x);
            alphas.push(None);
        }
    }
    let rho: Vec<f64> = c.r_w.iter().copied().chain(core::iter::repeat_n(0.0, scaled)).collect();
    let p: Vec<f64> = c
        .preferred
        .iter()
        .copied()
        .chain(core::iter::repeat_n(0.0, scaled))
        .collect();
    x = oracle_level(
        &lo,
        &hi,
        &e,
        &e_rhs,
        &DMatrix::zeros(0, nv),
        &DVector::zeros(0),
        &rho,
        &p,
    );
    (x.rows(0, n).into_owned(), alphas)
}

/// The worst relative violation of the lexicographic KKT conditions at u, for problems without
/// scaled levels, computed from J, Q, R and the box alone: for each level k (and the final
/// regularisation) u must minimise its objective over the box with the higher levels' rows held
/// at their values at u. With F the actuators strictly inside the box and E the higher rows,
/// the stationarity residual min_μ ‖g_F + E_Fᵀμ‖∞ and, where μ is unique (E_F of full row rank),
/// the sign of each bound's price g_i + E_iᵀμ.
fn lex_kkt_violation(c: &Lex, u: &DVector<f64>) -> f64 {
    let n = c.n();
    let mut worst = 0.0_f64;
    let mut e = DMatrix::zeros(0, n);
    let inside = |i: usize, tol: f64| u[i] > c.lower[i] + tol && u[i] < c.upper[i] - tol;
    for k in 0..=c.levels.len() {
        let (g, scale) = if k < c.levels.len() {
            let (a, b) = c.level_rows(k);
            (a.transpose() * (&a * u - b), c.level_scale(k, u))
        } else {
            let g = DVector::from_fn(n, |i, _| c.r_w[i] * (u[i] - c.preferred[i]));
            let umax = u.amax().max(c.preferred.amax()).max(1e-300);
            (g, c.r_w.amax() * umax)
        };
        let tol_box = 1e-10 * (1.0 + c.lower.amax().max(c.upper.amax()));
        let free: Vec<usize> = (0..n).filter(|&i| inside(i, tol_box)).collect();
        let ef = DMatrix::from_fn(e.nrows(), free.len(), |r, t| e[(r, free[t])]);
        let gf = DVector::from_fn(free.len(), |t, _| g[free[t]]);
        // min_μ ‖g_F + E_Fᵀμ‖ is the part of g_F in the null space of E_F.
        let stationarity = if free.is_empty() {
            0.0
        } else {
            let z = null_space(&ef, free.len());
            (&z * (z.transpose() * &gf)).amax()
        };
        worst = worst.max(stationarity / scale);
        let unique = ef.nrows() == 0 || (ef.ncols() > 0 && ef.clone().svd(false, false).rank(1e-9) == ef.nrows());
        if unique {
            let mu = pinv_solve(&ef.transpose(), &(-&gf));
            for i in (0..n).filter(|&i| !inside(i, tol_box) && c.lower[i] < c.upper[i]) {
                let price = g[i] + (0..e.nrows()).map(|r| e[(r, i)] * mu[r]).sum::<f64>();
                let wrong = if u[i] <= c.lower[i] + tol_box {
                    (-price).max(0.0)
                } else {
                    price.max(0.0)
                };
                worst = worst.max(wrong / scale);
            }
        }
        if k < c.levels.len() {
            let (a, _) = c.level_rows(k);
            let r0 = e.nrows();
            e = e.resize_vertically(r0 + a.nrows(), 0.0);
            e.view_mut((r0, 0), (a.nrows(), n)).copy_from(&a);
        }
    }
    worst
}

/// The prioritised answer against the brute-force oracle: each level's error, each α and the
/// command.
fn agreement(c: &Lex) -> Result<(), TestCaseError> {
    let (solver, out) = c.solve(PrioritizedSettings::default());
    let (u, alphas) = oracle(c);
    for (k, alpha) in alphas.iter().enumerate() {
        let (mine, theirs) = (c.level_cost(k, &out.command), c.level_cost(k, &u));
        let scale = c.level_scale(k, &u).max(c.level_cost(k, &DVector::zeros(c.n())));
        prop_assert!(
            (mine - theirs).abs() <= 1e-8 * scale,
            "level {k}: cost {mine:e} vs oracle {theirs:e} (u = {}, oracle {})",
            out.command,
            u
        );
        if let Some(a) = *alpha {
            let mine = solver.reports()[k].alpha.unwrap();
            prop_assert!((mine - a).abs() <= 1e-7, "level {k}: α {mine} vs oracle {a}");
        }
    }
    let span = 1.0 + c.upper.amax().max(c.lower.amax());
    prop_assert!(
        (&out.command - &u).amax() <= 1e-6 * span,
        "command {} vs oracle {}",
        out.command,
        u
    );
    Ok(())
}

/// Two draws of a 20 000-case run that the oracle got wrong before its solves stripped zero
/// rows and columns and refined (see `pinv_solve`): a scaled level with a zero-weight row (the
/// oracle's R step missed the optimum by 0.7 % of its cost), and a scaled level with zero demand
/// whose rows are nearly dependent on the level above (condition 1.2e5; the oracle's α step
/// moved u₀ by 5e-7 off its bound).
#[test]
fn oracle_on_near_degenerate_draws() {
    let cases = [
        Lex {
            j: DMatrix::from_column_slice(
                3,
                3,
                &[
                    -1.0655386464564167,
                    0.0,
                    -0.9734415198290409,
                    -0.8292741456236364,
                    0.0,
                    2.289028737217242,
                    1.6535726621577291,
                    0.0,
                    -0.6952346317913645,
                ],
            ),
            q_w: DVector::from_vec(vec![45.37385042436901, 0.0, 28.848112543757484]),
            r_w: DVector::from_vec(vec![8.911767852434009, 0.001, 5.0337497459845855]),
            v: DVector::from_vec(vec![0.3687357307710036, 0.0, 0.0]),
            preferred: DVector::from_vec(vec![0.6671954278627635, 0.0, 0.0]),
            lower: DVector::from_vec(vec![0.0, 0.0, 0.0]),
            upper: DVector::from_vec(vec![1.6345888899346745, 1.565959785459653, 0.6308966925642807]),
            levels: vec![(vec![1, 2, 0], true)],
        },
        Lex {
            j: DMatrix::from_column_slice(
                3,
                3,
                &[
                    -1.1317826953638264,
                    2.6826966752746304,
                    2.5456444121261725,
                    0.0,
                    0.0,
                    0.0,
                    -1.2233147208703121,
                    0.0,
                    2.7516417738920786,
                ],
            ),
            q_w: DVector::from_vec(vec![0.01, 0.01, 0.01]),
            r_w: DVector::from_vec(vec![0.001, 0.001, 0.001]),
            v: DVector::from_vec(vec![-1.595408860208217, 0.0, 0.0]),
            preferred: DVector::from_vec(vec![0.0, 0.0, 0.0]),
            lower: DVector::from_vec(vec![0.0, 0.0, 0.0]),
            upper: DVector::from_vec(vec![0.22905682871358599, 0.0, 1.721396159883369]),
            levels: vec![(vec![0], false), (vec![2], true), (vec![1], false)],
        },
    ];
    for c in &cases {
        agreement(c).unwrap();
    }
}

/// A top level whose two rows are nearly parallel on the free actuators (singular values
/// 9.7 and 5.4e-5): the allocator once took the weak direction for flat, left u₂ on its lower
/// bound at a price of −5e-4 and missed the level's optimum (u₀ = 0.560, u₂ at its upper
/// bound) by 2e-5 of its cost.
#[test]
fn nearly_dependent_top_level() {
    let c = Lex {
        j: DMatrix::from_column_slice(
            3,
            3,
            &[
                0.7319088594411413,
                -1.0215576488111155,
                0.0,
                0.0,
                0.0,
                0.0,
                0.1576824014830307,
                -0.22009622506638402,
                0.0,
            ],
        ),
        q_w: DVector::from_vec(vec![89.78785369835647, 40.94226329300942, 0.0]),
        r_w: DVector::from_vec(vec![0.001, 0.001, 0.001]),
        v: DVector::from_vec(vec![0.0, -1.9353661224083833, 0.0]),
        preferred: DVector::from_vec(vec![0.0, 0.0, 0.0]),
        lower: DVector::from_vec(vec![0.0, 0.0, 0.0]),
        upper: DVector::from_vec(vec![0.9278669062614718, 0.0, 1.5373207305159993]),
        levels: vec![(vec![1, 0], false), (vec![2], false)],
    };
    let (_, out) = c.solve(PrioritizedSettings::default());
    let v = lex_kkt_violation(&c, &out.command);
    assert!(v <= 1e-9, "lexicographic KKT violation {v:e}: u = {}", out.command);
    agreement(&c).unwrap();
}

/// The same tick 20 times, from the second on from the kept working set (its steps, then their
/// map): the path each tick takes, the lexicographic KKT conditions at each answer (checked as
/// for the first) and the first answer again. Returns the first and the last allocation.
fn repeated_tick(c: &Lex) -> Result<(Allocation<Dyn>, Allocation<Dyn>), TestCaseError> {
    let b = c.bounds();
    let mut solver = Prioritized::new(c.weights(), &c.levels(), PrioritizedSettings::default()).unwrap();
    let (mut first, mut again) = (Allocation::new(Dyn(c.n())), Allocation::new(Dyn(c.n())));
    let p = Problem::target(&c.j, &c.v, &c.preferred, &b);
    solver.allocate(&p, &mut first).unwrap();
    let span = 1.0 + c.upper.amax().max(c.lower.amax());
    let mut second_kept = false;
    // Where the second tick keeps the working set (factoring it), the same problem must keep it
    // on every tick after: ticks 3 to 17 reuse the factors, and tick 18 (their 16th reuse)
    // builds the steps' linear map, which ticks 18 to 20 apply. Each must be the optimum.
    for tick in 2..=20 {
        solver.allocate(&p, &mut again).unwrap();
        let path = solver.last_path();
        if tick == 2 {
            second_kept = path == TickPath::Kept;
        } else if second_kept {
            prop_assert_eq!(path, TickPath::Kept, "tick {}", tick);
        }
        let (i, d) = outside(c.lower.as_slice(), c.upper.as_slice(), again.command.as_slice());
        prop_assert_eq!(d, 0.0, "tick {}: actuator {} outside the box", tick, i);
        // (The independent KKT check covers unscaled levels; with scaled ones the first tick is
        // held to the brute-force oracle instead, and every later one to the first.)
        if c.levels.iter().all(|l| !l.1) {
            let v = lex_kkt_violation(c, &again.command);
            prop_assert!(
                v <= 1e-9,
                "lexicographic KKT violation {v:e} on repeated tick {tick}: u = {}",
                again.command
            );
        }
        prop_assert!(
            (&again.command - &first.command).amax() <= 1e-9 * span,
            "tick {}: {} vs {}",
            tick,
            again.command,
            first.command
        );
    }
    Ok((first, again))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// The lexicographic KKT conditions to 1e-9 relative, checked without the solver's own
    /// arithmetic; the answer inside the box.
    #[test]
    fn lexicographic_kkt(c in lex(5, 5, false)) {
        let (_, out) = c.solve(PrioritizedSettings::default());
        let (i, d) = outside(c.lower.as_slice(), c.upper.as_slice(), out.command.as_slice());
        prop_assert_eq!(d, 0.0, "actuator {} outside the box", i);
        let v = lex_kkt_violation(&c, &out.command);
        prop_assert!(v <= 1e-9, "lexicographic KKT violation {v:e}: u = {}", out.command);
    }

    /// The same answer as the brute-force oracle (every working set at every level), with and
    /// without direction-preserving levels: each level's error, each α and the command.
    #[test]
    fn agrees_with_brute_force(c in lex(4, 4, true)) {
        agreement(&c)?;
    }


    /// Each level, put on top, is never worse than the single-level exact allocator reaches on
    /// that level alone (Q on its rows only, the same R).
    #[test]
    fn top_level_no_worse_than_single_level(c in lex(5, 5, false)) {
        for k in 0..c.levels.len() {
            let mut top = c.clone();
            let first = top.levels.remove(k);
            top.levels.insert(0, first);
            let (_, out) = top.solve(PrioritizedSettings::default());
            let mut q_only = DVector::zeros(c.q_w.len());
            for &r in &top.levels[0].0 {
                q_only[r] = c.q_w[r];
            }
            let mut single = ActiveSetWls::new(Weights::new(q_only, c.r_w.clone()).unwrap(), ActiveSetSettings::default());
            let mut wls = Allocation::new(Dyn(c.n()));
            let b = c.bounds();
            single.allocate(&Problem::target(&c.j, &c.v, &c.preferred, &b), &mut wls).unwrap();
            let (mine, theirs) = (top.level_cost(0, &out.command), top.level_cost(0, &wls.command));
            prop_assert!(mine <= theirs + 1e-9 * top.level_scale(0, &wls.command),
                "level {k} on top: {mine:e} worse than single-level {theirs:e}");
        }
    }

    /// The same tick again, from the kept working set: the lexicographic KKT conditions at the
    /// second answer (checked as for the first) and the first answer again.
    #[test]
    fn repeated_tick_is_exact(c in lex(5, 5, false)) {
        repeated_tick(&c)?;
    }

    /// As `repeated_tick_is_exact` with direction-preserving levels (an α among the free
    /// variables, with no R weight and its fit's target 1, or held), in the steps and in their
    /// map: the first tick agrees with the brute-force oracle, every later one with the first.
    #[test]
    fn repeated_tick_is_exact_with_scaled_levels(c in lex(4, 4, true)) {
        agreement(&c)?;
        repeated_tick(&c)?;
    }

    /// As `repeated_tick_is_exact` with 9 to 11 actuators and the preferred command inside
    /// the box, so that more than 8 stay free: the kept path past its fixed-size kernels (which
    /// stop at 8), on its loops of run-time length.
    #[test]
    fn repeated_tick_is_exact_with_many_free(c in lex_sized(1..=4, 9..=11, false)) {
        let mut c = c;
        c.preferred = DVector::from_fn(c.n(), |i, _| 0.5 * (c.lower[i] + c.upper[i]));
        repeated_tick(&c)?;
    }

    /// A warm start from the previous tick gives the same answer as a cold one, over a short
    /// trajectory of targets.
    #[test]
    fn warm_start_changes_nothing(c in lex(5, 5, true), drift in proptest::collection::vec(-0.3f64..0.3, 5)) {
        let b = c.bounds();
        let mut warm = Prioritized::new(c.weights(), &c.levels(), PrioritizedSettings::default()).unwrap();
        let mut cold = Prioritized::new(c.weights(), &c.levels(), PrioritizedSettings::default().with_warm_start(WarmStart::Violators)).unwrap();
        let (mut a, mut z) = (Allocation::new(Dyn(c.n())), Allocation::new(Dyn(c.n())));
        for (t, &dv) in drift.iter().enumerate() {
            let v = c.v.map(|x| x + dv * t as f64);
            let p = Problem::target(&c.j, &v, &c.preferred, &b);
            warm.allocate(&p, &mut a).unwrap();
            cold.allocate(&p, &mut z).unwrap();
            let span = 1.0 + c.upper.amax().max(c.lower.amax());
            prop_assert!((&a.command - &z.command).amax() <= 1e-8 * span, "tick {t}: {} vs {}", a.command, z.command);
        }
    }
}

/// More than 8 actuators free (10, one held): the repeated tick keeps its working set past the
/// kept path's fixed-size kernels (up to 8), one iteration per level and one for the
/// regularisation.
#[test]
fn kept_working_set_with_more_than_eight_free() {
    let (m, n) = (4, 10);
    let c = Lex {
        j: DMatrix::from_fn(m, n, |r, col| {
            ((r * n + col) as f64 * 0.7).sin() + if r == col { 1.0 } else { 0.0 }
        }),
        q_w: DVector::from_element(m, 1.0),
        r_w: DVector::from_element(n, 1e-2),
        v: DVector::from_fn(m, |r, _| 3.0 * (r as f64 + 0.5).cos()),
        preferred: DVector::zeros(n),
        lower: DVector::from_fn(n, |i, _| if i == 0 { -0.05 } else { -5.0 }),
        upper: DVector::from_fn(n, |i, _| if i == 0 { 0.05 } else { 5.0 }),
        levels: vec![(vec![0, 1], false), (vec![2, 3], false)],
    };
    let (first, again) = repeated_tick(&c).unwrap();
    assert_eq!(first.info.saturations.len(), 1, "{:?}", first.info.saturations);
    assert_eq!(again.info.iterations, 3);
}

/// A direction-preserving level keeps the direction and takes the largest α the box allows:
/// J = I₂, box [−1, 1]², demand (4, 2) → α = 1/4, u = (1, 0.5); unscaled it would be (1, 1).
#[test]
fn scaled_level_keeps_direction() {
    let j = SMatrix::<f64, 2, 2>::identity();
    let w = Weights::new(SVector::from([1.0, 1.0]), SVector::from([1e-3, 1e-3])).unwrap();
    let b = Bounds::from_bounds(SVector::from([-1.0, -1.0]), SVector::from([1.0, 1.0]), Limit::Position).unwrap();
    let (v, p) = (SVector::from([4.0, 2.0]), SVector::from([0.0, 0.0]));
    let mut out = Allocation::new(nalgebra::U2);
    let mut scaled = Prioritized::new(w.clone(), &[Level::scaled([0, 1])], PrioritizedSettings::default()).unwrap();
    scaled.allocate(&Problem::target(&j, &v, &p, &b), &mut out).unwrap();
    assert!(
        (out.command - SVector::from([1.0, 0.5])).amax() < 1e-12,
        "{}",
        out.command
    );
    assert!((scaled.reports()[0].alpha.unwrap() - 0.25).abs() < 1e-12);
    assert_eq!(scaled.first_limited(), Some(0));
    let mut plain = Prioritized::new(w, &[Level::new([0, 1])], PrioritizedSettings::default()).unwrap();
    plain.allocate(&Problem::target(&j, &v, &p, &b), &mut out).unwrap();
    assert!(
        (out.command - SVector::from([1.0, 1.0])).amax() < 1e-12,
        "{}",
        out.command
    );
    assert_eq!(plain.reports()[0].alpha, None);
}

/// The problem of the tests below: four actuators in [0, 1], output 0 = Σu (wants 3), output
/// 1 = u0 − u1 + u2 − u3 (wants 2), Q = 1, R = 1e-2, u_p = 0.
struct FourActuators {
    j: SMatrix<f64, 2, 4>,
    w: Weights<U2, U4>,
    b: Bounds<U4>,
    v: SVector<f64, 2>,
    p: SVector<f64, 4>,
}

fn four_actuators() -> FourActuators {
    FourActuators {
        j: SMatrix::<f64, 2, 4>::new(1.0, 1.0, 1.0, 1.0, 1.0, -1.0, 1.0, -1.0),
        w: Weights::new(SVector::from([1.0, 1.0]), SVector::from_element(1e-2)).unwrap(),
        b: Bounds::from_bounds(SVector::zeros(), SVector::from_element(1.0), Limit::Position).unwrap(),
        v: SVector::from([3.0, 2.0]),
        p: SVector::zeros(),
    }
}

/// Level 1 exact, level 2 gets what is left, the bound level 1 priced is reported with its
/// level, and level 2 is the first limited.
#[test]
fn reports_per_level() {
    let FourActuators { j, w, b, v, p } = four_actuators();
    let mut solver = Prioritized::new(w, &[Level::new([0]), Level::new([1])], PrioritizedSettings::default()).unwrap();
    let mut out = Allocation::new(U4);
    solver.allocate(&Problem::target(&j, &v, &p, &b), &mut out).unwrap();
    // Σu = 3 exactly; then u0 − u1 + u2 − u3 = 1 at best (u0 = u2 = 1, u1 + u3 = 1, R splits it).
    assert!(
        (out.command - SVector::from([1.0, 0.5, 1.0, 0.5])).amax() < 1e-12,
        "{}",
        out.command
    );
    let r = solver.reports();
    assert!(r[0].residual < 1e-12 && !r[0].limited);
    assert!((r[1].residual - 1.0).abs() < 1e-12 && r[1].limited);
    assert_eq!(solver.first_limited(), Some(1));
    assert!((out.info.unmet[1] + 1.0).abs() < 1e-12 && out.info.unmet[0].abs() < 1e-12);
    // u0 and u2 are held at their upper bounds; level 2 priced them.
    let held: Vec<usize> = out.info.saturations.iter().map(|s| s.actuator).collect();
    assert_eq!(held.len(), 2, "{:?}", out.info.saturations);
    for s in &out.info.saturations {
        assert!(s.multiplier.unwrap() > 0.0);
        assert_eq!(solver.pinned_by(s.actuator), Some(1));
    }
}

#[test]
fn bad_levels_are_typed_errors() {
    let w = || {
        Weights::new(
            SVector::<f64, 3>::from_element(1.0),
            SVector::<f64, 2>::from_element(1.0),
        )
        .unwrap()
    };
    let s = PrioritizedSettings::default();
    let err = |levels: &[Level]| Prioritized::new(w(), levels, s).unwrap_err();
    assert_eq!(err(&[]), SetupError::NoLevels);
    assert_eq!(
        err(&[Level::new([0, 1]), Level::new([1, 2])]),
        SetupError::OverlappingLevels {
            row: 1,
            first: 0,
            second: 1
        }
    );
    assert_eq!(err(&[Level::new([0, 1])]), SetupError::MissingRow { row: 2 });
    assert_eq!(
        err(&[Level::new([0, 1, 2]), Level::new([])]),
        SetupError::EmptyLevel { level: 1 }
    );
    assert_eq!(
        err(&[Level::new([0, 1, 3])]),
        SetupError::RowOutOfRange {
            level: 0,
            row: 3,
            outputs: 3
        }
    );
    assert!(s.with_rank_tolerance(1.0).is_err());
    assert!(ActiveSetSettings::default().with_kkt_tolerance(f64::NAN).is_err());
}

/// The stated bound holds at a cap of one iteration per sub-level: two levels and the final
/// regularisation, 3 iterations (the cold start's guess counted in them), and the tick that
/// needs more stops there, admissible.
#[test]
fn a_capped_tick_stays_within_the_stated_bound() {
    let FourActuators { j, w, b, v, p } = four_actuators();
    let levels = [Level::new([0]), Level::new([1])];
    let uncapped = Prioritized::new(w.clone(), &levels, PrioritizedSettings::default()).unwrap();
    assert_eq!(
        uncapped.iteration_bound(),
        3 * (4 * 4 + 16) + ActiveSetSettings::iteration_bound(4)
    );
    let settings =
        PrioritizedSettings::default().with_active_set(ActiveSetSettings::default().with_max_iterations(3).unwrap());
    let mut solver = Prioritized::new(w, &levels, settings).unwrap();
    assert_eq!(solver.iteration_bound(), 3);
    let mut out = Allocation::new(U4);
    let status = solver.allocate(&Problem::target(&j, &v, &p, &b), &mut out).unwrap();
    assert_eq!(status, TickStatus::IterationLimit);
    assert_eq!(out.info.iterations, 3);
    assert!(out.command.iter().all(|&u| (0.0..=1.0).contains(&u)));
}

/// The warm start is used: the same tick again takes fewer iterations than the cold first one
/// (and the same answer).
#[test]
fn warm_start_saves_iterations() {
    let FourActuators { j, w, b, v, p } = four_actuators();
    let mut solver = Prioritized::new(w, &[Level::new([0]), Level::new([1])], PrioritizedSettings::default()).unwrap();
    let mut out = Allocation::new(U4);
    let problem = Problem::target(&j, &v, &p, &b);
    solver.allocate(&problem, &mut out).unwrap();
    let (cold, first) = (out.info.iterations, out.command);
    for _ in 0..3 {
        solver.allocate(&problem, &mut out).unwrap();
        assert!(
            out.info.iterations < cold,
            "warm {} vs cold {cold}",
            out.info.iterations
        );
        assert!((out.command - first).amax() < 1e-12);
    }
}

/// On the benchmark's problems the repeated tick keeps the working set (one solve per
/// sub-level, the final regularisation included) and answers as the first tick did; along a
/// drifting trajectory (J and v change every tick), and with J fixed, the warm allocator
/// answers as a cold one; with J and v fixed the ticks reach the steps' map.
#[test]
fn kept_working_set_on_the_benchmark_problems() {
    fn check<const M: usize, const N: usize>(name: &str, case: problems::Case<M, N>) {
        let up = SVector::<f64, N>::zeros();
        let subs: usize = case.levels.iter().map(|l| 1 + usize::from(l.is_scaled())).sum();
        let mut warm = Prioritized::new(case.weights.clone(), &case.levels, PrioritizedSettings::default()).unwrap();
        let mut cold = Prioritized::new(
            case.weights.clone(),
            &case.levels,
            PrioritizedSettings::default().with_warm_start(WarmStart::Violators),
        )
        .unwrap();
        let (mut a, mut z) = (
            Allocation::new(nalgebra::Const::<N>),
            Allocation::new(nalgebra::Const::<N>),
        );
        let p = Problem::target(&case.j, &case.v, &up, &case.bounds);
        warm.allocate(&p, &mut z).unwrap();
        let first_iterations = z.info.iterations;
        warm.allocate(&p, &mut a).unwrap();
        assert_eq!(
            a.info.iterations,
            subs + 1,
            "{name}: the repeated tick did not keep its working set"
        );
        assert!(warm.reports().iter().all(|r| r.converged && r.iterations >= 1));
        assert!(
            first_iterations > subs + 1,
            "{name}: the first tick should need the active-set path"
        );
        assert!(
            (a.command - z.command).amax() < 1e-12,
            "{name}: {} vs {}",
            a.command,
            z.command
        );
        // Along the drifting trajectory (J and v change every tick), and with J fixed (a
        // multirotor's effectiveness) and only v moving, the warm allocator answers as a cold
        // one. With J fixed and no scaled level the factors are reused (the rows do not depend
        // on v) and from their 16th reuse the steps run as their map; a scaled level puts v in
        // the key, so those ticks refactor.
        let mut fresh = Prioritized::new(case.weights.clone(), &case.levels, PrioritizedSettings::default()).unwrap();
        for fixed_j in [false, true] {
            let (warm, label) = if fixed_j {
                (&mut fresh, "fixed J")
            } else {
                (&mut warm, "drift")
            };
            let (mut kept, mut mapped) = (0, 0);
            for t in 0..64 {
                let (j, v) = if fixed_j { case.steered(t) } else { case.drifted(t) };
                let p = Problem::target(&j, &v, &up, &case.bounds);
                warm.allocate(&p, &mut a).unwrap();
                kept += usize::from(a.info.iterations == subs + 1);
                mapped += usize::from(warm.last_path() == TickPath::Kept);
                cold.allocate(&p, &mut z).unwrap();
                assert!(
                    (a.command - z.command).amax() < 1e-9,
                    "{name} {label} tick {t}: {} vs {}",
                    a.command,
                    z.command
                );
                // The kept tick reports J·u − v from its own residuals; the cold one has settle
                // form it from J.
                let unmet_gap = a
                    .info
                    .unmet
                    .iter()
                    .zip(&z.info.unmet)
                    .fold(0.0_f64, |g, (w, c)| g.max((w - c).abs()));
                assert!(
                    a.info.unmet.len() == M && unmet_gap <= 1e-9 * (1.0 + v.amax()),
                    "{name} {label} tick {t}: unmet {:?} vs {:?}",
                    a.info.unmet,
                    z.info.unmet
                );
                for (w, c) in warm.reports().iter().zip(cold.reports()) {
                    assert!(
                        (w.residual - c.residual).abs() <= 1e-9 * (1.0 + c.residual),
                        "{name} {label} tick {t}"
                    );
                    assert_eq!(w.limited, c.limited, "{name} {label} tick {t}");
                }
            }
            if !fixed_j {
                assert!(
                    kept >= 48,
                    "{name}: only {kept} of 64 drifting ticks kept their working set"
                );
            } else {
                assert!(
                    mapped >= 48,
                    "{name}: only {mapped} of 64 fixed-J ticks kept their working set"
                );
            }
        }
        // J and v both fixed: the map serves a scaled level too.
        let p = Problem::target(&case.j, &case.v, &up, &case.bounds);
        let mut warm = Prioritized::new(case.weights.clone(), &case.levels, PrioritizedSettings::default()).unwrap();
        warm.allocate(&p, &mut a).unwrap();
        for _ in 0..20 {
            warm.allocate(&p, &mut a).unwrap();
        }
        assert_eq!(warm.last_path(), TickPath::Kept, "{name}");
        cold.allocate(&p, &mut z).unwrap();
        assert!((a.command - z.command).amax() < 1e-9, "{name} fixed J and v");
    }
    check("6x6", problems::two_level_6x6());
    check("quad", problems::three_level_quad());
    check("6x7", problems::scaled_6x7());
}
