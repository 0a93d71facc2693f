//! A simulated robot as a network node: the loop that publishes its state at
//! the profile's rate, obeys commands, keeps its own watchdog and e-stop, and
//! reports its status. The network side is a [`RobotPort`] (Zenoh in
//! `link::zenoh::robot`), so this module does no I/O itself.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serde::Serialize;

use super::SimRobot;
use crate::link::{LinkError, RobotPort};
use crate::priority::RealtimeThread;
use crate::profile::RobotProfile;

/// How the node runs.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeSettings {
    /// Robot name, reported in the status.
    pub robot: String,
    /// Simulated seconds per wall-clock second (1 = real time).
    pub rate_scale: f64,
    /// Control period [s of robot time].
    pub period_s: f64,
    /// No fresh command for this long [s of robot time] trips the watchdog.
    pub command_timeout_s: f64,
    /// Command held at start, before any command arrives.
    pub home_command: Vec<f64>,
    /// Lowest and highest value of each command channel (the robot's own limits).
    pub command_min: Vec<f64>,
    /// See `command_min`.
    pub command_max: Vec<f64>,
    /// Stop after this many ticks (`None`: until stopped).
    pub max_ticks: Option<u64>,
    /// Publish the status at least this often [s of wall time].
    pub status_interval_s: f64,
    /// Ask for real-time scheduling at this `SCHED_FIFO` priority (as a real
    /// robot's controller has it), given up if ticks overrun
    /// ([`crate::priority::RealtimeThread`]). `None`: normal priority.
    pub realtime_priority: Option<i32>,
}

impl NodeSettings {
    /// Settings from `profile`: its period and limits, its state timeout as
    /// the watchdog timeout, at real time.
    pub fn from_profile(profile: &RobotProfile, robot: &str, home_command: Vec<f64>) -> Self {
        let commands = profile.command_signals();
        Self {
            robot: robot.to_string(),
            rate_scale: 1.0,
            period_s: profile.control_period_s(),
            command_timeout_s: profile.state_timeout_s,
            home_command,
            command_min: commands.iter().map(|s| s.min).collect(),
            command_max: commands.iter().map(|s| s.max).collect(),
            max_ticks: None,
            status_interval_s: 1.0,
            realtime_priority: None,
        }
    }
}

/// What the node reports on its status topic.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct NodeStatus {
    /// Robot name.
    pub robot: String,
    /// Robot time [s].
    pub time_s: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Commands taken (clamped to limits where needed).
    pub commands_applied: u64,
    /// Commands ignored: non-finite values, or sent during an e-stop.
    pub commands_ignored: u64,
    /// Commands that had a channel outside the robot's limits.
    pub commands_clamped: u64,
    /// No fresh command within the timeout: the node holds the last safe command.
    pub watchdog_tripped: bool,
    /// Times the watchdog tripped.
    pub watchdog_trips: u64,
    /// The e-stop is engaged: commands are ignored until a reset.
    pub estopped: bool,
    /// The command the node is holding.
    pub held_command: Vec<f64>,
    /// Ticks that started late by more than a period (the machine was too slow).
    pub overruns: u64,
    /// Commands that came after their tick's deadline (held from the next
    /// tick on, which still waits for its own answer).
    #[serde(default)]
    pub commands_late: u64,
    /// Scene commands taken (`sim/command`).
    #[serde(default)]
    pub scene_commands: u64,
    /// What the last scene command did, or why it was refused.
    #[serde(default)]
    pub last_scene_reply: Option<String>,
}

/// Take `command` into `status`: ignored during an e-stop or when malformed,
/// else clamped to the robot's limits and held. Returns `None` for an
/// ignored command, else whether the status changed in a way worth
/// publishing at once (commands are back after the watchdog tripped).
fn take_command(status: &mut NodeStatus, settings: &NodeSettings, command: &[f64]) -> Option<bool> {
    if status.estopped
        || command.len() != settings.home_command.len()
        || command.iter().any(|v| !v.is_finite())
    {
        status.commands_ignored += 1;
        return None;
    }
    let mut clamped = false;
    let safe: Vec<f64> = command
        .iter()
        .zip(settings.command_min.iter().zip(&settings.command_max))
        .map(|(&v, (&lo, &hi))| {
            let c = v.clamp(lo, hi);
            clamped |= c != v;
            c
        })
        .collect();
    status.commands_clamped += u64::from(clamped);
    status.commands_applied += 1;
    status.held_command = safe;
    if status.watchdog_tripped {
        tracing::info!("watchdog: commands are back");
        status.watchdog_tripped = false;
        return Some(true);
    }
    Some(false)
}

/// Run `robot` as a node on `port` until `stop` is set or `max_ticks` ran.
pub fn run_node(
    robot: &mut dyn SimRobot,
    port: &mut dyn RobotPort,
    settings: &NodeSettings,
    stop: &AtomicBool,
) -> Result<NodeStatus, LinkError> {
    let rate_scale = if settings.rate_scale.is_finite() && settings.rate_scale > 0.0 {
        settings.rate_scale
    } else {
        1.0
    };
    let wall_period = Duration::from_secs_f64(settings.period_s / rate_scale);
    let status_every = Duration::from_secs_f64(settings.status_interval_s.max(0.01));
    let mut status = NodeStatus {
        robot: settings.robot.clone(),
        time_s: robot.time_s(),
        ticks: 0,
        commands_applied: 0,
        commands_ignored: 0,
        commands_clamped: 0,
        watchdog_tripped: false,
        watchdog_trips: 0,
        estopped: false,
        held_command: settings.home_command.clone(),
        overruns: 0,
        commands_late: 0,
        scene_commands: 0,
        last_scene_reply: None,
    };
    robot.apply(&status.held_command);
    let mut last_seq = 0;
    let mut last_fresh_s = robot.time_s();
    let mut realtime = settings.realtime_priority.map(|priority| {
        let rt = RealtimeThread::promote(priority);
        tracing::info!("{}", rt.promotion().describe("the simulator"));
        rt
    });
    let mut next_tick = Instant::now();
    let mut last_status: Option<Instant> = None;
    while !stop.load(Ordering::Relaxed) && settings.max_ticks.is_none_or(|m| status.ticks < m) {
        let mut changed = false;
        while let Some(text) = port.take_scene_command() {
            let reply = robot.scene_command(&text).unwrap_or_else(|e| {
                tracing::warn!("scene command refused: {e}");
                format!("refused: {e}")
            });
            status.scene_commands += 1;
            status.last_scene_reply = Some(reply);
            changed = true;
        }
        // A command that came after the last tick's deadline answered an
        // earlier state: hold it from now on, but still wait for this
        // state's answer below. Taking it as this tick's answer instead would
        // leave every later command one period behind its state for good (a
        // late command and its successors, each found waiting at the next
        // tick), and the recorded (s_t, u_t) pairs no longer what the robot did.
        if let Some((seq, command)) = port.poll_command(last_seq) {
            last_seq = seq;
            status.commands_late += 1;
            if let Some(back) = take_command(&mut status, settings, &command) {
                changed |= back;
                last_fresh_s = robot.time_s();
            }
        }
        // The frame goes first, so that a station assembling this tick's
        // state already has it.
        let stamp_s = robot.time_s();
        if let Some(frame) = robot.camera() {
            port.publish_frame(&frame, stamp_s)?;
        }
        let observed = robot.observe();
        port.publish_state(&robot.measure(), &observed, stamp_s)?;
        port.publish_probes(&robot.probes())?;
        let deadline = next_tick + wall_period;
        let arrived = port.wait_command(last_seq, deadline);
        if let Some(engaged) = port.take_estop() {
            if engaged != status.estopped {
                changed = true;
                if engaged {
                    tracing::warn!("e-stop engaged: holding {:?}", status.held_command);
                } else {
                    tracing::info!("e-stop reset");
                    last_fresh_s = robot.time_s();
                }
            }
            status.estopped = engaged;
        }
        if let Some((seq, command)) = arrived {
            last_seq = seq;
            if let Some(back) = take_command(&mut status, settings, &command) {
                changed |= back;
                last_fresh_s = robot.time_s();
            }
        }
        let silent_s = robot.time_s() - last_fresh_s;
        if !status.estopped && !status.watchdog_tripped && silent_s > settings.command_timeout_s {
            status.watchdog_tripped = true;
            status.watchdog_trips += 1;
            changed = true;
            tracing::warn!(
                "watchdog: no fresh command for {silent_s:.2} s, holding {:?}",
                status.held_command
            );
        }
        robot.apply(&status.held_command);
        robot.advance(settings.period_s);
        status.ticks += 1;
        status.time_s = robot.time_s();
        let now = Instant::now();
        if changed || last_status.is_none_or(|t| now - t >= status_every) {
            let json = serde_json::to_string(&status).unwrap_or_default();
            port.publish_status(&json)?;
            last_status = Some(now);
        }
        next_tick += wall_period;
        let now = Instant::now();
        if now > next_tick + wall_period {
            status.overruns += 1;
            next_tick = now;
            if let Some(p) = realtime.as_mut().and_then(|rt| rt.overran()) {
                tracing::warn!("{}", p.describe("the simulator"));
            }
        } else if next_tick > now {
            std::thread::sleep(next_tick - now);
        }
    }
    let json = serde_json::to_string(&status).unwrap_or_default();
    port.publish_status(&json)?;
    Ok(status)
}

#[cfg(test)]
mod tests;
