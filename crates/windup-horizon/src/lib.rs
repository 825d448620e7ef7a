//! # windup-horizon
//!
//! Receding-horizon (predictive) allocation. A rate limit couples consecutive ticks: a joint
//! needed later cannot get there in time if no tick looks ahead. [`HorizonAllocator`] plans the
//! next H commands each tick — the position range at every planned tick, the rate (and
//! acceleration) limits between consecutive planned commands, starting from the applied command
//! — on J and the forward map's residual along the previous plan shifted (one QP per tick), and
//! applies the first. [`BandedQp`] is that QP's exact solver: a primal active-set method in
//! range-space form whose normal matrix is banded in time, warm-started from the shifted
//! previous working set, allocation-free per tick once built.
//!
//! Symbols as in the paper: J (effectiveness), Q (output weights), R (actuator weights), q (ideal
//! command), and here ū_t (linearisation point of planned tick t), e_t (its output residual).

pub mod allocator;
pub mod qp;

pub use allocator::{HorizonAllocator, HorizonReport, HorizonSettings, PlanLimits, Previewed};
pub use qp::{BandedQp, QpOutcome};
