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
