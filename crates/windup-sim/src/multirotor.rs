//! Multirotors: collective thrust and body torques from rotor thrusts — control allocation's
//! everyday case.

use nalgebra::{SMatrix, U4, U6};
use windup_core::{LinearPlant, SetupError};

/// A flat hexacopter ("+" layout, rotors every 60° from the x axis, alternating spin), as a
/// [`LinearPlant`] from six rotor thrusts f_i (N) to the wrench
/// (collective thrust T (N), roll torque τx, pitch torque τy, yaw torque τz (N·m)):
///
/// ```text
/// T  = Σ f_i
/// τx = Σ  L·sin φ_i · f_i
/// τy = Σ −L·cos φ_i · f_i
/// τz = Σ  s_i·κ · f_i,     s_i = +1, −1, +1, … (counter-clockwise rotors first)
/// ```
///
/// `arm_length` L in metres, `yaw_coefficient` κ in N·m per N (drag torque over thrust).
pub fn hexacopter(arm_length: f64, yaw_coefficient: f64) -> Result<LinearPlant<U4, U6>, SetupError> {
    if !(arm_length > 0.0 && arm_length.is_finite()) {
        return Err(SetupError::InvalidSetting {
            name: "arm_length",
            value: arm_length,
            reason: "must be > 0",
        });
    }
    if !(yaw_coefficient > 0.0 && yaw_coefficient.is_finite()) {
        return Err(SetupError::InvalidSetting {
            name: "yaw_coefficient",
            value: yaw_coefficient,
            reason: "must be > 0",
        });
    }
    let j = SMatrix::<f64, 4, 6>::from_fn(|r, i| {
        let phi = (60.0 * i as f64).to_radians();
        let spin = if i % 2 == 0 { 1.0 } else { -1.0 };
        match r {
            0 => 1.0,
            1 => arm_length * phi.sin(),
            2 => -arm_length * phi.cos(),
            _ => spin * yaw_coefficient,
        }
    });
    LinearPlant::new(j)
}

use nalgebra::{DMatrix, DVector, Dyn};
use windup_core::{Allocation, ControlAllocator, Problem, Saturation, Side, TickError, TickStatus};

/// A PX4-style baseline for multirotors: the control-allocation world's everyday answer, to
/// compare Windup Feedback against. It follows PX4's `ControlAllocationSequentialDesaturation`
/// (airmode off): mix the desired wrench w = J·q with the pseudo-inverse P of the effectiveness,
/// without yaw; shift along the thrust column to desaturate (reducing thrust only), then along
/// the roll and pitch columns; add yaw, desaturate along the yaw column (with 15 % headroom above
/// the maximum) and once more along thrust (reducing only); finally clip to the box. Each shift
/// uses PX4's gain k_min + k_max and is applied once in full and once more at half.
///
/// As in PX4, desaturation works against the motors' static range [min, max] given at
/// construction, and the tick's box (slew limits, faults) is applied afterwards by clipping, the
/// way PX4's actuator slew-rate limiter follows its allocator. Actuators whose box is a single
/// point this tick (a failed motor, `FrozenLimiter`) are treated as PX4 treats a detected motor
/// failure: their column is removed from the effectiveness before P is recomputed, and their
/// fixed output is subtracted from w.
///
/// Outputs must be ordered (thrust, roll, pitch, yaw) as [`hexacopter`] gives them.
#[derive(Debug, Clone)]
pub struct SequentialDesaturation {
    min: Vec<f64>,
    max: Vec<f64>,
    /// Columns removed when P was last computed (pinned actuators).
    removed: Vec<bool>,
    p: DMatrix<f64>,
}

impl SequentialDesaturation {
    /// A baseline for motors with static range [min, max] (N).
    pub fn new(min: Vec<f64>, max: Vec<f64>) -> Result<Self, SetupError> {
        if min.len() != max.len() {
            return Err(SetupError::DimensionMismatch {
                what: "motor range",
                expected: min.len(),
                found: max.len(),
            });
        }
        if let Some(i) = (0..min.len()).find(|&i| !(min[i].is_finite() && max[i].is_finite() && min[i] <= max[i])) {
            return Err(SetupError::InvalidLimit {
                actuator: i,
                reason: "motor range must be finite with min <= max".into(),
            });
        }
        Ok(Self {
            min,
            max,
            removed: Vec::new(),
            p: DMatrix::zeros(0, 0),
        })
    }

    /// PX4's desaturation gain along `v`: the sum of the most negative and most positive shifts
    /// that bring each out-of-range actuator back to its range.
    fn gain(v: &DVector<f64>, u: &DVector<f64>, lo: &[f64], hi: &[f64]) -> f64 {
        let (mut k_min, mut k_max) = (0.0_f64, 0.0_f64);
        for i in 0..u.len() {
            if v[i].abs() < f32::EPSILON as f64 {
                continue;
            }
            for bound in [(u[i] < lo[i]).then_some(lo[i]), (u[i] > hi[i]).then_some(hi[i])]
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

    fn desaturate(u: &mut DVector<f64>, v: &DVector<f64>, lo: &[f64], hi: &[f64], reduce_only: bool) {
        let k = Self::gain(v, u, lo, hi);
        if reduce_only && k > 0.0 {
            return;
        }
        *u += v * k;
        let k = Self::gain(v, u, lo, hi);
        if reduce_only && k > 0.0 {
            return;
        }
        *u += v * (0.5 * k);
    }
}

impl ControlAllocator<Dyn, Dyn> for SequentialDesaturation {
    fn allocate(
        &mut self,
        problem: &Problem<'_, Dyn, Dyn>,
        out: &mut Allocation<Dyn>,
    ) -> Result<TickStatus, TickError> {
        let b = problem.bounds;
        b.validate()?;
        let (m, n) = problem.jacobian.shape();
        if m != 4 || problem.command.len() != n || out.command.len() != n || self.min.len() != n {
            return Err(TickError::DimensionMismatch {
                quantity: windup_core::Quantity::Effectiveness,
                expected: 4,
                found: m,
            });
        }
        let pinned: Vec<bool> = (0..n).map(|i| b.lower[i] == b.upper[i]).collect();
        if pinned != self.removed || self.p.nrows() != n {
            let mut j = problem.jacobian.clone();
            for (i, &p) in pinned.iter().enumerate() {
                if p {
                    j.column_mut(i).fill(0.0);
                }
            }
            self.p = j
                .pseudo_inverse(1e-12)
                .map_err(|_| TickError::NotPositiveDefinite { stage: 0 })?;
            self.removed = pinned.clone();
        }
        // Desired wrench, minus what the pinned actuators produce at their fixed value.
        let mut w = problem.jacobian * problem.command;
        for i in (0..n).filter(|&i| pinned[i]) {
            w -= problem.jacobian.column(i) * b.lower[i];
        }
        let (lo, hi) = (self.min.as_slice(), self.max.as_slice());
        let col = |k: usize| self.p.column(k).clone_owned();
        let (thrust, roll, pitch, yaw) = (col(0), col(1), col(2), col(3));
        let mut no_yaw = w.clone();
        no_yaw[3] = 0.0;
        let mut u = &self.p * &no_yaw;
        Self::desaturate(&mut u, &thrust, lo, hi, true);
        Self::desaturate(&mut u, &roll, lo, hi, false);
        Self::desaturate(&mut u, &pitch, lo, hi, false);
        u += &yaw * w[3];
        let headroom: Vec<f64> = (0..n).map(|i| hi[i] + 0.15 * (hi[i] - lo[i])).collect();
        Self::desaturate(&mut u, &yaw, lo, &headroom, false);
        Self::desaturate(&mut u, &thrust, lo, hi, true);
        // Then the tick's box (slew limits, a dead motor's 0), as PX4's slew-rate limiter does.
        // The slew clamp is part of the scheme, not round-off: final_clamp reports it.
        out.info.final_clamp = b.clamp_into(&u, &mut out.command);
        b.clamp_into(problem.command, &mut out.clipped);
        out.record_unmet(problem.jacobian, problem.command);
        out.supplemental.copy_from(&out.command);
        out.supplemental -= &out.clipped;
        out.info.saturations.clear();
        for i in 0..n {
            let x = u[i];
            let side = if x >= b.upper[i] {
                Some(Side::Upper)
            } else if x <= b.lower[i] {
                Some(Side::Lower)
            } else {
                None
            };
            if let Some(side) = side {
                let (bound, limit) = b.side(i, side);
                out.info.saturations.push(Saturation {
                    actuator: i,
                    side,
                    limit,
                    overshoot: x - bound,
                    multiplier: f64::NAN,
                });
            }
        }
        out.info.iterations = 0;
        out.info.cost = f64::NAN;
        out.info.status = TickStatus::from_held(out.info.saturations.len(), n);
        Ok(out.info.status)
    }

    fn reset(&mut self) {
        self.removed.clear();
    }

    fn name(&self) -> &'static str {
        "px4-sequential-desaturation"
    }
}
