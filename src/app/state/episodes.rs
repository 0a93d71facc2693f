//! The Episodes tab's actions: selection (with its preview), exclusion from
//! training, deletion, verification and relabelling.

use std::collections::BTreeMap;

use super::{App, FormState, Popup};
use crate::app::event::{Effect, LabelForm};
use crate::episode::align::EXCLUDE_LABEL;

impl App {
    pub(super) fn select_episode(&mut self, d: i32) -> Vec<Effect> {
        let n = self.episodes.len();
        if n > 0 {
            self.selected = (self.selected as i64 + d as i64).clamp(0, n as i64 - 1) as usize;
        }
        self.want_preview()
    }

    pub(super) fn toggle_exclude(&mut self) -> Vec<Effect> {
        let Some(e) = self.selected_episode() else {
            return self.refuse("no episode selected");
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

    pub(super) fn delete_episode(&mut self) -> Vec<Effect> {
        match self.selected_episode() {
            Some(e) => {
                self.popup = Some(Popup::ConfirmDelete(e.id.clone()));
                Vec::new()
            }
            None => self.refuse("no episode selected"),
        }
    }

    pub(super) fn verify_episode(&mut self) -> Vec<Effect> {
        match self.selected_episode() {
            Some(e) => vec![Effect::VerifyEpisode(e.id.clone())],
            None => self.refuse("no episode selected"),
        }
    }

    pub(super) fn relabel_episode(&mut self) -> Vec<Effect> {
        let Some(e) = self.selected_episode() else {
            return self.refuse("no episode selected");
        };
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
        Vec::new()
    }
}
