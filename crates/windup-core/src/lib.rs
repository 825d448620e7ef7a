//! # windup-core
//!
//! The three roles of the Windup Feedback scheme of NASA TM-107330 (Litt, Hickman & Guo, 1996),
//! kept apart by traits so that a user can plug in a new plant or limiter without touching this
//! crate:
//!
//! - a [`Plant`] gives the effectiveness matrix J (output sensitivity to each actuator) at a
//!   command, and optionally its forward map ([`ForwardMap`]);
//! - a [`Limiter`] turns limits into this tick's admissible box ([`Bounds`]); limiters compose by
//!   intersection;
//! - a [`ControlAllocator`] turns the ideal command and the box into an admissible command:
//!   [`WindupFeedback`] is the paper's closed-form masked gain (eq. 3) applied sequentially;
//!   [`ActiveSetWls`] is the exact box-constrained optimum of the same criterion (the default
//!   answer); [`Clip`] is plain clipping.
//!
//! All types are generic over nalgebra dimensions: `Const<N>` gives stack-allocated fixed-size
//! matrices (the allocation-free tick path), `Dyn` gives heap storage sized once. The
//! single-level allocators ([`ActiveSetWls`], [`WindupFeedback`], [`Clip`]) and what they take
//! ([`Bounds`], [`Weights`], [`Problem`], [`Allocation`]) are also generic over the scalar,
//! [`Real`]: `f64` by default, `f32` for flight controllers with a single-precision FPU, one
//! code for both, each default tolerance derived from the type's ε ([`Real::KKT_TOLERANCE`],
//! [`Real::BOUNDARY_TOLERANCE`]).
//!
//! ## Without the standard library
//!
//! With its default `std` feature off the crate is `#![no_std]`: firmware builds it with
//! `cargo build -p windup-core --no-default-features`. It still needs `alloc`, because the
//! allocators' workspaces are sized once when they are built; a tick then allocates nothing
//! on `Const` sizes, as with `std`. The float functions come from libm there.
//!
//! ## Symbols
//!
//! | paper | meaning | code |
//! |---|---|---|
//! | q | ideal command | [`Demand::Command`], [`Problem::command`] |
//! | v, u_p | desired output, preferred command (control-allocation form) | [`Demand::Target`] |
//! | J | effectiveness matrix / Jacobian (eq. 1) | [`Problem::jacobian`], [`Plant::effectiveness`] |
//! | Q | output weights, diagonal ≥ 0 | [`Weights::q`] |
//! | R | actuator weights, diagonal > 0 | [`Weights::r`] |
//! | I* | identity without the saturated columns | actuators not yet held (see [`WindupFeedback`]) |
//! | Δq | unmet demand of a saturated actuator | [`Saturation::redistributed`] |
//! | q* | supplemental command | [`Allocation::supplemental`] |
//! | PI | performance index (eq. 2) | [`performance_index`], [`TickInfo::cost`] |
//!
//! ## Why the order is stable
//!
//! With the order re-sorted every tick by overshoot, the paper's position-limit example
//! limit-cycles: joint 4, whose *ideal* command lies below its rate box while the compensation for
//! joint 3 pushes it above, is held at alternate sides on alternate ticks (a full 1.8° step up and
//! down). [`OrderPolicy::Stable`] processes the previous tick's saturated actuators first, in
//! their previous order, so joint 3's demand is redistributed before joint 4 is judged.

#![cfg_attr(not(feature = "std"), no_std)]

extern crate alloc;

pub mod active_set;
pub mod allocator;
pub mod bounds;
mod checked;
pub mod error;
pub mod fallible;
pub mod limiter;
mod math;
pub mod plant;
pub mod prioritized;
pub mod real;
pub mod refine;
pub mod weights;
pub mod windup;

pub use active_set::{kkt_violation, ActiveSetSettings, ActiveSetWls, DenseKernels, PlainKernels, WarmStart};
pub use allocator::{
    performance_index, Allocate, Allocates, Allocation, Clip, ControlAllocator, Demand, Draft, Problem, Saturation,
    Solved, TickInfo, TickStatus,
};
pub use bounds::{Bounds, Conflict, Limit, Side};
pub use error::{Quantity, SetupError, TickError};
pub use limiter::{
    AccelerationLimiter, FrozenLimiter, KeepOutInterval, Limiter, PositionLimiter, RateLimiter, TickContext, Unlimited,
};
pub use plant::{ForwardMap, LinearPlant, Plant};
pub use prioritized::{
    Level, LevelReport, Prioritized, PrioritizedSettings, TickPath, PRICE_TOLERANCE, RANK_TOLERANCE,
};
pub use real::Real;
pub use refine::{RefineSettings, Refined, RefinementInfo};
pub use weights::Weights;
pub use windup::{run_sequential, MaskedGain, OrderPolicy, SequentialBackend, WindupFeedback, WindupSettings};

/// Re-export of the linear-algebra crate the traits are written in.
pub use nalgebra;
