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
