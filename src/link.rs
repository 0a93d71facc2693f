//! The robot link: how the station reads state from and sends commands to a
//! robot, real or simulated. Device and network I/O live only in adapters
//! behind [`RobotLink`]: [`zenoh`] (ROS 2 messages over Zenoh); simulators
//! add their own in-process one (`sim::lockstep`).

use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::wire::image::Frame;

pub mod safety;
pub mod zenoh;

/// One state reading.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSample {
    /// State `s`, profile order and units. A camera latent (`image_latent`)
    /// is NaN here: the station computes it from `frame`.
    pub values: Vec<f64>,
    /// The observed signals (read, recorded, not a network input), profile
    /// order and units; empty for a profile without any.
    pub observed: Vec<f64>,
    /// The latest camera frame, at the profile's camera size, for a profile
    /// with a `[camera]`.
    pub frame: Option<Arc<Frame>>,
    /// Robot time at which it was measured [s] (the message stamps).
    pub stamp_s: f64,
    /// Station clock time at which it was received [s] (see [`RobotLink::now_s`]).
    pub received_s: f64,
    /// Counts up by one for every new state the link assembles.
    pub seq: u64,
}

impl StateSample {
    /// How old this state is at station time `now_s` [s].
    pub fn age_s(&self, now_s: f64) -> f64 {
        (now_s - self.received_s).max(0.0)
    }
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
    /// The transport could not be set up (bad configuration, no network).
    #[error("cannot open the robot link: {0}")]
    Setup(String),
}

/// A connection to one robot.
pub trait RobotLink {
    /// The latest state, if any has arrived.
    fn latest_state(&mut self) -> Result<Option<StateSample>, LinkError>;
    /// Wait up to `timeout` for a state newer than `after_seq` (any state when
    /// `None`); `None` if none came in time.
    fn next_state(
        &mut self,
        after_seq: Option<u64>,
        timeout: Duration,
    ) -> Result<Option<StateSample>, LinkError>;
    /// Send one command `u` (profile order and units).
    fn send_command(&mut self, command: &[f64]) -> Result<(), LinkError>;
    /// Whether the robot is alive (its liveliness token is present, or its
    /// state is fresh when it declares none).
    fn is_alive(&self) -> bool;
    /// The link's clock [s]: what [`StateSample::received_s`] is measured on.
    fn now_s(&self) -> f64;
    /// Tell the robot to stop (its own e-stop), where it has one; the
    /// station's safety filter latches independently.
    fn estop(&mut self, engaged: bool) -> Result<(), LinkError> {
        let _ = engaged;
        Ok(())
    }
    /// Send a scene command to a simulated robot (`sim/command`: e.g. set
    /// the box's yaw, place the leader arm). A real robot has no scene: the
    /// command goes nowhere.
    fn scene_command(&mut self, text: &str) -> Result<(), LinkError> {
        let _ = text;
        Ok(())
    }
}

/// The robot's end of a link: what a robot (or its simulator) does with it.
pub trait RobotPort {
    /// Publish state `s` and the observed signals, measured at robot time
    /// `stamp_s` [s].
    fn publish_state(
        &mut self,
        state: &[f64],
        observed: &[f64],
        stamp_s: f64,
    ) -> Result<(), LinkError>;
    /// Publish a camera frame taken at robot time `stamp_s` [s] (a robot
    /// with a camera).
    fn publish_frame(&mut self, frame: &Frame, stamp_s: f64) -> Result<(), LinkError> {
        let _ = (frame, stamp_s);
        Ok(())
    }
    /// Publish a simulator's probes (`(name, value)`, e.g. a lid angle),
    /// for tests and metrics; never a model input.
    fn publish_probes(&mut self, probes: &[(&'static str, f64)]) -> Result<(), LinkError> {
        let _ = probes;
        Ok(())
    }
    /// The next scene command sent to a simulator (its own `sim/command`
    /// topic), if one is waiting.
    fn take_scene_command(&mut self) -> Option<String> {
        None
    }
    /// Wait until `deadline` for a command newer than `after_seq`:
    /// `(seq, command)`, or `None` if none came (or an e-stop is waiting).
    fn wait_command(&mut self, after_seq: u64, deadline: Instant) -> Option<(u64, Vec<f64>)>;
    /// A command newer than `after_seq` that is already waiting, without
    /// waiting for one.
    fn poll_command(&mut self, after_seq: u64) -> Option<(u64, Vec<f64>)> {
        self.wait_command(after_seq, Instant::now())
    }
    /// The e-stop message received since the last call (`true`: stop, `false`: reset).
    fn take_estop(&mut self) -> Option<bool>;
    /// Publish the node's status as JSON.
    fn publish_status(&mut self, json: &str) -> Result<(), LinkError>;
}
