use super::*;
use crate::episode::meta::Outcome;
use crate::episode::recording::{RecordOptions, Recorder};
use crate::episode::test_util::meta;
use crate::wire::msg::RosMessage;

const MS: u64 = 1_000_000;

/// Record a fake tendon episode: state `k` stamped `k * 0.2` s with theta =
/// k, received at `k * 200` ms; after state `k`, command `[k, k, k] / 100`
/// at `k * 200 + 50` ms, from state `first_cmd` on. States in `missing`
/// are not sent.
fn record(dir: &Path, n: u64, first_cmd: u64, missing: &[u64]) -> PathBuf {
    record_with(dir, n, first_cmd, u64::MAX, missing)
}

fn record_until(dir: &Path, n: u64, first_cmd: u64, last_cmd: u64) -> PathBuf {
    record_with(dir, n, first_cmd, last_cmd, &[])
}

fn record_with(dir: &Path, n: u64, first_cmd: u64, last_cmd: u64, missing: &[u64]) -> PathBuf {
    let profile = tendon();
    let mut m = meta();
    m.robot = "arm".into();
    let mut rec = Recorder::create(dir, "ep", m, RecordOptions::default()).unwrap();
    let codec = StateCodec::new(&profile);
    let commands = CommandCodec::new(&profile);
    let mut state_ch = Vec::new();
    for t in codec.topics() {
        state_ch.push(
            rec.add_channel(
                &format!("/arm/{t}"),
                JointState::TYPE_NAME,
                JointState::SCHEMA,
            )
            .unwrap(),
        );
    }
    let cmd_ch = rec
        .add_channel(
            "/arm/muscle_controller/commands",
            Float64MultiArray::TYPE_NAME,
            Float64MultiArray::SCHEMA,
        )
        .unwrap();
    for k in 0..n {
        let log = k * 200 * MS;
        if !missing.contains(&k) {
            let s = [k as f64, 1.0, 2.0, 3.0];
            for (i, (_, js)) in codec.encode(&s, &[], k as f64 * 0.2).iter().enumerate() {
                rec.write(state_ch[i], log + i as u64, log, &msg::encode(js).unwrap())
                    .unwrap();
            }
        }
        if (first_cmd..=last_cmd).contains(&k) {
            let u = [k as f64 / 100.0; 3];
            let (_, a) = &commands.encode(&u)[0];
            rec.write(
                cmd_ch,
                log + 50 * MS,
                log + 50 * MS,
                &msg::encode(a).unwrap(),
            )
            .unwrap();
        }
    }
    rec.finish(Outcome::Success, "").unwrap();
    dir.join("ep.mcap")
}

#[test]
fn each_state_gets_the_command_sent_before_it() {
    let tmp = tempfile::tempdir().unwrap();
    let path = record(tmp.path(), 10, 2, &[]);
    let loaded = load_episode(&path, &tendon()).unwrap();
    let ep = &loaded.episode;
    // States 0..=2 have no command before them (the first follows state 2).
    assert_eq!(loaded.report.skipped_leading, 3);
    assert_eq!(ep.len(), 7);
    for (t, (s, u)) in ep.state.iter().zip(&ep.command).enumerate() {
        let k = t + 3;
        assert_eq!(s, &vec![k as f64, 1.0, 2.0, 3.0]);
        assert_eq!(u, &vec![(k - 1) as f64 / 100.0; 3], "tick {t}");
    }
    assert_eq!(loaded.report.held_ticks, 0);
    assert_eq!(loaded.report.skipped_trailing, 0);
    assert_eq!(ep.labels.get("task").map(String::as_str), Some("reach"));
}

#[test]
fn a_missing_state_holds_the_previous_one_and_is_counted() {
    let tmp = tempfile::tempdir().unwrap();
    let path = record(tmp.path(), 8, 0, &[4]);
    let loaded = load_episode(&path, &tendon()).unwrap();
    let ep = &loaded.episode;
    // The grid still has one tick per period: 1..=7.
    assert_eq!(ep.len(), 7);
    assert_eq!(loaded.report.held_ticks, 1);
    assert_eq!(ep.state[3][0], 3.0);
    assert_eq!(ep.state[3], ep.state[2]);
    assert_eq!(ep.state[4][0], 5.0);
}

#[test]
fn too_few_ticks_and_other_profiles_are_errors_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let path = record(tmp.path(), 3, 2, &[]);
    let err = load_episode(&path, &tendon()).unwrap_err();
    assert!(matches!(err, AlignError::TooShort { .. }), "{err}");
    assert!(err.to_string().contains("ep.mcap"), "{err}");

    let mut other = tendon();
    other.name = "pr2-arm".into();
    let err = load_episode(&path, &other).unwrap_err();
    assert!(
        err.to_string().contains("`tendon-1dof`, not `pr2-arm`"),
        "{err}"
    );
}

#[test]
fn policy_runs_and_excluded_episodes_are_not_training_data() {
    let mut info = EpisodeInfo::starting("x", meta(), std::time::SystemTime::UNIX_EPOCH);
    info.status = Status::Complete;
    assert!(is_training_episode(&info));
    info.meta.labels.insert(EXCLUDE_LABEL.into(), "true".into());
    assert!(!is_training_episode(&info));
    info.meta.labels.remove(EXCLUDE_LABEL);
    info.meta.kind = EpisodeKind::PolicyRun;
    assert!(!is_training_episode(&info));
    info.meta.kind = EpisodeKind::Demonstration;
    info.status = Status::Recording;
    assert!(!is_training_episode(&info));
}

fn tendon() -> RobotProfile {
    crate::robots::profile("tendon-1dof").unwrap()
}

#[test]
fn states_after_the_last_command_end_the_episode() {
    let tmp = tempfile::tempdir().unwrap();
    // Commands after states 0..=5 only; states 6..=9 follow.
    let path = record_until(tmp.path(), 10, 0, 5);
    let loaded = load_episode(&path, &tendon()).unwrap();
    // Ticks: states 1..=6 (6 is the first after the last command).
    assert_eq!(loaded.episode.len(), 6);
    assert_eq!(loaded.episode.state.last().unwrap()[0], 6.0);
    assert_eq!(loaded.report.skipped_trailing, 3);
}
