//! The experiment's trained models kept in its output directory, keyed by
//! the options, the profile and the demonstrator, so that a rerun on the
//! same options only evaluates.

use super::{Pr2Options, DEMONSTRATOR_VERSION};
use crate::experiment::ExperimentError;
use crate::model::vision::{Vision, VisionTraining};

/// The trained models of a run, kept in its output directory: the
/// autoencoder (`vision.safetensors`, with `vision.json`: its loss history,
/// throughput and the options it was trained with) and the RNNPB
/// (`rnnpb.safetensors` with its sidecar, and `rnnpb.key`).
pub(super) struct Cache {
    dir: std::path::PathBuf,
    key: String,
}

impl Cache {
    pub(super) fn new(dir: &std::path::Path, opts: &Pr2Options, profile_hash: &str) -> Cache {
        Cache {
            dir: dir.to_path_buf(),
            key: format!(
                "seed {} demos {} yaw {} steps {} ae_epochs {} epochs {} profile {} demonstrator {}",
                opts.seed,
                opts.demos,
                opts.yaw_range_deg,
                opts.steps,
                opts.ae_epochs,
                opts.epochs,
                profile_hash,
                DEMONSTRATOR_VERSION
            ),
        }
    }

    pub(super) fn vision(&self) -> Option<VisionTraining> {
        let meta: serde_json::Value =
            serde_json::from_slice(&std::fs::read(self.dir.join("vision.json")).ok()?).ok()?;
        if meta["key"].as_str()? != self.key {
            return None;
        }
        let cfg = crate::model::autoencoder::AutoencoderConfig::paper();
        let params =
            crate::model::ae_engine::AeParams::load(&cfg, &self.dir.join("vision.safetensors"))
                .ok()?;
        Some(VisionTraining {
            vision: Vision::from_params(params).ok()?,
            loss_history: serde_json::from_value(meta["loss_history"].clone()).ok()?,
            images_per_s: meta["images_per_s"].as_f64()?,
            wall_s: meta["wall_s"].as_f64()?,
        })
    }

    pub(super) fn keep_vision(&self, t: &VisionTraining) -> Result<(), ExperimentError> {
        t.vision
            .params()
            .save(&self.dir.join("vision.safetensors"))
            .map_err(|e| ExperimentError::write(&self.dir.join("vision.safetensors"), e))?;
        let meta = serde_json::json!({
            "key": self.key,
            "loss_history": t.loss_history,
            "images_per_s": t.images_per_s,
            "wall_s": t.wall_s,
        });
        crate::durable::write_atomic(&self.dir.join("vision.json"), meta.to_string().as_bytes())
            .map_err(|e| ExperimentError::write(&self.dir.join("vision.json"), e))
    }

    pub(super) fn rnnpb(&self) -> Option<crate::model::checkpoint::Checkpoint> {
        let key = std::fs::read_to_string(self.dir.join("rnnpb.key")).ok()?;
        (key == self.key)
            .then(|| {
                crate::model::checkpoint::Checkpoint::load(&self.dir.join("rnnpb.safetensors")).ok()
            })
            .flatten()
    }

    pub(super) fn keep_rnnpb(
        &self,
        c: &crate::model::checkpoint::Checkpoint,
    ) -> Result<(), ExperimentError> {
        c.save(&self.dir.join("rnnpb.safetensors"))
            .map_err(|e| ExperimentError::write(&self.dir.join("rnnpb.safetensors"), e))?;
        crate::durable::write_atomic(&self.dir.join("rnnpb.key"), self.key.as_bytes())
            .map_err(|e| ExperimentError::write(&self.dir.join("rnnpb.key"), e))
    }
}
