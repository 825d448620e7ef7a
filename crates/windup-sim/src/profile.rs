//! Joint-space path planners: interpolate each actuator from a start to an end command.

use nalgebra::{allocator::Allocator, DefaultAllocator, Dim, OVector};
use serde::{Deserialize, Serialize};

/// The shape of the interpolation s(τ), τ ∈ [0, 1] the fraction of the move's duration,
/// s(0) = 0, s(1) = 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Profile {
    /// The paper's planner: each tick's increment grows linearly with the distance from the
    /// nearest endpoint, a triangular ("bell-shaped") velocity that is zero at both ends and peaks
    /// mid-run at twice the mean rate. s = 2τ² for τ ≤ ½, 1 − 2(1−τ)² after.
    #[default]
    #[cfg_attr(
        feature = "clap",
        value(help = "the paper's planner: triangular velocity, peak twice the mean rate")
    )]
    Bell,
    /// Raised cosine, s = (1 − cos πτ)/2: smooth velocity and acceleration at the ends, peak rate
    /// π/2 ≈ 1.57 times the mean.
    #[cfg_attr(
        feature = "clap",
        value(help = "smooth velocity and acceleration at the ends, peak 1.57 times the mean rate")
    )]
    RaisedCosine,
    /// Constant velocity (jumps in rate at both ends).
    #[cfg_attr(feature = "clap", value(help = "constant velocity"))]
    Linear,
}

impl Profile {
    /// s(τ) for τ clamped to [0, 1].
    pub fn fraction(self, tau: f64) -> f64 {
        let t = tau.clamp(0.0, 1.0);
        match self {
            Profile::Bell if t <= 0.5 => 2.0 * t * t,
            Profile::Bell => 1.0 - 2.0 * (1.0 - t) * (1.0 - t),
            Profile::RaisedCosine => 0.5 * (1.0 - (core::f64::consts::PI * t).cos()),
            Profile::Linear => t,
        }
    }

    /// The peak of ds/dτ (multiple of the mean rate).
    pub fn peak_rate_factor(self) -> f64 {
        match self {
            Profile::Bell => 2.0,
            Profile::RaisedCosine => core::f64::consts::FRAC_PI_2,
            Profile::Linear => 1.0,
        }
    }

    /// Name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Profile::Bell => "bell",
            Profile::RaisedCosine => "raised-cosine",
            Profile::Linear => "linear",
        }
    }
}

/// `intervals + 1` commands from `start` to `end` (samples 0..=intervals) along `profile`.
pub fn interpolate<N: Dim>(
    start: &OVector<f64, N>,
    end: &OVector<f64, N>,
    intervals: usize,
    profile: Profile,
) -> Vec<OVector<f64, N>>
where
    DefaultAllocator: Allocator<N>,
{
    (0..=intervals)
        .map(|k| {
            let s = if intervals == 0 {
                1.0
            } else {
                profile.fraction(k as f64 / intervals as f64)
            };
            start + (end - start) * s
        })
        .collect()
}
