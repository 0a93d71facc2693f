//! `kata experiment` glue: progress on stderr, outputs into `--out`.

use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};

use super::progress::ProgressLine;
use super::ExperimentChoice;
use crate::durable::write_atomic;
use crate::experiment::metrics::Check;
use crate::experiment::musashi::report::{acceptance as musashi_acceptance, write_musashi};
use crate::experiment::musashi::MusashiOptions;
use crate::experiment::pr2::report::{acceptance as pr2_acceptance, write_pr2};
use crate::experiment::pr2::Pr2Options;
use crate::experiment::report::write_experiment;
use crate::experiment::sweep::{parse_seeds, SeedRow, Sweep};
use crate::experiment::{condition_checks, run, ExperimentKind, ExperimentOptions};

/// `kata experiment`.
pub fn run_cmd(args: &super::ExperimentArgs) -> Result<ExitCode> {
    let kind = match args.which {
        ExperimentChoice::Tendon1 => ExperimentKind::Tendon1,
        ExperimentChoice::Tendon2 => ExperimentKind::Tendon2,
        ExperimentChoice::Pr2Box | ExperimentChoice::MusashiBox if args.seeds.is_some() => {
            anyhow::bail!(
                "--seeds sweeps tendon-1 and tendon-2; run pr2-box and musashi-box one --seed at a time"
            )
        }
        ExperimentChoice::Pr2Box => return run_pr2(args),
        ExperimentChoice::MusashiBox => return run_musashi(args),
    };
    let profile = crate::robots::profile(&args.profile).context("loading the robot profile")?;
    if let Some(text) = &args.seeds {
        let seeds = parse_seeds(text).map_err(|e| anyhow::anyhow!("--seeds: {e}"))?;
        return run_sweep(kind, &profile, args, &seeds);
    }
    let opts = ExperimentOptions {
        precision: args.precision,
        ..ExperimentOptions::new(kind, args.epochs, args.seed)
    };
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
    print_checks(&condition_checks(kind, &m.conditions));
    eprintln!(
        "wrote {} files, see {}",
        files.len(),
        args.out.join("report.md").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// `kata experiment tendon-N --seeds`: every seed in turn, the table
/// rewritten after each, so an interrupted sweep keeps what it finished (and
/// a rerun reuses each seed's saved model).
fn run_sweep(
    kind: ExperimentKind,
    profile: &crate::profile::RobotProfile,
    args: &super::ExperimentArgs,
    seeds: &[u64],
) -> Result<ExitCode> {
    eprintln!(
        "kata experiment {} sweep: seeds {:?}, {} epochs, writing to {}",
        kind.name(),
        seeds,
        args.epochs,
        args.out.display()
    );
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let cancel = AtomicBool::new(false);
    let mut sweep = Sweep {
        experiment: kind,
        epochs: args.epochs,
        rows: Vec::new(),
    };
    let started = std::time::Instant::now();
    for (i, &seed) in seeds.iter().enumerate() {
        let dir = args.out.join(format!("seed-{seed}"));
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let mut opts = ExperimentOptions::new(kind, args.epochs, seed);
        opts.methods.truncate(1);
        opts.precision = args.precision;
        let mut bar = ProgressLine::new(format!("seed {seed} ({}/{})", i + 1, seeds.len()));
        let outcome = run(
            profile,
            &opts,
            Some(&dir.join("model.safetensors")),
            &cancel,
            |p| bar.update(p),
        )?;
        bar.finish();
        write_experiment(&dir, &outcome)?;
        let row = SeedRow::of(&outcome.metrics);
        let failed: Vec<&Check> = row.checks.iter().filter(|c| !c.pass).collect();
        eprintln!(
            "seed {seed}: {} ({} of {} checks), trained in {:.1} s over {} epochs",
            if failed.is_empty() { "pass" } else { "FAIL" },
            row.checks.len() - failed.len(),
            row.checks.len(),
            row.train_wall_s,
            row.epochs_run
        );
        for c in failed {
            eprintln!("  [FAIL] {}", c.what);
        }
        sweep.rows.push(row);
        let md = args.out.join("sweep.md");
        write_atomic(&md, sweep.markdown().as_bytes())?;
        let json = serde_json::to_vec_pretty(&sweep)?;
        write_atomic(&args.out.join("sweep.json"), &json)?;
        let done = i + 1;
        if done < seeds.len() {
            let per_seed = started.elapsed().as_secs_f64() / done as f64;
            eprintln!(
                "sweep: {done} of {} seeds, about {:.0} min left",
                seeds.len(),
                per_seed * (seeds.len() - done) as f64 / 60.0
            );
        }
    }
    eprintln!(
        "{} of {} seeds pass every check; table in {}",
        sweep.passing(),
        sweep.rows.len(),
        args.out.join("sweep.md").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// `kata experiment pr2-box`.
fn run_pr2(args: &super::ExperimentArgs) -> Result<ExitCode> {
    let opts = Pr2Options {
        demos: args.demos.unwrap_or(42),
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
    let mut bars = CameraBars::new();
    let outcome = crate::experiment::pr2::run(&opts, &cancel, |what, p| bars.update(what, p))?;
    bars.finish();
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

/// `kata experiment musashi-box`.
fn run_musashi(args: &super::ExperimentArgs) -> Result<ExitCode> {
    let paper = MusashiOptions::paper(args.seed, args.epochs);
    let opts = MusashiOptions {
        demos: args.demos.unwrap_or(paper.demos),
        f_ref_range_n: args.f_ref_range.unwrap_or(paper.f_ref_range_n),
        ae_epochs: args.ae_epochs,
        trials: args.trials,
        alpha_scale: args.alpha_scale,
        cache_dir: Some(args.out.clone()),
        ..paper
    };
    eprintln!(
        "kata experiment musashi-box: seed {}, {} demonstrations (f_ref {}-{} N), {} autoencoder epochs, {} RNNPB epochs, alphas x{}, writing to {}",
        opts.seed,
        opts.demos,
        opts.f_ref_range_n[0],
        opts.f_ref_range_n[1],
        opts.ae_epochs,
        opts.epochs,
        opts.alpha_scale,
        args.out.display()
    );
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let cancel = AtomicBool::new(false);
    let start = std::time::Instant::now();
    let mut bars = CameraBars::new();
    let outcome = crate::experiment::musashi::run(
        &opts,
        &cancel,
        |stage| eprintln!("[{:6.1} s] {stage}", start.elapsed().as_secs_f64()),
        |what, p| bars.update(what, p),
    )?;
    bars.finish();
    let files = write_musashi(&args.out, &outcome)?;
    let m = &outcome.metrics;
    eprintln!(
        "body image {:.3} mm (nominal {:.3} mm); demonstrations closed {} of {}; autoencoder {:.1} s (pixel error {:.4}); RNNPB {:.1} s, final loss {:.3e}; R^2 {}",
        m.body_image.rms_mm,
        m.body_image.nominal_rms_mm,
        m.capture.demos_closed.0,
        m.capture.demos_closed.1,
        m.autoencoder.wall_s,
        m.autoencoder.mean_abs_pixel_error,
        m.training.wall_s,
        m.training.final_loss,
        crate::experiment::metrics::r2_summary(&m.training.r2_quadratic)
    );
    print_checks(&musashi_acceptance(m));
    eprintln!(
        "wrote {} files in {:.0} s, see {}",
        files.len(),
        start.elapsed().as_secs_f64(),
        args.out.join("report.md").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The two progress lines of a camera experiment: the autoencoder's and
/// the RNNPB's.
struct CameraBars {
    autoencoder: ProgressLine,
    rnnpb: ProgressLine,
}

impl CameraBars {
    fn new() -> Self {
        CameraBars {
            autoencoder: ProgressLine::new("autoencoder"),
            rnnpb: ProgressLine::new("rnnpb"),
        }
    }

    /// Progress of the stage `what` names (`autoencoder`, else the RNNPB).
    fn update(&mut self, what: &str, p: &crate::model::train::TrainProgress) {
        if what == "autoencoder" {
            self.autoencoder.update(p)
        } else {
            self.rnnpb.update(p)
        }
    }

    fn finish(&mut self) {
        self.autoencoder.finish();
        self.rnnpb.finish();
    }
}

/// One line per acceptance check on stderr.
fn print_checks(checks: &[Check]) {
    for c in checks {
        eprintln!("  [{}] {}", if c.pass { "pass" } else { "FAIL" }, c.what);
    }
}
