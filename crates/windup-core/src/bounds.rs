//! The admissible box `lower <= u <= upper` of one tick, with the reason for each side.

use alloc::vec::Vec;
use nalgebra::{allocator::Allocator, DefaultAllocator, Dim, Dyn, OVector};

use crate::error::{Quantity, SetupError, TickError};
use crate::fallible::{try_dvector, try_with_capacity};
use crate::real::Real;

/// Why a side of an actuator's box is where it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[non_exhaustive]
pub enum Limit {
    /// No limit applies (the side is infinite).
    #[default]
    None,
    /// Position range (e.g. Table I's joint range).
    Position,
    /// Rate limit: previous command ± rate·dt.
    Rate,
    /// Acceleration limit using the current velocity.
    Acceleration,
    /// The actuator has failed and holds its value.
    Frozen,
    /// A keep-out region turned into a bound.
    Obstacle,
    /// A user-defined limiter; the number is the user's own tag.
    Custom(u16),
}

impl Limit {
    /// Which side wins when two limits leave an empty box (higher wins): a frozen actuator
    /// cannot move whatever is asked (5); the position range is the mechanism's hard stop (4);
    /// rate and acceleration limits are the actuator's physics (3); an obstacle bound is a task
    /// keep-out derived from a linearisation (1); custom and none lose (0).
    pub fn priority(self) -> u8 {
        match self {
            Limit::Frozen => 5,
            Limit::Position => 4,
            Limit::Rate | Limit::Acceleration => 3,
            Limit::Obstacle => 1,
            Limit::Custom(_) | Limit::None => 0,
        }
    }

    /// Short lower-case name used in CSV and JSON output (`position`, `rate`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Limit::None => "none",
            Limit::Position => "position",
            Limit::Rate => "rate",
            Limit::Acceleration => "acceleration",
            Limit::Frozen => "frozen",
            Limit::Obstacle => "obstacle",
            Limit::Custom(_) => "custom",
        }
    }
}

/// Which side of its box an actuator is held at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// Held at the lower bound.
    Lower,
    /// Held at the upper bound.
    Upper,
}

/// Two limits that left an actuator's box empty this tick, and how it was resolved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conflict<T: Real = f64> {
    /// 0-based actuator index.
    pub actuator: usize,
    /// The lower bound asked for (actuator units).
    pub lower: T,
    /// The upper bound asked for (actuator units), below `lower`.
    pub upper: T,
    /// The limit that set the lower bound.
    pub lower_limit: Limit,
    /// The limit that set the upper bound.
    pub upper_limit: Limit,
    /// The limit kept (higher [`Limit::priority`]; the upper side on a tie): the box collapses to
    /// its value.
    pub kept: Limit,
}

/// The admissible box of one tick: `lower[i] <= u[i] <= upper[i]`, in the actuators' own units.
///
/// Limiters build it by intersection ([`Bounds::tighten_lower`], [`Bounds::tighten_upper`]),
/// starting from [`Bounds::unbounded`] or [`Bounds::reset`].
#[derive(Debug, PartialEq)]
pub struct Bounds<N: Dim, T: Real = f64>
where
    DefaultAllocator: Allocator<N>,
{
    /// Lower bound per actuator (actuator units; `-inf` when unbounded).
    pub lower: OVector<T, N>,
    /// Upper bound per actuator (actuator units; `+inf` when unbounded).
    pub upper: OVector<T, N>,
    /// Which limit set each lower bound.
    pub lower_limit: OVector<Limit, N>,
    /// Which limit set each upper bound.
    pub upper_limit: OVector<Limit, N>,
    /// Conflicts resolved by [`Bounds::resolve_conflicts`] this tick (capacity n, no allocation).
    pub conflicts: Vec<Conflict<T>>,
}

/// A clone keeps room for n conflicts, so a cloned box records them without allocating (a
/// derived clone would copy only the conflicts present, with no spare capacity).
impl<N: Dim, T: Real> Clone for Bounds<N, T>
where
    DefaultAllocator: Allocator<N>,
{
    fn clone(&self) -> Self {
        let mut conflicts = Vec::with_capacity(self.conflicts.capacity().max(self.len()));
        conflicts.extend_from_slice(&self.conflicts);
        Self {
            lower: self.lower.clone(),
            upper: self.upper.clone(),
            lower_limit: self.lower_limit.clone(),
            upper_limit: self.upper_limit.clone(),
            conflicts,
        }
    }
}

impl<T: Real> Bounds<Dyn, T> {
    /// [`Bounds::unbounded`] through [`crate::fallible`]: a full allocator is
    /// [`SetupError::OutOfMemory`], not an abort.
    pub fn try_unbounded(n: usize) -> Result<Self, SetupError> {
        Ok(Self {
            lower: try_dvector(n, T::NEG_INFINITY)?,
            upper: try_dvector(n, T::INFINITY)?,
            lower_limit: try_dvector(n, Limit::None)?,
            upper_limit: try_dvector(n, Limit::None)?,
            conflicts: try_with_capacity(n)?,
        })
    }
}

impl<N: Dim, T: Real> Bounds<N, T>
where
    DefaultAllocator: Allocator<N>,
{
    /// A box with every side infinite, for `n` actuators (`n` is `Const::<K>` or `Dyn(k)`).
    pub fn unbounded(n: N) -> Self {
        Self {
            lower: OVector::from_element_generic(n, nalgebra::U1, T::NEG_INFINITY),
            upper: OVector::from_element_generic(n, nalgebra::U1, T::INFINITY),
            lower_limit: OVector::from_element_generic(n, nalgebra::U1, Limit::None),
            upper_limit: OVector::from_element_generic(n, nalgebra::U1, Limit::None),
            conflicts: Vec::with_capacity(n.value()),
        }
    }

    /// A box from explicit bounds; every side is tagged with `limit`. The two vectors must have
    /// the same length (only possible to get wrong with `Dyn` sizes).
    pub fn from_bounds(lower: OVector<T, N>, upper: OVector<T, N>, limit: Limit) -> Result<Self, SetupError> {
        if lower.len() != upper.len() {
            return Err(SetupError::DimensionMismatch {
                what: "upper bounds",
                expected: lower.len(),
                found: upper.len(),
            });
        }
        let (n, _) = lower.shape_generic();
        let mut b = Self::unbounded(n);
        for i in 0..lower.len() {
            b.tighten_lower(i, lower[i], limit);
            b.tighten_upper(i, upper[i], limit);
        }
        Ok(b)
    }

    /// Number of actuators.
    pub fn len(&self) -> usize {
        self.lower.len()
    }

    /// True when there are no actuators.
    pub fn is_empty(&self) -> bool {
        self.lower.is_empty()
    }

    /// Make this box a copy of `other` (same size), keeping the storage (no allocation).
    pub fn copy_from(&mut self, other: &Self) {
        self.lower.copy_from(&other.lower);
        self.upper.copy_from(&other.upper);
        self.lower_limit.copy_from(&other.lower_limit);
        self.upper_limit.copy_from(&other.upper_limit);
        self.conflicts.clear();
        let room = self.conflicts.capacity().min(other.conflicts.len());
        self.conflicts.extend_from_slice(&other.conflicts[..room]);
    }

    /// Make every side infinite again, keeping the storage (no allocation).
    pub fn reset(&mut self) {
        self.lower.fill(T::NEG_INFINITY);
        self.upper.fill(T::INFINITY);
        self.lower_limit.fill(Limit::None);
        self.upper_limit.fill(Limit::None);
        self.conflicts.clear();
    }

    /// Make every box non-empty by the documented rule, recording each conflict: where
    /// lower > upper, the side whose limit has the higher [`Limit::priority`] is kept (the upper
    /// side on a tie) and the box collapses to that value. Hard limits (frozen, position, rate)
    /// therefore always hold against an obstacle bound; a frozen actuator stays where it is.
    /// Call it after all limiters have tightened; returns the number of conflicts.
    pub fn resolve_conflicts(&mut self) -> usize {
        // Slices, zipped: nalgebra's indexing would link a bounds-check panic into a tick.
        let values = self.lower.as_mut_slice().iter_mut().zip(self.upper.as_mut_slice());
        let limits = self
            .lower_limit
            .as_mut_slice()
            .iter_mut()
            .zip(self.upper_limit.as_mut_slice());
        for (i, ((lower, upper), (lower_limit, upper_limit))) in values.zip(limits).enumerate() {
            let (lo, hi) = (*lower, *upper);
            if lo > hi {
                let (ll, ul) = (*lower_limit, *upper_limit);
                let keep_lower = ll.priority() > ul.priority();
                let (v, kept) = if keep_lower { (lo, ll) } else { (hi, ul) };
                (*lower, *upper, *lower_limit, *upper_limit) = (v, v, kept, kept);
                if self.conflicts.len() < self.conflicts.capacity() {
                    self.conflicts.push(Conflict {
                        actuator: i,
                        lower: lo,
                        upper: hi,
                        lower_limit: ll,
                        upper_limit: ul,
                        kept,
                    });
                }
            }
        }
        self.conflicts.len()
    }

    /// Raise the lower bound of actuator `i` to `value` if that is tighter, recording `limit`.
    pub fn tighten_lower(&mut self, i: usize, value: T, limit: Limit) {
        if value > self.lower[i] {
            self.lower[i] = value;
            self.lower_limit[i] = limit;
        }
    }

    /// Lower the upper bound of actuator `i` to `value` if that is tighter, recording `limit`.
    pub fn tighten_upper(&mut self, i: usize, value: T, limit: Limit) {
        if value < self.upper[i] {
            self.upper[i] = value;
            self.upper_limit[i] = limit;
        }
    }

    /// Tighten actuator `i` to [`lower`, `upper`] (each side only if tighter), recording `limit`.
    pub fn tighten_to(&mut self, i: usize, lower: T, upper: T, limit: Limit) {
        self.tighten_lower(i, lower, limit);
        self.tighten_upper(i, upper, limit);
    }

    /// Set both sides of actuator `i` to `value` (a frozen actuator), recording `limit`.
    pub fn pin(&mut self, i: usize, value: T, limit: Limit) {
        self.lower[i] = value;
        self.upper[i] = value;
        self.lower_limit[i] = limit;
        self.upper_limit[i] = limit;
    }

    /// The value and the limit of side `side` of actuator `i`'s box. Panics unless `i` < n
    /// ([`Bounds::get_side`] does not).
    pub fn side(&self, i: usize, side: Side) -> (T, Limit) {
        match side {
            Side::Upper => (self.upper.as_slice()[i], self.upper_limit.as_slice()[i]),
            Side::Lower => (self.lower.as_slice()[i], self.lower_limit.as_slice()[i]),
        }
    }

    /// [`Bounds::side`], or `None` when `i` is not an actuator.
    pub fn get_side(&self, i: usize, side: Side) -> Option<(T, Limit)> {
        let (values, limits) = match side {
            Side::Upper => (&self.upper, &self.upper_limit),
            Side::Lower => (&self.lower, &self.lower_limit),
        };
        Some((*values.as_slice().get(i)?, *limits.as_slice().get(i)?))
    }

    /// Check that no side is NaN, that `lower <= upper` and that no side is `+inf` below or `-inf` above.
    pub fn validate(&self) -> Result<(), TickError> {
        // Fast path: every lower ≤ upper, no NaN (NaN fails `<=`), no +inf below or −inf above.
        // On slices: nalgebra's strided iterators cost several times more per entry.
        let ok = self
            .lower
            .as_slice()
            .iter()
            .zip(self.upper.as_slice())
            .fold(true, |acc, (&lo, &hi)| {
                acc & (lo <= hi) & (lo != T::INFINITY) & (hi != T::NEG_INFINITY)
            });
        if ok {
            return Ok(());
        }
        for (i, (&lo, &hi)) in self.lower.as_slice().iter().zip(self.upper.as_slice()).enumerate() {
            if lo.is_nan_value() || lo == T::INFINITY {
                return Err(TickError::NonFinite {
                    quantity: Quantity::LowerBound,
                    index: i,
                    value: lo.widen(),
                });
            }
            if hi.is_nan_value() || hi == T::NEG_INFINITY {
                return Err(TickError::NonFinite {
                    quantity: Quantity::UpperBound,
                    index: i,
                    value: hi.widen(),
                });
            }
            if lo > hi {
                return Err(TickError::EmptyBox {
                    actuator: i,
                    lower: lo.widen(),
                    upper: hi.widen(),
                });
            }
        }
        Ok(())
    }

    /// Whether `u` lies in the box, each side widened by `tolerance` (actuator units).
    pub fn contains(&self, u: &OVector<T, N>, tolerance: T) -> bool {
        u.iter()
            .zip(self.lower.iter().zip(self.upper.iter()))
            .all(|(&x, (&lo, &hi))| x >= lo - tolerance && x <= hi + tolerance)
    }

    /// Write `clamp(q, lower, upper)` into `out` (plain clipping); returns the largest distance
    /// any entry moved (actuator units).
    #[inline]
    pub fn clamp_into(&self, q: &OVector<T, N>, out: &mut OVector<T, N>) -> T {
        self.clamp_into_slice(q.as_slice(), out.as_mut_slice())
    }

    /// [`Bounds::clamp_into`] on slices of the same length.
    #[inline]
    pub fn clamp_into_slice(&self, q: &[T], out: &mut [T]) -> T {
        let mut moved = T::ZERO;
        let bounds = self.lower.as_slice().iter().zip(self.upper.as_slice());
        for ((o, &x), (&lo, &hi)) in out.iter_mut().zip(q).zip(bounds) {
            *o = clamp(x, lo, hi);
            moved = moved.max((*o - x).abs());
        }
        moved
    }

    /// Clamp `u` into the box in place; returns the actuator that moved farthest and its move
    /// (actuator units; (0, 0) when `u` was inside; an infinite move for an infinite entry).
    /// At the first NaN entry it stops and returns that entry's index and NaN, `u` then being
    /// partly clamped: the caller's finiteness check and its clamp are one pass.
    pub fn clamp_in_place_worst(&self, u: &mut [T]) -> (usize, T) {
        let mut worst = (0, T::ZERO);
        let bounds = self.lower.as_slice().iter().zip(self.upper.as_slice());
        for (i, (x, (&lo, &hi))) in u.iter_mut().zip(bounds).enumerate() {
            let c = clamp(*x, lo, hi);
            let moved = (c - *x).abs();
            if moved > worst.1 {
                worst = (i, moved);
            } else if moved.is_nan_value() {
                return (i, T::NAN);
            }
            *x = c;
        }
        worst
    }

    /// Clamp `u` into the box in place; returns the largest distance any entry moved.
    pub fn clamp_in_place(&self, u: &mut [T]) -> T {
        let mut moved = T::ZERO;
        let bounds = self.lower.as_slice().iter().zip(self.upper.as_slice());
        for (x, (&lo, &hi)) in u.iter_mut().zip(bounds) {
            let c = clamp(*x, lo, hi);
            moved = moved.max((c - *x).abs());
            *x = c;
        }
        moved
    }

    /// Signed distance of `x` outside actuator `i`'s box: positive above `upper`, negative below
    /// `lower`, zero inside.
    pub fn excess(&self, i: usize, x: T) -> T {
        if x > self.upper[i] {
            x - self.upper[i]
        } else if x < self.lower[i] {
            x - self.lower[i]
        } else {
            T::ZERO
        }
    }
}

/// x clamped into [lo, hi] by two comparisons: one instruction each on x86 (`f64::max` and
/// `f64::min` also order NaN, at several), and unlike `f64::clamp` it never panics, even on an
/// unvalidated box. A NaN x stays NaN, as with `f64::clamp`.
#[inline(always)]
fn clamp<T: Real>(x: T, lo: T, hi: T) -> T {
    if x < lo {
        lo
    } else if x > hi {
        hi
    } else {
        x
    }
}
