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
