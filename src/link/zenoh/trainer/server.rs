//! The training server's side: the queryable that takes jobs, the queue,
//! and the worker thread that trains them one at a time with the same code
//! as `kata train`.
//!
//! On disk, under the server's directory: `episodes/` (every episode any
//! job brought, an episode directory with its index) and `jobs/ID/`
//! (`request.json`, `status.json` rewritten at every change of state, the
//! intermediate `training.safetensors`, the final `policy.safetensors` and
//! the warm start's checkpoint, if any).

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use base64::Engine;
use zenoh::Wait;

use super::{
    JobFileV1, JobRequestV1, JobResultV1, JobState, JobStatusV1, SubmitReplyV1, JOB_FORMAT_VERSION,
    TRAINER_PREFIX,
};
use crate::episode::align::load_listed;
use crate::episode::meta::validate_id;
use crate::link::zenoh::store::{self, read_file_range, serve_queries, Selection, CHUNK_BYTES};
use crate::link::LinkError;
use crate::model::checkpoint::{sidecar_path, Checkpoint};
use crate::model::policy_train::{
    every, train_policy, PhaseProgress, PolicyTrainJob, DEFAULT_AE_CHECKPOINT_EVERY,
};
use crate::model::train::{TrainConfig, TrainOutcome};
use crate::profile::RobotProfile;

/// RNNPB epochs between a job's intermediate checkpoints.
const CHECKPOINT_EVERY: usize = 500;
/// Shortest time between two updates of a training job's status.
const PROGRESS_EVERY: Duration = Duration::from_millis(200);

/// One job the server holds.
struct Job {
    key: String,
    request: JobRequestV1,
    status: JobStatusV1,
    cancel: Arc<AtomicBool>,
}

/// What the queryable and the worker share.
struct Shared {
    name: String,
    dir: PathBuf,
    jobs: Mutex<Vec<Job>>,
    wake: Condvar,
    stop: AtomicBool,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Vec<Job>> {
        self.jobs.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn job_dir(&self, id: &str) -> PathBuf {
        self.dir.join("jobs").join(id)
    }

    fn episodes_dir(&self) -> PathBuf {
        self.dir.join("episodes")
    }

    /// Change job `id`'s status with `f`; on a change of state, number the
    /// queue again and write the job's `status.json`.
    fn update(&self, id: &str, f: impl FnOnce(&mut JobStatusV1)) {
        let mut jobs = self.lock();
        let Some(job) = jobs.iter_mut().find(|j| j.status.id == id) else {
            return;
        };
        let before = job.status.state;
        f(&mut job.status);
        if job.status.state != before {
            let status = job.status.clone();
            renumber(&mut jobs);
            drop(jobs);
            self.write_status(&status);
        }
    }

    fn write_status(&self, status: &JobStatusV1) {
        let path = self.job_dir(&status.id).join("status.json");
        match serde_json::to_vec_pretty(status) {
            Ok(json) => {
                if let Err(e) = crate::durable::write_atomic(&path, &json) {
                    tracing::warn!("trainer {}: {e}", self.name);
                }
            }
            Err(e) => tracing::warn!("trainer {}: cannot encode a status: {e}", self.name),
        }
    }
}

/// The queue positions: 1, 2, ... for the queued jobs in submission order.
fn renumber(jobs: &mut [Job]) {
    let mut n = 0;
    for j in jobs.iter_mut() {
        j.status.queue_position = if j.status.state == JobState::Queued {
            n += 1;
            n
        } else {
            0
        };
    }
}

/// A training server until dropped: its queryable, its liveliness token
/// and its worker. Dropping it cancels the job in training.
pub struct TrainerServer {
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
}

impl TrainerServer {
    /// Serve as training server `name` on `session`, keeping episodes and
    /// jobs under `dir`.
    pub fn start(
        session: &zenoh::Session,
        name: &str,
        dir: &Path,
    ) -> Result<TrainerServer, LinkError> {
        validate_id(name).map_err(|e| LinkError::Setup(format!("trainer name `{name}`: {e}")))?;
        fs::create_dir_all(dir.join("jobs"))
            .map_err(|e| LinkError::Setup(format!("cannot create {}: {e}", dir.display())))?;
        let jobs = load_jobs(name, dir);
        let shared = Arc::new(Shared {
            name: name.to_string(),
            dir: dir.to_path_buf(),
            jobs: Mutex::new(jobs),
            wake: Condvar::new(),
            stop: AtomicBool::new(false),
        });
        let (s1, s2, s3, answering) = (
            shared.clone(),
            shared.clone(),
            shared.clone(),
            session.clone(),
        );
        let answers = serve_queries(
            session,
            TRAINER_PREFIX,
            name,
            move || s1.stop.load(Ordering::Relaxed),
            move |query| answer(&answering, &s2, query),
        )?;
        let worker = std::thread::Builder::new()
            .name(format!("trainer-{name}-worker"))
            .spawn(move || work(&s3))
            .map_err(|e| LinkError::Setup(format!("cannot start the worker thread: {e}")))?;
        Ok(TrainerServer {
            shared,
            threads: vec![answers, worker],
        })
    }
}

impl Drop for TrainerServer {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        for job in self.shared.lock().iter() {
            job.cancel.store(true, Ordering::Relaxed);
        }
        self.shared.wake.notify_all();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// The number a job id begins with (`12-ab34cd56`: 12).
fn job_number(id: &str) -> Option<usize> {
    id.split('-').next()?.parse().ok()
}

/// The jobs an earlier run of the server left under `dir/jobs`, oldest
/// first: finished, failed and cancelled ones as they ended, the queued and
/// training ones queued again (from scratch), so that a restart loses
/// nothing a station asked for. A job whose files cannot be read is left
/// alone, with a warning.
fn load_jobs(name: &str, dir: &Path) -> Vec<Job> {
    let mut jobs = Vec::new();
    let Ok(entries) = fs::read_dir(dir.join("jobs")) else {
        return jobs;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let read = |file: &str| -> Result<Vec<u8>, String> {
            fs::read(path.join(file)).map_err(|e| format!("{}: {e}", path.join(file).display()))
        };
        let loaded = read("request.json").and_then(|r| {
            let request: JobRequestV1 = serde_json::from_slice(&r)
                .map_err(|e| format!("{}/request.json: {e}", path.display()))?;
            let status: JobStatusV1 = serde_json::from_slice(&read("status.json")?)
                .map_err(|e| format!("{}/status.json: {e}", path.display()))?;
            Ok((request, status))
        });
        let (request, mut status) = match loaded {
            Ok(job) => job,
            Err(e) => {
                tracing::warn!("trainer {name}: a job left as it is: {e}");
                continue;
            }
        };
        status.server = name.to_string();
        if !status.state.is_over() {
            status.state = JobState::Queued;
            status.phase = None;
            status.epoch = 0;
            status.loss = None;
            status.eta_s = None;
            status.message = "queued again after the server restarted".into();
        }
        jobs.push(Job {
            key: request.key(),
            request,
            status,
            cancel: Arc::new(AtomicBool::new(false)),
        });
    }
    jobs.sort_by_key(|j| job_number(&j.status.id));
    renumber(&mut jobs);
    jobs
}

/// Answer one query.
fn answer(session: &zenoh::Session, shared: &Shared, query: &zenoh::query::Query) {
    let key = query.key_expr().as_str().to_string();
    let rest = key
        .strip_prefix(&format!("{TRAINER_PREFIX}/{}/", shared.name))
        .unwrap_or("");
    let result: Result<Vec<u8>, String> = match rest.split('/').collect::<Vec<_>>()[..] {
        ["submit"] => {
            let payload = query
                .payload()
                .map(|p| p.to_bytes().into_owned())
                .unwrap_or_default();
            submit(session, shared, &payload).and_then(|r| to_json(&r))
        }
        ["jobs"] => {
            let all: Vec<JobStatusV1> = shared.lock().iter().map(|j| j.status.clone()).collect();
            to_json(&all)
        }
        ["job", id, "status"] => {
            with_job(shared, id, |j| j.status.clone()).and_then(|s| to_json(&s))
        }
        ["job", id, "cancel"] => cancel(shared, id).and_then(|s| to_json(&s)),
        ["job", id, "file", file] => {
            let params = query.parameters();
            let num = |k: &str| params.get(k).and_then(|v| v.parse::<u64>().ok());
            match (num("offset"), num("len")) {
                (Some(offset), Some(len)) => checkpoint_file(shared, id, file)
                    .and_then(|path| read_file_range(&path, offset, len.min(CHUNK_BYTES))),
                _ => Err("a file query needs offset and len".into()),
            }
        }
        _ => Err(format!("unknown request `{rest}`")),
    };
    let sent = match result {
        Ok(bytes) => query.reply(query.key_expr().clone(), bytes).wait(),
        Err(message) => query.reply_err(message).wait(),
    };
    if let Err(e) = sent {
        tracing::warn!("trainer {}: cannot answer `{key}`: {e}", shared.name);
    }
}

/// `v` as JSON, for an answer.
fn to_json<T: serde::Serialize>(v: &T) -> Result<Vec<u8>, String> {
    serde_json::to_vec(v).map_err(|e| e.to_string())
}

fn with_job<T>(shared: &Shared, id: &str, f: impl FnOnce(&Job) -> T) -> Result<T, String> {
    shared
        .lock()
        .iter()
        .find(|j| j.status.id == id)
        .map(f)
        .ok_or_else(|| format!("no job `{id}` on trainer `{}`", shared.name))
}

fn cancel(shared: &Shared, id: &str) -> Result<JobStatusV1, String> {
    let state = with_job(shared, id, |j| {
        j.cancel.store(true, Ordering::Relaxed);
        j.status.state
    })?;
    if state == JobState::Queued {
        shared.update(id, |s| {
            s.state = JobState::Cancelled;
            s.message = "cancelled before it started".into();
        });
    }
    with_job(shared, id, |j| j.status.clone())
}

/// The path of finished job `id`'s checkpoint file `file` (`weights`,
/// `sidecar`).
fn checkpoint_file(shared: &Shared, id: &str, file: &str) -> Result<PathBuf, String> {
    let state = with_job(shared, id, |j| j.status.state)?;
    if state != JobState::Finished {
        return Err(format!("job {id} is {}, not finished", state.name()));
    }
    let weights = shared.job_dir(id).join("policy.safetensors");
    match file {
        "weights" => Ok(weights),
        "sidecar" => Ok(sidecar_path(&weights)),
        other => Err(format!("no checkpoint file `{other}` (weights, sidecar)")),
    }
}

/// Take a submission: attach to the same job if the server holds it, else
/// pull the episodes it lacks, check the request, and queue it.
fn submit(
    session: &zenoh::Session,
    shared: &Shared,
    payload: &[u8],
) -> Result<SubmitReplyV1, String> {
    let request: JobRequestV1 =
        serde_json::from_slice(payload).map_err(|e| format!("a job kata cannot read: {e}"))?;
    if request.format_version != JOB_FORMAT_VERSION {
        return Err(format!(
            "job format_version {} (this server reads {JOB_FORMAT_VERSION})",
            request.format_version
        ));
    }
    let key = request.key();
    {
        let jobs = shared.lock();
        if let Some(j) = jobs.iter().rev().find(|j| {
            j.key == key && !matches!(j.status.state, JobState::Failed | JobState::Cancelled)
        }) {
            return Ok(SubmitReplyV1 {
                status: j.status.clone(),
                created: false,
            });
        }
    }
    let id = {
        let n = shared
            .lock()
            .iter()
            .filter_map(|j| job_number(&j.status.id))
            .max();
        format!("{}-{}", n.unwrap_or(0) + 1, &key[..8])
    };
    let profile = job_profile(&id, &request)?;
    if request.settings.epochs == 0 {
        return Err("settings.epochs: must be at least 1".into());
    }
    validate_id(&request.episodes_store)
        .map_err(|err| format!("episodes_store: `{}`: {err}", request.episodes_store))?;
    for e in &request.episodes {
        validate_id(&e.id).map_err(|err| format!("episodes: `{}`: {err}", e.id))?;
    }
    let fetched = fetch_episodes(session, shared, &request)?;
    let dir = shared.job_dir(&id);
    fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    if let Some(w) = &request.warm {
        let weights = base64::engine::general_purpose::STANDARD
            .decode(&w.weights_base64)
            .map_err(|e| format!("warm.weights_base64: {e}"))?;
        let path = dir.join("warm.safetensors");
        let write = |p: &Path, bytes: &[u8]| {
            crate::durable::write_atomic(p, bytes).map_err(|e| e.to_string())
        };
        write(&path, &weights)?;
        write(&sidecar_path(&path), w.sidecar_json.as_bytes())?;
        Checkpoint::load(&path).map_err(|e| format!("warm start: {e}"))?;
    }
    let request_json = serde_json::to_vec_pretty(&request).map_err(|e| e.to_string())?;
    crate::durable::write_atomic(&dir.join("request.json"), &request_json)
        .map_err(|e| e.to_string())?;
    let status = JobStatusV1 {
        format_version: JOB_FORMAT_VERSION,
        id: id.clone(),
        server: shared.name.clone(),
        station: request.station.clone(),
        robot: request.robot.clone(),
        state: JobState::Queued,
        queue_position: 0,
        episodes: request.episodes.len(),
        fetched,
        phase: None,
        epoch: 0,
        epochs: request.settings.epochs,
        loss: None,
        elapsed_s: 0.0,
        eta_s: None,
        pks: Vec::new(),
        result: None,
        message: String::new(),
    };
    tracing::info!(
        "trainer {}: job {id} from {} ({} episodes, {fetched} pulled) for {}",
        shared.name,
        request.station,
        request.episodes.len(),
        profile.name
    );
    let status = {
        let mut jobs = shared.lock();
        jobs.push(Job {
            key,
            request,
            status,
            cancel: Arc::new(AtomicBool::new(false)),
        });
        renumber(&mut jobs);
        jobs.last().map(|j| j.status.clone())
    };
    let status = status.ok_or("the job vanished")?;
    shared.write_status(&status);
    shared.wake.notify_all();
    Ok(SubmitReplyV1 {
        status,
        created: true,
    })
}

/// Job `id`'s robot profile, from the TOML text the request carries; the
/// error names the job and where the profile came from.
fn job_profile(id: &str, request: &JobRequestV1) -> Result<RobotProfile, String> {
    RobotProfile::from_toml_str(
        &request.profile_toml,
        Path::new(&format!("job {id}: {}", request.profile_origin)),
    )
    .map_err(|e| e.to_string())
}

/// Pull the request's episodes the cache lacks from the station's store and
/// check that every one has the hash the request names. Returns how many
/// were pulled.
fn fetch_episodes(
    session: &zenoh::Session,
    shared: &Shared,
    request: &JobRequestV1,
) -> Result<usize, String> {
    let cache = shared.episodes_dir();
    let select = Selection {
        ids: request.episodes.iter().map(|e| e.id.clone()).collect(),
        labels: BTreeMap::new(),
    };
    let report = store::pull(
        session,
        &request.episodes_store,
        &cache,
        &select,
        &mut |_, _| {},
    )
    .map_err(|e| format!("fetching the episodes: {e}"))?;
    if !report.is_clean() {
        return Err(format!(
            "fetching the episodes: {}",
            report.describe("pulled", &request.episodes_store)
        ));
    }
    let local = crate::episode::store::EpisodeStore::new(&cache);
    for e in &request.episodes {
        let sha = store::file_sha256(&local.file_path(&e.id)).map_err(|err| err.to_string())?;
        if sha != e.sha256 {
            return Err(format!(
                "episodes: `{}` has SHA-256 {sha} here, the job names {}",
                e.id, e.sha256
            ));
        }
    }
    Ok(report.copied.len())
}

/// The worker: train the oldest queued job, one at a time, until stopped.
fn work(shared: &Shared) {
    loop {
        let next = {
            let mut jobs = shared.lock();
            loop {
                if shared.stop.load(Ordering::Relaxed) {
                    return;
                }
                if let Some(j) = jobs.iter().find(|j| j.status.state == JobState::Queued) {
                    break (j.status.id.clone(), j.request.clone(), j.cancel.clone());
                }
                jobs = shared
                    .wake
                    .wait_timeout(jobs, Duration::from_millis(500))
                    .map(|(g, _)| g)
                    .unwrap_or_else(|p| p.into_inner().0);
            }
        };
        let (id, request, cancel) = next;
        shared.update(&id, |s| s.state = JobState::Training);
        let ended = run(shared, &id, &request, &cancel);
        shared.update(&id, |s| match ended {
            Ok(Some(result)) => {
                s.state = JobState::Finished;
                s.result = Some(result);
            }
            Ok(None) => {
                s.state = JobState::Cancelled;
                s.message = "cancelled while training".into();
            }
            Err(message) => {
                s.state = JobState::Failed;
                s.message = message;
            }
        });
        tracing::info!("trainer {}: job {id} ended", shared.name);
    }
}

/// Train job `id`: its episodes from the cache, in the request's order,
/// with the same code as `kata train`.
fn run(
    shared: &Shared,
    id: &str,
    request: &JobRequestV1,
    cancel: &AtomicBool,
) -> Result<Option<JobResultV1>, String> {
    let dir = shared.job_dir(id);
    let profile = job_profile(id, request)?;
    let ids: Vec<String> = request.episodes.iter().map(|e| e.id.clone()).collect();
    let loaded = load_listed(&shared.episodes_dir(), &profile, &ids).map_err(|e| e.to_string())?;
    let (mut episodes, frames): (Vec<_>, Vec<_>) =
        loaded.into_iter().map(|l| (l.episode, l.frames)).unzip();
    let warm = match &request.warm {
        Some(_) => {
            Some(Checkpoint::load(&dir.join("warm.safetensors")).map_err(|e| e.to_string())?)
        }
        None => None,
    };
    let config = TrainConfig {
        epochs: request.settings.epochs,
        seed: request.settings.seed,
        pb_dim: request.settings.pb_dim,
        ..TrainConfig::default()
    };
    let last = dir.join("policy.safetensors");
    let intermediate = dir.join("training.safetensors");
    let job = PolicyTrainJob {
        profile: &profile,
        rnnpb: &config,
        ae_epochs: request.settings.ae_epochs,
        checkpoint_every: CHECKPOINT_EVERY,
        ae_checkpoint_every: DEFAULT_AE_CHECKPOINT_EVERY,
        intermediate: &intermediate,
        last: &last,
        resume: None,
        warm: warm.as_ref(),
    };
    let outcome = train_policy(
        &job,
        &mut episodes,
        &frames,
        cancel,
        every(PROGRESS_EVERY, |pp: &PhaseProgress<'_>| {
            let p = pp.progress;
            let pks = pp
                .trainer
                .map(crate::model::train::Trainer::pks)
                .unwrap_or_default();
            shared.update(id, |s| {
                s.phase = Some(pp.phase.name().to_string());
                s.epoch = p.epoch;
                s.epochs = p.epochs;
                s.loss = p.loss.is_finite().then_some(p.loss);
                s.elapsed_s = p.elapsed_s;
                s.eta_s = p.eta_s.is_finite().then_some(p.eta_s);
                if !pks.is_empty() {
                    s.pks = pks;
                }
            });
        }),
    )
    .map_err(|e| e.to_string())?;
    let (checkpoint, wall_s, start) = match outcome {
        TrainOutcome::Cancelled => return Ok(None),
        TrainOutcome::Finished {
            checkpoint,
            wall_s,
            start,
        } => (checkpoint, wall_s, start),
    };
    let file = |path: &Path| -> Result<JobFileV1, String> {
        Ok(JobFileV1 {
            bytes: fs::metadata(path)
                .map_err(|e| format!("{}: {e}", path.display()))?
                .len(),
            sha256: store::file_sha256(path).map_err(|e| e.to_string())?,
        })
    };
    let (best_loss, best_epoch) = checkpoint.meta.best_loss().unwrap_or((f64::NAN, 0));
    Ok(Some(JobResultV1 {
        weights: file(&last)?,
        sidecar: file(&sidecar_path(&last))?,
        epochs_done: checkpoint.meta.epochs_done,
        best_loss: best_loss.is_finite().then_some(best_loss),
        best_epoch,
        wall_s,
        start: start.to_string(),
    }))
}
