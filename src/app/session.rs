//! The station's runtime: it owns the threads (control loop, the disk
//! worker, the trainer, the embedded simulated robot), feeds every event
//! through [`App::update`] and carries out the effects. The TUI and the
//! headless front end both drive a `Session`. Play runs are prepared on
//! their own short-lived thread (`session/play.rs`).

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, Sender};
use std::sync::Arc;
use std::time::{Duration, SystemTime};

use super::control::{ControlMsg, ControlThread};
use super::event::{ControlCmd, Effect, Event, Level, Notice, TrainerEvent};
use super::jobs::{policy_info, Job, Worker, WorkerContext};
use super::paths;
use super::policy::LoadedPolicy;
use super::settings::StationSettingsV2;
use super::state::{App, StationSpec};
use super::take::Ending;
use super::trainer::{RemoteTrainer, TrainJob, TrainerWorker};
use crate::clock::{Clock, MonotonicClock};
use crate::episode::meta::{self, EpisodeKind, EpisodeMeta, Outcome};
use crate::episode::recover::recover_dir;
use crate::episode::store::{EpisodeStore, MetaEdit};
use crate::link::zenoh::pose::ZenohPoseSource;
use crate::link::zenoh::{Role, ZenohLink, ZenohOptions};
use crate::robots::Robot;
use crate::sim::embedded::EmbeddedSim;
use crate::sim::node::NodeSettings;
use crate::teleop::tracker::replay::PoseReplay;
use crate::teleop::tracker::{Calibration, PoseSource, TrackedHandKind, TrackerAction};
use crate::wire::msg::PoseStamped;
use crate::wire::topics::{robot_topics, Topic};

mod play;

/// Which robot the station talks to.
#[derive(Debug, Clone)]
pub enum RobotChoice {
    /// The profile's simulator on a thread of this process, on a private
    /// Zenoh session (the embedded default).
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
    /// Its profile and simulator.
    pub kit: Robot,
    /// Data directory (episodes, checkpoints, settings).
    pub data_dir: PathBuf,
    /// The robot.
    pub choice: RobotChoice,
    /// A person at a terminal.
    pub interactive: bool,
    /// Training seed.
    pub seed: u64,
    /// The lab's episode store the Episodes tab lists and pulls from.
    pub store: Option<String>,
    /// The training server the Train tab trains on (`kata trainer serve
    /// --name NAME`); `None` trains in this process.
    pub trainer: Option<String>,
    /// A hand tracker to add as the `tracker` source.
    pub tracker: Option<TrackerChoice>,
}

/// A hand tracker for the `tracker` source.
#[derive(Debug, Clone)]
pub enum TrackerChoice {
    /// A `geometry_msgs/msg/PoseStamped` topic.
    Zenoh {
        /// Its Zenoh key, e.g. `vive/controller/pose`.
        key: String,
        /// The network it is on, when the robot is embedded (a networked
        /// robot's session reaches it).
        network: ZenohOptions,
    },
    /// The right-hand VIVE controller through OpenVR on this machine
    /// (feature `vive`).
    Vive,
    /// The pose stream an episode file recorded from a tracker, played
    /// again from the start of each episode.
    Replay(PathBuf),
}

impl TrackerChoice {
    /// The topic an episode records of this tracker (a Zenoh one's), beside
    /// the robot's.
    pub fn recorded_topic(&self) -> Option<Topic> {
        match self {
            TrackerChoice::Zenoh { key, .. } => Some(Topic::absolute::<PoseStamped>(key)),
            TrackerChoice::Vive | TrackerChoice::Replay(_) => None,
        }
    }
}

/// The station's action for a tracker button's.
pub fn tracker_action(a: TrackerAction) -> super::event::Action {
    use super::event::Action;
    match a {
        TrackerAction::ToggleRecording => Action::RecordToggle,
        TrackerAction::Discard => Action::RecordDiscard,
        TrackerAction::Label => Action::RelabelEpisode,
    }
}

/// The `tracker` source of `config`'s tracker (a Zenoh one on `zenoh` for
/// a networked robot); its buttons' presses go to `events`. An error when
/// the robot has no hand for it to drive.
fn open_tracker(
    config: &SessionConfig,
    zenoh: &zenoh::Session,
    clock: &Arc<dyn Clock>,
    calibration: Option<Calibration>,
    events: &Sender<Event>,
) -> Result<Option<Arc<TrackedHandKind>>, SessionError> {
    let Some(choice) = &config.tracker else {
        return Ok(None);
    };
    let hand = config.kit.tracked_hand().ok_or_else(|| {
        SessionError::Other(format!(
            "the tracker: robot `{}` has no hand for a tracker to drive (its profile gives no \
             inverse kinematics and body image)",
            config.kit.profile.name
        ))
    })?;
    let poses: Arc<dyn PoseSource> = match choice {
        TrackerChoice::Zenoh { key, network } => {
            // An embedded robot's station session reaches no network: the
            // tracker gets one of its own, and its messages are passed on to
            // the station's session for the recorder.
            let (session, forward) = match &config.choice {
                RobotChoice::Network(_) => (zenoh.clone(), None),
                RobotChoice::Embedded { .. } => (network.open(Role::Station)?, Some(zenoh.clone())),
            };
            Arc::new(ZenohPoseSource::subscribe(
                &session,
                key,
                clock.clone(),
                forward,
            )?)
        }
        TrackerChoice::Replay(path) => Arc::new(
            PoseReplay::from_episode(path, None, clock.clone()).map_err(SessionError::Other)?,
        ),
        #[cfg(feature = "vive")]
        TrackerChoice::Vive => {
            let slot = Arc::new(crate::teleop::tracker::PoseSlot::new("VIVE (OpenVR)"));
            let events = events.clone();
            crate::teleop::tracker::vive::spawn(slot.clone(), clock.clone(), move |a| {
                events.send(Event::Action(tracker_action(a))).is_ok()
            })
            .map_err(|e| SessionError::Other(format!("cannot start the VIVE thread: {e}")))?;
            slot
        }
        #[cfg(not(feature = "vive"))]
        TrackerChoice::Vive => {
            let _ = events;
            return Err(SessionError::Other(
                "--vive: this kata was built without feature `vive` (cargo build --release \
                 --features vive; it needs cmake, a C++ compiler and libclang)"
                    .into(),
            ));
        }
    };
    Ok(Some(Arc::new(TrackedHandKind::new(
        hand,
        poses,
        calibration,
        clock.clone(),
    ))))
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

/// What one event made the station say: for a front end that answers
/// every command (headless).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Handled {
    /// Notices the event gave.
    pub notices: Vec<Notice>,
    /// Why its action was refused, if it was.
    pub refused: Vec<String>,
}

/// A running station.
pub struct Session {
    /// The state.
    pub app: App,
    tx: Sender<Event>,
    rx: Receiver<Event>,
    config: SessionConfig,
    store: EpisodeStore,
    control: Option<ControlThread>,
    worker: Worker,
    trainer: Option<TrainerWorker>,
    policy: Option<Arc<LoadedPolicy>>,
    play_gate: play::PlayGate,
    /// This station's name in its episode ids ([`meta::station_name`]).
    station: String,
    /// Where the Train tab trains when it trains remotely.
    remote: Option<RemoteTrainer>,
    /// The hand tracker's source, for its calibration.
    tracker: Option<Arc<TrackedHandKind>>,
    _sim: Option<EmbeddedSim>,
}

/// How to get robot `robot` to send its state, in words.
fn start_hint(config: &SessionConfig) -> String {
    match (&config.choice, &config.kit.profile.sim) {
        (RobotChoice::Embedded { .. }, _) => "the embedded simulator has not started".into(),
        (RobotChoice::Network(_), Some(sim)) => format!(
            "start it (`kata sim {} serve --robot {}`), reach it with --connect or \
             --zenoh-config, or run the station with --embedded",
            sim.name, config.robot
        ),
        (RobotChoice::Network(_), None) => {
            "start the robot (or its zenoh-bridge-ros2dds) and reach it with --connect or \
             --zenoh-config"
                .into()
        }
    }
}

impl Session {
    /// Open the station: start the embedded robot if asked, connect, start
    /// the control thread and the disk worker, recover and list the
    /// episodes, load the policy.
    pub fn open(config: SessionConfig) -> Result<Self, SessionError> {
        let profile = config.kit.profile.clone();
        let rate_scale = match &config.choice {
            RobotChoice::Embedded { rate_scale, .. } => *rate_scale,
            RobotChoice::Network(_) => 1.0,
        };
        let timing = profile.timing(rate_scale);
        let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
        let (link, sim) = match &config.choice {
            RobotChoice::Embedded { noise_seed, .. } => {
                let kit = config.kit.sim.as_ref().ok_or_else(|| {
                    SessionError::Other(format!(
                        "profile `{}` has no simulator: pass --connect or --zenoh-config to reach the robot",
                        profile.name
                    ))
                })?;
                let mut settings =
                    NodeSettings::from_profile(&profile, &config.robot, kit.home_command());
                settings.rate_scale = rate_scale;
                // It stands in for a robot's own real-time controller.
                settings.realtime_priority = Some(crate::priority::SIM_PRIORITY);
                // The link first: it watches for the robot's token.
                let session = ZenohOptions::open_local()?;
                let link = ZenohLink::with_session(
                    session.clone(),
                    &profile,
                    &config.robot,
                    clock.clone(),
                )?;
                let sim = EmbeddedSim::start(
                    kit.robot(*noise_seed),
                    &profile,
                    &config.robot,
                    settings,
                    session,
                )?;
                (link, Some(sim))
            }
            RobotChoice::Network(options) => (
                ZenohLink::open(&profile, &config.robot, options, clock.clone())?,
                None,
            ),
        };
        let link = link.with_state_timeout_s(timing.state_timeout_s);
        let zenoh = link.session().clone();
        let (tx, rx) = std::sync::mpsc::channel();
        let settings_path = StationSettingsV2::path(&config.data_dir);
        let settings = StationSettingsV2::load(&settings_path)?;
        let mut sources = config.kit.sources();
        let tracker = open_tracker(&config, &zenoh, &clock, settings.tracker_calibration, &tx)?;
        if let Some(t) = &tracker {
            sources.push(t.clone());
        }
        let control = ControlThread::spawn(
            Box::new(link),
            profile.clone(),
            sources.clone(),
            timing,
            tx.clone(),
        )?;
        let episodes_dir = config.data_dir.join("episodes");
        std::fs::create_dir_all(&episodes_dir).map_err(|e| {
            SessionError::Other(format!("cannot create {}: {e}", episodes_dir.display()))
        })?;
        let report = recover_dir(&episodes_dir)?;
        let store = EpisodeStore::new(&episodes_dir);
        let remote = config.trainer.as_ref().map(|server| RemoteTrainer {
            session: zenoh.clone(),
            server: server.clone(),
            robot: config.robot.clone(),
        });
        let worker = Worker::spawn(WorkerContext {
            store: store.clone(),
            zenoh,
            profile: profile.clone(),
            settings_path,
            checkpoint: checkpoint_path(&config.data_dir),
            events: tx.clone(),
        })
        .map_err(|e| SessionError::Other(format!("cannot start the disk worker: {e}")))?;
        let spec = StationSpec {
            robot: config.robot.clone(),
            profile,
            sources: sources.iter().map(|s| s.info().clone()).collect(),
            home_ticks: config.kit.home_ticks(),
            timing,
            start_hint: start_hint(&config),
            store: config.store.clone(),
            trainer: config.trainer.clone(),
        };
        let app = App::new(spec, clock, settings, config.interactive);
        let session = Self {
            app,
            tx,
            rx,
            store,
            control: Some(control),
            worker,
            trainer: None,
            policy: None,
            play_gate: play::PlayGate::default(),
            station: meta::station_name(),
            remote,
            tracker,
            _sim: sim,
            config,
        };
        for r in &report.recovered {
            session.push_notice(Notice::warn(r.describe()));
        }
        for u in &report.unsalvageable {
            session.push_notice(Notice::warn(u.describe()));
        }
        session.worker.submit(Job::List);
        session.worker.submit(Job::LoadPolicy);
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
        checkpoint_path(&self.config.data_dir)
    }

    fn push_notice(&self, n: Notice) {
        let _ = self.tx.send(Event::Notice(n));
    }

    /// Write the station's settings, on the disk worker.
    fn save_settings(&self) {
        self.worker
            .submit(Job::SaveSettings(Box::new(self.app.settings.clone())));
    }

    /// Calibrate the tracker on its newest pose and keep the calibration
    /// in `station.toml`.
    fn calibrate_tracker(&mut self) {
        let Some(tracker) = &self.tracker else {
            self.push_notice(Notice::warn(
                "no tracker to calibrate: start the station with --tracker KEY (a PoseStamped topic)",
            ));
            return;
        };
        match tracker.calibrate() {
            Ok(c) => {
                self.app.settings.tracker_calibration = Some(c);
                self.save_settings();
                let t = c.translation_m;
                self.push_notice(Notice::info(format!(
                    "tracker calibrated: its frame's origin at {:+.3} {:+.3} {:+.3} m in the base (kept in station.toml)",
                    t[0], t[1], t[2]
                )));
            }
            Err(e) => self.push_notice(Notice::warn(format!("tracker not calibrated: {e}"))),
        }
    }

    /// Feed one event through the app and carry out its effects; what it
    /// made the station say.
    pub fn handle(&mut self, event: Event) -> Handled {
        let event = match event {
            Event::PolicyLoaded(p) => {
                let info = p.as_deref().map(policy_info);
                // A camera robot's frames are encoded with the policy's
                // autoencoder from now on, in every mode.
                let vision = p.as_ref().and_then(|p| p.vision.clone()).map(Box::new);
                self.control(ControlMsg::Vision(vision));
                self.policy = p;
                Event::Policy(info)
            }
            e => e,
        };
        let reload = matches!(event, Event::Trainer(TrainerEvent::Finished { .. }));
        let effects = self.app.update(event);
        let mut handled = Handled::default();
        for e in effects {
            self.run_effect(e, &mut handled);
        }
        if reload {
            self.worker.submit(Job::LoadPolicy);
        }
        handled
    }

    fn control(&self, msg: ControlMsg) {
        if let Some(c) = &self.control {
            c.send(msg);
        }
    }

    fn run_effect(&mut self, effect: Effect, handled: &mut Handled) {
        match effect {
            Effect::Control(ControlCmd::Quit) | Effect::Quit => {
                if let Some(c) = self.control.take() {
                    c.stop();
                }
            }
            // Stopping also cancels a run still being prepared.
            Effect::Control(ControlCmd::Idle) => {
                let control = self.control.as_ref().map(|c| c.sender());
                self.play_gate.cancel(|| {
                    if let Some(c) = control {
                        let _ = c.send(ControlMsg::Cmd(ControlCmd::Idle));
                    }
                });
            }
            Effect::Control(cmd) => self.control(ControlMsg::Cmd(cmd)),
            Effect::StartRecording {
                labels,
                device,
                policy_run,
            } => {
                let kind = if policy_run {
                    EpisodeKind::PolicyRun
                } else {
                    EpisodeKind::Demonstration
                };
                let profile = &self.config.kit.profile;
                self.worker.submit(Job::StartRecording {
                    id: meta::new_episode_id(kind, &self.station, SystemTime::now()),
                    meta: Box::new(EpisodeMeta::for_robot(
                        profile,
                        &self.config.robot,
                        &device,
                        kind,
                        labels,
                    )),
                    topics: robot_topics(profile, &self.config.robot)
                        .into_iter()
                        .chain(
                            self.config
                                .tracker
                                .as_ref()
                                .and_then(TrackerChoice::recorded_topic),
                        )
                        .collect(),
                });
            }
            Effect::FinishRecording {
                keep,
                labels,
                outcome,
                notes,
                until_stamp_s,
            } => {
                let ending = if keep {
                    Ending::Keep {
                        labels,
                        outcome,
                        notes,
                    }
                } else {
                    Ending::Discard
                };
                self.worker.submit(Job::FinishRecording {
                    ending,
                    until_stamp_s,
                });
            }
            Effect::DeleteEpisode(id) => self.worker.submit(Job::Delete(id)),
            Effect::Relabel {
                id,
                set,
                remove,
                outcome,
                notes,
            } => self.worker.submit(Job::Relabel {
                id,
                edit: MetaEdit {
                    set_labels: set,
                    remove_labels: remove,
                    outcome,
                    notes,
                },
            }),
            Effect::VerifyEpisode(id) => self.worker.submit(Job::Verify(id)),
            Effect::LoadPreview(id) => self.worker.submit(Job::Preview(id)),
            Effect::ListStore(store) => self.worker.submit(Job::ListStore(store)),
            Effect::PullFromStore { store, ids } => {
                self.worker.submit(Job::PullFromStore { store, ids })
            }
            Effect::StartTraining { epochs, scratch } => {
                // The app starts a run only after the last one reported its
                // end; its thread may still be winding down: wait for it.
                drop(self.trainer.take());
                let job = TrainJob {
                    episodes: self.store.dir().to_path_buf(),
                    checkpoint: self.checkpoint_path(),
                    epochs,
                    ae_epochs: crate::model::policy_train::DEFAULT_AE_EPOCHS,
                    seed: self.config.seed,
                    warm: !scratch,
                    remote: self.remote.clone(),
                };
                self.trainer = Some(TrainerWorker::spawn(
                    job,
                    self.config.kit.profile.clone(),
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
                reference,
                horizon,
            } => self.start_play(play::PlayAsk {
                p,
                online,
                term_a,
                style,
                ticks,
                reference,
                horizon,
            }),
            Effect::CalibrateTracker => self.calibrate_tracker(),
            Effect::SaveSettings => self.save_settings(),
            Effect::Emit(n) => {
                match n.level {
                    Level::Error => tracing::error!("{}", n.text),
                    Level::Warn => tracing::warn!("{}", n.text),
                    Level::Info => tracing::info!("{}", n.text),
                }
                handled.notices.push(n);
            }
            Effect::Refused(why) => {
                tracing::warn!("refused: {why}");
                handled.refused.push(why);
            }
        }
    }

    /// Stop everything: keep a recording as aborted, cancel training, stop
    /// the control thread, finish the disk work, stop the embedded robot.
    pub fn shutdown(&mut self) {
        if self.app.recording.is_some() {
            self.worker.submit(Job::FinishRecording {
                ending: Ending::Keep {
                    labels: Default::default(),
                    outcome: Outcome::Aborted,
                    notes: "station closed while recording".into(),
                },
                until_stamp_s: None,
            });
        }
        if let Some(t) = self.trainer.take() {
            t.cancel();
        }
        if let Some(c) = self.control.take() {
            c.stop();
        }
        self.worker.finish();
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// The current policy of data directory `data_dir`.
fn checkpoint_path(data_dir: &std::path::Path) -> PathBuf {
    data_dir.join("checkpoints").join("current.safetensors")
}

/// The station's data directory for robot `robot`: `--data` or the default.
pub fn data_dir_for(robot: &str, data: Option<&std::path::Path>) -> PathBuf {
    match data {
        Some(d) => d.to_path_buf(),
        None => paths::data_dir(robot),
    }
}
