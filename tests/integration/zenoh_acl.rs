//! The example secure Zenoh configs (`configs/zenoh/`): user/password
//! authentication and access control on a real `kata sim tendon serve`.
//! An operator's commands reach the robot; an authenticated observer sees the
//! state but cannot command; a peer without credentials gets nothing through.

use crate::common::sim_node;

use std::sync::Arc;
use std::time::{Duration, Instant};

use kata::clock::MonotonicClock;
use kata::link::zenoh::{ZenohLink, ZenohOptions};
use kata::link::RobotLink;
use kata::sim::node::NodeStatus;
use sim_node::SimNode;

fn link(config: Option<std::path::PathBuf>, endpoint: &str) -> ZenohLink {
    let profile = kata::robots::profile("tendon-1dof").unwrap();
    let options = ZenohOptions {
        connect: vec![endpoint.to_string()],
        listen: vec!["tcp/127.0.0.1:0".to_string()],
        config_file: config,
    };
    ZenohLink::open(
        &profile,
        "secure",
        &options,
        Arc::new(MonotonicClock::new()),
    )
    .unwrap()
}

fn status(link: &ZenohLink) -> Option<NodeStatus> {
    serde_json::from_str(&link.status()?).ok()
}

/// Send `command` 20 times over about a second.
fn send_for_a_second(link: &mut ZenohLink, command: &[f64]) {
    for _ in 0..20 {
        link.send_command(command).unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn only_the_operator_can_command_the_secured_robot() {
    let node = SimNode::start(
        "secure",
        5.0,
        &[
            "--zenoh-config",
            "configs/zenoh/robot-secure.json5",
            "--no-noise",
        ],
    );
    let operator_cfg = std::path::PathBuf::from("configs/zenoh/station-operator.json5");
    let mut operator = link(Some(operator_cfg.clone()), &node.endpoint);
    assert!(
        operator
            .next_state(None, Duration::from_secs(20))
            .unwrap()
            .is_some(),
        "the operator receives the robot's state"
    );

    let dir = tempfile::tempdir().unwrap();
    let observer_cfg = dir.path().join("observer.json5");
    let text = std::fs::read_to_string(&operator_cfg)
        .unwrap()
        .replace("operator-example-password", "observer-example-password")
        .replace("user: \"operator\"", "user: \"observer\"");
    std::fs::write(&observer_cfg, text).unwrap();
    let mut observer = link(Some(observer_cfg), &node.endpoint);
    assert!(
        observer
            .next_state(None, Duration::from_secs(20))
            .unwrap()
            .is_some(),
        "an authenticated observer receives the state"
    );
    let mut stranger = link(None, &node.endpoint);
    assert!(
        stranger
            .next_state(None, Duration::from_secs(3))
            .unwrap()
            .is_none(),
        "a peer without credentials receives nothing"
    );

    let forbidden = [0.33, 0.33, 0.33];
    send_for_a_second(&mut observer, &forbidden);
    send_for_a_second(&mut stranger, &forbidden);
    std::thread::sleep(Duration::from_millis(500));
    let before = status(&operator).expect("the operator sees the robot's status");
    assert_eq!(before.commands_applied, 0, "{before:?}");
    assert_ne!(before.held_command, forbidden.to_vec());

    let allowed = [0.31, 0.29, 0.30];
    let until = Instant::now() + Duration::from_secs(10);
    let mut after = before;
    while after.held_command != allowed.to_vec() && Instant::now() < until {
        send_for_a_second(&mut operator, &allowed);
        after = status(&operator).unwrap_or(after);
    }
    assert_eq!(after.held_command, allowed.to_vec(), "{after:?}");
    assert!(after.commands_applied > 0);
}
