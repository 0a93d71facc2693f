//! Tests of the candle module: shapes, parameter count, errors, golden values.
#![allow(clippy::excessive_precision)] // golden values pasted as NumPy printed them

use candle_core::{DType, Device, ModuleT, Tensor};
use candle_nn::{VarBuilder, VarMap};

use super::*;
use crate::model::ae_engine::AeParams;

/// The deterministic "golden" tensors: for tensor `k` (in
/// `tensor_shapes` order) and element `i`, `s = sin(0.7 i + k)`; weights and
/// biases `s / sqrt(fan_in)`, batch-norm weight `1 + 0.2 s`, bias `0.1 s`,
/// running mean `0.1 s`, running variance `1 + 0.5 s^2`.
/// (`tests/golden/autoencoder_golden.py` computes the same network in NumPy.)
pub(crate) fn golden_params(cfg: &AutoencoderConfig) -> AeParams {
    let mut p = AeParams::zeros(cfg);
    let layers = cfg.layers();
    for (k, slot) in p.slots.clone().iter().enumerate() {
        let layer = layers
            .iter()
            .find(|l| slot.name.starts_with(&format!("{}.", l.name)))
            .expect("every tensor belongs to a layer");
        let fan_in = match layer.kind {
            LayerKind::Conv => layer.n_in * 9,
            LayerKind::Deconv => layer.n_out * 9,
            LayerKind::Linear => layer.n_in,
        } as f32;
        let suffix = &slot.name[layer.name.len() + 1..];
        for i in 0..slot.len {
            let s = (0.7 * i as f32 + k as f32).sin();
            p.data[slot.offset + i] = match suffix {
                "weight" | "bias" => s / fan_in.sqrt(),
                "bn.weight" => 1.0 + 0.2 * s,
                "bn.bias" => 0.1 * s,
                "bn.running_mean" => 0.1 * s,
                "bn.running_var" => 1.0 + 0.5 * s * s,
                other => panic!("unexpected tensor {other}"),
            };
        }
    }
    p
}

/// `b` golden input images, NCHW: `x[i] = 0.5 + 0.5 sin(0.37 i)`.
pub(crate) fn golden_input(cfg: &AutoencoderConfig, b: usize) -> Vec<f32> {
    (0..b * cfg.image_len())
        .map(|i| 0.5 + 0.5 * (0.37 * i as f32).sin())
        .collect()
}

fn golden_model(device: &Device) -> Autoencoder {
    let cfg = AutoencoderConfig::paper();
    let map = golden_params(&cfg).to_tensors(device).unwrap();
    Autoencoder::new(&cfg, VarBuilder::from_tensors(map, DType::F32, device)).unwrap()
}

fn close(found: &[f32], want: &[f32], tol: f32) {
    assert_eq!(found.len(), want.len());
    for (i, (f, w)) in found.iter().zip(want).enumerate() {
        assert!(
            (f - w).abs() <= tol * w.abs().max(1e-2),
            "value {i}: found {f}, expected {w}"
        );
    }
}

#[test]
fn parameter_count_is_about_1_98_million() {
    let cfg = AutoencoderConfig::paper();
    let n = cfg.n_params();
    println!("autoencoder parameters: {n}");
    assert_eq!(n, 1_980_687);
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    Autoencoder::new(&cfg, vb).unwrap();
    let trained: usize = trained_vars(&varmap)
        .unwrap()
        .iter()
        .map(|v| v.elem_count())
        .sum();
    assert_eq!(trained, n);
    let names: Vec<String> = cfg.tensor_shapes().into_iter().map(|(n, _)| n).collect();
    let mut in_map: Vec<String> = varmap.data().lock().unwrap().keys().cloned().collect();
    in_map.sort();
    let mut sorted = names.clone();
    sorted.sort();
    assert_eq!(
        in_map, sorted,
        "the VarMap holds exactly the documented tensors"
    );
}

#[test]
fn every_stage_has_the_documented_shape() {
    let dev = Device::Cpu;
    let cfg = AutoencoderConfig::paper();
    let varmap = VarMap::new();
    let ae = Autoencoder::new(&cfg, VarBuilder::from_varmap(&varmap, DType::F32, &dev)).unwrap();
    let x = Tensor::rand(0f32, 1f32, (2, 3, 96, 96), &dev).unwrap();
    let mut h = x.clone();
    let sides = [48, 24, 12, 6, 3];
    for (i, layer) in ae.encoder.iter().take(5).enumerate() {
        h = layer.forward_t(&h, true).unwrap();
        assert_eq!(h.dims(), &[2, cfg.channels[i], sides[i], sides[i]]);
    }
    let h = h.flatten_from(1).unwrap();
    assert_eq!(h.dims(), &[2, 2304]);
    let h = ae.encoder[5].forward_t(&h, true).unwrap();
    assert_eq!(h.dims(), &[2, 256]);
    let z = ae.encoder[6].forward_t(&h, true).unwrap();
    assert_eq!(z.dims(), &[2, 12]);
    assert_eq!(ae.encode(&x, false).unwrap().dims(), &[2, 12]);
    let h = ae.decoder[0].forward_t(&z, true).unwrap();
    assert_eq!(h.dims(), &[2, 256]);
    let h = ae.decoder[1].forward_t(&h, true).unwrap();
    assert_eq!(h.dims(), &[2, 2304]);
    let mut h = h.reshape((2, 256, 3, 3)).unwrap();
    let chans = [128, 64, 32, 16, 3];
    let sides = [6, 12, 24, 48, 96];
    for (i, layer) in ae.decoder.iter().skip(2).enumerate() {
        h = layer.forward_t(&h, true).unwrap();
        assert_eq!(h.dims(), &[2, chans[i], sides[i], sides[i]]);
    }
    let y = ae.forward_t(&x, true).unwrap();
    assert_eq!(y.dims(), &[2, 3, 96, 96]);
    let v = y.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    assert!(v.iter().all(|&p| p > 0.0 && p < 1.0), "sigmoid output");
}

#[test]
fn bad_config_and_wrong_sized_frames_are_errors() {
    let mut cfg = AutoencoderConfig::paper();
    cfg.image_size = 100;
    assert!(matches!(cfg.validate(), Err(AeError::Config(_))));
    let dev = Device::Cpu;
    let ae = golden_model(&dev);
    let short = vec![0u8; 96 * 96 * 3 - 1];
    assert!(matches!(
        ae.encode_one::<12>(&short, &dev),
        Err(AeError::ImageSize {
            expected: 27648,
            found: 27647
        })
    ));
    let frame = vec![7u8; 96 * 96 * 3];
    assert!(matches!(
        ae.encode_one::<11>(&frame, &dev),
        Err(AeError::LatentDim {
            expected: 12,
            found: 11
        })
    ));
    let z: [f32; 12] = ae.encode_one(&frame, &dev).unwrap();
    let x = Tensor::full(7.0f32 / 255.0, (1, 3, 96, 96), &dev).unwrap();
    let want = ae
        .encode(&x, false)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    close(&z, &want, 1e-6);
}

/// Golden values from `python3 tests/golden/autoencoder_golden.py` (an independent NumPy
/// forward in float64 of the same tensors and input; not from this code).
const GOLDEN_Y_INDEX: [usize; 6] = [0, 1000, 9216 + 4321, 27647, 27648 + 777, 55295];
const GOLDEN_EVAL_Z: [[f32; 12]; 2] = [
    [
        -1.038687e+00,
        8.422713e-01,
        -6.315908e-01,
        5.519813e-01,
        -2.467660e-01,
        1.269485e-01,
        6.848656e-02,
        -3.399151e-01,
        4.142413e-01,
        -6.973208e-01,
        8.303234e-01,
        -9.454142e-01,
    ],
    [
        -1.019783e+00,
        8.256128e-01,
        -6.174558e-01,
        5.406056e-01,
        -2.383392e-01,
        1.216093e-01,
        7.064626e-02,
        -3.388607e-01,
        4.099898e-01,
        -6.899434e-01,
        8.199431e-01,
        -9.322077e-01,
    ],
];
const GOLDEN_EVAL_Y: [f32; 6] = [
    5.304155e-01,
    5.143183e-01,
    4.484432e-01,
    5.070855e-01,
    5.603454e-01,
    5.070855e-01,
];
const GOLDEN_EVAL_LOSS: f32 = 1.28628988e-01;
const GOLDEN_TRAIN_Z: [[f32; 12]; 2] = [
    [
        -9.645002e-01,
        8.166620e-01,
        -6.550321e-01,
        6.240695e-01,
        -3.662981e-01,
        2.918033e-01,
        -1.391693e-01,
        -9.305184e-02,
        1.322330e-01,
        -3.848996e-01,
        4.926904e-01,
        -5.884783e-01,
    ],
    [
        -9.949212e-01,
        8.717524e-01,
        -7.338300e-01,
        7.252775e-01,
        -4.882275e-01,
        4.325268e-01,
        -2.961495e-01,
        7.768448e-02,
        -4.936252e-02,
        -1.954463e-01,
        2.985468e-01,
        -3.926402e-01,
    ],
];
const GOLDEN_TRAIN_Y: [f32; 6] = [
    5.154617e-01,
    5.020621e-01,
    4.752987e-01,
    5.404429e-01,
    5.130339e-01,
    5.404429e-01,
];
const GOLDEN_TRAIN_LOSS: f32 = 1.62487224e-01;

#[test]
fn golden_values_match_an_independent_numpy_forward() {
    let dev = Device::Cpu;
    let cfg = AutoencoderConfig::paper();
    let x = Tensor::from_vec(golden_input(&cfg, 2), (2, 3, 96, 96), &dev).unwrap();
    for (train, gz, gy, gl) in [
        (false, GOLDEN_EVAL_Z, GOLDEN_EVAL_Y, GOLDEN_EVAL_LOSS),
        (true, GOLDEN_TRAIN_Z, GOLDEN_TRAIN_Y, GOLDEN_TRAIN_LOSS),
    ] {
        // A fresh model each time: training mode moves the running statistics.
        let ae = golden_model(&dev);
        let z = ae.encode(&x, train).unwrap().to_vec2::<f32>().unwrap();
        close(&z[0], &gz[0], 1e-4);
        close(&z[1], &gz[1], 1e-4);
        let ae = golden_model(&dev);
        let y = ae.forward_t(&x, train).unwrap();
        let loss = reconstruction_loss(&y, &x)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        let y = y.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let picked: Vec<f32> = GOLDEN_Y_INDEX.iter().map(|&i| y[i]).collect();
        close(&picked, &gy, 1e-4);
        close(&[loss], &[gl], 1e-4);
    }
}
