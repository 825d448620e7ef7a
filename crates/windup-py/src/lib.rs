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
mod ik;
mod limiters;
mod scenario;
mod solve;
mod tracker;

use pyo3::prelude::*;

/// `m.add_function` and `m.add_class` for each listed item.
macro_rules! add {
    ($m:ident; functions: $($f:path),*; classes: $($c:ty),*) => {
        $($m.add_function(wrap_pyfunction!($f, $m)?)?;)*
        $($m.add_class::<$c>()?;)*
    };
}

#[pymodule]
fn _windup(m: &Bound<'_, PyModule>) -> PyResult<()> {
    add! { m;
        functions: solve::solve, solve::solve_batch, solve::rust_solve_seconds, limiters::admissible_box,
            scenario::run_scenario, ik::solve_ik;
        classes: ik::IkResult, solve::Allocation, solve::Allocator, solve::BatchResult, horizon::HorizonAllocator, arm::SerialArm,
            tracker::PoseTracker, limiters::Limiter, limiters::PositionLimiter, limiters::RateLimiter,
            limiters::AccelerationLimiter, limiters::FrozenLimiter, limiters::KeepOutInterval
    }
    // The methods this build runs (`qp-*` need the `qp` feature).
    let methods: Vec<&str> = windup_solve::Method::ALL
        .iter()
        .filter(|m| m.available())
        .map(|m| m.name())
        .collect();
    m.add("METHODS", methods)?;
    m.add("STATUS", solve::status_names())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
