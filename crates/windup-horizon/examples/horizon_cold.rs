//! Solves of the horizon QP on a seeded random family: n = 6 actuators, a well-conditioned
//! random J (6 × 6), Q = I, R = 0.01·I, boxes ±1, rate 3/s at dt = 0.02 (ρ = 0.06 per tick), the
//! demanded output J·u*_t along a random walk u*_t that the rate limit cannot follow everywhere.
//! `cold`: independent QPs (a new J and walk each), each from the per-tick optimum clipped to its
//! box and projected (`BandedQp::project`), nothing carried over. `warm`: the QPs of one receding
//! move (one J, QP s over ticks s..s+H of one walk), each from the previous plan one tick on and
//! its shifted working set, as the horizon allocator runs.
//!
//! ```sh
//! cargo run --release -p windup-horizon --example horizon_cold -- H QPS cold|warm
//! cargo run --release -p windup-horizon --example horizon_cold -- H QPS cold|warm export FILE
//! cargo run --release -p windup-horizon --example horizon_cold -- H QPS cold|warm REPS
//! ```
//!
//! The first prints the iterations, the rows active at the end and the median time per QP
//! (setting it up, `project` and `solve`). The second writes the QPs in order and each one's
//! optimal cost (ours) to FILE for a peer's harness (`benches/peers/hpipm`): a line
//! `n H count rho`, then per QP and tick the box (lo, hi), H_t row by row and g_t, then a line
//! with the cost. The third solves them all REPS times and prints nothing, for
//! `valgrind --tool=callgrind`: (Ir(REPS) − Ir(0)) / (REPS·QPS) per solve, the set-up included.

use std::time::Instant;

use nalgebra::Const;
use rand::{Rng, SeedableRng};
use windup_horizon::BandedQp;

const N: usize = 6;

/// One QP's data: H_t, g_t per tick (tick-major).
struct Qp {
    hess: Vec<[[f64; N]; N]>,
    grad: Vec<[f64; N]>,
    guess: Vec<f64>,
}

fn draw(h: usize, rng: &mut rand::rngs::StdRng) -> Qp {
    let mut j = [[0.0; N]; N];
    for (r, row) in j.iter_mut().enumerate() {
        for (c, x) in row.iter_mut().enumerate() {
            *x = rng.random_range(-0.5..0.5) + if r == c { 2.0 } else { 0.0 };
        }
    }
    let mut star = [0.0; N];
    for s in &mut star {
        *s = rng.random_range(-0.8..0.8);
    }
    let (mut hess, mut grad, mut guess) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..h {
        for s in &mut star {
            *s = (*s + rng.random_range(-0.15..0.15_f64)).clamp(-1.3, 1.3);
        }
        let mut v = [0.0; N];
        for (o, vo) in v.iter_mut().enumerate() {
            *vo = (0..N).map(|c| j[o][c] * star[c]).sum();
        }
        let mut ht = [[0.0; N]; N];
        let mut gt = [0.0; N];
        for a in 0..N {
            for b in 0..N {
                ht[a][b] = (0..N).map(|o| j[o][a] * j[o][b]).sum::<f64>() + if a == b { 0.01 } else { 0.0 };
            }
            gt[a] = -(0..N).map(|o| j[o][a] * v[o]).sum::<f64>();
        }
        hess.push(ht);
        grad.push(gt);
        // The tick's own unconstrained optimum is u*_t (R small): clipped to the box.
        guess.extend(star.iter().map(|s| s.clamp(-1.0, 1.0)));
    }
    Qp { hess, grad, guess }
}

/// A receding trajectory: one J, one random walk of `h + count` ticks, QP s over ticks s..s+h.
fn trajectory(h: usize, count: usize, rng: &mut rand::rngs::StdRng) -> Vec<Qp> {
    let whole = draw(h + count, rng);
    (0..count)
        .map(|s| Qp {
            hess: whole.hess[s..s + h].to_vec(),
            grad: whole.grad[s..s + h].to_vec(),
            guess: whole.guess[s * N..(s + h) * N].to_vec(),
        })
        .collect()
}

/// Set up QP `p`; with `previous` (the last plan and its working set, shifted) start from the
/// previous plan one tick on, past its end its last command moved as the per-tick optimum moves
/// (what `HorizonAllocator` does with its preview), else from the per-tick optimum clipped.
fn start(qp: &mut BandedQp<Const<N>>, p: &Qp, previous: Option<&[f64]>) {
    load(qp, p);
    if let Some(plan) = previous {
        let h = p.hess.len();
        let mut guess = plan[N..h * N].to_vec();
        for i in 0..N {
            // (With one planned tick there is no change to follow: the last command again.)
            let moved = if h >= 2 {
                p.guess[(h - 1) * N + i] - p.guess[(h - 2) * N + i]
            } else {
                0.0
            };
            guess.push(plan[(h - 1) * N + i] + moved);
        }
        qp.project(&guess);
    }
}

fn load(qp: &mut BandedQp<Const<N>>, p: &Qp) {
    let h = p.hess.len();
    qp.set_horizon(h);
    qp.rate_step_mut().fill(3.0 * 0.02);
    qp.before_mut().copy_from_slice(&p.guess[..N]);
    for t in 0..h {
        let hm = qp.hessian_mut(t);
        for a in 0..N {
            for b in 0..N {
                hm[(a, b)] = p.hess[t][a][b];
            }
        }
        qp.gradient_mut(t).copy_from_slice(&p.grad[t]);
        let (lo, hi) = qp.box_mut(t);
        lo.fill(-1.0);
        hi.fill(1.0);
    }
    qp.project(&p.guess);
}

/// Solve the QPs in order: cold, each from nothing carried over; warm, each from the previous
/// one's plan and working set, shifted. Calls `each(qp, outcome)` after every solve.
fn solve_all(
    qp: &mut BandedQp<Const<N>>,
    problems: &[Qp],
    warm: bool,
    mut each: impl FnMut(&BandedQp<Const<N>>, windup_horizon::QpOutcome, f64),
) {
    let (mut plan, mut work) = (Vec::new(), Vec::new());
    for (s, p) in problems.iter().enumerate() {
        let clock = Instant::now();
        let carried = warm && s > 0;
        start(qp, p, carried.then_some(&plan[..]));
        let out = qp.solve(if carried { &work } else { &[] }).expect("solves");
        let micros = clock.elapsed().as_secs_f64() * 1e6;
        if warm {
            plan.clear();
            plan.extend_from_slice(qp.solution());
            qp.shifted_working_set(&mut work);
        }
        each(qp, out, micros);
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let h: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(20);
    let count: usize = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(50);
    let warm = match args.get(3).map(String::as_str) {
        Some("warm") => true,
        Some("cold") | None => false,
        Some(other) => panic!("mode {other}: cold or warm"),
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(42 + h as u64);
    let problems: Vec<Qp> = if warm {
        trajectory(h, count, &mut rng)
    } else {
        (0..count).map(|_| draw(h, &mut rng)).collect()
    };
    let mut qp = BandedQp::new(Const::<N>, h, false).expect("sizes");
    qp.set_max_iterations(20 * N * h);
    match args.get(4).map(String::as_str) {
        Some("export") => {
            use std::fmt::Write as _;
            let path = args.get(5).expect("export FILE");
            let mut text = format!("{N} {h} {count} {:e}\n", 3.0 * 0.02);
            let mut next = problems.iter();
            solve_all(&mut qp, &problems, warm, |qp, _, _| {
                let p = next.next().expect("one call per QP");
                for t in 0..h {
                    let row: Vec<String> = [-1.0; N]
                        .iter()
                        .chain(&[1.0; N])
                        .chain(p.hess[t].iter().flatten())
                        .chain(&p.grad[t])
                        .map(|v: &f64| format!("{v:e}"))
                        .collect();
                    writeln!(text, "{}", row.join(" ")).expect("string");
                }
                writeln!(text, "{:e}", qp.objective()).expect("string");
            });
            std::fs::write(path, text).expect("writes the export");
        }
        Some(reps) => {
            let reps: usize = reps.parse().expect("REPS, a count");
            for _ in 0..reps {
                solve_all(&mut qp, &problems, warm, |_, out, _| {
                    std::hint::black_box(out);
                });
            }
        }
        None => {
            let (mut iters, mut times, mut active, mut rate_active) = (Vec::new(), Vec::new(), 0, 0);
            solve_all(&mut qp, &problems, warm, |qp, out, micros| {
                assert!(out.converged, "a solve did not converge: {out:?}");
                iters.push(out.iterations);
                times.push(micros);
                active += out.active;
                let (work, _) = qp.working_set();
                rate_active += work.iter().filter(|&&id| (id / 2) % 3 == 1).count();
            });
            iters.sort_unstable();
            times.sort_by(f64::total_cmp);
            println!(
                "H {h}: {count} {} QPs, iterations median {} worst {}, active rows {:.1} (rate {:.1} of {}), time median {:.1} us",
                if warm { "warm" } else { "cold" },
                iters[iters.len() / 2],
                iters[iters.len() - 1],
                active as f64 / count as f64,
                rate_active as f64 / count as f64,
                2 * N * (h - 1),
                times[times.len() / 2]
            );
        }
    }
}
