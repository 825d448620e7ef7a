//! The exact allocator's worst tick, in instructions: the soak of
//! `crates/windup-core/tests/active_set.rs` (the same seeded draws: 25 000 problems up to
//! 12 × 32 with degenerate draws, four neighbouring ticks each through one warm-started solver),
//! for `valgrind --tool=callgrind`, which counts instructions repeatably on a shared machine.
//!
//! ```sh
//! cargo build --release -p windup --example soak_instructions
//! B=target/release/examples/soak_instructions
//! $B rank                        # the worst tick (most iterations) and a median tick (by time)
//! valgrind --tool=callgrind $B replay TICK 200   # minus the same with 0: instructions of TICK
//! valgrind --tool=callgrind $B all               # minus `draw`: instructions of all 10^5 ticks
//! ```
//!
//! `replay TICK K` runs the soak up to tick TICK and then solves that tick K more times, each from
//! a copy of the solver as it stood before the tick (the same warm start); the copy's cost is in
//! both runs of the difference only K times, a few hundred instructions against a tick's
//! thousands.

use std::hint::black_box;
use std::time::Instant;

use nalgebra::Dyn;
use proptest::strategy::{Strategy, ValueTree};
use windup::core::{ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Problem};
use windup_testkit::{case, Case, Draws};

const PROBLEMS: usize = 25_000;
const TICKS: usize = 4;

/// The soak's ticks in order, each given to `visit(tick index, case, tick, solver, out)` before
/// it is solved; `solve` says whether to solve it.
fn soak(mut visit: impl FnMut(usize, &Case, &mut ActiveSetWls<Dyn, Dyn>, &mut Allocation<Dyn>) -> bool) {
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strategy = case(12, 32, Draws::Degenerate);
    for k in 0..PROBLEMS {
        let mut c = strategy.new_tree(&mut runner).unwrap().current();
        let mut solver = ActiveSetWls::new(c.weights(), ActiveSetSettings::default());
        let mut out = Allocation::new(Dyn(c.n()));
        for tick in 0..TICKS {
            if tick > 0 {
                for (i, q) in c.command.iter_mut().enumerate() {
                    *q += 0.1 * ((i + 3 * tick) as f64).sin();
                }
            }
            if visit(TICKS * k + tick, &c, &mut solver, &mut out) {
                let b = c.bounds();
                solver
                    .allocate(&Problem::ideal(&c.j, &c.command, &b), &mut out)
                    .unwrap();
            }
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.iter().map(String::as_str).collect::<Vec<_>>().as_slice() {
        ["draw"] => soak(|_, c, _, _| {
            black_box(c);
            false
        }),
        ["all"] => soak(|_, _, _, _| true),
        ["rank"] => {
            let (mut worst, mut times) = ((0, 0, 0, 0), Vec::with_capacity(PROBLEMS * TICKS));
            soak(|t, c, s, out| {
                let b = c.bounds();
                let start = Instant::now();
                s.allocate(&Problem::ideal(&c.j, &c.command, &b), out).unwrap();
                times.push((start.elapsed().as_nanos(), t, out.info.iterations, c.n()));
                worst = worst.max((out.info.iterations, t, c.j.nrows(), c.n()));
                false
            });
            times.sort_unstable();
            let median = times[times.len() / 2];
            println!(
                "worst tick {} ({} × {}, {} iterations, bound {}); median tick by time {} ({} iterations, n = {}, {} ns)",
                worst.1,
                worst.2,
                worst.3,
                worst.0,
                ActiveSetSettings::iteration_bound(worst.3),
                median.1,
                median.2,
                median.3,
                median.0
            );
        }
        ["replay", tick, reps] => {
            let (tick, reps): (usize, usize) = (tick.parse().unwrap(), reps.parse().unwrap());
            soak(|t, c, s, out| {
                if t == tick {
                    let b = c.bounds();
                    let p = Problem::ideal(&c.j, &c.command, &b);
                    for _ in 0..reps {
                        let mut copy = s.clone();
                        copy.allocate(black_box(&p), out).unwrap();
                    }
                }
                t <= tick
            });
        }
        _ => {
            eprintln!("usage: soak_instructions draw | all | rank | replay TICK REPS");
            std::process::exit(2);
        }
    }
}
