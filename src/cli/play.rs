//! `kata play` glue: run a trained policy on a robot over the link, with
//! online PB update when asked, and record the run as a policy-run episode.

use std::process::ExitCode;
use std::time::{Duration, SystemTime};

use anyhow::{bail, Context, Result};
use serde_json::json;

use super::record::{connect, resolve, Connected};
use super::PlayArgs;
use crate::app::drive::hold;
use crate::app::paths;
use crate::app::policy::{p_text as fmt_p, parse_alphas, run_labels, start_command, LoadedPolicy};
use crate::app::take::{Ending, Take, TakeEnd};
use crate::control::{run_closed_loop_seeing, Perception, RunSettings};
use crate::episode::meta::{self, EpisodeKind, EpisodeMeta, Outcome};
use crate::episode::store::EpisodeStore;
use crate::link::safety::SafetyFilter;
use crate::profile::RobotProfile;
use crate::wire::topics::robot_topics;

/// Mean over ticks of the total muscle tension [N], if the profile has any.
fn mean_tension_n(profile: &RobotProfile, state: &[Vec<f64>]) -> Option<f64> {
    let totals: Vec<f64> = state
        .iter()
        .filter_map(|s| profile.total_tension_n(s))
        .collect();
    (!totals.is_empty()).then(|| totals.iter().sum::<f64>() / totals.len() as f64)
}

/// `kata play`.
pub fn run(args: &PlayArgs) -> Result<ExitCode> {
    if args.ticks < 2 {
        bail!("--ticks must be at least 2");
    }
    let mut extra_labels = Vec::new();
    for l in &args.labels {
        extra_labels.push(meta::parse_label(l).with_context(|| format!("--label `{l}`"))?);
    }
    let kit = resolve(&args.robot)?;
    let profile = kit.profile.clone();
    let robot_name = args
        .robot
        .robot
        .clone()
        .unwrap_or_else(|| profile.name.clone());
    let ckpt_path = args
        .checkpoint
        .clone()
        .unwrap_or_else(|| paths::current_checkpoint(&robot_name));
    if !ckpt_path.exists() {
        bail!(
            "{}: no checkpoint; train one with `kata train` (or pass --checkpoint)",
            ckpt_path.display()
        );
    }
    let policy = LoadedPolicy::load(&ckpt_path, &profile)?;
    let p0 = match (&args.p, &args.episode) {
        (Some(p), _) => {
            policy.check_p(p).context("--p")?;
            p.clone()
        }
        (None, Some(id)) => policy.p_of(id).context("--episode")?,
        (None, None) => policy.origin(),
    };
    let style = parse_alphas(&args.alpha, &profile).context("--alpha")?;
    let dir = args
        .episodes
        .clone()
        .unwrap_or_else(|| paths::episodes_dir(&robot_name));
    let store = EpisodeStore::new(&dir);
    let start = start_command(&kit, &policy, &store)?;

    let Connected {
        kit,
        robot,
        mut link,
    } = connect(kit, &args.robot)?;
    let profile = kit.profile.clone();
    let mut filter = SafetyFilter::new(&profile)?;
    let timeout = Duration::from_secs_f64(profile.timing(1.0).state_timeout_s);
    let home_ticks = kit.home_ticks();
    eprintln!("kata: homing {robot} ({home_ticks} ticks, not recorded)");
    hold(&mut link, &mut filter, &start, home_ticks, timeout)?;

    let term_a = !args.no_term_a;
    let mut online = args
        .online
        .then(|| policy.online_pb(&profile, p0.clone(), term_a, style.clone()));
    let alpha_text = style
        .iter()
        .map(|t| format!("{}={}", t.cost.name(), t.alpha))
        .collect::<Vec<_>>()
        .join(",");
    let mut labels = run_labels(
        &ckpt_path,
        &p0,
        args.online,
        term_a,
        &style,
        args.episode.as_deref(),
    );
    labels.extend(extra_labels);
    let take = if args.no_record {
        None
    } else {
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create the episode directory {}", dir.display()))?;
        let id = meta::new_episode_id(
            EpisodeKind::PolicyRun,
            &meta::station_name(),
            SystemTime::now(),
        );
        let episode_meta =
            EpisodeMeta::for_robot(&profile, &robot, "policy", EpisodeKind::PolicyRun, labels);
        Some(Take::begin(
            link.session(),
            &dir,
            &id,
            episode_meta,
            &robot_topics(&profile, &robot),
            |_| {},
        )?)
    };
    eprintln!(
        "kata: playing {} on {robot} for {} ticks from p = {}{}{}",
        ckpt_path.display(),
        args.ticks,
        fmt_p(&p0),
        if args.online {
            ", online PB update"
        } else {
            ""
        },
        if alpha_text.is_empty() {
            String::new()
        } else {
            format!(", alpha {alpha_text}")
        }
    );
    let settings = RunSettings {
        steps: args.ticks,
        settle_ticks: 1,
        start_command: start,
        state_timeout_s: timeout.as_secs_f64(),
    };
    // A camera robot: each frame encoded with the checkpoint's autoencoder.
    let mut perception = policy
        .vision
        .clone()
        .and_then(|v| Perception::new(v, &profile));
    let result = run_closed_loop_seeing(
        &mut link,
        &mut filter,
        &policy.engine,
        &policy.normalizer,
        &p0,
        online.as_mut(),
        &settings,
        perception.as_mut(),
    );
    let info = match take {
        None => None,
        Some(take) => {
            let ending = match &result {
                Ok(_) => Ending::Keep {
                    labels: Default::default(),
                    outcome: Outcome::Unknown,
                    notes: String::new(),
                },
                Err(e) => Ending::Aborted {
                    notes: format!("the robot link failed: {e}"),
                },
            };
            let until = result.as_ref().ok().and_then(|r| r.last_stamp_s);
            match take.end(ending, until)? {
                TakeEnd::Kept(info, _) => Some(info),
                TakeEnd::Discarded(_) => None,
            }
        }
    };
    let record = result.context("the robot link failed while playing")?;
    let p_final = record.p_trail.last().cloned().unwrap_or_else(|| p0.clone());
    let tension = mean_tension_n(&profile, &record.episode.state);
    let final_state = record.episode.state.last().cloned().unwrap_or_default();
    let summary = json!({
        "episode": info.as_ref().map(|i| i.id.clone()),
        "ticks": record.episode.len(),
        "p0": p0,
        "p_final": p_final,
        "alpha": style,
        "online": args.online,
        "pb_iterations": record.pb_iterations.len(),
        "mean_tension_n": tension,
        "final_state": final_state,
        "safety": record.safety,
    });
    if args.json {
        println!("{summary}");
    }
    eprintln!(
        "kata: done: {} ticks, p {} -> {}, mean tension {}, safety filter {} passed ({} rate-limited), {} refused{}",
        record.episode.len(),
        fmt_p(&p0),
        fmt_p(&p_final),
        tension.map_or("-".into(), |t| format!("{t:.1} N")),
        record.safety.passed,
        record.safety.clamped_rate,
        record.safety.refused(),
        info.map_or(String::new(), |i| format!("; recorded as {}", i.id))
    );
    Ok(ExitCode::SUCCESS)
}
