//! # windup-arm
//!
//! Serial manipulators described by a (standard, Paul's) Denavit–Hartenberg table, with forward
//! kinematics and the Jacobian exactly as NASA TM-107330 defines it: Paul's differential
//! formulation in gripper (T6) coordinates, column i from the transform ⁱ⁻¹T₆.
//!
//! ## Units
//!
//! Lengths are in the unit of the DH table — **inches** for the paper's elbow arm
//! ([`SerialArm::elbow`]), **metres** for the PUMA 560 ([`SerialArm::puma560`]) — and joint
//! variables are **radians** (revolute) or that length unit (prismatic). The paper's weights
//! (Q = diag(100,100,100,1,1,1), R = 10·I₆) assume the elbow arm's units: J's position rows in
//! inches per radian, orientation rows in radians per radian. Use
//! [`deg_to_rad`]/[`rad_to_deg`] at the edges; the command-line output is in degrees.
//!
//! ## The elbow arm of the paper, recovered
//!
//! The paper prints no link lengths. Fitting the four printed T matrices (T_initial and T_final
//! of both examples, Tables II and III) gives this table (standard DH,
//! A_i = Rot(z,θ_i)·Trans(z,d_i)·Trans(x,a_i)·Rot(x,α_i)):
//!
//! | joint | θ (variable) | d (in) | a (in) | α (deg) | Table I range (deg) | rate (deg/s) |
//! |---|---|---|---|---|---|---|
//! | 1 (waist) | θ₁ | 6 | 0 | +90 | −90 … 90 | 90 |
//! | 2 (shoulder) | θ₂ | 0 | 10 | 0 | 0 … 180 | 90 |
//! | 3 (elbow) | θ₃ | 0 | 10 | 0 | −90 … 90 | 90 |
//! | 4 (wrist pitch) | θ₄ | 0 | 10 | −90 | −90 … 90 | 90 |
//! | 5 (wrist yaw) | θ₅ | 0 | 0 | +90 | 0 … 180 | 90 |
//! | 6 (wrist roll) | θ₆ | 6 | 0 | 0 | −90 … 90 | 90 |
//!
//! No joint offsets. How it was recovered: the y entry of p in the position-limit example,
//! −4.24 = −d₆·cos θ₅ with θ₅ = 45°, gives d₆ = 6; with θ₄ = 0 the x entries of its two poses give
//! a₃ + a₄ = 20 and a₂ = 10; the rate-limit example's x entries split a₃ = a₄ = 10, and its z
//! entries give d₁ = 6. A search over α ∈ {0, ±90°} and offsets in multiples of 90° leaves this
//! single table (up to the equivalent sign flip of joint 5's α with a 180° offset). All 48
//! printed entries are reproduced to within 0.0042, inside the paper's two-decimal rounding
//! (tested in the workspace's `tests/paper_reproduction.rs`).

mod dh;
mod ik;

#[doc(hidden)]
pub use windup_core as __core;

/// [`Plant`](windup_core::Plant) (6 outputs, N actuators) and
/// [`ForwardMap`](windup_core::ForwardMap) (the pose, a `Matrix4`) for a serial arm type
/// `$arm<N>` of N joints from its inherent `jacobian_into`, `forward_kinematics` and
/// `forward_and_jacobian`, with `$error(self, desired, actual, out)` as the output error: the
/// impls the DH arm here and `windup_urdf::UrdfArm` share.
#[macro_export]
macro_rules! serial_arm_plant {
    ($arm:ident, $error:path) => {
        impl<const N: usize> $crate::__core::Plant for $arm<N> {
            type Outputs = $crate::__core::nalgebra::U6;
            type Actuators = $crate::__core::nalgebra::Const<N>;

            fn dims(&self) -> (Self::Outputs, Self::Actuators) {
                ($crate::__core::nalgebra::U6, $crate::__core::nalgebra::Const::<N>)
            }

            fn effectiveness(
                &self,
                command: &$crate::__core::nalgebra::SVector<f64, N>,
                j: &mut $crate::__core::nalgebra::SMatrix<f64, 6, N>,
            ) {
                self.jacobian_into(command, j);
            }
        }

        impl<const N: usize> $crate::__core::ForwardMap for $arm<N> {
            type Output = $crate::__core::nalgebra::Matrix4<f64>;

            fn forward(&self, command: &$crate::__core::nalgebra::SVector<f64, N>) -> Self::Output {
                self.forward_kinematics(command)
            }

            fn forward_and_effectiveness(
                &self,
                command: &$crate::__core::nalgebra::SVector<f64, N>,
                j: &mut $crate::__core::nalgebra::SMatrix<f64, 6, N>,
            ) -> Self::Output {
                self.forward_and_jacobian(command, j)
            }

            fn output_error(
                &self,
                desired: &Self::Output,
                actual: &Self::Output,
                out: &mut $crate::__core::nalgebra::SVector<f64, 6>,
            ) {
                $error(self, desired, actual, out)
            }
        }
    };
}

pub use dh::{
    approach, deg_to_rad, position, rad_to_deg, rigid_inverse, DhLink, JointKind, SerialArm, WorkspaceKeepOut,
};
pub use ik::{solve_ik, IkSettings, IkSolution};
