//! Images end to end, reduced: a few short PR2 demonstrations recorded as
//! MCAP from the robot's raw topics (JointState, the head camera's Image,
//! the left arm's Float64MultiArray), aligned with one frame per tick,
//! trained by the one policy-training path (the autoencoder on the frames,
//! then the RNNPB on their `z`) into one checkpoint, and loaded back as a
//! policy whose vision encodes and reconstructs frames; then `kata train`
//! on the same episodes.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use kata::app::policy::{LoadedPolicy, PolicyError};
use kata::episode::align::load_training_set;
use kata::episode::meta::{EpisodeKind, EpisodeMeta, Outcome};
use kata::episode::recording::{RecordOptions, Recorder};
use kata::link::safety::SafetyFilter;
use kata::model::ae_engine::AeParams;
use kata::model::autoencoder::AutoencoderConfig;
use kata::model::checkpoint::Checkpoint;
use kata::model::policy_train::{train_policy, PolicyTrainJob, TrainPhase};
use kata::model::train::{TrainConfig, TrainOutcome};
use kata::model::vision::Vision;
use kata::profile::RobotProfile;
use kata::sim::pr2::kinematics::{Pr2Arms, Side};
use kata::sim::pr2::scene::SceneCommand;
use kata::sim::pr2::{Pr2Params, Pr2Sim, REST_LEFT};
use kata::teleop::mirror::MirrorMap;
use kata::teleop::pr2_demo::{BoxOpeningDemo, DemoStyle};
use kata::wire::codec::CommandCodec;
use kata::wire::image::Frame;
use kata::wire::msg::{self, Header, JointState, Time};
use kata::wire::topics::robot_topics;

const EPISODES: usize = 4;
const TICKS: usize = 16;
const MS: u64 = 1_000_000;

/// Record `EPISODES` mirrored demonstrations of `TICKS` ticks in lockstep,
/// as `experiment::pr2::record_demos` does, writing what the robot would
/// publish: at tick `t` (`200 t` ms) the camera frame, then both arms'
/// joint states, then the follower command computed from them.
fn record(dir: &Path, profile: &RobotProfile) {
    let arms = Arc::new(Pr2Arms::new().unwrap());
    let mirror = MirrorMap::from_profile(profile).unwrap();
    let commands = CommandCodec::new(profile);
    let names: Vec<String> = profile.observed.iter().map(|s| s.name.clone()).collect();
    let period = profile.control_period_s();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for k in 0..EPISODES {
        let yaw = -20.0 + 40.0 * k as f64 / (EPISODES - 1) as f64;
        let style = DemoStyle::draw(&mut rng);
        let mut sim = Pr2Sim::new(Pr2Params::default(), arms.clone(), Some(k as u64));
        sim.scene_command(&SceneCommand::Yaw(yaw));
        let mut filter = SafetyFilter::new(profile).unwrap();
        filter.set_reference(&REST_LEFT).unwrap();
        let mut demo = BoxOpeningDemo::new(
            arms.clone(),
            sim.scene(),
            sim.joints(Side::Left),
            style.clone(),
        );
        let meta = EpisodeMeta {
            labels: style.labels(yaw).into_iter().collect::<BTreeMap<_, _>>(),
            operator: "test".into(),
            robot: "pr2".into(),
            robot_profile: profile.name.clone(),
            robot_profile_hash: profile.source_hash.clone(),
            device: "scripted".into(),
            kind: EpisodeKind::Demonstration,
        };
        let mut rec =
            Recorder::create(dir, &format!("demo-{k}"), meta, RecordOptions::default()).unwrap();
        let mut channel = BTreeMap::new();
        for t in robot_topics(profile, "pr2") {
            let id = rec
                .add_channel(&t.ros_topic, t.type_name, t.schema)
                .unwrap();
            channel.insert(t.key, id);
        }
        let mut held = REST_LEFT.to_vec();
        for t in 0..TICKS {
            let log = t as u64 * 200 * MS;
            let header = Header {
                stamp: Time::from_secs_f64(sim.time_s()),
                frame_id: String::new(),
            };
            let image = sim.render().to_image_msg(header.clone());
            rec.write(
                channel["pr2/head_camera/image_raw"],
                log,
                log,
                &msg::encode(&image).unwrap(),
            )
            .unwrap();
            let leader = demo.step(period);
            sim.place_leader(&leader);
            let measured = sim.measure();
            let observed: Vec<f64> = measured
                .left
                .iter()
                .chain(&measured.right)
                .copied()
                .collect();
            let js = JointState {
                header,
                name: names.clone(),
                position: observed.clone(),
                velocity: Vec::new(),
                effort: Vec::new(),
            };
            rec.write(
                channel["pr2/joint_states"],
                log + MS,
                log + MS,
                &msg::encode(&js).unwrap(),
            )
            .unwrap();
            let wanted = mirror.follower_command(&[], &observed, &held);
            if let Ok(passed) = filter.filter(&wanted, Some(0.0)) {
                held = passed.command;
            }
            for (topic, a) in commands.encode(&held) {
                rec.write(
                    channel[&format!("pr2/{topic}")],
                    log + 2 * MS,
                    log + 2 * MS,
                    &msg::encode(&a).unwrap(),
                )
                .unwrap();
            }
            let q: [f64; 7] = std::array::from_fn(|i| held[i]);
            sim.command_left(&q);
            sim.advance(period);
        }
        rec.finish(Outcome::Success, "").unwrap();
    }
}

/// Mean absolute pixel error of `vision`'s reconstructions of `frames` [0, 1].
fn pixel_error(vision: &mut Vision, frames: &[&Frame]) -> f64 {
    let mut sum = 0.0;
    let mut n = 0usize;
    for f in frames {
        let r = vision.reconstruct(f);
        sum += r
            .rgb
            .iter()
            .zip(&f.rgb)
            .map(|(a, b)| f64::from(a.abs_diff(*b)) / 255.0)
            .sum::<f64>();
        n += r.rgb.len();
    }
    sum / n as f64
}

#[test]
fn pr2_episodes_train_one_checkpoint_with_the_autoencoder_and_the_rnnpb() {
    let tmp = tempfile::tempdir().unwrap();
    let episodes_dir = tmp.path().join("episodes");
    let profile_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles/pr2.toml");
    let profile = RobotProfile::load(&profile_path).unwrap();
    record(&episodes_dir, &profile);

    let loaded = load_training_set(&episodes_dir, &profile).unwrap();
    assert_eq!(loaded.len(), EPISODES);
    for l in &loaded {
        // State 0 has no command before it: ticks are states 1..TICKS.
        assert_eq!(l.episode.len(), TICKS - 1, "{}", l.info.id);
        assert_eq!(l.frames.len(), l.episode.len());
        assert!(l.episode.state.iter().flatten().all(|z| z.is_nan()));
    }
    let (mut episodes, frames): (Vec<_>, Vec<_>) =
        loaded.into_iter().map(|l| (l.episode, l.frames)).unzip();
    let all: Vec<&Frame> = frames.iter().flatten().collect();
    // Untrained: the weights training starts from (the same seed).
    let seed = 1;
    let mut untrained =
        Vision::from_params(AeParams::init_pytorch(&AutoencoderConfig::paper(), seed)).unwrap();
    let before = pixel_error(&mut untrained, &all);

    let ckpt = tmp.path().join("current.safetensors");
    let intermediate = tmp.path().join("training.safetensors");
    let config = TrainConfig {
        epochs: 4,
        seed,
        pb_dim: profile.pb_dim,
        ..TrainConfig::default()
    };
    let job = PolicyTrainJob {
        profile: &profile,
        rnnpb: &config,
        ae_epochs: 12,
        checkpoint_every: 2,
        ae_checkpoint_every: 5,
        intermediate: &intermediate,
        last: &ckpt,
        resume: None,
        warm: None,
    };
    let mut phases = Vec::new();
    let cancel = AtomicBool::new(false);
    let outcome = train_policy(&job, &mut episodes, &frames, &cancel, |p| {
        phases.push((p.phase, p.progress.epoch, p.trainer.is_some()));
    })
    .unwrap();
    let TrainOutcome::Finished { checkpoint, .. } = outcome else {
        panic!("not finished");
    };
    // Both phases reported every epoch, in order.
    let ae: Vec<_> = (1..=12)
        .map(|e| (TrainPhase::Autoencoder, e, false))
        .collect();
    let rnn: Vec<_> = (1..=4).map(|e| (TrainPhase::Rnnpb, e, true)).collect();
    assert_eq!(phases, [ae, rnn].concat());
    // The states now hold z, and the normaliser was fitted on it.
    assert!(episodes.iter().all(|e| e
        .state
        .iter()
        .all(|s| s.len() == 12 && s.iter().all(|z| z.is_finite()))));
    assert!(checkpoint
        .meta
        .normalizer
        .mean
        .iter()
        .all(|m| m.is_finite()));
    let v = checkpoint.vision.as_ref().unwrap();
    assert_eq!((v.meta.epochs_done, v.meta.frames), (12, all.len()));
    assert!(v.moments.is_none());
    // The intermediate checkpoints hold the autoencoder too.
    let mid = Checkpoint::load(&intermediate).unwrap();
    assert!(mid.vision.is_some());

    let mut policy = LoadedPolicy::load(&ckpt, &profile).unwrap();
    let vision = policy.vision.as_mut().unwrap();
    let z = vision.encode(all[0]);
    assert_eq!(z.len(), 12);
    assert!(z.iter().all(|v| v.is_finite()), "{z:?}");
    assert_eq!(z, episodes[0].state[0]);
    let after = pixel_error(vision, &all);
    assert!(
        after < before,
        "pixel error {after} after training, {before} before"
    );

    // The same checkpoint without its autoencoder is refused for PR2.
    let mut bare = Checkpoint::load(&ckpt).unwrap();
    bare.vision = None;
    let bare_path = tmp.path().join("bare.safetensors");
    bare.save(&bare_path).unwrap();
    let err = LoadedPolicy::load(&bare_path, &profile).unwrap_err();
    assert!(matches!(err, PolicyError::Vision { .. }), "{err}");
    assert!(err.to_string().contains("bare.safetensors"), "{err}");

    // `kata train` on the same episodes: both phases' progress, one checkpoint.
    let out = tmp.path().join("cli.safetensors");
    let run = Command::new(env!("CARGO_BIN_EXE_kata"))
        .args(["train", "--robot", "pr2", "--profile"])
        .arg(&profile_path)
        .arg("--episodes")
        .arg(&episodes_dir)
        .arg("--out")
        .arg(&out)
        .args(["--epochs", "2", "--ae-epochs", "2"])
        .env("KATA_LOG_DIR", tmp.path().join("logs"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(
        stderr.contains("autoencoder [") && stderr.contains("epoch 2/2"),
        "{stderr}"
    );
    assert!(stderr.contains("training ["), "{stderr}");
    let policy = LoadedPolicy::load(&out, &profile).unwrap();
    assert!(policy.vision.is_some());
}
