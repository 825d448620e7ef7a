//! The paper's weights: Q on the outputs (diagonal, ≥ 0) and R on the supplemental commands
//! (diagonal, > 0).

use nalgebra::{allocator::Allocator, DefaultAllocator, Dim, Dyn, OVector, U6};

use crate::error::SetupError;
use crate::fallible::{dvector, try_dvector_from_slice, try_vec_from_slice};
use crate::real::Real;

/// Diagonal weights of the performance index (eq. 2), validated on construction.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights<M: Dim, N: Dim, T: Real = f64>
where
    DefaultAllocator: Allocator<M> + Allocator<N>,
{
    q: OVector<T, M>,
    r: OVector<T, N>,
    /// √Q, kept so that forming √Q·J costs no square roots per tick.
    sqrt_q: OVector<T, M>,
}

impl<M: Dim, N: Dim, T: Real> Weights<M, N, T>
where
    DefaultAllocator: Allocator<M> + Allocator<N>,
{
    /// Q = diag(`q`) (each finite and ≥ 0) and R = diag(`r`) (each finite and > 0).
    pub fn new(q: OVector<T, M>, r: OVector<T, N>) -> Result<Self, SetupError> {
        validate(q.as_slice(), r.as_slice())?;
        let sqrt_q = q.map(|x| x.sqrt());
        Ok(Self { q, r, sqrt_q })
    }

    /// The diagonal of Q (one weight per output).
    pub fn q(&self) -> &OVector<T, M> {
        &self.q
    }

    /// The diagonal of √Q.
    pub fn sqrt_q(&self) -> &OVector<T, M> {
        &self.sqrt_q
    }

    /// The diagonal of R (one weight per actuator).
    pub fn r(&self) -> &OVector<T, N> {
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

impl<T: Real> Weights<Dyn, Dyn, T> {
    /// [`Weights::new`] from slices, through [`crate::fallible`]: a full allocator is
    /// [`SetupError::OutOfMemory`], not an abort.
    pub fn try_from_slices(q: &[T], r: &[T]) -> Result<Self, SetupError> {
        validate(q, r)?;
        let mut sqrt_q = try_vec_from_slice(q)?;
        for x in &mut sqrt_q {
            *x = x.sqrt();
        }
        Ok(Self {
            q: try_dvector_from_slice(q)?,
            r: try_dvector_from_slice(r)?,
            sqrt_q: dvector(sqrt_q),
        })
    }

    /// A copy, as [`Weights::try_from_slices`] allocates it.
    pub fn try_clone(&self) -> Result<Self, SetupError> {
        Self::try_from_slices(self.q.as_slice(), self.r.as_slice())
    }
}

/// Q's entries finite and ≥ 0, R's finite and > 0.
fn validate<T: Real>(q: &[T], r: &[T]) -> Result<(), SetupError> {
    if let Some((index, &value)) = q.iter().enumerate().find(|(_, v)| !(v.is_finite() && **v >= T::ZERO)) {
        return Err(SetupError::InvalidOutputWeight {
            index,
            value: value.widen(),
        });
    }
    if let Some((index, &value)) = r.iter().enumerate().find(|(_, v)| !(v.is_finite() && **v > T::ZERO)) {
        return Err(SetupError::InvalidActuatorWeight {
            index,
            value: value.widen(),
        });
    }
    Ok(())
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
