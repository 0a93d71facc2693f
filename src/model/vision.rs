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
use crate::model::checkpoint::{
    AeMoments, VisionMeta, VisionOptimizer, VisionPart, VISION_FORMAT_VERSION,
};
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
    /// A saved run does not fit the frames it is to resume on.
    #[error("cannot resume the autoencoder: {0}")]
    Resume(String),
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
        let mut trainer = VisionTrainer::new(frames, seed)?;
        let start = Instant::now();
        if !trainer.run(epochs, cancel, |_, p| {
            on_progress(p);
            true
        })? {
            return Err(VisionError::Cancelled);
        }
        let wall = start.elapsed().as_secs_f64();
        let images_per_s = (frames.len() * epochs) as f64 / wall.max(1e-9);
        Ok(VisionTraining {
            vision: trainer.vision()?,
            loss_history: trainer.loss_history,
            images_per_s,
            wall_s: wall,
        })
    }

    /// Vision from a checkpoint's autoencoder.
    pub fn from_part(part: &VisionPart) -> Result<Vision, VisionError> {
        Vision::from_params(part.params.clone())
    }

    /// Its latent dimension (the length of [`Self::encode`]'s `z`).
    pub fn latent_dim(&self) -> usize {
        self.params.config.latent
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

/// A resumable autoencoder training run on a fixed set of frames: the
/// engine, Adam, the batch-shuffling generator and the loss history, saved
/// into a checkpoint's [`VisionPart`] and resumed from one exactly.
#[derive(Debug)]
pub struct VisionTrainer {
    engine: AeEngine,
    images: Vec<f32>,
    frames: usize,
    rng: ChaCha8Rng,
    seed: u64,
    /// Mean loss of every epoch done so far.
    pub loss_history: Vec<f64>,
}

impl VisionTrainer {
    /// A fresh run of the paper's autoencoder on `frames`, weights and batch
    /// order seeded by `seed`.
    pub fn new(frames: &[&Frame], seed: u64) -> Result<VisionTrainer, VisionError> {
        let cfg = AutoencoderConfig::paper();
        let images = images_of(&cfg, frames)?;
        Ok(VisionTrainer {
            engine: AeEngine::new(AeParams::init_pytorch(&cfg, seed), AE_LR),
            images,
            frames: frames.len(),
            rng: shuffler(seed),
            seed,
            loss_history: Vec::new(),
        })
    }

    /// Resume the run saved in `part` on the same `frames`.
    pub fn resume(frames: &[&Frame], part: &VisionPart) -> Result<VisionTrainer, VisionError> {
        let meta = &part.meta;
        if meta.frames != frames.len() {
            return Err(VisionError::Resume(format!(
                "it was trained on {} frames, there are {} now",
                meta.frames,
                frames.len()
            )));
        }
        let images = images_of(&part.params.config, frames)?;
        let mut engine = AeEngine::new(part.params.clone(), AE_LR);
        let mut rng = shuffler(meta.seed);
        match (&meta.optimizer, &part.moments) {
            (Some(opt), Some(a)) => {
                engine.adam.set_moments(opt.step, &a.m, &a.v)?;
                rng.set_word_pos(u128::from(opt.shuffle_word_pos));
            }
            _ if meta.epochs_done == 0 => {}
            _ => {
                return Err(VisionError::Resume(
                    "the checkpoint has no optimizer state to continue from".into(),
                ))
            }
        }
        Ok(VisionTrainer {
            engine,
            images,
            frames: frames.len(),
            rng,
            seed: meta.seed,
            loss_history: meta.loss_history.clone(),
        })
    }

    /// Epochs done so far.
    pub fn epoch(&self) -> usize {
        self.loss_history.len()
    }

    /// Train until `epochs` epochs are done in all or `cancel` is set;
    /// `on_progress` after every epoch, its `false` stops the run. Returns
    /// whether the run finished.
    pub fn run(
        &mut self,
        epochs: usize,
        cancel: &AtomicBool,
        mut on_progress: impl FnMut(&VisionTrainer, &TrainProgress) -> bool,
    ) -> Result<bool, VisionError> {
        let start = Instant::now();
        let first = self.epoch();
        while self.epoch() < epochs {
            if cancel.load(Ordering::Relaxed) {
                return Ok(false);
            }
            let loss = f64::from(
                self.engine
                    .train_epoch(&self.images, AE_BATCH, &mut self.rng)?,
            );
            self.loss_history.push(loss);
            let elapsed = start.elapsed().as_secs_f64();
            let done_here = (self.epoch() - first) as f64;
            let progress = TrainProgress {
                epoch: self.epoch(),
                epochs,
                loss,
                elapsed_s: elapsed,
                eta_s: elapsed / done_here * (epochs - self.epoch()) as f64,
                best_loss: super::train::best_epoch(&self.loss_history)
                    .map_or(f64::INFINITY, |(l, _)| l),
                lr: self.engine.adam.lr,
            };
            if !on_progress(self, &progress) {
                return Ok(false);
            }
        }
        Ok(true)
    }

    /// The autoencoder as it stands, ready to encode.
    pub fn vision(&self) -> Result<Vision, VisionError> {
        Vision::from_params(self.engine.params.clone())
    }

    /// The run as a checkpoint's part: with Adam's state and the shuffle
    /// position when `resumable`, for `epochs_target` epochs in all, after
    /// `wall_s` of training.
    pub fn to_part(&self, epochs_target: usize, wall_s: f64, resumable: bool) -> VisionPart {
        let (step, m, v) = self.engine.adam.moments();
        let word_pos = u64::try_from(self.rng.get_word_pos()).ok();
        let resume = word_pos.filter(|_| resumable).map(|w| {
            (
                VisionOptimizer {
                    step,
                    shuffle_word_pos: w,
                },
                AeMoments {
                    m: m.to_vec(),
                    v: v.to_vec(),
                },
            )
        });
        VisionPart {
            meta: VisionMeta {
                format_version: VISION_FORMAT_VERSION,
                config: (&self.engine.params.config).into(),
                seed: self.seed,
                frames: self.frames,
                epochs_done: self.epoch(),
                epochs_target,
                loss_history: self.loss_history.clone(),
                wall_s,
                optimizer: resume.as_ref().map(|r| r.0),
            },
            params: self.engine.params.clone(),
            moments: resume.map(|r| r.1),
        }
    }
}

/// The batch-shuffling generator of a run seeded by `seed`.
fn shuffler(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed ^ 0x0041_4531)
}

/// `frames` scaled to `cfg`'s input and laid out as the engine takes them.
fn images_of(cfg: &AutoencoderConfig, frames: &[&Frame]) -> Result<Vec<f32>, VisionError> {
    if frames.is_empty() {
        return Err(VisionError::NoFrames);
    }
    let side = cfg.image_size as u32;
    let len = cfg.image_len();
    let mut images = vec![0.0f32; frames.len() * len];
    for (f, out) in frames.iter().zip(images.chunks_exact_mut(len)) {
        let sized = if f.width == side && f.height == side {
            std::borrow::Cow::Borrowed(*f)
        } else {
            std::borrow::Cow::Owned((*f).clone().resized(side, side))
        };
        hwc_u8_into_chw_f32(cfg, &sized.rgb, out)?;
    }
    Ok(images)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::box_scene::SceneCommand;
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
