use super::*;

fn sim(noise: Option<u64>) -> Pr2Sim {
    Pr2Sim::with_defaults(noise).unwrap()
}

#[test]
fn the_follower_tracks_its_command_with_a_lag_inside_its_limits() {
    let mut s = sim(None);
    let start = s.joints(Side::Left);
    let mut target = start;
    target[3] = -0.4; // elbow
    target[0] = 0.9; // pan
    s.command_left(&target);
    s.advance(0.1);
    let early = s.joints(Side::Left);
    // Velocity-limited: pan moves at most 0.1 s x its limit.
    let pan_limit = s.arms().limits(Side::Left)[0].velocity;
    assert!((early[0] - start[0]).abs() <= pan_limit * 0.1 + 1e-9);
    assert!((early[0] - start[0]).abs() > 0.05, "{early:?}");
    s.advance(2.0);
    let late = s.joints(Side::Left);
    for i in 0..ARM_JOINTS {
        assert!((late[i] - target[i]).abs() < 1e-3, "joint {i}: {late:?}");
    }
    // Out-of-limit and non-finite commands: clamped, or that joint kept.
    let mut wild = target;
    wild[3] = 2.0; // elbow's upper limit is 0
    wild[1] = f64::NAN;
    s.command_left(&wild);
    s.advance(3.0);
    let q = s.joints(Side::Left);
    assert!(q[3].abs() < 1e-3 && q[3] <= 0.0);
    assert!((q[1] - target[1]).abs() < 1e-3);
}

#[test]
fn the_leader_stays_where_it_is_put() {
    let mut s = sim(None);
    let mut q = mirrored(&s.params().rest_left);
    q[0] = -0.5;
    s.place_leader(&q);
    s.advance(1.0);
    assert_eq!(s.joints(Side::Right), q);
    // Outside its limits (the right pan is mirrored: -2.2854..0.7146).
    q[0] = 1.5;
    s.place_leader(&q);
    assert!((s.joints(Side::Right)[0] - (1.5 - std::f64::consts::FRAC_PI_4)).abs() < 1e-9);
}

#[test]
fn a_mirrored_follower_reflects_the_leader_across_the_body() {
    let mut s = sim(None);
    let leader: ArmJoints = [-0.4, 0.5, -0.7, -1.1, 0.6, -0.9, 0.3];
    s.place_leader(&leader);
    s.command_left(&mirrored(&leader));
    s.advance(3.0);
    let l = s
        .arms()
        .tool_pose(Side::Left, &s.joints(Side::Left))
        .position;
    let r = s
        .arms()
        .tool_pose(Side::Right, &s.joints(Side::Right))
        .position;
    assert!((l[0] - r[0]).abs() < 1e-4 && (l[1] + r[1]).abs() < 1e-4 && (l[2] - r[2]).abs() < 1e-4);
    assert_eq!(mirrored(&mirrored(&leader)), leader);
}

#[test]
fn frames_are_deterministic_and_show_the_lid() {
    let mut a = sim(None);
    let f = a.render();
    assert_eq!((f.width, f.height, f.rgb.len()), (96, 96, 96 * 96 * 3));
    assert!(sim(None).render() == f, "frames differ");
    a.scene_command(&SceneCommand::Open);
    let open = a.render();
    let changed = f.rgb.iter().zip(&open.rgb).filter(|(x, y)| x != y).count();
    assert!(changed > 300, "opening the lid changed {changed} bytes");
    // The closed lid's yellow is in view.
    let yellow = |fr: &Frame| {
        fr.rgb
            .chunks(3)
            .filter(|p| p[0] > 200 && p[1] > 170 && p[2] < 140)
            .count()
    };
    assert!(yellow(&f) > 300, "{}", yellow(&f));
    // The box turns with its yaw.
    a.scene_command(&SceneCommand::Yaw(25.0));
    let turned = a.render();
    assert!(turned != f, "the yaw did not change the frame");
}

#[test]
fn sensor_noise_is_seeded() {
    let mut a = sim(Some(7));
    let mut b = sim(Some(7));
    let mut c = sim(Some(8));
    assert_eq!(a.measure(), b.measure());
    assert_ne!(a.measure(), c.measure());
    b.measure();
    let (fa, fb, fc) = (a.render(), b.render(), c.render());
    assert!(fa == fb, "same seed, different frames");
    assert!(fa != fc, "different seeds, same frame");
    let clean = sim(None).render();
    let mean_abs: f64 = fa
        .rgb
        .iter()
        .zip(&clean.rgb)
        .map(|(x, y)| f64::from(x.abs_diff(*y)))
        .sum::<f64>()
        / clean.rgb.len() as f64;
    assert!(mean_abs > 0.5 && mean_abs < 4.0, "{mean_abs}");
    let q = a.measure();
    let truth = a.joints(Side::Left);
    assert!(q.left.iter().zip(&truth).all(|(m, t)| (m - t).abs() < 0.02));
}

#[test]
fn the_profile_carries_the_urdf_limits_and_the_mirror_map() {
    let p = crate::profile::RobotProfile::from_toml_str(
        include_str!("../../../profiles/pr2.toml"),
        std::path::Path::new("pr2.toml"),
    )
    .unwrap();
    let arms = kinematics::Pr2Arms::new().unwrap();
    let period = p.control_period_s();
    let check = |side: Side, signals: Vec<&crate::profile::Signal>| {
        let limits = arms.limits(side);
        assert_eq!(signals.len(), ARM_JOINTS);
        for (s, l) in signals.iter().zip(&limits) {
            // A continuous roll is kept within one turn, to 4 decimals.
            let (lo, hi, tol) = match (l.lower, l.upper) {
                (Some(lo), Some(hi)) => (lo, hi, 1e-9),
                _ => (-std::f64::consts::PI, std::f64::consts::PI, 1e-4),
            };
            assert!(
                (s.min - lo).abs() < tol && (s.max - hi).abs() < tol,
                "{}",
                s.name
            );
            if let Some(d) = s.max_delta_per_tick {
                assert!((d - l.velocity * period).abs() < 1e-3, "{}", s.name);
            }
        }
    };
    check(Side::Left, p.command_signals().iter().collect());
    check(Side::Left, p.observed[..7].iter().collect());
    check(Side::Right, p.observed[7..].iter().collect());
    for (i, name) in Side::Left.joint_names().iter().enumerate() {
        assert_eq!(p.observed[i].name, *name);
    }
    let signs: Vec<f64> = p.mirror.iter().map(|m| m.sign).collect();
    assert_eq!(signs, MIRROR_SIGNS);
}
