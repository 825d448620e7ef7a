//! Typed errors: [`SetupError`] when building a solver or limiter,
//! [`TickError`] when a tick's data cannot be used.

use alloc::string::String;
use thiserror::Error;

/// Which input of a tick a [`TickError`] refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Quantity {
    /// The effectiveness matrix J.
    Effectiveness,
    /// The ideal command q.
    Command,
    /// The desired output v of the control-allocation form.
    Target,
    /// The preferred command u_p of the control-allocation form.
    Preferred,
    /// The lower bound of the admissible box.
    LowerBound,
    /// The upper bound of the admissible box.
    UpperBound,
    /// The admissible box as a whole (its length).
    Bounds,
}

impl core::fmt::Display for Quantity {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let s = match self {
            Quantity::Effectiveness => "effectiveness matrix J",
            Quantity::Command => "command",
            Quantity::Target => "target output",
            Quantity::Preferred => "preferred command",
            Quantity::LowerBound => "lower bound",
            Quantity::UpperBound => "upper bound",
            Quantity::Bounds => "admissible box",
        };
        f.write_str(s)
    }
}

/// An error found while building a solver, a limiter or a plant.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SetupError {
    /// An output weight Q_ii is negative or not finite (Q must be diagonal positive semidefinite).
    #[error("output weight Q[{index}] = {value} must be finite and >= 0")]
    InvalidOutputWeight {
        /// 0-based output index.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// An actuator weight R_ii is not strictly positive or not finite (R must be diagonal positive definite).
    #[error("actuator weight R[{index}] = {value} must be finite and > 0")]
    InvalidActuatorWeight {
        /// 0-based actuator index.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// Two sizes that must agree do not.
    #[error("dimension mismatch for {what}: expected {expected}, found {found}")]
    DimensionMismatch {
        /// What was being sized.
        what: &'static str,
        /// The size required.
        expected: usize,
        /// The size given.
        found: usize,
    },
    /// A limit has lower > upper, or a rate/acceleration that is negative or NaN.
    #[error("invalid limit for actuator {actuator}: {reason}")]
    InvalidLimit {
        /// 0-based actuator index.
        actuator: usize,
        /// Human-readable reason.
        reason: String,
    },
    /// A scalar setting is out of range.
    #[error("invalid setting {name} = {value}: {reason}")]
    InvalidSetting {
        /// Setting name.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// What is allowed.
        reason: &'static str,
    },
    /// A prioritised allocator was given no levels.
    #[error("a prioritised allocator needs at least one level")]
    NoLevels,
    /// A priority level lists no output rows.
    #[error("priority level {level} has no output rows")]
    EmptyLevel {
        /// 0-based level index.
        level: usize,
    },
    /// A priority level names an output row the weights do not have.
    #[error("priority level {level} names output row {row}, but there are {outputs} outputs")]
    RowOutOfRange {
        /// 0-based level index.
        level: usize,
        /// The row named.
        row: usize,
        /// Number of outputs m.
        outputs: usize,
    },
    /// An output row is in two priority levels.
    #[error("output row {row} is in priority levels {first} and {second}")]
    OverlappingLevels {
        /// The row.
        row: usize,
        /// The first level (0-based) that lists it.
        first: usize,
        /// The second.
        second: usize,
    },
    /// An output row is in no priority level.
    #[error("output row {row} is in no priority level")]
    MissingRow {
        /// The row.
        row: usize,
    },
    /// The allocator had no room for a workspace (a firmware region smaller than the sizes
    /// need).
    #[error("no room for a workspace of {bytes} bytes")]
    OutOfMemory {
        /// The bytes asked for.
        bytes: usize,
    },
}

/// Getters and `with_*` setters of a settings struct's plain fields, so that the settings
/// structs of the workspace read and validate one way. Each entry is `fn field -> Type;` (the
/// getter) then `fn with_field;` (a setter that stores the value as given) or
/// `fn with_field = check;` (one that stores `check(value)?`, `check` returning
/// `Result<Type, SetupError>`, and returns that `Result`); doc comments go before each `fn`.
#[macro_export]
macro_rules! settings_accessors {
    ($(@[$($generics:tt)*])? $ty:ty { $($(#[$get:meta])* fn $field:ident -> $t:ty; $(#[$set:meta])* fn $with:ident $(= $check:expr)?;)* }) => {
        impl $(<$($generics)*>)? $ty {
            $(
                $(#[$get])*
                pub fn $field(&self) -> $t {
                    self.$field
                }

                $crate::settings_accessors!(@with $(#[$set])* $with, $field: $t $(= $check)?);
            )*
        }
    };
    (@with $(#[$set:meta])* $with:ident, $field:ident: $t:ty) => {
        $(#[$set])*
        pub fn $with(mut self, value: $t) -> Self {
            self.$field = value;
            self
        }
    };
    (@with $(#[$set:meta])* $with:ident, $field:ident: $t:ty = $check:expr) => {
        $(#[$set])*
        pub fn $with(mut self, value: $t) -> Result<Self, $crate::SetupError> {
            self.$field = ($check)(value)?;
            Ok(self)
        }
    };
}

/// The checks of the settings structs' validating `with_*` setters, shared so that every
/// refusal has one shape.
impl SetupError {
    /// `value` when `ok`, else [`SetupError::InvalidSetting`] naming the setting and `reason`.
    pub fn check_setting(name: &'static str, value: f64, ok: bool, reason: &'static str) -> Result<f64, SetupError> {
        if ok {
            Ok(value)
        } else {
            Err(SetupError::InvalidSetting { name, value, reason })
        }
    }

    /// A tolerance: finite and ≥ 0 (in either precision).
    pub fn non_negative<T: crate::Real>(name: &'static str, value: T) -> Result<T, SetupError> {
        Self::check_setting(
            name,
            value.widen(),
            value.is_finite() && value >= T::ZERO,
            "must be finite and >= 0",
        )
        .map(|_| value)
    }

    /// An iteration cap: at least 1.
    pub fn iteration_cap(max_iterations: usize) -> Result<usize, SetupError> {
        Self::at_least_one("max_iterations", max_iterations, "must be at least 1")
    }

    /// A count (iterations, ticks): at least 1.
    pub fn at_least_one(name: &'static str, count: usize, reason: &'static str) -> Result<usize, SetupError> {
        Self::check_setting(name, 0.0, count > 0, reason).map(|_| count)
    }
}

/// An error that stops one tick. The previous tick's state is left untouched.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum TickError {
    /// A NaN or infinite entry where a finite number is needed.
    #[error("{quantity} has a non-finite entry {value} at index {index}")]
    NonFinite {
        /// Which input.
        quantity: Quantity,
        /// Linear index (column-major for matrices).
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// The admissible box of an actuator is empty (lower > upper).
    #[error("empty admissible box for actuator {actuator}: lower {lower} > upper {upper}")]
    EmptyBox {
        /// 0-based actuator index.
        actuator: usize,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// Sizes of a tick's inputs disagree with the solver's.
    #[error("dimension mismatch for {quantity}: expected {expected}, found {found}")]
    DimensionMismatch {
        /// Which input.
        quantity: Quantity,
        /// The size required.
        expected: usize,
        /// The size given.
        found: usize,
    },
    /// The reduced normal matrix is finite but could not be factorised. Appendix B proves this
    /// cannot happen in exact arithmetic with R > 0; in f64 it means R is lost in JᵀQJ (their
    /// ratio below the machine epsilon, so the free block is singular to working precision).
    /// A matrix that overflowed is [`TickError::Overflow`] instead.
    #[error(
        "the masked normal matrix (J^T Q J + R, free actuators) is not numerically positive definite at stage {stage}"
    )]
    NotPositiveDefinite {
        /// Redistribution stage (0-based) at which the factorisation failed: the number of
        /// actuators held when it was tried (0: the full H, also the target form's unconstrained
        /// optimum).
        stage: usize,
    },
    /// A block J_tᵀQJ_t + R of the receding-horizon QP is not numerically positive definite:
    /// R > 0 rules it out in exact arithmetic, so the data overflowed f64.
    #[error("the horizon QP's Hessian block of planned tick {tick} is not numerically positive definite")]
    PlanNotPositiveDefinite {
        /// The planned tick (0: the applied command).
        tick: usize,
    },
    /// The allocator had no room for a report's storage (the first tick of an
    /// [`crate::Allocation`] built without room for its outputs).
    #[error("no room for a report of {bytes} bytes")]
    OutOfMemory {
        /// The bytes asked for.
        bytes: usize,
    },
    /// A bug: an index that the allocator's own invariants keep in range missed its
    /// workspace, or an allocator's hook reported a held actuator past n. In this crate's
    /// allocators debug builds stop at the miss; release builds return this where the code that
    /// missed can (the firmware build links no panic at all).
    #[error("allocator {allocator} broke one of its own invariants (a bug)")]
    Internal {
        /// The allocator's [`crate::ControlAllocator::name`].
        allocator: &'static str,
    },
    /// An allocator's own solver failed (a decomposition that did not pass its check, a QP
    /// that did not converge).
    #[error("allocator {allocator} failed: {reason}")]
    SolverFailed {
        /// The allocator's [`crate::ControlAllocator::name`].
        allocator: &'static str,
        /// What went wrong.
        reason: String,
    },
    /// The allocator needs the paper's form (an ideal command): the non-linear refinement
    /// measures the output error from the ideal command's output.
    #[error("allocator {allocator} needs an ideal command (the paper's form), not a target output")]
    UnsupportedForm {
        /// The allocator's [`crate::ControlAllocator::name`].
        allocator: &'static str,
    },
    /// The allocator's answer lay outside the box by more than its boundary tolerance: a bug in
    /// the allocator (the final clamp removes round-off only), reported rather than hidden.
    #[error("the allocator's command for actuator {actuator} lies {distance} outside its box (tolerance {tolerance})")]
    OutsideBox {
        /// 0-based actuator index.
        actuator: usize,
        /// How far outside (actuator units).
        distance: f64,
        /// The allocator's boundary tolerance (actuator units).
        tolerance: f64,
    },
    /// The inputs are finite but so large that the computation overflowed f64 (e.g. |J|² beyond
    /// 1e308); no command is produced rather than a meaningless one.
    #[error("the computation overflowed f64 (inputs too large to combine)")]
    Overflow,
}

impl TickError {
    /// The error for a factorisation of `matrix` (its entries) that failed at `stage`:
    /// [`TickError::Overflow`] when an entry is not finite (the data overflowed on the way in),
    /// else [`TickError::NotPositiveDefinite`].
    pub fn factor_failed<'a, T: crate::Real>(matrix: impl IntoIterator<Item = &'a T>, stage: usize) -> Self {
        if matrix.into_iter().all(|x| x.is_finite()) {
            Self::NotPositiveDefinite { stage }
        } else {
            Self::Overflow
        }
    }
}
