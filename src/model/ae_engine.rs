//! The hand-written autoencoder engine: training forward and backward over
//! contiguous f32 buffers (convolutions as im2col + `gemm`, transposed
//! convolutions as their adjoint, col2im of a product), batch norm, ReLU,
//! sigmoid, MSE and Adam on the flat parameters, plus a batch-1 eval-mode
//! encoder with the batch norms folded into the weights ([`FoldedEncoder`]).
//! It computes what [`crate::model::autoencoder::Autoencoder`] does in candle, on
//! the same tensor names and layout ([`AeParams`]); the tests check outputs
//! and gradients against candle autograd.
//!
//! The rooms: `params.rs` (the flat tensors), `kernels.rs` (products and
//! element-wise loops: every `unsafe` of the engine), `workspace.rs` (the
//! buffers), `encoder.rs` (the folded batch-1 encoder), and here the
//! [`Engine`] that runs the layers.

mod encoder;
mod kernels;
mod params;
#[cfg(test)]
mod tests;
mod workspace;

pub use encoder::FoldedEncoder;
pub use kernels::Threads;
pub use params::{AeParams, TensorSlot};
pub use workspace::Workspace;

use rand::Rng;

use crate::model::autoencoder::train::{epoch_batches, gather};
use crate::model::autoencoder::{AeError, LayerKind};
use kernels::{
    add_row_bias, bn_relu_backward, bn_relu_train, cbp_to_fb, col2im, fb_to_cbp, im2col, mm, mm_nt,
    mm_tn, row_sums_into, sigmoid, swap01,
};

/// Batch-norm epsilon and momentum (PyTorch's and candle's defaults).
pub(crate) const BN_EPS: f32 = 1e-5;
const BN_MOMENTUM: f32 = 0.1;

/// One layer as the engine walks it: offsets into [`AeParams::data`].
#[derive(Debug, Clone)]
pub(crate) struct Plan {
    pub kind: LayerKind,
    pub n_in: usize,
    pub n_out: usize,
    /// Side of the input and output feature maps (1 for linear layers).
    pub side_in: usize,
    pub side_out: usize,
    pub w: usize,
    pub w_len: usize,
    pub b: usize,
    /// Offsets of `bn.weight`, `bn.bias`, `bn.running_mean`, `bn.running_var`.
    pub bn: Option<[usize; 4]>,
    /// The input is the previous output reshaped: CBP `[c, b, p]` <-> `[c p, b]`.
    pub reshape_in: Option<Reshape>,
    /// Last layer (sigmoid).
    pub last: bool,
}

/// A layout change between two layers.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Reshape {
    /// Flatten `[c, b, p]` -> `[c p, b]` (`c`, `p`).
    Flatten(usize, usize),
    /// Unflatten `[c p, b]` -> `[c, b, p]` (`c`, `p`).
    Unflatten(usize, usize),
}

pub(crate) fn plans(params: &AeParams) -> Vec<Plan> {
    let cfg = &params.config;
    let off = |name: String| params.slots[params.slot_index(&name).unwrap_or(0)].offset;
    let layers = cfg.layers();
    let mut side = cfg.image_size;
    let mut out = Vec::new();
    let mut prev = LayerKind::Conv;
    let bottom = cfg.bottom_size();
    let c_bottom = cfg.channels.last().copied().unwrap_or(0);
    for (i, l) in layers.iter().enumerate() {
        let (side_in, side_out) = match l.kind {
            LayerKind::Conv => (side, side / 2),
            LayerKind::Deconv => (side, side * 2),
            LayerKind::Linear => (1, 1),
        };
        let reshape_in = match (prev, l.kind) {
            (LayerKind::Conv, LayerKind::Linear) => {
                Some(Reshape::Flatten(c_bottom, bottom * bottom))
            }
            (LayerKind::Linear, LayerKind::Deconv) => {
                Some(Reshape::Unflatten(c_bottom, bottom * bottom))
            }
            _ => None,
        };
        out.push(Plan {
            kind: l.kind,
            n_in: l.n_in,
            n_out: l.n_out,
            side_in,
            side_out,
            w: off(format!("{}.weight", l.name)),
            w_len: l.n_in * l.n_out * if l.kind == LayerKind::Linear { 1 } else { 9 },
            b: off(format!("{}.bias", l.name)),
            bn: l.bn.then(|| {
                ["weight", "bias", "running_mean", "running_var"]
                    .map(|t| off(format!("{}.bn.{t}", l.name)))
            }),
            reshape_in,
            last: i + 1 == layers.len(),
        });
        if l.kind != LayerKind::Linear {
            side = side_out;
        }
        prev = l.kind;
    }
    out
}

/// Adam state over the flat parameters (betas 0.9 / 0.999, eps 1e-8, no
/// weight decay: candle-nn's `AdamW` with `weight_decay = 0`).
#[derive(Debug, Clone)]
pub struct Adam {
    /// Learning rate.
    pub lr: f32,
    m: Vec<f32>,
    v: Vec<f32>,
    t: i32,
    mask: Vec<bool>,
}

impl Adam {
    fn new(params: &AeParams, lr: f32) -> Self {
        Self {
            lr,
            m: vec![0.0; params.data.len()],
            v: vec![0.0; params.data.len()],
            t: 0,
            mask: params.trained_mask(),
        }
    }

    /// Steps taken and the first and second moments ([`AeParams::data`]
    /// layout), to save a run that will resume.
    pub fn moments(&self) -> (u64, &[f32], &[f32]) {
        (u64::try_from(self.t).unwrap_or(0), &self.m, &self.v)
    }

    /// Resume from saved [`Self::moments`]; refused when their lengths do
    /// not fit the parameters.
    pub fn set_moments(&mut self, step: u64, m: &[f32], v: &[f32]) -> Result<(), AeError> {
        let n = self.m.len();
        if m.len() != n || v.len() != n {
            return Err(AeError::Config(format!(
                "Adam moments have {} and {} values, the parameters {n}",
                m.len(),
                v.len()
            )));
        }
        self.t = i32::try_from(step)
            .map_err(|_| AeError::Config(format!("Adam step {step} is out of range")))?;
        self.m.copy_from_slice(m);
        self.v.copy_from_slice(v);
        Ok(())
    }

    fn step(&mut self, data: &mut [f32], grads: &[f32]) {
        self.t += 1;
        let (b1, b2, eps) = (0.9f32, 0.999f32, 1e-8f32);
        let sm = (1.0 / (1.0 - 0.9f64.powi(self.t))) as f32;
        let sv = (1.0 / (1.0 - 0.999f64.powi(self.t))) as f32;
        for i in 0..data.len() {
            if !self.mask[i] {
                continue;
            }
            let g = grads[i];
            self.m[i] = b1 * self.m[i] + (1.0 - b1) * g;
            self.v[i] = b2 * self.v[i] + (1.0 - b2) * g * g;
            data[i] -= self.lr * (self.m[i] * sm) / ((self.v[i] * sv).sqrt() + eps);
        }
    }
}

/// The hand-written autoencoder: training steps over a [`Workspace`].
#[derive(Debug, Clone)]
pub struct Engine {
    /// Every tensor (running statistics move in training steps).
    pub params: AeParams,
    /// The optimiser.
    pub adam: Adam,
    /// Threads for the large products.
    pub threads: Threads,
    plan: Vec<Plan>,
}

impl Engine {
    /// An engine over `params` with Adam learning rate `lr`, every core for
    /// the large products.
    pub fn new(params: AeParams, lr: f32) -> Self {
        let plan = plans(&params);
        Self {
            adam: Adam::new(&params, lr),
            params,
            threads: Threads::All,
            plan,
        }
    }

    /// Buffers for batches of `batch` images.
    pub fn workspace(&self, batch: usize) -> Workspace {
        Workspace::new(&self.plan, &self.params, batch)
    }

    /// Loads `images` (`batch * C * S * S` NCHW values) into the workspace.
    pub fn load(&self, ws: &mut Workspace, images: &[f32]) -> Result<(), AeError> {
        let len = self.params.config.image_len();
        if images.len() != ws.batch * len {
            return Err(AeError::ImageSize {
                expected: ws.batch * len,
                found: images.len(),
            });
        }
        let c = self.params.config.image_channels;
        swap01(images, ws.batch, c, len / c, &mut ws.x0);
        Ok(())
    }

    /// Training-mode forward of the loaded batch (batch statistics; the
    /// running statistics move). Returns the MSE loss.
    pub fn forward_train(&mut self, ws: &mut Workspace) -> f32 {
        let t = self.threads;
        let b = ws.batch;
        for (k, p) in self.plan.iter().enumerate() {
            let (before, rest) = ws.out.split_at_mut(k);
            let z = &mut rest[0];
            let inp: &[f32] = match (p.reshape_in, k) {
                (_, 0) => &ws.x0,
                (Some(r), _) => {
                    let src = &before[k - 1];
                    let dst = &mut ws.reshaped[k];
                    match r {
                        Reshape::Flatten(c, pp) => cbp_to_fb(src, c, b, pp, dst),
                        Reshape::Unflatten(c, pp) => fb_to_cbp(src, c, b, pp, dst),
                    }
                    dst
                }
                (None, _) => &before[k - 1],
            };
            let w = &self.params.data[p.w..p.w + p.w_len];
            let n = b * p.side_out * p.side_out;
            match p.kind {
                LayerKind::Conv => {
                    let col = &mut ws.col[k];
                    im2col(t, inp, p.n_in, b, p.side_in, col);
                    mm(t, p.n_out, n, p.n_in * 9, w, col, z, false);
                }
                LayerKind::Linear => mm(t, p.n_out, b, p.n_in, w, inp, z, false),
                LayerKind::Deconv => {
                    let n_in = b * p.side_in * p.side_in;
                    let col = &mut ws.scratch[..p.n_out * 9 * n_in];
                    mm_tn(t, p.n_out * 9, n_in, p.n_in, w, inp, col, false);
                    z.fill(0.0);
                    col2im(t, col, p.n_out, b, p.side_out, z);
                }
            }
            add_row_bias(z, &self.params.data[p.b..p.b + p.n_out]);
            if let Some([g, be, rm, rv]) = p.bn {
                let c = p.n_out;
                let (lo, hi) = self.params.data.split_at_mut(rm);
                let (rmean, rvar) = hi.split_at_mut(rv - rm);
                bn_relu_train(
                    t,
                    z,
                    &mut ws.xhat[k],
                    &mut ws.inv_std[k],
                    &lo[g..g + c],
                    &lo[be..be + c],
                    &mut rmean[..c],
                    &mut rvar[..c],
                    BN_EPS,
                    BN_MOMENTUM,
                );
            } else if p.last {
                sigmoid(z);
            }
        }
        let y = &ws.out[self.plan.len() - 1];
        let n = y.len() as f64;
        let loss = y
            .iter()
            .zip(&ws.x0)
            .map(|(&a, &b)| f64::from(a - b).powi(2))
            .sum::<f64>()
            / n;
        loss as f32
    }

    /// Backward of [`Engine::forward_train`] from the MSE loss: overwrites
    /// `ws.grads` (same layout as [`AeParams::data`]; running statistics get 0).
    pub fn backward(&self, ws: &mut Workspace) {
        let t = self.threads;
        let b = ws.batch;
        ws.grads.fill(0.0);
        let last = self.plan.len() - 1;
        {
            let y = &ws.out[last];
            let scale = 2.0 / y.len() as f32;
            for ((d, &s), &x) in ws.d_cur.iter_mut().zip(y).zip(&ws.x0) {
                *d = scale * (s - x) * s * (1.0 - s);
            }
        }
        for k in (0..self.plan.len()).rev() {
            let p = &self.plan[k];
            let n_out = b * p.side_out * p.side_out;
            let n_in = b * p.side_in * p.side_in;
            let dz = &mut ws.d_cur[..p.n_out * n_out];
            if let Some([g, _, _, _]) = p.bn {
                let (gl, rest) = ws.grads.split_at_mut(g + p.n_out);
                bn_relu_backward(
                    t,
                    dz,
                    &ws.out[k],
                    &ws.xhat[k],
                    &ws.inv_std[k],
                    &self.params.data[g..g + p.n_out],
                    &mut gl[g..],
                    &mut rest[..p.n_out],
                );
            }
            row_sums_into(dz, &mut ws.grads[p.b..p.b + p.n_out]);
            let inp: &[f32] = if k == 0 {
                &ws.x0
            } else if p.reshape_in.is_some() {
                &ws.reshaped[k]
            } else {
                &ws.out[k - 1]
            };
            let w = &self.params.data[p.w..p.w + p.w_len];
            let dw = &mut ws.grads[p.w..p.w + p.w_len];
            let d_in = &mut ws.d_next[..p.n_in * n_in];
            match p.kind {
                LayerKind::Conv => {
                    let k_dim = p.n_in * 9;
                    mm_nt(t, p.n_out, k_dim, n_out, dz, &ws.col[k], dw, true);
                    if k > 0 {
                        let dcol = &mut ws.scratch[..k_dim * n_out];
                        mm_tn(t, k_dim, n_out, p.n_out, w, dz, dcol, false);
                        d_in.fill(0.0);
                        col2im(t, dcol, p.n_in, b, p.side_in, d_in);
                    }
                }
                LayerKind::Linear => {
                    mm_nt(t, p.n_out, p.n_in, b, dz, inp, dw, true);
                    mm_tn(t, p.n_in, b, p.n_out, w, dz, d_in, false);
                }
                LayerKind::Deconv => {
                    let k_dim = p.n_out * 9;
                    let col = &mut ws.scratch[..k_dim * n_in];
                    im2col(t, dz, p.n_out, b, p.side_out, col);
                    mm_nt(t, p.n_in, k_dim, n_in, inp, col, dw, true);
                    mm(t, p.n_in, n_in, k_dim, w, col, d_in, false);
                }
            }
            if k == 0 {
                break;
            }
            let len = d_in.len();
            match p.reshape_in {
                Some(Reshape::Flatten(c, pp)) => fb_to_cbp(d_in, c, b, pp, &mut ws.d_cur[..len]),
                Some(Reshape::Unflatten(c, pp)) => cbp_to_fb(d_in, c, b, pp, &mut ws.d_cur[..len]),
                None => std::mem::swap(&mut ws.d_cur, &mut ws.d_next),
            }
        }
    }

    /// One Adam step on a batch of `ws.batch` NCHW images; returns the loss.
    pub fn train_step(&mut self, ws: &mut Workspace, images: &[f32]) -> Result<f32, AeError> {
        self.load(ws, images)?;
        let loss = self.forward_train(ws);
        self.backward(ws);
        self.adam.step(&mut self.params.data, &ws.grads);
        Ok(loss)
    }

    /// One epoch over `images` (`n` whole NCHW images in [0, 1]) in shuffled
    /// batches of `batch_size` (a last, smaller batch gets its own
    /// workspace; one of a single image is skipped). Returns the mean loss per image.
    pub fn train_epoch<R: Rng>(
        &mut self,
        images: &[f32],
        batch_size: usize,
        rng: &mut R,
    ) -> Result<f32, AeError> {
        let len = self.params.config.image_len();
        let batches = epoch_batches(&self.params.config, images, batch_size, rng)?;
        let mut ws = self.workspace(batch_size);
        let mut buf = Vec::with_capacity(batch_size * len);
        let (mut total, mut seen) = (0.0f64, 0usize);
        for chunk in batches {
            gather(images, &chunk, len, &mut buf);
            if chunk.len() != ws.batch {
                ws = self.workspace(chunk.len());
            }
            total += f64::from(self.train_step(&mut ws, &buf)?) * chunk.len() as f64;
            seen += chunk.len();
        }
        Ok((total / seen.max(1) as f64) as f32)
    }

    /// The reconstruction of the last forward, NCHW `[batch, C, S, S]`.
    pub fn output(&self, ws: &Workspace) -> Vec<f32> {
        let y = &ws.out[self.plan.len() - 1];
        let c = self.params.config.image_channels;
        let mut out = vec![0.0; y.len()];
        swap01(y, c, ws.batch, y.len() / (c * ws.batch), &mut out);
        out
    }

    /// The latent codes of the last forward, `[batch, latent]` row-major.
    pub fn latent(&self, ws: &Workspace) -> Vec<f32> {
        let k = self
            .plan
            .iter()
            .position(|p| p.kind == LayerKind::Linear)
            .unwrap_or(0)
            + 1;
        let z = &ws.out[k];
        let l = self.params.config.latent;
        let mut out = vec![0.0; z.len()];
        swap01(z, l, ws.batch, 1, &mut out);
        out
    }
}
