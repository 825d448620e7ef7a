//! A pseudo-inverse that is checked before it is used, and what a motor loss leaves reachable.
//!
//! nalgebra 0.35's `pseudo_inverse` returns a wrong decomposition for PX4's own test quad
//! (‖J·J⁺ − I‖ = 0.024) and nothing checks it. Here J⁺ = Jᵀ·V·Λ⁻¹·Vᵀ from the symmetric eigen
//! decomposition J·Jᵀ = V·Λ·Vᵀ (m × m, small), directions whose singular value √λ lies below
//! a floor are given up (so a near-collinear pair of rows after a motor loss cannot produce
//! huge gains), one Newton–Schulz step X ← X(2I − J·X) polishes the result, and the Penrose
//! conditions are verified before it is returned.

use nalgebra::{DMatrix, SymmetricEigen};

/// A checked pseudo-inverse.
#[derive(Debug, Clone, PartialEq)]
pub struct PseudoInverse {
    /// J⁺ (n × m).
    pub matrix: DMatrix<f64>,
    /// Singular values of J, largest first.
    pub singular_values: Vec<f64>,
    /// How many were kept (above the floor).
    pub rank: usize,
    /// Output axes (rows of J) that lie mostly in the given-up directions: unreachable, or so
    /// nearly so that reaching them would take gains above the floor's.
    pub unreachable_axes: Vec<usize>,
    /// max |J·J⁺·J − J| / max |J|: the first Penrose condition, relative.
    pub residual: f64,
}

/// Why no pseudo-inverse was returned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PinvError {
    /// J has a non-finite entry.
    #[error("effectiveness has a non-finite entry at ({row}, {col})")]
    NonFinite {
        /// Row.
        row: usize,
        /// Column.
        col: usize,
    },
    /// The result failed its Penrose check (round-off beyond repair).
    #[error("pseudo-inverse check failed: relative residual {residual:e}")]
    Inaccurate {
        /// max |J·J⁺·J − J| / max |J|.
        residual: f64,
    },
}

/// J⁺ of `j` (m × n), giving up directions whose singular value is below `floor` (output units
/// per actuator unit; also never below 3·10⁻⁶ of the largest, what the Gram matrix resolves).
/// See the [module docs](self).
pub fn pseudo_inverse(j: &DMatrix<f64>, floor: f64) -> Result<PseudoInverse, PinvError> {
    if let Some(k) = j.iter().position(|v| !v.is_finite()) {
        return Err(PinvError::NonFinite {
            row: k % j.nrows(),
            col: k / j.nrows(),
        });
    }
    let m = j.nrows();
    let gram = j * j.transpose();
    let eig = SymmetricEigen::new(gram);
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let singular_values: Vec<f64> = order.iter().map(|&k| eig.eigenvalues[k].max(0.0).sqrt()).collect();
    let largest = singular_values.first().copied().unwrap_or(0.0);
    // The Gram matrix's eigenvalues carry round-off of about ε·λ_max, so singular values below
    // about √ε·σ_max are not resolved from it: a rank-deficient J would otherwise get 1/λ of
    // noise as a gain. Directions below 3·10⁻⁶·σ_max are given up.
    let cut = floor.max(3e-6 * largest);
    let rank = singular_values.iter().filter(|&&s| s > cut && s > 0.0).count();
    // Λ⁺ on the kept directions, 0 elsewhere.
    let mut middle = DMatrix::<f64>::zeros(m, m);
    let mut dropped = DMatrix::<f64>::zeros(m, m);
    for (rank_k, &k) in order.iter().enumerate() {
        let v = eig.eigenvectors.column(k);
        if rank_k < rank {
            middle += v * v.transpose() / eig.eigenvalues[k];
        } else {
            dropped += v * v.transpose();
        }
    }
    let mut x = j.transpose() * middle;
    // Newton–Schulz: X ← X(2I − J·X) squares the residual of J·X ≈ I on the kept directions.
    // It keeps X's range and co-range, so a rank-deficient J's given-up directions stay given
    // up; without it a kept σ far below σ_max (its eigenvector from the Gram matrix only to
    // about ε·σ_max²/σ²) fails the Penrose check.
    let jx = j * &x;
    let two_minus = DMatrix::<f64>::identity(m, m) * 2.0 - jx;
    x = &x * two_minus;
    let jmax = j.amax().max(f64::MIN_POSITIVE);
    let kept = j - &dropped * j;
    let residual = (j * &x * j - &kept).amax() / jmax;
    if residual.is_nan() || residual > 1e-9 {
        return Err(PinvError::Inaccurate { residual });
    }
    let unreachable_axes = (0..m).filter(|&r| dropped[(r, r)] > 0.5).collect();
    Ok(PseudoInverse {
        matrix: x,
        singular_values,
        rank,
        unreachable_axes,
        residual,
    })
}

/// The spectral norm ‖A‖₂ (largest singular value), from the eigenvalues of AᵀA or AAᵀ,
/// whichever is smaller: the gain of a mixing matrix.
pub fn spectral_norm(a: &DMatrix<f64>) -> f64 {
    let g = if a.nrows() <= a.ncols() {
        a * a.transpose()
    } else {
        a.transpose() * a
    };
    SymmetricEigen::new(g)
        .eigenvalues
        .iter()
        .fold(0.0_f64, |acc, &v| acc.max(v))
        .sqrt()
}

/// What a motor loss leaves: the effectiveness with the dead rotors' columns removed, analysed
/// against the healthy vehicle.
#[derive(Debug, Clone, PartialEq)]
pub struct MotorLoss {
    /// Directions kept (rank of the mix after the loss).
    pub rank: usize,
    /// Output axes given up (see [`PseudoInverse::unreachable_axes`]).
    pub unreachable_axes: Vec<usize>,
    /// ‖J⁺‖₂ after the loss over ‖J⁺‖₂ of the healthy vehicle: the gain growth, at most 10 by
    /// construction of the floor.
    pub gain_ratio: f64,
}

impl MotorLoss {
    /// Analyse the loss of the rotors `dead` (0-based columns) from `healthy`, giving up the
    /// directions left with a singular value below a tenth of the healthy vehicle's smallest.
    pub fn analyse(healthy: &DMatrix<f64>, dead: &[usize]) -> Result<Self, PinvError> {
        let before = pseudo_inverse(healthy, 0.0)?;
        let smallest = before.singular_values[..before.rank].last().copied().unwrap_or(0.0);
        let mut j = healthy.clone();
        for &k in dead {
            if k < j.ncols() {
                j.column_mut(k).fill(0.0);
            }
        }
        let after = pseudo_inverse(&j, 0.1 * smallest)?;
        Ok(Self {
            rank: after.rank,
            gain_ratio: spectral_norm(&after.matrix) / spectral_norm(&before.matrix).max(f64::MIN_POSITIVE),
            unreachable_axes: after.unreachable_axes,
        })
    }
}
