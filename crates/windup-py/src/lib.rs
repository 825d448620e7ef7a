//! Python bindings of windup, built by maturin into the package `windup` (see `README.md`).
//!
//! Every function takes numpy float64 arrays (or anything numpy converts to them, in any memory
//! order) and returns numpy arrays. Solves release the GIL; bad input raises `ValueError` (or
//! `TypeError` for a wrong type) with the message the Rust side gives.
// pyo3's macros expand to the FFI glue, which is unsafe code; this crate writes none itself.
#![allow(unsafe_code)]

mod arm;
mod convert;
mod horizon;
mod limiters;
mod scenario;
mod solve;
mod tracker;

use pyo3::prelude::*;

#[pymodule]
fn _windup(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(solve::solve, m)?)?;
    m.add_function(wrap_pyfunction!(solve::solve_batch, m)?)?;
    m.add_function(wrap_pyfunction!(solve::rust_solve_seconds, m)?)?;
    m.add_class::<solve::Allocation>()?;
    m.add_class::<solve::Allocator>()?;
    m.add_class::<solve::BatchResult>()?;
    m.add_class::<horizon::HorizonAllocator>()?;
    m.add_class::<arm::SerialArm>()?;
    m.add_class::<tracker::PoseTracker>()?;
    m.add_class::<limiters::Limiter>()?;
    m.add_class::<limiters::PositionLimiter>()?;
    m.add_class::<limiters::RateLimiter>()?;
    m.add_class::<limiters::AccelerationLimiter>()?;
    m.add_class::<limiters::FrozenLimiter>()?;
    m.add_class::<limiters::KeepOutInterval>()?;
    m.add_function(wrap_pyfunction!(limiters::admissible_box, m)?)?;
    m.add_function(wrap_pyfunction!(scenario::run_scenario, m)?)?;
    let methods: Vec<&str> = windup_solve::Method::ALL.iter().map(|m| m.name()).collect();
    m.add("METHODS", methods)?;
    m.add("STATUS", solve::STATUS.to_vec())?;
    Ok(())
}
