//! Training the candle [`Autoencoder`]: Adam (candle-nn's `AdamW` with weight
//! decay 0) on the mean squared pixel error, over shuffled mini-batches.

use candle_core::{Device, ModuleT, Tensor, Var};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarBuilder, VarMap};
use rand::seq::SliceRandom;
use rand::Rng;

use super::{is_running_stat, reconstruction_loss, AeError, Autoencoder, AutoencoderConfig};
use crate::model::ae_engine::AeParams;

/// A candle autoencoder with its variables and an Adam optimiser.
pub struct AeTrainer {
    /// The network (its variables live in [`AeTrainer::varmap`]).
    pub model: Autoencoder,
    /// Every tensor, running statistics included.
    pub varmap: VarMap,
    opt: AdamW,
    device: Device,
}

impl std::fmt::Debug for AeTrainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AeTrainer")
            .field("config", self.model.config())
            .finish_non_exhaustive()
    }
}

impl AeTrainer {
    /// A trainer starting from `params` with Adam learning rate `lr` (the
    /// paper: 1e-3; betas 0.9, 0.999, eps 1e-8, no weight decay).
    pub fn new(params: &AeParams, lr: f64, device: &Device) -> Result<Self, AeError> {
        let varmap = params.to_varmap(device)?;
        let vb = VarBuilder::from_varmap(&varmap, candle_core::DType::F32, device);
        let model = Autoencoder::new(&params.config, vb)?;
        let vars = trained_vars(&varmap)?;
        let opt = AdamW::new(
            vars,
            ParamsAdamW {
                lr,
                beta1: 0.9,
                beta2: 0.999,
                eps: 1e-8,
                weight_decay: 0.0,
            },
        )?;
        Ok(Self {
            model,
            varmap,
            opt,
            device: device.clone(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &AutoencoderConfig {
        self.model.config()
    }

    /// One Adam step on a batch `[B, C, S, S]` (B >= 2: batch norm needs a
    /// spread); returns the batch loss.
    pub fn step(&mut self, batch: &Tensor) -> Result<f32, AeError> {
        let recon = self.model.forward_t(batch, true)?;
        let loss = reconstruction_loss(&recon, batch)?;
        self.opt.backward_step(&loss)?;
        Ok(loss.to_scalar::<f32>()?)
    }

    /// One epoch over `images` (`n * C * S * S` planar values in [0, 1], `n`
    /// whole images) in shuffled batches of `batch_size`; a last batch of a
    /// single image is skipped. Returns the mean loss per image.
    pub fn train_epoch<R: Rng>(
        &mut self,
        images: &[f32],
        batch_size: usize,
        rng: &mut R,
    ) -> Result<f32, AeError> {
        let cfg = self.config().clone();
        let len = cfg.image_len();
        let mut buf = Vec::with_capacity(batch_size * len);
        let (mut total, mut seen) = (0.0f64, 0usize);
        for chunk in epoch_batches(&cfg, images, batch_size, rng)? {
            gather(images, &chunk, len, &mut buf);
            let s = cfg.image_size;
            let x =
                Tensor::from_slice(&buf, (chunk.len(), cfg.image_channels, s, s), &self.device)?;
            total += f64::from(self.step(&x)?) * chunk.len() as f64;
            seen += chunk.len();
        }
        Ok((total / seen.max(1) as f64) as f32)
    }

    /// The current tensors as flat parameters.
    pub fn params(&self) -> Result<AeParams, AeError> {
        AeParams::from_varmap(self.config(), &self.varmap)
    }
}

/// The variables of `varmap` the optimiser updates (all but the running statistics).
pub fn trained_vars(varmap: &VarMap) -> candle_core::Result<Vec<Var>> {
    let data = varmap
        .data()
        .lock()
        .map_err(|_| candle_core::Error::Msg("varmap lock poisoned".into()))?;
    let mut named: Vec<(&String, &Var)> =
        data.iter().filter(|(n, _)| !is_running_stat(n)).collect();
    named.sort_by(|a, b| a.0.cmp(b.0));
    Ok(named.into_iter().map(|(_, v)| v.clone()).collect())
}

/// The shuffled batches of one epoch over `images` (whole NCHW images of
/// `cfg`'s size) of `batch_size` each, the last one smaller, a batch of a
/// single image left out (batch norm needs two). Wrong sizes are errors.
pub(crate) fn epoch_batches<R: Rng>(
    cfg: &AutoencoderConfig,
    images: &[f32],
    batch_size: usize,
    rng: &mut R,
) -> Result<Vec<Vec<usize>>, AeError> {
    let len = cfg.image_len();
    if images.is_empty() || !images.len().is_multiple_of(len) {
        return Err(AeError::ImageSize {
            expected: len,
            found: images.len(),
        });
    }
    if batch_size < 2 {
        return Err(AeError::Config("batch size must be at least 2".into()));
    }
    let mut order: Vec<usize> = (0..images.len() / len).collect();
    order.shuffle(rng);
    Ok(order
        .chunks(batch_size)
        .filter(|c| c.len() >= 2)
        .map(<[usize]>::to_vec)
        .collect())
}

/// Images `chunk` of `images` (each `len` values) into `buf`, in order.
pub(crate) fn gather(images: &[f32], chunk: &[usize], len: usize, buf: &mut Vec<f32>) {
    buf.clear();
    for &i in chunk {
        buf.extend_from_slice(&images[i * len..(i + 1) * len]);
    }
}
