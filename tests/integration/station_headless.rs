//! The whole station cycle headless, as a script drives it: `kata station
//! --headless` on the embedded simulated arm (sped up), two demonstrations
//! at two force styles, training, then play runs while the force alpha is
//! nudged up and down. The measured mean tension must go up and then down,
//! in the station's own report and in the recorded episode files.

use kata::episode::align::load_episode;
use kata::episode::meta::EpisodeKind;
use kata::episode::store::EpisodeStore;

use crate::common::busy;
use crate::common::cycle;
use crate::common::station;

use station::Station;

#[test]
fn headless_record_train_play_with_force_alpha_up_and_down() {
    let _one = busy::one_at_a_time();
    record_train_play("idle");
}

/// The same script gives the same result while another process keeps a
/// core busy.
#[test]
fn headless_cycle_with_one_core_kept_busy() {
    let _one = busy::one_at_a_time();
    let _busy = busy::BusyCore::start();
    record_train_play("busy");
}

/// Every command gets an answer; refusals say why, and what to do.
#[test]
fn headless_refusals_are_answered_with_the_reason() {
    let _one = busy::one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    // A robot that is not there: nothing listens on this endpoint.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut st = Station::start_with(tmp.path(), &["--connect", &endpoint]);
    st.expect(30, "ready", |v| v["event"] == "ready");
    let why = st.refused("record start");
    assert!(
        why.contains("no state from robot `tendon-1dof`")
            && why.contains("kata sim tendon serve")
            && why.contains("--embedded"),
        "{why}"
    );
    assert!(st.refused("train start").contains("no training episodes"));
    assert!(st.refused("play start").contains("no policy"));
    assert!(st.refused("record stop").contains("not recording"));
    assert!(st.refused("style grip =1").contains("no parameter `grip`"));
    assert!(st.refused("source gamepad").contains("no source `gamepad`"));
    assert!(st.refused("fly").contains("unknown command"));
    st.send("style force =50");
    assert_eq!(st.answer("style force =50")["event"], "ok");
    st.send("status");
    let v = st.answer("status");
    assert!(
        v["event"] == "ok" && v["text"].as_str().unwrap_or("").contains("source scripted"),
        "{v}"
    );
    // Nothing was queued: quitting now finds no recording to wait for.
    st.send("wait record");
    st.expect(10, "waited", |v| v["event"] == "waited");
    st.send("quit");
    st.expect(30, "bye", |v| v["event"] == "bye");

    // On the embedded robot: a second recording is refused while one runs.
    let mut st = Station::start(tmp.path());
    st.expect(30, "ready", |v| v["event"] == "ready");
    st.send("wait robot");
    st.expect(30, "the robot", |v| v["event"] == "waited");
    st.send("record start");
    assert_eq!(st.answer("record start")["event"], "ok");
    assert!(st.refused("record start").contains("already recording"));
    assert!(st.refused("play start").contains("already recording"));
    st.send("record discard");
    assert_eq!(st.answer("record discard")["event"], "ok");
    st.send("quit");
    st.expect(30, "bye", |v| v["event"] == "bye");
}

/// Record two styles, train, play with the force alpha up then down; check
/// the station's report and the files.
fn record_train_play(name: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path();
    let mut st = Station::start(data);
    st.expect(30, "ready", |v| v["event"] == "ready");
    st.send("wait robot");
    st.expect(30, "the robot", |v| v["event"] == "waited");

    st.send("style force =20");
    st.send("record start");
    let weak = st.kept();
    st.send("style force =200");
    st.send("record start");
    let strong = st.kept();

    st.send(&format!("train start --epochs {}", cycle::TEST_EPOCHS));
    let policy = st.expect(300, "a trained policy", |v| v["event"] == "policy");
    assert_eq!(policy["pks"].as_array().map(Vec::len), Some(2), "{policy}");

    st.send(&format!("play start --episode {weak} --ticks 60"));
    let t0 = st.played();
    st.send("alpha force -3");
    st.send("play start --ticks 60");
    let t1 = st.played();
    st.send("alpha force +6");
    st.send("play start --ticks 60");
    let t2 = st.played();
    st.send("quit");
    st.expect(30, "bye", |v| v["event"] == "bye");
    eprintln!("{name}: mean tension {t0:.1} N -> {t1:.1} N -> {t2:.1} N");
    cycle::judge_nudges(t0, t1, t2, || {
        format!("{name}: mean tension {t0:.1} N -> (force up) {t1:.1} N -> (force down) {t2:.1} N")
    });

    // The episode files say the same.
    let dir = data.join("episodes");
    let profile = kata::robots::profile("tendon-1dof").unwrap();

    let all = EpisodeStore::new(&dir).list().unwrap();
    let demos: Vec<_> = all
        .iter()
        .filter(|e| e.meta.kind == EpisodeKind::Demonstration)
        .collect();
    assert_eq!(
        demos.iter().map(|e| e.id.as_str()).collect::<Vec<_>>(),
        [weak.as_str(), strong.as_str()]
    );
    assert_eq!(
        demos[1].meta.labels.get("f_style").map(String::as_str),
        Some("200")
    );
    let runs: Vec<f64> = all
        .iter()
        .filter(|e| e.meta.kind == EpisodeKind::PolicyRun)
        .map(|e| {
            let l = load_episode(&dir.join(format!("{}.mcap", e.id)), &profile).unwrap();
            let n = l.episode.len() as f64;
            l.episode
                .state
                .iter()
                .filter_map(|s| profile.total_tension_n(s))
                .sum::<f64>()
                / n
        })
        .collect();
    assert_eq!(runs.len(), 3);
    assert!(
        runs[1] > runs[0] + 100.0 && runs[2] < runs[1] - 100.0,
        "{name}: recorded mean tension {runs:?}"
    );
}
