//! The in-process link: a simulator in the station's own process.

use super::{LinkError, RobotLink, StateSample};
use crate::sim::SimRobot;

/// A simulator stepped in lockstep with the controller: every command is held
/// for exactly one control period, computed as fast as the CPU allows.
pub struct LockstepLink<R: SimRobot> {
    robot: R,
    n_command: usize,
    period_s: f64,
}

impl<R: SimRobot> LockstepLink<R> {
    /// Wrap `robot`, which takes `n_command` channels, stepping `period_s` per command.
    pub fn new(robot: R, n_command: usize, period_s: f64) -> Self {
        Self {
            robot,
            n_command,
            period_s,
        }
    }
    /// The simulator, e.g. to change its configuration between runs.
    pub fn robot_mut(&mut self) -> &mut R {
        &mut self.robot
    }
}

impl<R: SimRobot> RobotLink for LockstepLink<R> {
    fn latest_state(&mut self) -> Result<Option<StateSample>, LinkError> {
        Ok(Some(StateSample {
            values: self.robot.measure(),
            stamp_s: self.robot.time_s(),
        }))
    }

    fn send_command(&mut self, command: &[f64]) -> Result<(), LinkError> {
        if command.len() != self.n_command {
            return Err(LinkError::CommandWidth {
                expected: self.n_command,
                got: command.len(),
            });
        }
        self.robot.apply(command);
        self.robot.advance(self.period_s);
        Ok(())
    }

    fn is_alive(&self) -> bool {
        true
    }
}
