use super::*;

#[test]
fn builtin_tendon_profile_loads_with_spec_defaults() {
    let p = RobotProfile::builtin("tendon-1dof").unwrap().unwrap();
    assert_eq!(p.name, "tendon-1dof");
    assert_eq!((p.n_state(), p.n_command()), (4, 3));
    assert_eq!(p.pb_dim, 2);
    assert!((p.control_period_s() - 0.2).abs() < 1e-12);
    assert_eq!(p.tendon_params(), Some(&TendonParams::default()));
    assert_eq!(p.origin, PathBuf::from("builtin:tendon-1dof"));
    assert_eq!(p.source_hash.len(), 64);
    let names: Vec<_> = p.signals.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(
        names,
        ["theta", "f0", "f1", "f2", "lref0", "lref1", "lref2"]
    );
    assert_eq!(p.indices_of_kind(SignalKind::MuscleTension), vec![1, 2, 3]);
    assert!(RobotProfile::builtin("nope").is_none());
}

#[test]
fn signals_are_ordered_states_first() {
    let text = r#"
format_version = 1
name = "mixed"
control_rate_hz = 10.0
pb_dim = 1
state_timeout_s = 0.5
[[signals]]
name = "u"
kind = "joint_angle"
unit = "rad"
role = "command"
min = -1.0
max = 1.0
[[signals]]
name = "s"
kind = "joint_angle"
unit = "rad"
role = "state"
min = -1.0
max = 1.0
"#;
    let p = RobotProfile::from_toml_str(text, Path::new("mixed.toml")).unwrap();
    assert_eq!(p.signals[0].name, "s");
    assert_eq!(p.signals[1].name, "u");
    assert!(p.sim.is_none());
}

#[test]
fn tendon_r_can_be_overridden_alone() {
    let text = include_str!("../../profiles/tendon-1dof.toml");
    let start = text.find("[sim.tendon]").unwrap();
    let short = format!("{}[sim.tendon]\nr_m = 0.03\n", &text[..start]);
    let p = RobotProfile::from_toml_str(&short, Path::new("short.toml")).unwrap();
    let t = p.tendon_params().unwrap();
    assert_eq!(t.r_m, 0.03);
    assert_eq!(t.k1_n_per_m, TendonParams::default().k1_n_per_m);
    let q = RobotProfile::builtin("tendon-1dof")
        .unwrap()
        .unwrap()
        .with_tendon_r(0.035);
    assert_eq!(q.tendon_params().unwrap().r_m, 0.035);
}

#[test]
fn resolve_lists_builtins_for_unknown_names() {
    let err = RobotProfile::resolve("no-such-robot")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("no-such-robot") && err.contains("tendon-1dof"),
        "{err}"
    );
    assert!(RobotProfile::resolve("tendon-1dof").is_ok());
}

#[test]
fn sim_constants_are_checked() {
    let text =
        include_str!("../../profiles/tendon-1dof.toml").replace("r_m = 0.04 ", "r_m = -0.04 ");
    let err = RobotProfile::from_toml_str(&text, Path::new("neg.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("neg.toml") && err.contains("sim.tendon.r_m"),
        "{err}"
    );
    let text = include_str!("../../profiles/tendon-1dof.toml")
        .replace("control_period_s = 0.2 ", "control_period_s = 0.1 ");
    let err = RobotProfile::from_toml_str(&text, Path::new("p.toml"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("sim.tendon.control_period_s"), "{err}");
}

#[test]
fn tendon_profile_wire_layout() {
    let p = RobotProfile::builtin("tendon-1dof").unwrap().unwrap();
    assert_eq!(p.state_topics(), ["joint_states", "muscle_states"]);
    assert_eq!(p.command_topics(), [("muscle_controller/commands", 3)]);
    assert_eq!(
        p.signals[1].wire,
        Wire::JointState {
            topic: "muscle_states".into(),
            field: JointField::Effort,
            joint: "muscle0".into()
        }
    );
    assert_eq!(p.link.liveliness.as_deref(), Some("alive"));
}

/// A minimal profile with one state and two command signals; `extra` is
/// appended to the first command signal's table.
fn wire_profile(state_wire: &str, command_wire: &str) -> String {
    format!(
        r#"
format_version = 1
name = "w"
control_rate_hz = 10.0
pb_dim = 1
state_timeout_s = 0.5
[[signals]]
name = "q"
kind = "joint_angle"
unit = "rad"
role = "state"
min = -1.0
max = 1.0
{state_wire}
[[signals]]
name = "t"
kind = "muscle_tension"
unit = "N"
role = "state"
min = 0.0
max = 1.0
[[signals]]
name = "u0"
kind = "joint_angle"
unit = "rad"
role = "command"
min = -1.0
max = 1.0
{command_wire}
[[signals]]
name = "u1"
kind = "joint_angle"
unit = "rad"
role = "command"
min = -1.0
max = 1.0
"#
    )
}

#[test]
fn wire_defaults_follow_kind_and_order() {
    let p = RobotProfile::from_toml_str(&wire_profile("", ""), Path::new("w.toml")).unwrap();
    assert_eq!(p.state_topics(), ["joint_states", "muscle_states"]);
    assert_eq!(
        p.signals[0].wire,
        Wire::JointState {
            topic: "joint_states".into(),
            field: JointField::Position,
            joint: "q".into()
        }
    );
    assert_eq!(p.command_topics(), [("commands", 2)]);
    assert_eq!(
        p.signals[3].wire,
        Wire::ArrayElement {
            topic: "commands".into(),
            index: 1
        }
    );
}

#[test]
fn wire_errors_name_the_field() {
    let cases = [
        (
            wire_profile(r#"wire = { topic = "/joint_states" }"#, ""),
            "signals[0].wire.topic",
        ),
        (
            wire_profile(r#"wire = { topic = "a/*" }"#, ""),
            "signals[0].wire.topic",
        ),
        (
            wire_profile(r#"wire = { index = 0 }"#, ""),
            "signals[0].wire.index",
        ),
        (
            wire_profile("", r#"wire = { field = "effort" }"#),
            "signals[2].wire.field",
        ),
        (
            wire_profile("", r#"wire = { index = 1 }"#),
            "signals.u0.wire.index",
        ),
        (
            wire_profile("", r#"wire = { topic = "joint_states" }"#),
            "signals.u0.wire.topic",
        ),
        (
            wire_profile(
                r#"wire = { joint = "t", topic = "muscle_states", field = "effort" }"#,
                "",
            ),
            "signals.t.wire",
        ),
    ];
    for (text, field) in cases {
        let err = RobotProfile::from_toml_str(&text, Path::new("w.toml")).unwrap_err();
        match &err {
            ProfileError::Invalid { field: f, .. } => assert_eq!(f, field, "{err}"),
            other => panic!("expected Invalid for {field}, got {other}"),
        }
        assert!(err.to_string().starts_with("w.toml: field"), "{err}");
    }
}
