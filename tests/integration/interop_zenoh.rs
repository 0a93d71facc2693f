//! Zenoh interop against code no one here wrote: Python's `eclipse-zenoh`
//! with `rosbags` messages plays a ROS 2 station against a real
//! `kata sim tendon serve`, and a ROS 2 robot against kata's `ZenohLink`.

use crate::common::python;
use crate::common::sim_node;

use std::sync::Arc;
use std::time::Duration;

use kata::clock::MonotonicClock;
use kata::link::zenoh::{ZenohLink, ZenohOptions};
use kata::link::RobotLink;
use kata::wire::msg::{self, Float64MultiArray};
use serde_json::Value;
use sim_node::{free_port, SimNode};

#[test]
fn a_python_ros2_station_reads_and_commands_the_sim_node() {
    let Some(py) = python::interpreter("interop_zenoh station") else {
        return;
    };
    let node = SimNode::start("pyarm", 5.0, &["--no-noise"]);
    let out = python::run(
        &py,
        &python::script("zenoh_peer.py"),
        &["station", &node.endpoint, "pyarm"],
        "",
    );
    let v: Value = serde_json::from_str(out.trim()).expect("JSON from zenoh_peer.py");
    assert!(v["received"]["joint_states"].as_u64().unwrap() >= 5, "{v}");
    assert!(v["received"]["muscle_states"].as_u64().unwrap() >= 5, "{v}");
    assert_eq!(v["identical_reencoding"]["joint_states"], true, "{v}");
    assert_eq!(v["identical_reencoding"]["muscle_states"], true, "{v}");
    let first = &v["first"]["muscle_states"];
    assert_eq!(
        first["name"],
        serde_json::json!(["muscle0", "muscle1", "muscle2"])
    );
    assert_eq!(first["effort"].as_array().unwrap().len(), 3);
    let theta = v["first"]["joint_states"]["position"][0].as_f64().unwrap();
    assert!(theta.abs() < 0.2, "the arm starts near 0 rad: {theta}");
    let status = &v["status_after_command"];
    assert_eq!(
        status["held_command"],
        serde_json::json!([0.31, 0.29, 0.30]),
        "{v}"
    );
    assert!(status["commands_applied"].as_u64().unwrap() >= 1);
}

#[test]
fn kata_reads_and_commands_a_python_ros2_robot() {
    let Some(py) = python::interpreter("interop_zenoh robot") else {
        return;
    };
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let script = python::script("zenoh_peer.py");
    let (py2, ep2) = (py.clone(), endpoint.clone());
    let robot =
        std::thread::spawn(move || python::run(&py2, &script, &["robot", &ep2, "pyrobot"], ""));

    let profile = kata::robots::profile("tendon-1dof").unwrap();
    let options = ZenohOptions {
        connect: vec![endpoint],
        ..Default::default()
    };
    let mut link = ZenohLink::open(
        &profile,
        "pyrobot",
        &options,
        Arc::new(MonotonicClock::new()),
    )
    .unwrap();
    let state = link
        .next_state(None, Duration::from_secs(30))
        .unwrap()
        .expect("a state from the Python robot");
    assert_eq!(state.values, vec![-0.5, 10.0, 20.0, 30.0]);
    assert_eq!(state.stamp_s.fract(), 0.5);
    let until = std::time::Instant::now() + Duration::from_secs(10);
    while !link.is_alive() && std::time::Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        link.is_alive(),
        "the Python robot's liveliness token is seen"
    );
    let command = [0.31, 0.29, 0.30];
    let out = loop {
        link.send_command(&command).unwrap();
        std::thread::sleep(Duration::from_millis(100));
        if robot.is_finished() {
            break robot.join().unwrap();
        }
    };
    let v: Value = serde_json::from_str(out.trim()).expect("JSON from zenoh_peer.py");
    let got = &v["commands"][0];
    assert_eq!(got["data"], serde_json::json!(command), "{v}");
    assert_eq!(got["identical_reencoding"], true, "{v}");
    let ours = msg::encode(&Float64MultiArray::from_slice(&command)).unwrap();
    assert_eq!(got["hex"].as_str().unwrap(), hex(&ours), "byte for byte");
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
