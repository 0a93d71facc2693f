//! `kata experiment` glue: progress on stderr, outputs into `--out`.

use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};

use super::progress::ProgressLine;
use crate::experiment::metrics::acceptance;
use crate::experiment::report::write_experiment;
use crate::experiment::{run, ExperimentOptions};

/// `kata experiment`.
pub fn run_cmd(args: &super::ExperimentArgs) -> Result<ExitCode> {
    let profile = crate::robots::profile(&args.profile).context("loading the robot profile")?;
    let opts = ExperimentOptions::new(args.which, args.epochs, args.seed);
    eprintln!(
        "kata experiment {}: seed {}, {} epochs, writing to {}",
        args.which.name(),
        args.seed,
        args.epochs,
        args.out.display()
    );
    let cancel = AtomicBool::new(false);
    let mut bar = ProgressLine::new("training");
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let cache = args.out.join("model.safetensors");
    let outcome = run(&profile, &opts, Some(&cache), &cancel, |p| bar.update(p))?;
    bar.finish();
    let files = write_experiment(&args.out, &outcome)?;
    let m = &outcome.metrics;
    eprintln!(
        "trained in {:.1} s, final loss {:.3e}; R^2 {}; replay error {:.1} N",
        m.training.wall_s,
        m.training.final_loss,
        crate::experiment::metrics::r2_summary(&m.training.r2_quadratic),
        m.training.replay_mean_force_abs_err_n
    );
    let metrics = m
        .conditions
        .iter()
        .map(|(k, v)| (k.clone(), v.metrics.clone()))
        .collect();
    for c in acceptance(args.which, &metrics) {
        eprintln!("  [{}] {}", if c.pass { "pass" } else { "FAIL" }, c.what);
    }
    eprintln!(
        "wrote {} files, see {}",
        files.len(),
        args.out.join("report.md").display()
    );
    Ok(ExitCode::SUCCESS)
}
