//! Each limiter, their composition, and conflict resolution.

use nalgebra::{Vector2, Vector3, U2, U3};
use windup_core::{
    AccelerationLimiter, Allocate, Allocation, Bounds, FrozenLimiter, KeepOutInterval, Limit, Limiter, PositionLimiter,
    Problem, RateLimiter, TickContext, Weights, WindupFeedback, WindupSettings,
};

fn tick<L: Limiter<U3>>(l: &mut L, prev: Vector3<f64>, vel: Vector3<f64>, time: f64) -> Bounds<U3> {
    let mut b = Bounds::unbounded(U3);
    l.tighten(
        &TickContext {
            previous: &prev,
            previous_velocity: &vel,
            time,
            dt: 0.1,
        },
        &mut b,
    );
    b
}

#[test]
fn position_and_rate_compose_by_intersection() {
    let pos = PositionLimiter::new(Vector3::new(-1.0, -1.0, -1.0), Vector3::new(1.0, 1.0, 1.0)).unwrap();
    let rate = RateLimiter::new(Vector3::new(2.0, 2.0, 20.0)).unwrap();
    let mut both = (pos, rate);
    let b = tick(&mut both, Vector3::new(0.9, -0.5, 0.0), Vector3::zeros(), 0.0);
    assert_eq!((b.lower[0], b.upper[0]), (0.7, 1.0));
    assert_eq!((b.lower_limit[0], b.upper_limit[0]), (Limit::Rate, Limit::Position));
    assert!((b.lower[1] + 0.7).abs() < 1e-15 && (b.upper[1] + 0.3).abs() < 1e-15);
    assert_eq!(
        (b.lower[2], b.upper[2]),
        (-1.0, 1.0),
        "a wide rate box leaves the position range"
    );
    // The same in any order, and as a Vec of boxed limiters.
    let mut v: Vec<Box<dyn Limiter<U3>>> = vec![
        Box::new(RateLimiter::new(Vector3::new(2.0, 2.0, 20.0)).unwrap()),
        Box::new(PositionLimiter::new(Vector3::new(-1.0, -1.0, -1.0), Vector3::new(1.0, 1.0, 1.0)).unwrap()),
    ];
    let c = tick(&mut v, Vector3::new(0.9, -0.5, 0.0), Vector3::zeros(), 0.0);
    assert_eq!((c.lower, c.upper), (b.lower, b.upper));
}

#[test]
fn acceleration_limits_the_change_of_velocity() {
    let mut acc = AccelerationLimiter::new(Vector3::new(10.0, 10.0, 10.0)).unwrap();
    // v = 1/s, a·dt = 1/s: next velocity in [0, 2], so the command in prev + [0, 0.2].
    let b = tick(&mut acc, Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, -1.0, 0.0), 0.0);
    assert!((b.lower[0] - 0.0).abs() < 1e-15 && (b.upper[0] - 0.2).abs() < 1e-15);
    assert!((b.lower[1] + 0.2).abs() < 1e-15 && b.upper[1].abs() < 1e-15);
    assert_eq!(b.lower_limit[0], Limit::Acceleration);
    // With a stopping range it brakes in time: 0.05 from the end at a = 10 allows |v| ≤ 1.
    let mut braking = AccelerationLimiter::new(Vector3::new(10.0, 10.0, 10.0))
        .unwrap()
        .with_stopping_range(Vector3::new(-1.0, -1.0, -1.0), Vector3::new(0.05, 1.0, 1.0))
        .unwrap();
    let b = tick(
        &mut braking,
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(3.0, 0.0, 0.0),
        0.0,
    );
    assert!(b.upper[0] <= 1.0 * 0.1 + 1e-12, "upper {} must brake", b.upper[0]);
    assert!(AccelerationLimiter::new(Vector3::new(1.0, 0.0, 1.0)).is_err());
}

/// A joint driven at full acceleration toward its stop, taking the upper edge of its box every
/// tick, stops inside its range without ever changing its velocity by more than a·dt: the braking
/// is planned in whole ticks.
#[test]
fn braking_for_the_range_never_asks_for_more_than_the_acceleration_limit() {
    let (a, dt) = (15.0, 0.01);
    let mut braking = AccelerationLimiter::new(Vector3::new(a, a, a))
        .unwrap()
        .with_stopping_range(Vector3::new(-1.0, -1.0, -1.0), Vector3::new(1.0, 0.3, 0.0123))
        .unwrap();
    let (mut x, mut v) = (Vector3::zeros(), Vector3::zeros());
    for _ in 0..400 {
        let mut b = Bounds::unbounded(U3);
        braking.tighten(
            &TickContext {
                previous: &x,
                previous_velocity: &v,
                time: 0.0,
                dt,
            },
            &mut b,
        );
        let next = b.upper;
        let v_next = (next - x) / dt;
        for i in 0..3 {
            assert!(
                (v_next[i] - v[i]).abs() <= a * dt * (1.0 + 1e-9),
                "joint {i}: velocity {} -> {} at {}",
                v[i],
                v_next[i],
                x[i]
            );
        }
        (x, v) = (next, v_next);
    }
    assert!(x[0] <= 1.0 && x[1] <= 0.3 && x[2] <= 0.0123, "{x}");
    assert!((x[1] - 0.3).abs() < 1e-3, "it gets to its stop: {x}");
}

#[test]
fn frozen_actuator_holds_from_its_failure_time() {
    let mut f = FrozenLimiter::new(1, 0.5, None).unwrap();
    let before = tick(&mut f, Vector3::new(0.0, 0.3, 0.0), Vector3::zeros(), 0.4);
    assert_eq!(before.lower[1], f64::NEG_INFINITY, "not frozen yet");
    let at = tick(&mut f, Vector3::new(0.0, 0.3, 0.0), Vector3::zeros(), 0.5);
    assert_eq!((at.lower[1], at.upper[1]), (0.3, 0.3));
    // It keeps the value it froze at, whatever the previous command is later.
    let later = tick(&mut f, Vector3::new(0.0, 0.9, 0.0), Vector3::zeros(), 0.7);
    assert_eq!(
        (later.lower[1], later.upper[1], later.lower_limit[1]),
        (0.3, 0.3, Limit::Frozen)
    );
    Limiter::<U3>::reset(&mut f);
    let again = tick(&mut f, Vector3::new(0.0, 0.9, 0.0), Vector3::zeros(), 0.7);
    assert_eq!(again.lower[1], 0.9, "reset forgets the held value");
    let mut dead = FrozenLimiter::new(0, 0.0, Some(0.0)).unwrap();
    let b = tick(&mut dead, Vector3::new(5.0, 0.0, 0.0), Vector3::zeros(), 0.0);
    assert_eq!((b.lower[0], b.upper[0]), (0.0, 0.0));
}

#[test]
fn keep_out_interval_is_never_crossed() {
    let mut k = KeepOutInterval::new(0, 1.0, 2.0).unwrap();
    let below = tick(&mut k, Vector3::new(0.5, 0.0, 0.0), Vector3::zeros(), 0.0);
    assert_eq!((below.upper[0], below.upper_limit[0]), (1.0, Limit::Obstacle));
    let above = tick(&mut k, Vector3::new(2.5, 0.0, 0.0), Vector3::zeros(), 0.0);
    assert_eq!(above.lower[0], 2.0);
    assert!(KeepOutInterval::new(0, 2.0, 1.0).is_err());
}

#[test]
fn conflicts_keep_the_hard_limit_and_are_reported() {
    // A joint frozen at 0.8 while an obstacle now forbids anything above 0.5.
    let mut limiters: (FrozenLimiter, KeepOutInterval) = (
        FrozenLimiter::new(0, 0.0, None).unwrap(),
        KeepOutInterval::new(0, 0.5, 3.0).unwrap(),
    );
    let prev = Vector2::new(0.8, 0.0);
    let vel = Vector2::zeros();
    let mut b = Bounds::unbounded(U2);
    Limiter::<U2>::tighten(
        &mut limiters,
        &TickContext {
            previous: &prev,
            previous_velocity: &vel,
            time: 0.0,
            dt: 0.1,
        },
        &mut b,
    );
    // KeepOutInterval sees the joint inside (0.5, 3) and pushes it out by the nearer side: lower
    // bound 3.0 > frozen 0.8 — an empty box.
    assert!(b.validate().is_err());
    assert_eq!(b.resolve_conflicts(), 1);
    assert_eq!(
        (b.lower[0], b.upper[0]),
        (0.8, 0.8),
        "the frozen value wins over the obstacle"
    );
    let c = b.conflicts[0];
    assert_eq!((c.actuator, c.kept), (0, Limit::Frozen));
    // And the allocator reports it in the tick's info.
    let w = Weights::new(Vector2::new(1.0, 1.0), Vector2::new(0.1, 0.1)).unwrap();
    let mut s = WindupFeedback::new(w, WindupSettings::default());
    let mut out = Allocation::new(U2);
    let j = nalgebra::Matrix2::identity();
    s.allocate(&Problem::ideal(&j, &Vector2::new(0.0, 0.0), &b), &mut out)
        .unwrap();
    assert_eq!(out.info.conflicts.len(), 1);
    assert_eq!(out.command[0], 0.8);
    // Rate beats obstacle: the box collapses to the rate bound, not the keep-out.
    let mut r = Bounds::unbounded(U2);
    r.tighten_upper(1, 0.2, Limit::Rate);
    r.tighten_lower(1, 0.6, Limit::Obstacle);
    r.resolve_conflicts();
    assert_eq!((r.lower[1], r.upper[1], r.lower_limit[1]), (0.2, 0.2, Limit::Rate));
}
