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

    /// The output and J at `command` together. The default calls [`ForwardMap::forward`] and
    /// [`Plant::effectiveness`]; a plant that gets both from one pass (a serial arm's backward
    /// recursion) overrides it, and the non-linear refinement uses it every correction.
    fn forward_and_effectiveness(
        &self,
        command: &OVector<f64, Self::Actuators>,
        j: &mut OMatrix<f64, Self::Outputs, Self::Actuators>,
    ) -> Self::Output {
        self.effectiveness(command, j);
        self.forward(command)
    }
}

/// A plant with a constant effectiveness matrix: y = J·u (any m × n). Control-allocation
/// problems (aircraft surfaces, thrusters, rotors) are usually of this form.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearPlant<M: Dim, N: Dim>
where
    DefaultAllocator: Allocator<M, N>,
{
    j: OMatrix<f64, M, N>,
}

impl<M: Dim, N: Dim> LinearPlant<M, N>
where
    DefaultAllocator: Allocator<M, N>,
{
    /// A plant with effectiveness `j` (output units per actuator unit); every entry must be finite.
    pub fn new(j: OMatrix<f64, M, N>) -> Result<Self, crate::SetupError> {
        if let Some(v) = j.iter().find(|v| !v.is_finite()) {
            return Err(crate::SetupError::InvalidSetting {
                name: "effectiveness",
                value: *v,
                reason: "entries must be finite",
            });
        }
        Ok(Self { j })
    }

    /// The effectiveness matrix.
    pub fn matrix(&self) -> &OMatrix<f64, M, N> {
        &self.j
    }
}

impl<M: Dim, N: Dim> Plant for LinearPlant<M, N>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    type Outputs = M;
    type Actuators = N;

    fn dims(&self) -> (M, N) {
        self.j.shape_generic()
    }

    fn effectiveness(&self, _command: &OVector<f64, N>, j: &mut OMatrix<f64, M, N>) {
        j.copy_from(&self.j);
    }
}

impl<M: Dim, N: Dim> ForwardMap for LinearPlant<M, N>
where
    DefaultAllocator: Allocator<M, N> + Allocator<N> + Allocator<M>,
{
    type Output = OVector<f64, M>;

    fn forward(&self, command: &OVector<f64, N>) -> OVector<f64, M> {
        &self.j * command
    }

    fn output_error(&self, desired: &OVector<f64, M>, actual: &OVector<f64, M>, out: &mut OVector<f64, M>) {
        out.copy_from(desired);
        *out -= actual;
    }
}
