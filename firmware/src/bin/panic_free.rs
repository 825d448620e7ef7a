//! The proof that the C ABI cannot panic: every entry point (both precisions, both forms of a
//! tick, priority levels, the reports) called on inputs the compiler cannot see, and no
//! `windup_panic` defined. A panic reachable from any of them
//! would reference it and fail this link (scripts/firmware-check builds it, and once more with
//! the `reachable-panic` feature, which must fail).
#![no_std]
#![no_main]

use core::hint::black_box;
use core::ptr::{addr_of_mut, null, null_mut};

use cortex_m_rt::entry;
use windup_c::*;

static mut ARENA: [u8; 16384] = [0; 16384];

/// One handle of each precision through every call.
macro_rules! exercise {
    ($t:ty, $create:ident, $effectiveness:ident, $limits:ident, $slew:ident, $trim:ident, $allocate:ident,
     $ideal:ident, $report:ident, $held:ident, $unmet:ident, $reset:ident, $destroy:ident, $default:ident) => {{
        let (m, n) = (black_box(4usize), black_box(6usize));
        let j: [$t; 24] = black_box([0.5; 24]);
        let (q, r) = (black_box([1.0 as $t; 4]), black_box([1e-3 as $t; 6]));
        let (lo, hi, step) = (
            black_box([0.0 as $t; 6]),
            black_box([8.0 as $t; 6]),
            black_box([0.4 as $t; 6]),
        );
        let (v, ideal) = (black_box([0.3 as $t; 4]), black_box([2.0 as $t; 6]));
        let (mut u, mut e) = ([0.0 as $t; 6], [0.0 as $t; 4]);
        let mut settings = core::mem::MaybeUninit::uninit();
        let (mut report, mut held) = (core::mem::MaybeUninit::uninit(), core::mem::MaybeUninit::uninit());
        let mut h = null_mut();
        // SAFETY: live arrays of the lengths the header asks for.
        unsafe {
            $default(settings.as_mut_ptr());
            black_box($create(m, n, q.as_ptr(), r.as_ptr(), settings.as_ptr(), &mut h));
            black_box($effectiveness(h, j.as_ptr(), black_box(WindupLayout::RowMajor as u32)));
            black_box($effectiveness(
                h,
                j.as_ptr(),
                black_box(WindupLayout::ColumnMajor as u32),
            ));
            black_box($limits(h, lo.as_ptr(), hi.as_ptr()));
            black_box($slew(h, step.as_ptr()));
            black_box($trim(h, lo.as_ptr()));
            black_box($allocate(h, v.as_ptr(), u.as_mut_ptr()));
            black_box($ideal(h, ideal.as_ptr(), u.as_mut_ptr()));
            black_box($report(h, report.as_mut_ptr()));
            black_box($held(h, black_box(0), held.as_mut_ptr()));
            black_box($unmet(h, e.as_mut_ptr()));
            black_box($reset(h));
            $destroy(h);
        }
        black_box((&u, &e));
    }};
}

/// A double-precision handle with priority levels through its calls.
fn priorities() {
    let j: [f64; 24] = black_box([0.5; 24]);
    let (q, r) = (black_box([1.0; 4]), black_box([1e-3; 6]));
    let (lo, hi) = (black_box([0.0; 6]), black_box([8.0; 6]));
    let (v, ideal) = (black_box([0.3; 4]), black_box([2.0; 6]));
    let (level_of_output, scaled) = (black_box([0_u32, 0, 1, 2]), black_box([0_u32, 1, 0]));
    let mut u = [0.0; 6];
    let (mut report, mut first) = (core::mem::MaybeUninit::uninit(), 0);
    let mut h = null_mut();
    // SAFETY: live arrays of the lengths the header asks for.
    unsafe {
        black_box(windup_create(
            black_box(4),
            black_box(6),
            q.as_ptr(),
            r.as_ptr(),
            null(),
            &mut h,
        ));
        black_box(windup_set_effectiveness(
            h,
            j.as_ptr(),
            WindupLayout::ColumnMajor as u32,
        ));
        black_box(windup_set_actuator_limits(h, lo.as_ptr(), hi.as_ptr()));
        black_box(windup_set_priorities(h, level_of_output.as_ptr(), scaled.as_ptr()));
        black_box(windup_allocate(h, v.as_ptr(), u.as_mut_ptr()));
        black_box(windup_allocate_ideal(h, ideal.as_ptr(), u.as_mut_ptr()));
        black_box(windup_level_report(h, black_box(1), report.as_mut_ptr()));
        black_box(windup_first_limited_level(h, &mut first));
        black_box(windup_set_priorities(h, null(), null()));
        windup_destroy(h);
    }
    black_box((&u, first));
}

#[entry]
fn main() -> ! {
    // SAFETY: the arena lives for the program and nothing else uses it.
    unsafe { windup_memory_init(addr_of_mut!(ARENA).cast(), black_box(16384)) };
    loop {
        black_box(windup_memory_used());
        black_box(windup_iteration_bound(black_box(6)));
        black_box(windup_memory_bytes(black_box(4), black_box(6)));
        black_box(windup_f32_memory_bytes(black_box(4), black_box(6)));
        black_box(windup_code_message(black_box(3)));
        black_box(windup_priority_memory_bytes(
            black_box(4),
            black_box(6),
            black_box(3),
            black_box(1),
        ));
        priorities();
        exercise!(
            f64,
            windup_create,
            windup_set_effectiveness,
            windup_set_actuator_limits,
            windup_set_slew_limits,
            windup_set_trim,
            windup_allocate,
            windup_allocate_ideal,
            windup_report,
            windup_held,
            windup_unmet,
            windup_reset,
            windup_destroy,
            windup_settings_default
        );
        exercise!(
            f32,
            windup_f32_create,
            windup_f32_set_effectiveness,
            windup_f32_set_actuator_limits,
            windup_f32_set_slew_limits,
            windup_f32_set_trim,
            windup_f32_allocate,
            windup_f32_allocate_ideal,
            windup_f32_report,
            windup_f32_held,
            windup_f32_unmet,
            windup_f32_reset,
            windup_f32_destroy,
            windup_f32_settings_default
        );
        #[cfg(feature = "reachable-panic")]
        {
            let (a, i) = ([0u8; 4], black_box(4usize));
            black_box(a[i]);
        }
    }
}
