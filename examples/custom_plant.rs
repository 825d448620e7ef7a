//! A user-defined plant plugged in through the traits: a planar arm with three revolute links
//! (redundant for a 2-D point), its elbow rate-limited, tracking a straight line.
//!
//! `cargo run --example custom_plant`

use nalgebra::{Matrix2x3, Vector2, Vector3, U2, U3};
use windup::core::{Clip, ForwardMap, Plant, PositionLimiter, RateLimiter, Weights, WindupFeedback, WindupSettings};
use windup::sim::{interpolate, simulate, Linearization, Profile, SimSettings};

/// Three links of 1 m; joint angles in radians; output: the tip (x, y) in metres. (`pub` so
/// that `tests/refine.rs` runs the same plant.)
pub struct PlanarArm;

impl Plant for PlanarArm {
    type Outputs = U2;
    type Actuators = U3;

    fn dims(&self) -> (U2, U3) {
        (U2, U3)
    }

    fn effectiveness(&self, q: &Vector3<f64>, j: &mut Matrix2x3<f64>) {
        // ∂tip/∂q_i: every link from i outwards turns with joint i.
        let (a1, a12, a123) = (q[0], q[0] + q[1], q[0] + q[1] + q[2]);
        let (s, c) = ([a1.sin(), a12.sin(), a123.sin()], [a1.cos(), a12.cos(), a123.cos()]);
        for i in 0..3 {
            j[(0, i)] = -(i..3).map(|k| s[k]).sum::<f64>();
            j[(1, i)] = (i..3).map(|k| c[k]).sum::<f64>();
        }
    }
}

impl ForwardMap for PlanarArm {
    type Output = Vector2<f64>;

    fn forward(&self, q: &Vector3<f64>) -> Vector2<f64> {
        let (a1, a12, a123) = (q[0], q[0] + q[1], q[0] + q[1] + q[2]);
        Vector2::new(a1.cos() + a12.cos() + a123.cos(), a1.sin() + a12.sin() + a123.sin())
    }

    fn output_error(&self, desired: &Vector2<f64>, actual: &Vector2<f64>, out: &mut Vector2<f64>) {
        *out = desired - actual;
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let arm = PlanarArm;
    let path = interpolate(
        &Vector3::new(0.2, 0.8, 0.6),
        &Vector3::new(1.0, -0.6, 0.4),
        50,
        Profile::Bell,
    );
    let limits = || -> Result<_, windup::core::SetupError> {
        let pos = PositionLimiter::new(Vector3::from_element(-3.0), Vector3::from_element(3.0))?;
        // The elbow may turn at 1 rad/s; the ideal move needs 2.8 rad/s at its peak.
        Ok((pos, RateLimiter::new(Vector3::new(5.0, 1.0, 5.0))?))
    };
    let settings = SimSettings {
        dt: 0.02,
        linearization: Linearization::Clipped,
    };
    let weights = Weights::new(Vector2::new(100.0, 100.0), Vector3::from_element(0.1))?;
    let clipped = simulate(&arm, &mut limits()?, &mut Clip, &path[0], &path, settings)?;
    let mut windup = WindupFeedback::new(weights, WindupSettings::default());
    let compensated = simulate(&arm, &mut limits()?, &mut windup, &path[0], &path, settings)?;
    let err = |recs: &[windup::sim::TickRecord<U3>]| {
        recs.iter()
            .zip(&path)
            .map(|(r, q)| (arm.forward(&r.command) - arm.forward(q)).norm())
            .fold(0.0, f64::max)
    };
    println!(
        "max tip error: clipped {:.4} m, Windup Feedback {:.4} m",
        err(&clipped),
        err(&compensated)
    );
    let saturated = compensated.iter().filter(|r| !r.saturations.is_empty()).count();
    println!(
        "{saturated} of {} ticks had the elbow on its rate limit",
        compensated.len()
    );
    Ok(())
}
