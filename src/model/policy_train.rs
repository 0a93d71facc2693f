//! Training a whole policy, the one path of `kata train` and the station's
//! trainer: for a robot whose state is the camera latent, the autoencoder
//! first, on every training episode's frames ([`VisionTrainer`], with
//! progress, cancel, periodic checkpoints and resume), then every frame
//! encoded to `z` into the state's image-latent entries, then the RNNPB as
//! for any robot ([`Trainer::run_checkpointed`]). Every checkpoint of the
//! run is one file pair holding both ([`Checkpoint::vision`]).
//!
//! While the autoencoder trains, the checkpoint's RNNPB is a placeholder:
//! its initial weights, `epochs_done = 0`, a unit normaliser. Resuming from
//! such a checkpoint continues the autoencoder; from one whose RNNPB has
//! started, it keeps the autoencoder as it is and continues the RNNPB.

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use serde::Serialize;

use super::checkpoint::{
    Checkpoint, CheckpointError, CheckpointMeta, PbEntry, VisionPart, FORMAT_VERSION,
};
use super::engine::Params;
use super::norm::Normalizer;
use super::pb::task_channels;
use super::rnnpb::RnnpbConfig;
use super::train::{
    CheckpointPlan, ResumeError, TrainConfig, TrainOutcome, TrainProgress, Trainer,
};
use super::vision::{Vision, VisionError, VisionTrainer};
use crate::episode::Episode;
use crate::profile::{RobotProfile, SignalKind};
use crate::wire::image::Frame;

/// Autoencoder epochs by default (the `pr2-box` experiment's).
pub const DEFAULT_AE_EPOCHS: usize = 30;
/// Autoencoder epochs between intermediate checkpoints by default.
pub const DEFAULT_AE_CHECKPOINT_EVERY: usize = 5;

/// Which part of a policy is training.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TrainPhase {
    /// The camera's autoencoder.
    Autoencoder,
    /// The RNNPB.
    Rnnpb,
}

impl TrainPhase {
    /// Its name in progress lines and events: `autoencoder`, `rnnpb`.
    pub fn name(self) -> &'static str {
        match self {
            TrainPhase::Autoencoder => "autoencoder",
            TrainPhase::Rnnpb => "rnnpb",
        }
    }
}

/// One epoch's report.
#[derive(Debug, Clone, Copy)]
pub struct PhaseProgress<'a> {
    /// The phase.
    pub phase: TrainPhase,
    /// Epoch, loss, ETA within the phase.
    pub progress: &'a TrainProgress,
    /// The RNNPB run (its `p_k`), in the RNNPB phase.
    pub trainer: Option<&'a Trainer>,
}

/// What to train and where its checkpoints go.
#[derive(Debug, Clone, Copy)]
pub struct PolicyTrainJob<'a> {
    /// The robot profile.
    pub profile: &'a RobotProfile,
    /// The RNNPB's settings (epochs, seed, `N_p`, threads); the seed also
    /// seeds the autoencoder.
    pub rnnpb: &'a TrainConfig,
    /// Autoencoder epochs (robots with a camera latent only).
    pub ae_epochs: usize,
    /// RNNPB epochs between intermediate checkpoints.
    pub checkpoint_every: usize,
    /// Autoencoder epochs between intermediate checkpoints.
    pub ae_checkpoint_every: usize,
    /// Where intermediate checkpoints go.
    pub intermediate: &'a Path,
    /// Where the final checkpoint goes.
    pub last: &'a Path,
    /// The checkpoint to resume from (trained on the same episodes).
    pub resume: Option<&'a Checkpoint>,
    /// A checkpoint of an earlier data set to continue from (warm start),
    /// when not resuming; a run starts from scratch when it does not fit
    /// (its `start` says why).
    pub warm: Option<&'a Checkpoint>,
}

/// Why a policy could not be trained.
#[derive(Debug, thiserror::Error)]
pub enum PolicyTrainError {
    /// Writing a checkpoint failed.
    #[error("writing a checkpoint: {0}")]
    Checkpoint(#[from] CheckpointError),
    /// The autoencoder failed.
    #[error(transparent)]
    Vision(#[from] VisionError),
    /// The checkpoint to resume from does not fit.
    #[error(transparent)]
    Resume(#[from] ResumeError),
    /// The checkpoint to resume from was trained for another profile.
    #[error("the checkpoint was trained for profile `{trained}` ({trained_hash}), not `{profile}` ({hash})")]
    Profile {
        /// Its profile.
        trained: String,
        /// That profile's hash.
        trained_hash: String,
        /// The profile in use.
        profile: String,
        /// Its hash.
        hash: String,
    },
    /// An episode of a camera robot without one frame per tick.
    #[error("episode `{episode}` has {frames} camera frames for {ticks} ticks")]
    Frames {
        /// Episode id.
        episode: String,
        /// Frames given.
        frames: usize,
        /// Its ticks.
        ticks: usize,
    },
    /// The autoencoder's latent is not as wide as the profile's.
    #[error("the autoencoder gives {latent} numbers, profile `{profile}` has {signals} image-latent signals")]
    LatentWidth {
        /// The autoencoder's latent dimension.
        latent: usize,
        /// The profile.
        profile: String,
        /// Its image-latent state signals.
        signals: usize,
    },
}

/// `report`, called at most once per `period` and always at a phase's
/// last epoch: the progress callback of a run whose watchers (the station's
/// events, a training server's status) want a few updates a second.
pub fn every(
    period: Duration,
    mut report: impl FnMut(&PhaseProgress<'_>),
) -> impl FnMut(&PhaseProgress<'_>) {
    let mut last = Instant::now().checked_sub(period);
    move |pp| {
        let p = pp.progress;
        if p.epoch != p.epochs && last.is_some_and(|t| t.elapsed() < period) {
            return;
        }
        last = Some(Instant::now());
        report(pp);
    }
}

/// Train a policy on `episodes` as `job` says; `frames[k]` is episode `k`'s
/// camera frame per tick (empty lists for a robot without a camera latent).
/// For a camera robot the episodes' image-latent entries are overwritten
/// with the trained autoencoder's `z`. Progress after every epoch of either
/// phase; `cancel` stops the run between epochs, leaving the last
/// intermediate checkpoint.
pub fn train_policy(
    job: &PolicyTrainJob<'_>,
    episodes: &mut [Episode],
    frames: &[Vec<Frame>],
    cancel: &AtomicBool,
    mut on_progress: impl FnMut(&PhaseProgress<'_>),
) -> Result<TrainOutcome, PolicyTrainError> {
    let profile = job.profile;
    if let Some(c) = job.resume {
        if c.meta.profile_hash != profile.source_hash {
            return Err(PolicyTrainError::Profile {
                trained: c.meta.profile_name.clone(),
                trained_hash: c.meta.profile_hash.clone(),
                profile: profile.name.clone(),
                hash: profile.source_hash.clone(),
            });
        }
    }
    let latent = profile.state_indices_of_kind(SignalKind::ImageLatent);
    let vision = if latent.is_empty() {
        None
    } else {
        match train_vision(job, episodes, frames, cancel, &mut on_progress)? {
            Some(part) => Some(part),
            None => return Ok(TrainOutcome::Cancelled),
        }
    };
    if let Some(part) = &vision {
        let mut v = Vision::from_part(part)?;
        if v.latent_dim() != latent.len() {
            return Err(PolicyTrainError::LatentWidth {
                latent: v.latent_dim(),
                profile: profile.name.clone(),
                signals: latent.len(),
            });
        }
        for (e, fs) in episodes.iter_mut().zip(frames) {
            for (s, f) in e.state.iter_mut().zip(fs) {
                for (&i, z) in latent.iter().zip(v.encode(f)) {
                    s[i] = z;
                }
            }
        }
    }
    let (mut trainer, wall_before_s) = match job.resume.filter(|c| c.meta.epochs_done > 0) {
        Some(c) => (
            Trainer::resume(c, episodes, job.rnnpb.epochs)?,
            c.meta.wall_s,
        ),
        None => (start_trainer(job, episodes), 0.0),
    };
    let task_channels = task_channels(profile);
    let plan = CheckpointPlan {
        episodes,
        profile_name: &profile.name,
        profile_hash: &profile.source_hash,
        task_channels: &task_channels,
        every: job.checkpoint_every.max(1),
        intermediate: job.intermediate,
        last: job.last,
        wall_before_s,
        vision: vision.as_ref(),
    };
    Ok(trainer.run_checkpointed(&plan, cancel, |t, p| {
        on_progress(&PhaseProgress {
            phase: TrainPhase::Rnnpb,
            progress: p,
            trainer: Some(t),
        });
    })?)
}

/// A fresh run, or a warm one from `job.warm` where it fits (else fresh,
/// its `start` saying why not).
fn start_trainer(job: &PolicyTrainJob<'_>, episodes: &[Episode]) -> Trainer {
    let (profile, config) = (job.profile, job.rnnpb.clone());
    match job.warm {
        Some(c) => {
            Trainer::warm_or_fresh(c, &profile.source_hash, episodes, profile.n_state(), config)
        }
        None => Trainer::new(episodes, profile.n_state(), config),
    }
}

/// The autoencoder phase: trained (or resumed, or taken as it is from a
/// checkpoint whose RNNPB has started), as the part every later checkpoint
/// holds (without its optimizer state); `None` when cancelled.
fn train_vision(
    job: &PolicyTrainJob<'_>,
    episodes: &[Episode],
    frames: &[Vec<Frame>],
    cancel: &AtomicBool,
    on_progress: &mut impl FnMut(&PhaseProgress<'_>),
) -> Result<Option<VisionPart>, PolicyTrainError> {
    for (k, e) in episodes.iter().enumerate() {
        let n = frames.get(k).map_or(0, Vec::len);
        if n != e.len() {
            return Err(PolicyTrainError::Frames {
                episode: e.id.clone(),
                frames: n,
                ticks: e.len(),
            });
        }
    }
    let saved = job.resume.and_then(|c| c.vision.as_ref().map(|v| (c, v)));
    if let Some((c, part)) = saved {
        check_episodes(c, episodes)?;
        if c.meta.epochs_done > 0 {
            return Ok(Some(finished(part)));
        }
    }
    let refs: Vec<&Frame> = frames.iter().flatten().collect();
    let mut vt = match saved {
        Some((_, part)) => VisionTrainer::resume(&refs, part)?,
        None => VisionTrainer::new(&refs, job.rnnpb.seed)?,
    };
    let wall_before = saved.map_or(0.0, |(_, p)| p.meta.wall_s);
    let start = Instant::now();
    let wall = |start: &Instant| wall_before + start.elapsed().as_secs_f64();
    let every = job.ae_checkpoint_every.max(1);
    let target = job.ae_epochs;
    let mut save_error = None;
    let done = vt.run(target, cancel, |vt, p| {
        on_progress(&PhaseProgress {
            phase: TrainPhase::Autoencoder,
            progress: p,
            trainer: None,
        });
        if p.epoch.is_multiple_of(every) && p.epoch < p.epochs {
            let ckpt = placeholder(job, episodes, vt.to_part(target, wall(&start), true));
            if let Err(e) = ckpt.save(job.intermediate) {
                save_error = Some(e);
                return false;
            }
        }
        true
    })?;
    if let Some(e) = save_error {
        return Err(e.into());
    }
    Ok(done.then(|| vt.to_part(target, wall(&start), false)))
}

/// The RNNPB part of a checkpoint written while the autoencoder trains.
fn placeholder(job: &PolicyTrainJob<'_>, episodes: &[Episode], vision: VisionPart) -> Checkpoint {
    let profile = job.profile;
    let config = RnnpbConfig::paper(profile.n_state(), profile.n_command(), job.rnnpb.pb_dim);
    let n_x = config.n_x();
    Checkpoint {
        meta: CheckpointMeta {
            format_version: FORMAT_VERSION,
            config: config.clone(),
            profile_name: profile.name.clone(),
            profile_hash: profile.source_hash.clone(),
            normalizer: Normalizer {
                mean: vec![0.0; n_x],
                std: vec![1.0; n_x],
            },
            pb: episodes
                .iter()
                .map(|e| PbEntry::of(e, vec![0.0; config.n_pb], &task_channels(profile)))
                .collect(),
            loss_history: Vec::new(),
            seed: job.rnnpb.seed,
            epochs_done: 0,
            epochs_target: job.rnnpb.epochs,
            wall_s: 0.0,
            input_noise_z: job.rnnpb.input_noise_z,
            precision: job.rnnpb.precision,
        },
        params: Params::init_pytorch(&config, job.rnnpb.seed),
        adam: None,
        vision: Some(vision),
    }
}

/// `part` as a finished run keeps it: no optimizer state.
fn finished(part: &VisionPart) -> VisionPart {
    let mut p = part.clone();
    p.meta.optimizer = None;
    p.moments = None;
    p
}

/// A checkpoint's episodes are these, in this order.
fn check_episodes(c: &Checkpoint, episodes: &[Episode]) -> Result<(), ResumeError> {
    let ids: Vec<&str> = episodes.iter().map(|e| e.id.as_str()).collect();
    let saved: Vec<&str> = c.meta.pb.iter().map(|e| e.episode_id.as_str()).collect();
    if ids != saved {
        return Err(ResumeError::Episodes {
            saved: saved.join(","),
            now: ids.join(","),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests;
