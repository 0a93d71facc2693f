//! The Train tab's actions: train in the background, cancel, and pick the
//! label the PB plot is coloured by.

use super::App;
use crate::app::event::Effect;

impl App {
    pub(super) fn train_start(&mut self, epochs: Option<usize>) -> Vec<Effect> {
        if self.trainer.running {
            return self.refuse("already training");
        }
        if self.training_episodes() == 0 {
            return self
                .refuse("no training episodes yet: record demonstrations first (Capture tab)");
        }
        let epochs = epochs.unwrap_or(self.settings.epochs).max(1);
        self.trainer.running = true;
        self.trainer.last_result = None;
        vec![Effect::StartTraining { epochs }]
    }

    pub(super) fn train_cancel(&mut self) -> Vec<Effect> {
        if !self.trainer.running {
            return self.refuse("not training");
        }
        vec![Effect::CancelTraining]
    }

    pub(super) fn cycle_colour_label(&mut self) -> Vec<Effect> {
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
}
