//! Per-tick cost of the receding-horizon allocator on the paper's rate-limit example (elbow arm,
//! 6 joints, 51 ticks at 50 Hz), and the same tick QPs through Clarabel in the same run.
//!
//! - `tick/…/H20`, `tick/…/Hall`: whole moves through the allocator (forward kinematics,
//!   Jacobians, QP set-up, warm-started banded solve), per tick via the element throughput.
//! - `qp/…/banded-cold`, `qp/…/clarabel`: the 51 QPs of an H = 20 run captured once (setup), each
//!   solved from scratch: ours from the projected start with no warm set, Clarabel's sparse
//!   interior point (P block diagonal, the box and difference rows as a nonnegative cone).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use nalgebra::U6;
use windup_arm::SerialArm;
use windup_core::{PositionLimiter, RateLimiter, Weights};
use windup_horizon::{BandedQp, HorizonAllocator, HorizonSettings, PlanLimits, Previewed};
use windup_sim::paper::{joints_from_deg, Example};
use windup_sim::{interpolate, Linearization, Profile, SimSettings, Stepper};

type Joints = nalgebra::Vector6<f64>;

fn path() -> Vec<Joints> {
    let ex = Example::RateLimit;
    interpolate(
        &joints_from_deg(ex.start_deg()),
        &joints_from_deg(ex.end_deg()),
        50,
        Profile::Bell,
    )
}

fn allocator(arm: &SerialArm<6>, h: usize) -> HorizonAllocator<SerialArm<6>> {
    let limits = PlanLimits::new(0.02, *arm.lower(), *arm.upper())
        .unwrap()
        .with_rate(*arm.max_rate())
        .unwrap();
    let settings = HorizonSettings::default().with_horizon(h).unwrap();
    HorizonAllocator::new(arm.clone(), Weights::paper_arm(), limits, settings).unwrap()
}

fn limiter(arm: &SerialArm<6>) -> (PositionLimiter<U6>, RateLimiter<U6>) {
    (
        PositionLimiter::new(*arm.lower(), *arm.upper()).unwrap(),
        RateLimiter::new(*arm.max_rate()).unwrap(),
    )
}

const SIM: SimSettings = SimSettings {
    dt: 0.02,
    linearization: Linearization::Clipped,
};

/// Every tick's QP of a run at horizon `h`, as solved (data and solution), and its linearisation
/// start (the projected point the QP began from is re-made by `project` from the solution's
/// own first guess: the preview).
fn captured(arm: &SerialArm<6>, path: &[Joints], h: usize) -> Vec<(BandedQp<U6>, Vec<f64>)> {
    let mut alloc = Previewed::new(allocator(arm, h), path, &path[0]);
    let mut lim = limiter(arm);
    let mut stepper = Stepper::new(arm, &path[0], SIM);
    let mut out = Vec::new();
    for (k, q) in path.iter().enumerate() {
        stepper.step(arm, &mut lim, &mut alloc, q).unwrap();
        let qp = alloc.inner().qp().clone();
        let rows = qp.horizon();
        let guess: Vec<f64> = path[k..k + rows].iter().flat_map(|p| p.iter().copied()).collect();
        // The cold solve must reach the warm one's optimum, or the comparison means nothing.
        let mut cold = qp.clone();
        cold.project(&guess);
        cold.solve(&[]).unwrap();
        let (a, b) = (cold.objective(), qp.objective());
        assert!(
            (a - b).abs() <= 1e-9 * (1.0 + b.abs()),
            "tick {k}: cold {a} vs warm {b}"
        );
        out.push((qp, guess));
    }
    out
}

/// Clarabel's data for one banded QP: P (upper triangle), q, A, b, cones.
struct ClarabelQp {
    p: CscMatrix<f64>,
    q: Vec<f64>,
    a: CscMatrix<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

fn clarabel_qp(qp: &BandedQp<U6>) -> ClarabelQp {
    let (n, h) = (qp.actuators(), qp.horizon());
    let vars = n * h;
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for t in 0..h {
        let hb = qp.hessian(t);
        for c in 0..n {
            for r in 0..=c {
                rowval.push(t * n + r);
                nzval.push(hb[(r, c)]);
            }
            colptr.push(rowval.len());
        }
    }
    let p = CscMatrix::new(vars, vars, colptr, rowval, nzval);
    let q: Vec<f64> = (0..h).flat_map(|t| qp.gradient(t).to_vec()).collect();
    // Rows as (coefficients, bound), row·x ≤ bound.
    let mut rows: Vec<(Vec<(usize, f64)>, f64)> = Vec::new();
    for t in 0..h {
        let (lo, hi) = qp.bounds(t);
        for i in 0..n {
            let k = t * n + i;
            rows.push((vec![(k, 1.0)], hi[i]));
            rows.push((vec![(k, -1.0)], -lo[i]));
            if t >= 1 {
                let r = qp.rate_step()[i];
                rows.push((vec![(k - n, -1.0), (k, 1.0)], r));
                rows.push((vec![(k - n, 1.0), (k, -1.0)], r));
            }
        }
    }
    rows.retain(|r| r.1.is_finite());
    let m = rows.len();
    let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); vars];
    for (ri, (coef, _)) in rows.iter().enumerate() {
        for &(c, v) in coef {
            cols[c].push((ri, v));
        }
    }
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for col in &mut cols {
        col.sort_by_key(|e| e.0);
        for &(r, v) in col.iter() {
            rowval.push(r);
            nzval.push(v);
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(m, vars, colptr, rowval, nzval);
    let b = rows.iter().map(|r| r.1).collect();
    ClarabelQp {
        p,
        q,
        a,
        b,
        cones: vec![SupportedConeT::NonnegativeConeT(m)],
    }
}

fn bench(c: &mut Criterion) {
    let arm = SerialArm::elbow();
    let path = path();
    let ticks = path.len() as u64;
    let mut g = c.benchmark_group("horizon");
    g.throughput(Throughput::Elements(ticks));
    for (label, h) in [("H5", 5), ("H20", 20), ("Hall", path.len())] {
        g.bench_function(format!("tick/rate-limit-6x6-51-ticks/{label}"), |b| {
            let mut alloc = Previewed::new(allocator(&arm, h), &path, &path[0]);
            let mut lim = limiter(&arm);
            let mut stepper = Stepper::new(&arm, &path[0], SIM);
            b.iter(|| {
                stepper.restart(&path[0]);
                windup_core::ControlAllocator::reset(&mut alloc);
                for q in &path {
                    stepper.step(&arm, &mut lim, &mut alloc, q).unwrap();
                }
            });
        });
    }
    let qps = captured(&arm, &path, 20);
    g.bench_function("qp/rate-limit-6x6-51-qps/H20/banded-cold", |b| {
        b.iter_batched_ref(
            || qps.clone(),
            |qps| {
                for (qp, guess) in qps.iter_mut() {
                    qp.project(guess);
                    qp.solve(&[]).unwrap();
                }
            },
            BatchSize::SmallInput,
        );
    });
    let data: Vec<ClarabelQp> = qps.iter().map(|(qp, _)| clarabel_qp(qp)).collect();
    let settings = DefaultSettingsBuilder::default().verbose(false).build().unwrap();
    g.bench_function("qp/rate-limit-6x6-51-qps/H20/clarabel", |b| {
        b.iter(|| {
            for d in &data {
                let mut s = DefaultSolver::new(&d.p, &d.q, &d.a, &d.b, &d.cones, settings.clone()).unwrap();
                s.solve();
            }
        });
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
