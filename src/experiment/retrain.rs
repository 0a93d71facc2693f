//! Warm-started retraining measured on the tendon experiments: a model
//! trained on all but the last `k` demonstrations is continued on all of
//! them ([`Trainer::warm`]), beside a full retrain from scratch on all of
//! them, with the same fit figures (closed-loop replay error, R^2 of the
//! labels) and the wall time of each.

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use serde::Serialize;

use super::{
    demonstrations, fit_figures, tendon_params, ExperimentError, ExperimentOptions, FitFigures,
    TrainedModel,
};
use crate::episode::Episode;
use crate::model::pb::task_channels;
use crate::model::train::{TrainConfig, Trainer};
use crate::profile::RobotProfile;

/// One way of training, measured.
#[derive(Debug, Clone, Serialize)]
pub struct RetrainRun {
    /// Training wall time [s] (a warm run's `p_k` fit included).
    pub wall_s: f64,
    /// Epochs it ran.
    pub epochs: usize,
    /// Its best epoch's loss.
    pub final_loss: f64,
    /// How well it fits the demonstrations.
    pub fit: FitFigures,
}

/// Adding `added` demonstrations: the warm run (or, where the checkpoint
/// does not fit, the run from scratch that `kata train` would do instead)
/// beside the full retrain.
#[derive(Debug, Clone, Serialize)]
pub struct RetrainRow {
    /// Demonstrations added to the trained set.
    pub added: usize,
    /// How the warm run started, in words.
    pub start: String,
    /// The warm run.
    pub warm: RetrainRun,
    /// warm wall time / full wall time.
    pub wall_ratio: f64,
    /// warm replay error / full replay error.
    pub replay_err_ratio: f64,
    /// Per label: warm R^2 / full R^2.
    pub r2_ratio: std::collections::BTreeMap<String, f64>,
}

/// The measurement at one seed.
#[derive(Debug, Clone, Serialize)]
pub struct RetrainReport {
    /// The experiment.
    pub experiment: super::ExperimentKind,
    /// Seed of the demonstrations and the weights.
    pub seed: u64,
    /// The full retrain on every demonstration.
    pub full: RetrainRun,
    /// One row per number of demonstrations added.
    pub rows: Vec<RetrainRow>,
}

fn measured(
    profile: &RobotProfile,
    opts: &ExperimentOptions,
    demos: &[Episode],
    trainer: &mut Trainer,
    start: Instant,
    cancel: &AtomicBool,
) -> Result<RetrainRun, ExperimentError> {
    if !trainer.run(cancel, |_, _| true) {
        return Err(ExperimentError::Cancelled);
    }
    let wall_s = start.elapsed().as_secs_f64();
    let ckpt = trainer.to_checkpoint(
        demos,
        &profile.name,
        &profile.source_hash,
        &task_channels(profile),
        wall_s,
    );
    let model = TrainedModel::from_checkpoint(demos, &ckpt);
    Ok(RetrainRun {
        wall_s,
        epochs: trainer.epoch(),
        final_loss: trainer.final_loss(),
        fit: fit_figures(profile, opts, &model)?,
    })
}

/// Measure warm retraining after adding each of `added` demonstrations
/// (the last ones of the experiment's list) against a full retrain, with
/// `opts.epochs` the upper bound of every run. `on_stage` hears what runs.
pub fn measure(
    profile: &RobotProfile,
    opts: &ExperimentOptions,
    added: &[usize],
    cancel: &AtomicBool,
    mut on_stage: impl FnMut(&str),
) -> Result<RetrainReport, ExperimentError> {
    let params = tendon_params(profile)?;
    let demos = demonstrations(&params, opts);
    let config = TrainConfig {
        epochs: opts.epochs,
        seed: opts.seed,
        pb_dim: profile.pb_dim,
        ..TrainConfig::default()
    };
    on_stage(&format!("full retrain on {} demonstrations", demos.len()));
    let start = Instant::now();
    let mut full_trainer = Trainer::new(&demos, profile.n_state(), config.clone());
    let full = measured(profile, opts, &demos, &mut full_trainer, start, cancel)?;
    let mut rows = Vec::new();
    for &k in added {
        let k = k.min(demos.len().saturating_sub(1));
        let base_demos = &demos[..demos.len() - k];
        on_stage(&format!(
            "training on {} demonstrations, then adding {k}",
            base_demos.len()
        ));
        let mut base = Trainer::new(base_demos, profile.n_state(), config.clone());
        if !base.run(cancel, |_, _| true) {
            return Err(ExperimentError::Cancelled);
        }
        let ckpt = base.to_checkpoint(
            base_demos,
            &profile.name,
            &profile.source_hash,
            &task_channels(profile),
            0.0,
        );
        let start = Instant::now();
        // Where the checkpoint does not fit, kata train starts over: so does
        // this row, and says why.
        let mut warm = Trainer::warm_or_fresh(
            &ckpt,
            &profile.source_hash,
            &demos,
            profile.n_state(),
            config.clone(),
        );
        let start_text = warm.start.to_string();
        let run = measured(profile, opts, &demos, &mut warm, start, cancel)?;
        let r2_ratio = run
            .fit
            .r2_quadratic
            .iter()
            .map(|(label, r2)| {
                let full_r2 = full
                    .fit
                    .r2_quadratic
                    .get(label)
                    .copied()
                    .unwrap_or(f64::NAN);
                (label.clone(), r2 / full_r2)
            })
            .collect();
        rows.push(RetrainRow {
            added: k,
            start: start_text,
            wall_ratio: run.wall_s / full.wall_s,
            replay_err_ratio: run.fit.replay_mean_force_abs_err_n
                / full.fit.replay_mean_force_abs_err_n,
            r2_ratio,
            warm: run,
        });
    }
    Ok(RetrainReport {
        experiment: opts.kind,
        seed: opts.seed,
        full,
        rows,
    })
}
