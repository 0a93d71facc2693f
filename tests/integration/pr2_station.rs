//! The PR2 through the whole station, headless, as a newcomer drives it
//! (reduced for CI): `kata station --headless --embedded --robot pr2`
//! records mirrored demonstrations by the simulated person at two box yaws
//! and two speeds, trains the autoencoder and the RNNPB on their camera
//! frames in the background, and plays the policy back. The episodes carry
//! the camera; the policy's commands are finite and move the follower.

use kata::episode::align::load_episode;
use kata::episode::meta::EpisodeKind;
use kata::episode::reading::EpisodeFile;
use kata::episode::store::EpisodeStore;

use crate::common::busy;
use crate::common::station;

use station::Station;

#[test]
fn pr2_record_train_play_headless() {
    let _one = busy::one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path();
    let mut st =
        Station::start_waited(data, &["--embedded", "--robot", "pr2", "--rate-scale", "8"]);
    st.send("source scripted");
    let mut kept = Vec::new();
    for (speed, yaw) in [(1.4, -15.0), (0.8, 15.0), (1.2, 5.0)] {
        st.send(&format!("style speed ={speed}"));
        st.send(&format!("style yaw ={yaw}"));
        st.send("record start --ticks 60");
        kept.push(st.kept());
        st.send("wait record");
    }
    let profile = kata::robots::profile("pr2").unwrap();
    let store = EpisodeStore::new(data.join("episodes"));
    for id in &kept {
        let path = store.file_path(id);
        let file = EpisodeFile::open(&path).unwrap();
        let topics: Vec<String> = file.channels.iter().map(|c| c.topic.clone()).collect();
        assert!(
            topics.iter().any(|t| t.ends_with("head_camera/image_raw")),
            "{topics:?}"
        );
        let loaded = load_episode(&path, &profile).unwrap();
        assert!(loaded.episode.len() >= 50, "{}", loaded.episode.len());
        assert_eq!(loaded.frames.len(), loaded.episode.len());
    }

    st.send("train start --epochs 60");
    let policy = st.expect(900, "a trained policy", |v| v["event"] == "policy");
    assert_eq!(policy["pks"].as_array().map(Vec::len), Some(3), "{policy}");
    st.send("play start --origin --ticks 30");
    let played = st.played_event();
    st.send("quit");
    let run_id = played["episode"].as_str().unwrap_or_default().to_string();
    let runs: Vec<_> = store
        .list()
        .unwrap()
        .into_iter()
        .filter(|e| e.meta.kind == EpisodeKind::PolicyRun)
        .collect();
    assert!(!runs.is_empty(), "a policy run was recorded: {played}");
    let run = load_episode(&store.file_path(&runs[0].id), &profile).unwrap();
    assert!(run.episode.command.iter().flatten().all(|v| v.is_finite()));
    let moved = station::command_travel(&run.episode);
    assert!(
        moved > 0.01,
        "the policy moved the follower ({run_id}): {moved} rad"
    );
}
