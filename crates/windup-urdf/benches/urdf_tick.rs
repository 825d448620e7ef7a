//! The arm tick on URDF chains, with the DH arm of windup-arm as a peer in the same run.
//! Seeded inputs, setup outside the timed closures.
//!
//! `CARGO_TARGET_DIR=… cargo bench -p windup-urdf --bench urdf_tick`
//!
//! - `fk_jacobian/*`: pose and 6 × n Jacobian from one pass.
//! - `exact_solve/*`: `ActiveSetWls::allocate` alone on one tick's problem, one joint held.
//! - `exact_tick/*`: the Jacobian at the ideal command, then that solve (what a control loop
//!   pays per tick beyond its limiters).

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Const, SMatrix, SVector};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use windup_arm::SerialArm;
use windup_core::{ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, Limit, Problem, Weights};
use windup_urdf::UrdfArm;

const PANDA: &str = include_str!("../robots/panda.urdf");
const UR5E: &str = include_str!("../robots/ur5e.urdf");

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(40)
}

fn panda() -> UrdfArm<7> {
    UrdfArm::from_urdf_str(PANDA, "panda_link0", "panda_link8").unwrap()
}

/// The Panda's "ready" pose plus a seeded offset (radians).
fn panda_q(rng: &mut StdRng) -> SVector<f64, 7> {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
    let ready = SVector::<f64, 7>::from([0.0, -FRAC_PI_4, 0.0, -3.0 * FRAC_PI_4, 0.0, FRAC_PI_2, FRAC_PI_4]);
    ready + SVector::<f64, 7>::from_fn(|_, _| rng.random_range(-0.2..0.2))
}

fn fk_jacobian(c: &mut Criterion) {
    let mut rng = StdRng::seed_from_u64(18);
    let mut g = c.benchmark_group("fk_jacobian");
    let arm = panda();
    let q = panda_q(&mut rng);
    let mut j7 = SMatrix::<f64, 6, 7>::zeros();
    g.bench_function("urdf_panda_7dof", |b| {
        b.iter(|| black_box(arm.forward_and_jacobian(black_box(&q), &mut j7)))
    });
    g.bench_function("urdf_panda_7dof_fk_only", |b| {
        b.iter(|| black_box(arm.forward_kinematics(black_box(&q))))
    });
    let ur = UrdfArm::<6>::from_urdf_str(UR5E, "base_link", "tool0").unwrap();
    let q6 = SVector::<f64, 6>::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let mut j6 = SMatrix::<f64, 6, 6>::zeros();
    g.bench_function("urdf_ur5e_6dof", |b| {
        b.iter(|| black_box(ur.forward_and_jacobian(black_box(&q6), &mut j6)))
    });
    let dh = SerialArm::elbow();
    g.bench_function("dh_elbow_6dof", |b| {
        b.iter(|| black_box(dh.forward_and_jacobian(black_box(&q6), &mut j6)))
    });
    // The floor under any of them: one sin_cos per joint.
    g.bench_function("sin_cos_x7", |b| {
        b.iter(|| {
            let q = black_box(&q);
            let mut acc = 0.0;
            for &v in q.iter() {
                let (s, c) = v.sin_cos();
                acc += s * c;
            }
            black_box(acc)
        })
    });
    let puma = SerialArm::puma560([100.0; 6]).unwrap();
    g.bench_function("dh_puma560_6dof", |b| {
        b.iter(|| black_box(puma.forward_and_jacobian(black_box(&q6), &mut j6)))
    });
    g.finish();
}

/// One tick's problem: the box is the rate limit over `dt` around `previous`, the ideal command
/// a seeded step well inside it except for `held`, which is asked for 1.2 times its reach.
fn tick_problem<const N: usize>(
    previous: &SVector<f64, N>,
    rate: &SVector<f64, N>,
    dt: f64,
    held: usize,
    rng: &mut StdRng,
) -> (SVector<f64, N>, Bounds<Const<N>>) {
    let reach = rate * dt;
    let mut command = previous + SVector::<f64, N>::from_fn(|i, _| rng.random_range(-0.1..0.1) * reach[i]);
    command[held] = previous[held] + 1.2 * reach[held];
    let bounds = Bounds::from_bounds(previous - reach, previous + reach, Limit::Rate).unwrap();
    (command, bounds)
}

fn exact<const N: usize>(
    c: &mut Criterion,
    name: &str,
    forward_and_jacobian: impl Fn(&SVector<f64, N>, &mut SMatrix<f64, 6, N>),
    previous: SVector<f64, N>,
    rate: SVector<f64, N>,
    weights: Weights<Const<6>, Const<N>>,
) {
    // The first seed whose optimum holds exactly one joint (the redistribution may push others
    // to a bound too).
    let mut solver = ActiveSetWls::new(weights, ActiveSetSettings::default());
    let mut out = Allocation::new(Const::<N>);
    let mut j = SMatrix::<f64, 6, N>::zeros();
    let (command, bounds) = (0..100)
        .find_map(|seed| {
            let (command, bounds) = tick_problem(&previous, &rate, 0.01, 3, &mut StdRng::seed_from_u64(seed));
            forward_and_jacobian(&command, &mut j);
            let p = Problem::ideal(&j, &command, &bounds);
            solver.allocate(&p, &mut out).unwrap();
            (out.info.saturations.len() == 1).then_some((command, bounds))
        })
        .expect("a seed below 100 holds exactly one joint");
    forward_and_jacobian(&command, &mut j);
    let p = Problem::ideal(&j, &command, &bounds);
    solver.allocate(&p, &mut out).unwrap();
    assert_eq!(
        out.info.saturations.len(),
        1,
        "{name}: the setup must hold exactly one joint"
    );
    let mut g = c.benchmark_group("exact_solve");
    g.bench_function(name, |b| b.iter(|| solver.allocate(black_box(&p), &mut out).unwrap()));
    g.finish();
    let mut g = c.benchmark_group("exact_tick");
    let mut jt = SMatrix::<f64, 6, N>::zeros();
    g.bench_function(name, |b| {
        b.iter(|| {
            forward_and_jacobian(black_box(&command), &mut jt);
            let p = Problem::ideal(&jt, &command, &bounds);
            solver.allocate(black_box(&p), &mut out).unwrap();
        })
    });
    g.finish();
}

fn exact_ticks(c: &mut Criterion) {
    let mut rng = StdRng::seed_from_u64(18);
    let arm = panda();
    // Metres and radians: position rows weigh 100, orientation rows 1; joints 0.01 each.
    let w7 = Weights::new(
        SVector::<f64, 6>::from([100.0, 100.0, 100.0, 1.0, 1.0, 1.0]),
        SVector::<f64, 7>::from_element(0.01),
    )
    .unwrap();
    exact(
        c,
        "urdf_panda_7dof_held_1",
        |q, j| {
            arm.forward_and_jacobian(q, j);
        },
        panda_q(&mut rng),
        *arm.max_rate(),
        w7,
    );
    // The paper's arm and weights, as benches/ticks.rs runs them.
    let dh = SerialArm::elbow();
    let q0 = SVector::<f64, 6>::from([0.0, 40.0, 70.0, 30.0, 90.0, 0.0]).map(f64::to_radians);
    exact(
        c,
        "dh_elbow_6dof_held_1",
        |q, j| {
            dh.forward_and_jacobian(q, j);
        },
        q0,
        *dh.max_rate(),
        Weights::paper_arm(),
    );
}

criterion_group! {
    name = benches;
    config = config();
    targets = fk_jacobian, exact_ticks
}
criterion_main!(benches);
