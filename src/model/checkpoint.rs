//! Checkpoints: weights as safetensors plus a JSON sidecar, written atomically.
//!
//! A checkpoint at `model.safetensors` is two files:
//! - `model.safetensors`: every weight tensor under its
//!   [`RnnpbConfig::tensor_shapes`] name, and when Adam's state is saved also
//!   `adam.m`, `adam.v` (flat, `[n_params]`, in [`Params::data`] order) and
//!   `adam.pb_m`, `adam.pb_v` (flat, `[K * N_p]`, episode-major in
//!   [`CheckpointMeta::pb`] order);
//! - `model.safetensors.json` ([`sidecar_path`]): the [`CheckpointMeta`]
//!   fields, `optimizer` (`{"step": n}` or `null`) and `weights_sha256`.
//!
//! A policy for a robot with a camera also holds its autoencoder
//! ([`VisionPart`], `vision.rs`): its tensors under `vision.` in the same
//! weights file and its settings as the sidecar's optional `vision` field.
//!
//! Each file is written to a temp file in the same directory, fsynced,
//! renamed over the target, then the directory is fsynced. The weights go
//! first and the sidecar last, so a sidecar marks a complete checkpoint; its
//! SHA-256 of the weights detects a mismatched pair.

use std::collections::{BTreeMap, HashMap};
use std::fs;
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::engine::Params;
use super::norm::Normalizer;
use super::pb::{episode_travel, Travel};
use super::rnnpb::{params_from_tensors, params_to_tensors, ParamsError, RnnpbConfig};
use crate::durable::{self, FileError, Staged};
use crate::episode::Episode;

mod vision;

pub use vision::{
    AeConfigV1, AeMoments, VisionMeta, VisionOptimizer, VisionPart, VISION_FORMAT_VERSION,
    VISION_PREFIX,
};

/// The sidecar format this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;

/// One training episode's learned parametric bias.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PbEntry {
    /// Episode id.
    pub episode_id: String,
    /// The episode's labels (e.g. style names).
    pub labels: BTreeMap<String, String>,
    /// The learned `p_k` (`N_p` values).
    pub p: Vec<f64>,
    /// The episode's length [ticks]: a whole task's, for the online PB
    /// update ([`crate::model::pb::PbSettings::task_ticks`]); 0 in sidecars
    /// written before it was recorded.
    #[serde(default)]
    pub ticks: usize,
    /// The farthest the profile's task channels got from the episode's
    /// first row ([`crate::model::pb::task_channels`], in their units), for
    /// the online update's reach guard; `None` in sidecars written before it
    /// was recorded.
    #[serde(default)]
    pub reach: Option<f64>,
}

impl PbEntry {
    /// The entry of `episode` with its learned `p`, recording its length
    /// and how far `task_channels` travelled in it.
    pub fn of(episode: &Episode, p: Vec<f64>, task_channels: &[usize]) -> Self {
        Self {
            episode_id: episode.id.clone(),
            labels: episode.labels.clone(),
            p,
            ticks: episode.len(),
            reach: (!task_channels.is_empty())
                .then(|| episode_travel(episode, task_channels, Travel::Farthest)),
        }
    }
}

/// Everything about a checkpoint except the tensors (the JSON sidecar).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// Sidecar format version, [`FORMAT_VERSION`].
    pub format_version: u32,
    /// Network shape.
    pub config: RnnpbConfig,
    /// Robot profile the model was trained for.
    pub profile_name: String,
    /// Hash of that profile.
    pub profile_hash: String,
    /// Normalisation of `x` used in training (`N_x` channels).
    pub normalizer: Normalizer,
    /// Learned `p` of every training episode.
    pub pb: Vec<PbEntry>,
    /// Training loss per epoch (non-finite values are stored as `null`).
    #[serde(with = "finite_or_null")]
    pub loss_history: Vec<f64>,
    /// Training seed.
    pub seed: u64,
    /// Epochs trained so far.
    pub epochs_done: usize,
    /// Epochs asked for.
    pub epochs_target: usize,
    /// Training wall time so far, seconds.
    pub wall_s: f64,
    /// The input noise it was trained with [z-units]
    /// ([`crate::model::train::TrainConfig::input_noise_z`]); 0 in sidecars
    /// written before it was recorded, which trained on clean inputs.
    #[serde(default)]
    pub input_noise_z: f32,
    /// The arithmetic of its training products
    /// ([`crate::model::train::TrainConfig::precision`]); f32 in sidecars
    /// written before it was recorded.
    #[serde(default)]
    pub precision: crate::model::engine::Precision,
}

impl CheckpointMeta {
    /// The best epoch's loss and that epoch (1-based): what a finished run's
    /// weights give, since a run ends at its best epoch. `None` without a
    /// finite loss.
    pub fn best_loss(&self) -> Option<(f64, usize)> {
        super::train::best_epoch(&self.loss_history)
    }
}

/// Adam's state, to resume training exactly.
#[derive(Debug, Clone, PartialEq)]
pub struct AdamMoments {
    /// Number of Adam steps taken (for bias correction).
    pub step: u64,
    /// First moment of the weights, [`Params::data`] layout.
    pub m: Vec<f32>,
    /// Second moment of the weights, [`Params::data`] layout.
    pub v: Vec<f32>,
    /// First moment of every episode's `p`, flat, `[K * N_p]`.
    pub pb_m: Vec<f32>,
    /// Second moment of every episode's `p`, flat, `[K * N_p]`.
    pub pb_v: Vec<f32>,
}

/// The optimiser part of the sidecar (the moments live in the weights file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OptimizerState {
    /// Adam step counter.
    pub step: u64,
}

/// A model checkpoint: metadata, weights, optionally Adam's state.
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    /// Sidecar contents.
    pub meta: CheckpointMeta,
    /// Weights (`params.config` must equal `meta.config`).
    pub params: Params,
    /// Adam's state, when training may resume.
    pub adam: Option<AdamMoments>,
    /// The camera's autoencoder, for a robot whose state is the image latent.
    pub vision: Option<VisionPart>,
}

/// Why a checkpoint could not be saved or loaded. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The weights file has no sidecar (an incomplete checkpoint).
    #[error("{}: checkpoint sidecar is missing (the weights file alone is an incomplete checkpoint)", path.display())]
    MissingSidecar {
        /// The sidecar path looked for.
        path: PathBuf,
    },
    /// The sidecar is not valid JSON or has a bad or missing field.
    #[error("{}: bad checkpoint sidecar: {source}", path.display())]
    Json {
        /// The sidecar.
        path: PathBuf,
        /// The parse error (names the field and position).
        source: serde_json::Error,
    },
    /// The sidecar's format version is not [`FORMAT_VERSION`].
    #[error("{}: unsupported checkpoint format_version {found} (this build reads {FORMAT_VERSION})", path.display())]
    Version {
        /// The sidecar.
        path: PathBuf,
        /// Version found.
        found: String,
    },
    /// The weights file does not hash to what the sidecar says.
    #[error("{}: weights file does not match its sidecar (SHA-256 {found}, sidecar expects {expected}); truncated, corrupt or from another checkpoint", path.display())]
    HashMismatch {
        /// The weights file.
        path: PathBuf,
        /// Hash in the sidecar.
        expected: String,
        /// Hash of the file.
        found: String,
    },
    /// The weights file is not valid safetensors.
    #[error("{}: bad safetensors data: {source}", path.display())]
    Safetensors {
        /// The weights file.
        path: PathBuf,
        /// The candle error.
        source: Box<candle_core::Error>,
    },
    /// A weight tensor is missing or has the wrong shape.
    #[error("{}: {source}", path.display())]
    Tensor {
        /// The weights file.
        path: PathBuf,
        /// Which tensor and what is wrong.
        source: Box<ParamsError>,
    },
    /// The contents are inconsistent (e.g. `p` width vs. config).
    #[error("{}: {reason}", path.display())]
    Invalid {
        /// The file concerned.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// The sidecar path of a checkpoint: `path` with `.json` appended
/// (`model.safetensors` -> `model.safetensors.json`).
pub fn sidecar_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".json");
    PathBuf::from(s)
}

/// The sidecar as written on disk.
#[derive(Serialize, Deserialize)]
struct Sidecar {
    #[serde(flatten)]
    meta: CheckpointMeta,
    optimizer: Option<OptimizerState>,
    weights_sha256: String,
    /// Absent in checkpoints without an autoencoder (and in every older one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    vision: Option<VisionMeta>,
}

const ADAM_M: &str = "adam.m";
const ADAM_V: &str = "adam.v";
const ADAM_PB_M: &str = "adam.pb_m";
const ADAM_PB_V: &str = "adam.pb_v";

impl Checkpoint {
    /// Writes the weights (and Adam's moments) to `path` and the sidecar to
    /// [`sidecar_path`]`(path)`, each atomically, weights first. Replaces an
    /// existing checkpoint.
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        self.validate(path)?;
        let dev = Device::Cpu;
        let candle_err = |source| CheckpointError::Safetensors {
            path: path.to_path_buf(),
            source: Box::new(source),
        };
        let mut tensors = params_to_tensors(&self.params, &dev).map_err(candle_err)?;
        if let Some(adam) = &self.adam {
            for (name, v) in [
                (ADAM_M, &adam.m),
                (ADAM_V, &adam.v),
                (ADAM_PB_M, &adam.pb_m),
                (ADAM_PB_V, &adam.pb_v),
            ] {
                let t = Tensor::from_slice(v, v.len(), &dev).map_err(candle_err)?;
                tensors.insert(name.to_string(), t);
            }
        }
        if let Some(v) = &self.vision {
            v.insert_tensors(&mut tensors, &dev).map_err(candle_err)?;
        }
        // Order, so that a crash anywhere leaves a loadable checkpoint: the
        // new weights staged, their sidecar as `pending`, the weights renamed
        // into place, the sidecar renamed into place.
        let (staged, digest) = stage(path, |tmp| {
            candle_core::safetensors::save(&tensors, tmp).map_err(candle_err)
        })?;
        let sidecar = Sidecar {
            meta: self.meta.clone(),
            optimizer: self.adam.as_ref().map(|a| OptimizerState { step: a.step }),
            weights_sha256: digest,
            vision: self.vision.as_ref().map(|v| v.meta.clone()),
        };
        let side = sidecar_path(path);
        let json = serde_json::to_vec_pretty(&sidecar).map_err(|source| CheckpointError::Json {
            path: side.clone(),
            source,
        })?;
        let pending = pending_sidecar_path(path);
        durable::write_atomic(&pending, &json)?;
        staged.commit(path)?;
        // The pending sidecar is complete and durable: move it into place.
        Ok(durable::rename(&pending, &side)?)
    }

    /// [`Self::load`], or `None` when there is no checkpoint at `path` (no
    /// sidecar): what resuming and warm starts read.
    pub fn load_if_present(path: &Path) -> Result<Option<Checkpoint>, CheckpointError> {
        if sidecar_path(path).exists() {
            Self::load(path).map(Some)
        } else {
            Ok(None)
        }
    }

    /// Reads the checkpoint at `path` (weights) and its sidecar, checking the
    /// format version, the weights hash and every tensor's shape.
    pub fn load(path: &Path) -> Result<Checkpoint, CheckpointError> {
        let bytes = fs::read(path).map_err(|source| CheckpointError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let found = hex_sha256(&bytes);
        let sidecar = match read_sidecar(&sidecar_path(path)) {
            Ok(sc) if found.eq_ignore_ascii_case(&sc.weights_sha256) => sc,
            first => {
                // A crash between renaming the weights and their sidecar
                // leaves the matching sidecar pending.
                match read_sidecar(&pending_sidecar_path(path)) {
                    Ok(sc) if found.eq_ignore_ascii_case(&sc.weights_sha256) => sc,
                    _ => match first {
                        Ok(sc) => {
                            return Err(CheckpointError::HashMismatch {
                                path: path.to_path_buf(),
                                expected: sc.weights_sha256,
                                found,
                            })
                        }
                        Err(e) => return Err(e),
                    },
                }
            }
        };
        let tensors =
            candle_core::safetensors::load_buffer(&bytes, &Device::Cpu).map_err(|source| {
                CheckpointError::Safetensors {
                    path: path.to_path_buf(),
                    source: Box::new(source),
                }
            })?;
        let meta = sidecar.meta;
        let params = params_from_tensors(&meta.config, &tensors).map_err(|source| {
            CheckpointError::Tensor {
                path: path.to_path_buf(),
                source: Box::new(source),
            }
        })?;
        let adam = match sidecar.optimizer {
            None => None,
            Some(opt) => {
                let n_pb = meta.pb.len() * meta.config.n_pb;
                let n = params.data.len();
                let get = |name: &str, len: usize| read_flat(path, &tensors, name, len);
                Some(AdamMoments {
                    step: opt.step,
                    m: get(ADAM_M, n)?,
                    v: get(ADAM_V, n)?,
                    pb_m: get(ADAM_PB_M, n_pb)?,
                    pb_v: get(ADAM_PB_V, n_pb)?,
                })
            }
        };
        let vision = match sidecar.vision {
            None => None,
            Some(v) => Some(VisionPart::from_tensors(v, &tensors, path)?),
        };
        let ckpt = Checkpoint {
            meta,
            params,
            adam,
            vision,
        };
        ckpt.validate(&sidecar_path(path))?;
        Ok(ckpt)
    }

    /// Consistency of the parts; errors name `path`.
    fn validate(&self, path: &Path) -> Result<(), CheckpointError> {
        let invalid = |reason: String| {
            Err(CheckpointError::Invalid {
                path: path.to_path_buf(),
                reason,
            })
        };
        let cfg = &self.meta.config;
        if self.meta.format_version != FORMAT_VERSION {
            return invalid(format!(
                "format_version is {}, this build writes {FORMAT_VERSION}",
                self.meta.format_version
            ));
        }
        if &self.params.config != cfg {
            return invalid("the weights' config differs from the sidecar's config".into());
        }
        if self.params.data.len() != cfg.n_params() {
            return invalid(format!(
                "{} weights, the config needs {}",
                self.params.data.len(),
                cfg.n_params()
            ));
        }
        let n = &self.meta.normalizer;
        if n.mean.len() != cfg.n_x() || n.std.len() != cfg.n_x() {
            return invalid(format!(
                "normalizer has {} means and {} stds, the config has N_x = {}",
                n.mean.len(),
                n.std.len(),
                cfg.n_x()
            ));
        }
        for e in &self.meta.pb {
            if e.p.len() != cfg.n_pb {
                return invalid(format!(
                    "PB of episode `{}` has {} values, the config has N_p = {}",
                    e.episode_id,
                    e.p.len(),
                    cfg.n_pb
                ));
            }
        }
        if let Some(a) = &self.adam {
            let n_pb = self.meta.pb.len() * cfg.n_pb;
            let n = self.params.data.len();
            for (name, len, want) in [
                (ADAM_M, a.m.len(), n),
                (ADAM_V, a.v.len(), n),
                (ADAM_PB_M, a.pb_m.len(), n_pb),
                (ADAM_PB_V, a.pb_v.len(), n_pb),
            ] {
                if len != want {
                    return invalid(format!("`{name}` has {len} values, expected {want}"));
                }
            }
        }
        if let Some(problem) = self.vision.as_ref().and_then(VisionPart::problem) {
            return invalid(problem);
        }
        Ok(())
    }
}

fn read_flat(
    path: &Path,
    tensors: &HashMap<String, Tensor>,
    name: &str,
    len: usize,
) -> Result<Vec<f32>, CheckpointError> {
    let tensor_err = |source| CheckpointError::Tensor {
        path: path.to_path_buf(),
        source: Box::new(source),
    };
    let t = tensors.get(name).ok_or_else(|| {
        tensor_err(ParamsError::Missing {
            name: name.to_string(),
        })
    })?;
    if t.dims() != [len] {
        return Err(tensor_err(ParamsError::Shape {
            name: name.to_string(),
            expected: vec![len],
            found: t.dims().to_vec(),
        }));
    }
    t.to_dtype(candle_core::DType::F32)
        .and_then(|t| t.to_vec1::<f32>())
        .map_err(|source| {
            tensor_err(ParamsError::Candle {
                name: name.to_string(),
                source,
            })
        })
}

fn hex_sha256(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

impl From<FileError> for CheckpointError {
    fn from(e: FileError) -> Self {
        CheckpointError::Io {
            path: e.path,
            source: e.source,
        }
    }
}

/// Stage a new version of `path` with `write` ([`durable::stage`]), readable
/// by others; returns it with the hex SHA-256 of what was written.
fn stage(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), CheckpointError>,
) -> Result<(Staged, String), CheckpointError> {
    let staged = durable::stage(path, |tmp: &Path| {
        write(tmp)?;
        // The safetensors writer creates owner-only files; a checkpoint is
        // ordinary data that others on the machine may read.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            fs::set_permissions(tmp, fs::Permissions::from_mode(0o644))
                .map_err(|e| FileError::new(tmp, e))?;
        }
        Ok::<(), CheckpointError>(())
    })?;
    let bytes = fs::read(staged.path()).map_err(|e| FileError::new(staged.path(), e))?;
    Ok((staged, hex_sha256(&bytes)))
}

/// Read and version-check one sidecar file.
fn read_sidecar(side: &Path) -> Result<Sidecar, CheckpointError> {
    let side = side.to_path_buf();
    let json = match fs::read(&side) {
        Ok(j) => j,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(CheckpointError::MissingSidecar { path: side });
        }
        Err(source) => return Err(CheckpointError::Io { path: side, source }),
    };
    let json_err = |source| CheckpointError::Json {
        path: side.clone(),
        source,
    };
    // Check the version before the fields, so a newer format is reported as such.
    let value: serde_json::Value = serde_json::from_slice(&json).map_err(json_err)?;
    match value.get("format_version") {
        Some(v) if v.as_u64() == Some(u64::from(FORMAT_VERSION)) => {}
        Some(v) => {
            return Err(CheckpointError::Version {
                path: side,
                found: v.to_string(),
            })
        }
        None => {
            return Err(CheckpointError::Invalid {
                path: side,
                reason: "bad checkpoint sidecar: missing field `format_version`".into(),
            })
        }
    }
    serde_json::from_value(value).map_err(json_err)
}

/// Where the next sidecar waits while its weights are being put in place:
/// after a crash between the two renames, [`Checkpoint::load`] finds the
/// sidecar that matches the weights here.
fn pending_sidecar_path(path: &Path) -> PathBuf {
    let side = sidecar_path(path);
    let name = side
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    side.with_file_name(format!(".{name}.pending"))
}

/// Serde for `Vec<f64>` that stores non-finite values as `null` (JSON has no
/// NaN) and reads `null` back as NaN.
mod finite_or_null {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        v.iter()
            .map(|x| x.is_finite().then_some(*x))
            .collect::<Vec<_>>()
            .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        Ok(Vec::<Option<f64>>::deserialize(d)?
            .into_iter()
            .map(|x| x.unwrap_or(f64::NAN))
            .collect())
    }
}

#[cfg(test)]
mod tests;
