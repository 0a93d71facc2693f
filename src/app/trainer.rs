//! The trainer worker: trains on the episode directory's training episodes
//! on its own thread ([`train_policy`]: for a robot with a camera latent, the
//! autoencoder and then the RNNPB), reports progress of each phase a few
//! times per second, writes an intermediate checkpoint every few hundred
//! RNNPB epochs (every few autoencoder epochs), and at the end writes the
//! checkpoint that becomes the current policy. Cancel leaves the current
//! policy as it was.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use super::event::{Event, TrainerEvent};
use crate::episode::align::{is_training_episode, load_training_set};
use crate::episode::store::EpisodeStore;
use crate::link::zenoh::trainer::{request_for, JobNews, JobState, TrainSettingsV1, TrainerClient};
use crate::model::checkpoint::Checkpoint;
use crate::model::policy_train::{
    every, train_policy, PhaseProgress, PolicyTrainJob, TrainPhase, DEFAULT_AE_CHECKPOINT_EVERY,
};
use crate::model::train::{TrainConfig, TrainOutcome, Trainer};
use crate::profile::RobotProfile;

/// Epochs between intermediate checkpoints.
const CHECKPOINT_EVERY: usize = 500;
/// Shortest time between progress events.
const PROGRESS_EVERY: Duration = Duration::from_millis(200);

/// What to train.
#[derive(Debug, Clone)]
pub struct TrainJob {
    /// Episode directory.
    pub episodes: PathBuf,
    /// Checkpoint to write (the current policy).
    pub checkpoint: PathBuf,
    /// RNNPB epochs.
    pub epochs: usize,
    /// Autoencoder epochs (robots with a camera latent).
    pub ae_epochs: usize,
    /// Weight seed.
    pub seed: u64,
    /// Continue from the checkpoint there is (warm start) rather than
    /// train from scratch.
    pub warm: bool,
    /// Train on this training server instead of in this process.
    pub remote: Option<RemoteTrainer>,
}

/// A training server the station trains on.
#[derive(Clone)]
pub struct RemoteTrainer {
    /// The station's Zenoh session.
    pub session: zenoh::Session,
    /// The server's name (`kata trainer serve --name NAME`).
    pub server: String,
    /// The robot (the episodes' namespace).
    pub robot: String,
}

impl std::fmt::Debug for RemoteTrainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "RemoteTrainer({} for {})", self.server, self.robot)
    }
}

impl TrainJob {
    /// Where the intermediate checkpoints of this run go
    /// (`training.safetensors` beside the current policy), so that a
    /// cancelled run leaves the current policy as it was.
    pub fn in_progress(&self) -> PathBuf {
        self.checkpoint.with_file_name("training.safetensors")
    }
}

/// A running training job.
pub struct TrainerWorker {
    cancel: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl TrainerWorker {
    /// Start `job` for `profile`, reporting to `events`.
    pub fn spawn(job: TrainJob, profile: Arc<RobotProfile>, events: Sender<Event>) -> Self {
        let cancel = Arc::new(AtomicBool::new(false));
        let flag = cancel.clone();
        let handle = std::thread::Builder::new()
            .name("kata-trainer".into())
            .spawn(move || {
                crate::priority::lower_current_thread();
                let result = match &job.remote {
                    Some(remote) => train_remote(&job, remote, &profile, &flag, &events),
                    None => {
                        let _fills = crate::priority::CpuWake::training();
                        train(&job, &profile, &flag, &events)
                    }
                };
                let event = match result {
                    Ok(Some(e)) => e,
                    Ok(None) => TrainerEvent::Cancelled,
                    Err(reason) => TrainerEvent::Failed { reason },
                };
                let _ = events.send(Event::Trainer(event));
            })
            .ok();
        Self { cancel, handle }
    }

    /// Ask it to stop (it keeps the last checkpoint).
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// Whether it has ended.
    pub fn is_finished(&self) -> bool {
        self.handle.as_ref().is_none_or(JoinHandle::is_finished)
    }
}

impl Drop for TrainerWorker {
    fn drop(&mut self) {
        self.cancel();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn send(events: &Sender<Event>, e: TrainerEvent) {
    let _ = events.send(Event::Trainer(e));
}

/// Train `job` on training server `remote`: submit (or attach to the same
/// job), relay its progress, fetch and verify its checkpoint into
/// `job.checkpoint`. Cancelling cancels the job on the server.
fn train_remote(
    job: &TrainJob,
    remote: &RemoteTrainer,
    profile: &RobotProfile,
    cancel: &AtomicBool,
    events: &Sender<Event>,
) -> Result<Option<TrainerEvent>, String> {
    let server = &remote.server;
    let settings = TrainSettingsV1 {
        epochs: job.epochs,
        seed: job.seed,
        pb_dim: profile.pb_dim,
        ae_epochs: job.ae_epochs,
    };
    let station = crate::episode::meta::station_name();
    let warm = job.warm.then_some(job.checkpoint.as_path());
    let request = request_for(
        profile,
        &remote.robot,
        &station,
        &job.episodes,
        settings,
        warm,
    )
    .map_err(|e| e.to_string())?;
    let mut labels: Vec<_> = EpisodeStore::new(&job.episodes)
        .list()
        .map_err(|e| e.to_string())?
        .into_iter()
        .filter(is_training_episode)
        .map(|i| i.meta.labels)
        .collect();
    let client = TrainerClient::new(&remote.session, server);
    let mut queued_at = None;
    let run = client
        .train(
            &request,
            &job.episodes,
            &job.checkpoint,
            cancel,
            &mut |news| {
                let s = match news {
                    JobNews::Submitted(reply) => {
                        let id = &reply.status.id;
                        send(
                            events,
                            TrainerEvent::Started {
                                episodes: request.episodes.iter().map(|e| e.id.clone()).collect(),
                                labels: std::mem::take(&mut labels),
                                epochs: job.epochs,
                            },
                        );
                        let text = if reply.created {
                            format!(
                                "job {id} on `{server}`: {} episodes, {} sent",
                                reply.status.episodes, reply.status.fetched
                            )
                        } else {
                            format!(
                                "attached to job {id} on `{server}` ({})",
                                reply.status.state.name()
                            )
                        };
                        send(events, TrainerEvent::Note { text });
                        return;
                    }
                    JobNews::Status(s) => s,
                };
                if s.state == JobState::Queued && queued_at != Some(s.queue_position) {
                    queued_at = Some(s.queue_position);
                    send(
                        events,
                        TrainerEvent::Note {
                            text: format!(
                                "job {} on `{server}`: queued, position {}",
                                s.id, s.queue_position
                            ),
                        },
                    );
                }
                let phase = match s.phase.as_deref() {
                    Some("autoencoder") => TrainPhase::Autoencoder,
                    Some(_) => TrainPhase::Rnnpb,
                    None => return,
                };
                if s.state == JobState::Training && s.epoch > 0 {
                    send(
                        events,
                        TrainerEvent::Progress {
                            phase,
                            epoch: s.epoch,
                            epochs: s.epochs,
                            loss: s.loss.unwrap_or(f64::NAN),
                            eta_s: s.eta_s.unwrap_or(0.0),
                            pks: s.pks.clone(),
                        },
                    );
                }
            },
        )
        .map_err(|e| e.to_string())?;
    let end = run.status;
    let id = &end.id;
    match end.state {
        JobState::Finished => {}
        JobState::Cancelled => return Ok(None),
        _ => return Err(format!("job {id} on `{server}`: {}", end.message)),
    }
    let result = end.result.as_ref();
    Ok(Some(TrainerEvent::Finished {
        checkpoint: job.checkpoint.clone(),
        final_loss: result.and_then(|r| r.best_loss).unwrap_or(f64::NAN),
        wall_s: result.map_or(0.0, |r| r.wall_s),
        start: format!(
            "on `{server}`, job {id}, checkpoint verified by SHA-256: {}",
            result.map_or("", |r| r.start.as_str())
        ),
    }))
}

fn train(
    job: &TrainJob,
    profile: &RobotProfile,
    cancel: &AtomicBool,
    events: &Sender<Event>,
) -> Result<Option<TrainerEvent>, String> {
    let loaded = load_training_set(&job.episodes, profile).map_err(|e| e.to_string())?;
    if loaded.is_empty() {
        return Err(format!(
            "{}: no training episodes (record demonstrations first)",
            job.episodes.display()
        ));
    }
    let (mut episodes, frames): (Vec<_>, Vec<_>) =
        loaded.into_iter().map(|l| (l.episode, l.frames)).unzip();
    let _ = events.send(Event::Trainer(TrainerEvent::Started {
        episodes: episodes.iter().map(|e| e.id.clone()).collect(),
        labels: episodes.iter().map(|e| e.labels.clone()).collect(),
        epochs: job.epochs,
    }));
    let config = TrainConfig {
        epochs: job.epochs,
        seed: job.seed,
        pb_dim: profile.pb_dim,
        ..TrainConfig::default()
    };
    if let Some(dir) = job.checkpoint.parent() {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    let intermediate = job.in_progress();
    // An unreadable checkpoint is trained over from scratch, and the run says so.
    let (warm, unreadable) = if job.warm {
        match Checkpoint::load_if_present(&job.checkpoint) {
            Ok(c) => (c, None),
            Err(e) => (None, Some(e.to_string())),
        }
    } else {
        (None, None)
    };
    let policy_job = PolicyTrainJob {
        profile,
        rnnpb: &config,
        ae_epochs: job.ae_epochs,
        checkpoint_every: CHECKPOINT_EVERY,
        ae_checkpoint_every: DEFAULT_AE_CHECKPOINT_EVERY,
        intermediate: &intermediate,
        last: &job.checkpoint,
        resume: None,
        warm: warm.as_ref(),
    };
    let outcome = train_policy(
        &policy_job,
        &mut episodes,
        &frames,
        cancel,
        every(PROGRESS_EVERY, |pp: &PhaseProgress<'_>| {
            let p = pp.progress;
            send(
                events,
                TrainerEvent::Progress {
                    phase: pp.phase,
                    epoch: p.epoch,
                    epochs: p.epochs,
                    loss: p.loss,
                    eta_s: p.eta_s,
                    pks: pp.trainer.map(Trainer::pks).unwrap_or_default(),
                },
            );
        }),
    )
    .map_err(|e| e.to_string())?;
    Ok(match outcome {
        TrainOutcome::Cancelled => None,
        TrainOutcome::Finished {
            checkpoint,
            wall_s,
            start,
        } => Some(TrainerEvent::Finished {
            checkpoint: job.checkpoint.clone(),
            final_loss: checkpoint.meta.best_loss().map_or(f64::NAN, |(l, _)| l),
            wall_s,
            start: match unreadable {
                Some(e) => format!("from scratch: the checkpoint could not be read ({e})"),
                None => start.to_string(),
            },
        }),
    })
}
