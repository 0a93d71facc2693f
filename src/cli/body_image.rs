//! `kata bodyimage train`: learn a muscle-driven robot's body image from
//! its own motion (on its simulator) and keep it in the robot's data
//! directory.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};

use crate::experiment::body_image::{learn_on_sim, BabbleOptions};
use crate::robots::Robot;
use crate::sim::musashi::robot::MusashiSetup;

/// `kata bodyimage`
#[derive(Debug, Args)]
pub struct BodyImageArgs {
    /// What to do.
    #[command(subcommand)]
    pub which: BodyImageCommand,
}

/// `kata bodyimage` subcommands.
#[derive(Debug, Subcommand)]
pub enum BodyImageCommand {
    /// Babble the arm through random postures and tensions (through the
    /// safety filter), fit the body image, report its held-out error
    /// against the nominal map's as JSON, and save it.
    Train(BodyImageTrainArgs),
}

/// `kata bodyimage train`
#[derive(Debug, Args)]
pub struct BodyImageTrainArgs {
    /// The robot: a built-in profile's name.
    #[arg(long, default_value = "musashilarm")]
    pub robot: String,
    /// Robot profile (a built-in name or a TOML path) [default: `--robot`'s].
    #[arg(long)]
    pub profile: Option<String>,
    /// Samples (control ticks) to babble.
    #[arg(long, default_value_t = 3000)]
    pub samples: usize,
    /// Seed of the postures, the tensions and the weights (and the sensor noise).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Where to keep it [default: `<data dir>/body_image.json`].
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Run `kata bodyimage`.
pub fn run(args: &BodyImageArgs) -> Result<ExitCode> {
    match &args.which {
        BodyImageCommand::Train(a) => train(a),
    }
}

fn train(args: &BodyImageTrainArgs) -> Result<ExitCode> {
    let name = args.profile.as_deref().unwrap_or(&args.robot);
    let robot = Robot::resolve(name).with_context(|| format!("the robot `{name}`"))?;
    let profile = robot.profile.clone();
    let Some(sim) = robot.sim.clone() else {
        bail!("`{name}` has no simulator: a body image is babbled on the simulated robot");
    };
    let setup = MusashiSetup::from_profile(&profile).with_context(|| {
        format!("`{name}`: a body image needs the muscles and joints of a `[sim.musashilarm]` body")
    })?;
    let opts = BabbleOptions {
        samples: args.samples.max(10),
        seed: args.seed,
        ..BabbleOptions::default()
    };
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| crate::robots::musashi::body_image_path(&profile.name));
    eprintln!(
        "kata: bodyimage: babbling {} ticks on the simulated {}, then fitting",
        opts.samples, profile.name
    );
    let (image, report) = learn_on_sim(
        sim.robot(Some(args.seed)),
        &profile,
        &setup.params.body,
        &setup.home_rad(),
        &opts,
    )
    .map_err(anyhow::Error::msg)?;
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    image.save(&out)?;
    eprintln!(
        "kata: bodyimage: held-out RMS {:.3} mm (nominal map {:.3} mm); saved {}",
        report.rms_mm,
        report.nominal_rms_mm,
        out.display()
    );
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(ExitCode::SUCCESS)
}
