//! Instruction counts per prioritised tick, for comparing allocators on a shared machine where
//! times drift: `valgrind --tool=callgrind target/release/examples/prioritized_instructions
//! CASE MODE SOLVER N` for N ticks and for N = 0; the difference over N is one tick. CASE is
//! `6x6`, `quad` or `6x7` (the problems of `cargo bench -p windup-core --bench prioritized`),
//! MODE `again` or `drift`, SOLVER `prioritized` or `active_set`.

#[path = "../crates/windup-core/benches/common/prioritized_problems.rs"]
mod problems;

use std::hint::black_box;

use nalgebra::{SMatrix, SVector};
use problems::Case;
use windup_core::{
    ActiveSetSettings, ActiveSetWls, Allocation, ControlAllocator, Prioritized, PrioritizedSettings, Problem,
};

fn run<const M: usize, const N: usize>(case: Case<M, N>, drift: bool, prioritized: bool, ticks: usize) {
    let up = SVector::<f64, N>::zeros();
    let mut solver: Box<dyn ControlAllocator<_, _>> = if prioritized {
        Box::new(Prioritized::new(case.weights.clone(), &case.levels, PrioritizedSettings::default()).unwrap())
    } else {
        Box::new(ActiveSetWls::new(case.weights.clone(), ActiveSetSettings::default()))
    };
    let trajectory: Vec<(SMatrix<f64, M, N>, SVector<f64, M>)> = if drift {
        (0..64).map(|t| case.drifted(t)).collect()
    } else {
        vec![(case.j, case.v)]
    };
    let mut out = Allocation::new(nalgebra::Const::<N>);
    // One tick outside the count's difference: the warm start's memory.
    solver
        .allocate(&Problem::target(&case.j, &case.v, &up, &case.bounds), &mut out)
        .unwrap();
    let mut iterations = 0;
    for t in 0..ticks {
        let (j, v) = &trajectory[t % trajectory.len()];
        let p = Problem::target(j, v, &up, &case.bounds);
        black_box(solver.allocate(black_box(&p), &mut out).unwrap());
        iterations += out.info.iterations;
    }
    println!(
        "{} ticks, {iterations} iterations, {} held at the end",
        ticks,
        out.info.saturations.len()
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: prioritized_instructions 6x6|quad|6x7 again|drift prioritized|active_set N";
    let (Some(case), Some(mode), Some(solver), Some(ticks)) = (
        args.get(1),
        args.get(2),
        args.get(3),
        args.get(4).and_then(|n| n.parse::<usize>().ok()),
    ) else {
        eprintln!("{usage}");
        std::process::exit(2);
    };
    let (drift, prioritized) = (mode == "drift", solver == "prioritized");
    match case.as_str() {
        "6x6" => run(problems::two_level_6x6(), drift, prioritized, ticks),
        "quad" => run(problems::three_level_quad(), drift, prioritized, ticks),
        "6x7" => run(problems::scaled_6x7(), drift, prioritized, ticks),
        _ => {
            eprintln!("{usage}");
            std::process::exit(2);
        }
    }
}
