//! Episodes as CSV files, the format `kata sim NAME demo` writes and
//! `kata train` reads.
//!
//! One row per control tick: `t` (the tick index 0..T-1), then one column per
//! profile signal named `{name}_{unit in lower case}` in profile order (states,
//! then commands), e.g. `t,theta_rad,f0_n,f1_n,f2_n,lref0_m,lref1_m,lref2_m`.
//! Values are written with full precision. Labels live in a JSON sidecar
//! `NAME.labels.json` next to `NAME.csv` (`{"r": "0.04", ...}`); the episode id
//! is the file stem. Files are written atomically (temporary file + rename).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::Episode;
use crate::profile::{RobotProfile, Signal};

/// An episode file that could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    /// The file or directory could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// File or directory.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The header row is not the one the profile gives.
    #[error("{path}: line 1: expected header `{expected}`, found `{found}`")]
    Header {
        /// File.
        path: PathBuf,
        /// Header the profile gives.
        expected: String,
        /// Header in the file.
        found: String,
    },
    /// A data row is malformed.
    #[error("{path}: line {line}, column {column} (`{column_name}`): {message}")]
    Row {
        /// File.
        path: PathBuf,
        /// Line number, 1-based (the header is line 1).
        line: usize,
        /// Column number, 1-based.
        column: usize,
        /// Column name from the header.
        column_name: String,
        /// What was wrong.
        message: String,
    },
    /// The episode does not fit the profile (wrong number of channels).
    #[error("{path}: episode `{id}` tick {tick}: {message}")]
    Shape {
        /// File being written.
        path: PathBuf,
        /// Episode id.
        id: String,
        /// Tick index.
        tick: usize,
        /// What was wrong.
        message: String,
    },
    /// The labels sidecar is malformed.
    #[error("{path}: labels must be a JSON object of strings: {message}")]
    Labels {
        /// Sidecar file.
        path: PathBuf,
        /// Parser's message.
        message: String,
    },
}

/// The CSV column name of one signal: `{name}_{unit lowercased}`, e.g. `f0_n`.
pub fn column_name(signal: &Signal) -> String {
    format!("{}_{}", signal.name, signal.unit.to_lowercase())
}

/// The header row for `profile`: `t` then [`column_name`] of every signal, joined by commas.
pub fn header(profile: &RobotProfile) -> String {
    let mut h = String::from("t");
    for s in &profile.signals {
        h.push(',');
        h.push_str(&column_name(s));
    }
    h
}

/// The labels sidecar of the episode file `csv_path`: `NAME.labels.json` next to `NAME.csv`.
pub fn labels_path(csv_path: &Path) -> PathBuf {
    let stem = csv_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    csv_path.with_file_name(format!("{stem}.labels.json"))
}

/// Write `episode` to `path` as CSV (and its labels to the sidecar), both
/// atomically. `period_s` is the control period [s]; the `t` column is the
/// tick index, so the period only has to be positive and finite (it is the
/// caller's statement that the episode was recorded at that period).
pub fn write_csv(
    path: &Path,
    episode: &Episode,
    profile: &RobotProfile,
    period_s: f64,
) -> Result<(), CsvError> {
    let shape = |tick: usize, message: String| CsvError::Shape {
        path: path.to_path_buf(),
        id: episode.id.clone(),
        tick,
        message,
    };
    if !(period_s.is_finite() && period_s > 0.0) {
        return Err(shape(
            0,
            format!("control period must be > 0 s, found {period_s}"),
        ));
    }
    if episode.command.len() != episode.state.len() {
        return Err(shape(
            0,
            format!(
                "{} state rows but {} command rows",
                episode.state.len(),
                episode.command.len()
            ),
        ));
    }
    let (ns, nu) = (profile.n_state(), profile.n_command());
    let mut text = header(profile);
    text.push('\n');
    for (t, (s, u)) in episode.state.iter().zip(&episode.command).enumerate() {
        if s.len() != ns || u.len() != nu {
            return Err(shape(
                t,
                format!(
                    "profile `{}` has {ns} state and {nu} command channels, found {} and {}",
                    profile.name,
                    s.len(),
                    u.len()
                ),
            ));
        }
        let _ = write!(text, "{t}");
        for v in s.iter().chain(u) {
            let _ = write!(text, ",{v}");
        }
        text.push('\n');
    }
    write_atomic(path, text.as_bytes())?;
    let labels_file = labels_path(path);
    let json = serde_json::to_string_pretty(&episode.labels).map_err(|e| CsvError::Labels {
        path: labels_file.clone(),
        message: e.to_string(),
    })?;
    write_atomic(&labels_file, json.as_bytes())
}

/// Write `bytes` to `path` atomically and durably.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CsvError> {
    crate::durable::write_atomic(path, bytes).map_err(|e| CsvError::Io {
        path: e.path,
        source: e.source,
    })
}

/// Read the episode at `path`, checking its header against `profile`. The id
/// is the file stem; labels come from the sidecar if there is one.
pub fn read_csv(path: &Path, profile: &RobotProfile) -> Result<Episode, CsvError> {
    let text = std::fs::read_to_string(path).map_err(|source| CsvError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let expected = header(profile);
    let mut lines = text.lines().enumerate();
    let found = lines.next().map(|(_, l)| l.trim()).unwrap_or("");
    if found != expected {
        return Err(CsvError::Header {
            path: path.to_path_buf(),
            expected,
            found: found.to_string(),
        });
    }
    let names: Vec<&str> = expected.split(',').collect();
    let ns = profile.n_state();
    let mut state = Vec::new();
    let mut command = Vec::new();
    for (i, line) in lines {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let row_err = |column: usize, message: String| CsvError::Row {
            path: path.to_path_buf(),
            line: i + 1,
            column: column + 1,
            column_name: names.get(column).copied().unwrap_or("?").to_string(),
            message,
        };
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != names.len() {
            let col = fields.len().min(names.len());
            return Err(row_err(
                col.saturating_sub(1),
                format!("expected {} fields, found {}", names.len(), fields.len()),
            ));
        }
        let tick = state.len();
        match fields[0].parse::<usize>() {
            Ok(t) if t == tick => {}
            _ => {
                return Err(row_err(
                    0,
                    format!("expected tick index {tick}, found `{}`", fields[0]),
                ))
            }
        }
        let mut values = Vec::with_capacity(fields.len() - 1);
        for (c, f) in fields.iter().enumerate().skip(1) {
            match f.parse::<f64>() {
                Ok(v) if v.is_finite() => values.push(v),
                _ => return Err(row_err(c, format!("expected a finite number, found `{f}`"))),
            }
        }
        let u = values.split_off(ns);
        state.push(values);
        command.push(u);
    }
    let labels = read_labels(&labels_path(path))?;
    let id = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok(Episode {
        id,
        labels,
        state,
        command,
    })
}

/// The labels in the sidecar at `path`; empty if there is none.
fn read_labels(path: &Path) -> Result<BTreeMap<String, String>, CsvError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(BTreeMap::new()),
        Err(source) => {
            return Err(CsvError::Io {
                path: path.to_path_buf(),
                source,
            })
        }
    };
    serde_json::from_str(&text).map_err(|e| CsvError::Labels {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Read every `*.csv` file in `dir` (not recursing), sorted by file name.
pub fn read_dir(dir: &Path, profile: &RobotProfile) -> Result<Vec<Episode>, CsvError> {
    let io = |source| CsvError::Io {
        path: dir.to_path_buf(),
        source,
    };
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        if path.is_file() && path.extension().is_some_and(|e| e == "csv") {
            files.push(path);
        }
    }
    files.sort();
    files.iter().map(|p| read_csv(p, profile)).collect()
}

#[cfg(test)]
mod tests;
