//! # windup
//!
//! Facade over the workspace crates: [`core`] (traits and the paper's
//! Windup Feedback allocator), [`arm`] (the elbow arm and any
//! Denavit–Hartenberg serial arm) and [`sim`] (trajectories, closed-loop
//! simulation and the reproduction of NASA TM-107330).
//!
//! The command-line program lives in the `windup-cli` crate
//! (`cargo run --release -- reproduce`).

pub use windup_arm as arm;
pub use windup_core as core;
pub use windup_sim as sim;

/// The README's code blocks are compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
