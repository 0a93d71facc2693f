//! `kata experiment` glue.

use anyhow::Result;
use std::process::ExitCode;

/// `kata experiment`.
pub fn run(_args: &super::ExperimentArgs) -> Result<ExitCode> {
    anyhow::bail!("not yet built")
}
