//! Validation: a parsed file checked and turned into a [`Scenario`] (every refusal located).

use super::*;

impl Scenario {
    /// Read and validate `path`.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let file = path.display().to_string();
        let text = fs::read_to_string(path).map_err(|e| ScenarioError {
            file: file.clone(),
            line: None,
            key: None,
            message: e.to_string(),
        })?;
        Self::parse(&text, &file, path.parent().unwrap_or(Path::new(".")))
    }

    /// Validate scenario `text` (named `file` in messages; CSV paths are relative to `dir`).
    pub fn parse(text: &str, file: &str, dir: &Path) -> Result<Self, ScenarioError> {
        let cx = Ctx {
            file: file.to_string(),
            text,
        };
        let raw: ScenarioFile = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| cx.line_of(s));
            let message = e.message().trim().to_string();
            // toml names unknown keys in its message ("unknown field `x`"); the key of a bad
            // value (an unknown option's name) is read off the file at the error's span.
            ScenarioError {
                file: file.to_string(),
                line,
                key: e.span().and_then(|s| cx.key_at(s)),
                message,
            }
        })?;
        let name = match &raw.name {
            Some(n) if n.get_ref().is_empty() || n.get_ref().contains(['/', '\\']) => {
                return cx.err(
                    "name",
                    Some(n.span()),
                    "must be non-empty and contain no path separator",
                )
            }
            Some(n) => n.get_ref().clone(),
            None => Path::new(file)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "scenario".into()),
        };
        let plant = parse_plant(&cx, &raw.plant, dir)?;
        let n = match &plant {
            Plant::Arm { .. } => 6,
            Plant::Linear { plant, .. } => plant.matrix().ncols(),
            Plant::Urdf { chain } => chain.dof(),
        };
        let m = match &plant {
            Plant::Arm { .. } | Plant::Urdf { .. } => 6,
            Plant::Linear { plant, .. } => plant.matrix().nrows(),
        };
        let angles_stated = match &raw.angles {
            None => false,
            Some(a) if a.get_ref() == "degrees" => {
                if matches!(plant, Plant::Linear { .. }) {
                    return cx.err("angles", Some(a.span()), "is for arm plants, whose joints are angles");
                }
                true
            }
            Some(a) => {
                return cx.err(
                    "angles",
                    Some(a.span()),
                    format!(
                        "`{}`: scenario files give joint angles in degrees (\"degrees\"); radians are what \
                         the Python package and URDF files take",
                        a.get_ref()
                    ),
                )
            }
        };
        let limits = parse_limits(&cx, &raw.limits, &plant, n, angles_stated)?;
        let (weights_q, weights_r) = parse_weights(&cx, raw.weights.as_ref(), &plant, m, n)?;
        let (dt, path, waypoints, pose) = match &plant {
            Plant::Urdf { chain } => {
                let (dt, start, posture, poses) = parse_pose_trajectory(&cx, &raw.trajectory, chain)?;
                let start_deg = start
                    .iter()
                    .zip(chain.joints())
                    .map(|(v, j)| to_unit(j, *v, false))
                    .collect();
                (dt, vec![start_deg], None, Some((start, posture, poses)))
            }
            _ => {
                let t = &raw.trajectory;
                cx.absent(
                    "trajectory",
                    &[
                        ("start", span_of(&t.start)),
                        ("line", span_of(&t.line)),
                        ("duration", span_of(&t.duration)),
                        ("posture", span_of(&t.posture)),
                    ],
                    "is for `urdf` plants (a tool line); this plant takes `waypoints` or `csv`",
                )?;
                let outputs = t
                    .setpoint
                    .as_ref()
                    .is_some_and(|s| *s.get_ref() == SetpointKind::Output);
                if !outputs {
                    let (dt, path, waypoints) = parse_trajectory(&cx, t, n, dir)?;
                    (dt, path, waypoints, None)
                } else {
                    let Plant::Linear { plant, .. } = &plant else {
                        return cx.err(
                            "trajectory.setpoint",
                            span_of(&t.setpoint),
                            "`output` setpoints are for linear plants (a multirotor's wrench); an arm takes joint commands",
                        );
                    };
                    // The healthy plant's mixer: the least-norm command that meets each setpoint.
                    let mix = match windup_sim::multirotor::pseudo_inverse(plant.matrix(), 0.0) {
                        Ok(p) => p.matrix,
                        Err(e) => return cx.err("trajectory.setpoint", span_of(&t.setpoint), e.to_string()),
                    };
                    let (dt, setpoints, waypoints) = parse_trajectory(&cx, t, m, dir)?;
                    let mixed =
                        |v: &Vec<f64>| -> Vec<f64> { (&mix * DVector::from_column_slice(v)).iter().copied().collect() };
                    let path = setpoints.iter().map(mixed).collect();
                    let waypoints =
                        waypoints.map(|(w, ticks, profile)| (w.iter().map(mixed).collect(), ticks, profile));
                    (dt, path, waypoints, None)
                }
            }
        };
        // The run starts at rest at the first command: it must be admissible.
        let start_ok = path.first().is_some_and(|q| {
            q.iter()
                .zip(limits.lower.iter().zip(&limits.upper))
                .all(|(x, (lo, hi))| x >= lo && x <= hi)
        });
        if !start_ok {
            return cx.err(
                "trajectory",
                None,
                "the first command (the start, at rest) must lie inside the position limits",
            );
        }
        let mut faults = Vec::new();
        for (k, f) in raw.faults.iter().enumerate() {
            let key = format!("faults[{k}]");
            let a = *f.actuator.get_ref();
            if a == 0 || a > n {
                return cx.err(
                    &format!("{key}.actuator"),
                    Some(f.actuator.span()),
                    format!("{a} is not an actuator 1..={n}"),
                );
            }
            let t = *f.time.get_ref();
            if !(t.is_finite() && t >= 0.0) {
                return cx.err(
                    &format!("{key}.time"),
                    Some(f.time.span()),
                    format!("{t} must be a time >= 0 (s)"),
                );
            }
            let v = f.value.as_ref().map(|v| *v.get_ref());
            if let (Some(v), Some(sp)) = (v, f.value.as_ref()) {
                let (lo, hi) = (limits.lower[a - 1], limits.upper[a - 1]);
                if !(v.is_finite() && v >= lo && v <= hi) {
                    return cx.err(
                        &format!("{key}.value"),
                        Some(sp.span()),
                        format!("{v} lies outside the position range [{lo}, {hi}]"),
                    );
                }
            }
            faults.push((a - 1, t, v));
        }
        let obstacles = raw
            .obstacles
            .iter()
            .enumerate()
            .map(|(k, o)| parse_obstacle(&cx, k, o, &plant, n))
            .collect::<Result<Vec<_>, _>>()?;
        let linearization = match raw.solver.linearization.as_ref().map(|l| *l.get_ref()) {
            None | Some(LinearizationName::Clipped) => Linearization::Clipped,
            Some(LinearizationName::Ideal) => Linearization::Ideal,
            Some(LinearizationName::Previous) => Linearization::Previous,
        };
        let exact = raw
            .solver
            .method
            .as_ref()
            .is_some_and(|m| *m.get_ref() == MethodName::ActiveSet);
        let levels = parse_levels(&cx, &raw.solver, &plant)?;
        let refine = match raw.solver.refine.as_ref() {
            None => None,
            Some(r) if matches!(plant, Plant::Linear { .. }) => {
                return cx.err(
                    "solver.refine",
                    Some(r.span()),
                    "refinement re-linearises a non-linear forward map; a linear plant is exact already",
                )
            }
            Some(r) => match usize::try_from(*r.get_ref()) {
                Ok(n) if n <= 20 => Some(n),
                _ => {
                    return cx.err(
                        "solver.refine",
                        Some(r.span()),
                        format!("{}: expected a number of corrections from 0 to 20", r.get_ref()),
                    )
                }
            },
        };
        let horizon = match raw.solver.horizon.as_ref() {
            None => None,
            Some(h) if matches!(plant, Plant::Urdf { .. }) => {
                return cx.err(
                    "solver.horizon",
                    Some(h.span()),
                    "horizon planning runs on arm and linear plants, not on `urdf` chains",
                )
            }
            Some(h) => match h.get_ref() {
                toml::Value::Integer(k) if (1..=MAX_HORIZON as i64).contains(k) => {
                    Some(HorizonLength::Ticks(*k as usize))
                }
                toml::Value::String(w) if w == "all" => Some(HorizonLength::All),
                other => {
                    return cx.err(
                        "solver.horizon",
                        Some(h.span()),
                        format!("{other}: expected a number of ticks from 1 to {MAX_HORIZON}, or \"all\""),
                    )
                }
            },
        };
        let order = match raw.solver.order.as_ref().map(|o| *o.get_ref()) {
            None | Some(OrderName::Stable) => OrderPolicy::Stable,
            Some(OrderName::ByOvershoot) => OrderPolicy::ByOvershoot,
        };
        let paper_figures = raw.paper_figures.as_ref().map(|e| match e.get_ref() {
            PaperExample::RateLimit => Example::RateLimit,
            PaperExample::PositionLimit => Example::PositionLimit,
        });
        let stated = stated_limits(&plant, &limits, &faults, &obstacles, dt);
        // The core's constructors have the last word on the weights, limits, faults and obstacles.
        let refuse = |key: &str| {
            let file = cx.file.clone();
            let key = key.to_string();
            move |e: windup_core::SetupError| ScenarioError {
                file,
                line: None,
                key: Some(key),
                message: e.to_string(),
            }
        };
        let plant = match plant {
            Plant::Arm { arm, kind } => Built::Arm {
                weights: Weights::new(
                    SVector::from_column_slice(&weights_q),
                    SVector::from_column_slice(&weights_r),
                )
                .map_err(refuse("weights"))?,
                limiters: arm_limiters(&limits, &faults, &obstacles, &arm).map_err(refuse("limits"))?,
                keep_outs: obstacles
                    .iter()
                    .filter_map(|o| match *o {
                        Obstacle::HalfSpace {
                            frame, normal, offset, ..
                        } => {
                            Some(WorkspaceKeepOut::new((*arm).clone(), frame, normal, offset, 0.0).map(|k| (frame, k)))
                        }
                        Obstacle::Interval { .. } => None,
                    })
                    .collect::<Result<_, _>>()
                    .map_err(refuse("obstacles"))?,
                arm,
                kind,
            },
            Plant::Linear { plant, kind } => Built::Linear {
                weights: Weights::new(DVector::from_vec(weights_q), DVector::from_vec(weights_r))
                    .map_err(refuse("weights"))?,
                limiters: linear_limiters(&limits, &faults, &obstacles).map_err(refuse("limits"))?,
                plant,
                kind,
            },
            Plant::Urdf { chain } => {
                let Some((start, posture, poses)) = pose else {
                    return cx.err("trajectory", None, "a `urdf` plant needs a tool line");
                };
                // Scenario units (degrees for revolute joints) to the chain's (radians).
                let si = |v: &[f64]| -> Vec<f64> {
                    v.iter()
                        .zip(chain.joints())
                        .map(|(x, j)| to_unit(j, *x, true))
                        .collect()
                };
                let si_limits = Limits {
                    lower: si(&limits.lower),
                    upper: si(&limits.upper),
                    rate: limits.rate.as_deref().map(si),
                    acceleration: limits.acceleration.as_deref().map(si),
                };
                let si_faults: Vec<Fault> = faults
                    .iter()
                    .map(|&(i, t, v)| (i, t, v.map(|v| to_unit(&chain.joints()[i], v, true))))
                    .collect();
                Built::Urdf(Box::new(UrdfBuilt {
                    weights: Weights::new(
                        nalgebra::Vector6::from_column_slice(&weights_q),
                        DVector::from_vec(weights_r),
                    )
                    .map_err(refuse("weights"))?,
                    limiters: linear_limiters(&si_limits, &si_faults, &obstacles).map_err(refuse("limits"))?,
                    chain: *chain,
                    start,
                    posture,
                    poses,
                }))
            }
        };
        Ok(Self {
            name,
            plant,
            limits,
            dt,
            path,
            waypoints,
            linearization,
            order,
            exact,
            levels,
            refine,
            horizon,
            paper_figures,
            stated,
        })
    }
}

/// Where an optional key's value lies, if it is present.
pub(super) fn span_of<T>(v: &Option<Sp<T>>) -> Option<Range<usize>> {
    v.as_ref().map(|s| s.span())
}

/// The limits a scenario states, in the plant's units (arm joints in radians, as the limiters
/// take them): position range, rate, frozen faults (from the tick whose time is within half a
/// tick of the fault's) and keep-out intervals. Acceleration limits and workspace half-spaces are
/// checked elsewhere (the keep-out report measures the clearance).
pub(super) fn stated_limits(
    plant: &Plant,
    limits: &Limits,
    faults: &[Fault],
    obstacles: &[Obstacle],
    dt: f64,
) -> StatedLimits<Dyn> {
    let si = |i: usize, v: f64| match plant {
        Plant::Arm { .. } => deg_to_rad(v),
        Plant::Linear { .. } => v,
        Plant::Urdf { chain } => to_unit(&chain.joints()[i], v, true),
    };
    let vector = |x: &[f64]| DVector::from_iterator(x.len(), x.iter().enumerate().map(|(i, v)| si(i, *v)));
    StatedLimits {
        position: Some((vector(&limits.lower), vector(&limits.upper))),
        rate: limits.rate.as_deref().map(vector),
        acceleration: limits.acceleration.as_deref().map(vector),
        frozen: faults
            .iter()
            .map(|&(i, t, v)| (i, ((t / dt) - 0.5).ceil().max(0.0) as usize, v.map(|v| si(i, v))))
            .collect(),
        keep_out: obstacles
            .iter()
            .filter_map(|o| match *o {
                Obstacle::Interval { joint, lower, upper } => Some((joint, si(joint, lower), si(joint, upper))),
                Obstacle::HalfSpace { .. } => None,
            })
            .collect(),
    }
}

/// A joint value from scenario units to the chain's (`to_si`) or back: degrees ↔ radians for
/// revolute and continuous joints, metres both ways for prismatic ones.
pub(super) fn to_unit(joint: &windup_urdf::ChainJoint, v: f64, to_si: bool) -> f64 {
    match (joint.kind, to_si) {
        (windup_urdf::JointKind::Prismatic, _) => v,
        (_, true) => deg_to_rad(v),
        (_, false) => v.to_degrees(),
    }
}

/// The most ticks a run may have (about 5.8 hours at 50 Hz): a file cannot ask for more, so a
/// long segment or a tiny dt is refused before anything is allocated.
pub const MAX_TICKS: usize = 1_000_000;

pub(super) fn parse_plant(cx: &Ctx<'_>, table: &crate::spec::SpannedTable, dir: &Path) -> Result<Plant, ScenarioError> {
    let (spec, _) = PlantSpec::from_table(cx, table)?;
    let kind = spec.kind();
    let positive = |key: &str, x: &Sp<f64>| -> Result<f64, ScenarioError> {
        if *x.get_ref() > 0.0 && x.get_ref().is_finite() {
            Ok(*x.get_ref())
        } else {
            cx.err(
                &format!("plant.{key}"),
                Some(x.span()),
                format!("{} must be > 0", x.get_ref()),
            )
        }
    };
    let setup = |key: &str, line: Option<usize>| {
        let (file, key) = (cx.file.clone(), key.to_string());
        move |e: windup_core::SetupError| ScenarioError {
            file,
            line,
            key: Some(key),
            message: e.to_string(),
        }
    };
    match spec {
        PlantSpec::Multirotor {
            preset,
            arm_length,
            moment_ratio,
        } => {
            use windup_sim::multirotor::geometry;
            let (arm, km) = (
                positive("arm_length", &arm_length)?,
                positive("moment_ratio", &moment_ratio)?,
            );
            let rotors = match preset.get_ref() {
                RotorPreset::QuadX => geometry::quad_x(arm, 1.0, km),
                RotorPreset::QuadPlus => geometry::quad_plus(arm, 1.0, km),
                RotorPreset::HexaX => geometry::hexa_x(arm, 1.0, km),
                RotorPreset::HexaPlus => geometry::hexa_plus(arm, 1.0, km),
                RotorPreset::OctoX => geometry::octo_x(arm, 1.0, km),
                RotorPreset::OctoCoaxial => geometry::octo_coaxial(arm, 1.0, km),
            };
            let j = windup_sim::multirotor::effectiveness(&rotors).map_err(|e| ScenarioError {
                file: cx.file.clone(),
                line: Some(cx.line_of(preset.span())),
                key: Some("plant".into()),
                message: e.to_string(),
            })?;
            let plant = LinearPlant::new(j).map_err(setup("plant", None))?;
            Ok(Plant::Linear { plant, kind })
        }
        PlantSpec::ElbowArm | PlantSpec::Puma560 | PlantSpec::Dh { .. } => {
            let arm = match spec {
                PlantSpec::ElbowArm => SerialArm::elbow(),
                // Rates are the scenario's (`limits.rate`); the model itself has none.
                PlantSpec::Puma560 => SerialArm::puma560([f64::INFINITY; 6]).map_err(setup("plant", None))?,
                PlantSpec::Dh { links } => {
                    if links.get_ref().len() != 6 {
                        return cx.err(
                            "plant.links",
                            Some(links.span()),
                            format!("has {} links; the arm runner takes 6", links.get_ref().len()),
                        );
                    }
                    let table: [DhLink; 6] = core::array::from_fn(|i| {
                        let l = &links.get_ref()[i];
                        DhLink {
                            kind: if l.prismatic {
                                JointKind::Prismatic
                            } else {
                                JointKind::Revolute
                            },
                            a: l.a,
                            alpha: deg_to_rad(l.alpha_deg),
                            d: l.d,
                            theta: deg_to_rad(l.theta_deg),
                        }
                    });
                    let inf = SVector::<f64, 6>::from_element(f64::INFINITY);
                    SerialArm::<6>::new(table, -inf, inf, inf)
                        .map_err(setup("plant.links", Some(cx.line_of(links.span()))))?
                }
                _ => unreachable!("the three arm kinds"),
            };
            Ok(Plant::Arm {
                arm: Box::new(arm),
                kind,
            })
        }
        PlantSpec::Linear { effectiveness: e } => {
            let rows = e.get_ref();
            let n = rows.first().map_or(0, |r| r.len());
            if rows.is_empty() || n == 0 {
                return cx.err(
                    "plant.effectiveness",
                    Some(e.span()),
                    "must have at least one row and one column",
                );
            }
            if let Some((r, row)) = rows.iter().enumerate().find(|(_, r)| r.len() != n) {
                return cx.err(
                    "plant.effectiveness",
                    Some(e.span()),
                    format!("row {} has {} entries, row 1 has {n}", r + 1, row.len()),
                );
            }
            let j = DMatrix::from_fn(rows.len(), n, |r, c| rows[r][c]);
            let plant = LinearPlant::new(j).map_err(setup("plant.effectiveness", Some(cx.line_of(e.span()))))?;
            Ok(Plant::Linear { plant, kind })
        }
        PlantSpec::Hexacopter {
            arm_length,
            yaw_coefficient,
        } => {
            let hex = windup_sim::multirotor::hexacopter(
                positive("arm_length", &arm_length)?,
                positive("yaw_coefficient", &yaw_coefficient)?,
            )
            .map_err(setup("plant", None))?;
            let j = hex.matrix();
            let plant = LinearPlant::new(DMatrix::from_fn(4, 6, |r, c| j[(r, c)])).map_err(setup("plant", None))?;
            Ok(Plant::Linear { plant, kind })
        }
        PlantSpec::Urdf {
            file,
            base_link,
            tip_link,
        } => {
            let chain = UrdfChain::from_file(dir.join(file.get_ref()), base_link.get_ref(), tip_link.get_ref())
                .map_err(|e| ScenarioError {
                    file: cx.file.clone(),
                    line: Some(cx.line_of(file.span())),
                    key: Some("plant.file".into()),
                    message: format!("{}: {e}", file.get_ref()),
                })?;
            Ok(Plant::Urdf { chain: Box::new(chain) })
        }
    }
}

/// The most a revolute joint's stated limits can be, in degrees, before they look like
/// radians: 2π (a range within ±6.3°, or a rate under 6.3°/s, is a radian value misread far
/// more often than a real joint).
const LOOKS_LIKE_RADIANS: f64 = std::f64::consts::TAU;

/// Refuse `[limits] key` when every revolute joint's entry (of `values`, scenario units) is
/// within 2π of zero, at least one not zero, and the file did not state `angles = "degrees"`:
/// such a file almost surely gives radians where degrees are read, and every joint would
/// saturate silently.
fn refuse_radians(
    cx: &Ctx<'_>,
    key: &str,
    spec: &Option<Sp<Vec<f64>>>,
    revolute: &[bool],
    per_second: bool,
) -> Result<(), ScenarioError> {
    let Some(values) = spec else { return Ok(()) };
    let angles: Vec<f64> = values
        .get_ref()
        .iter()
        .zip(revolute)
        .filter(|(_, r)| **r)
        .map(|(v, _)| v.abs())
        .collect();
    if angles.is_empty() || angles.iter().any(|v| *v > LOOKS_LIKE_RADIANS) || angles.iter().all(|v| *v == 0.0) {
        return Ok(());
    }
    let unit = if per_second { "degrees per second" } else { "degrees" };
    cx.err(
        key,
        Some(values.span()),
        format!(
            "every revolute joint's value is within 2π (6.28) of zero: scenario files take {unit}, so \
             these look like radians (multiply by 180/π = 57.2958); if they are {unit}, say so with \
             `angles = \"degrees\"` at the top of the file"
        ),
    )
}

pub(super) fn parse_limits(
    cx: &Ctx<'_>,
    l: &LimitsSpec,
    plant: &Plant,
    n: usize,
    angles_stated: bool,
) -> Result<Limits, ScenarioError> {
    let revolute: Vec<bool> = match plant {
        Plant::Arm { .. } => vec![true; n],
        Plant::Linear { .. } => vec![false; n],
        Plant::Urdf { chain } => chain
            .joints()
            .iter()
            .map(|j| j.kind != windup_urdf::JointKind::Prismatic)
            .collect(),
    };
    if !angles_stated {
        refuse_radians(cx, "limits.rate", &l.rate, &revolute, true)?;
        if let (Some(lo), Some(hi)) = (&l.lower, &l.upper) {
            let both: Vec<f64> = lo
                .get_ref()
                .iter()
                .zip(hi.get_ref())
                .map(|(a, b)| a.abs().max(b.abs()))
                .collect();
            let span = toml::Spanned::new(lo.span(), both);
            refuse_radians(cx, "limits.lower", &Some(span), &revolute, false)?;
        }
    }
    let (default_lo, default_hi, default_rate) = match plant {
        Plant::Arm { arm, .. } => (
            arm.lower().iter().map(|v| v.to_degrees()).collect::<Vec<_>>(),
            arm.upper().iter().map(|v| v.to_degrees()).collect::<Vec<_>>(),
            arm.max_rate()
                .iter()
                .all(|r| r.is_finite())
                .then(|| arm.max_rate().iter().map(|v| v.to_degrees()).collect::<Vec<_>>()),
        ),
        Plant::Linear { .. } => (vec![f64::NEG_INFINITY; n], vec![f64::INFINITY; n], None),
        // The file's limits, in scenario units.
        Plant::Urdf { chain } => {
            let unit = |f: fn(&windup_urdf::ChainJoint) -> f64| -> Vec<f64> {
                chain.joints().iter().map(|j| to_unit(j, f(j), false)).collect()
            };
            let rate = unit(|j| j.max_rate);
            (
                unit(|j| j.lower),
                unit(|j| j.upper),
                rate.iter().all(|r| r.is_finite()).then_some(rate),
            )
        }
    };
    let take =
        |key: &str, v: &Option<Sp<Vec<f64>>>, default: Option<Vec<f64>>| -> Result<Option<Vec<f64>>, ScenarioError> {
            match v {
                Some(v) => {
                    cx.len(key, v, n)?;
                    cx.finite(key, v)?;
                    Ok(Some(v.get_ref().clone()))
                }
                None => Ok(default),
            }
        };
    let lower = take("limits.lower", &l.lower, Some(default_lo))?.unwrap_or_default();
    let upper = take("limits.upper", &l.upper, Some(default_hi))?.unwrap_or_default();
    for i in 0..n {
        if lower[i] > upper[i] {
            let span = l.lower.as_ref().or(l.upper.as_ref()).map(|s| s.span());
            return cx.err(
                "limits",
                span,
                format!("actuator {}: lower {} > upper {}", i + 1, lower[i], upper[i]),
            );
        }
    }
    let rate = take("limits.rate", &l.rate, default_rate)?;
    if let (Some(r), Some(sp)) = (&rate, &l.rate) {
        if let Some((i, v)) = r.iter().enumerate().find(|(_, v)| **v < 0.0) {
            return cx.err(
                "limits.rate",
                Some(sp.span()),
                format!("actuator {}: rate {v} must be >= 0", i + 1),
            );
        }
    }
    let acceleration = take("limits.acceleration", &l.acceleration, None)?;
    if let (Some(a), Some(sp)) = (&acceleration, &l.acceleration) {
        if let Some((i, v)) = a.iter().enumerate().find(|(_, v)| **v <= 0.0) {
            return cx.err(
                "limits.acceleration",
                Some(sp.span()),
                format!("actuator {}: acceleration {v} must be > 0", i + 1),
            );
        }
    }
    Ok(Limits {
        lower,
        upper,
        rate,
        acceleration,
    })
}

pub(super) fn parse_weights(
    cx: &Ctx<'_>,
    w: Option<&WeightsSpec>,
    plant: &Plant,
    m: usize,
    n: usize,
) -> Result<(Vec<f64>, Vec<f64>), ScenarioError> {
    let is_arm = matches!(plant, Plant::Arm { .. });
    let Some(w) = w else {
        if is_arm {
            return Ok((vec![100.0, 100.0, 100.0, 1.0, 1.0, 1.0], vec![10.0; 6]));
        }
        if let Plant::Urdf { .. } = plant {
            // Position in metres against orientation in radians: 1 mm weighs as 0.1 rad; a
            // joint's move is priced far below either (R regularises, Q decides).
            return Ok((vec![1e4, 1e4, 1e4, 1.0, 1.0, 1.0], vec![1e-2; n]));
        }
        return cx.err(
            "weights",
            None,
            "a linear plant needs [weights] q (one per output) and r (one per actuator)",
        );
    };
    if let Some(p) = &w.preset {
        let WeightsPreset::Paper = p.get_ref();
        if !is_arm {
            return cx.err(
                "weights.preset",
                Some(p.span()),
                "the `paper` preset is for 6-joint arms",
            );
        }
        if w.q.is_some() || w.r.is_some() {
            return cx.err(
                "weights.preset",
                Some(p.span()),
                "give either `preset` or `q` and `r`, not both",
            );
        }
        return Ok((vec![100.0, 100.0, 100.0, 1.0, 1.0, 1.0], vec![10.0; 6]));
    }
    let (Some(q), Some(r)) = (&w.q, &w.r) else {
        return cx.err("weights", None, "needs both `q` and `r` (or `preset = \"paper\"`)");
    };
    cx.len("weights.q", q, m).map_err(|mut e| {
        e.message = format!("has {} entries, expected {m} (one per output)", q.get_ref().len());
        e
    })?;
    cx.len("weights.r", r, n)?;
    if let Some((i, v)) = q
        .get_ref()
        .iter()
        .enumerate()
        .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
    {
        return cx.err(
            "weights.q",
            Some(q.span()),
            format!("entry {} is {v}: Q must be finite and >= 0", i + 1),
        );
    }
    if let Some((i, v)) = r
        .get_ref()
        .iter()
        .enumerate()
        .find(|(_, v)| !(v.is_finite() && **v > 0.0))
    {
        return cx.err(
            "weights.r",
            Some(r.span()),
            format!("entry {} is {v}: R must be finite and > 0", i + 1),
        );
    }
    Ok((q.get_ref().clone(), r.get_ref().clone()))
}

/// The tick period, the commands per tick, and the waypoints they came from (if any).
pub(super) type Trajectory = (f64, Vec<Vec<f64>>, Option<(Vec<Vec<f64>>, usize, Profile)>);

pub(super) fn parse_trajectory(
    cx: &Ctx<'_>,
    t: &TrajectorySpec,
    n: usize,
    dir: &Path,
) -> Result<Trajectory, ScenarioError> {
    let dt = *t.dt.get_ref();
    if !(dt.is_finite() && dt > 0.0) {
        return cx.err("trajectory.dt", Some(t.dt.span()), format!("{dt} must be > 0 (s)"));
    }
    let profile = t.profile.as_ref().map_or(Profile::Bell, |p| p.get_ref().profile());
    match (&t.waypoints, &t.csv) {
        (Some(_), Some(c)) => cx.err(
            "trajectory.csv",
            Some(c.span()),
            "give either `waypoints` or `csv`, not both",
        ),
        (None, None) => cx.err(
            "trajectory",
            Some(t.dt.span()),
            "needs `waypoints` (with `segment_duration`) or `csv`",
        ),
        (Some(w), None) => {
            let pts = w.get_ref();
            if pts.len() < 2 {
                return cx.err("trajectory.waypoints", Some(w.span()), "needs at least two waypoints");
            }
            if let Some((k, p)) = pts.iter().enumerate().find(|(_, p)| p.len() != n) {
                return cx.err(
                    "trajectory.waypoints",
                    Some(w.span()),
                    format!("waypoint {} has {} entries, expected {n}", k + 1, p.len()),
                );
            }
            if pts.iter().flatten().any(|v| !v.is_finite()) {
                return cx.err("trajectory.waypoints", Some(w.span()), "entries must be finite");
            }
            let Some(seg) = &t.segment_duration else {
                return cx.err(
                    "trajectory.segment_duration",
                    Some(w.span()),
                    "is required with `waypoints` (s per segment)",
                );
            };
            let d = *seg.get_ref();
            let ticks = (d / dt).round();
            if !(d.is_finite() && d > 0.0) || ticks < 1.0 || (ticks * dt - d).abs() > 1e-9 * d.max(1.0) {
                return cx.err(
                    "trajectory.segment_duration",
                    Some(seg.span()),
                    format!("{d} must be > 0 and a whole number of dt = {dt}"),
                );
            }
            if ticks * (pts.len() - 1) as f64 > MAX_TICKS as f64 {
                return cx.err(
                    "trajectory.segment_duration",
                    Some(seg.span()),
                    format!(
                        "{d} s per segment over {} segments is more than {MAX_TICKS} ticks of dt = {dt}",
                        pts.len() - 1
                    ),
                );
            }
            let ticks = ticks as usize;
            let path = along(pts, ticks, profile, |v| DVector::from_vec(v.to_vec()))
                .into_iter()
                .map(|v| v.iter().copied().collect())
                .collect();
            Ok((dt, path, Some((pts.clone(), ticks, profile))))
        }
        (None, Some(c)) => {
            let file = dir.join(c.get_ref());
            let mut rdr = csv::ReaderBuilder::new()
                .has_headers(true)
                .from_path(&file)
                .map_err(|e| ScenarioError {
                    file: cx.file.clone(),
                    line: Some(cx.line_of(c.span())),
                    key: Some("trajectory.csv".into()),
                    message: format!("{}: {e}", file.display()),
                })?;
            let mut path = Vec::new();
            for (k, rec) in rdr.records().enumerate() {
                let rec = rec.map_err(|e| ScenarioError {
                    file: file.display().to_string(),
                    line: Some(k + 2),
                    key: None,
                    message: e.to_string(),
                })?;
                let row: Result<Vec<f64>, _> = rec.iter().map(|f| f.trim().parse::<f64>()).collect();
                let row = row.map_err(|e| ScenarioError {
                    file: file.display().to_string(),
                    line: Some(k + 2),
                    key: None,
                    message: e.to_string(),
                })?;
                if row.len() != n || row.iter().any(|v| !v.is_finite()) {
                    return Err(ScenarioError {
                        file: file.display().to_string(),
                        line: Some(k + 2),
                        key: None,
                        message: format!("expected {n} finite numbers, got {}", row.len()),
                    });
                }
                path.push(row);
                if path.len() > MAX_TICKS {
                    return cx.err(
                        "trajectory.csv",
                        Some(c.span()),
                        format!("{}: more than {MAX_TICKS} rows (ticks)", file.display()),
                    );
                }
            }
            if path.len() < 2 {
                return cx.err(
                    "trajectory.csv",
                    Some(c.span()),
                    "the CSV needs at least two rows of commands",
                );
            }
            Ok((dt, path, None))
        }
    }
}

/// The tick period, the start and the preferred posture (chain units), one tool pose per tick.
pub(super) type PoseTrajectory = (f64, DVector<f64>, DVector<f64>, Vec<nalgebra::Matrix4<f64>>);

/// The tool-line trajectory of a `urdf` plant.
pub(super) fn parse_pose_trajectory(
    cx: &Ctx<'_>,
    t: &TrajectorySpec,
    chain: &UrdfChain,
) -> Result<PoseTrajectory, ScenarioError> {
    let n = chain.dof();
    let dt = *t.dt.get_ref();
    if !(dt.is_finite() && dt > 0.0) {
        return cx.err("trajectory.dt", Some(t.dt.span()), format!("{dt} must be > 0 (s)"));
    }
    cx.absent(
        "trajectory",
        &[
            ("waypoints", span_of(&t.waypoints)),
            ("segment_duration", span_of(&t.segment_duration)),
            ("csv", span_of(&t.csv)),
        ],
        "a `urdf` plant follows a tool line (`start`, `line`, `duration`)",
    )?;
    let profile = t.profile.as_ref().map_or(Profile::Bell, |p| p.get_ref().profile());
    let (Some(start), Some(line), Some(duration)) = (&t.start, &t.line, &t.duration) else {
        return cx.err(
            "trajectory",
            Some(t.dt.span()),
            "a `urdf` plant needs `start` (one value per joint), `line` ([dx, dy, dz] in m) and `duration` (s)",
        );
    };
    cx.len("trajectory.start", start, n)?;
    cx.finite("trajectory.start", start)?;
    if line.get_ref().len() != 3 {
        return cx.err("trajectory.line", Some(line.span()), "must be [dx, dy, dz] (m)");
    }
    cx.finite("trajectory.line", line)?;
    let d = *duration.get_ref();
    let ticks = (d / dt).round();
    if !(d.is_finite() && d > 0.0) || ticks < 1.0 || ticks > MAX_TICKS as f64 {
        return cx.err(
            "trajectory.duration",
            Some(duration.span()),
            format!("{d} must be > 0 and at most {MAX_TICKS} ticks of dt = {dt}"),
        );
    }
    let si = |v: &[f64]| DVector::from_iterator(n, v.iter().zip(chain.joints()).map(|(x, j)| to_unit(j, *x, true)));
    let start = si(start.get_ref());
    let posture = match &t.posture {
        Some(p) => {
            cx.len("trajectory.posture", p, n)?;
            cx.finite("trajectory.posture", p)?;
            si(p.get_ref())
        }
        None => start.clone(),
    };
    let from = chain.forward_kinematics(start.as_slice()).map_err(|e| ScenarioError {
        file: cx.file.clone(),
        line: None,
        key: Some("trajectory.start".into()),
        message: e.to_string(),
    })?;
    let l = line.get_ref();
    let poses = windup_sim::pose::line_path(&from, &Vector3::new(l[0], l[1], l[2]), ticks as usize, profile);
    Ok((dt, start, posture, poses))
}

/// Interpolate `waypoints` segment by segment (`ticks` per segment, consecutive segments share
/// their joining waypoint), after mapping each waypoint with `to`.
pub(super) fn along<V>(waypoints: &[Vec<f64>], ticks: usize, profile: Profile, to: impl Fn(&[f64]) -> V) -> Vec<V>
where
    V: InterpolateVector,
{
    let mut path = Vec::new();
    for (k, pair) in waypoints.windows(2).enumerate() {
        let seg = V::interpolate(&to(&pair[0]), &to(&pair[1]), ticks, profile);
        path.extend(seg.into_iter().skip(usize::from(k > 0)));
    }
    path
}

/// The two vector types paths are built in: degrees-as-given (dynamic) and radians (arm).
pub(super) trait InterpolateVector: Sized {
    fn interpolate(a: &Self, b: &Self, ticks: usize, profile: Profile) -> Vec<Self>;
}

impl InterpolateVector for DVector<f64> {
    fn interpolate(a: &Self, b: &Self, ticks: usize, profile: Profile) -> Vec<Self> {
        interpolate(a, b, ticks, profile)
    }
}

impl InterpolateVector for Joints {
    fn interpolate(a: &Self, b: &Self, ticks: usize, profile: Profile) -> Vec<Self> {
        interpolate(a, b, ticks, profile)
    }
}

pub(super) fn parse_obstacle(
    cx: &Ctx<'_>,
    k: usize,
    table: &crate::spec::SpannedTable,
    plant: &Plant,
    n: usize,
) -> Result<Obstacle, ScenarioError> {
    let key = format!("obstacles[{k}]");
    let (spec, kind_span) = ObstacleSpec::from_table(cx, k, table)?;
    if let Plant::Urdf { .. } = plant {
        return cx.err(
            &key,
            Some(kind_span),
            "obstacles are not supported on `urdf` plants yet",
        );
    }
    match spec {
        ObstacleSpec::JointInterval {
            joint: j,
            lower: lo,
            upper: hi,
        } => {
            if *j.get_ref() == 0 || *j.get_ref() > n {
                return cx.err(
                    &format!("{key}.joint"),
                    Some(j.span()),
                    format!("{} is not an actuator 1..={n}", j.get_ref()),
                );
            }
            if !(lo.get_ref().is_finite() && hi.get_ref().is_finite()) || lo.get_ref() >= hi.get_ref() {
                return cx.err(
                    &format!("{key}.lower"),
                    Some(lo.span()),
                    format!("lower {} must be < upper {}", lo.get_ref(), hi.get_ref()),
                );
            }
            Ok(Obstacle::Interval {
                joint: j.get_ref() - 1,
                lower: *lo.get_ref(),
                upper: *hi.get_ref(),
            })
        }
        ObstacleSpec::HalfSpace {
            point,
            normal: nv,
            offset: off,
            margin,
        } => {
            let Plant::Arm { arm, .. } = plant else {
                return cx.err(
                    &format!("{key}.kind"),
                    Some(kind_span),
                    "a half-space keep-out needs an arm plant",
                );
            };
            let frame = match point.get_ref() {
                ArmPoint::Gripper => 6,
                ArmPoint::Wrist => 4,
            };
            if nv.get_ref().len() != 3
                || nv.get_ref().iter().all(|v| *v == 0.0)
                || nv.get_ref().iter().any(|v| !v.is_finite())
            {
                return cx.err(
                    &format!("{key}.normal"),
                    Some(nv.span()),
                    "must be three finite numbers, not all zero",
                );
            }
            if !off.get_ref().is_finite() {
                return cx.err(&format!("{key}.offset"), Some(off.span()), "must be finite");
            }
            let m = margin.as_ref().map_or(0.0, |m| *m.get_ref());
            if !(m.is_finite() && m >= 0.0) {
                return cx.err(
                    &format!("{key}.margin"),
                    margin.as_ref().map(|m| m.span()),
                    format!("{m} must be >= 0"),
                );
            }
            let v = nv.get_ref();
            let normal = Vector3::new(v[0], v[1], v[2]);
            // The limiter's own constructor has the last word (a normal of 1e308 is finite, its
            // length is not).
            if let Err(e) = WorkspaceKeepOut::new((**arm).clone(), frame, normal, *off.get_ref(), m) {
                return cx.err(&format!("{key}.normal"), Some(nv.span()), e.to_string());
            }
            Ok(Obstacle::HalfSpace {
                frame,
                normal,
                offset: *off.get_ref(),
                margin: m,
            })
        }
    }
}

/// An output name and the rows it stands for.
type OutputRows = (&'static str, Vec<usize>);

/// The output names of a plant and the rows they stand for, and its default levels.
fn output_names(plant: &Plant) -> (Vec<OutputRows>, Option<Vec<Vec<usize>>>) {
    let arm = || {
        (
            vec![
                ("position", vec![0, 1, 2]),
                ("orientation", vec![3, 4, 5]),
                ("x", vec![0]),
                ("y", vec![1]),
                ("z", vec![2]),
            ],
            Some(vec![vec![0, 1, 2], vec![3, 4, 5]]),
        )
    };
    match plant {
        Plant::Arm { .. } | Plant::Urdf { .. } => arm(),
        // The hexacopter's rows: collective thrust T, then the roll, pitch and yaw torques.
        Plant::Linear {
            kind: PlantKind::Hexacopter,
            ..
        } => (
            vec![
                ("thrust", vec![0]),
                ("roll", vec![1]),
                ("pitch", vec![2]),
                ("yaw", vec![3]),
            ],
            Some(vec![vec![1, 2], vec![0], vec![3]]),
        ),
        // PX4's order: roll, pitch, yaw torque, x, y, z force; thrust is the z force. The
        // default is PX4's: roll and pitch, then thrust, then yaw (x, y with it).
        Plant::Linear {
            kind: PlantKind::Multirotor,
            ..
        } => (
            vec![
                ("roll", vec![0]),
                ("pitch", vec![1]),
                ("yaw", vec![2]),
                ("x", vec![3]),
                ("y", vec![4]),
                ("z", vec![5]),
                ("thrust", vec![5]),
            ],
            Some(vec![vec![0, 1], vec![5], vec![2, 3, 4]]),
        ),
        Plant::Linear { .. } => (Vec::new(), None),
    }
}

/// `[solver] levels` (with `method = "prioritized"`) as row masks: names or rows, each output in
/// one level, the outputs no level names joining the last level.
fn parse_levels(
    cx: &Ctx<'_>,
    solver: &SolverSpec,
    plant: &Plant,
) -> Result<Option<windup_sim::LevelMasks>, ScenarioError> {
    let prioritized = solver
        .method
        .as_ref()
        .is_some_and(|m| *m.get_ref() == MethodName::Prioritized);
    let m = match plant {
        Plant::Arm { .. } | Plant::Urdf { .. } => 6,
        Plant::Linear { plant, .. } => plant.matrix().nrows(),
    };
    let span = solver.levels.as_ref().map(|l| l.span());
    let Some(given) = solver.levels.as_ref() else {
        if !prioritized {
            return Ok(None);
        }
        let (_, default) = output_names(plant);
        let Some(rows) = default else {
            return cx.err(
                "solver.levels",
                span_of(&solver.method),
                "is required for `method = \"prioritized\"` on a linear plant (0-based rows)",
            );
        };
        let levels: Vec<windup_core::Level> = rows.into_iter().map(windup_core::Level::new).collect();
        return Ok(windup_sim::LevelMasks::new(&levels));
    };
    if !prioritized {
        return cx.err("solver.levels", span, "is only used with `method = \"prioritized\"`");
    }
    let (names, _) = output_names(plant);
    let mut owner: Vec<Option<usize>> = vec![None; m];
    let mut levels = Vec::new();
    for (k, level) in given.get_ref().iter().enumerate() {
        let (outputs, scale) = match level {
            LevelToml::Outputs(o) => (o, false),
            LevelToml::Table { outputs, scale } => (outputs, *scale),
        };
        if outputs.is_empty() {
            return cx.err("solver.levels", span.clone(), format!("level {k} names no outputs"));
        }
        let mut rows = Vec::new();
        for o in outputs {
            let these = match o {
                OutputName::Row(r) if *r < m => vec![*r],
                OutputName::Row(r) => {
                    return cx.err(
                        "solver.levels",
                        span.clone(),
                        format!("row {r} is not an output 0..{m}"),
                    )
                }
                OutputName::Name(name) => match names.iter().find(|(n, _)| n == name) {
                    Some((_, rows)) => rows.clone(),
                    None => {
                        let known: Vec<&str> = names.iter().map(|(n, _)| *n).collect();
                        return cx.err(
                            "solver.levels",
                            span.clone(),
                            format!("unknown output `{name}`; this plant has {}", known.join(", ")),
                        );
                    }
                },
            };
            for r in these {
                if let Some(first) = owner[r] {
                    return cx.err(
                        "solver.levels",
                        span.clone(),
                        format!("output row {r} is in levels {first} and {k}"),
                    );
                }
                owner[r] = Some(k);
                rows.push(r);
            }
        }
        levels.push(windup_core::Level::new(rows).with_scale(scale));
    }
    if let Some(last) = levels.pop() {
        let mut rows = last.rows().to_vec();
        rows.extend((0..m).filter(|&r| owner[r].is_none()));
        levels.push(windup_core::Level::new(rows).with_scale(last.is_scaled()));
    }
    match windup_sim::LevelMasks::new(&levels) {
        Some(masks) => Ok(Some(masks)),
        None => cx.err(
            "solver.levels",
            span,
            format!(
                "at most {} levels of at most {} outputs",
                windup_sim::LevelMasks::MAX_LEVELS,
                windup_sim::LevelMasks::MAX_OUTPUTS
            ),
        ),
    }
}
