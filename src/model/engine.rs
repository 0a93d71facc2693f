//! The hand-written RNNPB engine: forward and backward (BPTT) over contiguous
//! f32 buffers with the `gemm` crate, fused LSTM gates and preallocated
//! workspaces. It computes exactly what [`crate::model::rnnpb::Rnnpb`] does in
//! candle (tests check outputs and gradients against candle autograd and
//! finite differences), about ten times faster on a CPU.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::rnnpb::RnnpbConfig;

/// Where one named tensor sits in [`Params::data`].
#[derive(Debug, Clone, PartialEq)]
pub struct TensorSlot {
    /// Tensor name, as in [`RnnpbConfig::tensor_shapes`].
    pub name: String,
    /// Shape (row-major).
    pub shape: Vec<usize>,
    /// Offset of the first element.
    pub offset: usize,
    /// Number of elements.
    pub len: usize,
}

/// All weights of one RNNPB in one contiguous buffer (so an optimiser is one loop).
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    /// Network shape.
    pub config: RnnpbConfig,
    /// Every tensor, back to back, in [`RnnpbConfig::tensor_shapes`] order.
    pub data: Vec<f32>,
    /// Layout of `data`.
    pub slots: Vec<TensorSlot>,
}

impl Params {
    /// All-zero parameters of `config`'s shape.
    pub fn zeros(config: &RnnpbConfig) -> Self {
        let mut slots = Vec::new();
        let mut offset = 0;
        for (name, shape) in config.tensor_shapes() {
            let len = shape.iter().product();
            slots.push(TensorSlot {
                name,
                shape,
                offset,
                len,
            });
            offset += len;
        }
        Self {
            config: config.clone(),
            data: vec![0.0; offset],
            slots,
        }
    }

    /// PyTorch's default initialisation, seeded: linear weights and biases
    /// uniform in +-1/sqrt(fan_in); LSTM weights and both biases uniform in
    /// +-1/sqrt(hidden).
    pub fn init_pytorch(config: &RnnpbConfig, seed: u64) -> Self {
        let mut params = Self::zeros(config);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for slot in &params.slots {
            let bound = if slot.name.starts_with("lstm.") {
                // weight_hh is [4H, H]; every LSTM tensor's bound uses H.
                let four_h = slot.shape[0];
                1.0 / ((four_h / 4) as f32).sqrt()
            } else {
                // Linear: weight [out, in] and bias [out] share fan_in = in.
                let fan_in = Self::linear_fan_in(&params.slots, &slot.name);
                1.0 / (fan_in as f32).sqrt()
            };
            for v in &mut params.data[slot.offset..slot.offset + slot.len] {
                *v = rng.random_range(-bound..bound);
            }
        }
        params
    }

    fn linear_fan_in(slots: &[TensorSlot], name: &str) -> usize {
        let weight = name.replace(".bias", ".weight");
        slots
            .iter()
            .find(|s| s.name == weight)
            .map(|s| s.shape[1])
            .unwrap_or(1)
    }

    /// The slot of tensor `name`.
    pub fn slot(&self, name: &str) -> Option<&TensorSlot> {
        self.slots.iter().find(|s| s.name == name)
    }

    /// The values of tensor `name`.
    pub fn tensor(&self, name: &str) -> Option<&[f32]> {
        self.slot(name)
            .map(|s| &self.data[s.offset..s.offset + s.len])
    }

    /// The values of tensor `name`, mutable.
    pub fn tensor_mut(&mut self, name: &str) -> Option<&mut [f32]> {
        let (o, l) = self.slot(name).map(|s| (s.offset, s.len))?;
        Some(&mut self.data[o..o + l])
    }
}
