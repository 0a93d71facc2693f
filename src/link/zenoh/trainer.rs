//! Training on another machine over Zenoh: `kata trainer serve` runs a
//! [`TrainerServer`] that takes training jobs through a queryable, and
//! stations (`kata train --on NAME`, the Train tab with `--trainer NAME`)
//! submit, follow, cancel and collect them through a [`TrainerClient`].
//!
//! A job names its episodes by id and SHA-256. At submission the station
//! serves its episode directory as a store of its own for the time of the
//! query (as a push does, [`super::store`]), and the server pulls the
//! episodes it lacks into its cache, verified by hash. The server trains
//! with the same code as local training, so the same data, settings and
//! seed give the same model. The checkpoint it writes is fetched in ranges
//! and checked against the hashes the server announced before it replaces
//! the station's current policy.
//!
//! Keys, under `kata/trainer/NAME/`: `submit` (payload: JSON
//! [`JobRequestV1`]; answer: [`SubmitReplyV1`]), `jobs` (every job's
//! [`JobStatusV1`]), `job/ID/status`, `job/ID/cancel`, and
//! `job/ID/file/weights|sidecar?offset=N;len=M`. A liveliness token
//! `kata/trainer/NAME` says the server is up. A job that has the same
//! inputs as one the server holds (queued, training or finished) is not
//! trained again: the submission attaches to it, which is how a station
//! that died mid-job sees its job again.

mod server;

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use base64::Engine;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

pub use server::TrainerServer;

use super::store::{self, ask_patiently, AskError, StoreServer, StoreSyncError, CHUNK_BYTES};
use crate::episode::align::is_training_episode;
use crate::episode::store::{EpisodeStore, StoreError};
use crate::link::LinkError;
use crate::model::checkpoint::{sidecar_path, Checkpoint, CheckpointError};
use crate::profile::RobotProfile;

/// The key prefix of every training server.
pub const TRAINER_PREFIX: &str = "kata/trainer";
/// The job format this build writes and reads.
pub const JOB_FORMAT_VERSION: u32 = 1;
/// How long an ordinary query waits for its answer.
const QUERY_TIMEOUT: Duration = Duration::from_secs(10);
/// How long a submission waits: the server pulls the episodes first.
const SUBMIT_TIMEOUT: Duration = Duration::from_secs(600);
/// How often a follower asks for the job's status.
pub const POLL_EVERY: Duration = Duration::from_millis(250);

/// One episode of a job: its id and the hex SHA-256 of its file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct JobEpisodeV1 {
    /// Episode id.
    pub id: String,
    /// Hex SHA-256 of the episode's MCAP file.
    pub sha256: String,
}

/// The training settings of a job (what `kata train`'s flags set).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TrainSettingsV1 {
    /// Upper bound on RNNPB epochs (the plateau rule may stop earlier).
    pub epochs: usize,
    /// Seed of the weight initialisation.
    pub seed: u64,
    /// Dimension of `p`.
    pub pb_dim: usize,
    /// Autoencoder epochs (robots with a camera latent).
    pub ae_epochs: usize,
}

/// A checkpoint to continue from (warm start), carried in the request.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct WarmStartV1 {
    /// The weights file (safetensors), base64.
    pub weights_base64: String,
    /// The JSON sidecar, as text.
    pub sidecar_json: String,
}

/// A training job as a station submits it, format version 1.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct JobRequestV1 {
    /// Always [`JOB_FORMAT_VERSION`].
    pub format_version: u32,
    /// The submitting station's name.
    pub station: String,
    /// The robot (the episodes' namespace).
    pub robot: String,
    /// The robot profile's TOML source.
    pub profile_toml: String,
    /// Where the profile came from (a path or `builtin:NAME`), for errors.
    pub profile_origin: String,
    /// The store name the station serves its episodes under while the
    /// submission is answered.
    pub episodes_store: String,
    /// The training episodes, in the order training takes them.
    pub episodes: Vec<JobEpisodeV1>,
    /// Epochs, seed, `N_p`.
    pub settings: TrainSettingsV1,
    /// The checkpoint to continue from, if any.
    pub warm: Option<WarmStartV1>,
}

impl JobRequestV1 {
    /// Hex SHA-256 of everything that decides the trained model (profile,
    /// episodes, settings, warm start), not of who asks: two submissions
    /// with the same key are the same job.
    pub fn key(&self) -> String {
        let mut h = Sha256::new();
        for part in [
            self.profile_toml.as_bytes(),
            self.robot.as_bytes(),
            &serde_json::to_vec(&(&self.episodes, &self.settings)).unwrap_or_default(),
        ] {
            h.update((part.len() as u64).to_le_bytes());
            h.update(part);
        }
        if let Some(w) = &self.warm {
            h.update(w.weights_base64.as_bytes());
            h.update(w.sidecar_json.as_bytes());
        }
        format!("{:x}", h.finalize())
    }
}

/// Where a job stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobState {
    /// Waiting for the jobs before it.
    Queued,
    /// Training now.
    Training,
    /// Done; its checkpoint can be fetched.
    Finished,
    /// Ended with an error (in `message`).
    Failed,
    /// Cancelled by a station.
    Cancelled,
}

impl JobState {
    /// Whether the job has ended (finished, failed or cancelled).
    pub fn is_over(self) -> bool {
        matches!(
            self,
            JobState::Finished | JobState::Failed | JobState::Cancelled
        )
    }

    /// Its name: `queued`, `training`, ...
    pub fn name(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Training => "training",
            JobState::Finished => "finished",
            JobState::Failed => "failed",
            JobState::Cancelled => "cancelled",
        }
    }
}

/// One file of a finished job's checkpoint.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct JobFileV1 {
    /// Size [bytes].
    pub bytes: u64,
    /// Hex SHA-256.
    pub sha256: String,
}

/// What a finished job produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobResultV1 {
    /// The weights file (safetensors).
    pub weights: JobFileV1,
    /// Its JSON sidecar.
    pub sidecar: JobFileV1,
    /// RNNPB epochs trained.
    pub epochs_done: usize,
    /// The kept (best) epoch's loss, when finite.
    pub best_loss: Option<f64>,
    /// The kept epoch (1-based).
    pub best_epoch: usize,
    /// Training wall time on the server [s].
    pub wall_s: f64,
    /// How the run started (from scratch, warm, and why).
    pub start: String,
}

/// A job's status, format version 1: what `job/ID/status` answers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobStatusV1 {
    /// Always [`JOB_FORMAT_VERSION`].
    pub format_version: u32,
    /// Job id, unique on its server.
    pub id: String,
    /// The server's name.
    pub server: String,
    /// The station that submitted it first.
    pub station: String,
    /// The robot.
    pub robot: String,
    /// Where it stands.
    pub state: JobState,
    /// Jobs to run before it (0 while training or when over).
    pub queue_position: usize,
    /// Training episodes.
    pub episodes: usize,
    /// Of those, how many the server pulled at submission (the rest it had).
    pub fetched: usize,
    /// The training phase (`autoencoder`, `rnnpb`), once training.
    pub phase: Option<String>,
    /// Epochs done in that phase.
    pub epoch: usize,
    /// Epochs of that phase (the upper bound).
    pub epochs: usize,
    /// The last epoch's loss, when finite.
    pub loss: Option<f64>,
    /// Wall time of the phase so far [s].
    pub elapsed_s: f64,
    /// Estimated wall time left in the phase [s].
    pub eta_s: Option<f64>,
    /// Every episode's current `p_k` (RNNPB phase).
    pub pks: Vec<Vec<f64>>,
    /// The checkpoint, once finished.
    pub result: Option<JobResultV1>,
    /// Why it failed, or a note.
    pub message: String,
}

/// The answer to a submission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubmitReplyV1 {
    /// The job's status.
    pub status: JobStatusV1,
    /// False when the server already held this job (queued, training or
    /// finished) and the submission attached to it.
    pub created: bool,
}

/// Why remote training failed.
#[derive(Debug, thiserror::Error)]
pub enum RemoteTrainError {
    /// Zenoh could not be set up or a query could not be sent.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// Serving or hashing the episodes failed.
    #[error(transparent)]
    Store(#[from] StoreSyncError),
    /// The episode directory could not be read.
    #[error(transparent)]
    Episodes(#[from] StoreError),
    /// The checkpoint could not be read or written.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// A local file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// No server of that name answered.
    #[error("no training server `{0}` answered in {1:.1?} (is `kata trainer serve --name {0}` running and reachable?)")]
    NoAnswer(String, Duration),
    /// The server answered with an error.
    #[error("training server `{server}`: {message}")]
    Remote {
        /// The server.
        server: String,
        /// Its message.
        message: String,
    },
    /// A fetched checkpoint file's hash is not the one the server announced.
    #[error("job {job}: the fetched {file} has SHA-256 {got}, the server announced {expected}; nothing was replaced")]
    Hash {
        /// Job id.
        job: String,
        /// `weights` or `sidecar`.
        file: String,
        /// What the server announced.
        expected: String,
        /// What arrived.
        got: String,
    },
    /// The directory has no recorded training episodes.
    #[error("{0}: no recorded (MCAP) training episodes to send; record some with `kata record` (CSV episodes train only locally)")]
    NoEpisodes(PathBuf),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RemoteTrainError + '_ {
    move |source| RemoteTrainError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The job that trains on the training episodes of `dir` (in the order
/// local training takes them) with `settings`, continuing from the
/// checkpoint at `warm` when one is there (its sidecar exists).
pub fn request_for(
    profile: &RobotProfile,
    robot: &str,
    station: &str,
    dir: &Path,
    settings: TrainSettingsV1,
    warm: Option<&Path>,
) -> Result<JobRequestV1, RemoteTrainError> {
    let local = EpisodeStore::new(dir);
    let mut episodes = Vec::new();
    for info in local.list()? {
        if is_training_episode(&info) {
            let sha256 = store::file_sha256(&local.file_path(&info.id))?;
            episodes.push(JobEpisodeV1 {
                id: info.id,
                sha256,
            });
        }
    }
    if episodes.is_empty() {
        return Err(RemoteTrainError::NoEpisodes(dir.to_path_buf()));
    }
    let warm = match warm.filter(|p| sidecar_path(p).exists()) {
        Some(path) => {
            let weights = fs::read(path).map_err(io(path))?;
            let side = sidecar_path(path);
            let sidecar_json = fs::read_to_string(&side).map_err(io(&side))?;
            Some(WarmStartV1 {
                weights_base64: base64::engine::general_purpose::STANDARD.encode(weights),
                sidecar_json,
            })
        }
        None => None,
    };
    Ok(JobRequestV1 {
        format_version: JOB_FORMAT_VERSION,
        station: station.to_string(),
        robot: robot.to_string(),
        profile_toml: profile.source_toml.clone(),
        profile_origin: profile.origin.display().to_string(),
        episodes_store: format!("trainjob-{station}-{}", std::process::id()),
        episodes,
        settings,
        warm,
    })
}

/// What a remote run reports as it goes ([`TrainerClient::train`]).
#[derive(Debug, Clone, Copy)]
pub enum JobNews<'a> {
    /// The server took the job, or attached the submission to the same one.
    Submitted(&'a SubmitReplyV1),
    /// The job's status, a few times a second.
    Status(&'a JobStatusV1),
}

/// How a remote run ended: the job's last status and, when it finished,
/// its verified checkpoint (written where [`TrainerClient::train`] was
/// told).
#[derive(Debug)]
pub struct RemoteRun {
    /// The last status (finished, failed or cancelled).
    pub status: JobStatusV1,
    /// The checkpoint, when the job finished.
    pub checkpoint: Option<Checkpoint>,
}

/// A station's handle on training server `server`.
pub struct TrainerClient<'a> {
    session: &'a zenoh::Session,
    server: String,
}

impl<'a> TrainerClient<'a> {
    /// The server called `server`, reached through `session`.
    pub fn new(session: &'a zenoh::Session, server: &str) -> Self {
        Self {
            session,
            server: server.to_string(),
        }
    }

    /// The server's name.
    pub fn server(&self) -> &str {
        &self.server
    }

    /// Ask `path` under the server's keys ([`ask_patiently`]: a session
    /// just opened is still connecting).
    fn ask_raw(
        &self,
        path: &str,
        payload: Option<Vec<u8>>,
        timeout: Duration,
    ) -> Result<Vec<u8>, RemoteTrainError> {
        let selector = format!("{TRAINER_PREFIX}/{}/{path}", self.server);
        let start = Instant::now();
        ask_patiently(self.session, &selector, payload, timeout).map_err(|e| match e {
            AskError::NoAnswer => RemoteTrainError::NoAnswer(self.server.clone(), start.elapsed()),
            AskError::Setup(m) => LinkError::Setup(m).into(),
            AskError::Remote(message) => RemoteTrainError::Remote {
                server: self.server.clone(),
                message,
            },
        })
    }

    fn ask_json<T: DeserializeOwned>(
        &self,
        path: &str,
        payload: Option<Vec<u8>>,
        timeout: Duration,
    ) -> Result<T, RemoteTrainError> {
        let bytes = self.ask_raw(path, payload, timeout)?;
        serde_json::from_slice(&bytes).map_err(|e| RemoteTrainError::Remote {
            server: self.server.clone(),
            message: format!("an answer to `{path}` kata cannot read: {e}"),
        })
    }

    /// Submit `request`, serving the episode directory `dir` as
    /// `request.episodes_store` until the server has pulled what it lacks.
    pub fn submit(
        &self,
        request: &JobRequestV1,
        dir: &Path,
    ) -> Result<SubmitReplyV1, RemoteTrainError> {
        let _served = StoreServer::start(self.session, &request.episodes_store, dir)?;
        let payload = serde_json::to_vec(request).map_err(|e| RemoteTrainError::Remote {
            server: self.server.clone(),
            message: format!("cannot encode the job: {e}"),
        })?;
        self.ask_json("submit", Some(payload), SUBMIT_TIMEOUT)
    }

    /// Job `job`'s status now.
    pub fn status(&self, job: &str) -> Result<JobStatusV1, RemoteTrainError> {
        self.ask_json(&format!("job/{job}/status"), None, QUERY_TIMEOUT)
    }

    /// Every job the server holds, oldest first.
    pub fn jobs(&self) -> Result<Vec<JobStatusV1>, RemoteTrainError> {
        self.ask_json("jobs", None, QUERY_TIMEOUT)
    }

    /// Cancel job `job` (queued: at once; training: after its epoch).
    pub fn cancel(&self, job: &str) -> Result<JobStatusV1, RemoteTrainError> {
        self.ask_json(&format!("job/{job}/cancel"), None, QUERY_TIMEOUT)
    }

    /// Follow job `job` until it is over, calling `on_status` with every
    /// status asked for; when `cancel` is set, the job is cancelled (once)
    /// and followed to its end. Returns the last status.
    pub fn follow(
        &self,
        job: &str,
        cancel: &AtomicBool,
        on_status: &mut dyn FnMut(&JobStatusV1),
    ) -> Result<JobStatusV1, RemoteTrainError> {
        let mut cancelled = false;
        loop {
            if cancel.load(Ordering::Relaxed) && !cancelled {
                cancelled = true;
                let status = self.cancel(job)?;
                on_status(&status);
                if status.state.is_over() {
                    return Ok(status);
                }
            }
            let status = self.status(job)?;
            on_status(&status);
            if status.state.is_over() {
                return Ok(status);
            }
            std::thread::sleep(POLL_EVERY);
        }
    }

    /// The whole remote run: submit `request` (serving `dir`), follow the
    /// job to its end (cancelling it once `cancel` is set), and, when it
    /// finished, fetch and verify its checkpoint into `out`. `on` hears of
    /// the submission and of every status.
    pub fn train(
        &self,
        request: &JobRequestV1,
        dir: &Path,
        out: &Path,
        cancel: &AtomicBool,
        on: &mut dyn FnMut(JobNews<'_>),
    ) -> Result<RemoteRun, RemoteTrainError> {
        let reply = self.submit(request, dir)?;
        on(JobNews::Submitted(&reply));
        let status = self.follow(&reply.status.id, cancel, &mut |s| on(JobNews::Status(s)))?;
        let checkpoint = match status.state {
            JobState::Finished => Some(self.fetch_checkpoint(&status, out)?),
            _ => None,
        };
        Ok(RemoteRun { status, checkpoint })
    }

    /// Fetch finished job `status`'s checkpoint, check both files against
    /// the announced hashes and the weights against their sidecar, and
    /// write it to `out` (atomically; a failed fetch replaces nothing).
    pub fn fetch_checkpoint(
        &self,
        status: &JobStatusV1,
        out: &Path,
    ) -> Result<Checkpoint, RemoteTrainError> {
        let result = status
            .result
            .as_ref()
            .ok_or_else(|| RemoteTrainError::Remote {
                server: self.server.clone(),
                message: format!("job {} is {}, not finished", status.id, status.state.name()),
            })?;
        let dir = out
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        fs::create_dir_all(dir).map_err(io(dir))?;
        let staged = dir.join(format!(".remote-{}.safetensors", status.id));
        let fetched = (|| {
            for (file, want, path) in [
                ("weights", &result.weights, staged.clone()),
                ("sidecar", &result.sidecar, sidecar_path(&staged)),
            ] {
                let bytes = self.fetch_file(&status.id, file, want.bytes)?;
                let got = format!("{:x}", Sha256::digest(&bytes));
                if got != want.sha256 {
                    return Err(RemoteTrainError::Hash {
                        job: status.id.clone(),
                        file: file.to_string(),
                        expected: want.sha256.clone(),
                        got,
                    });
                }
                fs::write(&path, &bytes).map_err(io(&path))?;
            }
            let ckpt = Checkpoint::load(&staged)?;
            ckpt.save(out)?;
            Ok(ckpt)
        })();
        let _ = fs::remove_file(&staged);
        let _ = fs::remove_file(sidecar_path(&staged));
        fetched
    }

    /// The `size` bytes of one checkpoint file of job `job`, in ranges.
    fn fetch_file(&self, job: &str, file: &str, size: u64) -> Result<Vec<u8>, RemoteTrainError> {
        let mut bytes = Vec::with_capacity(size as usize);
        while (bytes.len() as u64) < size {
            let offset = bytes.len() as u64;
            let len = CHUNK_BYTES.min(size - offset);
            let chunk = self.ask_raw(
                &format!("job/{job}/file/{file}?offset={offset};len={len}"),
                None,
                QUERY_TIMEOUT,
            )?;
            if chunk.is_empty() {
                return Err(RemoteTrainError::Remote {
                    server: self.server.clone(),
                    message: format!("job {job}: no bytes of its {file} at {offset} of {size}"),
                });
            }
            bytes.extend_from_slice(&chunk);
        }
        Ok(bytes)
    }
}

#[cfg(test)]
mod tests;
