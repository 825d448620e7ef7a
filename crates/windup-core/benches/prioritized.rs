//! The prioritised allocator's tick against the single-level exact allocator on the same
//! problems, in the same run (report ratios: machines drift). Seeded (deterministic) inputs,
//! sizes in the names, setup outside the timed closures; every problem saturates.
//!
//! `cargo bench -p windup-core --bench prioritized`

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{SMatrix, SVector, U4, U6, U7};
use windup_core::{
    ActiveSetSettings, ActiveSetWls, Allocation, Bounds, ControlAllocator, Level, Limit, Prioritized,
    PrioritizedSettings, Problem, Weights,
};

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(40)
}

/// A deterministic "random" entry in [−1, 1] (seeded by its index).
fn entry(k: usize) -> f64 {
    ((k as f64 + 1.0) * 12.9898).sin() * 0.5 + ((k as f64 + 7.0) * 78.233).cos() * 0.5
}

/// Both allocators on one problem: the single-level one with the same Q and R.
fn pair<const M: usize, const N: usize>(
    c: &mut Criterion,
    name: &str,
    j: &SMatrix<f64, M, N>,
    v: &SVector<f64, M>,
    b: &Bounds<nalgebra::Const<N>>,
    w: Weights<nalgebra::Const<M>, nalgebra::Const<N>>,
    levels: &[Level],
) {
    let up = SVector::<f64, N>::zeros();
    let p = Problem::target(j, v, &up, b);
    let mut out = Allocation::new(nalgebra::Const::<N>);
    let mut single = ActiveSetWls::new(w.clone(), ActiveSetSettings::default());
    single.allocate(&p, &mut out).unwrap();
    assert!(!out.info.saturations.is_empty(), "{name}: the problem must saturate");
    let mut prio = Prioritized::new(w, levels, PrioritizedSettings::default()).unwrap();
    prio.allocate(&p, &mut out).unwrap();
    assert!(!out.info.saturations.is_empty(), "{name}: the problem must saturate");
    let mut g = c.benchmark_group("prioritized_tick");
    g.bench_function(format!("active_set/{name}"), |bch| {
        bch.iter(|| single.allocate(black_box(&p), &mut out).unwrap())
    });
    g.bench_function(format!("prioritized/{name}"), |bch| {
        bch.iter(|| prio.allocate(black_box(&p), &mut out).unwrap())
    });
    g.finish();
}

/// 6 outputs × 6 actuators, two levels of three rows, two actuators held.
fn two_level_6x6(c: &mut Criterion) {
    let j = SMatrix::<f64, 6, 6>::from_fn(|r, col| entry(r * 6 + col) + if r == col { 2.0 } else { 0.0 });
    let v = SVector::<f64, 6>::from_fn(|r, _| 2.5 * entry(100 + r));
    let b = Bounds::from_bounds(SVector::from_element(-0.6), SVector::from_element(0.6), Limit::Position).unwrap();
    let w = Weights::new(SVector::from_element(1.0), SVector::from_element(1e-3)).unwrap();
    pair(
        c,
        "6x6/two_level",
        &j,
        &v,
        &b,
        w,
        &[Level::new([0, 1, 2]), Level::new([3, 4, 5])],
    );
}

/// A quad X (PX4 rows roll, pitch, yaw, x, y, z) with rotor 1 stuck at 0:
/// [roll, pitch] > [thrust] > [yaw, x, y].
fn three_level_quad(c: &mut Criterion) {
    let (l, k) = (0.25 * std::f64::consts::FRAC_1_SQRT_2, 0.016);
    let j = SMatrix::<f64, 6, 4>::from_row_slice(&[
        -l, l, l, -l, //
        l, -l, l, -l, //
        k, k, -k, -k, //
        0.0, 0.0, 0.0, 0.0, //
        0.0, 0.0, 0.0, 0.0, //
        -1.0, -1.0, -1.0, -1.0,
    ]);
    let v = SVector::<f64, 6>::from([0.05, -0.03, 0.02, 0.0, 0.0, -17.0]);
    let b = Bounds::from_bounds(
        SVector::from([0.0; 4]),
        SVector::from([0.0, 8.0, 8.0, 8.0]),
        Limit::Position,
    )
    .unwrap();
    let w = Weights::new(
        SVector::from([1000.0, 1000.0, 100.0, 0.0, 0.0, 100.0]),
        SVector::from_element(1e-3),
    )
    .unwrap();
    let _ = U4;
    pair(
        c,
        "6x4_quad/three_level",
        &j,
        &v,
        &b,
        w,
        &[Level::new([0, 1]), Level::new([5]), Level::new([2, 3, 4])],
    );
}

/// A redundant arm's velocity step: 6 outputs × 7 joints, position (scaled, direction kept) >
/// orientation.
fn scaled_6x7(c: &mut Criterion) {
    let j = SMatrix::<f64, 6, 7>::from_fn(|r, col| entry(200 + r * 7 + col) + if r == col { 1.5 } else { 0.0 });
    let v = SVector::<f64, 6>::from_fn(|r, _| 3.0 * entry(300 + r));
    let b = Bounds::from_bounds(SVector::from_element(-0.5), SVector::from_element(0.5), Limit::Rate).unwrap();
    let w = Weights::new(SVector::from_element(1.0), SVector::from_element(1e-3)).unwrap();
    let _ = (U6, U7);
    pair(
        c,
        "6x7/two_level_scaled",
        &j,
        &v,
        &b,
        w,
        &[Level::scaled([0, 1, 2]), Level::new([3, 4, 5])],
    );
}

criterion_group! {
    name = benches;
    config = config();
    targets = two_level_6x6, three_level_quad, scaled_6x7
}
criterion_main!(benches);
