//! PX4's seven `ControlAllocationSequentialDesaturation` unit tests, on the 4-motor quad as it
//! is (no padding to 16 actuators), motors in [0, 1], airmode off; plus the airmode variants.

use nalgebra::{DMatrix, DVector, Dyn};
use windup_core::{Allocate, Allocation, Bounds, Limit, Problem};
use windup_multirotor::{effectiveness, geometry, Airmode, Px4Desaturation, Px4Settings};

const TOL: f64 = 1e-4;

/// Allocate the wrench (roll, pitch, yaw, x, y, z) on PX4's test quad.
fn allocate(wrench: [f64; 6], airmode: Airmode) -> Vec<f64> {
    let j = effectiveness(&geometry::px4_test_quad()).unwrap();
    let settings = Px4Settings::default().with_airmode(airmode);
    let mut px4 = Px4Desaturation::new(&j, vec![0.0; 4], vec![1.0; 4], settings).unwrap();
    let bounds = Bounds::from_bounds(DVector::zeros(4), DVector::from_element(4, 1.0), Limit::Position).unwrap();
    let (v, trim) = (DVector::from_row_slice(&wrench), DVector::zeros(4));
    let mut out = Allocation::new(Dyn(4));
    px4.allocate(&Problem::target(&j, &v, &trim, &bounds), &mut out)
        .unwrap();
    out.command.iter().copied().collect()
}

fn assert_near(got: &[f64], want: &[f64]) {
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!((g - w).abs() <= TOL, "motor {i}: {g} vs {w} (all: {got:?})");
    }
}

#[test]
fn only_yaw_at_zero_thrust_gives_zero() {
    assert_near(&allocate([0.0, 0.0, 1.0, 0.0, 0.0, 0.0], Airmode::Disabled), &[0.0; 4]);
}

#[test]
fn thrust_z_is_shared_equally() {
    assert_near(
        &allocate([0.0, 0.0, 0.0, 0.0, 0.0, -0.75], Airmode::Disabled),
        &[0.1875; 4],
    );
}

#[test]
fn thrust_and_unsaturated_yaw() {
    let (t, d) = (0.75 / 4.0, 0.02 * 5.0);
    assert_near(
        &allocate([0.0, 0.0, 0.02, 0.0, 0.0, -0.75], Airmode::Disabled),
        &[t + d, t + d, t - d, t - d],
    );
}

#[test]
fn thrust_and_saturated_yaw_keeps_thrust_on_two_motors() {
    assert_near(
        &allocate([0.0, 0.0, 0.25, 0.0, 0.0, -0.75], Airmode::Disabled),
        &[0.375, 0.375, 0.0, 0.0],
    );
}

#[test]
fn thrust_and_unsaturated_pitch() {
    let (t, d) = (0.75 / 4.0, 0.1 / 4.0);
    assert_near(
        &allocate([0.0, 0.1, 0.0, 0.0, 0.0, -0.75], Airmode::Disabled),
        &[t + d, t - d, t + d, t - d],
    );
}

#[test]
fn saturated_yaw_reduces_thrust_by_the_yaw_margin() {
    let (t, margin) = (0.8, 0.15);
    let d = 1.0 + margin - t;
    let (high, low) = (t + d - margin, t - d - margin);
    assert_near(
        &allocate([0.0, 0.0, 1.0, 0.0, 0.0, -0.8 * 4.0], Airmode::Disabled),
        &[high, high, low, low],
    );
}

#[test]
fn saturated_pitch_reduces_thrust() {
    let (t, p) = (3.0 / 4.0, 2.0 / 4.0);
    let over = t + p - 1.0;
    assert!(over > 0.0);
    assert_near(
        &allocate([0.0, 2.0, 0.0, 0.0, 0.0, -3.0], Airmode::Disabled),
        &[t + p - over, t - p - over, t + p - over, t - p - over],
    );
}

#[test]
fn airmode_raises_thrust_to_keep_roll_and_pitch_at_low_throttle() {
    // Low thrust and a pitch demand that drives two motors below 0: airmode off clips them (and
    // loses pitch), roll-pitch airmode raises the collective to keep the full pitch torque.
    let wrench = [0.0, 0.6, 0.0, 0.0, 0.0, -0.2];
    let j = effectiveness(&geometry::px4_test_quad()).unwrap();
    let off = DVector::from_vec(allocate(wrench, Airmode::Disabled));
    let rp = DVector::from_vec(allocate(wrench, Airmode::RollPitch));
    let pitch = |u: &DVector<f64>| (&j * u)[1];
    assert!(
        (pitch(&rp) - 0.6).abs() < TOL,
        "roll-pitch airmode keeps pitch: {}",
        pitch(&rp)
    );
    assert!(pitch(&off) < 0.6 - 0.1, "airmode off gives some up: {}", pitch(&off));
    assert!((&j * &rp)[5] < -0.2 + TOL, "roll-pitch airmode raises thrust");
    let full = DVector::from_vec(allocate([0.0, 0.0, 0.05, 0.0, 0.0, -0.2], Airmode::RollPitchYaw));
    let yaw_off = DVector::from_vec(allocate([0.0, 0.0, 0.05, 0.0, 0.0, -0.2], Airmode::Disabled));
    assert!(
        (&j * &yaw_off)[2] < 0.05 - 0.01,
        "airmode off gives yaw up at low throttle"
    );
    assert!(
        ((&j * &full)[2] - 0.05).abs() < TOL,
        "full airmode keeps yaw at low throttle"
    );
}

#[test]
fn bad_settings_and_sizes_are_refused() {
    let j = effectiveness(&geometry::px4_test_quad()).unwrap();
    assert!(Px4Settings::default().with_yaw_margin(0.5).is_err());
    assert!(Px4Settings::default().with_weak_cutoff(1.0).is_err());
    assert!(Px4Desaturation::new(&j, vec![0.0; 3], vec![1.0; 4], Px4Settings::default()).is_err());
    let j4 = DMatrix::<f64>::zeros(4, 4);
    assert!(Px4Desaturation::new(&j4, vec![0.0; 4], vec![1.0; 4], Px4Settings::default()).is_err());
}
