//! The banded QP against Clarabel (sparse interior point, polished on its own active set) on the
//! same QP: random plants (J_t, Q, R, targets), position ranges, rate and acceleration limits.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector, Dyn};
use proptest::prelude::*;
use windup_horizon::BandedQp;

/// One random horizon QP in least-squares form: per tick ½‖A_t u_t − y_t‖² + ½‖u_t − c_t‖²_R.
#[derive(Debug, Clone)]
struct Case {
    n: usize,
    h: usize,
    /// √Q·J_t per tick (m × n).
    a: Vec<DMatrix<f64>>,
    y: Vec<DVector<f64>>,
    c: Vec<DVector<f64>>,
    r: DVector<f64>,
    lower: DVector<f64>,
    upper: DVector<f64>,
    rate: DVector<f64>,
    accel: Option<DVector<f64>>,
    before: DVector<f64>,
    /// Initial guess for the projection (any point).
    guess: Vec<f64>,
    /// Whether the draw is one of the degenerate kinds (see [`case`]).
    degenerate: bool,
}

/// Random horizon QPs, and the degenerate draws of each kind, one in two: R down to 1e-6 (so
/// H is nearly singular where J has a zero or a repeated column), a zero column and a repeated
/// column of J, rate rows that are redundant (a rate of 0, which holds an actuator where the
/// start leaves it; a rate far above the range, never active) and single-point boxes (range
/// lower = upper at the start's value).
fn case() -> impl Strategy<Value = Case> {
    (1usize..=6, 1usize..=12, 1usize..=6, any::<bool>(), 0u8..8).prop_flat_map(|(n, h, m, accel, kind)| {
        let mat = prop::collection::vec(-3.0..3.0f64, m * n * h);
        let ys = prop::collection::vec(-4.0..4.0f64, m * h);
        let cs = prop::collection::vec(-1.5..1.5f64, n * h);
        let r = prop::collection::vec(-6.0..0.5f64, n);
        let half = prop::collection::vec(0.3..1.5f64, n);
        let rate = prop::collection::vec(0.02..0.4f64, n);
        let acc = prop::collection::vec(0.01..0.2f64, n);
        let before = prop::collection::vec(-0.2..0.2f64, n);
        let guess = prop::collection::vec(-2.0..2.0f64, n * h);
        (mat, ys, cs, r, half, rate, acc, before, guess).prop_map(
            move |(mat, ys, cs, r, half, rate, acc, before, guess)| {
                let mut a: Vec<DMatrix<f64>> = (0..h)
                    .map(|t| DMatrix::from_column_slice(m, n, &mat[t * m * n..(t + 1) * m * n]))
                    .collect();
                // R = 10^x: down to 1e-6 in the degenerate half of the draws, else from 0.05.
                let r = DVector::from_iterator(
                    n,
                    r.iter().map(|&x| {
                        if kind >= 4 {
                            10f64.powf(x)
                        } else {
                            10f64.powf(x.max(-1.3))
                        }
                    }),
                );
                let mut lower = DVector::from_iterator(n, half.iter().map(|v| -v));
                let mut upper = DVector::from_vec(half);
                let mut rate = DVector::from_vec(rate);
                match kind {
                    4 => {
                        for at in &mut a {
                            at.column_mut(0).fill(0.0);
                            if n > 1 {
                                let c = at.column(1).clone_owned();
                                at.set_column(n - 1, &c);
                            }
                        }
                    }
                    5 => {
                        rate[0] = 0.0;
                        if n > 1 {
                            rate[n - 1] = 1e3;
                        }
                    }
                    6 => {
                        lower[0] = before[0];
                        upper[0] = before[0];
                    }
                    7 => {
                        for at in &mut a {
                            at.column_mut(0).fill(0.0);
                        }
                        rate[0] = 0.0;
                        if n > 1 {
                            lower[n - 1] = before[n - 1];
                            upper[n - 1] = before[n - 1];
                        }
                    }
                    _ => {}
                }
                Case {
                    n,
                    h,
                    a,
                    y: (0..h)
                        .map(|t| DVector::from_column_slice(&ys[t * m..(t + 1) * m]))
                        .collect(),
                    c: (0..h)
                        .map(|t| DVector::from_column_slice(&cs[t * n..(t + 1) * n]))
                        .collect(),
                    r,
                    lower,
                    upper,
                    rate,
                    accel: accel.then(|| DVector::from_vec(acc)),
                    before: DVector::from_vec(before),
                    guess,
                    degenerate: kind >= 4,
                }
            },
        )
    })
}

impl Case {
    fn hessian(&self, t: usize) -> DMatrix<f64> {
        self.a[t].transpose() * &self.a[t] + DMatrix::from_diagonal(&self.r)
    }

    fn gradient(&self, t: usize) -> DVector<f64> {
        -(self.a[t].transpose() * &self.y[t]) - self.r.component_mul(&self.c[t])
    }

    fn constant(&self) -> f64 {
        (0..self.h)
            .map(|t| 0.5 * self.y[t].norm_squared() + 0.5 * self.c[t].component_mul(&self.c[t]).dot(&self.r))
            .sum()
    }

    /// The tick-0 box: the range intersected with the rate (and acceleration, from rest) step
    /// from `before`, as a limiter stack would give it.
    fn tick0(&self, i: usize) -> (f64, f64) {
        let p = self.before[i];
        let mut step = self.rate[i];
        if let Some(a) = &self.accel {
            step = step.min(a[i]);
        }
        (self.lower[i].max(p - step), self.upper[i].min(p + step))
    }

    /// The full cost ½Σ‖A_t u_t − y_t‖² + ½‖u_t − c_t‖²_R at flat `x`.
    fn cost(&self, x: &[f64]) -> f64 {
        let n = self.n;
        (0..self.h)
            .map(|t| {
                let u = DVector::from_column_slice(&x[t * n..(t + 1) * n]);
                0.5 * (&self.a[t] * &u - &self.y[t]).norm_squared()
                    + 0.5 * (&u - &self.c[t]).component_mul(&(&u - &self.c[t])).dot(&self.r)
            })
            .sum()
    }

    /// Every constraint as (coefficients over flat x, upper bound): `row·x ≤ bound`, written
    /// here from the problem statement, not from the solver's row table.
    fn rows(&self) -> Vec<(Vec<(usize, f64)>, f64)> {
        let (n, h) = (self.n, self.h);
        let mut rows = Vec::new();
        let mut both = |coef: Vec<(usize, f64)>, lo: f64, hi: f64| {
            let neg = coef.iter().map(|&(k, v)| (k, -v)).collect();
            rows.push((coef, hi));
            rows.push((neg, -lo));
        };
        for t in 0..h {
            for i in 0..n {
                let k = t * n + i;
                let (lo, hi) = if t == 0 {
                    self.tick0(i)
                } else {
                    (self.lower[i], self.upper[i])
                };
                both(vec![(k, 1.0)], lo, hi);
                if t >= 1 {
                    both(vec![(k - n, -1.0), (k, 1.0)], -self.rate[i], self.rate[i]);
                    if let Some(a) = &self.accel {
                        if t == 1 {
                            let p = self.before[i];
                            both(vec![(k - n, -2.0), (k, 1.0)], -a[i] - p, a[i] - p);
                        } else {
                            both(vec![(k - 2 * n, 1.0), (k - n, -2.0), (k, 1.0)], -a[i], a[i]);
                        }
                    }
                }
            }
        }
        rows
    }

    fn banded(&self) -> (BandedQp<Dyn>, usize) {
        let (n, h) = (self.n, self.h);
        let mut qp = BandedQp::new(Dyn(n), h, self.accel.is_some()).unwrap();
        qp.set_horizon(h);
        for (s, r) in qp.rate_step_mut().iter_mut().zip(self.rate.iter()) {
            *s = *r;
        }
        if let (Some(steps), Some(a)) = (qp.accel_step_mut(), &self.accel) {
            steps.copy_from_slice(a.as_slice());
        }
        qp.before_mut().copy_from_slice(self.before.as_slice());
        for t in 0..h {
            qp.hessian_mut(t).copy_from(&self.hessian(t));
            qp.gradient_mut(t).copy_from_slice(self.gradient(t).as_slice());
            let (lo, hi) = qp.box_mut(t);
            for i in 0..n {
                (lo[i], hi[i]) = if t == 0 {
                    self.tick0(i)
                } else {
                    (self.lower[i], self.upper[i])
                };
            }
        }
        qp.project(&self.guess);
        let off = qp.rows_off();
        (qp, off)
    }
}

/// Clarabel's optimum of the case, polished: the rows its interior point marks active (by dual,
/// by slack, or either) held as equalities and the KKT system solved densely; the lowest cost of
/// the polished points that keep every row to 1e-9, or of the interior point itself.
fn clarabel(case: &Case) -> f64 {
    let (n, h) = (case.n, case.h);
    let vars = n * h;
    let mut hess = DMatrix::zeros(vars, vars);
    let mut g = DVector::zeros(vars);
    for t in 0..h {
        hess.view_mut((t * n, t * n), (n, n)).copy_from(&case.hessian(t));
        g.rows_mut(t * n, n).copy_from(&case.gradient(t));
    }
    // P: upper triangle, CSC.
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for col in 0..vars {
        for row in 0..=col {
            if hess[(row, col)] != 0.0 {
                rowval.push(row);
                nzval.push(hess[(row, col)]);
            }
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(vars, vars, colptr, rowval, nzval);
    let rows = case.rows();
    let kept: Vec<&(Vec<(usize, f64)>, f64)> = rows.iter().filter(|r| r.1.is_finite()).collect();
    let mut dense = DMatrix::zeros(kept.len(), vars);
    for (k, (coef, _)) in kept.iter().enumerate() {
        for &(c, v) in coef {
            dense[(k, c)] = v;
        }
    }
    let a = CscMatrix::from(
        dense
            .row_iter()
            .map(|r| r.iter().copied().collect::<Vec<_>>())
            .collect::<Vec<_>>()
            .iter(),
    );
    let b: Vec<f64> = kept.iter().map(|r| r.1).collect();
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-11)
        .tol_gap_rel(1e-11)
        .tol_feas(1e-11)
        .max_iter(200)
        .build()
        .unwrap();
    let cones = [SupportedConeT::NonnegativeConeT(b.len())];
    let mut solver = DefaultSolver::new(&p, g.as_slice(), &a, &b, &cones, settings).unwrap();
    solver.solve();
    assert!(
        matches!(
            solver.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ),
        "clarabel: {:?}",
        solver.solution.status
    );
    let x_ipm = solver.solution.x.clone();
    let z = &solver.solution.z;
    let s_ipm = &solver.solution.s;
    let zmax = z.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    // A candidate counts only if it keeps every row to round-off: a point 1e-9 past a bound
    // with a price of order 1 costs 1e-9 less, which the 1e-9 comparison would blame on us.
    let keeps = |x: &[f64]| {
        (0..b.len()).all(|r| (0..vars).map(|c| dense[(r, c)] * x[c]).sum::<f64>() <= b[r] + 1e-12 * (1.0 + b[r].abs()))
    };
    // Candidate active sets from the interior point: by dual, by slack, and both.
    let by_dual: Vec<usize> = (0..b.len()).filter(|&k| z[k] > 1e-7 * (1.0 + zmax)).collect();
    let by_slack: Vec<usize> = (0..b.len()).filter(|&k| s_ipm[k] < 1e-7 * (1.0 + b[k].abs())).collect();
    let mut both = by_dual.clone();
    both.extend(by_slack.iter().filter(|k| !by_dual.contains(k)));
    // The polished point: a dense active set from the rows Clarabel marks active, corrected
    // until the KKT conditions hold — the most violated row taken in, the most negative
    // multiplier let go — each equality QP solved densely (SVD: a dependent row, both sides of a
    // pinned value or a box and a rate row meeting, does no harm).
    let kkt_point = |active: &[usize]| -> Option<DVector<f64>> {
        let k = active.len();
        let mut kkt = DMatrix::zeros(vars + k, vars + k);
        let mut rhs = DVector::zeros(vars + k);
        kkt.view_mut((0, 0), (vars, vars)).copy_from(&hess);
        rhs.rows_mut(0, vars).copy_from(&(-&g));
        for (r, &row) in active.iter().enumerate() {
            for c in 0..vars {
                kkt[(vars + r, c)] = dense[(row, c)];
                kkt[(c, vars + r)] = dense[(row, c)];
            }
            rhs[vars + r] = b[row];
        }
        kkt.svd(true, true).solve(&rhs, 1e-13).ok()
    };
    let mut best = if keeps(&x_ipm) {
        case.cost(&x_ipm)
    } else {
        f64::INFINITY
    };
    for start in [by_dual, both] {
        let mut active = start;
        for _ in 0..4 * vars + 20 {
            let Some(sol) = kkt_point(&active) else { break };
            let x = &sol.as_slice()[..vars];
            let worst_row = (0..b.len())
                .filter(|r| !active.contains(r))
                .map(|r| (r, (0..vars).map(|c| dense[(r, c)] * x[c]).sum::<f64>() - b[r]))
                .filter(|&(r, over)| over > 1e-12 * (1.0 + b[r].abs()))
                .max_by(|p, q| p.1.total_cmp(&q.1));
            if let Some((r, _)) = worst_row {
                active.push(r);
                continue;
            }
            let negative = (0..active.len())
                .map(|pos| (pos, sol[vars + pos]))
                .filter(|&(_, l)| l > 1e-12)
                .max_by(|p, q| p.1.total_cmp(&q.1));
            // (The KKT system's multipliers enter as +Aᵀλ = −g: a row holds when λ ≤ 0.)
            if let Some((pos, _)) = negative {
                active.remove(pos);
                continue;
            }
            if keeps(x) {
                best = best.min(case.cost(x));
            }
            break;
        }
    }
    best
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 250, ..ProptestConfig::default() })]

    #[test]
    fn the_banded_qp_costs_what_clarabel_costs(c in case()) {
        let (mut qp, off) = c.banded();
        // Only plans every row of which can be met (an acceleration row against a stop may not).
        prop_assume!(off == 0);
        let outcome = qp.solve(&[]).unwrap();
        prop_assert!(outcome.converged, "{:?}", outcome);
        let x = qp.solution().to_vec();
        // Every row, relative to 1 + |bound|, within the solver's stated row tolerance (its
        // range-space solves carry H's conditioning: R of 1e-6 against a repeated column), and
        // as the solver measured it.
        let violation = c
            .rows()
            .iter()
            .map(|(coef, b)| (coef.iter().map(|&(k, v)| v * x[k]).sum::<f64>() - b) / (1.0 + b.abs()))
            .fold(0.0f64, f64::max);
        prop_assert!(violation <= 1e-8, "violation {violation}");
        prop_assert!((violation - outcome.max_violation).abs() <= 1e-12, "{violation} vs {}", outcome.max_violation);
        let ours = c.cost(&x);
        prop_assert!((ours - (qp.objective() + c.constant())).abs() <= 1e-9 * (1.0 + ours));
        // Within 1e-9 relative of Clarabel's polished optimum; lower only where every row is
        // kept to round-off (then the reference is the one short of the optimum).
        let reference = clarabel(&c);
        let tol = 1e-9 * reference.abs().max(1e-9);
        prop_assert!(
            ours <= reference + tol && (ours >= reference - tol || violation <= 1e-12),
            "ours {ours} Clarabel {reference} (rel {:e}, violation {violation:e})",
            (ours - reference).abs() / reference.abs()
        );
    }

    #[test]
    fn a_warm_start_from_the_shifted_working_set_reaches_the_same_optimum(c in case()) {
        let (mut qp, off) = c.banded();
        prop_assume!(off == 0);
        let first = qp.solve(&[]).unwrap();
        let cold = c.cost(qp.solution());
        // The same problem again, started from its own solution and every row it held.
        let (mut again, _) = c.banded();
        again.project(qp.solution());
        prop_assert_eq!(again.rows_off(), 0);
        let all: Vec<usize> = qp.working_set().0.to_vec();
        let outcome = again.solve(&all).unwrap();
        prop_assert!(outcome.converged);
        // (A degenerate draw's working set may hold rows that depend on each other; the warm
        // start takes an independent part of them and may release and take rows again.)
        prop_assert!(
            c.degenerate || outcome.iterations <= 2 || outcome.iterations * 4 <= first.iterations,
            "{} iterations from the optimum, {} cold", outcome.iterations, first.iterations
        );
        let hot = c.cost(again.solution());
        prop_assert!((hot - cold).abs() <= 1e-9 * cold.abs().max(1e-9), "{hot} vs {cold}, Clarabel {}", clarabel(&c));
    }
}

/// Tick `t` of a trajectory through case `c`: the plant drifting (every A_t scaled by
/// 1 + ε·t on its columns), fixed while the targets move, or jumping at mid-run to another
/// plant (each A_t replaced by the next tick's, negated, its columns reversed).
fn drifted(c: &Case, motion: u8, t: usize) -> Case {
    let mut d = c.clone();
    if motion == 2 && t >= 6 {
        for k in 0..c.h {
            let next = &c.a[(k + 1) % c.h];
            d.a[k] = DMatrix::from_fn(next.nrows(), next.ncols(), |r, col| -next[(r, next.ncols() - 1 - col)]);
        }
    }
    let eps = 0.01 * t as f64;
    for (k, a) in d.a.iter_mut().enumerate() {
        if motion == 0 {
            for (col, mut column) in a.column_iter_mut().enumerate() {
                column *= 1.0 + eps * ((col + k) as f64).sin();
            }
        }
    }
    for y in &mut d.y {
        y.add_scalar_mut(0.05 * t as f64);
    }
    d
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    /// Along a trajectory of QPs (the plant drifting, fixed, or jumping mid-run), the solve
    /// warm-started from the previous tick's working set costs what a cold solve of the same
    /// QP costs, to 1e-9 relative, every tick; both keep every row.
    #[test]
    fn warm_equals_cold_along_a_trajectory(c in case(), motion in 0u8..3) {
        let mut warm_set: Vec<usize> = Vec::new();
        let mut previous: Option<Vec<f64>> = None;
        for t in 0..12 {
            let d = drifted(&c, motion, t);
            let (mut warm, off) = d.banded();
            prop_assume!(off == 0);
            if let Some(x) = &previous {
                warm.project(x);
                prop_assume!(warm.rows_off() == 0);
            }
            let ow = warm.solve(&warm_set).unwrap();
            let (mut cold, _) = d.banded();
            let oc = cold.solve(&[]).unwrap();
            prop_assert!(ow.converged && oc.converged, "tick {t}: {ow:?} {oc:?}");
            let (w, k) = (d.cost(warm.solution()), d.cost(cold.solution()));
            prop_assert!((w - k).abs() <= 1e-9 * k.abs().max(1e-9), "tick {t}: warm {w} cold {k}");
            warm_set = warm.working_set().0.to_vec();
            previous = Some(warm.solution().to_vec());
        }
    }
}
