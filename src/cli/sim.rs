//! `kata sim` glue.

use anyhow::Result;
use std::process::ExitCode;

/// `kata sim tendon demo`.
pub fn demo(_args: &super::DemoArgs) -> Result<ExitCode> {
    anyhow::bail!("not yet built")
}
