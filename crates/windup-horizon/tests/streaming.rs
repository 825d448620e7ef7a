//! The streaming tick holds the allocator's own rate (and acceleration) limits on the command it
//! applies, whatever box the caller passes, and a failed tick leaves the plan as it was.

use nalgebra::{Matrix1x2, SVector, Vector1, Vector2, U2};
use windup_core::{Allocation, Bounds, Limit, LinearPlant, TickError, Weights};
use windup_horizon::{HorizonAllocator, HorizonSettings, PlanLimits};

fn allocator(acceleration: bool) -> HorizonAllocator<LinearPlant<nalgebra::U1, U2>> {
    let plant = LinearPlant::new(Matrix1x2::new(1.0, 1.0)).unwrap();
    let weights = Weights::new(Vector1::new(1.0), Vector2::new(0.01, 0.01)).unwrap();
    let mut limits = PlanLimits::new(0.02, Vector2::from_element(-5.0), Vector2::from_element(5.0))
        .unwrap()
        .with_rate(Vector2::new(1.0, 1.0))
        .unwrap();
    if acceleration {
        limits = limits.with_acceleration(Vector2::new(10.0, 10.0)).unwrap();
    }
    HorizonAllocator::new(
        plant,
        weights,
        limits,
        HorizonSettings::default().with_horizon(1).unwrap(),
    )
    .unwrap()
}

/// The case the issue found: a caller's box of ±5 and a preview asking 2.4 of actuator 1 from
/// rest; 1/s at 0.02 s allows 0.02 per tick, so every applied command moves at most that much.
#[test]
fn the_applied_command_keeps_the_rate_limit_whatever_box_is_passed() {
    for acceleration in [false, true] {
        let mut alloc = allocator(acceleration);
        alloc.start(&Vector2::zeros());
        let b = Bounds::from_bounds(Vector2::from_element(-5.0), Vector2::from_element(5.0), Limit::Position).unwrap();
        let mut out = Allocation::new(U2);
        let mut previous = Vector2::zeros();
        for tick in 0..40 {
            let preview = [SVector::<f64, 2>::new(0.0, 2.4)];
            alloc.tick(&preview, &b, &mut out).unwrap();
            let step = (out.command - previous).amax();
            assert!(
                step <= 0.02 + 1e-12,
                "tick {tick}: |Δu| = {step} > rate·dt (acceleration {acceleration})"
            );
            assert_eq!(alloc.previous(), &out.command);
            previous = out.command;
        }
        // It got there at the limit: 40 ticks of 0.02 each (the output wants u1 + u2 = 2.4).
        assert!(previous.sum() > 0.7, "{previous}");
    }
}

/// A tick refused for its data leaves the report, the plan and the applied command of the last
/// good tick: the next tick answers as if the failed one had not happened.
#[test]
fn a_failed_tick_changes_nothing() {
    let b = Bounds::from_bounds(Vector2::from_element(-5.0), Vector2::from_element(5.0), Limit::Position).unwrap();
    let preview = [SVector::<f64, 2>::new(0.0, 2.4)];
    let (mut a, mut z) = (allocator(false), allocator(false));
    a.start(&Vector2::zeros());
    z.start(&Vector2::zeros());
    let (mut out_a, mut out_z) = (Allocation::new(U2), Allocation::new(U2));
    a.tick(&preview, &b, &mut out_a).unwrap();
    z.tick(&preview, &b, &mut out_z).unwrap();
    let good = out_a.clone();
    let bad = [SVector::<f64, 2>::new(f64::NAN, 0.0)];
    assert!(matches!(a.tick(&bad, &b, &mut out_a), Err(TickError::NonFinite { .. })));
    assert_eq!(out_a, good);
    a.tick(&preview, &b, &mut out_a).unwrap();
    z.tick(&preview, &b, &mut out_z).unwrap();
    assert_eq!(out_a.command, out_z.command);
    assert_eq!(a.planned(0), z.planned(0));
}
