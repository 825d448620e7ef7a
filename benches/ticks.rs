//! Per-tick cost. Seeded inputs, sizes in the names, setup outside the timed closures.
//!
//! `cargo bench --bench ticks`, then `cargo run --release --example bench_report` for the table
//! of docs/benchmarks.md.

#[path = "common/families.rs"]
mod families;

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::{DMatrix, DVector, Dyn, SMatrix, SVector, U6};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use windup::arm::SerialArm;
use windup::core::{
    ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, ControlAllocator, Limit, PositionLimiter, Problem,
    RateLimiter, RefineSettings, Refined, Side, WarmStart, Weights, WindupFeedback, WindupSettings,
};
use windup::sim::paper::{joints_from_deg, Example};
use windup::sim::{interpolate, Linearization, Profile, SimSettings, Stepper};
use windup_faer::FaerWindup;
use windup_qp::{ActiveSetQp, BoxQp, QpSettings};

/// The paper's arm tick with exactly `saturated` joints outside their box
/// ([`families::arm_case`], the problem the peer comparison uses too).
fn arm_problem(saturated: usize) -> (SMatrix<f64, 6, 6>, SVector<f64, 6>, Bounds<U6>) {
    let (j, _, q, b) = families::arm_case(saturated).fixed();
    (j, q, b)
}

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(40)
}

fn paper_tick(c: &mut Criterion) {
    let mut g = c.benchmark_group("paper_tick");
    for k in 0..=3 {
        let (j, q, b) = arm_problem(k);
        let mut solver = WindupFeedback::new(Weights::paper_arm(), WindupSettings::default());
        let mut out = Allocation::new(U6);
        let p = Problem::ideal(&j, &q, &b);
        solver.allocate(&p, &mut out).unwrap();
        assert_eq!(out.info.saturations.len(), k, "setup must saturate exactly {k}");
        g.bench_function(BenchmarkId::new("6x6", format!("saturated_{k}")), |bch| {
            bch.iter(|| solver.allocate(black_box(&p), &mut out).unwrap())
        });
        // The exact allocator on the same problem, cold (from the violators: no memory of the
        // previous solve) and warm (from the previous solve's working set).
        for (label, start) in [("cold", WarmStart::Violators), ("warm", WarmStart::PreviousTick)] {
            let settings = ActiveSetSettings::default().with_warm_start(start);
            let mut exact = ActiveSetWls::new(Weights::paper_arm(), settings);
            exact.allocate(&p, &mut out).unwrap();
            assert_eq!(out.info.saturations.len(), k, "the optimum holds the same {k}");
            g.bench_function(
                BenchmarkId::new(format!("exact_{label}/6x6"), format!("saturated_{k}")),
                |bch| bch.iter(|| exact.allocate(black_box(&p), &mut out).unwrap()),
            );
        }
    }
    g.finish();
}

/// The seeded families of `common/families.rs` (the problems `examples/peer_compare.rs` hands a
/// peer solver): every problem of a family solved once per iteration, cold, so the time per
/// element is the mean time per problem.
fn family_solves(c: &mut Criterion) {
    let mut g = c.benchmark_group("families");
    let cold = ActiveSetSettings::default().with_warm_start(WarmStart::Violators);
    for fam in families::all().into_iter().filter(|f| f.cases.len() > 1) {
        g.throughput(Throughput::Elements(fam.cases.len() as u64));
        let dyn_cases: Vec<_> = fam
            .cases
            .iter()
            .map(|c| (c.j.clone(), c.command.clone(), c.bounds(), c.weights()))
            .collect();
        let mut exact: Vec<_> = dyn_cases
            .iter()
            .map(|(.., w)| ActiveSetWls::new(w.clone(), cold))
            .collect();
        let mut windup: Vec<_> = dyn_cases
            .iter()
            .map(|(.., w)| WindupFeedback::new(w.clone(), WindupSettings::default()))
            .collect();
        let n = fam.cases[0].command.len();
        let mut out = Allocation::new(Dyn(n));
        if n == 6 {
            // 6 × 6: the fixed-size path, as an arm user runs it.
            let fixed: Vec<_> = fam.cases.iter().map(|c| c.fixed()).collect();
            let mut exact6: Vec<_> = fixed
                .iter()
                .map(|(_, w, ..)| ActiveSetWls::new(w.clone(), cold))
                .collect();
            let mut out6 = Allocation::new(U6);
            g.bench_function(BenchmarkId::new("exact_cold", &fam.name), |bch| {
                bch.iter(|| {
                    for ((j, _, q, b), s) in fixed.iter().zip(&mut exact6) {
                        s.allocate(black_box(&Problem::ideal(j, q, b)), &mut out6).unwrap();
                    }
                })
            });
        } else {
            g.bench_function(BenchmarkId::new("exact_cold", &fam.name), |bch| {
                bch.iter(|| {
                    for ((j, q, b, _), s) in dyn_cases.iter().zip(&mut exact) {
                        s.allocate(black_box(&Problem::ideal(j, q, b)), &mut out).unwrap();
                    }
                })
            });
        }
        g.bench_function(BenchmarkId::new("windup", &fam.name), |bch| {
            bch.iter(|| {
                for ((j, q, b, _), s) in dyn_cases.iter().zip(&mut windup) {
                    s.allocate(black_box(&Problem::ideal(j, q, b)), &mut out).unwrap();
                }
            })
        });
    }
    g.finish();
}

fn clarabel(c: &mut Criterion) {
    let mut g = c.benchmark_group("clarabel");
    let (j, q, b) = arm_problem(2);
    let jd = DMatrix::from_column_slice(6, 6, j.as_slice());
    let qd = DVector::from_column_slice(q.as_slice());
    let mut bd = Bounds::unbounded(Dyn(6));
    bd.lower.copy_from_slice(b.lower.as_slice());
    bd.upper.copy_from_slice(b.upper.as_slice());
    let w = Weights::new(
        DVector::from_vec(vec![100.0, 100.0, 100.0, 1.0, 1.0, 1.0]),
        DVector::from_element(6, 10.0),
    )
    .unwrap();
    let p = Problem::ideal(&jd, &qd, &bd);
    let mut out = Allocation::new(Dyn(6));
    let mut box_qp = BoxQp::new(w.clone(), QpSettings::default());
    box_qp.allocate(&p, &mut out).unwrap();
    g.bench_function("box_qp/6x6/saturated_2", |bch| {
        bch.iter(|| box_qp.allocate(black_box(&p), &mut out).unwrap())
    });
    let mut active = ActiveSetQp::new(w, QpSettings::default());
    active.set_held(&[(0, Side::Lower), (1, Side::Lower)]).unwrap();
    active.allocate(&p, &mut out).unwrap();
    g.bench_function("active_qp/6x6/saturated_2", |bch| {
        bch.iter(|| active.allocate(black_box(&p), &mut out).unwrap())
    });
    g.finish();
}

fn arm(c: &mut Criterion) {
    let arm = SerialArm::elbow();
    let q = joints_from_deg(Example::PositionLimit.start_deg());
    let mut j = SMatrix::<f64, 6, 6>::zeros();
    c.bench_function("arm/fk_jacobian/6dof", |bch| {
        bch.iter(|| {
            let t = arm.forward_and_jacobian(black_box(&q), &mut j);
            black_box(t)
        })
    });
}

/// The paper's position-limit example through the library's loop step ([`Stepper`]:
/// limiters, box, Jacobian, `solver`), 51 ticks.
fn position_limit_run<A: ControlAllocator<U6, U6>>(
    arm: &SerialArm<6>,
    path: &[SVector<f64, 6>],
    solver: &mut A,
) -> SVector<f64, 6> {
    let mut limiter = (
        PositionLimiter::new(*arm.lower(), *arm.upper()).unwrap(),
        RateLimiter::new(*arm.max_rate()).unwrap(),
    );
    let settings = SimSettings {
        dt: 0.02,
        linearization: Linearization::Ideal,
    };
    let mut stepper = Stepper::new(arm, &path[0], settings);
    solver.reset();
    for q in path {
        stepper.step(arm, &mut limiter, solver, q).unwrap();
    }
    stepper.out.command
}

fn arm_tick(c: &mut Criterion) {
    let arm = SerialArm::elbow();
    let ex = Example::PositionLimit;
    let path = interpolate(
        &joints_from_deg(ex.start_deg()),
        &joints_from_deg(ex.end_deg()),
        50,
        Profile::Bell,
    );
    let mut g = c.benchmark_group("arm_tick");
    g.throughput(Throughput::Elements(path.len() as u64));
    let mut windup = WindupFeedback::new(Weights::paper_arm(), WindupSettings::default());
    g.bench_function("position_limit/51_ticks", |bch| {
        bch.iter(|| black_box(position_limit_run(&arm, &path, &mut windup)))
    });
    let mut exact = ActiveSetWls::new(Weights::paper_arm(), ActiveSetSettings::default());
    g.bench_function("position_limit_exact/51_ticks", |bch| {
        bch.iter(|| black_box(position_limit_run(&arm, &path, &mut exact)))
    });
    // Exact allocator + up to 2 corrections, each FK + Jacobian + a box-constrained solve.
    let first = ActiveSetWls::new(Weights::paper_arm(), ActiveSetSettings::default());
    let mut refined = Refined::new(&arm, first, Weights::paper_arm(), RefineSettings::default());
    g.bench_function("position_limit_refined2/51_ticks", |bch| {
        bch.iter(|| black_box(position_limit_run(&arm, &path, &mut refined)))
    });
    g.finish();

    // One saturated tick of that run (sample 40: joint 3 on its stop), its box as the run left
    // it: the first answer, then each correction's FK + Jacobian + box-constrained solve.
    let records = windup::sim::refined_run(
        &arm,
        Weights::paper_arm(),
        windup::sim::Compensation::ActiveSet(ActiveSetSettings::default()),
        RefineSettings::default(),
        &path,
        windup::sim::SimSettings {
            dt: 0.02,
            linearization: windup::sim::Linearization::Ideal,
        },
        || {
            (
                PositionLimiter::new(*arm.lower(), *arm.upper()).unwrap(),
                RateLimiter::new(*arm.max_rate()).unwrap(),
            )
        },
    )
    .unwrap();
    let tick = &records[40];
    assert_eq!(
        tick.refinement.map(|r| r.refinements),
        Some(2),
        "sample 40 takes both corrections"
    );
    let j = arm.jacobian(&tick.ideal);
    let p = Problem::ideal(&j, &tick.ideal, &tick.bounds);
    let mut out = Allocation::new(U6);
    let mut g = c.benchmark_group("arm_refined_tick");
    for n in [0usize, 1, 2] {
        let first = ActiveSetWls::new(Weights::paper_arm(), ActiveSetSettings::default());
        let settings = RefineSettings::default().with_max_refinements(n);
        let mut refined = Refined::new(&arm, first, Weights::paper_arm(), settings);
        refined.allocate(&p, &mut out).unwrap();
        g.bench_function(
            BenchmarkId::new("position_limit_sample40", format!("refine_{n}")),
            |bch| bch.iter(|| refined.allocate(black_box(&p), &mut out).unwrap()),
        );
    }
    g.finish();
}

/// m = n/2 outputs, `saturated` actuators pinned (frozen) off their command, the rest free in
/// wide boxes: exactly `saturated` are held, whatever the supplements do.
fn dynamic_problem(n: usize, saturated: usize) -> (DMatrix<f64>, Weights<Dyn, Dyn>, DVector<f64>, Bounds<Dyn>) {
    let m = (n / 2).max(1);
    let mut rng = StdRng::seed_from_u64(n as u64);
    let j = DMatrix::from_fn(m, n, |_, _| rng.random_range(-1.0..1.0) / (n as f64).sqrt());
    let w = Weights::new(DVector::from_element(m, 1.0), DVector::from_element(n, 1e-3)).unwrap();
    let cmd = DVector::from_fn(n, |_, _| rng.random_range(-0.1..0.1));
    let mut lo = DVector::from_element(n, -1e3);
    let mut hi = DVector::from_element(n, 1e3);
    for i in 0..saturated {
        let k = (i * n) / saturated.max(1);
        lo[k] = cmd[k] + 0.05;
        hi[k] = cmd[k] + 0.05;
    }
    (j, w, cmd, Bounds::from_bounds(lo, hi, Limit::Position).unwrap())
}

fn dynamic(c: &mut Criterion) {
    let mut g = c.benchmark_group("dynamic");
    for n in [8usize, 16, 32, 64, 128, 256, 512] {
        let s = n / 4;
        let (j, w, cmd, b) = dynamic_problem(n, s);
        let p = Problem::ideal(&j, &cmd, &b);
        let mut out = Allocation::new(Dyn(n));
        let mut faer = FaerWindup::new(w.clone(), WindupSettings::default());
        faer.allocate(&p, &mut out).unwrap();
        assert_eq!(out.info.saturations.len(), s, "setup must saturate exactly n/4");
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function(BenchmarkId::new("faer", format!("n{n}_m{}_sat{s}", n / 2)), |bch| {
            bch.iter(|| faer.allocate(black_box(&p), &mut out).unwrap())
        });
        if n <= 128 {
            // The core path (nalgebra, heap) at the same sizes: one factor per tick, inverse columns per saturation.
            let mut na = WindupFeedback::new(w, WindupSettings::default());
            g.bench_function(BenchmarkId::new("nalgebra", format!("n{n}_m{}_sat{s}", n / 2)), |bch| {
                bch.iter(|| na.allocate(black_box(&p), &mut out).unwrap())
            });
        }
    }
    // The exact allocator on faer kernels at n = 256, m = 128, 64 pinned: warm (the previous
    // tick's working set) and cold (violators only).
    {
        let (n, s) = (256, 64);
        let (j, w, cmd, b) = dynamic_problem(n, s);
        let p = Problem::ideal(&j, &cmd, &b);
        let mut out = Allocation::new(Dyn(n));
        for (label, start) in [("warm", WarmStart::PreviousTick), ("cold", WarmStart::Violators)] {
            let settings = ActiveSetSettings::default().with_warm_start(start);
            let mut exact = windup_faer::faer_active_set(w.clone(), settings);
            exact.allocate(&p, &mut out).unwrap();
            assert!(out.info.saturations.len() >= s);
            g.bench_function(
                BenchmarkId::new(format!("faer_exact_{label}"), format!("n{n}_m128_sat{s}")),
                |bch| bch.iter(|| exact.allocate(black_box(&p), &mut out).unwrap()),
            );
        }
    }
    // The cost of one more saturation at n = 256: 1 vs 64 saturated actuators.
    for s in [1usize, 64] {
        let n = 256;
        let (j, w, cmd, b) = dynamic_problem(n, s);
        let p = Problem::ideal(&j, &cmd, &b);
        let mut out = Allocation::new(Dyn(n));
        let mut faer = FaerWindup::new(w, WindupSettings::default());
        faer.allocate(&p, &mut out).unwrap();
        assert_eq!(out.info.saturations.len(), s);
        g.bench_function(
            BenchmarkId::new("faer_saturations", format!("n{n}_m128_sat{s}")),
            |bch| bch.iter(|| faer.allocate(black_box(&p), &mut out).unwrap()),
        );
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = config();
    targets = paper_tick, family_solves, arm, arm_tick, clarabel, dynamic
}
criterion_main!(benches);
