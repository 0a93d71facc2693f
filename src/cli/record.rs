//! `kata record` glue: connect to a robot, home it, record one episode while
//! a teleoperation source drives it, keep or discard it.

use std::io::{BufRead, IsTerminal, Write};
use std::process::ExitCode;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime};

use anyhow::{bail, Context, Result};
use serde_json::json;

use super::{RecordArgs, RobotArgs};
use crate::app::drive::{hold, next_state, send_filtered, teleop_tick, wait_for_robot};
use crate::app::paths;
use crate::app::take::{Ending, Take, TakeEnd};
use crate::clock::MonotonicClock;
use crate::episode::meta::{self, EpisodeKind, EpisodeMeta};
use crate::episode::recover::recover_dir;
use crate::link::safety::SafetyFilter;
use crate::link::zenoh::ZenohLink;
use crate::robots::Robot;
use crate::teleop::CommandSource;
use crate::wire::topics::{key_expr, robot_topics};

/// Default number of ticks of an episode with a scripted source.
const SCRIPTED_TICKS: u64 = 60;

/// A connected robot: its profile and simulator, name and link.
pub(super) struct Connected {
    pub kit: Robot,
    pub robot: String,
    pub link: ZenohLink,
}

/// The robot of `--profile` / `--robot`.
pub(super) fn resolve(args: &RobotArgs) -> Result<Robot> {
    Robot::resolve(crate::robots::profile_for(
        args.profile.as_deref(),
        args.robot.as_deref(),
    ))
    .context("loading the robot profile")
}

/// Open the link to robot `kit` and wait for its first state.
pub(super) fn connect(kit: Robot, args: &RobotArgs) -> Result<Connected> {
    let profile = kit.profile.clone();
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
        let start = match &profile.sim {
            Some(sim) => format!(
                "Start the simulated robot with `kata sim {} serve`{}, or reach",
                sim.name,
                if args.robot.is_some() {
                    format!(" --robot {robot}")
                } else {
                    String::new()
                }
            ),
            None => "Reach".to_string(),
        };
        format!(
            "is it running? {start} the robot with --connect tcp/HOST:7447 or --zenoh-config FILE"
        )
    })?;
    Ok(Connected { kit, robot, link })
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
    let Connected {
        kit,
        robot,
        mut link,
    } = connect(resolve(&args.robot)?, &args.robot)?;
    let profile = kit.profile.clone();
    let (mut source, scripted, device, source_labels) = match choose_source(&kit, args)? {
        Some(c) => (Some(c.source), c.scripted, c.device.to_string(), c.labels),
        None => (None, false, "none".to_string(), Vec::new()),
    };
    let ticks = args.ticks.or(match (scripted, args.duration) {
        (true, None) => Some(SCRIPTED_TICKS),
        _ => None,
    });

    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| paths::episodes_dir(&robot));
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("cannot create the episode directory {}", dir.display()))?;
    let report = recover_dir(&dir)?;
    for r in &report.recovered {
        eprintln!("kata: {}", r.describe());
    }
    for u in &report.unsalvageable {
        eprintln!("kata: {}", u.describe());
    }
    let mut filter = SafetyFilter::new(&profile)?;
    let timeout = Duration::from_secs_f64(profile.timing(1.0).state_timeout_s);

    if let (Some(src), false) = (source.as_deref(), args.no_home) {
        let n = kit.home_ticks();
        eprintln!("kata: homing {robot} ({n} ticks, not recorded)");
        hold(&mut link, &mut filter, &src.start_command(), n, timeout)?;
    }

    let id = match &args.id {
        Some(id) => id.clone(),
        None => meta::new_episode_id(
            EpisodeKind::Demonstration,
            &meta::station_name(),
            SystemTime::now(),
        ),
    };
    for (k, v) in source_labels {
        labels.entry(k).or_insert(v);
    }
    let mut episode_meta = EpisodeMeta::for_robot(
        &profile,
        &robot,
        &device,
        EpisodeKind::Demonstration,
        labels,
    );
    if let Some(op) = &args.operator {
        episode_meta.operator = op.clone();
    }
    let json_lines = args.json;
    let take = Take::begin(
        link.session(),
        &dir,
        &id,
        episode_meta,
        &robot_topics(&profile, &robot),
        move |s| {
            emit(
                json_lines,
                json!({"event": "synced", "messages": s.messages, "bytes": s.bytes}),
            )
        },
    )?;
    let path = dir.join(meta::part_name(&id));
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
    let mut last_stamp_s = None;
    let loop_result = (|| -> Result<(), crate::link::LinkError> {
        let mut last = next_state(&mut link, None, timeout)?;
        last_stamp_s = Some(last.stamp_s);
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
                || take.has_failed()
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
            last_stamp_s = Some(last.stamp_s);
            recorded += 1;
            if last_tick {
                return Ok(());
            }
        }
    })();
    let ending = match stop.load(Ordering::SeqCst) {
        DISCARD => Ending::Discard,
        _ if loop_result.is_err() => Ending::Aborted {
            notes: args.notes.clone(),
        },
        _ => Ending::Keep {
            labels: Default::default(),
            outcome: args.outcome,
            notes: args.notes.clone(),
        },
    };
    let info = match take.end(ending, last_stamp_s)? {
        TakeEnd::Discarded(id) => {
            emit(json_lines, json!({"event": "discarded", "id": id}));
            eprintln!("kata: discarded {id}");
            return Ok(ExitCode::SUCCESS);
        }
        TakeEnd::Kept(info, flushed) => {
            if !flushed.reached {
                eprintln!(
                    "kata: {}: the last states did not reach the recorder in time",
                    info.id
                );
            }
            info
        }
    };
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

/// A source chosen on the command line.
struct Chosen {
    source: Box<dyn CommandSource>,
    /// What the episode records as its device.
    device: &'static str,
    /// Its parameters as the episode's labels.
    labels: Vec<(String, String)>,
    /// It records [`SCRIPTED_TICKS`] by default.
    scripted: bool,
}

/// The source `--source` names (default: the robot's first), with the
/// parameters of its flags; `None` for `--source none`.
fn choose_source(kit: &Robot, args: &RecordArgs) -> Result<Option<Chosen>> {
    let sources = kit.sources();
    let names: Vec<&str> = sources.iter().map(|s| s.info().name).collect();
    let kind = match args.source.as_deref() {
        Some("none") => None,
        Some(name) => Some(
            sources
                .iter()
                .find(|s| s.info().name == name)
                .with_context(|| {
                    format!(
                        "--source {name}: robot profile `{}` has the sources: {} (or none)",
                        kit.profile.name,
                        names.join(", ")
                    )
                })?,
        ),
        None => sources.first(),
    };
    let Some(kind) = kind else {
        if let Some((key, _)) = args.params.first() {
            bail!(
                "--{}: there is no source to set it on",
                key.replace('_', "-")
            );
        }
        return Ok(None);
    };
    let info = kind.info();
    let values = info
        .values_with(&args.params)
        .map_err(|e| anyhow::anyhow!("{e} (robot profile `{}`)", kit.profile.name))?;
    Ok(Some(Chosen {
        source: kind.build(&values),
        device: info.device,
        labels: info.labels(&values),
        scripted: info.scripted,
    }))
}
