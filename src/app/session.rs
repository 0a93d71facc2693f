//! The station's runtime: it owns the threads (control loop, recorder,
//! trainer, the embedded simulated robot), feeds every event through
//! [`App::update`] and carries out the effects. The TUI and the headless
//! front end both drive a `Session`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime};

use super::capture::{Capture, CaptureFailure};
use super::control::{ControlMsg, ControlThread, LoopTiming, PlayRequest};
use super::event::{Effect, Event, Notice, PStart, PolicyInfo, RecordingNotice, TrainerEvent};
use super::paths;
use super::policy::{start_command, LoadedPolicy};
use super::settings::StationSettingsV1;
use super::state::App;
use super::trainer::{TrainJob, TrainerWorker};
use crate::clock::{Clock, MonotonicClock};
use crate::episode::meta::{self, EpisodeKind, EpisodeMeta, Outcome};
use crate::episode::reading::verify;
use crate::episode::recording::{RecordOptions, Recorder};
use crate::episode::recover::recover_dir;
use crate::episode::store::{EpisodeStore, MetaEdit};
use crate::link::zenoh::robot::ZenohRobotPort;
use crate::link::zenoh::{ZenohLink, ZenohOptions};
use crate::model::pb::{update_offline, Channels};
use crate::profile::RobotProfile;
use crate::sim::node::{run_node, NodeSettings};
use crate::sim::tendon::{body_image, TendonArm};
use crate::wire::topics::robot_topics;

/// Which robot the station talks to.
#[derive(Debug, Clone)]
pub enum RobotChoice {
    /// The profile's simulator on a thread of this process, on a private
    /// loopback Zenoh session (the embedded default).
    Embedded {
        /// Simulated seconds per wall second.
        rate_scale: f64,
        /// Sensor noise seed (`None`: no noise).
        noise_seed: Option<u64>,
    },
    /// A robot on the network.
    Network(ZenohOptions),
}

/// How to open a session.
#[derive(Debug, Clone)]
pub struct SessionConfig {
    /// Robot name (key prefix).
    pub robot: String,
    /// Its profile.
    pub profile: Arc<RobotProfile>,
    /// Data directory (episodes, checkpoints, settings).
    pub data_dir: PathBuf,
    /// The robot.
    pub choice: RobotChoice,
    /// A person at a terminal.
    pub interactive: bool,
    /// Training seed.
    pub seed: u64,
}

/// Why a session could not open.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The link.
    #[error(transparent)]
    Link(#[from] crate::link::LinkError),
    /// The safety filter rejected the profile.
    #[error(transparent)]
    Safety(#[from] crate::link::safety::SafetyError),
    /// The episode directory.
    #[error(transparent)]
    Store(#[from] crate::episode::store::StoreError),
    /// The settings file.
    #[error(transparent)]
    Settings(#[from] super::settings::SettingsError),
    /// Something else, in words.
    #[error("{0}")]
    Other(String),
}

struct EmbeddedSim {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl Drop for EmbeddedSim {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

struct ActiveRecording {
    capture: Capture,
    id: String,
}

/// A running station.
pub struct Session {
    /// The state.
    pub app: App,
    tx: Sender<Event>,
    rx: Receiver<Event>,
    config: SessionConfig,
    store: EpisodeStore,
    zenoh: zenoh::Session,
    control: Option<ControlThread>,
    recording: Option<ActiveRecording>,
    trainer: Option<TrainerWorker>,
    policy: Option<Arc<LoadedPolicy>>,
    settings_path: PathBuf,
    _sim: Option<EmbeddedSim>,
}

fn free_loopback_port() -> Result<u16, SessionError> {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(|e| SessionError::Other(format!("no free loopback port: {e}")))
}

fn start_embedded(
    profile: &RobotProfile,
    robot: &str,
    rate_scale: f64,
    noise_seed: Option<u64>,
) -> Result<(EmbeddedSim, ZenohOptions), SessionError> {
    let params = profile.tendon_params().cloned().ok_or_else(|| {
        SessionError::Other(format!(
            "profile `{}` has no simulator: pass --connect or --zenoh-config to reach the robot",
            profile.name
        ))
    })?;
    let endpoint = format!("tcp/127.0.0.1:{}", free_loopback_port()?);
    let robot_opts = ZenohOptions {
        listen: vec![endpoint.clone()],
        ..ZenohOptions::default()
    };
    let mut port = ZenohRobotPort::open(profile, robot, &robot_opts)?;
    let home = body_image(&params, 0.0, params.f_ref_start_n).to_vec();
    let mut settings = NodeSettings::from_profile(profile, robot, home);
    settings.rate_scale = rate_scale;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let handle = std::thread::Builder::new()
        .name("kata-sim".into())
        .spawn(move || {
            let mut arm = TendonArm::new(params, noise_seed);
            if let Err(e) = run_node(&mut arm, &mut port, &settings, &flag) {
                tracing::error!("embedded simulator stopped: {e}");
            }
        })
        .map_err(|e| SessionError::Other(format!("cannot start the simulator thread: {e}")))?;
    Ok((
        EmbeddedSim {
            stop,
            handle: Some(handle),
        },
        ZenohOptions {
            connect: vec![endpoint],
            ..ZenohOptions::default()
        },
    ))
}

impl Session {
    /// Open the station: start the embedded robot if asked, connect, start
    /// the control thread, recover and list the episodes, load the policy.
    pub fn open(config: SessionConfig) -> Result<Self, SessionError> {
        let profile = config.profile.clone();
        let (sim, options, rate_scale) = match &config.choice {
            RobotChoice::Embedded {
                rate_scale,
                noise_seed,
            } => {
                let (sim, opts) =
                    start_embedded(&profile, &config.robot, *rate_scale, *noise_seed)?;
                (Some(sim), opts, *rate_scale)
            }
            RobotChoice::Network(opts) => (None, opts.clone(), 1.0),
        };
        let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
        let link = ZenohLink::open(&profile, &config.robot, &options, clock.clone())?;
        let zenoh = link.session().clone();
        let (tx, rx) = std::sync::mpsc::channel();
        let timing = LoopTiming {
            period_s: profile.control_period_s() / rate_scale,
            state_timeout_s: (profile.state_timeout_s / rate_scale).max(0.5),
        };
        let control = ControlThread::spawn(Box::new(link), profile.clone(), timing, tx.clone())?;
        let episodes_dir = config.data_dir.join("episodes");
        std::fs::create_dir_all(&episodes_dir).map_err(|e| {
            SessionError::Other(format!("cannot create {}: {e}", episodes_dir.display()))
        })?;
        let settings_path = StationSettingsV1::path(&config.data_dir);
        let settings = StationSettingsV1::load(&settings_path)?;
        let app = App::new(&config.robot, profile, clock, settings, config.interactive);
        let mut session = Self {
            app,
            tx,
            rx,
            store: EpisodeStore::new(&episodes_dir),
            zenoh,
            control: Some(control),
            recording: None,
            trainer: None,
            policy: None,
            settings_path,
            _sim: sim,
            config,
        };
        let report = recover_dir(&episodes_dir)?;
        for r in &report.recovered {
            session.push_notice(Notice::warn(format!(
                "recovered episode {} ({} messages) left by an earlier crash",
                r.id, r.messages
            )));
        }
        session.refresh_episodes();
        session.load_policy();
        Ok(session)
    }

    /// A sender for events from outside (keys, stdin, ticks).
    pub fn sender(&self) -> Sender<Event> {
        self.tx.clone()
    }

    /// The next event, waiting up to `timeout`.
    pub fn next_event(&self, timeout: Duration) -> Option<Event> {
        self.rx.recv_timeout(timeout).ok()
    }

    /// The data directory.
    pub fn data_dir(&self) -> &std::path::Path {
        &self.config.data_dir
    }

    /// The current checkpoint path.
    pub fn checkpoint_path(&self) -> PathBuf {
        self.config
            .data_dir
            .join("checkpoints")
            .join("current.safetensors")
    }

    fn push_notice(&mut self, n: Notice) {
        let _ = self.tx.send(Event::Notice(n));
    }

    /// Feed one event through the app and carry out its effects.
    pub fn handle(&mut self, event: Event) {
        let reload = matches!(event, Event::Trainer(TrainerEvent::Finished { .. }));
        let effects = self.app.update(event);
        for e in effects {
            self.run_effect(e);
        }
        if reload {
            self.load_policy();
        }
    }

    fn refresh_episodes(&mut self) {
        match self.store.list() {
            Ok(list) => {
                let _ = self.tx.send(Event::Episodes(list));
            }
            Err(e) => self.push_notice(Notice::error(e.to_string())),
        }
    }

    fn load_policy(&mut self) {
        let path = self.checkpoint_path();
        if !path.exists() {
            self.policy = None;
            let _ = self.tx.send(Event::Policy(None));
            return;
        }
        match LoadedPolicy::load(&path, &self.config.profile) {
            Ok(p) => {
                let info = PolicyInfo {
                    path: path.clone(),
                    pks: p
                        .pb
                        .iter()
                        .map(|e| (e.episode_id.clone(), e.labels.clone(), e.p.clone()))
                        .collect(),
                    final_loss: p.final_loss,
                };
                self.policy = Some(Arc::new(p));
                let _ = self.tx.send(Event::Policy(Some(info)));
            }
            Err(e) => {
                self.policy = None;
                self.push_notice(Notice::error(format!("the current policy: {e}")));
                let _ = self.tx.send(Event::Policy(None));
            }
        }
    }

    fn control(&self, msg: ControlMsg) {
        if let Some(c) = &self.control {
            c.send(msg);
        }
    }

    fn run_effect(&mut self, effect: Effect) {
        match effect {
            Effect::Control(cmd) => self.control(ControlMsg::Cmd(cmd)),
            Effect::StartRecording {
                labels,
                device,
                policy_run,
            } => self.start_recording(labels, device, policy_run),
            Effect::FinishRecording {
                keep,
                labels,
                outcome,
                notes,
            } => self.finish_recording(keep, labels, outcome, notes),
            Effect::DeleteEpisode(id) => {
                if let Err(e) = self.store.remove(&id) {
                    self.push_notice(Notice::error(e.to_string()));
                }
                self.refresh_episodes();
            }
            Effect::Relabel {
                id,
                set,
                remove,
                outcome,
                notes,
            } => {
                let edit = MetaEdit {
                    set_labels: set,
                    remove_labels: remove,
                    outcome,
                    notes,
                };
                if let Err(e) = self.store.relabel(&id, &edit) {
                    self.push_notice(Notice::error(e.to_string()));
                }
                self.refresh_episodes();
            }
            Effect::VerifyEpisode(id) => {
                let path = self.store.file_path(&id);
                let n = match verify(&path) {
                    Ok(r) if r.ok() => Notice::info(format!("{id}: ok, {} messages", r.messages)),
                    Ok(r) => Notice::error(format!(
                        "{id}: FAILED: {}",
                        r.error.unwrap_or_else(|| "counts differ".into())
                    )),
                    Err(e) => Notice::error(format!("{id}: FAILED: {e}")),
                };
                self.push_notice(n);
            }
            Effect::LoadPreview(id) => {
                let path = self.store.file_path(&id);
                match crate::episode::align::load_episode(&path, &self.config.profile) {
                    Ok(l) => {
                        let _ = self.tx.send(Event::Preview(Box::new(super::event::Preview {
                            id,
                            state: l.episode.state,
                            command: l.episode.command,
                        })));
                    }
                    Err(e) => tracing::debug!("no preview of {id}: {e}"),
                }
            }
            Effect::StartTraining { epochs } => {
                if self.trainer.as_ref().is_some_and(|t| !t.is_finished()) {
                    self.push_notice(Notice::warn("already training"));
                    return;
                }
                let job = TrainJob {
                    episodes: self.store.dir().to_path_buf(),
                    checkpoint: self.checkpoint_path(),
                    epochs,
                    seed: self.config.seed,
                };
                self.trainer = Some(TrainerWorker::spawn(
                    job,
                    self.config.profile.clone(),
                    self.tx.clone(),
                ));
            }
            Effect::CancelTraining => {
                if let Some(t) = &self.trainer {
                    t.cancel();
                }
            }
            Effect::StartPlay {
                p,
                online,
                term_a,
                style,
                ticks,
            } => {
                if let Err(reason) = self.start_play(p, online, term_a, style, ticks) {
                    let _ = self
                        .tx
                        .send(Event::Control(super::event::ControlNotice::Failed {
                            reason,
                        }));
                    self.app.play.running = false;
                    self.app.pending = None;
                }
            }
            Effect::SaveSettings => {
                if let Err(e) = self.app.settings.save(&self.settings_path) {
                    self.push_notice(Notice::warn(e.to_string()));
                }
            }
            Effect::Emit(n) => match n.level {
                super::event::Level::Error => tracing::error!("{}", n.text),
                super::event::Level::Warn => tracing::warn!("{}", n.text),
                super::event::Level::Info => tracing::info!("{}", n.text),
            },
            Effect::Quit => {
                if let Some(c) = self.control.take() {
                    c.stop();
                }
            }
        }
    }

    fn start_play(
        &mut self,
        p: PStart,
        online: bool,
        term_a: bool,
        style: Vec<crate::model::pb::StyleTerm>,
        ticks: Option<usize>,
    ) -> Result<(), String> {
        let policy = self
            .policy
            .clone()
            .ok_or_else(|| "no policy: train one first".to_string())?;
        let p0 = match p {
            PStart::Origin => policy.origin(),
            PStart::Episode(id) => policy.p_of(&id).map_err(|e| e.to_string())?,
            PStart::Values(v) => {
                policy.check_p(&v).map_err(|e| e.to_string())?;
                v
            }
        };
        let start =
            start_command(&self.config.profile, &policy, &self.store).map_err(|e| e.to_string())?;
        let home_ticks = super::state::home_ticks(&self.config.profile);
        let Some(control) = self.control.as_ref().map(ControlThread::sender) else {
            return Err("the control loop has stopped".into());
        };
        // With style terms and no online update, p comes from an offline
        // update over the latest run (or the nearest demonstration), as in
        // the paper's offline experiments; it runs beside the UI.
        let window = if style.is_empty() || online {
            None
        } else {
            self.offline_window()
        };
        let profile = self.config.profile.clone();
        let tx = self.tx.clone();
        let run = move || {
            let mut p0 = p0;
            if let Some(window) = window {
                let mut settings = policy.pb_settings(term_a, style.clone());
                settings.start_candidates = policy.pks();
                let its = update_offline(
                    &policy.engine,
                    &policy.normalizer,
                    &Channels::from_profile(&profile),
                    &window,
                    p0.clone(),
                    &settings,
                    |_| {},
                );
                if let Some(last) = its.last() {
                    p0 = last.p.clone();
                }
                let _ = tx.send(Event::Notice(Notice::info(format!(
                    "offline PB update ({} iterations): p = {:?}",
                    its.len(),
                    p0.iter()
                        .map(|v| (v * 1e3).round() / 1e3)
                        .collect::<Vec<_>>()
                ))));
            }
            let _ = control.send(ControlMsg::Play(Box::new(PlayRequest {
                policy,
                start_command: start,
                p0,
                online,
                term_a,
                style,
                home_ticks,
                ticks,
            })));
        };
        std::thread::Builder::new()
            .name("kata-pb-offline".into())
            .spawn(run)
            .map_err(|e| format!("cannot start the PB update: {e}"))?;
        Ok(())
    }

    /// The data of an offline PB update: the latest policy run, else the
    /// selected (nearest) demonstration, as rows of `x = (s, u)`.
    fn offline_window(&self) -> Option<Vec<Vec<f64>>> {
        let list = self.store.list().ok()?;
        let latest_run = list
            .iter()
            .rev()
            .find(|e| e.meta.kind == EpisodeKind::PolicyRun && e.status != meta::Status::Recording);
        let id = latest_run
            .map(|e| e.id.clone())
            .or_else(|| self.app.preview.as_ref().map(|p| p.id.clone()))?;
        let l =
            crate::episode::align::load_episode(&self.store.file_path(&id), &self.config.profile)
                .ok()?;
        let rows: Vec<Vec<f64>> = (0..l.episode.len()).map(|t| l.episode.x(t)).collect();
        (rows.len() >= 3).then_some(rows)
    }

    fn start_recording(
        &mut self,
        labels: BTreeMap<String, String>,
        device: String,
        policy_run: bool,
    ) {
        if self.recording.is_some() {
            self.push_notice(Notice::warn("already recording"));
            return;
        }
        let now = SystemTime::now();
        let id = if policy_run {
            format!("play-{}", meta::episode_id_at(now))
        } else {
            meta::episode_id_at(now)
        };
        let profile = &self.config.profile;
        let episode_meta = EpisodeMeta {
            labels,
            operator: std::env::var("USER").unwrap_or_default(),
            robot: self.config.robot.clone(),
            robot_profile: profile.name.clone(),
            robot_profile_hash: profile.source_hash.clone(),
            device,
            kind: if policy_run {
                EpisodeKind::PolicyRun
            } else {
                EpisodeKind::Demonstration
            },
        };
        let started = Recorder::create(
            self.store.dir(),
            &id,
            episode_meta,
            RecordOptions::default(),
        )
        .map_err(|e| e.to_string())
        .and_then(|rec| {
            let tx = self.tx.clone();
            Capture::start(
                &self.zenoh,
                &robot_topics(profile, &self.config.robot),
                rec,
                move |s| {
                    let _ = tx.send(Event::Recording(RecordingNotice::Synced {
                        messages: s.messages,
                    }));
                },
            )
            .map_err(|e| e.to_string())
        });
        match started {
            Ok(capture) => {
                self.recording = Some(ActiveRecording {
                    capture,
                    id: id.clone(),
                });
                let _ = self
                    .tx
                    .send(Event::Recording(RecordingNotice::Started { id }));
                self.refresh_episodes();
            }
            Err(reason) => {
                let _ = self
                    .tx
                    .send(Event::Recording(RecordingNotice::Failed { reason }));
            }
        }
    }

    fn finish_recording(
        &mut self,
        keep: bool,
        labels: BTreeMap<String, String>,
        outcome: Outcome,
        notes: String,
    ) {
        let Some(active) = self.recording.take() else {
            return;
        };
        // Let the capture take the last state before it stops.
        std::thread::sleep(Duration::from_millis(20));
        let event = match active.capture.stop() {
            Ok(rec) if keep => match rec.finish(outcome, &notes) {
                Ok(info) => {
                    if !labels.is_empty() {
                        let edit = MetaEdit {
                            set_labels: labels,
                            ..MetaEdit::default()
                        };
                        if let Err(e) = self.store.relabel(&info.id, &edit) {
                            self.push_notice(Notice::error(e.to_string()));
                        }
                    }
                    RecordingNotice::Kept {
                        id: info.id,
                        messages: info.message_count,
                        duration_s: info.duration_s,
                    }
                }
                Err(e) => RecordingNotice::Failed {
                    reason: e.to_string(),
                },
            },
            Ok(rec) => match rec.discard() {
                Ok(()) => RecordingNotice::Discarded { id: active.id },
                Err(e) => RecordingNotice::Failed {
                    reason: e.to_string(),
                },
            },
            Err(failed) => {
                let CaptureFailure { recorder, error } = *failed;
                if let Some(r) = recorder {
                    let _ = r.finish(Outcome::Aborted, "capture failed");
                }
                RecordingNotice::Failed {
                    reason: format!("{}: {error}", active.id),
                }
            }
        };
        let _ = self.tx.send(Event::Recording(event));
        self.refresh_episodes();
    }

    /// Stop everything: keep a recording as aborted, cancel training, stop
    /// the control thread and the embedded robot.
    pub fn shutdown(&mut self) {
        if self.recording.is_some() {
            self.finish_recording(
                true,
                BTreeMap::new(),
                Outcome::Aborted,
                "station closed while recording".into(),
            );
        }
        if let Some(t) = self.trainer.take() {
            t.cancel();
        }
        if let Some(c) = self.control.take() {
            c.stop();
        }
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// The station's data directory for robot `robot`: `--data` or the default.
pub fn data_dir_for(robot: &str, data: Option<&std::path::Path>) -> PathBuf {
    match data {
        Some(d) => d.to_path_buf(),
        None => paths::data_dir(robot),
    }
}
