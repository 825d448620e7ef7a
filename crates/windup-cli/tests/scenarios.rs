//! The shipped scenarios, and every refusal of a bad one.

use std::path::{Path, PathBuf};
use std::process::Command;

fn windup() -> Command {
    Command::new(env!("CARGO_BIN_EXE_windup"))
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A fresh directory for one call: the tests run in parallel in one process, and two of them
/// may run the same scenario (every scenario, and the multirotor comparison), so the name
/// carries a count as well as the process id.
fn scratch(name: &str) -> PathBuf {
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let d = std::env::temp_dir().join(format!("windup-scenario-test-{}-{call}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(scenario: &Path, out: &Path, figures: bool) -> serde_json::Value {
    let mut cmd = windup();
    cmd.arg("run").arg(scenario).arg("--out").arg(out);
    if !figures {
        cmd.arg("--no-figures");
    }
    let o = cmd.output().unwrap();
    assert!(
        o.status.success(),
        "{}: {}",
        scenario.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn csv_column(path: &Path, name: &str) -> Vec<f64> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let idx = r
        .headers()
        .unwrap()
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"));
    r.records().map(|rec| rec.unwrap()[idx].parse().unwrap()).collect()
}

#[test]
fn every_shipped_scenario_compensates_and_stays_admissible() {
    let dir = root().join("scenarios");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        count += 1;
        let out = scratch(p.file_stem().unwrap().to_str().unwrap());
        let s = run(&p, &out, false);
        let (c, u, ok) = match s.get("examples") {
            Some(ex) => (
                ex[0]["max_position_error"]["compensated"].as_f64().unwrap(),
                ex[0]["max_position_error"]["uncompensated"].as_f64().unwrap(),
                ex[0]["admissible"].as_bool().unwrap(),
            ),
            None if s["plant"] == "urdf" => (
                s["summary"]["compensated"]["max_position"].as_f64().unwrap(),
                s["summary"]["uncompensated"]["max_position"].as_f64().unwrap(),
                s["summary"]["admissible"].as_bool().unwrap(),
            ),
            None => (
                s["summary"]["max_output_error"]["compensated"].as_f64().unwrap(),
                s["summary"]["max_output_error"]["uncompensated"].as_f64().unwrap(),
                s["summary"]["admissible"].as_bool().unwrap(),
            ),
        };
        assert!(
            c < u,
            "{}: compensated error {c} is not below uncompensated {u}",
            p.display()
        );
        assert!(ok, "{}: a command left its box", p.display());
        let _ = std::fs::remove_dir_all(&out);
    }
    assert!(count >= 7, "expected the seven shipped scenarios, found {count}");
}

#[test]
fn paper_scenarios_equal_reproduce() {
    let rep = scratch("reproduce");
    let o = windup()
        .args(["reproduce", "--no-figures", "--out"])
        .arg(&rep)
        .output()
        .unwrap();
    assert!(o.status.success());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rep.join("summary.json")).unwrap()).unwrap();
    for (k, name) in ["rate-limit", "position-limit"].iter().enumerate() {
        let out = scratch(name);
        let s = run(&root().join(format!("scenarios/{name}.toml")), &out, false);
        let a = std::fs::read(rep.join(format!("{name}.csv"))).unwrap();
        let b = std::fs::read(out.join(format!("{name}.csv"))).unwrap();
        assert!(a == b, "{name}: scenario CSV differs from reproduce's");
        assert_eq!(s["examples"][0], summary["examples"][k]);
    }
}

#[test]
fn frozen_joint_holds_and_the_others_take_over() {
    let out = scratch("frozen");
    let s = run(&root().join("scenarios/frozen-joint.toml"), &out, true);
    let q2 = csv_column(&out.join("frozen-joint.csv"), "compensated_q2");
    let t = csv_column(&out.join("frozen-joint.csv"), "time_s");
    let k0 = t.iter().position(|&x| x >= 0.3 - 1e-9).unwrap();
    assert!(
        q2[k0..].iter().all(|&v| (v - q2[k0]).abs() < 1e-9),
        "joint 2 moved after its failure"
    );
    let ideal_q3 = csv_column(&out.join("frozen-joint.csv"), "ideal_q3");
    let comp_q3 = csv_column(&out.join("frozen-joint.csv"), "compensated_q3");
    assert!(
        (ideal_q3[40] - comp_q3[40]).abs() > 1.0,
        "the other joints must compensate"
    );
    assert!(s["examples"][0]["saturations"]
        .as_array()
        .unwrap()
        .iter()
        .any(|x| x["kind"] == "frozen" && x["joint"] == 2));
    assert!(out.join("joints.png").exists() && out.join("path3d.svg").exists());
}

#[test]
fn hexacopter_reports_the_px4_style_baseline() {
    let out = scratch("hexacopter");
    let s = run(&root().join("scenarios/hexacopter-motor-failure.toml"), &out, false);
    let px4 = &s["px4_style"];
    assert_eq!(px4["admissible"], true);
    assert!(
        px4["max_output_error"].as_f64().unwrap() < s["summary"]["max_output_error"]["uncompensated"].as_f64().unwrap()
    );
    // The frozen rotor stays at 0 N in the compensated run.
    let f1 = csv_column(&out.join("hexacopter-motor-failure.csv"), "compensated_u1");
    assert!(f1[50..].iter().all(|&v| v == 0.0));
}

#[test]
fn the_obstacle_is_never_entered() {
    let out = scratch("obstacle");
    let s = run(&root().join("scenarios/obstacle.toml"), &out, false);
    let k = &s["keep_outs"][0];
    assert_eq!(k["entered_compensated"], false);
    assert!(k["min_clearance_compensated"].as_f64().unwrap() >= 0.0);
    assert!(
        k["min_clearance_ideal"].as_f64().unwrap() < 0.0,
        "the ideal path must cross the floor for the test to mean anything"
    );
    let z = csv_column(&out.join("obstacle.csv"), "compensated_z");
    assert!(
        z.iter().all(|&v| v >= 24.0),
        "gripper z went below the floor: {:?}",
        z.iter().cloned().fold(f64::INFINITY, f64::min)
    );
}

/// Parse `text` as `<name>.toml` in-process; it must be refused, and the message must name the
/// file. The program prints this same message (see `a_refused_scenario_exits_with_one_line`).
fn refused(name: &str, text: &str) -> String {
    let dir = scratch(&format!("bad-{name}"));
    let file = format!("{name}.toml");
    let err = match windup_scenario::Scenario::parse(text, &file, &dir) {
        Ok(_) => panic!("{name} must be refused"),
        Err(e) => e.to_string(),
    };
    assert!(err.contains(&file), "{name}: message must name the file: {err}");
    err
}

#[test]
fn a_refused_scenario_exits_with_one_line() {
    let dir = scratch("bad-binary");
    let p = dir.join("binary.toml");
    std::fs::write(&p, GOOD.replace("dt = 0.1", "dt = -0.1")).unwrap();
    let o = windup()
        .arg("run")
        .arg(&p)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!o.status.success());
    assert!(!err.contains("panicked") && !err.contains("backtrace"), "{err}");
    assert!(err.contains("binary.toml:") && err.contains("trajectory.dt"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(!dir.join("out").exists(), "nothing is written for a refused scenario");
}

const GOOD: &str = r#"
name = "t"
[plant]
kind = "linear"
effectiveness = [[1.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
[limits]
lower = [-1.0, -1.0, -1.0]
upper = [1.0, 1.0, 1.0]
rate = [10.0, 10.0, 10.0]
[weights]
q = [1.0, 1.0]
r = [0.1, 0.1, 0.1]
[trajectory]
dt = 0.1
segment_duration = 1.0
waypoints = [[0.0, 0.0, 0.0], [2.0, 0.0, 0.5]]
"#;

#[test]
fn a_good_linear_scenario_runs() {
    let dir = scratch("good");
    let p = dir.join("good.toml");
    std::fs::write(&p, GOOD).unwrap();
    let s = run(&p, &dir.join("out"), true);
    assert!(
        s["summary"]["max_output_error"]["compensated"].as_f64().unwrap()
            < s["summary"]["max_output_error"]["uncompensated"].as_f64().unwrap()
    );
    assert!(dir.join("out/outputs.png").exists());
}

#[test]
fn malformed_scenarios_are_refused_with_file_key_and_line() {
    let e = refused("syntax", &GOOD.replace("dt = 0.1", "dt = = 0.1"));
    assert!(e.contains("syntax.toml:"), "{e}");
    let e = refused("unknown", &GOOD.replace("dt = 0.1", "dt = 0.1\nspeed = 3"));
    assert!(
        e.contains("unknown field") && e.contains("speed") && e.contains("unknown.toml:"),
        "{e}"
    );
    let e = refused("dims", &GOOD.replace("r = [0.1, 0.1, 0.1]", "r = [0.1, 0.1]"));
    assert!(e.contains("weights.r") && e.contains("dims.toml:12"), "{e}");
    let e = refused(
        "order",
        &GOOD.replace("lower = [-1.0, -1.0, -1.0]", "lower = [-1.0, 2.0, -1.0]"),
    );
    assert!(
        e.contains("limits") && e.contains("lower 2 > upper 1") && e.contains("order.toml:7"),
        "{e}"
    );
    let e = refused(
        "rate",
        &GOOD.replace("rate = [10.0, 10.0, 10.0]", "rate = [10.0, -1.0, 10.0]"),
    );
    assert!(e.contains("limits.rate") && e.contains("rate.toml:9"), "{e}");
    let e = refused("rzero", &GOOD.replace("r = [0.1, 0.1, 0.1]", "r = [0.1, 0.0, 0.1]"));
    assert!(
        e.contains("weights.r") && e.contains("R must be finite and > 0") && e.contains("rzero.toml:12"),
        "{e}"
    );
    let e = refused("qneg", &GOOD.replace("q = [1.0, 1.0]", "q = [1.0, -1.0]"));
    assert!(e.contains("weights.q") && e.contains("qneg.toml:11"), "{e}");
    let e = refused("kind", &GOOD.replace("kind = \"linear\"", "kind = \"submarine\""));
    assert!(e.contains("plant.kind") && e.contains("kind.toml:4"), "{e}");
    let e = refused(
        "jrow",
        &GOOD.replace("[[1.0, 1.0, 0.0], [0.0, 0.0, 1.0]]", "[[1.0, 1.0, 0.0], [0.0, 1.0]]"),
    );
    assert!(e.contains("plant.effectiveness") && e.contains("row 2"), "{e}");
    let e = refused("way", &GOOD.replace("[2.0, 0.0, 0.5]]", "[2.0, 0.0]]"));
    assert!(e.contains("trajectory.waypoints") && e.contains("way.toml:16"), "{e}");
    let e = refused("fault", &format!("{GOOD}\n[[faults]]\nactuator = 4\ntime = 0.1\n"));
    assert!(e.contains("faults[0].actuator"), "{e}");
    let e = refused("dt", &GOOD.replace("dt = 0.1", "dt = -0.1"));
    assert!(e.contains("trajectory.dt") && e.contains("dt.toml:14"), "{e}");
    // TOML has inf and nan literals: they must be refused, not reach a constructor.
    let e = refused(
        "infinterval",
        &format!("{GOOD}\n[[obstacles]]\nkind = \"joint-interval\"\njoint = 1\nlower = -inf\nupper = 0.5\n"),
    );
    assert!(e.contains("obstacles[0].lower"), "{e}");
    let e = refused(
        "inffault",
        &format!("{GOOD}\n[[faults]]\nactuator = 1\ntime = 0.1\nvalue = inf\n"),
    );
    assert!(e.contains("faults[0].value"), "{e}");
    let e = refused(
        "nanrate",
        &GOOD.replace("rate = [10.0, 10.0, 10.0]", "rate = [10.0, nan, 10.0]"),
    );
    assert!(e.contains("limits.rate") && e.contains("finite"), "{e}");
    let e = refused("missing", "name = \"x\"\n");
    assert!(e.contains("missing") && e.contains("plant"), "{e}");
    let dir = scratch("nofile");
    let o = windup().arg("run").arg(dir.join("absent.toml")).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("absent.toml"));
}

/// A shipped scenario with `[solver] refine = 2` appended, written into `dir`.
fn refined_copy(name: &str, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(root().join(format!("scenarios/{name}.toml"))).unwrap();
    assert!(!text.contains("[solver]"), "{name} has a [solver] table already");
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, format!("{text}\n[solver]\nrefine = 2\n")).unwrap();
    p
}

#[test]
fn refined_runs_keep_the_obstacle_and_the_frozen_joint() {
    let out = scratch("refined-obstacle");
    let s = run(&refined_copy("obstacle", &out), &out, false);
    let k = &s["keep_outs"][0];
    assert!(k["min_clearance_refined"].as_f64().unwrap() >= 0.0, "{k}");
    let z = csv_column(&out.join("obstacle.csv"), "refined_z");
    assert!(z.iter().all(|&v| v >= 24.0), "refined gripper below the floor");
    assert_eq!(s["examples"][0]["refined"]["admissible"], true);

    let out = scratch("refined-frozen");
    let s = run(&refined_copy("frozen-joint", &out), &out, false);
    let q2 = csv_column(&out.join("frozen-joint.csv"), "refined_q2");
    let t = csv_column(&out.join("frozen-joint.csv"), "time_s");
    let k0 = t.iter().position(|&x| x >= 0.3 - 1e-9).unwrap();
    assert!(
        q2[k0..].iter().all(|&v| (v - q2[k0]).abs() < 1e-9),
        "joint 2 moved after its failure"
    );
    let refined = s["examples"][0]["refined"]["max_position_error"].as_f64().unwrap();
    let compensated = s["examples"][0]["max_position_error"]["compensated"].as_f64().unwrap();
    assert!(refined < compensated, "refined {refined} vs {compensated}");
}

#[test]
fn refine_is_refused_on_a_linear_plant_and_out_of_range() {
    let e = refused("linear-refine", &format!("{GOOD}\n[solver]\nrefine = 2\n"));
    assert!(e.contains("solver.refine") && e.contains("linear"), "{e}");
    let arm = std::fs::read_to_string(root().join("scenarios/obstacle.toml")).unwrap();
    let e = refused("refine-range", &format!("{arm}\n[solver]\nrefine = 99\n"));
    assert!(e.contains("solver.refine") && e.contains("0 to 20"), "{e}");
}

#[test]
fn multirotor_scenarios_compare_every_allocator() {
    for name in ["quad-x-motor-failure", "octo-opposite-pair", "yaw-saturated-climb"] {
        let out = scratch(name);
        let s = run(&root().join(format!("scenarios/{name}.toml")), &out, true);
        let all = s["allocators"].as_array().unwrap();
        let names: Vec<&str> = all.iter().map(|a| a["allocator"].as_str().unwrap()).collect();
        assert_eq!(names, ["clip", "windup", "active-set", "px4-desaturation"], "{name}");
        assert!(all.iter().all(|a| a["admissible"] == true), "{name}");
        let err = |k: usize| all[k]["max_output_error"].as_f64().unwrap();
        // On these shipped runs the exact allocator tracks the weighted wrench at least as well as
        // the PX4-style baseline and far better than clipping (measured, not a theorem: slew
        // limits couple the ticks).
        assert!(err(2) <= err(3) + 1e-9, "{name}: exact {} vs px4 {}", err(2), err(3));
        assert!(err(2) < err(0), "{name}: exact {} vs clip {}", err(2), err(0));
        assert!(
            out.join("allocators.png").exists(),
            "{name}: the wrench-by-allocator figure"
        );
    }
    // The dead rotors stay at 0 N in the compensated run.
    let out = scratch("octo-dead");
    run(&root().join("scenarios/octo-opposite-pair.toml"), &out, false);
    for col in ["compensated_u1", "compensated_u5"] {
        let u = csv_column(&out.join("octo-opposite-pair.csv"), col);
        assert!(u[50..].iter().all(|&v| v == 0.0), "{col}");
    }
}

#[test]
fn multirotor_plants_refuse_bad_presets_and_stray_keys() {
    let base = r#"
[plant]
kind = "multirotor"
arm_length = 0.25
moment_ratio = 0.016
[limits]
lower = [0.0, 0.0, 0.0, 0.0]
upper = [8.0, 8.0, 8.0, 8.0]
[weights]
q = [1.0, 1.0, 1.0, 0.0, 0.0, 1.0]
r = [0.01, 0.01, 0.01, 0.01]
[trajectory]
dt = 0.01
segment_duration = 1.0
waypoints = [[3.0, 3.0, 3.0, 3.0], [4.0, 4.0, 4.0, 4.0]]
"#;
    let e = refused("no-preset", base);
    assert!(e.contains("plant.preset"), "{e}");
    let e = refused(
        "bad-preset",
        &base.replace("kind = \"multirotor\"", "kind = \"multirotor\"\npreset = \"tricopter\""),
    );
    assert!(e.contains("tricopter"), "{e}");
    let e = refused(
        "stray-preset",
        &GOOD.replace("kind = \"linear\"", "kind = \"linear\"\npreset = \"quad-x\""),
    );
    assert!(e.contains("plant.preset"), "{e}");
}

/// The Panda's base joint runs into its 2.8973 rad stop a third of the way along the line: it is
/// held there, the six others take its share, and the tool stays on the line (refined: to
/// round-off of the kinematics).
#[test]
fn panda_redundant_joints_take_over_when_joint_1_hits_its_stop() {
    let out = scratch("panda-joint-limit");
    let s = run(&root().join("scenarios/panda-joint-limit.toml"), &out, false);
    let (c, u) = (&s["summary"]["compensated"], &s["summary"]["uncompensated"]);
    let (cmax, umax) = (c["max_position"].as_f64().unwrap(), u["max_position"].as_f64().unwrap());
    assert!(
        cmax < 2e-3 && cmax < umax / 50.0,
        "compensated {cmax} m vs uncompensated {umax} m"
    );
    let refined = s["summary"]["refined"]["max_position"].as_f64().unwrap();
    assert!(refined < 1e-6, "refined {refined} m");
    assert_eq!(s["summary"]["admissible"], true);
    let csv = out.join("panda-joint-limit.csv");
    let stop = 2.8973_f64.to_degrees();
    let j1 = csv_column(&csv, "compensated_panda_joint1");
    assert!(j1.iter().all(|&v| v <= stop + 1e-9), "joint 1 past its stop");
    assert!(
        (j1.last().unwrap() - stop).abs() < 1e-9,
        "joint 1 ends held at its stop"
    );
    let ideal1 = csv_column(&csv, "ideal_panda_joint1");
    assert!(
        ideal1.last().unwrap() > &(stop + 1.0),
        "the ideal path must need more than the stop"
    );
    // The redundant joint 3 (and the others) move off the ideal path to carry joint 1's share.
    let (j3, i3) = (
        csv_column(&csv, "compensated_panda_joint3"),
        csv_column(&csv, "ideal_panda_joint3"),
    );
    let moved = j3.iter().zip(&i3).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(moved > 1.0, "joint 3 moved only {moved}° off its ideal");
}

#[test]
fn a_jammed_panda_elbow_stays_where_it_jammed_and_the_others_carry_the_line() {
    let out = scratch("panda-frozen-joint");
    let s = run(&root().join("scenarios/panda-frozen-joint.toml"), &out, false);
    let j4 = csv_column(&out.join("panda-frozen-joint.csv"), "compensated_panda_joint4");
    // Frozen from t = 0.6 s (tick 60, sample 61) at the command of the tick before.
    assert!(j4[60..].iter().all(|&v| v == j4[59]), "joint 4 moved after it jammed");
    assert!(j4[59] != j4[0], "joint 4 should have moved before it jammed");
    let refined = s["summary"]["refined"]["max_position"].as_f64().unwrap();
    let clipped = s["summary"]["uncompensated"]["max_position"].as_f64().unwrap();
    assert!(
        refined < clipped / 100.0,
        "refined {refined} m vs uncompensated {clipped} m"
    );
}

#[test]
fn the_ur5e_wrist_rides_its_rate_limit_and_never_exceeds_it() {
    let out = scratch("ur5e-wrist-rate");
    let s = run(&root().join("scenarios/ur5e-wrist-rate.toml"), &out, false);
    let w = csv_column(&out.join("ur5e-wrist-rate.csv"), "compensated_wrist_1_joint");
    let start = -90.0;
    let steps: Vec<f64> = std::iter::once(w[0] - start)
        .chain(w.windows(2).map(|p| p[1] - p[0]))
        .map(|d| d.abs() / 0.008)
        .collect();
    let fastest = steps.iter().copied().fold(0.0, f64::max);
    assert!(fastest <= 60.0 + 1e-6, "wrist 1 at {fastest}°/s past its 60°/s");
    assert!(
        steps.iter().filter(|&&v| v > 60.0 - 1e-6).count() >= 10,
        "wrist 1 should ride its limit"
    );
    assert_eq!(s["summary"]["admissible"], true);
}

const URDF: &str = r#"
name = "u"
[plant]
kind = "urdf"
file = "ROBOTS/panda.urdf"
base_link = "panda_link0"
tip_link = "panda_hand_tcp"
[trajectory]
dt = 0.01
start = [0.0, -45.0, 0.0, -135.0, 0.0, 90.0, 45.0]
line = [0.0, 0.1, 0.0]
duration = 0.5
"#;

#[test]
fn urdf_scenarios_are_refused_with_file_key_and_line() {
    let robots = root().join("crates/windup-urdf/robots");
    let good = URDF.replace("ROBOTS", robots.to_str().unwrap());
    windup_scenario::Scenario::parse(&good, "u.toml", Path::new(".")).expect("the good URDF scenario parses");
    let e = refused("urdf-file", &good.replace("panda.urdf", "nothing.urdf"));
    assert!(e.contains("plant.file") && e.contains("urdf-file.toml:5"), "{e}");
    let e = refused("urdf-tip", &good.replace("panda_hand_tcp", "panda_nose"));
    assert!(e.contains("plant.file") && e.contains("panda_nose"), "{e}");
    let e = refused("urdf-start", &good.replace("start = [0.0, -45.0,", "start = [-45.0,"));
    assert!(
        e.contains("trajectory.start") && e.contains("urdf-start.toml:10"),
        "{e}"
    );
    let e = refused(
        "urdf-way",
        &format!("{good}waypoints = [[0, 0, 0, 0, 0, 0, 0], [1, 1, 1, 1, 1, 1, 1]]\n"),
    );
    assert!(e.contains("trajectory.waypoints"), "{e}");
    let e = refused("urdf-long", &good.replace("duration = 0.5", "duration = 1e9"));
    assert!(e.contains("trajectory.duration") && e.contains("1000000"), "{e}");
    let e = refused(
        "urdf-obstacle",
        &format!("{good}[[obstacles]]\nkind = \"joint-interval\"\njoint = 1\nlower = 0\nupper = 1\n"),
    );
    assert!(e.contains("obstacles[0]") && e.contains("urdf"), "{e}");
    let e = refused(
        "urdf-links",
        &good.replace("kind = \"urdf\"", "kind = \"urdf\"\nlinks = []"),
    );
    assert!(e.contains("plant.links"), "{e}");
    let e = refused(
        "line-on-linear",
        &GOOD.replace("dt = 0.1", "dt = 0.1\nline = [1, 0, 0]"),
    );
    assert!(e.contains("trajectory.line"), "{e}");
}
