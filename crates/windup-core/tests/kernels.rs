//! `DenseKernels::free_block_of`: `PlainKernels` reads the free columns of A in place, the
//! provided default gathers them first; both must write the same lower triangle of
//! A_FᵀA_F + R_F, to the bit, for any output count and free set (the in-place path has
//! compile-time sizes up to 8 outputs and 8 free columns, run-time ones beyond).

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
