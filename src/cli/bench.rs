//! `kata bench` glue.

use anyhow::Result;
use std::process::ExitCode;

/// `kata bench model`.
pub fn model(_args: &super::BenchModelArgs) -> Result<ExitCode> {
    anyhow::bail!("not yet built")
}
