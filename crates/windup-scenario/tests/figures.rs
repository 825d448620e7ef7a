//! The figures say what the run was: the allocator that ran, the unit of its lengths, the
//! horizon case when the file asks for one, time in seconds.
#![cfg(feature = "figures")]

use std::path::{Path, PathBuf};

use windup_scenario::Scenario;

/// Runs a shipped scenario into a fresh directory and returns the directory.
fn run(name: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let out = std::env::temp_dir().join(format!("windup-figures-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    Scenario::load(&root.join(format!("{name}.toml")))
        .unwrap()
        .run(&out, true)
        .unwrap();
    out
}

/// The texts an SVG draws, entities decoded as far as the labels need.
fn texts(dir: &Path, file: &str) -> Vec<String> {
    let svg = std::fs::read_to_string(dir.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
    svg.split("<text")
        .skip(1)
        .filter_map(|t| {
            let body = &t[t.find('>')? + 1..t.find("</text>")?];
            let body = body.trim().replace("&apos;", "'").replace("&amp;", "&");
            (!body.is_empty()).then_some(body)
        })
        .collect()
}

fn has(texts: &[String], s: &str) -> bool {
    texts.iter().any(|t| t.contains(s))
}

#[test]
fn the_horizon_run_shows_its_horizon_case_in_metres_against_seconds() {
    let dir = run("puma560-horizon");
    for file in ["position-error.svg", "joints.svg", "path3d.svg"] {
        let t = texts(&dir, file);
        assert!(has(&t, "receding horizon"), "{file}: {t:?}");
        assert!(has(&t, "Windup Feedback"), "{file}: {t:?}");
        assert!(!has(&t, "(in)"), "{file} speaks of inches on a PUMA 560: {t:?}");
    }
    let t = texts(&dir, "position-error.svg");
    assert!(has(&t, "position error (m)") && has(&t, "time (s)"), "{t:?}");
    assert!(!has(&t, "sample"), "{t:?}");
    // The 3-D path names its axes.
    let t = texts(&dir, "path3d.svg");
    for axis in ["x (m)", "y (m)", "z (m)"] {
        assert!(t.iter().any(|s| s == axis), "{axis} missing: {t:?}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_legend_names_the_allocator_that_ran() {
    let dir = run("position-limit-prioritized");
    let t = texts(&dir, "position-error.svg");
    assert!(has(&t, "prioritised allocator"), "{t:?}");
    assert!(!has(&t, "Windup Feedback"), "{t:?}");
    assert!(has(&t, "position error (in)"), "the paper's arm is in inches: {t:?}");
    std::fs::remove_dir_all(dir).unwrap();

    let dir = run("panda-joint-limit");
    let t = texts(&dir, "errors.svg");
    assert!(has(&t, "exact allocator"), "{t:?}");
    // Errors from 0.1 µm to 94 mm: a log axis, so that the small ones stay apart.
    assert!(has(&t, "(log scale)"), "{t:?}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn joint_plots_shade_the_stated_limits_and_identical_lines_say_so() {
    let dir = run("panda-joint-limit");
    let t = texts(&dir, "joints.svg");
    assert!(has(&t, "beyond the joint's range"), "{t:?}");
    // A band is a grey rectangle (backgrounds and legends are white); the Panda's joint 1 is
    // driven to its stop, so at least its upper band is in view.
    let svg = std::fs::read_to_string(dir.join("joints.svg")).unwrap();
    let bands = svg
        .lines()
        .filter(|l| l.starts_with("<rect") && !l.contains("#FFFFFF"))
        .count();
    assert!(bands >= 1, "no shaded band drawn");
    std::fs::remove_dir_all(dir).unwrap();

    // On the quad the exact allocator's wrench is Windup Feedback's: the legend says it lies
    // on that line rather than hiding it.
    let dir = run("quad-x-motor-failure");
    let t = texts(&dir, "allocators.svg");
    assert!(has(&t, "active-set (on windup)"), "{t:?}");
    std::fs::remove_dir_all(dir).unwrap();
}
