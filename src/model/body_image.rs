//! The learned body image `h(theta, f) -> l`: the static map from joint
//! angles and muscle tensions to muscle lengths that a muscle-driven robot's
//! capture path and PB start use, learned from the robot's own motion as the
//! paper's reference method does.
//!
//! It is the nominal map of the profile's design (`l0 - G theta -
//! stretch(f)`, exact for a robot built to its drawings) plus a small candle
//! network's correction [mm]: a linear part, which captures what a build
//! error in rest lengths and moment arms does exactly, and a tanh hidden
//! layer for whatever is not linear. So an untrained correction is the
//! nominal map, and the network only learns how the robot differs from its
//! design. No I/O except [`BodyImage::save`] and [`BodyImage::load`].

use std::path::Path;

use candle_core::{DType, Device, Module, Tensor};
use candle_nn::{linear, AdamW, Linear, Optimizer, ParamsAdamW, VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::sim::musculo::{elastic_stretch_m, path_length_m, BodyParams};

/// Tension that maps to 1 at the network's input [N].
const TENSION_SCALE_N: f64 = 100.0;

/// Below this tension a muscle counts as slack [N]: its motor's length then
/// says nothing of the body (any length past the path's leaves it slack),
/// so it is neither fitted nor judged.
pub const TAUT_TENSION_N: f64 = 2.0;

/// Shape of the correction network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct BodyImageConfig {
    /// Joints `N`.
    pub n_joints: usize,
    /// Muscles `M`.
    pub n_muscles: usize,
    /// Width of the tanh hidden layer.
    pub hidden: usize,
}

impl BodyImageConfig {
    /// Inputs: `N` angles [rad] and `M` tensions [100 N].
    pub fn n_inputs(&self) -> usize {
        self.n_joints + self.n_muscles
    }
}

/// The correction network: `linear(x) + out(tanh(hidden(x)))` [mm], with
/// `x = (theta [rad], f / 100 N)`.
#[derive(Debug, Clone)]
pub struct CorrectionNet {
    linear: Linear,
    hidden: Linear,
    out: Linear,
}

impl CorrectionNet {
    /// The network's layers from `vb` (`linear`, `hidden`, `out`).
    pub fn new(cfg: &BodyImageConfig, vb: VarBuilder) -> candle_core::Result<Self> {
        Ok(CorrectionNet {
            linear: linear(cfg.n_inputs(), cfg.n_muscles, vb.pp("linear"))?,
            hidden: linear(cfg.n_inputs(), cfg.hidden, vb.pp("hidden"))?,
            out: linear(cfg.hidden, cfg.n_muscles, vb.pp("out"))?,
        })
    }
}

impl Module for CorrectionNet {
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let h = self.hidden.forward(x)?.tanh()?;
        self.linear.forward(x)? + self.out.forward(&h)?
    }
}

/// The nominal part: the design's rest lengths, moment arms and elastic law.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NominalMap {
    /// Rest length of each muscle [m].
    pub l0_m: Vec<f64>,
    /// Moment arms, row-major `M x N` [m].
    pub moment_arm_m: Vec<f64>,
    /// K1 [N/m].
    pub k1_n_per_m: f64,
    /// K2 [N/m^2].
    pub k2_n_per_m2: f64,
}

impl NominalMap {
    /// The design of `body`.
    pub fn of(body: &BodyParams) -> NominalMap {
        NominalMap {
            l0_m: body.muscles.iter().map(|m| m.l0_m).collect(),
            moment_arm_m: body
                .muscles
                .iter()
                .flat_map(|m| m.moment_arm_m.iter().copied())
                .collect(),
            k1_n_per_m: body.k1_n_per_m,
            k2_n_per_m2: body.k2_n_per_m2,
        }
    }

    /// `l0 - G theta - stretch(f)` [m] for angles `theta_rad` and per-muscle
    /// tensions `f_n`.
    pub fn lengths_m(&self, theta_rad: &[f64], f_n: &[f64]) -> Vec<f64> {
        let n = self.moment_arm_m.len() / self.l0_m.len().max(1);
        self.l0_m
            .iter()
            .zip(self.moment_arm_m.chunks(n.max(1)))
            .enumerate()
            .map(|(i, (l0, arms))| {
                let f = f_n.get(i).copied().unwrap_or(0.0);
                path_length_m(*l0, arms, theta_rad)
                    - elastic_stretch_m(self.k1_n_per_m, self.k2_n_per_m2, f)
            })
            .collect()
    }
}

/// One observation of the body: angles, tensions and the lengths that held
/// them.
#[derive(Debug, Clone, PartialEq)]
pub struct BodySample {
    /// Joint angles [rad].
    pub theta_rad: Vec<f64>,
    /// Muscle tensions [N].
    pub tension_n: Vec<f64>,
    /// Muscle lengths (the motors') [m].
    pub length_m: Vec<f64>,
}

/// Why a body image could not be trained, saved or loaded.
#[derive(Debug, thiserror::Error)]
pub enum BodyImageError {
    /// A tensor operation failed.
    #[error("body image network: {0}")]
    Candle(#[from] candle_core::Error),
    /// A sample's sizes do not match the body.
    #[error("sample {index}: expected {expected} values, found {found}")]
    Shape {
        /// Which sample.
        index: usize,
        /// Values the body needs.
        expected: usize,
        /// Values found.
        found: usize,
    },
    /// Reading or writing the file failed.
    #[error("{}: {message}", path.display())]
    File {
        /// The file.
        path: std::path::PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// The file format of a saved body image (JSON).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct BodyImageFileV1 {
    format_version: u32,
    config: BodyImageConfig,
    nominal: NominalMap,
    /// Every tensor by its `vb` name, flattened row-major, with its shape.
    tensors: Vec<(String, Vec<usize>, Vec<f32>)>,
}

/// The file format this build writes and reads.
pub const FILE_FORMAT_VERSION: u32 = 1;

/// A body image: the nominal map and its learned correction.
pub struct BodyImage {
    /// The network's shape.
    pub config: BodyImageConfig,
    /// The design's map.
    pub nominal: NominalMap,
    net: CorrectionNet,
    varmap: VarMap,
}

impl std::fmt::Debug for BodyImage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BodyImage")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

/// How training went.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BodyImageFit {
    /// Adam steps run.
    pub steps: usize,
    /// Final training loss, mean squared correction error over the taut
    /// muscles [mm^2].
    pub final_loss_mm2: f64,
}

impl BodyImage {
    /// A body image whose correction starts at zero: the nominal map of
    /// `body` exactly; `hidden` hidden units.
    pub fn untrained(
        body: &BodyParams,
        hidden: usize,
        seed: u64,
    ) -> Result<BodyImage, BodyImageError> {
        let config = BodyImageConfig {
            n_joints: body.n_joints(),
            n_muscles: body.n_muscles(),
            hidden,
        };
        let varmap = VarMap::new();
        let device = Device::Cpu;
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &device);
        let net = CorrectionNet::new(&config, vb)?;
        // The hidden layer from `seed` (uniform, +-1/sqrt(inputs), as
        // candle's own init); the output layers zero: no correction until
        // trained.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let bound = 1.0 / (config.n_inputs() as f32).sqrt();
        let data = varmap
            .data()
            .lock()
            .map_err(|_| candle_core::Error::Msg("the weights are poisoned".into()))?;
        let mut names: Vec<&String> = data.keys().collect();
        names.sort();
        for name in names {
            let var = &data[name];
            let t = var.as_tensor();
            if name.starts_with("hidden") {
                let values: Vec<f32> = (0..t.elem_count())
                    .map(|_| rng.random_range(-bound..bound))
                    .collect();
                var.set(&Tensor::from_vec(values, t.dims(), &device)?)?;
            } else {
                var.set(&t.zeros_like()?)?;
            }
        }
        drop(data);
        Ok(BodyImage {
            config,
            nominal: NominalMap::of(body),
            net,
            varmap,
        })
    }

    fn inputs(&self, samples: &[(&[f64], &[f64])]) -> Result<Tensor, BodyImageError> {
        let (n, m) = (self.config.n_joints, self.config.n_muscles);
        let mut x = Vec::with_capacity(samples.len() * (n + m));
        for (index, (theta, f)) in samples.iter().enumerate() {
            if theta.len() != n || f.len() != m {
                return Err(BodyImageError::Shape {
                    index,
                    expected: n + m,
                    found: theta.len() + f.len(),
                });
            }
            x.extend(theta.iter().map(|v| *v as f32));
            x.extend(f.iter().map(|v| (*v / TENSION_SCALE_N) as f32));
        }
        Ok(Tensor::from_vec(x, (samples.len(), n + m), &Device::Cpu)?)
    }

    /// The lengths [m] of angles `theta_rad` and per-muscle tensions `f_n`.
    pub fn lengths_m(&self, theta_rad: &[f64], f_n: &[f64]) -> Result<Vec<f64>, BodyImageError> {
        let x = self.inputs(&[(theta_rad, f_n)])?;
        let dl = self.net.forward(&x)?.flatten_all()?.to_vec1::<f32>()?;
        Ok(self
            .nominal
            .lengths_m(theta_rad, f_n)
            .iter()
            .zip(dl)
            .map(|(l, d)| l + f64::from(d) / 1000.0)
            .collect())
    }

    /// The lengths [m] at angles `theta_rad` with every muscle pulling `f_n`.
    pub fn lengths_at_tension_m(
        &self,
        theta_rad: &[f64],
        f_n: f64,
    ) -> Result<Vec<f64>, BodyImageError> {
        self.lengths_m(theta_rad, &vec![f_n; self.config.n_muscles])
    }

    /// Fit the correction to `samples` by full-batch Adam (rate `lr`) for
    /// `steps` steps on the squared error in millimetres.
    pub fn fit(
        &mut self,
        samples: &[BodySample],
        steps: usize,
        lr: f64,
    ) -> Result<BodyImageFit, BodyImageError> {
        let pairs: Vec<(&[f64], &[f64])> = samples
            .iter()
            .map(|s| (s.theta_rad.as_slice(), s.tension_n.as_slice()))
            .collect();
        let x = self.inputs(&pairs)?;
        let m = self.config.n_muscles;
        let mut target = Vec::with_capacity(samples.len() * m);
        let mut taut = Vec::with_capacity(samples.len() * m);
        for (index, s) in samples.iter().enumerate() {
            if s.length_m.len() != m {
                return Err(BodyImageError::Shape {
                    index,
                    expected: m,
                    found: s.length_m.len(),
                });
            }
            let nominal = self.nominal.lengths_m(&s.theta_rad, &s.tension_n);
            target.extend(
                s.length_m
                    .iter()
                    .zip(nominal)
                    .map(|(l, n)| ((l - n) * 1000.0) as f32),
            );
            taut.extend(
                s.tension_n
                    .iter()
                    .map(|f| f32::from(u8::from(*f >= TAUT_TENSION_N))),
            );
        }
        let count = taut.iter().sum::<f32>().max(1.0);
        let y = Tensor::from_vec(target, (samples.len(), m), &Device::Cpu)?;
        let mask = Tensor::from_vec(taut, (samples.len(), m), &Device::Cpu)?;
        let mut opt = AdamW::new(
            self.varmap.all_vars(),
            ParamsAdamW {
                lr,
                weight_decay: 0.0,
                ..ParamsAdamW::default()
            },
        )?;
        let mut last = f64::NAN;
        for _ in 0..steps {
            let err = self.net.forward(&x)?.sub(&y)?;
            let loss = (err.sqr()?.mul(&mask)?.sum_all()? / f64::from(count))?;
            opt.backward_step(&loss)?;
            last = f64::from(loss.to_scalar::<f32>()?);
        }
        Ok(BodyImageFit {
            steps,
            final_loss_mm2: last,
        })
    }

    /// Root-mean-square length error over `samples` and every taut muscle
    /// (at least [`TAUT_TENSION_N`]), of this body image and of the nominal
    /// map alone: `(learned, nominal)` [mm].
    pub fn rms_mm(&self, samples: &[BodySample]) -> Result<(f64, f64), BodyImageError> {
        let (mut learned, mut nominal, mut count) = (0.0, 0.0, 0usize);
        for s in samples {
            let h = self.lengths_m(&s.theta_rad, &s.tension_n)?;
            let n = self.nominal.lengths_m(&s.theta_rad, &s.tension_n);
            for (((l, h), n), f) in s.length_m.iter().zip(h).zip(n).zip(&s.tension_n) {
                if *f < TAUT_TENSION_N {
                    continue;
                }
                learned += (l - h).powi(2);
                nominal += (l - n).powi(2);
                count += 1;
            }
        }
        let rms = |sum: f64| (sum / count.max(1) as f64).sqrt() * 1000.0;
        Ok((rms(learned), rms(nominal)))
    }

    /// Write to `path` (JSON, atomically).
    pub fn save(&self, path: &Path) -> Result<(), BodyImageError> {
        let file_err = |message: String| BodyImageError::File {
            path: path.to_path_buf(),
            message,
        };
        let data = self
            .varmap
            .data()
            .lock()
            .map_err(|_| file_err("the weights are poisoned".into()))?;
        let mut tensors = Vec::new();
        for (name, var) in data.iter() {
            let t = var.as_tensor();
            tensors.push((
                name.clone(),
                t.dims().to_vec(),
                t.flatten_all()?.to_vec1::<f32>()?,
            ));
        }
        tensors.sort_by(|a, b| a.0.cmp(&b.0));
        let file = BodyImageFileV1 {
            format_version: FILE_FORMAT_VERSION,
            config: self.config,
            nominal: self.nominal.clone(),
            tensors,
        };
        let bytes = serde_json::to_vec_pretty(&file).map_err(|e| file_err(e.to_string()))?;
        crate::durable::write_atomic(path, &bytes).map_err(|e| file_err(e.to_string()))
    }

    /// Read a body image written by [`BodyImage::save`]; errors name the file.
    pub fn load(path: &Path) -> Result<BodyImage, BodyImageError> {
        let file_err = |message: String| BodyImageError::File {
            path: path.to_path_buf(),
            message,
        };
        let bytes = std::fs::read(path).map_err(|e| file_err(e.to_string()))?;
        let file: BodyImageFileV1 =
            serde_json::from_slice(&bytes).map_err(|e| file_err(e.to_string()))?;
        if file.format_version != FILE_FORMAT_VERSION {
            return Err(file_err(format!(
                "format_version {} (this build reads {FILE_FORMAT_VERSION})",
                file.format_version
            )));
        }
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        let net = CorrectionNet::new(&file.config, vb)?;
        {
            let data = varmap
                .data()
                .lock()
                .map_err(|_| file_err("poisoned".into()))?;
            if data.len() != file.tensors.len() {
                return Err(file_err(format!(
                    "expected {} tensors, found {}",
                    data.len(),
                    file.tensors.len()
                )));
            }
            for (name, shape, values) in &file.tensors {
                let var = data
                    .get(name)
                    .ok_or_else(|| file_err(format!("unknown tensor `{name}`")))?;
                if var.as_tensor().dims() != shape.as_slice()
                    || values.len() != shape.iter().product::<usize>()
                {
                    return Err(file_err(format!(
                        "tensor `{name}`: expected shape {:?}",
                        var.as_tensor().dims()
                    )));
                }
                var.set(&Tensor::from_vec(
                    values.clone(),
                    shape.as_slice(),
                    &Device::Cpu,
                )?)?;
            }
        }
        if file.nominal.l0_m.len() != file.config.n_muscles
            || file.nominal.moment_arm_m.len() != file.config.n_muscles * file.config.n_joints
        {
            return Err(file_err(
                "the nominal map does not match the network's sizes".into(),
            ));
        }
        Ok(BodyImage {
            config: file.config,
            nominal: file.nominal,
            net,
            varmap,
        })
    }
}

#[cfg(test)]
mod tests;
