//! A register-blocked f32 product for a few rows against a matrix stored
//! `[k][n]` row-major (no packing): `dst[m, n] (+)= a[m, k] b[k, n]`. Each
//! block of up to 8 rows x 48 columns keeps its sums in 24 AVX-512
//! registers over the whole `k`, loading every row of `b` once per block;
//! the row-update loop it replaces reloaded and stored the output row for
//! every `k`.

/// Rows per register block, at most.
const MR: usize = 8;
/// Columns per vector.
const LANES: usize = 16;
/// Vectors per column panel, at most.
const NV: usize = 3;

/// Whether [`gemm_rows`] has its AVX-512 kernel on this CPU.
pub(in crate::model::engine) fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `dst[r, j] (+)= sum_i a[r * k + i] b[i * n + j]` for `r < m`, `j < n`,
/// rows of `dst` at stride `n`. Needs [`available`] (else does nothing and
/// returns `false`).
pub(in crate::model::engine) fn gemm_rows(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    b: &[f32],
    dst: &mut [f32],
    acc: bool,
) -> bool {
    if !available() {
        return false;
    }
    assert!(
        a.len() >= m * k && b.len() >= k * n && dst.len() >= m * n,
        "gemm_rows: sizes"
    );
    if m == 0 || n == 0 {
        return true;
    }
    #[cfg(target_arch = "x86_64")]
    // SAFETY: the CPU has AVX-512F (checked by `available` above) and the
    // three slices hold `m x k`, `k x n` and `m x n` values (asserted).
    unsafe {
        avx512::gemm_rows(m, k, n, a.as_ptr(), b.as_ptr(), dst.as_mut_ptr(), acc)
    };
    true
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use super::{LANES, MR, NV};
    use core::arch::x86_64::*;

    /// # Safety
    /// AVX-512F present; `a`, `b`, `dst` point at `m x k`, `k x n`, `m x n` floats.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn gemm_rows(
        m: usize,
        k: usize,
        n: usize,
        a: *const f32,
        b: *const f32,
        dst: *mut f32,
        acc: bool,
    ) {
        let mut j0 = 0;
        while j0 < n {
            let cols = (n - j0).min(NV * LANES);
            let nv = cols.div_ceil(LANES);
            let mut r0 = 0;
            while r0 < m {
                let mr = (m - r0).min(MR);
                let ap = a.add(r0 * k);
                let dp = dst.add(r0 * n + j0);
                let bp = b.add(j0);
                macro_rules! go {
                    ($r:literal) => {
                        match nv {
                            3 => block::<$r, 3>(ap, k, bp, n, dp, cols, acc),
                            2 => block::<$r, 2>(ap, k, bp, n, dp, cols, acc),
                            _ => block::<$r, 1>(ap, k, bp, n, dp, cols, acc),
                        }
                    };
                }
                match mr {
                    8 => go!(8),
                    7 => go!(7),
                    6 => go!(6),
                    5 => go!(5),
                    4 => go!(4),
                    3 => go!(3),
                    2 => go!(2),
                    _ => go!(1),
                }
                r0 += mr;
            }
            j0 += cols;
        }
    }

    #[inline(always)]
    fn mask(left: usize) -> __mmask16 {
        if left >= LANES {
            0xFFFF
        } else {
            (1u16 << left) - 1
        }
    }

    /// `R` rows x `cols` (<= `V * 16`) columns over the whole `k`.
    #[inline(always)]
    #[allow(clippy::needless_range_loop, clippy::too_many_arguments)]
    unsafe fn block<const R: usize, const V: usize>(
        ap: *const f32,
        k: usize,
        bp: *const f32,
        n: usize,
        dp: *mut f32,
        cols: usize,
        acc: bool,
    ) {
        let mut masks = [0u16; V];
        for v in 0..V {
            masks[v] = mask(cols.saturating_sub(v * LANES));
        }
        let mut c = [[_mm512_setzero_ps(); V]; R];
        for i in 0..k {
            let mut bv = [_mm512_setzero_ps(); V];
            for v in 0..V {
                bv[v] = _mm512_maskz_loadu_ps(masks[v], bp.add(i * n + v * LANES));
            }
            for r in 0..R {
                let av = _mm512_set1_ps(*ap.add(r * k + i));
                for v in 0..V {
                    c[r][v] = _mm512_fmadd_ps(av, bv[v], c[r][v]);
                }
            }
        }
        for r in 0..R {
            for v in 0..V {
                let p = dp.add(r * n + v * LANES);
                let mut val = c[r][v];
                if acc {
                    val = _mm512_add_ps(val, _mm512_maskz_loadu_ps(masks[v], p));
                }
                _mm512_mask_storeu_ps(p, masks[v], val);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// Against the plain triple loop in f64, to f32 rounding of the sums.
        #[test]
        fn matches_the_plain_product(
            m in 1usize..20, k in 1usize..70, n in 1usize..120, acc: bool, seed in 0u64..100,
        ) {
            if !super::available() {
                eprintln!("skipped: no AVX-512F on this CPU");
                return Ok(());
            }
            let mut s = seed * 2 + 1;
            let mut next = || {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((s >> 40) as f32 / (1u64 << 24) as f32) - 0.5
            };
            let a: Vec<f32> = (0..m * k).map(|_| next()).collect();
            let b: Vec<f32> = (0..k * n).map(|_| next()).collect();
            let start: Vec<f32> = (0..m * n).map(|_| next()).collect();
            let mut dst = start.clone();
            prop_assert!(super::gemm_rows(m, k, n, &a, &b, &mut dst, acc));
            for r in 0..m {
                for j in 0..n {
                    let mut want = if acc { start[r * n + j] as f64 } else { 0.0 };
                    let mut mag = want.abs();
                    for i in 0..k {
                        let t = a[r * k + i] as f64 * b[i * n + j] as f64;
                        want += t;
                        mag += t.abs();
                    }
                    let err = (dst[r * n + j] as f64 - want).abs();
                    prop_assert!(err <= (k as f64 + 2.0) * 2f64.powi(-24) * mag + 1e-30,
                        "{m}x{k}x{n} at ({r}, {j}): {} vs {want}", dst[r * n + j]);
                }
            }
        }
    }
}
