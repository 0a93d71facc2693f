//! A kata episode, recorded by `kata record` from the simulated robot over
//! Zenoh, opened by Python's `mcap` + `mcap-ros2-support` (code no one here
//! wrote): every message decodes through the schema in the file, to the
//! values kata's own reader sees, and the episode's metadata is there.

use crate::common::python;
use crate::common::sim_node;

use std::process::Command;

use kata::episode::reading::EpisodeFile;
use kata::wire::msg::{self, Float64MultiArray, JointState};

#[test]
fn python_mcap_ros2_reads_a_recorded_episode() {
    let Some(py) = python::interpreter("interop_mcap") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let node = sim_node::SimNode::start("arm-mcap", 20.0, &[]);
    let out = Command::new(env!("CARGO_BIN_EXE_kata"))
        .args(["record", "--robot", "arm-mcap", "--connect", &node.endpoint])
        .args(["--ticks", "12", "--id", "ep", "--label", "task=reach"])
        .args(["--out", tmp.path().to_str().unwrap()])
        .env("KATA_LOG_DIR", tmp.path().join("logs"))
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let path = tmp.path().join("ep.mcap");

    let lines = python::run(
        &py,
        &python::script("mcap_read.py"),
        &[path.to_str().unwrap()],
        "",
    );
    let rows: Vec<serde_json::Value> = lines
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let (meta, messages) = rows.split_last().unwrap();

    let ours: Vec<_> = EpisodeFile::open(&path)
        .unwrap()
        .messages()
        .unwrap()
        .map(Result::unwrap)
        .collect();
    assert_eq!(messages.len(), ours.len());
    let (mut states, mut commands) = (0, 0);
    for (py, m) in messages.iter().zip(&ours) {
        assert_eq!(py["topic"], m.channel.topic.as_str());
        assert_eq!(py["schema"], m.channel.schema_name.as_str());
        assert_eq!(py["log_time"].as_u64(), Some(m.log_time_ns));
        assert_eq!(py["publish_time"].as_u64(), Some(m.publish_time_ns));
        let f = &py["fields"];
        match m.channel.schema_name.as_str() {
            "sensor_msgs/msg/JointState" => {
                let js: JointState = msg::decode(&m.data).unwrap();
                let names: Vec<String> = serde_json::from_value(f["name"].clone()).unwrap();
                let position: Vec<f64> = serde_json::from_value(f["position"].clone()).unwrap();
                let effort: Vec<f64> = serde_json::from_value(f["effort"].clone()).unwrap();
                assert_eq!((names, position, effort), (js.name, js.position, js.effort));
                assert_eq!(f["header"]["stamp"]["sec"], js.header.stamp.sec);
                assert_eq!(f["header"]["stamp"]["nanosec"], js.header.stamp.nanosec);
                states += 1;
            }
            "std_msgs/msg/Float64MultiArray" => {
                let a: Float64MultiArray = msg::decode(&m.data).unwrap();
                let data: Vec<f64> = serde_json::from_value(f["data"].clone()).unwrap();
                assert_eq!(data, a.data);
                commands += 1;
            }
            _ => {}
        }
    }
    // Two state topics per tick and one command per tick, at least.
    assert!(
        states >= 24 && commands >= 12,
        "{states} states, {commands} commands"
    );
    let start = &meta["metadata"]["kata.episode.start"];
    assert!(
        start.to_string().contains("reach"),
        "labels in the start record: {meta}"
    );
    assert!(meta["metadata"]["kata.episode.final"].is_object(), "{meta}");
}
