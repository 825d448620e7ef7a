//! Instruction counts per prioritised tick, for comparing allocators on a shared machine where
//! times drift: `valgrind --tool=callgrind target/release/examples/prioritized_instructions
//! CASE MODE SOLVER N` for N ticks and for N = 0; the difference over N is one tick. CASE is
//! `6x6`, `quad` or `6x7` (the problems of `cargo bench -p windup-core --bench prioritized`),
//! MODE `again`, `drift` or `steer` (the drift's demands with J held), SOLVER `prioritized` or
//! `active_set`, each warm from the tick before, or with `-cold` (`prioritized-cold`) reset
//! before every tick: the cold tick, as after a fault or a restart, from the violators.
//!
//! Three more commands serve a side-by-side run with another solver (issue 17's comparison with
//! DAQP's hierarchical mode, kept outside the repository):
//! - `export PATH` writes every problem (the levels, Q, R, the box, the `again` tick and the 64
//!   `drift` ticks, each with this crate's answer u) as whitespace-separated text;
//! - `time` prints `case,mode,solver,ns_per_tick` for both solvers and every mode: the median
//!   over 11 batches of at least 20 µs after half a second of the 6 × 6 prioritised tick, the
//!   same rule as the peer's timer;
//! - `ratio` prints `case,mode,prioritized_ns,active_set_ns,ratio`: the two solvers timed in
//!   41 alternating pairs of batches (at least 20 µs each), the ratio the median of the pairs'
//!   ratios, which a machine whose speed swings between runs moves far less than it moves the
//!   times.

#[path = "../crates/windup-core/benches/common/prioritized_problems.rs"]
mod problems;
#[path = "common/timer.rs"]
mod timer;

use std::fmt::Write as _;
use std::hint::black_box;

use nalgebra::{SMatrix, SVector};
use problems::Case;
use timer::time;
use windup_core::{
    ActiveSetSettings, ActiveSetWls, Allocate, Allocation, ControlAllocator, Prioritized, PrioritizedSettings, Problem,
};

/// A mode's ticks: the 64-tick drift or steer trajectory, or the one `again` problem.
fn trajectory<const M: usize, const N: usize>(
    case: &Case<M, N>,
    mode: &str,
) -> Vec<(SMatrix<f64, M, N>, SVector<f64, M>)> {
    match mode {
        "drift" => (0..64).map(|t| case.drifted(t)).collect(),
        "steer" => (0..64).map(|t| case.steered(t)).collect(),
        _ => vec![(case.j, case.v)],
    }
}

fn run<const M: usize, const N: usize>(case: Case<M, N>, mode: &str, prioritized: bool, cold: bool, ticks: usize) {
    let up = SVector::<f64, N>::zeros();
    let mut solver = solver_for(&case, prioritized);
    let trajectory = trajectory(&case, mode);
    let mut out = Allocation::new(nalgebra::Const::<N>);
    // One tick outside the count's difference: the warm start's memory.
    solver
        .allocate(&Problem::target(&case.j, &case.v, &up, &case.bounds), &mut out)
        .unwrap();
    let mut iterations = 0;
    for t in 0..ticks {
        let (j, v) = &trajectory[t % trajectory.len()];
        let p = Problem::target(j, v, &up, &case.bounds);
        if cold {
            solver.reset();
        }
        black_box(solver.allocate(black_box(&p), &mut out).unwrap());
        iterations += out.info.iterations;
    }
    println!(
        "{} ticks, {iterations} iterations, {} held at the end",
        ticks,
        out.info.saturations.len()
    );
}

fn solver_for<const M: usize, const N: usize>(
    case: &Case<M, N>,
    prioritized: bool,
) -> Box<dyn ControlAllocator<nalgebra::Const<M>, nalgebra::Const<N>>> {
    if prioritized {
        Box::new(Prioritized::new(case.weights.clone(), &case.levels, PrioritizedSettings::default()).unwrap())
    } else {
        Box::new(ActiveSetWls::new(case.weights.clone(), ActiveSetSettings::default()))
    }
}

fn numbers(s: &mut String, key: &str, values: impl Iterator<Item = f64>) {
    s.push_str(key);
    for x in values {
        write!(s, " {x:e}").unwrap();
    }
    s.push('\n');
}

/// One case as text: `case NAME m n ticks`, the levels (`level SCALED COUNT ROWS...`), Q, R, the
/// box, then `again` and the drift ticks, each `tick` J (row-major), v and the prioritised answer
/// u (along the trajectory, each tick warm from the one before, as the timer runs it).
fn export_case<const M: usize, const N: usize>(s: &mut String, name: &str, case: &Case<M, N>) {
    let ticks = 64;
    writeln!(s, "case {name} {M} {N} {ticks} {}", case.levels.len()).unwrap();
    for level in &case.levels {
        write!(s, "level {} {}", u8::from(level.is_scaled()), level.rows().len()).unwrap();
        for r in level.rows() {
            write!(s, " {r}").unwrap();
        }
        s.push('\n');
    }
    numbers(s, "Q", case.weights.q().iter().copied());
    numbers(s, "R", case.weights.r().iter().copied());
    numbers(s, "lower", case.bounds.lower.iter().copied());
    numbers(s, "upper", case.bounds.upper.iter().copied());
    let mut prioritized = solver_for(case, true);
    export_tick(s, prioritized.as_mut(), case, &case.j, &case.v);
    let mut prioritized = solver_for(case, true);
    for t in 0..ticks {
        let (j, v) = case.drifted(t);
        export_tick(s, prioritized.as_mut(), case, &j, &v);
    }
}

fn export_tick<const M: usize, const N: usize>(
    s: &mut String,
    solver: &mut dyn ControlAllocator<nalgebra::Const<M>, nalgebra::Const<N>>,
    case: &Case<M, N>,
    j: &SMatrix<f64, M, N>,
    v: &SVector<f64, M>,
) {
    let up = SVector::<f64, N>::zeros();
    let mut out = Allocation::new(nalgebra::Const::<N>);
    solver
        .allocate(&Problem::target(j, v, &up, &case.bounds), &mut out)
        .unwrap();
    s.push_str("tick\n");
    numbers(s, "J", (0..M).flat_map(|r| (0..N).map(move |c| j[(r, c)])));
    numbers(s, "v", v.iter().copied());
    numbers(s, "u", out.command.iter().copied());
}

/// Half a second of the case's prioritised "again" tick, before anything is timed.
fn warm_up_on<const M: usize, const N: usize>(case: &Case<M, N>) {
    let up = SVector::<f64, N>::zeros();
    let mut out = Allocation::new(nalgebra::Const::<N>);
    let mut solver = solver_for(case, true);
    let again = Problem::target(&case.j, &case.v, &up, &case.bounds);
    timer::warm_up(|| {
        black_box(solver.allocate(black_box(&again), &mut out).unwrap());
    });
}

fn time_case<const M: usize, const N: usize>(name: &str, case: &Case<M, N>) {
    let up = SVector::<f64, N>::zeros();
    let (drift, steer) = (trajectory(case, "drift"), trajectory(case, "steer"));
    for prioritized in [true, false] {
        let solver_name = if prioritized { "prioritized" } else { "active_set" };
        let mut out = Allocation::new(nalgebra::Const::<N>);
        let mut solver = solver_for(case, prioritized);
        let again = Problem::target(&case.j, &case.v, &up, &case.bounds);
        let ns = time(|| {
            black_box(solver.allocate(black_box(&again), &mut out).unwrap());
        });
        println!("{name},again,{solver_name},{ns:.1}");
        for (mode, trajectory) in [("drift", &drift), ("steer", &steer)] {
            let mut solver = solver_for(case, prioritized);
            let mut t = 0;
            let ns = time(|| {
                let (j, v) = &trajectory[t % trajectory.len()];
                t += 1;
                black_box(
                    solver
                        .allocate(black_box(&Problem::target(j, v, &up, &case.bounds)), &mut out)
                        .unwrap(),
                );
            });
            println!("{name},{mode},{solver_name},{ns:.1}");
        }
    }
}

/// A tick of one solver along one mode's trajectory, kept warm across calls.
struct Ticker<const M: usize, const N: usize> {
    solver: Box<dyn ControlAllocator<nalgebra::Const<M>, nalgebra::Const<N>>>,
    out: Allocation<nalgebra::Const<N>>,
    trajectory: Vec<(SMatrix<f64, M, N>, SVector<f64, M>)>,
    t: usize,
}

impl<const M: usize, const N: usize> Ticker<M, N> {
    fn tick(&mut self, bounds: &windup_core::Bounds<nalgebra::Const<N>>) {
        let up = SVector::<f64, N>::zeros();
        let (j, v) = &self.trajectory[self.t % self.trajectory.len()];
        self.t += 1;
        black_box(
            self.solver
                .allocate(black_box(&Problem::target(j, v, &up, bounds)), &mut self.out)
                .unwrap(),
        );
    }
}

/// `case,mode,prioritized_ns,active_set_ns,ratio` for every mode: 41 pairs of batches, each
/// of at least 20 µs, the prioritised one then the single-level one, so that both halves of a
/// pair see the machine at nearly the same speed; the times are each solver's median batch,
/// the ratio the median of the pairs' ratios.
fn ratio_case<const M: usize, const N: usize>(name: &str, case: &Case<M, N>) {
    for mode in ["again", "drift", "steer"] {
        let trajectory = trajectory(case, mode);
        let mut tickers = [true, false].map(|prioritized| Ticker {
            solver: solver_for(case, prioritized),
            out: Allocation::new(nalgebra::Const::<N>),
            trajectory: trajectory.clone(),
            t: 0,
        });
        let calls = tickers
            .each_mut()
            .map(|ticker| timer::batch_calls(|| ticker.tick(&case.bounds)));
        let (mut times, mut ratios) = ([Vec::new(), Vec::new()], Vec::new());
        for _ in 0..41 {
            let pair = [0, 1].map(|s| {
                let t = std::time::Instant::now();
                for _ in 0..calls[s] {
                    tickers[s].tick(&case.bounds);
                }
                t.elapsed().as_nanos() as f64 / calls[s] as f64
            });
            ratios.push(pair[0] / pair[1]);
            times[0].push(pair[0]);
            times[1].push(pair[1]);
        }
        let [p, a] = times.map(timer::median);
        println!("{name},{mode},{p:.1},{a:.1},{:.3}", timer::median(ratios));
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("export") {
        let Some(path) = args.get(2) else {
            eprintln!("usage: prioritized_instructions export PATH");
            std::process::exit(2);
        };
        let mut s = String::from("windup-prioritized 1 3\n");
        export_case(&mut s, "6x6", &problems::two_level_6x6());
        export_case(&mut s, "quad", &problems::three_level_quad());
        export_case(&mut s, "6x7", &problems::scaled_6x7());
        std::fs::write(path, s).unwrap();
        return;
    }
    if args.get(1).map(String::as_str) == Some("ratio") {
        warm_up_on(&problems::two_level_6x6());
        println!("case,mode,prioritized_ns,active_set_ns,ratio");
        ratio_case("6x6", &problems::two_level_6x6());
        ratio_case("quad", &problems::three_level_quad());
        ratio_case("6x7", &problems::scaled_6x7());
        return;
    }
    if args.get(1).map(String::as_str) == Some("time") {
        warm_up_on(&problems::two_level_6x6());
        println!("case,mode,solver,ns_per_tick");
        time_case("6x6", &problems::two_level_6x6());
        time_case("quad", &problems::three_level_quad());
        time_case("6x7", &problems::scaled_6x7());
        return;
    }
    let usage =
        "usage: prioritized_instructions 6x6|quad|6x7 again|drift|steer prioritized|active_set[-cold] N | export PATH | time | ratio";
    let (Some(case), Some(mode), Some(solver), Some(ticks)) = (
        args.get(1),
        args.get(2),
        args.get(3),
        args.get(4).and_then(|n| n.parse::<usize>().ok()),
    ) else {
        eprintln!("{usage}");
        std::process::exit(2);
    };
    if !matches!(mode.as_str(), "again" | "drift" | "steer") {
        eprintln!("{usage}");
        std::process::exit(2);
    }
    let (name, cold) = match solver.strip_suffix("-cold") {
        Some(name) => (name, true),
        None => (solver.as_str(), false),
    };
    if !matches!(name, "prioritized" | "active_set") {
        eprintln!("{usage}");
        std::process::exit(2);
    }
    let prioritized = name == "prioritized";
    match case.as_str() {
        "6x6" => run(problems::two_level_6x6(), mode, prioritized, cold, ticks),
        "quad" => run(problems::three_level_quad(), mode, prioritized, cold, ticks),
        "6x7" => run(problems::scaled_6x7(), mode, prioritized, cold, ticks),
        _ => {
            eprintln!("{usage}");
            std::process::exit(2);
        }
    }
}
