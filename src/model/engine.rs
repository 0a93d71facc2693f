//! The hand-written RNNPB engine: forward and backward (BPTT) over contiguous
//! f32 buffers with the `gemm` crate, fused LSTM gates and preallocated
//! workspaces. It computes exactly what [`crate::model::rnnpb::Rnnpb`] does in
//! candle (tests check outputs and gradients against candle autograd and
//! finite differences), about ten times faster on a CPU.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::rnnpb::RnnpbConfig;

/// Where one named tensor sits in [`Params::data`].
#[derive(Debug, Clone, PartialEq)]
pub struct TensorSlot {
    /// Tensor name, as in [`RnnpbConfig::tensor_shapes`].
    pub name: String,
    /// Shape (row-major).
    pub shape: Vec<usize>,
    /// Offset of the first element.
    pub offset: usize,
    /// Number of elements.
    pub len: usize,
}

/// All weights of one RNNPB in one contiguous buffer (so an optimiser is one loop).
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    /// Network shape.
    pub config: RnnpbConfig,
    /// Every tensor, back to back, in [`RnnpbConfig::tensor_shapes`] order.
    pub data: Vec<f32>,
    /// Layout of `data`.
    pub slots: Vec<TensorSlot>,
}

impl Params {
    /// All-zero parameters of `config`'s shape.
    pub fn zeros(config: &RnnpbConfig) -> Self {
        let mut slots = Vec::new();
        let mut offset = 0;
        for (name, shape) in config.tensor_shapes() {
            let len = shape.iter().product();
            slots.push(TensorSlot {
                name,
                shape,
                offset,
                len,
            });
            offset += len;
        }
        Self {
            config: config.clone(),
            data: vec![0.0; offset],
            slots,
        }
    }

    /// PyTorch's default initialisation, seeded: linear weights and biases
    /// uniform in +-1/sqrt(fan_in); LSTM weights and both biases uniform in
    /// +-1/sqrt(hidden).
    pub fn init_pytorch(config: &RnnpbConfig, seed: u64) -> Self {
        let mut params = Self::zeros(config);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for slot in &params.slots {
            let bound = if slot.name.starts_with("lstm.") {
                // weight_hh is [4H, H]; every LSTM tensor's bound uses H.
                let four_h = slot.shape[0];
                1.0 / ((four_h / 4) as f32).sqrt()
            } else {
                // Linear: weight [out, in] and bias [out] share fan_in = in.
                let fan_in = Self::linear_fan_in(&params.slots, &slot.name);
                1.0 / (fan_in as f32).sqrt()
            };
            for v in &mut params.data[slot.offset..slot.offset + slot.len] {
                *v = rng.random_range(-bound..bound);
            }
        }
        params
    }

    fn linear_fan_in(slots: &[TensorSlot], name: &str) -> usize {
        let weight = name.replace(".bias", ".weight");
        slots
            .iter()
            .find(|s| s.name == weight)
            .map(|s| s.shape[1])
            .unwrap_or(1)
    }

    /// The slot of tensor `name`.
    pub fn slot(&self, name: &str) -> Option<&TensorSlot> {
        self.slots.iter().find(|s| s.name == name)
    }

    /// The values of tensor `name`.
    pub fn tensor(&self, name: &str) -> Option<&[f32]> {
        self.slot(name)
            .map(|s| &self.data[s.offset..s.offset + s.len])
    }

    /// The values of tensor `name`, mutable.
    pub fn tensor_mut(&mut self, name: &str) -> Option<&mut [f32]> {
        let (o, l) = self.slot(name).map(|s| (s.offset, s.len))?;
        Some(&mut self.data[o..o + l])
    }
}

/// Fast `tanh` for f32: Eigen's rational approximation (odd degree-13
/// numerator, even degree-6 denominator), clamped so it saturates exactly at
/// +-1. Branch-free so loops over it vectorise; max error about 1 ulp-scale
/// (checked against `f32::tanh` in the tests).
#[inline(always)]
pub fn tanh_fast(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    const A1: f32 = 4.893_524_6e-3;
    const A3: f32 = 6.372_619_3e-4;
    const A5: f32 = 1.485_722_4e-5;
    const A7: f32 = 5.122_297e-8;
    const A9: f32 = -8.604_672e-11;
    const A11: f32 = 2.000_188e-13;
    const A13: f32 = -2.760_768_5e-16;
    const B0: f32 = 4.893_525e-3;
    const B2: f32 = 2.268_434_6e-3;
    const B4: f32 = 1.185_347_1e-4;
    const B6: f32 = 1.198_258_4e-6;
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let mut p = A13;
    p = p * x2 + A11;
    p = p * x2 + A9;
    p = p * x2 + A7;
    p = p * x2 + A5;
    p = p * x2 + A3;
    p = p * x2 + A1;
    let p = p * x;
    let mut q = B6;
    q = q * x2 + B4;
    q = q * x2 + B2;
    q = q * x2 + B0;
    p / q
}

/// Logistic sigmoid through [`tanh_fast`]: `0.5 + 0.5 tanh(x / 2)`.
#[inline(always)]
pub fn sigmoid_fast(x: f32) -> f32 {
    0.5 + 0.5 * tanh_fast(0.5 * x)
}

/// What one layer is, and where its tensors sit in [`Params::data`].
#[derive(Debug, Clone)]
enum Layer {
    /// `y = x W^T + b`, then tanh if `tanh`.
    Dense {
        n_in: usize,
        n_out: usize,
        w: usize,
        b: usize,
        tanh: bool,
    },
    /// One LSTM layer (gates i, f, g, o).
    Lstm {
        n_in: usize,
        hidden: usize,
        w_ih: usize,
        w_hh: usize,
        b_ih: usize,
        b_hh: usize,
    },
}

impl Layer {
    fn n_out(&self) -> usize {
        match self {
            Layer::Dense { n_out, .. } => *n_out,
            Layer::Lstm { hidden, .. } => *hidden,
        }
    }
}

fn layers_of(params: &Params) -> Vec<Layer> {
    let cfg = &params.config;
    let off = |name: String| params.slot(&name).map(|s| s.offset).unwrap_or(usize::MAX);
    let mut layers = Vec::new();
    let mut width = cfg.n_in();
    for (i, &w) in cfg.pre.iter().enumerate() {
        layers.push(Layer::Dense {
            n_in: width,
            n_out: w,
            w: off(format!("pre.{i}.weight")),
            b: off(format!("pre.{i}.bias")),
            tanh: true,
        });
        width = w;
    }
    for (j, &h) in cfg.lstm.iter().enumerate() {
        layers.push(Layer::Lstm {
            n_in: width,
            hidden: h,
            w_ih: off(format!("lstm.{j}.weight_ih_l0")),
            w_hh: off(format!("lstm.{j}.weight_hh_l0")),
            b_ih: off(format!("lstm.{j}.bias_ih_l0")),
            b_hh: off(format!("lstm.{j}.bias_hh_l0")),
        });
        width = h;
    }
    let n_post = cfg.post.len();
    for i in 0..=n_post {
        let w = if i < n_post { cfg.post[i] } else { cfg.n_x() };
        layers.push(Layer::Dense {
            n_in: width,
            n_out: w,
            w: off(format!("post.{i}.weight")),
            b: off(format!("post.{i}.bias")),
            tanh: i < n_post,
        });
        width = w;
    }
    layers
}

/// Threads for the large matrix products.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Threads {
    /// One thread (the caller's).
    Single,
    /// Every core (rayon's global pool).
    All,
}

/// `dst[m, n] (+)= a[m, k] * b[k, n]` with explicit row and column strides.
#[allow(clippy::too_many_arguments)]
#[inline]
fn matmul(
    threads: Threads,
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    dst_rs: usize,
    accumulate: bool,
    a: &[f32],
    a_rs: usize,
    a_cs: usize,
    b: &[f32],
    b_rs: usize,
    b_cs: usize,
) {
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            for r in 0..m {
                dst[r * dst_rs..r * dst_rs + n].fill(0.0);
            }
        }
        return;
    }
    // The bounds the raw call relies on, checked once here.
    assert!((m - 1) * dst_rs + n <= dst.len(), "matmul: dst too small");
    assert!(
        (m - 1) * a_rs + (k - 1) * a_cs < a.len(),
        "matmul: a too small"
    );
    assert!(
        (k - 1) * b_rs + (n - 1) * b_cs < b.len(),
        "matmul: b too small"
    );
    let parallelism = match threads {
        Threads::All if m * n * k >= 1 << 17 => gemm::Parallelism::Rayon(0),
        _ => gemm::Parallelism::None,
    };
    // SAFETY: the asserts above keep every index the kernel touches inside
    // the three slices; `dst` is borrowed mutably and does not alias `a`/`b`.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            dst_rs as isize,
            accumulate,
            a.as_ptr(),
            a_cs as isize,
            a_rs as isize,
            b.as_ptr(),
            b_cs as isize,
            b_rs as isize,
            1.0f32,
            1.0f32,
            false,
            false,
            false,
            parallelism,
        );
    }
}

/// Row counts up to this use the hand-written small-batch kernels below
/// (dot products and row updates over `W` as stored): `gemm` packs both
/// operands on every call, which costs as much as the product itself when a
/// few rows (one control tick, one LSTM step) meet a large weight matrix.
const SMALL_M: usize = 16;

/// `y[r, o] (+)= x[r, :] . W[o, :]` for the few rows of `x`.
#[inline(always)]
fn small_x_wt_body(
    m: usize,
    n_in: usize,
    n_out: usize,
    x: &[f32],
    w: &[f32],
    y: &mut [f32],
    acc: bool,
) {
    for r in 0..m {
        let xr = &x[r * n_in..(r + 1) * n_in];
        let yr = &mut y[r * n_out..(r + 1) * n_out];
        for (o, yo) in yr.iter_mut().enumerate() {
            let wo = &w[o * n_in..(o + 1) * n_in];
            let mut lanes = [0.0f32; 16];
            let mut xc = xr.chunks_exact(16);
            let mut wc = wo.chunks_exact(16);
            for (xa, wa) in (&mut xc).zip(&mut wc) {
                for l in 0..16 {
                    lanes[l] += xa[l] * wa[l];
                }
            }
            let mut sum: f32 = lanes.iter().sum();
            for (a, b) in xc.remainder().iter().zip(wc.remainder()) {
                sum += a * b;
            }
            *yo = if acc { *yo + sum } else { sum };
        }
    }
}

/// `dx[r, :] (+)= sum_o dy[r, o] W[o, :]` for the few rows of `dy`.
#[inline(always)]
fn small_dy_w_body(
    m: usize,
    n_in: usize,
    n_out: usize,
    dy: &[f32],
    w: &[f32],
    dx: &mut [f32],
    acc: bool,
) {
    for r in 0..m {
        let dxr = &mut dx[r * n_in..(r + 1) * n_in];
        if !acc {
            dxr.fill(0.0);
        }
        for (o, &g) in dy[r * n_out..(r + 1) * n_out].iter().enumerate() {
            if g == 0.0 {
                continue;
            }
            for (d, wv) in dxr.iter_mut().zip(&w[o * n_in..(o + 1) * n_in]) {
                *d += g * wv;
            }
        }
    }
}

/// Define `$name` to run `$body` compiled for the widest vector unit the CPU
/// has (AVX-512, AVX2 + FMA, or the baseline), chosen at run time. `$body`
/// must be `#[inline(always)]` so each copy is compiled with its features.
macro_rules! multiversion {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) => $body:ident) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                fn wide($($arg: $ty),*) {
                    $body($($arg),*)
                }
                #[target_feature(enable = "avx2,fma")]
                fn mid($($arg: $ty),*) {
                    $body($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU has AVX-512F (checked just above).
                    return unsafe { wide($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: the CPU has AVX2 and FMA (checked just above).
                    return unsafe { mid($($arg),*) };
                }
            }
            $body($($arg),*)
        }
    };
}

multiversion!(
    #[allow(clippy::too_many_arguments)]
    fn small_x_wt(m: usize, n_in: usize, n_out: usize, x: &[f32], w: &[f32], y: &mut [f32], acc: bool) => small_x_wt_body
);
multiversion!(
    #[allow(clippy::too_many_arguments)]
    fn small_dy_w(m: usize, n_in: usize, n_out: usize, dy: &[f32], w: &[f32], dx: &mut [f32], acc: bool) => small_dy_w_body
);

/// `y[m, out] (+)= x[m, in] W^T` for a row-major `W[out, in]`.
#[allow(clippy::too_many_arguments)]
#[inline]
fn x_wt(
    threads: Threads,
    m: usize,
    n_in: usize,
    n_out: usize,
    x: &[f32],
    w: &[f32],
    y: &mut [f32],
    acc: bool,
) {
    if m <= SMALL_M {
        return small_x_wt(m, n_in, n_out, x, w, y, acc);
    }
    matmul(
        threads, m, n_out, n_in, y, n_out, acc, x, n_in, 1, w, 1, n_in,
    );
}

/// `dx[m, in] (+)= dy[m, out] W` for a row-major `W[out, in]`.
#[allow(clippy::too_many_arguments)]
#[inline]
fn dy_w(
    threads: Threads,
    m: usize,
    n_in: usize,
    n_out: usize,
    dy: &[f32],
    w: &[f32],
    dx: &mut [f32],
    acc: bool,
) {
    if m <= SMALL_M {
        return small_dy_w(m, n_in, n_out, dy, w, dx, acc);
    }
    matmul(
        threads, m, n_in, n_out, dx, n_in, acc, dy, n_out, 1, w, n_in, 1,
    );
}

/// `dW[out, in] += dy[m, out]^T x[m, in]`.
#[allow(clippy::too_many_arguments)]
#[inline]
fn dyt_x(
    threads: Threads,
    m: usize,
    n_in: usize,
    n_out: usize,
    dy: &[f32],
    x: &[f32],
    dw: &mut [f32],
) {
    matmul(
        threads, n_out, n_in, m, dw, n_in, true, dy, 1, n_out, x, n_in, 1,
    );
}

fn add_bias(y: &mut [f32], b: &[f32]) {
    for row in y.chunks_exact_mut(b.len()) {
        for (v, bi) in row.iter_mut().zip(b) {
            *v += bi;
        }
    }
}

fn col_sum_into(dy: &[f32], width: usize, db: &mut [f32]) {
    for row in dy.chunks_exact(width) {
        for (d, v) in db.iter_mut().zip(row) {
            *d += v;
        }
    }
}

#[inline(always)]
fn tanh_body(v: &mut [f32]) {
    for x in v {
        *x = tanh_fast(*x);
    }
}

#[inline(always)]
fn sigmoid_body(v: &mut [f32]) {
    for x in v {
        *x = sigmoid_fast(*x);
    }
}

multiversion!(
    /// [`tanh_fast`] over a slice, vectorised for this CPU.
    pub fn tanh_slice(v: &mut [f32]) => tanh_body
);
multiversion!(
    /// [`sigmoid_fast`] over a slice, vectorised for this CPU.
    pub fn sigmoid_slice(v: &mut [f32]) => sigmoid_body
);

fn tanh_in_place(v: &mut [f32]) {
    tanh_slice(v);
}

/// Preallocated buffers for one batch shape: `batch` sequences of up to
/// `steps` ticks, rows time-major (`row = t * batch + b`).
#[derive(Debug, Clone)]
pub struct Workspace {
    batch: usize,
    steps: usize,
    layers: Vec<Layer>,
    /// Network input rows `(z_t, p)`, `[rows, N_in]`. Fill before a forward pass.
    pub x0: Vec<f32>,
    out: Vec<Vec<f32>>,
    gates: Vec<Vec<f32>>,
    cell: Vec<Vec<f32>>,
    tanh_cell: Vec<Vec<f32>>,
    d_out: Vec<Vec<f32>>,
    d_cell: Vec<Vec<f32>>,
    /// Gradient of the loss with respect to `x0`, `[rows, N_in]`, after a backward pass.
    pub dx0: Vec<f32>,
    n_in: usize,
    n_x: usize,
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
        let rows = ws.batch * steps;
        for k in 0..ws.layers.len() {
            self.layer_forward_rows(ws, k, 0..rows, self.threads);
            if matches!(ws.layers[k], Layer::Lstm { .. }) {
                for t in 0..steps {
                    self.lstm_tick_forward(ws, k, t);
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
            self.layer_forward_rows(ws, k, rows.clone(), Threads::Single);
            if matches!(ws.layers[k], Layer::Lstm { .. }) {
                self.lstm_tick_forward(ws, k, t);
            }
        }
    }

    /// Backward of a [`Engine::forward_seq`] over `steps` ticks, from the
    /// output gradient in [`Workspace::d_output_mut`] (every row of the
    /// `steps` ticks must be set; see [`Workspace::clear_output_grad`]).
    /// Leaves the input gradient in `ws.dx0` and, when `grads` is given, adds
    /// the weight gradient to it (same layout as [`Params::data`]).
    pub fn backward_seq(&self, ws: &mut Workspace, steps: usize, mut grads: Option<&mut [f32]>) {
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
            self.layer_backward_rows(ws, k, 0..rows, self.threads, grads.as_deref_mut(), false);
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
            self.layer_backward_rows(ws, k, rows.clone(), Threads::Single, None, true);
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
    ) {
        let p = &self.params.data;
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

    /// The recurrent part of LSTM layer `k` at tick `t`.
    fn lstm_tick_forward(&self, ws: &mut Workspace, k: usize, t: usize) {
        lstm_cell_forward(
            &ws.layers[k],
            &self.params.data,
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
    fn layer_backward_rows(
        &self,
        ws: &mut Workspace,
        k: usize,
        rows: std::ops::Range<usize>,
        threads: Threads,
        grads: Option<&mut [f32]>,
        accumulate: bool,
    ) {
        let p = &self.params.data;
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
                    dyt_x(threads, m, n_in, n_out, dy, x, &mut g[w..w + n_in * n_out]);
                    col_sum_into(dy, n_out, &mut g[b..b + n_out]);
                }
                dy_w(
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
                    dyt_x(threads, m, n_in, g4, dg, x, &mut g[w_ih..w_ih + g4 * n_in]);
                    // dW_hh pairs the gate gradient of tick t with h of tick t - 1.
                    if m > bsz {
                        let h = &ws.out[k][rows.start * hidden..(rows.end - bsz) * hidden];
                        dyt_x(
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

/// One LSTM tick for every sequence of the batch. On entry `gates` rows of
/// tick `t` hold `x W_ih^T + b_ih + b_hh`; on exit they hold the activated
/// gates (i, f, g, o), and `cell`, `tanh_cell`, `h` rows of tick `t` are set.
#[allow(clippy::too_many_arguments)]
fn lstm_cell_forward(
    layer: &Layer,
    p: &[f32],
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
fn lstm_cell_backward(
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

#[cfg(test)]
mod tests;
