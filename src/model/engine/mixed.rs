//! The mixed-precision option of the engine's large products: bf16 operands
//! with f32 accumulation (`kernels/bf16.rs`), weights packed once per
//! training step, activations and gradients per product. f32 master
//! weights, gradient buffers and Adam stay as they are.

use super::kernels::{self, PackedA, PackedB, Threads};
use super::params::{layers_of, Layer, Params};

/// Arithmetic of the training products.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// f32 throughout (the reference).
    #[default]
    F32,
    /// The large products (every tick at once) with bf16 operands and f32
    /// accumulation, where the CPU has AVX-512 BF16; f32 elsewhere.
    Bf16,
}

impl std::str::FromStr for Precision {
    type Err = String;
    /// `f32` or `bf16`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "f32" => Ok(Self::F32),
            "bf16" => Ok(Self::Bf16),
            _ => Err(format!("unknown precision {s:?} (f32 or bf16)")),
        }
    }
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::F32 => "f32",
            Self::Bf16 => "bf16",
        })
    }
}

impl Precision {
    /// Whether this CPU runs [`Precision::Bf16`]'s products (else they are f32).
    pub fn bf16_available() -> bool {
        kernels::bf16_available()
    }
}

/// Products with fewer output columns or rows than this stay f32: the
/// packing costs more than the bf16 product saves (measured: a 7- or
/// 9-column product ran at 0.5-0.9x `gemm`'s f32).
const MIN_SIDE: usize = 32;

/// The weights packed once per training step: every LSTM's `W_hh^T` in f32
/// (for the register-blocked recurrent product, either precision) and, for
/// [`Precision::Bf16`], every layer's weight matrix in bf16 for the forward
/// `x W^T` and for the input gradient `dy W`. Valid for the weights it was
/// packed from; repack after every update.
#[derive(Debug, Clone, Default)]
pub struct MixedWeights {
    fwd: Vec<Option<PackedB>>,
    bwd: Vec<Option<PackedB>>,
    /// Every LSTM layer's `W_hh^T`, `[hidden][4 hidden]` f32 (either precision).
    hh_t: Vec<Vec<f32>>,
    /// Whether the products run in bf16 (packed for it, and the CPU has it).
    bf16: bool,
}

impl MixedWeights {
    /// Pack `params`'s weights (reusing the buffers): every LSTM's `W_hh^T`
    /// in f32, and with `bf16` the bf16 copies (none where the CPU lacks
    /// AVX-512 BF16, so every product stays f32).
    pub fn pack(&mut self, params: &Params, bf16: bool) {
        let layers = layers_of(params);
        self.fwd.resize(layers.len(), None);
        self.bwd.resize(layers.len(), None);
        self.hh_t.resize(layers.len(), Vec::new());
        let ok = bf16 && kernels::bf16_available();
        self.bf16 = ok;
        for (k, layer) in layers.iter().enumerate() {
            self.hh_t[k].clear();
            if let Layer::Lstm { hidden, w_hh, .. } = *layer {
                let g4 = 4 * hidden;
                let w = &params.data[w_hh..w_hh + g4 * hidden];
                self.hh_t[k].resize(g4 * hidden, 0.0);
                for (o, row) in w.chunks_exact(hidden).enumerate() {
                    for (i, &v) in row.iter().enumerate() {
                        self.hh_t[k][i * g4 + o] = v;
                    }
                }
            }
            let (n_in, n_out, w) = match *layer {
                Layer::Dense { n_in, n_out, w, .. } => (n_in, n_out, w),
                Layer::Lstm {
                    n_in, hidden, w_ih, ..
                } => (n_in, 4 * hidden, w_ih),
            };
            let wm = &params.data[w..w + n_in * n_out];
            // Forward B[i, o] = W[o, i]; input gradient B[o, i] = W[o, i].
            repack(&mut self.fwd[k], ok && n_out >= MIN_SIDE, |b| {
                b.pack(n_in, n_out, wm, 1, n_in)
            });
            repack(&mut self.bwd[k], ok && n_in >= MIN_SIDE, |b| {
                b.pack(n_out, n_in, wm, n_in, 1)
            });
        }
    }

    /// LSTM layer `k`'s `W_hh^T` (`[hidden][4 hidden]`), if packed.
    pub(super) fn w_hh_t(&self, k: usize) -> Option<&[f32]> {
        self.hh_t
            .get(k)
            .filter(|v| !v.is_empty())
            .map(Vec::as_slice)
    }
}

fn repack(slot: &mut Option<PackedB>, want: bool, pack: impl FnOnce(&mut PackedB)) {
    if want {
        pack(slot.get_or_insert_with(PackedB::default));
    } else {
        *slot = None;
    }
}

/// Per-workspace buffers of the bf16 products' activation operands.
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    a: PackedA,
    b: PackedB,
}

/// The weights packed for layer `k`'s products, when `mixed` is on and the
/// product is large enough.
pub(super) struct LayerMixed<'a> {
    fwd: Option<&'a PackedB>,
    bwd: Option<&'a PackedB>,
    on: bool,
}

impl<'a> LayerMixed<'a> {
    /// Layer `k`'s packs from `mixed` (off: every product f32). Only
    /// single-threaded products use them (the bf16 kernel runs on one core).
    pub(super) fn of(mixed: Option<&'a MixedWeights>, k: usize, threads: Threads) -> Self {
        match mixed {
            Some(w) if w.bf16 && threads == Threads::Single => Self {
                fwd: w.fwd.get(k).and_then(Option::as_ref),
                bwd: w.bwd.get(k).and_then(Option::as_ref),
                on: true,
            },
            _ => Self {
                fwd: None,
                bwd: None,
                on: false,
            },
        }
    }
}

/// `y[m, out] (+)= x[m, in] W^T`, bf16 where layer `lm` allows it.
#[allow(clippy::too_many_arguments)]
pub(super) fn x_wt(
    lm: &LayerMixed,
    sc: &mut Scratch,
    threads: Threads,
    m: usize,
    n_in: usize,
    n_out: usize,
    x: &[f32],
    w: &[f32],
    y: &mut [f32],
    acc: bool,
) {
    match lm.fwd {
        Some(b) if m >= MIN_SIDE && b.shape() == (n_in, n_out) => {
            sc.a.pack(m, n_in, x, n_in, 1);
            kernels::matmul_bf16(&sc.a, b, y, n_out, acc);
        }
        _ => kernels::x_wt(threads, m, n_in, n_out, x, w, y, acc),
    }
}

/// `dx[m, in] (+)= dy[m, out] W`, bf16 where layer `lm` allows it.
#[allow(clippy::too_many_arguments)]
pub(super) fn dy_w(
    lm: &LayerMixed,
    sc: &mut Scratch,
    threads: Threads,
    m: usize,
    n_in: usize,
    n_out: usize,
    dy: &[f32],
    w: &[f32],
    dx: &mut [f32],
    acc: bool,
) {
    match lm.bwd {
        Some(b) if m >= MIN_SIDE && b.shape() == (n_out, n_in) => {
            sc.a.pack(m, n_out, dy, n_out, 1);
            kernels::matmul_bf16(&sc.a, b, dx, n_in, acc);
        }
        _ => kernels::dy_w(threads, m, n_in, n_out, dy, w, dx, acc),
    }
}

/// `dW[out, in] += dy[m, out]^T x[m, in]`, bf16 when layer `lm` is on and
/// the product is large enough (both operands packed here).
#[allow(clippy::too_many_arguments)]
pub(super) fn dyt_x(
    lm: &LayerMixed,
    sc: &mut Scratch,
    threads: Threads,
    m: usize,
    n_in: usize,
    n_out: usize,
    dy: &[f32],
    x: &[f32],
    dw: &mut [f32],
) {
    // `lm.on` only where the CPU has AVX-512 BF16 (`MixedWeights::pack`).
    if lm.on && n_in >= MIN_SIDE && n_out > 16 && m > 0 {
        sc.a.pack(n_out, m, dy, 1, n_out);
        sc.b.pack(m, n_in, x, n_in, 1);
        kernels::matmul_bf16(&sc.a, &sc.b, dw, n_in, true);
    } else {
        kernels::dyt_x(threads, m, n_in, n_out, dy, x, dw);
    }
}
