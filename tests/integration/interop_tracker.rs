//! A hand tracker over Zenoh against code no one here wrote: Python's
//! `eclipse-zenoh` publishes `geometry_msgs/msg/PoseStamped` serialised by
//! `rosbags`, as a ROS 2 VIVE driver on another machine would, and kata's
//! `ZenohPoseSource` takes them; then the MusashiLarm's tracked hand
//! follows them through the calibration, IK and the body image.

use crate::common::busy;
use crate::common::python;
use crate::common::sim_node;
use crate::common::station;

use std::io::{Read, Write};
use std::process::{Command, Stdio};
use std::sync::Arc;

use kata::clock::ManualClock;
use kata::link::zenoh::pose::ZenohPoseSource;
use kata::link::zenoh::{Role, ZenohOptions};
use kata::robots::musashi::hand_jog_setup;
use kata::sim::musashi::robot::MusashiSetup;
use kata::teleop::ik::HandPose;
use kata::teleop::tracker::replay::PoseReplay;
use kata::teleop::tracker::{pose_from_msg, Calibration, PoseSource, TrackedHandKind};
use kata::teleop::{CommandSource, Reading};
use kata::wire::msg;
use serde_json::Value;
use sim_node::free_port;

#[test]
fn poses_from_a_python_ros2_tracker_drive_the_tracked_hand() {
    let Some(py) = python::interpreter("interop_tracker") else {
        return;
    };
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let options = ZenohOptions {
        listen: vec![endpoint.clone()],
        ..Default::default()
    };
    let session = options.open(Role::Robot).expect("a Zenoh session");
    // Poses are timed on a manual clock, so that their freshness is the
    // test's to decide, not the machine's load.
    let manual = Arc::new(ManualClock::new());
    let key = "vive/controller/pose";
    let tracker: Arc<dyn PoseSource> =
        Arc::new(ZenohPoseSource::subscribe(&session, key, manual.clone(), None).unwrap());

    let out = python::run(
        &py,
        &python::script("pose_publisher.py"),
        &["burst", &endpoint, key, "150"],
        "",
    );
    let v: Value = serde_json::from_str(out.trim()).expect("JSON from pose_publisher.py");
    let sent = v["sent"].as_array().unwrap();
    let last = pose_of(sent.last().unwrap());

    let counts = tracker.counts();
    // Most of the 150: the first may go before the route to kata is up.
    assert!(counts.received >= 50, "{counts:?}");
    assert_eq!(counts.rejected, 1, "{counts:?}");
    assert!(counts.last_error.unwrap().contains("PoseStamped"));
    let got = tracker.latest().expect("a pose");
    assert!((got.pose.position_m - last.position_m).norm() < 1e-12);
    // 15 deg about z: the rotation's first column is (cos 15, sin 15, 0).
    let r = got.pose.rotation;
    assert!((r[(0, 0)] - 15f64.to_radians().cos()).abs() < 1e-9, "{r}");
    assert!((r[(1, 0)] - 15f64.to_radians().sin()).abs() < 1e-9, "{r}");
    assert_eq!(got.received_s, 0.0, "timed on the manual clock");

    // The tracked hand follows it: calibrated on the first pose sent (the
    // controller held at the hand at home), the arm goes where the
    // controller went, 10 cm and 15 deg away, through IK and the body image.
    let profile = kata::robots::profile("musashilarm").unwrap();
    let setup = Arc::new(hand_jog_setup(
        &MusashiSetup::from_profile(&profile).unwrap(),
    ));
    let home = setup.home_pose();
    let first = pose_of(&sent[0]);
    let calibration = Calibration::from_pair(&first, &home);
    let kind = TrackedHandKind::new(
        setup.clone(),
        tracker.clone(),
        Some(calibration),
        manual.clone(),
    );
    let mut hand = kind.source();
    hand.reset();
    for _ in 0..15 {
        hand.next_command(&Reading::default());
    }
    let expected = calibration.apply(&got.pose);
    let reached = setup.ik.hand_pose(hand.q_ref_rad());
    let moved = (expected.position_m - home.position_m).norm();
    assert!((moved - 0.1).abs() < 1e-6, "the target moved {moved} m");
    let error = (reached.position_m - expected.position_m).norm();
    assert!(
        error < 5e-3,
        "the hand is {error} m from the tracker's target: {:?}",
        hand.status()
    );
    let status = hand.status().unwrap();
    assert!(status.warning.is_none(), "{status:?}");
    assert!(
        status.lines[0].1.starts_with("zenoh vive/controller/pose"),
        "{status:?}"
    );

    // Calibrating now puts the controller's pose at home; a second without
    // a pose and the hand holds, saying so.
    let c = kind.calibrate().expect("a fresh pose to calibrate on");
    assert!((c.apply(&got.pose).position_m - home.position_m).norm() < 1e-9);
    manual.advance(1.0);
    let held = hand.q_ref_rad().to_vec();
    hand.next_command(&Reading::default());
    assert_eq!(hand.q_ref_rad(), held);
    let warning = hand.status().unwrap().warning.unwrap();
    assert!(warning.contains("tracker lost"), "{warning}");
}

/// `[x, y, z, qx, qy, qz, qw]` as the script sent it, as a pose.
fn pose_of(v: &Value) -> HandPose {
    let n: Vec<f64> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    pose_from_msg(&msg::Pose {
        position: msg::Point {
            x: n[0],
            y: n[1],
            z: n[2],
        },
        orientation: msg::Quaternion {
            x: n[3],
            y: n[4],
            z: n[5],
            w: n[6],
        },
    })
    .unwrap()
}

/// The whole path as a demonstrator at the arm takes it, headless: `kata
/// station --embedded --robot musashilarm --tracker KEY` with a Python
/// tracker on the network; calibrate with the controller resting at the
/// hand, record while the controller moves 8 cm, and the episode's
/// commanded lengths follow it; the calibration is kept in `station.toml`.
#[test]
fn the_station_records_the_arm_following_a_python_tracker() {
    let Some(py) = python::interpreter("interop_tracker station") else {
        return;
    };
    let _one = busy::one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let key = "vive/controller/pose";
    let mut st = station::Station::start_waited(
        data,
        &[
            "--embedded",
            "--robot",
            "musashilarm",
            "--tracker",
            key,
            "--listen",
            &endpoint,
        ],
    );
    let mut hand = Command::new(&py)
        .arg(python::script("pose_publisher.py"))
        .args(["hand", &endpoint, key])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start pose_publisher.py");
    let mut to_hand = hand.stdin.take().unwrap();
    st.send("source tracker");
    // Calibrate once the tracker's poses arrive (the script needs a moment
    // to start and connect).
    let mut calibrated = false;
    for _ in 0..60 {
        st.send("tracker calibrate");
        let v = st.expect(30, "the calibration's notice", |v| {
            v["event"] == "notice" && v["text"].as_str().is_some_and(|t| t.contains("tracker"))
        });
        if v["text"]
            .as_str()
            .unwrap()
            .starts_with("tracker calibrated")
        {
            calibrated = true;
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(500));
    }
    assert!(calibrated, "the station never saw the tracker's poses");
    st.send("record start --ticks 30");
    st.expect(60, "the recording", |v| v["detail"]["notice"] == "started");
    writeln!(to_hand, "go").unwrap();
    to_hand.flush().unwrap();
    let id = st.kept();
    writeln!(to_hand, "stop").unwrap();
    drop(to_hand);
    st.send("quit");
    let status = hand.wait().unwrap();
    let mut err = String::new();
    hand.stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert!(status.success(), "pose_publisher.py failed: {err}");

    let profile = kata::robots::profile("musashilarm").unwrap();
    let store = kata::episode::store::EpisodeStore::new(data.join("episodes"));
    let loaded = kata::episode::align::load_episode(&store.file_path(&id), &profile).unwrap();
    let ep = &loaded.episode;
    assert!(ep.len() >= 15, "{}", ep.len());
    let moved = station::command_travel(ep);
    assert!(moved > 2e-3, "the lengths moved {moved} m");
    let settings = std::fs::read_to_string(data.join("station.toml")).unwrap();
    assert!(settings.contains("[tracker_calibration]"), "{settings}");

    // The episode kept the tracker's poses beside the robot's topics, and
    // they replay as a tracker: the controller's move along -x.
    let path = store.file_path(&id);
    let file = kata::episode::reading::EpisodeFile::open(&path).unwrap();
    let pose_channel = file
        .channels
        .iter()
        .find(|c| c.topic == "/vive/controller/pose")
        .expect("the tracker's channel");
    assert_eq!(pose_channel.schema_name, "geometry_msgs/msg/PoseStamped");
    let manual = Arc::new(ManualClock::new());
    let replay = PoseReplay::from_episode(&path, None, manual.clone()).unwrap();
    assert!(replay.duration_s() > 2.0, "{}", replay.duration_s());
    let first = replay.latest().expect("the first pose at once");
    manual.advance(replay.duration_s());
    let last = replay.latest().unwrap();
    // The recording starts about when the controller does (the script
    // moves on `go`, sent as the recording starts) and ends with it at rest
    // 8 cm along -x of where it was.
    let (x0, x1) = (first.pose.position_m[0], last.pose.position_m[0]);
    assert!((x1 - 1.12).abs() < 1e-9, "the replay ends at x = {x1} m");
    assert!(
        (1.15..=1.2).contains(&x0),
        "the replay starts at x = {x0} m"
    );
    assert!(replay.counts().received >= 50);

    // The station again, the tracker now that episode's replay: with the
    // calibration it kept, a new recording's commands follow the replayed
    // hand as they followed the live one.
    let mut st = station::Station::start_waited(
        data,
        &[
            "--embedded",
            "--robot",
            "musashilarm",
            "--tracker-replay",
            path.to_str().unwrap(),
        ],
    );
    st.send("source tracker");
    st.send("record start --ticks 30");
    let again = st.kept();
    st.send("quit");
    let replayed = kata::episode::align::load_episode(&store.file_path(&again), &profile).unwrap();
    let moved_again = station::command_travel(&replayed.episode);
    assert!(
        (moved_again - moved).abs() < 0.5 * moved,
        "live {moved} m, replayed {moved_again} m"
    );
}
