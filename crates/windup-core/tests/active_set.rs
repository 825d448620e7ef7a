//! The exact allocator: KKT, optimality against an exhaustive search and against the other
//! allocators, warm start, degenerate data, both problem forms, bad input.

use nalgebra::{DMatrix, DVector, Dyn, SMatrix, SVector, U3};
use proptest::prelude::*;
use proptest::strategy::ValueTree;
use windup_core::{
    kkt_violation, ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, Clip, ControlAllocator, Draft, Limit,
    Problem, Quantity, SetupError, Side, Solved, TickError, TickStatus, WarmStart, Weights, WindupFeedback,
    WindupSettings,
};
use windup_testkit::{outside, raw_answer, Case, Draws};

/// Random problems with the degenerate draws the issue lists: rank-deficient J, zero rows of Q
/// and J, repeated columns, R tiny relative to JᵀQJ, single-point boxes, infinite sides.
fn case(max_m: usize, max_n: usize) -> impl Strategy<Value = Case> {
    windup_testkit::case(max_m, max_n, Draws::Degenerate)
}

fn exact(c: &Case, settings: ActiveSetSettings) -> Allocation<Dyn> {
    let mut solver = ActiveSetWls::new(c.weights(), settings);
    let mut out = Allocation::new(Dyn(c.n()));
    let b = c.bounds();
    let status = solver
        .allocate(&Problem::ideal(&c.j, &c.command, &b), &mut out)
        .unwrap();
    assert_ne!(status, TickStatus::IterationLimit);
    out
}

fn violation(c: &Case, u: &DVector<f64>) -> f64 {
    let (v, p) = c.target_and_preferred();
    let b = c.bounds();
    kkt_violation(&Problem::target(&c.j, &v, &p, &b), &c.weights(), u)
}

/// The optimum by exhaustive search over every assignment free / lower / upper (3ⁿ), each solved
/// with nalgebra's Cholesky: the first that is admissible with multipliers of the right sign.
fn exhaustive(c: &Case) -> DVector<f64> {
    let n = c.n();
    let (v, p) = c.target_and_preferred();
    let qj = DMatrix::from_diagonal(&c.q_w) * &c.j;
    let h = c.j.transpose() * &qj + DMatrix::from_diagonal(&c.r_w);
    let b = qj.transpose() * &v + c.r_w.component_mul(&p);
    let mut best: Option<(f64, DVector<f64>)> = None;
    for code in 0..3usize.pow(n as u32) {
        let mut state = vec![0u8; n];
        let mut x = code;
        for s in state.iter_mut() {
            *s = (x % 3) as u8;
            x /= 3;
        }
        if (0..n).any(|i| (state[i] == 1 && !c.lower[i].is_finite()) || (state[i] == 2 && !c.upper[i].is_finite())) {
            continue;
        }
        let mut u = DVector::from_fn(n, |i, _| match state[i] {
            1 => c.lower[i],
            2 => c.upper[i],
            _ => 0.0,
        });
        let free: Vec<usize> = (0..n).filter(|&i| state[i] == 0).collect();
        if !free.is_empty() {
            let hff = DMatrix::from_fn(free.len(), free.len(), |a, d| h[(free[a], free[d])]);
            let rhs = DVector::from_fn(free.len(), |a, _| {
                let i = free[a];
                b[i] - (0..n).filter(|&k| state[k] != 0).map(|k| h[(i, k)] * u[k]).sum::<f64>()
            });
            let x = hff.cholesky().unwrap().solve(&rhs);
            for (a, &i) in free.iter().enumerate() {
                u[i] = x[a];
            }
        }
        if !(0..n).all(|i| u[i] >= c.lower[i] - 1e-9 && u[i] <= c.upper[i] + 1e-9) {
            continue;
        }
        let cost = 0.5 * u.dot(&(&h * &u)) - b.dot(&u);
        if best.as_ref().is_none_or(|(bc, _)| cost < *bc) {
            best = Some((cost, u));
        }
    }
    best.unwrap().1
}

fn pi(c: &Case, u: &DVector<f64>) -> f64 {
    let (v, p) = c.target_and_preferred();
    let e = &c.j * u - v;
    let d = u - p;
    0.5 * (e.component_mul(&e).dot(&c.q_w) + d.component_mul(&d).dot(&c.r_w))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn the_answer_satisfies_kkt(c in case(8, 12)) {
        let settings = ActiveSetSettings::default();
        let mut solver = ActiveSetWls::new(c.weights(), settings);
        let mut out = Allocation::new(Dyn(c.n()));
        let b = c.bounds();
        let p = Problem::ideal(&c.j, &c.command, &b);
        let (raw, status) = raw_answer(&mut solver, &p, &mut out).unwrap();
        // The hook's own answer, before the final clamp, is inside the stated limits up to the
        // solver's boundary tolerance (round-off only).
        let (i, d) = outside(c.lower.as_slice(), c.upper.as_slice(), &raw);
        prop_assert!(d <= settings.boundary_tolerance(), "raw u[{i}] {d:e} outside its box");
        prop_assert_ne!(status, TickStatus::IterationLimit);
        let k = violation(&c, &out.command);
        prop_assert!(k <= 1e-9, "KKT violation {k:e}");
    }

    #[test]
    fn the_answer_is_the_exhaustive_optimum(c in case(4, 5)) {
        let out = exact(&c, ActiveSetSettings::default());
        let best = exhaustive(&c);
        let (a, b) = (pi(&c, &out.command), pi(&c, &best));
        prop_assert!(a <= b + 1e-9 * (1.0 + b.abs()), "active set {a} vs exhaustive {b}");
    }

    #[test]
    fn never_costs_more_than_windup_feedback_or_clipping(c in case(8, 12)) {
        let out = exact(&c, ActiveSetSettings::default());
        let b = c.bounds();
        let problem = Problem::ideal(&c.j, &c.command, &b);
        let mut wf = Allocation::new(Dyn(c.n()));
        WindupFeedback::new(c.weights(), WindupSettings::default()).allocate(&problem, &mut wf).unwrap();
        let mut clip = Allocation::new(Dyn(c.n()));
        Clip.allocate(&problem, &mut clip).unwrap();
        let ours = out.info.cost.unwrap();
        prop_assert!((ours - pi(&c, &out.command)).abs() <= 1e-9 * (1.0 + ours), "reported cost is PI");
        prop_assert!(ours <= wf.info.cost.unwrap() + 1e-9 * (1.0 + wf.info.cost.unwrap()), "{ours} > windup {}", wf.info.cost.unwrap());
        let clipped = pi(&c, &clip.command);
        prop_assert!(ours <= clipped + 1e-9 * (1.0 + clipped), "{ours} > clip {clipped}");
    }

    #[test]
    fn warm_start_gives_the_cold_start_answer(first in case(6, 10), shift in proptest::collection::vec(-1.0f64..1.0, 10)) {
        // Solve `first`, then a neighbouring tick with the warm solver and a cold one.
        let mut warm = ActiveSetWls::new(first.weights(), ActiveSetSettings::default());
        let mut out = Allocation::new(Dyn(first.n()));
        let b = first.bounds();
        warm.allocate(&Problem::ideal(&first.j, &first.command, &b), &mut out).unwrap();
        let mut next = first.clone();
        for (q, d) in next.command.iter_mut().zip(&shift) {
            *q += d;
        }
        let b = next.bounds();
        let problem = Problem::ideal(&next.j, &next.command, &b);
        warm.allocate(&problem, &mut out).unwrap();
        for start in [WarmStart::Empty, WarmStart::Violators] {
            let cold = exact(&next, ActiveSetSettings::default().with_warm_start(start));
            if next.r_w.min() >= 1e-4 {
                let scale = 1.0 + cold.command.amax();
                prop_assert!((&out.command - &cold.command).amax() <= 1e-9 * scale,
                    "warm {} vs {start:?} {}", out.command, cold.command);
            }
            prop_assert!((out.info.cost.unwrap() - cold.info.cost.unwrap()).abs() <= 1e-9 * (1.0 + cold.info.cost.unwrap()));
        }
    }

    #[test]
    fn the_target_form_with_v_jq_and_clamped_preferred_is_the_paper_form(c in case(6, 10)) {
        let paper = exact(&c, ActiveSetSettings::default());
        let (v, p) = c.target_and_preferred();
        let b = c.bounds();
        let mut out = Allocation::new(Dyn(c.n()));
        ActiveSetWls::new(c.weights(), ActiveSetSettings::default())
            .allocate(&Problem::target(&c.j, &v, &p, &b), &mut out)
            .unwrap();
        // With R ≪ JᵀQJ the null-space direction of J has curvature R only, so round-off moves the
        // minimiser by ~ε/R while the cost stays put: compare commands where that is small.
        if c.r_w.min() >= 1e-4 {
            let scale = 1.0 + paper.command.amax();
            prop_assert!((&out.command - &paper.command).amax() <= 1e-9 * scale);
            for (a, b) in out.info.unmet.iter().zip(&paper.info.unmet) {
                prop_assert!((a - b).abs() <= 1e-8 * (1.0 + b.abs()));
            }
        }
        prop_assert!((out.info.cost.unwrap() - paper.info.cost.unwrap()).abs() <= 1e-9 * (1.0 + paper.info.cost.unwrap()));
        prop_assert!(violation(&c, &out.command) <= 1e-9);
    }

    #[test]
    fn multipliers_are_the_prices_of_the_held_bounds(c in case(6, 10)) {
        let out = exact(&c, ActiveSetSettings::default());
        let (v, p) = c.target_and_preferred();
        let qj = DMatrix::from_diagonal(&c.q_w) * &c.j;
        let b = qj.transpose() * &v + c.r_w.component_mul(&p);
        let g = qj.transpose() * (&c.j * &out.command - v) + c.r_w.component_mul(&(&out.command - p));
        // The solver's own scale (ActiveSetSettings::kkt_tolerance): max|b| + max H_ii · max|u|.
        let h = c.j.transpose() * &qj + DMatrix::from_diagonal(&c.r_w);
        let scale = b.amax() + h.diagonal().max() * out.command.amax();
        for s in &out.info.saturations {
            let expected = if s.side == Side::Lower { g[s.actuator] } else { -g[s.actuator] };
            prop_assert!(s.multiplier.unwrap() >= -1e-9 * scale);
            prop_assert!((s.multiplier.unwrap() - expected).abs() <= 1e-9 * scale);
            let bound = if s.side == Side::Lower { c.lower[s.actuator] } else { c.upper[s.actuator] };
            prop_assert_eq!(out.command[s.actuator], bound);
        }
    }
}

#[test]
fn worked_example_holds_one_and_redistributes_exactly() {
    let j = SMatrix::<f64, 2, 3>::new(1.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    let w = Weights::new(SVector::from([1.0, 1.0]), SVector::from([0.1, 0.1, 0.1])).unwrap();
    let b = Bounds::from_bounds(
        SVector::from([-10.0; 3]),
        SVector::from([1.0, 10.0, 10.0]),
        Limit::Position,
    )
    .unwrap();
    let q = SVector::from([3.0, 0.0, 0.0]);
    let mut solver = ActiveSetWls::new(w, ActiveSetSettings::default());
    let mut out = Allocation::new(U3);
    let status = solver.allocate(&Problem::ideal(&j, &q, &b), &mut out).unwrap();
    assert_eq!(status, TickStatus::Compensated);
    // min ½(u0 + u1 − 3)² + ½·0.1(u1)² with u0 = 1: u1 = 2/1.1.
    assert_eq!(out.command[0], 1.0);
    assert!((out.command[1] - 2.0 / 1.1).abs() < 1e-12);
    assert_eq!(out.info.iterations, 1, "the violator start is already optimal");
    let s = out.info.saturations[0];
    assert_eq!((s.actuator, s.side, s.limit), (0, Side::Upper, Limit::Position));
    // λ = −g_0 = −(u0 + u1 − 3) = 3 − 1 − 2/1.1.
    assert!((s.multiplier.unwrap() - (2.0 - 2.0 / 1.1)).abs() < 1e-12);
    assert!((out.info.unmet[0] - (1.0 + 2.0 / 1.1 - 3.0)).abs() < 1e-12);
}

#[test]
fn a_wrongly_seeded_bound_whose_own_step_crosses_its_box_is_held_at_the_other_side() {
    // y = u0 − u1 asks 2.5. Both ideals lie above their boxes, but lowering u1 raises y, so the
    // start prices u1's upper bound negative; its own Newton step from 0.4 goes far below its
    // narrow box [0.2, 0.4]: the start holds it at 0.2 at once. The optimum holds both.
    let j = DMatrix::from_row_slice(1, 2, &[1.0, -1.0]);
    let w = Weights::new(DVector::from_vec(vec![1.0]), DVector::from_vec(vec![0.01, 0.01])).unwrap();
    let b = Bounds::from_bounds(
        DVector::from_vec(vec![-1.0, 0.2]),
        DVector::from_vec(vec![1.0, 0.4]),
        Limit::Rate,
    )
    .unwrap();
    let q = DVector::from_vec(vec![3.0, 0.5]);
    let mut out = Allocation::new(Dyn(2));
    let mut solver = ActiveSetWls::new(w.clone(), ActiveSetSettings::default());
    let problem = Problem::ideal(&j, &q, &b);
    solver.allocate(&problem, &mut out).unwrap();
    assert_eq!(out.command.as_slice(), &[1.0, 0.2]);
    let held: Vec<(usize, Side)> = out.info.saturations.iter().map(|s| (s.actuator, s.side)).collect();
    assert_eq!(held, [(0, Side::Upper), (1, Side::Lower)]);
    assert!(out.info.saturations.iter().all(|s| s.multiplier.unwrap() > 0.0));
    // Released instead, u1 would have taken a solve to run out of its box and a second one.
    assert_eq!(out.info.iterations, 1);
    let (v, p) = (&j * &q, DVector::from_vec(vec![1.0, 0.4]));
    let k = kkt_violation(&Problem::target(&j, &v, &p, &b), &w, &out.command);
    assert!(k < 1e-12, "{k}");
}

#[test]
fn a_held_bound_with_the_wrong_price_is_released() {
    // Both ideals lie outside the box, but with actuator 1 at its lower bound the output
    // overshoots, so the optimum pulls actuator 0 back inside: the violator start must release it.
    let j = DMatrix::from_row_slice(1, 2, &[1.0_f64, 1.0]);
    let w = Weights::new(DVector::from_vec(vec![1.0]), DVector::from_vec(vec![0.01, 0.01])).unwrap();
    let b = Bounds::from_bounds(
        DVector::from_vec(vec![-1.0, -1.0]),
        DVector::from_vec(vec![1.0, 1.0]),
        Limit::Position,
    )
    .unwrap();
    let q = DVector::from_vec(vec![1.5, -3.0]);
    let mut out = Allocation::new(Dyn(2));
    let mut solver = ActiveSetWls::new(w.clone(), ActiveSetSettings::default());
    let problem = Problem::ideal(&j, &q, &b);
    solver.allocate(&problem, &mut out).unwrap();
    // u0 = argmin ½(u0 + 0.5)² + ½·0.01(u0 − 1)².
    assert!(
        (out.command[0] - (-0.49 / 1.01)).abs() < 1e-12,
        "released: {}",
        out.command
    );
    // Priced where the start stands (nothing is free, so k = 0 < m) and released before the
    // first solve: one iteration.
    assert_eq!(out.info.iterations, 1);
    let (v, p) = (&j * &q, DVector::from_vec(vec![1.0, -1.0]));
    let k = kkt_violation(&Problem::target(&j, &v, &p, &b), &w, &out.command);
    assert!(k < 1e-12, "{k}");
    // Windup Feedback keeps it held and pays for it.
    let mut wf = Allocation::new(Dyn(2));
    WindupFeedback::new(w, WindupSettings::default())
        .allocate(&problem, &mut wf)
        .unwrap();
    assert!(out.info.cost.unwrap() < wf.info.cost.unwrap());
}

#[test]
fn the_iteration_cap_still_gives_an_admissible_command() {
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let mut capped = 0;
    for _ in 0..200 {
        let c = case(6, 12).new_tree(&mut runner).unwrap().current();
        let settings = ActiveSetSettings::default()
            .with_max_iterations(1)
            .unwrap()
            .with_warm_start(WarmStart::Empty);
        let mut solver = ActiveSetWls::new(c.weights(), settings);
        let mut out = Allocation::new(Dyn(c.n()));
        let b = c.bounds();
        let status = solver
            .allocate(&Problem::ideal(&c.j, &c.command, &b), &mut out)
            .unwrap();
        if status == TickStatus::IterationLimit {
            capped += 1;
            assert!(
                out.info.final_clamp <= 1e-12,
                "the iterate is admissible before the clamp"
            );
        }
    }
    assert!(capped > 10, "the cap must be hit in this sample ({capped})");
}

#[test]
fn bad_input_gets_typed_errors() {
    let j = SMatrix::<f64, 2, 3>::new(1.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    let w = Weights::new(SVector::from([1.0, 1.0]), SVector::from([0.1, 0.1, 0.1])).unwrap();
    let b = Bounds::from_bounds(SVector::from([-1.0; 3]), SVector::from([1.0; 3]), Limit::Position).unwrap();
    let mut solver = ActiveSetWls::new(w, ActiveSetSettings::default());
    let mut out = Allocation::new(U3);
    let nan = SVector::from([0.0, f64::NAN, 0.0]);
    let err = solver.allocate(&Problem::ideal(&j, &nan, &b), &mut out).unwrap_err();
    assert!(matches!(
        err,
        TickError::NonFinite {
            quantity: Quantity::Command,
            index: 1,
            ..
        }
    ));
    let v = SVector::from([f64::INFINITY, 0.0]);
    let p = SVector::from([0.0; 3]);
    let err = solver.allocate(&Problem::target(&j, &v, &p, &b), &mut out).unwrap_err();
    assert!(matches!(
        err,
        TickError::NonFinite {
            quantity: Quantity::Target,
            index: 0,
            ..
        }
    ));
    let mut empty = b.clone();
    empty.lower[2] = 2.0;
    let q = SVector::from([0.0; 3]);
    let err = solver.allocate(&Problem::ideal(&j, &q, &empty), &mut out).unwrap_err();
    assert!(matches!(err, TickError::EmptyBox { actuator: 2, .. }));
    let huge = SMatrix::<f64, 2, 3>::from_element(1e200);
    let q = SVector::from([1e100, 0.0, 0.0]);
    let err = solver.allocate(&Problem::ideal(&huge, &q, &b), &mut out).unwrap_err();
    assert_eq!(err, TickError::Overflow);
    assert!(matches!(
        ActiveSetSettings::<f64>::default().with_max_iterations(0),
        Err(SetupError::InvalidSetting {
            name: "max_iterations",
            ..
        })
    ));
    assert!(ActiveSetSettings::default().with_kkt_tolerance(f64::NAN).is_err());
    assert!(ActiveSetSettings::default().with_boundary_tolerance(-1.0).is_err());
}

/// A hook that writes `offset` past actuator 0's upper bound, with a stated tolerance, and counts
/// its calls: the provided `allocate` must validate before it and check its answer after it.
struct Sloppy {
    offset: f64,
    calls: usize,
}

impl ControlAllocator<nalgebra::U2, U3> for Sloppy {
    fn solve_raw(&mut self, p: &Problem<'_, nalgebra::U2, U3>, out: &mut Draft<U3>) -> Result<Solved, TickError> {
        self.calls += 1;
        out.command_clipped();
        out.command[0] = p.bounds.upper[0] + self.offset;
        Ok(Solved::exact(1))
    }

    fn boundary_tolerance(&self) -> f64 {
        1e-9
    }

    fn name(&self) -> &'static str {
        "sloppy"
    }
}

#[test]
fn the_provided_allocate_validates_first_and_refuses_an_answer_outside_the_box() {
    let j = SMatrix::<f64, 2, 3>::new(1.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    let b = Bounds::from_bounds(SVector::from([-1.0; 3]), SVector::from([1.0; 3]), Limit::Position).unwrap();
    let q = SVector::from([0.5, 0.0, 0.0]);
    let mut out = Allocation::new(U3);
    // Round-off within the tolerance: clamped, and the move reported.
    let mut s = Sloppy {
        offset: 1e-10,
        calls: 0,
    };
    s.allocate(&Problem::ideal(&j, &q, &b), &mut out).unwrap();
    assert_eq!(out.command[0], 1.0);
    assert!((out.info.final_clamp - 1e-10).abs() < 1e-15);
    // Beyond it: an error naming the actuator, not a silently clamped command.
    let mut s = Sloppy { offset: 1e-3, calls: 0 };
    let err = s.allocate(&Problem::ideal(&j, &q, &b), &mut out).unwrap_err();
    assert!(matches!(err, TickError::OutsideBox { actuator: 0, .. }), "{err:?}");
    // A non-finite command never reaches the hook.
    let bad = SVector::from([f64::NAN, 0.0, 0.0]);
    assert!(s.allocate(&Problem::ideal(&j, &bad, &b), &mut out).is_err());
    assert_eq!(s.calls, 1);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn the_sequential_scheme_in_the_target_form_is_exact_when_nothing_saturates(c in case(6, 10), v_scale in 0.0f64..3.0) {
        // A desired output and a preferred command inside the box.
        let n = c.n();
        let b = c.bounds();
        let mut p = DVector::zeros(n);
        b.clamp_into(&DVector::zeros(n), &mut p);
        let v = &c.j * &c.command * v_scale;
        let tp = Problem::target(&c.j, &v, &p, &b);
        let mut wf = Allocation::new(Dyn(n));
        let status = WindupFeedback::new(c.weights(), WindupSettings::default()).allocate(&tp, &mut wf).unwrap();
        let mut ex = Allocation::new(Dyn(n));
        ActiveSetWls::new(c.weights(), ActiveSetSettings::default()).allocate(&tp, &mut ex).unwrap();
        // Reported in the target form: the cost is ½‖Ju − v‖²_Q + ½‖u − u_p‖²_R, never below the optimum.
        prop_assert!(wf.info.cost.unwrap() >= ex.info.cost.unwrap() - 1e-9 * (1.0 + ex.info.cost.unwrap()));
        for (r, e) in wf.info.unmet.iter().enumerate() {
            let y: f64 = (0..n).map(|k| c.j[(r, k)] * wf.command[k]).sum();
            prop_assert!((e - (y - v[r])).abs() <= 1e-9 * (1.0 + y.abs() + v[r].abs()));
        }
        if status == TickStatus::Unsaturated && c.r_w.min() >= 1e-4 {
            prop_assert!((&wf.command - &ex.command).amax() <= 1e-8 * (1.0 + ex.command.amax()));
        }
    }
}

#[test]
fn soak_of_100k_seeded_ticks_is_admissible_optimal_and_within_the_stated_bound() {
    // 25 000 seeded problems up to 12 × 32 (degenerate draws included), four neighbouring ticks
    // each through one warm-started solver, and each tick again from nothing held (the start
    // furthest from most optima).
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strategy = case(12, 32);
    let tolerance = ActiveSetSettings::default().boundary_tolerance();
    let cold_settings = ActiveSetSettings::default().with_warm_start(WarmStart::Empty);
    let (mut saturated, mut worst_kkt, mut worst_raw) = (0usize, 0.0_f64, 0.0_f64);
    // (iterations, n, m, tick) of the worst tick, warm and cold; and every tick's iterations.
    let (mut worst_warm, mut worst_cold) = ((0, 0, 0, 0), (0, 0, 0, 0));
    // The worst share of its bound any tick used.
    let mut worst_share = (0.0_f64, 0, 0);
    let mut all = Vec::with_capacity(100_000);
    for k in 0..25_000 {
        let mut c = strategy.new_tree(&mut runner).unwrap().current();
        let mut solver = ActiveSetWls::new(c.weights(), ActiveSetSettings::default());
        let mut cold = ActiveSetWls::new(c.weights(), cold_settings);
        let mut out = Allocation::new(Dyn(c.n()));
        let (m, n) = c.j.shape();
        let bound = ActiveSetSettings::iteration_bound(n);
        for tick in 0..4 {
            if tick > 0 {
                for (i, q) in c.command.iter_mut().enumerate() {
                    *q += 0.1 * ((i + 3 * tick) as f64).sin();
                }
            }
            let b = c.bounds();
            let p = Problem::ideal(&c.j, &c.command, &b);
            let (raw, status) = raw_answer(&mut solver, &p, &mut out).unwrap();
            // The warm-started iterate itself, before the final clamp, is inside the stated limits.
            let (i, d) = outside(c.lower.as_slice(), c.upper.as_slice(), &raw);
            assert!(d <= tolerance, "raw u[{i}] {d:e} outside its box at tick {tick}: {c:?}");
            // The stated bound is the default cap: reaching it would end the tick unproven.
            assert_ne!(status, TickStatus::IterationLimit, "{c:?}");
            assert!(
                out.info.iterations < bound,
                "{} iterations, bound {bound}: {c:?}",
                out.info.iterations
            );
            let k_w = violation(&c, &out.command);
            assert!(k_w <= 1e-9, "KKT violation {k_w:e} at tick {tick}: {c:?}");
            worst_warm = worst_warm.max((out.info.iterations, n, m, 4 * k + tick));
            let share = out.info.iterations as f64 / bound as f64;
            if share > worst_share.0 {
                worst_share = (share, out.info.iterations, n);
            }
            all.push(out.info.iterations);
            worst_kkt = worst_kkt.max(k_w);
            worst_raw = worst_raw.max(d);
            saturated += usize::from(!out.info.saturations.is_empty());

            let status = cold.allocate(&p, &mut out).unwrap();
            assert_ne!(status, TickStatus::IterationLimit, "cold: {c:?}");
            assert!(violation(&c, &out.command) <= 1e-9, "cold at tick {tick}: {c:?}");
            worst_cold = worst_cold.max((out.info.iterations, n, m, 4 * k + tick));
            let share = out.info.iterations as f64 / bound as f64;
            if share > worst_share.0 {
                worst_share = (share, out.info.iterations, n);
            }
        }
    }
    // A soak of ticks that never saturate would prove nothing about the active set.
    assert!(saturated > 50_000, "only {saturated} of 100 000 ticks saturated");
    // The tail a loop must budget for: with zero steps holding every blocked actuator at once,
    // 59 warm ticks take 30 iterations or more (218 when each zero step held one).
    let long = all.iter().filter(|&&it| it >= 30).count();
    assert!(long < 100, "{long} warm ticks took 30 iterations or more");
    all.sort_unstable();
    eprintln!(
        "soak: {saturated} of 100 000 ticks saturated, worst KKT violation {worst_kkt:e}, worst raw distance outside \
         {worst_raw:e}; iterations warm: median {}, 99.9th percentile {}, worst {} (tick {} of {} × {}, bound {}); \
         cold (nothing held): worst {} (tick {} of {} × {}, bound {}); worst share of the bound {:.2} ({} iterations, n = {})",
        all[all.len() / 2],
        all[all.len() * 999 / 1000],
        worst_warm.0,
        worst_warm.3,
        worst_warm.2,
        worst_warm.1,
        ActiveSetSettings::iteration_bound(worst_warm.1),
        worst_cold.0,
        worst_cold.3,
        worst_cold.2,
        worst_cold.1,
        ActiveSetSettings::iteration_bound(worst_cold.1),
        worst_share.0,
        worst_share.1,
        worst_share.2,
    );
}

/// 100 consecutive unrelated 12 × 32 problems (the ideal command and the box redrawn every
/// tick, J too when `new_j`), solved by the default warm solver and by one that always starts
/// from the violators; returns (warm, cold) iterations after checking the answers agree.
fn unrelated_ticks(new_j: bool) -> (usize, usize) {
    let (m, n) = (12, 32);
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let weights = Weights::new(DVector::from_element(m, 1.0), DVector::from_element(n, 0.01)).unwrap();
    let mut warm = ActiveSetWls::new(weights.clone(), ActiveSetSettings::default());
    let cold_settings = ActiveSetSettings::default().with_warm_start(WarmStart::Violators);
    let mut cold = ActiveSetWls::new(weights, cold_settings);
    let (mut a, mut b) = (Allocation::new(Dyn(n)), Allocation::new(Dyn(n)));
    let (mut warm_iterations, mut cold_iterations) = (0, 0);
    let mut j = DMatrix::from_fn(m, n, |_, _| 2.0 * uniform() - 1.0);
    for _ in 0..100 {
        if new_j {
            j = DMatrix::from_fn(m, n, |_, _| 2.0 * uniform() - 1.0);
        }
        let q = DVector::from_fn(n, |_, _| 1.5 * (2.0 * uniform() - 1.0));
        let lo = DVector::from_fn(n, |_, _| -(0.3 + 1.2 * uniform()));
        let hi = DVector::from_fn(n, |_, _| 0.3 + 1.2 * uniform());
        let bounds = Bounds::from_bounds(lo, hi, Limit::Position).unwrap();
        let p = Problem::ideal(&j, &q, &bounds);
        warm.allocate(&p, &mut a).unwrap();
        cold.allocate(&p, &mut b).unwrap();
        let span = 1.0 + b.command.amax();
        assert!(
            (&a.command - &b.command).amax() <= 1e-9 * span,
            "{} vs {}",
            a.command,
            b.command
        );
        warm_iterations += a.info.iterations;
        cold_iterations += b.info.iterations;
    }
    eprintln!("unrelated ticks (new J: {new_j}): {warm_iterations} iterations warm, {cold_iterations} cold");
    (warm_iterations, cold_iterations)
}

/// When J jumps (redrawn every tick), the warm solver sees it on its sample of J and starts
/// from the violators at once: exactly a cold start's iterations (before the jump test it
/// spent one more on each tick that the restart caught, and more on those it did not).
#[test]
fn a_tick_whose_j_jumped_starts_cold() {
    let (warm, cold) = unrelated_ticks(true);
    assert_eq!(warm, cold, "{warm} iterations warm against {cold} cold");
}

/// With J fixed and the demand and box redrawn, the previous working set is still unrelated;
/// the restart from the violators after its first iteration keeps such a tick near a cold
/// start's cost (without it the warm solver took 2.9× the cold one's iterations on these draws).
#[test]
fn warm_start_from_an_unrelated_demand_costs_about_a_cold_start() {
    let (warm, cold) = unrelated_ticks(false);
    assert!(warm <= 2 * cold, "{warm} iterations warm against {cold} cold");
}
