//! An episode directory: one MCAP file per episode plus the index `episodes.json`.
//!
//! Layout of `DIR`:
//! - `ID.mcap`: a closed episode; `ID.mcap.part`: one being recorded (or left by a crash);
//! - `episodes.json` ([`INDEX_FILE`]): [`IndexFileV1`], one entry per episode;
//! - `.episodes.lock`: taken (`flock`) around every read-modify-write of the index;
//! - `.ID.mcap.tmp`: a rewrite in progress (recovery, relabelling), removed by recovery.
//!
//! The index is rewritten atomically: temp file, fsync, rename, fsync of the
//! directory. It is authoritative for labels, outcome and notes. Relabelling
//! rewrites the MCAP file too: the new file is written to `.ID.mcap.tmp` and
//! fsynced, then the index is committed, then the file is renamed into place.
//! A crash before the commit changes nothing; a crash after it leaves a file
//! whose final record lags the index, which [`crate::episode::recover::recover_dir`]
//! rewrites from the index.

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::io;
use std::path::{Path, PathBuf};

use super::meta::{self, EpisodeInfo, IndexFileV1, MetaError, Outcome, Status, FORMAT_VERSION};
use super::reading::ReadError;

/// File name of the index in an episode directory.
pub const INDEX_FILE: &str = "episodes.json";
/// File name of the lock taken around index updates.
pub const LOCK_FILE: &str = ".episodes.lock";

/// Why an operation on an episode directory failed. Every variant names the file or episode.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// A file or directory could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// Cause.
        source: io::Error,
    },
    /// The index is not valid JSON of the expected shape.
    #[error("{}: bad episode index: {source}", path.display())]
    Json {
        /// The index.
        path: PathBuf,
        /// Parser's message (names the field and position).
        source: serde_json::Error,
    },
    /// The index has another format version.
    #[error("{}: unsupported episode index format_version {found} (this build reads {FORMAT_VERSION})", path.display())]
    Version {
        /// The index.
        path: PathBuf,
        /// Version found.
        found: String,
    },
    /// An index entry has a bad field.
    #[error("{}: episode `{id}`: {source}", path.display())]
    Entry {
        /// The index.
        path: PathBuf,
        /// The entry's id.
        id: String,
        /// What was wrong.
        source: MetaError,
    },
    /// A bad id, label or value was given.
    #[error(transparent)]
    Meta(#[from] MetaError),
    /// No episode with this id.
    #[error("{}: no episode `{id}`", dir.display())]
    Unknown {
        /// The directory.
        dir: PathBuf,
        /// The id asked for.
        id: String,
    },
    /// An episode with this id exists already.
    #[error("{}: episode `{id}` exists already", dir.display())]
    Exists {
        /// The directory.
        dir: PathBuf,
        /// The id.
        id: String,
    },
    /// The episode is being recorded (or waits for recovery).
    #[error("{}: episode `{id}` is being recorded or waits for `kata episodes recover`", dir.display())]
    Recording {
        /// The directory.
        dir: PathBuf,
        /// The id.
        id: String,
    },
    /// The episode's file could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// Rewriting the episode's file failed.
    #[error("{}: rewriting the episode file: {message}", path.display())]
    Rewrite {
        /// The file being written.
        path: PathBuf,
        /// What failed.
        message: String,
    },
}

impl From<crate::durable::FileError> for StoreError {
    fn from(e: crate::durable::FileError) -> Self {
        StoreError::Io {
            path: e.path,
            source: e.source,
        }
    }
}

pub(crate) fn io_err(path: &Path) -> impl FnOnce(io::Error) -> StoreError + '_ {
    move |source| StoreError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// A change to an episode's labels, outcome or notes.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MetaEdit {
    /// Labels to set (added or replaced).
    pub set_labels: BTreeMap<String, String>,
    /// Label keys to remove (applied before `set_labels`).
    pub remove_labels: Vec<String>,
    /// New outcome.
    pub outcome: Option<Outcome>,
    /// New notes.
    pub notes: Option<String>,
}

impl MetaEdit {
    /// Whether the edit changes nothing.
    pub fn is_empty(&self) -> bool {
        self.set_labels.is_empty()
            && self.remove_labels.is_empty()
            && self.outcome.is_none()
            && self.notes.is_none()
    }

    /// Apply to `info` (validating the labels).
    pub fn apply(&self, info: &mut EpisodeInfo) -> Result<(), MetaError> {
        meta::validate_labels(&self.set_labels)?;
        for k in &self.remove_labels {
            info.meta.labels.remove(k);
        }
        info.meta.labels.extend(self.set_labels.clone());
        if let Some(o) = self.outcome {
            info.outcome = o;
        }
        if let Some(n) = &self.notes {
            info.notes = n.clone();
        }
        Ok(())
    }
}

/// An episode directory.
#[derive(Debug, Clone)]
pub struct EpisodeStore {
    dir: PathBuf,
}

/// The lock on a directory's index, held while it lives.
pub(crate) struct IndexLock {
    _file: File,
}

impl EpisodeStore {
    /// The store in `dir` (nothing is read or created yet).
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into() }
    }

    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// `DIR/INDEX_FILE`.
    pub fn index_path(&self) -> PathBuf {
        self.dir.join(INDEX_FILE)
    }

    /// `DIR/ID.mcap`.
    pub fn file_path(&self, id: &str) -> PathBuf {
        self.dir.join(meta::file_name(id))
    }

    /// `DIR/ID.mcap.part`.
    pub fn part_path(&self, id: &str) -> PathBuf {
        self.dir.join(meta::part_name(id))
    }

    /// `DIR/.ID.mcap.tmp`, where rewrites are written before they are renamed into place.
    pub fn tmp_path(&self, id: &str) -> PathBuf {
        self.dir.join(format!(".{id}.mcap.tmp"))
    }

    /// Every episode in the index, by start time then id. A missing index is an empty one.
    pub fn list(&self) -> Result<Vec<EpisodeInfo>, StoreError> {
        self.load_index()
    }

    /// The index entry of `id`.
    pub fn get(&self, id: &str) -> Result<EpisodeInfo, StoreError> {
        self.list()?
            .into_iter()
            .find(|e| e.id == id)
            .ok_or_else(|| self.unknown(id))
    }

    pub(crate) fn unknown(&self, id: &str) -> StoreError {
        StoreError::Unknown {
            dir: self.dir.clone(),
            id: id.to_string(),
        }
    }

    /// Take the index lock (blocks while another process holds it).
    pub(crate) fn lock(&self) -> Result<IndexLock, StoreError> {
        let path = self.dir.join(LOCK_FILE);
        let file = File::options()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(io_err(&path))?;
        file.lock().map_err(io_err(&path))?;
        Ok(IndexLock { _file: file })
    }

    /// Read the index (the caller holds the lock when it means to write it back).
    pub(crate) fn load_index(&self) -> Result<Vec<EpisodeInfo>, StoreError> {
        let path = self.index_path();
        let text = match fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(io_err(&path)(e)),
        };
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|source| StoreError::Json {
                path: path.clone(),
                source,
            })?;
        let version = value.get("format_version");
        if version.and_then(|v| v.as_u64()) != Some(u64::from(FORMAT_VERSION)) {
            return Err(StoreError::Version {
                path,
                found: version.map_or_else(|| "(missing)".to_string(), |v| v.to_string()),
            });
        }
        let file: IndexFileV1 =
            serde_json::from_value(value).map_err(|source| StoreError::Json {
                path: path.clone(),
                source,
            })?;
        file.episodes
            .iter()
            .map(|e| {
                EpisodeInfo::from_disk(e).map_err(|source| StoreError::Entry {
                    path: path.clone(),
                    id: e.id.clone(),
                    source,
                })
            })
            .collect()
    }

    /// Write the index atomically (the caller holds the lock).
    pub(crate) fn save_index(&self, entries: &mut [EpisodeInfo]) -> Result<(), StoreError> {
        entries.sort_by(|a, b| a.start_time.cmp(&b.start_time).then(a.id.cmp(&b.id)));
        let file = IndexFileV1 {
            format_version: FORMAT_VERSION,
            episodes: entries.iter().map(EpisodeInfo::to_disk).collect(),
        };
        let mut text = serde_json::to_string_pretty(&file).map_err(|source| StoreError::Json {
            path: self.index_path(),
            source,
        })?;
        text.push('\n');
        Ok(crate::durable::write_atomic(
            &self.index_path(),
            text.as_bytes(),
        )?)
    }

    /// Lock the index, read it, let `f` change it, and write it back when `f` returns `Ok`.
    pub(crate) fn update_index<T>(
        &self,
        f: impl FnOnce(&mut Vec<EpisodeInfo>) -> Result<T, StoreError>,
    ) -> Result<T, StoreError> {
        let _lock = self.lock()?;
        let mut entries = self.load_index()?;
        let out = f(&mut entries)?;
        self.save_index(&mut entries)?;
        Ok(out)
    }

    /// Insert or replace the entry with `info.id`.
    pub(crate) fn put(&self, info: &EpisodeInfo) -> Result<(), StoreError> {
        self.update_index(|entries| {
            upsert(entries, info.clone());
            Ok(())
        })
    }

    /// Change labels, outcome or notes of a closed episode, in the index and in
    /// the file's final metadata record (see the module docs for the order).
    pub fn relabel(&self, id: &str, edit: &MetaEdit) -> Result<EpisodeInfo, StoreError> {
        let _lock = self.lock()?;
        let mut entries = self.load_index()?;
        let pos = entries
            .iter()
            .position(|e| e.id == id)
            .ok_or_else(|| self.unknown(id))?;
        let mut info = entries[pos].clone();
        if info.status == Status::Recording {
            return Err(StoreError::Recording {
                dir: self.dir.clone(),
                id: id.to_string(),
            });
        }
        edit.apply(&mut info)?;
        let tmp = self.tmp_path(id);
        let size = super::recover::rewrite_closed(&self.file_path(id), &tmp, &info)?;
        info.size_bytes = size;
        entries[pos] = info.clone();
        if let Err(e) = self.save_index(&mut entries) {
            let _ = fs::remove_file(&tmp);
            return Err(e);
        }
        let dst = self.file_path(id);
        fs::rename(&tmp, &dst).map_err(io_err(&dst))?;
        sync_dir(&self.dir)?;
        Ok(info)
    }

    /// Delete an episode: its file (and part file), then its index entry.
    /// An index entry whose file is already gone is removed too.
    pub fn remove(&self, id: &str) -> Result<(), StoreError> {
        let _lock = self.lock()?;
        let mut entries = self.load_index()?;
        let mut found = false;
        for p in [self.file_path(id), self.part_path(id), self.tmp_path(id)] {
            match fs::remove_file(&p) {
                Ok(()) => found = true,
                Err(e) if e.kind() == io::ErrorKind::NotFound => {}
                Err(e) => return Err(io_err(&p)(e)),
            }
        }
        sync_dir(&self.dir)?;
        let before = entries.len();
        entries.retain(|e| e.id != id);
        if entries.len() != before {
            found = true;
            self.save_index(&mut entries)?;
        }
        if found {
            Ok(())
        } else {
            Err(self.unknown(id))
        }
    }
}

/// Insert `info`, replacing an entry with the same id.
pub(crate) fn upsert(entries: &mut Vec<EpisodeInfo>, info: EpisodeInfo) {
    match entries.iter_mut().find(|e| e.id == info.id) {
        Some(e) => *e = info,
        None => entries.push(info),
    }
}

/// fsync a directory, so that renames and new or removed entries in it are durable.
pub fn sync_dir(dir: &Path) -> Result<(), StoreError> {
    Ok(crate::durable::sync_dir(dir)?)
}

#[cfg(test)]
mod tests;
