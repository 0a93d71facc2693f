//! The station's state and its one update function. [`App::update`] takes
//! an [`Event`], changes the state and returns the [`Effect`]s the runtime
//! carries out; it does no I/O, so every key is tested with a test clock.

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use crossterm::event::{KeyCode, KeyEvent, KeyEventKind, KeyModifiers};

use super::event::{
    Action, AlphaChange, ControlCmd, ControlNotice, Effect, Event, LabelForm, ModeKind, Notice,
    PStart, PolicyInfo, RecordingNotice, RobotTick, SourceSpec, Tab, TrainerEvent,
};
use super::settings::StationSettingsV1;
use crate::clock::Clock;
use crate::episode::align::{is_training_episode, EXCLUDE_LABEL};
use crate::episode::meta::{EpisodeInfo, Outcome};
use crate::link::safety::SafetyCounts;
use crate::model::pb::{PbTerms, StyleCost, StyleTerm};
use crate::profile::{RobotProfile, SignalKind};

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

/// The label form being edited.
#[derive(Debug, Clone, PartialEq)]
pub struct FormState {
    /// Episode being labelled.
    pub episode: String,
    /// The values.
    pub form: LabelForm,
    /// Field with the cursor: 0 task, 1 labels, 2 outcome, 3 notes.
    pub field: usize,
    /// Why the last submit failed.
    pub error: Option<String>,
}

/// Names of the form's fields, in order.
pub const FORM_FIELDS: [&str; 4] = ["task", "labels (k=v,...)", "outcome", "notes"];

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

/// The Play tab's state.
#[derive(Debug, Clone, PartialEq)]
pub struct PlayView {
    /// Starting `p`: 0 the origin, k the k-th `p_k` of the policy.
    pub start: usize,
    /// Online PB update.
    pub online: bool,
    /// Term A on.
    pub term_a: bool,
    /// The force alpha (tension cost).
    pub alpha_force: f64,
    /// The speed alpha (velocity cost).
    pub alpha_speed: f64,
    /// The velocity cost the profile has (lvelocity or jvelocity).
    pub speed_cost: Option<StyleCost>,
    /// The force cost, if the profile has tensions.
    pub force_cost: Option<StyleCost>,
    /// Playing now.
    pub running: bool,
    /// `p` of every tick of this run.
    pub trail: VecDeque<Vec<f64>>,
    /// PB terms of every tick of this run.
    pub terms: VecDeque<PbTerms>,
    /// Sum of the tension channels per tick of this run [N].
    pub tension: VecDeque<f64>,
    /// Mean tension of the last finished run [N].
    pub last_mean_tension_n: Option<f64>,
    /// A starting `p` picked in the PB plot.
    pub picked: Option<Vec<f64>>,
}

impl PlayView {
    /// The style terms the alphas make (zero alphas left out).
    pub fn style(&self) -> Vec<StyleTerm> {
        let mut out = Vec::new();
        if let Some(c) = self.force_cost {
            if self.alpha_force != 0.0 {
                out.push(StyleTerm {
                    cost: c,
                    alpha: self.alpha_force,
                });
            }
        }
        if let Some(c) = self.speed_cost {
            if self.alpha_speed != 0.0 {
                out.push(StyleTerm {
                    cost: c,
                    alpha: self.alpha_speed,
                });
            }
        }
        out
    }
}

/// The robot link as the status bar shows it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LinkView {
    /// Station time of the last state [s].
    pub last_state_s: Option<f64>,
    /// Why it is down, when it is.
    pub down: Option<String>,
}

/// The whole station state.
pub struct App {
    /// Robot name.
    pub robot: String,
    /// Its profile.
    pub profile: Arc<RobotProfile>,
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
    /// Teleoperation source.
    pub source: SourceSpec,
    /// Persisted settings.
    pub settings: StationSettingsV1,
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
    /// The selected episode's ticks (or the demonstration a play run is
    /// compared with).
    pub preview: Option<super::event::Preview>,
    /// Trainer.
    pub trainer: TrainerView,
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

pub use super::drive::home_ticks;

impl App {
    /// A station for robot `robot` with `profile`, timed by `clock`.
    pub fn new(
        robot: &str,
        profile: Arc<RobotProfile>,
        clock: Arc<dyn Clock>,
        settings: StationSettingsV1,
        interactive: bool,
    ) -> Self {
        let has = |k: SignalKind| !profile.indices_of_kind(k).is_empty();
        let speed_cost = if has(SignalKind::MuscleLength) {
            Some(StyleCost::Lvelocity)
        } else if has(SignalKind::JointAngle) {
            Some(StyleCost::Jvelocity)
        } else {
            None
        };
        let force_cost = has(SignalKind::MuscleTension).then_some(StyleCost::Tension);
        let source = if profile.tendon_params().is_some() {
            SourceSpec::Scripted {
                f_style_n: settings.f_style_n,
                beta: settings.beta,
            }
        } else {
            SourceSpec::Jog
        };
        Self {
            robot: robot.to_string(),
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
            preview: None,
            trainer: TrainerView::default(),
            policy: None,
            play: PlayView {
                start: 0,
                online: false,
                term_a: false,
                alpha_force: 0.0,
                alpha_speed: 0.0,
                speed_cost,
                force_cost,
                running: false,
                trail: VecDeque::new(),
                terms: VecDeque::new(),
                tension: VecDeque::new(),
                last_mean_tension_n: None,
                picked: None,
            },
            safety: SafetyCounts::default(),
            estopped: false,
            log: VecDeque::new(),
            jitter_s: VecDeque::new(),
            should_quit: false,
            settings,
            profile,
        }
    }

    /// Age of the last state [s], if any came.
    pub fn state_age_s(&self) -> Option<f64> {
        self.link.last_state_s.map(|t| (self.now_s - t).max(0.0))
    }

    /// Whether the link looks healthy (a state within the profile's timeout).
    pub fn link_ok(&self) -> bool {
        self.link.down.is_none()
            && self
                .state_age_s()
                .is_some_and(|a| a <= self.profile.state_timeout_s.max(0.5))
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

    /// The starting `p` chosen on the Play tab, as a request.
    pub fn start_p(&self) -> PStart {
        let n = self.policy.as_ref().map_or(0, |p| p.pks.len());
        if self.play.start == n + 1 {
            if let Some(v) = &self.play.picked {
                return PStart::Values(v.clone());
            }
        }
        match self
            .policy
            .as_ref()
            .and_then(|p| p.pks.get(self.play.start.checked_sub(1)?))
        {
            Some((id, _, _)) => PStart::Episode(id.clone()),
            None => PStart::Origin,
        }
    }

    /// The starting `p`'s values, when the policy is known.
    pub fn start_p_values(&self) -> Option<Vec<f64>> {
        let policy = self.policy.as_ref()?;
        let dim = policy.pks.first().map_or(0, |(_, _, p)| p.len());
        Some(match self.start_p() {
            PStart::Episode(id) => policy
                .pks
                .iter()
                .find(|(i, _, _)| *i == id)
                .map(|(_, _, p)| p.clone())
                .unwrap_or_else(|| vec![0.0; dim]),
            PStart::Values(v) => v,
            PStart::Origin => vec![0.0; dim],
        })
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

    /// The training episode whose `p_k` is nearest the starting `p`.
    fn nearest_demo(&self, p: &PStart) -> Option<String> {
        let policy = self.policy.as_ref()?;
        if let PStart::Episode(id) = p {
            return Some(id.clone());
        }
        let p0 = match p {
            PStart::Values(v) => v.clone(),
            _ => vec![0.0; policy.pks.first().map_or(0, |(_, _, p)| p.len())],
        };
        let dist = |q: &[f64]| -> f64 { q.iter().zip(&p0).map(|(a, b)| (a - b) * (a - b)).sum() };
        policy
            .pks
            .iter()
            .min_by(|a, b| dist(&a.2).total_cmp(&dist(&b.2)))
            .map(|(id, _, _)| id.clone())
    }

    fn notice(&mut self, n: Notice) -> Effect {
        self.log.push_back(n.clone());
        while self.log.len() > LOG_LINES {
            self.log.pop_front();
        }
        Effect::Emit(n)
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
                let n = self.policy.as_ref().map_or(0, |p| p.pks.len());
                if self.play.start > n {
                    self.play.start = 0;
                }
                Vec::new()
            }
            Event::Notice(n) => vec![self.notice(n)],
            Event::Tick => Vec::new(),
        }
    }

    fn on_tick(&mut self, tick: RobotTick) -> Vec<Effect> {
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
            if let Some(p) = &tick.p {
                self.play.trail.push_back(p.clone());
            }
            if let Some(t) = &tick.pb_terms {
                self.play.terms.push_back(t.clone());
            }
            let idx = self.profile.indices_of_kind(SignalKind::MuscleTension);
            if !idx.is_empty() {
                let sum: f64 = idx.iter().filter_map(|&i| tick.state.get(i)).sum();
                self.play.tension.push_back(sum);
            }
            for q in [&mut self.play.trail] {
                while q.len() > TRAIL_POINTS {
                    q.pop_front();
                }
            }
            while self.play.terms.len() > HISTORY_TICKS {
                self.play.terms.pop_front();
            }
            while self.play.tension.len() > HISTORY_TICKS {
                self.play.tension.pop_front();
            }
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
        }
    }

    fn on_recording(&mut self, n: RecordingNotice) -> Vec<Effect> {
        match n {
            RecordingNotice::Started { id } => {
                if let Some(r) = self.recording.as_mut() {
                    r.id = Some(id.clone());
                }
                vec![self.notice(Notice::info(format!("recording {id}")))]
            }
            RecordingNotice::Synced { messages } => {
                if let Some(r) = self.recording.as_mut() {
                    r.synced_messages = messages;
                }
                Vec::new()
            }
            RecordingNotice::Kept {
                id,
                messages,
                duration_s,
            } => {
                let policy_run = self.recording.take().is_some_and(|r| r.policy_run);
                if !policy_run {
                    self.last_kept = Some(id.clone());
                }
                vec![self.notice(Notice::info(format!(
                    "kept {id}: {messages} messages, {:.1} s",
                    duration_s.unwrap_or(0.0)
                )))]
            }
            RecordingNotice::Discarded { id } => {
                self.recording = None;
                vec![self.notice(Notice::info(format!("discarded {id}")))]
            }
            RecordingNotice::Failed { reason } => {
                self.recording = None;
                vec![self.notice(Notice::error(format!("recording failed: {reason}")))]
            }
        }
    }

    fn on_trainer(&mut self, t: TrainerEvent) -> Vec<Effect> {
        match t {
            TrainerEvent::Started {
                episodes,
                labels,
                epochs,
            } => {
                self.trainer = TrainerView {
                    running: true,
                    epochs,
                    labels,
                    last_result: None,
                    ..TrainerView::default()
                };
                let n = episodes.len();
                self.trainer.episodes = episodes;
                vec![self.notice(Notice::info(format!(
                    "training on {n} episodes for {epochs} epochs"
                )))]
            }
            TrainerEvent::Progress {
                epoch,
                epochs,
                loss,
                eta_s,
                pks,
            } => {
                self.trainer.epoch = epoch;
                self.trainer.epochs = epochs;
                self.trainer.eta_s = eta_s;
                self.trainer.loss.push((epoch, loss));
                self.trainer.pks = pks;
                Vec::new()
            }
            TrainerEvent::Finished {
                checkpoint,
                final_loss,
                wall_s,
            } => {
                self.trainer.running = false;
                let text = format!(
                    "trained: loss {final_loss:.3e} in {wall_s:.0} s; {} is the current policy",
                    checkpoint.display()
                );
                self.trainer.last_result = Some(text.clone());
                vec![self.notice(Notice::info(text))]
            }
            TrainerEvent::Cancelled => {
                self.trainer.running = false;
                self.trainer.last_result = Some("cancelled; the last checkpoint stays".into());
                vec![self.notice(Notice::info("training cancelled"))]
            }
            TrainerEvent::Failed { reason } => {
                self.trainer.running = false;
                self.trainer.last_result = Some(format!("failed: {reason}"));
                vec![self.notice(Notice::error(format!("training failed: {reason}")))]
            }
        }
    }

    fn finish_play(&mut self) -> Vec<Effect> {
        if !self.play.running {
            return Vec::new();
        }
        self.play.running = false;
        let n = self.play.tension.len();
        self.play.last_mean_tension_n =
            (n > 0).then(|| self.play.tension.iter().sum::<f64>() / n as f64);
        let mut out = Vec::new();
        if let Some(t) = self.play.last_mean_tension_n {
            out.push(self.notice(Notice::info(format!(
                "play ended: {n} ticks, mean tension {t:.1} N"
            ))));
        }
        if self.recording.is_some() {
            out.push(Effect::FinishRecording {
                keep: true,
                labels: BTreeMap::new(),
                outcome: Outcome::Unknown,
                notes: String::new(),
            });
        }
        self.pending = None;
        out
    }

    fn source_labels(&self) -> (BTreeMap<String, String>, String) {
        match self.source {
            SourceSpec::Scripted { f_style_n, beta } => (
                BTreeMap::from([
                    ("f_style".to_string(), format!("{f_style_n}")),
                    ("beta".to_string(), format!("{beta}")),
                ]),
                "scripted-tendon".into(),
            ),
            SourceSpec::Jog => (BTreeMap::new(), "keyboard".into()),
        }
    }

    fn set_source_style(&mut self, f_style_n: f64, beta: f64) -> Vec<Effect> {
        let f_style_n = f_style_n.clamp(0.0, 3000.0);
        let beta = (beta * 1000.0).round().clamp(10.0, 1000.0) / 1000.0;
        self.source = SourceSpec::Scripted { f_style_n, beta };
        self.settings.f_style_n = f_style_n;
        self.settings.beta = beta;
        let mut out = vec![Effect::SaveSettings];
        if self.mode == ModeKind::Teleop || self.pending.is_some() {
            out.push(Effect::Control(ControlCmd::SetSourceStyle {
                f_style_n,
                beta,
            }));
        }
        out
    }

    fn change_alpha(&mut self, force: bool, change: AlphaChange) -> Vec<Effect> {
        let step = self.settings.alpha_step;
        let slot = if force {
            &mut self.play.alpha_force
        } else {
            &mut self.play.alpha_speed
        };
        let v = match change {
            AlphaChange::By(d) => *slot + d,
            AlphaChange::To(v) => v,
            AlphaChange::StepUp => *slot + step,
            AlphaChange::StepDown => *slot - step,
        };
        // Round to the step's precision so repeated steps land on zero exactly.
        *slot = (v * 1e6).round() / 1e6;
        let text = format!(
            "alpha: force {:+.2}, speed {:+.2}",
            self.play.alpha_force, self.play.alpha_speed
        );
        let text = if self.play.running && !self.play.online {
            format!("{text} (applies from the next run; o turns the online update on)")
        } else {
            text
        };
        let mut out = vec![self.notice(Notice::info(text))];
        if self.play.running {
            out.push(Effect::Control(ControlCmd::SetStyle(self.play.style())));
        }
        out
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
            Action::Quit => {
                if self.recording.is_some() || self.trainer.running || self.pending.is_some() {
                    self.popup = Some(Popup::ConfirmQuit);
                    Vec::new()
                } else {
                    self.act(Action::QuitNow)
                }
            }
            Action::QuitNow => {
                self.should_quit = true;
                let mut out = Vec::new();
                if self.recording.is_some() {
                    out.push(Effect::FinishRecording {
                        keep: true,
                        labels: BTreeMap::new(),
                        outcome: Outcome::Aborted,
                        notes: "station quit while recording".into(),
                    });
                }
                if self.trainer.running {
                    out.push(Effect::CancelTraining);
                }
                out.push(Effect::SaveSettings);
                out.push(Effect::Control(ControlCmd::Quit));
                out.push(Effect::Quit);
                out
            }
            Action::Confirm(yes) => match self.popup.take() {
                Some(Popup::ConfirmQuit) if yes => self.act(Action::QuitNow),
                Some(Popup::ConfirmDelete(id)) if yes => {
                    let n = self.notice(Notice::info(format!("deleting {id}")));
                    vec![n, Effect::DeleteEpisode(id)]
                }
                _ => Vec::new(),
            },
            Action::EStop => {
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
            Action::ResetEStop => {
                self.estopped = false;
                let n = self.notice(Notice::info("e-stop released"));
                vec![n, Effect::Control(ControlCmd::EStop(false))]
            }
            Action::RecordStart { ticks } => {
                if let Some(busy) = self.busy_control() {
                    return vec![self.notice(Notice::warn(format!("already {busy}")))];
                }
                if self.estopped {
                    return vec![self.notice(Notice::warn("e-stop latched: reset it first (E)"))];
                }
                let (labels, device) = self.source_labels();
                self.pending = Some(PendingRecording {
                    labels,
                    device,
                    policy_run: false,
                });
                let ticks = ticks.or(match self.source {
                    SourceSpec::Scripted { .. } if self.settings.episode_ticks > 0 => {
                        Some(self.settings.episode_ticks)
                    }
                    _ => None,
                });
                self.mode = ModeKind::Homing;
                let n = self.notice(Notice::info("homing, then recording"));
                vec![
                    n,
                    Effect::Control(ControlCmd::Teleop {
                        source: self.source,
                        home_ticks: home_ticks(&self.profile),
                        ticks,
                    }),
                ]
            }
            Action::RecordStop { labels } => {
                if self.recording.is_none() && self.pending.is_none() {
                    return vec![self.notice(Notice::warn("not recording"))];
                }
                if self.pending.take().is_some() && self.recording.is_none() {
                    self.mode = ModeKind::Idle;
                    return vec![
                        self.notice(Notice::info("recording cancelled while homing")),
                        Effect::Control(ControlCmd::Idle),
                    ];
                }
                let (mut set, _) = self.source_labels();
                let (outcome, notes) = match &labels {
                    Some(form) => match form.label_map() {
                        Ok(m) => {
                            set.extend(m);
                            (form.outcome.unwrap_or(Outcome::Unknown), form.notes.clone())
                        }
                        Err(e) => return vec![self.notice(Notice::error(format!("labels: {e}")))],
                    },
                    None => (Outcome::Unknown, String::new()),
                };
                if labels.is_none() && self.interactive {
                    if let Some(id) = self.recording.as_ref().and_then(|r| r.id.clone()) {
                        self.popup = Some(Popup::Form(FormState {
                            episode: id,
                            form: self.settings.last_form(),
                            field: 0,
                            error: None,
                        }));
                    }
                }
                if let Some(form) = &labels {
                    self.remember_form(form);
                }
                self.mode = ModeKind::Idle;
                vec![
                    Effect::Control(ControlCmd::Idle),
                    Effect::FinishRecording {
                        keep: true,
                        labels: set,
                        outcome,
                        notes,
                    },
                ]
            }
            Action::RecordDiscard => {
                if self.recording.is_none() && self.pending.is_none() {
                    return vec![self.notice(Notice::warn("not recording"))];
                }
                self.pending = None;
                self.mode = ModeKind::Idle;
                let mut out = vec![Effect::Control(ControlCmd::Idle)];
                if self.recording.is_some() {
                    out.push(Effect::FinishRecording {
                        keep: false,
                        labels: BTreeMap::new(),
                        outcome: Outcome::Aborted,
                        notes: String::new(),
                    });
                }
                out
            }
            Action::ReRecord => {
                let Some(id) = self.last_kept.take() else {
                    return vec![self.notice(Notice::warn("no episode recorded yet to redo"))];
                };
                if let Some(busy) = self.busy_control() {
                    self.last_kept = Some(id);
                    return vec![self.notice(Notice::warn(format!("already {busy}")))];
                }
                let mut out = vec![
                    self.notice(Notice::info(format!("re-recording: {id} removed"))),
                    Effect::DeleteEpisode(id),
                ];
                out.extend(self.act(Action::RecordStart { ticks: None }));
                out
            }
            Action::ForceStyle(d) => match self.source {
                SourceSpec::Scripted { f_style_n, beta } => {
                    self.set_source_style(f_style_n + d, beta)
                }
                SourceSpec::Jog => {
                    vec![self.notice(Notice::warn(
                        "force style: switch to the scripted demonstrator (s)",
                    ))]
                }
            },
            Action::BetaStyle(d) => match self.source {
                SourceSpec::Scripted { f_style_n, beta } => {
                    self.set_source_style(f_style_n, beta + d)
                }
                SourceSpec::Jog => {
                    vec![self.notice(Notice::warn(
                        "beta: switch to the scripted demonstrator (s)",
                    ))]
                }
            },
            Action::SetJog(jog) => {
                if (self.source == SourceSpec::Jog) != jog {
                    self.act(Action::CycleSource)
                } else {
                    Vec::new()
                }
            }
            Action::SetStyle { f_style_n, beta } => match self.source {
                SourceSpec::Scripted {
                    f_style_n: f0,
                    beta: b0,
                } => self.set_source_style(f_style_n.unwrap_or(f0), beta.unwrap_or(b0)),
                SourceSpec::Jog => {
                    vec![self.notice(Notice::warn(
                        "styles: switch to the scripted demonstrator (s)",
                    ))]
                }
            },
            Action::SetOnline(on) => {
                if self.play.online != on {
                    self.act(Action::ToggleOnline)
                } else {
                    Vec::new()
                }
            }
            Action::SetTermA(on) => {
                if self.play.term_a != on {
                    self.act(Action::ToggleTermA)
                } else {
                    Vec::new()
                }
            }
            Action::CycleSource => {
                if self.busy_control().is_some() {
                    return vec![self.notice(Notice::warn("stop first to change the source"))];
                }
                self.source = match self.source {
                    SourceSpec::Scripted { .. } => SourceSpec::Jog,
                    SourceSpec::Jog if self.profile.tendon_params().is_some() => {
                        SourceSpec::Scripted {
                            f_style_n: self.settings.f_style_n,
                            beta: self.settings.beta,
                        }
                    }
                    SourceSpec::Jog => SourceSpec::Jog,
                };
                Vec::new()
            }
            Action::Jog { theta_deg, force_n } => {
                if self.source != SourceSpec::Jog {
                    return vec![self.notice(Notice::warn("jog: switch to keyboard jog (s)"))];
                }
                vec![Effect::Control(ControlCmd::Jog { theta_deg, force_n })]
            }
            Action::SelectEpisode(d) => {
                let n = self.episodes.len();
                if n > 0 {
                    self.selected =
                        (self.selected as i64 + d as i64).clamp(0, n as i64 - 1) as usize;
                }
                self.want_preview()
            }
            Action::ToggleExclude => {
                let Some(e) = self.selected_episode() else {
                    return Vec::new();
                };
                let id = e.id.clone();
                let excluded = e.meta.labels.get(EXCLUDE_LABEL).map(String::as_str) == Some("true");
                vec![if excluded {
                    Effect::Relabel {
                        id,
                        set: BTreeMap::new(),
                        remove: vec![EXCLUDE_LABEL.into()],
                        outcome: None,
                        notes: None,
                    }
                } else {
                    Effect::Relabel {
                        id,
                        set: BTreeMap::from([(EXCLUDE_LABEL.to_string(), "true".to_string())]),
                        remove: Vec::new(),
                        outcome: None,
                        notes: None,
                    }
                }]
            }
            Action::DeleteEpisode => {
                if let Some(e) = self.selected_episode() {
                    self.popup = Some(Popup::ConfirmDelete(e.id.clone()));
                }
                Vec::new()
            }
            Action::VerifyEpisode => match self.selected_episode() {
                Some(e) => vec![Effect::VerifyEpisode(e.id.clone())],
                None => Vec::new(),
            },
            Action::RelabelEpisode => {
                if let Some(e) = self.selected_episode() {
                    let mut labels = e.meta.labels.clone();
                    let task = labels.remove("task").unwrap_or_default();
                    let others = labels
                        .iter()
                        .map(|(k, v)| format!("{k}={v}"))
                        .collect::<Vec<_>>()
                        .join(",");
                    self.popup = Some(Popup::Form(FormState {
                        episode: e.id.clone(),
                        form: LabelForm {
                            task,
                            labels: others,
                            outcome: Some(e.outcome),
                            notes: e.notes.clone(),
                        },
                        field: 0,
                        error: None,
                    }));
                }
                Vec::new()
            }
            Action::TrainStart { epochs } => {
                if self.trainer.running {
                    return vec![self.notice(Notice::warn("already training"))];
                }
                if self.training_episodes() == 0 {
                    return vec![self.notice(Notice::warn(
                        "no training episodes yet: record demonstrations first (Capture tab)",
                    ))];
                }
                let epochs = epochs.unwrap_or(self.settings.epochs).max(1);
                self.trainer.running = true;
                self.trainer.last_result = None;
                vec![Effect::StartTraining { epochs }]
            }
            Action::TrainCancel => {
                if !self.trainer.running {
                    return vec![self.notice(Notice::warn("not training"))];
                }
                vec![Effect::CancelTraining]
            }
            Action::CycleColourLabel => {
                let mut keys: Vec<String> = self
                    .trainer
                    .labels
                    .iter()
                    .chain(
                        self.policy
                            .iter()
                            .flat_map(|p| p.pks.iter().map(|(_, l, _)| l)),
                    )
                    .flat_map(|l| l.keys().cloned())
                    .collect();
                keys.sort();
                keys.dedup();
                if !keys.is_empty() {
                    let i = keys
                        .iter()
                        .position(|k| *k == self.settings.colour_label)
                        .map_or(0, |i| (i + 1) % keys.len());
                    self.settings.colour_label = keys[i].clone();
                }
                vec![Effect::SaveSettings]
            }
            Action::PlayStart { p, ticks } => {
                if let Some(busy) = self.busy_control() {
                    return vec![self.notice(Notice::warn(format!("already {busy}")))];
                }
                if self.policy.is_none() {
                    return vec![
                        self.notice(Notice::warn("no policy yet: train one first (Train tab)"))
                    ];
                }
                if self.estopped {
                    return vec![self.notice(Notice::warn("e-stop latched: reset it first (E)"))];
                }
                let p = p.unwrap_or_else(|| self.start_p());
                let style = self.play.style();
                let mut labels = BTreeMap::from([
                    ("online".to_string(), self.play.online.to_string()),
                    ("term_a".to_string(), self.play.term_a.to_string()),
                ]);
                for t in &style {
                    labels.insert(format!("alpha_{}", t.cost.name()), format!("{}", t.alpha));
                }
                if let PStart::Episode(id) = &p {
                    labels.insert("p_from".into(), id.clone());
                }
                self.pending = Some(PendingRecording {
                    labels,
                    device: "policy".into(),
                    policy_run: true,
                });
                self.play.running = true;
                self.play.trail.clear();
                self.play.terms.clear();
                self.play.tension.clear();
                self.mode = ModeKind::Homing;
                let reference = self.nearest_demo(&p);
                let mut out = vec![Effect::StartPlay {
                    p,
                    online: self.play.online,
                    term_a: self.play.term_a,
                    style,
                    ticks,
                }];
                if let Some(id) = reference {
                    out.push(Effect::LoadPreview(id));
                }
                out
            }
            Action::PlayStop => {
                if !self.play.running {
                    return vec![self.notice(Notice::warn("not playing"))];
                }
                self.mode = ModeKind::Idle;
                let mut out = vec![Effect::Control(ControlCmd::Idle)];
                out.extend(self.finish_play());
                out
            }
            Action::TogglePause => {
                self.paused = !self.paused;
                vec![Effect::Control(ControlCmd::Pause(self.paused))]
            }
            Action::ToggleOnline => {
                self.play.online = !self.play.online;
                let mut out = vec![self.notice(Notice::info(format!(
                    "online PB update {}",
                    if self.play.online { "on" } else { "off" }
                )))];
                if self.play.running {
                    out.push(Effect::Control(ControlCmd::SetOnline(self.play.online)));
                    if self.play.online {
                        out.push(Effect::Control(ControlCmd::SetStyle(self.play.style())));
                        out.push(Effect::Control(ControlCmd::SetTermA(self.play.term_a)));
                    }
                }
                out
            }
            Action::ToggleTermA => {
                self.play.term_a = !self.play.term_a;
                let mut out = vec![self.notice(Notice::info(format!(
                    "term A {}",
                    if self.play.term_a { "on" } else { "off" }
                )))];
                if self.play.running {
                    out.push(Effect::Control(ControlCmd::SetTermA(self.play.term_a)));
                }
                out
            }
            Action::ResetP => {
                let Some(p) = self.start_p_values() else {
                    return vec![self.notice(Notice::warn("no policy yet"))];
                };
                self.play.trail.clear();
                if self.play.running {
                    vec![Effect::Control(ControlCmd::SetP(p))]
                } else {
                    Vec::new()
                }
            }
            Action::MovePick(dx, dy) => {
                let Some(mut p) = self.start_p_values() else {
                    return vec![self.notice(Notice::warn("no policy yet"))];
                };
                if let Some(v) = p.get_mut(0) {
                    *v += dx;
                }
                if let Some(v) = p.get_mut(1) {
                    *v += dy;
                }
                self.play.picked = Some(p);
                self.play.start = self.policy.as_ref().map_or(0, |p| p.pks.len()) + 1;
                Vec::new()
            }
            Action::CycleStartP(d) => {
                let n = self.policy.as_ref().map_or(0, |p| p.pks.len())
                    + 1
                    + usize::from(self.play.picked.is_some());
                self.play.start = (self.play.start as i64 + d as i64).rem_euclid(n as i64) as usize;
                Vec::new()
            }
            Action::Alpha(cost, change) => {
                let force = Some(cost) == self.play.force_cost;
                if !force && Some(cost) != self.play.speed_cost {
                    return vec![self.notice(Notice::warn(format!(
                        "profile `{}` has no signals for the {} cost",
                        self.profile.name,
                        cost.name()
                    )))];
                }
                self.change_alpha(force, change)
            }
            Action::AlphaForce(change) => {
                if self.play.force_cost.is_none() {
                    return vec![self.notice(Notice::warn("this robot has no tension signals"))];
                }
                self.change_alpha(true, change)
            }
            Action::AlphaSpeed(change) => {
                if self.play.speed_cost.is_none() {
                    return vec![self.notice(Notice::warn("this robot has no velocity cost"))];
                }
                self.change_alpha(false, change)
            }
            Action::FormChar(c) => {
                if let Some(Popup::Form(f)) = self.popup.as_mut() {
                    match f.field {
                        0 => f.form.task.push(c),
                        1 => f.form.labels.push(c),
                        2 => {
                            f.form.outcome = Some(match f.form.outcome {
                                None | Some(Outcome::Unknown) => Outcome::Success,
                                Some(Outcome::Success) => Outcome::Failure,
                                Some(Outcome::Failure) => Outcome::Aborted,
                                Some(Outcome::Aborted) => Outcome::Unknown,
                            })
                        }
                        _ => f.form.notes.push(c),
                    }
                }
                Vec::new()
            }
            Action::FormBackspace => {
                if let Some(Popup::Form(f)) = self.popup.as_mut() {
                    match f.field {
                        0 => {
                            f.form.task.pop();
                        }
                        1 => {
                            f.form.labels.pop();
                        }
                        2 => f.form.outcome = None,
                        _ => {
                            f.form.notes.pop();
                        }
                    }
                }
                Vec::new()
            }
            Action::FormNext | Action::FormPrev => {
                let d = if action == Action::FormNext { 1 } else { 3 };
                if let Some(Popup::Form(f)) = self.popup.as_mut() {
                    f.field = (f.field + d) % FORM_FIELDS.len();
                }
                Vec::new()
            }
            Action::FormSubmit => {
                let Some(Popup::Form(f)) = self.popup.clone() else {
                    return Vec::new();
                };
                match f.form.label_map() {
                    Ok(set) => {
                        self.popup = None;
                        self.remember_form(&f.form);
                        let old: Vec<String> = self
                            .episodes
                            .iter()
                            .find(|e| e.id == f.episode)
                            .map(|e| {
                                e.meta
                                    .labels
                                    .keys()
                                    .filter(|k| {
                                        !set.contains_key(*k)
                                            && !matches!(
                                                k.as_str(),
                                                "f_style" | "beta" | EXCLUDE_LABEL
                                            )
                                    })
                                    .cloned()
                                    .collect()
                            })
                            .unwrap_or_default();
                        vec![
                            Effect::SaveSettings,
                            Effect::Relabel {
                                id: f.episode,
                                set,
                                remove: old,
                                outcome: f.form.outcome,
                                notes: Some(f.form.notes),
                            },
                        ]
                    }
                    Err(e) => {
                        if let Some(Popup::Form(f)) = self.popup.as_mut() {
                            f.error = Some(e);
                        }
                        Vec::new()
                    }
                }
            }
            Action::Status => {
                let text = format!(
                    "mode {:?}, recording {}, training {}, playing {}, e-stop {}, alpha force {:+.2} speed {:+.2}",
                    self.mode,
                    self.recording.is_some(),
                    self.trainer.running,
                    self.play.running,
                    self.estopped,
                    self.play.alpha_force,
                    self.play.alpha_speed
                );
                vec![self.notice(Notice::info(text))]
            }
        }
    }

    fn remember_form(&mut self, form: &LabelForm) {
        self.settings.last_task = form.task.clone();
        self.settings.last_labels = form.labels.clone();
        self.settings.last_notes = form.notes.clone();
    }
}

/// Which keys are bound where.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    /// Everywhere (no popup).
    Global,
    /// One tab.
    Tab(Tab),
    /// The label form.
    Form,
    /// A yes/no question.
    Confirm,
}

/// One key binding, as the help shows it.
pub struct Binding {
    /// Where it works.
    pub scope: Scope,
    /// The key as shown, e.g. `r`, `Tab`, `Up`.
    pub key: &'static str,
    /// What it does.
    pub what: &'static str,
}

/// Every key binding, for the help popup and the tests. [`App::key_action`]
/// implements exactly these.
pub const KEYS: &[Binding] = &[
    Binding {
        scope: Scope::Global,
        key: "1-4",
        what: "switch tab",
    },
    Binding {
        scope: Scope::Global,
        key: "Tab",
        what: "next tab",
    },
    Binding {
        scope: Scope::Global,
        key: "BackTab",
        what: "previous tab",
    },
    Binding {
        scope: Scope::Global,
        key: "?",
        what: "help: every key",
    },
    Binding {
        scope: Scope::Global,
        key: "q",
        what: "quit (asks while recording or training)",
    },
    Binding {
        scope: Scope::Global,
        key: "x",
        what: "E-STOP (latches)",
    },
    Binding {
        scope: Scope::Global,
        key: "X",
        what: "release the e-stop",
    },
    Binding {
        scope: Scope::Global,
        key: "Space",
        what: "pause / resume the control loop",
    },
    Binding {
        scope: Scope::Tab(Tab::Capture),
        key: "r",
        what: "record (homes first)",
    },
    Binding {
        scope: Scope::Tab(Tab::Capture),
        key: "Enter",
        what: "stop and keep (label form)",
    },
    Binding {
        scope: Scope::Tab(Tab::Capture),
        key: "d",
        what: "stop and discard",
    },
    Binding {
        scope: Scope::Tab(Tab::Capture),
        key: "R",
        what: "re-record the last episode",
    },
    Binding {
        scope: Scope::Tab(Tab::Capture),
        key: "s",
        what: "source: scripted / keyboard jog",
    },
    Binding {
        scope: Scope::Tab(Tab::Capture),
        key: "f",
        what: "force style -",
    },
    Binding {
        scope: Scope::Tab(Tab::Capture),
        key: "F",
        what: "force style +",
    },
    Binding {
        scope: Scope::Tab(Tab::Capture),
        key: "b",
        what: "beta (speed style) -",
    },
    Binding {
        scope: Scope::Tab(Tab::Capture),
        key: "B",
        what: "beta (speed style) +",
    },
    Binding {
        scope: Scope::Tab(Tab::Capture),
        key: "Left",
        what: "jog: angle -5 deg",
    },
    Binding {
        scope: Scope::Tab(Tab::Capture),
        key: "Right",
        what: "jog: angle +5 deg",
    },
    Binding {
        scope: Scope::Tab(Tab::Capture),
        key: "Up",
        what: "jog: force +10 N",
    },
    Binding {
        scope: Scope::Tab(Tab::Capture),
        key: "Down",
        what: "jog: force -10 N",
    },
    Binding {
        scope: Scope::Tab(Tab::Episodes),
        key: "Up",
        what: "select previous",
    },
    Binding {
        scope: Scope::Tab(Tab::Episodes),
        key: "Down",
        what: "select next",
    },
    Binding {
        scope: Scope::Tab(Tab::Episodes),
        key: "l",
        what: "relabel",
    },
    Binding {
        scope: Scope::Tab(Tab::Episodes),
        key: "e",
        what: "exclude from / include in training",
    },
    Binding {
        scope: Scope::Tab(Tab::Episodes),
        key: "Delete",
        what: "delete (asks)",
    },
    Binding {
        scope: Scope::Tab(Tab::Episodes),
        key: "v",
        what: "verify (read every message)",
    },
    Binding {
        scope: Scope::Tab(Tab::Train),
        key: "t",
        what: "train on the included episodes",
    },
    Binding {
        scope: Scope::Tab(Tab::Train),
        key: "c",
        what: "cancel (keeps the last checkpoint)",
    },
    Binding {
        scope: Scope::Tab(Tab::Train),
        key: "g",
        what: "colour the PB plot by the next label",
    },
    Binding {
        scope: Scope::Tab(Tab::Play),
        key: "p",
        what: "play / stop",
    },
    Binding {
        scope: Scope::Tab(Tab::Play),
        key: "F",
        what: "force: stronger (tension alpha -)",
    },
    Binding {
        scope: Scope::Tab(Tab::Play),
        key: "f",
        what: "force: gentler (tension alpha +)",
    },
    Binding {
        scope: Scope::Tab(Tab::Play),
        key: "V",
        what: "speed: faster (velocity alpha -)",
    },
    Binding {
        scope: Scope::Tab(Tab::Play),
        key: "v",
        what: "speed: slower (velocity alpha +)",
    },
    Binding {
        scope: Scope::Tab(Tab::Play),
        key: "o",
        what: "online PB update on / off",
    },
    Binding {
        scope: Scope::Tab(Tab::Play),
        key: "a",
        what: "term A on / off",
    },
    Binding {
        scope: Scope::Tab(Tab::Play),
        key: "z",
        what: "reset p to the start",
    },
    Binding {
        scope: Scope::Tab(Tab::Play),
        key: "[",
        what: "start p: previous (origin, p_k)",
    },
    Binding {
        scope: Scope::Tab(Tab::Play),
        key: "]",
        what: "start p: next",
    },
    Binding {
        scope: Scope::Tab(Tab::Play),
        key: "Left",
        what: "pick the start p in the PB plot: left",
    },
    Binding {
        scope: Scope::Tab(Tab::Play),
        key: "Right",
        what: "pick the start p: right",
    },
    Binding {
        scope: Scope::Tab(Tab::Play),
        key: "Up",
        what: "pick the start p: up",
    },
    Binding {
        scope: Scope::Tab(Tab::Play),
        key: "Down",
        what: "pick the start p: down",
    },
    Binding {
        scope: Scope::Form,
        key: "Tab",
        what: "next field",
    },
    Binding {
        scope: Scope::Form,
        key: "BackTab",
        what: "previous field",
    },
    Binding {
        scope: Scope::Form,
        key: "Space",
        what: "outcome field: next outcome",
    },
    Binding {
        scope: Scope::Form,
        key: "Enter",
        what: "save",
    },
    Binding {
        scope: Scope::Form,
        key: "Esc",
        what: "skip (keep as is)",
    },
    Binding {
        scope: Scope::Confirm,
        key: "y",
        what: "yes",
    },
    Binding {
        scope: Scope::Confirm,
        key: "n",
        what: "no (also Esc)",
    },
];

impl App {
    /// The action a key means here and now (tab, popup), if any.
    pub fn key_action(&self, key: KeyEvent) -> Option<Action> {
        if key.kind == KeyEventKind::Release {
            return None;
        }
        let ctrl = key.modifiers.contains(KeyModifiers::CONTROL);
        if ctrl && key.code == KeyCode::Char('c') {
            return Some(Action::Quit);
        }
        match &self.popup {
            Some(Popup::Form(_)) => {
                return match key.code {
                    KeyCode::Esc => Some(Action::ClosePopup),
                    KeyCode::Enter => Some(Action::FormSubmit),
                    KeyCode::Tab | KeyCode::Down => Some(Action::FormNext),
                    KeyCode::BackTab | KeyCode::Up => Some(Action::FormPrev),
                    KeyCode::Backspace => Some(Action::FormBackspace),
                    KeyCode::Char(c) => Some(Action::FormChar(c)),
                    _ => None,
                }
            }
            Some(Popup::ConfirmQuit) | Some(Popup::ConfirmDelete(_)) => {
                return match key.code {
                    KeyCode::Char('y') | KeyCode::Char('Y') => Some(Action::Confirm(true)),
                    KeyCode::Char('n') | KeyCode::Char('N') | KeyCode::Esc => {
                        Some(Action::Confirm(false))
                    }
                    _ => None,
                }
            }
            Some(Popup::Help) => {
                return match key.code {
                    KeyCode::Esc | KeyCode::Char('?') | KeyCode::Char('q') => {
                        Some(Action::ToggleHelp)
                    }
                    _ => None,
                }
            }
            None => {}
        }
        let global = match key.code {
            KeyCode::Char(c @ '1'..='4') => {
                Some(Action::ShowTab(Tab::ALL[(c as u8 - b'1') as usize]))
            }
            KeyCode::Tab => Some(Action::NextTab),
            KeyCode::BackTab => Some(Action::PrevTab),
            KeyCode::Char('?') => Some(Action::ToggleHelp),
            KeyCode::Char('q') => Some(Action::Quit),
            KeyCode::Char('x') => Some(Action::EStop),
            KeyCode::Char('X') => Some(Action::ResetEStop),
            KeyCode::Char(' ') => Some(Action::TogglePause),
            KeyCode::Esc => Some(Action::ClosePopup),
            _ => None,
        };
        if global.is_some() {
            return global;
        }
        let step_n = self.settings.f_style_step_n;
        match (self.tab, key.code) {
            (Tab::Capture, KeyCode::Char('r')) => Some(Action::RecordStart { ticks: None }),
            (Tab::Capture, KeyCode::Enter) => Some(Action::RecordStop { labels: None }),
            (Tab::Capture, KeyCode::Char('d')) => Some(Action::RecordDiscard),
            (Tab::Capture, KeyCode::Char('R')) => Some(Action::ReRecord),
            (Tab::Capture, KeyCode::Char('s')) => Some(Action::CycleSource),
            (Tab::Capture, KeyCode::Char('f')) => Some(Action::ForceStyle(-step_n)),
            (Tab::Capture, KeyCode::Char('F')) => Some(Action::ForceStyle(step_n)),
            (Tab::Capture, KeyCode::Char('b')) => Some(Action::BetaStyle(-0.01)),
            (Tab::Capture, KeyCode::Char('B')) => Some(Action::BetaStyle(0.01)),
            (Tab::Capture, KeyCode::Left) => Some(Action::Jog {
                theta_deg: -5.0,
                force_n: 0.0,
            }),
            (Tab::Capture, KeyCode::Right) => Some(Action::Jog {
                theta_deg: 5.0,
                force_n: 0.0,
            }),
            (Tab::Capture, KeyCode::Up) => Some(Action::Jog {
                theta_deg: 0.0,
                force_n: 10.0,
            }),
            (Tab::Capture, KeyCode::Down) => Some(Action::Jog {
                theta_deg: 0.0,
                force_n: -10.0,
            }),
            (Tab::Episodes, KeyCode::Up) => Some(Action::SelectEpisode(-1)),
            (Tab::Episodes, KeyCode::Down) => Some(Action::SelectEpisode(1)),
            (Tab::Episodes, KeyCode::Char('l')) => Some(Action::RelabelEpisode),
            (Tab::Episodes, KeyCode::Char('e')) => Some(Action::ToggleExclude),
            (Tab::Episodes, KeyCode::Delete) => Some(Action::DeleteEpisode),
            (Tab::Episodes, KeyCode::Char('v')) => Some(Action::VerifyEpisode),
            (Tab::Train, KeyCode::Char('t')) => Some(Action::TrainStart { epochs: None }),
            (Tab::Train, KeyCode::Char('c')) => Some(Action::TrainCancel),
            (Tab::Train, KeyCode::Char('g')) => Some(Action::CycleColourLabel),
            (Tab::Play, KeyCode::Char('p')) => Some(if self.play.running {
                Action::PlayStop
            } else {
                Action::PlayStart {
                    p: None,
                    ticks: None,
                }
            }),
            (Tab::Play, KeyCode::Char('F')) => Some(Action::AlphaForce(AlphaChange::StepDown)),
            (Tab::Play, KeyCode::Char('f')) => Some(Action::AlphaForce(AlphaChange::StepUp)),
            (Tab::Play, KeyCode::Char('V')) => Some(Action::AlphaSpeed(AlphaChange::StepDown)),
            (Tab::Play, KeyCode::Char('v')) => Some(Action::AlphaSpeed(AlphaChange::StepUp)),
            (Tab::Play, KeyCode::Char('o')) => Some(Action::ToggleOnline),
            (Tab::Play, KeyCode::Char('a')) => Some(Action::ToggleTermA),
            (Tab::Play, KeyCode::Char('z')) => Some(Action::ResetP),
            (Tab::Play, KeyCode::Char('[')) => Some(Action::CycleStartP(-1)),
            (Tab::Play, KeyCode::Char(']')) => Some(Action::CycleStartP(1)),
            (Tab::Play, KeyCode::Left) => Some(Action::MovePick(-PICK_STEP, 0.0)),
            (Tab::Play, KeyCode::Right) => Some(Action::MovePick(PICK_STEP, 0.0)),
            (Tab::Play, KeyCode::Up) => Some(Action::MovePick(0.0, PICK_STEP)),
            (Tab::Play, KeyCode::Down) => Some(Action::MovePick(0.0, -PICK_STEP)),
            _ => None,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests;
