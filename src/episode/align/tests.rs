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
    record_with(dir, n, first_cmd, u64::MAX, missing, 0)
}

fn record_until(dir: &Path, n: u64, first_cmd: u64, last_cmd: u64) -> PathBuf {
    record_with(dir, n, first_cmd, last_cmd, &[], 0)
}

/// As [`record`], with every state topic but the first logged
/// `state_log_lag_ns` after it was published (its publish time unchanged).
fn record_with(
    dir: &Path,
    n: u64,
    first_cmd: u64,
    last_cmd: u64,
    missing: &[u64],
    state_log_lag_ns: u64,
) -> PathBuf {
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
                let lag = if i == 0 { 0 } else { state_log_lag_ns };
                let (log_ns, publish_ns) = (log + i as u64 + lag, log + i as u64);
                rec.write(state_ch[i], log_ns, publish_ns, &msg::encode(js).unwrap())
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

/// The recorder's subscriber can log a state's last topic after the station
/// already answered it (two subscribers to one sample, run in either
/// order): the command still belongs to the next tick, by publish time.
#[test]
fn a_state_logged_after_its_answer_still_gets_the_command_before_it() {
    let tmp = tempfile::tempdir().unwrap();
    let path = record_with(tmp.path(), 10, 2, u64::MAX, &[], 60 * MS);
    let loaded = load_episode(&path, &tendon()).unwrap();
    let ep = &loaded.episode;
    assert_eq!(loaded.report.skipped_leading, 3);
    for (t, (s, u)) in ep.state.iter().zip(&ep.command).enumerate() {
        let k = t + 3;
        assert_eq!(s[0], k as f64);
        assert_eq!(u, &vec![(k - 1) as f64 / 100.0; 3], "tick {t}");
    }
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

fn pr2() -> RobotProfile {
    RobotProfile::from_toml_str(
        crate::experiment::pr2::PROFILE_TEXT,
        Path::new("builtin:pr2"),
    )
    .unwrap()
}

/// How a fake PR2 episode's camera behaves.
#[derive(Clone, Copy, PartialEq)]
enum Camera {
    /// Frame `k` (8x8, every byte `10 k`) at `200 k + 100` ms.
    Frames,
    /// No camera messages.
    None,
    /// Frame 2 has an encoding kata does not read.
    BadEncoding,
}

/// A fake PR2 episode: both arms' JointState `k` stamped `0.2 k` s at
/// `200 k` ms, command `k` at `200 k + 50` ms, and the camera as `camera`.
fn record_pr2(dir: &Path, n: u64, camera: Camera) -> PathBuf {
    use crate::wire::msg::{Header, Time};
    let profile = pr2();
    let mut m = meta();
    m.robot = "pr2".into();
    m.robot_profile = "pr2".into();
    let mut rec = Recorder::create(dir, "ep", m, RecordOptions::default()).unwrap();
    let mut ch = std::collections::HashMap::new();
    for t in crate::wire::topics::robot_topics(&profile, "pr2") {
        let id = rec
            .add_channel(&t.ros_topic, t.type_name, t.schema)
            .unwrap();
        ch.insert(t.key.clone(), id);
    }
    let commands = CommandCodec::new(&profile);
    let names: Vec<String> = profile.observed.iter().map(|s| s.name.clone()).collect();
    for k in 0..n {
        let log = k * 200 * MS;
        let js = JointState {
            header: Header {
                stamp: Time::from_secs_f64(k as f64 * 0.2),
                frame_id: String::new(),
            },
            name: names.clone(),
            position: vec![-0.1; names.len()],
            velocity: Vec::new(),
            effort: Vec::new(),
        };
        rec.write(ch["pr2/joint_states"], log, log, &msg::encode(&js).unwrap())
            .unwrap();
        let u = vec![k as f64 / 100.0; 7];
        let (topic, a) = &commands.encode(&u)[0];
        let at = log + 50 * MS;
        rec.write(
            ch[&format!("pr2/{topic}")],
            at,
            at,
            &msg::encode(a).unwrap(),
        )
        .unwrap();
        if camera != Camera::None {
            let frame = Frame::new(8, 8, vec![(10 * k) as u8; 8 * 8 * 3]).unwrap();
            let mut img = frame.to_image_msg(Header::default());
            if camera == Camera::BadEncoding && k == 2 {
                img.encoding = "yuv422".into();
            }
            let at = log + 100 * MS;
            rec.write(
                ch["pr2/head_camera/image_raw"],
                at,
                at,
                &msg::encode(&img).unwrap(),
            )
            .unwrap();
        }
    }
    rec.finish(Outcome::Success, "").unwrap();
    dir.join("ep.mcap")
}

#[test]
fn a_camera_profile_ticks_on_joint_states_with_the_latest_frame_and_nan_latents() {
    let tmp = tempfile::tempdir().unwrap();
    let path = record_pr2(tmp.path(), 8, Camera::Frames);
    let loaded = load_episode(&path, &pr2()).unwrap();
    let ep = &loaded.episode;
    // State 0 comes before any frame; state 1 is the first after the first
    // command and a frame: ticks are states 1..=7.
    assert_eq!(ep.len(), 7);
    assert_eq!(loaded.frames.len(), 7);
    assert_eq!(loaded.report.skipped_leading, 1);
    assert_eq!(loaded.report.states, 8);
    for (t, (s, f)) in ep.state.iter().zip(&loaded.frames).enumerate() {
        assert_eq!(s.len(), 12);
        assert!(s.iter().all(|z| z.is_nan()), "tick {t}: {s:?}");
        // State t + 1 at 200 (t + 1) ms: the latest frame is t (200 t + 100).
        assert_eq!((f.width, f.height), (96, 96));
        assert!(f.rgb.iter().all(|&b| b == (10 * t) as u8), "tick {t}");
        assert_eq!(ep.command[t], vec![t as f64 / 100.0; 7], "tick {t}");
    }
}

#[test]
fn a_camera_profile_episode_without_frames_or_with_a_bad_one_is_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    let path = record_pr2(tmp.path(), 6, Camera::None);
    let err = load_episode(&path, &pr2()).unwrap_err();
    assert!(matches!(err, AlignError::NoFrames { .. }), "{err}");
    let text = err.to_string();
    assert!(
        text.contains("ep.mcap") && text.contains("head_camera/image_raw"),
        "{text}"
    );

    let tmp = tempfile::tempdir().unwrap();
    let path = record_pr2(tmp.path(), 6, Camera::BadEncoding);
    let err = load_episode(&path, &pr2()).unwrap_err();
    assert!(matches!(err, AlignError::Image { .. }), "{err}");
    let text = err.to_string();
    assert!(
        text.contains("ep.mcap")
            && text.contains("/pr2/head_camera/image_raw")
            && text.contains("yuv422"),
        "{text}"
    );
}

#[test]
fn a_profile_without_a_camera_has_no_frames() {
    let tmp = tempfile::tempdir().unwrap();
    let path = record(tmp.path(), 6, 0, &[]);
    assert!(load_episode(&path, &tendon()).unwrap().frames.is_empty());
}
