//! The network's parameters as one flat `f32` buffer ([`Params`], named
//! [`TensorSlot`]s in it, shared with the candle module and checkpoints) and
//! the layer layout the engine walks.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::model::rnnpb::RnnpbConfig;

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

impl TensorSlot {
    /// Slots for `shapes`, back to back from offset 0, and the total length
    /// (the one layout of a flat parameter buffer: the RNNPB's and the
    /// autoencoder's).
    pub fn layout(shapes: Vec<(String, Vec<usize>)>) -> (Vec<TensorSlot>, usize) {
        let mut slots = Vec::with_capacity(shapes.len());
        let mut offset = 0;
        for (name, shape) in shapes {
            let len = shape.iter().product();
            slots.push(TensorSlot {
                name,
                shape,
                offset,
                len,
            });
            offset += len;
        }
        (slots, offset)
    }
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
        let (slots, len) = TensorSlot::layout(config.tensor_shapes());
        Self {
            config: config.clone(),
            data: vec![0.0; len],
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

/// What one layer is, and where its tensors sit in [`Params::data`].
#[derive(Debug, Clone)]
pub(super) enum Layer {
    /// `y = x W^T + b`, then tanh if `tanh`.
    Dense {
        n_in: usize,
        n_out: usize,
        w: usize,
        b: usize,
        tanh: bool,
    },
    /// One LSTM layer (gates i, f, g, o).
    Lstm {
        n_in: usize,
        hidden: usize,
        w_ih: usize,
        w_hh: usize,
        b_ih: usize,
        b_hh: usize,
    },
}

impl Layer {
    /// Width of its output.
    pub(super) fn n_out(&self) -> usize {
        match self {
            Layer::Dense { n_out, .. } => *n_out,
            Layer::Lstm { hidden, .. } => *hidden,
        }
    }
}

/// The layers of `params`'s network, in order.
pub(super) fn layers_of(params: &Params) -> Vec<Layer> {
    let cfg = &params.config;
    let off = |name: String| params.slot(&name).map(|s| s.offset).unwrap_or(usize::MAX);
    let mut layers = Vec::new();
    let mut width = cfg.n_in();
    for (i, &w) in cfg.pre.iter().enumerate() {
        layers.push(Layer::Dense {
            n_in: width,
            n_out: w,
            w: off(format!("pre.{i}.weight")),
            b: off(format!("pre.{i}.bias")),
            tanh: true,
        });
        width = w;
    }
    for (j, &h) in cfg.lstm.iter().enumerate() {
        layers.push(Layer::Lstm {
            n_in: width,
            hidden: h,
            w_ih: off(format!("lstm.{j}.weight_ih_l0")),
            w_hh: off(format!("lstm.{j}.weight_hh_l0")),
            b_ih: off(format!("lstm.{j}.bias_ih_l0")),
            b_hh: off(format!("lstm.{j}.bias_hh_l0")),
        });
        width = h;
    }
    let n_post = cfg.post.len();
    for i in 0..=n_post {
        let w = if i < n_post { cfg.post[i] } else { cfg.n_x() };
        layers.push(Layer::Dense {
            n_in: width,
            n_out: w,
            w: off(format!("post.{i}.weight")),
            b: off(format!("post.{i}.bias")),
            tanh: i < n_post,
        });
        width = w;
    }
    layers
}
