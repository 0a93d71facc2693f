//! The ROS 2 path end to end with nothing of kata's on the robot's side: a
//! real DDS participant (Python's `cyclonedds`, ROS 2's type and topic names
//! as rmw_cyclonedds writes them) and the real `zenoh-plugin-ros2dds` in
//! `kata-bridge-ros2dds`, with kata's own processes on the zenoh side.

use crate::common::bridge;
use crate::common::cli;
use crate::common::python;
use crate::common::sim_node;
use crate::common::station;

use std::path::Path;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use bridge::{bridged_tendon_profile, dds_robot, finish, fresh_domain, Bridge};
use cli::{finished, json_lines, kata};
use kata::clock::MonotonicClock;
use kata::episode::align::load_episode;
use kata::episode::meta::EpisodeKind;
use kata::episode::reading::EpisodeFile;
use kata::episode::store::EpisodeStore;
use kata::link::zenoh::{ZenohLink, ZenohOptions};
use kata::link::RobotLink;
use kata::wire::msg::{self, Float64MultiArray, JointState};
use sim_node::SimNode;
use station::Station;

/// The Python interpreter and the bridge binary, or `None` to skip.
fn tools(test: &str) -> Option<(std::path::PathBuf, std::path::PathBuf)> {
    let py = python::interpreter(test)?;
    let exe = bridge::binary(test)?;
    Some((py, exe))
}

/// Holds the machine for one test at a time. Each test puts a bridge, a
/// Python DDS participant and kata's processes on the CPU; on CI's two cores
/// two of them together delay the relay's messages by control periods, and
/// a closed loop that sees its commands late plays another style.
fn one_at_a_time() -> MutexGuard<'static, ()> {
    static MACHINE: Mutex<()> = Mutex::new(());
    MACHINE
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// (1) A DDS robot publishes JointStates; through the bridge `kata record`
/// records them, and the values in the episode are the values sent, in order.
#[test]
fn kata_records_what_a_dds_robot_publishes() {
    let Some((py, exe)) = tools("interop_ros2dds record") else {
        return;
    };
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path();
    let profile_path = bridged_tendon_profile(data);
    let bridge = Bridge::start(&exe, fresh_domain(), "ddsrec");
    let domain = bridge.domain.to_string();
    let robot = dds_robot(&py, &["publish", &domain, "20", "9"]);
    let profile = profile_path.to_str().unwrap();
    let out = kata(
        data,
        &[
            "record",
            "--json",
            "--robot",
            "ddsrec",
            "--profile",
            profile,
            "--connect",
            &bridge.endpoint,
            "--source",
            "none",
            "--duration",
            "4",
            "--label",
            "task=dds",
        ],
    );
    let done = finished(&out);
    assert_eq!(done["status"], "complete", "{done}");
    let sent = finish(robot);
    let sent: Vec<f64> = serde_json::from_value(sent["sent_theta"].clone()).unwrap();

    let id = done["id"].as_str().unwrap();
    let path = data.join("ddsrec/episodes").join(format!("{id}.mcap"));
    let file = EpisodeFile::open(&path).unwrap();
    let mut recorded = Vec::new();
    for m in file.messages().unwrap() {
        let m = m.unwrap();
        if m.channel.topic.ends_with("joint_states") {
            assert_eq!(m.channel.schema_name, "sensor_msgs/msg/JointState");
            let js: JointState = msg::decode(&m.data).unwrap();
            assert_eq!(js.name, vec!["theta".to_string()]);
            recorded.push(js.position[0]);
        }
    }
    // Four seconds at 20 Hz, less what arrived before discovery settled.
    assert!(
        recorded.len() >= 50,
        "{} JointStates recorded",
        recorded.len()
    );
    let first = sent
        .iter()
        .position(|&t| t == recorded[0])
        .unwrap_or_else(|| panic!("{} was never sent", recorded[0]));
    assert_eq!(
        recorded,
        sent[first..first + recorded.len()],
        "the episode holds exactly the values sent, none lost or changed"
    );
}

/// (2), (3) The whole cycle against kata's simulated tendon arm on the DDS
/// side of the bridge (behind `dds_robot.py relay`, a DDS participant that
/// decodes and re-encodes every message): `kata record` twice at two force
/// styles, `kata train`, `kata play` from each `p_k`, then the headless
/// station's play. Every command `kata play` and the station sent (as their
/// run episodes recorded) arrives at the DDS subscriber as a
/// Float64MultiArray with the same values, at the control rate.
#[test]
fn record_train_and_play_through_the_bridge() {
    let Some((py, exe)) = tools("interop_ros2dds cycle") else {
        return;
    };
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path();
    let profile_path = bridged_tendon_profile(data);
    let profile_arg = profile_path.to_str().unwrap().to_string();
    // The simulator on a zenoh network of its own: only the relay reaches it.
    // Sped up 4x (20 Hz): the Python relay decodes and re-encodes every
    // message well inside a period even on a loaded machine.
    let rate_scale = 4.0;
    let node = SimNode::start("ddsarm", rate_scale, &["--seed", "3"]);
    let bridge = Bridge::start(&exe, fresh_domain(), "ddsarm");
    let domain = bridge.domain.to_string();
    let relay = dds_robot(&py, &["relay", &domain, &node.endpoint, "ddsarm"]);
    let link = [
        "--robot",
        "ddsarm",
        "--profile",
        profile_arg.as_str(),
        "--connect",
        bridge.endpoint.as_str(),
    ];

    let mut ids = Vec::new();
    for f_style in ["10", "200"] {
        let mut args = vec!["record", "--json", "--f-style", f_style];
        args.extend(link);
        let done = finished(&kata(data, &args));
        assert_eq!(done["status"], "complete", "{done}");
        ids.push(done["id"].as_str().unwrap().to_string());
    }
    let dir = data.join("ddsarm/episodes");
    let profile = kata::profile::RobotProfile::load(&profile_path).unwrap();
    let mut demos = Vec::new();
    for id in &ids {
        let l = load_episode(&dir.join(format!("{id}.mcap")), &profile).unwrap();
        assert!(l.episode.len() >= 55, "{id}: {} ticks", l.episode.len());
        demos.push(format!("{id}: {:?}", l.report));
    }
    let train = kata(
        data,
        &[
            "train",
            "--robot",
            "ddsarm",
            "--profile",
            &profile_arg,
            "--epochs",
            "1200",
            "--seed",
            "1",
        ],
    );
    let err = String::from_utf8_lossy(&train.stderr);
    assert!(err.contains("training on 2 episodes"), "{err}");
    let trained = err.lines().find(|l| l.starts_with("done:")).unwrap_or("");

    let mut tension = Vec::new();
    let mut runs = Vec::new();
    for id in &ids {
        let mut args = vec!["play", "--json", "--episode", id.as_str(), "--ticks", "40"];
        args.extend(link);
        let run = json_lines(&kata(data, &args)).remove(0);
        tension.push(run["mean_tension_n"].as_f64().unwrap());
        assert_eq!(run["safety"]["refused_stale"], 0, "{run}");
        runs.push(run["episode"].as_str().unwrap().to_string());
    }
    // The headless station plays the strong p_k back the same way.
    let mut station = Station::start_with(&data.join("ddsarm"), &link);
    station.expect(60, "the trained policy", |v| v["event"] == "policy");
    station.send("wait robot");
    station.expect(60, "the robot", |v| v["event"] == "waited");
    station.send(&format!("play start --episode {} --ticks 30", ids[1]));
    let played = station.played_event();
    station.send("quit");
    station.expect(30, "bye", |v| v["event"] == "bye");
    let station_run = EpisodeStore::new(&dir)
        .list()
        .unwrap()
        .into_iter()
        .find(|e| e.meta.kind == EpisodeKind::PolicyRun && !runs.contains(&e.id))
        .expect("the station's play run is an episode");

    let got = finish(relay);
    eprintln!("mean tension through DDS, weak and strong p_k: {tension:?} N; {trained}");
    assert!(
        tension[1] > tension[0] + 100.0,
        "the policy plays each force style back through DDS: {tension:?} N \
         (demonstrations {demos:#?}, training {trained})"
    );
    let station_tension = played["mean_tension_n"].as_f64().unwrap();
    assert!(
        station_tension > tension[0] + 100.0,
        "the station plays the strong style through DDS: {station_tension:.1} N"
    );
    let commands: Vec<(f64, Vec<f64>)> = got["commands"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                c["t"].as_f64().unwrap(),
                serde_json::from_value(c["data"].clone()).unwrap(),
            )
        })
        .collect();
    let period_s = 1.0 / (profile.control_rate_hz * rate_scale);
    for (run, ticks) in [(&runs[1], 40), (&station_run.id, 30)] {
        arrived_unchanged(&commands, &dir.join(format!("{run}.mcap")), ticks, period_s);
    }
}

/// Every command of the run in `episode`, as its episode recorded kata
/// sending it, is among `received` (arrival time [s], values) on DDS with the
/// same values, in order, one every `period_s`.
fn arrived_unchanged(received: &[(f64, Vec<f64>)], episode: &Path, ticks: usize, period_s: f64) {
    let file = EpisodeFile::open(episode).unwrap();
    let mut sent = Vec::new();
    for m in file.messages().unwrap() {
        let m = m.unwrap();
        if m.channel.topic.ends_with("muscle_controller/commands") {
            sent.push(msg::decode::<Float64MultiArray>(&m.data).unwrap().data);
        }
    }
    assert!(
        sent.len() + 2 >= ticks,
        "{} commands in {}",
        sent.len(),
        episode.display()
    );
    // The DDS subscriber saw every run and its homing: find this run's
    // commands among everything it received.
    let data: Vec<&Vec<f64>> = received.iter().map(|(_, d)| d).collect();
    let start = (0..=data.len().saturating_sub(sent.len()))
        .find(|&i| {
            data[i..i + sent.len()]
                .iter()
                .zip(&sent)
                .all(|(a, b)| *a == b)
        })
        .unwrap_or_else(|| {
            panic!(
                "the {} commands of {} never arrived unchanged and in order among the {} \
                 received on DDS",
                sent.len(),
                episode.display(),
                data.len()
            )
        });
    for (_, values) in &received[start..start + sent.len()] {
        assert!(values.iter().all(|v| v.is_finite()));
    }
    let times: Vec<f64> = received[start..start + sent.len()]
        .iter()
        .map(|(t, _)| *t)
        .collect();
    let period = (times[times.len() - 1] - times[0]) / (times.len() - 1) as f64;
    assert!(
        (period - period_s).abs() < 0.25 * period_s,
        "{}: commands arrive every {period:.4} s, the control period is {period_s:.4} s",
        episode.display()
    );
}

/// (4) kata sees the DDS robot come and go: alive while the bridge routes its
/// `joint_states` publisher, gone when the participant stops, back when it
/// starts again.
#[test]
fn kata_sees_a_dds_robot_come_and_go() {
    let Some((py, exe)) = tools("interop_ros2dds liveliness") else {
        return;
    };
    let _machine = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let profile = kata::profile::RobotProfile::load(&bridged_tendon_profile(tmp.path())).unwrap();
    let bridge = Bridge::start(&exe, fresh_domain(), "ddslive");
    let domain = bridge.domain.to_string();
    let options = ZenohOptions {
        connect: vec![bridge.endpoint.clone()],
        ..Default::default()
    };
    // A long state timeout: aliveness must come from the bridge's token,
    // not from fresh state.
    let link = ZenohLink::open(
        &profile,
        "ddslive",
        &options,
        Arc::new(MonotonicClock::new()),
    )
    .unwrap()
    .with_state_timeout_s(3600.0);
    let wait_for = |alive: bool, what: &str| {
        let deadline = Instant::now() + Duration::from_secs(20);
        while link.is_alive() != alive {
            assert!(Instant::now() < deadline, "{what}");
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    assert!(!link.is_alive(), "no robot yet");
    for round in 0..2 {
        let robot = dds_robot(&py, &["publish", &domain, "20", "3"]);
        wait_for(true, &format!("round {round}: the robot never came"));
        let out = finish(robot);
        assert!(!out["sent_theta"].as_array().unwrap().is_empty());
        wait_for(false, &format!("round {round}: the robot never went"));
    }
}
