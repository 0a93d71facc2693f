//! The hand-written engine against the candle module on the paper-size
//! network: outputs, the training gradient (every weight and every `p_k`,
//! with a padded, masked batch) and the stepwise backward path.
//!
//! Rows of the engine's buffers are time-major (`row = t * batch + b`); the
//! candle tensors are batch-major (`[B, T, C]`).

use std::collections::BTreeMap;

use candle_core::{DType, Device, Module, Tensor, Var};
use candle_nn::VarBuilder;
use kata::episode::Episode;
use kata::model::dataset::{fit_normalizer, Batch};
use kata::model::engine::{Engine, Params, Workspace};
use kata::model::rnnpb::{grads_to_params, varmap_from_params, Rnnpb, RnnpbConfig};
use kata::model::train::{TrainConfig, Trainer};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const BATCH: usize = 3;
const STEPS: usize = 8;
const N_STATE: usize = 4;
const N_COMMAND: usize = 3;
const N_PB: usize = 2;

fn paper() -> RnnpbConfig {
    RnnpbConfig::paper(N_STATE, N_COMMAND, N_PB)
}

fn uniform(rng: &mut ChaCha8Rng, n: usize, bound: f32) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-bound..bound)).collect()
}

/// Time-major `[T, B, C]` rows -> batch-major `[B, T, C]`.
fn to_batch_major(rows: &[f32], batch: usize, steps: usize, width: usize) -> Vec<f32> {
    let mut out = vec![0.0; rows.len()];
    for t in 0..steps {
        for b in 0..batch {
            let src = (t * batch + b) * width;
            let dst = (b * steps + t) * width;
            out[dst..dst + width].copy_from_slice(&rows[src..src + width]);
        }
    }
    out
}

fn max_abs(v: &[f32]) -> f32 {
    v.iter().fold(0.0f32, |m, x| m.max(x.abs()))
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()))
}

/// `max|a - b| <= rel * max|b| + abs`, naming `what` on failure.
fn assert_close(what: &str, a: &[f32], b: &[f32], rel: f32, abs: f32) {
    let diff = max_abs_diff(a, b);
    let scale = max_abs(b);
    eprintln!("{what}: max|diff| = {diff:e}, max|candle| = {scale:e}");
    assert!(
        diff <= rel * scale + abs,
        "{what}: max|engine - candle| = {diff:e}, max|candle| = {scale:e} \
         (allowed {rel:e} * max + {abs:e})"
    );
}

/// Random teacher-forced inputs `(z_t, p_b)` for every row, time-major.
fn random_inputs(ws: &mut Workspace, rng: &mut ChaCha8Rng) {
    let n = ws.x0.len();
    ws.x0.copy_from_slice(&uniform(rng, n, 1.5));
}

#[test]
fn forward_seq_matches_candle_on_the_paper_network() {
    let cfg = paper();
    let params = Params::init_pytorch(&cfg, 11);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let engine = Engine::new(params.clone());
    let mut ws = engine.workspace(BATCH, STEPS);
    random_inputs(&mut ws, &mut rng);
    engine.forward_seq(&mut ws, STEPS);

    let dev = Device::Cpu;
    let model = Rnnpb::from_params(&params, &dev).unwrap();
    let x = to_batch_major(&ws.x0, BATCH, STEPS, cfg.n_in());
    let x = Tensor::from_vec(x, (BATCH, STEPS, cfg.n_in()), &dev).unwrap();
    let y = model.forward(&x).unwrap();
    let y: Vec<f32> = y.flatten_all().unwrap().to_vec1().unwrap();

    let ours = to_batch_major(ws.output(), BATCH, STEPS, cfg.n_x());
    assert!(max_abs(&y) > 1e-3, "candle output is trivially small");
    assert_close("forward_seq output", &ours, &y, 0.0, 1e-4);

    // The (z, p) entry point gives the same as the concatenated input.
    let z: Vec<f32> = to_batch_major(&ws.x0, BATCH, STEPS, cfg.n_in())
        .chunks_exact(cfg.n_in())
        .flat_map(|r| r[..cfg.n_x()].to_vec())
        .collect();
    let z = Tensor::from_vec(z, (BATCH, STEPS, cfg.n_x()), &dev).unwrap();
    let p: Vec<f32> = (0..BATCH)
        .flat_map(|b| ws.x0[b * cfg.n_in() + cfg.n_x()..(b + 1) * cfg.n_in()].to_vec())
        .collect();
    // forward_seq repeats p at every step; make x0 agree before comparing.
    let mut ws2 = engine.workspace(BATCH, STEPS);
    ws2.x0.copy_from_slice(&ws.x0);
    for t in 0..STEPS {
        for b in 0..BATCH {
            let row = (t * BATCH + b) * cfg.n_in();
            ws2.x0[row + cfg.n_x()..row + cfg.n_in()].copy_from_slice(&p[b * N_PB..(b + 1) * N_PB]);
        }
    }
    engine.forward_seq(&mut ws2, STEPS);
    let p = Tensor::from_vec(p, (BATCH, N_PB), &dev).unwrap();
    let y2: Vec<f32> = model
        .forward_seq(&z, &p)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap();
    let ours2 = to_batch_major(ws2.output(), BATCH, STEPS, cfg.n_x());
    assert_close("forward_seq output, (z, p) input", &ours2, &y2, 0.0, 1e-4);
}

/// Synthetic episodes of lengths 8, 6 and 7 (so the batch is padded and masked).
fn episodes(rng: &mut ChaCha8Rng) -> Vec<Episode> {
    [8usize, 6, 7]
        .iter()
        .enumerate()
        .map(|(k, &len)| {
            let phase = k as f64;
            let state = (0..len)
                .map(|t| {
                    (0..N_STATE)
                        .map(|c| {
                            (0.4 * t as f64 + phase + c as f64).sin()
                                + 0.3 * rng.random_range(-1.0..1.0)
                        })
                        .collect()
                })
                .collect();
            let command = (0..len)
                .map(|t| {
                    (0..N_COMMAND)
                        .map(|c| {
                            50.0 + 20.0 * (0.3 * t as f64 - phase * c as f64).cos()
                                + rng.random_range(-5.0..5.0)
                        })
                        .collect()
                })
                .collect();
            Episode {
                id: format!("ep{k}"),
                labels: BTreeMap::new(),
                state,
                command,
            }
        })
        .collect()
}

#[test]
fn training_gradients_match_candle_autograd() {
    let cfg = paper();
    let params = Params::init_pytorch(&cfg, 5);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let eps = episodes(&mut rng);
    let pb = uniform(&mut rng, BATCH * N_PB, 0.8);
    let normalizer = fit_normalizer(&eps);
    let config = TrainConfig {
        pb_dim: N_PB,
        // The reference below feeds the clean inputs.
        input_noise_z: 0.0,
        ..TrainConfig::default()
    };
    let mut trainer =
        Trainer::with_state(&eps, params.clone(), pb.clone(), normalizer.clone(), config);
    let (loss, g_w, g_pb) = trainer.gradients();

    // The same loss in candle: masked mean squared error between output row
    // t and target z row t + 1, over t < len_b - 1 and every channel.
    let batch = Batch::new(&eps, &normalizer);
    assert_eq!((batch.batch, batch.steps), (BATCH, STEPS));
    let n_x = cfg.n_x();
    let dev = Device::Cpu;
    let varmap = varmap_from_params(&params, &dev).unwrap();
    let model = Rnnpb::new(&cfg, VarBuilder::from_varmap(&varmap, DType::F32, &dev)).unwrap();
    let p = Var::from_tensor(&Tensor::from_vec(pb.clone(), (BATCH, N_PB), &dev).unwrap()).unwrap();
    let z = to_batch_major(&batch.z, BATCH, STEPS, n_x);
    let mut target = vec![0.0f32; BATCH * STEPS * n_x];
    let mut mask = vec![0.0f32; BATCH * STEPS * n_x];
    for b in 0..BATCH {
        for t in 0..batch.lengths[b] - 1 {
            let here = (b * STEPS + t) * n_x;
            let next = (b * STEPS + t + 1) * n_x;
            target[here..here + n_x].copy_from_slice(&z[next..next + n_x]);
            mask[here..here + n_x].fill(1.0);
        }
    }
    let count = batch.n_valid_entries() as f64;
    assert_eq!(count, ((7 + 5 + 6) * n_x) as f64);
    let shape = (BATCH, STEPS, n_x);
    let z = Tensor::from_vec(z, shape, &dev).unwrap();
    let target = Tensor::from_vec(target, shape, &dev).unwrap();
    let mask = Tensor::from_vec(mask, shape, &dev).unwrap();
    let y = model.forward_seq(&z, p.as_tensor()).unwrap();
    let loss_c = (y - target)
        .unwrap()
        .sqr()
        .unwrap()
        .mul(&mask)
        .unwrap()
        .sum_all()
        .unwrap()
        .affine(1.0 / count, 0.0)
        .unwrap();
    let grads = loss_c.backward().unwrap();
    let loss_c = loss_c.to_scalar::<f32>().unwrap() as f64;
    assert!(
        (loss - loss_c).abs() <= 1e-4 * loss_c.abs() + 1e-6,
        "loss: engine {loss}, candle {loss_c}"
    );

    let g_c = grads_to_params(&cfg, &varmap, &grads).unwrap();
    let engine_grads = Params {
        data: g_w,
        ..params.clone()
    };
    for slot in &params.slots {
        let ours = engine_grads.tensor(&slot.name).unwrap();
        let theirs = g_c.tensor(&slot.name).unwrap();
        assert!(
            max_abs(theirs) > 0.0,
            "{}: candle gradient is all zero",
            slot.name
        );
        assert_close(
            &format!("d loss / d {}", slot.name),
            ours,
            theirs,
            1e-3,
            1e-9,
        );
    }
    let g_pb_c: Vec<f32> = grads
        .get(p.as_tensor())
        .expect("p has a gradient")
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap();
    assert_close("d loss / d p", &g_pb, &g_pb_c, 1e-3, 1e-9);
}

#[test]
fn backward_step_matches_backward_seq() {
    let cfg = paper();
    let params = Params::init_pytorch(&cfg, 3);
    let engine = Engine::new(params);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let n_out = BATCH * STEPS * cfg.n_x();
    let d_out = uniform(&mut rng, n_out, 1.0);

    // Whole sequence at once.
    let mut seq = engine.workspace(BATCH, STEPS);
    random_inputs(&mut seq, &mut rng);
    engine.forward_seq(&mut seq, STEPS);
    seq.zero_grads();
    seq.d_output_mut().copy_from_slice(&d_out);
    engine.backward_seq(&mut seq, STEPS, None);

    // Tick by tick, same inputs and output gradient.
    let mut step = engine.workspace(BATCH, STEPS);
    step.x0.copy_from_slice(&seq.x0);
    for t in 0..STEPS {
        engine.forward_step(&mut step, t);
    }
    assert_close(
        "forward_step output",
        step.output(),
        seq.output(),
        0.0,
        1e-5,
    );
    step.zero_grads();
    step.d_output_mut().copy_from_slice(&d_out);
    for t in (0..STEPS).rev() {
        engine.backward_step(&mut step, t);
    }
    assert!(
        max_abs(&seq.dx0) > 0.0,
        "backward_seq input gradient is all zero"
    );
    assert_close(
        "backward_step input gradient",
        &step.dx0,
        &seq.dx0,
        1e-4,
        1e-9,
    );
}
