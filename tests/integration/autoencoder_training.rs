//! Training lowers the loss on a small synthetic set (a coloured rectangle at
//! varying positions), and the latent code then carries the rectangle's
//! position linearly: a least-squares fit from `z` to (x, y), fitted on
//! images the autoencoder never saw, explains most of the variance on others.

use candle_core::Device;
use kata::model::ae_engine::{AeParams, Engine, FoldedEncoder};
use kata::model::autoencoder::{AeTrainer, AutoencoderConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Rectangle size in pixels: big enough that positions overlap, as a lid in
/// view does (a 24 x 16 one gives held-out R^2 of only 0.6-0.9).
const W: usize = 40;
const H: usize = 32;
fn knob(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// `n` NCHW images of a `W x H` orange rectangle on a dark-blue background at
/// random positions, and the positions (x, y) of their top-left corners in pixels.
fn rectangles(n: usize, rng: &mut ChaCha8Rng) -> (Vec<f32>, Vec<[f64; 2]>) {
    let s = 96;
    let mut images = Vec::with_capacity(n * 3 * s * s);
    let mut pos = Vec::new();
    for _ in 0..n {
        let x0 = rng.random_range(0..=s - W);
        let y0 = rng.random_range(0..=s - H);
        for (c, (fg, bg)) in [(1.0, 0.1), (0.6, 0.15), (0.1, 0.4)]
            .into_iter()
            .enumerate()
        {
            let _ = c;
            for y in 0..s {
                for x in 0..s {
                    let inside = (x0..x0 + W).contains(&x) && (y0..y0 + H).contains(&y);
                    images.push(if inside { fg } else { bg });
                }
            }
        }
        pos.push([x0 as f64, y0 as f64]);
    }
    (images, pos)
}

/// Solves `(A^T A + ridge I) beta = A^T y` by Gaussian elimination.
fn least_squares(a: &[Vec<f64>], y: &[f64]) -> Vec<f64> {
    let d = a[0].len();
    let mut m = vec![vec![0.0; d + 1]; d];
    for (row, &t) in a.iter().zip(y) {
        for i in 0..d {
            for j in 0..d {
                m[i][j] += row[i] * row[j];
            }
            m[i][d] += row[i] * t;
        }
    }
    for (i, r) in m.iter_mut().enumerate() {
        r[i] += 1e-6;
    }
    for c in 0..d {
        let p = (c..d)
            .max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs()))
            .unwrap();
        m.swap(c, p);
        for r in 0..d {
            if r != c {
                let f = m[r][c] / m[c][c];
                let pivot = m[c].clone();
                for (v, p) in m[r].iter_mut().zip(&pivot).skip(c) {
                    *v -= f * p;
                }
            }
        }
    }
    (0..d).map(|i| m[i][d] / m[i][i]).collect()
}

/// Held-out R^2 of each position coordinate regressed linearly on `z`.
fn position_r2(
    enc: &mut FoldedEncoder,
    train: (&[f32], &[[f64; 2]]),
    test: (&[f32], &[[f64; 2]]),
) -> [f64; 2] {
    let len = 3 * 96 * 96;
    let mut feats = |imgs: &[f32]| -> Vec<Vec<f64>> {
        imgs.chunks_exact(len)
            .map(|im| {
                let z = enc.encode_chw(im).unwrap();
                std::iter::once(1.0)
                    .chain(z.iter().map(|&v| f64::from(v)))
                    .collect()
            })
            .collect()
    };
    let (a_tr, a_te) = (feats(train.0), feats(test.0));
    let mut out = [0.0; 2];
    for (k, o) in out.iter_mut().enumerate() {
        let y_tr: Vec<f64> = train.1.iter().map(|p| p[k]).collect();
        let y_te: Vec<f64> = test.1.iter().map(|p| p[k]).collect();
        let beta = least_squares(&a_tr, &y_tr);
        let mean = y_te.iter().sum::<f64>() / y_te.len() as f64;
        let (mut ss_res, mut ss_tot) = (0.0, 0.0);
        for (row, &t) in a_te.iter().zip(&y_te) {
            let pred: f64 = row.iter().zip(&beta).map(|(a, b)| a * b).sum();
            ss_res += (t - pred).powi(2);
            ss_tot += (t - mean).powi(2);
        }
        *o = 1.0 - ss_res / ss_tot;
    }
    out
}

fn train_and_probe(seed: u64) -> (f32, f32, [f64; 2]) {
    let cfg = AutoencoderConfig::paper();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (train, _) = rectangles(knob("AE_N", 64), &mut rng);
    // The probe is fitted and scored on images the autoencoder never saw.
    let (fit, fit_pos) = rectangles(128, &mut rng);
    let (test, test_pos) = rectangles(64, &mut rng);
    let mut eng = Engine::new(AeParams::init_pytorch(&cfg, seed), 1e-3);
    let first = eng.train_epoch(&train, knob("AE_B", 8), &mut rng).unwrap();
    let mut last = first;
    for _ in 1..knob("AE_E", 30) {
        last = eng.train_epoch(&train, knob("AE_B", 8), &mut rng).unwrap();
    }
    let mut enc = FoldedEncoder::new(&eng.params).unwrap();
    let r2 = position_r2(&mut enc, (&fit, &fit_pos), (&test, &test_pos));
    println!(
        "seed {seed}: loss epoch 1 {first:.5}, epoch 30 {last:.5}, held-out R^2 x {:.3} y {:.3}",
        r2[0], r2[1]
    );
    (first, last, r2)
}

#[test]
fn engine_training_lowers_the_loss_and_the_latent_holds_the_position() {
    // Calibrated on seed 1; by default one seed it was not tuned on runs
    // (AE_SEEDS=3 runs all three).
    for seed in [2, 3, 1].into_iter().take(knob("AE_SEEDS", 1)) {
        let (first, last, r2) = train_and_probe(seed);
        assert!(last < 0.25 * first, "seed {seed}: loss {first} -> {last}");
        assert!(r2[0] >= 0.8 && r2[1] >= 0.8, "seed {seed}: R^2 {r2:?}");
    }
}

#[test]
fn candle_training_lowers_the_loss() {
    let cfg = AutoencoderConfig::paper();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (train, _) = rectangles(8, &mut rng);
    let mut tr = AeTrainer::new(&AeParams::init_pytorch(&cfg, 7), 1e-3, &Device::Cpu).unwrap();
    let first = tr.train_epoch(&train, 8, &mut rng).unwrap();
    let mut last = first;
    for _ in 0..14 {
        last = tr.train_epoch(&train, 8, &mut rng).unwrap();
    }
    println!("candle: loss step 1 {first:.5}, step 15 {last:.5}");
    assert!(last < 0.8 * first, "loss {first} -> {last}");
}
