//! A clone is the allocator it copies: after ticks that held actuators, a cloned solver and a
//! cloned report answer the next ticks as the originals do, bit for bit. (A cloned `Vec` keeps
//! only its length, not the room a tick fills without allocating; the tick must still hold every
//! actuator it holds.)

use nalgebra::{DMatrix, DVector, Dyn};
use windup_core::{
    ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, ControlAllocator, Level, Limit, Prioritized,
    PrioritizedSettings, Problem, Weights,
};

/// Three outputs, six actuators in [-1, 1], and demands beyond what the box allows.
fn run<A: ControlAllocator<Dyn, Dyn> + Clone>(mut solver: A) {
    let j = DMatrix::from_row_slice(
        3,
        6,
        &[
            1.0, 0.5, -0.2, 0.3, 0.0, 0.8, //
            0.1, 1.0, 0.4, -0.6, 0.9, 0.2, //
            -0.3, 0.2, 1.0, 0.5, 0.4, -0.7,
        ],
    );
    let b = Bounds::from_bounds(
        DVector::from_element(6, -1.0),
        DVector::from_element(6, 1.0),
        Limit::Position,
    )
    .unwrap();
    let demand = |k: f64| DVector::from_fn(6, |i, _| 1.6 * (1.3 * i as f64 + 0.7 * k).sin());
    let mut out = Allocation::new(Dyn(6));
    for k in 0..3 {
        solver
            .allocate(&Problem::ideal(&j, &demand(k as f64), &b), &mut out)
            .unwrap();
    }
    let name = solver.name();
    assert!(
        !out.info.saturations.is_empty(),
        "{name}: the ticks must hold actuators"
    );
    let (mut copy, mut copy_out) = (solver.clone(), out.clone());
    for k in 3..8 {
        let q = demand(k as f64);
        solver.allocate(&Problem::ideal(&j, &q, &b), &mut out).unwrap();
        copy.allocate(&Problem::ideal(&j, &q, &b), &mut copy_out).unwrap();
        assert!(
            !out.info.saturations.is_empty(),
            "{name}, tick {k}: the ticks must hold actuators"
        );
        assert_eq!(copy_out, out, "{name}, tick {k}: the clone's answer");
    }
}

fn weights() -> Weights<Dyn, Dyn> {
    Weights::new(DVector::from_vec(vec![1.0, 2.0, 0.5]), DVector::from_element(6, 1e-3)).unwrap()
}

#[test]
fn a_cloned_active_set_answers_as_the_original() {
    run(ActiveSetWls::new(weights(), ActiveSetSettings::default()));
}

#[test]
fn a_cloned_prioritized_allocator_answers_as_the_original() {
    let levels = [Level::new([0, 1]).with_scale(true), Level::new([2])];
    run(Prioritized::new(weights(), &levels, PrioritizedSettings::default()).unwrap());
}
