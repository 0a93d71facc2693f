//! The bf16 product against an f64 product of the same f32 operands.
//!
//! Tolerance, per output element: rounding each operand to bf16 (8
//! significant bits, unit roundoff u = 2^-8) makes each term `a b` off by at
//! most (1 + u)^2 - 1 < 2^-7 of `|a b|` (the bf16 products themselves are
//! exact in f32), and the f32 accumulation adds at most one f32 rounding
//! (2^-24) of the running sum per term, so
//! `|got - want| <= (2^-7 + k 2^-23) sum_i |a_i b_i|`.

use proptest::prelude::*;

use super::*;

fn values(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 4.0
        })
        .collect()
}

/// A `[m, k]` and B `[k, n]` in one of three layouts (0: row-major, 1:
/// column-major, 2: a strided general one, packed by the scalar path);
/// checks `dst (+)= A B` against f64 within the bound above.
fn check(m: usize, k: usize, n: usize, layout_a: u8, layout_b: u8, accumulate: bool, seed: u64) {
    let strides = |layout: u8, rows: usize, cols: usize| match layout {
        0 => (cols, 1),
        1 => (1, rows),
        _ => (2 * cols + 1, 2),
    };
    let (ars, acs) = strides(layout_a, m, k);
    let (brs, bcs) = strides(layout_b, k, n);
    let a = values((m - 1) * ars + (k - 1) * acs + 1, seed);
    let b = values((k - 1) * brs + (n - 1) * bcs + 1, seed + 1);
    let dst_rs = n + 3;
    let start = values(m * dst_rs, seed + 2);
    let mut dst = start.clone();
    let mut pa = PackedA::default();
    let mut pb = PackedB::default();
    pa.pack(m, k, &a, ars, acs);
    pb.pack(k, n, &b, brs, bcs);
    matmul_bf16(&pa, &pb, &mut dst, dst_rs, accumulate);
    let unit = 2f64.powi(-7) + k as f64 * 2f64.powi(-23);
    for r in 0..m {
        for j in 0..dst_rs {
            let got = dst[r * dst_rs + j] as f64;
            if j >= n {
                assert_eq!(got, start[r * dst_rs + j] as f64, "wrote past column {n}");
                continue;
            }
            let (mut want, mut mag) = (0.0f64, 0.0f64);
            for i in 0..k {
                let t = a[r * ars + i * acs] as f64 * b[i * brs + j * bcs] as f64;
                want += t;
                mag += t.abs();
            }
            let base = if accumulate {
                start[r * dst_rs + j] as f64
            } else {
                0.0
            };
            let tol = unit * mag + 2f64.powi(-24) * base.abs() + 1e-30;
            let err = (got - base - want).abs();
            assert!(
                err <= tol,
                "{m}x{k}x{n} layouts {layout_a}/{layout_b} at ({r}, {j}): got {}, want {want}, err {err:e} > {tol:e}",
                got - base
            );
        }
    }
}

#[test]
fn rounds_to_nearest_even() {
    assert_eq!(bf16_rne(1.0), 0x3F80);
    // Half-way cases go to the even neighbour, above half-way round up.
    assert_eq!(bf16_rne(f32::from_bits(0x3F80_8000)), 0x3F80);
    assert_eq!(bf16_rne(f32::from_bits(0x3F81_8000)), 0x3F82);
    assert_eq!(bf16_rne(f32::from_bits(0x3F80_8001)), 0x3F81);
    assert_eq!(bf16_rne(-2.0), 0xC000);
    assert!(bf16_to_f32(bf16_rne(f32::NAN)).is_nan());
    assert_eq!(bf16_to_f32(bf16_rne(f32::INFINITY)), f32::INFINITY);
}

#[test]
fn the_epochs_shapes_in_every_layout() {
    if !available() {
        eprintln!("skipped: no AVX-512 BF16 on this CPU (the scalar path is checked instead)");
    }
    // A forward, its input gradient and its weight gradient, as the engine calls them.
    check(96, 100, 400, 0, 1, false, 1);
    check(96, 400, 100, 0, 0, true, 2);
    check(100, 96, 300, 1, 0, true, 3);
    check(13, 9, 70, 2, 2, false, 4);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn any_shape_is_within_the_bf16_bound(
        m in 1usize..30,
        k in 1usize..90,
        n in 1usize..150,
        layout_a in 0u8..3,
        layout_b in 0u8..3,
        accumulate: bool,
        seed in 0u64..1000,
    ) {
        check(m, k, n, layout_a, layout_b, accumulate, seed);
    }
}
