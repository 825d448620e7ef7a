//! The faer path gives the same answers as the fixed/dynamic nalgebra path.

use nalgebra::{DMatrix, DVector, Dyn};
use proptest::prelude::*;
use windup_core::{Allocate, Allocation, Bounds, Limit, OrderPolicy, Problem, Weights, WindupFeedback, WindupSettings};
use windup_faer::FaerWindup;

/// (J, Q, R, a few commands, lower, upper).
type Case = (
    DMatrix<f64>,
    DVector<f64>,
    DVector<f64>,
    Vec<DVector<f64>>,
    DVector<f64>,
    DVector<f64>,
);

fn problem() -> impl Strategy<Value = Case> {
    (1usize..=12, 1usize..=24).prop_flat_map(|(m, n)| {
        (
            proptest::collection::vec(-2.0f64..2.0, m * n).prop_map(move |v| DMatrix::from_vec(m, n, v)),
            proptest::collection::vec(0.0f64..10.0, m).prop_map(DVector::from_vec),
            proptest::collection::vec(0.01f64..5.0, n).prop_map(DVector::from_vec),
            proptest::collection::vec(
                proptest::collection::vec(-3.0f64..3.0, n).prop_map(DVector::from_vec),
                1..4,
            ),
            proptest::collection::vec(-1.5f64..-0.1, n).prop_map(DVector::from_vec),
            proptest::collection::vec(0.1f64..1.5, n).prop_map(DVector::from_vec),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]
    #[test]
    fn faer_and_nalgebra_paths_agree((j, q, r, commands, lo, hi) in problem(), by_overshoot in any::<bool>()) {
        let n = r.len();
        let w = Weights::new(q, r).unwrap();
        let order = if by_overshoot { OrderPolicy::ByOvershoot } else { OrderPolicy::Stable };
        let settings = WindupSettings::default().with_order(order);
        let mut reference = WindupFeedback::new(w.clone(), settings);
        let mut fast = FaerWindup::new(w, settings);
        let b = Bounds::from_bounds(lo, hi, Limit::Position).unwrap();
        let (mut a, mut c) = (Allocation::new(Dyn(n)), Allocation::new(Dyn(n)));
        // A short sequence, so that the stable order's memory is exercised too.
        for cmd in &commands {
            let p = Problem::ideal(&j, cmd, &b);
            reference.allocate(&p, &mut a).unwrap();
            fast.allocate(&p, &mut c).unwrap();
            let order_a: Vec<usize> = a.info.saturations.iter().map(|s| s.actuator).collect();
            let order_c: Vec<usize> = c.info.saturations.iter().map(|s| s.actuator).collect();
            prop_assert_eq!(&order_a, &order_c);
            let diff = (&a.command - &c.command).amax();
            prop_assert!(diff <= 1e-9 * (1.0 + a.command.amax()), "commands differ by {}", diff);
            prop_assert!((a.info.cost.unwrap() - c.info.cost.unwrap()).abs() <= 1e-9 * (1.0 + a.info.cost.unwrap()));
            prop_assert_eq!(a.info.status, c.info.status);
        }
    }
}

#[test]
fn large_system_agrees() {
    let (m, n) = (64, 128);
    let j = DMatrix::from_fn(m, n, |r, c| ((r * 31 + c * 17) % 23) as f64 / 11.0 - 1.0);
    let w = Weights::new(DVector::from_element(m, 1.0), DVector::from_element(n, 0.05)).unwrap();
    let cmd = DVector::from_fn(n, |i, _| if i % 4 == 0 { 3.0 } else { 0.1 * ((i % 7) as f64 - 3.0) });
    let b = Bounds::from_bounds(
        DVector::from_element(n, -1.0),
        DVector::from_element(n, 1.0),
        Limit::Position,
    )
    .unwrap();
    let p = Problem::ideal(&j, &cmd, &b);
    let (mut a, mut c) = (Allocation::new(Dyn(n)), Allocation::new(Dyn(n)));
    WindupFeedback::new(w.clone(), WindupSettings::default())
        .allocate(&p, &mut a)
        .unwrap();
    FaerWindup::new(w, WindupSettings::default())
        .allocate(&p, &mut c)
        .unwrap();
    assert!(a.info.saturations.len() >= n / 4);
    assert!((&a.command - &c.command).amax() < 1e-9);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]
    #[test]
    fn faer_kernels_give_the_exact_allocators_answer((j, q, r, commands, lo, hi) in problem()) {
        use windup_core::{ActiveSetSettings, ActiveSetWls};
        let n = r.len();
        let w = Weights::new(q, r).unwrap();
        let b = Bounds::from_bounds(lo, hi, Limit::Position).unwrap();
        let mut plain = ActiveSetWls::new(w.clone(), ActiveSetSettings::default());
        let mut faer = windup_faer::faer_active_set(w, ActiveSetSettings::default());
        let (mut a, mut f) = (Allocation::new(Dyn(n)), Allocation::new(Dyn(n)));
        for cmd in &commands {
            let p = Problem::ideal(&j, cmd, &b);
            plain.allocate(&p, &mut a).unwrap();
            faer.allocate(&p, &mut f).unwrap();
            prop_assert!((&a.command - &f.command).amax() <= 1e-9 * (1.0 + a.command.amax()));
            prop_assert!((a.info.cost.unwrap() - f.info.cost.unwrap()).abs() <= 1e-9 * (1.0 + a.info.cost.unwrap()));
        }
    }
}

#[test]
fn faer_exact_allocator_at_n_256_is_optimal() {
    use windup_core::{kkt_violation, ActiveSetSettings};
    let (m, n) = (128, 256);
    let j = DMatrix::from_fn(m, n, |r, c| {
        (((r * 7919 + c * 104729) % 1000) as f64 / 500.0 - 1.0) / 16.0
    });
    let w = Weights::new(DVector::from_element(m, 1.0), DVector::from_element(n, 1e-3)).unwrap();
    let cmd = DVector::from_fn(n, |i, _| ((i * 37) % 100) as f64 / 500.0 - 0.1);
    let mut lo = DVector::from_element(n, -0.15);
    let mut hi = DVector::from_element(n, 0.15);
    for i in (0..n).step_by(4) {
        lo[i] = cmd[i] + 0.05;
        hi[i] = cmd[i] + 0.05;
    }
    let b = Bounds::from_bounds(lo, hi, Limit::Position).unwrap();
    let mut solver = windup_faer::faer_active_set(w.clone(), ActiveSetSettings::default());
    let mut out = Allocation::new(Dyn(n));
    solver.allocate(&Problem::ideal(&j, &cmd, &b), &mut out).unwrap();
    let mut p = DVector::zeros(n);
    b.clamp_into(&cmd, &mut p);
    let v = &j * &cmd;
    let k = kkt_violation(&Problem::target(&j, &v, &p, &b), &w, &out.command);
    assert!(k <= 1e-9, "{k:e}");
    assert!(out.info.saturations.len() >= n / 4);
}
