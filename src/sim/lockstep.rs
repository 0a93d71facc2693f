//! The in-process link: a simulator stepped in the caller's own thread, for
//! experiments and tests that run faster than real time.

use std::time::Duration;

use super::SimRobot;
use crate::link::{LinkError, RobotLink, StateSample};

/// A simulator stepped in lockstep with the controller: every command is held
/// for exactly one control period, computed as fast as the CPU allows. Time is
/// the simulator's own, so every state is fresh when read.
pub struct LockstepLink<R: SimRobot> {
    robot: R,
    n_command: usize,
    period_s: f64,
    seq: u64,
    estopped: bool,
}

impl<R: SimRobot> LockstepLink<R> {
    /// Wrap `robot`, which takes `n_command` channels, stepping `period_s` per command.
    pub fn new(robot: R, n_command: usize, period_s: f64) -> Self {
        Self {
            robot,
            n_command,
            period_s,
            seq: 0,
            estopped: false,
        }
    }
    /// The simulator, e.g. to change its configuration between runs.
    pub fn robot_mut(&mut self) -> &mut R {
        &mut self.robot
    }

    /// The robot back, after the run.
    pub fn into_robot(self) -> R {
        self.robot
    }

    fn sample(&mut self) -> StateSample {
        StateSample {
            values: self.robot.measure(),
            observed: self.robot.observe(),
            frame: self.robot.camera().map(std::sync::Arc::new),
            stamp_s: self.robot.time_s(),
            received_s: self.robot.time_s(),
            seq: self.seq,
        }
    }
}

impl<R: SimRobot> RobotLink for LockstepLink<R> {
    fn latest_state(&mut self) -> Result<Option<StateSample>, LinkError> {
        Ok(Some(self.sample()))
    }

    /// The state after the last command; if none is newer than `after_seq`,
    /// simulated time runs on for `timeout` with the held command (what a
    /// real robot does while the controller waits).
    fn next_state(
        &mut self,
        after_seq: Option<u64>,
        timeout: Duration,
    ) -> Result<Option<StateSample>, LinkError> {
        if after_seq.is_some_and(|s| s >= self.seq) {
            self.robot.advance(timeout.as_secs_f64());
            return Ok(None);
        }
        Ok(Some(self.sample()))
    }

    fn send_command(&mut self, command: &[f64]) -> Result<(), LinkError> {
        if command.len() != self.n_command {
            return Err(LinkError::CommandWidth {
                expected: self.n_command,
                got: command.len(),
            });
        }
        if !self.estopped {
            self.robot.apply(command);
        }
        self.robot.advance(self.period_s);
        self.seq += 1;
        Ok(())
    }

    fn is_alive(&self) -> bool {
        true
    }

    fn now_s(&self) -> f64 {
        self.robot.time_s()
    }

    fn estop(&mut self, engaged: bool) -> Result<(), LinkError> {
        self.estopped = engaged;
        Ok(())
    }

    fn scene_command(&mut self, text: &str) -> Result<(), LinkError> {
        if let Err(e) = self.robot.scene_command(text) {
            tracing::warn!("scene command refused: {e}");
        }
        Ok(())
    }
}
