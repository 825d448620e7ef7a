//! The hexacopter and linear plants.

use nalgebra::{DMatrix, DVector, SVector, Vector4};
use windup_core::{ForwardMap, LinearPlant, Plant};

#[test]
fn hexacopter_effectiveness_has_the_expected_structure() {
    let hex = windup_sim::multirotor::hexacopter(0.25, 0.016).unwrap();
    let j = hex.matrix();
    // Equal thrusts: pure collective thrust, no torque.
    let w = j * SVector::<f64, 6>::from_element(2.0);
    assert!((w - Vector4::new(12.0, 0.0, 0.0, 0.0)).norm() < 1e-12, "{w}");
    // Rotor 1 sits on +x: it pitches (τy = −L·f), does not roll; spins counter-clockwise.
    assert!((j[(1, 0)]).abs() < 1e-12 && (j[(2, 0)] + 0.25).abs() < 1e-12 && (j[(3, 0)] - 0.016).abs() < 1e-12);
    // Full row rank: thrust, roll, pitch and yaw are all controllable with six rotors.
    assert_eq!(j.rank(1e-9), 4);
    assert!(windup_sim::multirotor::hexacopter(-1.0, 0.016).is_err());
}

#[test]
fn linear_plant_maps_commands_to_outputs() {
    let p = LinearPlant::new(DMatrix::from_row_slice(2, 3, &[1.0, 2.0, 0.0, 0.0, 1.0, -1.0])).unwrap();
    let u = DVector::from_vec(vec![1.0, 1.0, 2.0]);
    let y = p.forward(&u);
    assert_eq!(y, DVector::from_vec(vec![3.0, -1.0]));
    let mut j = DMatrix::zeros(2, 3);
    p.effectiveness(&u, &mut j);
    assert_eq!(&j, p.matrix());
    let mut e = DVector::zeros(2);
    p.output_error(&DVector::from_vec(vec![4.0, 0.0]), &y, &mut e);
    assert_eq!(e, DVector::from_vec(vec![1.0, 1.0]));
    assert!(LinearPlant::new(DMatrix::from_element(1, 1, f64::NAN)).is_err());
}

#[test]
fn px4_style_baseline_mixes_and_handles_a_dead_motor() {
    use windup_core::{Allocate, Allocation, Bounds, Limit, Problem};
    let hex = windup_sim::multirotor::hexacopter(0.25, 0.016).unwrap();
    let j = DMatrix::from_fn(4, 6, |r, c| hex.matrix()[(r, c)]);
    use windup_sim::multirotor::{geometry, Px4Desaturation, Px4Settings, ThrustTorques};
    let healthy = geometry::px4_rows_from_thrust_torques(&j);
    let mut px4 =
        ThrustTorques::new(Px4Desaturation::new(&healthy, vec![0.0; 6], vec![8.0; 6], Px4Settings::default()).unwrap());
    let mut out = Allocation::new(nalgebra::Dyn(6));
    // A feasible wrench from all six rotors: the mix reproduces it exactly.
    let w = DVector::from_vec(vec![16.0, 0.2, -0.1, 0.01]);
    let q = windup_sim::multirotor::pseudo_inverse(&j, 0.0).unwrap().matrix * &w;
    let open = Bounds::from_bounds(
        DVector::from_element(6, 0.0),
        DVector::from_element(6, 8.0),
        Limit::Position,
    )
    .unwrap();
    px4.allocate(&Problem::ideal(&j, &q, &open), &mut out).unwrap();
    assert!((&j * &out.command - &w).norm() < 1e-9);
    // Rotor 1 dead (pinned at 0): a wrench the other five can make (the opposite rotor must slow
    // down, so it needs pitch toward the dead rotor) is still produced exactly.
    let w5 = DVector::from_vec(vec![16.0, 0.1, 0.3, 0.0]);
    let q5 = windup_sim::multirotor::pseudo_inverse(&j, 0.0).unwrap().matrix * &w5;
    let mut dead = open.clone();
    dead.pin(0, 0.0, Limit::Frozen);
    px4.allocate(&Problem::ideal(&j, &q5, &dead), &mut out).unwrap();
    assert_eq!(out.command[0], 0.0);
    assert!((&j * &out.command - &w5).norm() < 1e-6, "{}", &j * &out.command);
    // One it cannot (hover needs the opposite rotor below 0 N): PX4 keeps thrust, gives up pitch.
    px4.allocate(&Problem::ideal(&j, &q, &dead), &mut out).unwrap();
    let got = &j * &out.command;
    assert!((got[0] - 16.0).abs() < 1e-6 && got[2].abs() < 1e-9, "{got}");
    assert!(Px4Desaturation::new(&healthy, vec![1.0; 6], vec![0.0; 6], Px4Settings::default()).is_err());
}
