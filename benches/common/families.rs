//! Seeded benchmark problem families, shared by the criterion benches (`benches/ticks.rs`) and
//! the peer comparison (`examples/peer_compare.rs`), so that both time the same problems.

use nalgebra::{DMatrix, DVector, Dyn, SMatrix, SVector, U6};
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use windup::arm::SerialArm;
use windup::core::{ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, Limit, Problem, WarmStart, Weights};
use windup::sim::paper::{joints_from_deg, reproduce, Example, PaperSettings};
use windup::sim::Compensation;

/// One allocation problem in the paper's form (dynamic storage; `fixed` converts to 6 × 6).
#[derive(Debug, Clone)]
pub struct Case {
    pub j: DMatrix<f64>,
    pub q_w: DVector<f64>,
    pub r_w: DVector<f64>,
    pub command: DVector<f64>,
    pub lower: DVector<f64>,
    pub upper: DVector<f64>,
}

impl Case {
    pub fn bounds(&self) -> Bounds<Dyn> {
        Bounds::from_bounds(self.lower.clone(), self.upper.clone(), Limit::Position).unwrap()
    }

    pub fn weights(&self) -> Weights<Dyn, Dyn> {
        Weights::new(self.q_w.clone(), self.r_w.clone()).unwrap()
    }

    /// The 6 × 6 fixed-size copy (panics unless the case is 6 × 6).
    #[allow(dead_code)]
    pub fn fixed(&self) -> (SMatrix<f64, 6, 6>, Weights<U6, U6>, SVector<f64, 6>, Bounds<U6>) {
        let j = SMatrix::<f64, 6, 6>::from_column_slice(self.j.as_slice());
        let w = Weights::new(
            SVector::<f64, 6>::from_column_slice(self.q_w.as_slice()),
            SVector::<f64, 6>::from_column_slice(self.r_w.as_slice()),
        )
        .unwrap();
        let q = SVector::<f64, 6>::from_column_slice(self.command.as_slice());
        let b = Bounds::from_bounds(
            SVector::<f64, 6>::from_column_slice(self.lower.as_slice()),
            SVector::<f64, 6>::from_column_slice(self.upper.as_slice()),
            Limit::Position,
        )
        .unwrap();
        (j, w, q, b)
    }
}

/// A named family of problems.
pub struct Family {
    pub name: String,
    pub cases: Vec<Case>,
}

/// The paper's arm at the rate-limit example's start (the paper's weights), with a box that makes
/// exactly `saturated` joints leave it (wide boxes elsewhere, so no overflow cascades).
pub fn arm_case(saturated: usize) -> Case {
    let arm = SerialArm::elbow();
    let q0 = joints_from_deg(Example::RateLimit.start_deg());
    let j = arm.jacobian(&q0);
    let mut rng = StdRng::seed_from_u64(6);
    let command = DVector::from_fn(6, |_, _| rng.random_range(-0.05..0.05));
    let mut lower = DVector::from_element(6, -10.0);
    let mut upper = DVector::from_element(6, 10.0);
    for i in 0..saturated {
        lower[i] = command[i] + 0.02;
        upper[i] = command[i] + 0.05;
    }
    Case {
        j: DMatrix::from_column_slice(6, 6, j.as_slice()),
        q_w: DVector::from_vec(vec![100.0, 100.0, 100.0, 1.0, 1.0, 1.0]),
        r_w: DVector::from_element(6, 10.0),
        command,
        lower,
        upper,
    }
}

/// `count` random m × n problems in which `violators` actuators ask for more than their box
/// allows (the others have room, though the redistribution may push some to a bound too):
/// J entries in [−1, 1], Q in [0.5, 2], R in [0.005, 0.05], commands in [−1, 1].
pub fn random_family(m: usize, n: usize, violators: usize, count: usize, seed: u64) -> Family {
    let mut rng = StdRng::seed_from_u64(seed);
    let cases = (0..count)
        .map(|_| {
            let j = DMatrix::from_fn(m, n, |_, _| rng.random_range(-1.0..1.0));
            let q_w = DVector::from_fn(m, |_, _| rng.random_range(0.5..2.0));
            let r_w = DVector::from_fn(n, |_, _| rng.random_range(0.005..0.05));
            let command = DVector::from_fn(n, |_, _| rng.random_range(-1.0..1.0));
            let mut order: Vec<usize> = (0..n).collect();
            order.shuffle(&mut rng);
            let mut lower = DVector::zeros(n);
            let mut upper = DVector::zeros(n);
            for (rank, &i) in order.iter().enumerate() {
                if rank < violators {
                    // Asked above its box, or below it.
                    let gap = rng.random_range(0.05..0.5);
                    if rng.random_bool(0.5) {
                        upper[i] = command[i] - gap;
                        lower[i] = upper[i] - 1.5;
                    } else {
                        lower[i] = command[i] + gap;
                        upper[i] = lower[i] + 1.5;
                    }
                } else {
                    lower[i] = -1.5 - rng.random_range(0.0..1.0);
                    upper[i] = 1.5 + rng.random_range(0.0..1.0);
                }
            }
            Case {
                j,
                q_w,
                r_w,
                command,
                lower,
                upper,
            }
        })
        .collect();
    Family {
        name: format!("rand{m}x{n}_viol{violators}"),
        cases,
    }
}

/// Every family, in the order of the tables: the paper's tick with 1–3 saturated, then random
/// 6 × 6 (1–3 violators), 6 × 12 (3) and 12 × 32 (8).
pub fn all() -> Vec<Family> {
    let mut families: Vec<Family> = (1..=3)
        .map(|k| Family {
            name: format!("paper6x6_sat{k}"),
            cases: vec![arm_case(k)],
        })
        .collect();
    for k in 1..=3 {
        families.push(random_family(6, 6, k, 50, 60 + k as u64));
    }
    families.push(random_family(6, 12, 3, 50, 612));
    families.push(random_family(12, 32, 8, 50, 1232));
    families
}

/// The paper's two examples (Tables II and III, rate-limit first) run through the project's own
/// simulation (`windup_sim::paper::reproduce`, J at the ideal command as the reproduction
/// evaluates it) with the exact allocator in the compensated case: every tick whose ideal
/// command leaves its box, in trajectory order, with the paper's weights.
#[allow(dead_code)]
pub fn paper_saturated_ticks() -> Family {
    let arm = SerialArm::elbow();
    let settings = PaperSettings {
        compensation: Compensation::ActiveSet(ActiveSetSettings::default()),
        ..PaperSettings::default()
    };
    let w = Weights::<U6, U6>::paper_arm();
    let mut cases = Vec::new();
    for example in Example::ALL {
        let run = reproduce(&arm, example, &settings).expect("the paper's examples run");
        for rec in &run.compensated {
            let (lo, hi) = (&rec.bounds.lower, &rec.bounds.upper);
            if !(0..6).any(|i| rec.ideal[i] < lo[i] || rec.ideal[i] > hi[i]) {
                continue;
            }
            let j = arm.jacobian(&rec.ideal);
            cases.push(Case {
                j: DMatrix::from_column_slice(6, 6, j.as_slice()),
                q_w: DVector::from_column_slice(w.q().as_slice()),
                r_w: DVector::from_column_slice(w.r().as_slice()),
                command: DVector::from_column_slice(rec.ideal.as_slice()),
                lower: DVector::from_column_slice(lo.as_slice()),
                upper: DVector::from_column_slice(hi.as_slice()),
            });
        }
    }
    Family {
        name: "paper_arm_saturated".into(),
        cases,
    }
}

/// `count` random m × n problems with exactly `held` actuators at a bound at the optimum (drawn
/// and kept only when the exact allocator, started empty, holds that many): one Q in [0.5, 2]
/// and R in [0.005, 0.05] for the whole family (an allocator's weights are its settings), J
/// entries in [−1, 1], commands in [−1, 1], each box [−a, b] with a, b in [0.3, 1.5]. Unlike
/// [`random_family`], the violators of the ideal command are often not the optimal working set.
#[allow(dead_code)]
pub fn held_family(m: usize, n: usize, held: usize, count: usize, seed: u64) -> Family {
    let mut rng = StdRng::seed_from_u64(seed);
    let q_w = DVector::from_fn(m, |_, _| rng.random_range(0.5..2.0));
    let r_w = DVector::from_fn(n, |_, _| rng.random_range(0.005..0.05));
    let weights = Weights::new(q_w.clone(), r_w.clone()).unwrap();
    let mut solver = ActiveSetWls::new(weights, ActiveSetSettings::default().with_warm_start(WarmStart::Empty));
    let mut out = Allocation::new(Dyn(n));
    let mut cases = Vec::with_capacity(count);
    while cases.len() < count {
        let c = Case {
            j: DMatrix::from_fn(m, n, |_, _| rng.random_range(-1.0..1.0)),
            q_w: q_w.clone(),
            r_w: r_w.clone(),
            command: DVector::from_fn(n, |_, _| rng.random_range(-1.0..1.0)),
            lower: DVector::from_fn(n, |_, _| -rng.random_range(0.3..1.5)),
            upper: DVector::from_fn(n, |_, _| rng.random_range(0.3..1.5)),
        };
        let b = c.bounds();
        solver
            .allocate(&Problem::ideal(&c.j, &c.command, &b), &mut out)
            .unwrap();
        if out.info.saturations.len() == held {
            cases.push(c);
        }
    }
    Family {
        name: format!("rand{m}x{n}_held{held}"),
        cases,
    }
}

/// The families of issue 19, in the order of its table: the paper's saturated arm ticks, random
/// 6 × 6 with 2 held at the optimum (200), 6 × 12 with 3 (200), 12 × 32 with 8 (100).
#[allow(dead_code)]
pub fn issue19() -> Vec<Family> {
    vec![
        paper_saturated_ticks(),
        held_family(6, 6, 2, 200, 1962),
        held_family(6, 12, 3, 200, 19612),
        held_family(12, 32, 8, 100, 191232),
    ]
}
