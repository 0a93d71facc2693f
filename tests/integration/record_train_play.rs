//! The whole cycle over the link, as a user runs it in two terminals: a
//! simulated robot node (`kata sim tendon serve`, sped up), then `kata record`
//! twice at two force styles, `kata train` on the recorded MCAP episodes, and
//! `kata play` from each trained `p_k`, every step a real kata process. The
//! Foxglove layout for the robot's episodes reads the recorded signals.

use crate::common::cli;
use crate::common::sim_node;

use cli::{json_lines, kata};
use kata::episode::align::load_episode;
use kata::episode::meta::EpisodeKind;
use kata::episode::store::EpisodeStore;
use sim_node::SimNode;

#[test]
fn record_train_and_play_over_zenoh() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path();
    let node = SimNode::start("arm-rtp", 20.0, &["--seed", "3"]);
    let link = ["--robot", "arm-rtp", "--connect", node.endpoint.as_str()];

    let mut ids = Vec::new();
    for f_style in ["10", "200"] {
        let mut args = vec![
            "record",
            "--json",
            "--f-style",
            f_style,
            "--label",
            "task=reach",
        ];
        args.extend(link);
        let events = json_lines(&kata(data, &args));
        let finished = events
            .iter()
            .find(|e| e["event"] == "finished")
            .expect("a finished event");
        assert_eq!(finished["status"], "complete");
        assert_eq!(finished["ticks"], 60);
        ids.push(finished["id"].as_str().unwrap().to_string());
    }
    let dir = data.join("arm-rtp").join("episodes");
    let profile = kata::robots::profile("tendon-1dof").unwrap();
    for id in &ids {
        let l = load_episode(&dir.join(format!("{id}.mcap")), &profile).unwrap();
        assert!(
            (59..=61).contains(&l.episode.len()),
            "{id}: {} ticks",
            l.episode.len()
        );
        // Every state is paired with its command. One state may be missing
        // from the file (the link's publishers drop rather than queue under
        // congestion: one was missing once, in a full local CI run on a
        // loaded machine at 20x real time); alignment then holds one tick.
        assert!(l.report.held_ticks <= 1, "{id}: {:?}", l.report);
    }
    foxglove_paths_pick_the_recorded_signals(&dir.join(format!("{}.mcap", ids[0])), &profile);

    let train = kata(
        data,
        &[
            "train", "--robot", "arm-rtp", "--epochs", "1200", "--seed", "1",
        ],
    );
    let err = String::from_utf8_lossy(&train.stderr);
    assert!(err.contains("training on 2 episodes"), "{err}");

    let mut tension = Vec::new();
    for id in &ids {
        let mut args = vec!["play", "--json", "--episode", id.as_str(), "--ticks", "40"];
        args.extend(link);
        let run = &json_lines(&kata(data, &args))[0];
        tension.push(run["mean_tension_n"].as_f64().unwrap());
        // The recorded run holds what the loop saw, tick for tick.
        let run_id = run["episode"].as_str().unwrap();
        let l = load_episode(&dir.join(format!("{run_id}.mcap")), &profile).unwrap();
        let last: Vec<f64> = serde_json::from_value(run["final_state"].clone()).unwrap();
        assert!(l.episode.state.contains(&last), "{run_id}");
        // 40 ticks and the settle tick before them (alignment by publish
        // time: a state the recorder logged after the loop had answered it
        // no longer makes a tick of its own).
        assert!(
            (39..=41).contains(&l.episode.len()),
            "{run_id}: {} ticks, {:?}",
            l.episode.len(),
            l.report
        );
        assert_eq!(run["safety"]["refused_stale"], 0);
    }
    eprintln!(
        "mean tension: weak p_k {:.1} N, strong p_k {:.1} N",
        tension[0], tension[1]
    );
    // The policy plays each demonstrator's force style back.
    assert!(
        tension[1] > tension[0] + 100.0,
        "mean tension with the weak p_k {:.1} N, with the strong {:.1} N",
        tension[0],
        tension[1]
    );

    // Policy runs sit beside the demonstrations but are not training data.
    let all = EpisodeStore::new(&dir).list().unwrap();
    let runs = all
        .iter()
        .filter(|e| e.meta.kind == EpisodeKind::PolicyRun)
        .count();
    assert_eq!((all.len(), runs), (4, 2));
    let out = data.join("again.safetensors");
    let again = kata(
        data,
        &[
            "train",
            "--robot",
            "arm-rtp",
            "--epochs",
            "5",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(err.contains("training on 2 episodes"), "{err}");
}

/// Every message path of the Foxglove layout for robot `arm-rtp` names a
/// recorded topic, and its index picks the signal's joint (or command
/// element) in the recorded messages.
fn foxglove_paths_pick_the_recorded_signals(
    episode: &std::path::Path,
    profile: &kata::profile::RobotProfile,
) {
    use kata::profile::Wire;
    use kata::wire::msg::{decode, Float64MultiArray, JointState};
    let layout = kata::episode::foxglove::layout(profile, "arm-rtp");
    let mut by_label = std::collections::BTreeMap::new();
    for panel in layout["configById"].as_object().unwrap().values() {
        for p in panel["paths"].as_array().into_iter().flatten() {
            by_label.insert(
                p["label"].as_str().unwrap().to_string(),
                p["value"].as_str().unwrap().to_string(),
            );
        }
    }
    // The first message on each topic.
    let file = kata::episode::reading::EpisodeFile::open(episode).unwrap();
    let mut first = std::collections::BTreeMap::new();
    for m in file.messages().unwrap() {
        let m = m.unwrap();
        first.entry(m.channel.topic.clone()).or_insert(m.data);
    }
    let mut checked = 0;
    for s in &profile.signals {
        let path = &by_label[&format!("{} [{}]", s.name, s.unit)];
        let (topic, element) = path.split_once('.').unwrap();
        let index: usize = element
            .split_once('[')
            .and_then(|(_, i)| i.strip_suffix(']'))
            .and_then(|i| i.parse().ok())
            .unwrap_or_else(|| panic!("{path}: no index"));
        let bytes = first
            .get(topic)
            .unwrap_or_else(|| panic!("{path}: `{topic}` is not recorded in {episode:?}"));
        match &s.wire {
            Wire::JointState { joint, .. } => {
                let msg: JointState = decode(bytes).unwrap();
                assert_eq!(msg.name.get(index), Some(joint), "{path} for {}", s.name);
                let array = element.split('[').next().unwrap();
                let len = match array {
                    "position" => msg.position.len(),
                    "velocity" => msg.velocity.len(),
                    "effort" => msg.effort.len(),
                    other => panic!("{path}: array {other}"),
                };
                assert!(index < len, "{path}: {len} values");
            }
            Wire::ArrayElement { .. } => {
                let msg: Float64MultiArray = decode(bytes).unwrap();
                assert!(index < msg.data.len(), "{path}: {} values", msg.data.len());
            }
            Wire::Derived => unreachable!("the tendon arm has no derived signal"),
        }
        checked += 1;
    }
    assert_eq!(
        checked,
        by_label.len(),
        "a path for no signal: {by_label:?}"
    );
}
