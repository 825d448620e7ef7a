//! A cold solve proposes its first working set by primal–dual rounds and starts from the rows
//! that proposal's plan, made feasible, meets; never from an empty working set. A warm solve
//! without acceleration rows starts from the shifted working set and the new last tick's rows
//! its start meets.

use nalgebra::Const;
use windup_horizon::BandedQp;

/// Two actuators over h ticks, H_t = I and g_t = −target(t) (each tick's optimum is its
/// target), boxes ±`bound`, rate step 0.1; returns the targets too (tick-major).
fn two_actuators(h: usize, bound: f64, target: impl Fn(usize) -> [f64; 2]) -> (BandedQp<Const<2>>, Vec<f64>) {
    let mut qp = BandedQp::new(Const::<2>, h, false).unwrap();
    qp.rate_step_mut().fill(0.1);
    qp.before_mut().fill(0.0);
    let mut targets = Vec::new();
    for t in 0..h {
        let target = target(t);
        qp.hessian_mut(t).fill_with_identity();
        let g = qp.gradient_mut(t);
        g[0] = -target[0];
        g[1] = -target[1];
        let (lo, hi) = qp.box_mut(t);
        lo.fill(-bound);
        hi.fill(bound);
        targets.extend(target);
    }
    (qp, targets)
}

/// Two actuators over 12 ticks, targets that jump by ±0.8 every tick (far past the rate step
/// 0.1) and sit partly outside the box ±1, from the targets clipped: most box and rate rows end
/// active.
fn jumping() -> BandedQp<Const<2>> {
    let (mut qp, targets) = two_actuators(12, 1.0, |t| {
        [if t % 2 == 0 { 1.4 } else { -0.6 }, if t % 3 == 0 { -1.5 } else { 0.7 }]
    });
    let guess: Vec<f64> = targets.iter().map(|v| v.clamp(-1.0, 1.0)).collect();
    qp.project(&guess);
    qp
}

#[test]
fn a_cold_solve_takes_fewer_iterations_than_the_rows_it_ends_with() {
    // From an empty working set each iteration adds at most one row, so it would take at
    // least as many iterations as rows end active.
    let mut qp = jumping();
    let outcome = qp.solve(&[]).unwrap();
    assert!(outcome.converged, "{outcome:?}");
    assert!(outcome.active >= 12, "{outcome:?}");
    assert!(outcome.iterations < outcome.active, "{outcome:?}");
}

#[test]
fn the_cold_answer_is_the_warm_one() {
    // The same problem warm-started from the cold answer's own working set: one iteration,
    // the same plan.
    let mut cold = jumping();
    cold.solve(&[]).unwrap();
    let (work, _) = cold.working_set();
    let work = work.to_vec();
    let mut warm = jumping();
    warm.project(cold.solution());
    let outcome = warm.solve(&work).unwrap();
    assert!(outcome.converged && outcome.iterations == 1, "{outcome:?}");
    for (a, b) in cold.solution().iter().zip(warm.solution()) {
        assert!((a - b).abs() <= 1e-12, "{a} vs {b}");
    }
}

#[test]
fn the_primal_dual_rounds_find_most_of_the_working_set_at_once() {
    // 22 rows end active. From the rows its projected start meets alone, the primal active set
    // takes 13 iterations here; the primal–dual rounds take the count to 4.
    let mut qp = jumping();
    let outcome = qp.solve(&[]).unwrap();
    assert!(outcome.converged && outcome.active == 22, "{outcome:?}");
    assert!(4 * outcome.iterations <= outcome.active, "{outcome:?}");
}

/// Two actuators over ticks `first..first + 8`, targets ramping by 0.3 a tick against the rate
/// step 0.1 (every rate row ends active, no box side ±10 reached): the QP `first` ticks into the
/// move.
fn ramp(first: usize) -> (BandedQp<Const<2>>, Vec<f64>) {
    two_actuators(8, 10.0, |t| {
        let ramp = 0.3 * (first + t + 1) as f64;
        [ramp, -ramp]
    })
}

#[test]
fn a_warm_start_takes_the_new_last_ticks_rows_active_at_its_start() {
    // The next QP of the move from the previous plan one tick on, its last command moved as
    // the target moves (as `HorizonAllocator` does), and the previous working set shifted: the
    // new last tick's rate rows hold at the projected start and join the shifted set, so one
    // equality solve is the optimum (without them each would enter by a zero step: 3
    // iterations).
    let (mut before, targets) = ramp(0);
    before.project(&targets);
    let first = before.solve(&[]).unwrap();
    assert!(first.converged && first.active == 14, "{first:?}");
    let mut shifted = Vec::new();
    before.shifted_working_set(&mut shifted);
    let plan = before.solution();
    let mut start = plan[2..].to_vec();
    start.extend([plan[14] + 0.3, plan[15] - 0.3]);
    let (mut next, next_targets) = ramp(1);
    next.project(&start);
    let warm = next.solve(&shifted).unwrap();
    assert!(warm.converged && warm.iterations == 1 && warm.active == 14, "{warm:?}");
    let (mut cold, _) = ramp(1);
    cold.project(&next_targets);
    cold.solve(&[]).unwrap();
    for (a, b) in cold.solution().iter().zip(next.solution()) {
        assert!((a - b).abs() <= 1e-12, "{a} vs {b}");
    }
}
