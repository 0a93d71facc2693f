//! `kata train` glue: read the episodes, train with a progress line, write
//! checkpoints atomically every N epochs and at the end, resume on request,
//! continue from the last checkpoint (warm start) unless `--scratch`.

use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use anyhow::{bail, Context, Result};

use super::progress::ProgressLine;
use crate::app::paths;
use crate::episode::align::load_training_set;
use crate::episode::csv::read_dir;
use crate::episode::Episode;
use crate::model::checkpoint::Checkpoint;
use crate::model::policy_train::{
    train_policy, PolicyTrainJob, TrainPhase, DEFAULT_AE_CHECKPOINT_EVERY,
};
use crate::model::train::{TrainConfig, TrainOutcome};
use crate::profile::RobotProfile;
use crate::wire::image::Frame;

/// `kata train`.
pub fn run(args: &super::TrainArgs) -> Result<ExitCode> {
    if !(args.input_noise.is_finite() && args.input_noise >= 0.0) {
        bail!(
            "--input-noise {}: the noise's standard deviation must be a finite number >= 0",
            args.input_noise
        );
    }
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
    if let Some(server) = &args.on {
        return super::trainer::train_remote(args, server, &profile, &robot, &dir, &out);
    }
    let (mut episodes, frames) = read_episodes(&dir, &profile)?;
    if episodes.is_empty() {
        bail!(
            "{}: no training episodes (recorded demonstrations or *.csv); record some with `kata record`",
            dir.display()
        );
    }
    let out = &out;
    let resume = if args.resume {
        Checkpoint::load_if_present(out)?
    } else {
        None
    };
    if let Some(ckpt) = &resume {
        match &ckpt.vision {
            Some(v) if ckpt.meta.epochs_done == 0 => eprintln!(
                "resuming the autoencoder at epoch {} of {}",
                v.meta.epochs_done, args.ae_epochs
            ),
            _ => eprintln!(
                "resuming at epoch {} of {}",
                ckpt.meta.epochs_done, args.epochs
            ),
        }
    }
    let warm = if args.resume || args.scratch {
        None
    } else {
        match Checkpoint::load_if_present(out) {
            Ok(c) => c,
            Err(e) => {
                eprintln!(
                    "cannot continue from {} ({e:#}): training from scratch",
                    out.display()
                );
                None
            }
        }
    };
    let config = TrainConfig {
        epochs: args.epochs,
        seed: args.seed,
        input_noise_z: args.input_noise,
        precision: args.precision,
        pb_dim: args.pb_dim.unwrap_or(profile.pb_dim),
        ..TrainConfig::default()
    };
    let n_frames: usize = frames.iter().map(Vec::len).sum();
    eprintln!(
        "training on {} episodes ({} ticks in all{}), writing {}",
        episodes.len(),
        episodes.iter().map(|e| e.len()).sum::<usize>(),
        if n_frames > 0 {
            format!(", {n_frames} camera frames for the autoencoder first")
        } else {
            String::new()
        },
        out.display()
    );
    let job = PolicyTrainJob {
        profile: &profile,
        rnnpb: &config,
        ae_epochs: args.ae_epochs,
        checkpoint_every: args.checkpoint_every.max(1),
        ae_checkpoint_every: DEFAULT_AE_CHECKPOINT_EVERY,
        intermediate: out,
        last: out,
        resume: resume.as_ref(),
        warm: warm.as_ref(),
    };
    let cancel = AtomicBool::new(false);
    let mut ae_bar = ProgressLine::new("autoencoder");
    let mut bar = ProgressLine::new("training");
    let mut phase = None;
    let outcome = train_policy(&job, &mut episodes, &frames, &cancel, |pp| {
        if phase != Some(pp.phase) {
            if phase == Some(TrainPhase::Autoencoder) {
                ae_bar.finish();
            }
            phase = Some(pp.phase);
            if let (TrainPhase::Rnnpb, Some(t)) = (pp.phase, pp.trainer) {
                if warm.is_some() {
                    eprintln!("{}", t.start);
                }
            }
        }
        match pp.phase {
            TrainPhase::Autoencoder => ae_bar.update(pp.progress),
            TrainPhase::Rnnpb => bar.update(pp.progress),
        }
    });
    match phase {
        Some(TrainPhase::Autoencoder) => ae_bar.finish(),
        Some(TrainPhase::Rnnpb) => bar.finish(),
        None => {}
    }
    let ckpt = match outcome.with_context(|| format!("training into {}", out.display()))? {
        TrainOutcome::Finished { checkpoint, .. } => checkpoint,
        TrainOutcome::Cancelled => bail!("training stopped before the last epoch"),
    };
    if let Some(v) = &ckpt.vision {
        eprintln!(
            "autoencoder: {} epochs on {} frames, final loss {:.3e}",
            v.meta.epochs_done,
            v.meta.frames,
            v.meta.loss_history.last().copied().unwrap_or(f64::NAN)
        );
    }
    let (best, best_epoch) = ckpt.meta.best_loss().unwrap_or((f64::NAN, 0));
    let why = if ckpt.meta.epochs_done < ckpt.meta.epochs_target {
        "converged"
    } else {
        "the --epochs limit"
    };
    eprintln!(
        "done: {} epochs ({why}), kept epoch {best_epoch} with loss {best:.3e}; checkpoint {} (+ .json)",
        ckpt.meta.epochs_done,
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

/// Training episodes with each one's camera frames (one per tick, or none).
type EpisodesAndFrames = (Vec<Episode>, Vec<Vec<Frame>>);

/// Recorded MCAP episodes when `dir` has any (an index or `.mcap` files),
/// else CSV files (without frames).
fn read_episodes(dir: &std::path::Path, profile: &RobotProfile) -> Result<EpisodesAndFrames> {
    let has_mcap = dir.join("episodes.json").exists()
        || std::fs::read_dir(dir)
            .map(|rd| {
                rd.flatten()
                    .any(|e| e.path().extension().is_some_and(|x| x == "mcap"))
            })
            .unwrap_or(false);
    if !has_mcap {
        let episodes = read_dir(dir, profile)?;
        let frames = vec![Vec::new(); episodes.len()];
        return Ok((episodes, frames));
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
    Ok(loaded.into_iter().map(|l| (l.episode, l.frames)).unzip())
}
