//! An adversarial search for the allocators' iteration counts over every size the C ABI accepts
//! (m ≤ 32 outputs, n ≤ 64 actuators): how many subproblem solves a tick takes at worst, against
//! the stated caps (single level: `ActiveSetSettings::iteration_bound(n)` = 3n + 8; prioritised:
//! `Prioritized::iteration_bound`).
//!
//! ```sh
//! cargo run --release --example bound_search -- [PROBLEMS_PER_SIZE] [SEED]
//! ```
//!
//! Draws, each through one solver per size and family that is reused from problem to problem
//! (the weights drawn once; every first tick is warm-started from a different problem) and
//! ticked four times per problem:
//! - `random`: J entries N(0, 1), boxes [−1, 1], ideal commands N(0, 3²): most bounds active;
//! - `degenerate`: J of rank ⌈min(m, n)/3⌉ with one column repeated, columns scaled by 10^U(−3, 3),
//!   R down to 1e-8 of JᵀQJ, one box in four a single point;
//! - `flip`: the ideal command's sign flips every tick, so every bound changes side;
//! - `far`: ideal commands 100× outside the box, a new direction every tick.
//!
//! Prints one row per size and family: the worst and median iteration count, the cap, and how
//! many ticks reached it (those return their best admissible command with `iteration-limit`).

use nalgebra::{DMatrix, DVector, Dyn};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use windup::core::{
    ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, Level, Limit, Prioritized, PrioritizedSettings,
    Problem, TickStatus, WarmStart, Weights,
};

const TICKS: usize = 4;
const FAMILIES: [&str; 4] = ["random", "degenerate", "flip", "far"];

struct Draw {
    j: DMatrix<f64>,
    q: DVector<f64>,
    r: DVector<f64>,
    lower: DVector<f64>,
    upper: DVector<f64>,
    command: DVector<f64>,
}

fn normal(rng: &mut StdRng) -> f64 {
    // Box–Muller: two uniforms give one standard normal.
    let (a, b): (f64, f64) = (rng.random_range(f64::EPSILON..1.0), rng.random());
    (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
}

fn draw(family: &str, m: usize, n: usize, rng: &mut StdRng) -> Draw {
    let mut j = DMatrix::from_fn(m, n, |_, _| normal(rng));
    let q = DVector::from_fn(m, |_, _| 10f64.powf(rng.random_range(-1.0..1.0)));
    let mut r = DVector::from_fn(n, |_, _| 10f64.powf(rng.random_range(-3.0..-1.0)));
    let mut lower = DVector::from_element(n, -1.0);
    let mut upper = DVector::from_element(n, 1.0);
    let scale = if family == "far" { 100.0 } else { 3.0 };
    let command = DVector::from_fn(n, |_, _| scale * normal(rng));
    if family == "degenerate" {
        let rank = m.min(n).div_ceil(3);
        let a = DMatrix::from_fn(m, rank, |_, _| normal(rng));
        let b = DMatrix::from_fn(rank, n, |_, _| normal(rng));
        j = a * b;
        if n > 1 {
            let (from, to) = (rng.random_range(0..n), rng.random_range(0..n));
            let c = j.column(from).clone_owned();
            j.set_column(to, &c);
        }
        for c in 0..n {
            let s = 10f64.powf(rng.random_range(-3.0..3.0));
            j.column_mut(c).scale_mut(s);
        }
        let jtj = (j.transpose() * &j).diagonal();
        for i in 0..n {
            r[i] = (1e-8 * jtj[i]).max(1e-12);
            if rng.random_range(0..4) == 0 {
                let v = rng.random_range(-1.0..1.0);
                (lower[i], upper[i]) = (v, v);
            }
        }
    }
    Draw {
        j,
        q,
        r,
        lower,
        upper,
        command,
    }
}

/// The next tick's ideal command of a family.
fn advance(family: &str, d: &mut Draw, tick: usize, rng: &mut StdRng) {
    match family {
        "flip" => d.command.neg_mut(),
        "far" => {
            for v in d.command.iter_mut() {
                *v = 100.0 * normal(rng);
            }
        }
        _ => {
            for (i, v) in d.command.iter_mut().enumerate() {
                *v += 0.1 * ((i + 3 * tick) as f64).sin();
            }
        }
    }
}

#[derive(Default)]
struct Tally {
    iterations: Vec<usize>,
    at_cap: usize,
    cap: usize,
}

impl Tally {
    fn row(&mut self, what: &str, m: usize, n: usize, family: &str) {
        self.iterations.sort_unstable();
        let worst = *self.iterations.last().unwrap_or(&0);
        let median = self.iterations.get(self.iterations.len() / 2).copied().unwrap_or(0);
        println!(
            "| {what} | {m} × {n} | {family} | {worst} | {median} | {} | {:.2} | {} |",
            self.cap,
            worst as f64 / self.cap as f64,
            self.at_cap
        );
    }
}

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let problems = args.first().copied().unwrap_or(200);
    let seed = args.get(1).copied().unwrap_or(1) as u64;
    let ms = [1, 2, 3, 4, 6, 8, 12, 16, 24, 32];
    let ns = [1, 2, 4, 6, 8, 12, 16, 24, 32, 48, 64];
    println!("| allocator | m × n | draws | worst iterations | median | cap | worst / cap | ticks at the cap |");
    println!("|---|---|---|---|---|---|---|---|");
    let mut rng = StdRng::seed_from_u64(seed);
    for &m in &ms {
        for &n in &ns {
            for family in FAMILIES {
                let weights = |d: &Draw| Weights::new(d.q.clone(), d.r.clone()).unwrap();
                let first = draw(family, m, n, &mut rng);
                let mut single = ActiveSetWls::new(weights(&first), ActiveSetSettings::default());
                // The same problems from the violators every tick: what the warm start costs.
                let violators = ActiveSetSettings::default().with_warm_start(WarmStart::Violators);
                let mut cold = ActiveSetWls::new(weights(&first), violators);
                // Two levels: the first half of the outputs above the rest (one level when m = 1).
                let levels: Vec<Level> = if m == 1 {
                    vec![Level::new([0])]
                } else {
                    vec![
                        Level::new((0..m / 2).collect::<Vec<_>>()),
                        Level::new((m / 2..m).collect::<Vec<_>>()),
                    ]
                };
                let mut prio = Prioritized::new(weights(&first), &levels, PrioritizedSettings::default()).unwrap();
                let (mut s_tally, mut c_tally, mut p_tally) = (Tally::default(), Tally::default(), Tally::default());
                s_tally.cap = ActiveSetSettings::default().cap(n);
                c_tally.cap = s_tally.cap;
                p_tally.cap = prio.iteration_bound();
                let mut out = Allocation::new(Dyn(n));
                for _ in 0..problems {
                    // A new J, box and demand under the same weights: the solver's warm start is
                    // the previous problem's working set.
                    let mut d = draw(family, m, n, &mut rng);
                    for tick in 0..TICKS {
                        if tick > 0 {
                            advance(family, &mut d, tick, &mut rng);
                        }
                        let b = Bounds::from_bounds(d.lower.clone(), d.upper.clone(), Limit::Position).unwrap();
                        let problem = Problem::ideal(&d.j, &d.command, &b);
                        for (solver, tally) in [
                            (&mut single as &mut dyn Allocate<Dyn, Dyn>, &mut s_tally),
                            (&mut cold as &mut dyn Allocate<Dyn, Dyn>, &mut c_tally),
                            (&mut prio as &mut dyn Allocate<Dyn, Dyn>, &mut p_tally),
                        ] {
                            if let Ok(status) = solver.allocate(&problem, &mut out) {
                                tally.iterations.push(out.info.iterations);
                                if status == TickStatus::IterationLimit {
                                    tally.at_cap += 1;
                                }
                            }
                        }
                    }
                }
                s_tally.row("single level", m, n, family);
                c_tally.row("single level, from the violators", m, n, family);
                p_tally.row("prioritised", m, n, family);
            }
        }
    }
}
