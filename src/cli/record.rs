//! `kata record` glue: connect to a robot, home it, record one episode while
//! a teleoperation source drives it, keep or discard it.

use std::io::{BufRead, IsTerminal, Write};
use std::process::ExitCode;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime};

use anyhow::{bail, Context, Result};
use serde_json::json;

use super::{RecordArgs, RobotArgs, TeleopKind};
use crate::app::capture::{Capture, CaptureFailure};
use crate::app::drive::{hold, home_ticks, next_state, send_filtered, teleop_tick, wait_for_robot};
use crate::app::paths;
use crate::clock::MonotonicClock;
use crate::episode::meta::{self, EpisodeKind, EpisodeMeta, Outcome};
use crate::episode::recording::{RecordOptions, Recorder};
use crate::episode::recover::recover_dir;
use crate::link::safety::SafetyFilter;
use crate::link::zenoh::ZenohLink;
use crate::profile::RobotProfile;
use crate::teleop::scripted::TendonDemonstrator;
use crate::teleop::CommandSource;
use crate::wire::topics::{key_expr, robot_topics};

/// Default number of ticks of a scripted episode (12 s on the tendon arm).
const SCRIPTED_TICKS: u64 = 60;

/// A connected robot: its profile, name and link.
pub(super) struct Connected {
    pub profile: RobotProfile,
    pub robot: String,
    pub link: ZenohLink,
}

/// Load the profile, open the link and wait for the robot's first state.
pub(super) fn connect(args: &RobotArgs) -> Result<Connected> {
    let profile = RobotProfile::resolve(&args.profile).context("loading the robot profile")?;
    let robot = args.robot.clone().unwrap_or_else(|| profile.name.clone());
    meta::validate_id(&robot).with_context(|| format!("--robot `{robot}`"))?;
    if !(args.wait.is_finite() && args.wait > 0.0) {
        bail!("--wait must be > 0 s, got {}", args.wait);
    }
    let mut link = ZenohLink::open(
        &profile,
        &robot,
        &args.zenoh.options(),
        Arc::new(MonotonicClock::new()),
    )?;
    let keys: Vec<String> = profile
        .state_topics()
        .into_iter()
        .map(|t| key_expr(&robot, t))
        .collect();
    let what = format!("robot `{robot}` (keys {})", keys.join(", "));
    wait_for_robot(&mut link, Duration::from_secs_f64(args.wait), &what).with_context(|| {
        format!(
            "is it running? Start the simulated arm with `kata sim tendon serve`{}, \
             or reach the robot with --connect tcp/HOST:7447 or --zenoh-config FILE",
            if args.robot.is_some() {
                format!(" --robot {robot}")
            } else {
                String::new()
            }
        )
    })?;
    Ok(Connected {
        profile,
        robot,
        link,
    })
}

/// How a recording ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ending {
    Keep,
    Discard,
}

const RUNNING: u8 = 0;
const KEEP: u8 = 1;
const DISCARD: u8 = 2;

/// Ctrl-C keeps; on a terminal, Enter keeps and `d` + Enter discards.
fn install_stop_keys(stop: &Arc<AtomicU8>, interactive: bool) -> Result<()> {
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || {
            let _ = stop.compare_exchange(RUNNING, KEEP, Ordering::SeqCst, Ordering::SeqCst);
        })
        .context("cannot install the Ctrl-C handler")?;
    }
    if interactive {
        let stop = stop.clone();
        std::thread::Builder::new()
            .name("kata-record-keys".into())
            .spawn(move || {
                let mut line = String::new();
                while std::io::stdin().lock().read_line(&mut line).unwrap_or(0) > 0 {
                    let v = if line.trim().eq_ignore_ascii_case("d") {
                        DISCARD
                    } else {
                        KEEP
                    };
                    let _ = stop.compare_exchange(RUNNING, v, Ordering::SeqCst, Ordering::SeqCst);
                    line.clear();
                }
            })
            .context("cannot start the key reader")?;
    }
    Ok(())
}

fn emit(json_lines: bool, value: serde_json::Value) {
    if json_lines {
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "{value}");
        let _ = out.flush();
    }
}

/// `kata record`.
pub fn run(args: &RecordArgs) -> Result<ExitCode> {
    let mut labels = std::collections::BTreeMap::new();
    for l in &args.labels {
        let (k, v) = meta::parse_label(l).with_context(|| format!("--label `{l}`"))?;
        labels.insert(k, v);
    }
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0) {
            bail!("--duration must be > 0 s, got {d}");
        }
    }
    if args.ticks == Some(0) {
        bail!("--ticks must be at least 1");
    }
    let profile_for_source = RobotProfile::resolve(&args.robot.profile)?;
    let mut source: Option<Box<dyn CommandSource>> = match args.teleop {
        TeleopKind::None => None,
        TeleopKind::Scripted => {
            if !(args.f_style.is_finite() && args.f_style >= 0.0) {
                bail!("--f-style must be a force >= 0 N, got {}", args.f_style);
            }
            if !(args.beta.is_finite() && args.beta > 0.0) {
                bail!("--beta must be a gain > 0, got {}", args.beta);
            }
            let Some(params) = profile_for_source.tendon_params() else {
                bail!(
                    "--teleop scripted needs a tendon arm: profile `{}` ({}) has no [sim.tendon] table",
                    profile_for_source.name,
                    profile_for_source.origin.display()
                );
            };
            Some(Box::new(TendonDemonstrator::new(
                params,
                args.f_style,
                args.beta,
            )))
        }
    };
    let ticks = args.ticks.or(match (&source, args.duration) {
        (Some(_), None) => Some(SCRIPTED_TICKS),
        _ => None,
    });

    let Connected {
        profile,
        robot,
        mut link,
    } = connect(&args.robot)?;
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| paths::episodes_dir(&robot));
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("cannot create the episode directory {}", dir.display()))?;
    let report = recover_dir(&dir)?;
    for r in &report.recovered {
        eprintln!(
            "kata: recovered episode {} ({} messages) left by an earlier crash",
            r.id, r.messages
        );
    }
    for u in &report.unsalvageable {
        eprintln!(
            "kata: could not salvage episode {} left by an earlier crash: {} (left in place; \
             `kata episodes rm {}` removes it)",
            u.id, u.reason, u.id
        );
    }
    let mut filter = SafetyFilter::new(&profile)?;
    let period = Duration::from_secs_f64(profile.control_period_s());
    let timeout = Duration::from_secs_f64(profile.state_timeout_s.max(3.0 * period.as_secs_f64()));

    if let (Some(src), false) = (source.as_deref(), args.no_home) {
        let n = home_ticks(&profile);
        eprintln!("kata: homing {robot} ({n} ticks, not recorded)");
        hold(&mut link, &mut filter, &src.start_command(), n, timeout)?;
    }

    let id = match &args.id {
        Some(id) => id.clone(),
        None => meta::episode_id_at(SystemTime::now()),
    };
    if let Some(src) = source.as_deref() {
        for (k, v) in src.labels() {
            labels.entry(k).or_insert(v);
        }
    }
    let episode_meta = EpisodeMeta {
        labels,
        operator: args
            .operator
            .clone()
            .or_else(|| std::env::var("USER").ok())
            .unwrap_or_default(),
        robot: robot.clone(),
        robot_profile: profile.name.clone(),
        robot_profile_hash: profile.source_hash.clone(),
        device: source
            .as_deref()
            .map_or_else(|| "none".to_string(), |s| s.device()),
        kind: EpisodeKind::Demonstration,
    };
    let recorder = Recorder::create(&dir, &id, episode_meta, RecordOptions::default())?;
    let path = recorder.path().to_path_buf();
    let json_lines = args.json;
    let capture = Capture::start(
        link.session(),
        &robot_topics(&profile, &robot),
        recorder,
        move |s| {
            emit(
                json_lines,
                json!({"event": "synced", "messages": s.messages, "bytes": s.bytes}),
            )
        },
    )?;
    let interactive = std::io::stdin().is_terminal();
    let stop = Arc::new(AtomicU8::new(RUNNING));
    install_stop_keys(&stop, interactive)?;
    emit(
        json_lines,
        json!({"event": "started", "id": id, "path": path.display().to_string()}),
    );
    let limit = match (ticks, args.duration) {
        (Some(n), _) => format!("{n} ticks"),
        (None, Some(d)) => format!("{d} s"),
        (None, None) => "until stopped".into(),
    };
    eprintln!(
        "kata: recording {id} into {} ({limit}); {}",
        dir.display(),
        if interactive {
            "Enter: stop and keep, d + Enter: stop and discard, Ctrl-C: stop and keep"
        } else {
            "Ctrl-C: stop and keep"
        }
    );

    let started = Instant::now();
    let mut recorded: u64 = 0;
    let loop_result = (|| -> Result<(), crate::link::LinkError> {
        let mut last = next_state(&mut link, None, timeout)?;
        // u_0: the command in force when s_0 is measured.
        if let Some(src) = source.as_deref_mut() {
            src.reset();
            send_filtered(&mut link, &mut filter, &last, &src.start_command())?;
        }
        loop {
            if stop.load(Ordering::SeqCst) != RUNNING
                || args
                    .duration
                    .is_some_and(|d| started.elapsed().as_secs_f64() >= d)
                || capture.has_failed()
            {
                return Ok(());
            }
            let last_tick = ticks.is_some_and(|n| recorded + 1 >= n);
            last = match source.as_deref_mut() {
                Some(src) if !last_tick => {
                    teleop_tick(&mut link, &mut filter, src, Some(last.seq), timeout)?.0
                }
                _ => next_state(&mut link, Some(last.seq), timeout)?,
            };
            recorded += 1;
            if last_tick {
                return Ok(());
            }
        }
    })();
    // Let the capture see the last state before it stops.
    std::thread::sleep(Duration::from_millis(50));
    let ending = match stop.load(Ordering::SeqCst) {
        DISCARD => Ending::Discard,
        _ => Ending::Keep,
    };
    let recorder = match capture.stop() {
        Ok(r) => r,
        Err(failed) => {
            let CaptureFailure { recorder, error } = *failed;
            let closed = match recorder.map(|r| r.finish(Outcome::Aborted, &args.notes)) {
                Some(Ok(i)) => format!("; kept what was written as {} ({})", i.id, i.status),
                Some(Err(e2)) => format!("; closing it failed too: {e2}"),
                None => String::new(),
            };
            return Err(anyhow::Error::new(error))
                .context(format!("recording {id} failed{closed}"));
        }
    };
    if ending == Ending::Discard {
        recorder.discard()?;
        emit(json_lines, json!({"event": "discarded", "id": id}));
        eprintln!("kata: discarded {id}");
        return Ok(ExitCode::SUCCESS);
    }
    let outcome = if loop_result.is_err() {
        Outcome::Aborted
    } else {
        args.outcome
    };
    let info = recorder.finish(outcome, &args.notes)?;
    let counts = filter.counts();
    emit(
        json_lines,
        json!({
            "event": "finished",
            "id": info.id,
            "path": dir.join(info.file_name()).display().to_string(),
            "status": info.status.to_string(),
            "outcome": info.outcome.to_string(),
            "ticks": recorded,
            "messages": info.message_count,
            "duration_s": info.duration_s,
            "safety": counts,
        }),
    );
    eprintln!(
        "kata: kept {} ({} ticks, {} messages, {:.1} s); safety filter: {} passed ({} range-clamped, {} rate-limited), {} refused",
        info.id,
        recorded,
        info.message_count,
        info.duration_s.unwrap_or(0.0),
        counts.passed,
        counts.clamped_range,
        counts.clamped_rate,
        counts.refused()
    );
    if let Err(e) = loop_result {
        return Err(anyhow::Error::new(e)).context(format!(
            "the robot link failed while recording; {} was kept, marked aborted",
            info.id
        ));
    }
    Ok(ExitCode::SUCCESS)
}
