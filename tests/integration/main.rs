//! kata's integration tests, one test binary (`cargo test --release --test
//! integration [FILTER]`): one link of the library instead of one per file,
//! and the files' tests share the cores instead of waiting for each other's
//! binaries. Each file is a module named after what it tests;
//! `common/` holds what several share. `tests/cpu_wake.rs` stays a binary
//! of its own: the CPU wake-up request it checks is process-wide.

mod common;

mod acceptance;
mod autoencoder_training;
mod engine_vs_candle;
mod episode_store;
mod episodes_cli;
mod experiment_cli;
mod golden_tendon;
mod interop_cdr;
mod interop_lerobot;
mod interop_mcap;
mod interop_ros2dds;
mod interop_tracker;
mod interop_zenoh;
mod model_golden;
mod musashi_station;
mod pr2_link;
mod pr2_station;
mod profile_errors;
mod record_kill;
mod record_train_play;
mod recorder_kill;
mod remote_training;
mod render;
mod station_headless;
mod station_tmux;
mod train_cli;
mod train_images;
mod zenoh_acl;
