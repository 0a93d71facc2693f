//! `kata train` glue.

use anyhow::Result;
use std::process::ExitCode;

/// `kata train`.
pub fn run(_args: &super::TrainArgs) -> Result<ExitCode> {
    anyhow::bail!("not yet built")
}
