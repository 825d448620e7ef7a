//! The same startup without the allocator: the baseline of `size`.
#![no_std]
#![no_main]

use cortex_m_rt::entry;

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    loop {
        cortex_m::asm::wfi();
    }
}

#[entry]
fn main() -> ! {
    let u = [0.0_f32; 4];
    loop {
        core::hint::black_box(&u);
    }
}
