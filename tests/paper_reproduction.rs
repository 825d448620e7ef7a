//! Acceptance of the reproduction of NASA TM-107330's two examples (issue: foundation).

use windup::arm::SerialArm;
use windup::core::nalgebra::{SVector, U6};
use windup::core::{OrderPolicy, WindupSettings};
use windup::sim::audit::{audit, Broken, StatedLimits};
use windup::sim::paper::{fk_check, joints_from_deg, reproduce, Example, ExampleSummary, PaperSettings, Reproduction};
use windup::sim::Compensation;

fn run(ex: Example) -> (Reproduction, ExampleSummary) {
    let rep = reproduce(&SerialArm::elbow(), ex, &PaperSettings::default()).expect("reproduction runs");
    let s = rep.summary();
    (rep, s)
}

fn span<'a>(s: &'a ExampleSummary, joint: usize, kind: &str) -> &'a windup::sim::paper::SaturationSpan {
    s.saturations
        .iter()
        .find(|x| x.joint == joint && x.kind == kind)
        .unwrap_or_else(|| panic!("q{joint} never hits its {kind} limit: {:?}", s.saturations))
}

#[test]
fn forward_kinematics_matches_all_four_printed_matrices() {
    let checks = fk_check(&SerialArm::elbow());
    assert_eq!(checks.len(), 4);
    for c in checks {
        assert!(
            c.max_abs_diff <= 0.01,
            "{} {}: max diff {}",
            c.example,
            c.pose,
            c.max_abs_diff
        );
    }
}

#[test]
fn rate_limit_example_matches_the_paper() {
    let (rep, s) = run(Example::RateLimit);
    assert_eq!(rep.ideal.len(), 51);
    let q3 = span(&s, 3, "rate");
    let q2 = span(&s, 2, "rate");
    // q3 first, about a third of the way through (samples 0..50).
    assert!(
        q3.first_sample < q2.first_sample,
        "q3 {q3:?} must rate-limit before q2 {q2:?}"
    );
    assert!(
        (12..=22).contains(&q3.first_sample),
        "q3 first rate-limits at sample {}",
        q3.first_sample
    );
    // q2 comes off before q3 does.
    assert!(
        q2.last_sample < q3.last_sample,
        "q2 {q2:?} must come off before q3 {q3:?}"
    );
    assert!(q3.last_sample < 50, "q3 must come off before the end");
    let ratio = s.max_position_error.compensated / s.max_position_error.uncompensated;
    assert!(ratio <= 0.05, "compensated/uncompensated max position error = {ratio}");
    assert!(s.admissible);
}

#[test]
fn position_limit_example_matches_the_paper() {
    let (_, s) = run(Example::PositionLimit);
    let q3 = span(&s, 3, "position");
    assert!(
        (20..=27).contains(&q3.first_sample),
        "q3 hits its position limit at sample {}",
        q3.first_sample
    );
    assert_eq!(q3.last_sample, 50, "q3 stays on its position limit to the end");
    let q4 = span(&s, 4, "rate");
    assert!(q4.first_sample >= q3.first_sample);
    assert!(
        q4.samples >= 3,
        "q4 rides its rate limit for {} samples only",
        q4.samples
    );
    assert_eq!(
        q4.last_sample - q4.first_sample + 1,
        q4.samples,
        "q4's rate-limited samples are consecutive"
    );
    assert!(q4.last_sample < 50, "q4 comes off its rate limit");
    let max_ratio = s.max_position_error.compensated / s.max_position_error.uncompensated;
    let final_ratio = s.final_position_error.compensated / s.final_position_error.uncompensated;
    assert!(max_ratio <= 0.10, "max position error ratio {max_ratio}");
    assert!(final_ratio <= 0.10, "final position error ratio {final_ratio}");
    assert!(s.max_approach_error_deg.compensated <= s.max_approach_error_deg.uncompensated);
    assert!(s.admissible);
}

#[test]
fn every_command_keeps_the_paper_s_stated_limits() {
    for ex in Example::ALL {
        let settings = PaperSettings {
            refine: Some((
                Compensation::ActiveSet(windup::core::ActiveSetSettings::default()),
                windup::core::RefineSettings::default().with_max_refinements(2),
            )),
            ..PaperSettings::default()
        };
        let rep = reproduce(&SerialArm::elbow(), ex, &settings).expect("reproduction runs");
        let start = joints_from_deg(ex.start_deg());
        for (case, records) in [
            ("uncompensated", &rep.uncompensated),
            ("compensated", &rep.compensated),
            ("refined", &rep.refined),
        ] {
            assert!(!records.is_empty(), "{case}");
            let commands = records.iter().map(|r| &r.command);
            assert_eq!(
                audit(&start, commands, rep.dt, &table_one(), 1e-9),
                Ok(()),
                "{} {case}",
                ex.name()
            );
        }
    }
}

/// The paper's Table I, typed from its text (radians, radians per second): not the arm crate's
/// fields, so that a wrong limit there cannot hide a violation here.
fn table_one() -> StatedLimits<U6> {
    let deg = |v: [f64; 6]| SVector::<f64, 6>::from(v).map(f64::to_radians);
    StatedLimits {
        position: Some((
            deg([-90.0, 0.0, -90.0, -90.0, 0.0, -90.0]),
            deg([90.0, 180.0, 90.0, 90.0, 180.0, 90.0]),
        )),
        rate: Some(deg([90.0; 6])),
        ..StatedLimits::default()
    }
}

#[test]
fn the_audit_catches_a_command_nudged_past_a_stated_limit() {
    let rep = reproduce(&SerialArm::elbow(), Example::PositionLimit, &PaperSettings::default()).unwrap();
    let start = joints_from_deg(Example::PositionLimit.start_deg());
    let mut commands: Vec<_> = rep.compensated.iter().map(|r| r.command).collect();
    // θ3 rides its −90° stop from sample 24: a micro-radian further is a violation.
    let k = 40;
    assert!((commands[k][2] - (-90f64).to_radians()).abs() < 1e-12);
    commands[k][2] -= 1e-6;
    let v = audit(&start, &commands, rep.dt, &table_one(), 1e-9).unwrap_err();
    assert_eq!((v.tick, v.actuator, v.limit), (k, 2, Broken::Position));
    // And a step beyond 90°/s · 0.02 s on a free joint.
    let mut commands: Vec<_> = rep.compensated.iter().map(|r| r.command).collect();
    commands[10][0] += 2f64.to_radians();
    let v = audit(&start, &commands, rep.dt, &table_one(), 1e-9).unwrap_err();
    assert_eq!((v.tick, v.limit), (10, Broken::Rate));
}

#[test]
fn no_chatter_with_the_stable_order() {
    for ex in Example::ALL {
        let (_, s) = run(ex);
        for (j, &c) in s.rate_sign_changes.iter().enumerate() {
            assert!(c <= 2, "{}: joint {} rate changes sign {c} times", ex.name(), j + 1);
        }
    }
}

#[test]
fn re_sorting_by_overshoot_every_tick_chatters() {
    // The reason the stable order is the default: the ablation must show the limit cycle.
    let settings = PaperSettings {
        compensation: Compensation::Windup(WindupSettings::default().with_order(OrderPolicy::ByOvershoot)),
        ..Default::default()
    };
    let rep = reproduce(&SerialArm::elbow(), Example::PositionLimit, &settings).unwrap();
    let changes = Reproduction::rate_sign_changes(&rep.compensated);
    assert!(
        changes[3] > 2,
        "expected q4 to chatter when re-sorted every tick, got {changes:?}"
    );
}

#[test]
fn rows_have_the_documented_columns() {
    let (rep, _) = run(Example::RateLimit);
    let header = windup::sim::paper::Row::header(false);
    for col in [
        "sample",
        "time_s",
        "ideal_q1",
        "compensated_q6",
        "uncompensated_q3",
        "qstar_1",
        "ideal_x",
        "compensated_y",
        "uncompensated_z",
        "compensated_position_error",
        "uncompensated_position_error",
        "compensated_approach_error_deg",
        "uncompensated_approach_error_deg",
        "saturated",
    ] {
        assert!(header.iter().any(|h| h == col), "missing column {col}");
    }
    let rows = rep.rows();
    assert_eq!(rows.len(), 51);
    assert!(rows.iter().all(|r| r.record().len() == header.len()));
    assert!(rows.iter().any(|r| r.saturated.contains("q3:rate")));
}

#[test]
fn the_exact_allocator_on_the_paper_examples_needs_about_one_iteration_per_saturated_tick() {
    let arm = SerialArm::elbow();
    let settings = PaperSettings {
        compensation: Compensation::ActiveSet(windup::core::ActiveSetSettings::default()),
        ..PaperSettings::default()
    };
    let (mut saturated, mut iterations) = (0usize, 0usize);
    for ex in Example::ALL {
        let rep = reproduce(&arm, ex, &settings).unwrap();
        let s = rep.summary();
        assert!(s.admissible, "{}", ex.name());
        // The per-tick optimum of PI is not the best tracker of the trajectory (PI anchors R at
        // clamp(q) and J is a linearisation); it must still beat plain clipping by far.
        assert!(
            s.max_position_error.compensated < 0.2 * s.max_position_error.uncompensated,
            "{}: {} vs clipping {}",
            ex.name(),
            s.max_position_error.compensated,
            s.max_position_error.uncompensated
        );
        for r in rep.compensated.iter().filter(|r| !r.saturations.is_empty()) {
            saturated += 1;
            iterations += r.iterations;
        }
    }
    let mean = iterations as f64 / saturated as f64;
    assert!(saturated > 40, "{saturated} saturated ticks");
    assert!(
        mean <= 1.2,
        "mean iterations per saturated tick {mean} over {saturated} ticks"
    );
}

fn refined_settings(first: Compensation) -> PaperSettings {
    PaperSettings {
        refine: Some((first, windup::core::RefineSettings::default().with_max_refinements(2))),
        ..PaperSettings::default()
    }
}

#[test]
fn refinement_through_the_forward_kinematics_meets_the_papers_examples_targets() {
    let arm = SerialArm::elbow();
    for first in [
        Compensation::ActiveSet(windup::core::ActiveSetSettings::default()),
        // The paper's own scheme as the first answer: the corrections are the exact allocator's.
        Compensation::Windup(WindupSettings::default()),
    ] {
        for ex in Example::ALL {
            let rep = reproduce(&arm, ex, &refined_settings(first)).unwrap();
            let s = rep.summary();
            let r = s.refined.clone().expect("a refined case");
            assert!(r.admissible, "{}: refined command outside its box", ex.name());
            assert!(
                r.rate_sign_changes.iter().all(|&c| c <= 2),
                "{}: rate sign changes {:?}",
                ex.name(),
                r.rate_sign_changes
            );
            match ex {
                Example::PositionLimit => {
                    let unc = s.max_position_error.uncompensated;
                    assert!(r.max_position_error <= 0.01, "max {}", r.max_position_error);
                    assert!(
                        r.max_position_error <= 0.0012 * unc,
                        "{} of {unc}",
                        r.max_position_error
                    );
                    assert!(r.final_position_error <= 0.005, "final {}", r.final_position_error);
                    assert!(r.max_approach_error_deg <= 8.6, "approach {}", r.max_approach_error_deg);
                }
                Example::RateLimit => assert!(r.max_position_error <= 0.003, "max {}", r.max_position_error),
            }
            // The refinement's own bookkeeping: each tick ends no worse than its first answer.
            for t in &rep.refined {
                let info = t.refinement.expect("per-tick refinement info");
                assert!(info.error_after <= info.error_before);
                assert!(info.refinements <= 2);
            }
        }
    }
}

#[test]
fn without_refine_the_reproduction_has_no_refined_case() {
    let arm = SerialArm::elbow();
    let rep = reproduce(&arm, Example::PositionLimit, &PaperSettings::default()).unwrap();
    assert!(rep.refined.is_empty() && rep.summary().refined.is_none());
    assert_eq!(
        rep.rows()[0].record().len(),
        windup::sim::paper::Row::header(false).len()
    );
    let refined = reproduce(
        &arm,
        Example::PositionLimit,
        &refined_settings(Compensation::ActiveSet(windup::core::ActiveSetSettings::default())),
    )
    .unwrap();
    let header = windup::sim::paper::Row::header(true);
    assert!(header.iter().any(|h| h == "refined_q6"));
    assert!(refined.rows().iter().all(|r| r.record().len() == header.len()));
}

/// Every tick started cold, from the violators of the ideal command alone: on the paper's arm
/// the second violator is often a compensating joint that the first one's hold pulls back into
/// its box (or past its other side). The seeds are priced where the start stands (6 outputs,
/// at most 4 actuators free: the free ones cannot cancel the held ones' residual) and the
/// wrongly seeded ones released before the first solve (or held at their other side when their
/// own step crosses their rate box); the first subproblem answer prices the rest. With neither
/// it took 3.29 iterations per saturated tick (each wrong seed pushed a third joint out of the
/// box, to be held and released again), with the second alone 2.19, with both 1.44.
#[test]
fn a_cold_start_on_the_paper_examples_releases_wrongly_seeded_violators_at_once() {
    let arm = SerialArm::elbow();
    let cold = windup::core::ActiveSetSettings::default().with_warm_start(windup::core::WarmStart::Violators);
    let settings = PaperSettings {
        compensation: Compensation::ActiveSet(cold),
        ..PaperSettings::default()
    };
    let (mut saturated, mut iterations) = (0usize, 0usize);
    for ex in Example::ALL {
        let rep = reproduce(&arm, ex, &settings).unwrap();
        assert!(rep.summary().admissible, "{}", ex.name());
        for r in rep.compensated.iter().filter(|r| !r.saturations.is_empty()) {
            saturated += 1;
            iterations += r.iterations;
        }
    }
    let mean = iterations as f64 / saturated as f64;
    eprintln!("cold: {mean:.3} iterations per saturated tick over {saturated} ticks");
    assert!(saturated > 40, "{saturated} saturated ticks");
    assert!(
        mean <= 1.7,
        "mean iterations per saturated tick {mean} over {saturated} ticks"
    );
}
