//! A horizon tick allocates nothing once built: the paper's rate-limit example through the
//! library's loop step, 10 runs of H = 20, counted by a global allocator.

use windup_arm::SerialArm;
use windup_core::{ControlAllocator, PositionLimiter, RateLimiter, Weights};
use windup_horizon::{HorizonAllocator, HorizonSettings, PlanLimits, Previewed};
use windup_sim::paper::{joints_from_deg, Example};
use windup_sim::{interpolate, Linearization, Profile, SimSettings, Stepper};
use windup_testkit::{allocations, CountingAllocator};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn a_horizon_tick_allocates_nothing() {
    let arm = SerialArm::elbow();
    let ex = Example::PositionLimit;
    let path = interpolate(
        &joints_from_deg(ex.start_deg()),
        &joints_from_deg(ex.end_deg()),
        50,
        Profile::Bell,
    );
    let dt = 0.02;
    let limits = PlanLimits::new(dt, *arm.lower(), *arm.upper())
        .unwrap()
        .with_rate(*arm.max_rate())
        .unwrap();
    let settings = HorizonSettings::default().with_horizon(20).unwrap();
    let inner = HorizonAllocator::new(arm.clone(), Weights::paper_arm(), limits, settings).unwrap();
    let mut solver = Previewed::new(inner, &path, &path[0]);
    let mut limiter = (
        PositionLimiter::new(*arm.lower(), *arm.upper()).unwrap(),
        RateLimiter::new(*arm.max_rate()).unwrap(),
    );
    let sim = SimSettings {
        dt,
        linearization: Linearization::Clipped,
    };
    let mut stepper = Stepper::new(&arm, &path[0], sim);
    // One run first: `unmet` takes its length on the first tick.
    for q in &path {
        stepper.step(&arm, &mut limiter, &mut solver, q).unwrap();
    }
    let (mut saturated, mut active) = (0, 0);
    let before = allocations();
    for _ in 0..10 {
        stepper.restart(&path[0]);
        solver.reset();
        for q in &path {
            stepper.step(&arm, &mut limiter, &mut solver, q).unwrap();
            saturated += usize::from(!stepper.out.info.saturations.is_empty());
            active += solver.inner().report().qp.active;
        }
    }
    let counted = allocations() - before;
    assert!(saturated >= 10 * 20, "the run must saturate ({saturated} ticks)");
    assert!(active > 0);
    assert_eq!(counted, 0, "{counted} allocations in 510 ticks");
}
