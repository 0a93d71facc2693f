//! kata: a teleoperation and teaching station for imitation learning with
//! motion-style constraints through parametric bias (RNNPB).
//!
//! The library holds everything; `main.rs` only calls [`cli::run`]. See
//! `ARCHITECTURE.md` for the code map and its invariants.

#![warn(missing_docs)]
#![warn(clippy::undocumented_unsafe_blocks)]

pub mod app;
pub mod bench;
pub mod cli;
pub mod clock;
pub mod control;
pub mod durable;
pub mod episode;
pub mod experiment;
pub mod headless;
pub mod link;
pub mod model;
pub mod priority;
pub mod profile;
pub mod robots;
pub mod sim;
pub mod teleop;
pub mod tui;
pub mod wire;
