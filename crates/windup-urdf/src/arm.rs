//! The fixed-size arm: N known at compile time, everything on the stack.

use nalgebra::{Const, Matrix4, SMatrix, SVector};

use crate::chain::{ChainJoint, UrdfChain};
use crate::error::UrdfError;
use crate::kin::{self, Frame, Segment};

/// A URDF chain of exactly `N` movable joints, for a control loop: forward kinematics and the
/// Jacobian from one pass, allocation-free (stack `nalgebra` matrices).
///
/// Same conventions as [`UrdfChain`]: joint variables in radians (revolute, continuous) or
/// metres (prismatic), the pose is the tool point's 4 × 4 transform in the base link's frame
/// (metres), and J is 6 × N with rows (v_x, v_y, v_z, ω_x, ω_y, ω_z) **in the base frame**
/// (m and rad per joint unit). [`windup_core::ForwardMap::output_error`] is in the same base frame, so
/// `J·du ≈ output_error(forward(q + du), forward(q))` and the non-linear refinement
/// (`windup_core::Refined`) works on it unchanged.
///
/// Acceleration limits are not part of URDF: give them to an `AccelerationLimiter` yourself.
#[derive(Debug, Clone, PartialEq)]
pub struct UrdfArm<const N: usize> {
    segments: [Segment; N],
    tail: Frame,
    lower: SVector<f64, N>,
    upper: SVector<f64, N>,
    max_rate: SVector<f64, N>,
    chain: UrdfChain,
}

impl<const N: usize> UrdfArm<N> {
    /// The arm of `chain`, whose movable joint count must be `N` ([`UrdfError::JointCount`]
    /// otherwise). The chain's tool offset is kept.
    pub fn new(chain: UrdfChain) -> Result<Self, UrdfError> {
        let segments: [Segment; N] = chain
            .segments
            .as_slice()
            .try_into()
            .map_err(|_| UrdfError::JointCount {
                expected: N,
                found: chain.dof(),
            })?;
        let pick = |f: fn(&ChainJoint) -> f64| SVector::<f64, N>::from_iterator(chain.joints.iter().map(f));
        Ok(Self {
            segments,
            tail: chain.tail,
            lower: pick(|j| j.lower),
            upper: pick(|j| j.upper),
            max_rate: pick(|j| j.max_rate),
            chain,
        })
    }

    /// Shorthand for [`UrdfChain::from_urdf_str`] then [`UrdfArm::new`].
    pub fn from_urdf_str(xml: &str, base_link: &str, tip_link: &str) -> Result<Self, UrdfError> {
        Self::new(UrdfChain::from_urdf_str(xml, base_link, tip_link)?)
    }

    /// Shorthand for [`UrdfChain::from_file`] then [`UrdfArm::new`].
    pub fn from_file(path: impl AsRef<std::path::Path>, base_link: &str, tip_link: &str) -> Result<Self, UrdfError> {
        Self::new(UrdfChain::from_file(path, base_link, tip_link)?)
    }

    /// The same arm with a tool offset (the tool point's pose in the tip link's frame, metres);
    /// see [`UrdfChain::with_tool`].
    pub fn with_tool(self, tool: &Matrix4<f64>) -> Result<Self, UrdfError> {
        Self::new(self.chain.with_tool(tool)?)
    }

    /// The run-time-sized chain this arm was built from (names, axes, limits).
    pub fn chain(&self) -> &UrdfChain {
        &self.chain
    }

    // Twin of windup-arm/src/dh.rs's limit getters (`SerialArm::lower`, ...): see there.
    /// Lower position limits (rad or m; −∞ for continuous joints).
    pub fn lower(&self) -> &SVector<f64, N> {
        &self.lower
    }

    /// Upper position limits (rad or m; +∞ for continuous joints).
    pub fn upper(&self) -> &SVector<f64, N> {
        &self.upper
    }

    /// Velocity limits from the file (rad/s or m/s).
    pub fn max_rate(&self) -> &SVector<f64, N> {
        &self.max_rate
    }

    /// The tool point's pose in the base frame at `q` (metres).
    pub fn forward_kinematics(&self, q: &SVector<f64, N>) -> Matrix4<f64> {
        kin::walk::<Const<N>, nalgebra::ArrayStorage<f64, 6, N>>(&self.segments, &self.tail, q.as_slice(), None)
            .to_matrix()
    }

    /// The base-frame geometric Jacobian at `q`, written into `j` (m and rad per joint unit).
    pub fn jacobian_into(&self, q: &SVector<f64, N>, j: &mut SMatrix<f64, 6, N>) {
        kin::walk(&self.segments, &self.tail, q.as_slice(), Some(j));
    }

    /// The Jacobian as a new matrix; see [`UrdfArm::jacobian_into`].
    pub fn jacobian(&self, q: &SVector<f64, N>) -> SMatrix<f64, 6, N> {
        let mut j = SMatrix::zeros();
        self.jacobian_into(q, &mut j);
        j
    }

    /// Pose and Jacobian from one pass.
    pub fn forward_and_jacobian(&self, q: &SVector<f64, N>, j: &mut SMatrix<f64, 6, N>) -> Matrix4<f64> {
        kin::walk(&self.segments, &self.tail, q.as_slice(), Some(j)).to_matrix()
    }
}

windup_arm::serial_arm_plant!(UrdfArm, base_frame_error);

/// (p_d − p_a, δ) in the base frame, with R_d ≈ (I + \[δ\]×)·R_a (metres, radians).
fn base_frame_error<const N: usize>(
    _: &UrdfArm<N>,
    desired: &Matrix4<f64>,
    actual: &Matrix4<f64>,
    out: &mut SVector<f64, 6>,
) {
    let mut e = [0.0; 6];
    kin::base_frame_error(desired, actual, &mut e);
    *out = SVector::from(e);
}
