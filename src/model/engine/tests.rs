//! The engine against an independent scalar f64 implementation: outputs,
//! and gradients by central finite differences.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::episode::Episode;
use crate::model::rnnpb::RnnpbConfig;
use crate::model::train::{TrainConfig, Trainer};

fn sig(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// Scalar f64 forward of one sequence: rows of `(z, p)` -> predicted rows.
fn reference_forward(params: &Params, inputs: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let cfg = &params.config;
    let t64 = |name: &str| -> Vec<f64> {
        params
            .tensor(name)
            .unwrap()
            .iter()
            .map(|&v| v as f64)
            .collect()
    };
    let dense = |w: &[f64], b: &[f64], x: &[f64]| -> Vec<f64> {
        let n_in = x.len();
        (0..b.len())
            .map(|o| b[o] + (0..n_in).map(|i| w[o * n_in + i] * x[i]).sum::<f64>())
            .collect()
    };
    let mut h: Vec<Vec<f64>> = cfg.lstm.iter().map(|&n| vec![0.0; n]).collect();
    let mut c = h.clone();
    let mut outs = Vec::new();
    for x in inputs {
        let mut a = x.clone();
        for i in 0..cfg.pre.len() {
            a = dense(
                &t64(&format!("pre.{i}.weight")),
                &t64(&format!("pre.{i}.bias")),
                &a,
            )
            .into_iter()
            .map(f64::tanh)
            .collect();
        }
        for (j, &hid) in cfg.lstm.iter().enumerate() {
            let gi = dense(
                &t64(&format!("lstm.{j}.weight_ih_l0")),
                &t64(&format!("lstm.{j}.bias_ih_l0")),
                &a,
            );
            let gh = dense(
                &t64(&format!("lstm.{j}.weight_hh_l0")),
                &t64(&format!("lstm.{j}.bias_hh_l0")),
                &h[j],
            );
            let g: Vec<f64> = gi.iter().zip(&gh).map(|(a, b)| a + b).collect();
            for u in 0..hid {
                let (ig, fg, gg, og) = (
                    sig(g[u]),
                    sig(g[hid + u]),
                    g[2 * hid + u].tanh(),
                    sig(g[3 * hid + u]),
                );
                c[j][u] = fg * c[j][u] + ig * gg;
                h[j][u] = og * c[j][u].tanh();
            }
            a = h[j].clone();
        }
        for i in 0..=cfg.post.len() {
            a = dense(
                &t64(&format!("post.{i}.weight")),
                &t64(&format!("post.{i}.bias")),
                &a,
            );
            if i < cfg.post.len() {
                a = a.into_iter().map(f64::tanh).collect();
            }
        }
        outs.push(a);
    }
    outs
}

fn tiny_config() -> RnnpbConfig {
    RnnpbConfig {
        n_state: 2,
        n_command: 1,
        n_pb: 2,
        pre: vec![6, 5],
        lstm: vec![4, 3],
        post: vec![5, 6],
    }
}

fn random_episodes(lengths: &[usize], seed: u64) -> Vec<Episode> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    lengths
        .iter()
        .enumerate()
        .map(|(k, &len)| Episode {
            id: format!("ep{k}"),
            labels: BTreeMap::new(),
            state: (0..len)
                .map(|_| vec![rng.random_range(-2.0..2.0), rng.random_range(0.0..50.0)])
                .collect(),
            command: (0..len).map(|_| vec![rng.random_range(0.2..0.4)]).collect(),
        })
        .collect()
}

/// The training loss computed with the f64 reference.
fn reference_loss(trainer: &Trainer, episodes: &[Episode], params: &Params, pb: &[f64]) -> f64 {
    let d = trainer.config.pb_dim;
    let norm = &trainer.normalizer;
    let n_x = norm.len();
    let mut sse = 0.0;
    let mut count = 0usize;
    for (k, ep) in episodes.iter().enumerate() {
        let z: Vec<Vec<f64>> = (0..ep.len())
            .map(|t| {
                let x = ep.x(t);
                (0..n_x)
                    .map(|c| (x[c] - norm.mean[c]) / norm.std[c])
                    .collect()
            })
            .collect();
        let inputs: Vec<Vec<f64>> = z
            .iter()
            .map(|zt| {
                let mut v = zt.clone();
                v.extend_from_slice(&pb[k * d..(k + 1) * d]);
                v
            })
            .collect();
        let y = reference_forward(params, &inputs);
        for t in 0..ep.len() - 1 {
            for c in 0..n_x {
                let e = y[t][c] - z[t + 1][c];
                sse += e * e;
                count += 1;
            }
        }
    }
    sse / count as f64
}

#[test]
fn tanh_fast_matches_std_within_6e_7() {
    let mut worst = 0.0f32;
    for i in -200_000..=200_000 {
        let x = i as f32 * 1e-4;
        worst = worst.max((tanh_fast(x) - x.tanh()).abs());
    }
    assert!(worst < 6e-7, "max |tanh_fast - tanh| = {worst}");
    assert_eq!(tanh_fast(50.0), 1.0);
    assert_eq!(tanh_fast(-50.0), -1.0);
    assert!((sigmoid_fast(0.0) - 0.5).abs() < 1e-7);
}

#[test]
#[allow(clippy::needless_range_loop)]
fn forward_seq_and_forward_step_match_the_f64_reference() {
    let cfg = tiny_config();
    let params = Params::init_pytorch(&cfg, 3);
    let engine = Engine::new(params.clone());
    let (bsz, steps) = (2, 5);
    let mut ws = engine.workspace(bsz, steps);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for v in ws.x0.iter_mut() {
        *v = rng.random_range(-1.5..1.5);
    }
    let x0 = ws.x0.clone();
    engine.forward_seq(&mut ws, steps);
    let seq_out = ws.output().to_vec();
    let mut ws2 = engine.workspace(bsz, steps);
    ws2.x0.copy_from_slice(&x0);
    for t in 0..steps {
        engine.forward_step(&mut ws2, t);
    }
    let n_in = cfg.n_in();
    let n_x = cfg.n_x();
    for b in 0..bsz {
        let inputs: Vec<Vec<f64>> = (0..steps)
            .map(|t| {
                let r = t * bsz + b;
                x0[r * n_in..(r + 1) * n_in]
                    .iter()
                    .map(|&v| v as f64)
                    .collect()
            })
            .collect();
        let want = reference_forward(&params, &inputs);
        for t in 0..steps {
            let r = t * bsz + b;
            for c in 0..n_x {
                let got = seq_out[r * n_x + c] as f64;
                assert!(
                    (got - want[t][c]).abs() < 1e-5,
                    "seq b{b} t{t} c{c}: {got} vs {}",
                    want[t][c]
                );
                let step = ws2.output()[r * n_x + c] as f64;
                assert!((step - want[t][c]).abs() < 1e-5, "step b{b} t{t} c{c}");
            }
        }
    }
}

#[test]
fn training_gradients_match_finite_differences() {
    let lengths = [5, 3, 4];
    let episodes = random_episodes(&lengths, 1);
    let config = TrainConfig {
        epochs: 1,
        lr: 1e-3,
        seed: 5,
        pb_dim: 2,
        threads: None,
        plateau: None,
        // The reference loss below feeds the clean inputs.
        input_noise_z: 0.0,
        precision: crate::model::engine::Precision::F32,
    };
    let mut trainer = Trainer::new(&episodes, 2, config);
    // Swap in the tiny network so finite differences are cheap and exact.
    let params = Params::init_pytorch(&tiny_config(), 11);
    let norm = trainer.normalizer.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let pb: Vec<f32> = (0..lengths.len() * 2)
        .map(|_| rng.random_range(-0.5..0.5))
        .collect();
    trainer = Trainer::with_state(
        &episodes,
        params.clone(),
        pb.clone(),
        norm,
        trainer.config.clone(),
    );
    let (loss, gw, gp) = trainer.gradients();
    // Buffers are reused without clearing: a second pass must give the same.
    let (loss2, gw2, gp2) = trainer.gradients();
    assert_eq!((loss, &gw, &gp), (loss2, &gw2, &gp2));
    let pb64: Vec<f64> = pb.iter().map(|&v| v as f64).collect();
    let ref_loss = reference_loss(&trainer, &episodes, &params, &pb64);
    assert!(
        (loss - ref_loss).abs() < 1e-5 * ref_loss.max(1.0),
        "{loss} vs {ref_loss}"
    );

    let h = 1e-4;
    let check = |analytic: f64, numeric: f64, what: &str| {
        let tol = 2e-3 * numeric.abs().max(analytic.abs()) + 2e-5;
        assert!(
            (analytic - numeric).abs() <= tol,
            "{what}: analytic {analytic} vs numeric {numeric}"
        );
    };
    // Some entries of every tensor.
    for slot in &params.slots {
        for pick in 0..4 {
            let i = slot.offset + (pick * 7919 + 13) % slot.len;
            let mut plus = params.clone();
            plus.data[i] += h as f32;
            let mut minus = params.clone();
            minus.data[i] -= h as f32;
            let actual_h = (plus.data[i] as f64 - minus.data[i] as f64) / 2.0;
            let num = (reference_loss(&trainer, &episodes, &plus, &pb64)
                - reference_loss(&trainer, &episodes, &minus, &pb64))
                / (2.0 * actual_h);
            check(
                gw[i] as f64,
                num,
                &format!("{}[{}]", slot.name, i - slot.offset),
            );
        }
    }
    for i in 0..pb.len() {
        let mut plus = pb64.clone();
        plus[i] += h;
        let mut minus = pb64.clone();
        minus[i] -= h;
        let num = (reference_loss(&trainer, &episodes, &params, &plus)
            - reference_loss(&trainer, &episodes, &params, &minus))
            / (2.0 * h);
        check(gp[i] as f64, num, &format!("p[{i}]"));
    }
}

#[test]
fn training_lowers_the_loss() {
    let episodes = random_episodes(&[12, 12, 10], 4);
    let mut trainer = Trainer::new(
        &episodes,
        2,
        TrainConfig {
            epochs: 60,
            lr: 1e-3,
            seed: 1,
            pb_dim: 2,
            threads: None,
            plateau: None,
            input_noise_z: crate::model::train::DEFAULT_INPUT_NOISE_Z,
            precision: crate::model::engine::Precision::F32,
        },
    );
    let first = trainer.loss();
    let cancel = std::sync::atomic::AtomicBool::new(false);
    assert!(trainer.run(&cancel, |_, _| true));
    let last = trainer.loss();
    assert!(last < 0.7 * first, "loss {first} -> {last}");
    assert_eq!(trainer.loss_history.len(), 60);
}

#[test]
fn a_converged_run_stops_early_and_ends_at_its_best_epoch() {
    use crate::model::train::Plateau;
    let episodes = random_episodes(&[12, 12, 10], 4);
    let epochs = 4000;
    let mut trainer = Trainer::new(
        &episodes,
        2,
        TrainConfig {
            epochs,
            // A rate high enough that the loss stalls and oscillates.
            lr: 1e-2,
            seed: 1,
            pb_dim: 2,
            threads: None,
            plateau: Some(Plateau {
                patience: 25,
                factor: 0.5,
                min_rel_gain: 0.01,
                max_cuts: 2,
            }),
            // Clean inputs, so the best epoch's loss can be measured again.
            input_noise_z: 0.0,
            precision: crate::model::engine::Precision::F32,
        },
    );
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let mut lrs = Vec::new();
    assert!(trainer.run(&cancel, |_, p| {
        lrs.push(p.lr);
        true
    }));
    let run = trainer.loss_history.len();
    assert!(trainer.convergence.converged, "ran all {run} epochs");
    assert!(run < epochs, "{run} epochs");
    // Two cuts, each halving both rates.
    assert_eq!(trainer.convergence.cuts, 2);
    assert_eq!(trainer.adam.lr, 2.5e-3);
    assert_eq!(trainer.adam_pb.lr, 2.5e-3);
    assert!(lrs.windows(2).all(|w| w[1] <= w[0]));
    // The weights the run ends with are its best epoch's, not its last.
    let best = trainer.convergence.best_loss;
    assert!(trainer.loss_history.iter().all(|&l| l >= best));
    assert_eq!(trainer.loss(), best);
    assert_eq!(trainer.final_loss(), best);
}

#[test]
fn input_noise_is_drawn_anew_each_epoch_and_the_same_within_one() {
    let episodes = random_episodes(&[6, 4, 5], 3);
    let trainer = |input_noise_z| {
        Trainer::new(
            &episodes,
            2,
            TrainConfig {
                epochs: 3,
                // No step moves the weights, so only the draws change.
                lr: 0.0,
                seed: 4,
                pb_dim: 2,
                threads: Some(1),
                plateau: None,
                input_noise_z,
                precision: crate::model::engine::Precision::F32,
            },
        )
    };
    let clean = trainer(0.0).loss();
    let mut noisy = trainer(0.1);
    let epoch0 = noisy.loss();
    assert_eq!(noisy.loss(), epoch0, "one epoch, one draw");
    assert_ne!(epoch0, clean, "the inputs are noisy");
    assert_eq!(noisy.step(), epoch0, "the step trains on the same draw");
    let epoch1 = noisy.loss();
    assert_ne!(epoch1, epoch0, "the next epoch draws anew");
    // The same seed draws the same noise in another run.
    let mut again = trainer(0.1);
    again.step();
    assert_eq!(again.loss(), epoch1);
}

#[test]
fn sharded_training_gradients_equal_single_thread_ones() {
    let episodes = random_episodes(&[6, 4, 5, 6, 3], 8);
    let grads = |threads| {
        let config = TrainConfig {
            epochs: 1,
            lr: 1e-3,
            seed: 2,
            pb_dim: 2,
            threads: Some(threads),
            plateau: None,
            // Each episode's noise is its own, whatever the shards.
            input_noise_z: 0.1,
            precision: crate::model::engine::Precision::F32,
        };
        let mut trainer = Trainer::new(&episodes, 2, config);
        trainer.gradients()
    };
    let (l1, w1, p1) = grads(1);
    for threads in [2, 3, 5] {
        let (l, w, p) = grads(threads);
        assert!(
            (l - l1).abs() <= 1e-6 * l1,
            "{threads} threads: loss {l} vs {l1}"
        );
        let max = w1.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let diff = w
            .iter()
            .zip(&w1)
            .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            diff <= 1e-5 * max,
            "{threads} threads: weight grads differ by {diff} (max {max})"
        );
        assert_eq!(p.len(), p1.len());
        for (a, b) in p.iter().zip(&p1) {
            assert!(
                (a - b).abs() <= 1e-5 * b.abs().max(1e-3),
                "{threads} threads: p grad {a} vs {b}"
            );
        }
    }
}

/// The training gradient with the large products in bf16 against f32, at the
/// same weights. Each bf16 product is off by at most 2^-7 of its terms'
/// magnitude (see `kernels/bf16/tests.rs`), and the rounding errors of its
/// terms are independent, so typically far less; a forward and backward
/// chain of about 20 products adds up to at most 20 x 2^-7 = 16% in the
/// worst case, a few percent in practice: the tolerance is 5% of the f32
/// gradient's norm for the weights and the `p_k`, 1% of the loss.
#[test]
fn bf16_training_gradient_is_close_to_f32() {
    use crate::model::engine::Precision;
    if !Precision::bf16_available() {
        eprintln!("skipped: no AVX-512 BF16 on this CPU, so the bf16 setting runs f32");
        return;
    }
    let episodes = random_episodes(&[60, 55, 60, 48], 3);
    let run = |precision| {
        let config = TrainConfig {
            epochs: 1,
            seed: 4,
            threads: Some(2),
            plateau: None,
            input_noise_z: 0.0,
            precision,
            ..TrainConfig::default()
        };
        let mut trainer = Trainer::new(&episodes, 2, config);
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        for p in &mut trainer.pb {
            *p = rng.random_range(-0.5..0.5);
        }
        trainer.gradients()
    };
    let (l32, gw32, gp32) = run(Precision::F32);
    let (l16, gw16, gp16) = run(Precision::Bf16);
    let rel = |a: &[f32], b: &[f32]| {
        let d: f64 = a.iter().zip(b).map(|(x, y)| ((x - y) as f64).powi(2)).sum();
        let n: f64 = a.iter().map(|x| (*x as f64).powi(2)).sum();
        (d / n).sqrt()
    };
    let (ew, ep, el) = (
        rel(&gw32, &gw16),
        rel(&gp32, &gp16),
        (l16 - l32).abs() / l32,
    );
    eprintln!("bf16 vs f32: weight gradient {ew:.2e}, p_k gradient {ep:.2e}, loss {el:.2e}");
    assert!(ew > 0.0, "the bf16 setting ran f32 products");
    assert!(ew < 0.05, "weight gradient off by {ew:.3e} of its norm");
    assert!(ep < 0.05, "p_k gradient off by {ep:.3e} of its norm");
    assert!(el < 0.01, "loss off by {el:.3e}");
}
