//! The scalar the single-level allocators compute in: `f64` by default, `f32` for flight
//! controllers whose FPU is single precision (Cortex-M4F, M7 without its double unit), where
//! `f64` runs in software.
//!
//! The same code serves both; only the constants below differ, and every tolerance is derived
//! from the type's machine epsilon ε ([`Real::KKT_TOLERANCE`], [`Real::BOUNDARY_TOLERANCE`]).

use core::fmt::{Debug, Display};
use core::iter::Sum;

use nalgebra::RealField;

/// A floating-point type the allocators are generic over (`f32` or `f64`).
pub trait Real: RealField + Copy + Sum + Debug + Display + Default + Send + Sync + 'static {
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// ½.
    const HALF: Self;
    /// +∞.
    const INFINITY: Self;
    /// −∞.
    const NEG_INFINITY: Self;
    /// NaN.
    const NAN: Self;
    /// The machine epsilon ε: the gap between 1 and the next number.
    const EPSILON: Self;
    /// The smallest positive normal number.
    const MIN_POSITIVE: Self;
    /// The default multiplier tolerance of the exact allocator's optimality test, relative to
    /// the problem's scale: 8 ε, 1.8e-15 in `f64` and 9.5e-7 in `f32`.
    ///
    /// Why 8 ε: the test compares each held bound's price with −tolerance × (max|b| + max H_ii ·
    /// max|u|), an upper bound of the terms the price is computed from, whose round-off is a
    /// few ε of that scale; 8 ε is that noise floor with a margin, so a bound priced between
    /// −8 ε and 0 of the scale is zero to working precision and is not released to chase
    /// round-off. A looser test stops with bounds held whose true price is negative: with 2⁻¹⁷
    /// in `f32`, the regularisation's prices of a slew-limited hexacopter (R = 1e-3 against
    /// a scale of about 240) fell inside it, the answers drifted 1.7 N from `f64`'s along the
    /// null space of J and the warm start needed up to 12 iterations (`tests/single_precision.rs`
    /// and docs/c-abi.md).
    const KKT_TOLERANCE: Self;
    /// The default boundary tolerance (actuator units: how far outside its box a subproblem
    /// answer may lie and count as inside, which the final clamp removes): three quarters of
    /// the type's digits, 2^round(¾·log₂ε), 1.8e-12 in `f64` and 7.6e-6 in `f32`. It is
    /// absolute, so it leaves room for the round-off of commands of a few thousand units in
    /// `f64` and of tens in `f32`.
    const BOUNDARY_TOLERANCE: Self;
    /// The type's name, `"f32"` or `"f64"`.
    const NAME: &'static str;

    /// `x` rounded to this type (exact for `f64`).
    fn lit(x: f64) -> Self;

    /// This value as an `f64` (exact), for error reports and checks.
    fn widen(self) -> f64;

    /// The value's bit pattern, widened to 64 bits (equal bits, equal numbers, ±0 apart).
    fn bits(self) -> u64;

    /// Whether this value is NaN.
    fn is_nan_value(self) -> bool;

    /// Whether every value is finite, by one pass without an early exit (which vectorises): a
    /// value is finite exactly when its exponent is not all ones.
    fn all_finite(values: &[Self]) -> bool;
}

/// `Real` for `$t`, whose bits are a `$bits` with exponent mask `$exponent`: the constants come
/// from the type; the boundary tolerance `$boundary` is 2^round(¾·log₂ε), checked by a test.
macro_rules! real {
    ($t:ident, $bits:ty, $exponent:expr, $boundary:expr) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const HALF: Self = 0.5;
            const INFINITY: Self = $t::INFINITY;
            const NEG_INFINITY: Self = $t::NEG_INFINITY;
            const NAN: Self = $t::NAN;
            const EPSILON: Self = $t::EPSILON;
            const MIN_POSITIVE: Self = $t::MIN_POSITIVE;
            const KKT_TOLERANCE: Self = 8.0 * $t::EPSILON;
            const BOUNDARY_TOLERANCE: Self = $boundary;
            const NAME: &'static str = stringify!($t);

            #[inline(always)]
            fn lit(x: f64) -> Self {
                // Exact for f64; rounded to nearest for f32.
                x as $t
            }

            #[inline(always)]
            fn widen(self) -> f64 {
                f64::from(self)
            }

            #[inline(always)]
            fn bits(self) -> u64 {
                u64::from(self.to_bits())
            }

            #[inline(always)]
            fn is_nan_value(self) -> bool {
                self.is_nan()
            }

            #[inline(always)]
            fn all_finite(values: &[Self]) -> bool {
                // Folded without branches or comparisons, so that it vectorises with baseline
                // SSE2 (which has no 64-bit integer compare): adding one exponent unit to the
                // masked exponent carries into the sign bit exactly when the exponent is all
                // ones (infinity or NaN).
                const EXPONENT: $bits = $exponent;
                const UNIT: $bits = EXPONENT & EXPONENT.wrapping_neg();
                const SIGN: $bits = !(<$bits>::MAX >> 1);
                values
                    .iter()
                    .fold(0, |acc, v| acc | ((v.to_bits() & EXPONENT) + UNIT))
                    & SIGN
                    == 0
            }
        }
    };
}

real!(f64, u64, 0x7ff0_0000_0000_0000, 1.818_989_403_545_856_5e-12);
real!(f32, u32, 0x7f80_0000, 7.629_394_5e-6);

#[cfg(test)]
mod tests {
    use super::Real;

    fn agrees<T: Real + core::fmt::LowerExp>(specials: &[T]) {
        for (i, &a) in specials.iter().enumerate() {
            assert_eq!(T::all_finite(&[a]), a.is_finite(), "{a:e}");
            for &b in &specials[i..] {
                let v = [T::ONE, a, T::lit(2.0), b, T::lit(3.0)];
                assert_eq!(T::all_finite(&v), v.iter().all(|x| x.is_finite()), "{a:e} {b:e}");
            }
        }
        assert!(T::all_finite(&[]));
    }

    #[test]
    fn the_tolerances_follow_their_rules() {
        fn three_quarters<T: Real>() -> f64 {
            libm::exp2(libm::round(0.75 * libm::log2(T::EPSILON.widen())))
        }
        assert_eq!(f64::BOUNDARY_TOLERANCE, three_quarters::<f64>());
        assert_eq!(f64::from(f32::BOUNDARY_TOLERANCE), three_quarters::<f32>());
        assert_eq!(f64::KKT_TOLERANCE, 8.0 * f64::EPSILON);
        assert_eq!(f32::KKT_TOLERANCE, 8.0 * f32::EPSILON);
    }

    #[test]
    fn all_finite_agrees_with_is_finite_on_every_class_of_float() {
        agrees::<f64>(&[
            0.0,
            -0.0,
            1.0,
            -1.5,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            f64::MIN_POSITIVE / 4.0, // subnormal
            f64::from_bits(0x7fef_ffff_ffff_ffff),
            f64::from_bits(0xffef_ffff_ffff_ffff),
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            -f64::NAN,
            f64::from_bits(0x7ff0_0000_0000_0001), // signalling NaN
            f64::from_bits(0xfff8_0000_0000_0001),
        ]);
        agrees::<f32>(&[
            0.0,
            -0.0,
            1.0,
            -1.5,
            f32::MAX,
            f32::MIN,
            f32::MIN_POSITIVE,
            f32::MIN_POSITIVE / 4.0,
            f32::from_bits(0x7f7f_ffff),
            f32::from_bits(0xff7f_ffff),
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::NAN,
            f32::from_bits(0x7f80_0001),
            f32::from_bits(0xffc0_0001),
        ]);
    }
}
