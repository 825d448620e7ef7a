//! `windup`: the command-line program of the windup workspace.

mod reproduce;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use windup_core::{ActiveSetSettings, OrderPolicy, RefineSettings, WindupSettings};
use windup_sim::paper::PaperSettings;
use windup_sim::{Compensation, Linearization, Profile};

/// The shipped scenarios: (file in `scenarios/`, its `description`), from the build script.
const SHIPPED: &[(&str, &str)] = include!(concat!(env!("OUT_DIR"), "/scenarios.rs"));

/// Windup Feedback control allocation (NASA TM-107330): keep the output on track when actuators saturate.
#[derive(Parser)]
#[command(name = "windup", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Reproduce both worked examples of the paper: CSV, Figures 3–14 (SVG, PNG), summary.json/.md.
    Reproduce {
        /// Output directory.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Path-planner profile.
        #[arg(long, value_enum, default_value_t = Profile::Bell)]
        profile: Profile,
        /// Where the Jacobian is evaluated each tick.
        #[arg(long, value_enum, default_value_t = Linearization::Ideal)]
        linearize: Linearization,
        /// Order of redistribution ("by-overshoot" re-sorts every tick and shows the chatter it causes).
        #[arg(long, value_enum, default_value_t = OrderPolicy::Stable)]
        order: OrderPolicy,
        /// Skip the figures (CSV and summary only).
        #[arg(long)]
        no_figures: bool,
        /// Add a fourth case, "refined": the exact allocator followed by up to N Gauss–Newton
        /// corrections per tick through the forward kinematics (CSV columns `refined_*`, a line
        /// in every figure, `refined` in the summary).
        #[arg(long, value_name = "N")]
        refine: Option<usize>,
    },
    /// Run a scenario file (TOML) and write its CSV, figures and summary.
    #[command(long_about = windup_scenario::run_help())]
    Run {
        /// The scenario file (see scenarios/README.md; `windup scenarios` lists the shipped ones).
        scenario: PathBuf,
        /// Output directory (default `out/<scenario name>`, so runs never overwrite each other or
        /// the summary of `reproduce`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Skip the figures.
        #[arg(long)]
        no_figures: bool,
    },
    /// List the scenario files shipped in scenarios/, one line each.
    Scenarios,
    /// Solve allocation problems given as JSON Lines on stdin, one answer per line on stdout.
    #[command(long_about = windup_solve::help())]
    Solve,
    /// Compare the closed forms with Clarabel QPs on the paper's ticks and seeded random problems
    /// (needs the `qp` feature: `cargo run --release --features qp -- compare`).
    Compare {
        /// Number of random problems.
        #[arg(long, default_value_t = 2000)]
        random: usize,
        /// Seed of the random problems.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output directory (compare.md, compare.json).
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
}

/// What the program reports on failure: one line, never a backtrace.
#[derive(Debug, thiserror::Error)]
enum CliError {
    #[error(transparent)]
    Run(#[from] windup_scenario::RunError),
    #[error(transparent)]
    Scenario(#[from] windup_scenario::ScenarioError),
    #[cfg(feature = "qp")]
    #[error("compare: {0}")]
    Compare(#[from] windup_qp::CompareError),
    #[error("solve: {failed} line(s) failed")]
    SolveLines { failed: usize },
    #[error("solve: stdin/stdout: {0}")]
    SolveIo(#[from] std::io::Error),
    #[cfg(not(feature = "qp"))]
    #[error(
        "compare needs the Clarabel cross-check, which this build leaves out: cargo run --release --features qp -- compare"
    )]
    NoQp,
}

/// `windup compare`: run the comparison (library API in `windup-qp`) and write `compare.md`
/// and `compare.json` into `out`.
#[cfg(feature = "qp")]
fn compare(out: &Path, random: usize, seed: u64) -> Result<(), CliError> {
    use windup_scenario::RunError;
    let report = windup_qp::compare(random, seed, &PaperSettings::default())?;
    let md = windup_qp::markdown(&report);
    std::fs::create_dir_all(out).map_err(|e| RunError::io(out, e))?;
    let p = out.join("compare.md");
    std::fs::write(&p, &md).map_err(|e| RunError::io(&p, e))?;
    let p = out.join("compare.json");
    let json = serde_json::to_string_pretty(&report).map_err(|e| RunError::Encode {
        path: p.display().to_string(),
        message: e.to_string(),
    })? + "\n";
    std::fs::write(&p, json).map_err(|e| RunError::io(&p, e))?;
    say(&format!("{md}wrote {}: compare.md, compare.json", out.display()));
    Ok(())
}

/// Print a report line; a closed stdout (`| head`) is not an error worth a panic.
pub(crate) fn say(text: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stdout(), "{text}");
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Reproduce {
            out,
            profile,
            linearize,
            order,
            no_figures,
            refine,
        } => {
            let settings = PaperSettings {
                profile,
                linearization: linearize,
                compensation: Compensation::Windup(WindupSettings::default().with_order(order)),
                refine: refine.map(|n| {
                    (
                        Compensation::ActiveSet(ActiveSetSettings::default()),
                        RefineSettings::default().with_max_refinements(n),
                    )
                }),
                ..PaperSettings::default()
            };
            reproduce::run(&out, &settings, !no_figures).map_err(CliError::from)
        }
        Command::Run {
            scenario,
            out,
            no_figures,
        } => windup_scenario::Scenario::load(&scenario)
            .map_err(CliError::from)
            .and_then(|s| {
                let out = out.unwrap_or_else(|| Path::new("out").join(s.name()));
                say(&s.run(&out, !no_figures)?);
                Ok(())
            }),
        Command::Solve => {
            let stdin = std::io::stdin();
            let stdout = std::io::stdout();
            match windup_solve::run(stdin.lock(), stdout.lock()) {
                Ok(0) => Ok(()),
                Ok(failed) => Err(CliError::SolveLines { failed }),
                Err(e) => Err(CliError::SolveIo(e)),
            }
        }
        Command::Scenarios => {
            let width = SHIPPED.iter().map(|(f, _)| f.len()).max().unwrap_or(0);
            for (file, description) in SHIPPED {
                say(&format!("scenarios/{file:<width$}  {description}"));
            }
            Ok(())
        }
        #[cfg(feature = "qp")]
        Command::Compare { random, seed, out } => compare(&out, random, seed),
        #[cfg(not(feature = "qp"))]
        Command::Compare { .. } => Err(CliError::NoQp),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("windup: {e}");
            ExitCode::FAILURE
        }
    }
}
