//! The paper's two examples and the PUMA 560 move through the horizon allocator (built here from
//! windup-sim's own paths and limiters), every applied command audited against the stated limits
//! independently of the boxes it was clamped into. The scenario files' runs are in
//! windup-scenario's tests.

use nalgebra::{Matrix6, Vector6, U6};
use windup_arm::SerialArm;
use windup_core::{
    ActiveSetWls, Allocate, Allocation, Bounds, ForwardMap, Plant, PositionLimiter, Problem, RateLimiter, Weights,
};
use windup_horizon::{HorizonAllocator, HorizonSettings, PlanLimits, Previewed};
use windup_sim::audit::{audit, StatedLimits};
use windup_sim::paper::{joints_from_deg, position_error, Example};
use windup_sim::{interpolate, simulate, Linearization, Profile, SimSettings, Stepper, TickRecord};

type Joints = nalgebra::Vector6<f64>;

struct Run<'a> {
    arm: &'a SerialArm<6>,
    path: Vec<Joints>,
    dt: f64,
    weights: Weights<U6, U6>,
}

impl Run<'_> {
    fn limits(&self) -> PlanLimits<U6> {
        PlanLimits::new(self.dt, *self.arm.lower(), *self.arm.upper())
            .unwrap()
            .with_rate(*self.arm.max_rate())
            .unwrap()
    }

    fn limiter(&self) -> (PositionLimiter<U6>, RateLimiter<U6>) {
        (
            PositionLimiter::new(*self.arm.lower(), *self.arm.upper()).unwrap(),
            RateLimiter::new(*self.arm.max_rate()).unwrap(),
        )
    }

    fn allocator(&self, horizon: usize) -> HorizonAllocator<SerialArm<6>> {
        let settings = HorizonSettings::default().with_horizon(horizon).unwrap();
        HorizonAllocator::new(self.arm.clone(), self.weights.clone(), self.limits(), settings).unwrap()
    }

    /// The run's records; panics unless every command keeps the stated position and rate limits.
    fn records(&self, horizon: usize) -> Vec<TickRecord<U6>> {
        let mut alloc = Previewed::new(self.allocator(horizon), &self.path, &self.path[0]);
        let sim = SimSettings {
            dt: self.dt,
            linearization: Linearization::Clipped,
        };
        let recs = simulate(
            self.arm,
            &mut self.limiter(),
            &mut alloc,
            &self.path[0],
            &self.path,
            sim,
        )
        .unwrap();
        let stated = StatedLimits {
            position: Some((*self.arm.lower(), *self.arm.upper())),
            rate: Some(*self.arm.max_rate()),
            ..StatedLimits::default()
        };
        assert_eq!(
            audit(&self.path[0], recs.iter().map(|r| &r.command), self.dt, &stated, 1e-12),
            Ok(())
        );
        recs
    }

    /// (max, final) gripper position error (the arm's length unit).
    fn errors(&self, horizon: usize) -> (f64, f64) {
        let e: Vec<f64> = self
            .records(horizon)
            .iter()
            .map(|r| {
                position_error(
                    &self.arm.forward_kinematics(&r.ideal),
                    &self.arm.forward_kinematics(&r.command),
                )
            })
            .collect();
        (e.iter().copied().fold(0.0, f64::max), *e.last().unwrap())
    }
}

fn paper(arm: &SerialArm<6>, ex: Example) -> Run<'_> {
    Run {
        arm,
        path: interpolate(
            &joints_from_deg(ex.start_deg()),
            &joints_from_deg(ex.end_deg()),
            50,
            Profile::Bell,
        ),
        dt: 0.02,
        weights: Weights::paper_arm(),
    }
}

#[test]
fn the_rate_limit_example_meets_the_issue_table() {
    let arm = SerialArm::elbow();
    let run = paper(&arm, Example::RateLimit);
    let (h5, _) = run.errors(5);
    let (h20, _) = run.errors(20);
    let (whole, last) = run.errors(run.path.len());
    // Per tick, exact: 0.0110 in; exact + 2 Gauss–Newton corrections: 0.0022 in.
    assert!(h5 <= 0.0011, "H = 5: {h5}");
    assert!(h20 <= 0.0005, "H = 20: {h20}");
    assert!(whole <= 0.0005 && last <= 1e-6, "whole move: {whole}, final {last}");
}

#[test]
fn the_position_limit_example_is_no_worse_than_the_refined_per_tick_run() {
    let arm = SerialArm::elbow();
    let run = paper(&arm, Example::PositionLimit);
    for h in [10, 20, run.path.len()] {
        let (max, last) = run.errors(h);
        assert!(max <= 0.0015 && last <= 0.0005, "H = {h}: max {max}, final {last}");
    }
}

fn puma(arm: &SerialArm<6>) -> Run<'_> {
    Run {
        arm,
        path: interpolate(
            &joints_from_deg([0.0, 45.0, -135.0, 0.0, 45.0, 0.0]),
            &joints_from_deg([10.0, 45.0, -45.0, 0.0, 45.0, 0.0]),
            100,
            Profile::Bell,
        ),
        dt: 0.01,
        weights: Weights::new(
            Vector6::new(1e4, 1e4, 1e4, 10.0, 10.0, 10.0),
            Vector6::from_element(0.1),
        )
        .unwrap(),
    }
}

#[test]
fn the_puma_move_planned_whole_stays_within_26_mm() {
    let arm = SerialArm::puma560([60.0, 60.0, 90.0, 120.0, 120.0, 120.0]).unwrap();
    let run = puma(&arm);
    let (max, last) = run.errors(run.path.len());
    // Per tick, exact: 0.0374 m; refined: 0.0430 m.
    assert!(max <= 0.026, "whole move: max {max} m");
    assert!(last <= 0.01, "whole move: final {last} m");
}

/// With a horizon of one tick the plan is the tick: the exact allocator's answer to the problem
/// linearised at clamp(q) with the forward map's residual.
#[test]
fn a_one_tick_horizon_is_the_exact_allocator_on_the_residual_linearisation() {
    let arm = SerialArm::elbow();
    let run = paper(&arm, Example::RateLimit);
    let mut alloc = Previewed::new(run.allocator(1), &run.path, &run.path[0]);
    let sim = SimSettings {
        dt: run.dt,
        linearization: Linearization::Clipped,
    };
    let mut stepper = Stepper::new(&arm, &run.path[0], sim);
    let mut limiter = run.limiter();
    let mut exact = ActiveSetWls::new(Weights::paper_arm(), Default::default());
    let mut out = Allocation::new(U6);
    let mut saturated = 0;
    for q in &run.path {
        stepper.step(&arm, &mut limiter, &mut alloc, q).unwrap();
        let b: &Bounds<U6> = stepper.bounds();
        let mut c = *q;
        b.clamp_into(q, &mut c);
        let mut j = Matrix6::zeros();
        arm.effectiveness(&c, &mut j);
        let mut e = Vector6::zeros();
        arm.output_error(&arm.forward(q), &arm.forward(&c), &mut e);
        let target = j * c + e;
        exact.allocate(&Problem::target(&j, &target, &c, b), &mut out).unwrap();
        assert!((out.command - stepper.out.command).norm() <= 1e-9);
        saturated += usize::from(!stepper.out.info.saturations.is_empty());
    }
    assert!(saturated >= 10, "{saturated} saturated ticks");
}

/// The streaming form (a preview window handed in each tick) gives the run of the wrapper over
/// the known trajectory, and reports a plan that keeps the limits between its commands.
#[test]
fn the_streaming_form_matches_the_known_trajectory_and_its_plans_keep_the_limits() {
    let arm = SerialArm::elbow();
    let run = paper(&arm, Example::RateLimit);
    let h = 8;
    let expected = run.records(h);
    let mut alloc = run.allocator(h);
    alloc.start(&run.path[0]);
    let mut limiter = run.limiter();
    let mut bounds = Bounds::unbounded(U6);
    let mut out = Allocation::new(U6);
    let (mut previous, mut velocity) = (run.path[0], Vector6::zeros());
    let rate = arm.max_rate() * run.dt;
    for (k, rec) in expected.iter().enumerate() {
        bounds.reset();
        let ctx = windup_core::TickContext {
            previous: &previous,
            previous_velocity: &velocity,
            time: k as f64 * run.dt,
            dt: run.dt,
        };
        windup_core::Limiter::tighten(&mut limiter, &ctx, &mut bounds);
        let window = &run.path[k..(k + h).min(run.path.len())];
        alloc.tick(window, &bounds, &mut out).unwrap();
        assert!((out.command - rec.command).norm() <= 1e-12, "tick {k}");
        assert_eq!(alloc.planned_len(), window.len());
        let mut before = previous;
        for t in 0..alloc.planned_len() {
            let u = Vector6::from_column_slice(alloc.planned(t));
            for i in 0..6 {
                assert!(u[i] >= arm.lower()[i] - 1e-12 && u[i] <= arm.upper()[i] + 1e-12);
                assert!(
                    (u[i] - before[i]).abs() <= rate[i] + 1e-12,
                    "tick {k}, planned {t}, joint {i}"
                );
            }
            before = u;
        }
        velocity = (out.command - previous) / run.dt;
        previous = out.command;
    }
}

/// A joint frozen by a fault stays at its value in every planned tick, not only in the applied
/// one, so the plan redistributes its share from the start.
#[test]
fn a_frozen_joint_stays_frozen_through_the_plan() {
    let arm = SerialArm::elbow();
    let run = paper(&arm, Example::RateLimit);
    let h = 10;
    let mut alloc = run.allocator(h);
    alloc.start(&run.path[0]);
    let mut limiter = (run.limiter(), windup_core::FrozenLimiter::new(1, 0.2, None).unwrap());
    let mut bounds = Bounds::unbounded(U6);
    let mut out = Allocation::new(U6);
    let (mut previous, mut velocity) = (run.path[0], Vector6::zeros());
    let mut frozen_ticks = 0;
    for k in 0..run.path.len() {
        bounds.reset();
        let ctx = windup_core::TickContext {
            previous: &previous,
            previous_velocity: &velocity,
            time: k as f64 * run.dt,
            dt: run.dt,
        };
        windup_core::Limiter::tighten(&mut limiter, &ctx, &mut bounds);
        alloc.tick(&run.path[k..], &bounds, &mut out).unwrap();
        if bounds.lower_limit[1] == windup_core::Limit::Frozen {
            frozen_ticks += 1;
            for t in 0..alloc.planned_len() {
                let x = alloc.planned(t)[1];
                assert!((x - bounds.lower[1]).abs() <= 1e-12, "tick {k}, planned {t}: {x}");
            }
        }
        velocity = (out.command - previous) / run.dt;
        previous = out.command;
    }
    assert!(frozen_ticks >= 30, "{frozen_ticks}");
}
