//! Simulated robots. They stand in for real ones and are driven through the
//! same [`crate::link::RobotLink`] as a real robot.

pub mod lockstep;
pub mod node;
pub mod tendon;

/// A simulated robot that can be stepped by the caller (lockstep) or by a
/// real-time thread.
pub trait SimRobot: Send {
    /// The measured state `s` (with sensor noise, if on), in profile order and units.
    fn measure(&mut self) -> Vec<f64>;
    /// Hold `command` (profile order and units) from now on.
    fn apply(&mut self, command: &[f64]);
    /// Advance the physics by `duration_s` seconds.
    fn advance(&mut self, duration_s: f64);
    /// Simulated time since the start [s].
    fn time_s(&self) -> f64;
}
