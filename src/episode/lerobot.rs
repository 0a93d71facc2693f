//! LeRobot datasets (format v3.0, `huggingface/lerobot`) in and out.
//!
//! [`export`] writes a directory of kata episodes as a LeRobot dataset:
//! `meta/info.json`, `meta/stats.json`, `meta/tasks.parquet`,
//! `meta/episodes/chunk-000/file-000.parquet` and the frames in
//! `data/chunk-XXX/file-YYY.parquet` (one row group per episode), with the
//! camera's frames embedded as PNG images or as H.264 MP4 video under
//! `videos/` ([`video`]). [`import`] reads such a dataset
//! (kata's or another tool's) back into kata episodes: MCAP files that hold
//! the messages a robot with the given profile would have sent, so training
//! reads them like any recording.
//!
//! The layout follows LeRobot's `datasets/utils.py` (`DEFAULT_DATA_PATH`,
//! `DEFAULT_EPISODES_PATH`, `DEFAULT_TASKS_PATH`, `DEFAULT_FEATURES`) and
//! `lerobot-dataset-v3.mdx`. Files only: no terminal or network I/O.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::align::AlignError;
use super::recording::RecordError;
use super::store::StoreError;
use crate::profile::{RobotProfile, Signal, SignalKind, SignalRole};

pub mod export;
pub mod import;
mod rolling;
mod stats;
pub mod video;

pub use export::{export, ExportOptions, ExportReport, FrameExport};
pub use import::{import, ImportOptions, ImportReport};

/// The format version kata writes and reads (`codebase_version`).
pub const CODEBASE_VERSION: &str = "v3.0";
/// The feature holding the state signals `s`.
pub const STATE_FEATURE: &str = "observation.state";
/// The feature holding the command signals `u`.
pub const ACTION_FEATURE: &str = "action";
/// Camera features are named `observation.images.<camera>`.
pub const IMAGE_PREFIX: &str = "observation.images.";
/// Where the frames go (LeRobot's `DEFAULT_DATA_PATH`).
pub const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
/// The per-episode metadata (LeRobot's `DEFAULT_EPISODES_PATH`, first file).
pub const EPISODES_FILE: &str = "meta/episodes/chunk-000/file-000.parquet";
/// The task table (LeRobot's `DEFAULT_TASKS_PATH`).
pub const TASKS_FILE: &str = "meta/tasks.parquet";
/// The dataset's schema and totals.
pub const INFO_FILE: &str = "meta/info.json";
/// The normalisation statistics.
pub const STATS_FILE: &str = "meta/stats.json";
/// Files per chunk directory (LeRobot's `DEFAULT_CHUNK_SIZE`).
pub const CHUNK_SIZE: u64 = 1000;
/// A data file is closed once it passes this size [MB]
/// (LeRobot's `DEFAULT_DATA_FILE_SIZE_IN_MB`).
pub const DATA_FILE_SIZE_MB: u64 = 100;
/// A video file is closed once it passes this size [MB]
/// (LeRobot's `DEFAULT_VIDEO_FILE_SIZE_IN_MB`).
pub const VIDEO_FILE_SIZE_MB: u64 = 200;
/// Where the camera's video goes (LeRobot's `DEFAULT_VIDEO_PATH`).
pub const VIDEO_PATH: &str = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";
/// Extra episode columns kata adds: its episode id.
pub const KATA_ID_COLUMN: &str = "kata/id";
/// Extra episode column: the labels as a JSON object.
pub const KATA_LABELS_COLUMN: &str = "kata/labels";
/// Extra episode column: the outcome (`success`, `failure`, ...).
pub const KATA_OUTCOME_COLUMN: &str = "kata/outcome";
/// Extra episode column: the learned `p_k` (with a checkpoint).
pub const KATA_PB_COLUMN: &str = "kata/p";

/// What `meta/info.json` holds (the fields kata writes; others are ignored
/// on reading).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InfoV3 {
    /// `v3.0`.
    pub codebase_version: String,
    /// Robot name.
    #[serde(default)]
    pub robot_type: Option<String>,
    /// Episodes in the dataset.
    #[serde(default)]
    pub total_episodes: u64,
    /// Frames in the dataset.
    #[serde(default)]
    pub total_frames: u64,
    /// Distinct tasks.
    #[serde(default)]
    pub total_tasks: u64,
    /// Files per chunk directory.
    #[serde(default = "default_chunk_size")]
    pub chunks_size: u64,
    /// Size at which a data file is closed [MB].
    #[serde(default = "default_data_mb")]
    pub data_files_size_in_mb: u64,
    /// Size at which a video file is closed [MB].
    #[serde(default = "default_video_mb")]
    pub video_files_size_in_mb: u64,
    /// Frames per second (kata: the profile's control rate) [Hz]; written
    /// as an integer when it is one, as LeRobot writes it.
    #[serde(serialize_with = "whole_when_integral")]
    pub fps: f64,
    /// Splits, e.g. `train: "0:15"`.
    #[serde(default)]
    pub splits: BTreeMap<String, String>,
    /// Template of the data files' paths.
    #[serde(default = "default_data_path")]
    pub data_path: String,
    /// Template of the video files' paths (`null`: no video).
    #[serde(default)]
    pub video_path: Option<String>,
    /// Every column of the data files: dtype, shape, names.
    pub features: BTreeMap<String, FeatureV3>,
}

fn whole_when_integral<S: serde::Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        s.serialize_i64(*v as i64)
    } else {
        s.serialize_f64(*v)
    }
}

fn default_chunk_size() -> u64 {
    CHUNK_SIZE
}
fn default_data_mb() -> u64 {
    DATA_FILE_SIZE_MB
}
fn default_video_mb() -> u64 {
    VIDEO_FILE_SIZE_MB
}
fn default_data_path() -> String {
    DATA_PATH.to_string()
}

/// One feature of `info.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureV3 {
    /// `float32`, `int64`, `image`, `video`, ...
    pub dtype: String,
    /// Shape of one frame's value (`[1]` for a scalar, `[H, W, 3]` for an image).
    pub shape: Vec<usize>,
    /// Names of the entries: a list, or LeRobot's older `{"motors": [...]}`.
    #[serde(default)]
    pub names: serde_json::Value,
    /// A video feature's `video.*` details (codec, pixel format, size, fps).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub info: Option<serde_json::Value>,
}

impl FeatureV3 {
    /// A float32 vector feature named entry by entry.
    fn vector(names: Vec<String>) -> Self {
        FeatureV3 {
            dtype: "float32".into(),
            shape: vec![names.len()],
            names: serde_json::json!(names),
            info: None,
        }
    }

    /// A scalar feature.
    fn scalar(dtype: &str) -> Self {
        FeatureV3 {
            dtype: dtype.into(),
            shape: vec![1],
            names: serde_json::Value::Null,
            info: None,
        }
    }

    /// The entry names, when the feature has them as a list (or as the one
    /// list of a `{"motors": [...]}` object).
    pub fn entry_names(&self) -> Option<Vec<String>> {
        let list = match &self.names {
            serde_json::Value::Array(a) => a,
            serde_json::Value::Object(o) if o.len() == 1 => o.values().next()?.as_array()?,
            _ => return None,
        };
        list.iter()
            .map(|v| v.as_str().map(str::to_string))
            .collect()
    }
}

/// Why a LeRobot dataset could not be written or read. Every variant names
/// the file, and where it can the field.
#[derive(Debug, thiserror::Error)]
pub enum LeRobotError {
    /// A file or directory could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// A Parquet file could not be written or read.
    #[error("{path}: {source}")]
    Parquet {
        /// The file.
        path: PathBuf,
        /// Cause.
        source: parquet::errors::ParquetError,
    },
    /// Arrow arrays did not fit together.
    #[error("{path}: {source}")]
    Arrow {
        /// The file.
        path: PathBuf,
        /// Cause.
        source: arrow_schema::ArrowError,
    },
    /// A JSON file did not parse or lacks a field (serde's message names it).
    #[error("{path}: {message}")]
    Json {
        /// The file.
        path: PathBuf,
        /// Parser's message.
        message: String,
    },
    /// A field or column has the wrong type, shape or value.
    #[error("{path}: field `{field}`: {expected}")]
    Field {
        /// The file.
        path: PathBuf,
        /// The field or column, e.g. `features.observation.state.shape`.
        field: String,
        /// What was expected, and what was found.
        expected: String,
    },
    /// A kata episode could not be read.
    #[error(transparent)]
    Align(#[from] AlignError),
    /// The episode directory could not be read or written.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// An imported episode could not be written.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// Nothing to export or import.
    #[error("{path}: {what}")]
    Empty {
        /// The directory.
        path: PathBuf,
        /// What was missing.
        what: String,
    },
}

impl LeRobotError {
    fn io(path: &Path) -> impl FnOnce(std::io::Error) -> LeRobotError + '_ {
        move |source| LeRobotError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    fn parquet(path: &Path) -> impl FnOnce(parquet::errors::ParquetError) -> LeRobotError + '_ {
        move |source| LeRobotError::Parquet {
            path: path.to_path_buf(),
            source,
        }
    }

    fn arrow(path: &Path) -> impl FnOnce(arrow_schema::ArrowError) -> LeRobotError + '_ {
        move |source| LeRobotError::Arrow {
            path: path.to_path_buf(),
            source,
        }
    }

    fn field(path: &Path, field: impl Into<String>, expected: impl Into<String>) -> LeRobotError {
        LeRobotError::Field {
            path: path.to_path_buf(),
            field: field.into(),
            expected: expected.into(),
        }
    }
}

/// The camera feature of `profile`: `observation.images.<camera>`, the
/// camera being the first part of its topic (`head_camera/image_raw` ->
/// `head_camera`).
pub fn camera_feature(profile: &RobotProfile) -> Option<String> {
    let camera = profile.camera.as_ref()?;
    let name = camera
        .topic
        .split('/')
        .find(|s| !s.is_empty())
        .unwrap_or("camera");
    Some(format!("{IMAGE_PREFIX}{name}"))
}

/// Whether a dataset holds `signal`: a camera latent is computed from the
/// images, not measured, so it is neither exported nor imported.
fn is_measured(signal: &Signal) -> bool {
    signal.kind != SignalKind::ImageLatent
}

/// The names of `profile`'s signals of `role`, in profile order.
fn signal_names(profile: &RobotProfile, role: SignalRole) -> Vec<String> {
    profile
        .signals
        .iter()
        .filter(|s| s.role == role)
        .map(|s| s.name.clone())
        .collect()
}

/// `template` (a LeRobot path template) for chunk `chunk` and file `file`.
fn chunk_file_path(template: &str, chunk: u64, file: u64) -> String {
    template
        .replace("{chunk_index:03d}", &format!("{chunk:03}"))
        .replace("{file_index:03d}", &format!("{file:03}"))
}

/// Read and parse `meta/info.json` of the dataset at `root`.
pub fn read_info(root: &Path) -> Result<InfoV3, LeRobotError> {
    let path = root.join(INFO_FILE);
    let file = File::open(&path).map_err(LeRobotError::io(&path))?;
    let info: InfoV3 =
        serde_json::from_reader(std::io::BufReader::new(file)).map_err(|e| LeRobotError::Json {
            path: path.clone(),
            message: e.to_string(),
        })?;
    if !info.codebase_version.starts_with("v3") {
        return Err(LeRobotError::field(
            &path,
            "codebase_version",
            format!(
                "kata reads LeRobot datasets v3.x, found `{}` (LeRobot's `convert_dataset_v21_to_v30` converts older ones)",
                info.codebase_version
            ),
        ));
    }
    if !(info.fps.is_finite() && info.fps > 0.0) {
        return Err(LeRobotError::field(
            &path,
            "fps",
            format!("a positive frame rate, found {}", info.fps),
        ));
    }
    Ok(info)
}

#[cfg(test)]
mod tests;
