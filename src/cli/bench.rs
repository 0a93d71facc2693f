//! `kata bench` glue.

use std::process::ExitCode;

use anyhow::{Context, Result};

use crate::model::pb::Channels;
use crate::profile::RobotProfile;
use crate::teleop::scripted::exp1_demos;

/// `kata bench model`: Exp 1's data set (15 demonstrations x 60 ticks) on the
/// built-in tendon arm.
pub fn model(args: &super::BenchModelArgs) -> Result<ExitCode> {
    let profile =
        RobotProfile::resolve("tendon-1dof").context("loading the tendon-1dof profile")?;
    let params = profile
        .tendon_params()
        .context("tendon-1dof has no [sim.tendon] table")?;
    let episodes = exp1_demos(params, 0, 60);
    let channels = Channels::from_profile(&profile);
    let result = crate::bench::model(&episodes, profile.n_state(), &channels, args.reps);
    println!("{}", serde_json::to_string_pretty(&result)?);
    Ok(ExitCode::SUCCESS)
}
