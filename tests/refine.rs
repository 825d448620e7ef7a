//! The non-linear refinement through nothing but the traits: a user's planar arm (the plant of
//! `examples/custom_plant.rs`) and the PUMA 560, each tracking better refined than not.

#[path = "../examples/custom_plant.rs"]
#[allow(dead_code)]
mod custom_plant;

use custom_plant::PlanarArm;
use nalgebra::{SVector, Vector2, Vector3, U3, U6};
use windup::arm::SerialArm;
use windup::core::{
    ActiveSetSettings, ActiveSetWls, ControlAllocator, ForwardMap, Limiter, PositionLimiter, RateLimiter,
    RefineSettings, Refined, Weights,
};
use windup::sim::{interpolate, simulate, Linearization, Profile, SimSettings, TickRecord};

/// Largest weighted output error of a run: ‖forward(q) ⊖ forward(u)‖ weighted by √Q.
fn max_error<P: ForwardMap>(plant: &P, sqrt_q: &[f64], runs: &[TickRecord<P::Actuators>]) -> f64
where
    nalgebra::DefaultAllocator: windup::core::Allocates<P::Outputs, P::Actuators>,
{
    let (m, _) = plant.dims();
    let mut e = nalgebra::OVector::<f64, P::Outputs>::zeros_generic(m, nalgebra::U1);
    runs.iter()
        .map(|r| {
            plant.output_error(&plant.forward(&r.ideal), &plant.forward(&r.command), &mut e);
            e.iter().zip(sqrt_q).map(|(e, s)| (e * s).powi(2)).sum::<f64>().sqrt()
        })
        .fold(0.0, f64::max)
}

/// One run's records.
type Run<N> = Vec<TickRecord<N>>;

/// Runs `path` with the exact allocator, then refined, through the same limiters; returns
/// (unrefined, refined) records.
fn both<P, L>(
    plant: &P,
    weights: Weights<P::Outputs, P::Actuators>,
    path: &[nalgebra::OVector<f64, P::Actuators>],
    dt: f64,
    limits: impl Fn() -> L,
) -> (Run<P::Actuators>, Run<P::Actuators>)
where
    P: ForwardMap,
    L: Limiter<P::Actuators>,
    nalgebra::DefaultAllocator: windup::core::Allocates<P::Outputs, P::Actuators>,
{
    let settings = SimSettings {
        dt,
        linearization: Linearization::Clipped,
    };
    let mut plain = ActiveSetWls::new(weights.clone(), ActiveSetSettings::default());
    let unrefined = simulate(plant, &mut limits(), &mut plain, &path[0], path, settings).unwrap();
    let first = ActiveSetWls::new(weights.clone(), ActiveSetSettings::default());
    let mut refined = Refined::new(plant, first, weights, RefineSettings::default());
    assert_eq!(refined.name(), "refined");
    let refined_run = simulate(plant, &mut limits(), &mut refined, &path[0], path, settings).unwrap();
    (unrefined, refined_run)
}

#[test]
fn refinement_lowers_the_tip_error_of_a_user_defined_planar_arm() {
    let arm = PlanarArm;
    let path = interpolate(
        &Vector3::new(0.2, 0.8, 0.6),
        &Vector3::new(1.0, -0.6, 0.4),
        50,
        Profile::Bell,
    );
    let limits = || {
        (
            PositionLimiter::new(Vector3::from_element(-3.0), Vector3::from_element(3.0)).unwrap(),
            RateLimiter::new(Vector3::new(5.0, 1.0, 5.0)).unwrap(),
        )
    };
    let weights = Weights::<nalgebra::U2, U3>::new(Vector2::new(100.0, 100.0), Vector3::from_element(0.1)).unwrap();
    let (unrefined, refined) = both(&arm, weights, &path, 0.02, limits);
    let sqrt_q = [10.0, 10.0];
    let (before, after) = (max_error(&arm, &sqrt_q, &unrefined), max_error(&arm, &sqrt_q, &refined));
    assert!(
        refined.iter().any(|r| !r.saturations.is_empty()),
        "the elbow must saturate"
    );
    assert!(after < 0.5 * before, "refined {after} vs {before}");
    // Every refined command inside its tick's box.
    assert!(refined.iter().all(|r| r.bounds.contains(&r.command, 0.0)));
}

#[test]
fn refinement_lowers_the_gripper_error_of_the_puma_560() {
    // The elbow is asked past its +45° stop; the rates are wide, so each tick's box is the
    // position range and the ticks do not couple through rate boxes.
    let arm = SerialArm::puma560([300.0; 6]).unwrap();
    let deg_to_rad = |d: [f64; 6]| SVector::<f64, 6>::from(d).map(f64::to_radians);
    let path = interpolate(
        &deg_to_rad([0.0, 45.0, -45.0, 0.0, 45.0, 0.0]),
        &deg_to_rad([20.0, 60.0, 80.0, 10.0, 30.0, 0.0]),
        100,
        Profile::Bell,
    );
    let limits = || {
        (
            PositionLimiter::new(*arm.lower(), *arm.upper()).unwrap(),
            RateLimiter::new(*arm.max_rate()).unwrap(),
        )
    };
    let q = [10000.0, 10000.0, 10000.0, 10.0, 10.0, 10.0];
    let weights = Weights::<U6, U6>::new(SVector::from(q), SVector::from_element(0.1)).unwrap();
    let (unrefined, refined) = both(&arm, weights, &path, 0.01, limits);
    let sqrt_q = q.map(f64::sqrt);
    let (before, after) = (max_error(&arm, &sqrt_q, &unrefined), max_error(&arm, &sqrt_q, &refined));
    assert!(
        refined.iter().any(|r| !r.saturations.is_empty()),
        "the elbow must saturate"
    );
    // With the same box every tick, the refined answer is never worse than the first one, and
    // better where the linearisation was off; most of what is left is out of reach with the
    // elbow on its stop.
    for (k, (a, b)) in unrefined.iter().zip(&refined).enumerate() {
        let (ea, eb) = (
            max_error(&arm, &sqrt_q, std::slice::from_ref(a)),
            max_error(&arm, &sqrt_q, std::slice::from_ref(b)),
        );
        assert!(eb <= ea + 1e-9, "tick {k}: refined {eb} > {ea}");
    }
    assert!(after < 0.95 * before, "refined {after} vs {before}");
    assert!(refined.iter().all(|r| r.bounds.contains(&r.command, 0.0)));
}
