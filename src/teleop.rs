//! Teleoperation sources: scripted demonstrators now; keyboard, gamepad,
//! VIVE + IK and leader-arm mirroring later. Each is a [`CommandSource`], so
//! the recorder and the station's control loop drive them all alike.

pub mod keyboard;
pub mod scripted;

/// Something that produces the robot's next command from its state, once per
/// control tick.
pub trait CommandSource: Send {
    /// What to record as the episode's `device`, e.g. `scripted-tendon`.
    fn device(&self) -> String;
    /// Labels this source adds to an episode (its style parameters).
    fn labels(&self) -> Vec<(String, String)> {
        Vec::new()
    }
    /// The command to hold before the episode starts (homing), profile
    /// order and units.
    fn start_command(&self) -> Vec<f64>;
    /// Forget the episode so far (the next call starts a new one).
    fn reset(&mut self);
    /// The next command from state `state` (profile order and units).
    fn next_command(&mut self, state: &[f64]) -> Vec<f64>;
}
