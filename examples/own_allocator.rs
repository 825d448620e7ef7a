//! Load a shipped scenario, run it through an allocator of your own choosing, read the metrics.
//!
//! `cargo run --example own_allocator`

use nalgebra::{DVector, U6};
use windup::core::{ActiveSetSettings, ActiveSetWls, Clip, Weights};
use windup_scenario::Scenario;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // A multirotor losing two opposite rotors; any `ControlAllocator<Dyn, Dyn>` runs it.
    let octo = Scenario::load("scenarios/octo-opposite-pair.toml".as_ref())?;
    let weights = Weights::new(
        DVector::from_vec(vec![1000.0, 1000.0, 1000.0, 0.0, 0.0, 100.0]),
        DVector::from_element(8, 0.001),
    )?;
    let exact = octo.run_linear_with(&mut ActiveSetWls::new(weights, ActiveSetSettings::default()))?;
    let clipped = octo.run_linear_with(&mut Clip)?;
    println!(
        "octo: weighted wrench error {:.2} (exact) vs {:.2} (clipped), final {:.4}, admissible: {}",
        exact.max_error, clipped.max_error, exact.final_error, exact.admissible
    );

    // An arm scenario takes a `ControlAllocator<U6, U6>`.
    let arm = Scenario::load("scenarios/position-limit.toml".as_ref())?;
    let run = arm.run_arm_with(&mut ActiveSetWls::<U6, U6>::new(
        Weights::paper_arm(),
        ActiveSetSettings::default(),
    ))?;
    println!(
        "position-limit: gripper error {:.3} in at worst, {} ticks saturated",
        run.max_error,
        run.records.iter().filter(|r| !r.saturations.is_empty()).count()
    );
    Ok(())
}
