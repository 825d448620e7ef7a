//! The fixed-size tick path allocates nothing: Jacobian + limiter + Windup Feedback over the
//! paper's position-limit example, counted by a global allocator.
#![allow(unsafe_code)] // a counting GlobalAlloc needs `unsafe impl`

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::{SMatrix, SVector, U6};
use windup::arm::ElbowArm;
use windup::core::{
    Allocation, Bounds, ControlAllocator, Limiter, Plant, PositionLimiter, Problem, RateLimiter, TickContext, Weights,
    WindupFeedback, WindupSettings,
};
use windup::sim::paper::{joints_from_deg, Example};
use windup::sim::{interpolate, Profile};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn arm_ticks_allocate_nothing() {
    let arm = ElbowArm::elbow();
    let ex = Example::PositionLimit;
    let path = interpolate(
        &joints_from_deg(ex.start_deg()),
        &joints_from_deg(ex.end_deg()),
        50,
        Profile::Bell,
    );
    let mut limiter = (
        PositionLimiter::new(*arm.lower(), *arm.upper()).unwrap(),
        RateLimiter::new(*arm.max_rate()).unwrap(),
    );
    let mut solver = WindupFeedback::new(Weights::paper_arm(), WindupSettings::default());
    let mut out = Allocation::new(U6);
    let mut bounds = Bounds::unbounded(U6);
    let mut j = SMatrix::<f64, 6, 6>::zeros();
    let velocity = SVector::<f64, 6>::zeros();
    let mut saturated_ticks = 0;

    let before = ALLOCATIONS.load(Ordering::SeqCst);
    for _ in 0..20 {
        let mut previous = path[0];
        ControlAllocator::<U6, U6>::reset(&mut solver);
        for q in &path {
            bounds.reset();
            limiter.tighten(
                &TickContext {
                    previous: &previous,
                    previous_velocity: &velocity,
                    time: 0.0,
                    dt: 0.02,
                },
                &mut bounds,
            );
            arm.effectiveness(q, &mut j);
            solver
                .allocate(
                    &Problem {
                        jacobian: &j,
                        command: q,
                        bounds: &bounds,
                    },
                    &mut out,
                )
                .unwrap();
            if !out.info.saturations.is_empty() {
                saturated_ticks += 1;
            }
            previous = out.command;
        }
    }
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    assert!(
        saturated_ticks > 20 * 20,
        "the run must exercise saturation (got {saturated_ticks} saturated ticks)"
    );
    assert_eq!(after - before, 0, "the tick path allocated {} times", after - before);
}
