//! Runs of an arm whose task is a tool pose path (any number of joints, a redundant arm too):
//! the ideal joint path found without limits, then the same three cases as the paper's examples
//! (ideal, clipped, compensated) and optionally a refined one, each error measured on the tool
//! pose through the plant's forward map.
//!
//! Units: joint variables in radians (revolute) or metres (prismatic); positions in metres;
//! orientation errors in degrees in the summary.

use nalgebra::{DVector, Dyn, Matrix4, Vector3, U6};
use serde::Serialize;
use windup_core::{
    ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, Clip, ControlAllocator, ForwardMap, Limiter,
    Problem, RefineSettings, Refined, TickError, Weights,
};

use crate::audit::{audit, StatedLimits};
use crate::metrics::{saturation_spans, SaturationSpan};
use crate::profile::Profile;
use crate::simulate::{simulate, Compensation, SimSettings, TickRecord};

/// A pose-tracking arm: 6 outputs (tool position, then orientation), n joints, 4 × 4 poses.
pub trait PoseArm: ForwardMap<Outputs = U6, Actuators = Dyn, Output = Matrix4<f64>> {}

impl<P: ForwardMap<Outputs = U6, Actuators = Dyn, Output = Matrix4<f64>>> PoseArm for P {}

/// Tool poses along a straight line from `start`: the position moves by `displacement` (metres,
/// base frame) with the velocity profile `profile`, the orientation is held; `ticks` poses after
/// the start (the last one at the end of the line).
pub fn line_path(
    start: &Matrix4<f64>,
    displacement: &Vector3<f64>,
    ticks: usize,
    profile: Profile,
) -> Vec<Matrix4<f64>> {
    let zero = DVector::zeros(1);
    let one = DVector::from_element(1, 1.0);
    crate::profile::interpolate(&zero, &one, ticks, profile)
        .into_iter()
        .skip(1)
        .map(|s| {
            let mut t = *start;
            for r in 0..3 {
                t[(r, 3)] += s[0] * displacement[r];
            }
            t
        })
        .collect()
}

/// The ideal joint path along `poses` from `start` (one command per pose), without limits: each
/// tick takes Gauss–Newton steps on the pose, min ½‖J·d − e‖²_Q + ½‖d − (posture − q)‖²_R over an
/// unbounded box (the exact allocator in the control-allocation form), until the weighted pose
/// error is below 1e-12 or after 8 steps. A tiny R leaves the pose exact and spends only the
/// null space on the preferred `posture`, which is how a redundant arm's extra joint is set.
pub fn ideal_joint_path<P: PoseArm>(
    plant: &P,
    start: &DVector<f64>,
    poses: &[Matrix4<f64>],
    posture: &DVector<f64>,
) -> Result<Vec<DVector<f64>>, TickError> {
    let n = start.len();
    let q_w = DVector::from_vec(vec![1e4, 1e4, 1e4, 1.0, 1.0, 1.0]);
    let weights = Weights::new(
        nalgebra::Vector6::from_iterator(q_w.iter().copied()),
        DVector::from_element(n, 1e-6),
    )
    .map_err(|_| TickError::Overflow)?;
    let mut solver = ActiveSetWls::new(weights, ActiveSetSettings::default());
    let (mut j, mut e) = (nalgebra::OMatrix::<f64, U6, Dyn>::zeros(n), nalgebra::Vector6::zeros());
    let unbounded = Bounds::unbounded(Dyn(n));
    let mut out = Allocation::new(Dyn(n));
    let mut q = start.clone();
    let mut path = Vec::with_capacity(poses.len());
    for pose in poses {
        for _ in 0..8 {
            let at = plant.forward_and_effectiveness(&q, &mut j);
            plant.output_error(pose, &at, &mut e);
            if e.iter().zip(q_w.iter()).map(|(e, w)| w * e * e).sum::<f64>() < 1e-24 {
                break;
            }
            let pull = posture - &q;
            solver.allocate(&Problem::target(&j, &e, &pull, &unbounded), &mut out)?;
            q += &out.command;
        }
        path.push(q.clone());
    }
    Ok(path)
}

/// One case of a pose run: every tick's record and tool pose.
#[derive(Debug, Clone)]
pub struct PoseCase {
    /// Every tick (commands in radians / metres).
    pub records: Vec<TickRecord<Dyn>>,
    /// The tool pose at each tick's command.
    pub poses: Vec<Matrix4<f64>>,
}

/// The cases of a pose run.
#[derive(Debug, Clone)]
pub struct PoseRun {
    /// Name of the run.
    pub name: String,
    /// Tick period, seconds.
    pub dt: f64,
    /// The joint command before tick 0.
    pub start: DVector<f64>,
    /// No limits: the ideal joint path.
    pub ideal: PoseCase,
    /// Limits with plain clipping.
    pub uncompensated: PoseCase,
    /// Limits with the compensating allocator.
    pub compensated: PoseCase,
    /// The refined case, if asked for.
    pub refined: Option<PoseCase>,
    /// Joint names, in chain order.
    pub joints: Vec<String>,
    /// Whether each joint is prismatic (metres) rather than revolute (radians).
    pub prismatic: Vec<bool>,
}

/// What a pose run is asked to do.
pub struct PoseTask<'a> {
    /// Name of the run.
    pub name: &'a str,
    /// Joint command before tick 0 (radians / metres).
    pub start: &'a DVector<f64>,
    /// The tool pose path, one pose per tick.
    pub poses: &'a [Matrix4<f64>],
    /// The preferred posture for the null space (radians / metres).
    pub posture: &'a DVector<f64>,
    /// Weights of the compensating allocator (Q on position in m and orientation in rad).
    pub weights: Weights<U6, Dyn>,
    /// Which compensating allocator.
    pub compensation: Compensation,
    /// Refined case: the exact allocator followed by this many Gauss–Newton corrections.
    pub refine: Option<usize>,
    /// Tick period and where J is evaluated.
    pub settings: SimSettings,
}

/// Run `task` on `plant`, each case with a fresh set of limiters from `limiters`.
pub fn run_pose<P: PoseArm, L: Limiter<Dyn>>(
    plant: &P,
    task: PoseTask<'_>,
    limiters: impl Fn() -> L,
    joints: Vec<String>,
    prismatic: Vec<bool>,
) -> Result<PoseRun, TickError> {
    let ideal_path = ideal_joint_path(plant, task.start, task.poses, task.posture)?;
    let case = |records: Vec<TickRecord<Dyn>>| PoseCase {
        poses: records.iter().map(|r| plant.forward(&r.command)).collect(),
        records,
    };
    let run = |mut allocator: Box<dyn ControlAllocator<U6, Dyn> + '_>| {
        let mut limiter = limiters();
        simulate(
            plant,
            &mut limiter,
            &mut allocator,
            task.start,
            &ideal_path,
            task.settings,
        )
        .map(case)
    };
    let ideal = {
        // No limits at all: the ideal joint path itself.
        let mut none = windup_core::Unlimited;
        simulate(plant, &mut none, &mut Clip, task.start, &ideal_path, task.settings).map(case)?
    };
    let uncompensated = run(Box::new(Clip))?;
    let compensated = match task.compensation {
        Compensation::Windup(s) => run(Box::new(windup_core::WindupFeedback::new(task.weights.clone(), s)))?,
        Compensation::ActiveSet(s) => run(Box::new(ActiveSetWls::new(task.weights.clone(), s)))?,
        Compensation::Prioritized(s, levels) => run(Box::new(levels.allocator(task.weights.clone(), s)?))?,
    };
    let refined = match task.refine {
        None => None,
        Some(steps) => {
            let first = ActiveSetWls::new(task.weights.clone(), ActiveSetSettings::default());
            let settings = RefineSettings::default().with_max_refinements(steps);
            Some(run(Box::new(Refined::new(
                plant,
                first,
                task.weights.clone(),
                settings,
            )))?)
        }
    };
    Ok(PoseRun {
        name: task.name.to_string(),
        dt: task.settings.dt,
        start: task.start.clone(),
        ideal,
        uncompensated,
        compensated,
        refined,
        joints,
        prismatic,
    })
}

/// Position (m) and orientation (deg) distance between two poses.
pub fn pose_distance(a: &Matrix4<f64>, b: &Matrix4<f64>) -> (f64, f64) {
    let dp = Vector3::new(a[(0, 3)] - b[(0, 3)], a[(1, 3)] - b[(1, 3)], a[(2, 3)] - b[(2, 3)]);
    let ra = a.fixed_view::<3, 3>(0, 0);
    let rb = b.fixed_view::<3, 3>(0, 0);
    let rel = ra.transpose() * rb;
    let c = ((rel.trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
    (dp.norm(), c.acos().to_degrees())
}

/// The figures of merit of one case.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct PoseErrors {
    /// Largest tool position error against the ideal case (m).
    pub max_position: f64,
    /// Tool position error at the last tick (m).
    pub final_position: f64,
    /// Largest tool orientation error (degrees).
    pub max_orientation_deg: f64,
}

/// What `summary.json` holds for a pose run.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PoseSummary {
    /// Errors with plain clipping.
    pub uncompensated: PoseErrors,
    /// Errors with the compensating allocator.
    pub compensated: PoseErrors,
    /// Errors of the refined case, if run.
    pub refined: Option<PoseErrors>,
    /// Whether every command of every limited case keeps the stated limits (the audit of
    /// [`crate::audit`], from the recorded commands, not the boxes).
    pub admissible: bool,
    /// Saturation spans of the compensated case.
    pub saturations: Vec<SaturationSpan>,
}

impl PoseRun {
    /// The errors of `case` against the ideal case's poses.
    pub fn errors(&self, case: &PoseCase) -> PoseErrors {
        let d: Vec<(f64, f64)> = case
            .poses
            .iter()
            .zip(&self.ideal.poses)
            .map(|(a, b)| pose_distance(a, b))
            .collect();
        PoseErrors {
            max_position: d.iter().map(|x| x.0).fold(0.0, f64::max),
            final_position: d.last().map_or(0.0, |x| x.0),
            max_orientation_deg: d.iter().map(|x| x.1).fold(0.0, f64::max),
        }
    }

    /// The limited cases (uncompensated, compensated, refined).
    fn limited(&self) -> impl Iterator<Item = &PoseCase> {
        [&self.uncompensated, &self.compensated]
            .into_iter()
            .chain(self.refined.as_ref())
    }

    /// The summary, with the audit against `limits` (round-off tolerance 1e-9).
    pub fn summary(&self, limits: &StatedLimits<Dyn>) -> PoseSummary {
        let admissible = self
            .limited()
            .all(|c| audit(&self.start, c.records.iter().map(|r| &r.command), self.dt, limits, 1e-9).is_ok());
        PoseSummary {
            uncompensated: self.errors(&self.uncompensated),
            compensated: self.errors(&self.compensated),
            refined: self.refined.as_ref().map(|c| self.errors(c)),
            admissible,
            saturations: saturation_spans(&self.compensated.records),
        }
    }

    /// The per-tick table: time, then per case the tool position error (m), orientation error
    /// (deg) and every joint command (degrees, or metres for a prismatic joint).
    pub fn table(&self) -> crate::Table {
        let mut cases: Vec<(&str, &PoseCase)> = vec![
            ("ideal", &self.ideal),
            ("uncompensated", &self.uncompensated),
            ("compensated", &self.compensated),
        ];
        if let Some(r) = &self.refined {
            cases.push(("refined", r));
        }
        let mut columns = vec!["sample".to_string(), "time_s".to_string()];
        for (name, _) in &cases {
            columns.push(format!("{name}_position_error_m"));
            columns.push(format!("{name}_orientation_error_deg"));
            for j in &self.joints {
                columns.push(format!("{name}_{j}"));
            }
        }
        let unit = |i: usize, v: f64| if self.prismatic[i] { v } else { v.to_degrees() };
        let rows = (0..self.ideal.records.len())
            .map(|k| {
                let mut row = vec![(k + 1) as f64, (k + 1) as f64 * self.dt];
                for (_, c) in &cases {
                    let (p, o) = pose_distance(&c.poses[k], &self.ideal.poses[k]);
                    row.extend([p, o]);
                    row.extend(c.records[k].command.iter().enumerate().map(|(i, &v)| unit(i, v)));
                }
                row
            })
            .collect();
        let saturated = self
            .compensated
            .records
            .iter()
            .map(|r| crate::metrics::saturation_label(&r.saturations, "q"))
            .collect();
        crate::Table {
            columns,
            rows,
            saturated,
        }
    }
}
