//! A failed tick changes nothing: after a good tick that held actuators and left demand unmet,
//! a tick that fails (finite data that overflows inside the solver, or overflows only when the
//! driver settles the hook's answer) leaves the report as the good tick wrote it, and the next
//! tick starts from the good tick's warm start: it answers, bit for bit, what an allocator that
//! never saw the failure answers.

use nalgebra::{DMatrix, DVector, Dyn};
use windup_core::{
    ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, ControlAllocator, Level, Limit, LinearPlant,
    Prioritized, PrioritizedSettings, Problem, RefineSettings, Refined, TickError, TickInfo, Weights, WindupFeedback,
    WindupSettings,
};

/// Four outputs, five actuators; boxes [-1, 1] except actuator 3's [-0.2, 0.4].
fn jacobian() -> DMatrix<f64> {
    DMatrix::from_row_slice(
        4,
        5,
        &[
            1.0, 0.5, 0.0, 0.3, -0.2, //
            0.0, 1.0, 0.4, -0.1, 0.6, //
            0.2, 0.0, 1.0, 0.7, 0.1, //
            -0.3, 0.2, 0.1, 1.0, 0.9,
        ],
    )
}

fn bounds() -> Bounds<Dyn> {
    let lower = DVector::from_vec(vec![-1.0, -1.0, -1.0, -0.2, -1.0]);
    let upper = DVector::from_vec(vec![1.0, 1.0, 1.0, 0.4, 1.0]);
    Bounds::from_bounds(lower, upper, Limit::Position).unwrap()
}

fn weights() -> Weights<Dyn, Dyn> {
    Weights::new(
        DVector::from_vec(vec![1.0, 2.0, 1.0, 0.5]),
        DVector::from_vec(vec![1e-3; 5]),
    )
    .unwrap()
}

/// The ticks: a good one that saturates (in the paper's form, so every allocator takes it),
/// three that fail, and the next good one.
struct Ticks {
    j: DMatrix<f64>,
    huge_j: DMatrix<f64>,
    good: DVector<f64>,
    overflowing: DVector<f64>,
    output: DVector<f64>,
    far: DVector<f64>,
    next: DVector<f64>,
}

fn ticks() -> Ticks {
    Ticks {
        j: jacobian(),
        // |J|² beyond f64: overflows inside the hook.
        huge_j: jacobian() * 1e200,
        good: DVector::from_vec(vec![1.8, -0.4, 0.9, 1.2, -1.5]),
        // Finite and solvable (every actuator held), but the unmet demand's cost, Q·e², is
        // beyond f64: for the allocators that get that far it is the settling that fails,
        // after the hook staged its warm start. The saturation order differs from the good
        // tick's, so a leaked warm start would change the next tick.
        overflowing: DVector::from_vec(vec![-3e155, 2e155, -1e155, -4e155, 5e154]),
        // The control-allocation form with a preferred command whose R-cost, R·(u − u_p)², is
        // beyond f64 while R·u_p is not: the active set solves it (every actuator on a bound)
        // and the settling fails.
        output: DVector::from_vec(vec![0.3, -0.2, 0.1, 0.4]),
        far: DVector::from_vec(vec![-2e160, 1e160, 3e160, -1e160, 2e160]),
        next: DVector::from_vec(vec![1.7, -0.5, 1.0, 1.1, -1.4]),
    }
}

/// Everything a report holds.
#[derive(Debug, PartialEq)]
struct Report {
    command: DVector<f64>,
    supplemental: DVector<f64>,
    clipped: DVector<f64>,
    info: TickInfo,
}

fn report(out: &Allocation<Dyn>) -> Report {
    Report {
        command: out.command.clone(),
        supplemental: out.supplemental.clone(),
        clipped: out.clipped.clone(),
        info: out.info.clone(),
    }
}

/// Drive `make()` through good → each failing tick → next, and a twin through good → next.
/// `target_form`: the allocator takes the control-allocation form.
fn a_failed_tick_changes_nothing<A: ControlAllocator<Dyn, Dyn>>(target_form: bool, make: impl Fn() -> A) {
    let t = ticks();
    let b = bounds();
    let mut solver = make();
    let mut out = Allocation::new(Dyn(5));
    solver.allocate(&Problem::ideal(&t.j, &t.good, &b), &mut out).unwrap();
    let good = report(&out);
    let name = solver.name();
    assert!(
        !good.info.saturations.is_empty() && good.info.unmet.iter().any(|e| e.abs() > 1e-3),
        "{name}: the good tick must hold actuators and leave demand unmet: {:?}",
        good.info
    );
    let zero = DVector::zeros(5);
    let mut failing = vec![
        ("an overflowing J", Problem::ideal(&t.huge_j, &t.good, &b)),
        ("an overflowing output cost", Problem::ideal(&t.j, &t.overflowing, &b)),
    ];
    if target_form {
        failing.push((
            "an overflowing actuator cost",
            Problem::target(&t.j, &t.output, &t.far, &b),
        ));
        failing.push((
            "an overflowing J in the control-allocation form",
            Problem::target(&t.huge_j, &t.output, &zero, &b),
        ));
    }
    for (what, problem) in failing {
        let err = solver.allocate(&problem, &mut out).unwrap_err();
        assert_eq!(err, TickError::Overflow, "{name}, {what}");
        assert_eq!(report(&out), good, "{name}: the report after {what}");
        // Refused from a cold start too, not answered as if J were 0.
        let mut fresh = Allocation::new(Dyn(5));
        let err = make().allocate(&problem, &mut fresh).unwrap_err();
        assert_eq!(err, TickError::Overflow, "{name}, {what}, cold");
    }
    solver.allocate(&Problem::ideal(&t.j, &t.next, &b), &mut out).unwrap();
    let mut twin = make();
    let mut twin_out = Allocation::new(Dyn(5));
    twin.allocate(&Problem::ideal(&t.j, &t.good, &b), &mut twin_out)
        .unwrap();
    twin.allocate(&Problem::ideal(&t.j, &t.next, &b), &mut twin_out)
        .unwrap();
    assert_eq!(report(&out), report(&twin_out), "{name}: the tick after the failures");
}

#[test]
fn active_set_keeps_the_good_tick() {
    a_failed_tick_changes_nothing(true, || ActiveSetWls::new(weights(), ActiveSetSettings::default()));
}

#[test]
fn windup_feedback_keeps_the_good_tick() {
    a_failed_tick_changes_nothing(true, || WindupFeedback::new(weights(), WindupSettings::default()));
}

#[test]
fn prioritized_keeps_the_good_tick() {
    let levels = [Level::new([0, 1]).with_scale(true), Level::new([2, 3])];
    a_failed_tick_changes_nothing(true, || {
        Prioritized::new(weights(), &levels, PrioritizedSettings::default()).unwrap()
    });
}

/// Unscaled levels: rows whose squared norms overflow are refused, not answered as if J were 0.
#[test]
fn prioritized_without_scaled_levels_keeps_the_good_tick() {
    let levels = [Level::new([3]), Level::new([0, 2]), Level::new([1])];
    a_failed_tick_changes_nothing(true, || {
        Prioritized::new(weights(), &levels, PrioritizedSettings::default()).unwrap()
    });
}

#[test]
fn refined_keeps_the_good_tick() {
    let plant = LinearPlant::new(jacobian()).unwrap();
    a_failed_tick_changes_nothing(false, || {
        let first = WindupFeedback::new(weights(), WindupSettings::default());
        Refined::new(&plant, first, weights(), RefineSettings::default())
    });
}
