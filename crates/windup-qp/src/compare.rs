//! The allocators against Clarabel on the paper's ticks and on seeded random problems, each
//! answer certified by the KKT conditions of PI (what `windup compare` prints and writes).

use std::fmt::Write as _;
use std::time::Instant;

use crate::{lexicographic, ActiveSetQp, BoxQp, LexProblem, QpError, QpSettings};
use nalgebra::{DMatrix, DVector, Dyn};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use windup_arm::SerialArm;
use windup_core::{
    kkt_violation, ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, Clip, Level, Limit, MaskedGain,
    Prioritized, PrioritizedSettings, Problem, Side, Weights, WindupFeedback, WindupSettings,
};
use windup_sim::paper::{reproduce, Example, PaperSettings};

/// One allocation problem (dynamic sizes).
struct Case {
    j: DMatrix<f64>,
    weights: Weights<Dyn, Dyn>,
    command: DVector<f64>,
    bounds: Bounds<Dyn>,
}

/// A run of problems solved in sequence (a trajectory, so that the stable order carries over).
struct Sequence {
    name: String,
    cases: Vec<Case>,
}

fn paper_sequences(settings: &PaperSettings) -> Result<Vec<Sequence>, CompareError> {
    let arm = SerialArm::elbow();
    let w = Weights::new(
        DVector::from_vec(vec![100.0, 100.0, 100.0, 1.0, 1.0, 1.0]),
        DVector::from_element(6, 10.0),
    )
    .expect("paper weights are valid");
    Example::ALL
        .iter()
        .map(|&ex| {
            let rep = reproduce(&arm, ex, settings).map_err(|e| CompareError::Solve(e.to_string()))?;
            let cases = rep
                .compensated
                .iter()
                .map(|r| {
                    let j = arm.jacobian(&r.ideal);
                    let mut bounds = Bounds::unbounded(Dyn(6));
                    bounds.lower.copy_from_slice(r.bounds.lower.as_slice());
                    bounds.upper.copy_from_slice(r.bounds.upper.as_slice());
                    bounds.lower_limit.copy_from_slice(r.bounds.lower_limit.as_slice());
                    bounds.upper_limit.copy_from_slice(r.bounds.upper_limit.as_slice());
                    Case {
                        j: DMatrix::from_column_slice(6, 6, j.as_slice()),
                        weights: w.clone(),
                        command: DVector::from_column_slice(r.ideal.as_slice()),
                        bounds,
                    }
                })
                .collect();
            Ok(Sequence {
                name: ex.name().to_string(),
                cases,
            })
        })
        .collect()
}

/// Redundant allocation problems: m outputs ≤ n actuators ≤ 8, J entries in [−1, 1], Q in
/// [0.5, 10], R in [0.01, 1], commands in [−2, 2], boxes around 0 with half-widths in [0.3, 1.5].
fn random_case(rng: &mut StdRng) -> Case {
    let m = rng.random_range(2..=6);
    let n = rng.random_range(m..=8);
    let j = DMatrix::from_fn(m, n, |_, _| rng.random_range(-1.0..1.0));
    let q = DVector::from_fn(m, |_, _| rng.random_range(0.5..10.0));
    let r = DVector::from_fn(n, |_, _| rng.random_range(0.01..1.0));
    let command = DVector::from_fn(n, |_, _| rng.random_range(-2.0..2.0));
    let lower = DVector::from_fn(n, |_, _| -rng.random_range(0.3..1.5));
    let upper = DVector::from_fn(n, |_, _| rng.random_range(0.3..1.5));
    Case {
        j,
        weights: Weights::new(q, r).expect("ranges are valid"),
        command,
        bounds: Bounds::from_bounds(lower, upper, Limit::Position).expect("bounds of equal length"),
    }
}

/// One method's figures over the comparison.
#[derive(Debug, Default, Serialize)]
pub struct MethodStats {
    /// The allocator (`active-set`, `windup`, `masked`, `clip`).
    pub method: &'static str,
    /// Saturated cases where the method's command satisfies the KKT conditions of PI over the
    /// box to 1e-9 relative ([`windup_core::kkt_violation`]): an optimality certificate that
    /// needs no reference solver.
    pub optimal: usize,
    /// Largest KKT violation over all cases (relative).
    pub kkt_max: f64,
    /// Normalised gaps (PI − PI_opt)/(PI_clip − PI_opt) over saturated cases.
    #[serde(skip)]
    pub gaps: Vec<f64>,
    /// Median of `gaps`.
    pub gap_median: f64,
    /// 90th percentile of `gaps`.
    pub gap_p90: f64,
    /// Largest of `gaps`.
    pub gap_max: f64,
    /// Cases where PI is larger than plain clipping's.
    pub worse_than_clipping: usize,
    /// Time of every solve, ns.
    #[serde(skip)]
    pub times_ns: Vec<f64>,
    /// Median time per solve, µs.
    pub median_time_us: f64,
}

/// The comparison's figures (`compare.json`).
#[derive(Debug, Serialize)]
pub struct Report {
    /// `debug` or `release`: the build the times come from.
    pub build: &'static str,
    /// The random problems' seed.
    pub seed: u64,
    /// How many random problems.
    pub random_cases: usize,
    /// Ticks of the paper's two examples.
    pub paper_ticks: usize,
    /// Cases in which some actuator saturated.
    pub saturated_cases: usize,
    /// max |closed form (eq. 3 for the windup's held set) − active-set QP|, relative to 1 + |u|.
    pub max_closed_form_vs_active_qp: f64,
    /// Share of saturated cases where the sequential scheme is optimal (KKT).
    pub windup_optimal_share: f64,
    /// Share of saturated cases where the exact allocator is optimal (KKT).
    pub active_set_optimal_share: f64,
    /// Every method's figures.
    pub methods: Vec<MethodStats>,
    /// Cases where Clarabel's box-QP answer fails KKT by more than 1e-7 relative.
    pub box_qp_kkt_failures: usize,
    /// Largest KKT violation of Clarabel's box-QP answer.
    pub box_qp_kkt_max: f64,
    /// Clarabel box QP, median µs per solve.
    pub box_qp_median_time_us: f64,
    /// Clarabel active-set QP, median µs per solve.
    pub active_qp_median_time_us: f64,
    /// The prioritised allocator against the lexicographic Clarabel reference.
    pub prioritized: PrioritizedStats,
}

/// The prioritised allocator ([`windup_core::Prioritized`]) against [`lexicographic`] on random
/// problems of 2–3 levels (one in three with a direction-preserving level).
#[derive(Debug, Default, Serialize)]
pub struct PrioritizedStats {
    /// Random problems.
    pub cases: usize,
    /// Of them, problems where the Clarabel sequence did not solve (left out of the figures).
    pub reference_failures: usize,
    /// Of them, problems where some level's demand was not met.
    pub limited_cases: usize,
    /// max |u − u_ref| / (1 + |u_ref|).
    pub max_command_diff: f64,
    /// max over levels of (cost − cost_ref) / (1 + cost_ref): positive means the allocator's
    /// level is worse than the reference's.
    pub max_level_excess: f64,
    /// Levels (over all cases) whose cost exceeds the reference's by more than 1e-7 relative.
    pub worse_levels: usize,
    /// max |α − α_ref| over direction-preserving levels.
    pub max_alpha_diff: f64,
    /// Median µs per solve: the prioritised allocator (warm start off: independent problems).
    pub median_time_us: f64,
    /// Median µs per problem: the Clarabel sequence.
    pub reference_median_time_us: f64,
}

/// Fisher–Yates, from the last entry down.
fn shuffle(v: &mut [usize], rng: &mut StdRng) {
    for i in (1..v.len()).rev() {
        v.swap(i, rng.random_range(0..=i));
    }
}

/// One random prioritised problem: J, Q, R, v, u_p, box and levels.
fn random_levels(rng: &mut StdRng) -> (Case, DVector<f64>, Vec<Level>) {
    let case = random_case(rng);
    let m = case.j.nrows();
    let target = &case.j * &case.command;
    let mut rows: Vec<usize> = (0..m).collect();
    shuffle(&mut rows, rng);
    let count = rng.random_range(2..=m.min(3));
    let mut cuts: Vec<usize> = (1..m).collect();
    shuffle(&mut cuts, rng);
    cuts.truncate(count - 1);
    cuts.sort_unstable();
    cuts.push(m);
    let mut start = 0;
    let scaled = rng.random_range(0..3) == 0;
    let which = rng.random_range(0..count);
    let levels = cuts
        .iter()
        .enumerate()
        .map(|(k, &c)| {
            let l = Level::new(rows[start..c].to_vec()).with_scale(scaled && k == which);
            start = c;
            l
        })
        .collect();
    (case, target, levels)
}

fn compare_prioritized(random: usize, rng: &mut StdRng) -> Result<PrioritizedStats, CompareError> {
    let mut st = PrioritizedStats {
        cases: random,
        ..Default::default()
    };
    let (mut times, mut ref_times) = (Vec::new(), Vec::new());
    for k in 0..random {
        let (case, v, levels) = random_levels(rng);
        let n = case.command.len();
        let preferred = DVector::zeros(n);
        let err = |e: String| CompareError::Solve(format!("prioritized-{k}: {e}"));
        let settings = PrioritizedSettings::default().with_warm_start(windup_core::WarmStart::Violators);
        let mut solver = Prioritized::new(case.weights.clone(), &levels, settings).map_err(|e| err(e.to_string()))?;
        let mut out = Allocation::new(Dyn(n));
        let p = Problem::target(&case.j, &v, &preferred, &case.bounds);
        timed(&mut times, || solver.allocate(&p, &mut out)).map_err(|e| err(e.to_string()))?;
        let problem = LexProblem {
            jacobian: &case.j,
            q: case.weights.q(),
            r: case.weights.r(),
            target: &v,
            preferred: &preferred,
            lower: &case.bounds.lower,
            upper: &case.bounds.upper,
        };
        // An interior-point reference that stops short (e.g. on a degenerate level's equality
        // rows) is counted, not compared.
        let Ok((u_ref, alphas)) = timed(&mut ref_times, || {
            lexicographic(&problem, &levels, &QpSettings::default())
        }) else {
            st.reference_failures += 1;
            continue;
        };
        st.max_command_diff = st
            .max_command_diff
            .max((&out.command - &u_ref).amax() / (1.0 + u_ref.amax()));
        if solver.first_limited().is_some() {
            st.limited_cases += 1;
        }
        let cost = |rows: &[usize], u: &DVector<f64>| {
            let e = &case.j * u - &v;
            0.5 * rows.iter().map(|&r| case.weights.q()[r] * e[r] * e[r]).sum::<f64>()
        };
        for (l, level) in levels.iter().enumerate() {
            let (mine, theirs) = (cost(level.rows(), &out.command), cost(level.rows(), &u_ref));
            let excess = (mine - theirs) / (1.0 + theirs);
            st.max_level_excess = st.max_level_excess.max(excess);
            if excess > 1e-7 {
                st.worse_levels += 1;
            }
            if let (Some(a), Some(b)) = (solver.reports()[l].alpha, alphas[l]) {
                st.max_alpha_diff = st.max_alpha_diff.max((a - b).abs());
            }
        }
    }
    times.sort_by(f64::total_cmp);
    ref_times.sort_by(f64::total_cmp);
    st.median_time_us = percentile(&times, 0.5) / 1e3;
    st.reference_median_time_us = percentile(&ref_times, 0.5) / 1e3;
    Ok(st)
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let k = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[k]
}

fn timed<T>(times: &mut Vec<f64>, f: impl FnOnce() -> T) -> T {
    let t = Instant::now();
    let r = f();
    times.push(t.elapsed().as_nanos() as f64);
    r
}

/// Run the comparison and write `compare.md` and `compare.json` into `out`.
/// Why a comparison stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CompareError {
    /// An allocator or reference failed on one problem (named).
    #[error("{0}")]
    Solve(String),
}

/// Solve both paper examples tick by tick and `random` seeded problems with every allocator and
/// the Clarabel references, and certify each answer by the KKT conditions of PI.
pub fn compare(random: usize, seed: u64, paper: &PaperSettings) -> Result<Report, CompareError> {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut sequences = paper_sequences(paper)?;
    let paper_ticks: usize = sequences.iter().map(|s| s.cases.len()).sum();
    // Random cases are independent problems: one sequence each, so no order carries over.
    sequences.extend((0..random).map(|k| Sequence {
        name: format!("random-{k}"),
        cases: vec![random_case(&mut rng)],
    }));

    let names = ["active-set", "windup", "masked", "clip"];
    let mut stats: Vec<MethodStats> = names
        .iter()
        .map(|&m| MethodStats {
            method: m,
            ..Default::default()
        })
        .collect();
    let (mut box_times, mut active_times) = (Vec::new(), Vec::new());
    let mut max_cf_vs_active: f64 = 0.0;
    let mut saturated_cases = 0;
    let (mut box_kkt_failures, mut box_kkt_max) = (0, 0.0_f64);

    for seq in &sequences {
        let n = seq.cases[0].command.len();
        let w = seq.cases[0].weights.clone();
        let mut exact = ActiveSetWls::new(w.clone(), ActiveSetSettings::default());
        let mut windup = WindupFeedback::new(w.clone(), WindupSettings::default());
        let mut closed_form = WindupFeedback::new(w.clone(), WindupSettings::default());
        let mut masked = MaskedGain::new(w.clone());
        let mut box_qp = BoxQp::new(w.clone(), QpSettings::default());
        let mut active_qp = ActiveSetQp::new(w.clone(), QpSettings::default());
        let mut outs: Vec<Allocation<Dyn>> = (0..7).map(|_| Allocation::new(Dyn(n))).collect();
        for case in &seq.cases {
            let p = Problem::ideal(&case.j, &case.command, &case.bounds);
            let [o_x, o_w, o_m, o_c, o_box, o_act, o_cf] = &mut outs[..] else {
                unreachable!("seven outputs")
            };
            let err = |e: windup_core::TickError| CompareError::Solve(format!("{}: {e}", seq.name));
            timed(&mut stats[0].times_ns, || exact.allocate(&p, o_x)).map_err(err)?;
            timed(&mut stats[1].times_ns, || windup.allocate(&p, o_w)).map_err(err)?;
            timed(&mut stats[2].times_ns, || masked.allocate(&p, o_m)).map_err(err)?;
            timed(&mut stats[3].times_ns, || {
                Allocate::<Dyn, Dyn>::allocate(&mut Clip, &p, o_c)
            })
            .map_err(err)?;
            let qerr = |e: QpError| CompareError::Solve(format!("{}: {e}", seq.name));
            timed(&mut box_times, || box_qp.allocate(&p, o_box)).map_err(err)?;
            let held: Vec<(usize, Side)> = o_w.info.saturations.iter().map(|s| (s.actuator, s.side)).collect();
            timed(&mut active_times, || {
                active_qp.solve_with_held(&p, &held, &mut o_act.command)
            })
            .map_err(qerr)?;
            closed_form.solve_with_held(&p, &held, &mut o_cf.command).map_err(err)?;
            let diff = (&o_cf.command - &o_act.command).amax() / (1.0 + o_act.command.amax());
            max_cf_vs_active = max_cf_vs_active.max(diff);

            // KKT certificates of PI over the box: v = J·q, u_p = clamp(q).
            let kkt = |u: &DVector<f64>| kkt_violation(&p, &case.weights, u);
            let box_kkt = kkt(&o_box.command);
            box_kkt_max = box_kkt_max.max(box_kkt);
            if box_kkt > 1e-7 {
                box_kkt_failures += 1;
            }
            let cost = |o: &Allocation<Dyn>| o.info.cost.unwrap_or(f64::NAN);
            let pi_opt = cost(o_box).min(cost(o_x));
            let pi_clip =
                windup_core::performance_index(&case.j, &case.weights, &case.command, &o_w.clipped, &o_w.clipped);
            let saturated = !o_w.info.saturations.is_empty() || !o_x.info.saturations.is_empty();
            if saturated {
                saturated_cases += 1;
            }
            for (s, o) in stats.iter_mut().zip([&*o_x, &*o_w, &*o_m, &*o_c]) {
                let pi = o.info.cost.unwrap_or(pi_clip);
                let violation = kkt(&o.command);
                s.kkt_max = s.kkt_max.max(violation);
                if saturated && violation <= 1e-9 {
                    s.optimal += 1;
                }
                if pi > pi_clip * (1.0 + 1e-12) + 1e-15 {
                    s.worse_than_clipping += 1;
                }
                let denom = pi_clip - pi_opt;
                if saturated && denom > 1e-12 * (1.0 + pi_clip) {
                    s.gaps.push(((pi - pi_opt) / denom).max(0.0));
                }
            }
        }
    }
    for s in &mut stats {
        s.gaps.sort_by(f64::total_cmp);
        s.gap_median = percentile(&s.gaps, 0.5);
        s.gap_p90 = percentile(&s.gaps, 0.9);
        s.gap_max = s.gaps.last().copied().unwrap_or(f64::NAN);
        s.times_ns.sort_by(f64::total_cmp);
        s.median_time_us = percentile(&s.times_ns, 0.5) / 1e3;
    }
    box_times.sort_by(f64::total_cmp);
    active_times.sort_by(f64::total_cmp);
    let prioritized = compare_prioritized(random, &mut rng)?;
    let report = Report {
        build: if cfg!(debug_assertions) { "debug" } else { "release" },
        seed,
        random_cases: random,
        paper_ticks,
        saturated_cases,
        max_closed_form_vs_active_qp: max_cf_vs_active,
        windup_optimal_share: stats[1].optimal as f64 / saturated_cases.max(1) as f64,
        active_set_optimal_share: stats[0].optimal as f64 / saturated_cases.max(1) as f64,
        methods: stats,
        box_qp_kkt_failures: box_kkt_failures,
        box_qp_kkt_max: box_kkt_max,
        box_qp_median_time_us: percentile(&box_times, 0.5) / 1e3,
        active_qp_median_time_us: percentile(&active_times, 0.5) / 1e3,
        prioritized,
    };
    Ok(report)
}

/// The report as the markdown of `compare.md`.
pub fn markdown(r: &Report) -> String {
    let mut m = String::new();
    let _ = writeln!(m, "# Closed forms against Clarabel\n");
    let _ = writeln!(
        m,
        "{} paper ticks (both examples) + {} random problems (seed {}), {} of them saturated; {} build.\n",
        r.paper_ticks, r.random_cases, r.seed, r.saturated_cases, r.build
    );
    let _ = writeln!(
        m,
        "max |closed form (eq. 3, windup's held set) − active-set QP| / (1 + |u|): **{:.2e}**\n",
        r.max_closed_form_vs_active_qp
    );
    let _ = writeln!(
        m,
        "| method | optimal by KKT (saturated cases) | max KKT violation | normalised gap median | p90 | max | worse than clipping | median time per solve |\n|---|---|---|---|---|---|---|---|"
    );
    for s in &r.methods {
        let _ = writeln!(
            m,
            "| {} | {} / {} ({:.1}%) | {:.1e} | {:.3} | {:.3} | {:.3} | {} | {:.2} µs |",
            s.method,
            s.optimal,
            r.saturated_cases,
            100.0 * s.optimal as f64 / r.saturated_cases.max(1) as f64,
            s.kkt_max,
            s.gap_median,
            s.gap_p90,
            s.gap_max,
            s.worse_than_clipping,
            s.median_time_us
        );
    }
    let _ = writeln!(
        m,
        "| Clarabel box QP | fails KKT (> 1e-7) in {} cases | {:.1e} | – | – | – | – | {:.2} µs |",
        r.box_qp_kkt_failures, r.box_qp_kkt_max, r.box_qp_median_time_us
    );
    let _ = writeln!(
        m,
        "| Clarabel active-set QP | – | – | – | – | – | {:.2} µs |\n",
        r.active_qp_median_time_us
    );
    let p = &r.prioritized;
    let _ = writeln!(
        m,
        "## Prioritised levels against a lexicographic Clarabel sequence\n\n{} random problems of 2–3 levels (one in three with a direction-preserving level; the Clarabel sequence failed on {} of them, left out), {} with a level not met: max |u − u_ref| / (1 + |u_ref|) **{:.1e}**, max level-cost excess over the reference {:.1e} relative ({} levels worse by more than 1e-7), max |α − α_ref| {:.1e}; median {:.2} µs per solve against {:.1} µs for the Clarabel sequence.\n",
        p.cases,
        p.reference_failures,
        p.limited_cases,
        p.max_command_diff,
        p.max_level_excess,
        p.worse_levels,
        p.max_alpha_diff,
        p.median_time_us,
        p.reference_median_time_us
    );
    let _ = writeln!(
        m,
        "Normalised gap = (PI − PI_opt)/(PI_clip − PI_opt), PI_opt the lower of the exact allocator's and Clarabel's cost: 0 is the optimum, 1 is plain clipping. PI(u) = ½‖J(u − q)‖²_Q + ½‖u − clamp(q)‖²_R. Optimal means the KKT conditions hold to 1e-9 relative (windup_core::kkt_violation)."
    );
    m
}
