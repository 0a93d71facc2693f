//! `kata experiment` glue: progress on stderr, outputs into `--out`.

use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};

use super::progress::ProgressLine;
use super::ExperimentChoice;
use crate::experiment::metrics::{acceptance, Check};
use crate::experiment::pr2::report::{acceptance as pr2_acceptance, write_pr2};
use crate::experiment::pr2::Pr2Options;
use crate::experiment::report::write_experiment;
use crate::experiment::{run, ExperimentKind, ExperimentOptions};

/// `kata experiment`.
pub fn run_cmd(args: &super::ExperimentArgs) -> Result<ExitCode> {
    let kind = match args.which {
        ExperimentChoice::Tendon1 => ExperimentKind::Tendon1,
        ExperimentChoice::Tendon2 => ExperimentKind::Tendon2,
        ExperimentChoice::Pr2Box => return run_pr2(args),
    };
    let profile = crate::robots::profile(&args.profile).context("loading the robot profile")?;
    let opts = ExperimentOptions::new(kind, args.epochs, args.seed);
    eprintln!(
        "kata experiment {}: seed {}, {} epochs, writing to {}",
        kind.name(),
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
    print_checks(&acceptance(kind, &metrics));
    eprintln!(
        "wrote {} files, see {}",
        files.len(),
        args.out.join("report.md").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// `kata experiment pr2-box`.
fn run_pr2(args: &super::ExperimentArgs) -> Result<ExitCode> {
    let opts = Pr2Options {
        demos: args.demos,
        ae_epochs: args.ae_epochs,
        trials: args.trials,
        cache_dir: Some(args.out.clone()),
        ..Pr2Options::paper(args.seed, args.epochs)
    };
    eprintln!(
        "kata experiment pr2-box: seed {}, {} demonstrations, {} autoencoder epochs, {} RNNPB epochs, writing to {}",
        opts.seed,
        opts.demos,
        opts.ae_epochs,
        opts.epochs,
        args.out.display()
    );
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let cancel = AtomicBool::new(false);
    let mut ae_bar = ProgressLine::new("autoencoder");
    let mut rnn_bar = ProgressLine::new("rnnpb");
    let outcome = crate::experiment::pr2::run(&opts, &cancel, |what, p| {
        if what == "autoencoder" {
            ae_bar.update(p)
        } else {
            rnn_bar.update(p)
        }
    })?;
    ae_bar.finish();
    rnn_bar.finish();
    let files = write_pr2(&args.out, &outcome)?;
    let m = &outcome.metrics;
    eprintln!(
        "autoencoder {:.1} s (pixel error {:.4}, lid R^2 {:.3}); RNNPB {:.1} s, final loss {:.3e}; R^2 {}",
        m.autoencoder.wall_s,
        m.autoencoder.mean_abs_pixel_error,
        m.autoencoder.lid_r2,
        m.training.wall_s,
        m.training.final_loss,
        crate::experiment::metrics::r2_summary(&m.training.r2_quadratic)
    );
    print_checks(&pr2_acceptance(m));
    eprintln!(
        "wrote {} files, see {}",
        files.len(),
        args.out.join("report.md").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// One line per acceptance check on stderr.
fn print_checks(checks: &[Check]) {
    for c in checks {
        eprintln!("  [{}] {}", if c.pass { "pass" } else { "FAIL" }, c.what);
    }
}
