//! # windup-solve
//!
//! Solve by name: a [`Method`] chosen by its name, a [`Solver`] for problems of one size that is
//! built once and reused (what the Python package keeps between calls), and the JSON Lines
//! protocol of `windup solve` ([`run`]: one allocation problem per line on stdin, one answer per
//! line on stdout). The command-line program and the Python package share this crate, so a
//! method, a refusal and a report field mean the same in both.

use std::io::{BufRead, Write};

use nalgebra::{DMatrix, DMatrixView, DMatrixViewMut, DVector, Dyn};
use serde::{Deserialize, Serialize};
use windup_core::{
    ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, ControlAllocator, Level, Limit, MaskedGain,
    Prioritized, PrioritizedSettings, Problem, Side, TickStatus, Weights, WindupFeedback, WindupSettings,
};

/// Which solver a line asks for.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(try_from = "String")]
pub enum Method {
    /// The exact box-constrained optimum (the default).
    ActiveSet,
    /// The paper's sequential Windup Feedback.
    Windup,
    /// One-shot eq. (3) with every out-of-box actuator held at its nearest bound, then clipped.
    Masked,
    /// The PX4-style sequential desaturation (J with six rows in PX4's order: roll, pitch, yaw
    /// torque, x, y, z force; `lower`/`upper` the motors' range).
    Px4Desaturation,
    /// Clarabel, box-constrained optimum of PI.
    QpBox,
    /// Clarabel, optimum of PI with the given `saturated` set held at its nearest bounds.
    QpActive,
    /// The exact lexicographic optimum of prioritised levels of outputs (`levels`; one level of
    /// every output when absent).
    Prioritized,
}

impl Method {
    /// Every method, in the order the documentation lists them.
    pub const ALL: [Method; 7] = [
        Method::ActiveSet,
        Method::Windup,
        Method::Masked,
        Method::Px4Desaturation,
        Method::QpBox,
        Method::QpActive,
        Method::Prioritized,
    ];

    /// The name a line (or a Python call) gives: `active-set`, `windup`, `masked`,
    /// `px4-desaturation`, `qp-box`, `qp-active`, `prioritized`.
    pub fn name(self) -> &'static str {
        match self {
            Method::ActiveSet => "active-set",
            Method::Windup => "windup",
            Method::Masked => "masked",
            Method::Px4Desaturation => "px4-desaturation",
            Method::QpBox => "qp-box",
            Method::QpActive => "qp-active",
            Method::Prioritized => "prioritized",
        }
    }

    /// The method named `name`, or an error that lists the names.
    pub fn from_name(name: &str) -> Result<Method, SolveError> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == name)
            .ok_or_else(|| SolveError::UnknownMethod(name.to_string()))
    }

    /// Whether this build can run it (`qp-box` and `qp-active` need the `qp` feature).
    pub fn available(self) -> bool {
        cfg!(feature = "qp") || !matches!(self, Method::QpBox | Method::QpActive)
    }

    /// The methods this build runs, as a line's `"method"` names them: `a, b or c`.
    pub fn names() -> String {
        let names: Vec<&str> = Method::ALL.iter().filter(|m| m.available()).map(|m| m.name()).collect();
        let (last, rest) = names.split_last().expect("methods");
        format!("{} or {last}", rest.join(", "))
    }
}

impl TryFrom<String> for Method {
    type Error = SolveError;

    fn try_from(name: String) -> Result<Self, Self::Error> {
        Method::from_name(&name)
    }
}

impl Method {
    /// One line on what the method answers, for `windup solve --help`.
    pub fn summary(self) -> &'static str {
        match self {
            Method::ActiveSet => "the exact box-constrained optimum (default); multipliers price the held bounds",
            Method::Windup => "the paper's sequential Windup Feedback",
            Method::Masked => "one-shot eq. (3) with every out-of-box actuator held at its nearest bound, then clipped",
            Method::Px4Desaturation => {
                "the PX4-style desaturation: J's six rows in PX4's order (roll, pitch, yaw torque, x, y, z force)"
            }
            Method::QpBox => "Clarabel's box-constrained optimum (the cross-check)",
            Method::QpActive => "Clarabel's optimum with the \"saturated\" actuators held at their nearest bounds",
            Method::Prioritized => "the exact lexicographic optimum of priority \"levels\" of outputs over the box",
        }
    }
}

/// A key of a request or an answer line, for `windup solve --help`: its name, what it holds,
/// and the only methods that take or give it (`None`: every method).
#[derive(Debug, Clone, Copy)]
pub struct Key {
    /// The JSON key.
    pub name: &'static str,
    /// What it holds.
    pub what: &'static str,
    /// The methods that use it, when not every method does.
    pub methods: Option<&'static [Method]>,
}

/// Every key a request line may have ([`Request`]'s fields; a test checks they agree).
pub const REQUEST_KEYS: &[Key] = &[
    Key { name: "J", what: "the effectiveness matrix: m rows of n numbers", methods: None },
    Key { name: "Q", what: "output weights (m numbers, each >= 0)", methods: None },
    Key { name: "R", what: "actuator weights (n numbers, each > 0)", methods: None },
    Key { name: "command", what: "the paper's ideal command q (n numbers); or give target and preferred", methods: None },
    Key { name: "target", what: "the desired output v (m numbers), with preferred: minimise 1/2|J u - v|^2_Q + 1/2|u - u_p|^2_R", methods: None },
    Key { name: "preferred", what: "the preferred command u_p (n numbers), with target", methods: None },
    Key { name: "lower", what: "each actuator's lower bound (n numbers; lower = upper holds a failed actuator)", methods: None },
    Key { name: "upper", what: "each actuator's upper bound (n numbers)", methods: None },
    Key { name: "method", what: "the solver's name (default active-set)", methods: None },
    Key { name: "saturated", what: "0-based actuators held at their nearest bound", methods: Some(&[Method::QpActive]) },
    Key { name: "airmode", what: "PX4's MC_AIRMODE: \"off\" (default), \"roll-pitch\" or \"full\"", methods: Some(&[Method::Px4Desaturation]) },
    Key { name: "levels", what: "priority levels, highest first: each a list of 0-based output rows, or {\"rows\": [...], \"scale\": true} to keep its direction and scale its magnitude", methods: Some(&[Method::Prioritized]) },
];

/// Every key of an answer line ([`Response`]'s fields; a test checks they agree).
pub const ANSWER_KEYS: &[Key] = &[
    Key {
        name: "command",
        what: "the admissible command u (n)",
        methods: None,
    },
    Key {
        name: "supplemental",
        what: "q* = u - clamp(q), what compensation added to clipping (n)",
        methods: None,
    },
    Key {
        name: "saturated",
        what: "0-based actuators held at a bound, in order of holding",
        methods: None,
    },
    Key {
        name: "sides",
        what: "\"lower\" or \"upper\", one per held actuator",
        methods: None,
    },
    Key {
        name: "multipliers",
        what: "each held bound's price (null where the method computes none)",
        methods: None,
    },
    Key {
        name: "redistributed",
        what: "the demand each held actuator left to redistribute (null where not computed)",
        methods: None,
    },
    Key {
        name: "unmet",
        what: "the unmet output demand J u - v (m)",
        methods: None,
    },
    Key {
        name: "iterations",
        what: "linear solves (active-set iterations, Windup Feedback columns)",
        methods: None,
    },
    Key {
        name: "cost",
        what: "1/2|J u - v|^2_Q + 1/2|u - u_p|^2_R (null for px4-desaturation)",
        methods: None,
    },
    Key {
        name: "status",
        what: "unsaturated, compensated, exhausted (every actuator at a bound), clipped or iteration-limit",
        methods: None,
    },
    Key {
        name: "levels",
        what: "per level: rows, cost, residual, alpha (a direction-preserving level's scale, else null), limited",
        methods: Some(&[Method::Prioritized]),
    },
    Key {
        name: "first_limited",
        what: "the first level whose demand was not met (null if none)",
        methods: Some(&[Method::Prioritized]),
    },
];

/// `windup solve --help`, from [`Method::ALL`] (what this build runs), [`REQUEST_KEYS`] and
/// [`ANSWER_KEYS`]: the tables the program reads and writes by.
pub fn help() -> String {
    use std::fmt::Write as _;
    let mut h = String::from(
        "Solve allocation problems given as JSON Lines on stdin: one request object per line, one answer line per request \
         on stdout, in order. Blank lines are skipped; a line that is not a request (bad bytes, bad JSON, a refused \
         value) gets {\"error\": \"line K: ...\"} and the others still solve. Exits non-zero if any line failed.\n",
    );
    let keys = |h: &mut String, title: &str, keys: &[Key]| {
        let _ = writeln!(h, "\n{title}");
        for k in keys {
            let only = k.methods.map_or(String::new(), |ms| {
                let names: Vec<&str> = ms.iter().map(|m| m.name()).collect();
                format!(" [{} only]", names.join(", "))
            });
            let _ = writeln!(h, "  {:<14} {}{only}", k.name, k.what);
        }
    };
    keys(&mut h, "Request keys:", REQUEST_KEYS);
    let _ = writeln!(h, "\nMethods (\"method\"):");
    for m in Method::ALL {
        if m.available() {
            let _ = writeln!(h, "  {:<17} {}", m.name(), m.summary());
        } else {
            let _ = writeln!(h, "  {:<17} (build with --features qp) {}", m.name(), m.summary());
        }
    }
    keys(&mut h, "Answer keys:", ANSWER_KEYS);
    h
}

/// One input line.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Request {
    /// Effectiveness matrix, m rows of n entries.
    #[serde(rename = "J")]
    pub j: Vec<Vec<f64>>,
    /// Output weights (m), each ≥ 0.
    #[serde(rename = "Q")]
    pub q: Vec<f64>,
    /// Actuator weights (n), each > 0.
    #[serde(rename = "R")]
    pub r: Vec<f64>,
    /// Ideal command q (n): the paper's form. Give either this or `target` and `preferred`.
    #[serde(default)]
    pub command: Option<Vec<f64>>,
    /// Desired output v (m): the control-allocation form, with `preferred`.
    #[serde(default)]
    pub target: Option<Vec<f64>>,
    /// Preferred command u_p (n): the control-allocation form, with `target`.
    #[serde(default)]
    pub preferred: Option<Vec<f64>>,
    /// Lower bounds (n).
    pub lower: Vec<f64>,
    /// Upper bounds (n).
    pub upper: Vec<f64>,
    /// Solver; `active-set` when absent.
    #[serde(default = "default_method")]
    pub method: Method,
    /// 0-based indices held at their nearest bound (`qp-active` only).
    #[serde(default)]
    pub saturated: Option<Vec<usize>>,
    /// PX4's `MC_AIRMODE` (`px4-desaturation` only): `off` (default), `roll-pitch` or `full`.
    #[serde(default)]
    pub airmode: Option<AirmodeArg>,
    /// The priority levels (`prioritized` only), highest first: each a list of 0-based output
    /// rows, or `{"rows": [...], "scale": true}` for a direction-preserving level.
    #[serde(default)]
    pub levels: Option<Vec<LevelArg>>,
}

/// One priority level as a line gives it.
#[derive(Debug, Clone, Deserialize, PartialEq, Eq)]
#[serde(untagged)]
pub enum LevelArg {
    /// Its output rows (0-based).
    Rows(Vec<usize>),
    /// Its output rows and whether it keeps its direction (scales its magnitude α ∈ [0, 1]).
    Spec {
        /// Output rows (0-based).
        rows: Vec<usize>,
        /// Direction-preserving (default false).
        #[serde(default)]
        scale: bool,
    },
}

impl LevelArg {
    /// The library's level.
    pub fn level(&self) -> Level {
        match self {
            LevelArg::Rows(rows) => Level::new(rows.clone()),
            LevelArg::Spec { rows, scale } => Level::new(rows.clone()).with_scale(*scale),
        }
    }
}

/// What one priority level achieved (`prioritized` only).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LevelOut {
    /// Its output rows (0-based).
    pub rows: Vec<usize>,
    /// ½‖J_k·u − v_k‖²_{Q_k}.
    pub cost: f64,
    /// ‖J_k·u − v_k‖_{Q_k}.
    pub residual: f64,
    /// The scale α of its demanded direction (direction-preserving levels; null otherwise).
    pub alpha: Option<f64>,
    /// Whether its demand was not met (residual above 1e-9 of its scale, or α < 1).
    pub limited: bool,
}

impl LevelOut {
    /// Each level of `p` with what it achieved in the last tick, highest first.
    pub fn all(p: &Prioritized<Dyn, Dyn>) -> Vec<LevelOut> {
        p.levels()
            .iter()
            .zip(p.reports())
            .map(|(l, r)| LevelOut {
                rows: l.rows().to_vec(),
                cost: r.cost,
                residual: r.residual,
                alpha: r.alpha,
                limited: r.limited,
            })
            .collect()
    }
}

/// PX4's airmode, as a line gives it.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum AirmodeArg {
    /// Never raise thrust to desaturate.
    Off,
    /// Raise thrust for roll and pitch.
    RollPitch,
    /// Raise thrust for roll, pitch and yaw.
    Full,
}

fn default_method() -> Method {
    Method::ActiveSet
}

/// One output line on success.
#[derive(Debug, Serialize)]
pub struct Response {
    /// Admissible command u (n).
    pub command: Vec<f64>,
    /// q* = u − clamp(q) (n).
    pub supplemental: Vec<f64>,
    /// 0-based indices held at a bound, in order of redistribution.
    pub saturated: Vec<usize>,
    /// `lower` or `upper`, one per entry of `saturated`.
    pub sides: Vec<&'static str>,
    /// Price of each held bound (`active-set`; null where the method does not compute it), one
    /// per entry of `saturated`.
    pub multipliers: Vec<Option<f64>>,
    /// The demand each held actuator's working command left to redistribute (the sequential
    /// scheme's Δq, the PX4-style excess; null where the method solves for the held set at
    /// once), one per entry of `saturated`.
    pub redistributed: Vec<Option<f64>>,
    /// Unmet output demand J·u − v (m; J(u − q) in the paper's form).
    pub unmet: Vec<f64>,
    /// Linear solves: active-set iterations, or Windup Feedback columns.
    pub iterations: usize,
    /// ½‖J·u − v‖²_Q + ½‖u − u_p‖²_R (v = J·q, u_p = clamp(q) in the paper's form); null for
    /// `px4-desaturation`, which has no weighted criterion.
    pub cost: Option<f64>,
    /// The tick's status ([`TickStatus::name`]): `unsaturated`, `compensated`, `exhausted`
    /// (every actuator at a bound), `clipped` or `iteration-limit`. A refused line gets
    /// `{"error": ...}` instead.
    pub status: &'static str,
    /// Per priority level, highest first (`prioritized` only; absent otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub levels: Option<Vec<LevelOut>>,
    /// The first level (0-based) whose demand was not met (`prioritized` only; absent
    /// otherwise, null when every level was met).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_limited: Option<Option<usize>>,
}

/// Why a line got no answer. The messages are what the error line says after `line K: `.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SolveError {
    /// The line is not UTF-8 text.
    #[error("not UTF-8 text: byte 0x{byte:02x} at column {column} (JSON is UTF-8)")]
    NotUtf8 {
        /// The first invalid byte.
        byte: u8,
        /// Its 1-based column (in bytes).
        column: usize,
    },
    /// The line is not a request: what was expected, where, in the user's terms.
    #[error("{0}")]
    Json(String),
    /// A method name that is not one of [`Method::ALL`].
    #[error("method \"{0}\": expected {names}", names = Method::names())]
    UnknownMethod(String),
    /// A setting the method does not have, or an invalid value of one.
    #[error("{0}")]
    Setting(String),
    /// J has no rows or no columns.
    #[error("J must have at least one {0}")]
    EmptyJ(&'static str),
    /// A row of J differs in length from the first.
    #[error("J row {row} has {found} entries, row 0 has {expected}")]
    RaggedJ {
        /// 0-based row.
        row: usize,
        /// Its length.
        found: usize,
        /// Row 0's.
        expected: usize,
    },
    /// A vector has the wrong length.
    #[error("{what} has {found} entries, expected {expected}")]
    Length {
        /// Its key.
        what: &'static str,
        /// Its length.
        found: usize,
        /// The length needed.
        expected: usize,
    },
    /// Neither or both problem forms, or half of the target form.
    #[error("{0}")]
    Form(&'static str),
    /// A key that only one method uses, given to another.
    #[error("\"{key}\" is only used with \"method\": \"{method}\"")]
    KeyNotForMethod {
        /// The key.
        key: &'static str,
        /// The method that uses it.
        method: &'static str,
    },
    /// `px4-desaturation` needs PX4's six rows.
    #[error("\"px4-desaturation\" needs J with six rows (roll, pitch, yaw, x, y, z), got {0}")]
    Px4Rows(usize),
    /// `qp-active` needs its held set, in range.
    #[cfg(feature = "qp")]
    #[error("{0}")]
    Saturated(String),
    /// The `qp` methods are not in this build.
    #[cfg(not(feature = "qp"))]
    #[error("this windup was built without the `qp` feature; rebuild with `--features qp` for qp-box and qp-active")]
    NoQpFeature,
    /// Weights or limits refused at setup.
    #[error(transparent)]
    Setup(#[from] windup_core::SetupError),
    /// The tick refused or failed.
    #[error(transparent)]
    Tick(#[from] windup_core::TickError),
    /// A QP reference failed.
    #[cfg(feature = "qp")]
    #[error("{0}")]
    Qp(String),
}

/// Solve one request.
pub fn solve_request(req: &Request) -> Result<Response, SolveError> {
    let m = req.j.len();
    if m == 0 {
        return Err(SolveError::EmptyJ("row"));
    }
    let n = req.j[0].len();
    if n == 0 {
        return Err(SolveError::EmptyJ("column"));
    }
    if let Some((row, r)) = req.j.iter().enumerate().find(|(_, r)| r.len() != n) {
        return Err(SolveError::RaggedJ {
            row,
            found: r.len(),
            expected: n,
        });
    }
    let input = Input::from_parts(req.command.as_deref(), req.target.as_deref(), req.preferred.as_deref())?;
    let mut sizes: Vec<(&str, &[f64], usize)> = vec![
        ("Q", &req.q, m),
        ("R", &req.r, n),
        ("lower", &req.lower, n),
        ("upper", &req.upper, n),
    ];
    match input {
        Input::Command(q) => sizes.push(("command", q, n)),
        Input::Target { target, preferred } => sizes.extend([("target", target, m), ("preferred", preferred, n)]),
    }
    for (name, v, want) in sizes {
        if v.len() != want {
            return Err(SolveError::Length {
                what: name,
                found: v.len(),
                expected: want,
            });
        }
    }
    if req.saturated.is_some() && req.method != Method::QpActive {
        return Err(SolveError::KeyNotForMethod {
            key: "saturated",
            method: "qp-active",
        });
    }
    if req.airmode.is_some() && req.method != Method::Px4Desaturation {
        return Err(SolveError::KeyNotForMethod {
            key: "airmode",
            method: "px4-desaturation",
        });
    }
    if req.levels.is_some() && req.method != Method::Prioritized {
        return Err(SolveError::KeyNotForMethod {
            key: "levels",
            method: "prioritized",
        });
    }
    let mut solver = Solver::new(req.method, &req.q, &req.r)?;
    if let Some(levels) = &req.levels {
        solver = solver.with_levels(levels.iter().map(LevelArg::level).collect())?;
    }
    if let Some(a) = req.airmode {
        solver = solver.with_airmode(a)?;
    }
    #[cfg(feature = "qp")]
    if let Some(held) = &req.saturated {
        solver = solver.with_held(held.clone())?;
    }
    for (r, row) in req.j.iter().enumerate() {
        for (c, &v) in row.iter().enumerate() {
            solver.jacobian_mut()[(r, c)] = v;
        }
    }
    let status = solver.solve(input, &req.lower, &req.upper)?;
    let mut response = finish(status, solver.allocation())?;
    if let Some(p) = solver.prioritized() {
        response.levels = Some(LevelOut::all(p));
        response.first_limited = Some(p.first_limited());
    }
    Ok(response)
}

/// The problem form of one solve: the paper's ideal command q (n), or the control-allocation
/// form's desired output v (m) and preferred command u_p (n).
#[derive(Debug, Clone, Copy)]
pub enum Input<'a> {
    /// The ideal command q (actuator units).
    Command(&'a [f64]),
    /// The desired output v (output units) and the preferred command u_p (actuator units).
    Target {
        /// v, one entry per output.
        target: &'a [f64],
        /// u_p, one entry per actuator.
        preferred: &'a [f64],
    },
}

impl<'a> Input<'a> {
    /// The form given by which of `command`, `target` and `preferred` are present: `command`
    /// alone, or `target` with `preferred`.
    pub fn from_parts(
        command: Option<&'a [f64]>,
        target: Option<&'a [f64]>,
        preferred: Option<&'a [f64]>,
    ) -> Result<Self, SolveError> {
        match (command, target, preferred) {
            (Some(q), None, None) => Ok(Input::Command(q)),
            (None, Some(target), Some(preferred)) => Ok(Input::Target { target, preferred }),
            (None, Some(_), None) | (None, None, Some(_)) => {
                Err(SolveError::Form("\"target\" and \"preferred\" go together"))
            }
            (None, None, None) => Err(SolveError::Form("give \"command\", or \"target\" and \"preferred\"")),
            (Some(_), _, _) => Err(SolveError::Form(
                "give \"command\" or \"target\" and \"preferred\", not both",
            )),
        }
    }
}

enum Engine {
    ActiveSet(ActiveSetWls<Dyn, Dyn>),
    Windup(WindupFeedback<Dyn, Dyn>),
    Masked(MaskedGain<Dyn, Dyn>),
    /// Built per problem: its mixer comes from that problem's J and box.
    Px4(windup_multirotor::Airmode),
    #[cfg(feature = "qp")]
    QpBox(Box<windup_qp::BoxQp<Dyn, Dyn>>),
    #[cfg(feature = "qp")]
    QpActive(windup_qp::ActiveSetQp<Dyn, Dyn>, Option<Vec<usize>>),
    Prioritized(Box<Prioritized<Dyn, Dyn>>),
}

impl Engine {
    fn new(method: Method, weights: &Weights<Dyn, Dyn>, settings: &Settings) -> Result<Self, SolveError> {
        Ok(match method {
            Method::ActiveSet => Engine::ActiveSet(ActiveSetWls::new(weights.clone(), settings.active_set)),
            Method::Windup => Engine::Windup(WindupFeedback::new(weights.clone(), settings.windup)),
            Method::Masked => Engine::Masked(MaskedGain::new(weights.clone())),
            Method::Px4Desaturation => Engine::Px4(windup_multirotor::Airmode::Disabled),
            #[cfg(feature = "qp")]
            Method::QpBox => Engine::QpBox(Box::new(windup_qp::BoxQp::new(
                weights.clone(),
                windup_qp::QpSettings::default(),
            ))),
            #[cfg(feature = "qp")]
            Method::QpActive => Engine::QpActive(
                windup_qp::ActiveSetQp::new(weights.clone(), windup_qp::QpSettings::default()),
                None,
            ),
            #[cfg(not(feature = "qp"))]
            Method::QpBox | Method::QpActive => return Err(SolveError::NoQpFeature),
            Method::Prioritized => {
                let all = || vec![Level::new((0..weights.outputs()).collect::<Vec<_>>())];
                let levels = settings.levels.clone().unwrap_or_else(all);
                Engine::Prioritized(Box::new(Prioritized::new(
                    weights.clone(),
                    &levels,
                    settings.prioritized,
                )?))
            }
        })
    }
}

/// The settings of the methods that have some.
#[derive(Debug, Clone, Default)]
struct Settings {
    active_set: ActiveSetSettings,
    windup: WindupSettings,
    prioritized: PrioritizedSettings,
    levels: Option<Vec<Level>>,
}

/// One method for problems of one size (m outputs, n actuators), reused from problem to problem:
/// what `windup solve` runs for each line and what the Python package keeps between calls.
/// Its workspaces are built once; a solve allocates nothing, except `px4-desaturation`, whose
/// mixer is built from each problem's J, and the `qp` methods.
///
/// Stateful methods (the active set's warm start, the sequential scheme's stable order) carry
/// their state from one solve to the next until [`Solver::reset`].
pub struct Solver {
    method: Method,
    settings: Settings,
    weights: Weights<Dyn, Dyn>,
    engine: Engine,
    j: DMatrix<f64>,
    command: DVector<f64>,
    target: DVector<f64>,
    preferred: DVector<f64>,
    bounds: Bounds<Dyn>,
    out: Allocation<Dyn>,
}

impl Solver {
    /// `method` with Q = diag(`q`) (m entries, each ≥ 0) and R = diag(`r`) (n entries, each > 0).
    pub fn new(method: Method, q: &[f64], r: &[f64]) -> Result<Self, SolveError> {
        let (m, n) = (q.len(), r.len());
        if m == 0 {
            return Err(SolveError::EmptyJ("row"));
        }
        if n == 0 {
            return Err(SolveError::EmptyJ("column"));
        }
        if method == Method::Px4Desaturation && m != 6 {
            return Err(SolveError::Px4Rows(m));
        }
        let weights = Weights::new(DVector::from_column_slice(q), DVector::from_column_slice(r))?;
        let mut bounds = Bounds::unbounded(Dyn(n));
        bounds.lower_limit.fill(Limit::Position);
        bounds.upper_limit.fill(Limit::Position);
        let settings = Settings::default();
        Ok(Self {
            method,
            engine: Engine::new(method, &weights, &settings)?,
            settings,
            weights,
            j: DMatrix::zeros(m, n),
            command: DVector::zeros(n),
            target: DVector::zeros(m),
            preferred: DVector::zeros(n),
            bounds,
            out: Allocation::new(Dyn(n)),
        })
    }

    /// Change the settings of `method` and rebuild; refused when the solver runs another method.
    fn with_settings_of(mut self, method: Method, change: impl FnOnce(&mut Settings)) -> Result<Self, SolveError> {
        if self.method != method {
            return Err(SolveError::Setting(format!(
                "{} settings given to method \"{}\"",
                method.name(),
                self.method.name()
            )));
        }
        change(&mut self.settings);
        self.rebuild()?;
        Ok(self)
    }

    /// The exact allocator's settings (`active-set` only).
    pub fn with_active_set_settings(self, settings: ActiveSetSettings) -> Result<Self, SolveError> {
        self.with_settings_of(Method::ActiveSet, |s| s.active_set = settings)
    }

    /// The sequential scheme's settings (`windup` only).
    pub fn with_windup_settings(self, settings: WindupSettings) -> Result<Self, SolveError> {
        self.with_settings_of(Method::Windup, |s| s.windup = settings)
    }

    /// The priority levels, highest first (`prioritized` only; one level of every output
    /// until given).
    pub fn with_levels(self, levels: Vec<Level>) -> Result<Self, SolveError> {
        self.with_settings_of(Method::Prioritized, |s| s.levels = Some(levels))
    }

    /// The prioritised allocator's settings (`prioritized` only).
    pub fn with_prioritized_settings(self, settings: PrioritizedSettings) -> Result<Self, SolveError> {
        self.with_settings_of(Method::Prioritized, |s| s.prioritized = settings)
    }

    /// The prioritised allocator, with its per-level report of the last solve (`prioritized`
    /// only).
    pub fn prioritized(&self) -> Option<&Prioritized<Dyn, Dyn>> {
        match &self.engine {
            Engine::Prioritized(p) => Some(p),
            _ => None,
        }
    }

    /// PX4's airmode (`px4-desaturation` only).
    pub fn with_airmode(mut self, airmode: AirmodeArg) -> Result<Self, SolveError> {
        use windup_multirotor::Airmode;
        let Engine::Px4(mode) = &mut self.engine else {
            return Err(SolveError::KeyNotForMethod {
                key: "airmode",
                method: "px4-desaturation",
            });
        };
        *mode = match airmode {
            AirmodeArg::Off => Airmode::Disabled,
            AirmodeArg::RollPitch => Airmode::RollPitch,
            AirmodeArg::Full => Airmode::RollPitchYaw,
        };
        Ok(self)
    }

    /// The actuators (0-based) held at their nearest bound (`qp-active` only).
    #[cfg(feature = "qp")]
    pub fn with_held(mut self, held: Vec<usize>) -> Result<Self, SolveError> {
        let n = self.inputs().1;
        let Engine::QpActive(_, set) = &mut self.engine else {
            return Err(SolveError::KeyNotForMethod {
                key: "saturated",
                method: "qp-active",
            });
        };
        if let Some(&i) = held.iter().find(|&&i| i >= n) {
            return Err(SolveError::Saturated(format!(
                "saturated index {i} is out of range 0..{n}"
            )));
        }
        *set = Some(held);
        Ok(self)
    }

    /// Replace Q and R (same sizes); the method's state is reset.
    pub fn set_weights(&mut self, q: &[f64], r: &[f64]) -> Result<(), SolveError> {
        let (m, n) = self.inputs();
        for (what, v, want) in [("Q", q, m), ("R", r, n)] {
            if v.len() != want {
                return Err(SolveError::Length {
                    what,
                    found: v.len(),
                    expected: want,
                });
            }
        }
        let weights = Weights::new(DVector::from_column_slice(q), DVector::from_column_slice(r))?;
        self.weights = weights;
        self.rebuild()
    }

    /// Build the engine again for the method, weights and settings, keeping `qp-active`'s held
    /// set; the method's state between solves starts afresh.
    fn rebuild(&mut self) -> Result<(), SolveError> {
        let engine = Engine::new(self.method, &self.weights, &self.settings)?;
        let old = std::mem::replace(&mut self.engine, engine);
        #[cfg(feature = "qp")]
        if let (Engine::QpActive(_, held), Engine::QpActive(_, set)) = (old, &mut self.engine) {
            *set = held;
        }
        #[cfg(not(feature = "qp"))]
        drop(old);
        Ok(())
    }

    /// (m, n): outputs and actuators.
    pub fn inputs(&self) -> (usize, usize) {
        self.j.shape()
    }

    /// The method.
    pub fn method(&self) -> Method {
        self.method
    }

    /// J (m × n) of the next solve, to fill in place (output units per actuator unit). A view
    /// of fixed shape, not the matrix: its entries can be written, but not its shape, which the
    /// weights fixed (a reshaped J would fail a later solve).
    pub fn jacobian_mut(&mut self) -> DMatrixViewMut<'_, f64> {
        self.j.as_view_mut()
    }

    /// J (m × n) of the next solve.
    pub fn jacobian(&self) -> DMatrixView<'_, f64> {
        self.j.as_view()
    }

    /// Forget what the method carries between solves (warm start, stable order).
    pub fn reset(&mut self) {
        match &mut self.engine {
            Engine::ActiveSet(a) => ControlAllocator::<Dyn, Dyn>::reset(a),
            Engine::Windup(a) => ControlAllocator::<Dyn, Dyn>::reset(a),
            Engine::Masked(a) => ControlAllocator::<Dyn, Dyn>::reset(a),
            Engine::Prioritized(a) => ControlAllocator::<Dyn, Dyn>::reset(a),
            _ => {}
        }
    }

    /// Solve with the J in [`Solver::jacobian_mut`], `input` and the box [`lower`, `upper`]
    /// (n entries each, actuator units). The answer is in [`Solver::allocation`].
    pub fn solve(&mut self, input: Input<'_>, lower: &[f64], upper: &[f64]) -> Result<TickStatus, SolveError> {
        let (m, n) = self.inputs();
        let mut sizes = [
            ("lower", lower.len(), n),
            ("upper", upper.len(), n),
            ("", 0, 0),
            ("", 0, 0),
        ];
        match input {
            Input::Command(q) => sizes[2] = ("command", q.len(), n),
            Input::Target { target, preferred } => {
                sizes[2] = ("target", target.len(), m);
                sizes[3] = ("preferred", preferred.len(), n);
            }
        }
        if let Some(&(what, found, expected)) = sizes.iter().find(|(_, f, e)| f != e) {
            return Err(SolveError::Length { what, found, expected });
        }
        self.bounds.lower.copy_from_slice(lower);
        self.bounds.upper.copy_from_slice(upper);
        let out = &mut self.out;
        let problem = match input {
            Input::Command(q) => {
                self.command.copy_from_slice(q);
                Problem::ideal(&self.j, &self.command, &self.bounds)
            }
            Input::Target { target, preferred } => {
                self.target.copy_from_slice(target);
                self.preferred.copy_from_slice(preferred);
                Problem::target(&self.j, &self.target, &self.preferred, &self.bounds)
            }
        };
        let status = match &mut self.engine {
            Engine::ActiveSet(a) => a.allocate(&problem, out),
            Engine::Windup(a) => a.allocate(&problem, out),
            Engine::Masked(a) => a.allocate(&problem, out),
            Engine::Prioritized(a) => a.allocate(&problem, out),
            Engine::Px4(mode) => px4(&self.j, lower, upper, *mode)?.allocate(&problem, out),
            #[cfg(feature = "qp")]
            Engine::QpBox(a) => a.allocate(&problem, out),
            #[cfg(feature = "qp")]
            Engine::QpActive(a, set) => {
                let Some(q) = problem.command() else {
                    return Err(SolveError::Form(
                        "\"qp-active\" takes \"command\" (the paper's form): its held set sits at the bounds nearest the ideal command",
                    ));
                };
                let Some(set) = set else {
                    return Err(SolveError::Saturated(
                        "\"method\": \"qp-active\" needs \"saturated\": [0-based indices]".into(),
                    ));
                };
                let held: Vec<(usize, Side)> = set
                    .iter()
                    .map(|&i| (i, windup_qp::nearest_side(problem.bounds, i, q[i])))
                    .collect();
                a.set_held(&held).map_err(|e| SolveError::Saturated(e.to_string()))?;
                a.allocate(&problem, out)
            }
        }?;
        Ok(status)
    }

    /// The last solve's answer: command, q*, saturations, unmet demand, cost, iterations.
    pub fn allocation(&self) -> &Allocation<Dyn> {
        &self.out
    }

    /// The weights Q and R.
    pub fn weights(&self) -> &Weights<Dyn, Dyn> {
        &self.weights
    }
}

/// The PX4-style baseline for one problem: J as the healthy effectiveness, the box as the
/// motor range.
fn px4(
    j: &DMatrix<f64>,
    lower: &[f64],
    upper: &[f64],
    airmode: windup_multirotor::Airmode,
) -> Result<windup_multirotor::Px4Desaturation, SolveError> {
    use windup_multirotor::{Px4Desaturation, Px4Settings};
    Px4Desaturation::new(
        j,
        lower.to_vec(),
        upper.to_vec(),
        Px4Settings::default().with_airmode(airmode),
    )
    .map_err(SolveError::from)
}

fn finish(status: TickStatus, out: &Allocation<Dyn>) -> Result<Response, SolveError> {
    Ok(Response {
        command: out.command.iter().copied().collect(),
        supplemental: out.supplemental.iter().copied().collect(),
        saturated: out.info.saturations.iter().map(|s| s.actuator).collect(),
        sides: out
            .info
            .saturations
            .iter()
            .map(|s| if s.side == Side::Upper { "upper" } else { "lower" })
            .collect(),
        multipliers: out.info.saturations.iter().map(|s| s.multiplier).collect(),
        redistributed: out.info.saturations.iter().map(|s| s.redistributed).collect(),
        unmet: out.info.unmet.clone(),
        iterations: out.info.iterations,
        cost: out.info.cost,
        status: status.name(),
        levels: None,
        first_limited: None,
    })
}

/// Read JSON Lines from `input`, write one line per non-blank input line to `output`.
/// Returns the number of failed lines.
pub fn run(mut input: impl BufRead, mut output: impl Write) -> std::io::Result<usize> {
    let mut failures = 0;
    let mut line = Vec::new();
    for k in 1.. {
        line.clear();
        if input.read_until(b'\n', &mut line)? == 0 {
            break;
        }
        // Bytes, not a UTF-8 stream: a bad line is that line's error, not the end of the input.
        let bytes = line.strip_suffix(b"\n").unwrap_or(&line);
        let bytes = bytes.strip_suffix(b"\r").unwrap_or(bytes);
        if bytes.iter().all(u8::is_ascii_whitespace) {
            continue;
        }
        let result = parse_request(bytes).and_then(|r| solve_request(&r));
        let text = match result {
            Ok(resp) => serde_json::to_string(&resp).map_err(std::io::Error::other)?,
            Err(msg) => {
                failures += 1;
                serde_json::json!({ "error": format!("line {k}: {msg}") }).to_string()
            }
        };
        writeln!(output, "{text}")?;
    }
    output.flush()?;
    Ok(failures)
}

/// One line's request, or what is wrong with it in the user's terms.
pub fn parse_request(bytes: &[u8]) -> Result<Request, SolveError> {
    let text = std::str::from_utf8(bytes).map_err(|e| SolveError::NotUtf8 {
        byte: bytes[e.valid_up_to()],
        column: e.valid_up_to() + 1,
    })?;
    // A line that is not an object is said so before serde reads a request from an array.
    let first = text.trim_start().chars().next().unwrap_or(' ');
    let found = match first {
        '{' => None,
        '[' => Some("an array"),
        '"' => Some("a string"),
        '0'..='9' | '-' => Some("a number"),
        't' | 'f' => Some("true or false"),
        'n' => Some("null"),
        _ => Some("text that is not JSON"),
    };
    if let Some(found) = found {
        return Err(SolveError::Json(format!(
            "expected a request object {REQUEST_SHAPE}, found {found}; {WHOLE_LINE}"
        )));
    }
    serde_json::from_str::<Request>(text).map_err(|e| SolveError::Json(explain(&e, text)))
}

const REQUEST_SHAPE: &str = "{\"J\": [[...]], \"Q\": [...], ...}";
const WHOLE_LINE: &str =
    "each line must be one whole request object (pretty-printed JSON spans several lines: print it compactly)";

/// serde_json's error, said without its internals: what was expected in JSON's words (an
/// object, an array, a number), the column (the line is the caller's), and what to do where
/// the mistake is a common one (NaN, quoted numbers, JSON spread over several lines).
fn explain(e: &serde_json::Error, text: &str) -> String {
    use serde_json::error::Category;
    let message = e.to_string();
    // serde_json appends " at line L column C"; the line is always 1 here.
    let core = message.rsplit_once(" at line ").map_or(message.as_str(), |(m, _)| m);
    let at = text.get(e.column().saturating_sub(1)..).unwrap_or("");
    let said = match e.classify() {
        Category::Eof => format!("the line ends inside a JSON value; {WHOLE_LINE}"),
        Category::Syntax
            if ["NaN", "Infinity", "-Infinity", "nan", "inf", "-inf"]
                .iter()
                .any(|t| at.starts_with(t)) =>
        {
            "JSON has no NaN or Infinity: give finite numbers (null is refused and a string is not a number; \
             for an unbounded side use a large bound such as 1e300)"
                .to_string()
        }
        Category::Syntax if core == "trailing characters" => {
            format!("unexpected text after the request object; {WHOLE_LINE}")
        }
        Category::Syntax => format!("{} (not valid JSON)", words(core)),
        _ => words(core),
    };
    let column = e.column();
    if column > 0 {
        format!("{said} (column {column})")
    } else {
        said
    }
}

/// A serde message in JSON's words: types by their JSON names, keys in quotes.
fn words(core: &str) -> String {
    if let Some(rest) = core.strip_prefix("invalid type: ") {
        if let Some((found, expected)) = rest.split_once(", expected ") {
            let expected = match expected {
                "f64" => "a number",
                "usize" | "u64" | "u32" => "a non-negative integer",
                "a sequence" => "an array",
                "struct Request" => "a request object",
                "a boolean" | "bool" => "true or false",
                other => other,
            };
            let found = found.replace("sequence", "an array").replace("map", "an object");
            let hint = if found.starts_with("string") && expected == "a number" {
                ": a string is not a number, write it without quotes"
            } else if found == "null" && expected == "a number" {
                ": JSON has no NaN, and null is not a number"
            } else {
                ""
            };
            return format!("expected {expected}, found {found}{hint}");
        }
    }
    if let Some(field) = core.strip_prefix("missing field ") {
        return format!("missing key {}", field.replace('`', "\""));
    }
    core.replace('`', "\"")
}

#[cfg(test)]
mod fuzz {
    //! In-process fuzzing of the lines users hand `windup solve`: valid lines mutated the ways
    //! real input goes wrong. Every line must get one answer line: an error naming the line, or
    //! an admissible command.
    use proptest::prelude::*;
    use serde_json::{json, Value};

    #[test]
    fn the_jacobian_is_written_through_a_view_of_the_weights_shape() {
        use super::{Input, Method, Solver};
        use nalgebra::DMatrix;
        let mut solver = Solver::new(Method::ActiveSet, &[1.0, 1.0], &[0.1; 3]).unwrap();
        let mut j = solver.jacobian_mut();
        assert_eq!(j.shape(), (2, 3));
        j.copy_from(&DMatrix::from_row_slice(2, 3, &[1.0, 1.0, 0.0, 0.0, 0.0, 1.0]));
        assert_eq!(solver.jacobian()[(0, 1)], 1.0);
        // The README's worked example: the writes reach the solve.
        solver
            .solve(Input::Command(&[3.0, 0.0, 0.0]), &[-10.0; 3], &[1.0, 10.0, 10.0])
            .unwrap();
        let u = &solver.allocation().command;
        assert_eq!(u[0], 1.0);
        assert!((u[1] - 2.0 / 1.1).abs() < 1e-12, "{u}");
    }

    fn valid_lines() -> Vec<Value> {
        let quad = json!([
            [-1, 1, 1, -1],
            [1, -1, 1, -1],
            [0.05, 0.05, -0.05, -0.05],
            [0, 0, 0, 0],
            [0, 0, 0, 0],
            [-1, -1, -1, -1]
        ]);
        vec![
            json!({"J": [[1, 1, 0], [0, 0, 1]], "Q": [1, 1], "R": [0.1, 0.1, 0.1], "command": [3, 0, 0], "lower": [-10, -10, -10], "upper": [1, 10, 10]}),
            json!({"J": [[1, 1, 0], [0, 0, 1]], "Q": [1, 1], "R": [0.1, 0.1, 0.1], "command": [3, 0, 0], "lower": [-10, -10, -10], "upper": [1, 10, 10], "method": "windup"}),
            json!({"J": [[1, 1, 0], [0, 0, 1]], "Q": [1, 1], "R": [0.1, 0.1, 0.1], "command": [3, 0, 0], "lower": [-10, -10, -10], "upper": [1, 10, 10], "method": "masked"}),
            json!({"J": [[1, 2], [3, 4]], "Q": [1, 0], "R": [1, 1], "target": [1, 2], "preferred": [0, 0], "lower": [-1, -1], "upper": [1, 1]}),
            json!({"J": quad, "Q": [1, 1, 1, 1, 1, 1], "R": [0.01, 0.01, 0.01, 0.01], "target": [0, 0, 0.25, 0, 0, -0.75], "preferred": [0, 0, 0, 0], "lower": [0, 0, 0, 0], "upper": [1, 1, 1, 1], "method": "px4-desaturation", "airmode": "full"}),
            json!({"J": quad, "Q": [1, 1, 1, 1, 1, 1], "R": [0.01, 0.01, 0.01, 0.01], "target": [0.3, 0, 0.25, 0, 0, -3.5], "preferred": [0.5, 0.5, 0.5, 0.5], "lower": [0, 0, 0, 0], "upper": [1, 1, 1, 1], "method": "prioritized", "levels": [[0, 1], [3, 4, 5], {"rows": [2], "scale": true}]}),
        ]
    }

    /// A value that breaks things: huge, tiny, negative, of the wrong type.
    fn wild() -> impl Strategy<Value = Value> {
        prop_oneof![
            Just(json!(1e308)),
            Just(json!(-1e308)),
            Just(json!(5e-324)),
            Just(json!(0)),
            Just(json!(-1)),
            Just(json!(1e200)),
            Just(json!("text")),
            Just(json!(null)),
            Just(json!(true)),
            Just(json!([])),
            Just(json!([[]])),
            Just(json!({})),
            Just(json!("qp-active")),
            Just(json!("simplex")),
            (-1e3f64..1e3).prop_map(|x| json!(x)),
            (0usize..8).prop_map(|k| json!(vec![1.0; k])),
        ]
    }

    /// Replace the `pick`-th node (pre-order) of `v` by `with`.
    fn replace_node(v: &mut Value, pick: &mut usize, with: &Value) -> bool {
        if *pick == 0 {
            *v = with.clone();
            return true;
        }
        *pick -= 1;
        match v {
            Value::Array(a) => a.iter_mut().any(|x| replace_node(x, pick, with)),
            Value::Object(o) => o.values_mut().any(|x| replace_node(x, pick, with)),
            _ => false,
        }
    }

    /// Drop or duplicate the first element of the `pick`-th array (wrong lengths).
    fn resize_array(v: &mut Value, pick: &mut usize, grow: bool) -> bool {
        if let Value::Array(a) = v {
            if *pick == 0 {
                if grow {
                    let first = a.first().cloned().unwrap_or(json!(0));
                    a.push(first);
                } else {
                    a.pop();
                }
                return true;
            }
            *pick -= 1;
            return a.iter_mut().any(|x| resize_array(x, pick, grow));
        }
        if let Value::Object(o) = v {
            return o.values_mut().any(|x| resize_array(x, pick, grow));
        }
        false
    }

    /// Size amplification: every actuator of a valid line repeated `k` times (J's columns, R,
    /// the box, the command or preferred command), a consistent problem k times wider.
    fn amplify(v: &mut Value, k: usize) {
        let Value::Object(o) = v else { return };
        let repeat = |a: &Value| match a {
            Value::Array(x) => Value::Array((0..k).flat_map(|_| x.iter().cloned()).collect()),
            other => other.clone(),
        };
        for key in ["R", "lower", "upper", "command", "preferred"] {
            if let Some(a) = o.get(key).map(repeat) {
                o.insert(key.into(), a);
            }
        }
        if let Some(Value::Array(rows)) = o.get("J").cloned() {
            o.insert("J".into(), Value::Array(rows.iter().map(repeat).collect()));
        }
    }

    fn mutated_line() -> impl Strategy<Value = String> {
        (0usize..6, 0u8..7, 0usize..64, wild(), 0usize..400, any::<bool>()).prop_map(
            |(base, kind, pick, value, cut, grow)| {
                let mut v = valid_lines()[base].clone();
                let mut p = pick;
                match kind {
                    0 => {
                        replace_node(&mut v, &mut p, &value);
                    }
                    1 => {
                        resize_array(&mut v, &mut p, grow);
                    }
                    2 => {
                        if let Value::Object(o) = &mut v {
                            o.insert("unexpected".into(), value);
                        }
                    }
                    3 => {
                        if let Value::Object(o) = &mut v {
                            let keys: Vec<String> = o.keys().cloned().collect();
                            if let Some(k) = keys.get(pick % keys.len().max(1)) {
                                o.remove(k);
                            }
                        }
                    }
                    4 => {
                        if let Value::Object(o) = &mut v {
                            o.insert("method".into(), value);
                        }
                    }
                    6 => amplify(&mut v, 2 + pick % 39),
                    _ => {}
                }
                let text = v.to_string();
                if kind == 5 {
                    // Truncated mid-line (on a character boundary).
                    let mut end = cut.min(text.len());
                    while !text.is_char_boundary(end) {
                        end -= 1;
                    }
                    text[..end].to_string()
                } else {
                    text
                }
            },
        )
    }

    /// The help's key tables are the parser's and the writer's keys: the request keys are the
    /// ones serde lists for an unknown key, the answer keys the ones a prioritised answer has.
    #[test]
    fn the_help_tables_are_the_keys_read_and_written() {
        let err = super::parse_request(br#"{"not a key": 1}"#).unwrap_err().to_string();
        let listed = err.split("expected one of ").nth(1).unwrap();
        let parsed: Vec<&str> = listed
            .split(", ")
            .map(|k| k.split(" (column").next().unwrap().trim_matches('"'))
            .collect();
        let table: Vec<&str> = super::REQUEST_KEYS.iter().map(|k| k.name).collect();
        assert_eq!(parsed, table);
        let line = json!({"J": [[1, 0], [0, 1]], "Q": [1, 1], "R": [0.1, 0.1], "target": [3, 0.5],
            "preferred": [0, 0], "lower": [-1, -1], "upper": [1, 1], "method": "prioritized",
            "levels": [[0], [1]]});
        let answer =
            serde_json::to_value(super::solve_request(&serde_json::from_value(line).unwrap()).unwrap()).unwrap();
        let written: Vec<&str> = answer.as_object().unwrap().keys().map(String::as_str).collect();
        let mut table: Vec<&str> = super::ANSWER_KEYS.iter().map(|k| k.name).collect();
        let mut written = written;
        written.sort_unstable();
        table.sort_unstable();
        assert_eq!(written, table);
        let help = super::help();
        for m in super::Method::ALL {
            assert!(help.contains(&format!("  {:<17} ", m.name())), "{}", m.name());
        }
    }

    /// A stream of valid lines with random byte strings (no newline among them) in between.
    fn mixed_stream() -> impl Strategy<Value = (Vec<u8>, Vec<bool>)> {
        let junk = proptest::collection::vec(any::<u8>().prop_filter("one line", |b| *b != b'\n'), 1..40);
        let line = prop_oneof![
            (0..valid_lines().len()).prop_map(|k| (valid_lines()[k].to_string().into_bytes(), true)),
            junk.prop_map(|b| (b, false)),
        ];
        proptest::collection::vec(line, 1..12).prop_map(|lines| {
            let mut stream = Vec::new();
            let mut good = Vec::new();
            for (bytes, valid) in lines {
                // A junk line of blanks only is skipped, as every blank line is.
                if bytes.iter().all(u8::is_ascii_whitespace) {
                    continue;
                }
                stream.extend_from_slice(&bytes);
                stream.push(b'\n');
                good.push(valid);
            }
            (stream, good)
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2_000))]
        #[test]
        fn random_bytes_between_good_lines_keep_one_answer_per_line((stream, good) in mixed_stream()) {
            let mut out = Vec::new();
            let failures = super::run(stream.as_slice(), &mut out).unwrap();
            let text = String::from_utf8(out).unwrap();
            let answers: Vec<Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
            prop_assert_eq!(answers.len(), good.len());
            let mut bad = 0;
            for (k, (answer, &valid)) in answers.iter().zip(&good).enumerate() {
                if valid {
                    prop_assert!(answer.get("error").is_none(), "line {}: {}", k + 1, answer);
                } else if let Some(e) = answer.get("error") {
                    bad += 1;
                    prop_assert!(e.as_str().unwrap().starts_with(&format!("line {}: ", k + 1)), "{}", e);
                }
            }
            prop_assert_eq!(failures, bad);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(10_000))]
        #[test]
        fn every_mutated_line_gets_an_error_or_an_admissible_answer(line in mutated_line()) {
            let mut out = Vec::new();
            let failures = super::run(line.as_bytes(), &mut out).unwrap();
            let text = String::from_utf8(out).unwrap();
            if line.trim().is_empty() {
                prop_assert!(text.is_empty());
                return Ok(());
            }
            prop_assert_eq!(text.lines().count(), 1, "one answer per line: {}", text);
            let answer: Value = serde_json::from_str(text.trim()).unwrap();
            if let Some(e) = answer.get("error") {
                prop_assert_eq!(failures, 1);
                prop_assert!(e.as_str().unwrap().starts_with("line 1: "), "{}", e);
            } else {
                prop_assert_eq!(failures, 0);
                let status = answer["status"].as_str().unwrap_or_default();
                prop_assert!(
                    ["unsaturated", "compensated", "exhausted", "clipped", "iteration-limit"].contains(&status),
                    "status {}", status
                );
                let req: Value = serde_json::from_str(&line).unwrap();
                let (lo, hi) = (req["lower"].as_array().unwrap(), req["upper"].as_array().unwrap());
                for (i, u) in answer["command"].as_array().unwrap().iter().enumerate() {
                    let u = u.as_f64().unwrap();
                    prop_assert!(u.is_finite());
                    prop_assert!(u >= lo[i].as_f64().unwrap() && u <= hi[i].as_f64().unwrap(), "u[{}] = {} outside the box", i, u);
                }
            }
        }
    }
}
