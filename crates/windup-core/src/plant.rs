//! Plants give the effectiveness matrix J: the sensitivity of each output to each actuator.

use nalgebra::{allocator::Allocator, DefaultAllocator, Dim, OMatrix, OVector};

/// A system whose outputs respond to its actuators through the effectiveness matrix
/// `J = ∂y/∂u` (m outputs × n actuators), evaluated at a command.
///
/// For the elbow arm J is the paper's 6×6 Jacobian (eq. 1); for an aircraft or a multirotor it is
/// the control-effectiveness matrix.
pub trait Plant
where
    DefaultAllocator: Allocator<Self::Outputs, Self::Actuators> + Allocator<Self::Actuators> + Allocator<Self::Outputs>,
{
    /// Number of outputs m, as a nalgebra dimension (`Const<M>` or `Dyn`).
    type Outputs: Dim;
    /// Number of actuators n, as a nalgebra dimension (`Const<N>` or `Dyn`).
    type Actuators: Dim;

    /// The sizes (m, n).
    fn dims(&self) -> (Self::Outputs, Self::Actuators);

    /// Write J at `command` (actuator units) into `j`, whose shape is [`Plant::dims`].
    fn effectiveness(
        &self,
        command: &OVector<f64, Self::Actuators>,
        j: &mut OMatrix<f64, Self::Outputs, Self::Actuators>,
    );
}

/// A plant that can also say what its output *is* at a command, not only how it changes:
/// needed to measure tracking error and, later, for non-linear refinement that re-linearises
/// on the forward map.
pub trait ForwardMap: Plant
where
    DefaultAllocator: Allocator<Self::Outputs, Self::Actuators> + Allocator<Self::Actuators> + Allocator<Self::Outputs>,
{
    /// The output (e.g. the gripper pose as a 4×4 homogeneous transform).
    type Output: Clone;

    /// The output at `command` (actuator units).
    fn forward(&self, command: &OVector<f64, Self::Actuators>) -> Self::Output;

    /// The small displacement that takes `actual` to `desired`, expressed in the same output
    /// coordinates as the rows of J (so that `J·du ≈ output_error` for a small correction `du`).
    fn output_error(&self, desired: &Self::Output, actual: &Self::Output, out: &mut OVector<f64, Self::Outputs>);
}
