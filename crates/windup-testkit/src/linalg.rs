//! An accurate SVD for the tests' oracles, from faer: nalgebra 0.35's SVD loses the accuracy of
//! small singular values and of the vectors that go with them when it computes U and V
//! (dimforge/nalgebra#1172): on a 4 × 4 level of condition 4e4 its solve left a residual of
//! 1.8e-4, enough to flip the sign of a price the checker computes.

use faer::Mat;
use nalgebra::{DMatrix, DVector};

/// The full SVD A = U·diag(s)·Vᵀ: U (m × m), s (min(m, n), non-increasing), V (n × n).
pub fn svd(a: &DMatrix<f64>) -> (DMatrix<f64>, Vec<f64>, DMatrix<f64>) {
    let (m, n) = a.shape();
    if m == 0 || n == 0 {
        return (DMatrix::identity(m, m), Vec::new(), DMatrix::identity(n, n));
    }
    let f = Mat::from_fn(m, n, |i, j| a[(i, j)]);
    let d = f.svd().expect("faer's SVD converges");
    let u = DMatrix::from_fn(m, m, |i, j| d.U()[(i, j)]);
    let v = DMatrix::from_fn(n, n, |i, j| d.V()[(i, j)]);
    let s = (0..m.min(n)).map(|i| d.S()[i]).collect();
    (u, s, v)
}

/// The singular values of A, non-increasing (empty for an empty matrix).
pub fn singular_values(a: &DMatrix<f64>) -> Vec<f64> {
    let (m, n) = a.shape();
    if m == 0 || n == 0 {
        return Vec::new();
    }
    Mat::from_fn(m, n, |i, j| a[(i, j)])
        .singular_values()
        .expect("faer's SVD converges")
}

/// The number of singular values above `relative` times the largest.
pub fn rank(a: &DMatrix<f64>, relative: f64) -> usize {
    let s = singular_values(a);
    let largest = s.first().copied().unwrap_or(0.0);
    s.iter().filter(|&&x| x > relative * largest && x > 0.0).count()
}

/// An orthonormal basis (columns, n × d) of the null space of A (m × n): the right singular
/// vectors of singular value at most `relative` times the largest, and all of them when A is 0.
pub fn null_space(a: &DMatrix<f64>, relative: f64) -> DMatrix<f64> {
    let n = a.ncols();
    let (_, s, v) = svd(a);
    let largest = s.first().copied().unwrap_or(0.0);
    let kept: Vec<usize> = (0..n)
        .filter(|&i| i >= s.len() || largest == 0.0 || s[i] <= relative * largest)
        .collect();
    DMatrix::from_fn(n, kept.len(), |r, c| v[(r, kept[c])])
}

/// The minimum-norm least-squares solution of A·x ≈ b, singular values at most `relative` times
/// the largest dropped, with two steps of iterative refinement.
pub fn min_norm_solve(a: &DMatrix<f64>, b: &DVector<f64>, relative: f64) -> DVector<f64> {
    let (u, s, v) = svd(a);
    let largest = s.first().copied().unwrap_or(0.0);
    let apply = |rhs: &DVector<f64>| {
        let mut x = DVector::zeros(a.ncols());
        for (i, &si) in s.iter().enumerate() {
            if si > relative * largest && si > 0.0 {
                let coefficient = u.column(i).dot(rhs) / si;
                x.axpy(coefficient, &v.column(i), 1.0);
            }
        }
        x
    };
    let mut x = apply(b);
    for _ in 0..2 {
        let correction = apply(&(b - a * &x));
        x += correction;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The level of the trajectory draw (7, 9, 2, 2162712025692111511) at tick 1 on its free
    /// variables, scaled as the checker stacks it: nalgebra's SVD solve of its transpose left a
    /// residual of 1.8e-4.
    #[test]
    fn solves_the_level_nalgebra_got_wrong() {
        let e = DMatrix::from_column_slice(
            4,
            4,
            &[
                0.05514637249726734,
                0.03652622467100633,
                -0.016855514667628958,
                0.0521534911005681,
                -0.10691279101765207,
                -0.06677278774953359,
                0.031381062650812905,
                -0.0995634068734522,
                -0.22744445916642778,
                -0.15014277055192757,
                0.06920114611488158,
                -0.21494445206568139,
                -0.26051353480248834,
                0.8264814487853815,
                0.09101202254522661,
                -0.045355449876761454,
            ],
        );
        let g = DVector::from_vec(vec![0.0, 0.0, 0.0, 0.9999989955559736]);
        let mu = min_norm_solve(&e.transpose(), &g, 1e-12);
        assert!((e.transpose() * &mu - &g).norm() < 1e-12);
        let s = singular_values(&e);
        assert!((s[3] - 2.4017e-5).abs() < 1e-8, "{s:?}");
    }
}
