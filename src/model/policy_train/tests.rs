use std::collections::BTreeMap;
use std::sync::atomic::Ordering;

use super::*;
use crate::sim::box_scene::SceneCommand;
use crate::sim::pr2::Pr2Sim;

fn pr2() -> RobotProfile {
    RobotProfile::from_toml_str(
        crate::experiment::pr2::PROFILE_TEXT,
        Path::new("builtin:pr2"),
    )
    .unwrap()
}

/// Two episodes of 8 ticks: NaN latents, commands that move, and a camera
/// frame per tick (the simulated PR2's, box yaw and lid varying).
fn data() -> (Vec<Episode>, Vec<Vec<Frame>>) {
    let mut sim = Pr2Sim::with_defaults(Some(2)).unwrap();
    let mut episodes = Vec::new();
    let mut frames = Vec::new();
    for k in 0..2 {
        let mut fs = Vec::new();
        for t in 0..8 {
            sim.scene_command(&SceneCommand::Yaw(-20.0 + 5.0 * t as f64 + 3.0 * k as f64));
            if t == 4 {
                sim.scene_command(&SceneCommand::Open);
            }
            fs.push(sim.render());
        }
        sim.scene_command(&SceneCommand::Close);
        frames.push(fs);
        episodes.push(Episode {
            id: format!("demo-{k}"),
            labels: BTreeMap::from([("speed".to_string(), format!("{k}"))]),
            state: vec![vec![f64::NAN; 12]; 8],
            command: (0..8)
                .map(|t| vec![0.1 * t as f64 + 0.05 * k as f64; 7])
                .collect(),
        });
    }
    (episodes, frames)
}

struct Run {
    outcome: TrainOutcome,
    phases: Vec<(TrainPhase, usize)>,
}

/// Train into `dir` (`mid.safetensors`, `last.safetensors`), resuming from
/// `resume`, cancelling after epoch `stop.1` of phase `stop.0`.
fn run(dir: &Path, resume: Option<&Checkpoint>, stop: Option<(TrainPhase, usize)>) -> Run {
    let profile = pr2();
    let (mut episodes, frames) = data();
    let config = TrainConfig {
        epochs: 3,
        seed: 4,
        pb_dim: 3,
        ..TrainConfig::default()
    };
    let (mid, last) = (dir.join("mid.safetensors"), dir.join("last.safetensors"));
    let job = PolicyTrainJob {
        profile: &profile,
        rnnpb: &config,
        ae_epochs: 4,
        checkpoint_every: 2,
        ae_checkpoint_every: 2,
        intermediate: &mid,
        last: &last,
        resume,
        warm: None,
    };
    let cancel = AtomicBool::new(false);
    let mut phases = Vec::new();
    let outcome = train_policy(&job, &mut episodes, &frames, &cancel, |p| {
        phases.push((p.phase, p.progress.epoch));
        if stop == Some((p.phase, p.progress.epoch)) {
            cancel.store(true, Ordering::Relaxed);
        }
    })
    .unwrap();
    Run { outcome, phases }
}

fn finished(r: Run) -> Checkpoint {
    match r.outcome {
        TrainOutcome::Finished { checkpoint, .. } => *checkpoint,
        TrainOutcome::Cancelled => panic!("cancelled"),
    }
}

/// What must come out the same however the run was cut: every tensor and
/// both loss histories.
fn same(a: &Checkpoint, b: &Checkpoint) {
    assert_eq!(a.params, b.params);
    assert_eq!(a.meta.loss_history, b.meta.loss_history);
    assert_eq!(a.meta.normalizer, b.meta.normalizer);
    let (va, vb) = (a.vision.as_ref().unwrap(), b.vision.as_ref().unwrap());
    assert_eq!(va.params, vb.params);
    assert_eq!(va.meta.loss_history, vb.meta.loss_history);
}

#[test]
fn a_run_cut_in_either_phase_resumes_to_the_same_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let whole = run(dir.path(), None, None);
    assert_eq!(
        whole.phases,
        [
            (TrainPhase::Autoencoder, 1),
            (TrainPhase::Autoencoder, 2),
            (TrainPhase::Autoencoder, 3),
            (TrainPhase::Autoencoder, 4),
            (TrainPhase::Rnnpb, 1),
            (TrainPhase::Rnnpb, 2),
            (TrainPhase::Rnnpb, 3),
        ]
    );
    let whole = finished(whole);
    let v = whole.vision.as_ref().unwrap();
    assert_eq!((v.meta.epochs_done, v.meta.frames), (4, 16));
    assert!(v.meta.optimizer.is_none() && v.moments.is_none());

    // Cut in the autoencoder phase: its checkpoint at epoch 2 has the
    // autoencoder's optimizer state and a placeholder RNNPB.
    let dir = tempfile::tempdir().unwrap();
    let cut = run(dir.path(), None, Some((TrainPhase::Autoencoder, 3)));
    assert!(matches!(cut.outcome, TrainOutcome::Cancelled));
    let mid = Checkpoint::load(&dir.path().join("mid.safetensors")).unwrap();
    assert_eq!(mid.meta.epochs_done, 0);
    let mv = mid.vision.as_ref().unwrap();
    assert_eq!(mv.meta.epochs_done, 2);
    assert!(mv.meta.optimizer.is_some() && mv.moments.is_some());
    let resumed = run(dir.path(), Some(&mid), None);
    assert_eq!(resumed.phases.first(), Some(&(TrainPhase::Autoencoder, 3)));
    same(&finished(resumed), &whole);

    // Cut in the RNNPB phase: the autoencoder is kept, the RNNPB continues.
    let dir = tempfile::tempdir().unwrap();
    let cut = run(dir.path(), None, Some((TrainPhase::Rnnpb, 2)));
    assert!(matches!(cut.outcome, TrainOutcome::Cancelled));
    let mid = Checkpoint::load(&dir.path().join("mid.safetensors")).unwrap();
    assert_eq!(mid.meta.epochs_done, 2);
    let resumed = run(dir.path(), Some(&mid), None);
    assert_eq!(resumed.phases, [(TrainPhase::Rnnpb, 3)]);
    same(&finished(resumed), &whole);
}

#[test]
fn episodes_without_a_frame_per_tick_and_other_profiles_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let profile = pr2();
    let (mut episodes, mut frames) = data();
    frames[1].pop();
    let config = TrainConfig::default();
    let path = dir.path().join("m.safetensors");
    let mut job = PolicyTrainJob {
        profile: &profile,
        rnnpb: &config,
        ae_epochs: 1,
        checkpoint_every: 1,
        ae_checkpoint_every: 1,
        intermediate: &path,
        last: &path,
        resume: None,
        warm: None,
    };
    let cancel = AtomicBool::new(false);
    let err = train_policy(&job, &mut episodes, &frames, &cancel, |_| {}).unwrap_err();
    assert!(
        err.to_string()
            .contains("episode `demo-1` has 7 camera frames for 8 ticks"),
        "{err}"
    );
    let refs: Vec<&Frame> = frames.iter().flatten().collect();
    let part = VisionTrainer::new(&refs, 0).unwrap().to_part(1, 0.0, false);
    let mut other = placeholder(&job, &episodes, part);
    other.meta.profile_hash = "elsewhere".into();
    job.resume = Some(&other);
    let err = train_policy(&job, &mut episodes, &frames, &cancel, |_| {}).unwrap_err();
    assert!(matches!(err, PolicyTrainError::Profile { .. }), "{err}");
}

#[test]
fn the_default_autoencoder_epochs_are_the_experiments() {
    let paper = crate::experiment::pr2::Pr2Options::paper(0, 1);
    assert_eq!(DEFAULT_AE_EPOCHS, paper.ae_epochs);
}
