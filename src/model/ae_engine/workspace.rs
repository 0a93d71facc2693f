//! Preallocated buffers for one batch size.

use super::{AeParams, Plan};
use crate::model::autoencoder::LayerKind;

/// Every buffer a training step needs, for `batch` images. Activations are
/// channel-major (`[C, B, S, S]`; linear layers `[F, B]`).
#[derive(Debug, Clone)]
pub struct Workspace {
    /// Images per batch.
    pub batch: usize,
    /// The input batch, `[C, B, S, S]` (also the reconstruction target).
    pub(crate) x0: Vec<f32>,
    /// Per layer: its output after batch norm and ReLU (sigmoid for the last).
    pub(crate) out: Vec<Vec<f32>>,
    /// Per layer: its input when it is a reshape of the previous output.
    pub(crate) reshaped: Vec<Vec<f32>>,
    /// Per batch-normalised layer: the normalised pre-activation.
    pub(crate) xhat: Vec<Vec<f32>>,
    /// Per batch-normalised layer: `1 / sqrt(var + eps)` per channel.
    pub(crate) inv_std: Vec<Vec<f32>>,
    /// Per convolution: im2col of its input.
    pub(crate) col: Vec<Vec<f32>>,
    /// Column buffer of the transposed convolutions and the backward.
    pub(crate) scratch: Vec<f32>,
    /// Gradient of the current layer's output, and of its input.
    pub(crate) d_cur: Vec<f32>,
    pub(crate) d_next: Vec<f32>,
    /// Parameter gradient of the last backward, laid out as [`AeParams::data`].
    pub grads: Vec<f32>,
}

impl Workspace {
    pub(crate) fn new(plan: &[Plan], params: &AeParams, batch: usize) -> Self {
        let cfg = &params.config;
        let b = batch;
        let mut ws = Self {
            batch,
            x0: vec![0.0; b * cfg.image_len()],
            out: Vec::new(),
            reshaped: Vec::new(),
            xhat: Vec::new(),
            inv_std: Vec::new(),
            col: Vec::new(),
            scratch: Vec::new(),
            d_cur: Vec::new(),
            d_next: Vec::new(),
            grads: vec![0.0; params.data.len()],
        };
        let (mut scratch, mut dmax) = (0usize, 0usize);
        for p in plan {
            let n_out = b * p.side_out * p.side_out;
            let n_in = b * p.side_in * p.side_in;
            let size = p.n_out * n_out;
            ws.out.push(vec![0.0; size]);
            ws.reshaped.push(if p.reshape_in.is_some() {
                vec![0.0; p.n_in * n_in]
            } else {
                Vec::new()
            });
            ws.xhat.push(if p.bn.is_some() {
                vec![0.0; size]
            } else {
                Vec::new()
            });
            ws.inv_std.push(vec![0.0; p.n_out]);
            ws.col.push(if p.kind == LayerKind::Conv {
                vec![0.0; p.n_in * 9 * n_out]
            } else {
                Vec::new()
            });
            scratch = scratch.max(match p.kind {
                LayerKind::Conv => p.n_in * 9 * n_out,
                LayerKind::Deconv => p.n_out * 9 * n_in,
                LayerKind::Linear => 0,
            });
            dmax = dmax.max(size).max(p.n_in * n_in);
        }
        ws.scratch = vec![0.0; scratch];
        ws.d_cur = vec![0.0; dmax];
        ws.d_next = vec![0.0; dmax];
        ws
    }
}
