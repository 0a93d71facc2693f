//! Simulated robots. They stand in for real ones and are driven through the
//! same [`crate::link::RobotLink`] as a real robot: on the network as a
//! [`node`] (in its own process, or [`embedded`] in the station's), or
//! stepped in the caller's thread ([`lockstep`]). Which simulators exist is
//! `crate::robots`' registry.

pub mod embedded;
pub mod lockstep;
pub mod node;
pub mod pr2;
pub mod render;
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

impl<R: SimRobot + ?Sized> SimRobot for Box<R> {
    fn measure(&mut self) -> Vec<f64> {
        (**self).measure()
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
