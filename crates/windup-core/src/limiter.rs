//! Limiters turn an actuator's limits and the previous achieved command into this tick's
//! admissible box. Limiters compose: the box is the intersection of every limiter's box.

use crate::math::sqrt;
use alloc::{boxed::Box, format, vec::Vec};
use nalgebra::{allocator::Allocator, DefaultAllocator, Dim, OVector};

use crate::bounds::{Bounds, Limit};
use crate::error::SetupError;

/// What a limiter may look at when it sets this tick's box.
#[derive(Debug, Clone, Copy)]
pub struct TickContext<'a, N: Dim>
where
    DefaultAllocator: Allocator<N>,
{
    /// The command achieved (sent) on the previous tick, actuator units.
    pub previous: &'a OVector<f64, N>,
    /// The command rate over the previous tick, actuator units per second.
    pub previous_velocity: &'a OVector<f64, N>,
    /// Time of this tick, seconds from the start of the run.
    pub time: f64,
    /// Tick period, seconds (0.02 s at the paper's 50 Hz).
    pub dt: f64,
}

/// Turns limits into this tick's admissible box by tightening `bounds`.
///
/// Implementations must only *tighten* (call [`Bounds::tighten_lower`],
/// [`Bounds::tighten_upper`], [`Bounds::tighten_to`] or [`Bounds::pin`]) so that any set of limiters composes by intersection, in any order.
pub trait Limiter<N: Dim>
where
    DefaultAllocator: Allocator<N>,
{
    /// Tighten `bounds` with this limiter's constraints for the tick described by `ctx`.
    fn tighten(&mut self, ctx: &TickContext<'_, N>, bounds: &mut Bounds<N>);

    /// Forget any internal state (start of a new run). Stateless limiters need not override it.
    fn reset(&mut self) {}
}

impl<N: Dim, L: Limiter<N> + ?Sized> Limiter<N> for &mut L
where
    DefaultAllocator: Allocator<N>,
{
    fn tighten(&mut self, ctx: &TickContext<'_, N>, bounds: &mut Bounds<N>) {
        (**self).tighten(ctx, bounds);
    }
    fn reset(&mut self) {
        (**self).reset();
    }
}

impl<N: Dim, L: Limiter<N> + ?Sized> Limiter<N> for Box<L>
where
    DefaultAllocator: Allocator<N>,
{
    fn tighten(&mut self, ctx: &TickContext<'_, N>, bounds: &mut Bounds<N>) {
        (**self).tighten(ctx, bounds);
    }
    fn reset(&mut self) {
        (**self).reset();
    }
}

impl<N: Dim, A: Limiter<N>, B: Limiter<N>> Limiter<N> for (A, B)
where
    DefaultAllocator: Allocator<N>,
{
    fn tighten(&mut self, ctx: &TickContext<'_, N>, bounds: &mut Bounds<N>) {
        self.0.tighten(ctx, bounds);
        self.1.tighten(ctx, bounds);
    }
    fn reset(&mut self) {
        self.0.reset();
        self.1.reset();
    }
}

impl<N: Dim, L: Limiter<N>> Limiter<N> for Vec<L>
where
    DefaultAllocator: Allocator<N>,
{
    fn tighten(&mut self, ctx: &TickContext<'_, N>, bounds: &mut Bounds<N>) {
        for l in self.iter_mut() {
            l.tighten(ctx, bounds);
        }
    }
    fn reset(&mut self) {
        for l in self.iter_mut() {
            l.reset();
        }
    }
}

/// No limits at all: the ideal (unlimited) case.
#[derive(Debug, Clone, Copy, Default)]
pub struct Unlimited;

impl<N: Dim> Limiter<N> for Unlimited
where
    DefaultAllocator: Allocator<N>,
{
    fn tighten(&mut self, _ctx: &TickContext<'_, N>, _bounds: &mut Bounds<N>) {}
}

/// Refuse a position range `lower[i] <= u[i] <= upper[i]` of mismatched lengths (`what` names
/// the upper bounds in the refusal) or with an empty or NaN entry; infinite sides are allowed.
pub fn check_position_range<N: Dim>(
    what: &'static str,
    lower: &OVector<f64, N>,
    upper: &OVector<f64, N>,
) -> Result<(), SetupError>
where
    DefaultAllocator: Allocator<N>,
{
    if lower.len() != upper.len() {
        return Err(SetupError::DimensionMismatch {
            what,
            expected: lower.len(),
            found: upper.len(),
        });
    }
    for i in 0..lower.len() {
        let (lo, hi) = (lower[i], upper[i]);
        if lo.is_nan() || hi.is_nan() || lo > hi || lo == f64::INFINITY || hi == f64::NEG_INFINITY {
            return Err(SetupError::InvalidLimit {
                actuator: i,
                reason: format!("position range [{lo}, {hi}] is empty or NaN"),
            });
        }
    }
    Ok(())
}

/// A fixed position range per actuator, e.g. Table I's joint ranges (actuator units).
#[derive(Debug, Clone, PartialEq)]
pub struct PositionLimiter<N: Dim>
where
    DefaultAllocator: Allocator<N>,
{
    lower: OVector<f64, N>,
    upper: OVector<f64, N>,
}

impl<N: Dim> PositionLimiter<N>
where
    DefaultAllocator: Allocator<N>,
{
    /// A position range `lower[i] <= u[i] <= upper[i]` (actuator units). Infinite sides are allowed.
    pub fn new(lower: OVector<f64, N>, upper: OVector<f64, N>) -> Result<Self, SetupError> {
        check_position_range("position limit upper bounds", &lower, &upper)?;
        Ok(Self { lower, upper })
    }

    /// Lower ends of the ranges (actuator units).
    pub fn lower(&self) -> &OVector<f64, N> {
        &self.lower
    }

    /// Upper ends of the ranges (actuator units).
    pub fn upper(&self) -> &OVector<f64, N> {
        &self.upper
    }
}

impl<N: Dim> Limiter<N> for PositionLimiter<N>
where
    DefaultAllocator: Allocator<N>,
{
    fn tighten(&mut self, _ctx: &TickContext<'_, N>, bounds: &mut Bounds<N>) {
        // `min`: a limiter sized for other `Dyn` dimensions must not index out of range.
        for i in 0..self.lower.len().min(bounds.len()) {
            bounds.tighten_to(i, self.lower[i], self.upper[i], Limit::Position);
        }
    }
}

/// A rate limit per actuator, as in the paper: the command may change by at most `rate·dt`
/// from the previous achieved command (rate in actuator units per second).
#[derive(Debug, Clone, PartialEq)]
pub struct RateLimiter<N: Dim>
where
    DefaultAllocator: Allocator<N>,
{
    max_rate: OVector<f64, N>,
}

impl<N: Dim> RateLimiter<N>
where
    DefaultAllocator: Allocator<N>,
{
    /// Maximum rate per actuator, actuator units per second; each must be `>= 0` (may be `+inf`).
    pub fn new(max_rate: OVector<f64, N>) -> Result<Self, SetupError> {
        for (i, &r) in max_rate.iter().enumerate() {
            if r.is_nan() || r < 0.0 {
                return Err(SetupError::InvalidLimit {
                    actuator: i,
                    reason: format!("rate limit {r} must be >= 0"),
                });
            }
        }
        Ok(Self { max_rate })
    }

    /// Maximum rates, actuator units per second.
    pub fn max_rate(&self) -> &OVector<f64, N> {
        &self.max_rate
    }
}

impl<N: Dim> Limiter<N> for RateLimiter<N>
where
    DefaultAllocator: Allocator<N>,
{
    fn tighten(&mut self, ctx: &TickContext<'_, N>, bounds: &mut Bounds<N>) {
        for i in 0..self.max_rate.len().min(bounds.len()).min(ctx.previous.len()) {
            let step = self.max_rate[i] * ctx.dt;
            bounds.tighten_to(i, ctx.previous[i] - step, ctx.previous[i] + step, Limit::Rate);
        }
    }
}

/// An acceleration limit using the current velocity: the command rate may change by at most
/// `max_accel·dt` per tick, so this tick's command lies in
/// previous + (v ± max_accel·dt)·dt, v the previous tick's rate. Optionally (with a position
/// range) it also keeps the actuator able to stop before that range: |v| ≤ √(2·a·distance).
/// The paper notes such a check "would not change the Windup Feedback algorithm in any way":
/// it only changes the box.
#[derive(Debug, Clone, PartialEq)]
pub struct AccelerationLimiter<N: Dim>
where
    DefaultAllocator: Allocator<N>,
{
    max_accel: OVector<f64, N>,
    range: Option<(OVector<f64, N>, OVector<f64, N>)>,
}

impl<N: Dim> AccelerationLimiter<N>
where
    DefaultAllocator: Allocator<N>,
{
    /// Maximum acceleration per actuator (actuator units per second², each > 0).
    pub fn new(max_accel: OVector<f64, N>) -> Result<Self, SetupError> {
        for (i, &a) in max_accel.iter().enumerate() {
            if a.is_nan() || a <= 0.0 {
                return Err(SetupError::InvalidLimit {
                    actuator: i,
                    reason: format!("acceleration limit {a} must be > 0"),
                });
            }
        }
        Ok(Self { max_accel, range: None })
    }

    /// Also brake in time for the range [lower, upper] (actuator units).
    pub fn with_stopping_range(mut self, lower: OVector<f64, N>, upper: OVector<f64, N>) -> Result<Self, SetupError> {
        let p = PositionLimiter::new(lower, upper)?;
        self.range = Some((p.lower, p.upper));
        Ok(self)
    }
}

impl<N: Dim> Limiter<N> for AccelerationLimiter<N>
where
    DefaultAllocator: Allocator<N>,
{
    fn tighten(&mut self, ctx: &TickContext<'_, N>, bounds: &mut Bounds<N>) {
        let dt = ctx.dt;
        for i in 0..self
            .max_accel
            .len()
            .min(bounds.len())
            .min(ctx.previous.len())
            .min(ctx.previous_velocity.len())
        {
            let a = self.max_accel[i];
            let (x, v) = (ctx.previous[i], ctx.previous_velocity[i]);
            let mut v_hi = v + a * dt;
            let mut v_lo = v - a * dt;
            if let Some((lo, hi)) = &self.range {
                // The fastest approach from which a stop inside the range is still possible in
                // whole ticks: this tick's move v·dt, then v − a·dt, v − 2a·dt, … each for a
                // tick, sum to v·(v + a·dt)/(2a) + a·dt²/8 at most (the last term for a v that
                // is not a whole number of a·dt). The continuous v ≤ √(2a·d) would let the last
                // ticks brake harder than a.
                let fastest = |d: f64| {
                    let h = 0.5 * a * dt;
                    sqrt(h * h + 2.0 * a * (d - 0.25 * h * dt).max(0.0)) - h
                };
                v_hi = v_hi.min(fastest(hi[i] - x));
                v_lo = v_lo.max(-fastest(x - lo[i]));
            }
            bounds.tighten_to(i, x + v_lo * dt, x + v_hi * dt, Limit::Acceleration);
        }
    }
}

/// An actuator that fails at `time` (seconds) and from then on holds a value: its last command
/// (a jammed joint) or a given one (a dead motor produces zero thrust). The others compensate.
#[derive(Debug, Clone, PartialEq)]
pub struct FrozenLimiter {
    actuator: usize,
    time: f64,
    value: Option<f64>,
    held: Option<f64>,
}

impl FrozenLimiter {
    /// Actuator `actuator` (0-based) freezes at `time` (s); `value` None holds its last command.
    pub fn new(actuator: usize, time: f64, value: Option<f64>) -> Result<Self, SetupError> {
        if !time.is_finite() {
            return Err(SetupError::InvalidSetting {
                name: "fault time",
                value: time,
                reason: "must be finite",
            });
        }
        if let Some(v) = value {
            if !v.is_finite() {
                return Err(SetupError::InvalidSetting {
                    name: "frozen value",
                    value: v,
                    reason: "must be finite",
                });
            }
        }
        Ok(Self {
            actuator,
            time,
            value,
            held: None,
        })
    }

    /// The failed actuator (0-based).
    pub fn actuator(&self) -> usize {
        self.actuator
    }
}

impl<N: Dim> Limiter<N> for FrozenLimiter
where
    DefaultAllocator: Allocator<N>,
{
    fn tighten(&mut self, ctx: &TickContext<'_, N>, bounds: &mut Bounds<N>) {
        // Half a tick of slack so a fault time given as k·dt hits tick k despite round-off.
        if self.actuator >= bounds.len().min(ctx.previous.len()) || ctx.time + 0.5 * ctx.dt < self.time {
            return;
        }
        let v = *self
            .held
            .get_or_insert(self.value.unwrap_or(ctx.previous[self.actuator]));
        bounds.pin(self.actuator, v, Limit::Frozen);
    }

    fn reset(&mut self) {
        self.held = None;
    }
}

/// A forbidden interval (lower, upper) of one actuator — e.g. a joint angle range where the arm
/// would hit a fixture. The command may approach it from the side it is on but never cross.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeepOutInterval {
    actuator: usize,
    lower: f64,
    upper: f64,
}

impl KeepOutInterval {
    /// Actuator `actuator` (0-based) must stay out of (lower, upper) (actuator units).
    pub fn new(actuator: usize, lower: f64, upper: f64) -> Result<Self, SetupError> {
        if !(lower.is_finite() && upper.is_finite() && lower < upper) {
            return Err(SetupError::InvalidLimit {
                actuator,
                reason: format!("keep-out interval ({lower}, {upper}) is empty or not finite"),
            });
        }
        Ok(Self { actuator, lower, upper })
    }
}

impl<N: Dim> Limiter<N> for KeepOutInterval
where
    DefaultAllocator: Allocator<N>,
{
    fn tighten(&mut self, ctx: &TickContext<'_, N>, bounds: &mut Bounds<N>) {
        let i = self.actuator;
        if i >= bounds.len().min(ctx.previous.len()) {
            return;
        }
        let x = ctx.previous[i];
        if x <= self.lower {
            bounds.tighten_upper(i, self.lower, Limit::Obstacle);
        } else if x >= self.upper {
            bounds.tighten_lower(i, self.upper, Limit::Obstacle);
        } else {
            // Already inside (started there): leave by the nearer side.
            if x - self.lower < self.upper - x {
                bounds.tighten_upper(i, self.lower, Limit::Obstacle);
            } else {
                bounds.tighten_lower(i, self.upper, Limit::Obstacle);
            }
        }
    }
}
