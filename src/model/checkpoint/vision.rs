//! The autoencoder's part of a checkpoint: its tensors in the same
//! safetensors file as the RNNPB's, each under `vision.` + its name (and,
//! while it trains, Adam's moments as `vision.adam.m` and `vision.adam.v`,
//! flat in [`AeParams::data`] order), and its settings and history as the
//! sidecar's optional `vision` field ([`VisionMeta`]), versioned on its own.
//! A checkpoint without the field is an RNNPB alone, as before.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};

use super::{read_flat, CheckpointError};
use crate::model::ae_engine::AeParams;
use crate::model::autoencoder::AutoencoderConfig;

/// The `vision` sidecar format this build writes and reads.
pub const VISION_FORMAT_VERSION: u32 = 1;

/// Prefix of the autoencoder's tensor names in the weights file.
pub const VISION_PREFIX: &str = "vision.";
const ADAM_M: &str = "vision.adam.m";
const ADAM_V: &str = "vision.adam.v";

/// The autoencoder's shape as the sidecar stores it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct AeConfigV1 {
    /// Side of the square input image [px].
    pub image_size: usize,
    /// Image channels (3: RGB).
    pub image_channels: usize,
    /// Encoder convolution widths.
    pub channels: Vec<usize>,
    /// Fully connected width beside the latent.
    pub hidden: usize,
    /// Latent dimension.
    pub latent: usize,
}

impl From<&AutoencoderConfig> for AeConfigV1 {
    fn from(c: &AutoencoderConfig) -> Self {
        AeConfigV1 {
            image_size: c.image_size,
            image_channels: c.image_channels,
            channels: c.channels.clone(),
            hidden: c.hidden,
            latent: c.latent,
        }
    }
}

impl From<&AeConfigV1> for AutoencoderConfig {
    fn from(c: &AeConfigV1) -> Self {
        AutoencoderConfig {
            image_size: c.image_size,
            image_channels: c.image_channels,
            channels: c.channels.clone(),
            hidden: c.hidden,
            latent: c.latent,
        }
    }
}

/// Where an unfinished autoencoder run stands, to resume it exactly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct VisionOptimizer {
    /// Adam steps taken.
    pub step: u64,
    /// Word position of the batch-shuffling generator (ChaCha8).
    pub shuffle_word_pos: u64,
}

/// The sidecar's `vision` field: everything about the autoencoder but its
/// tensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VisionMeta {
    /// [`VISION_FORMAT_VERSION`].
    pub format_version: u32,
    /// Network shape.
    pub config: AeConfigV1,
    /// Seed of its weights and batch order.
    pub seed: u64,
    /// Frames it was trained on.
    pub frames: usize,
    /// Epochs trained so far.
    pub epochs_done: usize,
    /// Epochs asked for.
    pub epochs_target: usize,
    /// Mean reconstruction loss per epoch (non-finite values as `null`).
    #[serde(with = "super::finite_or_null")]
    pub loss_history: Vec<f64>,
    /// Training wall time so far [s].
    pub wall_s: f64,
    /// Set while training may resume (its moments are in the weights file).
    pub optimizer: Option<VisionOptimizer>,
}

/// Adam's moments of an unfinished autoencoder run.
#[derive(Debug, Clone, PartialEq)]
pub struct AeMoments {
    /// First moments, [`AeParams::data`] layout.
    pub m: Vec<f32>,
    /// Second moments, [`AeParams::data`] layout.
    pub v: Vec<f32>,
}

/// The autoencoder in a checkpoint.
#[derive(Debug, Clone, PartialEq)]
pub struct VisionPart {
    /// Its sidecar entry.
    pub meta: VisionMeta,
    /// Its tensors (`params.config` must match `meta.config`).
    pub params: AeParams,
    /// Adam's moments, exactly when `meta.optimizer` is set.
    pub moments: Option<AeMoments>,
}

impl VisionPart {
    /// Whether it has trained every epoch asked for.
    pub fn is_finished(&self) -> bool {
        self.meta.epochs_done >= self.meta.epochs_target
    }

    /// Add its tensors to those of the weights file.
    pub(super) fn insert_tensors(
        &self,
        tensors: &mut HashMap<String, Tensor>,
        dev: &Device,
    ) -> candle_core::Result<()> {
        for (name, t) in self.params.to_tensors(dev)? {
            tensors.insert(format!("{VISION_PREFIX}{name}"), t);
        }
        if let Some(a) = &self.moments {
            for (name, v) in [(ADAM_M, &a.m), (ADAM_V, &a.v)] {
                tensors.insert(name.to_string(), Tensor::from_slice(v, v.len(), dev)?);
            }
        }
        Ok(())
    }

    /// The part described by `meta`, its tensors read from the weights
    /// file `path`'s `tensors`.
    pub(super) fn from_tensors(
        meta: VisionMeta,
        tensors: &HashMap<String, Tensor>,
        path: &Path,
    ) -> Result<VisionPart, CheckpointError> {
        let invalid = |reason: String| CheckpointError::Invalid {
            path: path.to_path_buf(),
            reason,
        };
        if meta.format_version != VISION_FORMAT_VERSION {
            return Err(invalid(format!(
                "unsupported vision format_version {} (this build reads {VISION_FORMAT_VERSION})",
                meta.format_version
            )));
        }
        let config = AutoencoderConfig::from(&meta.config);
        config
            .validate()
            .map_err(|e| invalid(format!("vision: {e}")))?;
        let params = AeParams::from_tensors(&config, tensors, VISION_PREFIX)
            .map_err(|e| invalid(format!("vision: {e}")))?;
        let n = params.data.len();
        let moments = match meta.optimizer {
            None => None,
            Some(_) => Some(AeMoments {
                m: read_flat(path, tensors, ADAM_M, n)?,
                v: read_flat(path, tensors, ADAM_V, n)?,
            }),
        };
        Ok(VisionPart {
            meta,
            params,
            moments,
        })
    }

    /// Consistency of the parts, in words.
    pub(super) fn problem(&self) -> Option<String> {
        let config = AutoencoderConfig::from(&self.meta.config);
        if self.meta.format_version != VISION_FORMAT_VERSION {
            return Some(format!(
                "vision format_version is {}, this build writes {VISION_FORMAT_VERSION}",
                self.meta.format_version
            ));
        }
        if self.params.config != config {
            return Some(
                "the autoencoder's tensors differ from the sidecar's vision config".into(),
            );
        }
        let want: usize = config
            .tensor_shapes()
            .iter()
            .map(|(_, s)| s.iter().product::<usize>())
            .sum();
        if self.params.data.len() != want {
            return Some(format!(
                "the autoencoder has {} values, its config needs {want}",
                self.params.data.len()
            ));
        }
        match (&self.meta.optimizer, &self.moments) {
            (None, None) => None,
            (Some(_), Some(a)) if a.m.len() == self.params.data.len() && a.v.len() == a.m.len() => {
                None
            }
            (Some(_), Some(a)) => Some(format!(
                "the autoencoder's Adam moments have {} and {} values, expected {}",
                a.m.len(),
                a.v.len(),
                self.params.data.len()
            )),
            _ => Some("the autoencoder's optimizer state and moments must come together".into()),
        }
    }
}
