//! The key map, one source of truth: every [`Binding`] carries the action it
//! dispatches, so the help popup, the tab's key hints and
//! [`App::key_action`] read the same list and cannot drift. The static
//! [`KEYS`] are the station's own; the active teleoperation source adds its
//! parameter and jog keys on the Capture tab ([`App::source_bindings`]).

use std::borrow::Cow;

use crossterm::event::{KeyCode, KeyEvent, KeyEventKind, KeyModifiers};

use super::{App, Popup, PICK_STEP};
use crate::app::event::{Action, Change, Tab};
use crate::teleop::SourceKey;

/// Where a binding works.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    /// Everywhere (no popup).
    Global,
    /// One tab.
    Tab(Tab),
    /// The help popup.
    Help,
    /// The label form.
    Form,
    /// A yes/no question.
    Confirm,
}

/// What a key does.
#[derive(Debug, Clone, PartialEq)]
pub enum KeyAction {
    /// This action.
    Do(Action),
    /// Type the character into the form (any character key).
    TypeChar,
}

/// One key binding: where, which key, how the help shows it, what it does.
#[derive(Debug, Clone, PartialEq)]
pub struct Binding {
    /// Where it works.
    pub scope: Scope,
    /// The key ([`KeyCode::Null`] with [`KeyAction::TypeChar`]: any character).
    pub code: KeyCode,
    /// With Ctrl held.
    pub ctrl: bool,
    /// The key as the help shows it, e.g. `r` or `1-4`; empty: not listed
    /// (a second key for the binding before it).
    pub label: Cow<'static, str>,
    /// What it does, in words.
    pub what: Cow<'static, str>,
    /// The action.
    pub action: KeyAction,
}

impl Binding {
    /// Whether it is listed in the help and the hints.
    pub fn shown(&self) -> bool {
        !self.label.is_empty()
    }

    fn matches(&self, key: &KeyEvent) -> bool {
        let ctrl = key.modifiers.contains(KeyModifiers::CONTROL);
        if self.ctrl != ctrl {
            return false;
        }
        match self.action {
            KeyAction::TypeChar => matches!(key.code, KeyCode::Char(_)),
            KeyAction::Do(_) => self.code == key.code,
        }
    }
}

const fn binding(
    scope: Scope,
    code: KeyCode,
    ctrl: bool,
    label: &'static str,
    what: &'static str,
    action: KeyAction,
) -> Binding {
    Binding {
        scope,
        code,
        ctrl,
        label: Cow::Borrowed(label),
        what: Cow::Borrowed(what),
        action,
    }
}

const fn key(
    scope: Scope,
    code: KeyCode,
    label: &'static str,
    what: &'static str,
    action: Action,
) -> Binding {
    binding(scope, code, false, label, what, KeyAction::Do(action))
}

/// A second key for the binding listed just before it.
const fn also(scope: Scope, code: KeyCode, action: Action) -> Binding {
    key(scope, code, "", "", action)
}

const G: Scope = Scope::Global;
const CAPTURE: Scope = Scope::Tab(Tab::Capture);
const EPISODES: Scope = Scope::Tab(Tab::Episodes);
const TRAIN: Scope = Scope::Tab(Tab::Train);
const PLAY: Scope = Scope::Tab(Tab::Play);

/// The station's own keys, for the help popup, the hints and the dispatch.
pub static KEYS: &[Binding] = &[
    key(
        G,
        KeyCode::Char('1'),
        "1-4",
        "switch tab",
        Action::ShowTab(Tab::Capture),
    ),
    also(G, KeyCode::Char('2'), Action::ShowTab(Tab::Episodes)),
    also(G, KeyCode::Char('3'), Action::ShowTab(Tab::Train)),
    also(G, KeyCode::Char('4'), Action::ShowTab(Tab::Play)),
    key(G, KeyCode::Tab, "Tab", "next tab", Action::NextTab),
    key(
        G,
        KeyCode::BackTab,
        "BackTab",
        "previous tab",
        Action::PrevTab,
    ),
    key(
        G,
        KeyCode::Char('?'),
        "?",
        "help: every key",
        Action::ToggleHelp,
    ),
    key(
        G,
        KeyCode::Char('q'),
        "q",
        "quit (asks while recording or training)",
        Action::Quit,
    ),
    binding(
        G,
        KeyCode::Char('c'),
        true,
        "Ctrl-C",
        "quit (asks while recording or training)",
        KeyAction::Do(Action::Quit),
    ),
    key(
        G,
        KeyCode::Char('x'),
        "x",
        "E-STOP (latches)",
        Action::EStop,
    ),
    key(
        G,
        KeyCode::Char('X'),
        "X",
        "release the e-stop",
        Action::ResetEStop,
    ),
    key(
        G,
        KeyCode::Char(' '),
        "Space",
        "pause / resume the control loop",
        Action::TogglePause,
    ),
    key(
        CAPTURE,
        KeyCode::Char('r'),
        "r",
        "record (homes first)",
        Action::RecordStart { ticks: None },
    ),
    key(
        CAPTURE,
        KeyCode::Enter,
        "Enter",
        "stop and keep (label form)",
        Action::RecordStop { labels: None },
    ),
    key(
        CAPTURE,
        KeyCode::Char('d'),
        "d",
        "stop and discard",
        Action::RecordDiscard,
    ),
    key(
        CAPTURE,
        KeyCode::Char('R'),
        "R",
        "re-record the last episode",
        Action::ReRecord,
    ),
    key(
        CAPTURE,
        KeyCode::Char('s'),
        "s",
        "next source (cycles the teleoperation sources)",
        Action::CycleSource,
    ),
    key(
        EPISODES,
        KeyCode::Up,
        "Up",
        "select previous",
        Action::SelectEpisode(-1),
    ),
    key(
        EPISODES,
        KeyCode::Down,
        "Down",
        "select next",
        Action::SelectEpisode(1),
    ),
    key(
        EPISODES,
        KeyCode::Char('l'),
        "l",
        "relabel",
        Action::RelabelEpisode,
    ),
    key(
        EPISODES,
        KeyCode::Char('e'),
        "e",
        "exclude from / include in training",
        Action::ToggleExclude,
    ),
    key(
        EPISODES,
        KeyCode::Delete,
        "Delete",
        "delete (asks)",
        Action::DeleteEpisode,
    ),
    key(
        EPISODES,
        KeyCode::Char('v'),
        "v",
        "verify (read every message)",
        Action::VerifyEpisode,
    ),
    key(
        EPISODES,
        KeyCode::Char('s'),
        "s",
        "list the store",
        Action::StoreList,
    ),
    key(
        EPISODES,
        KeyCode::Char('P'),
        "P",
        "pull from the store",
        Action::StorePull(Vec::new()),
    ),
    key(
        TRAIN,
        KeyCode::Char('t'),
        "t",
        "train on the included episodes (continues the current policy)",
        Action::TrainStart {
            epochs: None,
            scratch: false,
        },
    ),
    key(
        TRAIN,
        KeyCode::Char('T'),
        "T",
        "train from scratch",
        Action::TrainStart {
            epochs: None,
            scratch: true,
        },
    ),
    key(
        TRAIN,
        KeyCode::Char('c'),
        "c",
        "cancel (keeps the last checkpoint)",
        Action::TrainCancel,
    ),
    key(
        TRAIN,
        KeyCode::Char('g'),
        "g",
        "colour the PB plot by the next label",
        Action::CycleColourLabel,
    ),
    key(
        PLAY,
        KeyCode::Char('p'),
        "p",
        "play / stop",
        Action::PlayToggle,
    ),
    key(
        PLAY,
        KeyCode::Char('F'),
        "F",
        "force: stronger (tension alpha -)",
        Action::AlphaForce(Change::StepDown),
    ),
    key(
        PLAY,
        KeyCode::Char('f'),
        "f",
        "force: gentler (tension alpha +)",
        Action::AlphaForce(Change::StepUp),
    ),
    key(
        PLAY,
        KeyCode::Char('V'),
        "V",
        "speed: faster (velocity alpha -)",
        Action::AlphaSpeed(Change::StepDown),
    ),
    key(
        PLAY,
        KeyCode::Char('v'),
        "v",
        "speed: slower (velocity alpha +)",
        Action::AlphaSpeed(Change::StepUp),
    ),
    key(
        PLAY,
        KeyCode::Char('o'),
        "o",
        "online PB update on / off",
        Action::ToggleOnline,
    ),
    key(
        PLAY,
        KeyCode::Char('a'),
        "a",
        "term A on / off",
        Action::ToggleTermA,
    ),
    key(
        PLAY,
        KeyCode::Char('z'),
        "z",
        "reset p to the start",
        Action::ResetP,
    ),
    key(
        PLAY,
        KeyCode::Char('['),
        "[",
        "start p: previous (origin, p_k)",
        Action::CycleStartP(-1),
    ),
    key(
        PLAY,
        KeyCode::Char(']'),
        "]",
        "start p: next",
        Action::CycleStartP(1),
    ),
    key(
        PLAY,
        KeyCode::Left,
        "Left",
        "pick the start p in the PB plot: left",
        Action::MovePick(-PICK_STEP, 0.0),
    ),
    key(
        PLAY,
        KeyCode::Right,
        "Right",
        "pick the start p: right",
        Action::MovePick(PICK_STEP, 0.0),
    ),
    key(
        PLAY,
        KeyCode::Up,
        "Up",
        "pick the start p: up",
        Action::MovePick(0.0, PICK_STEP),
    ),
    key(
        PLAY,
        KeyCode::Down,
        "Down",
        "pick the start p: down",
        Action::MovePick(0.0, -PICK_STEP),
    ),
    key(
        Scope::Help,
        KeyCode::Esc,
        "Esc",
        "close the help (also ? and q)",
        Action::ToggleHelp,
    ),
    also(Scope::Help, KeyCode::Char('?'), Action::ToggleHelp),
    also(Scope::Help, KeyCode::Char('q'), Action::ToggleHelp),
    key(
        Scope::Form,
        KeyCode::Tab,
        "Tab",
        "next field (also Down)",
        Action::FormNext,
    ),
    also(Scope::Form, KeyCode::Down, Action::FormNext),
    key(
        Scope::Form,
        KeyCode::BackTab,
        "BackTab",
        "previous field (also Up)",
        Action::FormPrev,
    ),
    also(Scope::Form, KeyCode::Up, Action::FormPrev),
    key(
        Scope::Form,
        KeyCode::Backspace,
        "Backspace",
        "delete a character",
        Action::FormBackspace,
    ),
    key(
        Scope::Form,
        KeyCode::Enter,
        "Enter",
        "save",
        Action::FormSubmit,
    ),
    key(
        Scope::Form,
        KeyCode::Esc,
        "Esc",
        "skip (keep as is)",
        Action::ClosePopup,
    ),
    binding(
        Scope::Form,
        KeyCode::Null,
        false,
        "any",
        "type; on the outcome field: next outcome",
        KeyAction::TypeChar,
    ),
    key(
        Scope::Confirm,
        KeyCode::Char('y'),
        "y",
        "yes",
        Action::Confirm(true),
    ),
    also(Scope::Confirm, KeyCode::Char('Y'), Action::Confirm(true)),
    key(
        Scope::Confirm,
        KeyCode::Char('n'),
        "n",
        "no (also Esc)",
        Action::Confirm(false),
    ),
    also(Scope::Confirm, KeyCode::Char('N'), Action::Confirm(false)),
    also(Scope::Confirm, KeyCode::Esc, Action::Confirm(false)),
];

/// The terminal key of a source's key.
fn code_of(k: SourceKey) -> KeyCode {
    match k {
        SourceKey::Char(c) => KeyCode::Char(c),
        SourceKey::Left => KeyCode::Left,
        SourceKey::Right => KeyCode::Right,
        SourceKey::Up => KeyCode::Up,
        SourceKey::Down => KeyCode::Down,
    }
}

/// A binding of the active source on the Capture tab.
fn source_key(code: SourceKey, what: String, action: Action) -> Binding {
    Binding {
        scope: CAPTURE,
        code: code_of(code),
        ctrl: false,
        label: Cow::Owned(code.to_string()),
        what: Cow::Owned(what),
        action: KeyAction::Do(action),
    }
}

/// `5` or `0.01`, without trailing noise.
fn step_text(step: f64) -> String {
    format!("{}", (step * 1e9).round() / 1e9)
}

impl App {
    /// The active source's keys: one pair per parameter (down, up), the
    /// tracker's calibration, and one pair per jog axis (minus, plus).
    pub fn source_bindings(&self) -> Vec<Binding> {
        let Some(info) = self.active_source() else {
            return Vec::new();
        };
        let mut out = Vec::new();
        for p in &info.params {
            let unit = if p.unit.is_empty() {
                String::new()
            } else {
                format!(" {}", p.unit)
            };
            for (k, sign, change) in [
                (p.keys.0, '-', Change::StepDown),
                (p.keys.1, '+', Change::StepUp),
            ] {
                out.push(source_key(
                    k,
                    format!("{} {sign}{}{unit}", p.name, step_text(p.step)),
                    Action::Param {
                        name: p.key.to_string(),
                        change,
                    },
                ));
            }
        }
        if info.name == crate::teleop::tracker::TRACKER_SOURCE {
            out.push(source_key(
                SourceKey::Char('C'),
                "calibrate the tracker (controller held at the hand, at home)".into(),
                Action::CalibrateTracker,
            ));
        }
        for (i, a) in info.axes.iter().enumerate() {
            for (k, sign) in [(a.keys.0, -1.0), (a.keys.1, 1.0)] {
                let mut deltas = vec![0.0; info.axes.len()];
                deltas[i] = sign * a.step;
                out.push(source_key(
                    k,
                    format!(
                        "jog: {} {}{} {}",
                        a.name,
                        if sign < 0.0 { '-' } else { '+' },
                        step_text(a.step),
                        a.unit
                    ),
                    Action::Jog(deltas),
                ));
            }
        }
        out
    }

    /// Every binding in force: the station's keys, then the active source's.
    pub fn bindings(&self) -> Vec<Binding> {
        let mut all = KEYS.to_vec();
        all.extend(self.source_bindings());
        all
    }

    /// The scopes whose keys work now: a popup's alone, else everywhere and
    /// the shown tab.
    fn active_scopes(&self) -> Vec<Scope> {
        match &self.popup {
            Some(Popup::Help) => vec![Scope::Help],
            Some(Popup::Form(_)) => vec![Scope::Form],
            Some(Popup::ConfirmQuit) | Some(Popup::ConfirmDelete(_)) => vec![Scope::Confirm],
            None => vec![Scope::Global, Scope::Tab(self.tab)],
        }
    }

    /// The action a key means here and now (tab, popup), if any.
    pub fn key_action(&self, key: KeyEvent) -> Option<Action> {
        if key.kind == KeyEventKind::Release {
            return None;
        }
        // Ctrl-C quits even from a popup.
        if key.modifiers.contains(KeyModifiers::CONTROL) && key.code == KeyCode::Char('c') {
            return Some(Action::Quit);
        }
        let scopes = self.active_scopes();
        let binding = self
            .bindings()
            .into_iter()
            .find(|b| scopes.contains(&b.scope) && b.matches(&key))?;
        match (binding.action, key.code) {
            (KeyAction::Do(a), _) => Some(a),
            (KeyAction::TypeChar, KeyCode::Char(c)) => Some(Action::FormChar(c)),
            (KeyAction::TypeChar, _) => None,
        }
    }
}
