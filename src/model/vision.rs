//! The camera's path into the network: the paper's autoencoder trained on a
//! robot's frames ([`Vision::train`], the hand-written engine of
//! [`crate::model::ae_engine`]), each frame encoded to `z` once a tick
//! ([`Vision::encode`], eval mode with batch norm folded into the weights),
//! and reconstructions so a person sees what the network sees
//! ([`Vision::reconstruct`], the candle module).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use candle_core::{DType, Device, Tensor};
use candle_nn::{ModuleT, VarBuilder};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::model::ae_engine::{AeParams, Engine as AeEngine, FoldedEncoder};
use crate::model::autoencoder::{hwc_u8_into_chw_f32, AeError, Autoencoder, AutoencoderConfig};
use crate::model::train::TrainProgress;
use crate::wire::image::Frame;

/// Batch size of autoencoder training.
pub const AE_BATCH: usize = 64;
/// Adam's learning rate for the autoencoder.
pub const AE_LR: f32 = 1e-3;

/// Why vision failed.
#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    /// The autoencoder refused its input or configuration.
    #[error("autoencoder: {0}")]
    Ae(#[from] AeError),
    /// candle failed (reconstruction).
    #[error("autoencoder (candle): {0}")]
    Candle(#[from] candle_core::Error),
    /// No frames to train on.
    #[error("no camera frames to train the autoencoder on")]
    NoFrames,
    /// Training was cancelled.
    #[error("cancelled")]
    Cancelled,
}

/// A trained autoencoder, ready to encode frames.
#[derive(Debug, Clone)]
pub struct Vision {
    params: Arc<AeParams>,
    encoder: FoldedEncoder,
    decoder: Option<Arc<Autoencoder>>,
}

/// What [`Vision::train`] gives back.
#[derive(Debug)]
pub struct VisionTraining {
    /// The trained vision.
    pub vision: Vision,
    /// Mean loss per epoch.
    pub loss_history: Vec<f64>,
    /// Training throughput [images/s].
    pub images_per_s: f64,
    /// Training wall time [s].
    pub wall_s: f64,
}

impl Vision {
    /// Vision from trained parameters.
    pub fn from_params(params: AeParams) -> Result<Vision, VisionError> {
        let encoder = FoldedEncoder::new(&params)?;
        Ok(Vision {
            params: Arc::new(params),
            encoder,
            decoder: None,
        })
    }

    /// Its parameters (for a checkpoint).
    pub fn params(&self) -> &AeParams {
        &self.params
    }

    /// The frame size it takes [px].
    pub fn image_size_px(&self) -> u32 {
        self.params.config.image_size as u32
    }

    /// Train the paper's autoencoder on `frames` (each scaled to its input
    /// size) for `epochs`, weights seeded by `seed`; progress after every
    /// epoch, cancel between epochs.
    pub fn train(
        frames: &[&Frame],
        epochs: usize,
        seed: u64,
        cancel: &AtomicBool,
        mut on_progress: impl FnMut(&TrainProgress),
    ) -> Result<VisionTraining, VisionError> {
        if frames.is_empty() {
            return Err(VisionError::NoFrames);
        }
        let cfg = AutoencoderConfig::paper();
        let side = cfg.image_size as u32;
        let len = cfg.image_len();
        let mut images = vec![0.0f32; frames.len() * len];
        for (f, out) in frames.iter().zip(images.chunks_exact_mut(len)) {
            let sized = if f.width == side && f.height == side {
                std::borrow::Cow::Borrowed(*f)
            } else {
                std::borrow::Cow::Owned((*f).clone().resized(side, side))
            };
            hwc_u8_into_chw_f32(&cfg, &sized.rgb, out)?;
        }
        let mut engine = AeEngine::new(AeParams::init_pytorch(&cfg, seed), AE_LR);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0041_4531);
        let mut loss_history = Vec::with_capacity(epochs);
        let start = Instant::now();
        for epoch in 0..epochs {
            if cancel.load(Ordering::Relaxed) {
                return Err(VisionError::Cancelled);
            }
            let loss = f64::from(engine.train_epoch(&images, AE_BATCH, &mut rng)?);
            loss_history.push(loss);
            let elapsed = start.elapsed().as_secs_f64();
            on_progress(&TrainProgress {
                epoch: epoch + 1,
                epochs,
                loss,
                elapsed_s: elapsed,
                eta_s: elapsed / (epoch + 1) as f64 * (epochs - epoch - 1) as f64,
            });
        }
        let wall = start.elapsed().as_secs_f64();
        let images_per_s = (frames.len() * epochs) as f64 / wall.max(1e-9);
        Ok(VisionTraining {
            vision: Vision::from_params(engine.params)?,
            loss_history,
            images_per_s,
            wall_s: wall,
        })
    }

    /// `frame`'s latent code `z` (scaled to the input size first if needed).
    pub fn encode(&mut self, frame: &Frame) -> Vec<f64> {
        let side = self.image_size_px();
        let z = if frame.width == side && frame.height == side {
            self.encoder.encode_one::<12>(&frame.rgb)
        } else {
            self.encoder
                .encode_one::<12>(&frame.clone().resized(side, side).rgb)
        };
        match z {
            Ok(z) => z.iter().map(|&v| f64::from(v)).collect(),
            // The size was made right above; a latent of another width is
            // a configuration this build does not make.
            Err(_) => vec![f64::NAN; self.params.config.latent],
        }
    }

    /// What the network sees of `frame`: its reconstruction (eval mode).
    pub fn reconstruct(&mut self, frame: &Frame) -> Frame {
        let side = self.image_size_px();
        let black = || Frame {
            width: side,
            height: side,
            rgb: vec![0; (side * side * 3) as usize],
        };
        self.try_reconstruct(frame).unwrap_or_else(|_| black())
    }

    fn try_reconstruct(&mut self, frame: &Frame) -> Result<Frame, VisionError> {
        let cfg = self.params.config.clone();
        let side = cfg.image_size as u32;
        if self.decoder.is_none() {
            let device = Device::Cpu;
            let varmap = self.params.to_varmap(&device)?;
            let vb = VarBuilder::from_varmap(&varmap, DType::F32, &device);
            self.decoder = Some(Arc::new(Autoencoder::new(&cfg, vb)?));
        }
        let Some(model) = &self.decoder else {
            return Err(VisionError::NoFrames);
        };
        let sized = frame.clone().resized(side, side);
        let mut chw = vec![0.0f32; cfg.image_len()];
        hwc_u8_into_chw_f32(&cfg, &sized.rgb, &mut chw)?;
        let s = cfg.image_size;
        let x = Tensor::from_vec(chw, (1, cfg.image_channels, s, s), &Device::Cpu)?;
        let y = model
            .forward_t(&x, false)?
            .flatten_all()?
            .to_vec1::<f32>()?;
        let hw = s * s;
        let mut rgb = vec![0u8; hw * 3];
        for p in 0..hw {
            for c in 0..3 {
                rgb[p * 3 + c] = (y[c * hw + p].clamp(0.0, 1.0) * 255.0).round() as u8;
            }
        }
        Ok(Frame {
            width: side,
            height: side,
            rgb,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::pr2::scene::SceneCommand;
    use crate::sim::pr2::Pr2Sim;

    #[test]
    fn vision_trains_on_frames_encodes_and_reconstructs() {
        let mut sim = Pr2Sim::with_defaults(Some(1)).unwrap();
        let mut frames = Vec::new();
        for k in 0..16 {
            sim.scene_command(&SceneCommand::Yaw(-30.0 + 4.0 * k as f64));
            if k % 2 == 1 {
                sim.scene_command(&SceneCommand::Open);
            }
            frames.push(sim.render());
        }
        let refs: Vec<&Frame> = frames.iter().collect();
        let cancel = AtomicBool::new(false);
        let mut seen = 0;
        let t = Vision::train(&refs, 3, 1, &cancel, |p| seen = p.epoch).unwrap();
        assert_eq!(seen, 3);
        assert!(
            t.loss_history[2] < t.loss_history[0],
            "{:?}",
            t.loss_history
        );
        let mut v = t.vision;
        let z = v.encode(&frames[0]);
        assert_eq!(z.len(), 12);
        assert!(z.iter().all(|x| x.is_finite()));
        assert_ne!(z, v.encode(&frames[1]));
        // A frame of another size is scaled, not refused.
        let big = frames[0].clone().resized(192, 144);
        assert!(v.encode(&big).iter().all(|x| x.is_finite()));
        let r = v.reconstruct(&frames[0]);
        assert_eq!((r.width, r.height, r.rgb.len()), (96, 96, 96 * 96 * 3));
        assert!(matches!(
            Vision::train(&[], 1, 1, &cancel, |_| {}),
            Err(VisionError::NoFrames)
        ));
        cancel.store(true, Ordering::Relaxed);
        assert!(matches!(
            Vision::train(&refs, 1, 1, &cancel, |_| {}),
            Err(VisionError::Cancelled)
        ));
    }
}
