//! `kata sim NAME demo|serve` glue: any simulator of the registry.

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::{bail, Context, Result};

use super::{DemoArgs, ServeArgs, SimArgs};
use crate::episode::csv::write_csv;
use crate::link::zenoh::robot::ZenohRobotPort;
use crate::profile::SignalKind;
use crate::robots::{self, Robot, Simulated};
use crate::sim::node::{run_node, NodeSettings};
use crate::teleop::record_lockstep;

/// The robot of `--profile` (default: the simulator's own), which must be a
/// `[sim.NAME]` profile of simulator `sim.kind`, with the command line's
/// constants set.
fn sim_robot(sim: &SimArgs, profile: Option<&str>) -> Result<(Robot, Arc<dyn Simulated>)> {
    let kind = robots::sim_kind(&sim.kind).context("no such simulator")?;
    let name = profile.unwrap_or(kind.default_profile());
    let profile = crate::profile::RobotProfile::resolve_in(name, robots::BUILTIN_PROFILES)
        .context("loading the robot profile")?;
    match &profile.sim {
        Some(t) if t.name == sim.kind => {}
        _ => bail!(
            "profile `{}` ({}) has no [sim.{}] table: it is not a simulated {} robot",
            profile.name,
            profile.origin.display(),
            sim.kind,
            sim.kind
        ),
    }
    let robot = Robot::with_sim_overrides(profile, &sim.sets)?;
    let kit = robot.sim.clone().context("the profile has no simulator")?;
    Ok((robot, kit))
}

/// `kata sim NAME demo`: record one scripted demonstration and write it as CSV.
pub fn demo(sim: &SimArgs, args: &DemoArgs) -> Result<ExitCode> {
    if args.steps == 0 {
        bail!("--steps must be at least 1");
    }
    let (robot, kit) = sim_robot(sim, args.profile.as_deref())?;
    let profile = &robot.profile;
    if let Some(camera) = &profile.camera {
        bail!(
            "{}: a CSV episode cannot carry the camera (`{}`); record MCAP episodes with the \
             simulator served (`kata sim {} serve`) and `kata record` or the station",
            profile.origin.display(),
            camera.topic,
            sim.kind
        );
    }
    let sources = kit.sources();
    let source = match &args.source {
        Some(name) => sources.iter().find(|s| s.info().name == name),
        None => sources.iter().find(|s| s.info().scripted),
    };
    let Some(source) = source else {
        let names: Vec<&str> = sources.iter().map(|s| s.info().name).collect();
        bail!(
            "no such scripted source for `{}` (it has: {})",
            sim.kind,
            names.join(", ")
        );
    };
    let info = source.info();
    let values = info.values_with(&sim.params).map_err(anyhow::Error::msg)?;
    let mut demonstrator = source.build(&values);
    let noise_seed = (!args.no_noise).then_some(args.seed);
    let mut episode = record_lockstep(
        kit.robot(noise_seed),
        profile.n_command(),
        profile.control_period_s(),
        kit.home_s(),
        demonstrator.as_mut(),
        args.steps,
    );
    let labels: Vec<(String, String)> = kit
        .labels()
        .into_iter()
        .chain(info.labels(&values))
        .collect();
    episode.labels = labels.iter().cloned().collect();

    if let Some(dir) = args.csv.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create directory {}", dir.display()))?;
    }
    write_csv(&args.csv, &episode, profile, profile.control_period_s())?;

    let angle = profile.state_indices_of_kind(SignalKind::JointAngle);
    let final_deg = episode.state.last().and_then(|s| {
        angle
            .first()
            .and_then(|&i| s.get(i))
            .map(|v| v.to_degrees())
    });
    let mean_force = (!episode.is_empty())
        .then(|| {
            episode
                .state
                .iter()
                .filter_map(|s| profile.tension_norm_n(s))
                .sum::<f64>()
                / episode.len() as f64
        })
        .filter(|_| profile.has_state_kind(SignalKind::MuscleTension));
    let noise = match noise_seed {
        Some(s) => format!("noise seed {s}"),
        None => "no noise".to_string(),
    };
    let labels_text: Vec<String> = labels.iter().map(|(k, v)| format!("{k} = {v}")).collect();
    println!(
        "wrote {}: {} ticks, {}, {noise}{}{}",
        args.csv.display(),
        episode.len(),
        labels_text.join(", "),
        final_deg.map_or(String::new(), |d| format!("; final angle {d:.2} deg")),
        mean_force.map_or(String::new(), |f| format!(", mean ||f|| {f:.1} N")),
    );
    Ok(ExitCode::SUCCESS)
}

/// `kata sim NAME serve`: the simulated robot on the Zenoh network.
pub fn serve(sim: &SimArgs, args: &ServeArgs) -> Result<ExitCode> {
    if !(args.rate_scale.is_finite() && args.rate_scale > 0.0) {
        bail!("--rate-scale must be > 0, got {}", args.rate_scale);
    }
    let (robot, kit) = sim_robot(sim, args.profile.as_deref())?;
    let profile = &robot.profile;
    let name = args.robot.clone().unwrap_or_else(|| profile.name.clone());
    let mut port = ZenohRobotPort::open(profile, &name, &args.zenoh.options())?;
    let mut settings = NodeSettings::from_profile(profile, &name, kit.home_command());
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
    let mut simulated = kit.robot(noise_seed);
    eprintln!(
        "kata: serving the simulated {} as robot `{name}` at {} Hz x {} ({}); Ctrl-C stops",
        sim.kind,
        profile.control_rate_hz,
        args.rate_scale,
        endpoints_text(&args.zenoh),
    );
    let status = run_node(simulated.as_mut(), &mut port, &settings, &stop)?;
    eprintln!(
        "kata: stopped after {} ticks ({:.1} s robot time): {} commands applied ({} after their deadline), {} clamped, {} ignored, watchdog tripped {} times",
        status.ticks,
        status.time_s,
        status.commands_applied,
        status.commands_late,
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
