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

/// A report to be written by `windup_*_report`.
fn empty_report() -> WindupReport {
    WindupReport {
        status: WindupStatus::None,
        iterations: 0,
        iteration_bound: 0,
        held: 0,
        cost: 0.0,
        final_clamp: 0.0,
    }
}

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
        let mut report = empty_report();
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
        assert_eq!(s.kkt_tolerance, f64::from(f32::KKT_TOLERANCE));
        assert_eq!(s.boundary_tolerance, f64::from(f32::BOUNDARY_TOLERANCE));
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

/// A slew-limited hexa X in both precisions along the firmware check's wrench setpoints: the
/// regularisation's prices (R = 1e-3 against a problem scale of about 240) are what the
/// multiplier tolerance must resolve. With it at 8 ε the single-precision ticks take the
/// double-precision ticks' iterations and stay close; at 2⁻¹⁷ they drifted 1.7 N along the null
/// space of J and took up to 12 iterations.
#[test]
fn a_slew_limited_hexacopter_in_f32_follows_the_f64_one() {
    use windup_multirotor::geometry::{effectiveness, hexa_x};
    let full = effectiveness(&hexa_x(0.25, 1.0, 0.016)).unwrap();
    let n = 6;
    let full = &full;
    let j64: Vec<f64> = [0, 1, 2, 5]
        .iter()
        .flat_map(|&r| (0..n).map(move |c| full[(r, c)]))
        .collect();
    let q64 = [100.0, 100.0, 1.0, 10.0];
    let r64 = [1e-3; 6];
    let (lo, hi, slew, trim) = ([0.0; 6], [8.0; 6], [0.4; 6], [4.8; 6]);
    let narrow = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    let (mut h64, mut h32) = (std::ptr::null_mut(), std::ptr::null_mut());
    // SAFETY: live arrays of the lengths the header asks for.
    unsafe {
        assert_eq!(
            windup_create(4, n, q64.as_ptr(), r64.as_ptr(), std::ptr::null(), &mut h64),
            WindupCode::Ok
        );
        windup_set_effectiveness(h64, j64.as_ptr(), WindupLayout::RowMajor as u32);
        windup_set_actuator_limits(h64, lo.as_ptr(), hi.as_ptr());
        windup_set_slew_limits(h64, slew.as_ptr());
        windup_set_trim(h64, trim.as_ptr());
        let (q, r) = (narrow(&q64), narrow(&r64));
        assert_eq!(
            windup_f32_create(4, n, q.as_ptr(), r.as_ptr(), std::ptr::null(), &mut h32),
            WindupCode::Ok
        );
        windup_f32_set_effectiveness(h32, narrow(&j64).as_ptr(), WindupLayout::RowMajor as u32);
        windup_f32_set_actuator_limits(h32, narrow(&lo).as_ptr(), narrow(&hi).as_ptr());
        windup_f32_set_slew_limits(h32, narrow(&slew).as_ptr());
        windup_f32_set_trim(h32, narrow(&trim).as_ptr());
    }
    let (mut worst_gap, mut worst_extra) = (0.0_f64, 0_i64);
    for k in 0..200 {
        let t = k as f64 * 0.0025;
        let v = [
            1.2 * (7.0 * t).sin(),
            0.9 * (5.0 * t + 0.4).sin(),
            0.25 * (3.0 * t).cos(),
            -(14.4 + 4.0 * (2.0 * t).sin()),
        ];
        let (mut u64_, mut u32_) = ([0.0_f64; 6], [0.0_f32; 6]);
        let report = |f: &dyn Fn(*mut WindupReport) -> WindupCode| {
            let mut r = empty_report();
            assert_eq!(f(&mut r), WindupCode::Ok);
            r.iterations as i64
        };
        // SAFETY: as above.
        let (it64, it32) = unsafe {
            assert_eq!(windup_allocate(h64, v.as_ptr(), u64_.as_mut_ptr()), WindupCode::Ok);
            assert_eq!(
                windup_f32_allocate(h32, narrow(&v).as_ptr(), u32_.as_mut_ptr()),
                WindupCode::Ok
            );
            (
                report(&|r| windup_report(h64, r)),
                report(&|r| windup_f32_report(h32, r)),
            )
        };
        let gap = u64_
            .iter()
            .zip(&u32_)
            .map(|(a, &b)| (a - f64::from(b)).abs())
            .fold(0.0, f64::max);
        worst_gap = worst_gap.max(gap);
        worst_extra = worst_extra.max(it32 - it64);
    }
    // SAFETY: created above, destroyed once.
    unsafe {
        windup_destroy(h64);
        windup_f32_destroy(h32);
    }
    assert!(
        worst_extra <= 1,
        "an f32 tick took {worst_extra} more iterations than its f64 twin"
    );
    assert!(worst_gap <= 0.25, "f32 commands {worst_gap} N from f64's");
}
