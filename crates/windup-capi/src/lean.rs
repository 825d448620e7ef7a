//! The lean host build (`--no-default-features`, `panic = "abort"`): no Rust standard library,
//! so a C program linking it carries none of std's panic and backtrace machinery. Memory comes
//! from the C library's allocator and a panic (a bug in the library) aborts the process.
//! `scripts/install-c` installs this build.

use core::alloc::{GlobalAlloc, Layout};
use core::ffi::c_void;

extern "C" {
    fn posix_memalign(out: *mut *mut c_void, align: usize, size: usize) -> i32;
    fn free(ptr: *mut c_void);
    fn abort() -> !;
}

/// The C library's heap.
struct Malloc;

// SAFETY: posix_memalign returns a block of at least `size` bytes aligned to `align` (at least
// the pointer size, as it requires) or fails, and `free` releases exactly such blocks.
unsafe impl GlobalAlloc for Malloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let mut out = core::ptr::null_mut();
        let align = layout.align().max(core::mem::size_of::<usize>());
        // SAFETY: a valid alignment (a power of two, a multiple of the pointer size).
        match unsafe { posix_memalign(&mut out, align, layout.size().max(1)) } {
            0 => out.cast(),
            _ => core::ptr::null_mut(),
        }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, _layout: Layout) {
        // SAFETY: `ptr` came from `alloc` above.
        unsafe { free(ptr.cast()) }
    }
}

#[global_allocator]
static HEAP: Malloc = Malloc;

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    // SAFETY: abort takes nothing and does not return.
    unsafe { abort() }
}

/// The unwinding personality the prebuilt `alloc` library's unwind tables name: nothing unwinds
/// in a `panic = "abort"` build, so it is never called, only resolved at link time.
#[no_mangle]
extern "C" fn rust_eh_personality() {}
