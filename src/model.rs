//! The RNNPB model: the candle module, the hand-written fast engine,
//! normalisation, the padded training batch, training, the PB update and
//! checkpoints.
//!
//! Nothing here does terminal or network I/O.

pub mod ae_engine;
pub mod autoencoder;
pub mod body_image;
pub mod checkpoint;
pub mod dataset;
pub mod engine;
pub mod norm;
pub mod pb;
pub mod policy_train;
pub mod rnnpb;
pub mod rollout;
pub mod train;
pub mod vision;
