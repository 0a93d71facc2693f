use super::robot::{MusashiRobot, MusashiSetup, SIM_NAME};
use super::*;
use crate::profile::RobotProfile;
use crate::sim::SimRobot;

const PROFILE: &str = include_str!("../../../profiles/musashilarm.toml");

fn setup() -> MusashiSetup {
    let p = RobotProfile::from_toml_str(PROFILE, std::path::Path::new("musashilarm.toml")).unwrap();
    MusashiSetup::from_profile(&p).unwrap()
}

fn setup_err(text: &str) -> String {
    let p = RobotProfile::from_toml_str(text, std::path::Path::new("m.toml")).unwrap();
    MusashiSetup::from_profile(&p).unwrap_err().to_string()
}

#[test]
fn the_profile_lays_out_seven_joints_eighteen_muscles_and_a_camera() {
    let s = setup();
    assert_eq!(s.params.body.n_joints(), 7);
    assert_eq!(s.params.body.n_muscles(), 18);
    let mut r = s.robot(None);
    let state = r.measure();
    assert_eq!(state.len(), 30);
    assert!(
        state[..12].iter().all(|v| v.is_nan()),
        "camera latents are kata's"
    );
    assert!(state[12..].iter().all(|f| f.is_finite() && *f >= 0.0));
    let observed = r.observe();
    assert_eq!(observed, s.home_rad(), "it starts at home");
    let frame = r.camera().unwrap();
    assert_eq!((frame.width, frame.height), (96, 96));
    assert!(r.probes()[0].1 > 1.6, "the lid starts open");
}

#[test]
fn every_joint_is_pulled_both_ways() {
    // Each joint has a muscle with a positive and one with a negative arm.
    let s = setup();
    for (j, spec) in s.params.body.chain.specs().enumerate() {
        let arms: Vec<f64> = s
            .params
            .body
            .muscles
            .iter()
            .map(|m| m.moment_arm_m[j])
            .collect();
        assert!(
            arms.iter().any(|g| *g > 0.0) && arms.iter().any(|g| *g < 0.0),
            "{}: {arms:?}",
            spec.name
        );
    }
}

#[test]
fn the_built_robot_differs_from_the_design_by_its_seed() {
    let s = setup();
    let a = built_body(&s.params);
    let mut other = s.params.clone();
    other.build_seed += 1;
    let b = built_body(&other);
    let design = &s.params.body;
    let off = |x: &BodyParams| -> f64 {
        x.muscles
            .iter()
            .zip(&design.muscles)
            .map(|(m, d)| (m.l0_m - d.l0_m).abs())
            .sum::<f64>()
            / 18.0
    };
    assert!(off(&a) > 5e-4 && off(&a) < 5e-3, "{}", off(&a));
    assert_ne!(a.muscles, b.muscles);
    assert_eq!(
        built_body(&s.params).muscles,
        a.muscles,
        "same seed, same robot"
    );
}

/// Hold the nominal body image of `q` at `f_n` for `seconds`.
fn hold(s: &MusashiSetup, q: &[f64], f_n: f64, seconds: f64) -> MusashiRobot {
    let mut r = s.robot(None);
    r.apply(&s.params.body.nominal_lengths_m(q, f_n));
    r.advance(seconds);
    r
}

#[test]
fn the_home_command_brings_the_arm_home_and_holds_it_still() {
    let s = setup();
    let mut r = s.robot(None);
    r.apply(&s.home_command());
    r.advance(3.0);
    let q = r.observe();
    let home = s.home_rad();
    // The nominal body image at 10 N ignores gravity and the build errors:
    // near home, not on it.
    assert!(
        q.iter().zip(&home).all(|(a, b)| (a - b).abs() < 0.35),
        "{q:?} vs {home:?}"
    );
    let before = r.sim().hand_m();
    r.advance(1.0);
    let after = r.sim().hand_m();
    let moved: f64 = before.iter().zip(&after).map(|(a, b)| (a - b).abs()).sum();
    assert!(moved < 1e-3, "still moving: {moved} m");
}

#[test]
fn the_body_image_of_a_posture_brings_the_arm_near_it_under_gravity() {
    let s = setup();
    let target = [0.7, 0.3, 0.2, 1.2, 0.3, 0.2, 0.1];
    let mut r = hold(&s, &target, 80.0, 4.0);
    let q = r.observe();
    for (j, (got, want)) in q.iter().zip(&target).enumerate() {
        assert!(got.is_finite());
        // Gravity, friction and the build errors keep it off, but near.
        assert!((got - want).abs() < 0.35, "joint {j}: {got} vs {want}");
    }
    let f = r.measure();
    assert!(f[12..].iter().any(|f| *f > 40.0), "{:?}", &f[12..]);
    // And it has settled.
    let before = r.observe();
    r.advance(1.0);
    let drift: f64 = before
        .iter()
        .zip(r.observe())
        .map(|(a, b)| (a - b).abs())
        .sum();
    assert!(drift < 0.01, "drift {drift} rad");
}

#[test]
fn turning_the_box_keeps_its_lid_open_and_close_shuts_it() {
    let s = setup();
    let mut r = s.robot(None);
    r.scene_command("yaw 20").unwrap();
    assert!(r.sim().scene().is_open());
    assert!((r.sim().scene().yaw_rad() - 20f64.to_radians()).abs() < 1e-12);
    r.scene_command("close").unwrap();
    assert_eq!(r.probes()[0].1, 0.0);
    assert!(r.scene_command("fly").is_err());
}

#[test]
fn bad_tables_name_the_file_and_the_field() {
    let err = setup_err(&PROFILE.replace(
        "moment_arm_m = { elbow_flexion = 0.03 }",
        "moment_arm_m = { elbow = 0.03 }",
    ));
    assert!(
        err.contains("m.toml")
            && err.contains("sim.musashilarm.body.muscles[12].moment_arm_m.elbow"),
        "{err}"
    );
    let err = setup_err(&PROFILE.replace("max_deg = 140.0", "max_deg = -10.0"));
    assert!(
        err.contains("sim.musashilarm.body.joints[3].max_deg"),
        "{err}"
    );
    let err = setup_err(&PROFILE.replace("lid_stop_deg = 110.0", "lid_stop_deg = 80.0"));
    assert!(err.contains("sim.musashilarm.scene.lid_stop_deg"), "{err}");
    let err = setup_err(&PROFILE.replace("hand_m =", "hand_position_m ="));
    assert!(err.contains("hand_position_m"), "{err}");
    let at = PROFILE
        .find("[[signals]]\nname = \"l_extensor_carpi_ulnaris\"")
        .unwrap();
    let end = PROFILE[at..].find("# Observed").unwrap() + at;
    let err = setup_err(&format!("{}{}", &PROFILE[..at], &PROFILE[end..]));
    assert!(
        err.contains("signals") && err.contains("18 muscle_length"),
        "{err}"
    );
    assert_eq!(SIM_NAME, "musashilarm");
}
