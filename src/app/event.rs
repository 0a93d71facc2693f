//! The station's one closed set of events, the actions keys and commands
//! map to, and the effects [`super::App::update`] asks the runtime to carry
//! out. All plain data: the state machine is tested without threads.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use serde::Serialize;

use crate::episode::meta::{EpisodeInfo, Outcome};
use crate::link::safety::SafetyCounts;
use crate::model::pb::{PbTerms, StyleCost, StyleTerm};
pub use crate::model::policy_train::TrainPhase;
use crate::wire::image::Frame;

use super::policy::LoadedPolicy;

/// Everything that happens to the station.
#[derive(Debug, Clone)]
pub enum Event {
    /// A key pressed in the terminal.
    Key(crossterm::event::KeyEvent),
    /// An action from a headless command line (or a test).
    Action(Action),
    /// One control tick: the robot's state and what was sent.
    Robot(Box<RobotTick>),
    /// The control thread changed mode or hit a problem.
    Control(ControlNotice),
    /// The recorder started, synced, or stopped.
    Recording(RecordingNotice),
    /// The trainer's progress.
    Trainer(TrainerEvent),
    /// The episode index, after any change.
    Episodes(Vec<EpisodeInfo>),
    /// The current policy changed (trained, or loaded at start).
    Policy(Option<PolicyInfo>),
    /// A checkpoint was loaded off the drawing thread: the runtime keeps the
    /// policy and passes its [`PolicyInfo`] on as [`Event::Policy`].
    PolicyLoaded(Option<Arc<LoadedPolicy>>),
    /// An episode's ticks, for the preview plot.
    Preview(Box<Preview>),
    /// Something to tell the user.
    Notice(Notice),
    /// The episode store's index, after a listing or a pull.
    Store(StoreListing),
    /// The UI clock: redraw, age the link health.
    Tick,
}

/// Store `store`'s episodes as listed over Zenoh, or why they could not be.
#[derive(Debug, Clone, PartialEq)]
pub struct StoreListing {
    /// The store's name.
    pub store: String,
    /// Its episodes, or the error in words.
    pub entries: Result<Vec<crate::link::zenoh::store::StoreEntryV1>, String>,
}

/// Severity of a notice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Level {
    /// For information.
    Info,
    /// Something went wrong but the station goes on.
    Warn,
    /// An action failed.
    Error,
}

/// A message for the user (log pane, headless output).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Notice {
    /// How bad.
    pub level: Level,
    /// What happened, in words.
    pub text: String,
}

impl Notice {
    /// An information notice.
    pub fn info(text: impl Into<String>) -> Self {
        Self {
            level: Level::Info,
            text: text.into(),
        }
    }
    /// A warning.
    pub fn warn(text: impl Into<String>) -> Self {
        Self {
            level: Level::Warn,
            text: text.into(),
        }
    }
    /// An error.
    pub fn error(text: impl Into<String>) -> Self {
        Self {
            level: Level::Error,
            text: text.into(),
        }
    }
}

/// The screens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Tab {
    /// Live signals, teleoperation, recording.
    Capture,
    /// The recorded episodes.
    Episodes,
    /// Background training.
    Train,
    /// Running the policy with live alpha.
    Play,
}

impl Tab {
    /// Every tab, in order (number keys 1..4).
    pub const ALL: [Tab; 4] = [Tab::Capture, Tab::Episodes, Tab::Train, Tab::Play];
    /// Title shown in the tab bar.
    pub fn title(self) -> &'static str {
        match self {
            Tab::Capture => "Capture",
            Tab::Episodes => "Episodes",
            Tab::Train => "Train",
            Tab::Play => "Play",
        }
    }
    /// Position in [`Tab::ALL`].
    pub fn index(self) -> usize {
        Tab::ALL.iter().position(|t| *t == self).unwrap_or(0)
    }
}

/// Which `p` a play run starts from.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PStart {
    /// The origin.
    Origin,
    /// A training episode's `p_k`.
    Episode(String),
    /// Given values.
    Values(Vec<f64>),
}

/// How a value (an alpha, a source parameter) changes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Change {
    /// Add this (may cross zero to the other sign).
    By(f64),
    /// Set to this.
    To(f64),
    /// One step up (the configured step).
    StepUp,
    /// One step down.
    StepDown,
}

/// What the user asks for, from a key or a command line.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Show a tab.
    ShowTab(Tab),
    /// The next tab.
    NextTab,
    /// The previous tab.
    PrevTab,
    /// Show or hide every key.
    ToggleHelp,
    /// Close the open popup.
    ClosePopup,
    /// Quit (asks first while recording or training).
    Quit,
    /// Quit without asking.
    QuitNow,
    /// Latch the e-stop.
    EStop,
    /// Release the e-stop.
    ResetEStop,
    /// Start recording an episode with the current source (`ticks`: stop after).
    RecordStart {
        /// Ticks to record; `None`: until stopped.
        ticks: Option<usize>,
    },
    /// Stop recording and keep the episode (`labels`: skip the form).
    RecordStop {
        /// Labels, outcome and notes; `None` opens the form (TUI) or keeps
        /// the pre-filled values (headless).
        labels: Option<LabelForm>,
    },
    /// Stop recording and throw the episode away.
    RecordDiscard,
    /// Throw away the last kept episode and record it again.
    ReRecord,
    /// Change a parameter of the active source (by its key or an alias).
    Param {
        /// The parameter: its key or one of its aliases.
        name: String,
        /// How.
        change: Change,
    },
    /// The next teleoperation source.
    CycleSource,
    /// Use the source called this (e.g. `scripted` or `jog`).
    SetSource(String),
    /// Jog the active source: a change along each of its axes, in the axis' unit.
    Jog(Vec<f64>),
    /// Jog the active source by these many steps of each of its axes (a
    /// gamepad's sticks); axes it lacks are ignored, and a source that
    /// cannot be jogged ignores it.
    JogSteps(Vec<f64>),
    /// Start a recording, or stop the one running (or homing) and keep it.
    RecordToggle,
    /// Calibrate the hand tracker: its controller is held at the robot's
    /// hand, in the home posture, turned as the hand is.
    CalibrateTracker,
    /// Move the episode selection.
    SelectEpisode(i32),
    /// Toggle the selected episode's `exclude=true` label.
    ToggleExclude,
    /// Delete the selected episode (asks first).
    DeleteEpisode,
    /// The answer to a confirmation.
    Confirm(bool),
    /// Read every message of the selected episode.
    VerifyEpisode,
    /// Open the label form for the selected episode.
    RelabelEpisode,
    /// List the episode store's episodes.
    StoreList,
    /// Pull these episodes from the store (none: every one not here).
    StorePull(Vec<String>),
    /// Start training on the included episodes.
    TrainStart {
        /// Epochs (default: the settings').
        epochs: Option<usize>,
        /// From scratch, instead of continuing the current policy's
        /// checkpoint (warm start).
        scratch: bool,
    },
    /// Stop training, keeping the last checkpoint.
    TrainCancel,
    /// Colour the PB plot by the next label.
    CycleColourLabel,
    /// Start playing, or stop when playing.
    PlayToggle,
    /// Start playing the policy.
    PlayStart {
        /// Starting `p` (default: the chosen one).
        p: Option<PStart>,
        /// Ticks to run; `None`: until stopped.
        ticks: Option<usize>,
    },
    /// Stop playing.
    PlayStop,
    /// Pause or resume the control loop (the robot holds its command).
    TogglePause,
    /// Toggle the online PB update.
    ToggleOnline,
    /// Toggle term A of the PB update.
    ToggleTermA,
    /// Online PB update on or off.
    SetOnline(bool),
    /// Term A on or off.
    SetTermA(bool),
    /// Put `p` back at the starting `p`.
    ResetP,
    /// Choose the starting `p`: origin, then each `p_k`, then the picked one.
    CycleStartP(i32),
    /// Move the starting `p` picked in the PB plot by this (first two dimensions).
    MovePick(f64, f64),
    /// Nudge an alpha.
    Alpha(StyleCost, Change),
    /// Nudge the force alpha (tension).
    AlphaForce(Change),
    /// Nudge the speed alpha (lvelocity or jvelocity, as the profile has).
    AlphaSpeed(Change),
    /// Form editing: a typed character.
    FormChar(char),
    /// Form editing: delete the last character.
    FormBackspace,
    /// Form editing: next field.
    FormNext,
    /// Form editing: previous field.
    FormPrev,
    /// Form editing: save.
    FormSubmit,
    /// Print the state (headless).
    Status,
}

/// Labels, outcome and notes of an episode (the label form's fields).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct LabelForm {
    /// The `task` label.
    pub task: String,
    /// Other labels, `key=value`, comma separated.
    pub labels: String,
    /// Outcome.
    pub outcome: Option<Outcome>,
    /// Free text.
    pub notes: String,
}

impl LabelForm {
    /// The labels as a map (`task` included when set); a bad item is an error
    /// naming it.
    pub fn label_map(&self) -> Result<BTreeMap<String, String>, String> {
        let mut m = BTreeMap::new();
        if !self.task.trim().is_empty() {
            m.insert("task".to_string(), self.task.trim().to_string());
        }
        for item in self
            .labels
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
        {
            let (k, v) =
                crate::episode::meta::parse_label(item).map_err(|e| format!("`{item}`: {e}"))?;
            m.insert(k, v);
        }
        Ok(m)
    }
}

/// What the control thread is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeKind {
    /// Sending nothing; the robot holds its last command.
    Idle,
    /// Walking the robot to the start command (unrecorded).
    Homing,
    /// Teleoperation.
    Teleop,
    /// The policy drives.
    Play,
}

/// One control tick as the control thread reports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotTick {
    /// The state's sequence number.
    pub seq: u64,
    /// Robot time of the state [s].
    pub stamp_s: f64,
    /// State `s_t` (profile order and units).
    pub state: Vec<f64>,
    /// The command the robot holds after this tick (profile order and units).
    pub command: Option<Vec<f64>>,
    /// Mode of this tick.
    pub mode: ModeKind,
    /// Whether the loop is paused.
    pub paused: bool,
    /// Ticks in this mode so far.
    pub ticks_in_mode: usize,
    /// `p` in use (play).
    pub p: Option<Vec<f64>>,
    /// The PB update's terms this tick (online play).
    pub pb_terms: Option<PbTerms>,
    /// The safety filter's counts so far.
    pub safety: SafetyCounts,
    /// The filter's e-stop latch.
    pub estopped: bool,
    /// Age of the state when the command was computed [s].
    pub state_age_s: f64,
    /// How far this tick came from its period after the previous one [s]
    /// (the loop's jitter).
    pub jitter_s: f64,
    /// What the teleoperation source showed of itself (its hand target
    /// and IK, its tracker), in teleoperation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub source_status: Option<crate::teleop::SourceStatus>,
    /// The observed signals and the camera this tick.
    #[serde(skip)]
    pub seen: Seen,
}

/// What the robot showed in a tick beyond its state: the observed signals
/// (a leader arm, say), the camera frame, and what the network sees of it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Seen {
    /// The observed signals (profile order and units).
    pub observed: Vec<f64>,
    /// The camera frame.
    pub frame: Option<Arc<Frame>>,
    /// The frame through the autoencoder (once a trained one is loaded).
    pub reconstruction: Option<Arc<Frame>>,
}

/// Control thread notices.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "notice")]
pub enum ControlNotice {
    /// Homing ended; the mode proper starts on the next tick.
    Homed {
        /// Mode that follows.
        mode: ModeKind,
    },
    /// A mode ran its ticks and the loop went idle.
    Done {
        /// Mode that ended.
        mode: ModeKind,
        /// Ticks it ran.
        ticks: usize,
    },
    /// No state came in time.
    LinkDown {
        /// In words.
        reason: String,
    },
    /// States flow again.
    LinkUp,
    /// A command could not be carried out.
    Failed {
        /// In words.
        reason: String,
    },
    /// A play run could not start (no policy, a bad `p`, no start command).
    PlayRefused {
        /// In words.
        reason: String,
    },
    /// How the control thread is scheduled (at its start, and when it gives
    /// real time up).
    Priority {
        /// The scheduling it has now.
        promotion: crate::priority::Promotion,
    },
    /// Whether idle CPUs are kept from halting while the control loop runs
    /// (at its start).
    CpuWake {
        /// What came of asking.
        standing: crate::priority::WakeStanding,
    },
}

/// Recorder notices.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "notice")]
pub enum RecordingNotice {
    /// Recording started.
    Started {
        /// Episode id.
        id: String,
    },
    /// Everything up to here is on disk.
    Synced {
        /// Messages durable.
        messages: u64,
    },
    /// Kept.
    Kept {
        /// The index entry.
        id: String,
        /// Messages.
        messages: u64,
        /// Length [s].
        duration_s: Option<f64>,
    },
    /// Thrown away.
    Discarded {
        /// Episode id.
        id: String,
    },
    /// Writing failed (the file is closed as far as it got).
    Failed {
        /// In words.
        reason: String,
    },
}

/// Trainer events.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "notice")]
pub enum TrainerEvent {
    /// Training started on these episodes.
    Started {
        /// Episode ids, in batch order.
        episodes: Vec<String>,
        /// Their labels.
        labels: Vec<BTreeMap<String, String>>,
        /// Epochs asked for.
        epochs: usize,
    },
    /// Progress (a few times per second).
    Progress {
        /// What is training: the camera's autoencoder first (robots whose
        /// state is the image latent), then the RNNPB.
        phase: TrainPhase,
        /// Epochs done in this phase.
        epoch: usize,
        /// Epochs of this phase in all.
        epochs: usize,
        /// Loss of the last epoch.
        loss: f64,
        /// Estimated time left in this phase [s].
        eta_s: f64,
        /// Every `p_k` now (empty in the autoencoder phase).
        pks: Vec<Vec<f64>>,
    },
    /// Done: the checkpoint is the current policy.
    Finished {
        /// Checkpoint.
        checkpoint: PathBuf,
        /// Final loss.
        final_loss: f64,
        /// Wall time [s].
        wall_s: f64,
        /// How the run started, in words (from scratch, or warm: what it
        /// kept, added and dropped).
        start: String,
    },
    /// A remote training job's news in words (queued, attached, its
    /// checkpoint verified).
    Note {
        /// In words.
        text: String,
    },
    /// Cancelled; the last checkpoint stays.
    Cancelled,
    /// Failed.
    Failed {
        /// In words.
        reason: String,
    },
}

/// An episode's aligned ticks, for plots.
#[derive(Debug, Clone, PartialEq)]
pub struct Preview {
    /// Episode id.
    pub id: String,
    /// State per tick.
    pub state: Vec<Vec<f64>>,
    /// Command per tick.
    pub command: Vec<Vec<f64>>,
    /// A few camera frames spread over the episode, with their ticks
    /// (empty for a robot without a camera).
    pub frames: Vec<(usize, std::sync::Arc<crate::wire::image::Frame>)>,
}

/// Frames a preview keeps of a camera episode.
pub const PREVIEW_FRAMES: usize = 4;

impl Preview {
    /// `frames` (one per tick) thinned to [`PREVIEW_FRAMES`] spread evenly
    /// from the first tick to the last, with their ticks.
    pub fn sample_frames(
        frames: Vec<crate::wire::image::Frame>,
    ) -> Vec<(usize, std::sync::Arc<crate::wire::image::Frame>)> {
        let n = frames.len();
        if n == 0 {
            return Vec::new();
        }
        let want = PREVIEW_FRAMES.min(n);
        let ticks: Vec<usize> = (0..want)
            .map(|i| {
                if want == 1 {
                    0
                } else {
                    i * (n - 1) / (want - 1)
                }
            })
            .collect();
        frames
            .into_iter()
            .enumerate()
            .filter(|(k, _)| ticks.contains(k))
            .map(|(k, f)| (k, std::sync::Arc::new(f)))
            .collect()
    }
}

/// The current policy, as the UI shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PolicyInfo {
    /// Checkpoint.
    pub path: PathBuf,
    /// Training episodes' ids, labels and `p_k`.
    pub pks: Vec<(String, BTreeMap<String, String>, Vec<f64>)>,
    /// Final training loss.
    pub final_loss: Option<f64>,
}

impl PolicyInfo {
    /// The dimension of `p` (0 without any `p_k`).
    pub fn p_dim(&self) -> usize {
        self.pks.first().map_or(0, |(_, _, p)| p.len())
    }

    /// The `p_k` of training episode `id`, if the policy was trained on it.
    pub fn p_of(&self, id: &str) -> Option<&[f64]> {
        self.pks
            .iter()
            .find(|(i, _, _)| i == id)
            .map(|(_, _, p)| p.as_slice())
    }
}

/// What the control thread is told to do.
#[derive(Debug, Clone, PartialEq)]
pub enum ControlCmd {
    /// Stop sending.
    Idle,
    /// Teleoperate from a source, homing first.
    Teleop {
        /// Index of the source among the robot's sources.
        source: usize,
        /// Its parameter values.
        params: Vec<f64>,
        /// Homing ticks before the first recorded one.
        home_ticks: usize,
        /// Stop after this many ticks.
        ticks: Option<usize>,
        /// Once homed, wait for [`ControlCmd::Begin`] (the take's recording
        /// has started), sending nothing, before the source's first tick.
        await_begin: bool,
    },
    /// The recording has started: begin the homed take.
    Begin,
    /// Pause (hold) or resume.
    Pause(bool),
    /// New style terms for the running policy.
    SetStyle(Vec<StyleTerm>),
    /// Online PB update on or off.
    SetOnline(bool),
    /// Term A on or off.
    SetTermA(bool),
    /// Move `p`.
    SetP(Vec<f64>),
    /// New parameter values for the running source.
    SourceParams(Vec<f64>),
    /// Jog the running source along its axes.
    Jog(Vec<f64>),
    /// Latch (true) or release (false) the e-stop.
    EStop(bool),
    /// End the thread.
    Quit,
}

/// What [`super::App::update`] asks the runtime to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// Tell the control thread.
    Control(ControlCmd),
    /// Start writing an episode.
    StartRecording {
        /// Labels at the start (the source's styles).
        labels: BTreeMap<String, String>,
        /// Device name.
        device: String,
        /// Demonstration or policy run.
        policy_run: bool,
    },
    /// Stop writing the episode: keep it with these labels, or discard it.
    FinishRecording {
        /// Keep (true) or discard.
        keep: bool,
        /// Labels to set when kept.
        labels: BTreeMap<String, String>,
        /// Outcome.
        outcome: Outcome,
        /// Notes.
        notes: String,
        /// Write at least up to the state with this stamp [s of robot time]
        /// (the last one the station saw) before closing the file.
        until_stamp_s: Option<f64>,
    },
    /// Remove an episode.
    DeleteEpisode(String),
    /// Set labels, outcome and notes of an episode.
    Relabel {
        /// Episode id.
        id: String,
        /// Labels to set.
        set: BTreeMap<String, String>,
        /// Label keys to remove.
        remove: Vec<String>,
        /// New outcome.
        outcome: Option<Outcome>,
        /// New notes.
        notes: Option<String>,
    },
    /// Read an episode through.
    VerifyEpisode(String),
    /// Load an episode's ticks for a plot.
    LoadPreview(String),
    /// Ask store `0` for its index.
    ListStore(String),
    /// Copy episodes from a store into the episode directory.
    PullFromStore {
        /// The store's name.
        store: String,
        /// The episodes' ids.
        ids: Vec<String>,
    },
    /// Train on the episode directory's training episodes.
    StartTraining {
        /// Epochs (the upper bound).
        epochs: usize,
        /// From scratch rather than warm from the current policy.
        scratch: bool,
    },
    /// Cancel training.
    CancelTraining,
    /// Start playing: resolve `p`, load the policy, home, run.
    StartPlay {
        /// Starting `p`.
        p: PStart,
        /// Online update.
        online: bool,
        /// Term A.
        term_a: bool,
        /// Style terms.
        style: Vec<StyleTerm>,
        /// Ticks (`None`: until stopped).
        ticks: Option<usize>,
        /// The demonstration nearest the starting `p`: the offline PB
        /// update's data when there was no run before this one.
        reference: Option<String>,
        /// Ticks of data the offline PB update looks at (the first of the
        /// run or demonstration), so that how long the last run lasted does
        /// not change what it finds; `None`: all of them.
        horizon: Option<usize>,
    },
    /// Calibrate the hand tracker on its newest pose and keep the result
    /// in the settings.
    CalibrateTracker,
    /// Persist the station's settings.
    SaveSettings,
    /// Tell the user (headless: a JSON line).
    Emit(Notice),
    /// The action was refused, and why (headless: an `error` answer).
    Refused(String),
    /// Leave.
    Quit,
}
