//! The engine's numeric kernels, and all of its `unsafe`: matrix products
//! through `gemm` (its raw-pointer API, bounds checked once per call), the
//! small-batch products and the element-wise activations compiled for
//! AVX-512, AVX2 + FMA and the baseline and chosen at run time, the bf16
//! products of `kernels/bf16.rs`, and the fast `tanh` they use. Each
//! `unsafe` block says why it is sound.

mod bf16;
mod small;

pub(super) use bf16::{available as bf16_available, matmul_bf16, PackedA, PackedB};
pub(super) use small::gemm_rows;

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

/// Threads for the large matrix products.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Threads {
    /// One thread (the caller's).
    Single,
    /// Every core (rayon's global pool).
    All,
}

/// `dst[m, n] (+)= a[m, k] * b[k, n]` with explicit row and column strides
/// (also the autoencoder engine's product).
#[allow(clippy::too_many_arguments)]
#[inline]
pub(crate) fn matmul(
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
pub(super) fn x_wt(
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
pub(super) fn dy_w(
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
        // `W[out, in]` is already `[k][n]` for this product.
        if gemm_rows(m, n_out, n_in, dy, w, dx, acc) {
            return;
        }
        return small_dy_w(m, n_in, n_out, dy, w, dx, acc);
    }
    matmul(
        threads, m, n_in, n_out, dx, n_in, acc, dy, n_out, 1, w, n_in, 1,
    );
}

/// `dW[out, in] += dy[m, out]^T x[m, in]`.
#[allow(clippy::too_many_arguments)]
#[inline]
pub(super) fn dyt_x(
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

pub(super) fn add_bias(y: &mut [f32], b: &[f32]) {
    for row in y.chunks_exact_mut(b.len()) {
        for (v, bi) in row.iter_mut().zip(b) {
            *v += bi;
        }
    }
}

pub(super) fn col_sum_into(dy: &[f32], width: usize, db: &mut [f32]) {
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

pub(super) fn tanh_in_place(v: &mut [f32]) {
    tanh_slice(v);
}
