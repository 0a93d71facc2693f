//! Preallocated buffers for one batch shape, so that a training epoch or a
//! control tick allocates nothing.

use super::mixed::Scratch;
use super::params::{layers_of, Layer, Params};

/// Preallocated buffers for one batch shape: `batch` sequences of up to
/// `steps` ticks, rows time-major (`row = t * batch + b`).
#[derive(Debug, Clone)]
pub struct Workspace {
    pub(super) batch: usize,
    pub(super) steps: usize,
    pub(super) layers: Vec<Layer>,
    /// Network input rows `(z_t, p)`, `[rows, N_in]`. Fill before a forward pass.
    pub x0: Vec<f32>,
    pub(super) out: Vec<Vec<f32>>,
    pub(super) gates: Vec<Vec<f32>>,
    pub(super) cell: Vec<Vec<f32>>,
    pub(super) tanh_cell: Vec<Vec<f32>>,
    pub(super) d_out: Vec<Vec<f32>>,
    pub(super) d_cell: Vec<Vec<f32>>,
    /// Gradient of the loss with respect to `x0`, `[rows, N_in]`, after a backward pass.
    pub dx0: Vec<f32>,
    pub(super) n_in: usize,
    pub(super) n_x: usize,
    /// The bf16 products' packed activations.
    pub(super) scratch: Scratch,
}

impl Workspace {
    /// Buffers for `batch` sequences of up to `steps` ticks of `params`'s network.
    pub fn new(params: &Params, batch: usize, steps: usize) -> Self {
        let layers = layers_of(params);
        let rows = batch * steps;
        let n_in = params.config.n_in();
        let mut out = Vec::new();
        let mut gates = Vec::new();
        let mut cell = Vec::new();
        let mut tanh_cell = Vec::new();
        let mut d_out = Vec::new();
        let mut d_cell = Vec::new();
        for layer in &layers {
            let w = layer.n_out();
            out.push(vec![0.0; rows * w]);
            d_out.push(vec![0.0; rows * w]);
            let (g, c) = match layer {
                Layer::Lstm { hidden, .. } => (rows * 4 * hidden, rows * hidden),
                Layer::Dense { .. } => (0, 0),
            };
            gates.push(vec![0.0; g]);
            cell.push(vec![0.0; c]);
            tanh_cell.push(vec![0.0; c]);
            d_cell.push(vec![0.0; c / steps.max(1)]);
        }
        Self {
            batch,
            steps,
            layers,
            x0: vec![0.0; rows * n_in],
            out,
            gates,
            cell,
            tanh_cell,
            d_out,
            d_cell,
            dx0: vec![0.0; rows * n_in],
            n_in,
            n_x: params.config.n_x(),
            scratch: Scratch::default(),
        }
    }

    /// Sequences in the batch.
    pub fn batch(&self) -> usize {
        self.batch
    }
    /// Ticks per sequence.
    pub fn steps(&self) -> usize {
        self.steps
    }
    /// Width of a network input row, `N_in`.
    pub fn n_in(&self) -> usize {
        self.n_in
    }
    /// Width of an output row, `N_x`.
    pub fn n_x(&self) -> usize {
        self.n_x
    }
    /// The network's output (predicted `z_{t+1}`), `[rows, N_x]`, after a forward pass.
    pub fn output(&self) -> &[f32] {
        self.out.last().map(|v| v.as_slice()).unwrap_or(&[])
    }
    /// The gradient of the loss with respect to the output, `[rows, N_x]`: fill
    /// (after [`Workspace::zero_grads`]) before a backward pass.
    pub fn d_output_mut(&mut self) -> &mut [f32] {
        self.d_out
            .last_mut()
            .map(|v| v.as_mut_slice())
            .unwrap_or(&mut [])
    }
    /// Feed the output of tick `t` back as the `x` part of tick `t + 1`'s input
    /// (autoregressive rollout); `p` in that input is left as it is.
    pub fn feed_back(&mut self, t: usize) {
        let (n_x, n_in, bsz) = (self.n_x, self.n_in, self.batch);
        if let Some(out) = self.out.last() {
            for b in 0..bsz {
                let src = (t * bsz + b) * n_x;
                let dst = ((t + 1) * bsz + b) * n_in;
                self.x0[dst..dst + n_x].copy_from_slice(&out[src..src + n_x]);
            }
        }
    }

    /// Move the recurrent state of tick 1 to tick 0, so a two-tick workspace
    /// can step forever at tick 1 (closed-loop control).
    pub fn roll_state(&mut self) {
        let bsz = self.batch;
        for (k, layer) in self.layers.iter().enumerate() {
            if let Layer::Lstm { hidden, .. } = *layer {
                let n = bsz * hidden;
                self.out[k].copy_within(n..2 * n, 0);
                self.cell[k].copy_within(n..2 * n, 0);
            }
        }
    }

    /// Zero the output gradient, before filling the rows a loss touches and
    /// calling [`Engine::backward_seq`] (which needs nothing else cleared).
    pub fn clear_output_grad(&mut self) {
        if let Some(d) = self.d_out.last_mut() {
            d.fill(0.0);
        }
    }

    /// Clear every gradient buffer (needed before [`Engine::backward_step`]).
    pub fn zero_grads(&mut self) {
        for v in self.d_out.iter_mut().chain(self.d_cell.iter_mut()) {
            v.fill(0.0);
        }
        self.dx0.fill(0.0);
    }
}
