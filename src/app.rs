//! The station: the state machine behind its front ends (the TUI and the
//! headless session), the threads that carry it out (control loop, disk
//! worker, trainer), and the pieces `kata record` and `kata play` share
//! with it (driving a robot through the safety filter, one recording
//! lifecycle, a loaded policy). It names no robot: what a robot is comes
//! from its profile and `crate::robots`.

pub mod capture;
pub mod command;
pub mod control;
pub mod drive;
pub mod event;
pub mod gamepad;
pub mod jobs;
pub mod paths;
pub mod policy;
pub mod session;
pub mod settings;
pub mod state;
pub mod take;
pub mod trainer;

pub use event::{Action, Effect, Event};
pub use state::App;
