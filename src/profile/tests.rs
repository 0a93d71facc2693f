use super::*;

#[test]
fn builtin_tendon_profile_loads_with_spec_defaults() {
    let p = crate::robots::profile("tendon-1dof").unwrap();
    assert_eq!(p.name, "tendon-1dof");
    assert_eq!((p.n_state(), p.n_command()), (4, 3));
    assert_eq!(p.pb_dim, 2);
    assert!((p.control_period_s() - 0.2).abs() < 1e-12);
    assert_eq!(p.sim.as_ref().map(|s| s.name.as_str()), Some("tendon"));
    assert_eq!(p.origin, PathBuf::from("builtin:tendon-1dof"));
    assert_eq!(p.source_hash.len(), 64);
    let names: Vec<_> = p.signals.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(
        names,
        ["theta", "f0", "f1", "f2", "lref0", "lref1", "lref2"]
    );
    assert_eq!(
        p.x_indices_of_kind(SignalKind::MuscleTension),
        vec![1, 2, 3]
    );
    assert_eq!(
        p.state_indices_of_kind(SignalKind::MuscleTension),
        vec![1, 2, 3]
    );
    assert_eq!(
        p.command_indices_of_kind(SignalKind::MuscleLength),
        vec![0, 1, 2]
    );
    assert!(p
        .command_indices_of_kind(SignalKind::MuscleTension)
        .is_empty());
    let s = [0.1, 3.0, 4.0, 12.0];
    assert_eq!(p.total_tension_n(&s), Some(19.0));
    assert_eq!(p.tension_norm_n(&s), Some(13.0));
}

#[test]
fn the_timing_scales_with_a_sped_up_simulator_but_not_below_its_floor() {
    let p = crate::robots::profile("tendon-1dof").unwrap();
    let t = p.timing(1.0);
    assert!((t.period_s - 0.2).abs() < 1e-12 && (t.state_timeout_s - 0.6).abs() < 1e-12);
    let t = p.timing(10.0);
    assert!((t.period_s - 0.02).abs() < 1e-12);
    assert_eq!(t.state_timeout_s, MIN_SCALED_STATE_TIMEOUT_S);
    let t = p.timing(0.5);
    assert!((t.state_timeout_s - 1.2).abs() < 1e-12);
    assert_eq!(p.timing(f64::NAN).rate_scale, 1.0);
}

#[test]
fn the_sim_table_is_kept_as_written_but_must_be_one_table() {
    let text = include_str!("../../profiles/tendon-1dof.toml");
    let start = text.find("[sim.tendon]").unwrap();
    let with = |sim: &str| format!("{}{sim}", &text[..start]);
    let p = RobotProfile::from_toml_str(&with("[sim.arm]\nanything = 1\n"), Path::new("a.toml"))
        .unwrap();
    let sim = p.sim.unwrap();
    assert_eq!(sim.name, "arm");
    assert_eq!(
        sim.table.get("anything").and_then(|v| v.as_integer()),
        Some(1)
    );
    for (bad, needle) in [
        ("[sim]\n", "empty `[sim]`"),
        (
            "[sim.a]\nx = 1\n[sim.b]\ny = 2\n",
            "found `[sim.a]` and `[sim.b]`",
        ),
        ("[sim]\narm = 3\n", "sim.arm"),
    ] {
        let err = RobotProfile::from_toml_str(&with(bad), Path::new("b.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("b.toml") && err.contains(needle),
            "{bad}: {err}"
        );
    }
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
fn resolve_lists_builtins_for_unknown_names() {
    let err = crate::robots::profile("no-such-robot")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("no-such-robot") && err.contains("tendon-1dof"),
        "{err}"
    );
    assert!(crate::robots::profile("tendon-1dof").is_ok());
}

#[test]
fn tendon_profile_wire_layout() {
    let p = crate::robots::profile("tendon-1dof").unwrap();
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

#[test]
fn a_bridged_robot_names_its_publisher_instead_of_a_token() {
    let text = include_str!("../../profiles/tendon-1dof.toml");
    let bridged = text.replace(
        "liveliness = \"alive\"",
        "ros2dds_publisher = \"joint_states\"",
    );
    let p = RobotProfile::from_toml_str(&bridged, Path::new("b.toml")).unwrap();
    assert_eq!(p.link.liveliness, None);
    assert_eq!(p.link.ros2dds_publisher.as_deref(), Some("joint_states"));

    let both = text.replace(
        "liveliness = \"alive\"",
        "liveliness = \"alive\"\nros2dds_publisher = \"joint_states\"",
    );
    let err = RobotProfile::from_toml_str(&both, Path::new("b.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("b.toml") && err.contains("link.ros2dds_publisher"),
        "{err}"
    );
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

const PR2: &str = include_str!("../../profiles/pr2.toml");

fn pr2_with(from: &str, to: &str) -> Result<RobotProfile, ProfileError> {
    assert!(PR2.contains(from), "{from}");
    RobotProfile::from_toml_str(&PR2.replacen(from, to, 1), Path::new("pr2.toml"))
}

fn invalid_field(r: Result<RobotProfile, ProfileError>) -> String {
    match r {
        Err(ProfileError::Invalid { field, .. }) => field,
        other => panic!("expected an invalid field, got {other:?}"),
    }
}

#[test]
fn pr2_profile_has_a_camera_latent_state_observed_arms_and_a_mirror() {
    let p = RobotProfile::from_toml_str(PR2, Path::new("pr2.toml")).unwrap();
    assert_eq!((p.n_state(), p.n_command(), p.observed.len()), (12, 7, 14));
    assert!(p
        .state_signals()
        .iter()
        .all(|s| s.kind == SignalKind::ImageLatent && s.wire == Wire::Derived));
    assert_eq!(p.pb_dim, 3);
    let cam = p.camera.clone().unwrap();
    assert_eq!(
        (cam.topic.as_str(), cam.format, cam.width_px, cam.height_px),
        ("head_camera/image_raw", ImageFormat::Raw, 96, 96)
    );
    assert_eq!(p.state_topics(), ["joint_states"]);
    assert_eq!(
        p.command_topics(),
        [("l_arm_position_controller/commands", 7)]
    );
    // jvelocity finds the joint-angle commands in x.
    assert_eq!(
        p.x_indices_of_kind(SignalKind::JointAngle),
        (12..19).collect::<Vec<_>>()
    );
    let signs: Vec<f64> = p.mirror.iter().map(|m| m.sign).collect();
    assert_eq!(signs, [-1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0]);
    assert_eq!(p.mirror[0].leader, "r_shoulder_pan_joint");
    assert_eq!(p.mirror[0].follower, "l_shoulder_pan_ref");
    assert_eq!(p.observed_index("r_wrist_roll_joint"), Some(13));
    // The episode records the camera with the rest.
    let topics = crate::wire::topics::robot_topics(&p, "pr2");
    assert!(topics
        .iter()
        .any(|t| t.key == "pr2/head_camera/image_raw" && t.type_name == "sensor_msgs/msg/Image"));
    let compressed = pr2_with("format = \"raw\"", "format = \"compressed\"").unwrap();
    assert!(crate::wire::topics::robot_topics(&compressed, "pr2")
        .iter()
        .any(|t| t.type_name == "sensor_msgs/msg/CompressedImage"));
}

#[test]
fn camera_and_mirror_errors_name_the_field() {
    let no_camera = {
        let start = PR2.find("[camera]").unwrap();
        let end = PR2[start..].find("\n\n").unwrap() + start;
        format!("{}{}", &PR2[..start], &PR2[end..])
    };
    assert_eq!(
        invalid_field(RobotProfile::from_toml_str(
            &no_camera,
            Path::new("pr2.toml")
        )),
        "camera"
    );
    assert_eq!(
        invalid_field(pr2_with("width_px = 96", "width_px = 4")),
        "camera.width_px"
    );
    assert_eq!(
        invalid_field(pr2_with(
            "topic = \"head_camera/image_raw\"",
            "topic = \"joint_states\""
        )),
        "camera.topic"
    );
    assert_eq!(
        invalid_field(pr2_with(
            "leader = \"r_shoulder_pan_joint\"",
            "leader = \"r_nope\""
        )),
        "mirror[0].leader"
    );
    assert_eq!(
        invalid_field(pr2_with(
            "leader = \"r_shoulder_pan_joint\"",
            "leader = \"z0\""
        )),
        "mirror[0].leader"
    );
    assert_eq!(
        invalid_field(pr2_with(
            "follower = \"l_shoulder_lift_ref\"",
            "follower = \"l_shoulder_pan_ref\""
        )),
        "mirror[1].follower"
    );
    assert_eq!(
        invalid_field(pr2_with("sign = 1.0", "sign = 0.5")),
        "mirror[1].sign"
    );
    assert_eq!(
        invalid_field(pr2_with(
            "name = \"z0\"\nkind = \"image_latent\"\nunit = \"1\"\nrole = \"state\"",
            "name = \"z0\"\nkind = \"image_latent\"\nunit = \"1\"\nrole = \"observed\""
        )),
        "signals[0].role"
    );
    // Two signals reading one joint, observed or not, is an error too.
    assert!(pr2_with(
        "joint = \"r_shoulder_pan_joint\"",
        "joint = \"l_shoulder_pan_joint\""
    )
    .is_err());
}
