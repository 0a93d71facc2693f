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

/// `kata sim tendon serve`: the arm as a robot on the Zenoh network.
pub fn serve(args: &super::ServeArgs) -> Result<ExitCode> {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;

    use crate::link::zenoh::robot::ZenohRobotPort;
    use crate::sim::node::{run_node, NodeSettings};
    use crate::sim::tendon::{body_image, TendonArm};

    if !(args.r.is_finite() && args.r > 0.0) {
        bail!("--r must be a pulley radius > 0 m, got {}", args.r);
    }
    if !(args.rate_scale.is_finite() && args.rate_scale > 0.0) {
        bail!("--rate-scale must be > 0, got {}", args.rate_scale);
    }
    let profile = RobotProfile::resolve(&args.profile)?.with_tendon_r(args.r);
    let Some(params) = profile.tendon_params().cloned() else {
        bail!(
            "profile `{}` ({}) has no [sim.tendon] table: it is not a simulated tendon arm",
            profile.name,
            profile.origin.display()
        );
    };
    let robot = args.robot.clone().unwrap_or_else(|| profile.name.clone());
    let mut port = ZenohRobotPort::open(&profile, &robot, &args.zenoh.options())?;
    let home = body_image(&params, 0.0, params.f_ref_start_n).to_vec();
    let mut settings = NodeSettings::from_profile(&profile, &robot, home);
    settings.rate_scale = args.rate_scale;
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0) {
            bail!("--duration must be > 0 s, got {d}");
        }
        settings.max_ticks = Some((d * args.rate_scale / settings.period_s).ceil() as u64);
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst))
            .context("cannot install the Ctrl-C handler")?;
    }
    let noise_seed = (!args.no_noise).then_some(args.seed);
    let mut arm = TendonArm::new(params, noise_seed);
    eprintln!(
        "kata: serving the simulated tendon arm as robot `{robot}` at {} Hz x {} ({}); Ctrl-C stops",
        profile.control_rate_hz,
        args.rate_scale,
        endpoints_text(&args.zenoh),
    );
    let status = run_node(&mut arm, &mut port, &settings, &stop)?;
    eprintln!(
        "kata: stopped after {} ticks ({:.1} s robot time): {} commands applied, {} clamped, {} ignored, watchdog tripped {} times",
        status.ticks,
        status.time_s,
        status.commands_applied,
        status.commands_clamped,
        status.commands_ignored,
        status.watchdog_trips
    );
    Ok(ExitCode::SUCCESS)
}

/// Where a robot-side session listens, in words.
fn endpoints_text(z: &super::ZenohArgs) -> String {
    match (&z.zenoh_config, z.listen.is_empty()) {
        (Some(f), true) => format!("Zenoh config {}", f.display()),
        (_, false) => format!("listening on {}", z.listen.join(", ")),
        (None, true) => format!(
            "listening on tcp/127.0.0.1:{}",
            crate::link::zenoh::DEFAULT_PORT
        ),
    }
}
