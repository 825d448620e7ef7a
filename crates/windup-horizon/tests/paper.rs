//! The paper's two examples through the horizon allocator, audited against Table I.

use windup_arm::SerialArm;
use windup_core::{Allocation, Limiter, PositionLimiter, RateLimiter, Weights};
use windup_horizon::{HorizonAllocator, HorizonSettings, PlanLimits, Previewed};
use windup_sim::audit::{audit, StatedLimits};
use windup_sim::paper::{joints_from_deg, position_error, Example};
use windup_sim::{interpolate, simulate, Linearization, Profile, SimSettings};

fn run(example: Example, horizon: usize) -> (f64, f64) {
    let arm = SerialArm::elbow();
    let start = joints_from_deg(example.start_deg());
    let end = joints_from_deg(example.end_deg());
    let path = interpolate(&start, &end, 50, Profile::Bell);
    let dt = 0.02;
    let limits = PlanLimits::new(dt, *arm.lower(), *arm.upper())
        .unwrap()
        .with_rate(*arm.max_rate())
        .unwrap();
    let settings = HorizonSettings::default().with_horizon(horizon).unwrap();
    let inner = HorizonAllocator::new(&arm, Weights::paper_arm(), limits, settings).unwrap();
    let mut alloc = Previewed::new(inner, &path, &path[0]);
    let mut limiter = (
        PositionLimiter::new(*arm.lower(), *arm.upper()).unwrap(),
        RateLimiter::new(*arm.max_rate()).unwrap(),
    );
    let sim = SimSettings { dt, linearization: Linearization::Ideal };
    let recs = simulate(&arm, &mut limiter, &mut alloc, &path[0], &path, sim).unwrap();
    if std::env::var("HDEBUG").is_ok() {
        let mut a2 = Previewed::new(HorizonAllocator::new(&arm, Weights::paper_arm(), PlanLimits::new(dt, *arm.lower(), *arm.upper()).unwrap().with_rate(*arm.max_rate()).unwrap(), settings).unwrap(), &path, &path[0]);
        let mut st = windup_sim::Stepper::new(&arm, &path[0], sim);
        for (k, q) in path.iter().enumerate() {
            let mut lim = (PositionLimiter::new(*arm.lower(), *arm.upper()).unwrap(), RateLimiter::new(*arm.max_rate()).unwrap());
            st.step(&arm, &mut lim, &mut a2, q).unwrap();
            let rep = a2.inner().report();
            let e = position_error(&arm.forward_kinematics(q), &arm.forward_kinematics(&st.out.command));
            println!("k={k} err={e:.5} it={} conv={} act={} off={} cost={:.3e} u={:.2?}", rep.qp.iterations, rep.qp.converged, rep.qp.active, rep.rows_off, rep.planned_cost, st.out.command.map(|v| v.to_degrees()).as_slice());
        }
    }
    let stated = StatedLimits {
        position: Some((*arm.lower(), *arm.upper())),
        rate: Some(*arm.max_rate()),
        ..StatedLimits::default()
    };
    assert_eq!(audit(&path[0], recs.iter().map(|r| &r.command), dt, &stated, 1e-12), Ok(()));
    let errs: Vec<f64> = recs
        .iter()
        .map(|r| position_error(&arm.forward_kinematics(&r.ideal), &arm.forward_kinematics(&r.command)))
        .collect();
    let _ = (Allocation::new(nalgebra::U6), &mut limiter as &mut dyn Limiter<nalgebra::U6>);
    (errs.iter().copied().fold(0.0, f64::max), *errs.last().unwrap())
}

#[test]
fn print_table() {
    for h in std::env::var("HH").map(|v| vec![v.parse().unwrap()]).unwrap_or(vec![1, 5, 10, 20, 51]) {
        let r = run(Example::RateLimit, h);
        let p = run(Example::PositionLimit, h);
        println!("H={h}: rate-limit max {:.5} final {:.5}; position-limit max {:.5} final {:.5}", r.0, r.1, p.0, p.1);
    }
}
