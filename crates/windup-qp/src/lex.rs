//! An independent lexicographic reference for [`windup_core::Prioritized`]: one Clarabel QP per
//! level, each with the higher levels' rows held at the values they reached as equality
//! constraints (Clarabel's zero cone) and the box as a nonnegative cone.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSolver, IPSolver, SupportedConeT};
use nalgebra::{DMatrix, DVector};
use windup_core::Level;

use crate::qp::status_ok;
use crate::{QpError, QpSettings};

// Twin of windup-testkit/src/lexkkt.rs's `LexProblem` (the same problem data): kept apart
// because the two references stay independent (the testkit's KKT check does not pull in this
// crate's Clarabel), and that one carries its levels.
/// One problem for [`lexicographic`] (dynamic sizes; the control-allocation form).
#[derive(Debug, Clone)]
pub struct LexProblem<'a> {
    /// J (m × n).
    pub jacobian: &'a DMatrix<f64>,
    /// Q (m, ≥ 0): weighs each row within its level.
    pub q: &'a DVector<f64>,
    /// R (n, > 0): the final regularisation ½‖u − u_p‖²_R.
    pub r: &'a DVector<f64>,
    /// Desired output v (m).
    pub target: &'a DVector<f64>,
    /// Preferred command u_p (n).
    pub preferred: &'a DVector<f64>,
    /// Box (n each, finite).
    pub lower: &'a DVector<f64>,
    /// Box (n each, finite).
    pub upper: &'a DVector<f64>,
}

/// Minimise ½xᵀPx + cᵀx over lo ≤ x ≤ hi with E·x = e, by Clarabel (P dense, upper triangle
/// used).
fn qp(
    p: &DMatrix<f64>,
    c: &[f64],
    e: &DMatrix<f64>,
    e_rhs: &[f64],
    lo: &[f64],
    hi: &[f64],
    settings: &QpSettings,
) -> Result<Vec<f64>, QpError> {
    let nv = lo.len();
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for col in 0..nv {
        for row in 0..=col {
            rowval.push(row);
            nzval.push(p[(row, col)]);
        }
        colptr.push(rowval.len());
    }
    let pm = CscMatrix::new(nv, nv, colptr, rowval, nzval);
    // Rows: E (zero cone), then I and −I (nonnegative cone): A·x + s = b.
    let ne = e.nrows();
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for col in 0..nv {
        for row in 0..ne {
            rowval.push(row);
            nzval.push(e[(row, col)]);
        }
        rowval.extend([ne + col, ne + nv + col]);
        nzval.extend([1.0, -1.0]);
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(ne + 2 * nv, nv, colptr, rowval, nzval);
    let mut b = e_rhs.to_vec();
    b.extend_from_slice(hi);
    b.extend(lo.iter().map(|v| -v));
    let mut cones = Vec::new();
    if ne > 0 {
        cones.push(SupportedConeT::ZeroConeT(ne));
    }
    cones.push(SupportedConeT::NonnegativeConeT(2 * nv));
    let mut solver = DefaultSolver::new(&pm, c, &a, &b, &cones, settings.clarabel())
        .map_err(|err| QpError::Solver(format!("{err:?}")))?;
    solver.solve();
    status_ok(solver.solution.status)?;
    Ok((0..nv).map(|i| solver.solution.x[i].clamp(lo[i], hi[i])).collect())
}

/// The lexicographic optimum of `levels` over the box by a sequence of Clarabel QPs: level k
/// minimises ½‖√Q_k(J_k·u − v_k)‖² with J_j·u held at the values the higher levels reached; a
/// direction-preserving level over (u, α ∈ [0, 1]) minimises ½‖√Q_k(J_k·u − α·v_k)‖², then
/// maximises α with that residual held; finally ½‖u − u_p‖²_R. Returns u and each level's α
/// (`None` for plain levels). Interior-point accuracy (about 1e-8 relative), not exact.
pub fn lexicographic(
    problem: &LexProblem<'_>,
    levels: &[Level],
    settings: &QpSettings,
) -> Result<(DVector<f64>, Vec<Option<f64>>), QpError> {
    let (j, n) = (problem.jacobian, problem.jacobian.ncols());
    let nv = n + 1;
    // x = (u, α); α sits at 1 (a single point) except during its scaled level.
    let mut lo: Vec<f64> = problem.lower.iter().copied().chain([1.0]).collect();
    let mut hi: Vec<f64> = problem.upper.iter().copied().chain([1.0]).collect();
    for i in 0..n {
        if !(lo[i].is_finite() && hi[i].is_finite()) {
            return Err(QpError::InfiniteBound {
                actuator: i,
                lower: lo[i],
                upper: hi[i],
            });
        }
    }
    let mut e = DMatrix::<f64>::zeros(0, nv);
    let mut e_rhs: Vec<f64> = Vec::new();
    let mut alphas = Vec::new();
    let mut x = vec![0.0; nv];
    let append = |e: &mut DMatrix<f64>, e_rhs: &mut Vec<f64>, rows: &DMatrix<f64>, x: &[f64]| {
        let xv = DVector::from_column_slice(x);
        let t = rows * xv;
        let r0 = e.nrows();
        *e = e.clone().resize_vertically(r0 + rows.nrows(), 0.0);
        e.view_mut((r0, 0), (rows.nrows(), nv)).copy_from(rows);
        e_rhs.extend(t.iter());
    };
    for level in levels {
        let rows = level.rows();
        let mut c = DMatrix::<f64>::zeros(rows.len(), nv);
        let mut d = DVector::<f64>::zeros(rows.len());
        for (t, &row) in rows.iter().enumerate() {
            let w = problem.q[row].sqrt();
            for col in 0..n {
                c[(t, col)] = w * j[(row, col)];
            }
            if level.is_scaled() {
                c[(t, n)] = -w * problem.target[row];
            } else {
                d[t] = w * problem.target[row];
            }
        }
        if level.is_scaled() {
            (lo[n], hi[n]) = (0.0, 1.0);
        }
        let p = c.transpose() * &c;
        let lin: Vec<f64> = (c.transpose() * &d).iter().map(|v| -v).collect();
        x = qp(&p, &lin, &e, &e_rhs, &lo, &hi, settings)?;
        append(&mut e, &mut e_rhs, &c, &x);
        if level.is_scaled() {
            // The largest α with the residual held: an LP (P = 0, cost −α).
            let mut lin = vec![0.0; nv];
            lin[n] = -1.0;
            x = qp(&DMatrix::zeros(nv, nv), &lin, &e, &e_rhs, &lo, &hi, settings)?;
            (lo[n], hi[n]) = (x[n], x[n]);
            alphas.push(Some(x[n]));
        } else {
            alphas.push(None);
        }
    }
    let mut p = DMatrix::<f64>::zeros(nv, nv);
    let mut lin = vec![0.0; nv];
    for i in 0..n {
        p[(i, i)] = problem.r[i];
        lin[i] = -problem.r[i] * problem.preferred[i];
    }
    x = qp(&p, &lin, &e, &e_rhs, &lo, &hi, settings)?;
    Ok((DVector::from_column_slice(&x[..n]), alphas))
}
