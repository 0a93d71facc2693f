//! `kata trainer serve|jobs|cancel` and `kata train --on NAME`: training on
//! another machine ([`crate::link::zenoh::trainer`]).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};

use super::progress::ProgressLine;
use super::ZenohArgs;
use crate::link::zenoh::trainer::{
    request_for, JobNews, JobState, JobStatusV1, TrainSettingsV1, TrainerClient, TrainerServer,
};
use crate::link::zenoh::Role;
use crate::model::train::TrainProgress;
use crate::profile::RobotProfile;

/// `kata trainer`
#[derive(Debug, Args)]
pub struct TrainerArgs {
    /// What to do.
    #[command(subcommand)]
    pub action: TrainerAction,
}

/// `kata trainer ACTION`
#[derive(Debug, Subcommand)]
pub enum TrainerAction {
    /// Take training jobs from stations over Zenoh until Ctrl-C.
    Serve(ServeArgs),
    /// List a training server's jobs.
    Jobs(OnArgs),
    /// Cancel a job on a training server.
    Cancel(CancelArgs),
}

/// `kata trainer serve`
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// The server's name, which stations train `--on`.
    #[arg(long)]
    pub name: String,
    /// Where the server keeps the episodes it was sent and its jobs
    /// [default: `<data dir>/trainer-NAME`].
    #[arg(long)]
    pub dir: Option<PathBuf>,
    /// Network options.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// A training server to talk to.
#[derive(Debug, Args)]
pub struct OnArgs {
    /// The training server (`kata trainer serve --name NAME`).
    #[arg(long)]
    pub on: String,
    /// One JSON object per job instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Network options.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// `kata trainer cancel`
#[derive(Debug, Args)]
pub struct CancelArgs {
    /// The job's id (`kata trainer jobs`).
    pub job: String,
    /// The server and the network.
    #[command(flatten)]
    pub on: OnArgs,
}

/// `kata trainer ACTION`.
pub fn run(args: &TrainerArgs) -> Result<ExitCode> {
    match &args.action {
        TrainerAction::Serve(a) => serve(a),
        TrainerAction::Jobs(a) => jobs(a),
        TrainerAction::Cancel(a) => cancel(a),
    }
}

fn open(zenoh: &ZenohArgs) -> Result<zenoh::Session> {
    Ok(zenoh.options().open(Role::Station)?)
}

fn serve(args: &ServeArgs) -> Result<ExitCode> {
    super::logging::init("trainer", true);
    let stop = super::store::ctrl_c()?;
    let dir = args
        .dir
        .clone()
        .unwrap_or_else(|| crate::app::paths::data_dir(&format!("trainer-{}", args.name)));
    let session = open(&args.zenoh)?;
    let _server = TrainerServer::start(&session, &args.name, &dir)
        .with_context(|| format!("starting training server `{}`", args.name))?;
    println!(
        "kata trainer `{}` ready, jobs and episodes in {}; Ctrl-C stops",
        args.name,
        dir.display()
    );
    super::store::wait_for(&stop);
    Ok(ExitCode::SUCCESS)
}

/// One line of `kata trainer jobs`.
fn describe(s: &JobStatusV1) -> String {
    let mut line = format!(
        "{:<14} {:<10} {:<12} {:<14} {} episodes",
        s.id,
        s.state.name(),
        s.station,
        s.robot,
        s.episodes
    );
    match s.state {
        JobState::Queued => line += &format!(", position {}", s.queue_position),
        JobState::Training => {
            line += &format!(
                ", {} epoch {}/{}, loss {}",
                s.phase.as_deref().unwrap_or("starting"),
                s.epoch,
                s.epochs,
                s.loss.map_or("-".into(), |l| format!("{l:.3e}"))
            )
        }
        JobState::Finished => {
            if let Some(r) = &s.result {
                line += &format!(", {} epochs in {:.1} s", r.epochs_done, r.wall_s);
            }
        }
        JobState::Failed | JobState::Cancelled => line += &format!(": {}", s.message),
    }
    line
}

fn jobs(args: &OnArgs) -> Result<ExitCode> {
    let session = open(&args.zenoh)?;
    let all = TrainerClient::new(&session, &args.on).jobs()?;
    for s in &all {
        if args.json {
            println!("{}", serde_json::to_string(s)?);
        } else {
            println!("{}", describe(s));
        }
    }
    if all.is_empty() && !args.json {
        println!("no jobs on trainer `{}`", args.on);
    }
    Ok(ExitCode::SUCCESS)
}

fn cancel(args: &CancelArgs) -> Result<ExitCode> {
    let session = open(&args.on.zenoh)?;
    let s = TrainerClient::new(&session, &args.on.on).cancel(&args.job)?;
    println!("{}", describe(&s));
    Ok(ExitCode::SUCCESS)
}

/// `kata train --on SERVER`: submit the episodes of `dir` (or attach to
/// the same job), show its progress, fetch and verify the checkpoint into
/// `out`. Ctrl-C leaves the job running on the server.
pub fn train_remote(
    args: &super::TrainArgs,
    server: &str,
    profile: &RobotProfile,
    robot: &str,
    dir: &Path,
    out: &Path,
) -> Result<ExitCode> {
    let station = crate::episode::meta::station_name();
    let settings = TrainSettingsV1 {
        epochs: args.epochs,
        seed: args.seed,
        pb_dim: args.pb_dim.unwrap_or(profile.pb_dim),
        ae_epochs: args.ae_epochs,
    };
    let warm = (!args.scratch).then_some(out);
    let request = request_for(profile, robot, &station, dir, settings, warm)
        .with_context(|| format!("preparing the job from {}", dir.display()))?;
    let session = open(&args.zenoh)?;
    let client = TrainerClient::new(&session, server);
    let never = AtomicBool::new(false);
    let mut bar = ProgressLine::new(server.to_string());
    let mut last_state = None;
    let mut phase = None;
    let run = client
        .train(&request, dir, out, &never, &mut |news| match news {
            JobNews::Submitted(reply) if reply.created => eprintln!(
                "job {} on `{server}`: {} episodes ({} sent, the rest it had){}",
                reply.status.id,
                reply.status.episodes,
                reply.status.fetched,
                if request.warm.is_some() {
                    format!(", continuing from {}", out.display())
                } else {
                    String::new()
                }
            ),
            JobNews::Submitted(reply) => eprintln!(
                "attached to job {} on `{server}` (the same episodes and settings): {}",
                reply.status.id,
                describe(&reply.status)
            ),
            JobNews::Status(s) => {
                if last_state != Some(s.state) {
                    last_state = Some(s.state);
                    if s.state == JobState::Queued {
                        eprintln!("job {}: queued, position {}", s.id, s.queue_position);
                    }
                }
                if s.state == JobState::Training && s.epoch > 0 {
                    if phase.as_ref() != s.phase.as_ref() {
                        if phase.is_some() {
                            bar.finish();
                        }
                        phase = s.phase.clone();
                        bar = ProgressLine::new(format!(
                            "{server} {}",
                            s.phase.as_deref().unwrap_or("")
                        ));
                    }
                    bar.update(&TrainProgress {
                        epoch: s.epoch,
                        epochs: s.epochs,
                        loss: s.loss.unwrap_or(f64::NAN),
                        elapsed_s: s.elapsed_s,
                        eta_s: s.eta_s.unwrap_or(0.0),
                        best_loss: f64::NAN,
                        lr: 0.0,
                    });
                }
            }
        })
        .with_context(|| format!("training on `{server}` into {}", out.display()))?;
    if phase.is_some() {
        bar.finish();
    }
    let end = &run.status;
    let job = &end.id;
    let ckpt = match (end.state, &run.checkpoint) {
        (JobState::Finished, Some(ckpt)) => ckpt,
        (JobState::Cancelled, _) => {
            bail!("job {job} on `{server}` was cancelled: {}", end.message)
        }
        _ => bail!("job {job} on `{server}` failed: {}", end.message),
    };
    let r = end.result.as_ref();
    eprintln!(
        "done on `{server}`: {} epochs in {:.1} s ({}), kept epoch {} with loss {:.3e}; checkpoint verified (weights sha256 {}), written to {} (+ .json)",
        ckpt.meta.epochs_done,
        r.map_or(0.0, |r| r.wall_s),
        r.map_or("", |r| r.start.as_str()),
        r.map_or(0, |r| r.best_epoch),
        r.and_then(|r| r.best_loss).unwrap_or(f64::NAN),
        r.map_or("", |r| &r.weights.sha256[..12.min(r.weights.sha256.len())]),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}
