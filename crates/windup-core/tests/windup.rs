//! Behaviour and input validation of the Windup Feedback allocator.

use nalgebra::{DMatrix, DVector, Dyn, Matrix3, SMatrix, SVector, Vector3, U3};
use windup_core::{
    Allocate, Allocation, Bounds, Clip, Limit, Problem, Quantity, SetupError, Side, TickError, TickStatus, Weights,
    WindupFeedback, WindupSettings,
};

fn weights3() -> Weights<U3, U3> {
    Weights::new(Vector3::new(1.0, 1.0, 1.0), Vector3::new(0.1, 0.1, 0.1)).unwrap()
}

fn boxed(lo: [f64; 3], hi: [f64; 3]) -> Bounds<U3> {
    Bounds::from_bounds(Vector3::from(lo), Vector3::from(hi), Limit::Position).unwrap()
}

fn solve(j: &Matrix3<f64>, q: Vector3<f64>, b: &Bounds<U3>) -> Result<Allocation<U3>, TickError> {
    let mut s = WindupFeedback::new(weights3(), WindupSettings::default());
    let mut out = Allocation::new(U3);
    s.allocate(&Problem::ideal(j, &q, b), &mut out)?;
    Ok(out)
}

#[test]
fn admissible_command_passes_through() {
    let j = Matrix3::new(1.0, 0.5, 0.0, 0.0, 1.0, 0.3, 0.2, 0.0, 1.0);
    let out = solve(&j, Vector3::new(0.1, -0.2, 0.3), &boxed([-1.0; 3], [1.0; 3])).unwrap();
    assert_eq!(out.command, Vector3::new(0.1, -0.2, 0.3));
    assert_eq!(out.info.status, TickStatus::Unsaturated);
    assert_eq!(out.supplemental, Vector3::zeros());
    assert_eq!(out.info.cost.unwrap(), 0.0);
}

#[test]
fn one_saturation_matches_the_closed_form_of_eq_3() {
    // Two redundant actuators on one output: y = u0 + u1. u0 is capped at 1.
    let j = Matrix3::new(1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0);
    let out = solve(&j, Vector3::new(3.0, 0.0, 0.0), &boxed([-10.0; 3], [1.0, 10.0, 10.0])).unwrap();
    // Unmet demand 2 on u0; q*_1 = (1·1)/(1 + 0.1) · 2 for the free actuator 1.
    assert!((out.command[0] - 1.0).abs() < 1e-15);
    assert!((out.command[1] - 2.0 / 1.1).abs() < 1e-12, "{}", out.command[1]);
    assert!(out.command[2].abs() < 1e-15);
    assert_eq!(out.info.saturations.len(), 1);
    let s = out.info.saturations[0];
    assert_eq!((s.actuator, s.side, s.limit), (0, Side::Upper, Limit::Position));
    assert!((s.overshoot - 2.0).abs() < 1e-15);
    assert_eq!(out.info.status, TickStatus::Compensated);
}

#[test]
fn a_second_column_redistributes_an_overflow() {
    // y = u0 + u1 + u2; u0 and u1 capped; the overflow cascades to u2.
    let j = Matrix3::new(1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let out = solve(&j, Vector3::new(3.0, 0.9, 0.0), &boxed([-10.0; 3], [1.0, 1.0, 10.0])).unwrap();
    let order: Vec<usize> = out.info.saturations.iter().map(|s| s.actuator).collect();
    assert_eq!(order, vec![0, 1]);
    assert_eq!(out.info.iterations, 2);
    // Final answer is the optimum with u0 = u1 = 1 held: u2 = 1/(1+0.1) · (3.9 − 2).
    assert!((out.command[2] - 1.9 / 1.1).abs() < 1e-12, "{}", out.command[2]);
    // Overshoot is q − bound for every allocator; the demand redistributed is the working
    // command's excess when held: u1 asked 0.9 (inside its box), and the first column pushed
    // it past its bound before it was held.
    let (s0, s1) = (out.info.saturations[0], out.info.saturations[1]);
    assert!((s0.overshoot - 2.0).abs() < 1e-15 && (s0.redistributed.unwrap() - 2.0).abs() < 1e-15);
    assert!((s1.overshoot - (0.9 - 1.0)).abs() < 1e-15, "{}", s1.overshoot);
    assert!(s1.redistributed.unwrap() > 0.0, "{}", s1.redistributed.unwrap());
    let mut exact = windup_core::ActiveSetWls::new(weights3(), windup_core::ActiveSetSettings::default());
    let mut ex = Allocation::new(U3);
    let q = Vector3::new(3.0, 0.9, 0.0);
    let b = boxed([-10.0; 3], [1.0, 1.0, 10.0]);
    exact.allocate(&Problem::ideal(&j, &q, &b), &mut ex).unwrap();
    assert_eq!(ex.info.saturations.len(), 2);
    for s in &ex.info.saturations {
        let seq = out.info.saturations.iter().find(|t| t.actuator == s.actuator).unwrap();
        assert_eq!(s.overshoot, seq.overshoot, "one meaning of overshoot");
        assert!(s.redistributed.is_none() && s.multiplier.unwrap() >= 0.0);
    }
}

#[test]
fn all_held_reports_exhausted_and_stays_admissible() {
    let j = Matrix3::identity();
    let out = solve(&j, Vector3::new(5.0, -5.0, 5.0), &boxed([-1.0; 3], [1.0; 3])).unwrap();
    assert_eq!(out.info.status, TickStatus::Exhausted);
    assert_eq!(out.command, Vector3::new(1.0, -1.0, 1.0));
}

#[test]
fn dynamic_and_fixed_sizes_agree() {
    let j = Matrix3::new(0.3, 1.0, 0.2, -0.5, 0.4, 1.0, 1.0, 0.1, -0.3);
    let q = Vector3::new(2.0, 0.5, -1.5);
    let b = boxed([-1.0; 3], [1.0; 3]);
    let fixed = solve(&j, q, &b).unwrap();
    let w = Weights::new(DVector::from_element(3, 1.0), DVector::from_element(3, 0.1)).unwrap();
    let mut s = WindupFeedback::new(w, WindupSettings::default());
    let mut out = Allocation::new(Dyn(3));
    let jd = DMatrix::from_column_slice(3, 3, j.as_slice());
    let qd = DVector::from_column_slice(q.as_slice());
    let bd = Bounds::from_bounds(
        DVector::from_element(3, -1.0),
        DVector::from_element(3, 1.0),
        Limit::Position,
    )
    .unwrap();
    s.allocate(&Problem::ideal(&jd, &qd, &bd), &mut out).unwrap();
    for i in 0..3 {
        assert!((out.command[i] - fixed.command[i]).abs() < 1e-14);
    }
}

#[test]
fn bad_tick_input_is_a_typed_error() {
    let j = Matrix3::identity();
    let b = boxed([-1.0; 3], [1.0; 3]);
    let mut jn = j;
    jn[(1, 2)] = f64::NAN;
    assert!(matches!(
        solve(&jn, Vector3::zeros(), &b),
        Err(TickError::NonFinite {
            quantity: Quantity::Effectiveness,
            index: 7,
            ..
        })
    ));
    let mut ji = j;
    ji[(0, 0)] = f64::INFINITY;
    assert!(matches!(
        solve(&ji, Vector3::zeros(), &b),
        Err(TickError::NonFinite {
            quantity: Quantity::Effectiveness,
            ..
        })
    ));
    assert!(matches!(
        solve(&j, Vector3::new(0.0, f64::NAN, 0.0), &b),
        Err(TickError::NonFinite {
            quantity: Quantity::Command,
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        solve(&j, Vector3::new(0.0, f64::NEG_INFINITY, 0.0), &b),
        Err(TickError::NonFinite {
            quantity: Quantity::Command,
            ..
        })
    ));
    let mut empty = b.clone();
    empty.lower[2] = 2.0;
    assert!(matches!(
        solve(&j, Vector3::zeros(), &empty),
        Err(TickError::EmptyBox { actuator: 2, .. })
    ));
    let mut nan_box = b.clone();
    nan_box.upper[0] = f64::NAN;
    assert!(matches!(
        solve(&j, Vector3::zeros(), &nan_box),
        Err(TickError::NonFinite {
            quantity: Quantity::UpperBound,
            ..
        })
    ));
    // The clipping allocator validates too.
    let mut out = Allocation::new(U3);
    assert!(Allocate::<U3, U3>::allocate(&mut Clip, &Problem::ideal(&j, &Vector3::zeros(), &empty), &mut out).is_err());
}

#[test]
fn mismatched_dimensions_are_a_typed_error() {
    let w = Weights::new(DVector::from_element(3, 1.0), DVector::from_element(4, 1.0)).unwrap();
    let mut s = WindupFeedback::new(w, WindupSettings::default());
    let mut out = Allocation::new(Dyn(4));
    let bd = Bounds::from_bounds(
        DVector::from_element(4, -1.0),
        DVector::from_element(4, 1.0),
        Limit::Position,
    )
    .unwrap();
    let q = DVector::zeros(4);
    let wrong_j = DMatrix::zeros(2, 4);
    assert!(matches!(
        s.allocate(&Problem::ideal(&wrong_j, &q, &bd), &mut out),
        Err(TickError::DimensionMismatch {
            quantity: Quantity::Effectiveness,
            expected: 3,
            found: 2
        })
    ));
    let j = DMatrix::zeros(3, 4);
    let short_q = DVector::zeros(3);
    assert!(matches!(
        s.allocate(&Problem::ideal(&j, &short_q, &bd), &mut out),
        Err(TickError::DimensionMismatch {
            quantity: Quantity::Command,
            ..
        })
    ));
    let short_b = Bounds::from_bounds(
        DVector::from_element(3, -1.0),
        DVector::from_element(3, 1.0),
        Limit::Position,
    )
    .unwrap();
    assert!(matches!(
        s.allocate(&Problem::ideal(&j, &q, &short_b), &mut out),
        Err(TickError::DimensionMismatch { .. })
    ));
    let mut small_out = Allocation::new(Dyn(2));
    assert!(s.allocate(&Problem::ideal(&j, &q, &bd), &mut small_out).is_err());
}

#[test]
fn bad_weights_and_settings_are_setup_errors() {
    let bad_r = Weights::new(Vector3::new(1.0, 1.0, 1.0), Vector3::new(1.0, 0.0, 1.0));
    assert_eq!(bad_r, Err(SetupError::InvalidActuatorWeight { index: 1, value: 0.0 }));
    assert!(matches!(
        Weights::new(Vector3::new(1.0, 1.0, 1.0), Vector3::new(1.0, -2.0, 1.0)),
        Err(SetupError::InvalidActuatorWeight { .. })
    ));
    assert!(matches!(
        Weights::new(Vector3::new(1.0, 1.0, 1.0), Vector3::new(f64::NAN, 1.0, 1.0)),
        Err(SetupError::InvalidActuatorWeight { .. })
    ));
    assert_eq!(
        Weights::new(Vector3::new(1.0, -1e-9, 1.0), Vector3::new(1.0, 1.0, 1.0)),
        Err(SetupError::InvalidOutputWeight { index: 1, value: -1e-9 })
    );
    assert!(matches!(
        Weights::new(Vector3::new(f64::INFINITY, 1.0, 1.0), Vector3::new(1.0, 1.0, 1.0)),
        Err(SetupError::InvalidOutputWeight { .. })
    ));
    // Q = 0 is allowed (positive semidefinite).
    assert!(Weights::new(Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 1.0, 1.0)).is_ok());
    assert!(WindupSettings::default().with_boundary_tolerance(-1.0).is_err());
    assert!(WindupSettings::default().with_boundary_tolerance(f64::NAN).is_err());
    assert!(windup_core::PositionLimiter::new(Vector3::new(0.0, 2.0, 0.0), Vector3::new(1.0, 1.0, 1.0)).is_err());
    assert!(windup_core::RateLimiter::new(Vector3::new(1.0, -1.0, 1.0)).is_err());
}

#[test]
fn rank_deficient_jacobian_still_solves() {
    // Appendix B: R > 0 makes the masked matrix invertible whatever J's rank.
    let j = SMatrix::<f64, 3, 3>::from_row_slice(&[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0]);
    let out = solve(&j, SVector::<f64, 3>::new(4.0, 0.0, 0.0), &boxed([-1.0; 3], [1.0; 3])).unwrap();
    assert!(out.command.iter().all(|v| v.abs() <= 1.0));
    assert_eq!(out.info.saturations[0].actuator, 0);
}

#[test]
fn windup_cascade_matches_a_direct_solve_for_its_held_set() {
    // Six actuators, three outputs: several stages exercise the column downdates.
    let j = SMatrix::<f64, 3, 6>::from_row_slice(&[
        1.0, 0.8, 0.1, -0.3, 0.5, 0.2, //
        0.0, 0.4, 1.0, 0.7, -0.2, 0.1, //
        0.3, -0.1, 0.2, 0.9, 1.0, -0.6,
    ]);
    let (qw, rw) = (
        SVector::<f64, 3>::new(2.0, 1.0, 0.5),
        SVector::<f64, 6>::from_element(0.05),
    );
    let w = Weights::new(qw, rw).unwrap();
    let q = SVector::<f64, 6>::new(3.0, -3.0, 3.0, 0.5, -0.5, 0.2);
    let b = Bounds::from_bounds(
        SVector::<f64, 6>::from_element(-1.0),
        SVector::<f64, 6>::from_element(1.0),
        Limit::Position,
    )
    .unwrap();
    let mut s = WindupFeedback::new(w, WindupSettings::default());
    let mut out = Allocation::new(nalgebra::U6);
    s.allocate(&Problem::ideal(&j, &q, &b), &mut out).unwrap();
    assert!(out.info.saturations.len() >= 3, "{:?}", out.info.saturations);
    // The sequential scheme's answer for its held set S: u_S at the bounds, and over the free
    // set the minimiser of ½‖J(u − q)‖²_Q + ½‖u − q‖²_R — one direct dense solve.
    let h = j.transpose() * SMatrix::<f64, 3, 3>::from_diagonal(&qw) * j + SMatrix::<f64, 6, 6>::from_diagonal(&rw);
    let mut u = q;
    for sat in &out.info.saturations {
        u[sat.actuator] = if sat.side == Side::Upper { 1.0 } else { -1.0 };
    }
    let free: Vec<usize> = (0..6).filter(|&i| !out.info.is_saturated(i)).collect();
    let hff = DMatrix::from_fn(free.len(), free.len(), |a, c| h[(free[a], free[c])]);
    let rhs = DVector::from_fn(free.len(), |a, _| {
        -(0..6).map(|k| h[(free[a], k)] * (u[k] - q[k])).sum::<f64>()
    });
    let x = hff.cholesky().unwrap().solve(&rhs);
    for (a, &i) in free.iter().enumerate() {
        u[i] = q[i] + x[a];
    }
    for i in 0..6 {
        assert!((out.command[i] - u[i]).abs() < 1e-12, "{} vs {}", out.command, u);
    }
}
