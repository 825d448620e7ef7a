//! Allocation problems along a trajectory, for the tests that hold a warm-started allocator to
//! its own cold solve tick by tick: J drifting, J fixed while the demand moves, or J jumping to
//! an unrelated matrix mid-run; levels of outputs whose singular values spread by a chosen
//! factor; failed actuators (single-point boxes).

use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

/// How J moves along the run.
#[derive(Debug, Clone, PartialEq)]
pub enum Motion {
    /// J_t = J_0·(I + ε·t·D), D with entries in [−1, 1].
    Drift {
        /// ε (per tick).
        eps: f64,
        /// D (n × n).
        d: DMatrix<f64>,
    },
    /// J fixed, only the demand moves (a multirotor's effectiveness).
    Fixed,
    /// J_0 up to tick `at`, then J_1, drawn as J_0 was (the tick after a fault or a restart).
    Jump {
        /// The first tick of J_1.
        at: usize,
        /// J_1.
        j1: DMatrix<f64>,
    },
}

/// One trajectory of problems in the control-allocation form: ticks 0..`ticks`, each with
/// J_t and v_t = v_0 + t·dv, the same weights, box and levels.
#[derive(Debug, Clone)]
pub struct Trajectory {
    /// J_0 (m × n).
    pub j0: DMatrix<f64>,
    /// How J moves.
    pub motion: Motion,
    /// The demanded output at tick 0 and its change per tick (m).
    pub v0: DVector<f64>,
    /// Change of v per tick.
    pub dv: DVector<f64>,
    /// Q (m, > 0) and R (n, > 0).
    pub q_w: DVector<f64>,
    /// R.
    pub r_w: DVector<f64>,
    /// The preferred command u_p (n, inside the box).
    pub preferred: DVector<f64>,
    /// The box; a failed actuator has lower = upper.
    pub lower: DVector<f64>,
    /// Upper bounds.
    pub upper: DVector<f64>,
    /// The levels: rows (0-based outputs) and whether the level keeps its direction.
    pub levels: Vec<(Vec<usize>, bool)>,
    /// Each level's drawn spread: the ratio of its smallest singular value of √Q_k·J_k to its
    /// largest (1 for a level of one row).
    pub spreads: Vec<f64>,
    /// Number of ticks.
    pub ticks: usize,
    /// The draw it came from: m, n, the motion's code and the seed ([`draw`] makes it again).
    pub draw: (usize, usize, u8, u64),
}

impl Trajectory {
    /// J_t and v_t.
    pub fn tick(&self, t: usize) -> (DMatrix<f64>, DVector<f64>) {
        let j = match &self.motion {
            Motion::Drift { eps, d } => {
                let n = self.j0.ncols();
                &self.j0 * (DMatrix::identity(n, n) + d * (eps * t as f64))
            }
            Motion::Fixed => self.j0.clone(),
            Motion::Jump { at, j1 } => {
                if t < *at {
                    self.j0.clone()
                } else {
                    j1.clone()
                }
            }
        };
        (j, &self.v0 + &self.dv * t as f64)
    }

    /// Number of actuators.
    pub fn n(&self) -> usize {
        self.j0.ncols()
    }

    /// The smallest drawn spread of a level.
    pub fn spread(&self) -> f64 {
        self.spreads.iter().copied().fold(1.0, f64::min)
    }
}

/// xorshift64 from a seed: proptest shrinks the seed, the sizes and the motion, and the draws
/// follow from them.
struct Rng(u64);

impl Rng {
    /// Uniform in [0, 1).
    fn uniform(&mut self) -> f64 {
        let x = &mut self.0;
        *x ^= *x << 13;
        *x ^= *x >> 7;
        *x ^= *x << 17;
        (*x >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal (Box–Muller).
    fn gauss(&mut self) -> f64 {
        let (u1, u2) = (self.uniform().max(1e-300), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (2.0 * core::f64::consts::PI * u2).cos()
    }
}

/// An m × k matrix with orthonormal columns from the QR of `g` (m × k, k ≤ m).
fn orthonormal(g: DMatrix<f64>) -> DMatrix<f64> {
    let k = g.ncols();
    let q = g.qr().q();
    q.columns(0, k).into_owned()
}

/// The rows of J: each level's √Q_k·J_k = U·diag(σ)·Vᵀ with σ geometric from 1 down to its
/// spread (at most n of them; the other rows of a level wider than n are combinations), then
/// divided by √Q.
fn draw_j(
    levels: &[(Vec<usize>, bool)],
    spreads: &[f64],
    q_w: &DVector<f64>,
    n: usize,
    gauss: &mut dyn FnMut() -> f64,
    scale: f64,
) -> DMatrix<f64> {
    let m = q_w.len();
    let mut j = DMatrix::zeros(m, n);
    for ((rows, _), &spread) in levels.iter().zip(spreads) {
        let k = rows.len();
        let r = k.min(n);
        let u = orthonormal(DMatrix::from_fn(k, r, |_, _| gauss()));
        let v = orthonormal(DMatrix::from_fn(n, r, |_, _| gauss()));
        let sigma = DVector::from_fn(r, |i, _| {
            if r == 1 {
                1.0
            } else {
                spread.powf(i as f64 / (r - 1) as f64)
            }
        });
        let a = &u * DMatrix::from_diagonal(&sigma) * v.transpose() * scale;
        for (t, &row) in rows.iter().enumerate() {
            for c in 0..n {
                j[(row, c)] = a[(t, c)] / q_w[row].sqrt();
            }
        }
    }
    j
}

/// Trajectories of m × n problems, m in `m_range` and n in `n_range`, of `ticks` ticks: 1–3
/// levels (each scaled with probability `scaled`), level spreads drawn from `spreads`, one
/// actuator in six failed, J drifting (ε in [1e-4, 1e-2]), fixed, or jumping at mid-run.
pub fn trajectory(
    m_range: core::ops::RangeInclusive<usize>,
    n_range: core::ops::RangeInclusive<usize>,
    ticks: usize,
    scaled: f64,
    spreads: &'static [f64],
) -> impl Strategy<Value = Trajectory> {
    (m_range, n_range, 0u8..3, any::<u64>()).prop_map(move |d| draw(d, ticks, scaled, spreads))
}

/// The trajectory of one draw (m, n, motion code, seed) of [`trajectory`].
pub fn draw((m, n, motion, seed): (usize, usize, u8, u64), ticks: usize, scaled: f64, spreads: &[f64]) -> Trajectory {
    {
        let mut rng = Rng(seed | 1);
        // Levels: a random order of the rows cut into 1–3 levels.
        let mut rows: Vec<usize> = (0..m).collect();
        for i in (1..m).rev() {
            rows.swap(i, (rng.uniform() * (i + 1) as f64) as usize);
        }
        let count = 1 + (rng.uniform() * m.min(3) as f64) as usize;
        let mut cuts: Vec<usize> = (1..m).collect();
        for i in (1..cuts.len()).rev() {
            cuts.swap(i, (rng.uniform() * (i + 1) as f64) as usize);
        }
        let mut cuts: Vec<usize> = cuts.into_iter().take(count - 1).collect();
        cuts.sort_unstable();
        let mut levels = Vec::new();
        let mut start = 0;
        for &c in cuts.iter().chain(core::iter::once(&m)) {
            levels.push((rows[start..c].to_vec(), rng.uniform() < scaled));
            start = c;
        }
        let level_spreads: Vec<f64> = levels
            .iter()
            .map(|_| spreads[((rng.uniform() * spreads.len() as f64) as usize).min(spreads.len() - 1)])
            .collect();
        let q_w = DVector::from_fn(m, |_, _| 10f64.powf(2.0 * rng.uniform()));
        let r_w = DVector::from_fn(n, |_, _| 10f64.powf(-3.0 + 2.0 * rng.uniform()));
        let mut lower = DVector::from_fn(n, |_, _| -0.2 - 1.3 * rng.uniform());
        let mut upper = DVector::from_fn(n, |_, _| 0.2 + 1.3 * rng.uniform());
        for i in 0..n {
            if rng.uniform() < 1.0 / 6.0 {
                let x = lower[i] + rng.uniform() * (upper[i] - lower[i]);
                (lower[i], upper[i]) = (x, x);
            }
        }
        let preferred = DVector::from_fn(n, |i, _| lower[i] + (0.3 + 0.4 * rng.uniform()) * (upper[i] - lower[i]));
        let j0 = draw_j(&levels, &level_spreads, &q_w, n, &mut || rng.gauss(), 1.0);
        // A demand that saturates: the output of a command about twice the box's size.
        let far = DVector::from_fn(n, |i, _| 2.0 * (lower[i] + rng.uniform() * (upper[i] - lower[i])));
        let v0 = &j0 * far + DVector::from_fn(m, |_, _| 0.1 * rng.gauss());
        let dv = DVector::from_fn(m, |_, _| 0.05 * rng.gauss());
        let motion_code = motion;
        let motion = match motion {
            0 => Motion::Drift {
                eps: 10f64.powf(-4.0 + 2.0 * rng.uniform()),
                d: DMatrix::from_fn(n, n, |_, _| 2.0 * rng.uniform() - 1.0),
            },
            1 => Motion::Fixed,
            _ => Motion::Jump {
                at: ticks / 2,
                j1: draw_j(&levels, &level_spreads, &q_w, n, &mut || rng.gauss(), 1.0),
            },
        };
        Trajectory {
            j0,
            motion,
            v0,
            dv,
            q_w,
            r_w,
            preferred,
            lower,
            upper,
            levels,
            spreads: level_spreads,
            ticks,
            draw: (m, n, motion_code, seed),
        }
    }
}

/// A runner of `cases` trajectories with a fixed seed, so that CI draws the same ones every run
/// (and no failure file is written).
pub fn runner(cases: u32) -> TestRunner {
    let config = Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    };
    TestRunner::new_with_rng(config, TestRng::deterministic_rng(RngAlgorithm::ChaCha))
}
