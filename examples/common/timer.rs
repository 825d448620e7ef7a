//! The timing rule the examples share with the peer harnesses: the median over 11 batches, each
//! of at least 20 µs, of batch time / calls, after [`warm_up`].

use std::time::{Duration, Instant};

/// Run `f` over and over for half a second before the first batch, as the DAQP harness spins
/// on its own solver: on the shared machines these timings come from, whatever is timed first
/// reads slow (that harness's first rows read about 2× slow without its spin; ours, the first
/// problem's tick 35 % slow after a spin on plain arithmetic, so the spin runs the real work).
pub fn warm_up(mut f: impl FnMut()) {
    let t = Instant::now();
    while t.elapsed() < Duration::from_millis(500) {
        f();
    }
}

/// The median of `v` (the upper one of an even count).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// How many calls of `f` make a batch of at least 20 µs (doubling from one).
pub fn batch_calls(mut f: impl FnMut()) -> usize {
    let mut k = 1usize;
    loop {
        let t = Instant::now();
        for _ in 0..k {
            f();
        }
        if t.elapsed().as_nanos() >= 20_000 {
            return k;
        }
        k *= 2;
    }
}

/// Median ns per call of `f` over 11 batches of at least 20 µs.
pub fn time(mut f: impl FnMut()) -> f64 {
    let k = batch_calls(&mut f);
    let batches = (0..11)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..k {
                f();
            }
            t.elapsed().as_nanos() as f64 / k as f64
        })
        .collect();
    median(batches)
}
