//! `[solver] horizon`: the shipped scenario files with a receding-horizon case, the issue's table
//! run by the project's own scenario code, every applied command audited against the stated
//! limits (`admissible`, from the commands, not from the boxes).

use std::path::Path;

use windup_scenario::{HorizonLength, Scenario, Summary};

fn text(name: &str) -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{name}.toml"))).unwrap()
}

/// A shipped scenario with `horizon = value` added to its `[solver]` table.
fn with_horizon(name: &str, value: &str) -> Scenario {
    let mut t = text(name);
    if t.contains("[solver]") {
        t = t.replace("[solver]", &format!("[solver]\nhorizon = {value}"));
    } else {
        t.push_str(&format!("\n[solver]\nhorizon = {value}\n"));
    }
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    Scenario::parse(&t, &format!("{name}.toml"), &dir).unwrap()
}

fn arm_horizon(name: &str, value: &str) -> (f64, f64) {
    let report = with_horizon(name, value).execute().unwrap();
    let Summary::Arm(arm) = &report.summary else {
        panic!("an arm scenario")
    };
    let h = arm.horizon.as_ref().expect("a horizon case");
    assert!(h.admissible, "{name}, horizon {value}: a command broke a stated limit");
    // The CSV carries the case: its error column agrees with the summary.
    let col = report.table.column("horizon_position_error").unwrap();
    assert_eq!(col.iter().copied().fold(0.0, f64::max), h.max_error);
    (h.max_error, h.final_error)
}

#[test]
fn the_rate_limit_scenario_meets_the_issue_table() {
    let (h5, _) = arm_horizon("rate-limit", "5");
    let (h20, _) = arm_horizon("rate-limit", "20");
    let (all, last) = arm_horizon("rate-limit", "\"all\"");
    assert!(h5 <= 0.0011, "H = 5: {h5} in");
    assert!(h20 <= 0.0005, "H = 20: {h20} in");
    assert!(all <= 0.0005 && last <= 1e-6, "whole move: {all}, final {last} in");
}

#[test]
fn the_position_limit_scenario_is_no_worse_than_the_refined_run() {
    for h in ["10", "20", "\"all\""] {
        let (max, last) = arm_horizon("position-limit", h);
        assert!(max <= 0.0015 && last <= 0.0005, "H = {h}: max {max}, final {last} in");
    }
}

#[test]
fn the_puma_scenario_planned_whole_stays_within_26_mm() {
    let (max, last) = arm_horizon("puma560", "\"all\"");
    assert!(max <= 0.026, "max {max} m");
    assert!(last <= 0.01, "final {last} m");
}

#[test]
fn a_linear_plant_plans_too_and_keeps_its_limits() {
    let s = with_horizon("hexacopter-motor-failure", "10");
    let run = s.run_linear_horizon(HorizonLength::Ticks(10)).unwrap();
    assert!(run.admissible);
    let report = s.execute().unwrap();
    let Summary::Linear(l) = &report.summary else {
        panic!("a linear scenario")
    };
    let h = l.horizon.as_ref().unwrap();
    assert_eq!((h.max_error, h.admissible), (run.max_error, true));
    // After the motor loss the surviving rotors can make the wrench: the plan ends on it, as
    // the per-tick allocators do (README: final 0.0008 compensated).
    assert!(run.final_error <= 1e-3, "final {}", run.final_error);
    assert!(
        run.max_error <= l.summary.max_output_error.compensated + 1e-9,
        "{} vs {}",
        run.max_error,
        l.summary.max_output_error.compensated
    );
    assert!(report.table.columns.iter().any(|c| c == "horizon_u6"));
    // The arm entry point refuses a linear plant, and the other way round.
    assert!(s.run_arm_horizon(HorizonLength::All).is_err());
    assert!(with_horizon("rate-limit", "3")
        .run_linear_horizon(HorizonLength::All)
        .is_err());
}

#[test]
fn a_bad_horizon_is_refused_at_its_line() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    for (value, message) in [
        ("0", "expected a number of ticks"),
        ("\"some\"", "expected a number of ticks"),
        ("2.5", "expected"),
    ] {
        let t = text("rate-limit").replace("[solver]", &format!("[solver]\nhorizon = {value}"));
        let e = Scenario::parse(&t, "rate-limit.toml", &dir).err().expect("refused");
        assert_eq!(e.key.as_deref(), Some("solver.horizon"), "{value}");
        assert!(e.message.contains(message), "{value}: {}", e.message);
        assert_eq!(
            e.line,
            Some(t.lines().position(|l| l.starts_with("horizon")).unwrap() + 1)
        );
    }
    let urdf = text("panda-joint-limit");
    let t = if urdf.contains("[solver]") {
        urdf.replace("[solver]", "[solver]\nhorizon = 5")
    } else {
        urdf + "\n[solver]\nhorizon = 5\n"
    };
    let e = Scenario::parse(&t, "panda-joint-limit.toml", &dir)
        .err()
        .expect("refused");
    assert!(e.message.contains("arm and linear plants"), "{}", e.message);
}

#[test]
fn the_horizon_case_keeps_out_of_a_half_space_and_holds_a_jammed_joint() {
    let report = with_horizon("obstacle", "10").execute().unwrap();
    let Summary::Arm(arm) = &report.summary else {
        panic!("an arm scenario")
    };
    let h = arm.horizon.as_ref().unwrap();
    let k = &arm.keep_outs[0];
    let c = k.min_clearance_horizon.expect("the horizon case's clearance");
    assert!(c >= 0.0 && h.admissible, "clearance {c}");
    // The fault jams the shoulder at 0.3 s; the audit checks it stays there.
    let report = with_horizon("frozen-joint", "10").execute().unwrap();
    let Summary::Arm(arm) = &report.summary else {
        panic!("an arm scenario")
    };
    assert!(arm.horizon.as_ref().unwrap().admissible);
}
