//! One run's per-tick table, as numbers: what a CSV file, a plot or a numpy array is made from.

use serde::Serialize;

/// Per-tick values of a run: numeric columns, then the text column `saturated`.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Table {
    /// Names of the numeric columns, in order; units are in the names' documentation
    /// ([`crate::paper::Row::header`], [`crate::linear::LinearRun::table`]).
    pub columns: Vec<String>,
    /// One row per tick, `columns.len()` values each.
    pub rows: Vec<Vec<f64>>,
    /// Per tick, the saturated actuators of the compensated case as `q<i>:<limit>` for arms and
    /// `u<i>:<limit>` for linear plants (1-based), joined by `;`.
    pub saturated: Vec<String>,
}

impl Table {
    /// The values of column `name`, one per tick, or `None` if there is no such column.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let c = self.columns.iter().position(|n| n == name)?;
        Some(self.rows.iter().map(|r| r[c]).collect())
    }

    /// The CSV header: the numeric columns, then `saturated`.
    pub fn header(&self) -> Vec<String> {
        let mut h = self.columns.clone();
        h.push("saturated".into());
        h
    }

    /// Row `k` as text, full precision (Rust's shortest round-trip form), in header order.
    pub fn record(&self, k: usize) -> Vec<String> {
        let mut r: Vec<String> = self.rows[k].iter().map(|v| format!("{v}")).collect();
        r.push(self.saturated[k].clone());
        r
    }
}
