//! The label form: task, labels, outcome and notes of an episode, typed in
//! a popup after a recording (pre-filled with the last values) or when
//! relabelling.

use super::App;
use crate::app::event::{Effect, LabelForm};
use crate::episode::align::EXCLUDE_LABEL;
use crate::episode::meta::Outcome;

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

impl App {
    fn form_mut(&mut self) -> Option<&mut FormState> {
        match self.popup.as_mut() {
            Some(super::Popup::Form(f)) => Some(f),
            _ => None,
        }
    }

    pub(super) fn form_char(&mut self, c: char) -> Vec<Effect> {
        if let Some(f) = self.form_mut() {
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

    pub(super) fn form_backspace(&mut self) -> Vec<Effect> {
        if let Some(f) = self.form_mut() {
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

    /// Move the cursor `d` fields on (wrapping).
    pub(super) fn form_move(&mut self, d: usize) -> Vec<Effect> {
        if let Some(f) = self.form_mut() {
            f.field = (f.field + d) % FORM_FIELDS.len();
        }
        Vec::new()
    }

    /// Save the form: the episode is relabelled (labels no longer in the
    /// form are removed, but the source's parameters and `exclude` stay).
    pub(super) fn form_submit(&mut self) -> Vec<Effect> {
        let Some(f) = self.form_mut().cloned() else {
            return Vec::new();
        };
        let set = match f.form.label_map() {
            Ok(set) => set,
            Err(e) => {
                if let Some(f) = self.form_mut() {
                    f.error = Some(e);
                }
                return Vec::new();
            }
        };
        self.popup = None;
        self.remember_form(&f.form);
        let kept_keys: Vec<&str> = self
            .sources
            .iter()
            .flat_map(|s| s.params.iter().map(|p| p.key))
            .chain([EXCLUDE_LABEL])
            .collect();
        let remove: Vec<String> = self
            .episodes
            .iter()
            .find(|e| e.id == f.episode)
            .map(|e| {
                e.meta
                    .labels
                    .keys()
                    .filter(|k| !set.contains_key(*k) && !kept_keys.contains(&k.as_str()))
                    .cloned()
                    .collect()
            })
            .unwrap_or_default();
        vec![
            Effect::SaveSettings,
            Effect::Relabel {
                id: f.episode,
                set,
                remove,
                outcome: f.form.outcome,
                notes: Some(f.form.notes),
            },
        ]
    }
}
