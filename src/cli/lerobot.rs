//! `kata export lerobot` and `kata import lerobot`: LeRobot datasets v3.0
//! out of and into an episode directory ([`crate::episode::lerobot`]).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};

use crate::app::paths;
use crate::episode::lerobot::{self, ExportOptions, FrameExport, ImportOptions};
use crate::profile::RobotProfile;

/// `kata export ...`
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The format.
    #[command(subcommand)]
    pub format: ExportFormat,
}

/// Formats `kata export` writes.
#[derive(Debug, Subcommand)]
pub enum ExportFormat {
    /// A LeRobot dataset v3.0 (Parquet frames, JSON and Parquet metadata,
    /// the camera's frames embedded as PNG or as MP4 video).
    Lerobot(ExportLerobotArgs),
}

/// `kata export lerobot`
#[derive(Debug, Args)]
pub struct ExportLerobotArgs {
    /// Episode directory (its training episodes are exported)
    /// [default: `<data dir>/<robot>/episodes`].
    #[arg(long)]
    pub episodes: Option<PathBuf>,
    /// The dataset directory to create (refused when it holds anything).
    #[arg(long)]
    pub out: PathBuf,
    /// Robot name: `robot_type` in `info.json` and the default directories
    /// [default: the profile's name].
    #[arg(long)]
    pub robot: Option<String>,
    /// Robot profile (a built-in name or a TOML path) [default: the
    /// built-in profile `--robot` names, else the default robot's].
    #[arg(long)]
    pub profile: Option<String>,
    /// Leave the camera's frames out (they are embedded as PNG by default).
    #[arg(long = "no-images", conflicts_with = "video")]
    pub no_images: bool,
    /// Write the camera's frames as MP4 video under `videos/` (H.264, every
    /// frame a key frame, lossless but for 4:2:0 chroma) instead of
    /// embedding them as PNG.
    #[arg(long)]
    pub video: bool,
    /// A checkpoint trained on these episodes: each episode's `p_k` goes
    /// into the `kata/p` column of `meta/episodes`.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// The task of episodes without a `task` label [default: the profile's
    /// description].
    #[arg(long)]
    pub task: Option<String>,
}

/// `kata import ...`
#[derive(Debug, Args)]
pub struct ImportArgs {
    /// The format.
    #[command(subcommand)]
    pub format: ImportFormat,
}

/// Formats `kata import` reads.
#[derive(Debug, Subcommand)]
pub enum ImportFormat {
    /// A LeRobot dataset v3.0 with its frames in Parquet (images embedded).
    Lerobot(ImportLerobotArgs),
}

/// `kata import lerobot`
#[derive(Debug, Args)]
pub struct ImportLerobotArgs {
    /// The dataset's directory (holding `meta/info.json`).
    pub dataset: PathBuf,
    /// Robot profile the episodes are for (a built-in name or a TOML path);
    /// its state and command signals are matched to the features' entry
    /// names, else taken in order.
    #[arg(long)]
    pub profile: Option<String>,
    /// Robot name the episodes are recorded as [default: the profile's name].
    #[arg(long)]
    pub robot: Option<String>,
    /// Episode directory to add the episodes to (nothing in it is
    /// overwritten) [default: `<data dir>/<robot>/episodes`].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The feature holding the state signals.
    #[arg(long = "state-feature", default_value = lerobot::STATE_FEATURE)]
    pub state_feature: String,
    /// The feature holding the command signals.
    #[arg(long = "action-feature", default_value = lerobot::ACTION_FEATURE)]
    pub action_feature: String,
    /// The camera's image feature [default: `observation.images.<camera>`,
    /// else the dataset's only image feature].
    #[arg(long = "image-feature")]
    pub image_feature: Option<String>,
}

fn load_profile(profile: Option<&str>, robot: Option<&str>) -> Result<RobotProfile> {
    crate::robots::profile(crate::robots::profile_for(profile, robot))
        .context("loading the robot profile")
}

/// Progress on stderr, `label done/total episodes, elapsed, ETA`, at most
/// twice a second and at the end.
fn progress_line(label: &'static str) -> impl FnMut(usize, usize) {
    let mut line = super::progress::counted(label, |d, t| format!("{d}/{t} episodes"));
    move |done, total| line(done as u64, total as u64)
}

/// `kata export`.
pub fn export(args: &ExportArgs) -> Result<ExitCode> {
    let ExportFormat::Lerobot(a) = &args.format;
    let profile = load_profile(a.profile.as_deref(), a.robot.as_deref())?;
    let robot = a.robot.clone().unwrap_or_else(|| profile.name.clone());
    let opts = ExportOptions {
        episodes: a
            .episodes
            .clone()
            .unwrap_or_else(|| paths::episodes_dir(&robot)),
        out: a.out.clone(),
        robot_type: Some(robot),
        frames: if a.no_images {
            FrameExport::None
        } else if a.video {
            FrameExport::Video
        } else {
            FrameExport::Images
        },
        checkpoint: a.checkpoint.clone(),
        task: a.task.clone(),
    };
    let start = Instant::now();
    let report = lerobot::export(&opts, &profile, &mut progress_line("exported"))
        .with_context(|| format!("exporting to {}", opts.out.display()))?;
    let secs = start.elapsed().as_secs_f64();
    println!(
        "exported {} episodes ({} frames, {} tasks{}) to {} in {secs:.2} s: {} data file(s){}, {:.1} MB, {:.0} frames/s",
        report.episodes,
        report.frames,
        report.tasks,
        if opts.checkpoint.is_some() {
            format!(", {} with p_k", report.with_pb)
        } else {
            String::new()
        },
        opts.out.display(),
        report.data_files,
        if report.video_files > 0 {
            format!(", {} video file(s)", report.video_files)
        } else {
            String::new()
        },
        report.bytes as f64 / 1e6,
        report.frames as f64 / secs.max(1e-9),
    );
    Ok(ExitCode::SUCCESS)
}

/// `kata import`.
pub fn import(args: &ImportArgs) -> Result<ExitCode> {
    let ImportFormat::Lerobot(a) = &args.format;
    let profile = load_profile(a.profile.as_deref(), a.robot.as_deref())?;
    let robot = a.robot.clone().unwrap_or_else(|| profile.name.clone());
    let mut opts = ImportOptions::new(
        &a.dataset,
        a.out.clone().unwrap_or_else(|| paths::episodes_dir(&robot)),
    );
    opts.robot = Some(robot);
    opts.state_feature = a.state_feature.clone();
    opts.action_feature = a.action_feature.clone();
    opts.image_feature = a.image_feature.clone();
    let start = Instant::now();
    let report = lerobot::import(&opts, &profile, &mut progress_line("imported"))
        .with_context(|| format!("importing {}", a.dataset.display()))?;
    let secs = start.elapsed().as_secs_f64();
    println!(
        "imported {} episodes ({} frames) into {} in {secs:.2} s, {:.0} frames/s{}{}",
        report.episodes,
        report.frames,
        opts.out.display(),
        report.frames as f64 / secs.max(1e-9),
        if report.skipped_existing > 0 {
            format!(
                "; {} already there, left as they were",
                report.skipped_existing
            )
        } else {
            String::new()
        },
        if report.out_of_limits > 0 {
            format!(
                "; {} values outside the profile's limits (kept)",
                report.out_of_limits
            )
        } else {
            String::new()
        },
    );
    Ok(ExitCode::SUCCESS)
}
