//! Rotor geometry → control effectiveness, in PX4's axis order and sign conventions.
//!
//! Body frame FRD (x forward, y right, z down), positions in metres. Each rotor produces the
//! force f = c_t·u·a along its thrust axis a (a unit vector; (0, 0, −1) lifts) and the torque
//! c_t·u·(p × a) − c_t·k_m·u·a, where u is the rotor's command (PX4: normalised thrust, here
//! any unit the thrust coefficient c_t converts to newtons) and k_m the moment ratio (metres;
//! its sign is the spin direction: PX4's convention, positive for a counter-clockwise rotor seen
//! from above when a points up).
//!
//! The effectiveness matrix has six rows in PX4's order — roll, pitch and yaw torque (N·m),
//! then x, y and z force (N) — and one column per rotor.

use nalgebra::{DMatrix, Vector3};
use windup_core::SetupError;

/// Roll, pitch, yaw torque, x, y, z force: PX4's control axes, the rows of [`effectiveness`].
pub const AXES: [&str; 6] = ["roll", "pitch", "yaw", "x", "y", "z"];

/// One rotor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotor {
    /// Position in the body frame (FRD, metres).
    pub position: [f64; 3],
    /// Thrust direction (unit vector, FRD); (0, 0, −1) for a rotor that lifts.
    pub axis: [f64; 3],
    /// Thrust coefficient c_t: newtons per unit of command.
    pub thrust_coef: f64,
    /// Moment ratio k_m (metres): drag torque over thrust, signed by the spin direction.
    pub moment_ratio: f64,
}

impl Rotor {
    /// A lifting rotor (axis up) at (x, y, 0).
    pub fn lifting(x: f64, y: f64, thrust_coef: f64, moment_ratio: f64) -> Self {
        Self {
            position: [x, y, 0.0],
            axis: [0.0, 0.0, -1.0],
            thrust_coef,
            moment_ratio,
        }
    }
}

/// The 6 × n effectiveness of `rotors` (rows [`AXES`]); every field must be finite, every
/// axis non-zero (it is normalised).
pub fn effectiveness(rotors: &[Rotor]) -> Result<DMatrix<f64>, SetupError> {
    let mut j = DMatrix::zeros(6, rotors.len());
    for (k, r) in rotors.iter().enumerate() {
        let finite = r
            .position
            .iter()
            .chain(&r.axis)
            .chain([&r.thrust_coef, &r.moment_ratio]);
        if finite.into_iter().any(|v| !v.is_finite()) {
            return Err(SetupError::InvalidLimit {
                actuator: k,
                reason: "rotor position, axis and coefficients must be finite".into(),
            });
        }
        let axis = Vector3::from(r.axis);
        let norm = axis.norm();
        if norm == 0.0 {
            return Err(SetupError::InvalidLimit {
                actuator: k,
                reason: "rotor axis must be non-zero".into(),
            });
        }
        let a = axis / norm;
        let p = Vector3::from(r.position);
        let torque = p.cross(&a) * r.thrust_coef - a * (r.thrust_coef * r.moment_ratio);
        let force = a * r.thrust_coef;
        for row in 0..3 {
            j[(row, k)] = torque[row];
            j[(row + 3, k)] = force[row];
        }
    }
    Ok(j)
}

/// `n` lifting rotors evenly on a circle of radius `arm` (m), the first at `phase_deg` from the
/// x axis (clockwise seen from above, as FRD turns), spins alternating, the first
/// counter-clockwise (k_m > 0).
pub fn ring(n: usize, arm: f64, phase_deg: f64, thrust_coef: f64, moment_ratio: f64) -> Vec<Rotor> {
    (0..n)
        .map(|k| {
            let phi = (phase_deg + 360.0 * k as f64 / n as f64).to_radians();
            let spin = if k % 2 == 0 { 1.0 } else { -1.0 };
            Rotor::lifting(arm * phi.cos(), arm * phi.sin(), thrust_coef, spin * moment_ratio)
        })
        .collect()
}

/// Quad X in PX4's motor order: front right, rear left (both counter-clockwise), front left, rear
/// right (both clockwise); rotors `arm` metres from the centre.
pub fn quad_x(arm: f64, thrust_coef: f64, moment_ratio: f64) -> Vec<Rotor> {
    let d = arm / 2.0_f64.sqrt();
    vec![
        Rotor::lifting(d, d, thrust_coef, moment_ratio),
        Rotor::lifting(-d, -d, thrust_coef, moment_ratio),
        Rotor::lifting(d, -d, thrust_coef, -moment_ratio),
        Rotor::lifting(-d, d, thrust_coef, -moment_ratio),
    ]
}

/// The geometry of PX4's `ControlAllocationSequentialDesaturation` unit tests: quad X with rotors
/// at (±1, ±1) m, c_t = 1, k_m = ±0.05.
pub fn px4_test_quad() -> Vec<Rotor> {
    quad_x(2.0_f64.sqrt(), 1.0, 0.05)
}

/// Quad + : front, right, rear, left; front and rear counter-clockwise.
pub fn quad_plus(arm: f64, thrust_coef: f64, moment_ratio: f64) -> Vec<Rotor> {
    ring(4, arm, 0.0, thrust_coef, moment_ratio)
}

/// Hexa X: rotors at 30°, 90°, …, alternating spins.
pub fn hexa_x(arm: f64, thrust_coef: f64, moment_ratio: f64) -> Vec<Rotor> {
    ring(6, arm, 30.0, thrust_coef, moment_ratio)
}

/// Hexa + : rotors at 0°, 60°, …, alternating spins.
pub fn hexa_plus(arm: f64, thrust_coef: f64, moment_ratio: f64) -> Vec<Rotor> {
    ring(6, arm, 0.0, thrust_coef, moment_ratio)
}

/// Octo X: rotors at 22.5°, 67.5°, …, alternating spins.
pub fn octo_x(arm: f64, thrust_coef: f64, moment_ratio: f64) -> Vec<Rotor> {
    ring(8, arm, 22.5, thrust_coef, moment_ratio)
}

/// Coaxial octo (X8): the quad X arms with two rotors each, upper and lower (0.1 m apart),
/// spinning opposite ways; upper rotors first in quad X order, then the lower ones.
pub fn octo_coaxial(arm: f64, thrust_coef: f64, moment_ratio: f64) -> Vec<Rotor> {
    let upper = quad_x(arm, thrust_coef, moment_ratio);
    let lower = upper.iter().map(|r| Rotor {
        position: [r.position[0], r.position[1], 0.1],
        moment_ratio: -r.moment_ratio,
        ..*r
    });
    let mut all = upper.clone();
    all.extend(lower);
    all
}

/// The six PX4-order rows from a (collective thrust T, τx, τy, τz) effectiveness such as
/// [`crate::hexacopter`]'s: roll = τx, pitch = τy, yaw = τz, no side forces, z force = −T.
pub fn px4_rows_from_thrust_torques(j: &DMatrix<f64>) -> DMatrix<f64> {
    let n = j.ncols();
    DMatrix::from_fn(6, n, |r, c| match r {
        0 => j[(1, c)],
        1 => j[(2, c)],
        2 => j[(3, c)],
        5 => -j[(0, c)],
        _ => 0.0,
    })
}
