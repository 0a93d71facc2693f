//! The closed-loop runner: drive a [`crate::link::RobotLink`] with the network.
