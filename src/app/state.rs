//! The station's state and its one update function. [`App::update`] takes
//! an [`Event`], changes the state and returns the [`Effect`]s the runtime
//! carries out; it does no I/O, so every key is tested with a test clock.
//!
//! The actions live by tab and concern: `capture.rs` (recording, the
//! teleoperation source), `episodes.rs`, `train.rs`, `play.rs`, `form.rs`
//! (the label form) and `keys.rs` (the key map).

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use super::event::{
    Action, ControlCmd, ControlNotice, Effect, Event, LabelForm, ModeKind, Notice, PolicyInfo,
    RobotTick, Tab, TrainPhase,
};
use super::settings::StationSettingsV2;
use crate::clock::Clock;
use crate::episode::align::is_training_episode;
use crate::episode::meta::{EpisodeInfo, Outcome};
use crate::link::safety::SafetyCounts;
use crate::priority::WakeStanding;
use crate::profile::{RobotProfile, Timing};
use crate::teleop::SourceInfo;

mod capture;
mod episodes;
mod form;
pub mod keys;
mod play;
mod store;
mod train;

pub use store::StoreView;

pub use form::{FormState, FORM_FIELDS};
pub use keys::{Binding, KeyAction, Scope, KEYS};
pub use play::PlayView;

/// Ticks of signal history kept for the charts.
pub const HISTORY_TICKS: usize = 300;
/// Points of the `p` trail kept.
pub const TRAIL_POINTS: usize = 200;
/// Log lines kept.
pub const LOG_LINES: usize = 200;
/// Step of the start-`p` pick in the PB plot (per key press).
pub const PICK_STEP: f64 = 0.02;

/// A popup over the tabs.
#[derive(Debug, Clone, PartialEq)]
pub enum Popup {
    /// Every key.
    Help,
    /// Quit while recording or training?
    ConfirmQuit,
    /// Delete this episode?
    ConfirmDelete(String),
    /// Labels of an episode.
    Form(FormState),
}

/// A recording in progress.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingView {
    /// Episode id, once the recorder has it.
    pub id: Option<String>,
    /// Station time it started [s].
    pub started_s: f64,
    /// Messages on disk for sure.
    pub synced_messages: u64,
    /// A policy run (play) rather than a demonstration.
    pub policy_run: bool,
}

/// A recording waiting for homing to finish.
#[derive(Debug, Clone, PartialEq)]
pub struct PendingRecording {
    /// Labels at the start.
    pub labels: BTreeMap<String, String>,
    /// Device.
    pub device: String,
    /// A policy run.
    pub policy_run: bool,
}

/// The trainer as the Train tab shows it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrainerView {
    /// Training now.
    pub running: bool,
    /// The phase of the last progress report (`None` before the first).
    pub phase: Option<TrainPhase>,
    /// Epochs done.
    pub epoch: usize,
    /// Epochs asked for.
    pub epochs: usize,
    /// `(epoch, loss)` of this run.
    pub loss: Vec<(usize, f64)>,
    /// Estimated time left [s].
    pub eta_s: f64,
    /// Episode ids of the run, in batch order.
    pub episodes: Vec<String>,
    /// Their labels.
    pub labels: Vec<BTreeMap<String, String>>,
    /// Every `p_k` now.
    pub pks: Vec<Vec<f64>>,
    /// How the last run ended, in words.
    pub last_result: Option<String>,
}

/// The robot link as the status bar shows it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LinkView {
    /// Station time of the last state [s].
    pub last_state_s: Option<f64>,
    /// Why it is down, when it is.
    pub down: Option<String>,
    /// Whether the control loop runs real-time (`None`: not yet told).
    pub realtime: Option<bool>,
}

/// What the station knows of its robot, fixed for a session.
#[derive(Debug, Clone)]
pub struct StationSpec {
    /// Robot name (key prefix).
    pub robot: String,
    /// Its profile.
    pub profile: Arc<RobotProfile>,
    /// Its teleoperation sources, in order.
    pub sources: Vec<SourceInfo>,
    /// Homing before a recording or a run [ticks].
    pub home_ticks: usize,
    /// Its timing (scaled for a sped-up simulator).
    pub timing: Timing,
    /// How to get the robot to send its state, in words, for the refusal
    /// of a recording when none came.
    pub start_hint: String,
    /// The lab's episode store to list and pull from, by name.
    pub store: Option<String>,
    /// The training server the Train tab trains on, by name (`None`: here).
    pub trainer: Option<String>,
}

/// The teleoperation source in use, and every source's parameter values.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceState {
    /// Index of the active source.
    pub active: usize,
    /// Parameter values, per source, in its [`SourceInfo`] order.
    pub values: Vec<Vec<f64>>,
}

/// The whole station state.
pub struct App {
    /// Robot name.
    pub robot: String,
    /// Its profile.
    pub profile: Arc<RobotProfile>,
    /// Its teleoperation sources.
    pub sources: Vec<SourceInfo>,
    /// Homing before a recording or a run [ticks].
    pub home_ticks: usize,
    /// The robot's timing.
    pub timing: Timing,
    start_hint: String,
    clock: Arc<dyn Clock>,
    /// Station time now [s].
    pub now_s: f64,
    /// Whether a person is at a terminal (the label form opens on stop).
    pub interactive: bool,
    /// The tab shown.
    pub tab: Tab,
    /// The popup shown.
    pub popup: Option<Popup>,
    /// Link health.
    pub link: LinkView,
    /// The last control ticks, oldest first.
    pub history: VecDeque<RobotTick>,
    /// Control mode.
    pub mode: ModeKind,
    /// Paused.
    pub paused: bool,
    /// Teleoperation source and parameters.
    pub source: SourceState,
    /// Persisted settings.
    pub settings: StationSettingsV2,
    /// Waiting to record once homing ends.
    pub pending: Option<PendingRecording>,
    /// Recording now.
    pub recording: Option<RecordingView>,
    /// The last kept demonstration.
    pub last_kept: Option<String>,
    /// The episode index.
    pub episodes: Vec<EpisodeInfo>,
    /// Selected row of the Episodes tab.
    pub selected: usize,
    /// The lab's episode store.
    pub store: StoreView,
    /// The selected episode's ticks (or the demonstration a play run is
    /// compared with).
    pub preview: Option<super::event::Preview>,
    /// Trainer.
    pub trainer: TrainerView,
    /// The training server the Train tab trains on (`None`: this machine).
    pub trains_on: Option<String>,
    /// The current policy.
    pub policy: Option<PolicyInfo>,
    /// Play.
    pub play: PlayView,
    /// The safety filter's counts.
    pub safety: SafetyCounts,
    /// E-stop latched.
    pub estopped: bool,
    /// Log lines, oldest first.
    pub log: VecDeque<Notice>,
    /// Jitter of the last ticks [s].
    pub jitter_s: VecDeque<f64>,
    /// The latest observed signals, camera frame and reconstruction (the
    /// history keeps only the states and commands).
    pub seen: super::event::Seen,
    /// Set when the station should end.
    pub should_quit: bool,
}

impl std::fmt::Debug for App {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("App")
            .field("tab", &self.tab)
            .field("popup", &self.popup)
            .field("mode", &self.mode)
            .field("paused", &self.paused)
            .field("source", &self.source)
            .field("settings", &self.settings)
            .field("pending", &self.pending)
            .field("recording", &self.recording)
            .field("selected", &self.selected)
            .field("trainer", &self.trainer)
            .field("play", &self.play)
            .field("estopped", &self.estopped)
            .field("log", &self.log.len())
            .field("should_quit", &self.should_quit)
            .finish()
    }
}

impl App {
    /// A station for the robot of `spec`, timed by `clock`.
    pub fn new(
        spec: StationSpec,
        clock: Arc<dyn Clock>,
        mut settings: StationSettingsV2,
        interactive: bool,
    ) -> Self {
        let source = SourceState::from_settings(&spec.sources, &settings);
        if settings.colour_label.is_empty() {
            settings.colour_label = spec
                .sources
                .iter()
                .flat_map(|s| s.params.first())
                .map(|p| p.key.to_string())
                .next()
                .unwrap_or_else(|| "task".into());
        }
        Self {
            play: PlayView::new(&spec.profile),
            robot: spec.robot,
            profile: spec.profile,
            sources: spec.sources,
            home_ticks: spec.home_ticks,
            timing: spec.timing,
            start_hint: spec.start_hint,
            now_s: clock.now_s(),
            clock,
            interactive,
            tab: Tab::Capture,
            popup: None,
            link: LinkView::default(),
            history: VecDeque::new(),
            mode: ModeKind::Idle,
            paused: false,
            source,
            pending: None,
            recording: None,
            last_kept: None,
            episodes: Vec::new(),
            selected: 0,
            store: StoreView::new(spec.store),
            preview: None,
            trainer: TrainerView::default(),
            trains_on: spec.trainer,
            policy: None,
            safety: SafetyCounts::default(),
            estopped: false,
            log: VecDeque::new(),
            jitter_s: VecDeque::new(),
            seen: Default::default(),
            should_quit: false,
            settings,
        }
    }

    /// Age of the last state [s], if any came.
    pub fn state_age_s(&self) -> Option<f64> {
        self.link.last_state_s.map(|t| (self.now_s - t).max(0.0))
    }

    /// Whether the link looks healthy (a state within the robot's timeout).
    pub fn link_ok(&self) -> bool {
        self.link.down.is_none()
            && self
                .state_age_s()
                .is_some_and(|a| a <= self.timing.state_timeout_s)
    }

    /// Episodes training would use.
    pub fn training_episodes(&self) -> usize {
        self.episodes
            .iter()
            .filter(|e| is_training_episode(e))
            .count()
    }

    /// The selected episode.
    pub fn selected_episode(&self) -> Option<&EpisodeInfo> {
        self.episodes.get(self.selected)
    }

    /// The active teleoperation source, if the robot has any.
    pub fn active_source(&self) -> Option<&SourceInfo> {
        self.sources.get(self.source.active)
    }

    /// The active source's parameter values.
    pub fn source_values(&self) -> &[f64] {
        self.source
            .values
            .get(self.source.active)
            .map_or(&[], Vec::as_slice)
    }

    /// Ask for the selected episode's ticks if the preview shows another
    /// (not while playing: then it shows the reference demonstration).
    fn want_preview(&self) -> Vec<Effect> {
        if self.play.running {
            return Vec::new();
        }
        match self.selected_episode() {
            Some(e) if self.preview.as_ref().is_none_or(|p| p.id != e.id) => {
                vec![Effect::LoadPreview(e.id.clone())]
            }
            _ => Vec::new(),
        }
    }

    /// Keep `n` in the log pane (the last [`LOG_LINES`]).
    fn log_line(&mut self, n: Notice) {
        self.log.push_back(n);
        while self.log.len() > LOG_LINES {
            self.log.pop_front();
        }
    }

    fn notice(&mut self, n: Notice) -> Effect {
        self.log_line(n.clone());
        Effect::Emit(n)
    }

    /// Refuse an action: a warning in the log, and an answer saying why.
    fn refuse(&mut self, why: impl Into<String>) -> Vec<Effect> {
        let why = why.into();
        self.log_line(Notice::warn(why.clone()));
        vec![Effect::Refused(why)]
    }

    /// Whether a play run is on, or the recording of the last one is not
    /// yet kept (the disk worker is still flushing and closing it).
    pub fn play_in_progress(&self) -> bool {
        self.play.running
            || self.recording.as_ref().is_some_and(|r| r.policy_run)
            || self.pending.as_ref().is_some_and(|p| p.policy_run)
    }

    fn busy_control(&self) -> Option<&'static str> {
        if self.recording.is_some() || self.pending.is_some() {
            Some("recording")
        } else if self.play.running {
            Some("playing")
        } else {
            None
        }
    }

    /// Why the robot cannot be driven now (no state yet, link down, e-stop),
    /// if it cannot.
    fn cannot_drive(&self) -> Option<String> {
        if self.estopped {
            return Some("e-stop latched: release it first (X)".into());
        }
        if self.link.last_state_s.is_none() {
            return Some(format!(
                "no state from robot `{}` yet: {}",
                self.robot, self.start_hint
            ));
        }
        // The control thread says when states stop (it waits on them); the
        // age seen here would also count the drawing thread's own delays.
        if let Some(why) = &self.link.down {
            return Some(format!(
                "the robot link is down ({why}): {}",
                self.start_hint
            ));
        }
        None
    }

    /// Take one event; return what the runtime should do.
    pub fn update(&mut self, event: Event) -> Vec<Effect> {
        self.now_s = self.clock.now_s();
        match event {
            Event::Key(key) => match self.key_action(key) {
                Some(action) => self.act(action),
                None => Vec::new(),
            },
            Event::Action(action) => self.act(action),
            Event::Robot(tick) => self.on_tick(*tick),
            Event::Control(n) => self.on_control(n),
            Event::Recording(n) => self.on_recording(n),
            Event::Trainer(t) => self.on_trainer(t),
            Event::Episodes(list) => {
                self.episodes = list;
                self.selected = self.selected.min(self.episodes.len().saturating_sub(1));
                self.want_preview()
            }
            Event::Preview(p) => {
                self.preview = Some(*p);
                Vec::new()
            }
            Event::Policy(p) => {
                self.policy = p;
                let n = self.pk_count();
                if self.play.start > n {
                    self.play.start = 0;
                }
                Vec::new()
            }
            // The runtime turns a loaded policy into `Event::Policy`.
            Event::PolicyLoaded(_) => Vec::new(),
            Event::Notice(n) => vec![self.notice(n)],
            Event::Store(listing) => self.on_store(listing),
            Event::Tick => Vec::new(),
        }
    }

    fn on_tick(&mut self, mut tick: RobotTick) -> Vec<Effect> {
        let seen = std::mem::take(&mut tick.seen);
        self.seen.observed = seen.observed;
        if seen.frame.is_some() {
            self.seen.frame = seen.frame;
        }
        if seen.reconstruction.is_some() {
            self.seen.reconstruction = seen.reconstruction;
        }
        self.link.last_state_s = Some(self.now_s);
        self.link.down = None;
        self.mode = tick.mode;
        self.paused = tick.paused;
        self.safety = tick.safety.clone();
        self.estopped = tick.estopped;
        self.jitter_s.push_back(tick.jitter_s);
        while self.jitter_s.len() > HISTORY_TICKS {
            self.jitter_s.pop_front();
        }
        if self.play.running && tick.mode == ModeKind::Play {
            self.play.on_tick(&tick, &self.profile);
        }
        self.history.push_back(tick);
        while self.history.len() > HISTORY_TICKS {
            self.history.pop_front();
        }
        Vec::new()
    }

    fn on_control(&mut self, n: ControlNotice) -> Vec<Effect> {
        match n {
            ControlNotice::Homed { mode } => {
                self.mode = mode;
                match self.pending.take() {
                    Some(p) => {
                        self.recording = Some(RecordingView {
                            id: None,
                            started_s: self.now_s,
                            synced_messages: 0,
                            policy_run: p.policy_run,
                        });
                        vec![Effect::StartRecording {
                            labels: p.labels,
                            device: p.device,
                            policy_run: p.policy_run,
                        }]
                    }
                    None => Vec::new(),
                }
            }
            ControlNotice::Done { mode, ticks } => {
                self.mode = ModeKind::Idle;
                let mut out = vec![self.notice(Notice::info(format!(
                    "{} ended after {ticks} ticks",
                    match mode {
                        ModeKind::Play => "play",
                        _ => "teleoperation",
                    }
                )))];
                match mode {
                    ModeKind::Play => out.extend(self.finish_play()),
                    _ if self.recording.is_some() => {
                        out.extend(self.act(Action::RecordStop { labels: None }))
                    }
                    _ => {}
                }
                out
            }
            ControlNotice::LinkDown { reason } => {
                let first = self.link.down.is_none();
                self.link.down = Some(reason.clone());
                if first {
                    vec![self.notice(Notice::warn(format!("robot link down: {reason}")))]
                } else {
                    Vec::new()
                }
            }
            ControlNotice::LinkUp => {
                self.link.down = None;
                vec![self.notice(Notice::info("robot link up"))]
            }
            ControlNotice::Failed { reason } => {
                self.pending = None;
                vec![self.notice(Notice::error(reason))]
            }
            ControlNotice::Priority { promotion: p } => {
                let line = p.describe("the control loop");
                self.link.realtime = Some(p.is_realtime());
                vec![self.notice(if p.is_realtime() {
                    Notice::info(line)
                } else {
                    Notice::warn(line)
                })]
            }
            ControlNotice::CpuWake { standing } => {
                let line = standing.describe();
                vec![self.notice(match standing {
                    WakeStanding::Refused { .. } => Notice::warn(line),
                    _ => Notice::info(line),
                })]
            }
            ControlNotice::PlayRefused { reason } => {
                self.play.running = false;
                self.pending = None;
                self.mode = ModeKind::Idle;
                vec![self.notice(Notice::error(format!("cannot play: {reason}")))]
            }
        }
    }

    /// Carry out one action.
    pub fn act(&mut self, action: Action) -> Vec<Effect> {
        match action {
            Action::ShowTab(t) => {
                self.tab = t;
                Vec::new()
            }
            Action::NextTab => {
                self.tab = Tab::ALL[(self.tab.index() + 1) % Tab::ALL.len()];
                Vec::new()
            }
            Action::PrevTab => {
                self.tab = Tab::ALL[(self.tab.index() + Tab::ALL.len() - 1) % Tab::ALL.len()];
                Vec::new()
            }
            Action::ToggleHelp => {
                self.popup = match self.popup {
                    Some(Popup::Help) => None,
                    _ => Some(Popup::Help),
                };
                Vec::new()
            }
            Action::ClosePopup => {
                // Skipping the label form keeps the episode as it is.
                self.popup = None;
                Vec::new()
            }
            Action::Quit => self.quit(),
            Action::QuitNow => self.quit_now(),
            Action::Confirm(yes) => self.confirm(yes),
            Action::EStop => self.estop(),
            Action::ResetEStop => {
                self.estopped = false;
                let n = self.notice(Notice::info("e-stop released"));
                vec![n, Effect::Control(ControlCmd::EStop(false))]
            }
            Action::TogglePause => {
                self.paused = !self.paused;
                vec![Effect::Control(ControlCmd::Pause(self.paused))]
            }
            Action::RecordStart { ticks } => self.record_start(ticks),
            Action::RecordStop { labels } => self.record_stop(labels),
            Action::RecordDiscard => self.record_discard(),
            Action::ReRecord => self.rerecord(),
            Action::Param { name, change } => self.change_param(&name, change),
            Action::CycleSource => self.cycle_source(),
            Action::SetSource(name) => self.set_source(&name),
            Action::Jog(deltas) => self.jog(deltas),
            Action::JogSteps(steps) => self.jog_steps(&steps),
            Action::RecordToggle => self.record_toggle(),
            Action::SelectEpisode(d) => self.select_episode(d),
            Action::ToggleExclude => self.toggle_exclude(),
            Action::DeleteEpisode => self.delete_episode(),
            Action::VerifyEpisode => self.verify_episode(),
            Action::RelabelEpisode => self.relabel_episode(),
            Action::StoreList => self.store_list(),
            Action::CalibrateTracker => vec![Effect::CalibrateTracker],
            Action::StorePull(ids) => self.store_pull(ids),
            Action::TrainStart { epochs, scratch } => self.train_start(epochs, scratch),
            Action::TrainCancel => self.train_cancel(),
            Action::CycleColourLabel => self.cycle_colour_label(),
            Action::PlayToggle => {
                if self.play.running {
                    self.play_stop()
                } else {
                    self.play_start(None, None)
                }
            }
            Action::PlayStart { p, ticks } => self.play_start(p, ticks),
            Action::PlayStop => self.play_stop(),
            Action::ToggleOnline => self.toggle_online(),
            Action::ToggleTermA => self.toggle_term_a(),
            Action::SetOnline(on) => {
                if self.play.online != on {
                    self.toggle_online()
                } else {
                    Vec::new()
                }
            }
            Action::SetTermA(on) => {
                if self.play.term_a != on {
                    self.toggle_term_a()
                } else {
                    Vec::new()
                }
            }
            Action::ResetP => self.reset_p(),
            Action::CycleStartP(d) => self.cycle_start_p(d),
            Action::MovePick(dx, dy) => self.move_pick(dx, dy),
            Action::Alpha(cost, change) => self.alpha(cost, change),
            Action::AlphaForce(change) => self.alpha_force(change),
            Action::AlphaSpeed(change) => self.alpha_speed(change),
            Action::FormChar(c) => self.form_char(c),
            Action::FormBackspace => self.form_backspace(),
            Action::FormNext => self.form_move(1),
            Action::FormPrev => self.form_move(FORM_FIELDS.len() - 1),
            Action::FormSubmit => self.form_submit(),
            Action::Status => {
                let text = format!(
                    "mode {:?}, recording {}, training {}, playing {}, e-stop {}, source {}, alpha force {:+.2} speed {:+.2}",
                    self.mode,
                    self.recording.is_some(),
                    self.trainer.running,
                    self.play.running,
                    self.estopped,
                    self.active_source().map_or("none", |s| s.name),
                    self.play.alpha_force,
                    self.play.alpha_speed
                );
                vec![self.notice(Notice::info(text))]
            }
        }
    }

    fn quit(&mut self) -> Vec<Effect> {
        if self.recording.is_some() || self.trainer.running || self.pending.is_some() {
            self.popup = Some(Popup::ConfirmQuit);
            Vec::new()
        } else {
            self.quit_now()
        }
    }

    fn quit_now(&mut self) -> Vec<Effect> {
        self.should_quit = true;
        let mut out = Vec::new();
        if self.recording.is_some() {
            out.push(self.finish_recording(
                true,
                BTreeMap::new(),
                Outcome::Aborted,
                "station quit while recording".into(),
            ));
        }
        if self.trainer.running {
            out.push(Effect::CancelTraining);
        }
        out.push(Effect::SaveSettings);
        out.push(Effect::Control(ControlCmd::Quit));
        out.push(Effect::Quit);
        out
    }

    fn confirm(&mut self, yes: bool) -> Vec<Effect> {
        match self.popup.take() {
            Some(Popup::ConfirmQuit) if yes => self.quit_now(),
            Some(Popup::ConfirmDelete(id)) if yes => {
                let n = self.notice(Notice::info(format!("deleting {id}")));
                vec![n, Effect::DeleteEpisode(id)]
            }
            _ => Vec::new(),
        }
    }

    fn estop(&mut self) -> Vec<Effect> {
        self.estopped = true;
        let n = self.notice(Notice::warn(
            "E-STOP latched: commands are refused until reset",
        ));
        let mut out = vec![n, Effect::Control(ControlCmd::EStop(true))];
        if self.play.running {
            out.extend(self.finish_play());
            out.push(Effect::Control(ControlCmd::Idle));
        }
        out
    }

    /// The effect that closes the recording in progress, up to the last
    /// state the station saw.
    fn finish_recording(
        &self,
        keep: bool,
        labels: BTreeMap<String, String>,
        outcome: Outcome,
        notes: String,
    ) -> Effect {
        Effect::FinishRecording {
            keep,
            labels,
            outcome,
            notes,
            until_stamp_s: self.history.back().map(|t| t.stamp_s),
        }
    }

    fn remember_form(&mut self, form: &LabelForm) {
        self.settings.last_task = form.task.clone();
        self.settings.last_labels = form.labels.clone();
        self.settings.last_notes = form.notes.clone();
    }
}

#[cfg(test)]
pub(crate) mod tests;
