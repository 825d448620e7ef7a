//! The report: summaries (what `summary.json` holds), the per-tick table and the figures, and writing them.

use super::*;

/// A half-space keep-out of an arm scenario, measured over the run.
#[derive(Debug, Clone, Serialize)]
pub struct KeepOutReport {
    /// The guarded point: `gripper` or `wrist`.
    pub point: &'static str,
    /// Smallest clearance normal·p − offset over the ideal run (length unit; < 0 means inside).
    pub min_clearance_ideal: f64,
    /// The same over the compensated run.
    pub min_clearance_compensated: f64,
    /// The same over the uncompensated (clipped) run.
    pub min_clearance_uncompensated: f64,
    /// Whether the compensated run entered the keep-out.
    pub entered_compensated: bool,
    /// The refined case's smallest clearance, when the run has one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_clearance_refined: Option<f64>,
    /// The receding-horizon case's smallest clearance, when the run has one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_clearance_horizon: Option<f64>,
}

/// The summary of an arm scenario.
#[derive(Debug, Clone, Serialize)]
pub struct ArmSummary {
    /// Scenario name.
    pub scenario: String,
    /// Plant kind (`elbow`, `puma560`, `dh`).
    pub plant: String,
    /// The figures of merit of the run (one entry).
    pub examples: Vec<windup_sim::paper::ExampleSummary>,
    /// Ticks whose box had a limit conflict.
    pub conflict_ticks: usize,
    /// Joints (1-based) involved in a conflict.
    pub conflict_joints: Vec<usize>,
    /// One report per half-space keep-out.
    pub keep_outs: Vec<KeepOutReport>,
    /// The receding-horizon case (`[solver] horizon`), gripper position error in the arm's
    /// length unit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub horizon: Option<HorizonSummary>,
}

/// The receding-horizon case of a scenario (`[solver] horizon`).
#[derive(Debug, Clone, Serialize)]
pub struct HorizonSummary {
    /// Ticks planned per tick at the start of the move (the move's length for `"all"`).
    pub horizon: usize,
    /// Whether the plan covers the whole rest of the move (`"all"`).
    pub whole_move: bool,
    /// Largest tracking error over the run (arms: gripper position error in the arm's length
    /// unit; linear plants: ‖√Q·(y_ideal − y)‖).
    pub max_error: f64,
    /// The tracking error at the last sample.
    pub final_error: f64,
    /// Every applied command audited against the stated limits (not against its box).
    pub admissible: bool,
    /// The most active-set iterations one tick's QP took.
    pub max_qp_iterations: usize,
}

/// The summary of a linear or multirotor scenario.
#[derive(Debug, Clone, Serialize)]
pub struct LinearSummaryFile {
    /// Scenario name.
    pub scenario: String,
    /// Plant kind (`linear`, `hexacopter`, `multirotor`).
    pub plant: String,
    /// The figures of merit of the three cases.
    pub summary: windup_sim::linear::LinearSummary,
    /// Hexacopters only: the PX4-style sequential desaturation baseline on the same run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub px4_style: Option<AllocatorReport>,
    /// Multirotors: every allocator on the same run, side by side.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub allocators: Vec<AllocatorReport>,
    /// The receding-horizon case (`[solver] horizon`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub horizon: Option<HorizonSummary>,
}

/// The summary of a URDF arm scenario (tool pose errors in metres and degrees).
#[derive(Debug, Clone, Serialize)]
pub struct PoseSummaryFile {
    /// Scenario name.
    pub scenario: String,
    /// Plant kind (`urdf`).
    pub plant: String,
    /// The chain's base link.
    pub base_link: String,
    /// The chain's tip link.
    pub tip_link: String,
    /// The joints, in chain order.
    pub joints: Vec<String>,
    /// Errors per case, the audit against the stated limits, the saturations.
    pub summary: windup_sim::pose::PoseSummary,
}

/// A scenario's summary, as written to `summary.json`.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum Summary {
    /// An arm scenario.
    Arm(ArmSummary),
    /// A linear or multirotor scenario.
    Linear(LinearSummaryFile),
    /// A URDF arm scenario.
    Pose(PoseSummaryFile),
}

impl Summary {
    /// The plant kind.
    pub fn plant(&self) -> &str {
        match self {
            Summary::Arm(a) => &a.plant,
            Summary::Linear(l) => &l.plant,
            Summary::Pose(p) => &p.plant,
        }
    }

    /// Whether every command of the compensated case lay in its tick's box.
    pub fn admissible(&self) -> bool {
        match self {
            Summary::Arm(a) => a.examples.iter().all(|e| e.admissible),
            Summary::Linear(l) => l.summary.admissible,
            Summary::Pose(p) => p.summary.admissible,
        }
    }
}

/// One allocator on a multirotor run: what it left unmet on each axis, then weighed like the
/// compensated case.
#[derive(Debug, Clone, Serialize)]
pub struct AllocatorReport {
    /// The allocator's name (one of [`crate::MULTIROTOR_ALLOCATORS`]).
    pub allocator: &'static str,
    /// The unmet demand |v − J·u| on roll, pitch, yaw torque and thrust.
    pub unmet: Vec<AxisUnmet>,
    /// Largest ‖√Q·(y_ideal − y)‖ over the run (output units).
    pub max_output_error: f64,
    /// ‖√Q·(y_ideal − y)‖ at the last sample.
    pub final_output_error: f64,
    /// Largest |y_ideal − y| of each output.
    pub max_abs_error_per_output: Vec<f64>,
    /// Whether every command lay in its box.
    pub admissible: bool,
}

/// The unmet demand of one axis of a multirotor over a run.
#[derive(Debug, Clone, Serialize)]
pub struct AxisUnmet {
    /// `roll`, `pitch`, `yaw` or `thrust`.
    pub axis: &'static str,
    /// `N·m` or `N`.
    pub unit: &'static str,
    /// The largest |v − J·u| over the run (a rotor loss's transient included).
    pub max: f64,
    /// |v − J·u| at the last sample.
    #[serde(rename = "final")]
    pub last: f64,
}

/// What a scenario run produced ([`Scenario::execute`]): the per-tick table, the summary, the
/// lines a person reads and the figures, none of it written yet.
pub struct ScenarioReport {
    /// Every tick of the three cases (arms: joint angles in degrees, lengths in the arm's unit;
    /// linear plants: actuator and output units). The CSV file's content.
    pub table: windup_sim::Table,
    /// The figures of merit; `summary.json`'s content.
    pub summary: Summary,
    /// One line per figure of merit, as printed by `windup run`.
    pub text: String,
    /// The figures, by file stem (with the `figures` feature).
    #[cfg(feature = "figures")]
    pub figures: Vec<(String, Fig)>,
}

impl ScenarioReport {
    /// Write `<name>.csv`, the figures (if `with_figures`), `summary.json` and `summary.md` into
    /// `out` (created if missing); returns the printed lines and where they went.
    pub fn write(&self, name: &str, out: &Path, with_figures: bool) -> Result<String, RunError> {
        fs::create_dir_all(out).map_err(|e| RunError::io(out, e))?;
        crate::write_table(&out.join(format!("{name}.csv")), &self.table)?;
        #[cfg(feature = "figures")]
        if with_figures {
            for (stem, fig) in &self.figures {
                fig.write(out, stem)?;
            }
        }
        #[cfg(not(feature = "figures"))]
        let _ = with_figures;
        let p = out.join("summary.json");
        let json = serde_json::to_string_pretty(&self.summary).map_err(|e| RunError::Encode {
            path: p.display().to_string(),
            message: e.to_string(),
        })?;
        write_text(&p, &(json + "\n"))?;
        let md = format!(
            "# Scenario {name}\n\nPlant `{}`.\n\n```text\n{}```\n",
            self.summary.plant(),
            self.text
        );
        write_text(&out.join("summary.md"), &md)?;
        Ok(format!("{}wrote {}", self.text, out.display()))
    }
}

pub(super) fn write_text(p: &Path, text: &str) -> Result<(), RunError> {
    fs::write(p, text).map_err(|e| RunError::io(p, e))
}
