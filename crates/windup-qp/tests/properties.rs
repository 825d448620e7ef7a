//! Property tests of the paper's guarantees against the Clarabel references.

use nalgebra::{DMatrix, DVector, Dyn};
use proptest::prelude::*;
use windup_core::{
    Allocate, Allocation, Bounds, ControlAllocator, MaskedGain, Problem, Side, TickError, Weights, WindupFeedback,
    WindupSettings,
};
use windup_qp::{ActiveSetQp, BoxQp, QpSettings};
use windup_testkit::{outside, raw_answer, Case, Draws};

fn case() -> impl Strategy<Value = Case> {
    windup_testkit::case(6, 8, Draws::Mild)
}

/// ∇PI(u) = JᵀQJ(u − q) + R(u − clamp(q)).
fn gradient(c: &Case, u: &DVector<f64>) -> DVector<f64> {
    let clipped = DVector::from_iterator(c.n(), (0..c.n()).map(|i| c.command[i].clamp(c.lower[i], c.upper[i])));
    let qd = DMatrix::from_diagonal(&c.q_w);
    c.j.transpose() * qd * &c.j * (u - &c.command) + c.r_w.component_mul(&(u - clipped))
}

fn scale(c: &Case) -> f64 {
    let h = c.j.transpose() * DMatrix::from_diagonal(&c.q_w) * &c.j;
    1.0 + h.amax() + c.r_w.amax()
}

fn windup(c: &Case) -> Allocation<Dyn> {
    let mut s = WindupFeedback::new(c.weights(), WindupSettings::default());
    let mut out = Allocation::new(Dyn(c.n()));
    let b = c.bounds();
    s.allocate(&Problem::ideal(&c.j, &c.command, &b), &mut out).unwrap();
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn closed_form_is_stationary_over_the_free_actuators(c in case()) {
        let mut s = WindupFeedback::new(c.weights(), WindupSettings::default());
        let mut out = Allocation::new(Dyn(c.n()));
        let b = c.bounds();
        s.solve_with_held(&Problem::ideal(&c.j, &c.command, &b), &c.held(), &mut out.command).unwrap();
        let g = gradient(&c, &out.command);
        let tol = 1e-9 * scale(&c) * (1.0 + out.command.amax() + c.command.amax());
        for i in 0..c.n() {
            if !c.mask[i] {
                prop_assert!(g[i].abs() <= tol, "dPI/du[{i}] = {} (tol {tol})", g[i]);
            }
        }
    }

    #[test]
    fn closed_form_equals_the_active_set_qp(c in case()) {
        let held = c.held();
        let b = c.bounds();
        let p = Problem::ideal(&c.j, &c.command, &b);
        let mut s = WindupFeedback::new(c.weights(), WindupSettings::default());
        let mut cf = Allocation::new(Dyn(c.n()));
        s.solve_with_held(&p, &held, &mut cf.command).unwrap();
        let mut qp = ActiveSetQp::new(c.weights(), QpSettings::default());
        let mut reference = Allocation::new(Dyn(c.n()));
        qp.solve_with_held(&p, &held, &mut reference.command).unwrap();
        let rel = (&cf.command - &reference.command).amax() / (1.0 + reference.command.amax());
        prop_assert!(rel <= 1e-8, "closed form {} vs QP {} (rel {rel})", cf.command, reference.command);
    }

    #[test]
    fn windup_equals_its_closed_form_when_every_violator_is_held(c in case()) {
        let out = windup(&c);
        let b = c.bounds();
        let violators: Vec<usize> = (0..c.n()).filter(|&i| b.excess(i, c.command[i]) != 0.0).collect();
        prop_assume!(violators.iter().all(|&i| out.info.is_saturated(i)));
        let held: Vec<(usize, Side)> = out.info.saturations.iter().map(|s| (s.actuator, s.side)).collect();
        let mut s = WindupFeedback::new(c.weights(), WindupSettings::default());
        let mut cf = Allocation::new(Dyn(c.n()));
        s.solve_with_held(&Problem::ideal(&c.j, &c.command, &b), &held, &mut cf.command).unwrap();
        let tol = 1e-9 * (1.0 + cf.command.amax());
        let clamped = DVector::from_iterator(c.n(), (0..c.n()).map(|i| cf.command[i].clamp(c.lower[i], c.upper[i])));
        prop_assert!((&out.command - clamped).amax() <= tol);
    }

    #[test]
    fn the_exact_allocator_never_costs_more_than_clarabels_box_qp(c in case()) {
        use windup_core::{ActiveSetSettings, ActiveSetWls};
        let b = c.bounds();
        let p = Problem::ideal(&c.j, &c.command, &b);
        let mut qp_out = Allocation::new(Dyn(c.n()));
        BoxQp::new(c.weights(), QpSettings::default()).allocate(&p, &mut qp_out).unwrap();
        let mut out = Allocation::new(Dyn(c.n()));
        ActiveSetWls::new(c.weights(), ActiveSetSettings::default()).allocate(&p, &mut out).unwrap();
        let (ours, clarabel) = (out.info.cost.unwrap(), qp_out.info.cost.unwrap());
        prop_assert!(ours <= clarabel + 1e-7 * (1.0 + clarabel.abs()), "exact {ours} > Clarabel {clarabel}");
    }

    #[test]
    fn box_qp_satisfies_kkt(c in case()) {
        let b = c.bounds();
        let mut qp = BoxQp::new(c.weights(), QpSettings::default());
        let mut out = Allocation::new(Dyn(c.n()));
        qp.allocate(&Problem::ideal(&c.j, &c.command, &b), &mut out).unwrap();
        prop_assert!(qp.last_polished, "the interior-point solution could not be polished");
        let g = gradient(&c, &out.command);
        let tol = 1e-9 * scale(&c) * (1.0 + out.command.amax() + c.command.amax());
        for i in 0..c.n() {
            let (u, lo, hi) = (out.command[i], c.lower[i], c.upper[i]);
            let width = 1e-12 * (1.0 + hi - lo);
            if u - lo > width && hi - u > width {
                prop_assert!(g[i].abs() <= tol, "interior u[{i}] has gradient {}", g[i]);
            } else if u - lo <= width && hi - u > width {
                prop_assert!(g[i] >= -tol, "at lower bound u[{i}] gradient {} must be >= 0", g[i]);
            } else if hi - u <= width && u - lo > width {
                prop_assert!(g[i] <= tol, "at upper bound u[{i}] gradient {} must be <= 0", g[i]);
            }
        }
    }

    #[test]
    fn every_method_s_own_answer_is_inside_the_box_before_the_final_clamp(c in case()) {
        // The hooks' answers before settling, against the stated limits: settling would clamp
        // (and check) them, so a check after `allocate` could not fail.
        let b = c.bounds();
        let p = Problem::ideal(&c.j, &c.command, &b);
        let mut out = Allocation::new(Dyn(c.n()));
        let mut allocators: [Box<dyn ControlAllocator<Dyn, Dyn>>; 3] = [
            Box::new(WindupFeedback::new(c.weights(), WindupSettings::default())),
            Box::new(MaskedGain::new(c.weights())),
            Box::new(BoxQp::new(c.weights(), QpSettings::default())),
        ];
        for a in &mut allocators {
            let (raw, _) = raw_answer(a.as_mut(), &p, &mut out).unwrap();
            let (i, d) = outside(c.lower.as_slice(), c.upper.as_slice(), &raw);
            // Each allocator's stated tolerance: 1e-12 for the sequential scheme, 0 for the two
            // that clamp their own answer.
            let tol = a.boundary_tolerance();
            prop_assert!(d <= tol, "{}: u[{i}] {d:e} outside its box (tolerance {tol:e})", a.name());
        }
    }

    #[test]
    fn scaling_q_and_r_together_leaves_the_supplement_unchanged(c in case(), alpha in 1e-3f64..1e3) {
        let a = windup(&c);
        let scaled = Case { q_w: &c.q_w * alpha, r_w: &c.r_w * alpha, ..c.clone() };
        let b = windup(&scaled);
        let tol = 1e-9 * (1.0 + a.supplemental.amax());
        prop_assert!((&a.supplemental - &b.supplemental).amax() <= tol, "{} vs {}", a.supplemental, b.supplemental);
    }

    #[test]
    fn small_r_tends_to_least_squares(c in case()) {
        // Free set = actuators not masked; needs J_F of full column rank.
        let free: Vec<usize> = (0..c.n()).filter(|&i| !c.mask[i]).collect();
        prop_assume!(!free.is_empty() && free.len() <= c.j.nrows());
        let qs = DMatrix::from_diagonal(&c.q_w.map(f64::sqrt));
        let jf = DMatrix::from_fn(c.j.nrows(), free.len(), |r, k| c.j[(r, free[k])]);
        let wjf = &qs * &jf;
        let sv = wjf.clone().singular_values();
        // The regularised answer differs from least squares by about k/σ_min² (relative), so the
        // claim is only testable where σ_min² ≫ k: σ_min ≥ 0.1 gives 1e-4 at k = 1e-6.
        prop_assume!(sv.min() >= 0.1);
        let b = c.bounds();
        let held = c.held();
        let mut fixed = c.command.clone();
        for &(i, side) in &held {
            fixed[i] = if side == Side::Upper { b.upper[i] } else { b.lower[i] };
        }
        // Least squares: min ‖√Q (J_F u_F + J_S u_S − J q)‖.
        let mut target = &c.j * &c.command;
        for &(i, _) in &held {
            target -= c.j.column(i) * fixed[i];
        }
        let ls = wjf.clone().svd(true, true).solve(&(&qs * target), 1e-14).unwrap();
        let mut errs = Vec::new();
        for k in [1e-2, 1e-4, 1e-6] {
            let w = Weights::new(c.q_w.clone(), DVector::from_element(c.n(), k)).unwrap();
            let mut s = WindupFeedback::new(w, WindupSettings::default());
            let mut out = Allocation::new(Dyn(c.n()));
            s.solve_with_held(&Problem::ideal(&c.j, &c.command, &b), &held, &mut out.command).unwrap();
            let e = free.iter().enumerate().map(|(kk, &i)| (out.command[i] - ls[kk]).abs()).fold(0.0, f64::max);
            errs.push(e);
        }
        let tol = 1e-6 * (1.0 + ls.amax());
        prop_assert!(errs[2] <= errs[0] + tol, "not converging: {errs:?}");
        prop_assert!(errs[2] <= 1e-3 * (1.0 + ls.amax()), "k = 1e-6 still {} from least squares", errs[2]);
    }
}

fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::MAX),
        Just(-f64::MAX),
        Just(f64::MIN_POSITIVE),
        Just(0.0),
        Just(-0.0),
        Just(1e300),
        Just(-1e-300),
        -1e3f64..1e3,
        any::<f64>(),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]
    #[test]
    fn arbitrary_f64_input_never_panics(
        (m, n) in (1usize..=4, 1usize..=4),
        vals in proptest::collection::vec(wild(), 4 * 4 + 4 + 4 + 4 + 4 + 4),
    ) {
        let j = DMatrix::from_iterator(m, n, vals[..m * n].iter().copied());
        let qw = DVector::from_iterator(m, vals[16..16 + m].iter().map(|v| v.abs()));
        let rw = DVector::from_iterator(n, vals[20..20 + n].iter().map(|v| v.abs()));
        let cmd = DVector::from_iterator(n, vals[24..24 + n].iter().copied());
        let lo = DVector::from_iterator(n, vals[28..28 + n].iter().copied());
        let hi = DVector::from_iterator(n, vals[32..32 + n].iter().copied());
        let Ok(w) = Weights::new(qw, rw) else { return Ok(()); };
        let mut b = Bounds::unbounded(Dyn(n));
        b.lower.copy_from(&lo);
        b.upper.copy_from(&hi);
        let p = Problem::ideal(&j, &cmd, &b);
        let mut out = Allocation::new(Dyn(n));
        let results: [Result<_, TickError>; 2] = [
            WindupFeedback::new(w.clone(), WindupSettings::default()).allocate(&p, &mut out).map(|_| out.command.clone()),
            MaskedGain::new(w).allocate(&p, &mut out).map(|_| out.command.clone()),
        ];
        // Against the limits as drawn, by plain comparisons (not the box code the clamp used).
        for u in results.into_iter().flatten() {
            prop_assert!(u.iter().all(|v| v.is_finite()));
            let (i, d) = outside(lo.as_slice(), hi.as_slice(), u.as_slice());
            prop_assert!(d == 0.0, "u[{i}] {d:e} outside [{lo}, {hi}]");
        }
    }
}

#[test]
fn box_qp_polishes_when_every_box_is_a_single_point() {
    // Shrunk from a CI failure: all seven actuators pinned at 0, one asked away from it. The
    // polish step used to release a pinned actuator whose multiplier had the "wrong" sign.
    let n = 7;
    let mut j = DMatrix::zeros(1, n);
    j[(0, 5)] = -0.0006323293054524482;
    let mut command = DVector::zeros(n);
    command[5] = -0.5160809621511945;
    let c = Case {
        j,
        q_w: DVector::from_element(1, 81.87139155969024),
        r_w: DVector::from_element(n, 0.001),
        command,
        lower: DVector::zeros(n),
        upper: DVector::zeros(n),
        mask: vec![false; n],
    };
    let b = c.bounds();
    let mut qp = BoxQp::new(c.weights(), QpSettings::default());
    let mut out = Allocation::new(Dyn(n));
    qp.allocate(&Problem::ideal(&c.j, &c.command, &b), &mut out).unwrap();
    assert!(qp.last_polished, "the interior-point solution could not be polished");
    // The command is 0 whatever the hook did (settling clamps into [0, 0]); what the hook must
    // get right is the report: every pinned actuator held, so nothing is left to compensate.
    let held: Vec<usize> = out.info.saturations.iter().map(|s| s.actuator).collect();
    assert_eq!(
        held,
        (0..n).collect::<Vec<_>>(),
        "every single-point box holds its actuator"
    );
    assert_eq!(out.info.status, windup_core::TickStatus::Exhausted);
}
