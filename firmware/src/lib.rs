//! What the firmware binaries share: the problem file's reader, the instruction counter and
//! the output, without heap or formatting beyond semihosting's.

#![no_std]

use cortex_m::peripheral::{syst::SystClkSource, SYST};

/// The problem file the host wrote (`firmware_cases`), built into the image.
pub static PROBLEMS: &[u8] = include_bytes!(env!("WINDUP_PROBLEMS"));

/// The most actuators and outputs of a case.
pub const MAX_N: usize = 8;
pub const MAX_M: usize = 4;

/// A cursor over the problem file.
pub struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    pub fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, at: 0 }
    }

    pub fn take(&mut self, len: usize) -> &'a [u8] {
        let s = &self.bytes[self.at..self.at + len];
        self.at += len;
        s
    }

    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take(4).try_into().unwrap())
    }

    pub fn f64s(&mut self, dst: &mut [f64]) {
        for d in dst {
            *d = f64::from_le_bytes(self.take(8).try_into().unwrap());
        }
    }
}

/// One case's fixed data.
pub struct Case<'a> {
    pub name: &'a str,
    pub m: usize,
    pub n: usize,
    pub ticks: usize,
    pub dead_from: usize,
    pub levels: Option<[u32; MAX_M]>,
    pub j: [f64; MAX_M * MAX_N],
    pub q: [f64; MAX_M],
    pub r: [f64; MAX_N],
    pub min: [f64; MAX_N],
    pub max: [f64; MAX_N],
    pub slew: [f64; MAX_N],
    pub trim: [f64; MAX_N],
    /// Where the ticks' setpoints start in the file.
    pub setpoints: usize,
}

impl<'a> Case<'a> {
    /// The next case from `r` (leaves `r` after its setpoints).
    pub fn read(r: &mut Reader<'a>) -> Self {
        let raw = r.take(16);
        let len = raw.iter().position(|&b| b == 0).unwrap_or(16);
        let name = core::str::from_utf8(&raw[..len]).unwrap_or("?");
        let (m, n, ticks, dead) = (r.u32() as usize, r.u32() as usize, r.u32() as usize, r.u32());
        let levels = match r.u32() {
            0 => None,
            _ => {
                let mut l = [0; MAX_M];
                for x in l.iter_mut().take(m) {
                    *x = r.u32();
                }
                Some(l)
            }
        };
        let mut c = Case {
            name,
            m,
            n,
            ticks,
            dead_from: if dead == u32::MAX { usize::MAX } else { dead as usize },
            levels,
            j: [0.0; MAX_M * MAX_N],
            q: [0.0; MAX_M],
            r: [0.0; MAX_N],
            min: [0.0; MAX_N],
            max: [0.0; MAX_N],
            slew: [0.0; MAX_N],
            trim: [0.0; MAX_N],
            setpoints: 0,
        };
        r.f64s(&mut c.j[..m * n]);
        r.f64s(&mut c.q[..m]);
        r.f64s(&mut c.r[..n]);
        r.f64s(&mut c.min[..n]);
        r.f64s(&mut c.max[..n]);
        r.f64s(&mut c.slew[..n]);
        r.f64s(&mut c.trim[..n]);
        c.setpoints = r.at;
        r.at += ticks * m * 8;
        c
    }

    /// Tick k's setpoint.
    pub fn setpoint(&self, k: usize, out: &mut [f64; MAX_M]) {
        let mut r = Reader {
            bytes: PROBLEMS,
            at: self.setpoints + k * self.m * 8,
        };
        r.f64s(&mut out[..self.m]);
    }
}

/// SysTick as a counter of the core clock: QEMU with `-icount` advances it by a fixed amount
/// per instruction, which [`calibrate`] measures.
pub fn start_counter(syst: &mut SYST) {
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(0x00FF_FFFF);
    syst.clear_current();
    syst.enable_counter();
}

/// The counter's ticks since `before` (a read of [`SYST::get_current`]; it counts down).
pub fn elapsed(before: u32) -> u32 {
    before.wrapping_sub(SYST::get_current()) & 0x00FF_FFFF
}

/// Counter ticks for 256 instructions (a straight run of `nop`s), minus the two reads'
/// own cost measured around nothing.
pub fn calibrate() -> (u32, u32) {
    let before = SYST::get_current();
    let empty = elapsed(before);
    let before = SYST::get_current();
    nops_256();
    (elapsed(before), empty)
}

#[inline(never)]
fn nops_256() {
    // SAFETY: nops.
    unsafe { core::arch::asm!(".rept 256", "nop", ".endr", options(nomem, nostack, preserves_flags)) }
}

/// The core this runs on, from the CPUID register: "cortex-m4", "cortex-m7" or "cortex-m".
pub fn core_name() -> &'static str {
    // SAFETY: a read of CPUID, which is always mapped.
    let cpuid = unsafe { (*cortex_m::peripheral::CPUID::PTR).base.read() };
    match (cpuid >> 4) & 0xfff {
        0xc24 => "cortex-m4",
        0xc27 => "cortex-m7",
        _ => "cortex-m",
    }
}
