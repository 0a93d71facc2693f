//! The RNNPB network the candle way: a [`RnnpbConfig`], [`Rnnpb::new`] from a
//! `VarBuilder`, `vb.pp("name")` naming.
//!
//! Layers: `pre.0..3` (Linear + tanh), `lstm.0`, `lstm.1` (candle-nn LSTM,
//! gate order i, f, g, o), `post.0..4` (Linear, tanh but after the last).
//! Tensor names (shared with [`crate::model::engine`] and checkpoints):
//! `pre.{i}.weight` `[out, in]`, `pre.{i}.bias` `[out]`,
//! `lstm.{j}.weight_ih_l0` `[4H, in]`, `lstm.{j}.weight_hh_l0` `[4H, H]`,
//! `lstm.{j}.bias_ih_l0` `[4H]`, `lstm.{j}.bias_hh_l0` `[4H]`,
//! `post.{i}.weight`, `post.{i}.bias`.
//!
//! [`Params`] (the engine's flat buffer) converts to and from a named tensor
//! map ([`params_to_tensors`], [`params_from_tensors`]) and to a `VarMap`
//! ([`varmap_from_params`]) for candle autograd.

use std::collections::HashMap;

use candle_core::backprop::GradStore;
use candle_core::{DType, Device, Module, Result, Tensor};
use candle_nn::rnn::{LSTMConfig, LSTMState, LSTM, RNN};
use candle_nn::{Linear, VarBuilder, VarMap};

use super::engine::Params;

/// Shape of an RNNPB: `{N_in, pre..., LSTM..., post..., N_out}`.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RnnpbConfig {
    /// State dimension `N_s`.
    pub n_state: usize,
    /// Command dimension `N_u`.
    pub n_command: usize,
    /// Parametric-bias dimension `N_p`.
    pub n_pb: usize,
    /// Widths of the fully connected layers before the LSTMs (the paper: 500, 300, 100).
    pub pre: Vec<usize>,
    /// Hidden sizes of the LSTM layers (the paper: 100, 100).
    pub lstm: Vec<usize>,
    /// Widths of the fully connected layers after the LSTMs, before the output layer (the paper: 100, 300, 500).
    pub post: Vec<usize>,
}

impl RnnpbConfig {
    /// The paper's network for a robot with `n_state`, `n_command`, `n_pb`.
    pub fn paper(n_state: usize, n_command: usize, n_pb: usize) -> Self {
        Self {
            n_state,
            n_command,
            n_pb,
            pre: vec![500, 300, 100],
            lstm: vec![100, 100],
            post: vec![100, 300, 500],
        }
    }
    /// `N_x = N_s + N_u`, the width of `x` and of the output.
    pub fn n_x(&self) -> usize {
        self.n_state + self.n_command
    }
    /// `N_in = N_s + N_u + N_p`.
    pub fn n_in(&self) -> usize {
        self.n_x() + self.n_pb
    }
    /// Every parameter tensor as (name, shape), in a fixed order.
    pub fn tensor_shapes(&self) -> Vec<(String, Vec<usize>)> {
        let mut out = Vec::new();
        let mut width = self.n_in();
        for (i, &w) in self.pre.iter().enumerate() {
            out.push((format!("pre.{i}.weight"), vec![w, width]));
            out.push((format!("pre.{i}.bias"), vec![w]));
            width = w;
        }
        for (j, &h) in self.lstm.iter().enumerate() {
            out.push((format!("lstm.{j}.weight_ih_l0"), vec![4 * h, width]));
            out.push((format!("lstm.{j}.weight_hh_l0"), vec![4 * h, h]));
            out.push((format!("lstm.{j}.bias_ih_l0"), vec![4 * h]));
            out.push((format!("lstm.{j}.bias_hh_l0"), vec![4 * h]));
            width = h;
        }
        let mut post = self.post.clone();
        post.push(self.n_x());
        for (i, &w) in post.iter().enumerate() {
            out.push((format!("post.{i}.weight"), vec![w, width]));
            out.push((format!("post.{i}.bias"), vec![w]));
            width = w;
        }
        out
    }
    /// Total number of parameters.
    pub fn n_params(&self) -> usize {
        self.tensor_shapes()
            .iter()
            .map(|(_, s)| s.iter().product::<usize>())
            .sum()
    }
}

/// Why a named tensor map could not become [`Params`].
#[derive(Debug, thiserror::Error)]
pub enum ParamsError {
    /// A tensor the config needs is not in the map.
    #[error("tensor `{name}` is missing")]
    Missing {
        /// Tensor name.
        name: String,
    },
    /// A tensor has the wrong shape for the config.
    #[error("tensor `{name}` has shape {found:?}, expected {expected:?}")]
    Shape {
        /// Tensor name.
        name: String,
        /// Shape the config implies.
        expected: Vec<usize>,
        /// Shape found.
        found: Vec<usize>,
    },
    /// Reading a tensor's values failed.
    #[error("tensor `{name}`: {source}")]
    Candle {
        /// Tensor name.
        name: String,
        /// The candle error.
        source: candle_core::Error,
    },
}

/// Every tensor of `params` as a named candle tensor (f32) on `device`, named
/// as in [`RnnpbConfig::tensor_shapes`]; feed it to
/// `VarBuilder::from_tensors(map, DType::F32, device)` to build an [`Rnnpb`].
pub fn params_to_tensors(params: &Params, device: &Device) -> Result<HashMap<String, Tensor>> {
    params
        .slots
        .iter()
        .map(|slot| {
            let data = &params.data[slot.offset..slot.offset + slot.len];
            let t = Tensor::from_slice(data, slot.shape.as_slice(), device)?;
            Ok((slot.name.clone(), t))
        })
        .collect()
}

/// [`Params`] of shape `cfg` from a named tensor map (any float dtype, any
/// device); every tensor is shape-checked. Extra tensors are ignored.
pub fn params_from_tensors(
    cfg: &RnnpbConfig,
    tensors: &HashMap<String, Tensor>,
) -> std::result::Result<Params, ParamsError> {
    params_from_lookup(cfg, |name| tensors.get(name).cloned())
}

/// [`Params`] holding the current values of the variables of `varmap`.
pub fn params_from_varmap(
    cfg: &RnnpbConfig,
    varmap: &VarMap,
) -> std::result::Result<Params, ParamsError> {
    let vars: HashMap<String, Tensor> = varmap
        .data()
        .lock()
        .map_err(|_| ParamsError::Candle {
            name: "<varmap>".into(),
            source: candle_core::Error::Msg("VarMap lock poisoned".into()),
        })?
        .iter()
        .map(|(k, v)| (k.clone(), v.as_tensor().clone()))
        .collect();
    params_from_tensors(cfg, &vars)
}

/// The gradients in `grads` of the variables of `varmap`, laid out as
/// [`Params`] (same slots as the weights); a variable with no gradient
/// (it did not influence the loss) gives zeros.
pub fn grads_to_params(
    cfg: &RnnpbConfig,
    varmap: &VarMap,
    grads: &GradStore,
) -> std::result::Result<Params, ParamsError> {
    let vars = varmap.data().lock().map_err(|_| ParamsError::Candle {
        name: "<varmap>".into(),
        source: candle_core::Error::Msg("VarMap lock poisoned".into()),
    })?;
    params_from_lookup(cfg, |name| {
        let var = vars.get(name)?;
        Some(match grads.get(var.as_tensor()) {
            Some(g) => g.clone(),
            None => var.as_tensor().zeros_like().ok()?,
        })
    })
}

fn params_from_lookup(
    cfg: &RnnpbConfig,
    mut lookup: impl FnMut(&str) -> Option<Tensor>,
) -> std::result::Result<Params, ParamsError> {
    let mut params = Params::zeros(cfg);
    for slot in &params.slots {
        let t = lookup(&slot.name).ok_or_else(|| ParamsError::Missing {
            name: slot.name.clone(),
        })?;
        if t.dims() != slot.shape.as_slice() {
            return Err(ParamsError::Shape {
                name: slot.name.clone(),
                expected: slot.shape.clone(),
                found: t.dims().to_vec(),
            });
        }
        let values = t
            .to_dtype(DType::F32)
            .and_then(|t| t.flatten_all())
            .and_then(|t| t.to_vec1::<f32>())
            .map_err(|source| ParamsError::Candle {
                name: slot.name.clone(),
                source,
            })?;
        params.data[slot.offset..slot.offset + slot.len].copy_from_slice(&values);
    }
    Ok(params)
}

/// A `VarMap` whose variables (f32, on `device`) hold `params`; build the
/// model with `Rnnpb::new(cfg, VarBuilder::from_varmap(&map, DType::F32, device))`
/// and candle autograd gives gradients w.r.t. every weight.
pub fn varmap_from_params(params: &Params, device: &Device) -> Result<VarMap> {
    let mut map = VarMap::new();
    for (name, t) in params_to_tensors(params, device)? {
        map.get(
            t.dims(),
            &name,
            candle_nn::Init::Const(0.0),
            DType::F32,
            device,
        )?;
        map.set_one(&name, &t)?;
    }
    Ok(map)
}

/// The LSTM state of every layer of an [`Rnnpb`], carried from step to step.
#[derive(Debug, Clone)]
pub struct RnnpbState {
    /// One state per LSTM layer, in order; each `h`, `c` is `[B, H_j]`.
    pub layers: Vec<LSTMState>,
}

impl RnnpbState {
    /// All-zero state (the start of every sequence) for `batch` sequences.
    pub fn zeros(cfg: &RnnpbConfig, batch: usize, device: &Device) -> Result<Self> {
        let layers = cfg
            .lstm
            .iter()
            .map(|&h| {
                let z = Tensor::zeros((batch, h), DType::F32, device)?;
                Ok(LSTMState::new(z.clone(), z))
            })
            .collect::<Result<_>>()?;
        Ok(Self { layers })
    }
}

/// The RNNPB as a candle module: input `(z_t, p)`, output the predicted
/// `z_{t+1}` (see the module docs for the layers and tensor names).
#[derive(Debug, Clone)]
pub struct Rnnpb {
    cfg: RnnpbConfig,
    pre: Vec<Linear>,
    lstm: Vec<LSTM>,
    /// `post.len() == cfg.post.len() + 1`; the last is the output layer.
    post: Vec<Linear>,
}

impl Rnnpb {
    /// Builds the network from `vb`, tensor names as in the module docs.
    pub fn new(cfg: &RnnpbConfig, vb: VarBuilder) -> Result<Self> {
        let mut width = cfg.n_in();
        let mut pre = Vec::with_capacity(cfg.pre.len());
        for (i, &w) in cfg.pre.iter().enumerate() {
            pre.push(candle_nn::linear(width, w, vb.pp("pre").pp(i))?);
            width = w;
        }
        let mut lstm = Vec::with_capacity(cfg.lstm.len());
        for (j, &h) in cfg.lstm.iter().enumerate() {
            lstm.push(candle_nn::lstm(
                width,
                h,
                LSTMConfig::default(),
                vb.pp("lstm").pp(j),
            )?);
            width = h;
        }
        let mut post = Vec::with_capacity(cfg.post.len() + 1);
        for (i, &w) in cfg
            .post
            .iter()
            .chain(std::iter::once(&cfg.n_x()))
            .enumerate()
        {
            post.push(candle_nn::linear(width, w, vb.pp("post").pp(i))?);
            width = w;
        }
        Ok(Self {
            cfg: cfg.clone(),
            pre,
            lstm,
            post,
        })
    }

    /// Builds the network with the weights of `params` (constants, no autograd).
    pub fn from_params(params: &Params, device: &Device) -> Result<Self> {
        let map = params_to_tensors(params, device)?;
        Self::new(
            &params.config,
            VarBuilder::from_tensors(map, DType::F32, device),
        )
    }

    /// The network's shape.
    pub fn config(&self) -> &RnnpbConfig {
        &self.cfg
    }

    fn pre_forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut x = x.clone();
        for l in &self.pre {
            x = l.forward(&x)?.tanh()?;
        }
        Ok(x)
    }

    fn post_forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut x = x.clone();
        let last = self.post.len() - 1;
        for (i, l) in self.post.iter().enumerate() {
            x = l.forward(&x)?;
            if i < last {
                x = x.tanh()?;
            }
        }
        Ok(x)
    }

    /// The whole sequence, teacher forced from zero LSTM state: `z`
    /// `[B, T, N_x]`, `p` `[B, N_p]` (the same `p` at every step) ->
    /// predictions `[B, T, N_x]` (row `t` predicts `z_{t+1}`).
    pub fn forward_seq(&self, z: &Tensor, p: &Tensor) -> Result<Tensor> {
        let (b, t, _) = z.dims3()?;
        let p = p
            .unsqueeze(1)?
            .broadcast_as((b, t, self.cfg.n_pb))?
            .contiguous()?;
        let x = Tensor::cat(&[z, &p], 2)?;
        self.forward(&x)
    }

    /// One step with explicit state: `z` `[B, N_x]`, `p` `[B, N_p]` ->
    /// (prediction `[B, N_x]`, next state).
    pub fn step(&self, z: &Tensor, p: &Tensor, state: &RnnpbState) -> Result<(Tensor, RnnpbState)> {
        if state.layers.len() != self.lstm.len() {
            candle_core::bail!(
                "RnnpbState has {} LSTM layers, the network {}",
                state.layers.len(),
                self.lstm.len()
            );
        }
        let x = Tensor::cat(&[z, p], 1)?;
        let mut h = self.pre_forward(&x)?;
        let mut layers = Vec::with_capacity(self.lstm.len());
        for (l, s) in self.lstm.iter().zip(&state.layers) {
            let next = l.step(&h, s)?;
            h = next.h.clone();
            layers.push(next);
        }
        Ok((self.post_forward(&h)?, RnnpbState { layers }))
    }
}

impl Module for Rnnpb {
    /// `[B, T, N_in]` (`z_t` and `p` concatenated at each step) -> `[B, T, N_x]`,
    /// from zero LSTM state.
    fn forward(&self, xs: &Tensor) -> Result<Tensor> {
        let mut h = self.pre_forward(xs)?;
        for l in &self.lstm {
            let states = l.seq(&h)?;
            h = l.states_to_tensor(&states)?;
        }
        self.post_forward(&h)
    }
}

#[cfg(test)]
mod config_tests {
    use super::*;

    #[test]
    fn paper_network_has_the_reference_parameter_count() {
        // 541,407 parameters for N_s = 4, N_u = 3, N_p = 2 (the PyTorch reference).
        assert_eq!(RnnpbConfig::paper(4, 3, 2).n_params(), 541_407);
    }
}
