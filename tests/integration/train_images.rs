//! Images end to end, reduced: a few short PR2 demonstrations recorded as
//! MCAP from the robot's raw topics (JointState, the head camera's Image,
//! the left arm's Float64MultiArray), aligned with one frame per tick,
//! trained by the one policy-training path (the autoencoder on the frames,
//! then the RNNPB on their `z`) into one checkpoint, and loaded back as a
//! policy whose vision encodes and reconstructs frames; then `kata train`
//! on the same episodes.

use std::path::Path;
use std::process::Command;
use std::sync::atomic::AtomicBool;

use kata::app::policy::{LoadedPolicy, PolicyError};
use kata::episode::align::load_training_set;
use kata::model::ae_engine::AeParams;
use kata::model::autoencoder::AutoencoderConfig;
use kata::model::checkpoint::Checkpoint;
use kata::model::policy_train::{train_policy, PolicyTrainJob, TrainPhase};
use kata::model::train::{TrainConfig, TrainOutcome};
use kata::model::vision::Vision;
use kata::profile::RobotProfile;
use kata::wire::image::Frame;

use crate::common::pr2_demos;

const EPISODES: usize = 4;
const TICKS: usize = 16;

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
    pr2_demos::record(&episodes_dir, &profile, EPISODES, TICKS);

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
