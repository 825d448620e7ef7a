//! The prioritised allocator's tick against the single-level exact allocator on the same
//! problems, in the same run (report ratios: machines drift). Seeded (deterministic) inputs,
//! sizes in the names, setup outside the timed closures; every problem saturates. Three modes,
//! both allocators warm from their previous tick: `again` solves one problem over and over (J
//! repeats, so both keep their factors), `drift` walks a 64-tick trajectory on which J and v
//! change in every entry every tick, `steer` the same trajectory with J held (only v moves).
//!
//! `cargo bench -p windup-core --bench prioritized`

#[path = "common/prioritized_problems.rs"]
mod problems;

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{SMatrix, SVector};
use problems::Case;
use windup_core::{
    ActiveSetSettings, ActiveSetWls, Allocate, Allocation, ControlAllocator, Prioritized, PrioritizedSettings, Problem,
};

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(40)
}

/// Both allocators on one problem in every mode: the single-level one with the same Q and R.
fn pair<const M: usize, const N: usize>(c: &mut Criterion, name: &str, case: Case<M, N>) {
    let up = SVector::<f64, N>::zeros();
    let p = Problem::target(&case.j, &case.v, &up, &case.bounds);
    let mut out = Allocation::new(nalgebra::Const::<N>);
    let mut single = ActiveSetWls::new(case.weights.clone(), ActiveSetSettings::default());
    single.allocate(&p, &mut out).unwrap();
    assert!(!out.info.saturations.is_empty(), "{name}: the problem must saturate");
    let mut prio = Prioritized::new(case.weights.clone(), &case.levels, PrioritizedSettings::default()).unwrap();
    prio.allocate(&p, &mut out).unwrap();
    assert!(!out.info.saturations.is_empty(), "{name}: the problem must saturate");
    let drift: Vec<(SMatrix<f64, M, N>, SVector<f64, M>)> = (0..64).map(|t| case.drifted(t)).collect();
    let steer: Vec<(SMatrix<f64, M, N>, SVector<f64, M>)> = (0..64).map(|t| case.steered(t)).collect();
    let mut g = c.benchmark_group("prioritized_tick");
    g.bench_function(format!("active_set/{name}/again"), |bch| {
        bch.iter(|| single.allocate(black_box(&p), &mut out).unwrap())
    });
    g.bench_function(format!("prioritized/{name}/again"), |bch| {
        bch.iter(|| prio.allocate(black_box(&p), &mut out).unwrap())
    });
    for (mode, trajectory) in [("drift", &drift), ("steer", &steer)] {
        for (label, solver) in [
            ("active_set", &mut single as &mut dyn ControlAllocator<_, _>),
            ("prioritized", &mut prio),
        ] {
            let mut t = 0;
            g.bench_function(format!("{label}/{name}/{mode}"), |bch| {
                bch.iter(|| {
                    let (j, v) = &trajectory[t % trajectory.len()];
                    t += 1;
                    solver
                        .allocate(black_box(&Problem::target(j, v, &up, &case.bounds)), &mut out)
                        .unwrap()
                })
            });
        }
    }
    g.finish();
}

fn two_level_6x6(c: &mut Criterion) {
    pair(c, "6x6/two_level", problems::two_level_6x6());
}

fn three_level_quad(c: &mut Criterion) {
    pair(c, "6x4_quad/three_level", problems::three_level_quad());
}

fn scaled_6x7(c: &mut Criterion) {
    pair(c, "6x7/two_level_scaled", problems::scaled_6x7());
}

criterion_group! {
    name = benches;
    config = config();
    targets = two_level_6x6, three_level_quad, scaled_6x7
}
criterion_main!(benches);
