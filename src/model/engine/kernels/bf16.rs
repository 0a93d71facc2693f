//! Mixed-precision products: bf16 operands (rounded to nearest even from
//! f32), f32 accumulation through AVX-512 BF16 `vdpbf16ps`, which multiplies
//! adjacent bf16 pairs along `k`; so both operands are packed with `k` in
//! pairs. A register block is 6 rows x 64 columns (24 accumulators).
//! `gemm` has no bf16-input, f32-output kernel; on this crate's shapes this
//! one is about 2x `gemm`'s f32 (ARCHITECTURE.md has the figures).

/// Columns per vector (16 f32 lanes, each holding one column's k pair).
const LANES: usize = 16;
/// Rows per register block.
const MR: usize = 6;
/// Vectors (of 16 columns) per column panel, at most.
const NV: usize = 4;
/// Columns per full panel.
const NR: usize = NV * LANES;

/// f32 -> bf16, rounding to nearest even (NaN stays NaN).
#[inline(always)]
pub fn bf16_rne(x: f32) -> u16 {
    let bits = x.to_bits();
    if x.is_nan() {
        return ((bits >> 16) as u16) | 0x40;
    }
    let round = ((bits >> 16) & 1) + 0x7FFF;
    (bits.wrapping_add(round) >> 16) as u16
}

/// bf16 -> f32 (exact).
#[inline(always)]
pub fn bf16_to_f32(h: u16) -> f32 {
    f32::from_bits((h as u32) << 16)
}

#[inline(always)]
fn pair(lo: f32, hi: f32) -> u32 {
    bf16_rne(lo) as u32 | ((bf16_rne(hi) as u32) << 16)
}

/// The right operand `B[k, n]` of a bf16 product, packed: column panels of
/// up to `NR` columns (the last one rounded up to 16), each `[k / 2][width]`
/// pairs `(B[2i, j], B[2i + 1, j])`, zero-padded (odd `k`, ragged `n`).
#[derive(Debug, Clone, Default)]
pub struct PackedB {
    k: usize,
    n: usize,
    data: Vec<u32>,
}

impl PackedB {
    /// Rows (`k`) and columns (`n`) of the packed matrix.
    pub fn shape(&self) -> (usize, usize) {
        (self.k, self.n)
    }

    /// Pack `B[i, j] = src[i * rs + j * cs]`, `i < k`, `j < n`, reusing the buffer.
    pub fn pack(&mut self, k: usize, n: usize, src: &[f32], rs: usize, cs: usize) {
        let kp = k.div_ceil(2);
        let n16 = n.div_ceil(LANES) * LANES;
        self.k = k;
        self.n = n;
        self.data.clear();
        self.data.resize(kp * n16, 0);
        if k == 0 || n == 0 {
            return;
        }
        assert!(
            (k - 1) * rs + (n - 1) * cs < src.len(),
            "PackedB: src too small"
        );
        #[cfg(target_arch = "x86_64")]
        if available() && (cs == 1 || rs == 1) {
            // SAFETY: the CPU has AVX-512F and AVX-512 BF16 (checked just
            // above); `src` covers every index (asserted) and `data` is
            // sized for the panels.
            unsafe { avx512::pack_b(self, src, rs, cs) };
            return;
        }
        let mut at = 0;
        let mut j0 = 0;
        while j0 < n {
            let w = (n16 - j0).min(NR);
            for i in 0..kp {
                for jj in 0..w {
                    let j = j0 + jj;
                    if j < n {
                        let lo = src[2 * i * rs + j * cs];
                        let hi = if 2 * i + 1 < k {
                            src[(2 * i + 1) * rs + j * cs]
                        } else {
                            0.0
                        };
                        self.data[at + jj] = pair(lo, hi);
                    }
                }
                at += w;
            }
            j0 += w;
        }
    }
}

/// The left operand `A[m, k]` of a bf16 product, packed as rows of `k / 2` pairs.
#[derive(Debug, Clone, Default)]
pub struct PackedA {
    m: usize,
    k: usize,
    data: Vec<u32>,
}

impl PackedA {
    /// Pack `A[r, i] = src[r * rs + i * cs]`, reusing the buffer.
    pub fn pack(&mut self, m: usize, k: usize, src: &[f32], rs: usize, cs: usize) {
        let kp = k.div_ceil(2);
        self.m = m;
        self.k = k;
        self.data.clear();
        self.data.resize(m * kp, 0);
        if m == 0 || k == 0 {
            return;
        }
        assert!(
            (m - 1) * rs + (k - 1) * cs < src.len(),
            "PackedA: src too small"
        );
        #[cfg(target_arch = "x86_64")]
        if available() && (cs == 1 || rs == 1) {
            // SAFETY: the CPU has AVX-512F and AVX-512 BF16 (checked just
            // above); `src` covers every index (asserted) and `data` holds
            // `m` rows of `k / 2` pairs.
            unsafe { avx512::pack_a(self, src, rs, cs) };
            return;
        }
        for r in 0..m {
            let row = &mut self.data[r * kp..(r + 1) * kp];
            for (i, d) in row.iter_mut().enumerate() {
                let lo = src[r * rs + 2 * i * cs];
                let hi = if 2 * i + 1 < k {
                    src[r * rs + (2 * i + 1) * cs]
                } else {
                    0.0
                };
                *d = pair(lo, hi);
            }
        }
    }
}

/// Whether this CPU runs the bf16 products (AVX-512F and AVX-512 BF16).
pub fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bf16")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `dst[m, n] (+)= A B` (row stride `dst_rs`), f32 accumulation of bf16 products.
/// Falls back to a scalar loop over the same bf16 values where the CPU lacks
/// AVX-512 BF16 (tests only; callers check [`available`]).
pub fn matmul_bf16(a: &PackedA, b: &PackedB, dst: &mut [f32], dst_rs: usize, accumulate: bool) {
    assert_eq!(a.k, b.k, "matmul_bf16: inner sizes differ");
    let (m, n) = (a.m, b.n);
    if m == 0 || n == 0 {
        return;
    }
    assert!(
        dst_rs >= n && (m - 1) * dst_rs + n <= dst.len(),
        "matmul_bf16: dst too small"
    );
    #[cfg(target_arch = "x86_64")]
    if available() {
        // SAFETY: the CPU has AVX-512F and AVX-512 BF16 (checked just above);
        // the packed buffers have the sizes their shapes give (built by
        // `pack`) and `dst` holds `m` rows of `n` at stride `dst_rs` (asserted).
        unsafe { avx512::matmul(a, b, dst, dst_rs, accumulate) };
        return;
    }
    scalar(a, b, dst, dst_rs, accumulate);
}

fn scalar(a: &PackedA, b: &PackedB, dst: &mut [f32], dst_rs: usize, accumulate: bool) {
    let (m, n, kp) = (a.m, b.n, a.k.div_ceil(2));
    let n16 = n.div_ceil(LANES) * LANES;
    for r in 0..m {
        for j in 0..n {
            let p0 = (j / NR) * NR;
            let w = (n16 - p0).min(NR);
            let mut s = 0.0f32;
            for i in 0..kp {
                let av = a.data[r * kp + i];
                let bv = b.data[p0 * kp + i * w + (j - p0)];
                s += bf16_to_f32(av as u16) * bf16_to_f32(bv as u16)
                    + bf16_to_f32((av >> 16) as u16) * bf16_to_f32((bv >> 16) as u16);
            }
            let d = &mut dst[r * dst_rs + j];
            *d = if accumulate { *d + s } else { s };
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use super::{PackedA, PackedB, LANES, MR, NR};
    use core::arch::x86_64::*;

    /// 16 pairs `(lo[l], hi[l])` rounded to bf16, from the first `count`
    /// of 16 floats at `lo` and at `hi` (`hi` absent: zeros); the rest zero.
    #[inline(always)]
    unsafe fn pairs16(lo: *const f32, hi: Option<*const f32>, count: usize) -> __m512i {
        let mask: __mmask16 = if count >= LANES {
            0xFFFF
        } else {
            (1u16 << count) - 1
        };
        let l = _mm512_cvtneps_pbh(_mm512_maskz_loadu_ps(mask, lo));
        let l = _mm512_cvtepu16_epi32(core::mem::transmute::<__m256bh, __m256i>(l));
        match hi {
            Some(hi) => {
                let h = _mm512_cvtneps_pbh(_mm512_maskz_loadu_ps(mask, hi));
                let h = _mm512_cvtepu16_epi32(core::mem::transmute::<__m256bh, __m256i>(h));
                _mm512_or_si512(l, _mm512_slli_epi32::<16>(h))
            }
            None => l,
        }
    }

    /// `k` contiguous floats at `src` to `k / 2` pairs at `out` (zero-padded).
    #[inline(always)]
    unsafe fn row_pairs(src: *const f32, k: usize, out: *mut u32) {
        let mut i = 0;
        while i < k {
            let count = (k - i).min(LANES);
            let mask: __mmask16 = if count >= LANES {
                0xFFFF
            } else {
                (1u16 << count) - 1
            };
            let v = _mm512_cvtneps_pbh(_mm512_maskz_loadu_ps(mask, src.add(i)));
            let pairs = count.div_ceil(2);
            let pmask: __mmask8 = ((1u16 << pairs) - 1) as u8;
            _mm256_mask_storeu_epi32(
                out.add(i / 2) as *mut _,
                pmask,
                core::mem::transmute::<__m256bh, __m256i>(v),
            );
            i += LANES;
        }
    }

    /// # Safety
    /// AVX-512F + AVX-512 BF16 present; `a.data` sized for `a.m x a.k`, `src` covering it.
    #[target_feature(enable = "avx512f,avx512bf16,avx512vl,avx512bw")]
    pub(super) unsafe fn pack_a(a: &mut PackedA, src: &[f32], rs: usize, cs: usize) {
        let (m, k) = (a.m, a.k);
        let kp = k.div_ceil(2);
        let s = src.as_ptr();
        let d = a.data.as_mut_ptr();
        if cs == 1 {
            for r in 0..m {
                row_pairs(s.add(r * rs), k, d.add(r * kp));
            }
        } else {
            // rs == 1: A[r, i] = src[r + i * cs]; rows are contiguous.
            let mut tmp = [0u32; LANES];
            for i in 0..kp {
                let lo = s.add(2 * i * cs);
                let hi = (2 * i + 1 < k).then(|| s.add((2 * i + 1) * cs));
                let mut r0 = 0;
                while r0 < m {
                    let count = (m - r0).min(LANES);
                    let v = pairs16(lo.add(r0), hi.map(|h| h.add(r0)), count);
                    _mm512_storeu_si512(tmp.as_mut_ptr() as *mut _, v);
                    for (l, &t) in tmp.iter().enumerate().take(count) {
                        *d.add((r0 + l) * kp + i) = t;
                    }
                    r0 += LANES;
                }
            }
        }
    }

    /// # Safety
    /// AVX-512F + AVX-512 BF16 present; `b.data` sized for the panels, `src` covering `b.k x b.n`.
    #[target_feature(enable = "avx512f,avx512bf16,avx512vl,avx512bw")]
    pub(super) unsafe fn pack_b(b: &mut PackedB, src: &[f32], rs: usize, cs: usize) {
        let (k, n) = (b.k, b.n);
        let kp = k.div_ceil(2);
        let n16 = n.div_ceil(LANES) * LANES;
        let s = src.as_ptr();
        let d = b.data.as_mut_ptr();
        if cs == 1 {
            let mut j0 = 0;
            while j0 < n {
                let w = (n16 - j0).min(NR);
                let panel = d.add(j0 * kp);
                for i in 0..kp {
                    let lo = s.add(2 * i * rs + j0);
                    let hi = (2 * i + 1 < k).then(|| s.add((2 * i + 1) * rs + j0));
                    let mut c = 0;
                    while c < w {
                        let count = (n - j0).saturating_sub(c).min(LANES);
                        let v = pairs16(lo.add(c), hi.map(|h| h.add(c)), count);
                        _mm512_storeu_si512(panel.add(i * w + c) as *mut _, v);
                        c += LANES;
                    }
                }
                j0 += w;
            }
        } else {
            // rs == 1: column j's k values are contiguous at src[j * cs..].
            let mut tmp = vec![0u32; kp + LANES];
            for j in 0..n {
                row_pairs(s.add(j * cs), k, tmp.as_mut_ptr());
                let j0 = (j / NR) * NR;
                let w = (n16 - j0).min(NR);
                let col = d.add(j0 * kp + (j - j0));
                for (i, &t) in tmp.iter().enumerate().take(kp) {
                    *col.add(i * w) = t;
                }
            }
        }
    }

    /// # Safety
    /// AVX-512F + AVX-512 BF16 present; shapes as checked by `matmul_bf16`.
    #[target_feature(enable = "avx512f,avx512bf16")]
    pub(super) unsafe fn matmul(
        a: &PackedA,
        b: &PackedB,
        dst: &mut [f32],
        dst_rs: usize,
        acc: bool,
    ) {
        let (m, n, kp) = (a.m, b.n, a.k.div_ceil(2));
        let n16 = n.div_ceil(LANES) * LANES;
        let mut j0 = 0;
        while j0 < n {
            let w = (n16 - j0).min(NR);
            let nv = w / LANES;
            let cols = (n - j0).min(w);
            let bp = b.data.as_ptr().add(j0 * kp);
            let mut r0 = 0;
            while r0 < m {
                let mr = (m - r0).min(MR);
                let ap = a.data.as_ptr().add(r0 * kp);
                let dp = dst.as_mut_ptr().add(r0 * dst_rs + j0);
                macro_rules! go {
                    ($mr:literal, $nv:literal) => {
                        block::<$mr, $nv>(ap, kp, bp, dp, dst_rs, cols, acc)
                    };
                }
                macro_rules! by_nv {
                    ($mr:literal) => {
                        match nv {
                            4 => go!($mr, 4),
                            3 => go!($mr, 3),
                            2 => go!($mr, 2),
                            _ => go!($mr, 1),
                        }
                    };
                }
                match mr {
                    6 => by_nv!(6),
                    5 => by_nv!(5),
                    4 => by_nv!(4),
                    3 => by_nv!(3),
                    2 => by_nv!(2),
                    _ => by_nv!(1),
                }
                r0 += mr;
            }
            j0 += w;
        }
    }

    /// One `R x (V * 16)` block over the whole `k`: `ap` rows at stride `kp`
    /// pairs, `bp` the panel (`kp` rows of `V * 16` pairs), `cols` of its
    /// columns written to `dp` at stride `rs`.
    #[allow(clippy::needless_range_loop, clippy::too_many_arguments)]
    #[inline(always)]
    unsafe fn block<const R: usize, const V: usize>(
        ap: *const u32,
        kp: usize,
        bp: *const u32,
        dp: *mut f32,
        rs: usize,
        cols: usize,
        acc: bool,
    ) {
        let mut c = [[_mm512_setzero_ps(); V]; R];
        for i in 0..kp {
            let mut bv = [_mm512_setzero_si512(); V];
            for v in 0..V {
                bv[v] = _mm512_loadu_si512(bp.add(i * V * LANES + v * LANES) as *const _);
            }
            for r in 0..R {
                let av: __m512bh =
                    core::mem::transmute(_mm512_set1_epi32(*ap.add(r * kp + i) as i32));
                for v in 0..V {
                    c[r][v] = _mm512_dpbf16_ps(
                        c[r][v],
                        av,
                        core::mem::transmute::<__m512i, __m512bh>(bv[v]),
                    );
                }
            }
        }
        for r in 0..R {
            for v in 0..V {
                let col = v * LANES;
                if col >= cols {
                    break;
                }
                let left = cols - col;
                let mask: __mmask16 = if left >= LANES {
                    0xFFFF
                } else {
                    (1u16 << left) - 1
                };
                let p = dp.add(r * rs + col);
                let mut val = c[r][v];
                if acc {
                    val = _mm512_add_ps(val, _mm512_maskz_loadu_ps(mask, p));
                }
                _mm512_mask_storeu_ps(p, mask, val);
            }
        }
    }
}

#[cfg(test)]
mod tests;
