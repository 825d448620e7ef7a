//! Rotor geometry, the checked pseudo-inverse over PX4's quad and random geometries, and the
//! motor-loss matrix: every single-motor and every opposite-pair loss on quad, hexa and octo.

use nalgebra::{DMatrix, DVector, Dyn};
use proptest::prelude::*;
use windup_core::{ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, Limit, Problem, Weights};
use windup_multirotor::{effectiveness, geometry, pseudo_inverse, spectral_norm, Px4Desaturation, Px4Settings, Rotor};

/// ‖J·J⁺ − I‖ (max entry).
fn right_inverse_error(j: &DMatrix<f64>) -> f64 {
    let p = pseudo_inverse(j, 0.0).unwrap();
    (j * &p.matrix - DMatrix::identity(j.nrows(), j.nrows())).amax()
}

#[test]
fn px4_test_quad_effectiveness_and_its_inverse() {
    let j = effectiveness(&geometry::px4_test_quad()).unwrap();
    // Rows: roll = −y·(−1)… as PX4 computes c_t (p × a) − c_t k_m a with a = (0, 0, −1).
    assert_eq!(j.row(0).iter().copied().collect::<Vec<_>>(), vec![-1.0, 1.0, 1.0, -1.0]);
    assert_eq!(j.row(1).iter().copied().collect::<Vec<_>>(), vec![1.0, -1.0, 1.0, -1.0]);
    assert_eq!(
        j.row(2).iter().copied().collect::<Vec<_>>(),
        vec![0.05, 0.05, -0.05, -0.05]
    );
    assert_eq!(j.row(5).iter().copied().collect::<Vec<_>>(), vec![-1.0; 4]);
    // The four reachable rows (roll, pitch, yaw, z) are inverted to round-off.
    let reachable = j.select_rows(&[0, 1, 2, 5]);
    let err = right_inverse_error(&reachable);
    assert!(err <= 1e-12, "‖J·J⁺ − I‖ = {err:e}");
    let p = pseudo_inverse(&j, 0.0).unwrap();
    assert_eq!(p.rank, 4);
    assert_eq!(p.unreachable_axes, vec![3, 4], "a flat quad has no side force");
    assert!((p.singular_values[3] - 0.1).abs() < 1e-12, "{:?}", p.singular_values);
}

fn tilted_geometry() -> impl Strategy<Value = Vec<Rotor>> {
    (6usize..=12).prop_flat_map(|n| {
        proptest::collection::vec(
            (
                (-1.0f64..1.0, -1.0f64..1.0, -0.2f64..0.2),
                (-0.5f64..0.5, -0.5f64..0.5),
                0.5f64..2.0,
                prop_oneof![-0.1f64..-0.01, 0.01f64..0.1],
            ),
            n,
        )
        .prop_map(|rs| {
            rs.into_iter()
                .map(|((x, y, z), (ax, ay), ct, km)| Rotor {
                    position: [x, y, z],
                    axis: [ax, ay, -1.0],
                    thrust_coef: ct,
                    moment_ratio: km,
                })
                .collect()
        })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]
    #[test]
    fn random_geometries_are_inverted_to_round_off(rotors in tilted_geometry()) {
        let j = effectiveness(&rotors).unwrap();
        let p = pseudo_inverse(&j, 0.0).unwrap();
        // Tilted rotors in general position reach all six axes.
        prop_assume!(p.rank == 6 && p.singular_values[5] > 1e-3 * p.singular_values[0]);
        let err = right_inverse_error(&j);
        prop_assert!(err <= 1e-12, "‖J·J⁺ − I‖ = {err:e}, singular values {:?}", p.singular_values);
    }
}

/// An m × n matrix of rank `rank` (a product of random m × rank and rank × n factors).
fn low_rank() -> impl Strategy<Value = DMatrix<f64>> {
    (1usize..=6, 1usize..=8, 1usize..=6).prop_flat_map(|(m, n, r)| {
        let r = r.min(m).min(n);
        (
            proptest::collection::vec(-2.0..2.0_f64, m * r),
            proptest::collection::vec(-2.0..2.0_f64, r * n),
        )
            .prop_map(move |(a, b)| DMatrix::from_vec(m, r, a) * DMatrix::from_vec(r, n, b))
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]
    #[test]
    fn tall_wide_and_rank_deficient_matrices_satisfy_the_penrose_conditions(j in low_rank()) {
        let p = pseudo_inverse(&j, 0.0);
        prop_assert!(p.is_ok(), "{j}: {p:?}");
        let p = p.unwrap();
        let x = &p.matrix;
        let scale = j.amax().max(1e-300);
        // J·X·J = J and X·J·X = X, to round-off.
        prop_assert!((&j * x * &j - &j).amax() <= 1e-9 * scale, "rank {}", p.rank);
        prop_assert!((x * &j * x - x).amax() <= 1e-9 * x.amax().max(1e-300) * (1.0 + x.amax() * scale));
    }
}

/// A vehicle of the failure matrix: name, rotors, opposite pairs.
type Vehicle = (&'static str, Vec<Rotor>, Vec<(usize, usize)>);

/// The failure matrix's vehicles; c_t = 1 (command in newtons).
fn vehicles() -> Vec<Vehicle> {
    vec![
        ("quad x", geometry::quad_x(0.25, 1.0, 0.016), vec![(0, 1), (2, 3)]),
        (
            "hexa x",
            geometry::hexa_x(0.25, 1.0, 0.016),
            (0..3).map(|k| (k, k + 3)).collect(),
        ),
        (
            "octo x",
            geometry::octo_x(0.3, 1.0, 0.016),
            (0..4).map(|k| (k, k + 4)).collect(),
        ),
    ]
}

fn losses(n: usize, pairs: &[(usize, usize)]) -> Vec<Vec<usize>> {
    let mut all: Vec<Vec<usize>> = (0..n).map(|k| vec![k]).collect();
    all.extend(pairs.iter().map(|&(a, b)| vec![a, b]));
    all
}

fn dead_box(n: usize, dead: &[usize], max: f64) -> Bounds<Dyn> {
    let mut b = Bounds::from_bounds(DVector::zeros(n), DVector::from_element(n, max), Limit::Position).unwrap();
    for &k in dead {
        b.pin(k, 0.0, Limit::Frozen);
    }
    b
}

#[test]
fn every_motor_loss_keeps_gains_bounded_and_zero_demand_at_zero() {
    for (name, rotors, pairs) in vehicles() {
        let j = effectiveness(&rotors).unwrap();
        let n = j.ncols();
        let healthy_gain = spectral_norm(&pseudo_inverse(&j, 0.0).unwrap().matrix);
        for dead in losses(n, &pairs) {
            let b = dead_box(n, &dead, 10.0);
            let zero = DVector::zeros(6);
            let trim = DVector::zeros(n);
            let p = Problem::target(&j, &zero, &trim, &b);
            // The PX4-style baseline.
            let mut px4 = Px4Desaturation::new(&j, vec![0.0; n], vec![10.0; n], Px4Settings::default()).unwrap();
            let mut out = Allocation::new(Dyn(n));
            px4.allocate(&p, &mut out).unwrap();
            assert!(
                out.command.iter().all(|&u| u == 0.0),
                "{name} {dead:?}: zero demand gave {}",
                out.command
            );
            let gain = spectral_norm(px4.mix().unwrap());
            assert!(
                gain <= 10.0 * healthy_gain,
                "{name} {dead:?}: gain {gain} vs healthy {healthy_gain}"
            );
            // The analysis says the same as the baseline's mix.
            let loss = windup_multirotor::MotorLoss::analyse(&j, &dead).unwrap();
            assert!(loss.gain_ratio <= 10.0 + 1e-9, "{name} {dead:?}: {loss:?}");
            assert_eq!(loss.unreachable_axes, px4.unreachable_axes());
            // The paper's scheme in the wrench form: zero demand stays at zero too.
            let w6 = Weights::new(
                DVector::from_vec(vec![10.0, 10.0, 10.0, 1.0, 1.0, 1.0]),
                DVector::from_element(n, 1e-3),
            )
            .unwrap();
            windup_core::WindupFeedback::new(w6, windup_core::WindupSettings::default())
                .allocate(&p, &mut out)
                .unwrap();
            assert!(
                out.command.iter().all(|&u| u == 0.0),
                "{name} {dead:?} windup: {}",
                out.command
            );
            // A flat vehicle that loses a motor keeps at most four axes; the baseline says so.
            assert!(px4.unreachable_axes().contains(&3) && px4.unreachable_axes().contains(&4));
            if name == "quad x" {
                assert!(
                    px4.unreachable_axes().len() >= 3,
                    "{dead:?}: {:?}",
                    px4.unreachable_axes()
                );
            }
            // The exact allocator: zero demand stays at zero; its gain (probed column by column
            // through the allocator, box wide open) stays bounded too.
            let w = Weights::new(
                DVector::from_vec(vec![10.0, 10.0, 10.0, 1.0, 1.0, 1.0]),
                DVector::from_element(n, 1e-3),
            )
            .unwrap();
            let mut exact = ActiveSetWls::new(w, ActiveSetSettings::default());
            exact.allocate(&p, &mut out).unwrap();
            assert!(
                out.command.iter().all(|&u| u == 0.0),
                "{name} {dead:?} exact: {}",
                out.command
            );
            let mut open = Bounds::from_bounds(
                DVector::from_element(n, -1e6),
                DVector::from_element(n, 1e6),
                Limit::Position,
            )
            .unwrap();
            for &k in &dead {
                open.pin(k, 0.0, Limit::Frozen);
            }
            let mut g = DMatrix::zeros(n, 6);
            for axis in 0..6 {
                let mut v = DVector::zeros(6);
                v[axis] = 1.0;
                let probe = Problem::target(&j, &v, &trim, &open);
                exact.allocate(&probe, &mut out).unwrap();
                g.set_column(axis, &out.command);
            }
            let exact_gain = spectral_norm(&g);
            assert!(
                exact_gain <= 10.0 * healthy_gain,
                "{name} {dead:?}: exact gain {exact_gain} vs {healthy_gain}"
            );
        }
    }
}
