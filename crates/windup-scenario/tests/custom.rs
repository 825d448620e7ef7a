//! A shipped scenario run through an allocator of the user's choosing.

use std::path::Path;

use nalgebra::U6;
use windup_core::{Clip, Weights, WindupFeedback, WindupSettings};
use windup_scenario::Scenario;

fn load(name: &str) -> Scenario {
    Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{name}.toml"))).unwrap()
}

#[test]
fn a_users_allocator_reproduces_the_scenarios_own_figures() {
    // The paper's scheme through the public entry point gives the scenario's compensated case
    // (0.7592 in, `scenarios/README.md`); plain clipping its uncompensated one (8.4194 in).
    let s = load("position-limit");
    let paper = s
        .run_arm_with(&mut WindupFeedback::<U6, U6>::new(
            Weights::paper_arm(),
            WindupSettings::default(),
        ))
        .unwrap();
    assert!((paper.max_error - 0.7592).abs() < 1e-4, "{}", paper.max_error);
    assert!(paper.admissible);
    let clipped = s.run_arm_with(&mut Clip).unwrap();
    assert!((clipped.max_error - 8.4194).abs() < 1e-4, "{}", clipped.max_error);
    assert_eq!(paper.records.len(), paper.errors.len());
    // The wrong entry point for the plant is refused, not a panic.
    assert!(s.run_linear_with(&mut Clip).is_err());
    assert!(load("octo-opposite-pair").run_arm_with(&mut Clip).is_err());
}

#[test]
fn execute_returns_the_report_without_writing_and_its_table_agrees_with_its_summary() {
    use windup_scenario::Summary;
    let s = load("position-limit");
    let report = s.execute().unwrap();
    let Summary::Arm(arm) = &report.summary else {
        panic!("an arm scenario gives an arm summary")
    };
    // The per-tick column and the summary are computed apart; the maximum must be the same.
    let column = report.table.column("compensated_position_error").unwrap();
    let max = column.iter().copied().fold(0.0, f64::max);
    assert_eq!(max, arm.examples[0].max_position_error.compensated);
    assert_eq!(report.table.rows.len(), report.table.saturated.len());
    assert!(report.table.rows.iter().all(|r| r.len() == report.table.columns.len()));
    assert!(report.summary.admissible());
    assert!(report.table.column("no such column").is_none());

    // A linear plant: the uncompensated error column against its summary.
    let hex = load("hexacopter-motor-failure").execute().unwrap();
    let Summary::Linear(lin) = &hex.summary else {
        panic!("a hexacopter gives a linear summary")
    };
    let column = hex.table.column("uncompensated_output_error").unwrap();
    assert_eq!(
        column.iter().copied().fold(0.0, f64::max),
        lin.summary.max_output_error.uncompensated
    );
    assert_eq!(lin.allocators.len(), 4);
    assert!(hex.figures.iter().any(|(stem, _)| stem == "allocators"));
}

#[test]
fn the_wrong_run_method_is_a_typed_error() {
    let err = load("hexacopter-motor-failure").run_arm_with(&mut Clip).unwrap_err();
    assert!(
        matches!(err, windup_scenario::RunError::WrongPlant { found: "a linear", .. }),
        "{err}"
    );
}
