//! What the demonstrator changes and expects to find again: alpha steps, the
//! demonstrator's styles, the last labels, the training length. One small
//! TOML file per robot (`<data dir>/station.toml`), rewritten atomically.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::event::LabelForm;

/// Format version of the settings file.
pub const SETTINGS_VERSION: u32 = 1;

/// The station's persisted settings (disk type, versioned).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StationSettingsV1 {
    /// Must be [`SETTINGS_VERSION`].
    pub format_version: u32,
    /// Scripted demonstrator force style [N].
    pub f_style_n: f64,
    /// Scripted demonstrator gain [1].
    pub beta: f64,
    /// Step of a force-style key press [N].
    pub f_style_step_n: f64,
    /// Step of an alpha key press.
    pub alpha_step: f64,
    /// Training epochs.
    pub epochs: usize,
    /// Ticks of a scripted episode (0: until stopped).
    pub episode_ticks: usize,
    /// The label form's last values.
    pub last_task: String,
    /// Other labels last used, `k=v,...`.
    pub last_labels: String,
    /// Notes last used.
    pub last_notes: String,
    /// Label the PB plot is coloured by.
    pub colour_label: String,
}

impl Default for StationSettingsV1 {
    fn default() -> Self {
        Self {
            format_version: SETTINGS_VERSION,
            f_style_n: 100.0,
            beta: 0.1,
            f_style_step_n: 25.0,
            alpha_step: 1.0,
            epochs: 1500,
            episode_ticks: 60,
            last_task: String::new(),
            last_labels: String::new(),
            last_notes: String::new(),
            colour_label: "f_style".into(),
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

impl StationSettingsV1 {
    /// The settings file of data directory `data_dir`.
    pub fn path(data_dir: &Path) -> PathBuf {
        data_dir.join("station.toml")
    }

    /// Load `path`; a missing file gives the defaults.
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
        let s: Self = toml::from_str(&text).map_err(|e| SettingsError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        if s.format_version != SETTINGS_VERSION {
            return Err(SettingsError::Parse {
                path: path.to_path_buf(),
                message: format!(
                    "format_version {} (this kata reads {SETTINGS_VERSION})",
                    s.format_version
                ),
            });
        }
        Ok(s)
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_round_trip_and_errors_name_the_field() {
        let dir = tempfile::tempdir().unwrap();
        let path = StationSettingsV1::path(dir.path());
        assert_eq!(
            StationSettingsV1::load(&path).unwrap(),
            StationSettingsV1::default()
        );
        let s = StationSettingsV1 {
            alpha_step: 0.5,
            last_task: "reach".into(),
            ..StationSettingsV1::default()
        };
        s.save(&path).unwrap();
        assert_eq!(StationSettingsV1::load(&path).unwrap(), s);
        std::fs::write(&path, "alpha_stepp = 1.0\n").unwrap();
        let err = StationSettingsV1::load(&path).unwrap_err().to_string();
        assert!(
            err.contains("alpha_stepp") && err.contains("station.toml"),
            "{err}"
        );
    }
}
