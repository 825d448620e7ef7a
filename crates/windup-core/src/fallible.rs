//! Construction that reports a full allocator instead of aborting, for firmware.
//!
//! `Vec::with_capacity`, `vec![x; n]`, a clone and nalgebra's `Dyn` constructors all end in the
//! allocation failure handler, which panics in a `no_std` build; an image that links one cannot
//! be proven panic-free. These build the same vectors through `try_reserve_exact` and hand
//! them to nalgebra's `Dyn` storage as they are, so a full region is
//! [`SetupError::OutOfMemory`]. The allocators' `try_` constructors
//! ([`crate::ActiveSetWls::try_with_kernels`], [`crate::Allocation::try_new`],
//! [`crate::Bounds::try_unbounded`], [`crate::Weights::try_from_slices`]) use them.

use alloc::vec::Vec;

use nalgebra::{DMatrix, DVector, Dyn, Scalar, VecStorage, U1};

use crate::checked::push_within;
use crate::error::SetupError;

/// An empty vector with room for exactly `capacity` entries.
pub fn try_with_capacity<T>(capacity: usize) -> Result<Vec<T>, SetupError> {
    let mut v = Vec::new();
    v.try_reserve_exact(capacity).map_err(|_| SetupError::OutOfMemory {
        bytes: capacity.saturating_mul(core::mem::size_of::<T>()),
    })?;
    Ok(v)
}

/// `len` copies of `value`.
pub fn try_vec<T: Clone>(len: usize, value: T) -> Result<Vec<T>, SetupError> {
    let mut v = try_with_capacity(len)?;
    // Pushes within the room, not `resize`, whose growth path stays linked where the compiler
    // loses track of the room reserved.
    for _ in 0..len {
        push_within(&mut v, value.clone());
    }
    Ok(v)
}

/// A copy of `src`.
pub fn try_vec_from_slice<T: Clone>(src: &[T]) -> Result<Vec<T>, SetupError> {
    let mut v = try_with_capacity(src.len())?;
    for x in src {
        push_within(&mut v, x.clone());
    }
    Ok(v)
}

/// `v` as a column vector, without copying it.
pub fn dvector<T: Scalar>(v: Vec<T>) -> DVector<T> {
    DVector::from_data(VecStorage::new(Dyn(v.len()), U1, v))
}

/// An n-vector of `value`.
pub fn try_dvector<T: Scalar>(n: usize, value: T) -> Result<DVector<T>, SetupError> {
    Ok(dvector(try_vec(n, value)?))
}

/// A copy of `src` as a column vector.
pub fn try_dvector_from_slice<T: Scalar>(src: &[T]) -> Result<DVector<T>, SetupError> {
    Ok(dvector(try_vec_from_slice(src)?))
}

/// An m × n matrix of `value`.
pub fn try_dmatrix<T: Scalar>(m: usize, n: usize, value: T) -> Result<DMatrix<T>, SetupError> {
    let len = m.checked_mul(n).ok_or(SetupError::OutOfMemory { bytes: usize::MAX })?;
    let v = try_vec(len, value)?;
    // (Checked here, so that the storage's own check of the same sizes folds away.)
    if v.len() != len {
        return Err(SetupError::OutOfMemory { bytes: usize::MAX });
    }
    Ok(DMatrix::from_data(VecStorage::new(Dyn(m), Dyn(n), v)))
}
