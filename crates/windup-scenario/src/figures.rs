//! The figures of a run: the paper's Figures 3–14 of a reproduction (and an arm scenario's),
//! a linear plant's, a URDF arm's. Labels, units and legends come from the run: the allocator
//! of the compensated case, the plant's length unit, time in seconds, the joint limits drawn as
//! bands, a log scale where the cases differ by orders of magnitude, every case of the run.

use windup_plot::{Band, Figure, LineKind, Panel, Path3d, Series};
use windup_sim::paper::{Example, RefinedRow, Reproduction, Row};
use windup_sim::Compensation;

const IDEAL: usize = 0;
const COMPENSATED: usize = 1;
const UNCOMPENSATED: usize = 2;
const REFINED: usize = 3;
const EXTRA: usize = 4;
const REFINED_NAME: &str = "refined (exact + Gauss–Newton on the forward kinematics)";
const UNCOMPENSATED_NAME: &str = "saturated, uncompensated";

/// Curves whose peaks differ by more than this get a log scale.
const DECADES: f64 = 100.0;

/// What a run's figures name: its compensated case's allocator and the plant's length unit.
#[derive(Debug, Clone)]
pub struct Labels {
    /// The compensated case's legend, e.g. `compensated (Windup Feedback)`.
    pub compensated: String,
    /// The unit of lengths (`in` for the paper's arm, `m` for the PUMA 560 and URDF arms).
    pub length_unit: &'static str,
}

impl Labels {
    /// The labels of a run compensated by `c`, lengths in `length_unit`.
    pub fn new(c: &Compensation, length_unit: &'static str) -> Self {
        Self {
            compensated: format!("compensated ({})", c.title()),
            length_unit,
        }
    }
}

/// A case beyond the reproduction's own (the receding-horizon case), one entry per row of the
/// reproduction: joint commands (degrees), gripper position and position error (the length
/// unit), approach error (degrees).
#[derive(Debug, Clone)]
pub struct ExtraCase {
    /// Its legend.
    pub name: String,
    /// Joint commands, degrees.
    pub q_deg: Vec<[f64; 6]>,
    /// Gripper positions.
    pub xyz: Vec<[f64; 3]>,
    /// Position errors.
    pub position_error: Vec<f64>,
    /// Approach errors, degrees.
    pub approach_error_deg: Vec<f64>,
}

fn series(name: &str, color: usize, kind: LineKind, points: Vec<(f64, f64)>) -> Series {
    Series {
        name: name.to_string(),
        points,
        color,
        kind,
    }
}

/// A panel whose y axis turns logarithmic when its curves differ by orders of magnitude.
fn panel(title: String, x_label: &str, y_label: String, series: Vec<Series>, bands: Vec<Band>) -> Panel {
    let mut p = Panel {
        title,
        x_label: x_label.into(),
        y_label,
        series,
        log_y: false,
        bands,
    };
    p.log_y = p.bands.is_empty() && p.spans_decades(DECADES);
    p
}

const TIME: &str = "time (s)";

/// The ideal, compensated and uncompensated lines of `f(row, case)`, the refined one
/// (`refined(row)`) when the rows have it, and the extra cases' (`extra(case, row index)`).
fn cases(
    rows: &[Row],
    labels: &Labels,
    f: impl Fn(&Row, usize) -> f64,
    refined: impl Fn(&RefinedRow) -> f64,
    extras: &[ExtraCase],
    extra: impl Fn(&ExtraCase, usize) -> f64,
) -> Vec<Series> {
    let pts = |c: usize| rows.iter().map(|r| (r.time_s, f(r, c))).collect::<Vec<_>>();
    let mut out = vec![
        series("ideal", IDEAL, LineKind::Solid, pts(0)),
        series(&labels.compensated, COMPENSATED, LineKind::Solid, pts(1)),
        series(UNCOMPENSATED_NAME, UNCOMPENSATED, LineKind::Dashed, pts(2)),
    ];
    out.extend(refined_series(rows, refined));
    out.extend(extra_series(rows, extras, extra));
    out
}

/// The refined line of `f`, if the rows have a refined case.
fn refined_series(rows: &[Row], f: impl Fn(&RefinedRow) -> f64) -> Option<Series> {
    let pts: Option<Vec<(f64, f64)>> = rows
        .iter()
        .map(|r| r.refined.as_ref().map(|x| (r.time_s, f(x))))
        .collect();
    pts.filter(|p| !p.is_empty())
        .map(|p| series(REFINED_NAME, REFINED, LineKind::Marked, p))
}

/// The extra cases' lines of `f(case, row index)`.
fn extra_series(rows: &[Row], extras: &[ExtraCase], f: impl Fn(&ExtraCase, usize) -> f64) -> Vec<Series> {
    extras
        .iter()
        .enumerate()
        .map(|(k, e)| {
            let ticks = e.q_deg.len();
            let pts = rows
                .iter()
                .take(ticks)
                .enumerate()
                .map(|(i, r)| (r.time_s, f(e, i)))
                .collect();
            series(&e.name, EXTRA + k, LineKind::Solid, pts)
        })
        .collect()
}

fn single(title: String, y_label: String, series: Vec<Series>) -> Figure {
    Figure {
        title,
        grid: (1, 1),
        panels: vec![panel(String::new(), TIME, y_label, series, Vec::new())],
        size: (1000, 650),
    }
}

/// One figure of a reproduction, ready to write.
pub enum Fig {
    /// A grid of 2-D panels.
    Plot(Figure),
    /// A 3-D path.
    Path(Path3d),
}

impl Fig {
    /// Render into `dir` as `<stem>.png` (and whatever else the figure type writes).
    pub fn write(&self, dir: &std::path::Path, stem: &str) -> Result<(), crate::RunError> {
        match self {
            Fig::Plot(f) => f.write(dir, stem),
            Fig::Path(p) => p.write(dir, stem),
        }
        .map_err(|e| crate::RunError::Plot {
            figure: stem.to_string(),
            message: e.to_string(),
        })
    }
}

/// The six figures of one example with their file stems (`fig03` … `fig08` for the rate-limit
/// example, `fig09` … `fig14` for the position-limit one, names by role for a scenario), in the
/// paper's order; `extras` adds cases (one entry per row each).
pub fn figures(rep: &Reproduction, rows: &[Row], labels: &Labels, extras: &[ExtraCase]) -> Vec<(String, Fig)> {
    // Paper examples get the paper's figure numbers; scenarios get names by role.
    let (first, what) = match rep.example {
        Some(Example::RateLimit) => (Some(3), "rate-limited example".to_string()),
        Some(Example::PositionLimit) => (Some(9), "position-limited example".to_string()),
        None => (None, rep.name.clone()),
    };
    const ROLES: [&str; 6] = [
        "path3d",
        "position",
        "supplemental",
        "joints",
        "position-error",
        "approach-error",
    ];
    let unit = labels.length_unit;
    let mut out = Vec::new();
    let stem = |k: usize| match first {
        Some(f) => format!("fig{:02}", f + k),
        None => ROLES[k].to_string(),
    };
    let fig_no = |k: usize| match first {
        Some(f) => format!("Fig. {}: ", f + k),
        None => String::new(),
    };

    let path = |c: usize| rows.iter().map(|r| r.xyz[c]).collect::<Vec<_>>();
    let mut paths = vec![
        ("ideal".into(), IDEAL, path(0)),
        (labels.compensated.clone(), COMPENSATED, path(1)),
        (UNCOMPENSATED_NAME.into(), UNCOMPENSATED, path(2)),
    ];
    if let Some(refined) = rows
        .iter()
        .map(|r| r.refined.map(|x| x.xyz))
        .collect::<Option<Vec<_>>>()
    {
        paths.push((REFINED_NAME.into(), REFINED, refined));
    }
    for (k, e) in extras.iter().enumerate() {
        paths.push((e.name.clone(), EXTRA + k, e.xyz.clone()));
    }
    out.push((
        stem(0),
        Fig::Path(Path3d {
            title: format!("{}gripper path in 3-D with projections, {what}", fig_no(0)),
            labels: [format!("x ({unit})"), format!("y ({unit})"), format!("z ({unit})")],
            series: paths,
            size: (1000, 800),
        }),
    ));

    let axis_panel = |a: usize, name: &str| {
        panel(
            format!("gripper {name}"),
            TIME,
            format!("{name} ({unit})"),
            cases(
                rows,
                labels,
                |r, c| r.xyz[c][a],
                |x| x.xyz[a],
                extras,
                |e, i| e.xyz[i][a],
            ),
            Vec::new(),
        )
    };
    out.push((
        stem(1),
        Fig::Plot(Figure {
            title: format!("{}gripper position vs time, {what}", fig_no(1)),
            grid: (3, 1),
            panels: vec![axis_panel(0, "x"), axis_panel(1, "y"), axis_panel(2, "z")],
            size: (1000, 1000),
        }),
    ));

    // What the compensation adds over plain clipping along the run. Per tick, q* = u − clamp(q)
    // (the CSV's qstar columns) is measured against a rate box that itself follows u, so for a
    // joint carried far from its ideal (θ4 here) it shows only the last step; the difference of
    // the two runs shows the whole supplement, as the paper's Figures 5 and 11 do.
    let qstar = (0..6)
        .map(|j| {
            series(
                &format!("joint {}", j + 1),
                if j == 0 { 6 } else { j },
                LineKind::Marked,
                rows.iter()
                    .map(|r| (r.time_s, r.compensated_q[j] - r.uncompensated_q[j]))
                    .collect(),
            )
        })
        .collect();
    out.push((
        stem(2),
        Fig::Plot(single(
            format!("{}supplemental commands vs time, {what}", fig_no(2)),
            "compensated − uncompensated command (deg)".into(),
            qstar,
        )),
    ));

    // The stated position range of each joint, degrees.
    let range = |j: usize| {
        rep.stated.position.as_ref().map(|(lo, hi)| Band {
            lower: Some(lo[j].to_degrees()),
            upper: Some(hi[j].to_degrees()),
        })
    };
    let joint_panel = |j: usize| {
        panel(
            format!("joint {}", j + 1),
            TIME,
            format!("θ{} command (deg)", j + 1),
            cases(
                rows,
                labels,
                |r, c| [r.ideal_q, r.compensated_q, r.uncompensated_q][c][j],
                |x| x.q[j],
                extras,
                |e, i| e.q_deg[i][j],
            ),
            range(j).into_iter().collect(),
        )
    };
    out.push((
        stem(3),
        Fig::Plot(Figure {
            title: format!(
                "{}ideal, compensated and saturated joint commands (shaded: beyond the joint's range), {what}",
                fig_no(3)
            ),
            grid: (3, 2),
            panels: (0..6).map(joint_panel).collect(),
            size: (1200, 1100),
        }),
    ));

    let pair = |f: &dyn Fn(&Row) -> (f64, f64),
                refined: &dyn Fn(&RefinedRow) -> f64,
                extra: &dyn Fn(&ExtraCase, usize) -> f64| {
        let mut v = vec![
            series(
                &labels.compensated,
                COMPENSATED,
                LineKind::Solid,
                rows.iter().map(|r| (r.time_s, f(r).0)).collect(),
            ),
            series(
                UNCOMPENSATED_NAME,
                UNCOMPENSATED,
                LineKind::Dashed,
                rows.iter().map(|r| (r.time_s, f(r).1)).collect(),
            ),
        ];
        v.extend(refined_series(rows, refined));
        v.extend(extra_series(rows, extras, extra));
        v
    };
    out.push((
        stem(4),
        Fig::Plot(single(
            format!("{}error in gripper position vs time, {what}", fig_no(4)),
            format!("position error ({unit})"),
            pair(
                &|r| (r.position_error.compensated, r.position_error.uncompensated),
                &|x| x.position_error,
                &|e, i| e.position_error[i],
            ),
        )),
    ));
    out.push((
        stem(5),
        Fig::Plot(single(
            format!("{}angle error in approach vector vs time, {what}", fig_no(5)),
            "approach error (deg)".into(),
            pair(
                &|r| (r.approach_error_deg.compensated, r.approach_error_deg.uncompensated),
                &|x| x.approach_error_deg,
                &|e, i| e.approach_error_deg[i],
            ),
        )),
    ));
    out
}

/// The name (with unit) of output `i` of a linear scenario of plant kind `kind`.
pub fn output_name(kind: &str, i: usize) -> String {
    match kind {
        "hexacopter" => [
            "collective thrust (N)",
            "roll torque τx (N·m)",
            "pitch torque τy (N·m)",
            "yaw torque τz (N·m)",
        ][i.min(3)]
        .to_string(),
        "multirotor" => [
            "roll torque (N·m)",
            "pitch torque (N·m)",
            "yaw torque (N·m)",
            "x force (N)",
            "y force (N)",
            "z force (N, up is negative)",
        ][i.min(5)]
        .to_string(),
        _ => format!("output y{}", i + 1),
    }
}

/// Wrench components vs time, one line per allocator (and the ideal), one panel per output in
/// `rows`; `dt` the tick period (s). An allocator whose line lies on an earlier one's is drawn
/// thinner on top and its legend says so.
pub fn allocator_figure(
    title: String,
    kind: &str,
    rows: &[usize],
    dt: f64,
    ideal: &[nalgebra::DVector<f64>],
    runs: &[(&str, Vec<nalgebra::DVector<f64>>)],
) -> Fig {
    let panels = rows
        .iter()
        .map(|&i| {
            let mut lines = vec![series(
                "ideal",
                IDEAL,
                LineKind::Solid,
                ideal.iter().enumerate().map(|(k, y)| (k as f64 * dt, y[i])).collect(),
            )];
            for (c, (name, ys)) in runs.iter().enumerate() {
                let line = if *name == "clip" {
                    LineKind::Dashed
                } else {
                    LineKind::Solid
                };
                lines.push(series(
                    name,
                    c + 1,
                    line,
                    ys.iter().enumerate().map(|(k, y)| (k as f64 * dt, y[i])).collect(),
                ));
            }
            Panel {
                title: output_name(kind, i),
                x_label: TIME.into(),
                y_label: output_name(kind, i),
                series: lines,
                ..Panel::default()
            }
        })
        .collect::<Vec<_>>();
    let cols = if panels.len() > 3 { 2 } else { 1 };
    Fig::Plot(Figure {
        title,
        grid: (panels.len().div_ceil(cols), cols),
        panels,
        size: (1200, 1000),
    })
}

/// Figures of a linear-plant run: outputs, actuator commands (their range shaded beyond),
/// supplements, output error.
pub fn linear_figures(run: &windup_sim::linear::LinearRun, kind: &str, labels: &Labels) -> Vec<(String, Fig)> {
    let multirotor = kind == "hexacopter" || kind == "multirotor";
    let len = run.ideal.len();
    let n = run.ideal.first().map_or(0, |r| r.command.len());
    let m = run.outputs[0].first().map_or(0, |y| y.len());
    let x = |k: usize| k as f64 * run.dt;
    let output_name = |i: usize| output_name(kind, i);
    let actuator_name = |i: usize| {
        if multirotor {
            format!("rotor {} thrust (N)", i + 1)
        } else {
            format!("actuator u{}", i + 1)
        }
    };
    // One panel per quantity, in two columns beyond three; each row `row_height` pixels tall.
    let panels_figure = |title: String, panels: Vec<Panel>, width: u32, row_height: u32| {
        let cols = if panels.len() > 3 { 2 } else { 1 };
        let rows = panels.len().div_ceil(cols);
        Fig::Plot(Figure {
            title,
            grid: (rows, cols),
            panels,
            size: (width, row_height * rows as u32 + 100),
        })
    };
    // The three cases of one quantity, `value(case, k)` with cases ideal, compensated,
    // uncompensated.
    let three = |value: &dyn Fn(usize, usize) -> f64| {
        [
            ("ideal", IDEAL, LineKind::Solid),
            (labels.compensated.as_str(), COMPENSATED, LineKind::Solid),
            (UNCOMPENSATED_NAME, UNCOMPENSATED, LineKind::Dashed),
        ]
        .into_iter()
        .enumerate()
        .map(|(case, (label, colour, line))| {
            series(label, colour, line, (0..len).map(|k| (x(k), value(case, k))).collect())
        })
        .collect::<Vec<_>>()
    };
    let mut out = Vec::new();
    let output_panels = (0..m)
        .map(|i| Panel {
            title: output_name(i),
            x_label: TIME.into(),
            y_label: output_name(i),
            series: three(&|case, k| run.outputs[case][k][i]),
            ..Panel::default()
        })
        .collect::<Vec<_>>();
    out.push((
        "outputs".to_string(),
        panels_figure(format!("{}: outputs vs time", run.name), output_panels, 1100, 300),
    ));
    let cases = [&run.ideal, &run.compensated, &run.uncompensated];
    let actuator_panels = (0..n)
        .map(|i| Panel {
            title: actuator_name(i),
            x_label: TIME.into(),
            y_label: actuator_name(i),
            series: three(&|case, k| cases[case][k].command[i]),
            bands: run
                .stated
                .position
                .iter()
                .map(|(lo, hi)| Band {
                    lower: Some(lo[i]),
                    upper: Some(hi[i]),
                })
                .collect(),
            ..Panel::default()
        })
        .collect::<Vec<_>>();
    out.push((
        "commands".to_string(),
        panels_figure(
            format!("{}: actuator commands vs time (shaded: beyond the range)", run.name),
            actuator_panels,
            1200,
            280,
        ),
    ));
    let supplement = (0..n)
        .map(|i| {
            series(
                &actuator_name(i),
                if i == 0 { 6 } else { i },
                LineKind::Marked,
                (0..len)
                    .map(|k| (x(k), run.compensated[k].command[i] - run.uncompensated[k].command[i]))
                    .collect(),
            )
        })
        .collect();
    out.push((
        "supplemental".to_string(),
        Fig::Plot(single(
            format!("{}: supplemental commands vs time", run.name),
            "compensated − uncompensated command".into(),
            supplement,
        )),
    ));
    let err = |case: usize| {
        (0..len)
            .map(|k| {
                let e = &run.outputs[0][k] - &run.outputs[case][k];
                (x(k), e.component_mul(&run.output_weights.map(f64::sqrt)).norm())
            })
            .collect::<Vec<_>>()
    };
    out.push((
        "output-error".to_string(),
        Fig::Plot(single(
            format!("{}: output error vs time", run.name),
            "‖√Q (y_ideal − y)‖".into(),
            vec![
                series(&labels.compensated, COMPENSATED, LineKind::Solid, err(1)),
                series(UNCOMPENSATED_NAME, UNCOMPENSATED, LineKind::Dashed, err(2)),
            ],
        )),
    ));
    out
}

/// Figures of a URDF arm run: the tool's position and orientation errors per case (log scale
/// where they differ by orders of magnitude), and every joint's command (degrees; metres for
/// prismatic joints) in the ideal, compensated and uncompensated cases, with the joint's range
/// (`limits`, chain units) shaded beyond.
pub fn pose_figures(
    run: &windup_sim::pose::PoseRun,
    labels: &Labels,
    limits: Option<(&[f64], &[f64])>,
) -> Vec<(String, Fig)> {
    use windup_sim::pose::pose_distance;
    let mut cases = vec![
        (
            labels.compensated.as_str(),
            COMPENSATED,
            LineKind::Solid,
            &run.compensated,
        ),
        (UNCOMPENSATED_NAME, UNCOMPENSATED, LineKind::Dashed, &run.uncompensated),
    ];
    if let Some(r) = &run.refined {
        cases.push(("refined (exact + Gauss–Newton)", REFINED, LineKind::Marked, r));
    }
    let t = |k: usize| (k + 1) as f64 * run.dt;
    let error = |which: fn((f64, f64)) -> f64, scale: f64| {
        cases
            .iter()
            .map(|(name, colour, kind, c)| {
                let pts = c
                    .poses
                    .iter()
                    .zip(&run.ideal.poses)
                    .enumerate()
                    .map(|(k, (a, b))| (t(k), scale * which(pose_distance(a, b))))
                    .collect();
                series(name, *colour, *kind, pts)
            })
            .collect::<Vec<_>>()
    };
    let errors = Figure {
        title: format!("{}: tool error against the ideal path", run.name),
        grid: (2, 1),
        panels: vec![
            panel(
                "position".into(),
                TIME,
                "position error (mm)".into(),
                error(|d| d.0, 1e3),
                Vec::new(),
            ),
            panel(
                "orientation".into(),
                TIME,
                "orientation error (deg)".into(),
                error(|d| d.1, 1.0),
                Vec::new(),
            ),
        ],
        size: (1000, 900),
    };
    let n = run.joints.len();
    let unit = |i: usize, v: f64| if run.prismatic[i] { v } else { v.to_degrees() };
    let joint_panels = (0..n)
        .map(|i| Panel {
            title: run.joints[i].clone(),
            x_label: TIME.into(),
            y_label: if run.prismatic[i] { "m".into() } else { "deg".into() },
            series: [
                ("ideal", IDEAL, LineKind::Solid, &run.ideal),
                (
                    labels.compensated.as_str(),
                    COMPENSATED,
                    LineKind::Solid,
                    &run.compensated,
                ),
                (UNCOMPENSATED_NAME, UNCOMPENSATED, LineKind::Dashed, &run.uncompensated),
            ]
            .into_iter()
            .map(|(name, colour, kind, c)| {
                let pts = c
                    .records
                    .iter()
                    .enumerate()
                    .map(|(k, r)| (t(k), unit(i, r.command[i])))
                    .collect();
                series(name, colour, kind, pts)
            })
            .collect(),
            bands: limits
                .iter()
                .map(|(lo, hi)| Band {
                    lower: Some(unit(i, lo[i])).filter(|v| v.is_finite()),
                    upper: Some(unit(i, hi[i])).filter(|v| v.is_finite()),
                })
                .collect(),
            ..Panel::default()
        })
        .collect::<Vec<_>>();
    let rows = n.div_ceil(2);
    let joints = Figure {
        title: format!("{}: joint commands (shaded: beyond the joint's range)", run.name),
        grid: (rows, 2),
        panels: joint_panels,
        size: (1100, 280 * rows as u32 + 100),
    };
    vec![
        ("errors".into(), Fig::Plot(errors)),
        ("joints".into(), Fig::Plot(joints)),
    ]
}
