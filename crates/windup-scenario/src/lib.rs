//! # windup-scenario
//!
//! Scenario files: a TOML description of a plant (an arm, a linear plant, a multirotor), its
//! limits, weights, trajectory, faults and obstacles ([`Scenario::parse`], every refusal naming
//! file, line and key), run in its cases and written as CSV, figures and a summary
//! ([`Scenario::run`]); the figures of the paper's reproduction ([`figures`]); and the JSON Lines
//! protocol of `windup solve` ([`solve`]). The `windup` program is a thin layer over this crate.

pub mod figures;
pub mod scenario;
pub mod solve;

use std::path::Path;

use windup_sim::paper::Row;

pub use scenario::{CustomRun, Scenario, ScenarioError};

/// What can go wrong in the program; printed as one line, never a backtrace.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// File system error.
    #[error("{path}: {message}")]
    Io {
        /// The file or directory.
        path: String,
        /// The OS message.
        message: String,
    },
    /// CSV error.
    #[error("{0}: {1}")]
    Csv(String, String),
    /// Solver error.
    #[error("solve failed: {0}")]
    Solve(String),
    /// Plot error.
    #[error("figure: {0}")]
    Plot(String),
    /// A refused scenario (file:line: key: message).
    #[error("{0}")]
    Scenario(String),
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

/// Write a reproduction's rows as CSV (header, then one record per sample).
pub fn write_csv(path: &Path, rows: &[Row]) -> Result<(), RunError> {
    let mut w = csv::Writer::from_path(path).map_err(|e| RunError::Csv(path.display().to_string(), e.to_string()))?;
    let err = |e: csv::Error| RunError::Csv(path.display().to_string(), e.to_string());
    let refined = rows.first().is_some_and(|r| r.refined.is_some());
    w.write_record(Row::header(refined)).map_err(err)?;
    for r in rows {
        w.write_record(r.record()).map_err(err)?;
    }
    w.flush().map_err(|e| RunError::io(path, e))
}
