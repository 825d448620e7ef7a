//! The firmware build (`--no-default-features --features firmware`, `no_std`, `panic =
//! "abort"`): the memory every handle takes comes from one region the caller gives
//! ([`windup_memory_init`]). Built as `firmware/` builds it (fat LTO, one codegen unit), no
//! panic is reachable from any entry point: an image that calls them all links without
//! `windup_panic`, the symbol the panic handler calls (`firmware/src/bin/panic_free.rs`,
//! linked by `scripts/firmware-check`).
//!
//! The region is a bump arena: each handle's workspace is carved from it at creation (the
//! stated [`crate::windup_memory_bytes`] or [`crate::windup_f32_memory_bytes`] per handle,
//! [`crate::windup_priority_memory_bytes`] for priority levels), ticks take nothing, and
//! nothing is given back until the next [`windup_memory_init`]. A creation that does not fit
//! fails with [`WindupCode::BadSize`] before it allocates.

use core::alloc::{GlobalAlloc, Layout};
use core::ffi::c_void;
use core::sync::atomic::{AtomicUsize, Ordering};

use crate::WindupCode;

/// The arena: the region's start, the next free address and the end (all 0: no region yet).
struct Arena {
    start: AtomicUsize,
    next: AtomicUsize,
    end: AtomicUsize,
}

// SAFETY: `alloc` hands out disjoint, aligned, in-region blocks (a compare-exchange claims each)
// or null; `dealloc` keeps nothing, so no block is handed out twice.
unsafe impl GlobalAlloc for Arena {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let end = self.end.load(Ordering::Relaxed);
        let mut next = self.next.load(Ordering::Relaxed);
        loop {
            let start = match next.checked_add(layout.align() - 1) {
                Some(x) => x & !(layout.align() - 1),
                None => return core::ptr::null_mut(),
            };
            let stop = match start.checked_add(layout.size()) {
                Some(x) if x <= end => x,
                _ => return core::ptr::null_mut(),
            };
            match self
                .next
                .compare_exchange_weak(next, stop, Ordering::Relaxed, Ordering::Relaxed)
            {
                Ok(_) => return start as *mut u8,
                Err(seen) => next = seen,
            }
        }
    }

    unsafe fn dealloc(&self, _ptr: *mut u8, _layout: Layout) {}
}

// The global allocator only without std: a build with both features (`--all-features`) is a
// host build.
#[cfg_attr(not(feature = "std"), global_allocator)]
static ARENA: Arena = Arena {
    start: AtomicUsize::new(0),
    next: AtomicUsize::new(0),
    end: AtomicUsize::new(0),
};

/// Bytes left in the arena.
#[cfg_attr(feature = "std", allow(dead_code))]
pub(crate) fn room() -> usize {
    ARENA
        .end
        .load(Ordering::Relaxed)
        .saturating_sub(ARENA.next.load(Ordering::Relaxed))
}

/// Give the library `bytes` bytes at `memory` (any alignment; at most 2 GiB) for the handles
/// created from now on; handles created before become invalid. Size it as the sum of
/// `windup_memory_bytes` (or `windup_f32_memory_bytes`) of each handle, plus
/// `windup_priority_memory_bytes` for each `windup_set_priorities`.
///
/// # Safety
/// `memory` points to `bytes` writable bytes that nothing else uses while the library lives.
#[no_mangle]
pub unsafe extern "C" fn windup_memory_init(memory: *mut c_void, bytes: usize) -> WindupCode {
    if memory.is_null() {
        return WindupCode::NullPointer;
    }
    let start = memory as usize;
    let Some(end) = start.checked_add(bytes) else {
        return WindupCode::BadSize;
    };
    ARENA.end.store(0, Ordering::Relaxed);
    ARENA.start.store(start, Ordering::Relaxed);
    ARENA.next.store(start, Ordering::Relaxed);
    ARENA.end.store(end, Ordering::Relaxed);
    WindupCode::Ok
}

/// Bytes of the region given to [`windup_memory_init`] that the handles have taken.
#[no_mangle]
pub extern "C" fn windup_memory_used() -> usize {
    ARENA
        .next
        .load(Ordering::Relaxed)
        .saturating_sub(ARENA.start.load(Ordering::Relaxed))
}

#[cfg_attr(feature = "std", allow(dead_code))]
extern "C" {
    /// What a panic would call (the firmware build cannot unwind into C). None is reachable in
    /// the build `firmware/` makes (fat LTO, one codegen unit), so no such image references it
    /// and the integrator need not define it; a definition (log, reset, enter a failsafe) must
    /// not return.
    fn windup_panic() -> !;
}

#[cfg(not(feature = "std"))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    // SAFETY: the integrator's function, which takes nothing and does not return.
    unsafe { windup_panic() }
}
