//! # windup-scenario
//!
//! Scenario files: a TOML description of a plant (an arm, a linear plant, a multirotor), its
//! limits, weights, trajectory, faults and obstacles ([`Scenario::parse`], every refusal naming
//! file, line and key), run in its cases into a report value ([`Scenario::execute`]: per-tick
//! [`windup_sim::Table`], typed [`Summary`], figures) that [`ScenarioReport::write`] writes as
//! CSV, PNG, `summary.json` and `summary.md` ([`Scenario::run`] does both); the figures of the paper's reproduction ([`figures`]);. The `windup` program is a thin layer over this crate and `windup-solve`.

#[cfg(feature = "figures")]
pub mod figures;
pub mod scenario;
mod spec;

use std::path::Path;

use windup_sim::Table;

pub use scenario::{
    AllocatorReport, ArmSummary, AxisUnmet, CustomRun, HorizonLength, HorizonSummary, KeepOutReport, LinearSummaryFile,
    PoseSummaryFile, Scenario, ScenarioError, ScenarioReport, Summary, MAX_HORIZON, MAX_TICKS,
};

/// One case a scenario run may contain: its name (the CSV columns' prefix and the figures'
/// legend) and when a run has it.
#[derive(Debug, Clone, Copy)]
pub struct Case {
    /// The name in columns, legends and summaries.
    pub name: &'static str,
    /// When a run has it, and what it is.
    pub what: &'static str,
}

/// Every case a scenario run can write, in the order the runs write them (the help of
/// `windup run` is made from it, and a test checks every shipped run's columns against it).
pub const CASES: &[Case] = &[
    Case {
        name: "ideal",
        what: "always: the trajectory without limits",
    },
    Case {
        name: "uncompensated",
        what: "always: the ideal command clipped into each tick's box (plain saturation)",
    },
    Case {
        name: "compensated",
        what: "always: the scenario's allocator (Windup Feedback; the exact allocator with exact = true; the \
               prioritised allocator with [priorities])",
    },
    Case {
        name: "refined",
        what: "with refine = N: the exact allocator and up to N Gauss-Newton corrections per tick",
    },
    Case {
        name: "horizon",
        what: "with horizon = H: the receding-horizon allocator planning H ticks ahead",
    },
];

/// The multirotor scenarios' side-by-side allocators (`allocators` in the summary), in order.
pub const MULTIROTOR_ALLOCATORS: &[Case] = &[
    Case {
        name: "clip",
        what: "plain clipping",
    },
    Case {
        name: "windup",
        what: "the paper's sequential Windup Feedback",
    },
    Case {
        name: "active-set",
        what: "the exact weighted optimum",
    },
    Case {
        name: "px4-desaturation",
        what: "the PX4-style desaturation baseline",
    },
    Case {
        name: "prioritized",
        what: "with [priorities]: the exact lexicographic optimum of the levels",
    },
];

/// `windup run --help`, from [`CASES`] and [`MULTIROTOR_ALLOCATORS`].
pub fn run_help() -> String {
    use std::fmt::Write as _;
    let mut h = String::from(
        "Run a scenario file (TOML: plant, limits, weights, trajectory, faults, obstacles; see scenarios/README.md, \
         `windup scenarios` lists the shipped ones) and write its CSV, figures and summary.\n\nCases of a run:\n",
    );
    for c in CASES {
        let _ = writeln!(h, "  {:<14} {}", c.name, c.what);
    }
    h.push_str("\nMultirotor runs also compare, on the same limits (summary `allocators`):\n");
    for c in MULTIROTOR_ALLOCATORS {
        let _ = writeln!(h, "  {:<17} {}", c.name, c.what);
    }
    h
}

/// What can go wrong running a scenario or the reproduction and writing its files; printed as
/// one line, never a backtrace.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    /// File system error.
    #[error("{path}: {message}")]
    Io {
        /// The file or directory.
        path: String,
        /// The OS message.
        message: String,
    },
    /// A CSV file could not be written.
    #[error("{path}: {message}")]
    Csv {
        /// The file.
        path: String,
        /// The CSV writer's message.
        message: String,
    },
    /// A JSON file could not be encoded.
    #[error("{path}: {message}")]
    Encode {
        /// The file.
        path: String,
        /// The encoder's message.
        message: String,
    },
    /// A tick of the run failed.
    #[error("{scenario}: {source}")]
    Tick {
        /// Scenario or example name.
        scenario: String,
        /// The allocator's or plant's error.
        #[source]
        source: windup_core::TickError,
    },
    /// A figure could not be drawn.
    #[error("figure {figure}: {message}")]
    Plot {
        /// The figure's file stem.
        figure: String,
        /// The plotting library's message.
        message: String,
    },
    /// A run method for the other plant family was called.
    #[error("{scenario} is {found} scenario: use {use_instead}")]
    WrongPlant {
        /// Scenario name.
        scenario: String,
        /// `an arm` or `a linear`.
        found: &'static str,
        /// The method that runs it.
        use_instead: &'static str,
    },
    /// A refused scenario (file:line: key: message).
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
}

impl RunError {
    /// A file-system error at `path`.
    pub fn io(path: &Path, e: std::io::Error) -> Self {
        RunError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        }
    }
}

/// Write a per-tick table as CSV (header, then one record per tick, full precision).
pub fn write_table(path: &Path, table: &Table) -> Result<(), RunError> {
    let err = |e: csv::Error| RunError::Csv {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let mut w = csv::Writer::from_path(path).map_err(err)?;
    w.write_record(table.header()).map_err(err)?;
    for k in 0..table.rows.len() {
        w.write_record(table.record(k)).map_err(err)?;
    }
    w.flush().map_err(|e| RunError::io(path, e))
}
