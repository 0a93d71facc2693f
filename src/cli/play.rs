//! `kata play` glue: run a trained policy on a robot over the link, with
//! online PB update when asked, and record the run as a policy-run episode.

use std::collections::BTreeMap;
use std::process::ExitCode;
use std::time::{Duration, SystemTime};

use anyhow::{bail, Context, Result};
use serde_json::json;

use super::record::{connect, Connected};
use super::PlayArgs;
use crate::app::capture::Capture;
use crate::app::drive::{hold, home_ticks};
use crate::app::paths;
use crate::app::policy::{parse_alphas, start_command, LoadedPolicy};
use crate::control::{run_closed_loop, RunSettings};
use crate::episode::meta::{self, EpisodeKind, EpisodeMeta, Outcome};
use crate::episode::recording::{RecordOptions, Recorder};
use crate::episode::store::EpisodeStore;
use crate::link::safety::SafetyFilter;
use crate::model::pb::{Channels, OnlinePb};
use crate::profile::{RobotProfile, SignalKind};
use crate::wire::topics::robot_topics;

/// Mean over ticks of the summed muscle tension [N], if the profile has any.
fn mean_tension_n(profile: &RobotProfile, state: &[Vec<f64>]) -> Option<f64> {
    let idx = profile.indices_of_kind(SignalKind::MuscleTension);
    if idx.is_empty() || state.is_empty() {
        return None;
    }
    let sum: f64 = state
        .iter()
        .map(|s| idx.iter().map(|&i| s[i]).sum::<f64>())
        .sum();
    Some(sum / state.len() as f64)
}

fn fmt_p(p: &[f64]) -> String {
    let v: Vec<String> = p.iter().map(|x| format!("{x:.3}")).collect();
    format!("({})", v.join(", "))
}

/// `kata play`.
pub fn run(args: &PlayArgs) -> Result<ExitCode> {
    if args.ticks < 2 {
        bail!("--ticks must be at least 2");
    }
    let mut labels = BTreeMap::new();
    for l in &args.labels {
        let (k, v) = meta::parse_label(l).with_context(|| format!("--label `{l}`"))?;
        labels.insert(k, v);
    }
    let profile =
        RobotProfile::resolve(&args.robot.profile).context("loading the robot profile")?;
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
    let start = start_command(&profile, &policy, &store)?;

    let Connected {
        profile,
        robot,
        mut link,
    } = connect(&args.robot)?;
    let mut filter = SafetyFilter::new(&profile)?;
    let period_s = profile.control_period_s();
    let timeout = Duration::from_secs_f64(profile.state_timeout_s.max(3.0 * period_s));
    let home_ticks = home_ticks(&profile);
    eprintln!("kata: homing {robot} ({home_ticks} ticks, not recorded)");
    hold(&mut link, &mut filter, &start, home_ticks, timeout)?;

    let mut online = args.online.then(|| {
        OnlinePb::new(
            p0.clone(),
            policy.pb_settings(!args.no_term_a, style.clone()),
            Channels::from_profile(&profile),
        )
    });
    let alpha_text = style
        .iter()
        .map(|t| format!("{}={}", t.cost.name(), t.alpha))
        .collect::<Vec<_>>()
        .join(",");
    for (k, v) in [
        (
            "policy",
            ckpt_path
                .file_name()
                .map(|f| f.to_string_lossy().into_owned())
                .unwrap_or_default(),
        ),
        ("p0", fmt_p(&p0)),
        ("online", args.online.to_string()),
        ("alpha", alpha_text.clone()),
    ] {
        if !v.is_empty() {
            labels.entry(k.to_string()).or_insert(v);
        }
    }
    if let Some(id) = &args.episode {
        labels.entry("p_from".into()).or_insert(id.clone());
    }
    let capture = if args.no_record {
        None
    } else {
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create the episode directory {}", dir.display()))?;
        let id = format!("play-{}", meta::episode_id_at(SystemTime::now()));
        let episode_meta = EpisodeMeta {
            labels,
            operator: std::env::var("USER").unwrap_or_default(),
            robot: robot.clone(),
            robot_profile: profile.name.clone(),
            robot_profile_hash: profile.source_hash.clone(),
            device: "policy".into(),
            kind: EpisodeKind::PolicyRun,
        };
        let recorder = Recorder::create(&dir, &id, episode_meta, RecordOptions::default())?;
        Some(Capture::start(
            link.session(),
            &robot_topics(&profile, &robot),
            recorder,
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
    let result = run_closed_loop(
        &mut link,
        &mut filter,
        &policy.engine,
        &policy.normalizer,
        &p0,
        online.as_mut(),
        &settings,
    );
    std::thread::sleep(Duration::from_millis(50));
    let info = match capture.map(Capture::stop) {
        None => None,
        Some(Ok(rec)) => {
            let outcome = if result.is_ok() {
                Outcome::Unknown
            } else {
                Outcome::Aborted
            };
            Some(rec.finish(outcome, "")?)
        }
        Some(Err(failed)) => {
            if let Some(r) = failed.recorder {
                let _ = r.finish(Outcome::Aborted, "");
            }
            return Err(failed.error).context("recording the run failed");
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
