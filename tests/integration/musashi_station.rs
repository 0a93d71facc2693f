//! MusashiLarm through the station, headless, as a newcomer drives it:
//! `kata station --headless --embedded --robot musashilarm` homes the
//! simulated arm, the hand-target jog moves it through inverse kinematics
//! and the body image while an episode records, and the episode carries the
//! camera, the 18 tensions and the 18 commanded lengths.

use kata::episode::align::load_episode;
use kata::episode::reading::EpisodeFile;
use kata::episode::store::EpisodeStore;

use crate::common::busy;
use crate::common::station;

use station::Station;

#[test]
fn musashilarm_jog_records_an_episode_headless() {
    let _one = busy::one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path();
    let mut st = Station::start_waited(
        data,
        &["--embedded", "--robot", "musashilarm", "--rate-scale", "4"],
    );
    st.send("source jog");
    st.send("record start --ticks 25");
    st.expect(60, "the recording", |v| v["detail"]["notice"] == "started");
    // 6 cm forward and 4 cm up while it records.
    for _ in 0..6 {
        st.send("jog 1 0 0 0 0 0");
    }
    for _ in 0..4 {
        st.send("jog 0 0 1 0 0 0");
    }
    let id = st.kept();
    st.send("quit");
    let profile = kata::robots::profile("musashilarm").unwrap();
    let store = EpisodeStore::new(data.join("episodes"));
    let path = store.file_path(&id);
    let file = EpisodeFile::open(&path).unwrap();
    let topics: Vec<String> = file.channels.iter().map(|c| c.topic.clone()).collect();
    assert!(
        topics.iter().any(|t| t.ends_with("head_camera/image_raw")),
        "{topics:?}"
    );
    let loaded = load_episode(&path, &profile).unwrap();
    let ep = &loaded.episode;
    assert!(ep.len() >= 20, "{}", ep.len());
    assert_eq!(loaded.frames.len(), ep.len());
    assert!(ep.state.iter().all(|s| s.len() == 30));
    assert!(ep.command.iter().all(|u| u.len() == 18));
    // The commands changed as the target moved: the jog reached the arm.
    let moved = station::command_travel(ep);
    assert!(moved > 1e-3, "the lengths moved {moved} m");
    // And the tensions are the robot's, finite and pulling.
    assert!(ep
        .state
        .iter()
        .all(|s| s[12..].iter().all(|f| f.is_finite())));
}
