//! The paper's image autoencoder the candle way: an [`AutoencoderConfig`],
//! [`Autoencoder::new`] from a `VarBuilder`, `vb.pp("name")` naming.
//!
//! Encoder: five 3x3 stride-2 padding-1 convolutions (96 -> 48 -> 24 -> 12 ->
//! 6 -> 3 pixels, channels 16, 32, 64, 128, 256), flatten (256 * 3 * 3 =
//! 2304), a fully connected layer to 256 and one to the latent `z` (12).
//! Decoder, mirrored: fully connected 12 -> 256 -> 2304, reshape to
//! 256 x 3 x 3, five 3x3 stride-2 padding-1 output-padding-1 transposed
//! convolutions (channels 128, 64, 32, 16, 3). Batch normalisation and ReLU
//! follow every layer except the latent layer (`enc.fc1`, linear: see
//! below) and the last (`dec.deconv4`, followed by a sigmoid).
//!
//! The latent is linear (no batch norm, no ReLU): a ReLU'd 12-D code can
//! lose units for good (a unit that is negative on every image gets no
//! gradient), and the RNNPB downstream z-scores its inputs anyway
//! (`model::norm`), so the code only has to carry the scene linearly; a batch
//! norm there would make the training-mode code depend on the other images of
//! the batch for nothing.
//!
//! Tensor names (shared with [`crate::model::ae_engine`] and checkpoints). Every
//! layer `L` has `L.weight`, `L.bias`; every layer but `enc.fc1` and
//! `dec.deconv4` also has a batch norm `L.bn.weight`, `L.bn.bias`,
//! `L.bn.running_mean`, `L.bn.running_var` (all `[out]`):
//! - `enc.conv{i}.weight` `[c_out, c_in, 3, 3]`, `i` in 0..5;
//! - `enc.fc0.weight` `[256, 2304]`, `enc.fc1.weight` `[12, 256]`;
//! - `dec.fc0.weight` `[256, 12]`, `dec.fc1.weight` `[2304, 256]` (its batch
//!   norm is per feature, 2304 of them, before the reshape);
//! - `dec.deconv{i}.weight` `[c_in, c_out, 3, 3]` (candle's and PyTorch's
//!   transposed-convolution layout), `i` in 0..5.
//!
//! Initialisation is candle-nn's (PyTorch's bounds for the transposed
//! convolutions and biases; Kaiming-normal weights for convolutions and linear
//! layers); batch norms start at weight 1, bias 0, mean 0, variance 1,
//! momentum 0.1, eps 1e-5. The loss is the mean squared error over every pixel
//! and channel of the batch ([`reconstruction_loss`]).

use candle_core::{Device, Module, ModuleT, Result, Tensor};
use candle_nn::{
    BatchNorm, BatchNormConfig, Conv2d, Conv2dConfig, ConvTranspose2d, ConvTranspose2dConfig,
    Linear, VarBuilder,
};

#[cfg(test)]
pub(crate) mod tests;
pub(crate) mod train;

pub use train::{trained_vars, AeTrainer};

/// Shape of the autoencoder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AutoencoderConfig {
    /// Side of the square input image in pixels (the paper: 96); must be a
    /// multiple of `2^channels.len()`.
    pub image_size: usize,
    /// Channels of the input and output image (3: RGB).
    pub image_channels: usize,
    /// Output channels of the encoder convolutions (the paper: 16, 32, 64,
    /// 128, 256); the decoder mirrors them.
    pub channels: Vec<usize>,
    /// Width of the fully connected layer on either side of the latent (256).
    pub hidden: usize,
    /// Latent dimension (12).
    pub latent: usize,
}

/// Why a configuration or an input does not fit the autoencoder.
#[derive(Debug, thiserror::Error)]
pub enum AeError {
    /// The configuration is unusable.
    #[error("autoencoder config: {0}")]
    Config(String),
    /// An image (or batch) has the wrong number of values.
    #[error("image has {found} values, expected {expected}")]
    ImageSize {
        /// Values the configuration implies.
        expected: usize,
        /// Values given.
        found: usize,
    },
    /// The requested latent array length differs from the configuration's.
    #[error("latent has {found} values, the model has {expected}")]
    LatentDim {
        /// The configuration's latent dimension.
        expected: usize,
        /// The length asked for.
        found: usize,
    },
    /// A candle operation failed.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

impl AutoencoderConfig {
    /// The paper's network: 96x96 RGB, channels 16..256, hidden 256, latent 12.
    pub fn paper() -> Self {
        Self {
            image_size: 96,
            image_channels: 3,
            channels: vec![16, 32, 64, 128, 256],
            hidden: 256,
            latent: 12,
        }
    }

    /// Checks that the image side halves cleanly through every convolution.
    pub fn validate(&self) -> std::result::Result<(), AeError> {
        let n = self.channels.len();
        if n == 0 || self.image_channels == 0 || self.hidden == 0 || self.latent == 0 {
            return Err(AeError::Config("every width must be positive".into()));
        }
        if self.channels.contains(&0) {
            return Err(AeError::Config(
                "every channel count must be positive".into(),
            ));
        }
        if n >= usize::BITS as usize
            || self.image_size == 0
            || !self.image_size.is_multiple_of(1 << n)
        {
            return Err(AeError::Config(format!(
                "image size {} is not a positive multiple of 2^{n}",
                self.image_size
            )));
        }
        Ok(())
    }

    /// Side of the smallest feature map (96 / 32 = 3).
    pub fn bottom_size(&self) -> usize {
        self.image_size >> self.channels.len()
    }

    /// Width of the flattened bottom feature map (256 * 3 * 3 = 2304).
    pub fn flat(&self) -> usize {
        let s = self.bottom_size();
        self.channels.last().copied().unwrap_or(0) * s * s
    }

    /// Values in one image, `image_channels * image_size^2` (27648).
    pub fn image_len(&self) -> usize {
        self.image_channels * self.image_size * self.image_size
    }

    /// Decoder output channels, in order (128, 64, 32, 16, 3).
    pub fn decoder_channels(&self) -> Vec<usize> {
        let mut out: Vec<usize> = self.channels.iter().rev().skip(1).copied().collect();
        out.push(self.image_channels);
        out
    }

    /// Every layer as (name, kind, input width, output width, has batch norm),
    /// in forward order. Widths are channels for convolutions, features for
    /// the fully connected layers.
    pub fn layers(&self) -> Vec<LayerSpec> {
        let mut out = Vec::new();
        let mut c_in = self.image_channels;
        for (i, &c) in self.channels.iter().enumerate() {
            out.push(LayerSpec::new(
                format!("enc.conv{i}"),
                LayerKind::Conv,
                c_in,
                c,
                true,
            ));
            c_in = c;
        }
        out.push(LayerSpec::new(
            "enc.fc0".into(),
            LayerKind::Linear,
            self.flat(),
            self.hidden,
            true,
        ));
        out.push(LayerSpec::new(
            "enc.fc1".into(),
            LayerKind::Linear,
            self.hidden,
            self.latent,
            false,
        ));
        out.push(LayerSpec::new(
            "dec.fc0".into(),
            LayerKind::Linear,
            self.latent,
            self.hidden,
            true,
        ));
        out.push(LayerSpec::new(
            "dec.fc1".into(),
            LayerKind::Linear,
            self.hidden,
            self.flat(),
            true,
        ));
        let dec = self.decoder_channels();
        let mut c_in = self.channels.last().copied().unwrap_or(0);
        for (i, &c) in dec.iter().enumerate() {
            let last = i + 1 == dec.len();
            out.push(LayerSpec::new(
                format!("dec.deconv{i}"),
                LayerKind::Deconv,
                c_in,
                c,
                !last,
            ));
            c_in = c;
        }
        out
    }

    /// Every tensor as (name, shape), in a fixed order: per layer `weight`,
    /// `bias`, then (if normalised) `bn.weight`, `bn.bias`, `bn.running_mean`,
    /// `bn.running_var`.
    pub fn tensor_shapes(&self) -> Vec<(String, Vec<usize>)> {
        let mut out = Vec::new();
        for l in self.layers() {
            let w = match l.kind {
                LayerKind::Conv => vec![l.n_out, l.n_in, 3, 3],
                LayerKind::Deconv => vec![l.n_in, l.n_out, 3, 3],
                LayerKind::Linear => vec![l.n_out, l.n_in],
            };
            out.push((format!("{}.weight", l.name), w));
            out.push((format!("{}.bias", l.name), vec![l.n_out]));
            if l.bn {
                for s in BN_TENSORS {
                    out.push((format!("{}.bn.{s}", l.name), vec![l.n_out]));
                }
            }
        }
        out
    }

    /// Number of trained parameters (every tensor but the batch-norm running
    /// statistics): 1,980,687 for the paper's network.
    pub fn n_params(&self) -> usize {
        self.tensor_shapes()
            .iter()
            .filter(|(n, _)| !is_running_stat(n))
            .map(|(_, s)| s.iter().product::<usize>())
            .sum()
    }
}

/// The batch-norm tensors of a layer, in [`AutoencoderConfig::tensor_shapes`] order.
pub const BN_TENSORS: [&str; 4] = ["weight", "bias", "running_mean", "running_var"];

/// True for a batch-norm running statistic (kept in the `VarMap` but not trained).
pub fn is_running_stat(name: &str) -> bool {
    name.ends_with(".running_mean") || name.ends_with(".running_var")
}

/// What a layer computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LayerKind {
    /// 3x3 stride-2 padding-1 convolution (halves the side).
    Conv,
    /// Fully connected layer.
    Linear,
    /// 3x3 stride-2 padding-1 output-padding-1 transposed convolution (doubles the side).
    Deconv,
}

/// One layer of [`AutoencoderConfig::layers`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LayerSpec {
    /// Name prefix of its tensors (`enc.conv0`, ...).
    pub name: String,
    /// What it computes.
    pub kind: LayerKind,
    /// Input channels (convolutions) or features (linear).
    pub n_in: usize,
    /// Output channels or features.
    pub n_out: usize,
    /// Followed by batch norm and ReLU (otherwise by nothing, or the final sigmoid).
    pub bn: bool,
}

impl LayerSpec {
    fn new(name: String, kind: LayerKind, n_in: usize, n_out: usize, bn: bool) -> Self {
        Self {
            name,
            kind,
            n_in,
            n_out,
            bn,
        }
    }
}

/// Batch-norm settings shared by every layer (PyTorch's defaults).
pub fn bn_config() -> BatchNormConfig {
    BatchNormConfig {
        eps: 1e-5,
        remove_mean: true,
        affine: true,
        momentum: 0.1,
    }
}

/// Convolution geometry of every encoder layer.
pub fn conv_config() -> Conv2dConfig {
    Conv2dConfig {
        padding: 1,
        stride: 2,
        dilation: 1,
        groups: 1,
        cudnn_fwd_algo: None,
    }
}

/// Transposed-convolution geometry of every decoder layer.
pub fn deconv_config() -> ConvTranspose2dConfig {
    ConvTranspose2dConfig {
        padding: 1,
        output_padding: 1,
        stride: 2,
        dilation: 1,
    }
}

#[derive(Debug, Clone)]
enum Op {
    Conv(Conv2d),
    Linear(Linear),
    Deconv(ConvTranspose2d),
}

#[derive(Debug, Clone)]
struct Layer {
    op: Op,
    bn: Option<BatchNorm>,
}

impl Layer {
    fn new(spec: &LayerSpec, vb: VarBuilder) -> Result<Self> {
        let op = match spec.kind {
            LayerKind::Conv => Op::Conv(candle_nn::conv2d(
                spec.n_in,
                spec.n_out,
                3,
                conv_config(),
                vb.clone(),
            )?),
            LayerKind::Linear => Op::Linear(candle_nn::linear(spec.n_in, spec.n_out, vb.clone())?),
            LayerKind::Deconv => Op::Deconv(candle_nn::conv_transpose2d(
                spec.n_in,
                spec.n_out,
                3,
                deconv_config(),
                vb.clone(),
            )?),
        };
        let bn = if spec.bn {
            Some(candle_nn::batch_norm(spec.n_out, bn_config(), vb.pp("bn"))?)
        } else {
            None
        };
        Ok(Self { op, bn })
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let y = match &self.op {
            Op::Conv(c) => c.forward(x)?,
            Op::Linear(l) => l.forward(x)?,
            Op::Deconv(d) => d.forward(x)?,
        };
        match &self.bn {
            Some(bn) => bn.forward_t(&y, train)?.relu(),
            None => Ok(y),
        }
    }
}

/// The autoencoder (see the module docs for the layers and tensor names).
#[derive(Debug, Clone)]
pub struct Autoencoder {
    cfg: AutoencoderConfig,
    encoder: Vec<Layer>,
    decoder: Vec<Layer>,
}

impl Autoencoder {
    /// Builds the network from `vb` (a `VarMap`-backed builder initialises
    /// missing tensors as described in the module docs).
    pub fn new(cfg: &AutoencoderConfig, vb: VarBuilder) -> std::result::Result<Self, AeError> {
        cfg.validate()?;
        let mut encoder = Vec::new();
        let mut decoder = Vec::new();
        for spec in cfg.layers() {
            let layer = Layer::new(&spec, vb.pp(&spec.name))?;
            if spec.name.starts_with("enc.") {
                encoder.push(layer);
            } else {
                decoder.push(layer);
            }
        }
        Ok(Self {
            cfg: cfg.clone(),
            encoder,
            decoder,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &AutoencoderConfig {
        &self.cfg
    }

    /// Images `[B, C, S, S]` (values in [0, 1]) -> latent `[B, latent]`.
    /// `train` selects batch statistics (and updates the running ones) over
    /// running statistics.
    pub fn encode(&self, images: &Tensor, train: bool) -> Result<Tensor> {
        let n_conv = self.cfg.channels.len();
        let mut x = images.clone();
        for (i, layer) in self.encoder.iter().enumerate() {
            if i == n_conv {
                x = x.flatten_from(1)?;
            }
            x = layer.forward_t(&x, train)?;
        }
        Ok(x)
    }

    /// Latent `[B, latent]` -> reconstruction `[B, C, S, S]` in (0, 1).
    pub fn decode(&self, z: &Tensor, train: bool) -> Result<Tensor> {
        let c = self.cfg.channels.last().copied().unwrap_or(0);
        let s = self.cfg.bottom_size();
        let mut x = z.clone();
        for (i, layer) in self.decoder.iter().enumerate() {
            if i == 2 {
                x = x.reshape(((), c, s, s))?;
            }
            x = layer.forward_t(&x, train)?;
        }
        candle_nn::ops::sigmoid(&x)
    }

    /// One RGB frame, `S * S * 3` bytes row-major with the channels
    /// interleaved (HWC, as cameras deliver them), -> its latent code, in eval
    /// mode. `N` must equal the latent dimension (12 for the paper).
    pub fn encode_one<const N: usize>(
        &self,
        rgb: &[u8],
        device: &Device,
    ) -> std::result::Result<[f32; N], AeError> {
        if N != self.cfg.latent {
            return Err(AeError::LatentDim {
                expected: self.cfg.latent,
                found: N,
            });
        }
        let chw = hwc_u8_to_chw_f32(&self.cfg, rgb)?;
        let s = self.cfg.image_size;
        let x = Tensor::from_vec(chw, (1, self.cfg.image_channels, s, s), device)?;
        let z = self.encode(&x, false)?.flatten_all()?.to_vec1::<f32>()?;
        let mut out = [0.0f32; N];
        out.copy_from_slice(&z);
        Ok(out)
    }
}

impl ModuleT for Autoencoder {
    /// Images `[B, C, S, S]` -> reconstructions of the same shape.
    fn forward_t(&self, xs: &Tensor, train: bool) -> Result<Tensor> {
        let z = self.encode(xs, train)?;
        self.decode(&z, train)
    }
}

/// An interleaved `S * S * C` byte frame -> planar (CHW) f32 values in [0, 1].
/// A frame of the wrong size is an [`AeError::ImageSize`].
pub fn hwc_u8_to_chw_f32(
    cfg: &AutoencoderConfig,
    rgb: &[u8],
) -> std::result::Result<Vec<f32>, AeError> {
    let mut out = vec![0.0f32; cfg.image_len()];
    hwc_u8_into_chw_f32(cfg, rgb, &mut out)?;
    Ok(out)
}

/// [`hwc_u8_to_chw_f32`] into `out` (`cfg.image_len()` values), without allocating.
pub fn hwc_u8_into_chw_f32(
    cfg: &AutoencoderConfig,
    rgb: &[u8],
    out: &mut [f32],
) -> std::result::Result<(), AeError> {
    let c = cfg.image_channels;
    let hw = cfg.image_size * cfg.image_size;
    if rgb.len() != hw * c {
        return Err(AeError::ImageSize {
            expected: hw * c,
            found: rgb.len(),
        });
    }
    if out.len() != hw * c {
        return Err(AeError::ImageSize {
            expected: hw * c,
            found: out.len(),
        });
    }
    for (p, px) in rgb.chunks_exact(c).enumerate() {
        for (ch, &v) in px.iter().enumerate() {
            out[ch * hw + p] = f32::from(v) * (1.0 / 255.0);
        }
    }
    Ok(())
}

/// Mean squared error between a reconstruction and its target, averaged over
/// every value (batch, channel, pixel).
pub fn reconstruction_loss(recon: &Tensor, target: &Tensor) -> Result<Tensor> {
    recon.sub(target)?.sqr()?.mean_all()
}
