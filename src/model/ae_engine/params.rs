//! The autoencoder's tensors as one flat `f32` buffer ([`AeParams`], named
//! [`TensorSlot`]s in it, in [`AutoencoderConfig::tensor_shapes`] order),
//! shared by the candle module (through a `VarMap`) and the engine.

use std::collections::HashMap;

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::model::autoencoder::{is_running_stat, AeError, AutoencoderConfig, LayerKind};

pub use crate::model::engine::TensorSlot;

/// Every tensor of one autoencoder (weights, biases, batch-norm affine
/// parameters and running statistics) in one contiguous buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct AeParams {
    /// Network shape.
    pub config: AutoencoderConfig,
    /// Every tensor, back to back, in [`AutoencoderConfig::tensor_shapes`] order.
    pub data: Vec<f32>,
    /// Layout of `data`.
    pub slots: Vec<TensorSlot>,
}

impl AeParams {
    /// All-zero tensors of `config`'s shape.
    pub fn zeros(config: &AutoencoderConfig) -> Self {
        let (slots, len) = TensorSlot::layout(config.tensor_shapes());
        Self {
            config: config.clone(),
            data: vec![0.0; len],
            slots,
        }
    }

    /// PyTorch's default initialisation, seeded (ChaCha8): weights and biases
    /// uniform in +-1/sqrt(fan_in), with fan_in = `c_in * 9` for a
    /// convolution, `c_out * 9` for a transposed convolution (PyTorch reads it
    /// off dimension 1 of `[c_in, c_out, 3, 3]`), `in` for a linear layer;
    /// batch norms weight 1, bias 0, running mean 0, running variance 1.
    pub fn init_pytorch(config: &AutoencoderConfig, seed: u64) -> Self {
        let mut p = Self::zeros(config);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for layer in config.layers() {
            let fan_in = match layer.kind {
                LayerKind::Conv => layer.n_in * 9,
                LayerKind::Deconv => layer.n_out * 9,
                LayerKind::Linear => layer.n_in,
            };
            let bound = 1.0 / (fan_in as f32).sqrt();
            for t in ["weight", "bias"] {
                if let Some(v) = p.get_mut(&format!("{}.{t}", layer.name)) {
                    v.iter_mut()
                        .for_each(|x| *x = rng.random_range(-bound..bound));
                }
            }
            if layer.bn {
                for (t, val) in [("weight", 1.0), ("running_var", 1.0)] {
                    if let Some(v) = p.get_mut(&format!("{}.bn.{t}", layer.name)) {
                        v.fill(val);
                    }
                }
            }
        }
        p
    }

    /// Index of the tensor `name` in [`AeParams::slots`].
    pub fn slot_index(&self, name: &str) -> Option<usize> {
        self.slots.iter().position(|s| s.name == name)
    }

    /// The values of tensor `name`.
    pub fn get(&self, name: &str) -> Option<&[f32]> {
        let s = &self.slots[self.slot_index(name)?];
        Some(&self.data[s.offset..s.offset + s.len])
    }

    /// The values of tensor `name`, mutably.
    pub fn get_mut(&mut self, name: &str) -> Option<&mut [f32]> {
        let i = self.slot_index(name)?;
        let s = &self.slots[i];
        Some(&mut self.data[s.offset..s.offset + s.len])
    }

    /// Mask over [`AeParams::data`]: true where the value is trained (every
    /// tensor but the batch-norm running statistics).
    pub fn trained_mask(&self) -> Vec<bool> {
        let mut mask = vec![false; self.data.len()];
        for s in &self.slots {
            if !is_running_stat(&s.name) {
                mask[s.offset..s.offset + s.len].fill(true);
            }
        }
        mask
    }

    /// Every tensor as a named candle tensor on `device`; feed it to
    /// `VarBuilder::from_tensors(map, DType::F32, device)` for an
    /// inference-only [`crate::model::autoencoder::Autoencoder`].
    pub fn to_tensors(&self, device: &Device) -> candle_core::Result<HashMap<String, Tensor>> {
        self.slots
            .iter()
            .map(|s| {
                let data = &self.data[s.offset..s.offset + s.len];
                Ok((
                    s.name.clone(),
                    Tensor::from_slice(data, s.shape.as_slice(), device)?,
                ))
            })
            .collect()
    }

    /// A `VarMap` holding every tensor as a variable (build the module from
    /// `VarBuilder::from_varmap` of it to train with candle).
    pub fn to_varmap(&self, device: &Device) -> candle_core::Result<VarMap> {
        let varmap = VarMap::new();
        {
            let mut data = varmap
                .data()
                .lock()
                .map_err(|_| candle_core::Error::Msg("varmap lock poisoned".into()))?;
            for s in &self.slots {
                let t = Tensor::from_slice(
                    &self.data[s.offset..s.offset + s.len],
                    s.shape.as_slice(),
                    device,
                )?;
                data.insert(s.name.clone(), candle_core::Var::from_tensor(&t)?);
            }
        }
        Ok(varmap)
    }

    /// Write every tensor to the safetensors file `path` (through a temp
    /// file beside it, renamed into place).
    pub fn save(&self, path: &std::path::Path) -> Result<(), AeError> {
        let tmp = path.with_extension("safetensors.part");
        candle_core::safetensors::save(&self.to_tensors(&Device::Cpu)?, &tmp)?;
        std::fs::rename(&tmp, path).map_err(|e| AeError::Config(format!("{}: {e}", path.display())))
    }

    /// Parameters of shape `config` from the safetensors file `path` (every
    /// tensor present and shape-checked).
    pub fn load(config: &AutoencoderConfig, path: &std::path::Path) -> Result<Self, AeError> {
        let tensors = candle_core::safetensors::load(path, &Device::Cpu)
            .map_err(|e| AeError::Config(format!("{}: {e}", path.display())))?;
        Self::from_tensors(config, &tensors, "")
            .map_err(|e| AeError::Config(format!("{}: {e}", path.display())))
    }

    /// Parameters of shape `config` from named tensors, each under its name
    /// with `prefix` before it (every tensor present and shape-checked;
    /// others are ignored).
    pub fn from_tensors(
        config: &AutoencoderConfig,
        tensors: &HashMap<String, Tensor>,
        prefix: &str,
    ) -> Result<Self, AeError> {
        let mut p = Self::zeros(config);
        for i in 0..p.slots.len() {
            let s = p.slots[i].clone();
            let name = format!("{prefix}{}", s.name);
            let t = tensors
                .get(&name)
                .ok_or_else(|| AeError::Config(format!("tensor `{name}` is missing")))?;
            if t.dims() != s.shape.as_slice() {
                return Err(AeError::Config(format!(
                    "tensor `{name}` has shape {:?}, expected {:?}",
                    t.dims(),
                    s.shape
                )));
            }
            let v = t
                .to_dtype(candle_core::DType::F32)?
                .flatten_all()?
                .to_vec1::<f32>()?;
            p.data[s.offset..s.offset + s.len].copy_from_slice(&v);
        }
        Ok(p)
    }

    /// Parameters of shape `config` holding the current values of `varmap`
    /// (every tensor shape-checked; extra variables are ignored).
    pub fn from_varmap(config: &AutoencoderConfig, varmap: &VarMap) -> Result<Self, AeError> {
        let data = varmap
            .data()
            .lock()
            .map_err(|_| AeError::Config("varmap lock poisoned".into()))?;
        let mut p = Self::zeros(config);
        for i in 0..p.slots.len() {
            let s = p.slots[i].clone();
            let var = data
                .get(&s.name)
                .ok_or_else(|| AeError::Config(format!("tensor `{}` is missing", s.name)))?;
            if var.dims() != s.shape.as_slice() {
                return Err(AeError::Config(format!(
                    "tensor `{}` has shape {:?}, expected {:?}",
                    s.name,
                    var.dims(),
                    s.shape
                )));
            }
            let v = var.as_tensor().flatten_all()?.to_vec1::<f32>()?;
            p.data[s.offset..s.offset + s.len].copy_from_slice(&v);
        }
        Ok(p)
    }
}
