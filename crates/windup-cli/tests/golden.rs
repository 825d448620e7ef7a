//! Golden outputs: `windup reproduce` and every shipped scenario must write what they wrote
//! when `tests/golden/` was last blessed, field by field, so that a change of behaviour cannot
//! pass unnoticed and a failure says what moved: the file, the field, the tick and the old and
//! new values.
//!
//! Per-field tolerances: numbers agree to 1e-9 of the larger magnitude plus 1e-12 of the
//! column's scale (at least 1), so that a value crossing zero by round-off is not a change;
//! angles in degrees (`*_deg`, from an arccosine) plus 1e-5 degrees; counts
//! (columns and keys named `iterations`, `ticks`, `samples`, `held`, `count`) and every string
//! (a status, a side, a name) must be equal. After an intended change, rerun with
//! `WINDUP_BLESS=1` and commit the new files with the change that explains them.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

fn windup(args: &[&str], out: &Path) {
    let o = Command::new(env!("CARGO_BIN_EXE_windup"))
        .args(args)
        .arg("--out")
        .arg(out)
        .arg("--no-figures")
        .output()
        .unwrap();
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
}

/// Relative tolerance of a number.
const REL: f64 = 1e-9;

/// Whether a field is a count, compared exactly.
fn is_count(name: &str) -> bool {
    ["iterations", "ticks", "samples", "held", "count"]
        .iter()
        .any(|k| name.contains(k))
}

/// An angle in degrees from an arccosine (an approach error): near 0 it turns a round-off of ε
/// in its argument into √(2ε) radians, about 1.2e-6 degrees.
fn is_angle(name: &str) -> bool {
    name.ends_with("_deg")
}

/// Two numbers of a field whose values reach `scale` in magnitude.
fn numbers_agree(name: &str, old: f64, new: f64, scale: f64) -> bool {
    if is_count(name) || old.is_nan() || new.is_nan() || old.is_infinite() || new.is_infinite() {
        return old == new || (old.is_nan() && new.is_nan());
    }
    let floor = if is_angle(name) { 1e-5 } else { 1e-12 * scale.max(1.0) };
    (old - new).abs() <= REL * old.abs().max(new.abs()) + floor
}

/// What moved, and how many fields of each name.
#[derive(Default)]
struct Moves {
    lines: Vec<String>,
    per_field: BTreeMap<String, usize>,
}

impl Moves {
    fn add(&mut self, file: &str, field: &str, at: &str, old: &str, new: &str) {
        *self.per_field.entry(format!("{file}: {field}")).or_default() += 1;
        if self.lines.len() < 400 {
            self.lines.push(format!("{file}: {field} at {at}: {old} -> {new}"));
        }
    }
}

fn compare_csv(file: &str, old: &str, new: &str, moves: &mut Moves) {
    let parse = |text: &str| -> (Vec<String>, Vec<Vec<String>>) {
        let mut lines = text.lines();
        let header = lines.next().unwrap_or("").split(',').map(str::to_string).collect();
        let rows = lines.map(|l| l.split(',').map(str::to_string).collect()).collect();
        (header, rows)
    };
    let ((h_old, r_old), (h_new, r_new)) = (parse(old), parse(new));
    if h_old != h_new {
        moves.add(file, "header", "line 1", &h_old.join(","), &h_new.join(","));
        return;
    }
    if r_old.len() != r_new.len() {
        moves.add(file, "rows", "end", &r_old.len().to_string(), &r_new.len().to_string());
    }
    let scale: Vec<f64> = (0..h_old.len())
        .map(|c| {
            r_old
                .iter()
                .filter_map(|r| r.get(c)?.parse::<f64>().ok())
                .filter(|v| v.is_finite())
                .fold(0.0f64, |a, v| a.max(v.abs()))
        })
        .collect();
    for (t, (a, b)) in r_old.iter().zip(&r_new).enumerate() {
        for (c, name) in h_old.iter().enumerate() {
            let (x, y) = (a.get(c).map_or("", String::as_str), b.get(c).map_or("", String::as_str));
            let same = match (x.parse::<f64>(), y.parse::<f64>()) {
                (Ok(p), Ok(q)) => numbers_agree(name, p, q, scale[c]),
                _ => x == y,
            };
            if !same {
                moves.add(file, name, &format!("row {t}"), x, y);
            }
        }
    }
}

fn compare_json(file: &str, path: &str, old: &Value, new: &Value, moves: &mut Moves) {
    match (old, new) {
        (Value::Object(a), Value::Object(b)) => {
            for (k, v) in a {
                let p = format!("{path}.{k}");
                match b.get(k) {
                    Some(w) => compare_json(file, &p, v, w, moves),
                    None => moves.add(file, &p, "key", &v.to_string(), "(missing)"),
                }
            }
            for k in b.keys().filter(|k| !a.contains_key(*k)) {
                moves.add(file, &format!("{path}.{k}"), "key", "(missing)", &b[k].to_string());
            }
        }
        (Value::Array(a), Value::Array(b)) => {
            if a.len() != b.len() {
                moves.add(file, path, "length", &a.len().to_string(), &b.len().to_string());
            }
            for (i, (v, w)) in a.iter().zip(b).enumerate() {
                compare_json(file, &format!("{path}[{i}]"), v, w, moves);
            }
        }
        (Value::Number(a), Value::Number(b)) => {
            let (x, y) = (a.as_f64().unwrap(), b.as_f64().unwrap());
            if !numbers_agree(path, x, y, x.abs().max(y.abs())) {
                moves.add(file, path, "value", &x.to_string(), &y.to_string());
            }
        }
        _ if old != new => moves.add(file, path, "value", &old.to_string(), &new.to_string()),
        _ => {}
    }
}

/// Every output the test compares: (name under `tests/golden/`, the file written now).
fn outputs(scratch: &Path) -> Vec<(String, PathBuf)> {
    let mut out = Vec::new();
    let rep = scratch.join("reproduce");
    windup(&["reproduce"], &rep);
    for f in ["rate-limit.csv", "position-limit.csv", "summary.json"] {
        out.push((format!("reproduce/{f}"), rep.join(f)));
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(root().join("scenarios"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    for f in files {
        let stem = f.file_stem().unwrap().to_string_lossy().to_string();
        let dir = scratch.join(&stem);
        windup(&["run", f.to_str().unwrap()], &dir);
        let mut written: Vec<PathBuf> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "csv" || x == "json"))
            .collect();
        written.sort();
        for p in written {
            out.push((format!("{stem}/{}", p.file_name().unwrap().to_string_lossy()), p));
        }
    }
    out
}

#[test]
fn reproduce_and_every_scenario_write_the_blessed_values() {
    let scratch = std::env::temp_dir().join(format!("windup-golden-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    let written = outputs(&scratch);
    let bless = std::env::var_os("WINDUP_BLESS").is_some();
    if bless {
        let _ = std::fs::remove_dir_all(golden_dir());
    }
    let mut moves = Moves::default();
    for (name, path) in &written {
        let new = std::fs::read_to_string(path).unwrap();
        let golden = golden_dir().join(name);
        if bless {
            std::fs::create_dir_all(golden.parent().unwrap()).unwrap();
            std::fs::write(&golden, &new).unwrap();
            continue;
        }
        let Ok(old) = std::fs::read_to_string(&golden) else {
            moves.add(name, "file", "-", "(not blessed)", "written");
            continue;
        };
        if name.ends_with(".csv") {
            compare_csv(name, &old, &new, &mut moves);
        } else {
            let (a, b): (Value, Value) = (serde_json::from_str(&old).unwrap(), serde_json::from_str(&new).unwrap());
            compare_json(name, "$", &a, &b, &mut moves);
        }
    }
    let _ = std::fs::remove_dir_all(&scratch);
    let mut report = String::new();
    for (field, count) in &moves.per_field {
        let _ = writeln!(report, "  {count:5} × {field}");
    }
    for line in &moves.lines {
        let _ = writeln!(report, "  {line}");
    }
    assert!(
        moves.per_field.is_empty(),
        "outputs moved from tests/golden/ (rerun with WINDUP_BLESS=1 if intended):\n{report}"
    );
}

/// The comparison itself: a field moved past its tolerance is reported with its name, its row
/// and both values; round-off within it is not; a count must be exact.
#[test]
fn a_moved_field_is_named_with_its_tick_and_values() {
    let old = "t,q1,iterations,status\n0,0.5,1,compensated\n1,0.25,2,compensated\n";
    let mut moves = Moves::default();
    compare_csv(
        "x.csv",
        old,
        "t,q1,iterations,status\n0,0.5000000000001,1,compensated\n1,0.25,2,compensated\n",
        &mut moves,
    );
    assert!(moves.per_field.is_empty(), "{:?}", moves.lines);
    compare_csv(
        "x.csv",
        old,
        "t,q1,iterations,status\n0,0.5,1,compensated\n1,0.2501,3,clipped\n",
        &mut moves,
    );
    assert_eq!(moves.per_field.len(), 3, "{:?}", moves.lines);
    assert!(
        moves.lines.contains(&"x.csv: q1 at row 1: 0.25 -> 0.2501".to_string()),
        "{:?}",
        moves.lines
    );
    assert!(moves.lines.contains(&"x.csv: iterations at row 1: 2 -> 3".to_string()));
    assert!(moves
        .lines
        .contains(&"x.csv: status at row 1: compensated -> clipped".to_string()));
    let mut json = Moves::default();
    let (a, b): (Value, Value) = (
        serde_json::from_str(r#"{"cases": [{"max_error": 1.0, "name": "clip"}]}"#).unwrap(),
        serde_json::from_str(r#"{"cases": [{"max_error": 1.5, "name": "clip"}]}"#).unwrap(),
    );
    compare_json("s.json", "$", &a, &b, &mut json);
    assert_eq!(
        json.lines,
        vec!["s.json: $.cases[0].max_error at value: 1 -> 1.5".to_string()]
    );
}
