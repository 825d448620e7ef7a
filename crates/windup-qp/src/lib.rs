//! # windup-qp
//!
//! Trusted references for the closed-form allocators of `windup-core`, solved with the Clarabel
//! interior-point solver. Both minimise the paper's performance index written in terms of the
//! admissible command u (c = clamp(q, lower, upper)):
//!
//! ```text
//! PI(u) = ½‖J(u − q)‖²_Q + ½‖u − c‖²_R
//! ```
//!
//! - [`BoxQp`]: subject to lower ≤ u ≤ upper. Strictly convex (R > 0), so its optimum is unique:
//!   the best admissible command under the paper's own criterion.
//! - [`ActiveSetQp`]: with a given set S of actuators fixed at given bounds and the others free
//!   and unconstrained — what the masked gain of eq. (3) solves in one shot for that S
//!   ([`windup_core::WindupFeedback::solve_with_held`]).
//! - [`lexicographic`]: the lexicographic optimum of priority levels, one QP per level with the
//!   higher levels' rows as equality constraints — the reference of
//!   [`windup_core::Prioritized`].
//!
//! Each Clarabel problem is built once per size (per free-set size for the active-set QP) with
//! presolve off and structural zeros kept, and later ticks only update its data
//! (`update_P`, `update_q`, `update_b`): no new solver per tick.

pub mod compare;
mod lex;
mod qp;

pub use compare::{compare, markdown, CompareError, Report};
pub use lex::{lexicographic, LexProblem};
pub use qp::{nearest_side, ActiveSetQp, BoxQp, QpError, QpSettings};
