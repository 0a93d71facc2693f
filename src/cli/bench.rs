//! `kata bench` glue.

use std::process::ExitCode;

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};

use super::ZenohArgs;

use crate::experiment::ExperimentKind;
use crate::model::pb::Channels;

/// `kata bench`
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Which benchmark.
    #[command(subcommand)]
    pub which: BenchKind,
}

/// Benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchKind {
    /// Training epoch, inference step and PB update timings.
    Model(BenchModelArgs),
    /// State-to-command round trip over loopback Zenoh, between two processes.
    Link(BenchLinkArgs),
    /// Recorder throughput: a 96x96 RGB camera plus fast joint states into a
    /// real episode file, with its periodic syncs.
    Record(BenchRecordArgs),
    /// Control-loop jitter of the station while it trains on both cores.
    Station(BenchStationArgs),
    /// The PR2 path: simulator and camera, IK, encoding a frame,
    /// autoencoder training, RNNPB epoch, online PB update, whole tick.
    Pr2(BenchRepsArgs),
    /// MusashiLarm's capture path: simulator and camera, IK, body image,
    /// the capture tick.
    Musashi(BenchRepsArgs),
    /// Warm-started retraining against a full retrain, on a tendon experiment.
    Retrain(BenchRetrainArgs),
}

/// `kata bench pr2` and `kata bench musashi`
#[derive(Debug, Args)]
pub struct BenchRepsArgs {
    /// Repetitions of the slow parts (simulated demos or 30 s hand paths,
    /// training steps).
    #[arg(long, default_value_t = 10)]
    pub reps: usize,
}

/// `kata bench station`
#[derive(Debug, Args)]
pub struct BenchStationArgs {
    /// Seconds measured (while training runs, unless `--no-train`).
    #[arg(long, default_value_t = 30.0)]
    pub seconds: f64,
    /// Simulated seconds per wall second (1: the profile's real rate).
    #[arg(long = "rate-scale", default_value_t = 1.0)]
    pub rate_scale: f64,
    /// Epochs of the training run (it is cancelled at the end).
    #[arg(long, default_value_t = 100_000)]
    pub epochs: usize,
    /// Measure without training (the station recording, cores otherwise idle).
    #[arg(long = "no-train")]
    pub no_train: bool,
}

/// `kata bench record`
#[derive(Debug, Args)]
pub struct BenchRecordArgs {
    /// Recorded time [s].
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Image rate [Hz] (default: 10 times a 30 Hz camera).
    #[arg(long = "image-hz", default_value_t = 300.0)]
    pub image_hz: f64,
    /// Joint-state rate [Hz] (default: 10 times 1 kHz).
    #[arg(long = "joint-hz", default_value_t = 10_000.0)]
    pub joint_hz: f64,
    /// Write at the real rate (in 1 ms batches) instead of as fast as possible.
    #[arg(long)]
    pub paced: bool,
    /// Chunk compression: `none` or `zstd-N`.
    #[arg(long, default_value = "zstd-1")]
    pub compression: String,
    /// zstd worker threads (0: compress on the writing thread).
    #[arg(long, default_value_t = 0)]
    pub threads: u32,
    /// Target chunk size [bytes].
    #[arg(long, default_value_t = 1 << 20)]
    pub chunk: u64,
    /// Longest time between syncs [ms].
    #[arg(long = "sync-ms", default_value_t = 1000.0)]
    pub sync_ms: f64,
    /// Episode directory to record into (default: a temporary one, removed afterwards).
    #[arg(long)]
    pub dir: Option<PathBuf>,
}

/// `kata bench link`
#[derive(Debug, Args)]
pub struct BenchLinkArgs {
    /// Length of the measurement [s].
    #[arg(long, default_value_t = 60.0)]
    pub duration: f64,
    /// States per second.
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// Channels per JointState.
    #[arg(long, default_value_t = 25)]
    pub channels: usize,
    /// Run only the answering side (the benchmark starts it as a second process).
    #[arg(long, hide = true)]
    pub echo: bool,
    /// Network options (the answering side connects, the robot side listens).
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// `kata bench model`
#[derive(Debug, Args)]
pub struct BenchModelArgs {
    /// Repetitions of each measurement.
    #[arg(long, default_value_t = 30)]
    pub reps: usize,
}

/// `kata bench model`: the paper's experiment 1 data set (15 demonstrations
/// x 60 ticks).
pub fn model(args: &BenchModelArgs) -> Result<ExitCode> {
    let (profile, episodes) = crate::experiment::data_set(ExperimentKind::Tendon1, 0, 60)
        .context("building experiment 1's demonstrations")?;
    let channels = Channels::from_profile(&profile);
    let result = crate::bench::model(&episodes, profile.n_state(), &channels, args.reps);
    println!("{}", serde_json::to_string_pretty(&result)?);
    Ok(ExitCode::SUCCESS)
}

/// `kata bench link`: start the answering side as a second `kata` process,
/// run the robot side here, print JSON.
pub fn link(args: &BenchLinkArgs) -> Result<ExitCode> {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    use std::time::Duration;

    use anyhow::bail;

    if args.echo {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
            .context("cannot install the Ctrl-C handler")?;
        crate::bench::link::run_echo(&args.zenoh.options(), &stop)?;
        return Ok(ExitCode::SUCCESS);
    }
    if !(args.duration.is_finite() && args.duration > 0.0) {
        bail!("--duration must be > 0 s, got {}", args.duration);
    }
    if !(args.rate.is_finite() && args.rate > 0.0 && args.rate <= 100_000.0) {
        bail!("--rate must be in (0, 100000] Hz, got {}", args.rate);
    }
    let endpoint = crate::link::zenoh::ZenohOptions::free_loopback_tcp()?;
    let exe = std::env::current_exe().context("cannot find the kata executable")?;
    let mut echo = std::process::Command::new(exe)
        .args(["bench", "link", "--echo", "--connect", &endpoint])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .spawn()
        .context("cannot start the answering process")?;
    eprintln!(
        "kata: bench link: {} Hz x {} channels for {} s over {endpoint} (answering process pid {})",
        args.rate,
        args.channels,
        args.duration,
        echo.id()
    );
    let robot = super::ZenohArgs {
        listen: vec![endpoint],
        ..args.zenoh.clone()
    };
    let result = crate::bench::link::run_robot(
        &robot.options(),
        args.rate,
        args.channels,
        Duration::from_secs_f64(args.duration),
    );
    let _ = echo.kill();
    let _ = echo.wait();
    println!("{}", serde_json::to_string_pretty(&result?)?);
    Ok(ExitCode::SUCCESS)
}

/// `kata bench record`: recorder throughput, as JSON.
pub fn record(args: &BenchRecordArgs) -> Result<ExitCode> {
    use anyhow::bail;
    use std::time::Duration;

    use crate::bench::record::{record, RecordBenchConfig};
    use crate::episode::recording::{ChunkCompression, RecordOptions};

    let positive = |v: f64, name: &str| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(anyhow::anyhow!("--{name} must be > 0, got {v}"))
        }
    };
    positive(args.seconds, "seconds")?;
    positive(args.image_hz, "image-hz")?;
    positive(args.joint_hz, "joint-hz")?;
    positive(args.sync_ms, "sync-ms")?;
    let compression = match args.compression.strip_prefix("zstd-") {
        _ if args.compression == "none" => ChunkCompression::None,
        Some(level) => ChunkCompression::Zstd(
            level
                .parse()
                .with_context(|| format!("--compression `{}`: bad level", args.compression))?,
        ),
        None => bail!(
            "--compression: `none` or `zstd-N`, not `{}`",
            args.compression
        ),
    };
    let cfg = RecordBenchConfig {
        seconds: args.seconds,
        image_hz: args.image_hz,
        joint_hz: args.joint_hz,
        paced: args.paced,
        options: RecordOptions {
            sync_interval: Duration::from_secs_f64(args.sync_ms / 1e3),
            chunk_size: args.chunk,
            compression,
            compression_threads: args.threads,
        },
        ..RecordBenchConfig::default()
    };
    let (dir, temp) = match &args.dir {
        Some(d) => (d.clone(), false),
        None => (
            std::env::temp_dir().join(format!("kata-bench-record-{}", std::process::id())),
            true,
        ),
    };
    let result = record(&dir, &cfg);
    if temp {
        let _ = std::fs::remove_dir_all(&dir);
    }
    println!("{}", serde_json::to_string_pretty(&result?)?);
    Ok(ExitCode::SUCCESS)
}

/// `kata bench station`: control-loop jitter while training, as JSON.
pub fn station(args: &BenchStationArgs) -> Result<ExitCode> {
    use crate::bench::station::{run, StationBenchConfig};

    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        anyhow::bail!("--seconds must be > 0, got {}", args.seconds);
    }
    if !(args.rate_scale.is_finite() && args.rate_scale > 0.0) {
        anyhow::bail!("--rate-scale must be > 0, got {}", args.rate_scale);
    }
    let kit = crate::robots::Robot::resolve(crate::robots::DEFAULT_PROFILE)?;
    let dir = std::env::temp_dir().join(format!("kata-bench-station-{}", std::process::id()));
    let result = run(
        &dir,
        kit,
        &StationBenchConfig {
            rate_scale: args.rate_scale,
            seconds: args.seconds,
            epochs: args.epochs.max(1),
            train: !args.no_train,
        },
    );
    let _ = std::fs::remove_dir_all(&dir);
    println!("{}", serde_json::to_string_pretty(&result?)?);
    Ok(ExitCode::SUCCESS)
}

/// `kata bench pr2`: the PR2 path's speeds on the built-in PR2 profile.
pub fn pr2(args: &BenchRepsArgs) -> Result<ExitCode> {
    let profile = crate::profile::RobotProfile::from_toml_str(
        crate::experiment::pr2::PROFILE_TEXT,
        std::path::Path::new("builtin:pr2"),
    )
    .context("the PR2 profile")?;
    let result = crate::bench::pr2::run(&profile, args.reps).map_err(anyhow::Error::msg)?;
    println!("{}", serde_json::to_string_pretty(&result)?);
    Ok(ExitCode::SUCCESS)
}

/// `kata bench musashi`: MusashiLarm's capture path on its built-in profile.
pub fn musashi(args: &BenchRepsArgs) -> Result<ExitCode> {
    let profile = crate::robots::profile("musashilarm").context("the MusashiLarm profile")?;
    let result = crate::bench::musashi::run(&profile, args.reps).map_err(anyhow::Error::msg)?;
    println!("{}", serde_json::to_string_pretty(&result)?);
    Ok(ExitCode::SUCCESS)
}

/// `kata bench retrain`
#[derive(Debug, clap::Args)]
pub struct BenchRetrainArgs {
    /// The experiment whose demonstrations are trained on.
    #[arg(long, value_enum, default_value = "tendon-1")]
    pub experiment: ExperimentKind,
    /// Seed of the demonstrations and the weights.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Numbers of demonstrations to add (the last ones of the experiment's
    /// list), each measured on its own.
    #[arg(long, value_delimiter = ',', default_value = "1,3")]
    pub add: Vec<usize>,
    /// Upper bound of the epochs of every run.
    #[arg(long, default_value_t = crate::model::train::DEFAULT_EPOCHS)]
    pub epochs: usize,
}

/// `kata bench retrain`: JSON of [`crate::experiment::retrain::RetrainReport`]
/// on stdout, a summary on stderr.
pub fn retrain(args: &BenchRetrainArgs) -> Result<ExitCode> {
    use crate::experiment::{ExperimentOptions, PROFILE};
    let profile = crate::robots::profile(PROFILE).context("loading the tendon arm's profile")?;
    let opts = ExperimentOptions::new(args.experiment, args.epochs, args.seed);
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let report = crate::experiment::retrain::measure(&profile, &opts, &args.add, &cancel, |s| {
        eprintln!("kata: bench retrain: {s}")
    })?;
    let f = &report.full;
    eprintln!(
        "full retrain: {:.1} s, {} epochs, replay error {:.2} N, R^2 {:?}",
        f.wall_s, f.epochs, f.fit.replay_mean_force_abs_err_n, f.fit.r2_quadratic
    );
    for r in &report.rows {
        eprintln!(
            "+{} ({}): {:.1} s ({:.2}x), {} epochs, replay error {:.2} N ({:.2}x), R^2 {:?} (ratios {:?})",
            r.added,
            r.start,
            r.warm.wall_s,
            r.wall_ratio,
            r.warm.epochs,
            r.warm.fit.replay_mean_force_abs_err_n,
            r.replay_err_ratio,
            r.warm.fit.r2_quadratic,
            r.r2_ratio
        );
    }
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(ExitCode::SUCCESS)
}
