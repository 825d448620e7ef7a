//! The `windup` program end to end.

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

fn windup() -> Command {
    Command::new(env!("CARGO_BIN_EXE_windup"))
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("windup-cli-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn solve(input: &str) -> (bool, Vec<serde_json::Value>) {
    let mut child = windup()
        .arg("solve")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(input.as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    let lines = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    (out.status.success(), lines)
}

const GOOD: &str = r#"{"J": [[1, 1, 0], [0, 0, 1]], "Q": [1, 1], "R": [0.1, 0.1, 0.1], "command": [3, 0, 0], "lower": [-10, -10, -10], "upper": [1, 10, 10], "method": "windup"}"#;

#[test]
fn reproduce_writes_every_output() {
    let dir = scratch("reproduce");
    let out = windup().args(["reproduce", "--out"]).arg(&dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for ex in ["rate-limit", "position-limit"] {
        let text = std::fs::read_to_string(dir.join(format!("{ex}.csv"))).unwrap();
        assert_eq!(text.lines().count(), 52, "{ex}: header + 51 samples");
    }
    for k in 3..=14 {
        for ext in ["svg", "png"] {
            let p = dir.join(format!("fig{k:02}.{ext}"));
            assert!(
                std::fs::metadata(&p).map(|m| m.len() > 1000).unwrap_or(false),
                "{} missing or empty",
                p.display()
            );
        }
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["fk_check"].as_array().unwrap().len(), 4);
    let examples = summary["examples"].as_array().unwrap();
    assert_eq!(examples[0]["name"], "rate-limit");
    assert_eq!(examples[1]["name"], "position-limit");
    for e in examples {
        assert_eq!(e["admissible"], true);
        assert!(
            e["max_position_error"]["compensated"].as_f64().unwrap()
                < e["max_position_error"]["uncompensated"].as_f64().unwrap()
        );
        let sat = &e["saturations"][0];
        assert!(sat["joint"].as_u64().is_some() && sat["first_sample"].as_u64().is_some());
    }
    assert!(std::fs::read_to_string(dir.join("summary.md"))
        .unwrap()
        .contains("position-limit"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn solve_answers_each_line_in_order() {
    let masked = GOOD.replace("\"windup\"", "\"masked\"");
    let (ok, lines) = solve(&format!("{GOOD}\n\n{masked}\n"));
    assert!(ok);
    assert_eq!(lines.len(), 2);
    let first = &lines[0];
    assert_eq!(first["status"], "compensated");
    assert_eq!(first["saturated"], serde_json::json!([0]));
    assert_eq!(first["sides"], serde_json::json!(["upper"]));
    let u = first["command"].as_array().unwrap();
    assert!((u[0].as_f64().unwrap() - 1.0).abs() < 1e-12);
    assert!((u[1].as_f64().unwrap() - 2.0 / 1.1).abs() < 1e-12);
    assert!(first["cost"].as_f64().unwrap() > 0.0);
}

/// `windup scenarios` lists every file shipped in scenarios/, each with its description.
#[test]
fn scenarios_lists_every_shipped_file() {
    let out = windup().arg("scenarios").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let mut files = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        if name.ends_with(".toml") {
            files += 1;
            let line = text
                .lines()
                .find(|l| l.split_whitespace().next() == Some(&format!("scenarios/{name}")))
                .unwrap_or_else(|| panic!("{name} not listed:\n{text}"));
            assert!(line.split_whitespace().count() > 2, "{name} has no description: {line}");
        }
    }
    assert_eq!(text.lines().count(), files);
}

/// The help of `solve` and `run` is made from the tables the program dispatches on.
#[test]
fn help_names_every_method_key_and_case() {
    let help = |args: &[&str]| String::from_utf8(windup().args(args).output().unwrap().stdout).unwrap();
    let solve = help(&["solve", "--help"]);
    for m in windup_solve::Method::ALL.iter().filter(|m| m.available()) {
        assert!(solve.contains(m.name()), "{}", m.name());
    }
    for k in windup_solve::REQUEST_KEYS.iter().chain(windup_solve::ANSWER_KEYS) {
        assert!(solve.contains(&format!("  {:<14} ", k.name)), "{}", k.name);
    }
    let run = help(&["run", "--help"]);
    for c in windup_scenario::CASES
        .iter()
        .chain(windup_scenario::MULTIROTOR_ALLOCATORS)
    {
        assert!(run.contains(c.name), "{}", c.name);
    }
    assert!(!run.contains("three cases"));
    let reproduce = help(&["reproduce", "--help"]);
    assert!(!reproduce.contains("[`"), "rustdoc syntax in the help:\n{reproduce}");
}

/// Bytes that are not UTF-8 are that line's error, not the end of the stream.
#[test]
fn a_line_of_bad_bytes_gets_its_error_and_the_stream_goes_on() {
    use std::io::Write;
    let mut child = windup()
        .arg("solve")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut input = GOOD.as_bytes().to_vec();
    input.extend_from_slice(b"\n\xff\xfe\n");
    input.extend_from_slice(GOOD.as_bytes());
    input.push(b'\n');
    child.stdin.take().unwrap().write_all(&input).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(!out.status.success());
    let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3);
    assert_eq!(lines[0]["status"], "compensated");
    let error = lines[1]["error"].as_str().unwrap();
    assert!(error.starts_with("line 2: not UTF-8"), "{error}");
    assert_eq!(lines[2]["status"], "compensated");
}

/// The mistakes users make are said in their terms: no serde internals, columns not "line 1".
#[test]
fn errors_say_what_was_expected_in_json_terms() {
    let cases = [
        ("[1,2,3]", "expected a request object"),
        ("{", "each line must be one whole request object"),
        (
            r#"{"J": [[1]], "Q": [1], "R": [1], "command": [NaN], "lower": [-1], "upper": [1]}"#,
            "JSON has no NaN or Infinity",
        ),
        (
            r#"{"J": [[1]], "Q": [1], "R": [1], "command": ["1"], "lower": [-1], "upper": [1]}"#,
            "a string is not a number",
        ),
        (
            r#"{"J": [[1]], "Q": [1], "R": [1], "command": [null], "lower": [-1], "upper": [1]}"#,
            "null is not a number",
        ),
        (
            r#"{"J": [[1]], "Q": [1], "R": [1], "command": [0], "upper": [1]}"#,
            "missing key \"lower\"",
        ),
    ];
    let input: Vec<&str> = cases.iter().map(|c| c.0).collect();
    let (_, lines) = solve(&input.join("\n"));
    assert_eq!(lines.len(), cases.len());
    for (k, ((_, want), line)) in cases.iter().zip(&lines).enumerate() {
        let error = line["error"].as_str().unwrap();
        assert!(error.starts_with(&format!("line {}: ", k + 1)), "{error}");
        assert!(error.contains(want), "{error}");
        for internal in ["struct Request", "sequence", "at line", "f64"] {
            assert!(!error.contains(internal), "{error}");
        }
    }
}

#[test]
fn bad_lines_get_an_error_line_and_the_others_still_solve() {
    let bad = [
        "not json",
        r#"{"J": [[1, 2], [1]], "Q": [1, 1], "R": [1, 1], "command": [0, 0], "lower": [-1, -1], "upper": [1, 1]}"#,
        r#"{"J": [[1]], "Q": [1], "R": [0], "command": [0], "lower": [-1], "upper": [1]}"#,
        r#"{"J": [[1]], "Q": [-1], "R": [1], "command": [0], "lower": [-1], "upper": [1]}"#,
        r#"{"J": [[1]], "Q": [1], "R": [1], "command": [0], "lower": [2], "upper": [1]}"#,
        r#"{"J": [[1]], "Q": [1], "R": [1], "command": [0, 1], "lower": [-1], "upper": [1]}"#,
        r#"{"J": [[1]], "Q": [1], "R": [1], "command": [0], "lower": [-1], "upper": [1], "method": "simplex"}"#,
        r#"{"J": [[1]], "Q": [1], "R": [1], "command": [0], "lower": [-1], "upper": [1], "extra": 1}"#,
        r#"{"J": [[1]], "Q": [1], "R": [1], "command": [0], "lower": [-1], "upper": [1], "saturated": [0]}"#,
        r#"{"J": [[1e300]], "Q": [1e300], "R": [1], "command": [1e300], "lower": [-1], "upper": [1]}"#,
    ];
    let input = bad.iter().flat_map(|b| [*b, GOOD]).collect::<Vec<_>>().join("\n");
    let (ok, lines) = solve(&input);
    assert!(!ok, "exit code must be non-zero when a line fails");
    assert_eq!(lines.len(), 2 * bad.len());
    for (k, pair) in lines.chunks(2).enumerate() {
        let msg = pair[0]["error"]
            .as_str()
            .unwrap_or_else(|| panic!("line {} should fail: {}", 2 * k + 1, pair[0]));
        assert!(msg.starts_with(&format!("line {}:", 2 * k + 1)), "{msg}");
        assert_eq!(pair[1]["status"], "compensated");
    }
    let msgs: Vec<&str> = lines.iter().step_by(2).map(|l| l["error"].as_str().unwrap()).collect();
    assert!(msgs[1].contains("J row 1"), "{}", msgs[1]);
    assert!(msgs[2].contains("R[0]"), "{}", msgs[2]);
    assert!(msgs[3].contains("Q[0]"), "{}", msgs[3]);
    assert!(msgs[4].contains("empty admissible box"), "{}", msgs[4]);
    assert!(msgs[5].contains("command has 2 entries"), "{}", msgs[5]);
    assert!(
        msgs[6].contains("method \"simplex\": expected active-set"),
        "{}",
        msgs[6]
    );
    assert!(msgs[7].contains("unknown field"), "{}", msgs[7]);
    assert!(msgs[8].contains("only used with"), "{}", msgs[8]);
    assert!(msgs[9].contains("overflow"), "{}", msgs[9]);
}

#[cfg(feature = "qp")]
#[test]
fn solve_qp_methods_agree_with_the_closed_form() {
    let active = GOOD.replace("\"windup\"", "\"qp-active\", \"saturated\": [0]");
    let boxed = GOOD.replace("\"windup\"", "\"qp-box\"");
    let (ok, lines) = solve(&format!("{GOOD}\n{active}\n{boxed}\n"));
    assert!(ok, "{lines:?}");
    for l in &lines[1..] {
        for (a, b) in lines[0]["command"]
            .as_array()
            .unwrap()
            .iter()
            .zip(l["command"].as_array().unwrap())
        {
            assert!(
                (a.as_f64().unwrap() - b.as_f64().unwrap()).abs() < 1e-8,
                "{} vs {}",
                lines[0],
                l
            );
        }
    }
    let (ok, lines) = solve(&GOOD.replace("\"windup\"", "\"qp-active\""));
    assert!(!ok);
    assert!(lines[0]["error"].as_str().unwrap().contains("needs \"saturated\""));
}

#[cfg(feature = "qp")]
#[test]
fn compare_reports_the_cross_check() {
    let dir = scratch("compare");
    let out = windup()
        .args(["compare", "--random", "200", "--seed", "7", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("compare.json")).unwrap()).unwrap();
    assert_eq!(r["random_cases"], 200);
    assert_eq!(r["paper_ticks"], 102);
    assert!(
        r["max_closed_form_vs_active_qp"].as_f64().unwrap() <= 1e-8,
        "{}",
        r["max_closed_form_vs_active_qp"]
    );
    let exact = &r["methods"][0];
    assert_eq!(exact["method"], "active-set");
    assert_eq!(
        r["active_set_optimal_share"], 1.0,
        "the exact allocator is optimal in every saturated case"
    );
    assert!(exact["kkt_max"].as_f64().unwrap() <= 1e-9);
    let windup = &r["methods"][1];
    assert_eq!(windup["method"], "windup");
    assert!(windup["gap_median"].as_f64().unwrap() < 0.5);
    assert!(
        r["windup_optimal_share"].as_f64().unwrap() < 1.0,
        "the heuristic is not always optimal"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn solve_offers_the_exact_allocator_in_the_wrench_form_and_the_px4_baseline() {
    // PX4's test quad, rows (roll, pitch, yaw, x, y, z); a saturated yaw demand at 0.75 thrust.
    let quad = r#""J": [[-1,1,1,-1],[1,-1,1,-1],[0.05,0.05,-0.05,-0.05],[0,0,0,0],[0,0,0,0],[-1,-1,-1,-1]], "Q": [1,1,1,1,1,1], "R": [0.001,0.001,0.001,0.001], "target": [0,0,0.25,0,0,-0.75], "preferred": [0,0,0,0], "lower": [0,0,0,0], "upper": [1,1,1,1]"#;
    let lines = [
        format!("{{{quad}, \"method\": \"px4-desaturation\"}}"),
        format!("{{{quad}}}"),
        format!("{{{quad}, \"method\": \"windup\"}}"),
        format!("{{{quad}, \"method\": \"px4-desaturation\", \"airmode\": \"sideways\"}}"),
    ];
    let (ok, out) = solve(&lines.join("\n"));
    assert!(!ok, "the refusals make the run fail");
    let px4: Vec<f64> = out[0]["command"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    for (u, want) in px4.iter().zip([0.375, 0.375, 0.0, 0.0]) {
        assert!((u - want).abs() < 1e-9, "{px4:?}");
    }
    // The exact allocator (the default) gives more yaw for the same thrust, and says what it
    // could not give: the unmet yaw torque and the prices of the motors at 0.
    let unmet_exact = out[1]["unmet"][2].as_f64().unwrap();
    let unmet_px4 = out[0]["unmet"][2].as_f64().unwrap();
    assert!(
        unmet_exact.abs() <= unmet_px4.abs() + 1e-12,
        "{unmet_exact} vs {unmet_px4}"
    );
    assert!(out[1]["multipliers"]
        .as_array()
        .unwrap()
        .iter()
        .all(|m| m.as_f64().unwrap() >= 0.0));
    // The paper's scheme takes the wrench form too (through its unconstrained optimum).
    assert!(out[2]["status"].as_str().is_some_and(|s| s != "ok"), "{}", out[2]);
    assert!(out[2]["unmet"].as_array().unwrap().len() == 6);
    assert!(out[3]["error"].as_str().is_some());
}

#[test]
fn solve_offers_the_prioritised_allocator_with_levels_and_scaling() {
    // A quad X with rotor 1 dead: [roll, pitch] > [thrust] > [yaw, x, y]; then one scaled level.
    let quad = r#""J": [[-0.1768,0.1768,0.1768,-0.1768],[0.1768,-0.1768,0.1768,-0.1768],[0.016,0.016,-0.016,-0.016],[0,0,0,0],[0,0,0,0],[-1,-1,-1,-1]], "Q": [1000,1000,100,0,0,100], "R": [0.001,0.001,0.001,0.001], "target": [0,0,0,0,0,-17.2], "preferred": [4.3,4.3,4.3,4.3], "lower": [0,0,0,0], "upper": [0,8,8,8]"#;
    let lines = [
        format!("{{{quad}, \"method\": \"prioritized\", \"levels\": [[0, 1], [5], [2, 3, 4]]}}"),
        r#"{"J": [[1,0],[0,1]], "Q": [1,1], "R": [0.001,0.001], "target": [4,2], "preferred": [0,0], "lower": [-1,-1], "upper": [1,1], "method": "prioritized", "levels": [{"rows": [0, 1], "scale": true}]}"#.to_string(),
        format!("{{{quad}, \"method\": \"prioritized\", \"levels\": [[0, 1], [1, 5], [2, 3, 4]]}}"),
        format!("{{{quad}, \"levels\": [[0, 1, 2, 3, 4, 5]]}}"),
    ];
    let (ok, out) = solve(&lines.join("\n"));
    assert!(!ok, "the refusals make the run fail");
    let unmet = |k: usize, r: usize| out[k]["unmet"][r].as_f64().unwrap();
    assert!(unmet(0, 0).abs() <= 1e-9 && unmet(0, 1).abs() <= 1e-9, "{}", out[0]);
    assert_eq!(out[0]["first_limited"], 1, "{}", out[0]);
    assert_eq!(out[0]["levels"].as_array().unwrap().len(), 3);
    assert!(out[0]["levels"][2]["limited"].as_bool().unwrap());
    let alpha = out[1]["levels"][0]["alpha"].as_f64().unwrap();
    assert!((alpha - 0.25).abs() < 1e-12, "{}", out[1]);
    assert!(
        out[2]["error"].as_str().unwrap().contains("levels 0 and 1"),
        "{}",
        out[2]
    );
    assert!(out[3]["error"].as_str().unwrap().contains("\"levels\""), "{}", out[3]);
    // Other methods' answers carry no level report.
    let (_, plain) = solve(&format!("{{{quad}}}"));
    assert!(plain[0].get("levels").is_none());
}
