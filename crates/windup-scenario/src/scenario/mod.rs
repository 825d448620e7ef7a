//! `windup run SCENARIO`: a TOML description of plant, limits, weights, trajectory, faults and
//! obstacles, run in the three cases like `reproduce`. See `scenarios/README.md` for the format.

use std::fmt::Write as _;
use std::fs;
use std::ops::Range;
use std::path::Path;

use nalgebra::{DMatrix, DVector, Dyn, SVector, Vector3, U6};
use serde::Serialize;
use windup_arm::{deg_to_rad, DhLink, JointKind, SerialArm, WorkspaceKeepOut};
use windup_core::{
    AccelerationLimiter, ActiveSetSettings, FrozenLimiter, KeepOutInterval, Limiter, LinearPlant, OrderPolicy,
    PositionLimiter, RateLimiter, RefineSettings, Weights, WindupSettings,
};
use windup_sim::audit::StatedLimits;
use windup_sim::linear::run_linear;
use windup_sim::paper::{ArmRun, Example, Joints, Reproduction};
use windup_sim::{interpolate, Compensation, Linearization, Profile};
use windup_urdf::UrdfChain;

#[cfg(feature = "figures")]
use crate::figures::{figures, linear_figures, Fig};
use crate::spec::{
    ArmPoint, LevelToml, LimitsSpec, LinearizationName, MethodName, ObstacleSpec, OrderName, OutputName, PaperExample,
    PlantKind, PlantSpec, RotorPreset, ScenarioFile, SetpointKind, SolverSpec, Sp, TrajectorySpec, WeightsPreset,
    WeightsSpec,
};
use crate::RunError;

mod build;
#[cfg(test)]
mod fuzz;
mod report;
mod run;
mod validate;

use build::*;
pub use report::*;
pub use run::*;
pub use validate::*;

/// A refused scenario: the file, the key and, where known, the line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScenarioError {
    /// The scenario file.
    pub file: String,
    /// 1-based line of the offending value, when known.
    pub line: Option<usize>,
    /// Dotted key path (`limits.lower`), when known.
    pub key: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl std::error::Error for ScenarioError {}

impl std::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        if let Some(k) = &self.key {
            write!(f, ": {k}")?;
        }
        write!(f, ": {}", self.message)
    }
}

/// Reports errors with the file's name and line numbers.
pub(crate) struct Ctx<'a> {
    pub(crate) file: String,
    pub(crate) text: &'a str,
}

impl Ctx<'_> {
    pub(crate) fn line_of(&self, span: Range<usize>) -> usize {
        self.text[..span.start.min(self.text.len())].matches('\n').count() + 1
    }

    /// The dotted key whose value starts at `span` (`plant.kind`, `faults[1].time`): the key on
    /// that line under the nearest table header above it. For the parser's own errors, which
    /// carry a span but no key.
    fn key_at(&self, span: Range<usize>) -> Option<String> {
        let start = span.start.min(self.text.len());
        let line_start = self.text[..start].rfind('\n').map_or(0, |i| i + 1);
        let line = &self.text[line_start..];
        let line = &line[..line.find('\n').unwrap_or(line.len())];
        let key = line
            .split_once('=')
            .map(|(k, _)| k.trim().to_string())
            .filter(|k| !k.starts_with('['));
        let mut table = None;
        let mut counts: Vec<(String, usize)> = Vec::new();
        for l in self.text[..line_start].lines() {
            let t = l.trim();
            if let Some(name) = t.strip_prefix("[[").and_then(|r| r.strip_suffix("]]")) {
                let name = name.trim().to_string();
                let k = match counts.iter_mut().find(|(n, _)| *n == name) {
                    Some((_, c)) => {
                        *c += 1;
                        *c
                    }
                    None => {
                        counts.push((name.clone(), 0));
                        0
                    }
                };
                table = Some(format!("{name}[{k}]"));
            } else if let Some(name) = t.strip_prefix('[').and_then(|r| r.strip_suffix(']')) {
                table = Some(name.trim().to_string());
            }
        }
        match (table, key) {
            (Some(t), Some(k)) => Some(format!("{t}.{k}")),
            (None, Some(k)) => Some(k),
            (t, None) => t,
        }
    }

    pub(crate) fn err<T>(
        &self,
        key: &str,
        span: Option<Range<usize>>,
        message: impl Into<String>,
    ) -> Result<T, ScenarioError> {
        Err(ScenarioError {
            file: self.file.clone(),
            line: span.map(|s| self.line_of(s)),
            key: Some(key.to_string()),
            message: message.into(),
        })
    }

    pub(crate) fn len<T>(&self, key: &str, v: &Sp<Vec<T>>, n: usize) -> Result<(), ScenarioError> {
        if v.get_ref().len() != n {
            return self.err(
                key,
                Some(v.span()),
                format!("has {} entries, expected {n} (one per actuator)", v.get_ref().len()),
            );
        }
        Ok(())
    }

    pub(crate) fn finite(&self, key: &str, v: &Sp<Vec<f64>>) -> Result<(), ScenarioError> {
        if let Some((i, x)) = v.get_ref().iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return self.err(key, Some(v.span()), format!("entry {} is {x}, must be finite", i + 1));
        }
        Ok(())
    }

    /// Refuse the first of `keys` (under `table`, with the span of its value when given) that
    /// is there: keys of another kind of scenario.
    pub(crate) fn absent(
        &self,
        table: &str,
        keys: &[(&str, Option<Range<usize>>)],
        message: &str,
    ) -> Result<(), ScenarioError> {
        match keys.iter().find(|(_, span)| span.is_some()) {
            Some((key, span)) => self.err(&format!("{table}.{key}"), span.clone(), message),
            None => Ok(()),
        }
    }
}

/// The plant of a scenario, with its default limits (actuator units: degrees for arms).
enum Plant {
    Arm {
        arm: Box<SerialArm<6>>,
        kind: PlantKind,
    },
    Linear {
        plant: LinearPlant<Dyn, Dyn>,
        kind: PlantKind,
    },
    Urdf {
        chain: Box<UrdfChain>,
    },
}

/// A limiter built once, by its own constructor, when the scenario is parsed; every run starts
/// from a fresh copy, so building one at run time cannot fail.
trait Prototype<N: nalgebra::Dim>: Send + Sync
where
    nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<N>,
{
    fn fresh(&self) -> Box<dyn Limiter<N>>;
}

impl<N: nalgebra::Dim, L: Limiter<N> + Clone + Send + Sync + 'static> Prototype<N> for L
where
    nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<N>,
{
    fn fresh(&self) -> Box<dyn Limiter<N>> {
        Box::new(self.clone())
    }
}

/// The plant of a validated scenario with what its runs need, all built at parse time: weights,
/// limiters and (arms) the keep-out planes measured in the summary (frame, plane at margin 0).
enum Built {
    Arm {
        arm: Box<SerialArm<6>>,
        kind: PlantKind,
        weights: Weights<U6, U6>,
        limiters: Vec<Box<dyn Prototype<U6>>>,
        keep_outs: Vec<(usize, WorkspaceKeepOut<6>)>,
    },
    Linear {
        plant: LinearPlant<Dyn, Dyn>,
        kind: PlantKind,
        weights: Weights<Dyn, Dyn>,
        limiters: Vec<Box<dyn Prototype<Dyn>>>,
    },
    Urdf(Box<UrdfBuilt>),
}

/// A URDF arm scenario, built at parse time: the chain, its weights and limiters, the stated
/// limits the audit checks, and the tool's pose path.
struct UrdfBuilt {
    chain: UrdfChain,
    weights: Weights<U6, Dyn>,
    limiters: Vec<Box<dyn Prototype<Dyn>>>,
    /// Joint command before tick 0 and the preferred posture (radians / metres).
    start: DVector<f64>,
    posture: DVector<f64>,
    poses: Vec<nalgebra::Matrix4<f64>>,
}

/// Limits in scenario units (degrees for arm joints).
struct Limits {
    lower: Vec<f64>,
    upper: Vec<f64>,
    rate: Option<Vec<f64>>,
    acceleration: Option<Vec<f64>>,
}

enum Obstacle {
    Interval {
        joint: usize,
        lower: f64,
        upper: f64,
    },
    HalfSpace {
        frame: usize,
        normal: Vector3<f64>,
        offset: f64,
        margin: f64,
    },
}

/// A validated scenario, ready to run.
pub struct Scenario {
    name: String,
    plant: Built,
    limits: Limits,
    dt: f64,
    /// Commands per tick in scenario units (degrees for arms).
    path: Vec<Vec<f64>>,
    /// The waypoints, ticks per segment and profile, when the path came from waypoints: arm
    /// paths are interpolated again in radians, exactly as `reproduce` does.
    waypoints: Option<(Vec<Vec<f64>>, usize, Profile)>,
    linearization: Linearization,
    order: OrderPolicy,
    /// `solver.method = "active-set"`: the exact allocator instead of the paper's scheme.
    exact: bool,
    /// `solver.method = "prioritized"`: the levels of the prioritised allocator, which then
    /// runs the compensated case (and joins a multirotor's allocator comparison).
    levels: Option<windup_sim::LevelMasks>,
    /// `solver.refine = N`: a refined case (arm plants).
    refine: Option<usize>,
    /// `solver.horizon = H | "all"`: a receding-horizon case (arm and linear plants).
    horizon: Option<HorizonLength>,
    /// `paper_figures`: number and name the figures as this paper example does.
    paper_figures: Option<Example>,
    /// The limits the file states, in the plant's own units (radians for arm joints): what
    /// every run's `admissible` is audited against.
    stated: StatedLimits<Dyn>,
}

type Fault = (usize, f64, Option<f64>);

/// The longest horizon a scenario may ask for by number (ticks); `"all"` plans the whole rest
/// of the move whatever its length.
pub const MAX_HORIZON: usize = 10_000;

/// How far a receding-horizon case plans (`[solver] horizon`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HorizonLength {
    /// This many ticks (the last ticks of the move plan over what is left).
    Ticks(usize),
    /// The whole rest of the move.
    All,
}

impl HorizonLength {
    /// Ticks planned at the start of a move of `ticks` ticks.
    pub fn ticks(self, ticks: usize) -> usize {
        match self {
            HorizonLength::Ticks(h) => h.min(ticks).max(1),
            HorizonLength::All => ticks.max(1),
        }
    }
}
