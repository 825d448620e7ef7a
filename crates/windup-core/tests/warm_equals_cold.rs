//! A warm-started allocator answers, on every tick of a trajectory, what its cold solve of that
//! tick alone answers: J drifting, J fixed while the demand moves, J jumping mid-run; sizes
//! 4 × 3 to 8 × 12; levels whose singular values spread from 1 to 1e-8; several scaled levels;
//! failed actuators. The prioritised answers also meet the lexicographic KKT conditions by an
//! independent checker, and both of the prioritised allocator's paths are reached.

use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::{DVector, Dyn};
use proptest::prelude::{prop_assert, prop_assert_ne};
use proptest::test_runner::TestCaseError;
use windup_core::{
    ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, Level, Limit, Prioritized, PrioritizedSettings,
    Problem, TickPath, TickStatus, WarmStart, Weights,
};
use windup_testkit::lexkkt::{projected_spreads, LexProblem};
use windup_testkit::trajectory::{runner, trajectory, Trajectory};

/// The rank tolerance τ of the default settings: answers whose decided matrices have a
/// singular value (relative to the level's largest) within 100× of it either way are excepted
/// from the comparison (1000× below it: the rule's own cut lies between τ/√rows and τ).
const TAU: f64 = windup_core::RANK_TOLERANCE;

/// The spreads a level is drawn with.
const SPREADS: &[f64] = &[1.0, 0.3, 1e-2, 1e-4, 1e-6, 1e-8];

fn levels(t: &Trajectory) -> Vec<Level> {
    t.levels
        .iter()
        .map(|(r, s)| Level::new(r.clone()).with_scale(*s))
        .collect()
}

fn bounds(t: &Trajectory) -> Bounds<Dyn> {
    Bounds::from_bounds(t.lower.clone(), t.upper.clone(), Limit::Position).unwrap()
}

/// What the comparison of one tick found.
#[derive(Default)]
struct Tally {
    ticks: AtomicUsize,
    excepted: AtomicUsize,
    /// Ticks and excepted ticks by the draw's smallest level spread (the index in `SPREADS`).
    by_spread: [(AtomicUsize, AtomicUsize); 6],
    kept: AtomicUsize,
    active_set: AtomicUsize,
    /// Cold ticks without scaled levels whose guess was the optimum's working set (the kept
    /// path), and those whose guess was dropped for the violators (the active set).
    guess_kept: AtomicUsize,
    guess_dropped: AtomicUsize,
    /// Compared ticks whose KKT conditions were asserted (every decision ≥ 100× from τ).
    kkt_checked: AtomicUsize,
    /// The worst KKT violation (in 1e-15) where asserted, and where a decision sat 10–100× from τ.
    worst_kkt_femto: AtomicUsize,
    worst_kkt_near_femto: AtomicUsize,
}

/// The α of each scaled level in the order of the levels.
fn alphas(solver: &Prioritized<Dyn, Dyn>) -> Vec<f64> {
    solver.reports().iter().filter_map(|r| r.alpha).collect()
}

fn prioritized_trajectory(t: &Trajectory, tally: &Tally) -> Result<(), TestCaseError> {
    let b = bounds(t);
    let weights = Weights::new(t.q_w.clone(), t.r_w.clone()).unwrap();
    let mut warm = Prioritized::new(weights.clone(), &levels(t), PrioritizedSettings::default()).unwrap();
    let (mut a, mut z) = (Allocation::new(Dyn(t.n())), Allocation::new(Dyn(t.n())));
    let span = 1.0 + t.lower.amax().max(t.upper.amax());
    for tick in 0..t.ticks {
        let (j, v) = t.tick(tick);
        let p = Problem::target(&j, &v, &t.preferred, &b);
        let status = warm.allocate(&p, &mut a).unwrap();
        prop_assert_ne!(status, TickStatus::IterationLimit, "tick {}", tick);
        let mut cold = Prioritized::new(weights.clone(), &levels(t), PrioritizedSettings::default()).unwrap();
        cold.allocate(&p, &mut z).unwrap();
        match warm.last_path() {
            TickPath::Kept => tally.kept.fetch_add(1, Ordering::Relaxed),
            _ => tally.active_set.fetch_add(1, Ordering::Relaxed),
        };
        match (cold.last_path(), t.levels.iter().any(|l| l.1)) {
            (_, true) => 0,
            (TickPath::Kept, _) => tally.guess_kept.fetch_add(1, Ordering::Relaxed),
            _ => tally.guess_dropped.fetch_add(1, Ordering::Relaxed),
        };
        tally.ticks.fetch_add(1, Ordering::Relaxed);
        let lex = LexProblem {
            j: &j,
            v: &v,
            q_w: &t.q_w,
            r_w: &t.r_w,
            preferred: &t.preferred,
            lower: &t.lower,
            upper: &t.upper,
            levels: &t.levels,
        };
        // The conditioning the answers are decided on: every sub-level's singular values on the
        // variables free at either answer, projected past the rows above.
        let (aw, ac) = (alphas(&warm), alphas(&cold));
        let spreads = projected_spreads(&lex, &[(&a.command, &aw), (&z.command, &ac)]);
        // Within 100× of τ either way, a singular value is decided by round-off. The rank margin
        // also sees a decision the iterations took on the way, which the answers do not show;
        // it measures pivots, which sit within a small factor of the singular values, so the
        // answers are compared from 10× on and the KKT conditions asserted from 100× on.
        let window = spreads
            .iter()
            .flatten()
            .any(|&s| s > TAU / 1000.0 && s < TAU * 100.0 * (1.0 - 1e-3));
        let margin = warm.rank_margin().min(cold.rank_margin());
        let near = window || margin < 10.0;
        let class = SPREADS
            .iter()
            .position(|&s| s <= t.spread())
            .unwrap_or(SPREADS.len() - 1);
        tally.by_spread[class].0.fetch_add(1, Ordering::Relaxed);
        if near {
            tally.excepted.fetch_add(1, Ordering::Relaxed);
            tally.by_spread[class].1.fetch_add(1, Ordering::Relaxed);
            continue;
        }
        let s = spreads
            .iter()
            .flatten()
            .copied()
            .filter(|&s| s >= TAU * 100.0)
            .fold(1.0f64, f64::min)
            .min(t.spread().max(TAU * 100.0));
        let tol = (10.0 * f64::EPSILON / (s * s)).max(1e-9);
        let gap = (&a.command - &z.command).amax();
        prop_assert!(
            gap <= tol * span,
            "tick {tick} of draw {:?}: warm {} vs cold {} (gap {gap:e}, tolerance {:e}, spread {s:e}, path {:?})",
            t.draw,
            a.command,
            z.command,
            tol * span,
            warm.last_path()
        );
        for (w, c) in alphas(&warm).iter().zip(alphas(&cold)) {
            prop_assert!((w - c).abs() <= tol, "tick {tick}: α {w} vs {c}");
        }
        let (kkt, _) = lex.violation(&a.command, &alphas(&warm));
        let femto = (kkt * 1e15) as usize;
        if margin < 100.0 {
            tally.worst_kkt_near_femto.fetch_max(femto, Ordering::Relaxed);
            continue;
        }
        tally.kkt_checked.fetch_add(1, Ordering::Relaxed);
        tally.worst_kkt_femto.fetch_max(femto, Ordering::Relaxed);
        prop_assert!(
            kkt <= 1e-9,
            "tick {tick} of draw {:?}: lexicographic KKT violation {kkt:e}: u = {}",
            t.draw,
            a.command
        );
    }
    Ok(())
}

/// Trajectories per test: 1000 (24 000 ticks, under two seconds), or `WINDUP_TRAJECTORIES`
/// for a longer search (20 000 pass).
fn cases() -> u32 {
    std::env::var("WINDUP_TRAJECTORIES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000)
}

#[test]
fn prioritized_warm_equals_cold_along_trajectories() {
    let tally = Tally::default();
    runner(cases())
        .run(&trajectory(4..=8, 3..=12, 24, 0.4, SPREADS), |t| {
            prioritized_trajectory(&t, &tally)
        })
        .unwrap();
    let (ticks, excepted) = (tally.ticks.into_inner(), tally.excepted.into_inner());
    let (kept, active) = (tally.kept.into_inner(), tally.active_set.into_inner());
    for ((ticks, excepted), spread) in tally.by_spread.iter().zip(SPREADS) {
        println!(
            "smallest level spread {spread:e}: {} of {} ticks excepted",
            excepted.load(Ordering::Relaxed),
            ticks.load(Ordering::Relaxed)
        );
    }
    println!(
        "{ticks} ticks: {excepted} excepted (a singular value within 100x of the rank tolerance, or a \
         pivot within 10x), {kept} on the kept working set, {active} on the active set; KKT asserted \
         on {} (worst {:e}), worst with a pivot 10-100x from it {:e}",
        tally.kkt_checked.into_inner(),
        tally.worst_kkt_femto.into_inner() as f64 * 1e-15,
        tally.worst_kkt_near_femto.into_inner() as f64 * 1e-15
    );
    let (guess_kept, guess_dropped) = (tally.guess_kept.into_inner(), tally.guess_dropped.into_inner());
    println!("cold ticks: the guess kept on {guess_kept}, dropped for the violators on {guess_dropped}");
    assert!(
        kept > 0 && active > 0 && guess_kept > 0 && guess_dropped > 0,
        "each path reached: kept {kept}, active set {active}; cold: guess kept {guess_kept}, dropped \
         {guess_dropped}"
    );
    assert!(excepted * 2 < ticks, "{excepted} of {ticks} ticks excepted");
}

/// The case of `../shared/cases/prioritized-history.json`: two ticks of an 8 × 12 problem
/// whose top level's singular values spread by 1e-4; fed both ticks, the allocator once answered
/// 0.67 away (in one actuator) from its cold solve of the second, each on the active-set path.
#[test]
fn prioritized_history_case() {
    let text = include_str!("data/prioritized-history.json");
    let case: serde_json::Value = serde_json::from_str(text).unwrap();
    let vector = |v: &serde_json::Value| {
        DVector::from_iterator(
            v.as_array().unwrap().len(),
            v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()),
        )
    };
    let (q, r) = (vector(&case["Q"]), vector(&case["R"]));
    let (lower, upper, preferred) = (
        vector(&case["lower"]),
        vector(&case["upper"]),
        vector(&case["preferred"]),
    );
    let scale: Vec<bool> = case["scale"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_bool().unwrap())
        .collect();
    let level_rows: Vec<(Vec<usize>, bool)> = case["levels"]
        .as_array()
        .unwrap()
        .iter()
        .zip(&scale)
        .map(|(l, &s)| {
            (
                l.as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_u64().unwrap() as usize)
                    .collect(),
                s,
            )
        })
        .collect();
    let levels: Vec<Level> = level_rows
        .iter()
        .map(|(r, s)| Level::new(r.clone()).with_scale(*s))
        .collect();
    let ticks: Vec<(nalgebra::DMatrix<f64>, DVector<f64>)> = case["ticks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            let rows = t["J"].as_array().unwrap();
            let m = rows.len();
            let n = rows[0].as_array().unwrap().len();
            let j = nalgebra::DMatrix::from_fn(m, n, |i, c| rows[i][c].as_f64().unwrap());
            (j, vector(&t["target"]))
        })
        .collect();
    let weights = Weights::new(q.clone(), r.clone()).unwrap();
    let b = Bounds::from_bounds(lower.clone(), upper.clone(), Limit::Position).unwrap();
    let n = r.len();
    let mut warm = Prioritized::new(weights.clone(), &levels, PrioritizedSettings::default()).unwrap();
    let mut out = Allocation::new(Dyn(n));
    for (j, v) in &ticks {
        warm.allocate(&Problem::target(j, v, &preferred, &b), &mut out).unwrap();
    }
    let (j, v) = ticks.last().unwrap();
    let mut cold = Prioritized::new(weights, &levels, PrioritizedSettings::default()).unwrap();
    let mut fresh = Allocation::new(Dyn(n));
    cold.allocate(&Problem::target(j, v, &preferred, &b), &mut fresh)
        .unwrap();
    let gap = (&out.command - &fresh.command).amax();
    assert!(
        gap <= 1e-6,
        "warm {} vs cold {} (gap {gap:e})",
        out.command,
        fresh.command
    );
    let lex = LexProblem {
        j,
        v,
        q_w: &q,
        r_w: &r,
        preferred: &preferred,
        lower: &lower,
        upper: &upper,
        levels: &level_rows,
    };
    let (kkt, priced) = lex.violation(&fresh.command, &alphas(&cold));
    assert!(
        kkt <= 1e-9,
        "lexicographic KKT violation {kkt:e} ({priced} sub-levels priced)"
    );
}

fn single_level_trajectory(t: &Trajectory) -> Result<(), TestCaseError> {
    let b = bounds(t);
    let weights = Weights::new(t.q_w.clone(), t.r_w.clone()).unwrap();
    let mut warm = ActiveSetWls::new(weights.clone(), ActiveSetSettings::default());
    let (mut a, mut z) = (Allocation::new(Dyn(t.n())), Allocation::new(Dyn(t.n())));
    let span = 1.0 + t.lower.amax().max(t.upper.amax());
    for tick in 0..t.ticks {
        let (j, v) = t.tick(tick);
        let p = Problem::target(&j, &v, &t.preferred, &b);
        prop_assert_ne!(warm.allocate(&p, &mut a).unwrap(), TickStatus::IterationLimit);
        let mut cold = ActiveSetWls::new(
            weights.clone(),
            ActiveSetSettings::default().with_warm_start(WarmStart::Empty),
        );
        cold.allocate(&p, &mut z).unwrap();
        let gap = (&a.command - &z.command).amax();
        prop_assert!(
            gap <= 1e-9 * span,
            "tick {tick}: warm {} vs cold {} (gap {gap:e})",
            a.command,
            z.command
        );
    }
    Ok(())
}

#[test]
fn single_level_warm_equals_cold_along_trajectories() {
    runner(cases())
        .run(&trajectory(4..=8, 3..=12, 24, 0.0, SPREADS), |t| {
            single_level_trajectory(&t)
        })
        .unwrap();
}

/// One trajectory of the prioritised test, tick by tick, for a failure's draw given as
/// `WINDUP_DRAW=m,n,motion,seed` (`cargo test --test warm_equals_cold -- --ignored --nocapture`).
#[test]
#[ignore]
fn replay_draw() {
    let Ok(spec) = std::env::var("WINDUP_DRAW") else { return };
    let f: Vec<u64> = spec.split(',').map(|x| x.trim().parse().unwrap()).collect();
    let t = windup_testkit::trajectory::draw((f[0] as usize, f[1] as usize, f[2] as u8, f[3]), 24, 0.4, SPREADS);
    println!(
        "levels {:?} spreads {:?} motion {:?}",
        t.levels,
        t.spreads,
        std::mem::discriminant(&t.motion)
    );
    let b = bounds(&t);
    let weights = Weights::new(t.q_w.clone(), t.r_w.clone()).unwrap();
    let mut warm = Prioritized::new(weights.clone(), &levels(&t), PrioritizedSettings::default()).unwrap();
    let (mut a, mut z) = (Allocation::new(Dyn(t.n())), Allocation::new(Dyn(t.n())));
    for tick in 0..t.ticks {
        let (j, v) = t.tick(tick);
        let p = Problem::target(&j, &v, &t.preferred, &b);
        warm.allocate(&p, &mut a).unwrap();
        let mut cold = Prioritized::new(weights.clone(), &levels(&t), PrioritizedSettings::default()).unwrap();
        cold.allocate(&p, &mut z).unwrap();
        let lex = LexProblem {
            j: &j,
            v: &v,
            q_w: &t.q_w,
            r_w: &t.r_w,
            preferred: &t.preferred,
            lower: &t.lower,
            upper: &t.upper,
            levels: &t.levels,
        };
        let gap = (&a.command - &z.command).amax();
        println!(
            "tick {tick}: gap {gap:e} path {:?} it {}/{}",
            warm.last_path(),
            a.info.iterations,
            z.info.iterations
        );
        println!(
            "  warm {:?} α {:?} kkt {:?}",
            a.command.as_slice(),
            alphas(&warm),
            lex.violation(&a.command, &alphas(&warm))
        );
        println!(
            "  cold {:?} α {:?} kkt {:?}",
            z.command.as_slice(),
            alphas(&cold),
            lex.violation(&z.command, &alphas(&cold))
        );
        println!(
            "  held warm {:?}",
            a.info
                .saturations
                .iter()
                .map(|s| (s.actuator, s.side, s.multiplier))
                .collect::<Vec<_>>()
        );
        println!(
            "  held cold {:?}",
            z.info
                .saturations
                .iter()
                .map(|s| (s.actuator, s.side, s.multiplier))
                .collect::<Vec<_>>()
        );
        println!(
            "  costs warm {:?}",
            warm.reports().iter().map(|r| r.cost).collect::<Vec<_>>()
        );
        println!(
            "  costs cold {:?}",
            cold.reports().iter().map(|r| r.cost).collect::<Vec<_>>()
        );
        let (aw, ac) = (alphas(&warm), alphas(&cold));
        println!(
            "  spreads {:?}",
            projected_spreads(&lex, &[(&a.command, &aw), (&z.command, &ac)])
        );
        for (k, (rows, scaled)) in t.levels.iter().enumerate() {
            if *scaled {
                let sub_a = |u: &DVector<f64>, al: f64| {
                    rows.iter()
                        .map(|&r| t.q_w[r] * ((&j * u)[r] - al * v[r]).powi(2))
                        .sum::<f64>()
                        .sqrt()
                };
                let k_alpha = t.levels[..k].iter().filter(|l| l.1).count();
                println!(
                    "  level {k} sub-a residual warm {:e} cold {:e}",
                    sub_a(&a.command, alphas(&warm)[k_alpha]),
                    sub_a(&z.command, alphas(&cold)[k_alpha])
                );
            }
        }
        println!(
            "  pinned warm {:?}",
            (0..t.n()).map(|i| warm.pinned_by(i)).collect::<Vec<_>>()
        );
        println!(
            "  pinned cold {:?}",
            (0..t.n()).map(|i| cold.pinned_by(i)).collect::<Vec<_>>()
        );
    }
}
