//! The acceptance criteria for the paper's two simulated experiments,
//! on the release build with the default epochs and kata's default PB method.
//!
//! CI runs seed 0 of each experiment; `KATA_ACCEPTANCE_SEEDS=0,1,2 cargo test
//! --release --test acceptance` runs the full set.

use std::sync::atomic::AtomicBool;

use kata::experiment::metrics::Check;
use kata::experiment::{run, ExperimentKind, ExperimentOptions};
use kata::model::train::DEFAULT_EPOCHS;

fn seeds() -> Vec<u64> {
    std::env::var("KATA_ACCEPTANCE_SEEDS")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![0])
}

/// Run `kind` at every seed; returns, per seed, the failed checks.
fn failures(kind: ExperimentKind) -> Vec<(u64, Vec<Check>)> {
    let profile = kata::robots::profile("tendon-1dof").unwrap();
    let cancel = AtomicBool::new(false);
    seeds()
        .into_iter()
        .map(|seed| {
            let mut opts = ExperimentOptions::new(kind, DEFAULT_EPOCHS, seed);
            opts.methods.truncate(1);
            let out = run(&profile, &opts, None, &cancel, |_| {}).unwrap();
            let checks = out.metrics.checks();
            for c in &checks {
                eprintln!(
                    "{} seed {seed}: [{}] {}",
                    kind.name(),
                    if c.pass { "pass" } else { "FAIL" },
                    c.what
                );
            }
            (seed, checks.into_iter().filter(|c| !c.pass).collect())
        })
        .collect()
}

#[test]
fn experiment_1_meets_every_criterion_at_every_seed() {
    let failed: Vec<_> = failures(ExperimentKind::Tendon1)
        .into_iter()
        .filter(|(_, f)| !f.is_empty())
        .collect();
    assert!(failed.is_empty(), "failed: {failed:#?}");
}

#[test]
fn experiment_2_meets_every_criterion_at_most_seeds() {
    let results = failures(ExperimentKind::Tendon2);
    let n = results.len();
    // Training criteria at every seed; the separation criteria at two seeds
    // of three (at the one seed CI runs: that seed).
    for (seed, failed) in &results {
        let training: Vec<_> = failed
            .iter()
            .filter(|c| c.what.starts_with("r2") || c.what.starts_with("replay"))
            .collect();
        assert!(training.is_empty(), "seed {seed}: {training:#?}");
    }
    let passing = results.iter().filter(|(_, f)| f.is_empty()).count();
    let needed = if n >= 3 { (2 * n).div_ceil(3) } else { n };
    assert!(
        passing >= needed,
        "{passing} of {n} seeds pass: {results:#?}"
    );
}
