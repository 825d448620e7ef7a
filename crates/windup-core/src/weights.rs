//! The paper's weights: Q on the outputs (diagonal, ≥ 0) and R on the supplemental commands
//! (diagonal, > 0).

use nalgebra::{allocator::Allocator, DefaultAllocator, Dim, OVector, U6};

use crate::error::SetupError;

/// Diagonal weights of the performance index (eq. 2), validated on construction.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights<M: Dim, N: Dim>
where
    DefaultAllocator: Allocator<M> + Allocator<N>,
{
    q: OVector<f64, M>,
    r: OVector<f64, N>,
    /// √Q, kept so that forming √Q·J costs no square roots per tick.
    sqrt_q: OVector<f64, M>,
}

impl<M: Dim, N: Dim> Weights<M, N>
where
    DefaultAllocator: Allocator<M> + Allocator<N>,
{
    /// Q = diag(`q`) (each finite and ≥ 0) and R = diag(`r`) (each finite and > 0).
    pub fn new(q: OVector<f64, M>, r: OVector<f64, N>) -> Result<Self, SetupError> {
        if let Some((index, &value)) = q.iter().enumerate().find(|(_, v)| !(v.is_finite() && **v >= 0.0)) {
            return Err(SetupError::InvalidOutputWeight { index, value });
        }
        if let Some((index, &value)) = r.iter().enumerate().find(|(_, v)| !(v.is_finite() && **v > 0.0)) {
            return Err(SetupError::InvalidActuatorWeight { index, value });
        }
        let sqrt_q = q.map(crate::math::sqrt);
        Ok(Self { q, r, sqrt_q })
    }

    /// The diagonal of Q (one weight per output).
    pub fn q(&self) -> &OVector<f64, M> {
        &self.q
    }

    /// The diagonal of √Q.
    pub fn sqrt_q(&self) -> &OVector<f64, M> {
        &self.sqrt_q
    }

    /// The diagonal of R (one weight per actuator).
    pub fn r(&self) -> &OVector<f64, N> {
        &self.r
    }

    /// Number of outputs m.
    pub fn outputs(&self) -> usize {
        self.q.len()
    }

    /// Number of actuators n.
    pub fn actuators(&self) -> usize {
        self.r.len()
    }
}

impl Weights<U6, U6> {
    /// The paper's weights for the elbow arm: Q = diag(100, 100, 100, 1, 1, 1) (position rows in
    /// inches, orientation rows in radians) and R = 10·I₆ (joint commands in radians).
    pub fn paper_arm() -> Self {
        Self::new(
            OVector::<f64, U6>::from([100.0, 100.0, 100.0, 1.0, 1.0, 1.0]),
            OVector::<f64, U6>::from_element(10.0),
        )
        .expect("the paper's weights are valid")
    }
}
