//! A PX4-style baseline: PX4's `ControlAllocationSequentialDesaturation`, the allocator most
//! multirotors fly, written anew from its behaviour as of PX4 commit 1bbd116 of
//! `ControlAllocationSequentialDesaturation.cpp` (2024; airmode modes, the half step applied
//! whatever its sign, the 0.2 weak-actuator cutoff) and `MC_YAW_MARGIN`'s default of 15 %; its
//! seven unit tests (test file at commit 2aa6a04) are ported in `tests/px4.rs` with their inputs
//! and expected outputs.
//!
//! Per tick, with the mix M = J⁺ (n × 6, [`crate::pseudo_inverse`]) and the desired wrench v in
//! PX4's axis order (roll, pitch, yaw torque, x, y, z force):
//!
//! - **airmode off** (PX4's default, `MC_AIRMODE` 0): mix everything but yaw; desaturate along the
//!   z-thrust column, allowing only less thrust; then along the roll and the pitch column; add
//!   yaw, desaturate along the yaw column with the upper bounds raised by the yaw margin
//!   (`MC_YAW_MARGIN`, 15 % of the range) and once more along thrust, less only;
//! - **roll-pitch** (`MC_AIRMODE` 1): mix everything but yaw, desaturate along thrust either
//!   way, then add yaw as above;
//! - **full** (`MC_AIRMODE` 2): mix everything, desaturate along thrust either way, then along
//!   yaw.
//!
//! Each desaturation shifts the command along the column by PX4's gain k_min + k_max (the most
//! negative and most positive shifts that bring an actuator back into range, from actuators
//! whose column entry is not weak), then once more by half the gain recomputed — that half-step
//! applied whatever its sign, as PX4 does. Finally the command is clipped to the motors' range
//! and to the tick's box (slew limits, faults), as PX4's output stage follows the allocator.
//!
//! Two translations into this project's units and model: PX4 skips actuators whose mix entry is
//! below 0.2 in its normalised units, where each column's largest entry is about 1; here an
//! entry counts as weak below `weak_cutoff` (0.2) times its column's largest. A motor whose box
//! is a single point this tick (a failure, `FrozenLimiter`) is removed from J before the mix is
//! recomputed and its fixed output subtracted from v, as PX4 does on a detected motor failure;
//! and directions of J left with a singular value below a tenth of the healthy vehicle's
//! smallest are given up rather than inverted (reported by
//! [`Px4Desaturation::unreachable_axes`]).

use nalgebra::{DMatrix, DVector, Dyn};
use windup_core::{
    ControlAllocator, Demand, Draft, Problem, Quantity, Saturation, SetupError, Side, Solved, TickError,
};

use crate::pinv::{pseudo_inverse, PseudoInverse};

/// PX4's `MC_AIRMODE`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Airmode {
    /// 0: never raise thrust to desaturate.
    #[default]
    Disabled,
    /// 1: raise thrust for roll and pitch, not for yaw.
    RollPitch,
    /// 2: raise thrust for roll, pitch and yaw.
    RollPitchYaw,
}

/// Settings of [`Px4Desaturation`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Px4Settings {
    airmode: Airmode,
    yaw_margin: f64,
    weak_cutoff: f64,
}

impl Default for Px4Settings {
    /// PX4's defaults: airmode off, yaw margin 15 %, weak cutoff 0.2.
    fn default() -> Self {
        Self {
            airmode: Airmode::Disabled,
            yaw_margin: 0.15,
            weak_cutoff: 0.2,
        }
    }
}

windup_core::settings_accessors!(Px4Settings {
    /// The airmode.
    fn airmode -> Airmode;
    /// Set the airmode.
    fn with_airmode;

    /// The yaw margin: share of each motor's range above its maximum that yaw may use
    /// before thrust is reduced (PX4's `MC_YAW_MARGIN` / 100).
    fn yaw_margin -> f64;
    /// Set the yaw margin (0 to 0.3, PX4's range).
    fn with_yaw_margin = |m: f64| SetupError::check_setting("yaw_margin", m, (0.0..=0.3).contains(&m), "must be in [0, 0.3]");

    /// The weak-actuator cutoff, relative to the column's largest entry.
    fn weak_cutoff -> f64;
    /// Set the weak-actuator cutoff (relative to the column's largest entry, in [0, 1)).
    fn with_weak_cutoff = |c: f64| SetupError::check_setting("weak_cutoff", c, (0.0..1.0).contains(&c), "must be in [0, 1)");
});

const ROLL: usize = 0;
const PITCH: usize = 1;
const YAW: usize = 2;
const THRUST_Z: usize = 5;

/// The PX4-style sequential desaturation (see the [module docs](self)). J has six rows in PX4's
/// order; the control-allocation form takes the desired wrench as the target and the actuator
/// trim as the preferred command; the paper's form takes v = J·q and no trim.
#[derive(Debug, Clone)]
pub struct Px4Desaturation {
    settings: Px4Settings,
    min: Vec<f64>,
    max: Vec<f64>,
    /// A tenth of the healthy vehicle's smallest singular value.
    floor: f64,
    /// Pinned actuators when the mix was last computed, and the J it was computed from.
    removed: Vec<bool>,
    mixed_from: DMatrix<f64>,
    mix: Option<PseudoInverse>,
}

impl Px4Desaturation {
    /// A baseline for the healthy effectiveness `healthy` (6 × n) and motors with static range
    /// [min, max] (actuator units).
    pub fn new(
        healthy: &DMatrix<f64>,
        min: Vec<f64>,
        max: Vec<f64>,
        settings: Px4Settings,
    ) -> Result<Self, SetupError> {
        let n = healthy.ncols();
        if healthy.nrows() != 6 {
            return Err(SetupError::DimensionMismatch {
                what: "effectiveness rows (roll, pitch, yaw, x, y, z)",
                expected: 6,
                found: healthy.nrows(),
            });
        }
        for (what, v) in [("motor minimum", &min), ("motor maximum", &max)] {
            if v.len() != n {
                return Err(SetupError::DimensionMismatch {
                    what,
                    expected: n,
                    found: v.len(),
                });
            }
        }
        if let Some(i) = (0..n).find(|&i| !(min[i].is_finite() && max[i].is_finite() && min[i] <= max[i])) {
            return Err(SetupError::InvalidLimit {
                actuator: i,
                reason: "motor range must be finite with min <= max".into(),
            });
        }
        let pinv = pseudo_inverse(healthy, 0.0).map_err(|e| SetupError::InvalidSetting {
            name: "effectiveness",
            value: f64::NAN,
            reason: if matches!(e, crate::PinvError::NonFinite { .. }) {
                "entries must be finite"
            } else {
                "no accurate pseudo-inverse"
            },
        })?;
        let smallest = pinv.singular_values[..pinv.rank].last().copied().unwrap_or(0.0);
        Ok(Self {
            settings,
            min,
            max,
            floor: 0.1 * smallest,
            removed: Vec::new(),
            mixed_from: DMatrix::zeros(0, 0),
            mix: None,
        })
    }

    /// The output axes (0 roll … 5 z) the current mix gives up (after a motor loss).
    pub fn unreachable_axes(&self) -> &[usize] {
        self.mix.as_ref().map_or(&[], |p| &p.unreachable_axes)
    }

    /// The current mix M = J⁺ (n × 6), if a tick has been allocated.
    pub fn mix(&self) -> Option<&DMatrix<f64>> {
        self.mix.as_ref().map(|p| &p.matrix)
    }

    /// PX4's desaturation gain along `v`: k_min + k_max over the actuators out of [lo, hi] whose
    /// entry is not weak.
    fn gain(&self, v: &DVector<f64>, u: &DVector<f64>, hi: &[f64]) -> f64 {
        let strong = self.settings.weak_cutoff * v.amax();
        let (mut k_min, mut k_max) = (0.0_f64, 0.0_f64);
        for i in 0..u.len() {
            if v[i].abs() < strong || v[i] == 0.0 {
                continue;
            }
            for bound in [
                (u[i] < self.min[i]).then_some(self.min[i]),
                (u[i] > hi[i]).then_some(hi[i]),
            ]
            .into_iter()
            .flatten()
            {
                let k = (bound - u[i]) / v[i];
                k_min = k_min.min(k);
                k_max = k_max.max(k);
            }
        }
        k_min + k_max
    }

    /// One PX4 desaturation along `v`; `increase_only` skips the first step when its gain is
    /// negative (along the z-thrust column: when it would raise thrust). The half step follows
    /// whatever its sign.
    fn desaturate(&self, u: &mut DVector<f64>, v: &DVector<f64>, hi: &[f64], increase_only: bool) {
        let k = self.gain(v, u, hi);
        if increase_only && k < 0.0 {
            return;
        }
        u.axpy(k, v, 1.0);
        let k = 0.5 * self.gain(v, u, hi);
        u.axpy(k, v, 1.0);
    }

    /// The desaturated command into `out.command`, the motors at a bound into
    /// `out.saturations`.
    fn desaturated(
        &mut self,
        j: &DMatrix<f64>,
        wrench: &DVector<f64>,
        trim: Option<&DVector<f64>>,
        bounds: &windup_core::Bounds<Dyn>,
        out: &mut Draft<Dyn>,
    ) -> Result<Solved, TickError> {
        let n = j.ncols();
        if j.nrows() != 6 || n != self.min.len() {
            return Err(TickError::DimensionMismatch {
                quantity: Quantity::Effectiveness,
                expected: self.min.len(),
                found: n,
            });
        }
        let pinned: Vec<bool> = (0..n).map(|i| bounds.lower[i] == bounds.upper[i]).collect();
        if self.mix.is_none() || pinned != self.removed || self.mixed_from != *j {
            let mut healthy_part = j.clone();
            for (i, &p) in pinned.iter().enumerate() {
                if p {
                    healthy_part.column_mut(i).fill(0.0);
                }
            }
            let pinv = pseudo_inverse(&healthy_part, self.floor).map_err(|e| TickError::SolverFailed {
                allocator: "px4-desaturation",
                reason: e.to_string(),
            })?;
            self.mix = Some(pinv);
            self.removed = pinned.clone();
            self.mixed_from = j.clone();
        }
        let Some(pinv) = self.mix.as_ref() else {
            return Err(TickError::Overflow);
        };
        let mix = &pinv.matrix;
        // What the pinned motors produce at their fixed value is not asked of the others.
        let mut v = wrench.clone();
        let zero = DVector::zeros(n);
        let trim = trim.unwrap_or(&zero);
        let mut control_trim = j * trim;
        for i in (0..n).filter(|&i| pinned[i]) {
            v.axpy(-bounds.lower[i], &j.column(i), 1.0);
            control_trim.axpy(-trim[i], &j.column(i), 1.0);
        }
        let delta = &v - &control_trim;
        let col = |axis: usize| mix.column(axis).clone_owned();
        let (roll, pitch, yaw, thrust) = (col(ROLL), col(PITCH), col(YAW), col(THRUST_Z));
        let mut without_yaw = delta.clone();
        without_yaw[YAW] = 0.0;
        let mut u = trim + mix * &without_yaw;
        let hi = self.max.clone();
        let yaw_hi: Vec<f64> = (0..n)
            .map(|i| self.max[i] + (self.max[i] - self.min[i]) * self.settings.yaw_margin)
            .collect();
        let add_yaw = |s: &Self, u: &mut DVector<f64>| {
            u.axpy(delta[YAW], &yaw, 1.0);
            s.desaturate(u, &yaw, &yaw_hi, false);
            s.desaturate(u, &thrust, &hi, true);
        };
        match self.settings.airmode {
            Airmode::Disabled => {
                self.desaturate(&mut u, &thrust, &hi, true);
                self.desaturate(&mut u, &roll, &hi, false);
                self.desaturate(&mut u, &pitch, &hi, false);
                add_yaw(self, &mut u);
            }
            Airmode::RollPitch => {
                self.desaturate(&mut u, &thrust, &hi, false);
                add_yaw(self, &mut u);
            }
            Airmode::RollPitchYaw => {
                u.axpy(delta[YAW], &yaw, 1.0);
                self.desaturate(&mut u, &thrust, &hi, false);
                self.desaturate(&mut u, &yaw, &hi, false);
            }
        }
        if u.iter().any(|x| !x.is_finite()) {
            return Err(TickError::Overflow);
        }
        // PX4 clips to the motors' range; the tick's box (slew, faults) follows.
        for i in 0..n {
            let c = u[i].max(self.min[i]).min(self.max[i]);
            out.command[i] = c.max(bounds.lower[i]).min(bounds.upper[i]);
            let side = if out.command[i] >= bounds.upper[i] {
                Side::Upper
            } else if out.command[i] <= bounds.lower[i] {
                Side::Lower
            } else {
                continue;
            };
            let mut s = Saturation::new(i, side);
            s.redistributed = Some(u[i] - bounds.side(i, side).0);
            out.saturations.push(s);
        }
        Ok(Solved::exact(0))
    }
}

impl ControlAllocator<Dyn, Dyn> for Px4Desaturation {
    /// The control-allocation form: the target is the desired wrench (PX4 order), the preferred
    /// command the actuator trim. The paper's form: the desired wrench is J·q, no trim.
    fn solve_raw(&mut self, problem: &Problem<'_, Dyn, Dyn>, out: &mut Draft<Dyn>) -> Result<Solved, TickError> {
        match problem.demand {
            Demand::Command(q) => {
                let wrench = problem.jacobian * q;
                self.desaturated(problem.jacobian, &wrench, None, problem.bounds, out)
            }
            Demand::Target { output, preferred } => {
                self.desaturated(problem.jacobian, output, Some(preferred), problem.bounds, out)
            }
        }
    }

    fn reset(&mut self) {
        self.removed.clear();
        self.mix = None;
    }

    fn name(&self) -> &'static str {
        "px4-desaturation"
    }
}

/// [`Px4Desaturation`] on a plant whose outputs are (collective thrust T, τx, τy, τz), such as
/// [`crate::hexacopter`]: each tick's J is turned into PX4's six rows
/// ([`crate::geometry::px4_rows_from_thrust_torques`]) and the unmet demand back into the
/// plant's four.
#[derive(Debug, Clone)]
pub struct ThrustTorques {
    inner: Px4Desaturation,
    j6: DMatrix<f64>,
}

impl ThrustTorques {
    /// Wrap a baseline built for the six-row form of the plant's effectiveness.
    pub fn new(inner: Px4Desaturation) -> Self {
        Self {
            inner,
            j6: DMatrix::zeros(6, 0),
        }
    }
}

impl ControlAllocator<Dyn, Dyn> for ThrustTorques {
    /// The six-row problem through the baseline; the tick then settles on the plant's own four
    /// rows, so the unmet demand is (T, τx, τy, τz).
    fn solve_raw(&mut self, problem: &Problem<'_, Dyn, Dyn>, out: &mut Draft<Dyn>) -> Result<Solved, TickError> {
        if problem.jacobian.nrows() != 4 {
            return Err(TickError::DimensionMismatch {
                quantity: Quantity::Effectiveness,
                expected: 4,
                found: problem.jacobian.nrows(),
            });
        }
        self.j6 = crate::geometry::px4_rows_from_thrust_torques(problem.jacobian);
        match problem.demand {
            Demand::Command(_) => {
                let six = problem.with_jacobian(&self.j6);
                self.inner.solve_raw(&six, out)
            }
            Demand::Target { .. } => Err(TickError::UnsupportedForm { allocator: self.name() }),
        }
    }

    fn reset(&mut self) {
        self.inner.reset();
    }

    fn name(&self) -> &'static str {
        "px4-desaturation"
    }
}
