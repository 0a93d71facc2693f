//! Durable file writes: after a crash at any moment a file is either its old
//! version or its new one, never a torn mix. One way to do it, used by the
//! episode index, CSV episodes, the station's settings and checkpoints: write
//! a temporary file beside the destination, fsync it, rename it into place,
//! fsync the directory.

use std::fs::{self, File};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// A file operation that failed, with the file it failed on.
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", path.display())]
pub struct FileError {
    /// The file (or directory).
    pub path: PathBuf,
    /// What went wrong.
    pub source: io::Error,
}

impl FileError {
    /// `source` on `path`.
    pub fn new(path: &Path, source: io::Error) -> Self {
        Self {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// fsync directory `dir`, so that renames and new or removed entries in it
/// are durable. A no-op where directories cannot be opened (not Unix).
pub fn sync_dir(dir: &Path) -> Result<(), FileError> {
    #[cfg(unix)]
    {
        File::open(dir)
            .and_then(|d| d.sync_all())
            .map_err(|e| FileError::new(dir, e))
    }
    #[cfg(not(unix))]
    {
        let _ = dir;
        Ok(())
    }
}

/// The directory `path` is in (`.` for a bare file name).
pub fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Rename `from` to `to` (a complete, fsynced file) and make the rename
/// durable.
pub fn rename(from: &Path, to: &Path) -> Result<(), FileError> {
    fs::rename(from, to).map_err(|e| FileError::new(to, e))?;
    sync_dir(&parent_dir(to))
}

/// A file written and fsynced under a temporary name beside its destination,
/// waiting for [`Staged::commit`]. Dropped uncommitted, it is removed.
#[derive(Debug)]
pub struct Staged {
    tmp: PathBuf,
    committed: bool,
}

impl Staged {
    /// The temporary file, to read back what was written.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Rename the staged file to `dest` and make the rename durable.
    pub fn commit(mut self, dest: &Path) -> Result<(), FileError> {
        rename(&self.tmp, dest)?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_file(&self.tmp);
        }
    }
}

/// The temporary name of a write to `path`: `.NAME.PID.N.tmp` beside it,
/// unique within the process.
fn temp_path(path: &Path) -> PathBuf {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    parent_dir(path).join(format!(".{name}.{}.{n}.tmp", std::process::id()))
}

/// Stage a new version of `path`: `write` fills a temporary file beside it
/// (given its path), which is then fsynced. The caller commits it. The error
/// type is the caller's, so `write` can fail in its own terms.
pub fn stage<E: From<FileError>>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<Staged, E> {
    let staged = Staged {
        tmp: temp_path(path),
        committed: false,
    };
    write(&staged.tmp)?;
    fs::OpenOptions::new()
        .append(true)
        .open(&staged.tmp)
        .and_then(|f| f.sync_all())
        .map_err(|e| FileError::new(&staged.tmp, e))?;
    Ok(staged)
}

/// Replace `path` with `bytes` atomically and durably.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), FileError> {
    stage(path, |tmp: &Path| {
        File::create(tmp)
            .and_then(|mut f| f.write_all(bytes))
            .map_err(|e| FileError::new(tmp, e))
    })?
    .commit(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_write_replaces_the_file_and_leaves_no_temp_behind() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("settings.toml");
        write_atomic(&path, b"one").unwrap();
        write_atomic(&path, b"two").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"two");
        let names: Vec<_> = fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("settings.toml")]);
    }

    #[test]
    fn a_failed_write_keeps_the_old_file_and_removes_the_temp() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("index.json");
        write_atomic(&path, b"old").unwrap();
        let err = stage(&path, |tmp: &Path| {
            fs::write(tmp, b"half").map_err(|e| FileError::new(tmp, e))?;
            Err(FileError::new(tmp, io::Error::other("disk full")))
        })
        .unwrap_err();
        assert!(err.to_string().contains("disk full"), "{err}");
        assert_eq!(fs::read(&path).unwrap(), b"old");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
        let missing = dir.path().join("no-such-dir").join("x");
        let err = write_atomic(&missing, b"x").unwrap_err();
        assert!(err.to_string().contains("no-such-dir"), "{err}");
    }
}
