//! Weight-gradient products `y[m, n] += a[m, k] b[n, k]^T` where both
//! operands run along a long `k` (every output position of the batch) and
//! the output is small (16 x 27 to 64 x 288 in the autoencoder): `gemm`
//! packs both operands per `k` block and keeps few accumulators busy on such
//! shapes, 10-27 GFLOP/s on two cores here. This is the dot-product form
//! instead, 45-64 GFLOP/s on them: `k` in chunks that keep both operands'
//! rows in L2, and register tiles of 4 x 3 dot products (12 vector
//! accumulators, 7 loads per 12 multiply-adds).

/// `k` per chunk: a 4 x 3 tile's rows then take 14 KiB, and a chunk of a
/// 32 x 144 product's operands 352 KiB.
const KC: usize = 512;
/// f32 lanes per accumulator (one AVX-512 register).
const L: usize = 16;
const TM: usize = 4;
const TN: usize = 3;

/// `y[i * n + j] += sum_t a[i * lda + t] b[j * ldb + t]`, `t < k`.
#[allow(clippy::too_many_arguments)]
pub(in crate::model::ae_engine) fn dots_nt(
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    lda: usize,
    b: &[f32],
    ldb: usize,
    y: &mut [f32],
) {
    if m == 0 || n == 0 || k == 0 {
        return;
    }
    assert!(
        (m - 1) * lda + k <= a.len() && (n - 1) * ldb + k <= b.len() && m * n <= y.len(),
        "dots_nt: operand too small"
    );
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU has AVX-512F (checked just above); every row read
        // lies inside `a` and `b` and every output inside `y` (asserted).
        unsafe { avx512::dots_nt(m, n, k, a, lda, b, ldb, y) };
        return;
    }
    for i in 0..m {
        for j in 0..n {
            let (ar, br) = (&a[i * lda..][..k], &b[j * ldb..][..k]);
            y[i * n + j] += ar.iter().zip(br).map(|(x, z)| x * z).sum::<f32>();
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use super::{KC, L, TM, TN};
    use core::arch::x86_64::*;

    /// # Safety
    /// AVX-512F present; operands as asserted by [`super::dots_nt`].
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn dots_nt(
        m: usize,
        n: usize,
        k: usize,
        a: &[f32],
        lda: usize,
        b: &[f32],
        ldb: usize,
        y: &mut [f32],
    ) {
        let (ap, bp, yp) = (a.as_ptr(), b.as_ptr(), y.as_mut_ptr());
        let mut k0 = 0;
        while k0 < k {
            let kc = (k - k0).min(KC);
            let mut i = 0;
            while i < m {
                let tm = (m - i).min(TM);
                let mut j = 0;
                while j < n {
                    let tn = (n - j).min(TN);
                    let a0 = ap.add(i * lda + k0);
                    let b0 = bp.add(j * ldb + k0);
                    let y0 = yp.add(i * n + j);
                    macro_rules! go {
                        ($r:literal, $c:literal) => {
                            tile::<$r, $c>(a0, lda, b0, ldb, kc, y0, n)
                        };
                    }
                    match (tm, tn) {
                        (4, 3) => go!(4, 3),
                        (4, 2) => go!(4, 2),
                        (4, _) => go!(4, 1),
                        (3, 3) => go!(3, 3),
                        (3, 2) => go!(3, 2),
                        (3, _) => go!(3, 1),
                        (2, 3) => go!(2, 3),
                        (2, 2) => go!(2, 2),
                        (2, _) => go!(2, 1),
                        (_, 3) => go!(1, 3),
                        (_, 2) => go!(1, 2),
                        _ => go!(1, 1),
                    }
                    j += tn;
                }
                i += tm;
            }
            k0 += kc;
        }
    }

    /// `R x C` dot products over `kc` values: rows at `a` (stride `lda`)
    /// and `b` (stride `ldb`), added to `y` (row stride `n`).
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    unsafe fn tile<const R: usize, const C: usize>(
        a: *const f32,
        lda: usize,
        b: *const f32,
        ldb: usize,
        kc: usize,
        y: *mut f32,
        n: usize,
    ) {
        let mut acc = [[_mm512_setzero_ps(); C]; R];
        let full = kc / L * L;
        let mut t = 0;
        while t < kc {
            let mask: __mmask16 = if t < full {
                0xFFFF
            } else {
                (1u16 << (kc - t)) - 1
            };
            let mut bv = [_mm512_setzero_ps(); C];
            for c in 0..C {
                bv[c] = _mm512_maskz_loadu_ps(mask, b.add(c * ldb + t));
            }
            for r in 0..R {
                let av = _mm512_maskz_loadu_ps(mask, a.add(r * lda + t));
                for c in 0..C {
                    acc[r][c] = _mm512_fmadd_ps(av, bv[c], acc[r][c]);
                }
            }
            t += L;
        }
        for r in 0..R {
            for c in 0..C {
                *y.add(r * n + c) += _mm512_reduce_add_ps(acc[r][c]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::dots_nt;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// Every shape (tile edges, `k` tails, chunk edges, strided rows)
        /// against the plain sum in f64.
        #[test]
        fn matches_the_plain_sum(
            m in 1usize..11,
            n in 1usize..9,
            k in 1usize..1300,
            pad in 0usize..5,
            seed in 0u64..1000,
        ) {
            let (lda, ldb) = (k + pad, k + 2 * pad);
            let val = |i: usize| (((i as u64 * 2654435761 + seed) % 1000) as f32 - 500.0) / 250.0;
            let a: Vec<f32> = (0..m * lda).map(val).collect();
            let b: Vec<f32> = (0..n * ldb).map(|i| val(i + 77)).collect();
            let mut y: Vec<f32> = (0..m * n).map(|i| i as f32).collect();
            dots_nt(m, n, k, &a, lda, &b, ldb, &mut y);
            for i in 0..m {
                for j in 0..n {
                    let (mut want, mut scale) = ((i * n + j) as f64, 0.0f64);
                    for t in 0..k {
                        let p = f64::from(a[i * lda + t]) * f64::from(b[j * ldb + t]);
                        want += p;
                        scale += p.abs();
                    }
                    let got = f64::from(y[i * n + j]);
                    prop_assert!(
                        (got - want).abs() <= 1e-5 * (scale + want.abs()) + 1e-6,
                        "y[{i}, {j}] = {got}, want {want}"
                    );
                }
            }
        }
    }
}
