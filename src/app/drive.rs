//! Driving a robot tick by tick through the safety filter, for the command
//! line: waiting for it, homing it, and one teleoperation tick (`kata
//! record`, `kata play`). The station's control thread sends through the
//! same `control::send_filtered`.

use std::time::{Duration, Instant};

use crate::link::safety::SafetyFilter;
use crate::link::{LinkError, RobotLink, StateSample};
use crate::teleop::{CommandSource, Reading};

/// Wait up to `timeout` for the robot to be alive and to have sent a state.
/// The error says which keys were watched, for the message to the user.
pub fn wait_for_robot(
    link: &mut dyn RobotLink,
    timeout: Duration,
    what: &str,
) -> Result<StateSample, LinkError> {
    let deadline = Instant::now() + timeout;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if let Some(s) = link.next_state(None, left.min(Duration::from_millis(100)))? {
            if link.is_alive() {
                return Ok(s);
            }
        }
        if left.is_zero() {
            return Err(LinkError::Down(format!(
                "no state from {what} within {:.0} s",
                timeout.as_secs_f64()
            )));
        }
    }
}

pub use crate::control::next_state;

/// Send `command` through `filter` on the state `state`; what the robot now
/// holds is returned (`None` if the filter refused and nothing was sent).
pub fn send_filtered(
    link: &mut dyn RobotLink,
    filter: &mut SafetyFilter,
    state: &StateSample,
    command: &[f64],
) -> Result<Option<Vec<f64>>, LinkError> {
    let age_s = state.age_s(link.now_s());
    crate::control::send_filtered(link, filter, command, age_s)
}

/// Hold `command` for `ticks` fresh states (homing, settling); the last state
/// is returned. The filter's rate limit walks the robot there gradually.
pub fn hold(
    link: &mut dyn RobotLink,
    filter: &mut SafetyFilter,
    command: &[f64],
    ticks: usize,
    timeout: Duration,
) -> Result<Option<StateSample>, LinkError> {
    let mut last: Option<StateSample> = None;
    for _ in 0..ticks {
        let s = next_state(link, last.as_ref().map(|s| s.seq), timeout)?;
        send_filtered(link, filter, &s, command)?;
        last = Some(s);
    }
    Ok(last)
}

/// One teleoperation tick: wait for the state after `after_seq`, ask `source`
/// for the next command, and send it through `filter`.
pub fn teleop_tick(
    link: &mut dyn RobotLink,
    filter: &mut SafetyFilter,
    source: &mut dyn CommandSource,
    after_seq: Option<u64>,
    timeout: Duration,
) -> Result<(StateSample, Option<Vec<f64>>), LinkError> {
    let s = next_state(link, after_seq, timeout)?;
    let command = source.next_command(&Reading::from(&s));
    for text in source.scene_commands() {
        link.scene_command(&text)?;
    }
    let sent = send_filtered(link, filter, &s, &command)?;
    Ok((s, sent))
}
