//! The tick path allocates nothing: Jacobian + limiter + allocator (Windup Feedback and the exact
//! active-set allocator) over the paper's position-limit example, counted by a global allocator.

use windup_testkit::{allocations, CountingAllocator};

use nalgebra::U6;
use windup::arm::SerialArm;
use windup::core::{
    ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, ControlAllocator, Level, PositionLimiter,
    Prioritized, PrioritizedSettings, RateLimiter, RefineSettings, Refined, Weights, WindupFeedback, WindupSettings,
};
use windup::sim::paper::{joints_from_deg, Example};
use windup::sim::{interpolate, Linearization, Profile, SimSettings, Stepper};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// The paper's position-limit example through the library's own loop step
/// ([`windup::sim::Stepper`]: limiters, box, Jacobian, `solver`), 20 times over; returns
/// (allocations, saturated ticks).
fn count_arm_ticks<A: ControlAllocator<U6, U6>>(solver: &mut A) -> (usize, usize) {
    let arm = SerialArm::elbow();
    let ex = Example::PositionLimit;
    let path = interpolate(
        &joints_from_deg(ex.start_deg()),
        &joints_from_deg(ex.end_deg()),
        50,
        Profile::Bell,
    );
    let mut limiter = (
        PositionLimiter::new(*arm.lower(), *arm.upper()).unwrap(),
        RateLimiter::new(*arm.max_rate()).unwrap(),
    );
    let settings = SimSettings {
        dt: 0.02,
        linearization: Linearization::Ideal,
    };
    let mut stepper = Stepper::new(&arm, &path[0], settings);
    let mut saturated_ticks = 0;

    let before = allocations();
    for _ in 0..20 {
        stepper.restart(&path[0]);
        solver.reset();
        for q in &path {
            stepper.step(&arm, &mut limiter, solver, q).unwrap();
            if !stepper.out.info.saturations.is_empty() {
                saturated_ticks += 1;
            }
        }
    }
    (allocations() - before, saturated_ticks)
}

/// The arm run must saturate often and allocate nothing.
fn assert_arm_ticks_allocate_nothing<A: ControlAllocator<U6, U6>>(mut solver: A) {
    let (allocations, saturated) = count_arm_ticks(&mut solver);
    assert!(
        saturated > 20 * 20,
        "the run must exercise saturation (got {saturated} saturated ticks)"
    );
    assert_eq!(allocations, 0, "the tick path allocated {allocations} times");
}

#[test]
fn windup_feedback_arm_ticks_allocate_nothing() {
    assert_arm_ticks_allocate_nothing(WindupFeedback::new(Weights::paper_arm(), WindupSettings::default()));
}

#[test]
fn active_set_arm_ticks_allocate_nothing() {
    assert_arm_ticks_allocate_nothing(ActiveSetWls::new(Weights::paper_arm(), ActiveSetSettings::default()));
}

#[test]
fn refined_arm_ticks_allocate_nothing() {
    let arm = SerialArm::elbow();
    let first = ActiveSetWls::new(Weights::paper_arm(), ActiveSetSettings::default());
    let refined = Refined::new(&arm, first, Weights::paper_arm(), RefineSettings::default());
    assert_arm_ticks_allocate_nothing(refined);
}

#[test]
fn active_set_target_form_allocates_nothing_on_dynamic_sizes_either() {
    // Dyn storage is sized once in `new`; releases and blocking bounds exercise every update.
    use nalgebra::{DMatrix, DVector, Dyn};
    use windup::core::{Limit, Problem};
    let (m, n) = (4, 9);
    let j = DMatrix::from_fn(m, n, |r, c| ((r * n + c) as f64 * 0.37).sin());
    let w = Weights::new(DVector::from_element(m, 1.0), DVector::from_element(n, 0.05)).unwrap();
    let b = Bounds::from_bounds(
        DVector::from_element(n, -0.3),
        DVector::from_element(n, 0.3),
        Limit::Position,
    )
    .unwrap();
    let preferred = DVector::zeros(n);
    let targets: Vec<DVector<f64>> = (0..50)
        .map(|k| DVector::from_fn(m, |r, _| 8.0 * ((k * m + r) as f64 * 0.7).cos()))
        .collect();
    let mut solver = ActiveSetWls::new(w, ActiveSetSettings::default());
    let mut out = Allocation::new(Dyn(n));
    let mut iterations = 0;
    let before = allocations();
    for v in &targets {
        solver
            .allocate(&Problem::target(&j, v, &preferred, &b), &mut out)
            .unwrap();
        iterations += out.info.iterations;
    }
    let allocations = allocations() - before;
    assert!(
        iterations > 2 * targets.len(),
        "the run must change working sets ({iterations} iterations)"
    );
    assert_eq!(allocations, 0, "the tick path allocated {allocations} times");
}

#[test]
fn prioritized_arm_ticks_allocate_nothing() {
    // Position before orientation, then position scaled (its direction kept) before orientation.
    for position in [Level::new([0, 1, 2]), Level::scaled([0, 1, 2])] {
        let levels = [position, Level::new([3, 4, 5])];
        let solver = Prioritized::new(Weights::paper_arm(), &levels, PrioritizedSettings::default()).unwrap();
        assert_arm_ticks_allocate_nothing(solver);
    }
}

#[test]
fn prioritized_three_level_rotor_ticks_allocate_nothing() {
    // A quad-X (roll, pitch, yaw, thrust) with one rotor stuck low: [roll, pitch] > [thrust] >
    // [yaw] over a sweep of demands, Const sizes.
    use nalgebra::{SMatrix, SVector, U4};
    use windup::core::{Limit, Problem};
    let j = SMatrix::<f64, 4, 4>::new(
        -1.0, 1.0, 1.0, -1.0, //
        1.0, -1.0, 1.0, -1.0, //
        0.3, 0.3, -0.3, -0.3, //
        1.0, 1.0, 1.0, 1.0,
    );
    let w = Weights::new(SVector::from_element(1.0), SVector::from_element(1e-3)).unwrap();
    let b = Bounds::from_bounds(
        SVector::from([0.0, 0.0, 0.0, 0.0]),
        SVector::from([0.0, 1.0, 1.0, 1.0]),
        Limit::Position,
    )
    .unwrap();
    let levels = [Level::new([0, 1]), Level::new([3]), Level::new([2])];
    let mut solver = Prioritized::new(w, &levels, PrioritizedSettings::default()).unwrap();
    let mut out = Allocation::new(U4);
    let preferred = SVector::from_element(0.5);
    let targets: Vec<SVector<f64, 4>> = (0..50)
        .map(|k| SVector::from_fn(|r, _| 0.4 * ((k * 4 + r) as f64 * 0.7).cos() + if r == 3 { 2.0 } else { 0.0 }))
        .collect();
    let (mut iterations, mut held) = (0, 0);
    let before = allocations();
    for v in &targets {
        solver
            .allocate(&Problem::target(&j, v, &preferred, &b), &mut out)
            .unwrap();
        iterations += out.info.iterations;
        held += out.info.saturations.len();
    }
    // One demand held for 40 ticks: the kept factors are reused and, past 16 reuses, the steps'
    // linear map is built (inside a tick) and applied.
    let last = targets[targets.len() - 1];
    for _ in 0..40 {
        solver
            .allocate(&Problem::target(&j, &last, &preferred, &b), &mut out)
            .unwrap();
    }
    let allocations = allocations() - before;
    assert!(
        held > targets.len() && iterations > 3 * targets.len(),
        "the run must saturate"
    );
    assert_eq!(allocations, 0, "the tick path allocated {allocations} times");
}
