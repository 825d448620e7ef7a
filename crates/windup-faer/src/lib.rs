//! # windup-faer
//!
//! The paper's sequential Windup Feedback for systems with many actuators — adaptive-optics
//! mirrors, large flight-control allocation, cable robots — on [faer] dense kernels.
//!
//! [`FaerWindup`] gives the same answers as [`windup_core::WindupFeedback`] (same order policy,
//! same held set, same command; tested) but organises the work for large n:
//!
//! - H = JᵀQJ + R is formed once per tick with a lower-triangular product (mn²) and factorised
//!   once as LDLᵀ (n³/3), only on ticks where some actuator leaves its box;
//! - when one more actuator saturates its row and column are **deleted from the factor**
//!   (faer's `delete_rows_and_cols_clobber`, O(n²)) instead of refactorising the reduced matrix;
//!   each Windup Feedback column is then two triangular solves (O(n²));
//! - every buffer (matrices, factor, scratch) is allocated once, in [`FaerWindup::new`].
//!
//! It implements the same [`ControlAllocator`] trait on nalgebra `Dyn` data, so it drops into
//! any loop written for the core allocator.
//!
//! [`FaerActiveSet`] ([`faer_active_set`]) is the exact allocator
//! ([`windup_core::ActiveSetWls`]) with its two heaviest kernels on faer ([`FaerKernels`]).

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::ldlt;
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, Mat, MatMut, MatRef, Par};
use nalgebra::DVector;
use nalgebra::Dyn;
use windup_core::{
    run_sequential, ActiveSetSettings, ActiveSetWls, ControlAllocator, Demand, DenseKernels, Draft, Problem,
    SequentialBackend, Solved, TickError, Weights, WindupSettings,
};

/// Sequential Windup Feedback on faer, with factor downdates as actuators saturate.
pub struct FaerWindup {
    weights: Weights<Dyn, Dyn>,
    settings: WindupSettings,
    sqrt_q: Vec<f64>,
    /// √Q·J (m × n).
    wj: Mat<f64>,
    /// Lower triangle of H = JᵀQJ + R (n × n).
    h: Mat<f64>,
    /// LDLᵀ factor of the free block of H, compacted to its top-left k × k corner.
    ld: Mat<f64>,
    /// Right-hand side / solution of one column (n × 1, first k rows used).
    rhs: Mat<f64>,
    /// Actuator index of each position of the compacted factor.
    free: Vec<usize>,
    desired: Vec<f64>,
    held: Vec<bool>,
    previous_order: Vec<usize>,
    /// This tick's order, the next tick's once it commits.
    pending_order: Vec<usize>,
    /// The control-allocation form's unconstrained optimum, the ideal command of such a tick.
    ideal: DVector<f64>,
    /// v − J·u_p of that form (m).
    residual: Vec<f64>,
    scratch: MemBuffer,
}

impl std::fmt::Debug for FaerWindup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FaerWindup")
            .field("outputs", &self.wj.nrows())
            .field("actuators", &self.wj.ncols())
            .field("settings", &self.settings)
            .field("previous_order", &self.previous_order)
            .finish_non_exhaustive()
    }
}

impl FaerWindup {
    /// Build for the sizes of `weights`, allocating every buffer.
    pub fn new(weights: Weights<Dyn, Dyn>, settings: WindupSettings) -> Self {
        let (m, n) = (weights.outputs(), weights.actuators());
        let req = StackReq::any_of(&[
            ldlt::factor::cholesky_in_place_scratch::<f64>(n, Par::Seq, Default::default()),
            ldlt::update::delete_rows_and_cols_clobber_scratch::<f64>(n, 1),
            ldlt::solve::solve_in_place_scratch::<f64>(n, 1, Par::Seq),
        ]);
        Self {
            sqrt_q: weights.q().iter().map(|v| v.sqrt()).collect(),
            weights,
            settings,
            wj: Mat::zeros(m, n),
            h: Mat::zeros(n, n),
            ld: Mat::zeros(n, n),
            rhs: Mat::zeros(n, 1),
            free: Vec::with_capacity(n),
            desired: vec![0.0; n],
            held: vec![false; n],
            previous_order: Vec::with_capacity(n),
            pending_order: Vec::with_capacity(n),
            ideal: DVector::zeros(n),
            residual: vec![0.0; m],
            scratch: MemBuffer::new(req),
        }
    }

    /// H_{ij} from the stored lower triangle.
    fn h_at(&self, i: usize, j: usize) -> f64 {
        if i >= j {
            self.h[(i, j)]
        } else {
            self.h[(j, i)]
        }
    }

    fn form_normal(&mut self, jacobian: &nalgebra::DMatrix<f64>) {
        let (m, n) = jacobian.shape();
        for c in 0..n {
            for r in 0..m {
                self.wj[(r, c)] = self.sqrt_q[r] * jacobian[(r, c)];
            }
        }
        triangular::matmul(
            self.h.as_mut(),
            BlockStructure::TriangularLower,
            Accum::Replace,
            self.wj.transpose(),
            BlockStructure::Rectangular,
            self.wj.as_ref(),
            BlockStructure::Rectangular,
            1.0,
            Par::Seq,
        );
        for (i, &rw) in self.weights.r().iter().enumerate() {
            self.h[(i, i)] += rw;
        }
    }

    /// Factorise the full H as LDLᵀ (all actuators free).
    fn factorise(&mut self) -> Result<(), TickError> {
        let n = self.free.len();
        for j in 0..n {
            for i in j..n {
                self.ld[(i, j)] = self.h[(i, j)];
            }
        }
        let stack = MemStack::new(&mut self.scratch);
        ldlt::factor::cholesky_in_place(
            self.ld.as_mut(),
            Default::default(),
            Par::Seq,
            stack,
            Default::default(),
        )
        .map_err(|_| self.factor_error())?;
        Ok(())
    }

    /// What a failed factorisation of H means: overflow when H is not finite, else a free
    /// block singular to working precision (nothing is held yet: stage 0).
    fn factor_error(&self) -> TickError {
        let n = self.free.len();
        let finite = (0..n).all(|j| (j..n).all(|i| self.h[(i, j)].is_finite()));
        if finite {
            TickError::NotPositiveDefinite { stage: 0 }
        } else {
            TickError::Overflow
        }
    }

    /// Hold actuator `i`: delete its row and column from the factor (O(k²)), then redistribute
    /// `delta` over the remaining free actuators with one column of eq. (3).
    fn hold_and_redistribute(&mut self, i: usize, delta: f64) {
        let k = self.free.len();
        let Some(p) = self.free.iter().position(|&a| a == i) else {
            return;
        };
        let mut idx = [p];
        {
            let stack = MemStack::new(&mut self.scratch);
            ldlt::update::delete_rows_and_cols_clobber(
                self.ld.as_mut().submatrix_mut(0, 0, k, k),
                &mut idx,
                Par::Seq,
                stack,
            );
        }
        self.free.remove(p);
        let k = k - 1;
        for a in 0..k {
            self.rhs[(a, 0)] = self.h_at(self.free[a], i) * delta;
        }
        let stack = MemStack::new(&mut self.scratch);
        let l = self.ld.as_ref().submatrix(0, 0, k, k);
        ldlt::solve::solve_in_place(
            l,
            l.diagonal(),
            self.rhs.as_mut().submatrix_mut(0, 0, k, 1),
            Par::Seq,
            stack,
        );
        for a in 0..k {
            self.desired[self.free[a]] += self.rhs[(a, 0)];
        }
    }
}

impl SequentialBackend<Dyn, Dyn> for FaerWindup {
    fn state(&mut self) -> (&mut [f64], &mut [bool]) {
        (&mut self.desired, &mut self.held)
    }

    fn factor(&mut self, problem: &Problem<'_, Dyn, Dyn>) -> Result<(), TickError> {
        self.form_normal(problem.jacobian);
        self.factorise()
    }

    fn redistribute(&mut self, i: usize, delta: f64, _stage: usize, _saturations: &[windup_core::Saturation]) {
        // The factor already lost every earlier actuator's row and column.
        self.hold_and_redistribute(i, delta);
    }
}

impl FaerWindup {
    /// The control-allocation form's unconstrained optimum q = u_p + H⁻¹·JᵀQ·(v − J·u_p) into
    /// `ideal` (the scheme then supplements it as it does the paper's ideal command).
    fn ideal_from_target(
        &mut self,
        jacobian: &nalgebra::DMatrix<f64>,
        output: &DVector<f64>,
        preferred: &DVector<f64>,
        ideal: &mut DVector<f64>,
    ) -> Result<(), TickError> {
        let (m, n) = jacobian.shape();
        self.form_normal(jacobian);
        self.free.clear();
        self.free.extend(0..n);
        self.factorise()?;
        // v − J·u_p once per output, then JᵀQ(v − J·u_p) column by column.
        for r in 0..m {
            self.residual[r] = output[r] - (0..n).map(|k| jacobian[(r, k)] * preferred[k]).sum::<f64>();
        }
        for c in 0..n {
            let mut acc = 0.0;
            for r in 0..m {
                acc += self.wj[(r, c)] * self.sqrt_q[r] * self.residual[r];
            }
            self.rhs[(c, 0)] = acc;
        }
        let stack = MemStack::new(&mut self.scratch);
        let l = self.ld.as_ref();
        ldlt::solve::solve_in_place(l, l.diagonal(), self.rhs.as_mut(), Par::Seq, stack);
        for c in 0..n {
            ideal[c] = preferred[c] + self.rhs[(c, 0)];
        }
        if ideal.iter().any(|v| !v.is_finite()) {
            return Err(TickError::Overflow);
        }
        Ok(())
    }
}

impl FaerWindup {
    /// The sequential scheme from the ideal command `q`.
    fn sequential(
        &mut self,
        problem: &Problem<'_, Dyn, Dyn>,
        q: &DVector<f64>,
        out: &mut Draft<Dyn>,
    ) -> Result<Solved, TickError> {
        let n = problem.bounds.len();
        self.desired.copy_from_slice(q.as_slice());
        self.held.fill(false);
        self.free.clear();
        self.free.extend(0..n);
        let tick = Problem::ideal(problem.jacobian, q, problem.bounds);
        let previous = core::mem::take(&mut self.previous_order);
        let settings = self.settings;
        let result = run_sequential(self, &tick, &settings, &previous, &mut out.saturations);
        self.previous_order = previous;
        let stages = result?;
        self.pending_order.clear();
        self.pending_order.extend(out.saturations.iter().map(|s| s.actuator));
        out.command.as_mut_slice().copy_from_slice(&self.desired);
        Ok(Solved::exact(stages))
    }
}

impl ControlAllocator<Dyn, Dyn> for FaerWindup {
    /// The paper's form as the paper does it; the control-allocation form through its
    /// unconstrained optimum as the ideal command, as [`windup_core::WindupFeedback`] does.
    fn solve_raw(&mut self, problem: &Problem<'_, Dyn, Dyn>, out: &mut Draft<Dyn>) -> Result<Solved, TickError> {
        match problem.demand {
            Demand::Command(q) => self.sequential(problem, q, out),
            Demand::Target { output, preferred } => {
                // Moved out for the tick (an empty vector takes its place, no allocation).
                let mut ideal = core::mem::take(&mut self.ideal);
                let result = self
                    .ideal_from_target(problem.jacobian, output, preferred, &mut ideal)
                    .and_then(|()| self.sequential(problem, &ideal, out));
                self.ideal = ideal;
                result
            }
        }
    }

    fn weights(&self) -> Option<&Weights<Dyn, Dyn>> {
        Some(&self.weights)
    }

    fn boundary_tolerance(&self) -> f64 {
        self.settings.boundary_tolerance()
    }

    fn commit(&mut self) {
        core::mem::swap(&mut self.previous_order, &mut self.pending_order);
    }

    fn reset(&mut self) {
        self.previous_order.clear();
    }

    fn name(&self) -> &'static str {
        "windup-faer"
    }
}

/// faer's kernels for the exact allocator: the free block H_FF = A_FᵀA_F + R_F by a
/// lower-triangular product and its LDLᵀ factor blocked, the two O(mk²) and O(k³) steps of
/// a tick. Everything
/// else (working-set changes as O(k²) factor updates) is [`ActiveSetWls`]'s own.
pub struct FaerKernels {
    scratch: MemBuffer,
}

impl std::fmt::Debug for FaerKernels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FaerKernels").finish_non_exhaustive()
    }
}

impl FaerKernels {
    /// Scratch for n actuators, allocated once.
    pub fn new(n: usize) -> Self {
        Self {
            scratch: MemBuffer::new(ldlt::factor::cholesky_in_place_scratch::<f64>(
                n,
                Par::Seq,
                Default::default(),
            )),
        }
    }
}

impl DenseKernels for FaerKernels {
    fn free_block(&mut self, a_free: &[f64], m: usize, k: usize, r_free: &[f64], l: &mut [f64], ld: usize) {
        let a = MatRef::from_column_major_slice(a_free, m, k);
        triangular::matmul(
            MatMut::from_column_major_slice_with_stride_mut(l, k, k, ld),
            BlockStructure::TriangularLower,
            Accum::Replace,
            a.transpose(),
            BlockStructure::Rectangular,
            a,
            BlockStructure::Rectangular,
            1.0,
            Par::Seq,
        );
        for (j, &r) in r_free.iter().enumerate() {
            l[j + j * ld] += r;
        }
    }

    fn ldlt(&mut self, l: &mut [f64], ld: usize, k: usize, inv_d: &mut [f64]) -> bool {
        let block = MatMut::from_column_major_slice_with_stride_mut(l, k, k, ld);
        let ok = ldlt::factor::cholesky_in_place(
            block,
            Default::default(),
            Par::Seq,
            MemStack::new(&mut self.scratch),
            Default::default(),
        )
        .is_ok();
        for (j, inv) in inv_d[..k].iter_mut().enumerate() {
            let d = l[j + j * ld];
            *inv = 1.0 / d;
        }
        ok && inv_d[..k].iter().all(|v| v.is_finite() && *v > 0.0)
    }
}

/// The exact allocator on faer kernels, for hundreds of actuators.
pub type FaerActiveSet = ActiveSetWls<Dyn, Dyn, FaerKernels>;

/// Build [`FaerActiveSet`] for the sizes of `weights`.
pub fn faer_active_set(weights: Weights<Dyn, Dyn>, settings: ActiveSetSettings) -> FaerActiveSet {
    let n = weights.actuators();
    ActiveSetWls::with_kernels(weights, settings, FaerKernels::new(n))
}
