//! Control-loop jitter of the station while it trains: the embedded
//! simulated arm, the scripted demonstrator driving it through the control
//! thread (recording, as a demonstrator would), and a training run on both
//! cores at the same time (or, to compare, no training). Jitter is how far
//! each tick comes from one period after the previous one.

use std::path::Path;
use std::time::{Duration, Instant};

use serde::Serialize;

use super::Percentiles;
use crate::app::event::{
    Action, Change, ControlNotice, Event, ModeKind, RecordingNotice, TrainerEvent,
};
use crate::app::session::{RobotChoice, Session, SessionConfig, SessionError};
use crate::priority::{Promotion, WakeStanding};
use crate::robots::Robot;

/// What to run.
#[derive(Debug, Clone, PartialEq)]
pub struct StationBenchConfig {
    /// Simulated seconds per wall second (1: the profile's real rate).
    pub rate_scale: f64,
    /// Seconds of measurement with training running.
    pub seconds: f64,
    /// Epochs of the training run (long enough to outlast the measurement).
    pub epochs: usize,
    /// Train during the measurement (false: measure the idle station).
    pub train: bool,
}

/// Result of `kata bench station`.
#[derive(Debug, Clone, Serialize)]
pub struct StationBench {
    /// Control period [ms].
    pub period_ms: f64,
    /// Ticks measured while training ran.
    pub ticks: usize,
    /// Jitter [ms].
    pub jitter_ms: Percentiles,
    /// Jitter as a share of the period [%].
    pub jitter_pct_of_period: Percentiles,
    /// Training epochs done during the measurement.
    pub epochs_during: usize,
    /// Training was still running at the end (a run that converged before
    /// then was followed by another at once).
    pub trained_throughout: bool,
    /// Training runs during the measurement.
    pub training_runs: usize,
    /// How the control thread was scheduled at the end (`None`: it never
    /// said).
    pub control_scheduling: Option<Promotion>,
    /// Whether idle CPUs were kept from halting (`None`: never said).
    pub cpu_wake: Option<WakeStanding>,
    /// Share of the CPUs' time that the hypervisor gave to other guests
    /// during the measurement (`steal` in `/proc/stat`) [%]; `None` where
    /// it cannot be read. A few percent of it makes ticks late that no
    /// setting in this guest can make on time.
    pub cpu_steal_pct: Option<f64>,
}

/// The CPUs' (steal, total) time so far, in clock ticks, from `/proc/stat`.
fn cpu_steal_and_total() -> Option<(u64, u64)> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let line = stat.lines().next()?.strip_prefix("cpu ")?;
    // user nice system idle iowait irq softirq steal guest guest_nice
    let fields: Vec<u64> = line
        .split_whitespace()
        .take(8)
        .map(str::parse)
        .collect::<Result<_, _>>()
        .ok()?;
    Some((*fields.get(7)?, fields.iter().sum()))
}

/// Steal between two readings [%].
fn steal_pct(before: Option<(u64, u64)>, after: Option<(u64, u64)>) -> Option<f64> {
    let ((s0, t0), (s1, t1)) = (before?, after?);
    let total = t1.checked_sub(t0).filter(|&t| t > 0)?;
    Some(s1.saturating_sub(s0) as f64 / total as f64 * 100.0)
}

/// Why the benchmark failed.
#[derive(Debug, thiserror::Error)]
pub enum StationBenchError {
    /// The session.
    #[error(transparent)]
    Session(#[from] SessionError),
    /// Something did not happen in time.
    #[error("{0}")]
    Timeout(String),
    /// The robot has no source parameter to record two styles with.
    #[error("{0}")]
    NoSource(String),
}

/// What the control thread said of its scheduling.
#[derive(Debug, Default)]
struct Scheduling {
    promotion: Option<Promotion>,
    cpu_wake: Option<WakeStanding>,
}

/// Keep what a control thread's scheduling notices say.
fn note_scheduling(ev: &Event, scheduling: &mut Scheduling) {
    match ev {
        Event::Control(ControlNotice::Priority { promotion }) => {
            scheduling.promotion = Some(promotion.clone());
        }
        Event::Control(ControlNotice::CpuWake { standing }) => {
            scheduling.cpu_wake = Some(standing.clone());
        }
        _ => {}
    }
}

/// Handle events until `done` says so; the control thread's scheduling
/// notices go to `scheduling`.
fn pump_until(
    session: &mut Session,
    scheduling: &mut Scheduling,
    secs: f64,
    what: &str,
    mut done: impl FnMut(&Event, &Session) -> bool,
) -> Result<(), StationBenchError> {
    let until = Instant::now() + Duration::from_secs_f64(secs);
    while Instant::now() < until {
        if let Some(ev) = session.next_event(Duration::from_millis(20)) {
            note_scheduling(&ev, scheduling);
            let hit = done(&ev, session);
            session.handle(ev);
            if hit {
                return Ok(());
            }
        }
    }
    Err(StationBenchError::Timeout(format!(
        "no {what} within {secs:.0} s"
    )))
}

/// Run the benchmark on simulated robot `kit` with data under `data_dir`
/// (two short demonstrations of its first source, at its first parameter's
/// default and two steps above, are recorded first to train on).
pub fn run(
    data_dir: &Path,
    kit: Robot,
    cfg: &StationBenchConfig,
) -> Result<StationBench, StationBenchError> {
    let period_s = kit.profile.control_period_s() / cfg.rate_scale;
    let robot = kit.profile.name.clone();
    let param = kit
        .sources()
        .first()
        .and_then(|s| s.info().params.first().cloned())
        .ok_or_else(|| {
            StationBenchError::NoSource(format!(
                "robot `{robot}` has no teleoperation source with a parameter to vary"
            ))
        })?;
    let mut session = Session::open(SessionConfig {
        robot,
        kit,
        data_dir: data_dir.to_path_buf(),
        choice: RobotChoice::Embedded {
            rate_scale: cfg.rate_scale,
            noise_seed: Some(0),
        },
        interactive: false,
        seed: 0,
        store: None,
        trainer: None,
        tracker: None,
    })?;
    let slack = 30.0 + 200.0 * period_s;
    let mut scheduling = Scheduling::default();
    pump_until(
        &mut session,
        &mut scheduling,
        slack,
        "robot state",
        |e, _| matches!(e, Event::Robot(_)),
    )?;
    for value in [param.default, param.snap(param.default + 2.0 * param.step)] {
        session.handle(Event::Action(Action::Param {
            name: param.key.to_string(),
            change: Change::To(value),
        }));
        session.handle(Event::Action(Action::RecordStart { ticks: Some(20) }));
        pump_until(
            &mut session,
            &mut scheduling,
            slack,
            "recorded demonstration",
            |e, _| matches!(e, Event::Recording(RecordingNotice::Kept { .. })),
        )?;
    }
    // Teleoperate (recording) while training runs.
    session.handle(Event::Action(Action::RecordStart {
        ticks: Some(usize::MAX),
    }));
    pump_until(
        &mut session,
        &mut scheduling,
        slack,
        "homed robot",
        |e, _| matches!(e, Event::Control(ControlNotice::Homed { .. })),
    )?;
    if cfg.train {
        // From scratch: every run of the benchmark trains the same way.
        session.handle(Event::Action(Action::TrainStart {
            epochs: Some(cfg.epochs),
            scratch: true,
        }));
        pump_until(
            &mut session,
            &mut scheduling,
            60.0,
            "training start",
            |e, _| matches!(e, Event::Trainer(TrainerEvent::Started { .. })),
        )?;
    }
    let mut epochs_before = 0;
    let mut first_epoch = session.app.trainer.epoch;
    let mut jitter = Vec::new();
    let cpu_before = cpu_steal_and_total();
    let until = Instant::now() + Duration::from_secs_f64(cfg.seconds);
    let mut first = true;
    let mut runs = usize::from(cfg.train);
    while Instant::now() < until {
        if let Some(ev) = session.next_event(Duration::from_millis(20)) {
            note_scheduling(&ev, &mut scheduling);
            // A run that converges before the end is followed by another,
            // so that training goes on for the whole measurement.
            if let Event::Trainer(TrainerEvent::Finished { .. }) = &ev {
                epochs_before += session.app.trainer.epoch.saturating_sub(first_epoch);
                first_epoch = 0;
                runs += 1;
                session.handle(ev);
                session.handle(Event::Action(Action::TrainStart {
                    epochs: Some(cfg.epochs),
                    scratch: true,
                }));
                continue;
            }
            if let Event::Robot(t) = &ev {
                // The first tick's interval spans the start of the measurement.
                if t.mode == ModeKind::Teleop && !first {
                    jitter.push(t.jitter_s * 1e3);
                }
                first = false;
            }
            session.handle(ev);
        }
    }
    let cpu_steal_pct = steal_pct(cpu_before, cpu_steal_and_total());
    let trained_throughout = session.app.trainer.running;
    let epochs_during = epochs_before + session.app.trainer.epoch.saturating_sub(first_epoch);
    session.handle(Event::Action(Action::TrainCancel));
    session.handle(Event::Action(Action::RecordDiscard));
    session.shutdown();
    let period_ms = period_s * 1e3;
    let pct: Vec<f64> = jitter.iter().map(|j| j / period_ms * 100.0).collect();
    Ok(StationBench {
        period_ms,
        ticks: jitter.len(),
        jitter_ms: super::percentiles(jitter),
        jitter_pct_of_period: super::percentiles(pct),
        epochs_during,
        trained_throughout,
        training_runs: runs,
        control_scheduling: scheduling.promotion,
        cpu_wake: scheduling.cpu_wake,
        cpu_steal_pct,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steal_is_the_share_of_all_cpu_time_between_two_readings() {
        assert_eq!(steal_pct(Some((10, 1000)), Some((30, 1400))), Some(5.0));
        assert_eq!(steal_pct(Some((10, 1000)), Some((10, 1000))), None);
        assert_eq!(steal_pct(None, Some((10, 1000))), None);
        if let Some((steal, total)) = cpu_steal_and_total() {
            assert!(steal <= total);
        }
    }
}
