//! The engine against candle autograd: training-mode outputs, loss,
//! gradients, running statistics, one Adam step, and the folded encoder.

use candle_core::{DType, Device, ModuleT, Tensor};
use candle_nn::VarBuilder;

use super::*;
use crate::model::autoencoder::{reconstruction_loss, AeTrainer, Autoencoder, AutoencoderConfig};

const B: usize = 8;

/// Gradient tolerance against candle autograd in f64, relative to each
/// tensor's largest gradient. The engine stays within ~1e-5 (its batch-norm
/// sums are blocked into f64); candle in f32 is itself off by up to ~1.3e-3
/// (printed next to it), which is why the reference is f64.
const GRAD_TOL: f32 = 1e-4;

/// A layer bias right before a batch norm: its exact gradient is zero, so
/// both implementations hold rounding noise there (and Adam turns that noise
/// into full-size random steps, harmless since the batch norm removes it).
/// The latent bias is one too: it shifts `z`, `dec.fc0` maps the shift to a
/// constant, and `dec.fc0`'s batch norm removes it.
fn is_dead_bias(params: &AeParams, name: &str) -> bool {
    name == "enc.fc1.bias"
        || (name.ends_with(".bias")
            && !name.ends_with("bn.bias")
            && params
                .slot_index(&name.replace(".bias", ".bn.weight"))
                .is_some())
}

fn images(cfg: &AutoencoderConfig, b: usize, seed: u64) -> Vec<f32> {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..b * cfg.image_len())
        .map(|_| rng.random::<f32>())
        .collect()
}

/// `max |a - b| <= tol * max |b|` (a relative error on the tensor's scale).
fn assert_close(name: &str, found: &[f32], want: &[f32], tol: f32) -> f32 {
    assert_eq!(found.len(), want.len(), "{name}: length");
    let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-30);
    let err = found
        .iter()
        .zip(want)
        .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
    assert!(
        err <= tol * scale,
        "{name}: max error {err} vs scale {scale}"
    );
    err / scale
}

/// Candle autograd gradients of the MSE loss in `dtype` (F64 gives the
/// reference the f32 implementations are measured against), by tensor name.
fn candle_grads(
    params: &AeParams,
    x: &[f32],
    dtype: DType,
) -> std::collections::HashMap<String, Vec<f32>> {
    let dev = Device::Cpu;
    let varmap = candle_nn::VarMap::new();
    {
        let mut data = varmap.data().lock().unwrap();
        for (name, t) in params.to_tensors(&dev).unwrap() {
            let v = candle_core::Var::from_tensor(&t.to_dtype(dtype).unwrap()).unwrap();
            data.insert(name, v);
        }
    }
    let cfg = &params.config;
    let model = Autoencoder::new(cfg, VarBuilder::from_varmap(&varmap, dtype, &dev)).unwrap();
    let xt = Tensor::from_slice(x, (x.len() / cfg.image_len(), 3, 96, 96), &dev)
        .unwrap()
        .to_dtype(dtype)
        .unwrap();
    let loss = reconstruction_loss(&model.forward_t(&xt, true).unwrap(), &xt).unwrap();
    let grads = loss.backward().unwrap();
    let data = varmap.data().lock().unwrap();
    data.iter()
        .filter_map(|(name, var)| {
            let g = grads.get(var.as_tensor())?;
            let v = g.to_dtype(DType::F32).unwrap().flatten_all().unwrap();
            Some((name.clone(), v.to_vec1::<f32>().unwrap()))
        })
        .collect()
}

#[test]
fn forward_and_gradients_match_candle() {
    let dev = Device::Cpu;
    let cfg = AutoencoderConfig::paper();
    let params = AeParams::init_pytorch(&cfg, 3);
    let x = images(&cfg, B, 4);

    let varmap = params.to_varmap(&dev).unwrap();
    let model = Autoencoder::new(&cfg, VarBuilder::from_varmap(&varmap, DType::F32, &dev)).unwrap();
    let xt = Tensor::from_slice(&x, (B, 3, 96, 96), &dev).unwrap();
    let z_c = model.encode(&xt, true).unwrap();
    let recon = model.decode(&z_c, true).unwrap();
    let loss = reconstruction_loss(&recon, &xt).unwrap();
    let grads = loss.backward().unwrap();

    let mut eng = Engine::new(params.clone(), 1e-3);
    let mut ws = eng.workspace(B);
    eng.load(&mut ws, &x).unwrap();
    let loss_e = eng.forward_train(&mut ws);
    eng.backward(&mut ws);

    let loss_c = loss.to_scalar::<f32>().unwrap();
    assert!(
        (loss_e - loss_c).abs() <= 1e-5 * loss_c,
        "loss {loss_e} vs {loss_c}"
    );
    let out_c = recon.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    assert_close("reconstruction", &eng.output(&ws), &out_c, 1e-4);
    // The latent went through the encoder twice in candle (encode, then
    // forward); running statistics moved once per call, so compare the
    // code itself only.
    let zc = z_c.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    assert_close("latent", &eng.latent(&ws), &zc, 1e-4);

    let data = varmap.data().lock().unwrap();
    for slot in params
        .slots
        .iter()
        .filter(|s| crate::model::autoencoder::is_running_stat(&s.name))
    {
        // Running statistics after one training forward.
        let want = data[&slot.name].as_tensor().flatten_all().unwrap();
        let found = &eng.params.data[slot.offset..slot.offset + slot.len];
        assert_close(&slot.name, found, &want.to_vec1::<f32>().unwrap(), 1e-4);
    }
    // Gradients against candle in f64 (the reference), next to candle in f32.
    let reference = candle_grads(&params, &x, DType::F64);
    let mut worst = 0.0f32;
    for slot in &params.slots {
        if crate::model::autoencoder::is_running_stat(&slot.name) {
            continue;
        }
        let g = grads
            .get(data[&slot.name].as_tensor())
            .unwrap_or_else(|| panic!("no candle gradient for {}", slot.name));
        let f32_candle = g.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let want = &reference[&slot.name];
        let found = &ws.grads[slot.offset..slot.offset + slot.len];
        // A bias right before a batch norm has a zero gradient in exact
        // arithmetic: all sides are rounding noise; compare on the scale
        // of the layer's weight gradient instead.
        if is_dead_bias(&params, &slot.name) {
            let wname = slot
                .name
                .replace(".bias", ".weight")
                .replace("enc.fc1", "dec.fc0");
            let wscale = reference[&wname].iter().fold(0.0f32, |m, v| m.max(v.abs()));
            for (a, b) in found.iter().zip(want) {
                assert!((a - b).abs() <= 1e-3 * wscale, "{}: {a} vs {b}", slot.name);
            }
            continue;
        }
        let e = assert_close(&slot.name, found, want, GRAD_TOL);
        let ec = assert_close(&slot.name, &f32_candle, want, 1.0);
        println!(
            "{:24} relative error vs f64: engine {e:.1e}, candle f32 {ec:.1e}",
            slot.name
        );
        worst = worst.max(e);
    }
    println!("worst relative gradient error: {worst:e}");
}

#[test]
fn train_steps_track_candle() {
    let dev = Device::Cpu;
    let cfg = AutoencoderConfig::paper();
    let params = AeParams::init_pytorch(&cfg, 5);
    let x = images(&cfg, B, 6);
    let mut tr = AeTrainer::new(&params, 1e-3, &dev).unwrap();
    let xt = Tensor::from_slice(&x, (B, 3, 96, 96), &dev).unwrap();
    let mut eng = Engine::new(params, 1e-3);
    let mut ws = eng.workspace(B);
    for _ in 0..2 {
        let lc = tr.step(&xt).unwrap();
        let le = eng.train_step(&mut ws, &x).unwrap();
        assert!((lc - le).abs() <= 1e-4 * lc, "loss {le} vs {lc}");
    }
    let after = tr.params().unwrap();
    // Adam's first steps move every weight by about lr = 1e-3 whatever the
    // size of its gradient, so a weight whose gradient is rounding-level
    // near zero may step either way in the two implementations. Candle's own f32
    // gradients are off by up to ~1e-3 (see the gradient test), enough to
    // flip such steps. So require only a mean difference under 1e-4 (5% of
    // two steps; 2e-5 to 5e-5 is typical); the count of values off by more
    // than 1e-4 is printed. The optimiser
    // itself is checked exactly in `adam_matches_candle_adamw_on_fixed_gradients`.
    // The running means follow the (noise-driven) dead biases, so they are
    // left out too; the gradient test checks them after one forward.
    let skip = |n: &str| is_dead_bias(&after, n) || n.ends_with("running_mean");
    for slot in after.slots.iter().filter(|s| !skip(&s.name)) {
        let c = &after.data[slot.offset..slot.offset + slot.len];
        let e = &eng.params.data[slot.offset..slot.offset + slot.len];
        if slot.name.ends_with("running_var") {
            // Not an Adam move: statistics of order 1, compared relatively.
            assert_close(&slot.name, e, c, 1e-3);
            continue;
        }
        let off = c
            .iter()
            .zip(e)
            .filter(|(a, b)| (*a - *b).abs() > 1e-4)
            .count();
        let mean = c.iter().zip(e).map(|(a, b)| (a - b).abs()).sum::<f32>() / slot.len as f32;
        println!(
            "{:24} {off} of {} moves differ by > 1e-4; mean difference {mean:.1e}",
            slot.name, slot.len
        );
        assert!(mean <= 1e-4, "{}: mean difference {mean}", slot.name);
    }
}

#[test]
fn adam_matches_candle_adamw_on_fixed_gradients() {
    use candle_nn::{AdamW, Optimizer, ParamsAdamW};
    let dev = Device::Cpu;
    let mut cfg = AutoencoderConfig::paper();
    cfg.channels = vec![2];
    cfg.image_size = 2;
    cfg.hidden = 2;
    cfg.latent = 1;
    let params = AeParams::init_pytorch(&cfg, 9);
    let n = params.data.len();
    let grads: Vec<f32> = (0..n)
        .map(|i| (1.3 * i as f32).sin() * 10f32.powi(i as i32 % 5 - 3))
        .collect();
    let var = candle_core::Var::from_slice(&params.data, n, &dev).unwrap();
    let g = Tensor::from_slice(&grads, n, &dev).unwrap();
    let lr = 1e-3;
    let mut opt = AdamW::new(
        vec![var.clone()],
        ParamsAdamW {
            lr,
            weight_decay: 0.0,
            ..Default::default()
        },
    )
    .unwrap();
    let mut adam = Adam::new(&params, lr as f32);
    adam.mask.fill(true);
    let mut data = params.data.clone();
    for _ in 0..3 {
        // d/dvar of sum(var * g) is g exactly.
        let loss = var.as_tensor().mul(&g).unwrap().sum_all().unwrap();
        opt.backward_step(&loss).unwrap();
        adam.step(&mut data, &grads);
    }
    let want = var.as_tensor().to_vec1::<f32>().unwrap();
    for (a, b) in data.iter().zip(&want) {
        assert!((a - b).abs() <= 1e-6, "{a} vs {b}");
    }
}

#[test]
fn folded_encoder_matches_candle_eval() {
    let dev = Device::Cpu;
    let cfg = AutoencoderConfig::paper();
    let params = crate::model::autoencoder::tests::golden_params(&cfg);
    let map = params.to_tensors(&dev).unwrap();
    let model = Autoencoder::new(&cfg, VarBuilder::from_tensors(map, DType::F32, &dev)).unwrap();
    let mut enc = FoldedEncoder::new(&params).unwrap();
    let mut rng = rand::rng();
    let frame: Vec<u8> = (0..cfg.image_len()).map(|_| rng.random()).collect();
    let want: [f32; 12] = model.encode_one(&frame, &dev).unwrap();
    let found: [f32; 12] = enc.encode_one(&frame).unwrap();
    assert_close("folded latent", &found, &want, 1e-4);
    let full = model.forward_t(
        &Tensor::zeros((1, 3, 96, 96), DType::F32, &dev).unwrap(),
        false,
    );
    assert!(full.is_ok());
    assert!(matches!(
        enc.encode_one::<12>(&frame[1..]),
        Err(AeError::ImageSize { .. })
    ));
    assert!(matches!(
        enc.encode_one::<3>(&frame),
        Err(AeError::LatentDim { .. })
    ));
}
