//! The timing rule the examples share with the peer harnesses: the median over 11 batches, each
//! of at least 20 µs, of batch time / calls, after [`warm_up`].

use std::hint::black_box;
use std::time::{Duration, Instant};

/// Keep the core busy for half a second before the first batch, as the DAQP harness does: on
/// the shared machines these timings come from, whatever is timed first in a busy period can
/// read slow (that harness's first rows read about 2× slow without it).
pub fn warm_up() {
    let t = Instant::now();
    let mut x = 1.0_f64;
    while t.elapsed() < Duration::from_millis(500) {
        for _ in 0..1000 {
            x = black_box(x * 1.000_000_1 + 1e-9);
        }
    }
    black_box(x);
}

/// The median of `v` (the upper one of an even count).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Median ns per call of `f` over 11 batches of at least 20 µs.
pub fn time(mut f: impl FnMut()) -> f64 {
    let mut k = 1usize;
    loop {
        let t = Instant::now();
        for _ in 0..k {
            f();
        }
        if t.elapsed().as_nanos() >= 20_000 {
            break;
        }
        k *= 2;
    }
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
