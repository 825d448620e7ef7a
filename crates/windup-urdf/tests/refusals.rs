//! Every refusal class, each with a file that triggers it, and the lenient cases that must load.

mod common;

use nalgebra::Matrix4;
use windup_urdf::{ChainOptions, UrdfArm, UrdfChain, UrdfError};

/// A three-link chain a → b → c (joints ab: revolute, bc: `bc_type`), with `extra` spliced in.
fn robot(bc: &str, extra: &str) -> String {
    format!(
        r#"<robot name="r">
  <link name="a"/><link name="b"/><link name="c"/>
  <joint name="ab" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="2" effort="1"/></joint>
  {bc}
  {extra}
</robot>"#
    )
}

const BC: &str = r#"<joint name="bc" type="revolute"><parent link="b"/><child link="c"/>
    <origin xyz="0.2 0 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" velocity="3" effort="1"/></joint>"#;

fn load(xml: &str) -> Result<UrdfChain, UrdfError> {
    UrdfChain::from_urdf_str(xml, "a", "c")
}

fn bc_with(attrs: &str, body: &str) -> String {
    robot(
        &format!(r#"<joint name="bc" {attrs}><parent link="b"/><child link="c"/>{body}</joint>"#),
        "",
    )
}

const LIMIT: &str = r#"<limit lower="-2" upper="2" velocity="3" effort="1"/>"#;

#[test]
fn the_template_loads() {
    let c = load(&robot(BC, "")).unwrap();
    assert_eq!(c.dof(), 2);
    assert_eq!(c.joints()[1].name, "bc");
    assert_eq!(c.base_link(), "a");
    assert_eq!(c.tip_link(), "c");
}

#[test]
fn malformed_xml() {
    for xml in [
        "",
        "<robot",
        "<robot name='r'><link name='a'></robot>",
        "not xml at all",
        "<foo/>",
    ] {
        let e = load(xml).unwrap_err();
        assert!(matches!(e, UrdfError::Malformed { .. }), "{xml:?}: {e:?}");
    }
    // A number that is not one.
    let e = load(&bc_with(
        r#"type="revolute""#,
        &format!(r#"<origin xyz="0 0 x"/>{LIMIT}"#),
    ))
    .unwrap_err();
    assert!(matches!(e, UrdfError::Malformed { .. }), "{e:?}");
}

#[test]
fn deep_nesting_is_refused_before_parsing() {
    let deep = format!(
        "<robot name='r'>{}{}</robot>",
        "<a>".repeat(100_000),
        "</a>".repeat(100_000)
    );
    let e = load(&deep).unwrap_err();
    assert!(matches!(e, UrdfError::TooDeep { max: 64, .. }), "{e:?}");
    // Comments, CDATA and quoted '>' do not count as levels.
    let ok = robot(BC, &format!("<!-- {} -->", "<x>".repeat(200)));
    assert!(load(&ok).is_ok());
}

#[test]
fn duplicate_names() {
    let e = load(&robot(BC, r#"<link name="b"/>"#)).unwrap_err();
    assert_eq!(e, UrdfError::DuplicateLink { link: "b".into() });
    let e = load(&robot(
        BC,
        r#"<link name="d"/><joint name="bc" type="fixed"><parent link="c"/><child link="d"/></joint>"#,
    ))
    .unwrap_err();
    assert_eq!(e, UrdfError::DuplicateJoint { joint: "bc".into() });
}

#[test]
fn missing_base_or_tip() {
    let xml = robot(BC, "");
    assert_eq!(
        UrdfChain::from_urdf_str(&xml, "nope", "c").unwrap_err(),
        UrdfError::MissingLink {
            role: "base",
            link: "nope".into(),
            links: vec!["a".into(), "b".into(), "c".into()]
        }
    );
    assert_eq!(
        UrdfChain::from_urdf_str(&xml, "a", "nope").unwrap_err(),
        UrdfError::MissingLink {
            role: "tip",
            link: "nope".into(),
            links: vec!["a".into(), "b".into(), "c".into()]
        }
    );
}

#[test]
fn joint_naming_a_missing_link() {
    let e = load(&robot(
        BC,
        r#"<link name="d"/><joint name="orphan" type="fixed"><parent link="ghost"/><child link="d"/></joint>"#,
    ))
    .unwrap_err();
    assert_eq!(
        e,
        UrdfError::UnknownLink {
            joint: "orphan".into(),
            role: "parent",
            link: "ghost".into()
        }
    );
    let e = load(&robot(
        BC,
        r#"<joint name="dangling" type="fixed"><parent link="c"/><child link="ghost"/></joint>"#,
    ))
    .unwrap_err();
    assert!(matches!(e, UrdfError::UnknownLink { role: "child", .. }), "{e:?}");
    // A joint without <parent> at all is malformed.
    let e = load(&robot(
        BC,
        r#"<link name="d"/><joint name="x" type="fixed"><child link="d"/></joint>"#,
    ))
    .unwrap_err();
    assert!(matches!(e, UrdfError::Malformed { .. }), "{e:?}");
}

#[test]
fn closed_chain_and_cycle() {
    // c is the child of bc and of a second joint from a.
    let e = load(&robot(
        BC,
        r#"<joint name="ac" type="fixed"><parent link="a"/><child link="c"/></joint>"#,
    ))
    .unwrap_err();
    assert_eq!(
        e,
        UrdfError::ClosedChain {
            link: "c".into(),
            first: "bc".into(),
            second: "ac".into()
        }
    );
    // d → e → d: each link has one parent, but the loop hangs from nothing.
    let e = load(&robot(
        BC,
        r#"<link name="d"/><link name="e"/>
           <joint name="de" type="fixed"><parent link="d"/><child link="e"/></joint>
           <joint name="ed" type="fixed"><parent link="e"/><child link="d"/></joint>"#,
    ))
    .unwrap_err();
    assert!(matches!(e, UrdfError::Cycle { .. }), "{e:?}");
    // A joint from a link to itself.
    let e = load(&robot(
        BC,
        r#"<link name="s"/><joint name="ss" type="fixed"><parent link="s"/><child link="s"/></joint>"#,
    ))
    .unwrap_err();
    assert_eq!(e, UrdfError::Cycle { link: "s".into() });
}

#[test]
fn tip_not_below_base() {
    let xml = robot(
        BC,
        r#"<link name="d"/><joint name="ad" type="fixed"><parent link="a"/><child link="d"/></joint>"#,
    );
    for (base, tip) in [("c", "a"), ("b", "b"), ("d", "c"), ("c", "d")] {
        let e = UrdfChain::from_urdf_str(&xml, base, tip).unwrap_err();
        assert_eq!(
            e,
            UrdfError::TipNotBelowBase {
                base: base.into(),
                tip: tip.into()
            }
        );
    }
    // Between two links of the chain is fine.
    assert_eq!(UrdfChain::from_urdf_str(&xml, "b", "c").unwrap().dof(), 1);
}

#[test]
fn mimic_on_the_chain() {
    let e = load(&bc_with(
        r#"type="revolute""#,
        &format!(r#"{LIMIT}<mimic joint="ab" multiplier="2"/>"#),
    ))
    .unwrap_err();
    assert_eq!(
        e,
        UrdfError::MimicJoint {
            joint: "bc".into(),
            mimics: "ab".into()
        }
    );
}

#[test]
fn mimic_planar_and_floating_off_the_chain_are_ignored() {
    let xml = robot(
        BC,
        r#"<link name="f1"/><link name="f2"/><link name="f3"/>
           <joint name="m" type="prismatic"><parent link="c"/><child link="f1"/><axis xyz="1 0 0"/>
             <limit lower="0" upper="1" velocity="1" effort="1"/><mimic joint="bc"/></joint>
           <joint name="p" type="planar"><parent link="a"/><child link="f2"/></joint>
           <joint name="fl" type="floating"><parent link="a"/><child link="f3"/></joint>"#,
    );
    assert_eq!(load(&xml).unwrap().dof(), 2);
}

#[test]
fn planar_floating_spherical_on_the_chain() {
    for (kind, name) in [
        ("planar", "planar"),
        ("floating", "floating"),
        ("spherical", "spherical"),
    ] {
        let e = load(&bc_with(&format!(r#"type="{kind}""#), LIMIT)).unwrap_err();
        assert_eq!(
            e,
            UrdfError::UnsupportedJoint {
                joint: "bc".into(),
                kind: name
            }
        );
    }
    // An unknown type is malformed.
    let e = load(&bc_with(r#"type="telescopic""#, LIMIT)).unwrap_err();
    assert!(matches!(e, UrdfError::Malformed { .. }), "{e:?}");
}

#[test]
fn non_finite_and_absurd_numbers() {
    for (body, attribute) in [
        (format!(r#"<origin xyz="NaN 0 0"/>{LIMIT}"#), "origin xyz"),
        (format!(r#"<origin xyz="0 0 1e400"/>{LIMIT}"#), "origin xyz"),
        (format!(r#"<origin rpy="0 inf 0"/>{LIMIT}"#), "origin rpy"),
        (format!(r#"<axis xyz="0 nan 1"/>{LIMIT}"#), "axis xyz"),
        (
            r#"<limit lower="nan" upper="1" velocity="1" effort="1"/>"#.to_string(),
            "limit lower",
        ),
        (
            r#"<limit lower="-1" upper="1" velocity="NaN" effort="1"/>"#.to_string(),
            "limit velocity",
        ),
    ] {
        let e = load(&bc_with(r#"type="revolute""#, &body)).unwrap_err();
        assert!(
            matches!(&e, UrdfError::NonFinite { element, attribute: a, .. } if element == "joint `bc`" && *a == attribute),
            "{body}: {e:?}"
        );
    }
    for (body, attribute) in [
        (format!(r#"<origin xyz="2e6 0 0"/>{LIMIT}"#), "origin xyz"),
        (format!(r#"<origin rpy="0 0 -1e9"/>{LIMIT}"#), "origin rpy"),
        (format!(r#"<axis xyz="1e300 0 0"/>{LIMIT}"#), "axis xyz"),
        (
            r#"<limit lower="-1e7" upper="1" velocity="1" effort="1"/>"#.to_string(),
            "limit lower",
        ),
        (
            r#"<limit lower="-1" upper="1" velocity="1e12" effort="1"/>"#.to_string(),
            "limit velocity",
        ),
    ] {
        let e = load(&bc_with(r#"type="revolute""#, &body)).unwrap_err();
        assert!(
            matches!(&e, UrdfError::OutOfRange { attribute: a, bound, .. } if *a == attribute && *bound == 1e6),
            "{body}: {e:?}"
        );
    }
    // A fixed joint on the chain is checked too.
    let xml = robot(
        BC,
        r#"<link name="d"/><joint name="cd" type="fixed"><parent link="c"/><child link="d"/><origin xyz="0 0 inf"/></joint>"#,
    );
    let e = UrdfChain::from_urdf_str(&xml, "a", "d").unwrap_err();
    assert!(
        matches!(&e, UrdfError::NonFinite { element, .. } if element == "joint `cd`"),
        "{e:?}"
    );
}

#[test]
fn zero_axis() {
    for axis in ["0 0 0", "1e-12 0 0"] {
        let e = load(&bc_with(
            r#"type="revolute""#,
            &format!(r#"<axis xyz="{axis}"/>{LIMIT}"#),
        ))
        .unwrap_err();
        assert!(
            matches!(&e, UrdfError::ZeroAxis { joint, .. } if joint == "bc"),
            "{e:?}"
        );
    }
    // A short but usable axis is normalised.
    let c = load(&bc_with(
        r#"type="revolute""#,
        &format!(r#"<axis xyz="0 0 1e-3"/>{LIMIT}"#),
    ))
    .unwrap();
    assert_eq!(c.joints()[1].axis, nalgebra::Vector3::z());
}

#[test]
fn position_limits() {
    let e = load(&bc_with(
        r#"type="revolute""#,
        r#"<limit lower="1" upper="-1" velocity="1" effort="1"/>"#,
    ))
    .unwrap_err();
    assert!(
        matches!(&e, UrdfError::InvalidLimit { joint, .. } if joint == "bc"),
        "{e:?}"
    );
    // No <limit> on a revolute or prismatic joint.
    for kind in ["revolute", "prismatic"] {
        let e = load(&bc_with(&format!(r#"type="{kind}""#), "")).unwrap_err();
        assert!(
            matches!(&e, UrdfError::InvalidLimit { reason, .. } if reason.contains("no <limit>")),
            "{e:?}"
        );
    }
    // Continuous: infinite position limits whatever the file says.
    let c = load(&bc_with(
        r#"type="continuous""#,
        r#"<limit lower="-1" upper="1" velocity="5" effort="1"/>"#,
    ))
    .unwrap();
    let j = &c.joints()[1];
    assert_eq!((j.lower, j.upper, j.max_rate), (f64::NEG_INFINITY, f64::INFINITY, 5.0));
    // Prismatic limits in metres, read as given.
    let c = load(&bc_with(
        r#"type="prismatic""#,
        r#"<limit lower="-0.1" upper="0.3" velocity="0.5" effort="1"/>"#,
    ))
    .unwrap();
    assert_eq!((c.lower()[1], c.upper()[1], c.max_rate()[1]), (-0.1, 0.3, 0.5));
}

#[test]
fn velocity_limits() {
    // No velocity (a continuous joint without <limit>): refused without a default, the default
    // used with one. An explicit velocity="0" is never replaced unasked: refused, default or not,
    // unless the options say zeros take the default too.
    let zero = bc_with(
        r#"type="revolute""#,
        r#"<limit lower="-1" upper="1" velocity="0" effort="1"/>"#,
    );
    let zero_spelled = bc_with(
        r#"type="revolute""#,
        r#"<limit lower="-1" upper="1" velocity=" 0.000 " effort="1"/>"#,
    );
    let continuous = bc_with(r#"type="continuous""#, "");
    assert_eq!(
        load(&continuous).unwrap_err(),
        UrdfError::MissingVelocityLimit { joint: "bc".into() }
    );
    let opts = ChainOptions::default().with_default_velocity(1.5);
    for xml in [&zero, &zero_spelled] {
        assert_eq!(
            load(xml).unwrap_err(),
            UrdfError::ZeroVelocityLimit { joint: "bc".into() }
        );
        assert_eq!(
            UrdfChain::from_urdf_str_with(xml, "a", "c", &opts).unwrap_err(),
            UrdfError::ZeroVelocityLimit { joint: "bc".into() }
        );
    }
    let c = UrdfChain::from_urdf_str_with(&continuous, "a", "c", &opts).unwrap();
    assert_eq!(c.max_rate()[1], 1.5);
    let replacing = opts.clone().with_replace_zero_velocity(true);
    for xml in [&zero, &zero_spelled, &continuous] {
        let c = UrdfChain::from_urdf_str_with(xml, "a", "c", &replacing).unwrap();
        assert_eq!(c.max_rate()[1], 1.5);
    }
    // A default that is not a speed is refused before the file is read, used or not.
    let bad = ChainOptions::default().with_default_velocity(-1.0);
    for xml in [&zero, &robot(BC, "")] {
        assert_eq!(
            UrdfChain::from_urdf_str_with(xml, "a", "c", &bad).unwrap_err(),
            UrdfError::InvalidDefaultVelocity { value: -1.0 }
        );
    }
    // Negative velocity.
    let neg = bc_with(
        r#"type="revolute""#,
        r#"<limit lower="-1" upper="1" velocity="-2" effort="1"/>"#,
    );
    assert!(matches!(load(&neg).unwrap_err(), UrdfError::InvalidLimit { .. }));
    // URDF 1.2: omitted limits mean none (urdf-rs reads them as ±∞).
    let v12 = r#"<robot name="r" version="1.2"><link name="a"/><link name="b"/>
           <joint name="ab" type="revolute"><parent link="a"/><child link="b"/><limit effort="1"/></joint></robot>"#;
    let c = UrdfChain::from_urdf_str(v12, "a", "b").unwrap();
    let j = &c.joints()[0];
    assert_eq!(
        (j.lower, j.upper, j.max_rate),
        (f64::NEG_INFINITY, f64::INFINITY, f64::INFINITY)
    );
}

#[test]
fn no_movable_joint() {
    // A fixed joint on the chain just has no variable.
    assert_eq!(load(&bc_with(r#"type="fixed""#, "")).unwrap().dof(), 1);
    let fixed_only = r#"<robot name="r"><link name="a"/><link name="b"/>
        <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint></robot>"#;
    assert_eq!(
        UrdfChain::from_urdf_str(fixed_only, "a", "b").unwrap_err(),
        UrdfError::NoJoints {
            base: "a".into(),
            tip: "b".into()
        }
    );
}

#[test]
fn joint_count_of_the_fixed_size_arm() {
    let c = load(&robot(BC, "")).unwrap();
    assert_eq!(
        UrdfArm::<7>::new(c.clone()).unwrap_err(),
        UrdfError::JointCount { expected: 7, found: 2 }
    );
    assert!(UrdfArm::<2>::new(c).is_ok());
}

#[test]
fn invalid_tool() {
    let c = load(&robot(BC, "")).unwrap();
    let mut scaled = Matrix4::identity();
    scaled[(0, 0)] = 2.0;
    let mut nan = Matrix4::identity();
    nan[(1, 3)] = f64::NAN;
    let mut row = Matrix4::identity();
    row[(3, 0)] = 1.0;
    let mut mirror = Matrix4::identity();
    mirror[(2, 2)] = -1.0;
    for t in [scaled, nan, row, mirror] {
        assert!(
            matches!(c.clone().with_tool(&t).unwrap_err(), UrdfError::InvalidTool { .. }),
            "{t}"
        );
    }
}

#[test]
fn unreadable_file() {
    let e = UrdfChain::from_file("/nonexistent/robot.urdf", "a", "b").unwrap_err();
    assert!(
        matches!(&e, UrdfError::Io { path, .. } if path == "/nonexistent/robot.urdf"),
        "{e:?}"
    );
}

#[test]
fn the_shipped_files_load_from_disk() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/robots");
    let p = UrdfArm::<7>::from_file(format!("{dir}/panda.urdf"), "panda_link0", "panda_hand_tcp").unwrap();
    assert_eq!(p.chain().joints()[6].name, "panda_joint7");
    let u = UrdfArm::<6>::from_file(format!("{dir}/ur5e.urdf"), "base_link", "tool0").unwrap();
    assert_eq!(u.max_rate()[5], std::f64::consts::PI);
    let _ = common::PANDA;
}
