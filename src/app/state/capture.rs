//! The Capture tab's actions: recording an episode (homing first, the label
//! form on stop), and the teleoperation source with its parameters and jog
//! axes.

use std::collections::BTreeMap;

use super::{App, FormState, PendingRecording, Popup, SourceState};
use crate::app::event::{Change, ControlCmd, Effect, LabelForm, ModeKind, Notice, RecordingNotice};
use crate::app::settings::StationSettingsV2;
use crate::episode::meta::Outcome;
use crate::teleop::SourceInfo;

impl SourceState {
    /// The last source and parameter values kept in `settings`, else the
    /// first source at its defaults.
    pub fn from_settings(sources: &[SourceInfo], settings: &StationSettingsV2) -> Self {
        let active = sources
            .iter()
            .position(|s| s.name == settings.source)
            .unwrap_or(0);
        let values = sources
            .iter()
            .map(|s| {
                s.params
                    .iter()
                    .map(|p| p.snap(settings.param(s.name, p.key).unwrap_or(p.default)))
                    .collect()
            })
            .collect();
        Self { active, values }
    }
}

impl App {
    /// The labels and device of an episode from the active source.
    fn source_labels(&self) -> (BTreeMap<String, String>, String) {
        match self.active_source() {
            Some(info) => (
                info.labels(self.source_values()).into_iter().collect(),
                info.device.to_string(),
            ),
            None => (BTreeMap::new(), "none".into()),
        }
    }

    pub(super) fn record_start(&mut self, ticks: Option<usize>) -> Vec<Effect> {
        if let Some(busy) = self.busy_control() {
            return self.refuse(format!("already {busy}"));
        }
        let Some(info) = self.active_source().cloned() else {
            return self.refuse(format!(
                "robot `{}` has no teleoperation source to record with",
                self.robot
            ));
        };
        if let Some(why) = self.cannot_drive() {
            return self.refuse(format!("cannot record: {why}"));
        }
        let (labels, device) = self.source_labels();
        self.pending = Some(PendingRecording {
            labels,
            device,
            policy_run: false,
        });
        let ticks = ticks.or((info.scripted && self.settings.episode_ticks > 0)
            .then_some(self.settings.episode_ticks));
        self.mode = ModeKind::Homing;
        let n = self.notice(Notice::info("homing, then recording"));
        vec![
            n,
            Effect::Control(ControlCmd::Teleop {
                source: self.source.active,
                params: self.source_values().to_vec(),
                home_ticks: self.home_ticks,
                ticks,
                await_begin: true,
            }),
        ]
    }

    pub(super) fn record_stop(&mut self, labels: Option<LabelForm>) -> Vec<Effect> {
        if self.recording.is_none() && self.pending.is_none() {
            return self.refuse("not recording");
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
                Err(e) => return self.refuse(format!("labels: {e}")),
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
            self.finish_recording(true, set, outcome, notes),
        ]
    }

    pub(super) fn record_discard(&mut self) -> Vec<Effect> {
        if self.recording.is_none() && self.pending.is_none() {
            return self.refuse("not recording");
        }
        self.pending = None;
        self.mode = ModeKind::Idle;
        let mut out = vec![Effect::Control(ControlCmd::Idle)];
        if self.recording.is_some() {
            out.push(self.finish_recording(
                false,
                BTreeMap::new(),
                Outcome::Aborted,
                String::new(),
            ));
        }
        out
    }

    pub(super) fn rerecord(&mut self) -> Vec<Effect> {
        let Some(id) = self.last_kept.clone() else {
            return self.refuse("no episode recorded yet to redo");
        };
        if let Some(busy) = self.busy_control() {
            return self.refuse(format!("already {busy}"));
        }
        let start = self.record_start(None);
        if matches!(start.as_slice(), [Effect::Refused(_)]) {
            return start;
        }
        self.last_kept = None;
        let mut out = vec![
            self.notice(Notice::info(format!("re-recording: {id} removed"))),
            Effect::DeleteEpisode(id),
        ];
        out.extend(start);
        out
    }

    /// Change parameter `name` (key or alias) of the active source.
    pub(super) fn change_param(&mut self, name: &str, change: Change) -> Vec<Effect> {
        let Some(info) = self.active_source().cloned() else {
            return self.refuse(format!(
                "robot `{}` has no teleoperation source",
                self.robot
            ));
        };
        let Some((i, spec)) = info.param(name) else {
            let known: Vec<&str> = info.params.iter().map(|p| p.key).collect();
            return self.refuse(if known.is_empty() {
                format!("the {} has no parameters", info.title)
            } else {
                format!(
                    "the {} has no parameter `{name}` (it has: {})",
                    info.title,
                    known.join(", ")
                )
            });
        };
        let old = self.source_values().get(i).copied().unwrap_or(spec.default);
        let new = spec.snap(match change {
            Change::By(d) => old + d,
            Change::To(v) => v,
            Change::StepUp => old + spec.step,
            Change::StepDown => old - spec.step,
        });
        let active = self.source.active;
        if let Some(v) = self
            .source
            .values
            .get_mut(active)
            .and_then(|v| v.get_mut(i))
        {
            *v = new;
        }
        self.settings.set_param(info.name, spec.key, new);
        let mut out = vec![Effect::SaveSettings];
        if self.mode == ModeKind::Teleop || self.pending.is_some() {
            out.push(Effect::Control(ControlCmd::SourceParams(
                self.source_values().to_vec(),
            )));
        }
        out
    }

    pub(super) fn cycle_source(&mut self) -> Vec<Effect> {
        if self.sources.len() < 2 {
            return self.refuse(match self.active_source() {
                Some(s) => format!("the {} is the only source", s.title),
                None => format!("robot `{}` has no teleoperation source", self.robot),
            });
        }
        let next = (self.source.active + 1) % self.sources.len();
        self.switch_source(next)
    }

    pub(super) fn set_source(&mut self, name: &str) -> Vec<Effect> {
        match self.sources.iter().position(|s| s.name == name) {
            Some(i) if i == self.source.active => Vec::new(),
            Some(i) => self.switch_source(i),
            None => {
                let known: Vec<&str> = self.sources.iter().map(|s| s.name).collect();
                self.refuse(format!(
                    "no source `{name}` (robot `{}` has: {})",
                    self.robot,
                    if known.is_empty() {
                        "none".to_string()
                    } else {
                        known.join(", ")
                    }
                ))
            }
        }
    }

    fn switch_source(&mut self, i: usize) -> Vec<Effect> {
        if self.busy_control().is_some() {
            return self.refuse("stop first to change the source");
        }
        self.source.active = i;
        self.settings.source = self.sources[i].name.to_string();
        let n = self.notice(Notice::info(format!("source: {}", self.sources[i].title)));
        vec![n, Effect::SaveSettings]
    }

    pub(super) fn jog(&mut self, deltas: Vec<f64>) -> Vec<Effect> {
        match self.active_source() {
            Some(info) if !info.axes.is_empty() => {
                vec![Effect::Control(ControlCmd::Jog(deltas))]
            }
            Some(info) => {
                let title = info.title;
                self.refuse(format!(
                    "the {title} cannot be jogged (s switches the source)"
                ))
            }
            None => self.refuse(format!(
                "robot `{}` has no teleoperation source",
                self.robot
            )),
        }
    }

    /// `steps` of each of the active source's jog axes, as a jog in their
    /// units; nothing for a source without axes or steps that are all 0.
    pub(super) fn jog_steps(&mut self, steps: &[f64]) -> Vec<Effect> {
        let Some(info) = self.active_source() else {
            return Vec::new();
        };
        let deltas: Vec<f64> = info
            .axes
            .iter()
            .enumerate()
            .map(|(i, a)| {
                steps
                    .get(i)
                    .copied()
                    .filter(|s| s.is_finite())
                    .unwrap_or(0.0)
                    * a.step
            })
            .collect();
        if deltas.iter().all(|d| *d == 0.0) {
            return Vec::new();
        }
        self.jog(deltas)
    }

    /// Stop and keep the recording running or homing, else start one.
    pub(super) fn record_toggle(&mut self) -> Vec<Effect> {
        if self.recording.is_some() || self.pending.is_some() {
            self.record_stop(None)
        } else {
            self.record_start(None)
        }
    }

    pub(super) fn on_recording(&mut self, n: RecordingNotice) -> Vec<Effect> {
        match n {
            RecordingNotice::Started { id } => {
                if let Some(r) = self.recording.as_mut() {
                    r.id = Some(id.clone());
                }
                // The control loop waits, homed, for the recorder: its
                // first recorded command is the take's own u_0.
                vec![
                    self.notice(Notice::info(format!("recording {id}"))),
                    Effect::Control(ControlCmd::Begin),
                ]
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
                let unstarted = self.recording.take().is_some_and(|r| r.id.is_none());
                let mut out =
                    vec![self.notice(Notice::error(format!("recording failed: {reason}")))];
                if unstarted {
                    // The control loop is homed and waiting for this
                    // recording: an unrecorded take is not what was asked.
                    self.mode = ModeKind::Idle;
                    self.play.running = false;
                    out.push(Effect::Control(ControlCmd::Idle));
                }
                out
            }
        }
    }
}
