//! # windup-multirotor
//!
//! Multirotors as flight-control users know them:
//!
//! - [`geometry`]: rotor positions, thrust axes and coefficients → the 6 × n effectiveness in
//!   PX4's axis order (roll, pitch, yaw torque, x, y, z force), with presets (quad X and +,
//!   hexa X and +, octo X, coaxial octo, PX4's unit-test quad);
//! - [`pinv`]: a pseudo-inverse that is checked before use, gives up directions a motor loss
//!   leaves (nearly) unreachable instead of inverting them, and says which axes those are;
//! - [`px4`]: a PX4-style sequential-desaturation baseline ([`Px4Desaturation`]), airmode
//!   off / roll-pitch / full, for comparing the exact allocator against what most multirotors
//!   fly;
//! - [`hexacopter`]: the four-output (thrust, roll, pitch, yaw) hexacopter of the shipped
//!   scenario.

pub mod geometry;
pub mod pinv;
pub mod px4;

pub use geometry::{effectiveness, Rotor, AXES};
pub use pinv::{pseudo_inverse, spectral_norm, MotorLoss, PinvError, PseudoInverse};
pub use px4::{Airmode, Px4Desaturation, Px4Settings, ThrustTorques};

use nalgebra::{SMatrix, U4, U6};
use windup_core::{LinearPlant, SetupError};
/// A flat hexacopter ("+" layout, rotors every 60° from the x axis, alternating spin), as a
/// [`LinearPlant`] from six rotor thrusts f_i (N) to the wrench
/// (collective thrust T (N), roll torque τx, pitch torque τy, yaw torque τz (N·m)):
///
/// ```text
/// T  = Σ f_i
/// τx = Σ  L·sin φ_i · f_i
/// τy = Σ −L·cos φ_i · f_i
/// τz = Σ  s_i·κ · f_i,     s_i = +1, −1, +1, … (counter-clockwise rotors first)
/// ```
///
/// `arm_length` L in metres, `yaw_coefficient` κ in N·m per N (drag torque over thrust).
pub fn hexacopter(arm_length: f64, yaw_coefficient: f64) -> Result<LinearPlant<U4, U6>, SetupError> {
    SetupError::check_setting(
        "arm_length",
        arm_length,
        arm_length > 0.0 && arm_length.is_finite(),
        "must be > 0",
    )?;
    SetupError::check_setting(
        "yaw_coefficient",
        yaw_coefficient,
        yaw_coefficient > 0.0 && yaw_coefficient.is_finite(),
        "must be > 0",
    )?;
    let j = SMatrix::<f64, 4, 6>::from_fn(|r, i| {
        let phi = (60.0 * i as f64).to_radians();
        let spin = if i % 2 == 0 { 1.0 } else { -1.0 };
        match r {
            0 => 1.0,
            1 => arm_length * phi.sin(),
            2 => -arm_length * phi.cos(),
            _ => spin * yaw_coefficient,
        }
    });
    LinearPlant::new(j)
}
