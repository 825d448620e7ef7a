//! `windup reproduce`: both worked examples of the paper, as CSV, figures and a summary.

use std::fmt::Write as _;
use std::fs;
use std::path::Path;

use serde::Serialize;
use windup_arm::SerialArm;
use windup_core::{ActiveSetSettings, WindupSettings};
use windup_sim::paper::{
    fk_check, reproduce, Example, ExampleSummary, FkCheck, PaperSettings, RefinedSummary, Reproduction,
};
use windup_sim::Compensation;

use windup_scenario::figures::{figures, Labels};
use windup_scenario::{write_table, RunError};

#[derive(Serialize)]
struct Settings {
    profile: &'static str,
    linearization: String,
    order: String,
    samples: usize,
    dt_s: f64,
    weights: &'static str,
}

#[derive(Serialize)]
struct Summary {
    settings: Settings,
    fk_check: Vec<FkCheck>,
    examples: Vec<ExampleSummary>,
    /// The same examples with the exact allocator in place of the paper's scheme.
    exact_allocator: Vec<ExactBeside>,
    /// With `--refine N`: the refined case with the paper's scheme as the first allocator, to
    /// show what its linearisation left on the table (the `refined` of each example uses the
    /// exact allocator).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    refined_with_paper_scheme: Vec<NamedRefined>,
}

#[derive(Serialize)]
struct NamedRefined {
    name: String,
    #[serde(flatten)]
    refined: RefinedSummary,
}

/// One example run with [`windup_core::ActiveSetWls`], beside the paper's scheme.
#[derive(Serialize)]
struct ExactBeside {
    name: String,
    /// Max gripper position error, inches: exact allocator, then the paper's scheme.
    max_position_error_in: [f64; 2],
    /// Final gripper position error, inches: exact, paper's scheme.
    final_position_error_in: [f64; 2],
    /// Max approach-vector error, degrees: exact, paper's scheme.
    max_approach_error_deg: [f64; 2],
    admissible: bool,
    saturated_ticks: usize,
    /// Active-set iterations per saturated tick (warm start from the previous tick).
    mean_iterations_per_saturated_tick: f64,
}

impl ExactBeside {
    fn new(exact: &Reproduction, paper: &ExampleSummary) -> Self {
        let e = exact.summary();
        let saturated: Vec<usize> = exact
            .compensated
            .iter()
            .filter(|r| !r.saturations.is_empty())
            .map(|r| r.iterations)
            .collect();
        Self {
            name: e.name.clone(),
            max_position_error_in: [e.max_position_error.compensated, paper.max_position_error.compensated],
            final_position_error_in: [
                e.final_position_error.compensated,
                paper.final_position_error.compensated,
            ],
            max_approach_error_deg: [
                e.max_approach_error_deg.compensated,
                paper.max_approach_error_deg.compensated,
            ],
            admissible: e.admissible,
            saturated_ticks: saturated.len(),
            mean_iterations_per_saturated_tick: saturated.iter().sum::<usize>() as f64 / saturated.len().max(1) as f64,
        }
    }
}

/// Run both examples and write everything into `out`.
pub fn run(out: &Path, settings: &PaperSettings, with_figures: bool) -> Result<(), RunError> {
    fs::create_dir_all(out).map_err(|e| RunError::io(out, e))?;
    let failed = |ex: Example| {
        move |source| RunError::Tick {
            scenario: ex.name().to_string(),
            source,
        }
    };
    let arm = SerialArm::elbow();
    let mut summaries = Vec::new();
    let mut exact_beside = Vec::new();
    let mut refined_with_paper_scheme = Vec::new();
    for ex in Example::ALL {
        let rep = reproduce(&arm, ex, settings).map_err(failed(ex))?;
        let rows = rep.rows();
        write_table(
            &out.join(format!("{}.csv", ex.name())),
            &windup_sim::paper::table(&rows),
        )?;
        if with_figures {
            let labels = Labels::new(&settings.compensation, "in");
            for (stem, fig) in figures(&rep, &rows, &labels, &[]) {
                fig.write(out, &stem)?;
            }
        }
        let summary = rep.summary();
        let exact_settings = PaperSettings {
            compensation: Compensation::ActiveSet(ActiveSetSettings::default()),
            refine: None,
            ..*settings
        };
        if let Some((_, refine)) = settings.refine {
            let paper_first = PaperSettings {
                refine: Some((Compensation::Windup(WindupSettings::default()), refine)),
                ..*settings
            };
            let rep = reproduce(&arm, ex, &paper_first).map_err(failed(ex))?;
            if let Some(refined) = rep.refined_summary() {
                refined_with_paper_scheme.push(NamedRefined {
                    name: ex.name().to_string(),
                    refined,
                });
            }
        }
        let exact = reproduce(&arm, ex, &exact_settings).map_err(failed(ex))?;
        exact_beside.push(ExactBeside::new(&exact, &summary));
        summaries.push(summary);
    }
    let summary = Summary {
        settings: Settings {
            profile: settings.profile.name(),
            linearization: format!("{:?}", settings.linearization).to_lowercase(),
            order: match settings.compensation {
                Compensation::Windup(w) => w.order().name().to_string(),
                Compensation::ActiveSet(_) => "none (exact)".into(),
                Compensation::Prioritized(..) => "none (exact, prioritised)".into(),
            },
            samples: settings.intervals + 1,
            dt_s: settings.duration / settings.intervals.max(1) as f64,
            weights: "Q = diag(100,100,100,1,1,1), R = 10 I (J in inches and radians per radian)",
        },
        fk_check: fk_check(&arm),
        examples: summaries,
        exact_allocator: exact_beside,
        refined_with_paper_scheme,
    };
    let p = out.join("summary.json");
    let json = serde_json::to_string_pretty(&summary).map_err(|e| RunError::Encode {
        path: p.display().to_string(),
        message: e.to_string(),
    })?;
    fs::write(&p, json + "\n").map_err(|e| RunError::io(&p, e))?;
    let p = out.join("summary.md");
    fs::write(&p, markdown(&summary)).map_err(|e| RunError::io(&p, e))?;
    crate::say(&short_report(&summary, out, with_figures));
    Ok(())
}

fn spans(s: &ExampleSummary) -> String {
    if s.saturations.is_empty() {
        return "none".into();
    }
    s.saturations
        .iter()
        .map(|x| {
            format!(
                "q{} {} samples {}–{} ({} ticks)",
                x.joint, x.kind, x.first_sample, x.last_sample, x.samples
            )
        })
        .collect::<Vec<_>>()
        .join("; ")
}

fn markdown(s: &Summary) -> String {
    let mut m = String::new();
    let _ = writeln!(m, "# Reproduction of NASA TM-107330\n");
    let _ = writeln!(
        m,
        "Profile `{}`, J evaluated at the `{}` command, order `{}`, {} samples at dt = {} s; {}.\n",
        s.settings.profile,
        s.settings.linearization,
        s.settings.order,
        s.settings.samples,
        s.settings.dt_s,
        s.settings.weights
    );
    let _ = writeln!(m, "## Forward kinematics against the printed T matrices\n");
    let _ = writeln!(
        m,
        "| example | pose | joint angles (deg) | max abs diff |\n|---|---|---|---|"
    );
    for c in &s.fk_check {
        let _ = writeln!(
            m,
            "| {} | {} | {:?} | {:.4} |",
            c.example, c.pose, c.angles_deg, c.max_abs_diff
        );
    }
    for e in &s.examples {
        let _ = writeln!(m, "\n## {}\n", e.name);
        let _ = writeln!(
            m,
            "| measure | compensated | uncompensated | ratio |\n|---|---|---|---|"
        );
        for (name, p) in [
            ("max position error (in)", e.max_position_error),
            ("final position error (in)", e.final_position_error),
            ("max approach error (deg)", e.max_approach_error_deg),
        ] {
            let ratio = if p.uncompensated > 0.0 {
                format!("{:.1}%", 100.0 * p.compensated / p.uncompensated)
            } else {
                "–".into()
            };
            let _ = writeln!(
                m,
                "| {name} | {:.4} | {:.4} | {ratio} |",
                p.compensated, p.uncompensated
            );
        }
        let _ = writeln!(m, "\nSaturations (compensated case): {}.\n", spans(e));
        let _ = writeln!(
            m,
            "Every compensated command admissible (position and rate, 1e-9 deg): **{}**. Rate sign changes per joint: {:?}.",
            e.admissible, e.rate_sign_changes
        );
    }
    let _ = writeln!(
        m,
        "\n## The exact allocator beside the paper's scheme\n\nThe same runs with `ActiveSetWls` (the \
         box-constrained optimum of the same criterion every tick) as the compensated case.\n"
    );
    let _ = writeln!(
        m,
        "| example | max position error (in) exact / paper | final (in) exact / paper | max approach (deg) exact / paper | admissible | iterations per saturated tick |\n|---|---|---|---|---|---|"
    );
    for e in &s.exact_allocator {
        let _ = writeln!(
            m,
            "| {} | {:.4} / {:.4} | {:.4} / {:.4} | {:.3} / {:.3} | {} | {:.2} ({} ticks) |",
            e.name,
            e.max_position_error_in[0],
            e.max_position_error_in[1],
            e.final_position_error_in[0],
            e.final_position_error_in[1],
            e.max_approach_error_deg[0],
            e.max_approach_error_deg[1],
            e.admissible,
            e.mean_iterations_per_saturated_tick,
            e.saturated_ticks
        );
    }
    let refined: Vec<(&str, &RefinedSummary)> = s
        .examples
        .iter()
        .filter_map(|e| e.refined.as_ref().map(|r| (e.name.as_str(), r)))
        .collect();
    if !refined.is_empty() {
        let _ = writeln!(
            m,
            "\n## Refined through the forward kinematics\n\nEach tick: the allocator's answer, then \
             box-constrained Gauss–Newton corrections on the true gripper pose (`--refine`).\n\n\
             | example | first allocator | max position error (in) | final (in) | max approach (deg) | admissible | rate sign changes | corrections per tick |\n|---|---|---|---|---|---|---|---|"
        );
        let paper = s
            .refined_with_paper_scheme
            .iter()
            .map(|r| (r.name.as_str(), &r.refined));
        for (first, (name, r)) in std::iter::repeat_n("exact", refined.len())
            .zip(refined.iter().copied())
            .chain(std::iter::repeat("paper's scheme").zip(paper))
        {
            let _ = writeln!(
                m,
                "| {name} | {first} | {:.4} | {:.4} | {:.3} | {} | {:?} | {:.2} |",
                r.max_position_error,
                r.final_position_error,
                r.max_approach_error_deg,
                r.admissible,
                r.rate_sign_changes,
                r.mean_refinements
            );
        }
    }
    m
}

fn short_report(s: &Summary, out: &Path, with_figures: bool) -> String {
    let mut r = String::new();
    let fk = s.fk_check.iter().map(|c| c.max_abs_diff).fold(0.0, f64::max);
    let _ = writeln!(
        r,
        "forward kinematics vs the paper's four T matrices: max abs diff {fk:.4} (rounding 0.01)"
    );
    for e in &s.examples {
        let _ = writeln!(
            r,
            "{:<15} max position error {:.3} in compensated vs {:.3} in uncompensated ({:.1}%), admissible: {}",
            e.name,
            e.max_position_error.compensated,
            e.max_position_error.uncompensated,
            100.0 * e.max_position_error.compensated / e.max_position_error.uncompensated,
            e.admissible
        );
        let _ = writeln!(r, "{:<15} saturations: {}", "", spans(e));
    }
    for e in &s.exact_allocator {
        let _ = writeln!(
            r,
            "{:<15} exact allocator: max position error {:.3} in (paper's scheme {:.3}), {:.2} iterations per saturated tick",
            e.name, e.max_position_error_in[0], e.max_position_error_in[1], e.mean_iterations_per_saturated_tick
        );
    }
    for e in &s.examples {
        if let Some(f) = &e.refined {
            let _ = writeln!(
                r,
                "{:<15} refined: max position error {:.4} in, final {:.4} in, max approach {:.2} deg, admissible: {}",
                e.name, f.max_position_error, f.final_position_error, f.max_approach_error_deg, f.admissible
            );
        }
    }
    let figs = if with_figures {
        ", fig03..fig14 (.svg, .png)"
    } else {
        ""
    };
    let _ = write!(
        r,
        "wrote {}: rate-limit.csv, position-limit.csv{figs}, summary.json, summary.md",
        out.display()
    );
    r
}
