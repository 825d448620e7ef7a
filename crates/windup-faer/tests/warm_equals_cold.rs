//! The exact allocator on faer's kernels, warm-started along a trajectory, answers on every tick
//! what its cold solve of that tick alone answers: J drifting, J fixed while the demand moves, J
//! jumping mid-run; the small sizes of the core's test and the large ones faer is for; failed
//! actuators (lower = upper).

use nalgebra::Dyn;
use proptest::prelude::{prop_assert, prop_assert_ne};
use proptest::test_runner::TestCaseError;
use windup_core::{ActiveSetSettings, Allocate, Allocation, Bounds, Limit, Problem, TickStatus, WarmStart, Weights};
use windup_faer::faer_active_set;
use windup_testkit::trajectory::{runner, trajectory, Trajectory};

const SPREADS: &[f64] = &[1.0, 0.3, 1e-2, 1e-4, 1e-6, 1e-8];

fn warm_equals_cold(t: &Trajectory) -> Result<(), TestCaseError> {
    let b = Bounds::from_bounds(t.lower.clone(), t.upper.clone(), Limit::Position).unwrap();
    let weights = Weights::new(t.q_w.clone(), t.r_w.clone()).unwrap();
    let mut warm = faer_active_set(weights.clone(), ActiveSetSettings::default());
    let (mut a, mut z) = (Allocation::new(Dyn(t.n())), Allocation::new(Dyn(t.n())));
    let span = 1.0 + t.lower.amax().max(t.upper.amax());
    for tick in 0..t.ticks {
        let (j, v) = t.tick(tick);
        let p = Problem::target(&j, &v, &t.preferred, &b);
        prop_assert_ne!(warm.allocate(&p, &mut a).unwrap(), TickStatus::IterationLimit);
        let mut cold = faer_active_set(
            weights.clone(),
            ActiveSetSettings::default().with_warm_start(WarmStart::Empty),
        );
        cold.allocate(&p, &mut z).unwrap();
        let gap = (&a.command - &z.command).amax();
        prop_assert!(
            gap <= 1e-9 * span,
            "tick {tick} of draw {:?}: warm {} vs cold {} (gap {gap:e})",
            t.draw,
            a.command,
            z.command
        );
    }
    Ok(())
}

#[test]
fn small_sizes() {
    runner(1000)
        .run(&trajectory(4..=8, 3..=12, 24, 0.0, SPREADS), |t| warm_equals_cold(&t))
        .unwrap();
}

#[test]
fn large_sizes() {
    runner(200)
        .run(&trajectory(6..=24, 20..=80, 24, 0.0, SPREADS), |t| warm_equals_cold(&t))
        .unwrap();
}
