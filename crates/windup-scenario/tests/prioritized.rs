//! The prioritised scenarios: after a rotor loss, [roll, pitch] > [thrust] > [yaw] holds the
//! roll and pitch torques exactly, the thrust as close as the box allows, and gives up yaw.

use std::path::Path;

use windup_scenario::{Scenario, Summary};

fn load(name: &str) -> Scenario {
    Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{name}.toml"))).unwrap()
}

/// Per tick from `from` on: the output errors ideal − compensated (PX4 rows) and the commands.
fn after(s: &Scenario, from: f64, n: usize) -> Vec<([f64; 6], Vec<f64>)> {
    let t = s.execute().unwrap().table;
    let col = |name: String| t.column(&name).unwrap_or_else(|| panic!("column {name}"));
    let time = col("time_s".into());
    let ideal: Vec<Vec<f64>> = (1..=6).map(|i| col(format!("ideal_y{i}"))).collect();
    let comp: Vec<Vec<f64>> = (1..=6).map(|i| col(format!("compensated_y{i}"))).collect();
    let u: Vec<Vec<f64>> = (1..=n).map(|i| col(format!("compensated_u{i}"))).collect();
    (0..time.len())
        .filter(|&k| time[k] >= from)
        .map(|k| {
            (
                core::array::from_fn(|r| ideal[r][k] - comp[r][k]),
                u.iter().map(|c| c[k]).collect(),
            )
        })
        .collect()
}

#[test]
fn quad_x_motor_failure_holds_roll_and_pitch_and_gives_up_yaw() {
    // Rotor 1 dies at 0.5 s; at 60 N/s the motors cross their 8 N range within 0.14 s.
    let s = load("quad-x-motor-failure-prioritized");
    let ticks = after(&s, 0.65, 4);
    assert!(ticks.len() > 30);
    for (e, u) in &ticks {
        assert!(
            e[0].abs() <= 1e-9 && e[1].abs() <= 1e-9,
            "roll/pitch torque error {e:?}"
        );
        // Thrust as close as the box allows: with rotor 1 dead, zero roll and pitch torque
        // force rotor 2 to 0, and rotors 3 and 4 are at their 8 N maximum.
        assert_eq!((u[1], u[2], u[3]), (0.0, 8.0, 8.0), "{u:?}");
        assert!(e[5] < 0.0, "thrust short of the demand: {e:?}");
        // Yaw given up: its full demand is unmet.
        assert!(e[2].abs() > 0.2, "yaw error {e:?}");
    }
    // The single-level exact allocator instead leaves a steady roll and pitch error.
    let Summary::Linear(l) = s.execute().unwrap().summary else {
        panic!("a multirotor summary")
    };
    let single = l.allocators.iter().find(|a| a.allocator == "active-set").unwrap();
    assert!(single.max_abs_error_per_output[0] > 0.1);
    assert!(l.allocators.iter().any(|a| a.allocator == "prioritized"));
}

#[test]
fn octo_opposite_pair_holds_roll_pitch_and_thrust() {
    let s = load("octo-opposite-pair-prioritized");
    let ticks = after(&s, 0.65, 8);
    assert!(ticks.len() > 30);
    for (e, _) in &ticks {
        assert!(
            e[0].abs() <= 1e-9 && e[1].abs() <= 1e-9,
            "roll/pitch torque error {e:?}"
        );
        // Six rotors are enough for thrust (and here yaw) once the transient is over.
        assert!(e[5].abs() <= 1e-9, "thrust error {e:?}");
    }
}

#[test]
fn yaw_saturated_climb_cuts_only_yaw() {
    let s = load("yaw-saturated-climb-prioritized");
    let ticks = after(&s, 0.0, 4);
    let mut yaw_cut = 0.0_f64;
    for (e, _) in &ticks {
        assert!(e[0].abs() <= 1e-9 && e[1].abs() <= 1e-9 && e[5].abs() <= 1e-9, "{e:?}");
        yaw_cut = yaw_cut.max(e[2].abs());
    }
    assert!(yaw_cut > 0.01, "the climb must saturate yaw ({yaw_cut})");
}

#[test]
fn bad_levels_are_refused_at_their_key() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/quad-x-motor-failure-prioritized.toml"),
    )
    .unwrap();
    let dir = Path::new(".");
    for (levels, says) in [
        (r#"[["roll", "pitch"], ["roll"]]"#, "in levels 0 and 1"),
        (r#"[["roll", "spin"]]"#, "unknown output `spin`"),
        (r#"[["roll"], []]"#, "names no outputs"),
        (r#"[[0, 17]]"#, "row 17"),
    ] {
        let bad = text.replace(r#"[["roll", "pitch"], ["thrust"], ["yaw"]]"#, levels);
        let err = Scenario::parse(&bad, "bad.toml", dir)
            .err()
            .expect("refused")
            .to_string();
        assert!(err.contains(says) && err.contains("solver.levels"), "{levels}: {err}");
    }
    let no_method = text.replace("method = \"prioritized\"", "");
    let err = Scenario::parse(&no_method, "bad.toml", dir)
        .err()
        .expect("refused")
        .to_string();
    assert!(err.contains("only used with"), "{err}");
}

#[test]
fn the_summary_leads_with_what_the_priorities_buy() {
    // Ranked by the weighted wrench error the prioritised allocator looks worse than the
    // single-level one; per axis it is the only one that ends with roll and pitch met.
    for name in ["quad-x-motor-failure-prioritized", "octo-opposite-pair-prioritized"] {
        let report = load(name).execute().unwrap();
        let Summary::Linear(l) = &report.summary else {
            panic!("a multirotor summary")
        };
        let axis = |allocator: &str, axis: &str| {
            let a = l.allocators.iter().find(|a| a.allocator == allocator).unwrap();
            a.unmet.iter().find(|u| u.axis == axis).unwrap().clone()
        };
        for a in ["roll", "pitch"] {
            assert!(
                axis("prioritized", a).last <= 1e-9,
                "{name} {a}: {:?}",
                axis("prioritized", a)
            );
        }
        assert!(
            report.text.starts_with(&format!("{name}: unmet demand per axis")),
            "{}",
            report.text
        );
    }
    let report = load("quad-x-motor-failure-prioritized").execute().unwrap();
    let Summary::Linear(l) = &report.summary else { panic!() };
    let single = l.allocators.iter().find(|a| a.allocator == "active-set").unwrap();
    assert!(single.unmet.iter().find(|u| u.axis == "roll").unwrap().last > 0.1);
    assert_eq!(
        single.unmet.iter().map(|u| u.unit).collect::<Vec<_>>(),
        ["N·m", "N·m", "N·m", "N"]
    );
}
