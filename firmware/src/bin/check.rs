//! The firmware check: every case of the problem file through the C ABI's firmware build, in
//! double and single precision, each tick's answer printed as the host prints it and each
//! tick's instructions counted (scripts/firmware-check compares and summarises).
#![no_std]
#![no_main]

use core::fmt::Write;

use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use windup_c::*;
use windup_firmware_check::{calibrate, core_name, elapsed, start_counter, Case, Reader, MAX_M, MAX_N, PROBLEMS};

/// The handles' memory (windup_memory_init).
static mut ARENA: [u8; 64 * 1024] = [0; 64 * 1024];

#[no_mangle]
pub extern "C" fn windup_panic() -> ! {
    hprintln!("windup_panic: a panic in the library");
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

/// A line of output, built without a heap.
struct Line {
    buf: [u8; 512],
    len: usize,
}

impl Write for Line {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let end = self.len + s.len();
        if end > self.buf.len() {
            return Err(core::fmt::Error);
        }
        self.buf[self.len..end].copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

impl Line {
    fn new() -> Self {
        Self { buf: [0; 512], len: 0 }
    }

    fn print(&self) {
        hprintln!("{}", core::str::from_utf8(&self.buf[..self.len]).unwrap_or("?"));
    }
}

fn ok(code: WindupCode, what: &str) {
    if code != WindupCode::Ok {
        hprintln!("error {} in {}", code as u32, what);
        debug::exit(debug::EXIT_FAILURE);
    }
}

/// The answer line and the instruction line of one tick.
fn report(case: &Case<'_>, precision: &str, k: usize, r: &WindupReport, bits: &[u64], hex: usize, ticks: u32) {
    let mut line = Line::new();
    let _ = write!(
        line,
        "{} {} {} {} {}",
        case.name, precision, k, r.status as u32, r.iterations
    );
    for b in bits {
        let _ = write!(line, " {:0width$x}", b, width = hex);
    }
    line.print();
    hprintln!("count {} {} {} {} {}", core_name(), precision, case.name, k, ticks);
}

// Twins: `run_f64` and `run_f32` (the same calls through the double- and the single-precision
// handle, which are distinct C types with distinct functions).
fn run_f64(case: &Case<'_>) {
    let (m, n) = (case.m, case.n);
    let mut h = core::ptr::null_mut();
    let mut v = [0.0; MAX_M];
    let mut u = [0.0; MAX_N];
    let mut hi = case.max;
    // SAFETY: every pointer is to a live array of at least the length the header asks for.
    unsafe {
        ok(
            windup_create(m, n, case.q.as_ptr(), case.r.as_ptr(), core::ptr::null(), &mut h),
            "create",
        );
        ok(
            windup_set_effectiveness(h, case.j.as_ptr(), WindupLayout::RowMajor as u32),
            "J",
        );
        ok(windup_set_actuator_limits(h, case.min.as_ptr(), hi.as_ptr()), "limits");
        ok(windup_set_slew_limits(h, case.slew.as_ptr()), "slew");
        ok(windup_set_trim(h, case.trim.as_ptr()), "trim");
        if let Some(l) = &case.levels {
            ok(windup_set_priorities(h, l.as_ptr(), core::ptr::null()), "priorities");
        }
        for k in 0..case.ticks {
            if k == case.dead_from {
                hi[0] = 0.0;
                ok(windup_set_actuator_limits(h, case.min.as_ptr(), hi.as_ptr()), "limits");
            }
            case.setpoint(k, &mut v);
            let before = cortex_m::peripheral::SYST::get_current();
            let code = windup_allocate(h, v.as_ptr(), u.as_mut_ptr());
            let ticks = elapsed(before);
            ok(code, "allocate");
            let mut r = core::mem::zeroed();
            ok(windup_report(h, &mut r), "report");
            let mut bits = [0u64; MAX_N];
            for (b, x) in bits.iter_mut().zip(&u[..n]) {
                *b = x.to_bits();
            }
            report(case, "f64", k, &r, &bits[..n], 16, ticks);
        }
        windup_destroy(h);
    }
}

fn run_f32(case: &Case<'_>) {
    let (m, n) = (case.m, case.n);
    let narrow = |src: &[f64]| {
        let mut d = [0.0_f32; MAX_M * MAX_N];
        for (d, s) in d.iter_mut().zip(src) {
            *d = *s as f32;
        }
        d
    };
    let (j, q, r, lo, slew, trim) = (
        narrow(&case.j),
        narrow(&case.q),
        narrow(&case.r),
        narrow(&case.min),
        narrow(&case.slew),
        narrow(&case.trim),
    );
    let mut hi = narrow(&case.max);
    let mut h = core::ptr::null_mut();
    let mut v64 = [0.0; MAX_M];
    let mut u = [0.0_f32; MAX_N];
    // SAFETY: as in `run_f64`.
    unsafe {
        ok(
            windup_f32_create(m, n, q.as_ptr(), r.as_ptr(), core::ptr::null(), &mut h),
            "create",
        );
        ok(
            windup_f32_set_effectiveness(h, j.as_ptr(), WindupLayout::RowMajor as u32),
            "J",
        );
        ok(windup_f32_set_actuator_limits(h, lo.as_ptr(), hi.as_ptr()), "limits");
        ok(windup_f32_set_slew_limits(h, slew.as_ptr()), "slew");
        ok(windup_f32_set_trim(h, trim.as_ptr()), "trim");
        for k in 0..case.ticks {
            if k == case.dead_from {
                hi[0] = 0.0;
                ok(windup_f32_set_actuator_limits(h, lo.as_ptr(), hi.as_ptr()), "limits");
            }
            case.setpoint(k, &mut v64);
            let v = narrow(&v64);
            let before = cortex_m::peripheral::SYST::get_current();
            let code = windup_f32_allocate(h, v.as_ptr(), u.as_mut_ptr());
            let ticks = elapsed(before);
            ok(code, "allocate");
            let mut rep = core::mem::zeroed();
            ok(windup_f32_report(h, &mut rep), "report");
            let mut bits = [0u64; MAX_N];
            for (b, x) in bits.iter_mut().zip(&u[..n]) {
                *b = u64::from(x.to_bits());
            }
            report(case, "f32", k, &rep, &bits[..n], 8, ticks);
        }
        windup_f32_destroy(h);
    }
}

#[entry]
fn main() -> ! {
    let mut p = cortex_m::Peripherals::take().unwrap();
    start_counter(&mut p.SYST);
    let (nops, empty) = calibrate();
    hprintln!("calibrate {} {} {}", core_name(), nops, empty);
    let mut r = Reader::new(PROBLEMS);
    if r.take(4) != b"WNDP" {
        hprintln!("not a problem file");
        debug::exit(debug::EXIT_FAILURE);
    }
    let count = r.u32();
    for _ in 0..count {
        let case = Case::read(&mut r);
        // A fresh arena per case: each case's handles are all it holds.
        // SAFETY: the arena is this program's alone, and no handle outlives the case.
        unsafe {
            ok(
                windup_memory_init(core::ptr::addr_of_mut!(ARENA).cast(), 64 * 1024),
                "memory",
            )
        };
        run_f64(&case);
        hprintln!(
            "memory {} f64 {} {}",
            case.name,
            windup_memory_used(),
            windup_memory_bytes(case.m, case.n)
        );
        if case.levels.is_none() {
            unsafe {
                ok(
                    windup_memory_init(core::ptr::addr_of_mut!(ARENA).cast(), 64 * 1024),
                    "memory",
                )
            };
            run_f32(&case);
            hprintln!(
                "memory {} f32 {} {}",
                case.name,
                windup_memory_used(),
                windup_f32_memory_bytes(case.m, case.n)
            );
        }
    }
    hprintln!("done");
    debug::exit(debug::EXIT_SUCCESS);
    loop {
        cortex_m::asm::wfi();
    }
}
