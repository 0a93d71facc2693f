//! `kata train` glue: read the episodes, train with a progress line, write
//! checkpoints atomically every N epochs and at the end, resume on request.

use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::{bail, Context, Result};

use super::progress::ProgressLine;
use crate::episode::csv::read_dir;
use crate::model::checkpoint::{sidecar_path, Checkpoint};
use crate::model::train::{TrainConfig, Trainer};
use crate::profile::RobotProfile;

/// `kata train`.
pub fn run(args: &super::TrainArgs) -> Result<ExitCode> {
    let profile = RobotProfile::resolve(&args.profile).context("loading the robot profile")?;
    let episodes = read_dir(&args.episodes, &profile)?;
    if episodes.is_empty() {
        bail!("{}: no episodes (*.csv) found", args.episodes.display());
    }
    let mut wall_before = 0.0;
    let mut trainer = if args.resume && sidecar_path(&args.out).exists() {
        let ckpt = Checkpoint::load(&args.out)?;
        if ckpt.meta.profile_hash != profile.source_hash {
            bail!(
                "{}: trained for profile `{}` ({}), not `{}` ({})",
                args.out.display(),
                ckpt.meta.profile_name,
                ckpt.meta.profile_hash,
                profile.name,
                profile.source_hash
            );
        }
        let t = Trainer::resume(&ckpt, &episodes, args.epochs)
            .with_context(|| format!("resuming from {}", args.out.display()))?;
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
        args.out.display()
    );
    let start = Instant::now();
    let cancel = AtomicBool::new(false);
    let mut bar = ProgressLine::new("training");
    let mut save_error = None;
    let every = args.checkpoint_every.max(1);
    trainer.run(&cancel, |t, p| {
        bar.update(p);
        if p.epoch.is_multiple_of(every) && p.epoch < p.epochs {
            let ckpt = t.to_checkpoint(
                &episodes,
                &profile.name,
                &profile.source_hash,
                wall_before + start.elapsed().as_secs_f64(),
            );
            if let Err(e) = ckpt.save(&args.out) {
                save_error = Some(e);
                return false;
            }
        }
        true
    });
    bar.finish();
    if let Some(e) = save_error {
        return Err(e).context("writing a checkpoint");
    }
    let ckpt = trainer.to_checkpoint(
        &episodes,
        &profile.name,
        &profile.source_hash,
        wall_before + start.elapsed().as_secs_f64(),
    );
    ckpt.save(&args.out)
        .context("writing the final checkpoint")?;
    eprintln!(
        "done: {} epochs, final loss {:.3e}; checkpoint {} (+ .json)",
        trainer.epoch(),
        trainer.loss_history.last().copied().unwrap_or(f64::NAN),
        args.out.display()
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
