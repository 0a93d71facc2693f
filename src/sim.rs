//! Simulated robots. They stand in for real ones and are driven through the
//! same [`crate::link::RobotLink`] as a real robot: on the network as a
//! [`node`] (in its own process, or [`embedded`] in the station's), or
//! stepped in the caller's thread ([`lockstep`]). Which simulators exist is
//! `crate::robots`' registry.

pub mod box_scene;
pub mod embedded;
pub mod lockstep;
pub mod musashi;
pub mod musculo;
pub mod node;
pub mod pr2;
pub mod render;
pub mod tendon;

use crate::wire::image::Frame;

/// A simulated robot that can be stepped by the caller (lockstep) or by a
/// real-time thread.
pub trait SimRobot: Send {
    /// The measured state `s` (with sensor noise, if on), in profile order
    /// and units; NaN for what the robot does not measure (a camera latent).
    fn measure(&mut self) -> Vec<f64>;
    /// The measured observed signals, profile order and units (none by
    /// default).
    fn observe(&mut self) -> Vec<f64> {
        Vec::new()
    }
    /// A camera frame of now (a robot with a camera).
    fn camera(&mut self) -> Option<Frame> {
        None
    }
    /// Take a scene command (`sim/command`); the answer says what it did,
    /// an error why not.
    fn scene_command(&mut self, text: &str) -> Result<String, String> {
        Err(format!("`{text}`: this simulator has no scene commands"))
    }
    /// Readings only a simulator has, for tests and metrics (`(name,
    /// value)`, published on `sim/NAME`).
    fn probes(&self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
    /// Hold `command` (profile order and units) from now on.
    fn apply(&mut self, command: &[f64]);
    /// Advance the physics by `duration_s` seconds.
    fn advance(&mut self, duration_s: f64);
    /// Simulated time since the start [s].
    fn time_s(&self) -> f64;
}

impl<R: SimRobot + ?Sized> SimRobot for Box<R> {
    fn measure(&mut self) -> Vec<f64> {
        (**self).measure()
    }
    fn observe(&mut self) -> Vec<f64> {
        (**self).observe()
    }
    fn camera(&mut self) -> Option<Frame> {
        (**self).camera()
    }
    fn scene_command(&mut self, text: &str) -> Result<String, String> {
        (**self).scene_command(text)
    }
    fn probes(&self) -> Vec<(&'static str, f64)> {
        (**self).probes()
    }
    fn apply(&mut self, command: &[f64]) {
        (**self).apply(command)
    }
    fn advance(&mut self, duration_s: f64) {
        (**self).advance(duration_s)
    }
    fn time_s(&self) -> f64 {
        (**self).time_s()
    }
}
