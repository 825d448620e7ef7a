//! An adversarial search of the allocators' iteration counts (see `examples/bound_search.rs`,
//! which prints it, and `windup-core/tests/bound_search.rs`, which asserts that no tick reaches
//! the cap): one solver per size and family reused from problem to problem, four ticks each.
//!
//! Draws:
//! - `random`: J entries N(0, 1), boxes [−1, 1], ideal commands N(0, 3²): most bounds active;
//! - `degenerate`: J of rank ⌈min(m, n)/3⌉ with one column repeated, columns scaled by 10^U(−3, 3),
//!   R down to 1e-8 of JᵀQJ, one box in four a single point;
//! - `flip`: the ideal command's sign flips every tick, so every bound changes side;
//! - `far`: ideal commands 100× outside the box, a new direction every tick.

use nalgebra::{DMatrix, DVector, Dyn};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use windup_core::{
    ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, Level, Limit, Prioritized, PrioritizedSettings,
    Problem, TickStatus, WarmStart, Weights,
};

const TICKS: usize = 4;
/// The families of draws.
pub const FAMILIES: [&str; 4] = ["random", "degenerate", "flip", "far"];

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

/// One allocator's iteration counts on one size and family.
#[derive(Debug, Clone, Default)]
pub struct Tally {
    /// Every tick's iterations, sorted.
    pub iterations: Vec<usize>,
    /// Ticks that ended at the cap (`iteration-limit`).
    pub at_cap: usize,
    /// The cap.
    pub cap: usize,
}

impl Tally {
    /// The largest count.
    pub fn worst(&self) -> usize {
        self.iterations.last().copied().unwrap_or(0)
    }

    /// The median count.
    pub fn median(&self) -> usize {
        self.iterations.get(self.iterations.len() / 2).copied().unwrap_or(0)
    }
}

/// The three allocators' tallies on one size and family: single level warm (the default), single
/// level from the violators every tick, prioritised with two levels.
#[derive(Debug, Clone)]
pub struct SizeResult {
    /// Outputs.
    pub m: usize,
    /// Actuators.
    pub n: usize,
    /// One of [`FAMILIES`].
    pub family: &'static str,
    /// Single level, warm start from the previous tick.
    pub single: Tally,
    /// Single level, from the violators every tick.
    pub violators: Tally,
    /// Prioritised, the first half of the outputs above the rest.
    pub prioritized: Tally,
}

/// `problems` problems of four ticks on an m × n size and family, seeded by `rng`.
pub fn search(m: usize, n: usize, family: &'static str, problems: usize, rng: &mut StdRng) -> SizeResult {
    let weights = |d: &Draw| Weights::new(d.q.clone(), d.r.clone()).expect("drawn weights are valid");
    let first = draw(family, m, n, rng);
    let mut single = ActiveSetWls::new(weights(&first), ActiveSetSettings::default());
    let violators = ActiveSetSettings::default().with_warm_start(WarmStart::Violators);
    let mut cold = ActiveSetWls::new(weights(&first), violators);
    let levels: Vec<Level> = if m == 1 {
        vec![Level::new([0])]
    } else {
        vec![
            Level::new((0..m / 2).collect::<Vec<_>>()),
            Level::new((m / 2..m).collect::<Vec<_>>()),
        ]
    };
    let mut prio = Prioritized::new(weights(&first), &levels, PrioritizedSettings::default()).expect("two levels");
    let mut tallies = [Tally::default(), Tally::default(), Tally::default()];
    tallies[0].cap = ActiveSetSettings::iteration_bound(n);
    tallies[1].cap = tallies[0].cap;
    tallies[2].cap = prio.iteration_bound();
    let mut out = Allocation::new(Dyn(n));
    for _ in 0..problems {
        // A new J, box and demand under the same weights: the solver's warm start is the
        // previous problem's working set.
        let mut d = draw(family, m, n, rng);
        for tick in 0..TICKS {
            if tick > 0 {
                advance(family, &mut d, tick, rng);
            }
            let b = Bounds::from_bounds(d.lower.clone(), d.upper.clone(), Limit::Position).expect("ordered box");
            let problem = Problem::ideal(&d.j, &d.command, &b);
            let solvers: [&mut dyn Allocate<Dyn, Dyn>; 3] = [&mut single, &mut cold, &mut prio];
            for (solver, tally) in solvers.into_iter().zip(tallies.iter_mut()) {
                if let Ok(status) = solver.allocate(&problem, &mut out) {
                    tally.iterations.push(out.info.iterations);
                    if status == TickStatus::IterationLimit {
                        tally.at_cap += 1;
                    }
                }
            }
        }
    }
    for t in &mut tallies {
        t.iterations.sort_unstable();
    }
    let [single, violators, prioritized] = tallies;
    SizeResult {
        m,
        n,
        family,
        single,
        violators,
        prioritized,
    }
}

/// The seeded generator of a search.
pub fn rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}
