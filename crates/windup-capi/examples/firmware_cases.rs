//! The firmware check's problems and the host's answers to them, through the host build of the
//! same C ABI (`scripts/firmware-check` runs it, then the same problems on Cortex-M under QEMU,
//! and compares).
//!
//! ```text
//! cargo run --release -p windup-capi --example firmware_cases -- PROBLEMS ANSWERS
//! ```
//!
//! PROBLEMS (binary, little-endian) gets the cases: multirotors of the Iris's class in PX4's
//! axis order (roll, pitch, yaw torque in N·m, then thrust along z in N, upward negative) with
//! motor thrusts in N as actuators (0 to 8 N, slewing at most 0.4 N a 400 Hz tick): quad X, hexa
//! X, octo X, each healthy and with motor 0 dead from tick 100 (pinned at 0 N), each with one
//! weighted criterion and (double precision) with the levels [roll, pitch] > [thrust] > [yaw].
//! Each case is 200 ticks of a wrench setpoint that saturates now and then.
//!
//! ANSWERS gets one line per case, precision and tick, `NAME PRECISION TICK STATUS ITERATIONS
//! BITS...` (each command's bits in hex), the lines the firmware prints for the same ticks. The
//! program also checks each single-precision answer against the double-precision one, within
//! the bound docs/c-abi.md states (64 κ(H) ε₃₂ of 1 + max|u|, κ the condition number of
//! H = JᵀQJ + R), and exits non-zero if one is farther.

#![allow(unsafe_code)] // calls the C ABI

use std::fmt::Write as _;

use nalgebra::DMatrix;
use windup_c::*;
use windup_multirotor::geometry::{effectiveness, hexa_x, octo_x, quad_x};

/// Ticks per case.
const TICKS: usize = 200;
/// The tick from which motor 0 is dead in the `-dead` cases.
const DEAD_FROM: usize = 100;

/// One case of the problem file.
struct Case {
    name: String,
    /// J (4 × n, row-major): roll, pitch, yaw torque and z force per newton of motor thrust.
    j: Vec<f64>,
    n: usize,
    dead: bool,
    /// Each output's priority level, or none for one weighted criterion.
    levels: Option<[u32; 4]>,
}

const M: usize = 4;
const Q: [f64; M] = [100.0, 100.0, 1.0, 10.0];
const R: f64 = 1e-3;
const MAX_THRUST: f64 = 8.0;
const SLEW: f64 = 0.4;

fn cases() -> Vec<Case> {
    // The Iris's class: 0.25 m arms, drag torque 0.016 N·m per N of thrust.
    let (arm, km) = (0.25, 0.016);
    let frames = [
        ("quad-x", quad_x(arm, 1.0, km)),
        ("hexa-x", hexa_x(arm, 1.0, km)),
        ("octo-x", octo_x(arm, 1.0, km)),
    ];
    let mut out = Vec::new();
    for (name, rotors) in frames {
        let full = effectiveness(&rotors).expect("the frames are valid");
        let n = rotors.len();
        // PX4's rows 0, 1, 2 (torques) and 5 (z force).
        let j: Vec<f64> = [0, 1, 2, 5]
            .iter()
            .flat_map(|&r| (0..n).map(move |c| (r, c)))
            .map(|(r, c)| full[(r, c)])
            .collect();
        for dead in [false, true] {
            for levels in [None, Some([0, 0, 2, 1])] {
                let mut label = name.to_string();
                if dead {
                    label.push_str("-dead");
                }
                if levels.is_some() {
                    label.push_str("-prio");
                }
                out.push(Case {
                    name: label,
                    j: j.clone(),
                    n,
                    dead,
                    levels,
                });
            }
        }
    }
    out
}

/// The wrench setpoint of tick `k` for an n-rotor frame: hover at 60 % of the thrust range with
/// roll, pitch and yaw demands that sweep past what the motors can give.
fn setpoint(k: usize, n: usize) -> [f64; M] {
    let t = k as f64 * 0.0025;
    let hover = 0.6 * MAX_THRUST * n as f64 / 2.0;
    [
        1.2 * (7.0 * t).sin(),
        0.9 * (5.0 * t + 0.4).sin(),
        0.25 * (3.0 * t).cos(),
        -(hover + 4.0 * (2.0 * t).sin()),
    ]
}

fn put_u32(b: &mut Vec<u8>, x: u32) {
    b.extend_from_slice(&x.to_le_bytes());
}

fn put_f64s(b: &mut Vec<u8>, xs: &[f64]) {
    for x in xs {
        b.extend_from_slice(&x.to_le_bytes());
    }
}

/// The problem file (read by the firmware's `problems.rs`): "WNDP", the case count, then per
/// case its name (16 bytes, NUL-padded), m, n, the tick count, the dead motor's first tick
/// (u32::MAX for none), 1 if it has levels and then each output's level, J (row-major), Q, R,
/// min, max, slew, trim, and each tick's setpoint.
fn problem_file(cases: &[Case]) -> Vec<u8> {
    let mut b = b"WNDP".to_vec();
    put_u32(&mut b, cases.len() as u32);
    for c in cases {
        let mut name = [0u8; 16];
        name[..c.name.len()].copy_from_slice(c.name.as_bytes());
        b.extend_from_slice(&name);
        for x in [
            M as u32,
            c.n as u32,
            TICKS as u32,
            if c.dead { DEAD_FROM as u32 } else { u32::MAX },
        ] {
            put_u32(&mut b, x);
        }
        match c.levels {
            None => put_u32(&mut b, 0),
            Some(l) => {
                put_u32(&mut b, 1);
                l.iter().for_each(|&x| put_u32(&mut b, x));
            }
        }
        let n = c.n;
        put_f64s(&mut b, &c.j);
        put_f64s(&mut b, &Q);
        put_f64s(&mut b, &vec![R; n]);
        put_f64s(&mut b, &vec![0.0; n]);
        put_f64s(&mut b, &vec![MAX_THRUST; n]);
        put_f64s(&mut b, &vec![SLEW; n]);
        put_f64s(&mut b, &vec![0.6 * MAX_THRUST; n]);
        for k in 0..TICKS {
            put_f64s(&mut b, &setpoint(k, n));
        }
    }
    b
}

fn ok(code: WindupCode) {
    assert_eq!(code, WindupCode::Ok, "{:?}", code);
}

/// One answer line.
fn line(out: &mut String, name: &str, precision: &str, k: usize, report: &WindupReport, bits: &[String]) {
    writeln!(
        out,
        "{name} {precision} {k} {} {} {}",
        report.status as u32,
        report.iterations,
        bits.join(" ")
    )
    .unwrap();
}

/// The case's ticks through the double-precision handle.
fn run_f64(c: &Case, answers: &mut String) -> Vec<Vec<f64>> {
    let n = c.n;
    let mut h = std::ptr::null_mut();
    let mut commands = Vec::new();
    // SAFETY: every pointer is to a live array of the length the header asks for.
    unsafe {
        ok(windup_create(
            M,
            n,
            Q.as_ptr(),
            vec![R; n].as_ptr(),
            std::ptr::null(),
            &mut h,
        ));
        ok(windup_set_effectiveness(h, c.j.as_ptr(), WindupLayout::RowMajor as u32));
        let (mut lo, hi) = (vec![0.0; n], vec![MAX_THRUST; n]);
        ok(windup_set_actuator_limits(h, lo.as_ptr(), hi.as_ptr()));
        ok(windup_set_slew_limits(h, vec![SLEW; n].as_ptr()));
        ok(windup_set_trim(h, vec![0.6 * MAX_THRUST; n].as_ptr()));
        if let Some(l) = c.levels {
            ok(windup_set_priorities(h, l.as_ptr(), std::ptr::null()));
        }
        for k in 0..TICKS {
            if c.dead && k == DEAD_FROM {
                lo[0] = 0.0;
                let mut hi = hi.clone();
                hi[0] = 0.0;
                ok(windup_set_actuator_limits(h, lo.as_ptr(), hi.as_ptr()));
            }
            let mut u = vec![0.0; n];
            ok(windup_allocate(h, setpoint(k, n).as_ptr(), u.as_mut_ptr()));
            let mut report = std::mem::zeroed();
            ok(windup_report(h, &mut report));
            let bits: Vec<String> = u.iter().map(|x| format!("{:016x}", x.to_bits())).collect();
            line(answers, &c.name, "f64", k, &report, &bits);
            commands.push(u);
        }
        windup_destroy(h);
    }
    commands
}

/// The case's ticks through the single-precision handle (inputs rounded to float).
fn run_f32(c: &Case, answers: &mut String) -> Vec<Vec<f32>> {
    let n = c.n;
    let narrow = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    let mut h = std::ptr::null_mut();
    let mut commands = Vec::new();
    // SAFETY: as in `run_f64`.
    unsafe {
        ok(windup_f32_create(
            M,
            n,
            narrow(&Q).as_ptr(),
            narrow(&vec![R; n]).as_ptr(),
            std::ptr::null(),
            &mut h,
        ));
        ok(windup_f32_set_effectiveness(
            h,
            narrow(&c.j).as_ptr(),
            WindupLayout::RowMajor as u32,
        ));
        let (lo, mut hi) = (vec![0.0_f32; n], vec![MAX_THRUST as f32; n]);
        ok(windup_f32_set_actuator_limits(h, lo.as_ptr(), hi.as_ptr()));
        ok(windup_f32_set_slew_limits(h, narrow(&vec![SLEW; n]).as_ptr()));
        ok(windup_f32_set_trim(h, narrow(&vec![0.6 * MAX_THRUST; n]).as_ptr()));
        for k in 0..TICKS {
            if c.dead && k == DEAD_FROM {
                hi[0] = 0.0;
                ok(windup_f32_set_actuator_limits(h, lo.as_ptr(), hi.as_ptr()));
            }
            let mut u = vec![0.0_f32; n];
            ok(windup_f32_allocate(h, narrow(&setpoint(k, n)).as_ptr(), u.as_mut_ptr()));
            let mut report = std::mem::zeroed();
            ok(windup_f32_report(h, &mut report));
            let bits: Vec<String> = u.iter().map(|x| format!("{:08x}", x.to_bits())).collect();
            line(answers, &c.name, "f32", k, &report, &bits);
            commands.push(u);
        }
        windup_f32_destroy(h);
    }
    commands
}

/// κ(H) of a case's J, H = JᵀQJ + R (the box does not enter the bound).
fn condition(j: &DMatrix<f64>) -> f64 {
    let n = j.ncols();
    let h = j.transpose() * DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&Q)) * j
        + DMatrix::identity(n, n) * R;
    let ev = h.symmetric_eigenvalues();
    ev.max() / ev.min()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [problems, answers_path] = args.as_slice() else {
        eprintln!("usage: firmware_cases PROBLEMS ANSWERS");
        std::process::exit(2);
    };
    let cases = cases();
    std::fs::write(problems, problem_file(&cases)).expect("problem file written");
    let mut answers = String::new();
    let mut worst = (0.0_f64, String::new());
    let mut failed = false;
    let mut worst_w = (0.0_f64, String::new());
    for c in &cases {
        let double = run_f64(c, &mut answers);
        if c.levels.is_some() {
            continue;
        }
        let single = run_f32(c, &mut answers);
        let jm = DMatrix::from_row_slice(M, c.n, &c.j);
        let bound = 64.0 * condition(&jm) * f64::from(f32::EPSILON);
        for (k, (d, s)) in double.iter().zip(&single).enumerate() {
            let du = nalgebra::DVector::from_iterator(c.n, d.iter().zip(s).map(|(a, &b)| a - f64::from(b)));
            let dw = &jm * &du;
            let v = setpoint(k, c.n);
            let wscale = 1.0 + (0..M).map(|i| Q[i].sqrt() * v[i].abs()).fold(0.0, f64::max);
            let wgap = (0..M).map(|i| Q[i].sqrt() * dw[i].abs()).fold(0.0, f64::max) / wscale;
            if wgap > worst_w.0 {
                worst_w = (wgap, format!("{} tick {k}", c.name));
            }
            let scale = 1.0 + d.iter().fold(0.0_f64, |a, x| a.max(x.abs()));
            let gap = du.amax() / scale;
            if gap / bound > worst.0 {
                worst = (
                    gap / bound,
                    format!("{} tick {k}: {gap:.2e} of the bound {bound:.2e}", c.name),
                );
            }
            failed |= gap > bound;
        }
    }
    std::fs::write(answers_path, answers).expect("answers written");
    println!(
        "host f32 against f64: the weighted wrench J·u agrees to {:.1e} of the demand's scale (worst: {})",
        worst_w.0, worst_w.1
    );
    println!("host f32 against f64: worst {} ({:.3} of the bound)", worst.1, worst.0);
    if failed {
        eprintln!("an f32 answer lies farther from the f64 one than the stated bound");
        std::process::exit(1);
    }
}
