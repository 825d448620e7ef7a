//! Instruction counts per tick, for comparing two builds on a shared machine where times drift:
//! `valgrind --tool=callgrind target/release/examples/tick_instructions CASE N` for N ticks and for
//! N = 0; the difference over N is the cost of one tick. CASE is `windup-K`, `exact-cold-K` or
//! `exact-warm-K` (K = 0..=3 joints of the paper's arm tick outside their box), the problems of
//! the `paper_tick` benchmark group.

// Only the arm case of the shared problem families is used here.
#[allow(dead_code)]
#[path = "../benches/common/families.rs"]
mod families;

use std::hint::black_box;

use nalgebra::U6;
use windup::core::{
    ActiveSetSettings, ActiveSetWls, Allocate, Allocation, ControlAllocator, Problem, WarmStart, Weights,
    WindupFeedback, WindupSettings,
};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(case), Some(ticks)) = (args.get(1), args.get(2).and_then(|n| n.parse::<usize>().ok())) else {
        eprintln!("usage: tick_instructions windup-K|exact-cold-K|exact-warm-K N");
        std::process::exit(2);
    };
    let Some((method, k)) = case.rsplit_once('-') else {
        eprintln!("case {case}: expected METHOD-K");
        std::process::exit(2);
    };
    let k: usize = k.parse().unwrap_or(0);
    let (j, _, q, b) = families::arm_case(k).fixed();
    let p = Problem::ideal(&j, &q, &b);
    let mut out = Allocation::new(U6);
    let mut solver: Box<dyn ControlAllocator<U6, U6>> = match method {
        "windup" => Box::new(WindupFeedback::new(Weights::paper_arm(), WindupSettings::default())),
        "exact-cold" => Box::new(ActiveSetWls::new(
            Weights::paper_arm(),
            ActiveSetSettings::default().with_warm_start(WarmStart::Violators),
        )),
        "exact-warm" => Box::new(ActiveSetWls::new(Weights::paper_arm(), ActiveSetSettings::default())),
        _ => {
            eprintln!("method {method}: expected windup, exact-cold or exact-warm");
            std::process::exit(2);
        }
    };
    // One tick outside the count's difference: the warm start's memory and the report's buffers.
    solver.allocate(&p, &mut out).unwrap();
    for _ in 0..ticks {
        black_box(solver.allocate(black_box(&p), &mut out).unwrap());
    }
    println!("{case}: {} saturated", out.info.saturations.len());
}
