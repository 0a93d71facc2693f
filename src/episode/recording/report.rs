//! What a recording reports: its syncs ([`SyncReport`], [`SyncStats`]), what
//! became of the file after a write error ([`Salvage`]), and its errors.

use std::io;
use std::path::PathBuf;
use std::time::Duration;

use mcap::McapError;

use crate::episode::meta::MetaError;
use crate::episode::store::StoreError;

/// What one sync made durable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SyncReport {
    /// Messages in the file so far, all durable.
    pub messages: u64,
    /// Bytes in the file so far, all durable.
    pub bytes: u64,
    /// Time the sync took (closing the chunk, writing, fdatasync).
    pub took: Duration,
}

impl std::fmt::Display for SyncReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "synced {} messages, {} bytes in {:.3} ms",
            self.messages,
            self.bytes,
            self.took.as_secs_f64() * 1e3
        )
    }
}

/// Times of the syncs so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SyncStats {
    /// Number of syncs.
    pub count: u64,
    /// Their total time.
    pub total: Duration,
    /// The longest one.
    pub max: Duration,
    /// The last one.
    pub last: Duration,
}

impl SyncStats {
    pub(super) fn record(&mut self, took: Duration) {
        self.count += 1;
        self.total += took;
        self.max = self.max.max(took);
        self.last = took;
    }

    /// Mean sync time (zero before the first).
    pub fn mean(&self) -> Duration {
        if self.count == 0 {
            Duration::ZERO
        } else {
            self.total / u32::try_from(self.count).unwrap_or(u32::MAX)
        }
    }
}

/// What happened to the file after a write error.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Salvage {
    /// Closed at the last complete chunk and renamed into place.
    Closed {
        /// The closed file (`ID.mcap`).
        path: PathBuf,
        /// Messages kept.
        messages: u64,
        /// Size of the closed file [bytes].
        bytes: u64,
    },
    /// Could not be closed; the part file stays for `kata episodes recover`.
    LeftPart {
        /// The part file.
        path: PathBuf,
        /// Why it could not be closed.
        error: String,
    },
}

impl std::fmt::Display for Salvage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Salvage::Closed {
                path,
                messages,
                bytes,
            } => write!(
                f,
                "closed {} at the last complete chunk ({messages} messages, {bytes} bytes kept, status truncated)",
                path.display()
            ),
            Salvage::LeftPart { path, error } => write!(
                f,
                "could not close it ({error}); {} is left for `kata episodes recover`",
                path.display()
            ),
        }
    }
}

/// Why recording failed. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// Writing the recording failed (e.g. the disk is full); what was kept is in `salvage`.
    #[error("{}: writing the recording failed: {source}; {salvage}", path.display())]
    WriteFailed {
        /// The part file being written.
        path: PathBuf,
        /// The first error.
        source: io::Error,
        /// What became of the file.
        salvage: Salvage,
    },
    /// A file or directory could not be created, renamed or removed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// Cause.
        source: io::Error,
    },
    /// The MCAP writer refused a schema or channel.
    #[error("{}: {source}", path.display())]
    Mcap {
        /// The part file.
        path: PathBuf,
        /// Cause.
        source: McapError,
    },
    /// A topic was added again with another schema.
    #[error("{}: topic `{topic}` has schema `{existing}`, cannot add it again as `{new}`", path.display())]
    TopicSchema {
        /// The part file.
        path: PathBuf,
        /// Topic.
        topic: String,
        /// Schema it has.
        existing: String,
        /// Schema asked for.
        new: String,
    },
    /// A channel id from another recorder.
    #[error("{}: unknown channel id {id}", path.display())]
    UnknownChannel {
        /// The part file.
        path: PathBuf,
        /// The id.
        id: u16,
    },
    /// The recorder failed earlier or was finished.
    #[error("{}: the recording is closed", path.display())]
    Closed {
        /// The part file.
        path: PathBuf,
    },
    /// A bad id or label.
    #[error(transparent)]
    Meta(#[from] MetaError),
    /// The index could not be updated.
    #[error(transparent)]
    Store(#[from] StoreError),
}
