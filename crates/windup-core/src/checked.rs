//! Access without panics, for the code a tick runs.
//!
//! The indices a tick uses (actuators of a working or free set, positions in a factor, rows of
//! a level) are in range by construction, but the compiler cannot see that, and each `x[i]` it
//! cannot prove links a bounds-check panic. The tick's code therefore reads through `get`,
//! `first_chunk` and zipped iterators, and where an index could miss only through a bug it goes
//! on with [`out_of_range`]'s value: a debug build (the tests) stops there, a release build
//! takes the value (a zero, an empty span, a dropped write), and the allocator reports
//! [`TickError::Internal`](crate::TickError::Internal) where the code that missed returns a
//! result; elsewhere such a bug can leave that tick's answer wrong instead of panicking. Lists
//! that a tick fills have room for all they can hold from the start; the few that may lack it
//! (a cloned report, one built without room for its outputs) grow only through `try_reserve`.
//! So the firmware image links no panic at all (`scripts/firmware-check`
//! proves it by linking without a panic handler's symbol).

use alloc::vec::Vec;
use core::ops::Range;
use core::slice::SliceIndex;

use crate::error::{SetupError, TickError};
use crate::fallible::try_with_capacity;

/// What the code goes on with when an index misses its slice, which its invariants rule out: a
/// debug build stops, a release build takes `value` instead of linking a panic.
#[inline(always)]
pub(crate) fn out_of_range<R>(value: R) -> R {
    debug_assert!(false, "an index past the end of a workspace slice");
    value
}

/// Column `j` of the column-major matrix `a` with `m` rows (exactly `m` entries), or `None` past
/// its end.
#[inline(always)]
pub(crate) fn column<T>(a: &[T], j: usize, m: usize) -> Option<&[T]> {
    a.get(j * m..).and_then(|c| c.get(..m))
}

/// Column `j` of `a` as [`column`] does, mutable.
#[inline(always)]
pub(crate) fn column_mut<T>(a: &mut [T], j: usize, m: usize) -> Option<&mut [T]> {
    a.get_mut(j * m..).and_then(|c| c.get_mut(..m))
}

/// Push `x` onto a list built with room for all it can hold: never grows, so no allocation
/// (nor its failure's panic) is linked into a tick. (A list a clone must keep whole is a
/// [`Room`]; [`push_or_grow`] is for one a caller may clone as a plain `Vec`.)
#[inline(always)]
pub(crate) fn push_within<T>(list: &mut Vec<T>, x: T) {
    if list.len() < list.capacity() {
        list.push(x);
    } else {
        out_of_range(());
    }
}

/// [`push_within`] for a list a caller may have cloned (a public `Vec` of a report: a cloned
/// `Vec` keeps only its length): without room it grows through `try_reserve`, never through
/// the infallible growth, and [`TickError::OutOfMemory`] if even that fails.
#[inline(always)]
pub(crate) fn push_or_grow<T>(list: &mut Vec<T>, x: T) -> Result<(), TickError> {
    if list.len() == list.capacity() {
        grow(list)?;
    }
    push_within(list, x);
    Ok(())
}

/// Room for one more entry, through `try_reserve`.
#[cold]
#[inline(never)]
fn grow<T>(list: &mut Vec<T>) -> Result<(), TickError> {
    reserve(list, 1)
}

/// A list with room reserved for all it can hold, which a clone keeps (a cloned `Vec` keeps
/// only its length), so that [`push_within`] on a cloned allocator's lists still finds room.
#[derive(Debug, Default)]
pub(crate) struct Room<T>(Vec<T>);

impl<T> Room<T> {
    /// An empty list with room for `capacity` entries, through [`crate::fallible`].
    pub(crate) fn try_new(capacity: usize) -> Result<Self, SetupError> {
        Ok(Self(try_with_capacity(capacity)?))
    }
}

impl<T: Clone> Clone for Room<T> {
    fn clone(&self) -> Self {
        let mut v = Vec::with_capacity(self.0.capacity());
        v.extend_from_slice(&self.0);
        Self(v)
    }
}

impl<'a, T> IntoIterator for &'a Room<T> {
    type Item = &'a T;
    type IntoIter = core::slice::Iter<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter()
    }
}

impl<T> core::ops::Deref for Room<T> {
    type Target = Vec<T>;
    fn deref(&self) -> &Vec<T> {
        &self.0
    }
}

impl<T> core::ops::DerefMut for Room<T> {
    fn deref_mut(&mut self) -> &mut Vec<T> {
        &mut self.0
    }
}

/// `list.resize(len, value)`, growing the list through `try_reserve` when it has no room
/// (the first tick of an [`Allocation`](crate::Allocation) built without room for its outputs):
/// [`TickError::OutOfMemory`] if the allocator has none, not the infallible growth's panic.
#[inline(always)]
pub(crate) fn try_resize<T: Clone>(list: &mut Vec<T>, len: usize, value: T) -> Result<(), TickError> {
    reserve(list, len.saturating_sub(list.len()))?;
    // Entry by entry within the room: `Vec::resize`, where the compiler keeps it out of line,
    // links its infallible growth.
    list.truncate(len);
    while list.len() < len {
        push_within(list, value.clone());
    }
    Ok(())
}

/// `src`'s entries appended to `list`, growing as [`try_resize`] does.
#[inline(always)]
pub(crate) fn try_extend<T>(list: &mut Vec<T>, src: impl ExactSizeIterator<Item = T>) -> Result<(), TickError> {
    reserve(list, src.len())?;
    for x in src {
        push_within(list, x);
    }
    Ok(())
}

/// Room for `more` entries past the list's length.
#[inline(always)]
fn reserve<T>(list: &mut Vec<T>, more: usize) -> Result<(), TickError> {
    if more <= list.capacity() - list.len() {
        return Ok(());
    }
    list.try_reserve(more).map_err(|_| TickError::OutOfMemory {
        bytes: more.saturating_mul(core::mem::size_of::<T>()),
    })
}

/// `s.copy_within(src, dest)`, checked first.
#[inline(always)]
pub(crate) fn move_within<T: Copy>(s: &mut [T], src: Range<usize>, dest: usize) {
    if src.start <= src.end && src.end <= s.len() && dest <= s.len() - (src.end - src.start) {
        s.copy_within(src, dest);
    } else {
        out_of_range(());
    }
}

/// `list.remove(p)`, checked first (`Vec::remove`'s own check stays linked even behind one).
#[inline(always)]
pub(crate) fn remove_at<T: Copy>(list: &mut Vec<T>, p: usize) {
    let len = list.len();
    if p < len {
        move_within(list, p + 1..len, p);
        list.truncate(len - 1);
    } else {
        out_of_range(());
    }
}

/// `src` into the front of `dst` (as long as `src`, by the callers' sizes).
#[inline(always)]
pub(crate) fn copy_prefix<T: Copy>(dst: &mut [T], src: &[T]) {
    match dst.get_mut(..src.len()) {
        Some(dst) => dst.copy_from_slice(src),
        None => out_of_range(()),
    }
}

/// Slices read and written through `get`, for index arithmetic the compiler cannot follow (the
/// prioritised allocator's decomposition): a miss, which the callers' sizes rule out, reads
/// `T::default()` or an empty span and drops a write, through [`out_of_range`].
pub(crate) trait Span<T> {
    /// Entry i.
    fn at(&self, i: usize) -> T;
    /// Entries `r`.
    fn span<I: SliceIndex<[T], Output = [T]>>(&self, r: I) -> &[T];
    /// Entries `r`, mutable.
    fn span_mut<I: SliceIndex<[T], Output = [T]>>(&mut self, r: I) -> &mut [T];
    /// Entry i becomes `value`.
    fn put(&mut self, i: usize, value: T);
    /// Entries a and b change places.
    fn exchange(&mut self, a: usize, b: usize);
}

impl<T: Copy + Default> Span<T> for [T] {
    #[inline(always)]
    fn at(&self, i: usize) -> T {
        self.get(i).copied().unwrap_or_else(|| out_of_range(T::default()))
    }

    #[inline(always)]
    fn span<I: SliceIndex<[T], Output = [T]>>(&self, r: I) -> &[T] {
        // (The stand-in is an empty part of the same slice, so the compiler still knows what
        // the span may alias.)
        self.get(r).unwrap_or_else(|| out_of_range(&self[..0]))
    }

    #[inline(always)]
    fn span_mut<I: SliceIndex<[T], Output = [T]>>(&mut self, r: I) -> &mut [T] {
        self.get_mut(r).unwrap_or_else(|| out_of_range(&mut []))
    }

    #[inline(always)]
    fn put(&mut self, i: usize, value: T) {
        match self.get_mut(i) {
            Some(x) => *x = value,
            None => out_of_range(()),
        }
    }

    #[inline(always)]
    fn exchange(&mut self, a: usize, b: usize) {
        if a < self.len() && b < self.len() {
            self.swap(a, b);
        } else {
            out_of_range(());
        }
    }
}
