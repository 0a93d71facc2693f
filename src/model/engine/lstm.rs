//! One LSTM tick forward and backward for every sequence of a batch, with
//! fused gates (i, f, g, o, as candle and PyTorch order them).

use super::kernels::{dy_w, gemm_rows, sigmoid_slice, tanh_slice, x_wt, Threads};
use super::params::Layer;

/// One LSTM tick for every sequence of the batch. On entry `gates` rows of
/// tick `t` hold `x W_ih^T + b_ih + b_hh`; on exit they hold the activated
/// gates (i, f, g, o), and `cell`, `tanh_cell`, `h` rows of tick `t` are set.
#[allow(clippy::too_many_arguments)]
pub(super) fn lstm_cell_forward(
    layer: &Layer,
    p: &[f32],
    w_hh_t: Option<&[f32]>,
    bsz: usize,
    t: usize,
    gates: &mut [f32],
    cell: &mut [f32],
    tanh_cell: &mut [f32],
    h: &mut [f32],
) {
    let Layer::Lstm { hidden, w_hh, .. } = *layer else {
        return;
    };
    let g4 = 4 * hidden;
    let g = &mut gates[t * bsz * g4..(t + 1) * bsz * g4];
    let (h_prev, h_cur) = h.split_at_mut(t * bsz * hidden);
    if t > 0 {
        let h_prev = &h_prev[(t - 1) * bsz * hidden..];
        let done = w_hh_t.is_some_and(|wt| gemm_rows(bsz, hidden, g4, h_prev, wt, g, true));
        if !done {
            x_wt(
                Threads::Single,
                bsz,
                hidden,
                g4,
                h_prev,
                &p[w_hh..w_hh + g4 * hidden],
                g,
                true,
            );
        }
    }
    let (c_prev, c_cur) = cell.split_at_mut(t * bsz * hidden);
    for b in 0..bsz {
        let gr = &mut g[b * g4..(b + 1) * g4];
        let (gi, rest) = gr.split_at_mut(hidden);
        let (gf, rest) = rest.split_at_mut(hidden);
        let (gg, go) = rest.split_at_mut(hidden);
        sigmoid_slice(gi);
        sigmoid_slice(gf);
        tanh_slice(gg);
        sigmoid_slice(go);
        let c_row = &mut c_cur[b * hidden..(b + 1) * hidden];
        if t > 0 {
            let cp = &c_prev[((t - 1) * bsz + b) * hidden..((t - 1) * bsz + b + 1) * hidden];
            for u in 0..hidden {
                c_row[u] = gf[u] * cp[u] + gi[u] * gg[u];
            }
        } else {
            for u in 0..hidden {
                c_row[u] = gi[u] * gg[u];
            }
        }
        let row = t * bsz + b;
        let tc = &mut tanh_cell[row * hidden..(row + 1) * hidden];
        tc.copy_from_slice(c_row);
        tanh_slice(tc);
        let hr = &mut h_cur[b * hidden..(b + 1) * hidden];
        for u in 0..hidden {
            hr[u] = go[u] * tc[u];
        }
    }
}

/// Backward of one LSTM tick for every sequence. On entry `d_h` rows of tick
/// `t` hold the full gradient w.r.t. `h_t` (from above and from tick `t + 1`),
/// `d_cell` the gradient w.r.t. `c_t` carried from tick `t + 1` (`[batch, H]`).
/// On exit `gates` rows of tick `t` hold the pre-activation gate gradients,
/// `d_cell` holds the gradient w.r.t. `c_{t-1}`, and `d_h` rows of tick
/// `t - 1` have the recurrent contribution `dG_t W_hh` added.
#[allow(clippy::too_many_arguments)]
pub(super) fn lstm_cell_backward(
    layer: &Layer,
    p: &[f32],
    bsz: usize,
    t: usize,
    gates: &mut [f32],
    cell: &[f32],
    tanh_cell: &[f32],
    d_h: &mut [f32],
    d_cell: &mut [f32],
) {
    let Layer::Lstm { hidden, w_hh, .. } = *layer else {
        return;
    };
    let g4 = 4 * hidden;
    let g = &mut gates[t * bsz * g4..(t + 1) * bsz * g4];
    for b in 0..bsz {
        let row = t * bsz + b;
        let gr = &mut g[b * g4..(b + 1) * g4];
        let (gi, rest) = gr.split_at_mut(hidden);
        let (gf, rest) = rest.split_at_mut(hidden);
        let (gg, go) = rest.split_at_mut(hidden);
        let tc = &tanh_cell[row * hidden..(row + 1) * hidden];
        let dh = &d_h[row * hidden..(row + 1) * hidden];
        let dc = &mut d_cell[b * hidden..(b + 1) * hidden];
        for u in 0..hidden {
            let (i, f, gv, o) = (gi[u], gf[u], gg[u], go[u]);
            let c_prev = if t > 0 {
                cell[(row - bsz) * hidden + u]
            } else {
                0.0
            };
            let dct = dc[u] + dh[u] * o * (1.0 - tc[u] * tc[u]);
            let d_o = dh[u] * tc[u];
            gi[u] = dct * gv * i * (1.0 - i);
            gf[u] = dct * c_prev * f * (1.0 - f);
            gg[u] = dct * i * (1.0 - gv * gv);
            go[u] = d_o * o * (1.0 - o);
            dc[u] = dct * f;
        }
    }
    if t > 0 {
        let (d_prev, _) = d_h.split_at_mut(t * bsz * hidden);
        let d_prev = &mut d_prev[(t - 1) * bsz * hidden..];
        dy_w(
            Threads::Single,
            bsz,
            hidden,
            g4,
            g,
            &p[w_hh..w_hh + g4 * hidden],
            d_prev,
            true,
        );
    }
}
