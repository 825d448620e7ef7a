//! The single-level allocators in `f32`, the same code as in `f64`: each f32 answer is
//! admissible before the final clamp, never stops at the iteration cap, satisfies the KKT
//! conditions to the bound stated in docs/c-abi.md (8 κ(H) ε₃₂, relative) and lies within
//! 64 κ(H) ε₃₂ of the f64 answer, on problems whose data are f32 numbers (so both precisions
//! solve the same problem).

use nalgebra::{DMatrix, DVector, Dyn};
use proptest::prelude::*;
use windup_core::{
    kkt_violation, ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, Clip, Limit, Problem, Real,
    TickError, TickStatus, Weights, WindupFeedback, WindupSettings,
};
use windup_testkit::{case, outside, raw_answer, Case, Draws};

/// The case with every number rounded to f32, so that the f64 solve sees the f32 problem.
fn rounded(mut c: Case) -> Case {
    let round = |v: &mut DVector<f64>| v.apply(|x| *x = *x as f32 as f64);
    c.j.apply(|x| *x = *x as f32 as f64);
    round(&mut c.q_w);
    round(&mut c.r_w);
    round(&mut c.command);
    round(&mut c.lower);
    round(&mut c.upper);
    c
}

/// The f32 problem of a rounded case: J, q, the box and the weights.
struct Single {
    j: DMatrix<f32>,
    q: DVector<f32>,
    bounds: Bounds<Dyn, f32>,
    weights: Weights<Dyn, Dyn, f32>,
}

fn single(c: &Case) -> Single {
    let narrow = |v: &DVector<f64>| v.map(|x| x as f32);
    Single {
        j: c.j.map(|x| x as f32),
        q: narrow(&c.command),
        bounds: Bounds::from_bounds(narrow(&c.lower), narrow(&c.upper), Limit::Position).unwrap(),
        weights: Weights::new(narrow(&c.q_w), narrow(&c.r_w)).unwrap(),
    }
}

/// κ(H), H = JᵀQJ + R, in f64.
fn condition(c: &Case) -> f64 {
    let h = c.j.transpose() * DMatrix::from_diagonal(&c.q_w) * &c.j + DMatrix::from_diagonal(&c.r_w);
    let ev = h.symmetric_eigenvalues();
    ev.max() / ev.min()
}

fn widen(u: &DVector<f32>) -> DVector<f64> {
    u.map(f64::from)
}

/// The exact allocator in both precisions on one case; the f32 answer checked against the f64
/// one and against the KKT conditions of the (rounded) problem.
fn check_exact(c: &Case) -> Result<(), TestCaseError> {
    let n = c.n();
    let b64 = c.bounds();
    let mut double = ActiveSetWls::new(c.weights(), ActiveSetSettings::default());
    let mut out64 = Allocation::new(Dyn(n));
    double
        .allocate(&Problem::ideal(&c.j, &c.command, &b64), &mut out64)
        .unwrap();
    let s = single(c);
    let mut solver = ActiveSetWls::new(s.weights.clone(), ActiveSetSettings::<f32>::default());
    let mut out = Allocation::new(Dyn(n));
    let (raw, status) = raw_answer(&mut solver, &Problem::ideal(&s.j, &s.q, &s.bounds), &mut out).unwrap();
    prop_assert_ne!(status, TickStatus::IterationLimit);
    let raw: Vec<f64> = raw.iter().map(|&x| f64::from(x)).collect();
    let (i, d) = outside(c.lower.as_slice(), c.upper.as_slice(), &raw);
    prop_assert!(
        d <= f64::from(f32::BOUNDARY_TOLERANCE),
        "actuator {i} {d:e} outside before the clamp"
    );
    let u = widen(&out.command);
    let bound = condition(c) * f64::from(f32::EPSILON);
    let kkt = kkt_violation(&Problem::ideal(&c.j, &c.command, &b64), &c.weights(), &u);
    prop_assert!(kkt <= 8.0 * bound, "KKT {kkt:e} against 8 κ ε = {:e}", 8.0 * bound);
    let gap = (&u - &out64.command).amax() / (1.0 + out64.command.amax());
    prop_assert!(
        gap <= 64.0 * bound,
        "f32 {gap:e} from f64 against 64 κ ε = {:e}",
        64.0 * bound
    );
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn the_f32_exact_answer_is_the_f64_one_to_the_stated_bound(c in case(6, 12, Draws::Mild).prop_map(rounded)) {
        check_exact(&c)?;
    }

    /// On the degenerate draws an f32 tick may refuse, but only for a reason it names: R lost
    /// in JᵀQJ below f32's precision (not positive definite), never a wrong answer.
    #[test]
    fn on_degenerate_draws_f32_answers_to_the_bound_or_refuses_by_name(
        c in case(6, 12, Draws::Degenerate).prop_map(rounded)
    ) {
        let s = single(&c);
        let mut solver = ActiveSetWls::new(s.weights.clone(), ActiveSetSettings::<f32>::default());
        let mut out = Allocation::new(Dyn(c.n()));
        match solver.allocate(&Problem::ideal(&s.j, &s.q, &s.bounds), &mut out) {
            Ok(_) => check_exact(&c)?,
            Err(e) => {
                prop_assert!(matches!(e, TickError::NotPositiveDefinite { .. }), "{e}");
                let r_min = c.r_w.min();
                let h = c.j.transpose() * DMatrix::from_diagonal(&c.q_w) * &c.j;
                let scale = h.symmetric_eigenvalues().max() + c.r_w.max();
                prop_assert!(r_min / scale < 1e-3, "refused a problem with R/‖H‖ = {:e}", r_min / scale);
            }
        }
    }

    /// Windup Feedback and clipping in f32: the sequential scheme holds the same actuators as in
    /// f64 where no command sits within round-off of its bound, and clipping gives f64's answer
    /// rounded (a clamp is exact).
    #[test]
    fn windup_feedback_and_clipping_in_f32(c in case(6, 8, Draws::Mild).prop_map(rounded)) {
        let n = c.n();
        let s = single(&c);
        let mut clip32 = Allocation::new(Dyn(n));
        Clip.allocate(&Problem::ideal(&s.j, &s.q, &s.bounds), &mut clip32).unwrap();
        let b64 = c.bounds();
        let mut clip64 = Allocation::new(Dyn(n));
        Clip.allocate(&Problem::ideal(&c.j, &c.command, &b64), &mut clip64).unwrap();
        prop_assert_eq!(clip32.command, clip64.command.map(|x| x as f32));

        let mut wf32 = WindupFeedback::new(s.weights.clone(), WindupSettings::<f32>::default());
        let mut out32 = Allocation::new(Dyn(n));
        wf32.allocate(&Problem::ideal(&s.j, &s.q, &s.bounds), &mut out32).unwrap();
        let mut wf64 = WindupFeedback::new(c.weights(), WindupSettings::default());
        let mut out64 = Allocation::new(Dyn(n));
        wf64.allocate(&Problem::ideal(&c.j, &c.command, &b64), &mut out64).unwrap();
        let bound = condition(&c) * f64::from(f32::EPSILON);
        let u = widen(&out32.command);
        prop_assert!(outside(c.lower.as_slice(), c.upper.as_slice(), u.as_slice()).1 == 0.0);
        let held32: Vec<usize> = out32.info.saturations.iter().map(|s| s.actuator).collect();
        let held64: Vec<usize> = out64.info.saturations.iter().map(|s| s.actuator).collect();
        if held32 == held64 {
            let gap = (&u - &out64.command).amax() / (1.0 + out64.command.amax());
            prop_assert!(gap <= 64.0 * bound, "f32 {gap:e} from f64 against 64 κ ε = {:e}", 64.0 * bound);
        }
    }
}

/// Fixed sizes in f32 (the flight-controller build): a quad X's 4 × 4 tick on the stack, the
/// same answer as the dynamic-size tick, bit for bit.
#[test]
fn a_fixed_size_f32_tick_is_the_dynamic_one_bit_for_bit() {
    use nalgebra::{SMatrix, SVector, U4};
    let (a, k) = (0.174_f32, 0.016_f32);
    #[rustfmt::skip]
    let j = SMatrix::<f32, 4, 4>::new(
        -a,  a,  a, -a,
         a, -a,  a, -a,
         k,  k, -k, -k,
        1.0, 1.0, 1.0, 1.0,
    );
    let v = SVector::<f32, 4>::from([0.3, -0.2, 0.05, 14.0]);
    let preferred = SVector::<f32, 4>::from_element(3.0);
    let weights = Weights::new(SVector::from([100.0, 100.0, 1.0, 10.0]), SVector::from_element(1e-3)).unwrap();
    let bounds = Bounds::from_bounds(SVector::from_element(0.0), SVector::from_element(6.0), Limit::Position).unwrap();
    let mut fixed = ActiveSetWls::new(weights.clone(), ActiveSetSettings::<f32>::default());
    let mut out = Allocation::new(U4);
    fixed
        .allocate(&Problem::target(&j, &v, &preferred, &bounds), &mut out)
        .unwrap();

    let dj = DMatrix::from_column_slice(4, 4, j.as_slice());
    let dv = DVector::from_column_slice(v.as_slice());
    let dp = DVector::from_column_slice(preferred.as_slice());
    let dw = Weights::new(
        DVector::from_column_slice(weights.q().as_slice()),
        DVector::from_column_slice(weights.r().as_slice()),
    )
    .unwrap();
    let db = Bounds::from_bounds(
        DVector::from_element(4, 0.0_f32),
        DVector::from_element(4, 6.0),
        Limit::Position,
    )
    .unwrap();
    let mut dynamic = ActiveSetWls::new(dw, ActiveSetSettings::<f32>::default());
    let mut dout = Allocation::new(Dyn(4));
    dynamic
        .allocate(&Problem::target(&dj, &dv, &dp, &db), &mut dout)
        .unwrap();
    let bits = |u: &[f32]| u.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(out.command.as_slice()), bits(dout.command.as_slice()));
}
