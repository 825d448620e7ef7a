use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{allocator::Allocator, DMatrix, DefaultAllocator, Dim};
use thiserror::Error;
use windup_core::{Bounds, ControlAllocator, Demand, Draft, Problem, Saturation, Side, Solved, TickError, Weights};

/// An error of the QP references.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum QpError {
    /// The tick's data were refused (non-finite, empty box, sizes).
    #[error(transparent)]
    Tick(#[from] TickError),
    /// A bound is infinite: the QP references need finite boxes.
    #[error("the QP reference needs finite bounds; actuator {actuator} has [{lower}, {upper}]")]
    InfiniteBound {
        /// 0-based actuator.
        actuator: usize,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// A held actuator index is out of range or repeated.
    #[error("invalid saturated set: {0}")]
    InvalidSet(String),
    /// Clarabel refused the problem or its update.
    #[error("clarabel: {0}")]
    Solver(String),
    /// Clarabel stopped without solving.
    #[error("clarabel stopped with status {0}")]
    NotSolved(String),
}

impl QpError {
    /// The error as a [`TickError`] of the allocator `allocator`: a refused tick stays itself,
    /// every other failure is [`TickError::SolverFailed`] with this error's message.
    pub fn into_tick(self, allocator: &'static str) -> TickError {
        match self {
            QpError::Tick(t) => t,
            other => TickError::SolverFailed {
                allocator,
                reason: other.to_string(),
            },
        }
    }
}

/// Settings of the Clarabel references.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpSettings {
    tolerance: f64,
    max_iter: u32,
}

impl Default for QpSettings {
    fn default() -> Self {
        Self {
            tolerance: 1e-11,
            max_iter: 100,
        }
    }
}

impl QpSettings {
    /// Clarabel's gap and feasibility tolerances (absolute and relative).
    pub fn tolerance(&self) -> f64 {
        self.tolerance
    }

    /// Set the tolerances (finite, in (0, 1e-3]).
    pub fn with_tolerance(mut self, tolerance: f64) -> Result<Self, windup_core::SetupError> {
        if !(tolerance > 0.0 && tolerance <= 1e-3) {
            return Err(windup_core::SetupError::InvalidSetting {
                name: "tolerance",
                value: tolerance,
                reason: "must be in (0, 1e-3]",
            });
        }
        self.tolerance = tolerance;
        Ok(self)
    }

    /// Iteration limit.
    pub fn with_max_iter(mut self, max_iter: u32) -> Self {
        self.max_iter = max_iter.max(1);
        self
    }

    pub(crate) fn clarabel(&self) -> DefaultSettings<f64> {
        // Presolve off and structural zeros kept: required for data updates.
        DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .max_iter(self.max_iter)
            .tol_gap_abs(self.tolerance)
            .tol_gap_rel(self.tolerance)
            .tol_feas(self.tolerance)
            .build()
            .expect("fixed settings are valid")
    }
}

/// The side of actuator `i`'s box nearest to `x` (upper on a tie).
pub fn nearest_side<N: Dim>(bounds: &Bounds<N>, i: usize, x: f64) -> Side
where
    DefaultAllocator: Allocator<N>,
{
    if (x - bounds.lower[i]).abs() < (bounds.upper[i] - x).abs() {
        Side::Lower
    } else {
        Side::Upper
    }
}

/// Dense upper triangle of a k×k symmetric matrix as a CSC pattern (column-major, rows 0..=col).
fn upper_pattern(k: usize) -> CscMatrix<f64> {
    let mut colptr = Vec::with_capacity(k + 1);
    let mut rowval = Vec::with_capacity(k * (k + 1) / 2);
    colptr.push(0);
    for col in 0..k {
        rowval.extend(0..=col);
        colptr.push(rowval.len());
    }
    let nz = rowval.len();
    CscMatrix::new(k, k, colptr, rowval, vec![1.0; nz])
}

/// H = JᵀQJ + R (full n×n, dynamic) and g = JᵀQ·v + R·u_p, the data of the criterion
/// ½‖J·u − v‖²_Q + ½‖u − u_p‖²_R = ½uᵀHu − gᵀu + const (v = J·q and u_p = `anchor` = clamp(q)
/// in the paper's form).
fn normal_equations<M: Dim, N: Dim>(
    problem: &Problem<'_, M, N>,
    weights: &Weights<M, N>,
    anchor: &[f64],
) -> (DMatrix<f64>, Vec<f64>)
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    let (m, n) = problem.jacobian.shape();
    let mut wj = DMatrix::<f64>::zeros(m, n);
    for r in 0..m {
        let s = weights.q()[r].sqrt();
        for c in 0..n {
            wj[(r, c)] = s * problem.jacobian[(r, c)];
        }
    }
    // √Q·v.
    let sv: Vec<f64> = match problem.demand {
        Demand::Command(q) => (0..m).map(|r| (0..n).map(|c| wj[(r, c)] * q[c]).sum()).collect(),
        Demand::Target { output, .. } => (0..m).map(|r| weights.q()[r].sqrt() * output[r]).collect(),
    };
    let mut h = wj.transpose() * &wj;
    let mut g = vec![0.0; n];
    for i in 0..n {
        h[(i, i)] += weights.r()[i];
        g[i] = weights.r()[i] * anchor[i] + (0..m).map(|r| wj[(r, i)] * sv[r]).sum::<f64>();
    }
    (h, g)
}

/// The R anchor of the tick: clamp(q) (already in `clipped`) or u_p.
fn anchor<'a, M: Dim, N: Dim>(problem: &Problem<'a, M, N>, clipped: &'a [f64]) -> &'a [f64]
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    match problem.demand {
        Demand::Command(_) => clipped,
        Demand::Target { preferred, .. } => preferred.as_slice(),
    }
}

fn check_finite_box<N: Dim>(bounds: &Bounds<N>) -> Result<(), QpError>
where
    DefaultAllocator: Allocator<N>,
{
    for i in 0..bounds.len() {
        if !(bounds.lower[i].is_finite() && bounds.upper[i].is_finite()) {
            return Err(QpError::InfiniteBound {
                actuator: i,
                lower: bounds.lower[i],
                upper: bounds.upper[i],
            });
        }
    }
    Ok(())
}

pub(crate) fn status_ok(status: SolverStatus) -> Result<(), QpError> {
    match status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(()),
        other => Err(QpError::NotSolved(format!("{other:?}"))),
    }
}

fn upper_values(h: &DMatrix<f64>, idx: &[usize]) -> Vec<f64> {
    let mut v = Vec::with_capacity(idx.len() * (idx.len() + 1) / 2);
    for (c, &jc) in idx.iter().enumerate() {
        for &ir in &idx[..=c] {
            v.push(h[(ir, jc)]);
        }
    }
    v
}

/// Active-set polishing of an interior-point solution (as OSQP does): take the actuators the
/// IPM leaves within a small distance of a bound as the active set, solve the equality-constrained
/// problem exactly, then correct the guess for a few rounds — a free actuator that leaves its box
/// is held at the bound it crossed, a held one whose multiplier has the wrong sign is released
/// (never one whose box is a single point) — and accept the result only once it satisfies the
/// KKT conditions. Interior-point iterates approach a degenerate bound only like √μ (~1e-6
/// here); polishing makes the reference exact.
fn polish(h: &DMatrix<f64>, g: &[f64], lower: &[f64], upper: &[f64], ipm: &[f64]) -> Option<Vec<f64>> {
    // Plain slices, not Bounds<N>: a generic `Allocator<N>` bound in scope would hijack the
    // dynamic-size solve below.
    let n = ipm.len();
    let near = |i: usize| 1e-5 * (1.0 + upper[i] - lower[i]);
    let mut held: Vec<Option<f64>> = (0..n)
        .map(|i| {
            if upper[i] - ipm[i] <= near(i) {
                Some(upper[i])
            } else if ipm[i] - lower[i] <= near(i) {
                Some(lower[i])
            } else {
                None
            }
        })
        .collect();
    // A few rounds at most: each holds released actuators that left the box, or drops held ones
    // whose multiplier has the wrong sign.
    for _ in 0..=2 * n + 2 {
        let free: Vec<usize> = (0..n).filter(|&i| held[i].is_none()).collect();
        let mut u: Vec<f64> = (0..n).map(|i| held[i].unwrap_or(0.0)).collect();
        if !free.is_empty() {
            let k = free.len();
            let hff: DMatrix<f64> = DMatrix::from_fn(k, k, |a, c| h[(free[a], free[c])]);
            let rhs: nalgebra::DVector<f64> = nalgebra::DVector::from_fn(k, |a, _| {
                let i = free[a];
                g[i] - (0..n).filter_map(|j| held[j].map(|v| h[(i, j)] * v)).sum::<f64>()
            });
            let x = nalgebra::Cholesky::<f64, nalgebra::Dyn>::new(hff)?.solve(&rhs);
            for (a, &i) in free.iter().enumerate() {
                u[i] = x[a];
            }
        }
        let scale = 1e-9 * (1.0 + h.amax()) * (1.0 + u.iter().fold(0.0_f64, |m, v| m.max(v.abs())));
        // A released actuator that leaves its box is held again, at the bound it crossed.
        let outside: Vec<usize> = free
            .iter()
            .copied()
            .filter(|&i| u[i] < lower[i] - 1e-12 || u[i] > upper[i] + 1e-12)
            .collect();
        if !outside.is_empty() {
            for i in outside {
                held[i] = Some(if u[i] > upper[i] { upper[i] } else { lower[i] });
            }
            continue;
        }
        // ∇PI = H u − g; at a lower bound it must be ≥ 0, at an upper bound ≤ 0.
        let mut wrong = Vec::new();
        for i in 0..n {
            // A single-point box holds its actuator whatever the multiplier's sign.
            if upper[i] <= lower[i] {
                continue;
            }
            if let Some(v) = held[i] {
                let grad: f64 = (0..n).map(|j| h[(i, j)] * u[j]).sum::<f64>() - g[i];
                let at_upper = v == upper[i];
                if (at_upper && grad > scale) || (!at_upper && grad < -scale) {
                    wrong.push(i);
                }
            }
        }
        if wrong.is_empty() {
            return Some((0..n).map(|i| u[i].clamp(lower[i], upper[i])).collect());
        }
        for i in wrong {
            held[i] = None;
        }
    }
    None
}

/// The box-constrained optimum of PI(u) over lower ≤ u ≤ upper, by Clarabel.
pub struct BoxQp<M: Dim, N: Dim>
where
    DefaultAllocator: Allocator<M> + Allocator<N>,
{
    weights: Weights<M, N>,
    settings: QpSettings,
    solver: Option<DefaultSolver<f64>>,
    /// Clarabel iterations of the last solve.
    pub last_iterations: u32,
    /// Whether the last solution was polished to the exact optimum of its active set.
    pub last_polished: bool,
}

impl<M: Dim, N: Dim> BoxQp<M, N>
where
    DefaultAllocator: Allocator<M> + Allocator<N>,
{
    /// A reference with weights Q, R.
    pub fn new(weights: Weights<M, N>, settings: QpSettings) -> Self {
        Self {
            weights,
            settings,
            solver: None,
            last_iterations: 0,
            last_polished: false,
        }
    }

    /// The hook: Clarabel's answer, polished to the exact optimum of its active set and clamped
    /// into the box (removing interior-point slack), into `out.command`; the actuators at a
    /// bound (within 1e-9 of the box width) into `out.saturations`.
    fn solve_qp(&mut self, problem: &Problem<'_, M, N>, out: &mut Draft<N>) -> Result<Solved, QpError>
    where
        DefaultAllocator: Allocator<M, N>,
    {
        check_finite_box(problem.bounds)?;
        let n = problem.bounds.len();
        let b = problem.bounds;
        let (h, g) = normal_equations(problem, &self.weights, anchor(problem, out.clipped().as_slice()));
        let idx: Vec<usize> = (0..n).collect();
        let p_vals = upper_values(&h, &idx);
        let lin: Vec<f64> = g.iter().map(|v| -v).collect();
        // u ≤ upper and −u ≤ −lower: A = [I; −I], s = b − Au ≥ 0.
        let mut rhs = Vec::with_capacity(2 * n);
        rhs.extend(b.upper.iter().copied());
        rhs.extend(b.lower.iter().map(|v| -v));
        let solver = match self.solver.take().filter(|s| s.solution.x.len() == n) {
            Some(mut s) => {
                s.update_P(&p_vals).map_err(|e| QpError::Solver(e.to_string()))?;
                s.update_q(&lin).map_err(|e| QpError::Solver(e.to_string()))?;
                s.update_b(&rhs).map_err(|e| QpError::Solver(e.to_string()))?;
                s
            }
            None => {
                let mut p = upper_pattern(n);
                p.nzval.copy_from_slice(&p_vals);
                let mut colptr = Vec::with_capacity(n + 1);
                let mut rowval = Vec::with_capacity(2 * n);
                let mut nzval = Vec::with_capacity(2 * n);
                for col in 0..n {
                    colptr.push(rowval.len());
                    rowval.extend([col, n + col]);
                    nzval.extend([1.0, -1.0]);
                }
                colptr.push(rowval.len());
                let a = CscMatrix::new(2 * n, n, colptr, rowval, nzval);
                let cones = [SupportedConeT::NonnegativeConeT(2 * n)];
                DefaultSolver::new(&p, &lin, &a, &rhs, &cones, self.settings.clarabel())
                    .map_err(|e| QpError::Solver(format!("{e:?}")))?
            }
        };
        let solver = self.solver.insert(solver);
        solver.solve();
        status_ok(solver.solution.status)?;
        self.last_iterations = solver.solution.iterations;
        let ipm: Vec<f64> = (0..n)
            .map(|i| solver.solution.x[i].clamp(b.lower[i], b.upper[i]))
            .collect();
        let polished = polish(&h, &g, b.lower.as_slice(), b.upper.as_slice(), &ipm);
        self.last_polished = polished.is_some();
        let x_final = polished.unwrap_or(ipm);
        for (i, &x) in x_final.iter().enumerate() {
            out.command[i] = x.clamp(b.lower[i], b.upper[i]);
            let tol = 1e-9 * (1.0 + (b.upper[i] - b.lower[i]));
            let side = if b.upper[i] - x <= tol {
                Some(Side::Upper)
            } else if x - b.lower[i] <= tol {
                Some(Side::Lower)
            } else {
                None
            };
            if let Some(side) = side {
                out.saturations.push(Saturation::new(i, side));
            }
        }
        Ok(Solved::exact(1))
    }
}

impl<M: Dim, N: Dim> ControlAllocator<M, N> for BoxQp<M, N>
where
    DefaultAllocator: Allocator<M, N> + Allocator<M> + Allocator<N>,
{
    fn solve_raw(&mut self, problem: &Problem<'_, M, N>, out: &mut Draft<N>) -> Result<Solved, TickError> {
        self.solve_qp(problem, out).map_err(|e| e.into_tick("qp-box"))
    }

    fn weights(&self) -> Option<&Weights<M, N>> {
        Some(&self.weights)
    }

    fn name(&self) -> &'static str {
        "qp-box"
    }
}

/// The optimum of PI(u) with a given set of actuators fixed at given bounds, the others free and
/// unconstrained, by Clarabel (one solver per free-set size, reused).
pub struct ActiveSetQp<M: Dim, N: Dim>
where
    DefaultAllocator: Allocator<M> + Allocator<N>,
{
    weights: Weights<M, N>,
    settings: QpSettings,
    /// Solvers indexed by the number of free actuators.
    solvers: Vec<Option<DefaultSolver<f64>>>,
    /// The held set of [`Allocate::allocate`](windup_core::Allocate::allocate).
    held: Vec<(usize, Side)>,
}

impl<M: Dim, N: Dim> ActiveSetQp<M, N>
where
    DefaultAllocator: Allocator<M> + Allocator<N>,
{
    /// A reference with weights Q, R.
    pub fn new(weights: Weights<M, N>, settings: QpSettings) -> Self {
        let n = weights.actuators();
        Self {
            weights,
            settings,
            solvers: (0..=n).map(|_| None).collect(),
            held: Vec::with_capacity(n),
        }
    }

    /// The actuators held by [`Allocate::allocate`](windup_core::Allocate::allocate) (each at a side), replacing the
    /// previous set.
    pub fn set_held(&mut self, held: &[(usize, Side)]) -> Result<(), QpError> {
        let n = self.weights.actuators();
        let mut seen = vec![false; n];
        for &(i, _) in held {
            if i >= n || seen[i] {
                return Err(QpError::InvalidSet(format!(
                    "index {i} out of range 0..{n} or repeated"
                )));
            }
            seen[i] = true;
        }
        self.held.clear();
        self.held.extend_from_slice(held);
        Ok(())
    }

    /// The actuators [`Allocate::allocate`](windup_core::Allocate::allocate) holds.
    pub fn held(&self) -> &[(usize, Side)] {
        &self.held
    }

    /// Minimise the criterion with `u_i` at the `side` bound for each `(i, side)` in `held`; the
    /// result goes to `u` unclamped (free actuators are unconstrained here).
    pub fn solve_with_held(
        &mut self,
        problem: &Problem<'_, M, N>,
        held: &[(usize, Side)],
        u: &mut nalgebra::OVector<f64, N>,
    ) -> Result<(), QpError>
    where
        DefaultAllocator: Allocator<M, N>,
    {
        problem.validate(Some((self.weights.outputs(), self.weights.actuators())))?;
        check_finite_box(problem.bounds)?;
        let n = problem.bounds.len();
        let b = problem.bounds;
        let mut is_held = vec![false; n];
        let mut clipped = problem.asked().clone_owned();
        b.clamp_into(problem.asked(), &mut clipped);
        let anchor: Vec<f64> = anchor(problem, clipped.as_slice()).to_vec();
        u.copy_from(&clipped);
        for &(i, side) in held {
            if i >= n || is_held[i] {
                return Err(QpError::InvalidSet(format!(
                    "index {i} out of range 0..{n} or repeated"
                )));
            }
            is_held[i] = true;
            u[i] = b.side(i, side).0;
        }
        let free: Vec<usize> = (0..n).filter(|&i| !is_held[i]).collect();
        if free.is_empty() {
            return Ok(());
        }
        let (h, g) = normal_equations(problem, &self.weights, &anchor);
        // Over u_F with u_S fixed: ½u_FᵀH_FFu_F − (g_F − H_FS u_S)ᵀu_F.
        let lin: Vec<f64> = free
            .iter()
            .map(|&i| {
                let coupling: f64 = (0..n).filter(|&k| is_held[k]).map(|k| h[(i, k)] * u[k]).sum();
                coupling - g[i]
            })
            .collect();
        let p_vals = upper_values(&h, &free);
        let k = free.len();
        let settings = self.settings;
        let slot = &mut self.solvers[k];
        let solver = match slot.take() {
            Some(mut s) => {
                s.update_P(&p_vals).map_err(|e| QpError::Solver(e.to_string()))?;
                s.update_q(&lin).map_err(|e| QpError::Solver(e.to_string()))?;
                s
            }
            None => {
                let mut p = upper_pattern(k);
                p.nzval.copy_from_slice(&p_vals);
                let a = CscMatrix::new(0, k, vec![0; k + 1], vec![], vec![]);
                let cones: [SupportedConeT<f64>; 0] = [];
                DefaultSolver::new(&p, &lin, &a, &[], &cones, settings.clarabel())
                    .map_err(|e| QpError::Solver(format!("{e:?}")))?
            }
        };
        let solver = slot.insert(solver);
        solver.solve();
        status_ok(solver.solution.status)?;
        for (j, &i) in free.iter().enumerate() {
            u[i] = solver.solution.x[j];
        }
        Ok(())
    }
}

impl<M: Dim, N: Dim> ControlAllocator<M, N> for ActiveSetQp<M, N>
where
    DefaultAllocator: Allocator<M, N> + Allocator<M> + Allocator<N>,
{
    /// The optimum with [`ActiveSetQp::held`] at its sides, then clipped into the box (the free
    /// actuators are unconstrained in this QP): held and clipped actuators are the saturations.
    fn solve_raw(&mut self, problem: &Problem<'_, M, N>, out: &mut Draft<N>) -> Result<Solved, TickError> {
        let held = core::mem::take(&mut self.held);
        let result = self.solve_with_held(problem, &held, &mut out.command);
        self.held = held;
        result.map_err(|e| e.into_tick("qp-active"))?;
        let b = problem.bounds;
        for &(i, side) in &self.held {
            out.saturations.push(Saturation::new(i, side));
        }
        for i in 0..b.len() {
            let x = out.command[i];
            if b.excess(i, x) != 0.0 && !self.held.iter().any(|&(k, _)| k == i) {
                let side = if x > b.upper[i] { Side::Upper } else { Side::Lower };
                out.saturations.push(Saturation::new(i, side));
            }
        }
        b.clamp_in_place(out.command.as_mut_slice());
        Ok(Solved::exact(1))
    }

    fn weights(&self) -> Option<&Weights<M, N>> {
        Some(&self.weights)
    }

    fn name(&self) -> &'static str {
        "qp-active"
    }
}
