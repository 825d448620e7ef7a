//! The scenario file's schema: serde types, one tagged enum per plant kind and per obstacle
//! kind, and typed enums for every named option. Every value keeps its span (`toml::Spanned`),
//! so a refusal names the file, the line and the key.
//!
//! serde's internally tagged enums (`#[serde(tag = "kind")]`) buffer their content and lose
//! toml's spans (toml-rs issue 535), so a tagged table is read as a map of spanned entries and
//! turned into its variant here ([`PlantSpec::from_table`], [`ObstacleSpec::from_table`]): a
//! key the variant does not have is refused at its own line.

use std::collections::BTreeMap;
use std::ops::Range;

use serde::de::DeserializeOwned;
use serde::Deserialize;
use toml::Spanned;

use crate::scenario::{Ctx, ScenarioError};

/// A spanned value.
pub(crate) type Sp<T> = Spanned<T>;

/// A table whose entries keep their spans: the raw form of a tagged enum.
pub(crate) type SpannedTable = BTreeMap<Sp<String>, Sp<toml::Value>>;

/// The whole file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ScenarioFile {
    pub name: Option<Sp<String>>,
    #[allow(dead_code)]
    pub description: Option<String>,
    /// Number and name the figures as the paper's example does (`reproduce`'s fig03… files).
    pub paper_figures: Option<Sp<PaperExample>>,
    /// The unit of the file's joint angles, stated: `"degrees"`, the only one scenario files
    /// take. Stating it lets limits that would otherwise look like radians stand.
    pub angles: Option<Sp<String>>,
    pub plant: SpannedTable,
    #[serde(default)]
    pub limits: LimitsSpec,
    pub weights: Option<WeightsSpec>,
    pub trajectory: TrajectorySpec,
    #[serde(default)]
    pub faults: Vec<FaultSpec>,
    #[serde(default)]
    pub obstacles: Vec<SpannedTable>,
    #[serde(default)]
    pub solver: SolverSpec,
}

/// The paper example whose figure numbering a scenario uses.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum PaperExample {
    RateLimit,
    PositionLimit,
}

/// One Denavit–Hartenberg link (lengths in the arm's unit, angles in degrees).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct LinkSpec {
    pub a: f64,
    pub alpha_deg: f64,
    pub d: f64,
    #[serde(default)]
    pub theta_deg: f64,
    #[serde(default)]
    pub prismatic: bool,
}

/// A multirotor's rotor layout.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum RotorPreset {
    QuadX,
    QuadPlus,
    HexaX,
    HexaPlus,
    OctoX,
    OctoCoaxial,
}

/// The plant, one variant per `kind`.
#[derive(Debug)]
pub(crate) enum PlantSpec {
    /// The paper's elbow arm (inches, degrees).
    ElbowArm,
    /// The PUMA 560 (metres, degrees).
    Puma560,
    /// Any six-link Denavit–Hartenberg arm.
    Dh { links: Sp<Vec<LinkSpec>> },
    /// Any m × n linear plant: rows of J.
    Linear { effectiveness: Sp<Vec<Vec<f64>>> },
    /// The hexacopter: arm length (m), yaw torque per thrust (N·m/N).
    Hexacopter {
        arm_length: Sp<f64>,
        yaw_coefficient: Sp<f64>,
    },
    /// A multirotor from a rotor preset: arm length (m), drag torque over thrust (m).
    Multirotor {
        preset: Sp<RotorPreset>,
        arm_length: Sp<f64>,
        moment_ratio: Sp<f64>,
    },
    /// A serial chain of a URDF file (relative to the scenario) between two links.
    Urdf {
        file: Sp<String>,
        base_link: Sp<String>,
        tip_link: Sp<String>,
    },
}

/// The plant's `kind`.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum PlantKind {
    ElbowArm,
    #[serde(rename = "puma560")]
    Puma560,
    Dh,
    Linear,
    Hexacopter,
    Multirotor,
    Urdf,
}

/// The entries of one tagged table, taken one by one; what is left is refused.
struct Fields<'c, 'a> {
    cx: &'c Ctx<'a>,
    section: String,
    kind: String,
    entries: BTreeMap<String, Sp<toml::Value>>,
    /// Where the table's `kind` is, for a missing key.
    at: Option<Range<usize>>,
}

impl<'c, 'a> Fields<'c, 'a> {
    fn new(cx: &'c Ctx<'a>, section: String, table: &SpannedTable) -> Result<(Self, Sp<toml::Value>), ScenarioError> {
        let mut entries: BTreeMap<String, Sp<toml::Value>> =
            table.iter().map(|(k, v)| (k.get_ref().clone(), v.clone())).collect();
        let Some(kind) = entries.remove("kind") else {
            return cx.err(&format!("{section}.kind"), None, "is required");
        };
        let name = kind.get_ref().as_str().unwrap_or_default().to_string();
        let at = Some(kind.span());
        Ok((
            Self {
                cx,
                section,
                kind: name,
                entries,
                at,
            },
            kind,
        ))
    }

    /// The value of `key` as a `T`, refused at its own span if it is not one.
    fn convert<T: DeserializeOwned>(&self, key: &str, v: Sp<toml::Value>) -> Result<Sp<T>, ScenarioError> {
        let span = v.span();
        match v.into_inner().try_into::<T>() {
            Ok(t) => Ok(Spanned::new(span, t)),
            Err(e) => self.cx.err(
                &format!("{}.{key}", self.section),
                Some(span),
                e.message().trim().to_string(),
            ),
        }
    }

    fn required<T: DeserializeOwned>(&mut self, key: &str) -> Result<Sp<T>, ScenarioError> {
        match self.entries.remove(key) {
            Some(v) => self.convert(key, v),
            None => self.cx.err(
                &format!("{}.{key}", self.section),
                self.at.clone(),
                format!("is required for `kind = \"{}\"`", self.kind),
            ),
        }
    }

    fn optional<T: DeserializeOwned>(&mut self, key: &str) -> Result<Option<Sp<T>>, ScenarioError> {
        self.entries.remove(key).map(|v| self.convert(key, v)).transpose()
    }

    /// Refuse the first key left over: one this kind does not use.
    fn done(self) -> Result<(), ScenarioError> {
        match self.entries.into_iter().next() {
            None => Ok(()),
            Some((key, v)) => self.cx.err(
                &format!("{}.{key}", self.section),
                Some(v.span()),
                format!("is not used by `kind = \"{}\"`", self.kind),
            ),
        }
    }
}

/// Convert a tagged table's `kind` into `K`, refused at its span with the names it may take.
fn kind_of<K: DeserializeOwned>(cx: &Ctx<'_>, section: &str, kind: Sp<toml::Value>) -> Result<Sp<K>, ScenarioError> {
    let span = kind.span();
    match kind.into_inner().try_into::<K>() {
        Ok(k) => Ok(Spanned::new(span, k)),
        Err(e) => cx.err(&format!("{section}.kind"), Some(span), e.message().trim().to_string()),
    }
}

impl PlantSpec {
    /// The `[plant]` table as its variant; the `kind`'s span comes along.
    pub(crate) fn from_table(cx: &Ctx<'_>, table: &SpannedTable) -> Result<(Self, Range<usize>), ScenarioError> {
        let (mut f, kind) = Fields::new(cx, "plant".into(), table)?;
        let kind = kind_of::<PlantKind>(cx, "plant", kind)?;
        let spec = match *kind.get_ref() {
            PlantKind::ElbowArm => PlantSpec::ElbowArm,
            PlantKind::Puma560 => PlantSpec::Puma560,
            PlantKind::Dh => PlantSpec::Dh {
                links: f.required("links")?,
            },
            PlantKind::Linear => PlantSpec::Linear {
                effectiveness: f.required("effectiveness")?,
            },
            PlantKind::Hexacopter => PlantSpec::Hexacopter {
                arm_length: f.required("arm_length")?,
                yaw_coefficient: f.required("yaw_coefficient")?,
            },
            PlantKind::Multirotor => PlantSpec::Multirotor {
                preset: f.required("preset")?,
                arm_length: f.required("arm_length")?,
                moment_ratio: f.required("moment_ratio")?,
            },
            PlantKind::Urdf => PlantSpec::Urdf {
                file: f.required("file")?,
                base_link: f.required("base_link")?,
                tip_link: f.required("tip_link")?,
            },
        };
        f.done()?;
        Ok((spec, kind.span()))
    }

    /// The plant's kind.
    pub(crate) fn kind(&self) -> PlantKind {
        match self {
            PlantSpec::ElbowArm => PlantKind::ElbowArm,
            PlantSpec::Puma560 => PlantKind::Puma560,
            PlantSpec::Dh { .. } => PlantKind::Dh,
            PlantSpec::Linear { .. } => PlantKind::Linear,
            PlantSpec::Hexacopter { .. } => PlantKind::Hexacopter,
            PlantSpec::Multirotor { .. } => PlantKind::Multirotor,
            PlantSpec::Urdf { .. } => PlantKind::Urdf,
        }
    }
}

impl PlantKind {
    /// The kind's name as the file writes it (and the summaries and figures print it).
    pub(crate) fn name(self) -> &'static str {
        match self {
            PlantKind::ElbowArm => "elbow-arm",
            PlantKind::Puma560 => "puma560",
            PlantKind::Dh => "dh",
            PlantKind::Linear => "linear",
            PlantKind::Hexacopter => "hexacopter",
            PlantKind::Multirotor => "multirotor",
            PlantKind::Urdf => "urdf",
        }
    }

    /// The unit of an arm's lengths, as figures and summaries print it: the paper's arm in
    /// inches, the PUMA 560 and URDF arms in metres, a DH table in the unit its links give.
    #[cfg(feature = "figures")]
    pub(crate) fn length_unit(self) -> &'static str {
        match self {
            PlantKind::ElbowArm => "in",
            PlantKind::Puma560 | PlantKind::Urdf => "m",
            _ => "length unit",
        }
    }

    /// A vehicle whose runs compare every allocator (the hexacopter, a multirotor preset).
    pub(crate) fn is_multirotor(self) -> bool {
        matches!(self, PlantKind::Hexacopter | PlantKind::Multirotor)
    }
}

/// A point of an arm a half-space keep-out applies to.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum ArmPoint {
    Gripper,
    Wrist,
}

/// An obstacle, one variant per `kind`.
#[derive(Debug)]
pub(crate) enum ObstacleSpec {
    /// A forbidden open interval of one joint (1-based), in scenario units.
    JointInterval {
        joint: Sp<usize>,
        lower: Sp<f64>,
        upper: Sp<f64>,
    },
    /// Keep `point` on the side normal·p ≥ offset + margin (the arm's length unit).
    HalfSpace {
        point: Sp<ArmPoint>,
        normal: Sp<Vec<f64>>,
        offset: Sp<f64>,
        margin: Option<Sp<f64>>,
    },
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
enum ObstacleKind {
    JointInterval,
    HalfSpace,
}

impl ObstacleSpec {
    /// Obstacle `k` (0-based) as its variant; the `kind`'s span comes along.
    pub(crate) fn from_table(
        cx: &Ctx<'_>,
        k: usize,
        table: &SpannedTable,
    ) -> Result<(Self, Range<usize>), ScenarioError> {
        let section = format!("obstacles[{k}]");
        let (mut f, kind) = Fields::new(cx, section.clone(), table)?;
        let kind = kind_of::<ObstacleKind>(cx, &section, kind)?;
        let spec = match *kind.get_ref() {
            ObstacleKind::JointInterval => ObstacleSpec::JointInterval {
                joint: f.required("joint")?,
                lower: f.required("lower")?,
                upper: f.required("upper")?,
            },
            ObstacleKind::HalfSpace => ObstacleSpec::HalfSpace {
                point: f.required("point")?,
                normal: f.required("normal")?,
                offset: f.required("offset")?,
                margin: f.optional("margin")?,
            },
        };
        f.done()?;
        Ok((spec, kind.span()))
    }
}

/// `[limits]` (scenario units: degrees for arm joints).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct LimitsSpec {
    pub lower: Option<Sp<Vec<f64>>>,
    pub upper: Option<Sp<Vec<f64>>>,
    pub rate: Option<Sp<Vec<f64>>>,
    pub acceleration: Option<Sp<Vec<f64>>>,
}

/// The named weights.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum WeightsPreset {
    /// The paper's Q = diag(100, 100, 100, 1, 1, 1), R = 10·I (six-joint arms).
    Paper,
}

/// `[weights]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct WeightsSpec {
    pub preset: Option<Sp<WeightsPreset>>,
    pub q: Option<Sp<Vec<f64>>>,
    pub r: Option<Sp<Vec<f64>>>,
}

/// A path's velocity profile.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum ProfileName {
    Bell,
    RaisedCosine,
    Linear,
}

impl ProfileName {
    pub(crate) fn profile(self) -> windup_sim::Profile {
        match self {
            ProfileName::Bell => windup_sim::Profile::Bell,
            ProfileName::RaisedCosine => windup_sim::Profile::RaisedCosine,
            ProfileName::Linear => windup_sim::Profile::Linear,
        }
    }
}

/// What a linear plant's waypoints (or CSV rows) are.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum SetpointKind {
    /// Actuator commands, one per actuator (the default).
    #[default]
    Command,
    /// Output setpoints, one per output (a multirotor's wrench: what a flight controller asks
    /// for), mixed into ideal commands by the healthy plant's pseudo-inverse.
    Output,
}

/// `[trajectory]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct TrajectorySpec {
    pub dt: Sp<f64>,
    /// What the waypoints are: `command` (default) or `output` (linear plants).
    #[serde(default)]
    pub setpoint: Option<Sp<SetpointKind>>,
    #[serde(default)]
    pub profile: Option<Sp<ProfileName>>,
    pub waypoints: Option<Sp<Vec<Vec<f64>>>>,
    pub segment_duration: Option<Sp<f64>>,
    pub csv: Option<Sp<String>>,
    /// `urdf` plants: the start posture (degrees; metres for prismatic joints).
    pub start: Option<Sp<Vec<f64>>>,
    /// `urdf` plants: the tool's straight line, its displacement in the base frame (m).
    pub line: Option<Sp<Vec<f64>>>,
    /// `urdf` plants: how long the line takes (s).
    pub duration: Option<Sp<f64>>,
    /// `urdf` plants: the preferred posture the redundant joints are pulled toward (degrees;
    /// metres for prismatic joints); the start when absent.
    pub posture: Option<Sp<Vec<f64>>>,
}

/// `[[faults]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct FaultSpec {
    pub actuator: Sp<usize>,
    pub time: Sp<f64>,
    pub value: Option<Sp<f64>>,
}

/// The compensating allocator.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum MethodName {
    Windup,
    ActiveSet,
    Prioritized,
}

/// One priority level of `[solver] levels`: its outputs by name (`roll`, `pitch`, `yaw`,
/// `thrust`, `x`, `y`, `z`; `position`, `orientation`) or 0-based row, or a table with
/// `outputs` and `scale`.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub(crate) enum LevelToml {
    Outputs(Vec<OutputName>),
    Table {
        outputs: Vec<OutputName>,
        #[serde(default)]
        scale: bool,
    },
}

/// An output of a priority level: a name or a 0-based row.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub(crate) enum OutputName {
    Name(String),
    Row(usize),
}

/// Where J is evaluated.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum LinearizationName {
    Ideal,
    Clipped,
    Previous,
}

/// The sequential scheme's order.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum OrderName {
    Stable,
    ByOvershoot,
}

/// `[solver]`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SolverSpec {
    pub method: Option<Sp<MethodName>>,
    pub refine: Option<Sp<i64>>,
    pub linearization: Option<Sp<LinearizationName>>,
    pub order: Option<Sp<OrderName>>,
    /// Arm and linear plants: add a receding-horizon case planning this many ticks (a number,
    /// or `"all"` for the rest of the move); read as a raw value, checked in validation.
    pub horizon: Option<Sp<toml::Value>>,
    /// Priority levels, highest first (`method = "prioritized"`).
    pub levels: Option<Sp<Vec<LevelToml>>>,
}
