//! Scenario files give joint angles in degrees; limits that look like radians are refused by
//! name, unless the file states `angles = "degrees"`.

use std::path::Path;

use windup_scenario::Scenario;

fn dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

fn text(name: &str) -> String {
    std::fs::read_to_string(dir().join(format!("{name}.toml"))).unwrap()
}

#[test]
fn rates_that_look_like_radians_per_second_are_refused_by_name() {
    // The acceleration example with its 90 deg/s written as π/2 rad/s.
    let t = text("acceleration").replace(
        "rate = [90.0, 90.0, 90.0, 90.0, 90.0, 90.0]",
        "rate = [1.5708, 1.5708, 1.5708, 1.5708, 1.5708, 1.5708]",
    );
    let e = Scenario::parse(&t, "acceleration.toml", &dir()).err().expect("refused");
    assert_eq!(e.key.as_deref(), Some("limits.rate"));
    assert!(e.message.contains("look like radians"), "{}", e.message);
    assert!(e.message.contains("angles = \"degrees\""), "{}", e.message);
    assert_eq!(e.line, Some(t.lines().position(|l| l.starts_with("rate")).unwrap() + 1));
    // Stated, the same numbers stand (a slow arm, in degrees per second).
    let stated = format!("angles = \"degrees\"\n{t}");
    Scenario::parse(&stated, "acceleration.toml", &dir()).unwrap();
    // The shipped file, in degrees, parses with or without the statement.
    Scenario::parse(&text("acceleration"), "acceleration.toml", &dir()).unwrap();
}

#[test]
fn position_limits_that_look_like_radians_are_refused() {
    let t = text("acceleration").replace(
        "[limits]",
        "[limits]\nlower = [-3.0, -3.0, -3.0, -3.0, -3.0, -3.0]\nupper = [3.0, 3.0, 3.0, 3.0, 3.0, 3.0]",
    );
    let e = Scenario::parse(&t, "acceleration.toml", &dir()).err().expect("refused");
    assert_eq!(e.key.as_deref(), Some("limits.lower"));
    assert!(e.message.contains("scenario files take degrees"), "{}", e.message);
}

#[test]
fn radians_and_non_arm_plants_cannot_state_angles() {
    let t = format!("angles = \"radians\"\n{}", text("acceleration"));
    let e = Scenario::parse(&t, "acceleration.toml", &dir()).err().expect("refused");
    assert_eq!(e.key.as_deref(), Some("angles"));
    assert!(e.message.contains("degrees"), "{}", e.message);
    // A multirotor's limits are newtons: small numbers are fine there, and angles do not apply.
    Scenario::parse(&text("quad-x-motor-failure"), "quad-x-motor-failure.toml", &dir()).unwrap();
    let t = format!("angles = \"degrees\"\n{}", text("quad-x-motor-failure"));
    let e = Scenario::parse(&t, "quad-x-motor-failure.toml", &dir())
        .err()
        .expect("refused");
    assert_eq!(e.key.as_deref(), Some("angles"));
}
