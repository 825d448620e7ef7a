//! Test support shared by the windup crates' tests (a dev-dependency only, never published).
//!
//! - [`Case`]: one box-constrained allocation problem in dynamic sizes, with a mask of actuators
//!   to hold, and [`case`], its proptest strategy (two families of draws, [`Draws`]).
//! - [`raw_answer`]: one tick through the driver that also returns the hook's answer before the
//!   final clamp, so a test can check what the allocator itself computed rather than what
//!   settling clamped it to.
//! - [`outside`]: the largest distance of a command outside stated limits, written without
//!   [`Bounds`] so that a bug in the box code cannot hide a violation.
//! - [`trajectory`]: problems along a trajectory (J drifting, fixed or jumping; levels of a
//!   chosen singular-value spread; failed actuators), for warm-against-cold tests.
//! - [`lexkkt`]: the lexicographic KKT conditions of a prioritised answer, checked with an SVD
//!   (faer's, [`linalg`]) and nothing of the allocator's.
//! - [`linalg`]: an accurate SVD, rank, null space and minimum-norm solve for the oracles.
//! - [`CountingAllocator`] and [`allocations`]: a global allocator that counts allocations per
//!   thread, for the tests that prove a tick allocates nothing (each test binary installs it
//!   with `#[global_allocator]`).

pub mod bound_search;
pub mod lexkkt;
pub mod linalg;
pub mod trajectory;

use nalgebra::{allocator::Allocator, DMatrix, DVector, DefaultAllocator, Dim, Dyn};
use proptest::prelude::*;
use windup_core::{
    Allocate, Allocation, Bounds, ControlAllocator, Draft, Limit, Problem, Real, Side, Solved, TickError, TickStatus,
    Weights,
};

/// One box-constrained allocation problem (dynamic sizes; actuator and output units are
/// whatever the test means).
#[derive(Debug, Clone)]
pub struct Case {
    /// Jacobian J (m × n).
    pub j: DMatrix<f64>,
    /// Output weights Q (m, ≥ 0).
    pub q_w: DVector<f64>,
    /// Actuator weights R (n, > 0).
    pub r_w: DVector<f64>,
    /// Ideal command q (paper form).
    pub command: DVector<f64>,
    /// Lower bounds (n, may be −∞).
    pub lower: DVector<f64>,
    /// Upper bounds (n, may be +∞).
    pub upper: DVector<f64>,
    /// Actuators to hold in tests of a fixed held set (`true` = held).
    pub mask: Vec<bool>,
}

impl Case {
    /// The box, as a position limit.
    pub fn bounds(&self) -> Bounds<Dyn> {
        Bounds::from_bounds(self.lower.clone(), self.upper.clone(), Limit::Position)
            .expect("the strategy draws lower <= upper")
    }

    /// The weights Q and R.
    pub fn weights(&self) -> Weights<Dyn, Dyn> {
        Weights::new(self.q_w.clone(), self.r_w.clone()).expect("the strategy draws Q >= 0, R > 0")
    }

    /// Number of actuators n.
    pub fn n(&self) -> usize {
        self.command.len()
    }

    /// clamp(q) into the box, computed here rather than by [`Bounds`].
    pub fn clipped(&self) -> DVector<f64> {
        DVector::from_fn(self.n(), |i, _| self.command[i].max(self.lower[i]).min(self.upper[i]))
    }

    /// The paper's form as a target problem: v = J·q, u_p = clamp(q).
    pub fn target_and_preferred(&self) -> (DVector<f64>, DVector<f64>) {
        (&self.j * &self.command, self.clipped())
    }

    /// The held set from the mask, each actuator at the bound nearest its command.
    pub fn held(&self) -> Vec<(usize, Side)> {
        (0..self.n())
            .filter(|&i| self.mask[i])
            .map(|i| {
                let x = self.command[i];
                let side = if (x - self.lower[i]).abs() < (self.upper[i] - x).abs() {
                    Side::Lower
                } else {
                    Side::Upper
                };
                (i, side)
            })
            .collect()
    }
}

/// Which family of problems [`case`] draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Draws {
    /// Boxes straddling 0 ([−2, 0] × [0, 2]); one J in four has a repeated column and one a
    /// zero row. Well enough conditioned for tolerance-based comparisons with a QP solver.
    Mild,
    /// Boxes drawn anywhere in [−2, 2] (the ideal command may be far outside), and the
    /// degenerate draws: repeated columns, a zero row, rank one, R tiny relative to JᵀQJ, a
    /// single-point box, infinite sides (one each in eight).
    Degenerate,
}

/// Random problems up to `max_m` × `max_n` (at least 1 × 1): J entries in [−3, 3], Q in
/// {0} ∪ [0.01, 100] (zero one time in five), R in [1e-3, 10], q in [−3, 3], a random mask.
pub fn case(max_m: usize, max_n: usize, draws: Draws) -> impl Strategy<Value = Case> {
    let kinds = match draws {
        Draws::Mild => 4u8,
        Draws::Degenerate => 8,
    };
    (1usize..=max_m, 1usize..=max_n, 0u8..kinds).prop_flat_map(move |(m, n, kind)| {
        let sides = match draws {
            Draws::Mild => (-2.0f64..0.0, 0.0f64..2.0).boxed(),
            Draws::Degenerate => (-2.0f64..0.5, -0.5f64..2.0).boxed(),
        };
        (
            proptest::collection::vec(-3.0f64..3.0, m * n),
            proptest::collection::vec(prop_oneof![1 => Just(0.0), 4 => 0.01f64..100.0], m),
            proptest::collection::vec(1e-3f64..10.0, n),
            proptest::collection::vec(-3.0f64..3.0, n),
            proptest::collection::vec(sides, n),
            proptest::collection::vec(any::<bool>(), n),
        )
            .prop_map(move |(jv, q_w, r_w, command, bx, mask)| {
                let mut j = DMatrix::from_vec(m, n, jv);
                let mut r_w = DVector::from_vec(r_w);
                let mut lower = DVector::from_fn(n, |i, _| bx[i].0.min(bx[i].1));
                let mut upper = DVector::from_fn(n, |i, _| bx[i].0.max(bx[i].1));
                match (kind, draws) {
                    (1, _) if n > 1 => {
                        let c = j.column(0).clone_owned();
                        j.set_column(n - 1, &c);
                    }
                    (2, _) => j.row_mut(0).fill(0.0),
                    (3, Draws::Degenerate) => {
                        let (a, b) = (j.column(0).clone_owned(), j.row(0).clone_owned());
                        j = &a * &b;
                    }
                    (4, Draws::Degenerate) => r_w *= 1e-6,
                    (5, Draws::Degenerate) => upper[0] = lower[0],
                    (6, Draws::Degenerate) => {
                        lower[0] = f64::NEG_INFINITY;
                        upper[n - 1] = f64::INFINITY;
                    }
                    _ => {}
                }
                Case {
                    j,
                    q_w: DVector::from_vec(q_w),
                    r_w,
                    command: DVector::from_vec(command),
                    lower,
                    upper,
                    mask,
                }
            })
    })
}

/// One tick of `allocator` through the driver ([`Allocate::allocate`]) into `out`, returning
/// also the hook's own answer before settling's final clamp (so a test checks what the
/// allocator computed, not what settling clamped it to) and the status.
pub fn raw_answer<M: Dim, N: Dim, T: Real, A: ControlAllocator<M, N, T> + ?Sized>(
    allocator: &mut A,
    problem: &Problem<'_, M, N, T>,
    out: &mut Allocation<N, T>,
) -> Result<(Vec<T>, TickStatus), TickError>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    let mut spy = Spy {
        inner: allocator,
        command: Vec::new(),
    };
    let status = spy.allocate(problem, out)?;
    Ok((spy.command, status))
}

/// An allocator that runs another and keeps a copy of its hook's answer.
struct Spy<'a, A: ?Sized, T> {
    inner: &'a mut A,
    command: Vec<T>,
}

impl<M: Dim, N: Dim, T: Real, A: ControlAllocator<M, N, T> + ?Sized> ControlAllocator<M, N, T> for Spy<'_, A, T>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    fn solve_raw(&mut self, problem: &Problem<'_, M, N, T>, draft: &mut Draft<N, T>) -> Result<Solved, TickError> {
        let solved = self.inner.solve_raw(problem, draft)?;
        self.command = draft.command.as_slice().to_vec();
        Ok(solved)
    }

    fn weights(&self) -> Option<&Weights<M, N, T>> {
        self.inner.weights()
    }

    fn boundary_tolerance(&self) -> T {
        self.inner.boundary_tolerance()
    }

    fn commit(&mut self) {
        self.inner.commit();
    }

    fn abort(&mut self) {
        self.inner.abort();
    }

    fn name(&self) -> &'static str {
        self.inner.name()
    }
}

/// The largest distance of `u` outside [`lower`, `upper`] (0 when inside; +∞ for a non-finite
/// entry), with the actuator — plain comparisons, independent of [`Bounds`].
pub fn outside(lower: &[f64], upper: &[f64], u: &[f64]) -> (usize, f64) {
    let mut worst = (0, 0.0);
    for (i, ((&lo, &hi), &x)) in lower.iter().zip(upper).zip(u).enumerate() {
        let d = if x.is_finite() {
            (lo - x).max(x - hi).max(0.0)
        } else {
            f64::INFINITY
        };
        if d > worst.1 {
            worst = (i, d);
        }
    }
    worst
}

/// A global allocator that counts allocations and reallocations per thread (frees are not
/// counted). Install it in a test binary:
/// `#[global_allocator] static GLOBAL: windup_testkit::CountingAllocator = windup_testkit::CountingAllocator;`
pub struct CountingAllocator;

thread_local! {
    // Per thread, so that tests running in parallel (and the harness) do not count each other.
    static ALLOCATIONS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// Allocations made so far on this thread (through [`CountingAllocator`]).
pub fn allocations() -> usize {
    ALLOCATIONS.with(std::cell::Cell::get)
}

fn count_one() {
    // `try_with`: a thread being torn down has no counter left, and must still allocate.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// A counting GlobalAlloc needs `unsafe impl`; it forwards every call to the system allocator.
#[allow(unsafe_code)]
unsafe impl std::alloc::GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        count_one();
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new_size: usize) -> *mut u8 {
        count_one();
        unsafe { std::alloc::System.realloc(ptr, layout, new_size) }
    }
}
