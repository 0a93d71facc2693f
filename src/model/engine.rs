//! The hand-written RNNPB engine: forward and backward (BPTT) over contiguous
//! f32 buffers with the `gemm` crate, fused LSTM gates and preallocated
//! workspaces. It computes exactly what [`crate::model::rnnpb::Rnnpb`] does in
//! candle (tests check outputs and gradients against candle autograd and
//! finite differences), about ten times faster on a CPU.
//!
//! The rooms: `params.rs` (the flat parameters and the layer layout),
//! `kernels.rs` (matrix products and activations: every `unsafe` of the
//! engine; `kernels/bf16.rs` the bf16 products), `mixed.rs` (choosing bf16
//! or f32 per product, [`Precision`]), `workspace.rs` (the buffers),
//! `lstm.rs` (an LSTM tick), and here the [`Engine`] that runs the layers.

mod kernels;
mod lstm;
mod mixed;
mod params;
mod workspace;

pub(crate) use kernels::matmul;
pub use kernels::{sigmoid_fast, sigmoid_slice, tanh_fast, tanh_slice, Threads};
pub use mixed::{MixedWeights, Precision};
pub use params::{Params, TensorSlot};
pub use workspace::Workspace;

use kernels::{add_bias, col_sum_into, tanh_in_place};
use lstm::{lstm_cell_backward, lstm_cell_forward};
use mixed::{dy_w, dyt_x, x_wt, LayerMixed};
use params::Layer;

/// The hand-written network: forward and backward over a [`Workspace`].
#[derive(Debug, Clone)]
pub struct Engine {
    /// Weights.
    pub params: Params,
    /// Threads for the large products.
    pub threads: Threads,
}

impl Engine {
    /// An engine over `params`, using every core for the large products.
    pub fn new(params: Params) -> Self {
        Self {
            params,
            threads: Threads::All,
        }
    }

    /// A workspace for `batch` sequences of `steps` ticks.
    pub fn workspace(&self, batch: usize, steps: usize) -> Workspace {
        Workspace::new(&self.params, batch, steps)
    }

    /// Teacher-forced forward over the first `steps` ticks of every sequence
    /// (all of `ws.x0` that those ticks cover). Layer by layer, every tick at once
    /// where the layer allows it.
    pub fn forward_seq(&self, ws: &mut Workspace, steps: usize) {
        self.forward_seq_mixed(ws, steps, None);
    }

    /// [`Engine::forward_seq`] with the large products in bf16 where
    /// `mixed` holds the current weights packed ([`MixedWeights::pack`]);
    /// `None`: f32 throughout.
    pub fn forward_seq_mixed(
        &self,
        ws: &mut Workspace,
        steps: usize,
        mixed: Option<&MixedWeights>,
    ) {
        let rows = ws.batch * steps;
        for k in 0..ws.layers.len() {
            self.layer_forward_rows(ws, k, 0..rows, self.threads, mixed);
            if matches!(ws.layers[k], Layer::Lstm { .. }) {
                let w_hh_t = mixed.and_then(|w| w.w_hh_t(k));
                for t in 0..steps {
                    self.lstm_tick_forward(ws, k, t, w_hh_t);
                }
            }
        }
    }

    /// Forward of tick `t` alone (rows of tick `t` of `ws.x0`), carrying the
    /// LSTM state from tick `t - 1` of the same workspace. Used by closed-loop
    /// control and autoregressive rollouts.
    pub fn forward_step(&self, ws: &mut Workspace, t: usize) {
        let rows = t * ws.batch..(t + 1) * ws.batch;
        for k in 0..ws.layers.len() {
            self.layer_forward_rows(ws, k, rows.clone(), Threads::Single, None);
            if matches!(ws.layers[k], Layer::Lstm { .. }) {
                self.lstm_tick_forward(ws, k, t, None);
            }
        }
    }

    /// Backward of a [`Engine::forward_seq`] over `steps` ticks, from the
    /// output gradient in [`Workspace::d_output_mut`] (every row of the
    /// `steps` ticks must be set; see [`Workspace::clear_output_grad`]).
    /// Leaves the input gradient in `ws.dx0` and, when `grads` is given, adds
    /// the weight gradient to it (same layout as [`Params::data`]).
    pub fn backward_seq(&self, ws: &mut Workspace, steps: usize, grads: Option<&mut [f32]>) {
        self.backward_seq_mixed(ws, steps, grads, None);
    }

    /// [`Engine::backward_seq`] with the large products in bf16 where
    /// `mixed` holds the current weights packed (as in
    /// [`Engine::forward_seq_mixed`]).
    pub fn backward_seq_mixed(
        &self,
        ws: &mut Workspace,
        steps: usize,
        mut grads: Option<&mut [f32]>,
        mixed: Option<&MixedWeights>,
    ) {
        let rows = ws.batch * steps;
        for k in (0..ws.layers.len()).rev() {
            if matches!(ws.layers[k], Layer::Lstm { .. }) {
                ws.d_cell[k].fill(0.0);
                for t in (0..steps).rev() {
                    self.lstm_tick_backward(ws, k, t);
                }
            }
            // Every row of the layer below is written here first (its
            // recurrent part, for an LSTM below, is added afterwards), so
            // the input gradient is assigned, not accumulated.
            self.layer_backward_rows(
                ws,
                k,
                0..rows,
                self.threads,
                grads.as_deref_mut(),
                false,
                mixed,
            );
        }
    }

    /// Backward of tick `t` alone (after [`Engine::forward_step`] of ticks
    /// `0..=t` and backward of the ticks after `t`), input gradients only:
    /// from the output gradient of tick `t` to `ws.dx0` rows of tick `t`,
    /// carrying the LSTM gradients to tick `t - 1`. Needs
    /// [`Workspace::zero_grads`] before the last tick's backward.
    pub fn backward_step(&self, ws: &mut Workspace, t: usize) {
        let rows = t * ws.batch..(t + 1) * ws.batch;
        for k in (0..ws.layers.len()).rev() {
            if matches!(ws.layers[k], Layer::Lstm { .. }) {
                self.lstm_tick_backward(ws, k, t);
            }
            // An LSTM below already holds its recurrent part for these rows.
            self.layer_backward_rows(ws, k, rows.clone(), Threads::Single, None, true, None);
        }
    }

    /// The feed-forward part of layer `k` on `rows`: the whole dense layer,
    /// or an LSTM's input projection `x W_ih^T + b_ih + b_hh` into its gates.
    fn layer_forward_rows(
        &self,
        ws: &mut Workspace,
        k: usize,
        rows: std::ops::Range<usize>,
        threads: Threads,
        mixed: Option<&MixedWeights>,
    ) {
        let p = &self.params.data;
        let lm = LayerMixed::of(mixed, k, threads);
        let sc = &mut ws.scratch;
        let in_w = if k == 0 {
            ws.n_in
        } else {
            ws.layers[k - 1].n_out()
        };
        let (before, rest) = ws.out.split_at_mut(k);
        let input: &[f32] = if k == 0 { &ws.x0 } else { &before[k - 1] };
        let x = &input[rows.start * in_w..rows.end * in_w];
        let m = rows.len();
        match ws.layers[k] {
            Layer::Dense {
                n_in,
                n_out,
                w,
                b,
                tanh,
            } => {
                let y = &mut rest[0][rows.start * n_out..rows.end * n_out];
                x_wt(
                    &lm,
                    sc,
                    threads,
                    m,
                    n_in,
                    n_out,
                    x,
                    &p[w..w + n_in * n_out],
                    y,
                    false,
                );
                add_bias(y, &p[b..b + n_out]);
                if tanh {
                    tanh_in_place(y);
                }
            }
            Layer::Lstm {
                n_in,
                hidden,
                w_ih,
                b_ih,
                b_hh,
                ..
            } => {
                let g4 = 4 * hidden;
                let g = &mut ws.gates[k][rows.start * g4..rows.end * g4];
                x_wt(
                    &lm,
                    sc,
                    threads,
                    m,
                    n_in,
                    g4,
                    x,
                    &p[w_ih..w_ih + g4 * n_in],
                    g,
                    false,
                );
                add_bias(g, &p[b_ih..b_ih + g4]);
                add_bias(g, &p[b_hh..b_hh + g4]);
            }
        }
    }

    /// The recurrent part of LSTM layer `k` at tick `t` (with `W_hh^T` as
    /// `[hidden][4 hidden]` when given, for the register-blocked product).
    fn lstm_tick_forward(&self, ws: &mut Workspace, k: usize, t: usize, w_hh_t: Option<&[f32]>) {
        lstm_cell_forward(
            &ws.layers[k],
            &self.params.data,
            w_hh_t,
            ws.batch,
            t,
            &mut ws.gates[k],
            &mut ws.cell[k],
            &mut ws.tanh_cell[k],
            &mut ws.out[k],
        );
    }

    /// The recurrent backward of LSTM layer `k` at tick `t` (leaves the gate
    /// gradients in place of the gates).
    fn lstm_tick_backward(&self, ws: &mut Workspace, k: usize, t: usize) {
        lstm_cell_backward(
            &ws.layers[k],
            &self.params.data,
            ws.batch,
            t,
            &mut ws.gates[k],
            &ws.cell[k],
            &ws.tanh_cell[k],
            &mut ws.d_out[k],
            &mut ws.d_cell[k],
        );
    }

    /// The feed-forward backward of layer `k` on `rows`: for a dense layer
    /// through its tanh, for an LSTM from its gate gradients; the input
    /// gradient into the layer below (added when `accumulate`), and the
    /// weight gradient into `grads` when given.
    #[allow(clippy::too_many_arguments)]
    fn layer_backward_rows(
        &self,
        ws: &mut Workspace,
        k: usize,
        rows: std::ops::Range<usize>,
        threads: Threads,
        grads: Option<&mut [f32]>,
        accumulate: bool,
        mixed: Option<&MixedWeights>,
    ) {
        let p = &self.params.data;
        let lm = LayerMixed::of(mixed, k, threads);
        let sc = &mut ws.scratch;
        let bsz = ws.batch;
        let in_w = if k == 0 {
            ws.n_in
        } else {
            ws.layers[k - 1].n_out()
        };
        let m = rows.len();
        let (d_before, d_rest) = ws.d_out.split_at_mut(k);
        let d_in: &mut [f32] = if k == 0 {
            &mut ws.dx0
        } else {
            &mut d_before[k - 1]
        };
        let d_in = &mut d_in[rows.start * in_w..rows.end * in_w];
        let input: &[f32] = if k == 0 { &ws.x0 } else { &ws.out[k - 1] };
        let x = &input[rows.start * in_w..rows.end * in_w];
        match ws.layers[k] {
            Layer::Dense {
                n_in,
                n_out,
                w,
                b,
                tanh,
            } => {
                let dy = &mut d_rest[0][rows.start * n_out..rows.end * n_out];
                if tanh {
                    let y = &ws.out[k][rows.start * n_out..rows.end * n_out];
                    for (d, y) in dy.iter_mut().zip(y) {
                        *d *= 1.0 - y * y;
                    }
                }
                if let Some(g) = grads {
                    dyt_x(
                        &lm,
                        sc,
                        threads,
                        m,
                        n_in,
                        n_out,
                        dy,
                        x,
                        &mut g[w..w + n_in * n_out],
                    );
                    col_sum_into(dy, n_out, &mut g[b..b + n_out]);
                }
                dy_w(
                    &lm,
                    sc,
                    threads,
                    m,
                    n_in,
                    n_out,
                    dy,
                    &p[w..w + n_in * n_out],
                    d_in,
                    accumulate,
                );
            }
            Layer::Lstm {
                n_in,
                hidden,
                w_ih,
                w_hh,
                b_ih,
                b_hh,
            } => {
                let g4 = 4 * hidden;
                let dg = &ws.gates[k][rows.start * g4..rows.end * g4];
                if let Some(g) = grads {
                    dyt_x(
                        &lm,
                        sc,
                        threads,
                        m,
                        n_in,
                        g4,
                        dg,
                        x,
                        &mut g[w_ih..w_ih + g4 * n_in],
                    );
                    // dW_hh pairs the gate gradient of tick t with h of tick t - 1.
                    if m > bsz {
                        let h = &ws.out[k][rows.start * hidden..(rows.end - bsz) * hidden];
                        dyt_x(
                            &lm,
                            sc,
                            threads,
                            m - bsz,
                            hidden,
                            g4,
                            &dg[bsz * g4..],
                            h,
                            &mut g[w_hh..w_hh + g4 * hidden],
                        );
                    }
                    col_sum_into(dg, g4, &mut g[b_ih..b_ih + g4]);
                    col_sum_into(dg, g4, &mut g[b_hh..b_hh + g4]);
                }
                dy_w(
                    &lm,
                    sc,
                    threads,
                    m,
                    n_in,
                    g4,
                    dg,
                    &p[w_ih..w_ih + g4 * n_in],
                    d_in,
                    accumulate,
                );
            }
        }
    }
}

#[cfg(test)]
mod tests;
