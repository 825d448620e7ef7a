//! The single-precision handle (`windup_f32_*`) through its C entry points: the same answers,
//! bit for bit, as windup-core's f32 allocator on the same ticks, nothing allocated per tick,
//! and the boundary's refusals.

#![allow(unsafe_code)] // calls the C ABI

use nalgebra::{DMatrix, DVector, Dyn};
use proptest::prelude::*;
use windup_c::*;
use windup_core::{ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, Limit, Problem, Real, Weights};
use windup_testkit::{case, Case, Draws};

#[global_allocator]
static GLOBAL: windup_testkit::CountingAllocator = windup_testkit::CountingAllocator;

fn narrow(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

/// Three ticks of a case through a single-precision handle (slew-limited from the second on),
/// and the same through windup-core: the commands' bits and the held counts.
fn both(c: &Case) -> Result<(), TestCaseError> {
    let (m, n) = (c.j.nrows(), c.n());
    let (q, r) = (narrow(c.q_w.as_slice()), narrow(c.r_w.as_slice()));
    let (lo, hi) = (narrow(c.lower.as_slice()), narrow(c.upper.as_slice()));
    let slew = vec![0.3_f32; n];
    let j32: DMatrix<f32> = c.j.map(|x| x as f32);
    let ideal = narrow(c.command.as_slice());

    let mut h = std::ptr::null_mut();
    // SAFETY: every pointer is to a live array of the length the header asks for.
    unsafe {
        prop_assert_eq!(
            windup_f32_create(m, n, q.as_ptr(), r.as_ptr(), std::ptr::null(), &mut h),
            WindupCode::Ok
        );
        prop_assert_eq!(
            windup_f32_set_effectiveness(h, j32.as_slice().as_ptr(), WindupLayout::ColumnMajor as u32),
            WindupCode::Ok
        );
        prop_assert_eq!(
            windup_f32_set_actuator_limits(h, lo.as_ptr(), hi.as_ptr()),
            WindupCode::Ok
        );
        prop_assert_eq!(windup_f32_set_slew_limits(h, slew.as_ptr()), WindupCode::Ok);
    }
    let weights = Weights::new(DVector::from_vec(q.clone()), DVector::from_vec(r.clone())).unwrap();
    let mut solver = ActiveSetWls::new(weights, ActiveSetSettings::<f32>::default());
    let mut out = Allocation::new(Dyn(n));
    let mut last: Option<DVector<f32>> = None;
    for tick in 0..3 {
        let q_t: Vec<f32> = ideal.iter().map(|&x| x * (1.0 - 0.2 * tick as f32)).collect();
        let mut u = vec![0.0_f32; n];
        let before = windup_testkit::allocations();
        // SAFETY: as above.
        let code = unsafe { windup_f32_allocate_ideal(h, q_t.as_ptr(), u.as_mut_ptr()) };
        prop_assert_eq!(windup_testkit::allocations(), before, "a tick allocated");
        prop_assert_eq!(code, WindupCode::Ok);

        let mut b = Bounds::from_bounds(
            DVector::from_vec(lo.clone()),
            DVector::from_vec(hi.clone()),
            Limit::Position,
        )
        .unwrap();
        if let Some(l) = &last {
            for i in 0..n {
                b.tighten_to(i, l[i] - slew[i], l[i] + slew[i], Limit::Rate);
            }
            b.resolve_conflicts();
        }
        let qv = DVector::from_vec(q_t);
        solver.allocate(&Problem::ideal(&j32, &qv, &b), &mut out).unwrap();
        let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        prop_assert_eq!(bits(&u), bits(out.command.as_slice()), "tick {}", tick);
        let mut report = WindupReport {
            status: WindupStatus::None,
            iterations: 0,
            iteration_bound: 0,
            held: 0,
            cost: 0.0,
            final_clamp: 0.0,
        };
        // SAFETY: as above.
        prop_assert_eq!(unsafe { windup_f32_report(h, &mut report) }, WindupCode::Ok);
        prop_assert_eq!(report.held as usize, out.info.saturations.len());
        prop_assert_eq!(report.cost, f64::from(out.info.cost.unwrap()));
        let mut unmet = vec![0.0_f32; m];
        // SAFETY: as above.
        prop_assert_eq!(unsafe { windup_f32_unmet(h, unmet.as_mut_ptr()) }, WindupCode::Ok);
        prop_assert_eq!(bits(&unmet), bits(&out.info.unmet));
        last = Some(out.command.clone());
    }
    // SAFETY: created above, destroyed once.
    unsafe { windup_f32_destroy(h) };
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn the_f32_handle_answers_as_the_core_f32_allocator(c in case(6, 10, Draws::Mild)) {
        both(&c)?;
    }
}

#[test]
fn the_f32_boundary_refuses_what_it_cannot_use() {
    let (q, r) = ([1.0_f32; 2], [0.1_f32; 3]);
    let mut h: *mut WindupAllocatorF32 = std::ptr::null_mut();
    // SAFETY: live arrays, or deliberately null pointers the boundary must refuse.
    unsafe {
        assert_eq!(
            windup_f32_create(0, 3, q.as_ptr(), r.as_ptr(), std::ptr::null(), &mut h),
            WindupCode::BadSize
        );
        assert!(h.is_null());
        assert_eq!(
            windup_f32_create(2, 3, std::ptr::null(), r.as_ptr(), std::ptr::null(), &mut h),
            WindupCode::NullPointer
        );
        let bad_r = [0.1_f32, -1.0, 0.1];
        assert_eq!(
            windup_f32_create(2, 3, q.as_ptr(), bad_r.as_ptr(), std::ptr::null(), &mut h),
            WindupCode::BadSetting
        );
        // A tolerance beyond float's range is refused, not rounded to infinity.
        let mut s = std::mem::zeroed();
        assert_eq!(windup_f32_settings_default(&mut s), WindupCode::Ok);
        assert_eq!(s.kkt_tolerance, f64::from(f32::TOLERANCE));
        let huge = WindupSettings {
            kkt_tolerance: 1e300,
            ..s
        };
        assert_eq!(
            windup_f32_create(2, 3, q.as_ptr(), r.as_ptr(), &huge, &mut h),
            WindupCode::BadSetting
        );
        assert_eq!(
            windup_f32_create(2, 3, q.as_ptr(), r.as_ptr(), &s, &mut h),
            WindupCode::Ok
        );
        let (lo, hi) = ([0.0_f32, f32::NAN, 0.0], [1.0_f32; 3]);
        assert_eq!(
            windup_f32_set_actuator_limits(h, lo.as_ptr(), hi.as_ptr()),
            WindupCode::BadInput
        );
        let j = [1.0_f32, 0.0, 1.0, 0.0, 1.0, 1.0];
        assert_eq!(windup_f32_set_effectiveness(h, j.as_ptr(), 7), WindupCode::BadSetting);
        assert_eq!(
            windup_f32_set_effectiveness(h, j.as_ptr(), WindupLayout::RowMajor as u32),
            WindupCode::Ok
        );
        let (v, mut u) = ([f32::INFINITY, 0.0], [0.0_f32; 3]);
        assert_eq!(windup_f32_allocate(h, v.as_ptr(), u.as_mut_ptr()), WindupCode::BadInput);
        let mut held = std::mem::zeroed();
        assert_eq!(windup_f32_held(h, 0, &mut held), WindupCode::BadIndex);
        assert_eq!(windup_f32_reset(std::ptr::null_mut()), WindupCode::NullPointer);
        windup_f32_destroy(h);
    }
    assert!(windup_f32_memory_bytes(4, 8) < windup_memory_bytes(4, 8));
    assert_eq!(windup_f32_memory_bytes(33, 8), 0);
}
