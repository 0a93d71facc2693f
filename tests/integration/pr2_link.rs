//! The simulated PR2 as a network node, seen from the station's end of a
//! Zenoh link, as a real PR2 behind `zenoh-bridge-ros2dds` would be: both
//! arms on `joint_states` as observed signals, the head camera as
//! `sensor_msgs/msg/Image`, the lid on `sim/lid`, scene commands on
//! `sim/command`, and the mirrored leader driving the follower.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use kata::clock::MonotonicClock;
use kata::link::zenoh::robot::ZenohRobotPort;
use kata::link::zenoh::{ZenohLink, ZenohOptions};
use kata::link::RobotLink;
use kata::robots::Robot;
use kata::sim::node::{run_node, NodeSettings};
use kata::sim::pr2::robot::leader_command;
use kata::sim::pr2::{mirrored, REST_LEFT};
use kata::wire::msg::{self, Float64};
use zenoh::Wait;

use crate::common::sim_node;

use sim_node::free_port;

/// Wait up to 20 s for `f` to hold, reading fresh states.
fn until(link: &mut ZenohLink, what: &str, mut f: impl FnMut(&kata::link::StateSample) -> bool) {
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut last = None;
    while Instant::now() < deadline {
        if let Some(s) = link.next_state(last, Duration::from_millis(100)).unwrap() {
            last = Some(s.seq);
            if f(&s) {
                return;
            }
        }
    }
    panic!("timed out waiting for {what}");
}

#[test]
fn the_simulated_pr2_speaks_joint_states_camera_and_scene_over_zenoh() {
    let robot = Robot::resolve("pr2").unwrap();
    let profile = robot.profile.clone();
    let sim = robot.sim.clone().unwrap();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let robot_side = ZenohOptions {
        listen: vec![endpoint.clone()],
        ..Default::default()
    };
    let station_side = ZenohOptions {
        connect: vec![endpoint],
        ..Default::default()
    };
    let mut port = ZenohRobotPort::open(&profile, "pr2t", &robot_side).unwrap();
    let mut settings = NodeSettings::from_profile(&profile, "pr2t", sim.home_command());
    settings.rate_scale = 5.0;
    settings.command_timeout_s = 1e9;
    let stop = Arc::new(AtomicBool::new(false));
    let node = {
        let stop = stop.clone();
        let sim = sim.clone();
        std::thread::spawn(move || {
            let mut r = sim.robot(Some(3));
            run_node(r.as_mut(), &mut port, &settings, &stop).unwrap()
        })
    };
    let mut link = ZenohLink::open(
        &profile,
        "pr2t",
        &station_side,
        Arc::new(MonotonicClock::new()),
    )
    .unwrap();
    let lid = Arc::new(Mutex::new(None::<f64>));
    let _lid_sub = {
        let lid = lid.clone();
        link.session()
            .declare_subscriber("pr2t/sim/lid")
            .callback(move |s: zenoh::sample::Sample| {
                if let Ok(m) = msg::decode::<Float64>(&s.payload().to_bytes()) {
                    *lid.lock().unwrap() = Some(m.data);
                }
            })
            .wait()
            .unwrap()
    };

    // Both arms as observed signals, the latents unknown, a 96x96 frame.
    until(&mut link, "a state with a frame", |s| {
        s.frame.is_some() && s.observed.len() == 14
    });
    let s = link.latest_state().unwrap().unwrap();
    assert!(s.values.iter().all(|v| v.is_nan()));
    let frame = s.frame.as_ref().unwrap();
    assert_eq!((frame.width, frame.height), (96, 96));
    for (got, rest) in s.observed.iter().zip(REST_LEFT) {
        assert!((got - rest).abs() < 0.02, "{:?}", s.observed);
    }

    // A scene command opens the lid; the probe says so.
    link.scene_command("open").unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while lid.lock().unwrap().is_none_or(|a| a < 1.5) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(lid.lock().unwrap().is_some_and(|a| a > 1.5), "{lid:?}");

    // The person places the leader; the follower commanded to its mirror
    // gets there.
    let leader = [-0.9, 0.5, -0.4, -1.4, 0.2, -0.7, 0.1];
    link.scene_command(&leader_command(&leader)).unwrap();
    until(&mut link, "the leader where it was put", |s| {
        (0..7).all(|i| (s.observed[7 + i] - leader[i]).abs() < 0.02)
    });
    let target = mirrored(&leader);
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut reached = false;
    while Instant::now() < deadline && !reached {
        link.send_command(&target).unwrap();
        if let Some(s) = link.next_state(None, Duration::from_millis(100)).unwrap() {
            reached = (0..7).all(|i| (s.observed[i] - target[i]).abs() < 0.02);
        }
        std::thread::sleep(Duration::from_millis(40));
    }
    assert!(reached, "the follower reaches the mirrored leader");
    stop.store(true, Ordering::SeqCst);
    let status = node.join().unwrap();
    assert!(status.scene_commands >= 2, "{status:?}");
    assert!(status.commands_applied > 0);
}
