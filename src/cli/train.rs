//! `kata train` glue: read the episodes, train with a progress line, write
//! checkpoints atomically every N epochs and at the end, resume on request.

use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use anyhow::{bail, Context, Result};

use super::progress::ProgressLine;
use crate::app::paths;
use crate::episode::align::load_training_set;
use crate::episode::csv::read_dir;
use crate::episode::Episode;
use crate::model::checkpoint::{sidecar_path, Checkpoint};
use crate::model::train::{CheckpointPlan, TrainConfig, TrainOutcome, Trainer};
use crate::profile::RobotProfile;

/// `kata train`.
pub fn run(args: &super::TrainArgs) -> Result<ExitCode> {
    let profile = crate::robots::profile(crate::robots::profile_for(
        args.profile.as_deref(),
        args.robot.as_deref(),
    ))
    .context("loading the robot profile")?;
    let robot = args.robot.clone().unwrap_or_else(|| profile.name.clone());
    let dir = args
        .episodes
        .clone()
        .unwrap_or_else(|| paths::episodes_dir(&robot));
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| paths::current_checkpoint(&robot));
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create directory {}", parent.display()))?;
    }
    let episodes = read_episodes(&dir, &profile)?;
    if episodes.is_empty() {
        bail!(
            "{}: no training episodes (recorded demonstrations or *.csv); record some with `kata record`",
            dir.display()
        );
    }
    let out = &out;
    let mut wall_before = 0.0;
    let mut trainer = if args.resume && sidecar_path(out).exists() {
        let ckpt = Checkpoint::load(out)?;
        if ckpt.meta.profile_hash != profile.source_hash {
            bail!(
                "{}: trained for profile `{}` ({}), not `{}` ({})",
                out.display(),
                ckpt.meta.profile_name,
                ckpt.meta.profile_hash,
                profile.name,
                profile.source_hash
            );
        }
        let t = Trainer::resume(&ckpt, &episodes, args.epochs)
            .with_context(|| format!("resuming from {}", out.display()))?;
        eprintln!("resuming at epoch {} of {}", t.epoch(), args.epochs);
        wall_before = ckpt.meta.wall_s;
        t
    } else {
        let config = TrainConfig {
            epochs: args.epochs,
            seed: args.seed,
            pb_dim: args.pb_dim.unwrap_or(profile.pb_dim),
            ..TrainConfig::default()
        };
        Trainer::new(&episodes, profile.n_state(), config)
    };
    eprintln!(
        "training on {} episodes ({} ticks in all), {} parameters, writing {}",
        episodes.len(),
        episodes.iter().map(|e| e.len()).sum::<usize>(),
        trainer.engine.params.data.len(),
        out.display()
    );
    let cancel = AtomicBool::new(false);
    let mut bar = ProgressLine::new("training");
    let plan = CheckpointPlan {
        episodes: &episodes,
        profile_name: &profile.name,
        profile_hash: &profile.source_hash,
        every: args.checkpoint_every.max(1),
        intermediate: out,
        last: out,
        wall_before_s: wall_before,
    };
    let outcome = trainer.run_checkpointed(&plan, &cancel, |_, p| bar.update(p));
    bar.finish();
    let ckpt = match outcome.context("writing a checkpoint")? {
        TrainOutcome::Finished { checkpoint, .. } => checkpoint,
        TrainOutcome::Cancelled => bail!("training stopped before the last epoch"),
    };
    eprintln!(
        "done: {} epochs, final loss {:.3e}; checkpoint {} (+ .json)",
        trainer.epoch(),
        trainer.loss_history.last().copied().unwrap_or(f64::NAN),
        out.display()
    );
    for e in &ckpt.meta.pb {
        eprintln!(
            "  p[{}] = {:?}",
            e.episode_id,
            e.p.iter()
                .map(|v| (v * 1e3).round() / 1e3)
                .collect::<Vec<_>>()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Recorded MCAP episodes when `dir` has any (an index or `.mcap` files),
/// else CSV files.
fn read_episodes(dir: &std::path::Path, profile: &RobotProfile) -> Result<Vec<Episode>> {
    let has_mcap = dir.join("episodes.json").exists()
        || std::fs::read_dir(dir)
            .map(|rd| {
                rd.flatten()
                    .any(|e| e.path().extension().is_some_and(|x| x == "mcap"))
            })
            .unwrap_or(false);
    if !has_mcap {
        return Ok(read_dir(dir, profile)?);
    }
    let loaded = load_training_set(dir, profile)?;
    for l in &loaded {
        let r = &l.report;
        eprintln!(
            "  {}: {} ticks ({} states, {} commands{}{})",
            l.info.id,
            r.ticks,
            r.states,
            r.commands,
            if r.held_ticks > 0 {
                format!(", {} ticks held a late state", r.held_ticks)
            } else {
                String::new()
            },
            if r.skipped_leading > 0 {
                format!(
                    ", {} leading states before the first command skipped",
                    r.skipped_leading
                )
            } else {
                String::new()
            }
        );
    }
    Ok(loaded.into_iter().map(|l| l.episode).collect())
}
