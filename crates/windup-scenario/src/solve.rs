//! `windup solve`: one allocation problem per JSON line on stdin, one answer per line on stdout.

use std::io::{BufRead, Write};

use nalgebra::{DMatrix, DVector, Dyn};
use serde::{Deserialize, Serialize};
use windup_core::{
    ActiveSetSettings, ActiveSetWls, Allocation, Bounds, ControlAllocator, Limit, MaskedGain, Problem, Side,
    TargetProblem, TickStatus, Weights, WindupFeedback, WindupSettings,
};

/// Which solver a line asks for.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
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
    /// Price of each held bound (`active-set` only; null otherwise), one per entry of `saturated`.
    pub multipliers: Vec<Option<f64>>,
    /// Unmet output demand J·u − v (m; J(u − q) in the paper's form).
    pub unmet: Vec<f64>,
    /// Linear solves: active-set iterations, or Windup Feedback columns.
    pub iterations: usize,
    /// PI(u) = ½‖J·u − v‖²_Q + ½‖u − u_p‖²_R (v = J·q, u_p = clamp(q) in the paper's form).
    pub cost: f64,
    /// `ok`.
    pub status: &'static str,
    /// `unsaturated`, `compensated`, `exhausted` (every actuator at a bound) or `clipped`.
    pub outcome: &'static str,
}

fn outcome(s: TickStatus) -> &'static str {
    match s {
        TickStatus::Unsaturated => "unsaturated",
        TickStatus::Compensated => "compensated",
        TickStatus::Exhausted => "exhausted",
        TickStatus::Clipped => "clipped",
        TickStatus::IterationLimit => "iteration-limit",
        _ => "other",
    }
}

/// Why a line got no answer. The messages are what the error line says after `line K: `.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SolveError {
    /// The line is not a request.
    #[error("invalid JSON: {0}")]
    Json(#[from] serde_json::Error),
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
    let form = match (&req.command, &req.target, &req.preferred) {
        (Some(q), None, None) => Form::Command(q),
        (None, Some(v), Some(p)) => Form::Target(v, p),
        (None, Some(_), None) | (None, None, Some(_)) => {
            return Err(SolveError::Form("\"target\" and \"preferred\" go together"))
        }
        (None, None, None) => return Err(SolveError::Form("give \"command\", or \"target\" and \"preferred\"")),
        (Some(_), _, _) => {
            return Err(SolveError::Form(
                "give \"command\" or \"target\" and \"preferred\", not both",
            ))
        }
    };
    let mut sizes = vec![
        ("Q", &req.q, m),
        ("R", &req.r, n),
        ("lower", &req.lower, n),
        ("upper", &req.upper, n),
    ];
    match form {
        Form::Command(q) => sizes.push(("command", q, n)),
        Form::Target(v, p) => sizes.extend([("target", v, m), ("preferred", p, n)]),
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
    let j = DMatrix::from_fn(m, n, |r, c| req.j[r][c]);
    let weights = Weights::new(DVector::from_vec(req.q.clone()), DVector::from_vec(req.r.clone()))?;
    let mut bounds = Bounds::unbounded(Dyn(n));
    bounds.lower.copy_from_slice(&req.lower);
    bounds.upper.copy_from_slice(&req.upper);
    bounds.lower_limit.fill(Limit::Position);
    bounds.upper_limit.fill(Limit::Position);
    let mut out = Allocation::new(Dyn(n));
    let status = match form {
        Form::Command(q) => {
            let command = DVector::from_vec(q.clone());
            let problem = Problem {
                jacobian: &j,
                command: &command,
                bounds: &bounds,
            };
            match req.method {
                Method::ActiveSet => {
                    ActiveSetWls::new(weights, ActiveSetSettings::default()).allocate(&problem, &mut out)
                }
                Method::Windup => WindupFeedback::new(weights, WindupSettings::default()).allocate(&problem, &mut out),
                Method::Masked => MaskedGain::new(weights).allocate(&problem, &mut out),
                Method::Px4Desaturation => px4(req, &j)?.allocate(&problem, &mut out),
                Method::QpBox | Method::QpActive => return finish(qp(req, weights, &problem, &mut out)?, &out),
            }
        }
        Form::Target(v, p) => {
            let (target, preferred) = (DVector::from_vec(v.clone()), DVector::from_vec(p.clone()));
            let problem = TargetProblem {
                jacobian: &j,
                target: &target,
                preferred: &preferred,
                bounds: &bounds,
            };
            match req.method {
                Method::ActiveSet => {
                    ActiveSetWls::new(weights, ActiveSetSettings::default()).allocate_target(&problem, &mut out)
                }
                Method::Windup => {
                    WindupFeedback::new(weights, WindupSettings::default()).allocate_target(&problem, &mut out)
                }
                Method::Masked => MaskedGain::new(weights).allocate_target(&problem, &mut out),
                Method::Px4Desaturation => px4(req, &j)?.allocate_target(&problem, &mut out),
                Method::QpBox | Method::QpActive => {
                    return Err(SolveError::Form(
                        "\"qp-box\" and \"qp-active\" take \"command\" (the paper's form)",
                    ))
                }
            }
        }
    }?;
    finish(status, &out)
}

/// The PX4-style baseline for this line: J as the healthy effectiveness, the box as the motor
/// range.
fn px4(req: &Request, j: &DMatrix<f64>) -> Result<windup_sim::multirotor::Px4Desaturation, SolveError> {
    use windup_sim::multirotor::{Airmode, Px4Desaturation, Px4Settings};
    if j.nrows() != 6 {
        return Err(SolveError::Px4Rows(j.nrows()));
    }
    let airmode = match req.airmode.unwrap_or(AirmodeArg::Off) {
        AirmodeArg::Off => Airmode::Disabled,
        AirmodeArg::RollPitch => Airmode::RollPitch,
        AirmodeArg::Full => Airmode::RollPitchYaw,
    };
    Px4Desaturation::new(
        j,
        req.lower.clone(),
        req.upper.clone(),
        Px4Settings::default().with_airmode(airmode),
    )
    .map_err(SolveError::from)
}

/// The two problem forms a line can give.
#[derive(Clone, Copy)]
enum Form<'a> {
    Command(&'a Vec<f64>),
    Target(&'a Vec<f64>, &'a Vec<f64>),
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
        multipliers: out
            .info
            .saturations
            .iter()
            .map(|s| Some(s.multiplier).filter(|v| !v.is_nan()))
            .collect(),
        unmet: out.info.unmet.clone(),
        iterations: out.info.iterations,
        cost: out.info.cost,
        status: "ok",
        outcome: outcome(status),
    })
}

#[cfg(feature = "qp")]
fn qp(
    req: &Request,
    weights: Weights<Dyn, Dyn>,
    problem: &Problem<'_, Dyn, Dyn>,
    out: &mut Allocation<Dyn>,
) -> Result<TickStatus, SolveError> {
    use windup_qp::{nearest_side, ActiveSetQp, BoxQp, QpSettings};
    if req.method == Method::QpBox {
        return BoxQp::new(weights, QpSettings::default())
            .solve(problem, out)
            .map_err(|e| SolveError::Qp(e.to_string()));
    }
    let idx = req.saturated.as_ref().ok_or_else(|| {
        SolveError::Saturated("\"method\": \"qp-active\" needs \"saturated\": [0-based indices]".into())
    })?;
    let held: Vec<(usize, Side)> = idx
        .iter()
        .map(|&i| {
            if i >= problem.command.len() {
                Err(SolveError::Saturated(format!(
                    "saturated index {i} is out of range 0..{}",
                    problem.command.len()
                )))
            } else {
                Ok((i, nearest_side(problem.bounds, i, problem.command[i])))
            }
        })
        .collect::<Result<_, _>>()?;
    ActiveSetQp::new(weights, QpSettings::default())
        .solve(problem, &held, out)
        .map_err(|e| SolveError::Qp(e.to_string()))
}

#[cfg(not(feature = "qp"))]
fn qp(
    _req: &Request,
    _w: Weights<Dyn, Dyn>,
    _p: &Problem<'_, Dyn, Dyn>,
    _out: &mut Allocation<Dyn>,
) -> Result<TickStatus, SolveError> {
    Err(SolveError::NoQpFeature)
}

/// Read JSON Lines from `input`, write one line per non-blank input line to `output`.
/// Returns the number of failed lines.
pub fn run(input: impl BufRead, mut output: impl Write) -> std::io::Result<usize> {
    let mut failures = 0;
    for (k, line) in input.lines().enumerate() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let result = serde_json::from_str::<Request>(&line)
            .map_err(SolveError::from)
            .and_then(|r| solve_request(&r));
        let text = match result {
            Ok(resp) => serde_json::to_string(&resp).map_err(std::io::Error::other)?,
            Err(msg) => {
                failures += 1;
                serde_json::json!({ "error": format!("line {}: {msg}", k + 1) }).to_string()
            }
        };
        writeln!(output, "{text}")?;
    }
    output.flush()?;
    Ok(failures)
}

#[cfg(test)]
mod fuzz {
    //! In-process fuzzing of the lines users hand `windup solve`: valid lines mutated the ways
    //! real input goes wrong. Every line must get one answer line: an error naming the line, or
    //! an admissible command.
    use proptest::prelude::*;
    use serde_json::{json, Value};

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

    fn mutated_line() -> impl Strategy<Value = String> {
        (0usize..5, 0u8..6, 0usize..64, wild(), 0usize..400, any::<bool>()).prop_map(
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
                prop_assert_eq!(&answer["status"], "ok");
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
