//! The seeded problems of the prioritised allocator's benchmark, shared with the instruction
//! counter (`examples/prioritized_instructions.rs`). Every one saturates.

use nalgebra::{SMatrix, SVector};
use windup_core::{Bounds, Level, Limit, Weights};

/// One problem: J, the demanded output v, the box, Q and R, the levels.
pub struct Case<const M: usize, const N: usize> {
    pub j: SMatrix<f64, M, N>,
    pub v: SVector<f64, M>,
    pub bounds: Bounds<nalgebra::Const<N>>,
    pub weights: Weights<nalgebra::Const<M>, nalgebra::Const<N>>,
    pub levels: Vec<Level>,
}

/// A deterministic "random" entry in [−1, 1] (seeded by its index).
fn entry(k: usize) -> f64 {
    ((k as f64 + 1.0) * 12.9898).sin() * 0.5 + ((k as f64 + 7.0) * 78.233).cos() * 0.5
}

/// 6 outputs × 6 actuators, two levels of three rows, two actuators held.
pub fn two_level_6x6() -> Case<6, 6> {
    Case {
        j: SMatrix::from_fn(|r, col| entry(r * 6 + col) + if r == col { 2.0 } else { 0.0 }),
        v: SVector::from_fn(|r, _| 2.5 * entry(100 + r)),
        bounds: Bounds::from_bounds(SVector::from_element(-0.6), SVector::from_element(0.6), Limit::Position).unwrap(),
        weights: Weights::new(SVector::from_element(1.0), SVector::from_element(1e-3)).unwrap(),
        levels: vec![Level::new([0, 1, 2]), Level::new([3, 4, 5])],
    }
}

/// A quad X (PX4 rows roll, pitch, yaw, x, y, z) with rotor 1 stuck at 0:
/// [roll, pitch] > [thrust] > [yaw, x, y].
pub fn three_level_quad() -> Case<6, 4> {
    let (l, k) = (0.25 * std::f64::consts::FRAC_1_SQRT_2, 0.016);
    Case {
        j: SMatrix::from_row_slice(&[
            -l, l, l, -l, //
            l, -l, l, -l, //
            k, k, -k, -k, //
            0.0, 0.0, 0.0, 0.0, //
            0.0, 0.0, 0.0, 0.0, //
            -1.0, -1.0, -1.0, -1.0,
        ]),
        v: SVector::from([0.05, -0.03, 0.02, 0.0, 0.0, -17.0]),
        bounds: Bounds::from_bounds(
            SVector::from([0.0; 4]),
            SVector::from([0.0, 8.0, 8.0, 8.0]),
            Limit::Position,
        )
        .unwrap(),
        weights: Weights::new(
            SVector::from([1000.0, 1000.0, 100.0, 0.0, 0.0, 100.0]),
            SVector::from_element(1e-3),
        )
        .unwrap(),
        levels: vec![Level::new([0, 1]), Level::new([5]), Level::new([2, 3, 4])],
    }
}

/// A redundant arm's velocity step: 6 outputs × 7 joints, position (scaled, direction kept) >
/// orientation.
pub fn scaled_6x7() -> Case<6, 7> {
    Case {
        j: SMatrix::from_fn(|r, col| entry(200 + r * 7 + col) + if r == col { 1.5 } else { 0.0 }),
        v: SVector::from_fn(|r, _| 3.0 * entry(300 + r)),
        bounds: Bounds::from_bounds(SVector::from_element(-0.5), SVector::from_element(0.5), Limit::Rate).unwrap(),
        weights: Weights::new(SVector::from_element(1.0), SVector::from_element(1e-3)).unwrap(),
        levels: vec![Level::scaled([0, 1, 2]), Level::new([3, 4, 5])],
    }
}

impl<const M: usize, const N: usize> Case<M, N> {
    /// Tick t of a slow trajectory through the problem: J and v drift by up to 1 % (a smooth,
    /// seeded wobble), so that consecutive ticks differ in every entry but mostly keep their
    /// working sets.
    pub fn drifted(&self, t: usize) -> (SMatrix<f64, M, N>, SVector<f64, M>) {
        let phase = 0.05 * t as f64;
        let j = SMatrix::from_fn(|r, c| self.j[(r, c)] * (1.0 + 0.01 * (phase + (r * N + c) as f64).sin()));
        let v = SVector::from_fn(|r, _| self.v[r] * (1.0 + 0.01 * (phase + 0.5 * r as f64).cos()));
        (j, v)
    }

    /// Tick t of the same trajectory with J held: only the demand moves (a multirotor, whose
    /// effectiveness is fixed while it flies, steering).
    pub fn steered(&self, t: usize) -> (SMatrix<f64, M, N>, SVector<f64, M>) {
        (self.j, self.drifted(t).1)
    }
}
