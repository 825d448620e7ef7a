//! # windup-sim
//!
//! Trajectories ([`profile`]), closed-loop simulation of a plant through a limiter and an
//! allocator ([`simulate()`]), and the reproduction of the two worked examples of NASA TM-107330
//! ([`paper`]).

pub mod audit;
pub mod linear;
pub mod metrics;
pub use windup_multirotor as multirotor;
pub mod paper;
pub mod pose;
pub mod profile;
pub mod simulate;
pub mod table;

pub use profile::{interpolate, Profile};
pub use simulate::{
    refined_run, simulate, three_cases, Compensation, LevelMasks, Linearization, SimSettings, Stepper, ThreeCases,
    TickRecord,
};
pub use table::Table;
