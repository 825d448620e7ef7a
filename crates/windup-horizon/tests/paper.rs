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
    let mut ext = path.clone();
    if std::env::var("PAD").is_ok() { for _ in 0..horizon { ext.push(*path.last().unwrap()); } }
    let mut alloc = Previewed::new(inner, &ext, &path[0]);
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

#[test]
fn debug_compare_h1() {
    let arm = SerialArm::elbow();
    let ex = Example::RateLimit;
    let path = interpolate(&joints_from_deg(ex.start_deg()), &joints_from_deg(ex.end_deg()), 50, Profile::Bell);
    for lin in [Linearization::Clipped, Linearization::Ideal] {
        let sim = SimSettings { dt: 0.02, linearization: lin };
        let lims = || (PositionLimiter::new(*arm.lower(), *arm.upper()).unwrap(), RateLimiter::new(*arm.max_rate()).unwrap());
        let recs = windup_sim::refined_run(&arm, Weights::paper_arm(), windup_sim::Compensation::ActiveSet(Default::default()), windup_core::RefineSettings::default().with_max_refinements(0), &path, sim, lims).unwrap();
        let e: Vec<f64> = recs.iter().map(|r| position_error(&arm.forward_kinematics(&r.ideal), &arm.forward_kinematics(&r.command))).collect();
        println!("{lin:?}: max {:.5} at {}", e.iter().copied().fold(0.0, f64::max), e.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap().0);
        let recs = windup_sim::refined_run(&arm, Weights::paper_arm(), windup_sim::Compensation::ActiveSet(Default::default()), windup_core::RefineSettings::default().with_max_refinements(1), &path, sim, lims).unwrap();
        let e: Vec<f64> = recs.iter().map(|r| position_error(&arm.forward_kinematics(&r.ideal), &arm.forward_kinematics(&r.command))).collect();
        println!("{lin:?} +1 GN: max {:.5} at {}", e.iter().copied().fold(0.0, f64::max), e.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap().0);
    }
}

#[test]
fn debug_h1_vs_active_set() {
    use windup_core::{ActiveSetWls, ControlAllocator, ForwardMap, Plant, Problem};
    let arm = SerialArm::elbow();
    let ex = Example::RateLimit;
    let path = interpolate(&joints_from_deg(ex.start_deg()), &joints_from_deg(ex.end_deg()), 50, Profile::Bell);
    let dt = 0.02;
    let limits = PlanLimits::new(dt, *arm.lower(), *arm.upper()).unwrap().with_rate(*arm.max_rate()).unwrap();
    let inner = HorizonAllocator::new(&arm, Weights::paper_arm(), limits, HorizonSettings::default().with_horizon(1).unwrap()).unwrap();
    let mut a = Previewed::new(inner, &path, &path[0]);
    let sim = SimSettings { dt, linearization: Linearization::Ideal };
    let mut st = windup_sim::Stepper::new(&arm, &path[0], sim);
    let mut lim = (PositionLimiter::new(*arm.lower(), *arm.upper()).unwrap(), RateLimiter::new(*arm.max_rate()).unwrap());
    let mut exact = ActiveSetWls::new(Weights::paper_arm(), Default::default());
    let mut out = Allocation::new(nalgebra::U6);
    for q in path.iter() {
        st.step(&arm, &mut lim, &mut a, q).unwrap();
        let b = st.bounds().clone();
        let mut c = *q;
        b.clamp_into(q, &mut c);
        let mut j = nalgebra::Matrix6::zeros();
        arm.effectiveness(&c, &mut j);
        let mut e = nalgebra::Vector6::zeros();
        arm.output_error(&arm.forward(q), &arm.forward(&c), &mut e);
        let target = j * c + e;
        exact.allocate(&Problem::target(&j, &target, &c, &b), &mut out).unwrap();
        println!("diff {:.3e}", (out.command - st.out.command).norm());
    }
}

#[test]
fn puma() {
    let rates = [60.0, 60.0, 90.0, 120.0, 120.0, 120.0];
    let arm = SerialArm::puma560(rates).unwrap();
    let path = interpolate(
        &joints_from_deg([0.0, 45.0, -135.0, 0.0, 45.0, 0.0]),
        &joints_from_deg([10.0, 45.0, -45.0, 0.0, 45.0, 0.0]),
        100,
        Profile::Bell,
    );
    let dt = 0.01;
    let w = Weights::new(nalgebra::Vector6::new(1e4, 1e4, 1e4, 10.0, 10.0, 10.0), nalgebra::Vector6::from_element(0.1)).unwrap();
    for h in [1, 5, 10, 20, 50, 101] {
        let limits = PlanLimits::new(dt, *arm.lower(), *arm.upper()).unwrap().with_rate(*arm.max_rate()).unwrap();
        let inner = HorizonAllocator::new(&arm, w.clone(), limits, HorizonSettings::default().with_horizon(h).unwrap()).unwrap();
        let mut a = Previewed::new(inner, &path, &path[0]);
        let mut lim = (PositionLimiter::new(*arm.lower(), *arm.upper()).unwrap(), RateLimiter::new(*arm.max_rate()).unwrap());
        let sim = SimSettings { dt, linearization: Linearization::Clipped };
        let recs = simulate(&arm, &mut lim, &mut a, &path[0], &path, sim).unwrap();
        let e: Vec<f64> = recs.iter().map(|r| position_error(&arm.forward_kinematics(&r.ideal), &arm.forward_kinematics(&r.command))).collect();
        println!("PUMA H={h}: max {:.4} final {:.4}", e.iter().copied().fold(0.0, f64::max), e.last().unwrap());
    }
}
