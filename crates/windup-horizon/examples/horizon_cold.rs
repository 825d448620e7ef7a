//! Cold solves of the horizon QP on a seeded random family: n = 6 actuators, a well-conditioned
//! random J (6 × 6), Q = I, R = 0.01·I, boxes ±1, rate 3/s at dt = 0.02 (ρ = 0.06 per tick), the
//! demanded output J·u*_t along a random walk u*_t that the rate limit cannot follow everywhere.
//! Each QP starts from the per-tick unconstrained optimum clipped to its box, projected
//! (`BandedQp::project`), nothing carried over.
//!
//! ```sh
//! cargo run --release -p windup-horizon --example horizon_cold -- H QPS     # iterations, times
//! ```
//! With REPS (a third argument) it solves every QP REPS times and prints nothing else, for
//! `valgrind --tool=callgrind` ((Ir(REPS) − Ir(0)) / (REPS·QPS) per solve, setting up each QP
//! included).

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

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let h: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(20);
    let count: usize = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(50);
    let reps: Option<usize> = args.get(3).and_then(|a| a.parse().ok());
    let mut rng = rand::rngs::StdRng::seed_from_u64(42 + h as u64);
    let problems: Vec<Qp> = (0..count).map(|_| draw(h, &mut rng)).collect();
    let mut qp = BandedQp::new(Const::<N>, h, false).expect("sizes");
    qp.set_max_iterations(20 * N * h);
    if let Some(reps) = reps {
        for _ in 0..reps {
            for p in &problems {
                load(&mut qp, p);
                std::hint::black_box(qp.solve(&[]).expect("solves"));
            }
        }
        return;
    }
    let (mut iters, mut times, mut active, mut rate_active) = (Vec::new(), Vec::new(), 0, 0);
    for p in &problems {
        load(&mut qp, p);
        let start = Instant::now();
        let out = qp.solve(&[]).expect("solves");
        times.push(start.elapsed().as_secs_f64() * 1e6);
        assert!(out.converged, "a cold solve did not converge: {out:?}");
        iters.push(out.iterations);
        active += out.active;
        let (work, _) = qp.working_set();
        rate_active += work.iter().filter(|&&id| (id / 2) % 3 == 1).count();
    }
    iters.sort_unstable();
    times.sort_by(f64::total_cmp);
    let med = |v: &[f64]| v[v.len() / 2];
    println!(
        "H {h}: {count} cold QPs, iterations median {} worst {}, active rows {:.1} (rate {:.1} of {}), time median {:.1} us",
        iters[iters.len() / 2],
        iters[iters.len() - 1],
        active as f64 / count as f64,
        rate_active as f64 / count as f64,
        2 * N * (h - 1),
        med(&times)
    );
}
