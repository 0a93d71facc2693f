//! Robot profiles: the built-in loads, and every broken fixture gives an error
//! that names the file and the field.

use std::path::PathBuf;

use kata::profile::{ProfileError, RobotProfile, SignalKind, SignalRole};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/profiles"
    ))
    .join(name)
}

/// Loads `file`, expects an error, and checks that its text names the file
/// and contains every one of `needles`.
fn expect_error(file: &str, needles: &[&str]) -> ProfileError {
    let path = fixture(file);
    let err = kata::robots::profile(&path.to_string_lossy()).expect_err(file);
    let text = err.to_string();
    assert!(
        text.contains(file),
        "error does not name the file {file}: {text}"
    );
    for n in needles {
        assert!(
            text.contains(n),
            "error for {file} does not mention `{n}`: {text}"
        );
    }
    err
}

#[test]
fn builtin_tendon_profile_has_four_states_and_three_commands() {
    let p = kata::robots::profile("tendon-1dof").unwrap();
    assert_eq!(p.n_state(), 4);
    assert_eq!(p.n_command(), 3);
    assert_eq!(p.sim.as_ref().map(|s| s.name.as_str()), Some("tendon"));
    let roles: Vec<_> = p.signals.iter().map(|s| s.role).collect();
    assert_eq!(&roles[..4], &[SignalRole::State; 4]);
    assert_eq!(&roles[4..], &[SignalRole::Command; 3]);
    let from_file = RobotProfile::load(&PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/profiles/tendon-1dof.toml"
    )))
    .unwrap();
    assert_eq!(from_file.signals, p.signals);
    assert_eq!(from_file.source_hash, p.source_hash);
}

#[test]
fn bad_kind_names_the_field_and_the_variants() {
    expect_error("bad_kind.toml", &["kind", "joint_angel", "muscle_tension"]);
}

#[test]
fn min_not_below_max_is_rejected() {
    let err = expect_error("min_ge_max.toml", &["signals[0].max", "min"]);
    assert!(matches!(err, ProfileError::Invalid { .. }));
}

#[test]
fn missing_field_is_named() {
    expect_error("missing_field.toml", &["pb_dim"]);
}

#[test]
fn negative_rate_is_rejected() {
    expect_error("negative_rate.toml", &["control_rate_hz", "-5"]);
}

#[test]
fn duplicate_signal_name_is_rejected() {
    expect_error("duplicate_name.toml", &["signals[1].name", "`q`"]);
}

#[test]
fn wrong_format_version_is_rejected() {
    expect_error("wrong_version.toml", &["format_version", "found 2"]);
}

#[test]
fn unknown_field_is_rejected() {
    expect_error("unknown_field.toml", &["max_delta_per_tik"]);
}

#[test]
fn negative_max_delta_is_rejected() {
    expect_error(
        "negative_max_delta.toml",
        &["signals[1].max_delta_per_tick"],
    );
}

#[test]
fn non_physical_sim_constant_is_rejected() {
    expect_error("bad_sim_constant.toml", &["sim.tendon.r_m"]);
}

/// A profile whose command (not its state) is a muscle tension: valid, and
/// every tension lookup reads the state only, so nothing indexes past it.
#[test]
fn a_tension_command_is_not_read_as_state() {
    let p = RobotProfile::load(&fixture("tension_command.toml")).unwrap();
    assert_eq!(
        p.command_indices_of_kind(SignalKind::MuscleTension),
        vec![0]
    );
    assert!(p
        .state_indices_of_kind(SignalKind::MuscleTension)
        .is_empty());
    assert_eq!(p.x_indices_of_kind(SignalKind::MuscleTension), vec![1]);
    let state = [0.3];
    assert_eq!(p.total_tension_n(&state), None);
    assert_eq!(p.tension_norm_n(&state), None);
    assert!(kata::robots::Robot::from_profile(p).unwrap().sim.is_none());
}

#[test]
fn unreadable_file_names_the_path() {
    let err = RobotProfile::load(&fixture("does_not_exist.toml")).unwrap_err();
    assert!(err.to_string().contains("does_not_exist.toml"));
    let err = kata::robots::profile("does/not/exist.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("tendon-1dof"), "{err}");
}
