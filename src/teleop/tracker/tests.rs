use super::*;
use crate::clock::ManualClock;
use crate::robots::musashi::hand_jog_setup;
use crate::sim::musashi::robot::MusashiSetup;
use k::nalgebra::Unit;

fn turn(axis: Vector3<f64>, deg: f64) -> Matrix3<f64> {
    Rotation3::from_axis_angle(&Unit::new_normalize(axis), deg.to_radians()).into_inner()
}

fn pose(x: f64, y: f64, z: f64, rotation: Matrix3<f64>) -> HandPose {
    HandPose {
        position_m: Vector3::new(x, y, z),
        rotation,
    }
}

fn close(a: &HandPose, b: &HandPose, tol: f64) -> bool {
    (a.position_m - b.position_m).norm() < tol && (a.rotation - b.rotation).abs().max() < tol
}

#[test]
fn a_pose_message_round_trips_and_bad_ones_are_refused() {
    let p = pose(0.3, -0.2, 1.1, turn(Vector3::new(1.0, 2.0, 3.0), 70.0));
    let back = pose_from_msg(&pose_to_msg(&p)).unwrap();
    assert!(close(&p, &back, 1e-12), "{p:?} {back:?}");
    // A quaternion of twice unit length is the same rotation.
    let mut m = pose_to_msg(&p);
    m.orientation.x *= 2.0;
    m.orientation.y *= 1.2;
    m.orientation.z *= 1.2;
    m.orientation.w *= 1.2;
    m.orientation.x /= 2.0 / 1.2;
    assert!(close(&p, &pose_from_msg(&m).unwrap(), 1e-12));
    let mut nan = pose_to_msg(&p);
    nan.position.y = f64::NAN;
    assert!(pose_from_msg(&nan).unwrap_err().contains("non-finite"));
    let mut zero = pose_to_msg(&p);
    zero.orientation = msg::Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 0.0,
    };
    assert!(pose_from_msg(&zero)
        .unwrap_err()
        .contains("unit quaternion"));
}

#[test]
fn calibration_puts_the_controller_at_the_hand_and_maps_its_moves() {
    let tracker_at_hand = pose(1.5, 0.2, 0.9, turn(Vector3::z(), 120.0));
    let hand = pose(0.35, -0.1, -0.2, turn(Vector3::y(), -90.0));
    let c = Calibration::from_pair(&tracker_at_hand, &hand);
    c.check().unwrap();
    assert!(close(&c.apply(&tracker_at_hand), &hand, 1e-12));
    // The controller moved 10 cm along the tracker's x and turned about
    // its own z: the hand target moves 10 cm along that axis as the base
    // sees it and turns the same way relative to the hand.
    let moved = HandPose {
        position_m: tracker_at_hand.position_m + Vector3::new(0.1, 0.0, 0.0),
        rotation: tracker_at_hand.rotation * turn(Vector3::z(), 30.0),
    };
    let target = c.apply(&moved);
    let r = Matrix3::from_fn(|i, j| c.rotation[i][j]);
    let step = target.position_m - hand.position_m;
    assert!((step - r * Vector3::new(0.1, 0.0, 0.0)).norm() < 1e-12);
    assert!((step.norm() - 0.1).abs() < 1e-12);
    let relative = hand.rotation.transpose() * target.rotation;
    assert!((relative - turn(Vector3::z(), 30.0)).abs().max() < 1e-12);
    // Kept in station.toml and read back the same.
    let text = toml::to_string(&c).unwrap();
    let back: Calibration = toml::from_str(&text).unwrap();
    assert_eq!(back, c);
}

#[test]
fn a_calibration_that_is_not_a_rotation_is_refused() {
    Calibration::default().check().unwrap();
    let mut scaled = Calibration::default();
    scaled.rotation[0][0] = 2.0;
    assert!(scaled.check().is_err());
    let mut mirrored = Calibration::default();
    mirrored.rotation[2][2] = -1.0;
    assert!(mirrored.check().is_err(), "determinant -1 is a reflection");
    let mut nan = Calibration::default();
    nan.translation_m[1] = f64::NAN;
    assert!(nan.check().is_err());
}

#[test]
fn buttons_act_on_their_press_not_while_held() {
    let mut edges = ButtonEdges::default();
    let b = |trigger, grip, menu| TrackerButtons {
        trigger,
        grip,
        menu,
    };
    assert_eq!(
        edges.update(b(true, false, false)),
        [TrackerAction::ToggleRecording]
    );
    assert!(edges.update(b(true, false, false)).is_empty());
    assert!(edges.update(b(false, false, false)).is_empty());
    assert_eq!(
        edges.update(b(true, true, true)),
        [
            TrackerAction::ToggleRecording,
            TrackerAction::Discard,
            TrackerAction::Label
        ]
    );
    assert_eq!(edges.update(b(false, true, false)), []);
}

#[test]
fn openvr_buttons_and_poses_convert_to_the_z_up_frame() {
    let pressed = (1u64 << openvr_map::BUTTON_TRIGGER) | (1u64 << openvr_map::BUTTON_MENU);
    assert_eq!(
        openvr_map::buttons(pressed),
        TrackerButtons {
            trigger: true,
            grip: false,
            menu: true
        }
    );
    assert_eq!(openvr_map::buttons(1 << 7), TrackerButtons::default());
    // 1 m up and 2 m in front of the origin (OpenVR's -z is forward).
    let m = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 1.0],
        [0.0, 0.0, 1.0, -2.0],
    ];
    let p = openvr_map::pose(&m).unwrap();
    assert!((p.position_m - Vector3::new(2.0, 0.0, 1.0)).norm() < 1e-12);
    assert!((p.rotation - Matrix3::identity()).abs().max() < 1e-12);
    // A turn about OpenVR's up axis (y) is a turn about z.
    let yaw = turn(Vector3::y(), 40.0);
    let m = std::array::from_fn(|i| {
        let mut row = [0.0f32; 4];
        for j in 0..3 {
            row[j] = yaw[(i, j)] as f32;
        }
        row
    });
    let p = openvr_map::pose(&m).unwrap();
    assert!((p.rotation - turn(Vector3::z(), 40.0)).abs().max() < 1e-6);
    let mut bad = m;
    bad[1][3] = f32::NAN;
    assert!(openvr_map::pose(&bad).is_none());
}

struct Rig {
    kind: TrackedHandKind,
    slot: Arc<PoseSlot>,
    clock: Arc<ManualClock>,
    home: HandPose,
}

fn rig() -> Rig {
    let profile = crate::robots::profile("musashilarm").unwrap();
    let sim = MusashiSetup::from_profile(&profile).unwrap();
    let setup = Arc::new(hand_jog_setup(&sim));
    let home = setup.home_pose();
    let slot = Arc::new(PoseSlot::new("test tracker"));
    let clock = Arc::new(ManualClock::new());
    let kind = TrackedHandKind::new(setup, slot.clone(), None, clock.clone());
    Rig {
        kind,
        slot,
        clock,
        home,
    }
}

impl Rig {
    fn put(&self, pose: HandPose) {
        self.slot.put(TrackerSample {
            pose,
            received_s: self.clock.now_s(),
            buttons: None,
            battery_fraction: Some(0.8),
        });
    }
}

#[test]
fn the_hand_follows_a_calibrated_tracker_and_holds_without_one() {
    let rig = rig();
    let mut hand = rig.kind.source();
    hand.reset();
    let home_u = hand.start_command();
    // No pose, no calibration: it holds home and says why.
    assert_eq!(hand.next_command(&Reading::default()), home_u);
    let warning = hand.status().unwrap().warning.unwrap();
    assert!(warning.contains("not calibrated"), "{warning}");
    assert!(rig.kind.calibrate().unwrap_err().contains("no fresh pose"));

    // The controller in a tracker frame turned 90 deg and 2 m away.
    let at_hand = pose(2.0, 1.0, 0.5, turn(Vector3::z(), 90.0));
    rig.put(at_hand);
    let c = rig.kind.calibrate().unwrap();
    assert_eq!(rig.kind.calibration(), Some(c));
    assert_eq!(hand.next_command(&Reading::default()), home_u);

    // The controller moved to where the hand is 6 cm forward of home.
    let r = Matrix3::from_fn(|i, j| c.rotation[i][j]);
    let goal = rig.home.position_m + Vector3::new(0.06, 0.0, 0.0);
    let tracker_goal = r.transpose() * (goal - Vector3::from(c.translation_m));
    assert!(((tracker_goal - at_hand.position_m).norm() - 0.06).abs() < 1e-9);
    for _ in 0..10 {
        rig.clock.advance(0.1);
        rig.put(HandPose {
            position_m: tracker_goal,
            rotation: at_hand.rotation,
        });
        let u = hand.next_command(&Reading::default());
        assert_eq!(u.len(), 18);
    }
    let status = hand.status().unwrap();
    assert!(status.warning.is_none(), "{status:?}");
    assert!(status
        .lines
        .iter()
        .any(|(k, v)| k == "IK" && v == "reached"));
    assert!(status
        .lines
        .iter()
        .any(|(k, v)| k == "battery" && v == "80 %"));
    let reached = rig.kind.setup.ik.hand_pose(hand.q_ref_rad()).position_m;
    assert!((reached - goal).norm() < 5e-3, "{reached} vs {goal}");

    // The tracker goes quiet: the arm holds where it is and says so.
    let held = hand.q_ref_rad().to_vec();
    rig.clock.advance(1.0);
    hand.next_command(&Reading::default());
    assert_eq!(hand.q_ref_rad(), held);
    let warning = hand.status().unwrap().warning.unwrap();
    assert!(warning.contains("tracker lost"), "{warning}");

    // A target 2 m away: the closest pose, a bounded step a tick, flagged.
    let max_step = rig.kind.setup.ik.settings.max_solve_step_rad;
    for _ in 0..30 {
        rig.clock.advance(0.1);
        rig.put(HandPose {
            position_m: tracker_goal + Vector3::new(0.0, -2.0, 0.0),
            rotation: at_hand.rotation,
        });
        let before = hand.q_ref_rad().to_vec();
        hand.next_command(&Reading::default());
        let step = before
            .iter()
            .zip(hand.q_ref_rad())
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(step <= max_step + 1e-9, "step {step}");
    }
    let warning = hand.status().unwrap().warning.unwrap();
    assert!(warning.contains("out of reach"), "{warning}");
}

#[test]
fn a_replay_gives_each_pose_at_its_offset_and_starts_again_with_an_episode() {
    use super::replay::PoseReplay;
    let clock = Arc::new(ManualClock::new());
    clock.advance(100.0);
    let at = |x: f64| pose(x, 0.0, 0.0, Matrix3::identity());
    // Times of any origin, out of order.
    let replay = PoseReplay::new(
        "replay /vive/pose",
        vec![(50.5, at(2.0)), (50.0, at(1.0)), (51.5, at(3.0))],
        clock.clone(),
    )
    .unwrap();
    assert_eq!(replay.duration_s(), 1.5);
    let x = |r: &PoseReplay| r.latest().unwrap().pose.position_m[0];
    assert_eq!(x(&replay), 1.0);
    clock.advance(0.6);
    assert_eq!(x(&replay), 2.0);
    assert_eq!(replay.counts().received, 2);
    clock.advance(1.0);
    let last = replay.latest().unwrap();
    assert_eq!(last.pose.position_m[0], 3.0);
    assert_eq!(last.received_s, 101.5);
    // Past its end the last pose ages, so a tracked hand holds.
    clock.advance(1.0);
    assert!(clock.now_s() - replay.latest().unwrap().received_s > MAX_POSE_AGE_S);
    replay.restart();
    assert_eq!(x(&replay), 1.0);
    assert!(PoseReplay::new("empty", Vec::new(), clock.clone())
        .unwrap_err()
        .contains("no poses"));
    assert!(PoseReplay::new("nan", vec![(f64::NAN, at(0.0))], clock)
        .unwrap_err()
        .contains("not finite"));
}
