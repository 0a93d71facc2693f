//! The engine's numeric kernels: matrix products through the RNNPB engine's
//! `gemm` wrapper (where the `unsafe` is), and safe loops for im2col /
//! col2im of the 3x3 stride-2 padding-1 geometry, batch norm, ReLU and
//! sigmoid.
//!
//! Activations are laid out channel-major, `[C, B, S, S]` ("CBP"): one
//! convolution over a whole batch is then one product, and every batch-norm
//! channel is one contiguous row.

mod nt;

use crate::model::engine::matmul;
pub use crate::model::engine::Threads;

/// `y[m, n] (+)= a[m, k] b[k, n]`, all row-major and dense.
#[allow(clippy::too_many_arguments)]
pub(super) fn mm(
    t: Threads,
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    b: &[f32],
    y: &mut [f32],
    acc: bool,
) {
    matmul(t, m, n, k, y, n, acc, a, k, 1, b, n, 1);
}

/// `y[m, n] (+)= a[k, m]^T b[k, n]`.
#[allow(clippy::too_many_arguments)]
pub(super) fn mm_tn(
    t: Threads,
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    b: &[f32],
    y: &mut [f32],
    acc: bool,
) {
    matmul(t, m, n, k, y, n, acc, a, 1, m, b, n, 1);
}

/// `y[m, n] (+)= a[m, k] b[n, k]^T`.
#[allow(clippy::too_many_arguments)]
pub(super) fn mm_nt(
    t: Threads,
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    b: &[f32],
    y: &mut [f32],
    acc: bool,
) {
    if k >= LONG_K && m * n <= SMALL_OUT {
        // A weight gradient: a small output summed over every position of
        // the batch, as dot products (`nt.rs`: 4-7x `gemm` on these
        // shapes); with two cores each takes half of `k`, and the halves
        // are added.
        if !acc {
            y[..m * n].fill(0.0);
        }
        if t == Threads::All && cores() >= 2 {
            let half = k / 2;
            let mut part = vec![0.0f32; m * n];
            rayon::join(
                || nt::dots_nt(m, n, k - half, &a[half..], k, &b[half..], k, &mut part),
                || nt::dots_nt(m, n, half, a, k, b, k, y),
            );
            y[..m * n].iter_mut().zip(&part).for_each(|(d, p)| *d += p);
        } else {
            nt::dots_nt(m, n, k, a, k, b, k, y);
        }
        return;
    }
    matmul(t, m, n, k, y, n, acc, a, k, 1, b, 1, k);
}

/// [`mm_nt`] runs as dot products from this `k` (below it, and on larger
/// outputs, `gemm` is as fast)...
const LONG_K: usize = 4096;
/// ... where the output has at most this many elements.
const SMALL_OUT: usize = 1 << 18;

/// im2col of the 3x3 stride-2 padding-1 geometry: `x [c, b, s, s]` ->
/// `col [c * 9, b * (s/2)^2]`, `col[(ci*9 + ky*3 + kx), (bi, oy, ox)] =
/// x[ci, bi, 2 oy - 1 + ky, 2 ox - 1 + kx]` (0 outside the image).
pub(super) fn im2col(threads: Threads, x: &[f32], c: usize, b: usize, s: usize, col: &mut [f32]) {
    let so = s / 2;
    let n = b * so * so;
    assert!(x.len() >= c * b * s * s && col.len() >= c * 9 * n);
    let cs = Shared::new(col);
    par_channels(threads, c, c * 9 * n, &|lo, hi| {
        im2col_channels(x, lo, hi, b, s, cs.rows(lo * 9 * n, (hi - lo) * 9 * n));
    });
}

/// [`im2col`] of channels `lo..hi` into their rows `col`. Each source row
/// is split once into its even and odd columns; the three `kx` taps are then
/// plain copies (`kx = 1`: even, `kx = 2`: odd, `kx = 0`: odd shifted by one).
fn im2col_channels(x: &[f32], lo: usize, hi: usize, b: usize, s: usize, col: &mut [f32]) {
    let so = s / 2;
    let n = b * so * so;
    let (mut even, mut odd) = (vec![0.0f32; so], vec![0.0f32; so]);
    for ci in lo..hi {
        for bi in 0..b {
            let img = &x[(ci * b + bi) * s * s..][..s * s];
            for oy in 0..so {
                for ky in 0..3 {
                    let base = ((ci - lo) * 9 + ky * 3) * n + (bi * so + oy) * so;
                    let iy = (2 * oy + ky) as isize - 1;
                    if iy < 0 || iy >= s as isize {
                        for kx in 0..3 {
                            col[base + kx * n..][..so].fill(0.0);
                        }
                        continue;
                    }
                    let src = &img[iy as usize * s..][..s];
                    for ((e, o), pair) in
                        even.iter_mut().zip(odd.iter_mut()).zip(src.chunks_exact(2))
                    {
                        *e = pair[0];
                        *o = pair[1];
                    }
                    let d0 = &mut col[base..][..so];
                    d0[0] = 0.0;
                    d0[1..].copy_from_slice(&odd[..so - 1]);
                    col[base + n..][..so].copy_from_slice(&even);
                    col[base + 2 * n..][..so].copy_from_slice(&odd);
                }
            }
        }
    }
}

/// col2im, the adjoint of [`im2col`]: `x [c, b, s, s] += scatter(col)`.
pub(super) fn col2im(threads: Threads, col: &[f32], c: usize, b: usize, s: usize, x: &mut [f32]) {
    let so = s / 2;
    let n = b * so * so;
    assert!(x.len() >= c * b * s * s && col.len() >= c * 9 * n);
    let xs = Shared::new(x);
    par_channels(threads, c, c * 9 * n, &|lo, hi| {
        col2im_channels(
            col,
            lo,
            hi,
            b,
            s,
            xs.rows(lo * b * s * s, (hi - lo) * b * s * s),
        );
    });
}

/// [`col2im`] of channels `lo..hi` (rows of the whole `col`) into their
/// planes `x` (those channels only): per image row,
/// the three `kx` taps add into its even and odd columns.
fn col2im_channels(col: &[f32], lo: usize, hi: usize, b: usize, s: usize, x: &mut [f32]) {
    let so = s / 2;
    let n = b * so * so;
    for ci in lo..hi {
        for bi in 0..b {
            let img = &mut x[((ci - lo) * b + bi) * s * s..][..s * s];
            for oy in 0..so {
                for ky in 0..3 {
                    let iy = (2 * oy + ky) as isize - 1;
                    if iy < 0 || iy >= s as isize {
                        continue;
                    }
                    let base = (ci * 9 + ky * 3) * n + (bi * so + oy) * so;
                    let (r0, r1, r2) = (
                        &col[base..][..so],
                        &col[base + n..][..so],
                        &col[base + 2 * n..][..so],
                    );
                    let dst = &mut img[iy as usize * s..][..s];
                    // dst[2j] += r1[j]; dst[2j + 1] += r2[j] + r0[j + 1].
                    for (j, pair) in dst.chunks_exact_mut(2).enumerate().take(so - 1) {
                        pair[0] += r1[j];
                        pair[1] += r2[j] + r0[j + 1];
                    }
                    dst[s - 2] += r1[so - 1];
                    dst[s - 1] += r2[so - 1];
                }
            }
        }
    }
}

/// `y[r, :] += bias[r]` for the rows of a `[bias.len(), len]` matrix.
pub(super) fn add_row_bias(y: &mut [f32], bias: &[f32]) {
    let len = y.len() / bias.len();
    for (row, b) in y.chunks_exact_mut(len).zip(bias) {
        row.iter_mut().for_each(|v| *v += b);
    }
}

/// `db[r] += sum(dy[r, :])`.
pub(super) fn row_sums_into(dy: &[f32], db: &mut [f32]) {
    let len = dy.len() / db.len();
    for (row, d) in dy.chunks_exact(len).zip(db.iter_mut()) {
        *d += row.iter().sum::<f32>();
    }
}

/// Sum of `f(v)` over `row`, vectorisable: eight f32 lanes over blocks of
/// 2048 values, the blocks added in f64 (so long rows lose no precision).
#[inline(always)]
fn lane_sum(row: &[f32], f: impl Fn(f32) -> f32) -> f64 {
    let mut total = 0.0f64;
    for block in row.chunks(2048) {
        let mut lanes = [0.0f32; 8];
        let mut it = block.chunks_exact(8);
        for c in &mut it {
            for l in 0..8 {
                lanes[l] += f(c[l]);
            }
        }
        let tail: f32 = it.remainder().iter().map(|&v| f(v)).sum();
        total += f64::from(lanes.iter().sum::<f32>() + tail);
    }
    total
}

/// Splits channel-major work in two halves run on two threads (rayon's
/// pool, whose workers `gemm` keeps awake, rather than a thread spawned per
/// call) when it is large and `threads` allows; `f(lo, hi)` handles
/// channels `lo..hi`.
fn par_channels(threads: Threads, c: usize, work: usize, f: &(dyn Fn(usize, usize) + Sync)) {
    if threads == Threads::All && c >= 2 && work >= 1 << 16 && cores() >= 2 {
        let mid = c / 2;
        rayon::join(|| f(mid, c), || f(0, mid));
    } else {
        f(0, c);
    }
}

fn cores() -> usize {
    static CORES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// A raw view of a buffer shared by the two halves of [`par_channels`],
/// each of which touches only the rows of its own channels.
#[derive(Clone, Copy)]
struct Shared(*mut f32, usize);
// SAFETY: only used by `par_channels` halves over disjoint channel rows (see
// `Shared::rows`), so no element is accessed from two threads.
unsafe impl Send for Shared {}
// SAFETY: as above.
unsafe impl Sync for Shared {}

impl Shared {
    fn new(v: &mut [f32]) -> Self {
        Self(v.as_mut_ptr(), v.len())
    }
    /// Elements `start..start + len`.
    #[allow(clippy::mut_from_ref)]
    fn rows(&self, start: usize, len: usize) -> &mut [f32] {
        assert!(start + len <= self.1, "Shared::rows out of bounds");
        // SAFETY: in bounds (asserted); the buffer outlives the scope it is
        // shared in; callers ask for disjoint ranges from different threads
        // (each `par_channels` half for its own channels) and hold each range
        // only while working on it.
        unsafe { std::slice::from_raw_parts_mut(self.0.add(start), len) }
    }
}

/// Training-mode batch norm + ReLU over the rows (channels) of `z
/// [c, len]`, in place: `xhat = (z - mean) / sqrt(var + eps)` is kept in
/// `xhat`, `1 / sqrt(var + eps)` in `inv_std`, and `z` becomes
/// `relu(gamma xhat + beta)`. The running statistics move by `momentum`
/// (variance unbiased, as PyTorch and candle do).
#[allow(clippy::too_many_arguments)]
pub(super) fn bn_relu_train(
    threads: Threads,
    z: &mut [f32],
    xhat: &mut [f32],
    inv_std: &mut [f32],
    gamma: &[f32],
    beta: &[f32],
    running_mean: &mut [f32],
    running_var: &mut [f32],
    eps: f32,
    momentum: f32,
) {
    let c = gamma.len();
    let len = z.len() / c;
    let (zs, xs, is_, rm, rv) = (
        Shared::new(z),
        Shared::new(xhat),
        Shared::new(inv_std),
        Shared::new(running_mean),
        Shared::new(running_var),
    );
    par_channels(threads, c, c * len, &|lo, hi| {
        for ch in lo..hi {
            let row = zs.rows(ch * len, len);
            let xh = xs.rows(ch * len, len);
            let mean = (lane_sum(row, |v| v) / len as f64) as f32;
            let var = (lane_sum(row, |v| (v - mean) * (v - mean)) / len as f64) as f32;
            let is = 1.0 / (var + eps).sqrt();
            is_.rows(ch, 1)[0] = is;
            let (g, b) = (gamma[ch], beta[ch]);
            for (v, h) in row.iter_mut().zip(xh.iter_mut()) {
                *h = (*v - mean) * is;
                *v = (g * *h + b).max(0.0);
            }
            let unbiased = var * len as f32 / (len as f32 - 1.0).max(1.0);
            let m = &mut rm.rows(ch, 1)[0];
            *m = (1.0 - momentum) * *m + momentum * mean;
            let v = &mut rv.rows(ch, 1)[0];
            *v = (1.0 - momentum) * *v + momentum * unbiased;
        }
    });
}

/// Backward of [`bn_relu_train`]: `dy` (gradient of the ReLU output `y`)
/// becomes the gradient of `z`, in place; adds to `dgamma`, `dbeta`.
#[allow(clippy::too_many_arguments)]
pub(super) fn bn_relu_backward(
    threads: Threads,
    dy: &mut [f32],
    y: &[f32],
    xhat: &[f32],
    inv_std: &[f32],
    gamma: &[f32],
    dgamma: &mut [f32],
    dbeta: &mut [f32],
) {
    let c = gamma.len();
    let len = dy.len() / c;
    let (ds, dg, db) = (Shared::new(dy), Shared::new(dgamma), Shared::new(dbeta));
    par_channels(threads, c, c * len, &|lo, hi| {
        for ch in lo..hi {
            let d = ds.rows(ch * len, len);
            let yr = &y[ch * len..][..len];
            let xh = &xhat[ch * len..][..len];
            for (g, &yv) in d.iter_mut().zip(yr) {
                *g = if yv > 0.0 { *g } else { 0.0 };
            }
            let sg = lane_sum(d, |v| v);
            let mut sgx = 0.0f64;
            for (db_, xb) in d.chunks(2048).zip(xh.chunks(2048)) {
                let mut lanes = [0.0f32; 8];
                let (mut dc, mut xc) = (db_.chunks_exact(8), xb.chunks_exact(8));
                for (a, b) in (&mut dc).zip(&mut xc) {
                    for l in 0..8 {
                        lanes[l] += a[l] * b[l];
                    }
                }
                let tail: f32 = dc
                    .remainder()
                    .iter()
                    .zip(xc.remainder())
                    .map(|(a, b)| a * b)
                    .sum();
                sgx += f64::from(lanes.iter().sum::<f32>() + tail);
            }
            dg.rows(ch, 1)[0] += sgx as f32;
            db.rows(ch, 1)[0] += sg as f32;
            let k = gamma[ch] * inv_std[ch];
            let (mg, mgx) = ((sg / len as f64) as f32, (sgx / len as f64) as f32);
            for (g, &h) in d.iter_mut().zip(xh) {
                *g = k * (*g - mg - h * mgx);
            }
        }
    });
}

/// `v = relu(v)`.
pub(super) fn relu(v: &mut [f32]) {
    v.iter_mut().for_each(|x| *x = x.max(0.0));
}

/// `v = 1 / (1 + exp(-v))`, vectorised ([`crate::model::engine::sigmoid_fast`]).
pub(super) fn sigmoid(v: &mut [f32]) {
    crate::model::engine::sigmoid_slice(v);
}

/// `[c, b, p]` -> `[c * p, b]` (the flatten between the last convolution and
/// the first linear layer, in the engine's feature-major layout).
pub(super) fn cbp_to_fb(x: &[f32], c: usize, b: usize, p: usize, out: &mut [f32]) {
    for ci in 0..c {
        for bi in 0..b {
            for pi in 0..p {
                out[(ci * p + pi) * b + bi] = x[(ci * b + bi) * p + pi];
            }
        }
    }
}

/// `[c * p, b]` -> `[c, b, p]`, the inverse of [`cbp_to_fb`].
pub(super) fn fb_to_cbp(x: &[f32], c: usize, b: usize, p: usize, out: &mut [f32]) {
    for ci in 0..c {
        for bi in 0..b {
            for pi in 0..p {
                out[(ci * b + bi) * p + pi] = x[(ci * p + pi) * b + bi];
            }
        }
    }
}

/// `[d0, d1, p]` -> `[d1, d0, p]` (NCHW <-> the engine's CBP layout).
pub(super) fn swap01(x: &[f32], d0: usize, d1: usize, p: usize, out: &mut [f32]) {
    for i in 0..d0 {
        for j in 0..d1 {
            out[(j * d0 + i) * p..][..p].copy_from_slice(&x[(i * d1 + j) * p..][..p]);
        }
    }
}
