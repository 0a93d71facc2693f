//! The robot link: how the station reads state from and sends commands to a
//! robot, real or simulated. Device and network I/O live only in adapters
//! behind [`RobotLink`].

pub mod inproc;
pub mod msg;
pub mod safety;

/// One state reading.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSample {
    /// State `s`, profile order and units.
    pub values: Vec<f64>,
    /// Robot time at which it was measured [s].
    pub stamp_s: f64,
}

/// A link that failed.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// A command had the wrong number of channels.
    #[error("command has {got} channels, the robot takes {expected}")]
    CommandWidth {
        /// Channels the robot takes.
        expected: usize,
        /// Channels sent.
        got: usize,
    },
    /// The robot is gone.
    #[error("robot link is down: {0}")]
    Down(String),
}

/// A connection to one robot.
pub trait RobotLink {
    /// The latest state, if any has arrived.
    fn latest_state(&mut self) -> Result<Option<StateSample>, LinkError>;
    /// Send one command `u` (profile order and units).
    fn send_command(&mut self, command: &[f64]) -> Result<(), LinkError>;
    /// Whether the robot is alive (its liveliness token is present).
    fn is_alive(&self) -> bool;
}
