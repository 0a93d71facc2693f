//! `kata sim` glue.

use anyhow::{bail, Context, Result};
use std::process::ExitCode;

use crate::episode::csv::write_csv;
use crate::profile::{RobotProfile, SignalKind};
use crate::teleop::scripted::record_tendon_demo;

/// `kata sim tendon demo`: record one scripted demonstration and write it as CSV.
pub fn demo(args: &super::DemoArgs) -> Result<ExitCode> {
    if !(args.r.is_finite() && args.r > 0.0) {
        bail!("--r must be a pulley radius > 0 m, got {}", args.r);
    }
    if !(args.f_style.is_finite() && args.f_style >= 0.0) {
        bail!("--f-style must be a force >= 0 N, got {}", args.f_style);
    }
    if !(args.beta.is_finite() && args.beta > 0.0) {
        bail!("--beta must be a gain > 0, got {}", args.beta);
    }
    if args.steps == 0 {
        bail!("--steps must be at least 1");
    }
    let profile = RobotProfile::resolve(&args.profile)?.with_tendon_r(args.r);
    let Some(params) = profile.tendon_params() else {
        bail!(
            "profile `{}` ({}) has no [sim.tendon] table: it is not a simulated tendon arm",
            profile.name,
            profile.origin.display()
        );
    };
    let noise_seed = (!args.no_noise).then_some(args.seed);
    let episode = record_tendon_demo(params, args.f_style, args.beta, args.steps, noise_seed);

    if let Some(dir) = args.csv.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create directory {}", dir.display()))?;
    }
    write_csv(&args.csv, &episode, &profile, profile.control_period_s())?;

    let theta_idx = profile.indices_of_kind(SignalKind::JointAngle);
    let force_idx = profile.indices_of_kind(SignalKind::MuscleTension);
    let final_deg = episode
        .state
        .last()
        .and_then(|s| theta_idx.first().map(|&i| s[i].to_degrees()))
        .unwrap_or(f64::NAN);
    let mean_force = episode
        .state
        .iter()
        .map(|s| force_idx.iter().map(|&i| s[i] * s[i]).sum::<f64>().sqrt())
        .sum::<f64>()
        / episode.len() as f64;
    let noise = match noise_seed {
        Some(s) => format!("noise seed {s}"),
        None => "no noise".to_string(),
    };
    println!(
        "wrote {}: {} ticks, r = {} m, f_style = {} N, beta = {}, {noise}; final angle {:.2} deg, mean ||f|| {:.1} N",
        args.csv.display(),
        episode.len(),
        args.r,
        args.f_style,
        args.beta,
        final_deg,
        mean_force
    );
    Ok(ExitCode::SUCCESS)
}
