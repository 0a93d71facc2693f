use std::sync::Arc;
use std::time::{Duration, Instant};

use super::robot::ZenohRobotPort;
use super::*;
use crate::clock::MonotonicClock;

/// A TCP port that was free a moment ago.
pub(crate) fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .unwrap()
}

fn pair(robot: &str) -> (ZenohRobotPort, ZenohLink) {
    let profile = crate::robots::profile("tendon-1dof").unwrap();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let robot_side = ZenohOptions {
        listen: vec![endpoint.clone()],
        ..Default::default()
    };
    let station_side = ZenohOptions {
        connect: vec![endpoint],
        ..Default::default()
    };
    let port = ZenohRobotPort::open(&profile, robot, &robot_side).unwrap();
    let link = ZenohLink::open(
        &profile,
        robot,
        &station_side,
        Arc::new(MonotonicClock::new()),
    )
    .unwrap();
    (port, link)
}

/// Publish `state` until the link has a sample newer than `after`.
fn deliver(
    port: &ZenohRobotPort,
    link: &mut ZenohLink,
    state: &[f64],
    stamp_s: f64,
    after: Option<u64>,
) -> StateSample {
    let until = Instant::now() + Duration::from_secs(10);
    while Instant::now() < until {
        port.publish_state(state, &[], stamp_s).unwrap();
        if let Some(s) = link.next_state(after, Duration::from_millis(50)).unwrap() {
            return s;
        }
    }
    panic!("no state arrived over loopback Zenoh within 10 s");
}

#[test]
fn state_commands_estop_and_liveliness_cross_loopback() {
    let (port, mut link) = pair("zt1");
    let s1 = deliver(&port, &mut link, &[-0.25, 10.0, 20.0, 30.0], 1.0, None);
    assert_eq!(s1.values, vec![-0.25, 10.0, 20.0, 30.0]);
    assert_eq!(s1.stamp_s, 1.0);
    assert!(s1.age_s(link.now_s()) < 1.0);
    let s2 = deliver(
        &port,
        &mut link,
        &[-0.5, 11.0, 21.0, 31.0],
        1.2,
        Some(s1.seq),
    );
    assert!(s2.seq > s1.seq);
    assert_eq!(s2.values[0], -0.5);
    // An older stamp is not a new state.
    port.publish_state(&[9.0, 9.0, 9.0, 9.0], &[], 0.5).unwrap();
    assert!(link
        .next_state(Some(s2.seq), Duration::from_millis(200))
        .unwrap()
        .is_none());

    link.send_command(&[0.31, 0.29, 0.30]).unwrap();
    let (seq, command) = port
        .wait_command(0, Instant::now() + Duration::from_secs(5))
        .expect("command over loopback");
    assert_eq!((seq, command), (1, vec![0.31, 0.29, 0.30]));
    assert!(matches!(
        link.send_command(&[0.3]),
        Err(LinkError::CommandWidth {
            expected: 3,
            got: 1
        })
    ));

    link.estop(true).unwrap();
    let until = Instant::now() + Duration::from_secs(5);
    let mut estop = None;
    while estop.is_none() && Instant::now() < until {
        port.wait_command(seq, Instant::now() + Duration::from_millis(50));
        estop = port.take_estop();
    }
    assert_eq!(estop, Some(true));

    let until = Instant::now() + Duration::from_secs(5);
    while !link.is_alive() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(link.is_alive(), "the robot's liveliness token is seen");
    drop(port);
    let until = Instant::now() + Duration::from_secs(10);
    while link.is_alive() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!link.is_alive(), "the token goes away with the robot");
}

#[test]
fn malformed_state_is_counted_not_fatal() {
    let (port, mut link) = pair("zt2");
    let s = deliver(&port, &mut link, &[0.0, 1.0, 2.0, 3.0], 1.0, None);
    let key = key_expr("zt2", "joint_states");
    let publisher = link.session().declare_publisher(key).wait().unwrap();
    let until = Instant::now() + Duration::from_secs(5);
    while link.counters().decode_errors.load(Ordering::Relaxed) == 0 && Instant::now() < until {
        publisher.put(vec![0u8, 1, 0, 0, 0xff]).wait().unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(link.counters().decode_errors.load(Ordering::Relaxed) > 0);
    assert!(link.last_error().is_some());
    assert_eq!(link.latest_state().unwrap().unwrap().seq, s.seq);
}

#[test]
fn default_config_is_loopback_without_multicast() {
    let config = ZenohOptions::default().to_config(Role::Station).unwrap();
    let json = format!("{config}");
    assert!(json.contains("tcp/127.0.0.1:7447"), "{json}");
    let robot = ZenohOptions::default().to_config(Role::Robot).unwrap();
    let text = format!("{robot}");
    assert!(!text.contains("0.0.0.0"), "{text}");
    let bad = ZenohOptions {
        config_file: Some("/nonexistent/zenoh.json5".into()),
        ..Default::default()
    };
    let err = bad.to_config(Role::Station).unwrap_err().to_string();
    assert!(err.contains("/nonexistent/zenoh.json5"), "{err}");
}
