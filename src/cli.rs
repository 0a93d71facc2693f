//! The command line: clap definitions and dispatch. Each subcommand's glue
//! (argument checks, progress output, files) lives in `cli/<name>.rs`; the
//! work itself is done by library modules.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, CommandFactory, FromArgMatches, Parser, Subcommand};

use crate::robots::{self, SimKind};
use crate::teleop::ParamSpec;

mod bench;
pub use bench::{
    BenchArgs, BenchKind, BenchLinkArgs, BenchModelArgs, BenchRecordArgs, BenchRepsArgs,
    BenchStationArgs,
};
mod body_image;
mod episodes;
pub use episodes::{EpisodesAction, EpisodesArgs};
mod experiment;
mod lerobot;
mod logging;
mod play;
mod progress;
mod record;
mod sim;
mod station;
mod store;
mod train;
mod trainer;

/// kata: teleoperation and teaching station for imitation learning with
/// motion-style constraints through parametric bias.
#[derive(Debug, Parser)]
#[command(name = "kata", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// Top-level subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulated robots.
    Sim(SimArgs),
    /// Train an RNNPB on recorded episodes.
    Train(TrainArgs),
    /// Reproduce the paper's experiments end to end.
    Experiment(ExperimentArgs),
    /// Benchmarks that print JSON.
    Bench(BenchArgs),
    /// A muscle-driven robot's body image: learn it from the arm's own motion.
    #[command(name = "bodyimage")]
    BodyImage(body_image::BodyImageArgs),
    /// Recorded episodes: list, show, label, remove, verify, recover.
    Episodes(EpisodesArgs),
    /// Write episodes in another tool's format (LeRobot).
    Export(lerobot::ExportArgs),
    /// Read another tool's dataset (LeRobot) into episodes.
    Import(lerobot::ImportArgs),
    /// A Zenoh router (until Ctrl-C): where stations, stores and robots on
    /// several machines meet.
    Router(store::RouterArgs),
    /// A training server (`serve`) that stations train on over Zenoh
    /// (`kata train --on NAME`, `kata station --trainer NAME`), and its jobs.
    Trainer(trainer::TrainerArgs),
    /// Record one episode from a robot over the link.
    Record(RecordArgs),
    /// Run a trained policy on a robot over the link (recorded as an episode).
    Play(PlayArgs),
    /// The station: capture, label, train and play in one terminal UI (or
    /// headless). `kata` alone opens it on the simulated arm in-process.
    Station(StationArgs),
}

/// `kata station`
#[derive(Debug, Clone, Args)]
pub struct StationArgs {
    /// Robot name: the namespace of its topics; a built-in profile's name
    /// also picks that profile [default: the profile's name].
    #[arg(long)]
    pub robot: Option<String>,
    /// Robot profile (a built-in name or a TOML path) [default: the
    /// built-in profile `--robot` names, else the default robot's].
    #[arg(long)]
    pub profile: Option<String>,
    /// Data directory: episodes, checkpoints, the station's settings
    /// [default: `~/.local/share/kata/<robot>`, or `$KATA_DATA_DIR/<robot>`].
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// No terminal UI: commands on stdin, JSON lines of events on stdout.
    #[arg(long)]
    pub headless: bool,
    /// Run the profile's simulator in this process instead of connecting to a robot.
    #[arg(long)]
    pub embedded: bool,
    /// Embedded simulator: simulated seconds per wall second.
    #[arg(long = "rate-scale", default_value_t = 1.0)]
    pub rate_scale: f64,
    /// Embedded simulator: sensor noise seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The lab's episode store (`kata episodes serve --name NAME`) that the
    /// Episodes tab lists and pulls from, reached through --connect.
    #[arg(long)]
    pub store: Option<String>,
    /// The training server (`kata trainer serve --name NAME`) the Train tab
    /// trains on instead of this machine, reached through --connect.
    #[arg(long, value_name = "NAME")]
    pub trainer: Option<String>,
    /// A hand tracker's `geometry_msgs/msg/PoseStamped` topic (its Zenoh
    /// key, e.g. `vive/controller/pose`): adds the `tracker` source on a
    /// robot with an IK hand (MusashiLarm). With --embedded it is reached
    /// through --connect, --listen or --zenoh-config.
    #[arg(long, value_name = "KEY", conflicts_with_all = ["vive", "tracker_replay"])]
    pub tracker: Option<String>,
    /// An episode file whose recorded tracker poses (`PoseStamped`) replay
    /// as the `tracker` source, from the start of each episode.
    #[arg(long, value_name = "EPISODE", conflicts_with = "vive")]
    pub tracker_replay: Option<PathBuf>,
    /// The right-hand VIVE controller through OpenVR on this machine
    /// (feature `vive`, SteamVR running) as the `tracker` source.
    #[arg(long)]
    pub vive: bool,
    /// The gamepad mapping (TOML; feature `gamepad`) [default:
    /// `~/.config/kata/gamepad.toml` if present, else the built-in one].
    #[arg(long, value_name = "PATH")]
    pub gamepad_map: Option<PathBuf>,
    /// Network options (with --embedded: only for --tracker).
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

impl StationArgs {
    /// What `kata` with no arguments runs: the default robot's simulator
    /// in-process.
    pub fn embedded_default() -> Self {
        Self {
            robot: None,
            profile: None,
            data: None,
            headless: false,
            embedded: true,
            rate_scale: 1.0,
            seed: 0,
            store: None,
            trainer: None,
            tracker: None,
            tracker_replay: None,
            vive: false,
            gamepad_map: None,
            zenoh: ZenohArgs {
                connect: Vec::new(),
                listen: Vec::new(),
                zenoh_config: None,
            },
        }
    }
}

/// Which robot, and how to reach it (shared by `record` and `play`).
#[derive(Debug, Clone, Args)]
pub struct RobotArgs {
    /// Robot name: the namespace of its topics; a built-in profile's name
    /// also picks that profile [default: the profile's name].
    #[arg(long)]
    pub robot: Option<String>,
    /// Robot profile (a built-in name or a TOML path) [default: the
    /// built-in profile `--robot` names, else the default robot's].
    #[arg(long)]
    pub profile: Option<String>,
    /// Seconds to wait for the robot's first state.
    #[arg(long, default_value_t = 10.0)]
    pub wait: f64,
    /// Network options.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// `kata record`
#[derive(Debug, Args)]
pub struct RecordArgs {
    /// The robot.
    #[command(flatten)]
    pub robot: RobotArgs,
    /// Episode directory [default: `<data dir>/<robot>/episodes`].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// A label as key=value (repeatable), e.g. `--label task=reach`.
    #[arg(long = "label", value_name = "KEY=VALUE")]
    pub labels: Vec<String>,
    /// Who demonstrates [default: $USER].
    #[arg(long)]
    pub operator: Option<String>,
    /// Where commands come from: one of the robot's teleoperation sources
    /// (`scripted`, `jog`, ...), or `none` to only record what the robot and
    /// others publish [default: the robot's first source].
    #[arg(long)]
    pub source: Option<String>,
    /// The source's parameters, from their flags (`--PARAM VALUE`, listed
    /// below; each robot's sources have their own).
    #[arg(skip)]
    pub params: Vec<(String, f64)>,
    /// Ticks to record [default with a scripted source: 60].
    #[arg(long, conflicts_with = "duration")]
    pub ticks: Option<u64>,
    /// Seconds to record [default without --ticks: until Enter or Ctrl-C].
    #[arg(long)]
    pub duration: Option<f64>,
    /// Skip homing (holding the source's start command before recording).
    #[arg(long = "no-home")]
    pub no_home: bool,
    /// Episode id [default: the start time, e.g. `20261215-143012-123`].
    #[arg(long)]
    pub id: Option<String>,
    /// Outcome: success, failure, aborted or unknown.
    #[arg(long, default_value = "unknown", value_parser = |s: &str| s.parse::<crate::episode::meta::Outcome>())]
    pub outcome: crate::episode::meta::Outcome,
    /// Free-text notes.
    #[arg(long, default_value = "")]
    pub notes: String,
    /// Print events as JSON lines on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `kata play`
#[derive(Debug, Args)]
pub struct PlayArgs {
    /// The robot.
    #[command(flatten)]
    pub robot: RobotArgs,
    /// Checkpoint [default: `<data dir>/<robot>/checkpoints/current.safetensors`].
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Starting p, comma separated (default: the origin).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        conflicts_with = "episode"
    )]
    pub p: Option<Vec<f64>>,
    /// Start from the trained p_k of this training episode.
    #[arg(long)]
    pub episode: Option<String>,
    /// Style weights as cost=alpha, e.g. `tension=0.1,lvelocity=-0.3`
    /// (costs: tension, lvelocity, jvelocity; > 0 minimises, < 0 maximises).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub alpha: Vec<String>,
    /// Update p online while running.
    #[arg(long)]
    pub online: bool,
    /// Online update without term A (style terms only).
    #[arg(long = "no-term-a")]
    pub no_term_a: bool,
    /// Ticks to run.
    #[arg(long, default_value_t = 60)]
    pub ticks: usize,
    /// Episode directory to record into and to find `--episode` in
    /// [default: `<data dir>/<robot>/episodes`].
    #[arg(long)]
    pub episodes: Option<PathBuf>,
    /// Do not record the run.
    #[arg(long = "no-record")]
    pub no_record: bool,
    /// A label for the recorded run as key=value (repeatable).
    #[arg(long = "label", value_name = "KEY=VALUE")]
    pub labels: Vec<String>,
    /// Print the result as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `kata sim NAME demo|serve`: one subcommand per simulator in the
/// registry ([`robots::SIMULATORS`]), each with the flags of its constants
/// and its demonstrators' parameters.
#[derive(Debug)]
pub struct SimArgs {
    /// Which simulator (`tendon`, ...).
    pub kind: String,
    /// What to do with it.
    pub action: SimAction,
    /// Its constants set on the command line: `(field of [sim.NAME], value)`.
    pub sets: Vec<(String, f64)>,
    /// Its demonstrator's parameters set on the command line: `(key, value)`.
    pub params: Vec<(String, f64)>,
}

/// What `kata sim NAME` does.
#[derive(Debug)]
pub enum SimAction {
    /// Run a scripted demonstrator for one episode and write it as CSV.
    Demo(DemoArgs),
    /// Run the robot on the network: it publishes its state at the
    /// profile's rate, obeys commands, and keeps its own watchdog and e-stop.
    Serve(ServeArgs),
}

/// Flags for the parameters `params`, as `--KEY-WITH-DASHES VALUE`.
fn param_args(params: &[ParamSpec]) -> Vec<clap::Arg> {
    params
        .iter()
        .map(|p| {
            let unit = if p.unit.is_empty() {
                String::new()
            } else {
                format!(" [{}]", p.unit)
            };
            clap::Arg::new(format!("param:{}", p.key))
                .long(p.flag())
                .value_name("VALUE")
                .value_parser(clap::value_parser!(f64))
                .help(format!("Demonstrator parameter: {}{unit}", p.name))
        })
        .collect()
}

/// `(key, value)` of every parameter of `params` given in `m`.
fn param_values(m: &clap::ArgMatches, params: &[ParamSpec]) -> Vec<(String, f64)> {
    params
        .iter()
        .filter_map(|p| {
            let v = m.try_get_one::<f64>(&format!("param:{}", p.key)).ok()??;
            Some((p.key.to_string(), *v))
        })
        .collect()
}

/// Every parameter of every registered simulator's demonstrators, each once.
fn all_source_params() -> Vec<ParamSpec> {
    let mut out: Vec<ParamSpec> = Vec::new();
    for k in robots::SIMULATORS {
        for p in k.source_params() {
            if !out.iter().any(|q| q.key == p.key) {
                out.push(p);
            }
        }
    }
    out
}

fn sim_command(kind: &dyn SimKind) -> clap::Command {
    let options: Vec<clap::Arg> = kind
        .options()
        .iter()
        .map(|o| {
            clap::Arg::new(format!("set:{}", o.key))
                .long(o.flag)
                .value_name("VALUE")
                .value_parser(clap::value_parser!(f64))
                .help(format!("{} (sets `sim.{}.{}`)", o.help, kind.name(), o.key))
        })
        .collect();
    let params = param_args(&kind.source_params());
    clap::Command::new(kind.name())
        .about(kind.about())
        .subcommand_required(true)
        .subcommand(
            DemoArgs::augment_args(clap::Command::new("demo"))
                .about("Run a scripted demonstrator for one episode and write it as CSV")
                .args(options.clone())
                .args(params),
        )
        .subcommand(
            ServeArgs::augment_args(clap::Command::new("serve"))
                .about(
                    "Run the robot on the network: it publishes its state at the profile's \
                     rate, obeys commands, and keeps its own watchdog and e-stop",
                )
                .args(options),
        )
}

impl FromArgMatches for SimArgs {
    fn from_arg_matches(m: &clap::ArgMatches) -> Result<Self, clap::Error> {
        let missing = |what: &str| {
            clap::Error::raw(
                clap::error::ErrorKind::MissingSubcommand,
                format!("kata sim: {what}\n"),
            )
        };
        let (name, km) = m.subcommand().ok_or_else(|| {
            missing(&format!(
                "name a simulator ({})",
                robots::sim_names().join(", ")
            ))
        })?;
        let kind = robots::sim_kind(name).ok_or_else(|| missing("no such simulator"))?;
        let (action, am) = km
            .subcommand()
            .ok_or_else(|| missing("say demo or serve"))?;
        let sets = kind
            .options()
            .iter()
            .filter_map(|o| {
                let v = am.try_get_one::<f64>(&format!("set:{}", o.key)).ok()??;
                Some((o.key.to_string(), *v))
            })
            .collect();
        let params = param_values(am, &kind.source_params());
        let action = match action {
            "demo" => SimAction::Demo(DemoArgs::from_arg_matches(am)?),
            _ => SimAction::Serve(ServeArgs::from_arg_matches(am)?),
        };
        Ok(SimArgs {
            kind: name.to_string(),
            action,
            sets,
            params,
        })
    }

    fn update_from_arg_matches(&mut self, m: &clap::ArgMatches) -> Result<(), clap::Error> {
        *self = Self::from_arg_matches(m)?;
        Ok(())
    }
}

impl Args for SimArgs {
    fn augment_args(cmd: clap::Command) -> clap::Command {
        robots::SIMULATORS
            .iter()
            .fold(cmd.subcommand_required(true), |c, k| {
                c.subcommand(sim_command(*k))
            })
    }

    fn augment_args_for_update(cmd: clap::Command) -> clap::Command {
        Self::augment_args(cmd)
    }
}

/// How to reach the Zenoh network (shared by every networked command).
#[derive(Debug, Clone, Args)]
pub struct ZenohArgs {
    /// Zenoh endpoint to connect to, e.g. `tcp/192.168.1.20:7447` (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Zenoh endpoint to listen on, e.g. `tcp/0.0.0.0:7447` (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// A Zenoh configuration file (Zenoh's JSON5 format) for everything else:
    /// routers, TLS, user/password, access control.
    #[arg(long = "zenoh-config", value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

impl ZenohArgs {
    /// As library options.
    pub fn options(&self) -> crate::link::zenoh::ZenohOptions {
        crate::link::zenoh::ZenohOptions {
            connect: self.connect.clone(),
            listen: self.listen.clone(),
            config_file: self.zenoh_config.clone(),
        }
    }
}

/// `kata sim NAME serve`
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Robot name: the namespace of its topics (default: the profile's name).
    #[arg(long)]
    pub robot: Option<String>,
    /// Robot profile (a built-in name or a TOML path) with this simulator's
    /// `[sim.NAME]` table [default: the simulator's own].
    #[arg(long)]
    pub profile: Option<String>,
    /// Simulated seconds per wall-clock second (1: real time; more for tests).
    #[arg(long = "rate-scale", default_value_t = 1.0)]
    pub rate_scale: f64,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 0, conflicts_with = "no_noise")]
    pub seed: u64,
    /// Turn sensor noise off.
    #[arg(long = "no-noise")]
    pub no_noise: bool,
    /// Stop after this many seconds of wall time (default: until Ctrl-C).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Network options.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// `kata sim NAME demo`
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Which teleoperation source demonstrates [default: the first scripted one].
    #[arg(long)]
    pub source: Option<String>,
    /// Number of recorded ticks.
    #[arg(long, default_value_t = 60)]
    pub steps: usize,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 0, conflicts_with = "no_noise")]
    pub seed: u64,
    /// Turn sensor noise off.
    #[arg(long = "no-noise")]
    pub no_noise: bool,
    /// Output CSV file (header `t,<signal>_<unit>,...`).
    #[arg(long)]
    pub csv: PathBuf,
    /// Robot profile (a built-in name or a TOML path) with this simulator's
    /// `[sim.NAME]` table [default: the simulator's own].
    #[arg(long)]
    pub profile: Option<String>,
}

/// `kata train`
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Directory of episodes: recorded MCAP episodes (`kata record`; policy
    /// runs and episodes labelled `exclude=true` are left out), or CSV files
    /// as `kata sim NAME demo` writes them [default: `<data dir>/<robot>/episodes`].
    #[arg(long)]
    pub episodes: Option<PathBuf>,
    /// Robot name, for the default directories [default: the profile's name].
    #[arg(long)]
    pub robot: Option<String>,
    /// Robot profile (a built-in name or a TOML path) [default: the
    /// built-in profile `--robot` names, else the default robot's].
    #[arg(long)]
    pub profile: Option<String>,
    /// Training epochs (one epoch = one Adam step on the whole batch).
    #[arg(long, default_value_t = crate::model::train::DEFAULT_EPOCHS)]
    pub epochs: usize,
    /// Checkpoint path: weights as `CKPT` (safetensors), metadata as `CKPT.json`
    /// [default: `<data dir>/<robot>/checkpoints/current.safetensors`, what `kata play` runs].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Dimension of p (default: the profile's).
    #[arg(long = "pb-dim")]
    pub pb_dim: Option<usize>,
    /// Seed of the weight initialisation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Standard deviation of the Gaussian noise on every training input, in
    /// z-units (0: the paper's clean teacher forcing). A training server
    /// (--on) trains with its default.
    #[arg(
        long = "input-noise",
        value_name = "Z",
        default_value_t = crate::model::train::DEFAULT_INPUT_NOISE_Z,
        conflicts_with = "on"
    )]
    pub input_noise: f32,
    /// Arithmetic of the training products: f32 (the reference), or bf16
    /// (bf16 operands, f32 accumulation; f32 where the CPU lacks AVX-512 BF16).
    /// A training server (`--on`) trains with its own default, f32.
    #[arg(
        long,
        default_value_t = crate::model::train::Precision::F32,
        conflicts_with = "on"
    )]
    pub precision: crate::model::train::Precision,
    /// Write a checkpoint every N epochs.
    #[arg(long = "checkpoint-every", default_value_t = 500)]
    pub checkpoint_every: usize,
    /// Autoencoder epochs, for a robot whose state is its camera's latent
    /// (trained first, on every episode's frames).
    #[arg(long = "ae-epochs", default_value_t = crate::model::policy_train::DEFAULT_AE_EPOCHS)]
    pub ae_epochs: usize,
    /// Resume from the checkpoint at `--out` (an interrupted run on the same
    /// episodes).
    #[arg(long)]
    pub resume: bool,
    /// Train from scratch. Without it, a checkpoint at `--out` is continued
    /// (warm start): its weights and `p_k` are kept, new episodes get `p_k`,
    /// removed ones lose theirs, and the run stops at its plateau.
    #[arg(long, conflicts_with = "resume")]
    pub scratch: bool,
    /// Train on the training server NAME (`kata trainer serve --name
    /// NAME`, reached through --connect) instead of here: the recorded
    /// episodes it lacks are sent, progress is shown, and its checkpoint is
    /// verified by hash before it is written to --out. Run the same command
    /// again to attach to a job that is still running.
    #[arg(long, value_name = "NAME", conflicts_with = "resume")]
    pub on: Option<String>,
    /// Network options (with --on).
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// `kata experiment`
#[derive(Debug, Args)]
pub struct ExperimentArgs {
    /// Which experiment.
    #[arg(value_enum)]
    pub which: ExperimentChoice,
    /// Training epochs.
    #[arg(long, default_value_t = crate::model::train::DEFAULT_EPOCHS)]
    pub epochs: usize,
    /// Seed of the weights, the noise and everything else.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// A seed sweep instead of one seed (`0-9`, `0,3,5-7`; tendon-1 and
    /// tendon-2): every seed in turn into `--out`/seed-N with the headline
    /// PB method, one table of every check at every seed in `--out`/sweep.md
    /// (and sweep.json), rewritten after each seed.
    #[arg(long, conflicts_with = "seed")]
    pub seeds: Option<String>,
    /// Output directory for metrics.json, report.md and the plots.
    #[arg(long)]
    pub out: PathBuf,
    /// Robot profile (a built-in name or a TOML path) with the tendon arm's
    /// `[sim.tendon]` table, the robot of the paper's experiments.
    #[arg(long, default_value = crate::experiment::PROFILE)]
    pub profile: String,
    /// pr2-box, musashi-box: demonstrations to record [default: 42 and 40,
    /// the paper's].
    #[arg(long)]
    pub demos: Option<usize>,
    /// pr2-box, musashi-box: autoencoder training epochs.
    #[arg(long, default_value_t = 30)]
    pub ae_epochs: usize,
    /// musashi-box: the range of the demonstrations' body-image target
    /// tension f_ref, `LO,HI` [N] (`10,10`: the paper's fixed 10 N)
    /// [default: 2,20].
    #[arg(long, value_parser = parse_range)]
    pub f_ref_range: Option<[f64; 2]>,
    /// pr2-box, musashi-box: trials before and after each online update.
    #[arg(long, default_value_t = 3)]
    pub trials: usize,
    /// musashi-box: the online updates' alphas as a multiple of kata's
    /// robust ones (3 for muscle-length velocity, 6 for tension).
    #[arg(long, default_value_t = 1.0, value_parser = parse_positive)]
    pub alpha_scale: f64,
    /// Arithmetic of the training products: f32 (the reference), or bf16
    /// (bf16 operands, f32 accumulation; f32 where the CPU lacks AVX-512 BF16).
    #[arg(long, default_value_t = crate::model::train::Precision::F32)]
    pub precision: crate::model::train::Precision,
}

/// `LO,HI`: two finite numbers, `LO <= HI`.
fn parse_range(text: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [lo, hi] = parts.as_slice() else {
        return Err(format!("expected LO,HI, found `{text}`"));
    };
    let num = |s: &str| finite(s).ok_or_else(|| format!("expected a number, found `{s}`"));
    let (lo, hi) = (num(lo)?, num(hi)?);
    if lo > hi {
        return Err(format!("expected LO <= HI, found {lo} > {hi}"));
    }
    Ok([lo, hi])
}

/// A finite number above zero.
fn parse_positive(text: &str) -> Result<f64, String> {
    finite(text.trim())
        .filter(|v| *v > 0.0)
        .ok_or_else(|| format!("expected a number above zero, found `{text}`"))
}

/// `text` as a finite number, if it is one.
fn finite(text: &str) -> Option<f64> {
    text.parse::<f64>().ok().filter(|v| v.is_finite())
}

/// The experiments `kata experiment` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExperimentChoice {
    /// The tendon arm, experiment 1: configuration r and force style.
    #[value(name = "tendon-1")]
    Tendon1,
    /// The tendon arm, experiment 2: force style and speed style.
    #[value(name = "tendon-2")]
    Tendon2,
    /// PR2 opens a box: mirrored demonstrations, the camera autoencoder,
    /// online joint-velocity updates (`--profile` does not apply).
    #[value(name = "pr2-box")]
    Pr2Box,
    /// MusashiLarm closes a box: the body image learned by babbling,
    /// demonstrations through a tracker stream, IK and the body image, the
    /// camera autoencoder, online length-velocity and tension updates
    /// (`--profile` does not apply).
    #[value(name = "musashi-box")]
    MusashiBox,
}

/// The command line, with the flags of every registered demonstrator's
/// parameters on `kata record`.
fn command() -> clap::Command {
    Cli::command().mut_subcommand("record", |c| c.args(param_args(&all_source_params())))
}

/// Parse the process arguments and run. Returns the exit code on success.
pub fn run() -> anyhow::Result<ExitCode> {
    let matches = command().get_matches();
    let mut cli = match Cli::from_arg_matches(&matches) {
        Ok(c) => c,
        Err(e) => e.exit(),
    };
    if let (Some(Command::Record(args)), Some(("record", m))) =
        (cli.command.as_mut(), matches.subcommand())
    {
        args.params = param_values(m, &all_source_params());
    }
    match cli.command {
        None => {
            logging::init("station", false);
            station::run(&StationArgs::embedded_default())
        }
        Some(Command::Station(args)) => {
            logging::init("station", args.headless);
            station::run(&args)
        }
        Some(Command::Sim(args)) => match &args.action {
            SimAction::Demo(d) => sim::demo(&args, d),
            SimAction::Serve(a) => {
                logging::init("sim-serve", true);
                sim::serve(&args, a)
            }
        },
        Some(Command::Train(args)) => train::run(&args),
        Some(Command::Experiment(args)) => experiment::run_cmd(&args),
        Some(Command::BodyImage(args)) => body_image::run(&args),
        Some(Command::Bench(args)) => match args.which {
            BenchKind::Model(m) => bench::model(&m),
            BenchKind::Link(l) => {
                logging::init("bench", true);
                bench::link(&l)
            }
            BenchKind::Record(r) => bench::record(&r),
            BenchKind::Pr2(a) => bench::pr2(&a),
            BenchKind::Musashi(a) => bench::musashi(&a),
            BenchKind::Retrain(a) => bench::retrain(&a),
            BenchKind::Station(s) => {
                logging::init("bench", true);
                bench::station(&s)
            }
        },
        Some(Command::Episodes(args)) => episodes::run(&args),
        Some(Command::Export(args)) => lerobot::export(&args),
        Some(Command::Import(args)) => lerobot::import(&args),
        Some(Command::Trainer(args)) => trainer::run(&args),
        Some(Command::Router(args)) => {
            logging::init("router", true);
            store::router(&args)
        }
        Some(Command::Record(args)) => {
            logging::init("record", true);
            record::run(&args)
        }
        Some(Command::Play(args)) => {
            logging::init("play", true);
            play::run(&args)
        }
    }
}
