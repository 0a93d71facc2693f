use super::*;

fn arm() -> (RobotProfile, MusashiSetup) {
    let profile =
        RobotProfile::from_toml_str(PROFILE_TEXT, std::path::Path::new("builtin:musashilarm"))
            .unwrap();
    let setup = MusashiSetup::from_profile(&profile).unwrap();
    (profile, setup)
}

/// Demonstrations through the tracker stream, its calibration, the IK and
/// a body image close the box at every drawn yaw, a fast demonstrator
/// sooner than a slow one at the same yaws, and record the profile's state
/// and commands at each tick.
#[test]
fn demonstrations_through_the_tracker_close_the_box_faster_when_faster() {
    let (profile, setup) = arm();
    let mut jog = hand_jog_setup(&setup);
    jog.learned = Some(Arc::new(
        BodyImage::untrained(&setup.params.body, 8, 1).unwrap(),
    ));
    let jog = Arc::new(jog);
    // The same seed draws the same yaws for both.
    let at = |speed_range: [f64; 2]| MusashiOptions {
        demos: 2,
        speed_range,
        ..MusashiOptions::paper(11, 1)
    };
    let mut times = Vec::new();
    for opts in [at([0.6, 0.65]), at([1.25, 1.3])] {
        let (demos, calibration) = record_demos(&profile, &setup, jog.clone(), &opts).unwrap();
        // Found on the controller held at the hand, in the room's frame.
        calibration.check().unwrap();
        assert!(Calibration::default() != calibration);
        let mut closed = Vec::new();
        for d in &demos {
            assert_eq!(d.frames.len(), opts.steps);
            assert_eq!(d.state.len(), opts.steps);
            assert!(d.state.iter().all(|s| s.len() == profile.n_state()));
            assert!(d.commands.iter().flatten().all(|l| l.is_finite()));
            // The lengths sent move: the arm was driven, not held.
            let first = &d.commands[0];
            assert!(d.commands.iter().any(|c| distance(c, first) > 0.005));
            closed.push(
                d.time_to_close_s
                    .unwrap_or_else(|| panic!("the lid stayed open: {:?}", d.labels)),
            );
        }
        times.push(closed);
    }
    let slowest_fast = times[1].iter().copied().fold(f64::MIN, f64::max);
    let fastest_slow = times[0].iter().copied().fold(f64::MAX, f64::min);
    assert!(slowest_fast < fastest_slow, "{times:?}");
}

/// A trial's figures come from the traces after the settling ticks: the
/// time the lid shut, the tension norm and the lengths' speed.
#[test]
fn a_trial_is_measured_after_the_settling_ticks() {
    let (_, setup) = arm();
    let mut traced = TracedMusashi::new(setup.robot(None));
    let period = 0.2;
    let lengths = [
        vec![0.10, 0.20],
        vec![0.10, 0.20],
        vec![0.10, 0.20],
        vec![0.13, 0.24],
    ];
    for (k, l) in lengths.iter().enumerate() {
        let t = (k + 1) as f64 * period;
        traced.lid_trace.push((t, if k < 3 { 1.0 } else { 0.0 }));
        traced.lengths_m.push(l.clone());
        traced.tensions_n.push(vec![3.0, 4.0 + k as f64]);
    }
    let trial = trial_of(&traced, period, 2);
    assert!(trial.closed);
    // Shut at 0.8 s, the run starting after two ticks (0.4 s).
    assert!((trial.time_to_close_s.unwrap() - 0.4).abs() < 1e-9);
    assert_eq!(trial.l_dist_m.len(), 2);
    assert!((trial.l_dist_m[1] - 0.05).abs() < 1e-9);
    assert!((trial.mean_lvelocity_m_s - 0.05 / period).abs() < 1e-9);
    let f_norms = [(9.0f64 + 36.0).sqrt(), (9.0f64 + 49.0).sqrt()];
    assert!((trial.mean_tension_norm_n - (f_norms[0] + f_norms[1]) / 2.0).abs() < 1e-9);
}
