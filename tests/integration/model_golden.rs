//! The candle RNNPB against an independent scalar f64 re-implementation, and
//! the `Params` <-> candle conversions.

use candle_core::{DType, Device, Module, Tensor, Var};
use candle_nn::VarBuilder;
use kata::model::engine::Params;
use kata::model::rnnpb::{
    grads_to_params, params_from_tensors, params_from_varmap, params_to_tensors,
    varmap_from_params, ParamsError, Rnnpb, RnnpbConfig, RnnpbState,
};

fn tiny() -> RnnpbConfig {
    RnnpbConfig {
        n_state: 1,
        n_command: 1,
        n_pb: 1,
        pre: vec![2],
        lstm: vec![2],
        post: vec![2],
    }
}

/// Hand-chosen weights: a fixed pattern of small values in [-0.9, 0.9].
fn tiny_params() -> Params {
    let mut p = Params::zeros(&tiny());
    for (k, v) in p.data.iter_mut().enumerate() {
        *v = ((k * 37 % 19) as f32 - 9.0) / 10.0;
    }
    p
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// `W x + b` with `W` `[out, in]` row-major.
fn linear(p: &Params, name: &str, x: &[f64]) -> Vec<f64> {
    let w = p.tensor(&format!("{name}.weight")).unwrap();
    let b = p.tensor(&format!("{name}.bias")).unwrap();
    let n_in = x.len();
    (0..b.len())
        .map(|o| {
            b[o] as f64
                + (0..n_in)
                    .map(|i| w[o * n_in + i] as f64 * x[i])
                    .sum::<f64>()
        })
        .collect()
}

/// One LSTM cell step; returns (h', c').
fn lstm_cell(p: &Params, j: usize, x: &[f64], h: &[f64], c: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let wih = p.tensor(&format!("lstm.{j}.weight_ih_l0")).unwrap();
    let whh = p.tensor(&format!("lstm.{j}.weight_hh_l0")).unwrap();
    let bih = p.tensor(&format!("lstm.{j}.bias_ih_l0")).unwrap();
    let bhh = p.tensor(&format!("lstm.{j}.bias_hh_l0")).unwrap();
    let hd = h.len();
    let pre = |row: usize| {
        let mut a = bih[row] as f64 + bhh[row] as f64;
        for (i, xi) in x.iter().enumerate() {
            a += wih[row * x.len() + i] as f64 * xi;
        }
        for (i, hi) in h.iter().enumerate() {
            a += whh[row * hd + i] as f64 * hi;
        }
        a
    };
    let mut h2 = vec![0.0; hd];
    let mut c2 = vec![0.0; hd];
    for k in 0..hd {
        let ig = sigmoid(pre(k));
        let fg = sigmoid(pre(hd + k));
        let gg = pre(2 * hd + k).tanh();
        let og = sigmoid(pre(3 * hd + k));
        c2[k] = fg * c[k] + ig * gg;
        h2[k] = og * c2[k].tanh();
    }
    (h2, c2)
}

/// The reference: one sequence `z` (T rows of N_x) with PB `pb`.
fn reference(p: &Params, z: &[Vec<f64>], pb: &[f64]) -> Vec<Vec<f64>> {
    let cfg = &p.config;
    let mut h: Vec<Vec<f64>> = cfg.lstm.iter().map(|&n| vec![0.0; n]).collect();
    let mut c = h.clone();
    let mut out = Vec::new();
    for zt in z {
        let mut x: Vec<f64> = zt.iter().chain(pb).copied().collect();
        for i in 0..cfg.pre.len() {
            x = linear(p, &format!("pre.{i}"), &x)
                .iter()
                .map(|v| v.tanh())
                .collect();
        }
        for j in 0..cfg.lstm.len() {
            let (h2, c2) = lstm_cell(p, j, &x, &h[j], &c[j]);
            x = h2.clone();
            h[j] = h2;
            c[j] = c2;
        }
        for i in 0..cfg.post.len() {
            x = linear(p, &format!("post.{i}"), &x)
                .iter()
                .map(|v| v.tanh())
                .collect();
        }
        out.push(linear(p, &format!("post.{}", cfg.post.len()), &x));
    }
    out
}

fn to3(t: &Tensor) -> Vec<Vec<Vec<f32>>> {
    t.to_vec3::<f32>().unwrap()
}

fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

#[test]
fn tiny_network_matches_scalar_reference_for_two_steps() {
    let dev = Device::Cpu;
    let params = tiny_params();
    let model = Rnnpb::from_params(&params, &dev).unwrap();
    // Two sequences of two steps, different z and p.
    let z = [[[0.3, -0.7], [1.1, 0.4]], [[-0.2, 0.5], [0.0, -1.3]]];
    let pb = [[0.6], [-0.8]];
    let zt = Tensor::new(&z, &dev).unwrap().to_dtype(DType::F32).unwrap();
    let pt = Tensor::new(&pb, &dev)
        .unwrap()
        .to_dtype(DType::F32)
        .unwrap();

    let seq = to3(&model.forward_seq(&zt, &pt).unwrap());
    let mut state = RnnpbState::zeros(&tiny(), 2, &dev).unwrap();
    let mut stepped = [Vec::new(), Vec::new()];
    for t in 0..2 {
        let zs = zt.narrow(1, t, 1).unwrap().squeeze(1).unwrap();
        let (y, s) = model.step(&zs, &pt, &state).unwrap();
        state = s;
        for (b, row) in y.to_vec2::<f32>().unwrap().into_iter().enumerate() {
            stepped[b].push(row);
        }
    }
    for b in 0..2 {
        let zb: Vec<Vec<f64>> = z[b].iter().map(|r| r.to_vec()).collect();
        let want = reference(&params, &zb, &pb[b]);
        for t in 0..2 {
            for k in 0..2 {
                let w = want[t][k];
                assert!((seq[b][t][k] as f64 - w).abs() < 1e-5, "seq b{b} t{t} k{k}");
                assert!(
                    (stepped[b][t][k] as f64 - w).abs() < 1e-5,
                    "step b{b} t{t} k{k}"
                );
            }
        }
        // The outputs are not trivially zero or equal across steps.
        assert!((want[0][0] - want[1][0]).abs() > 1e-3);
    }
}

#[test]
fn paper_network_forward_seq_equals_repeated_step_and_module() {
    let dev = Device::Cpu;
    let cfg = RnnpbConfig::paper(4, 3, 2);
    let params = Params::init_pytorch(&cfg, 11);
    let model = Rnnpb::from_params(&params, &dev).unwrap();
    let (b, t) = (2, 6);
    let z = Tensor::randn(0f32, 1.0, (b, t, cfg.n_x()), &dev).unwrap();
    let p = Tensor::randn(0f32, 1.0, (b, cfg.n_pb), &dev).unwrap();
    let seq = model.forward_seq(&z, &p).unwrap();
    assert_eq!(seq.dims(), &[b, t, cfg.n_x()]);

    let mut state = RnnpbState::zeros(&cfg, b, &dev).unwrap();
    let mut ys = Vec::new();
    for s in 0..t {
        let zs = z.narrow(1, s, 1).unwrap().squeeze(1).unwrap();
        let (y, next) = model.step(&zs, &p, &state).unwrap();
        state = next;
        ys.push(y);
    }
    let stepped = Tensor::stack(&ys, 1).unwrap();
    assert!(max_diff(&seq, &stepped) < 1e-5);

    let pt = p
        .unsqueeze(1)
        .unwrap()
        .broadcast_as((b, t, cfg.n_pb))
        .unwrap();
    let x = Tensor::cat(&[&z, &pt.contiguous().unwrap()], 2).unwrap();
    assert!(max_diff(&seq, &model.forward(&x).unwrap()) < 1e-6);
}

#[test]
fn params_tensors_round_trip_and_shape_errors_name_the_tensor() {
    let dev = Device::Cpu;
    let cfg = RnnpbConfig::paper(4, 3, 2);
    let params = Params::init_pytorch(&cfg, 3);
    let mut map = params_to_tensors(&params, &dev).unwrap();
    assert_eq!(map.len(), cfg.tensor_shapes().len());
    assert_eq!(params_from_tensors(&cfg, &map).unwrap(), params);

    map.insert(
        "lstm.1.bias_hh_l0".into(),
        Tensor::zeros(3, DType::F32, &dev).unwrap(),
    );
    let err = params_from_tensors(&cfg, &map).unwrap_err();
    assert!(matches!(err, ParamsError::Shape { .. }));
    assert!(err.to_string().contains("lstm.1.bias_hh_l0"), "{err}");
    let good = params_to_tensors(&params, &dev).unwrap();
    map.insert(
        "lstm.1.bias_hh_l0".into(),
        good["lstm.1.bias_hh_l0"].clone(),
    );
    map.remove("post.3.weight");
    let err = params_from_tensors(&cfg, &map).unwrap_err();
    assert!(matches!(err, ParamsError::Missing { .. }));
    assert!(err.to_string().contains("post.3.weight"), "{err}");
}

#[test]
fn varmap_model_gives_autograd_gradients_for_weights_and_pb() {
    let dev = Device::Cpu;
    let params = tiny_params();
    let cfg = tiny();
    let varmap = varmap_from_params(&params, &dev).unwrap();
    assert_eq!(params_from_varmap(&cfg, &varmap).unwrap(), params);
    let model = Rnnpb::new(&cfg, VarBuilder::from_varmap(&varmap, DType::F32, &dev)).unwrap();
    let z = Tensor::new(&[[[0.3f32, -0.7], [1.1, 0.4], [0.2, 0.2]]], &dev).unwrap();
    let p = Var::new(&[[0.6f32]], &dev).unwrap();
    let y = model.forward_seq(&z, p.as_tensor()).unwrap();
    let loss = y.sqr().unwrap().sum_all().unwrap();
    let grads = loss.backward().unwrap();
    let g = grads_to_params(&cfg, &varmap, &grads).unwrap();
    assert_eq!(g.slots, params.slots);
    for slot in &g.slots {
        let v = g.tensor(&slot.name).unwrap();
        assert!(
            v.iter().any(|x| x.abs() > 0.0),
            "no gradient for {}",
            slot.name
        );
    }
    let gp = grads.get(p.as_tensor()).unwrap().to_vec2::<f32>().unwrap();
    assert!(gp[0][0].abs() > 0.0);

    // Check one weight gradient by central finite differences (f32, loose).
    let name = "lstm.0.weight_hh_l0";
    let idx = 3;
    let analytic = g.tensor(name).unwrap()[idx] as f64;
    let eps = 1e-2f32;
    let loss_at = |delta: f32| {
        let mut q = params.clone();
        q.tensor_mut(name).unwrap()[idx] += delta;
        let m = Rnnpb::from_params(&q, &dev).unwrap();
        let y = m.forward_seq(&z, p.as_tensor()).unwrap();
        y.sqr()
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap() as f64
    };
    let numeric = (loss_at(eps) - loss_at(-eps)) / (2.0 * eps as f64);
    assert!(
        (numeric - analytic).abs() < 1e-2 * (1.0 + analytic.abs()),
        "fd {numeric} vs autograd {analytic}"
    );
}
