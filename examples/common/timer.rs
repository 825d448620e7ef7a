//! The timing rule the examples share with the peer harnesses: the median over 11 batches, each
//! of at least 20 µs, of batch time / calls.

use std::time::Instant;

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
