//! The session: what the station does, shared by its front ends (the
//! command-line tools now, the TUI and headless station next). It wires the
//! link, the teleoperation source, the safety filter, the recorder and the
//! model together; the pieces themselves live in their own modules.

pub mod capture;
pub mod command;
pub mod control;
pub mod drive;
pub mod event;
pub mod paths;
pub mod policy;
pub mod session;
pub mod settings;
pub mod state;
pub mod trainer;

pub use event::{Action, Effect, Event};
pub use state::App;
