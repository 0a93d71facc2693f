//! The Train tab's actions: train in the background, cancel, and pick the
//! label the PB plot is coloured by.

use super::{App, TrainerView};
use crate::app::event::{Effect, Notice, TrainPhase, TrainerEvent};

impl App {
    pub(super) fn train_start(&mut self, epochs: Option<usize>, scratch: bool) -> Vec<Effect> {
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
        vec![Effect::StartTraining { epochs, scratch }]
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

    pub(super) fn on_trainer(&mut self, t: TrainerEvent) -> Vec<Effect> {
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
                phase,
                epoch,
                epochs,
                loss,
                eta_s,
                pks,
            } => {
                let mut effects = Vec::new();
                if self.trainer.phase != Some(phase) {
                    // A new phase: its own loss curve.
                    self.trainer.loss.clear();
                    if self.trainer.phase.is_some() || phase == TrainPhase::Autoencoder {
                        effects.push(self.notice(Notice::info(format!(
                            "training the {}",
                            match phase {
                                TrainPhase::Autoencoder => "camera's autoencoder",
                                TrainPhase::Rnnpb => "RNNPB",
                            }
                        ))));
                    }
                    self.trainer.phase = Some(phase);
                }
                self.trainer.epoch = epoch;
                self.trainer.epochs = epochs;
                self.trainer.eta_s = eta_s;
                self.trainer.loss.push((epoch, loss));
                self.trainer.pks = pks;
                effects
            }
            TrainerEvent::Finished {
                checkpoint,
                final_loss,
                wall_s,
                start,
            } => {
                self.trainer.running = false;
                let text = format!(
                    "trained ({start}): loss {final_loss:.3e} in {wall_s:.0} s; {} is the current policy",
                    checkpoint.display()
                );
                self.trainer.last_result = Some(text.clone());
                vec![self.notice(Notice::info(text))]
            }
            TrainerEvent::Note { text } => vec![self.notice(Notice::info(text))],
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
}
