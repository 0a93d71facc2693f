//! Teleoperation sources: scripted demonstrators now; keyboard, gamepad,
//! VIVE + IK and leader-arm mirroring later.

pub mod scripted;
