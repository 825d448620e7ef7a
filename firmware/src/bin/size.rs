//! The allocator and its C ABI as a flight controller links them: one single-precision quad
//! X handle created and ticked. Its image minus `bare`'s is their flash (scripts/firmware-check).
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use windup_c::*;

static mut ARENA: [u8; 4096] = [0; 4096];

#[entry]
fn main() -> ! {
    let (a, k) = (0.177_f32, 0.016_f32);
    let j = [-a, a, a, -a, a, -a, a, -a, k, k, -k, -k, -1.0, -1.0, -1.0, -1.0];
    let (q, r) = ([100.0_f32, 100.0, 1.0, 10.0], [1e-3_f32; 4]);
    let (lo, hi, slew) = ([0.0_f32; 4], [8.0_f32; 4], [0.4_f32; 4]);
    let v = [0.3_f32, -0.2, 0.05, -14.0];
    let mut u = [0.0_f32; 4];
    let mut h = core::ptr::null_mut();
    // SAFETY: live arrays of the lengths the header asks for.
    unsafe {
        windup_memory_init(core::ptr::addr_of_mut!(ARENA).cast(), 4096);
        windup_f32_create(4, 4, q.as_ptr(), r.as_ptr(), core::ptr::null(), &mut h);
        windup_f32_set_effectiveness(h, j.as_ptr(), WindupLayout::RowMajor as u32);
        windup_f32_set_actuator_limits(h, lo.as_ptr(), hi.as_ptr());
        windup_f32_set_slew_limits(h, slew.as_ptr());
        loop {
            windup_f32_allocate(h, core::hint::black_box(v.as_ptr()), u.as_mut_ptr());
            core::hint::black_box(&u);
        }
    }
}
