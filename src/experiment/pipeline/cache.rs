//! A camera experiment's trained models kept in its output directory, keyed
//! by the options, the profile and the demonstrator, so that a rerun on the
//! same options only evaluates.

use crate::experiment::ExperimentError;
use crate::model::body_image::BodyImage;
use crate::model::vision::{Vision, VisionTraining};

/// The trained models of a run, kept in its output directory: the
/// autoencoder (`vision.safetensors`, with `vision.json`: its loss history,
/// throughput and the options it was trained with), the RNNPB
/// (`rnnpb.safetensors` with its sidecar, and `rnnpb.key`) and, for a
/// muscle-driven arm, the body image (`body_image.json` and its `.key`).
pub struct Cache {
    dir: std::path::PathBuf,
    key: String,
}

impl Cache {
    /// The models in `dir` trained on the options, profile and
    /// demonstrator that `key` names.
    pub fn new(dir: &std::path::Path, key: String) -> Cache {
        Cache {
            dir: dir.to_path_buf(),
            key,
        }
    }

    fn key_matches(&self, name: &str) -> bool {
        std::fs::read_to_string(self.dir.join(name)).is_ok_and(|k| k == self.key)
    }

    fn keep_key(&self, name: &str) -> Result<(), ExperimentError> {
        crate::durable::write_atomic(&self.dir.join(name), self.key.as_bytes())
            .map_err(|e| ExperimentError::write(&self.dir.join(name), e))
    }

    /// The kept body image, if it was learned on the same key.
    pub fn body_image(&self) -> Option<(BodyImage, serde_json::Value)> {
        if !self.key_matches("body_image.key") {
            return None;
        }
        let report =
            serde_json::from_slice(&std::fs::read(self.dir.join("body_image_report.json")).ok()?)
                .ok()?;
        Some((
            BodyImage::load(&self.dir.join("body_image.json")).ok()?,
            report,
        ))
    }

    /// Keep a learned body image and its report.
    pub fn keep_body_image(
        &self,
        image: &BodyImage,
        report: &impl serde::Serialize,
    ) -> Result<(), ExperimentError> {
        let path = self.dir.join("body_image.json");
        image
            .save(&path)
            .map_err(|e| ExperimentError::write(&path, e))?;
        let path = self.dir.join("body_image_report.json");
        let json = serde_json::to_vec(report).map_err(|e| ExperimentError::write(&path, e))?;
        crate::durable::write_atomic(&path, &json).map_err(|e| ExperimentError::write(&path, e))?;
        self.keep_key("body_image.key")
    }

    /// The kept autoencoder, if it was trained on the same key.
    pub fn vision(&self) -> Option<VisionTraining> {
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

    /// Keep a trained autoencoder.
    pub fn keep_vision(&self, t: &VisionTraining) -> Result<(), ExperimentError> {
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

    /// The kept RNNPB, if it was trained on the same key.
    pub fn rnnpb(&self) -> Option<crate::model::checkpoint::Checkpoint> {
        if !self.key_matches("rnnpb.key") {
            return None;
        }
        crate::model::checkpoint::Checkpoint::load(&self.dir.join("rnnpb.safetensors")).ok()
    }

    /// Keep a trained RNNPB.
    pub fn keep_rnnpb(
        &self,
        c: &crate::model::checkpoint::Checkpoint,
    ) -> Result<(), ExperimentError> {
        c.save(&self.dir.join("rnnpb.safetensors"))
            .map_err(|e| ExperimentError::write(&self.dir.join("rnnpb.safetensors"), e))?;
        self.keep_key("rnnpb.key")
    }
}
