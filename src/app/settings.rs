//! What the demonstrator changes and expects to find again: the source in
//! use and the last value of each of its parameters, alpha steps, the last
//! labels, the training length. One small TOML file per robot
//! (`<data dir>/station.toml`), rewritten atomically.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::event::LabelForm;
use crate::teleop::tracker::Calibration;

/// Format version of the settings file this build writes.
pub const SETTINGS_VERSION: u32 = 2;

/// The station's persisted settings (disk type, versioned).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StationSettingsV2 {
    /// Must be [`SETTINGS_VERSION`].
    pub format_version: u32,
    /// The teleoperation source last used (its name, e.g. `scripted`).
    pub source: String,
    /// The last value of each parameter, by source name and parameter key.
    pub params: BTreeMap<String, BTreeMap<String, f64>>,
    /// Step of an alpha key press.
    pub alpha_step: f64,
    /// Training epochs: the upper bound of a run (it keeps its best epoch).
    pub epochs: usize,
    /// Ticks of a scripted episode (0: until stopped).
    pub episode_ticks: usize,
    /// The label form's last values.
    pub last_task: String,
    /// Other labels last used, `k=v,...`.
    pub last_labels: String,
    /// Notes last used.
    pub last_notes: String,
    /// Label the PB plot is coloured by (empty: the first source
    /// parameter's).
    pub colour_label: String,
    /// Where the hand tracker's frame sits in the robot's base (set by the
    /// Capture tab's calibration key; none until then).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tracker_calibration: Option<Calibration>,
}

impl Default for StationSettingsV2 {
    fn default() -> Self {
        Self {
            format_version: SETTINGS_VERSION,
            source: String::new(),
            params: BTreeMap::new(),
            alpha_step: 1.0,
            // As `kata train` (the plateau rule ends a run earlier once it
            // has converged).
            epochs: crate::model::train::DEFAULT_EPOCHS,
            episode_ticks: 60,
            last_task: String::new(),
            last_labels: String::new(),
            last_notes: String::new(),
            colour_label: String::new(),
            tracker_calibration: None,
        }
    }
}

/// Why settings could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum SettingsError {
    /// Reading or writing failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not valid settings.
    #[error("{}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the field.
        message: String,
    },
}

/// Fields of a version 1 file that carry over unchanged.
const V1_KEPT: &[&str] = &[
    "alpha_step",
    "epochs",
    "episode_ticks",
    "last_task",
    "last_labels",
    "last_notes",
    "colour_label",
];

impl StationSettingsV2 {
    /// The settings file of data directory `data_dir`.
    pub fn path(data_dir: &Path) -> PathBuf {
        data_dir.join("station.toml")
    }

    /// Load `path`; a missing file gives the defaults. A version 1 file
    /// keeps its generic fields; its demonstrator styles (one fixed
    /// demonstrator's) start again from the defaults.
    pub fn load(path: &Path) -> Result<Self, SettingsError> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Self::default()),
            Err(source) => {
                return Err(SettingsError::Io {
                    path: path.to_path_buf(),
                    source,
                })
            }
        };
        let parse = |message: String| SettingsError::Parse {
            path: path.to_path_buf(),
            message,
        };
        let table: toml::Table = toml::from_str(&text).map_err(|e| parse(e.to_string()))?;
        let version = table
            .get("format_version")
            .and_then(toml::Value::as_integer)
            .unwrap_or(i64::from(SETTINGS_VERSION));
        let table = match version {
            1 => {
                let mut kept: toml::Table = table
                    .into_iter()
                    .filter(|(k, _)| V1_KEPT.contains(&k.as_str()))
                    .collect();
                kept.insert(
                    "format_version".into(),
                    toml::Value::Integer(SETTINGS_VERSION.into()),
                );
                kept
            }
            v if v == i64::from(SETTINGS_VERSION) => table,
            v => {
                return Err(parse(format!(
                    "format_version {v} (this kata reads 1 and {SETTINGS_VERSION})"
                )))
            }
        };
        let settings: Self = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| parse(e.to_string()))?;
        if let Some(c) = &settings.tracker_calibration {
            c.check().map_err(parse)?;
        }
        Ok(settings)
    }

    /// Write to `path` atomically and durably ([`crate::durable::write_atomic`]).
    pub fn save(&self, path: &Path) -> Result<(), SettingsError> {
        let io = |source| SettingsError::Io {
            path: path.to_path_buf(),
            source,
        };
        let text = toml::to_string_pretty(self).map_err(|e| SettingsError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        crate::durable::write_atomic(path, text.as_bytes()).map_err(|e| SettingsError::Io {
            path: e.path,
            source: e.source,
        })
    }

    /// The label form pre-filled with the last values.
    pub fn last_form(&self) -> LabelForm {
        LabelForm {
            task: self.last_task.clone(),
            labels: self.last_labels.clone(),
            outcome: None,
            notes: self.last_notes.clone(),
        }
    }

    /// The last value of parameter `key` of source `source`, if one was kept.
    pub fn param(&self, source: &str, key: &str) -> Option<f64> {
        self.params.get(source)?.get(key).copied()
    }

    /// Keep `value` as the last value of parameter `key` of source `source`.
    pub fn set_param(&mut self, source: &str, key: &str, value: f64) {
        self.params
            .entry(source.to_string())
            .or_default()
            .insert(key.to_string(), value);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_round_trip_and_errors_name_the_field() {
        let dir = tempfile::tempdir().unwrap();
        let path = StationSettingsV2::path(dir.path());
        assert_eq!(
            StationSettingsV2::load(&path).unwrap(),
            StationSettingsV2::default()
        );
        let mut s = StationSettingsV2 {
            alpha_step: 0.5,
            last_task: "reach".into(),
            source: "jog".into(),
            ..StationSettingsV2::default()
        };
        s.set_param("scripted", "gain", 0.25);
        s.save(&path).unwrap();
        assert_eq!(StationSettingsV2::load(&path).unwrap(), s);
        assert_eq!(s.param("scripted", "gain"), Some(0.25));
        std::fs::write(&path, "alpha_stepp = 1.0\n").unwrap();
        let err = StationSettingsV2::load(&path).unwrap_err().to_string();
        assert!(
            err.contains("alpha_stepp") && err.contains("station.toml"),
            "{err}"
        );
        std::fs::write(&path, "format_version = 9\n").unwrap();
        let err = StationSettingsV2::load(&path).unwrap_err().to_string();
        assert!(err.contains("format_version 9"), "{err}");
    }

    #[test]
    fn the_tracker_calibration_is_kept_and_a_bad_one_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = StationSettingsV2::path(dir.path());
        let c = Calibration {
            rotation: [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            translation_m: [0.25, -1.5, 0.75],
        };
        let s = StationSettingsV2 {
            tracker_calibration: Some(c),
            ..StationSettingsV2::default()
        };
        s.save(&path).unwrap();
        assert_eq!(StationSettingsV2::load(&path).unwrap(), s);
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.replace("-1.0", "-2.0")).unwrap();
        let err = StationSettingsV2::load(&path).unwrap_err().to_string();
        assert!(
            err.contains("tracker calibration") && err.contains("station.toml"),
            "{err}"
        );
    }

    #[test]
    fn a_version_1_file_keeps_its_generic_fields() {
        let dir = tempfile::tempdir().unwrap();
        let path = StationSettingsV2::path(dir.path());
        std::fs::write(
            &path,
            "format_version = 1\nf_style_n = 50.0\nf_style_step_n = 25.0\n\
             alpha_step = 0.5\nepochs = 900\nlast_task = \"reach\"\n",
        )
        .unwrap();
        let s = StationSettingsV2::load(&path).unwrap();
        assert_eq!(s.format_version, SETTINGS_VERSION);
        assert_eq!((s.alpha_step, s.epochs), (0.5, 900));
        assert_eq!(s.last_task, "reach");
        assert!(s.params.is_empty());
    }
}
