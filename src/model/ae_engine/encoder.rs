//! The batch-1 eval-mode encoder for the control loop: one frame per tick,
//! batch norms folded into the weights (`w' = w gamma / sqrt(var + eps)`,
//! `b' = (b - mean) gamma / sqrt(var + eps) + beta`), buffers preallocated,
//! one thread.

use super::kernels::{add_row_bias, cbp_to_fb, im2col, mm, relu, Threads};
use super::{plans, AeParams, BN_EPS};
use crate::model::autoencoder::{hwc_u8_into_chw_f32, AeError, AutoencoderConfig, LayerKind};

#[derive(Debug, Clone)]
struct FoldedLayer {
    kind: LayerKind,
    n_in: usize,
    n_out: usize,
    side_in: usize,
    side_out: usize,
    /// `[n_out, n_in (* 9)]`, batch norm folded in.
    w: Vec<f32>,
    b: Vec<f32>,
    relu: bool,
}

/// The encoder half in eval mode (running statistics), for single frames.
#[derive(Debug, Clone)]
pub struct FoldedEncoder {
    cfg: AutoencoderConfig,
    layers: Vec<FoldedLayer>,
    /// Activations per layer (input of layer `k` is `act[k]`).
    act: Vec<Vec<f32>>,
    col: Vec<f32>,
}

impl FoldedEncoder {
    /// Folds the encoder of `params` (eval mode: running statistics).
    pub fn new(params: &AeParams) -> Result<Self, AeError> {
        params.config.validate()?;
        let cfg = params.config.clone();
        let mut layers = Vec::new();
        for p in plans(params) {
            if p.kind == LayerKind::Deconv || layers.len() == cfg.channels.len() + 2 {
                break;
            }
            let d = &params.data;
            let mut w = d[p.w..p.w + p.w_len].to_vec();
            let mut b = d[p.b..p.b + p.n_out].to_vec();
            if let Some([g, be, rm, rv]) = p.bn {
                let per = p.w_len / p.n_out;
                for o in 0..p.n_out {
                    let s = d[g + o] / (d[rv + o] + BN_EPS).sqrt();
                    w[o * per..(o + 1) * per].iter_mut().for_each(|v| *v *= s);
                    b[o] = (b[o] - d[rm + o]) * s + d[be + o];
                }
            }
            layers.push(FoldedLayer {
                kind: p.kind,
                n_in: p.n_in,
                n_out: p.n_out,
                side_in: p.side_in,
                side_out: p.side_out,
                w,
                b,
                relu: p.bn.is_some(),
            });
        }
        let mut act = vec![vec![0.0; cfg.image_len()]];
        let mut col = 0;
        for l in &layers {
            act.push(vec![0.0; l.n_out * l.side_out * l.side_out]);
            if l.kind == LayerKind::Conv {
                col = col.max(l.n_in * 9 * l.side_out * l.side_out);
            }
        }
        act.push(vec![0.0; cfg.flat()]);
        Ok(Self {
            cfg,
            layers,
            act,
            col: vec![0.0; col],
        })
    }

    /// Latent code of one planar (CHW) frame of values in [0, 1]
    /// (`C * S * S` values; another length is an [`AeError::ImageSize`]).
    pub fn encode_chw(&mut self, chw: &[f32]) -> Result<&[f32], AeError> {
        if chw.len() != self.cfg.image_len() {
            return Err(AeError::ImageSize {
                expected: self.cfg.image_len(),
                found: chw.len(),
            });
        }
        self.act[0].copy_from_slice(chw);
        Ok(self.run())
    }

    /// The layers over `act[0]`; returns the latent.
    fn run(&mut self) -> &[f32] {
        let flat_slot = self.act.len() - 1;
        for k in 0..self.layers.len() {
            let l = &self.layers[k];
            let (lo, hi) = self.act.split_at_mut(k + 1);
            let (y, flat) = hi.split_at_mut(flat_slot - k - 1);
            let y = &mut y[0];
            let mut x: &[f32] = &lo[k];
            if l.kind == LayerKind::Linear && k > 0 && self.layers[k - 1].kind == LayerKind::Conv {
                let p = l.n_in / self.layers[k - 1].n_out;
                cbp_to_fb(x, self.layers[k - 1].n_out, 1, p, &mut flat[0]);
                x = &flat[0];
            }
            match l.kind {
                LayerKind::Conv => {
                    let n = l.side_out * l.side_out;
                    let col = &mut self.col[..l.n_in * 9 * n];
                    im2col(Threads::Single, x, l.n_in, 1, l.side_in, col);
                    mm(Threads::Single, l.n_out, n, l.n_in * 9, &l.w, col, y, false);
                }
                _ => mm(Threads::Single, l.n_out, 1, l.n_in, &l.w, x, y, false),
            }
            add_row_bias(y, &l.b);
            if l.relu {
                relu(y);
            }
        }
        &self.act[self.layers.len()]
    }

    /// Latent code of one interleaved RGB frame (`S * S * 3` bytes, HWC, as
    /// cameras deliver it). `N` must equal the latent dimension.
    pub fn encode_one<const N: usize>(&mut self, rgb: &[u8]) -> Result<[f32; N], AeError> {
        if N != self.cfg.latent {
            return Err(AeError::LatentDim {
                expected: self.cfg.latent,
                found: N,
            });
        }
        hwc_u8_into_chw_f32(&self.cfg, rgb, &mut self.act[0])?;
        let z = self.run();
        let mut out = [0.0; N];
        out.copy_from_slice(z);
        Ok(out)
    }
}
