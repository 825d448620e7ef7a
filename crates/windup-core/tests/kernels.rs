//! `DenseKernels::free_block_of`: `PlainKernels` reads the free columns of A in place, the
//! provided default gathers them first; both must write the same lower triangle of
//! A_FᵀA_F + R_F, to the bit, for any output count and free set (the in-place path has
//! compile-time sizes up to 8 outputs and 8 free columns, run-time ones beyond).
//!
//! `PlainKernels::ldlt` (compile-time sizes up to 16, run-time ones beyond; from 9 on the
//! compile-time factor updates whole columns of a local copy) must reconstruct the block, read
//! and write only its lower triangle, and refuse a block that is not positive definite.

use proptest::prelude::*;
use windup_core::{DenseKernels, PlainKernels};

/// Kernels that keep the trait's provided `free_block_of` (gather, then `free_block`).
#[derive(Debug)]
struct Gathering;

impl DenseKernels for Gathering {
    fn free_block(&mut self, a_free: &[f64], m: usize, k: usize, r_free: &[f64], l: &mut [f64], ld: usize) {
        PlainKernels.free_block(a_free, m, k, r_free, l, ld);
    }

    fn ldlt(&mut self, l: &mut [f64], ld: usize, k: usize, inv_d: &mut [f64]) -> bool {
        PlainKernels.ldlt(l, ld, k, inv_d)
    }
}

/// (m, n, A column-major, r, mask of free actuators).
fn problem() -> impl Strategy<Value = (usize, usize, Vec<f64>, Vec<f64>, Vec<bool>)> {
    (1usize..=12, 1usize..=12).prop_flat_map(|(m, n)| {
        (
            Just(m),
            Just(n),
            proptest::collection::vec(-4.0f64..4.0, m * n),
            proptest::collection::vec(0.001f64..1.0, n),
            proptest::collection::vec(any::<bool>(), n),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn in_place_free_block_equals_the_gathered_one((m, n, a, r, mask) in problem()) {
        let free: Vec<usize> = (0..n).filter(|&i| mask[i]).collect();
        let k = free.len();
        let (mut l_in_place, mut l_gathered) = (vec![f64::NAN; n * n], vec![f64::NAN; n * n]);
        let (mut a_scratch, mut r_scratch) = (vec![0.0; m * n], vec![0.0; n]);
        PlainKernels.free_block_of(&a, m, &free, &r, (&mut a_scratch, &mut r_scratch), &mut l_in_place, n);
        Gathering.free_block_of(&a, m, &free, &r, (&mut a_scratch, &mut r_scratch), &mut l_gathered, n);
        for c in 0..k {
            for row in c..k {
                let (x, y) = (l_in_place[row + c * n], l_gathered[row + c * n]);
                prop_assert_eq!(x.to_bits(), y.to_bits(), "entry ({}, {}) of {} × {}: {} vs {}", row, c, k, k, x, y);
                // And it is the entry itself: a_iᵀa_j (+ r_i on the diagonal).
                let (i, j) = (free[row], free[c]);
                let mut want: f64 = (0..m).map(|t| a[t + i * m] * a[t + j * m]).sum();
                if row == c {
                    want += r[i];
                }
                prop_assert!((x - want).abs() <= 1e-12 * (1.0 + want.abs()), "({}, {}): {} vs {}", row, c, x, want);
            }
        }
    }
}

/// (k, ld, the lower triangle of A_FᵀA_F + r column-major in a k × k array, which pivot to
/// make negative, if any).
fn spd_block() -> impl Strategy<Value = (usize, usize, Vec<f64>, Option<usize>)> {
    (1usize..=20, 0usize..3, 1usize..=6).prop_flat_map(|(k, pad, m)| {
        (
            Just(k),
            Just(k + pad),
            proptest::collection::vec(-2.0f64..2.0, m * k),
            proptest::collection::vec(0.001f64..1.0, k),
            proptest::option::weighted(0.2, 0..k),
        )
            .prop_map(move |(k, ld, a, r, broken)| {
                let mut h = vec![0.0; k * k];
                for c in 0..k {
                    for row in 0..k {
                        h[row + c * k] = (0..m).map(|t| a[t + row * m] * a[t + c * m]).sum::<f64>();
                    }
                    h[c + c * k] += r[c];
                }
                (k, ld, h, broken)
            })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn ldlt_reconstructs_the_block_from_its_lower_triangle_alone((k, ld, mut h, broken) in spd_block()) {
        if let Some(p) = broken {
            // Below a positive semi-definite remainder's reach: no positive pivot at p.
            h[p + p * k] = -1.0 - h[p + p * k];
        }
        // The upper triangle and the padding rows hold NaN: read, they would poison the factor.
        let mut l = vec![f64::NAN; ld * k];
        for c in 0..k {
            for row in c..k {
                l[row + c * ld] = h[row + c * k];
            }
        }
        let mut inv_d = vec![0.0; k];
        let ok = PlainKernels.ldlt(&mut l, ld, k, &mut inv_d);
        if broken.is_some() {
            prop_assert!(!ok, "a block with a negative diagonal entry was factored");
            return Ok(());
        }
        prop_assert!(ok, "a positive definite {} × {} block was refused", k, k);
        for c in 0..k {
            for row in 0..ld {
                if row < c || row >= k {
                    prop_assert!(l[row + c * ld].is_nan(), "entry ({}, {}) outside the lower triangle written", row, c);
                }
            }
        }
        let scale = h.iter().fold(0.0_f64, |acc, v| acc.max(v.abs()));
        for c in 0..k {
            prop_assert_eq!(inv_d[c].to_bits(), (1.0 / l[c + c * ld]).to_bits());
            for row in c..k {
                // (L·D·Lᵀ)_{row,c} = Σ_p L_row,p · d_p · L_c,p with unit diagonal.
                let entry = |i: usize, p: usize| if i == p { 1.0 } else { l[i + p * ld] };
                let got: f64 = (0..=c).map(|p| entry(row, p) * l[p + p * ld] * entry(c, p)).sum();
                let want = h[row + c * k];
                prop_assert!((got - want).abs() <= 1e-11 * scale, "({}, {}) of {}: {} vs {}", row, c, k, got, want);
            }
        }
    }
}
